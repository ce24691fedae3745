/*
 * The queues between interrupt context (the producer: the port's upcalls) and the core task (the
 * consumer): rings of core/ring.h (lock-free, single producer / single consumer) that count what
 * did not fit.
 */
#ifndef FRINGE_CORE_QUEUE_H
#define FRINGE_CORE_QUEUE_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/ring.h"
#include "hal/hal.h"

/** What an upcall posts. */
typedef enum {
    CORE_EV_ALARM = 1, /* the HAL alarm fired */
    CORE_EV_EDGE,      /* an input edge was captured */
    CORE_EV_TX_READY,  /* the transport takes bytes again */
    CORE_EV_LINK_DOWN, /* the host link closed */
} core_ev_kind_t;

typedef struct {
    uint64_t tick;
    uint8_t kind;     /* core_ev_kind_t */
    uint8_t line;     /* hal_line_t for CORE_EV_EDGE */
    uint8_t asserted; /* new logical level for CORE_EV_EDGE */
} core_ev_t;

/** Capacity of the event queue (a power of two). */
#define CORE_EVQ_SIZE 64u
/** Capacity of the receive byte queue (a power of two). */
#define CORE_RXQ_SIZE 4096u

_Static_assert(RING_POW2(CORE_EVQ_SIZE) && RING_POW2(CORE_RXQ_SIZE), "queue sizes");

typedef struct {
    core_ev_t slot[CORE_EVQ_SIZE];
    ring_t ring;
    atomic_uint dropped;
} core_evq_t;

typedef struct {
    uint8_t byte[CORE_RXQ_SIZE];
    ring_t ring;
    atomic_uint dropped;
} core_rxq_t;

void core_evq_init(core_evq_t *q);
/** Producer side. Returns false (and counts the drop) when the queue is full. */
bool core_evq_push(core_evq_t *q, const core_ev_t *ev);
/** Consumer side. Returns false when empty. */
bool core_evq_pop(core_evq_t *q, core_ev_t *ev);

void core_rxq_init(core_rxq_t *q);
/** Producer side: queues as many bytes as fit, counts the rest as dropped; returns queued. */
size_t core_rxq_push(core_rxq_t *q, const uint8_t *data, size_t len);
/** Consumer side: copies up to `cap` bytes out; returns how many. */
size_t core_rxq_pop(core_rxq_t *q, uint8_t *out, size_t cap);

#endif
