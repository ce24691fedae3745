/*
 * Core: boot, the task loop, the upcalls (queue producers), soft timers on the single HAL
 * alarm, the link-silence check and the persisted settings.
 */
#include <string.h>

#include "core/core_priv.h"
#include "fringe/crc32c.h"

core_t g_core;

/* The configuration's polarity mask (proto_line_t bits) goes to the HAL unchanged. */
_Static_assert(HAL_LINE_PAT0 == (int)PROTO_LINE_PAT0 &&
                   HAL_LINE_PAT_LATCH == (int)PROTO_LINE_PAT_LATCH &&
                   HAL_LINE_PROJ_TRIG == (int)PROTO_LINE_PROJ_TRIG &&
                   HAL_LINE_CAM_TRIG == (int)PROTO_LINE_CAM_TRIG &&
                   HAL_LINE_PROJ_VSYNC == (int)PROTO_LINE_PROJ_VSYNC &&
                   HAL_LINE_CAM_STROBE == (int)PROTO_LINE_CAM_STROBE &&
                   HAL_LINE_COUNT == (int)PROTO_LINE_COUNT,
               "hal_line_t and proto_line_t must number the lines alike");

#define SETTINGS_MAGIC 0x46524E47u /* "FRNG" */
#define SETTINGS_VERSION 1u
#define SETTINGS_SIZE (4u + 1u + PROTO_CONFIG_SIZE + 4u)

static const char *const line_names[HAL_LINE_COUNT] = {
    "PAT0", "PAT1",      "PAT2",      "PAT3",     "PAT4",       "PAT5",      "PAT6",
    "PAT7", "PAT_LATCH", "PROJ_TRIG", "CAM_TRIG", "PROJ_VSYNC", "CAM_STROBE"};

const char *hal_line_name(hal_line_t line) {
    return (unsigned)line < HAL_LINE_COUNT ? line_names[line] : "?";
}

uint64_t core_us_to_ticks(uint64_t us) {
    return us * g_core.hz / 1000000u;
}

static uint32_t ticks_to_us_ceil(uint64_t ticks) {
    return (uint32_t)((ticks * 1000000u + g_core.hz - 1u) / g_core.hz);
}

uint32_t core_notice_us(void) {
    return ticks_to_us_ceil(g_core.notice);
}

/* The build's defaults must run in both modes: the dead time covers the notice master mode
 * needs (PROTOCOL.md §4.13, firmware/README.md). */
static void default_config(proto_config_t *c) {
    memset(c, 0, sizeof *c);
    c->polarity = 0;
    c->min_exposure_us = 10;
    c->max_exposure_us = 1000000;
    c->settle_us = 50;
    c->dead_time_us = 50;
    if (c->dead_time_us < core_notice_us())
        c->dead_time_us = core_notice_us();
    c->strobe_window_us = 1000;
    c->link_timeout_ms = 2000;
    c->pattern_count = 256;
    c->trig_pulse_us = 10;
}

/* Device-side limits on top of proto_config_check(): every duration must be representable in
 * 32-bit ticks, and pulses must be at least one tick. */
proto_status_t core_config_apply(const proto_config_t *cfg, uint16_t *detail) {
    uint16_t off = 0;
    if (proto_config_check(cfg, &off) != PROTO_OK) {
        *detail = off;
        return PROTO_ERR_CONFIG;
    }
    const uint64_t max32 = 0xFFFFFFFFu;
    if (core_us_to_ticks(cfg->min_exposure_us) == 0) {
        *detail = PROTO_CONFIG_OFF_min_exposure_us;
        return PROTO_ERR_CONFIG;
    }
    if (core_us_to_ticks(cfg->max_exposure_us) > max32) {
        *detail = PROTO_CONFIG_OFF_max_exposure_us;
        return PROTO_ERR_CONFIG;
    }
    if (core_us_to_ticks(cfg->settle_us) > max32) {
        *detail = PROTO_CONFIG_OFF_settle_us;
        return PROTO_ERR_CONFIG;
    }
    if (core_us_to_ticks(cfg->dead_time_us) > max32) {
        *detail = PROTO_CONFIG_OFF_dead_time_us;
        return PROTO_ERR_CONFIG;
    }
    if (core_us_to_ticks(cfg->strobe_window_us) > max32) {
        *detail = PROTO_CONFIG_OFF_strobe_window_us;
        return PROTO_ERR_CONFIG;
    }
    if (core_us_to_ticks(cfg->trig_pulse_us) == 0) {
        *detail = PROTO_CONFIG_OFF_trig_pulse_us;
        return PROTO_ERR_CONFIG;
    }
    g_core.cfg = *cfg;
    hal_gpio_set_polarity(cfg->polarity);
    *detail = 0;
    return PROTO_OK;
}

