/* The ring buffer of core/ring.h. */
#include "core/ring.h"

#include <string.h>

void ring_init(ring_t *r, void *buf, uint32_t cap, uint32_t elem) {
    r->buf = (uint8_t *)buf;
    r->cap = cap;
    r->elem = elem;
    atomic_store_explicit(&r->head, 0u, memory_order_relaxed);
    atomic_store_explicit(&r->tail, 0u, memory_order_relaxed);
}

void ring_clear(ring_t *r) {
    atomic_store_explicit(&r->head, 0u, memory_order_relaxed);
    atomic_store_explicit(&r->tail, 0u, memory_order_relaxed);
}

uint32_t ring_used(ring_t *r) {
    unsigned head = atomic_load_explicit(&r->head, memory_order_acquire);
    unsigned tail = atomic_load_explicit(&r->tail, memory_order_acquire);
    return (uint32_t)(head - tail);
}

uint32_t ring_space(ring_t *r) {
    return r->cap - ring_used(r);
}

bool ring_empty(ring_t *r) {
    return ring_used(r) == 0u;
}

uint32_t ring_total_out(ring_t *r) {
    return (uint32_t)atomic_load_explicit(&r->tail, memory_order_acquire);
}

/* The slot of count `at` and how many of `n` elements fit before the end of the storage. */
static uint32_t ring_slot_(const ring_t *r, uint32_t at, uint32_t n, uint32_t *first) {
    uint32_t slot = at & (r->cap - 1u);
    *first = r->cap - slot < n ? r->cap - slot : n;
    return slot;
}

uint32_t ring_put(ring_t *r, const void *src, uint32_t n) {
    unsigned head = atomic_load_explicit(&r->head, memory_order_relaxed);
    unsigned tail = atomic_load_explicit(&r->tail, memory_order_acquire);
    uint32_t space = r->cap - (uint32_t)(head - tail);
    if (n > space)
        n = space;
    uint32_t first = 0;
    uint32_t slot = ring_slot_(r, (uint32_t)head, n, &first);
    const uint8_t *in = (const uint8_t *)src;
    if (n) {
        memcpy(r->buf + (size_t)slot * r->elem, in, (size_t)first * r->elem);
        memcpy(r->buf, in + (size_t)first * r->elem, (size_t)(n - first) * r->elem);
    }
    atomic_store_explicit(&r->head, head + n, memory_order_release);
    return n;
}

uint32_t ring_get(ring_t *r, void *dst, uint32_t n) {
    unsigned tail = atomic_load_explicit(&r->tail, memory_order_relaxed);
    unsigned head = atomic_load_explicit(&r->head, memory_order_acquire);
    uint32_t avail = (uint32_t)(head - tail);
    if (n > avail)
        n = avail;
    uint32_t first = 0;
    uint32_t slot = ring_slot_(r, (uint32_t)tail, n, &first);
    uint8_t *out = (uint8_t *)dst;
    if (n) {
        memcpy(out, r->buf + (size_t)slot * r->elem, (size_t)first * r->elem);
        memcpy(out + (size_t)first * r->elem, r->buf, (size_t)(n - first) * r->elem);
    }
    atomic_store_explicit(&r->tail, tail + n, memory_order_release);
    return n;
}

uint32_t ring_peek(ring_t *r, const uint8_t **at) {
    unsigned tail = atomic_load_explicit(&r->tail, memory_order_relaxed);
    unsigned head = atomic_load_explicit(&r->head, memory_order_acquire);
    uint32_t avail = (uint32_t)(head - tail);
    uint32_t first = 0;
    uint32_t slot = ring_slot_(r, (uint32_t)tail, avail, &first);
    *at = r->buf + (size_t)slot * r->elem;
    return first;
}

void ring_skip(ring_t *r, uint32_t n) {
    unsigned tail = atomic_load_explicit(&r->tail, memory_order_relaxed);
    atomic_store_explicit(&r->tail, tail + n, memory_order_release);
}
