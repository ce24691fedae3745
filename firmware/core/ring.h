/*
 * The firmware's one ring buffer: the core's queues (events, received bytes), the link's transmit
 * ring, the USART and the USB transmit rings. Fixed-size elements in caller-owned storage whose
 * capacity is a power of two; no heap.
 *
 * One index convention: `head` counts the elements ever written (only the producer stores it),
 * `tail` the elements ever read (only the consumer stores it). Both run freely and wrap modulo
 * 2^32; an element's slot is its count masked by the capacity, so `head - tail` is the fill
 * level. With one producer and one consumer the ring is lock-free (C11 acquire/release: the
 * data is written before the head that publishes it, read before the tail that frees it).
 */
#ifndef FRINGE_CORE_RING_H
#define FRINGE_CORE_RING_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef struct {
    uint8_t *buf;  /* cap * elem bytes */
    uint32_t cap;  /* elements, a power of two */
    uint32_t elem; /* bytes per element */
    atomic_uint head;
    atomic_uint tail;
} ring_t;

/* `cap` must be a power of two (callers assert it at compile time with RING_POW2). */
#define RING_POW2(n) ((n) != 0u && ((n) & ((n)-1u)) == 0u)

void ring_init(ring_t *r, void *buf, uint32_t cap, uint32_t elem);
/* Empties the ring; only while neither side runs (init, link reset). */
void ring_clear(ring_t *r);
/* Elements stored (exact for the consumer; for the producer at least the free space it sees). */
uint32_t ring_used(ring_t *r);
uint32_t ring_space(ring_t *r);
bool ring_empty(ring_t *r);
/* Elements ever taken out (wraps modulo 2^32): tells whether a consumer made progress. */
uint32_t ring_total_out(ring_t *r);
/* Producer: stores as many of the `n` elements as fit; returns how many. */
uint32_t ring_put(ring_t *r, const void *src, uint32_t n);
/* Consumer: copies up to `n` elements out; returns how many. */
uint32_t ring_get(ring_t *r, void *dst, uint32_t n);
/* Consumer: the stored elements that follow the oldest one contiguously in memory (`*at`
 * points at the oldest); returns their count, 0 when empty. Release them with ring_skip(). */
uint32_t ring_peek(ring_t *r, const uint8_t **at);
/* Consumer: releases `n` elements (at most those stored). */
void ring_skip(ring_t *r, uint32_t n);

#endif