void core_settings_save(void) {
    uint8_t blob[SETTINGS_SIZE];
    size_t n = 0;
    blob[0] = (uint8_t)SETTINGS_MAGIC;
    blob[1] = (uint8_t)(SETTINGS_MAGIC >> 8);
    blob[2] = (uint8_t)(SETTINGS_MAGIC >> 16);
    blob[3] = (uint8_t)(SETTINGS_MAGIC >> 24);
    blob[4] = SETTINGS_VERSION;
    if (proto_config_encode(&g_core.cfg, blob + 5, PROTO_CONFIG_SIZE, &n) != PROTO_OK ||
        n != PROTO_CONFIG_SIZE) {
        core_internal_fault((uint16_t)__LINE__);
        return;
    }
    uint32_t crc = proto_crc32c(blob, 5u + PROTO_CONFIG_SIZE);
    for (unsigned i = 0; i < 4; i++)
        blob[5u + PROTO_CONFIG_SIZE + i] = (uint8_t)(crc >> (8u * i));
    if (hal_nv_write(blob, sizeof blob) != HAL_OK)
        core_send_log(PROTO_LOG_WARN, PROTO_ERR_INTERNAL, "settings write failed", 0);
}

/* Loads the persisted configuration; falls back to the defaults (and says why) when the blob
 * is missing, damaged or inconsistent. */
static void settings_load(void) {
    proto_config_t def;
    default_config(&def);
    uint8_t blob[HAL_NV_MAX_BYTES];
    size_t len = 0;
    uint16_t detail = 0;
    hal_status_t hs = hal_nv_read(blob, sizeof blob, &len);
    const char *why = NULL;
    proto_config_t cfg;
    if (hs == HAL_ERR_EMPTY) {
        why = NULL;
    } else if (hs != HAL_OK) {
        why = "settings unreadable, defaults used";
    } else if (len != SETTINGS_SIZE) {
        why = "settings have the wrong size, defaults used";
    } else {
        uint32_t crc = (uint32_t)blob[len - 4] | ((uint32_t)blob[len - 3] << 8) |
                       ((uint32_t)blob[len - 2] << 16) | ((uint32_t)blob[len - 1] << 24);
        uint32_t magic = (uint32_t)blob[0] | ((uint32_t)blob[1] << 8) | ((uint32_t)blob[2] << 16) |
                         ((uint32_t)blob[3] << 24);
        if (magic != SETTINGS_MAGIC || blob[4] != SETTINGS_VERSION)
            why = "settings of another format, defaults used";
        else if (crc != proto_crc32c(blob, len - 4))
            why = "settings checksum mismatch, defaults used";
        else if (proto_config_decode(blob + 5, PROTO_CONFIG_SIZE, &cfg) != PROTO_OK ||
                 core_config_apply(&cfg, &detail) != PROTO_OK)
            why = "stored settings invalid, defaults used";
    }
    if (hs == HAL_OK && why == NULL)
        return; /* applied above */
    if (core_config_apply(&def, &detail) != PROTO_OK)
        core_internal_fault((uint16_t)__LINE__);
    if (why)
        core_send_log(PROTO_LOG_WARN, PROTO_ERR_CONFIG, why, 0);
}

