/*
 * Core: boot, the task loop (queued upcalls, due timers, received bytes, link-silence watch,
 * transmission) and the upcalls (queue producers).
 */
#include <string.h>

#include "core/core_priv.h"

core_t g_core;
_Static_assert(PROTO_STATE_IDLE == 0 && CORE_STORE_EMPTY == 0, "a zeroed core is IDLE and empty");

/* The configuration's polarity mask (proto_line_t bits) goes to the HAL unchanged. */
_Static_assert(HAL_LINE_PAT0 == (int)PROTO_LINE_PAT0 &&
                   HAL_LINE_PAT_LATCH == (int)PROTO_LINE_PAT_LATCH &&
                   HAL_LINE_PROJ_TRIG == (int)PROTO_LINE_PROJ_TRIG &&
                   HAL_LINE_CAM_TRIG == (int)PROTO_LINE_CAM_TRIG &&
                   HAL_LINE_PROJ_VSYNC == (int)PROTO_LINE_PROJ_VSYNC &&
                   HAL_LINE_CAM_STROBE == (int)PROTO_LINE_CAM_STROBE &&
                   HAL_LINE_COUNT == (int)PROTO_LINE_COUNT,
               "hal_line_t and proto_line_t must number the lines alike");

static const char *const line_names[HAL_LINE_COUNT] = {
    "PAT0", "PAT1",      "PAT2",      "PAT3",     "PAT4",       "PAT5",      "PAT6",
    "PAT7", "PAT_LATCH", "PROJ_TRIG", "CAM_TRIG", "PROJ_VSYNC", "CAM_STROBE"};

const char *hal_line_name(hal_line_t line) {
    return (unsigned)line < HAL_LINE_COUNT ? line_names[line] : "?";
}

void core_init(void) {
    hal_gpio_all_idle();
    memset(&g_core, 0, sizeof g_core); /* state IDLE, no sequence stored */
    core_evq_init(&g_core.evq);
    core_rxq_init(&g_core.rxq);
    g_core.hz = hal_clock_hz();
    g_core.lead = hal_timer_min_lead();
    g_core.notice = 2u * g_core.lead;
    g_core.place = g_core.lead + g_core.lead / 2u;
    g_core.host_max_payload = PROTO_MAX_PAYLOAD;
    core_link_init();
    core_receive_init();
    core_evlog_reset();
    core_settings_load();
    hal_watchdog_start(CORE_WATCHDOG_MS);
    if (hal_system_reset_cause() == HAL_RESET_WATCHDOG) {
        /* The previous run died: outputs are idle (above); say so until the host clears it. */
        g_core.reset_cause = PROTO_ERR_WATCHDOG;
        g_core.fault = PROTO_ERR_WATCHDOG;
        core_state_enter(PROTO_STATE_FAULT);
        core_send_error(PROTO_ERR_WATCHDOG, 0, 0xFFFFu, 0);
        core_send_log(PROTO_LOG_ERROR, PROTO_ERR_WATCHDOG, "watchdog reset: outputs idle", 0);
    }
}

static void run_due_timers(void) {
    /* Earliest first, so the sequencer sees them in time order. */
    core_timer_t t;
    uint64_t now = hal_clock_now();
    while (core_timer_take_due(now, &t)) {
        if (t == CORE_T_FLUSH)
            core_evlog_pump(true);
        else if (t == CORE_T_LINK)
            core_run_fault(PROTO_ERR_LINK_TIMEOUT, 0);
        else
            core_run_on_timer(t, now);
        now = hal_clock_now();
    }
}

bool core_link_watch_armed(void) {
    return core_run_active() && g_core.cfg.link_timeout_ms != 0;
}

/* Link silence is measured from the last received byte while a run is active. */
static void link_watch(void) {
    if (core_link_watch_armed()) {
        uint64_t limit = core_us_to_ticks((uint64_t)g_core.cfg.link_timeout_ms * 1000u);
        core_timer_set(CORE_T_LINK, g_core.last_rx + limit);
    } else {
        core_timer_clear(CORE_T_LINK);
    }
}

