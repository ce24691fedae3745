/*
 * Event log: every trigger record gets a running index; records wait in a ring until they are
 * sent in EVENT batches. A full ring drops the new record, counts it, and the loss is reported
 * with EVENT_LOSS (the index gap shows where), never silently.
 */
#include "core/core_priv.h"

void core_evlog_reset(void) {
    g_core.log_head = g_core.log_tail = 0;
    g_core.lost_pending = 0;
    core_timer_clear(CORE_T_FLUSH);
}

void core_evlog_put(const proto_event_t *rec) {
    uint32_t index = g_core.next_index++;
    g_core.events_produced++;
    g_core.run_events++;
    if (g_core.log_head - g_core.log_tail >= CORE_EVLOG_SIZE) {
        if (g_core.lost_pending == 0)
            g_core.first_lost_index = index;
        g_core.lost_pending++;
        g_core.total_lost++;
        return;
    }
    if (g_core.log_head == g_core.log_tail) {
        g_core.log_oldest = hal_clock_now();
        core_timer_set(CORE_T_FLUSH, g_core.log_oldest + core_us_to_ticks(CORE_FLUSH_US));
    }
    uint32_t slot = g_core.log_head & (CORE_EVLOG_SIZE - 1u);
    g_core.log[slot] = *rec;
    g_core.log_index[slot] = index;
    g_core.log_head++;
}

static uint16_t batch_limit(void) {
    size_t max_payload = g_core.host_max_payload;
    if (max_payload > PROTO_MAX_PAYLOAD)
        max_payload = PROTO_MAX_PAYLOAD;
    size_t n = (max_payload - PROTO_EVENT_HEADER_SIZE) / PROTO_EVENT_SIZE;
    if (n > PROTO_MAX_EVENTS_PER_BATCH)
        n = PROTO_MAX_EVENTS_PER_BATCH;
    return (uint16_t)(n ? n : 1);
}

static bool send_loss(void) {
    uint8_t buf[PROTO_EVENT_LOSS_SIZE];
    size_t n = 0;
    proto_event_loss_t m = {.lost = g_core.lost_pending,
                            .first_lost_index = g_core.first_lost_index,
                            .total_lost = g_core.total_lost};
    if (proto_event_loss_encode(&m, buf, sizeof buf, &n) != PROTO_OK)
        return false;
    if (core_link_free() < n + 16u + CORE_TX_RESERVE)
        return false;
    if (!core_link_send(PROTO_MSG_EVENT_LOSS, g_core.unsolicited_seq++, PROTO_FLAG_UNSOLICITED, buf,
                        n))
        return false;
    g_core.lost_pending = 0;
    return true;
}

void core_evlog_pump(bool force) {
    static proto_event_t batch[PROTO_MAX_EVENTS_PER_BATCH];
    static uint8_t payload[PROTO_MAX_PAYLOAD];
    const uint16_t limit = batch_limit();
    for (;;) {
        uint32_t avail = g_core.log_head - g_core.log_tail;
        if (avail == 0) {
            core_timer_clear(CORE_T_FLUSH);
            break;
        }
        uint64_t due = g_core.log_oldest + core_us_to_ticks(CORE_FLUSH_US);
        if (!force && avail < limit && hal_clock_now() < due) {
            core_timer_set(CORE_T_FLUSH, due);
            break;
        }
        if (core_link_free() < PROTO_MAX_ENCODED_FRAME + CORE_TX_RESERVE) {
            /* Back-pressure: keep the records (the log absorbs it or counts the loss); sending
             * resumes when the transport takes bytes again (core_isr_tx_ready). */
            core_timer_clear(CORE_T_FLUSH);
            break;
        }
        /* One batch: consecutive running indices only (a loss gap starts a new batch). */
        uint32_t first = g_core.log_index[g_core.log_tail & (CORE_EVLOG_SIZE - 1u)];
        uint16_t count = 0;
        while (count < limit && count < avail) {
            uint32_t slot = (g_core.log_tail + count) & (CORE_EVLOG_SIZE - 1u);
            if (g_core.log_index[slot] != first + count)
                break;
            batch[count] = g_core.log[slot];
            count++;
        }
        size_t n = 0;
        if (proto_event_batch_encode(first, batch, count, payload, sizeof payload, &n) !=
            PROTO_OK) {
            core_internal_fault((uint16_t)__LINE__);
            return;
        }
        if (!core_link_send(PROTO_MSG_EVENT, g_core.unsolicited_seq++, PROTO_FLAG_UNSOLICITED,
                            payload, n))
            break;
        g_core.log_tail += count;
        g_core.log_oldest = hal_clock_now();
    }
    if (g_core.lost_pending)
        send_loss();
}