void core_init(void) {
    hal_gpio_all_idle();
    memset(&g_core, 0, sizeof g_core);
    core_evq_init(&g_core.evq);
    core_rxq_init(&g_core.rxq);
    g_core.hz = hal_clock_hz();
    g_core.lead = hal_timer_min_lead();
    g_core.notice = 2u * g_core.lead;
    g_core.place = g_core.lead + g_core.lead / 2u;
    g_core.state = PROTO_STATE_IDLE;
    g_core.host_max_payload = PROTO_MAX_PAYLOAD;
    core_link_init();
    core_evlog_reset();
    settings_load();
    hal_watchdog_start(CORE_WATCHDOG_MS);
    if (hal_system_reset_cause() == HAL_RESET_WATCHDOG) {
        /* The previous run died: outputs are idle (above); say so until the host clears it. */
        g_core.reset_cause = PROTO_ERR_WATCHDOG;
        g_core.state = PROTO_STATE_FAULT;
        g_core.fault = PROTO_ERR_WATCHDOG;
        core_send_error(PROTO_ERR_WATCHDOG, 0, 0xFFFFu, 0);
        core_send_log(PROTO_LOG_ERROR, PROTO_ERR_WATCHDOG, "watchdog reset: outputs idle", 0);
    }
}

/* ---- soft timers ---- */

static void alarm_rearm(void) {
    bool any = false;
    uint64_t at = 0;
    for (unsigned i = 0; i < CORE_T_COUNT; i++) {
        if (g_core.timer_on[i] && (!any || g_core.timer_at[i] < at)) {
            at = g_core.timer_at[i];
            any = true;
        }
    }
    if (!any) {
        if (g_core.alarm_on)
            hal_alarm_cancel();
        g_core.alarm_on = false;
        return;
    }
    if (!g_core.alarm_on || g_core.alarm_at != at) {
        hal_alarm_set(at);
        g_core.alarm_on = true;
        g_core.alarm_at = at;
    }
}

void core_timer_set(core_timer_t t, uint64_t at) {
    g_core.timer_at[t] = at;
    g_core.timer_on[t] = true;
}

void core_timer_clear(core_timer_t t) {
    g_core.timer_on[t] = false;
}

static void run_due_timers(void) {
    /* Earliest first, so the sequencer sees them in time order. */
    for (;;) {
        uint64_t now = hal_clock_now();
        int best = -1;
        for (unsigned i = 0; i < CORE_T_COUNT; i++) {
            if (g_core.timer_on[i] && g_core.timer_at[i] <= now &&
                (best < 0 || g_core.timer_at[i] < g_core.timer_at[best]))
                best = (int)i;
        }
        if (best < 0)
            return;
        g_core.timer_on[best] = false;
        if (best == CORE_T_FLUSH)
            core_evlog_pump(true);
        else if (best == CORE_T_LINK)
            core_run_fault(PROTO_ERR_LINK_TIMEOUT, 0);
        else
            core_run_on_timer((core_timer_t)best, now);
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

void core_internal_fault(uint16_t line) {
    core_run_fault(PROTO_ERR_INTERNAL, line);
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
    core_link_poll_rx();
    run_due_timers();
    link_watch();
    run_due_timers();
    /* Send records while the transport takes them (each flush makes room for more). */
    bool backlog = false;
    for (unsigned i = 0;; i++) {
        uint32_t before = g_core.log_tail, tx_before = g_core.tx_tail;
        core_evlog_pump(false);
        core_link_flush();
        if (g_core.tx_blocked || (g_core.log_tail == before && g_core.tx_tail == tx_before))
            break;
        if (i == 8) {
            backlog = true; /* more on the next call, so the sequencer is not starved */
            break;
        }
    }
    alarm_rearm();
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
    unsigned ev_head = atomic_load_explicit(&g_core.evq.head, memory_order_acquire);
    unsigned ev_tail = atomic_load_explicit(&g_core.evq.tail, memory_order_relaxed);
    if (ev_head != ev_tail || backlog)
        return true;
    unsigned rx_head = atomic_load_explicit(&g_core.rxq.head, memory_order_acquire);
    unsigned rx_tail = atomic_load_explicit(&g_core.rxq.tail, memory_order_relaxed);
    return rx_head != rx_tail;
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
