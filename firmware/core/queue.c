/* The upcall queues (see queue.h): rings of core/ring.h that count what did not fit. */
#include "core/queue.h"

void core_evq_init(core_evq_t *q) {
    ring_init(&q->ring, q->slot, CORE_EVQ_SIZE, sizeof q->slot[0]);
    atomic_store_explicit(&q->dropped, 0u, memory_order_relaxed);
}

bool core_evq_push(core_evq_t *q, const core_ev_t *ev) {
    if (ring_put(&q->ring, ev, 1) == 1)
        return true;
    atomic_fetch_add_explicit(&q->dropped, 1u, memory_order_relaxed);
    return false;
}

bool core_evq_pop(core_evq_t *q, core_ev_t *ev) {
    return ring_get(&q->ring, ev, 1) == 1;
}

void core_rxq_init(core_rxq_t *q) {
    ring_init(&q->ring, q->byte, CORE_RXQ_SIZE, 1);
    atomic_store_explicit(&q->dropped, 0u, memory_order_relaxed);
}

size_t core_rxq_push(core_rxq_t *q, const uint8_t *data, size_t len) {
    uint32_t want = len > CORE_RXQ_SIZE ? CORE_RXQ_SIZE : (uint32_t)len;
    size_t n = ring_put(&q->ring, data, want);
    if (n < len)
        atomic_fetch_add_explicit(&q->dropped, (unsigned)(len - n), memory_order_relaxed);
    return n;
}

size_t core_rxq_pop(core_rxq_t *q, uint8_t *out, size_t cap) {
    uint32_t want = cap > CORE_RXQ_SIZE ? CORE_RXQ_SIZE : (uint32_t)cap;
    return ring_get(&q->ring, out, want);
}