bool core_task(void) {
    hal_watchdog_kick();
    core_ev_t ev;
    unsigned budget = CORE_EVQ_SIZE;
    while (budget-- && core_evq_pop(&g_core.evq, &ev)) {
        switch (ev.kind) {
            case CORE_EV_ALARM:
                g_core.alarm_on = false;
                break;
            case CORE_EV_EDGE:
                core_run_on_edge((hal_line_t)ev.line, ev.asserted != 0, ev.tick);
                break;
            case CORE_EV_TX_READY:
                g_core.tx_blocked = false;
                break;
            case CORE_EV_LINK_DOWN:
                proto_decoder_reset(&g_core.dec);
                g_core.link_seen = false;
                if (core_run_active())
                    core_run_fault(PROTO_ERR_LINK_TIMEOUT, 1);
                break;
            default:
                core_internal_fault((uint16_t)__LINE__);
                break;
        }
    }
    /* Timers after the queued edges: an edge carries its own capture tick, so a strobe that
     * came inside its window is credited even when the core runs late. */
    run_due_timers();
    unsigned dropped = atomic_load_explicit(&g_core.evq.dropped, memory_order_relaxed);
    if (dropped) {
        atomic_fetch_sub_explicit(&g_core.evq.dropped, dropped, memory_order_relaxed);
        core_send_log(PROTO_LOG_ERROR, PROTO_ERR_OVERRUN, "event queue overflow, events lost",
                      dropped);
        if (core_run_active())
            core_run_fault(PROTO_ERR_OVERRUN, 0);
    }
    core_receive_poll();
    run_due_timers();
    link_watch();
    run_due_timers();
    /* Send records while the transport takes them (each flush makes room for more). */
    bool backlog = false;
    for (unsigned i = 0;; i++) {
        uint32_t before = g_core.log_tail, tx_before = ring_total_out(&g_core.tx);
        core_evlog_pump(false);
        core_link_flush();
        if (g_core.tx_blocked ||
            (g_core.log_tail == before && ring_total_out(&g_core.tx) == tx_before))
            break;
        if (i == 8) {
            backlog = true; /* more on the next call, so the sequencer is not starved */
            break;
        }
    }
    core_timer_rearm_alarm();
    if (g_core.reset_requested || g_core.bootloader_requested) {
        core_link_flush();
        bool boot = g_core.bootloader_requested;
        g_core.reset_requested = g_core.bootloader_requested = false;
        hal_gpio_all_idle();
        if (boot)
            hal_system_enter_bootloader();
        else
            hal_system_reset();
        return true;
    }
    return backlog || !ring_empty(&g_core.evq.ring) || !ring_empty(&g_core.rxq.ring);
}

/* ---- upcalls (producer side) ---- */

void core_isr_alarm(uint64_t now) {
    core_ev_t ev = {.tick = now, .kind = CORE_EV_ALARM, .line = 0, .asserted = 0};
    core_evq_push(&g_core.evq, &ev);
}

void core_isr_edge(hal_line_t line, bool asserted, uint64_t tick) {
    core_ev_t ev = {
        .tick = tick, .kind = CORE_EV_EDGE, .line = (uint8_t)line, .asserted = asserted ? 1 : 0};
    core_evq_push(&g_core.evq, &ev);
}

void core_isr_rx(const uint8_t *data, size_t len) {
    core_rxq_push(&g_core.rxq, data, len);
}

void core_isr_tx_ready(void) {
    core_ev_t ev = {.tick = 0, .kind = CORE_EV_TX_READY, .line = 0, .asserted = 0};
    core_evq_push(&g_core.evq, &ev);
}

void core_isr_link_down(void) {
    core_ev_t ev = {.tick = 0, .kind = CORE_EV_LINK_DOWN, .line = 0, .asserted = 0};
    core_evq_push(&g_core.evq, &ev);
}
