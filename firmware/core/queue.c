/* Lock-free SPSC queues (see queue.h). Indices run freely and wrap modulo 2^32; the slot is the
 * index masked by the power-of-two size, so `head - tail` is always the fill level. */
#include "core/queue.h"

void core_evq_init(core_evq_t *q) {
    atomic_store_explicit(&q->head, 0u, memory_order_relaxed);
    atomic_store_explicit(&q->tail, 0u, memory_order_relaxed);
    atomic_store_explicit(&q->dropped, 0u, memory_order_relaxed);
}

bool core_evq_push(core_evq_t *q, const core_ev_t *ev) {
    unsigned head = atomic_load_explicit(&q->head, memory_order_relaxed);
    unsigned tail = atomic_load_explicit(&q->tail, memory_order_acquire);
    if (head - tail >= CORE_EVQ_SIZE) {
        atomic_fetch_add_explicit(&q->dropped, 1u, memory_order_relaxed);
        return false;
    }
    q->slot[head & (CORE_EVQ_SIZE - 1u)] = *ev;
    atomic_store_explicit(&q->head, head + 1u, memory_order_release);
    return true;
}

bool core_evq_pop(core_evq_t *q, core_ev_t *ev) {
    unsigned tail = atomic_load_explicit(&q->tail, memory_order_relaxed);
    unsigned head = atomic_load_explicit(&q->head, memory_order_acquire);
    if (head == tail)
        return false;
    *ev = q->slot[tail & (CORE_EVQ_SIZE - 1u)];
    atomic_store_explicit(&q->tail, tail + 1u, memory_order_release);
    return true;
}

void core_rxq_init(core_rxq_t *q) {
    atomic_store_explicit(&q->head, 0u, memory_order_relaxed);
    atomic_store_explicit(&q->tail, 0u, memory_order_relaxed);
    atomic_store_explicit(&q->dropped, 0u, memory_order_relaxed);
}

size_t core_rxq_push(core_rxq_t *q, const uint8_t *data, size_t len) {
    unsigned head = atomic_load_explicit(&q->head, memory_order_relaxed);
    unsigned tail = atomic_load_explicit(&q->tail, memory_order_acquire);
    size_t space = CORE_RXQ_SIZE - (size_t)(head - tail);
    size_t n = len < space ? len : space;
    for (size_t i = 0; i < n; i++)
        q->byte[(head + (unsigned)i) & (CORE_RXQ_SIZE - 1u)] = data[i];
    atomic_store_explicit(&q->head, head + (unsigned)n, memory_order_release);
    if (n < len)
        atomic_fetch_add_explicit(&q->dropped, (unsigned)(len - n), memory_order_relaxed);
    return n;
}

size_t core_rxq_pop(core_rxq_t *q, uint8_t *out, size_t cap) {
    unsigned tail = atomic_load_explicit(&q->tail, memory_order_relaxed);
    unsigned head = atomic_load_explicit(&q->head, memory_order_acquire);
    size_t avail = (size_t)(head - tail);
    size_t n = avail < cap ? avail : cap;
    for (size_t i = 0; i < n; i++)
        out[i] = q->byte[(tail + (unsigned)i) & (CORE_RXQ_SIZE - 1u)];
    atomic_store_explicit(&q->tail, tail + (unsigned)n, memory_order_release);
    return n;
}
