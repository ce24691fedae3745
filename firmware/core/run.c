/*
 * Sequencer: runs the committed sequence in master mode (timer driven) or projector-slave mode
 * (PROJ_VSYNC driven). Every line change is a hardware pulse scheduled at an absolute tick:
 *
 *   master step at t0:  PAT bus <- index (before t0), PAT_LATCH [t0, t0 + trig)
 *                       t1 = t0 + settle (t0 when the step sets no index)
 *                       PROJ_TRIG [t1, t1 + trig), CAM_TRIG [t1, t1 + exposure)
 *                       WAIT_VSYNC: CAM_TRIG [tv + delay, ...) after the first PROJ_VSYNC tv >= t0
 *                       next step at t0 + period
 *   slave, each PROJ_VSYNC tv: CAM_TRIG [tv + delay, tv + delay + exposure); the next step's
 *                       index is latched when that exposure ends.
 *
 * The core acts `notice` (two leads of hal_timer_min_lead()) ahead of each master step and
 * keeps the step's timing when at least `place` (1.5 leads) remain at its check; otherwise the
 * whole step moves and is marked LATE. Every step yields one event record, emitted when
 * CAM_STROBE confirms the exposure or its window closes.
 */
#include <string.h>

#include "core/core_priv.h"

/* ---- run state ---- */

/* Allowed transitions, one bit per target state (a state may always be entered again):
 *   IDLE     -> ARMED (SEQ_COMMIT)
 *   ARMED    -> IDLE (SEQ_BEGIN), RUNNING (START)
 *   RUNNING  -> STOPPING (last step issued), ARMED (STOP, or the run completed)
 *   STOPPING -> ARMED (STOP, or the last windows closed)
 *   FAULT    -> IDLE (SEQ_BEGIN, or STOP without a committed sequence), ARMED (STOP, SEQ_COMMIT)
 *   any      -> FAULT */
#define TO(s) (1u << (s))
static const uint8_t allowed_to[] = {
    [PROTO_STATE_IDLE] = TO(PROTO_STATE_IDLE) | TO(PROTO_STATE_ARMED) | TO(PROTO_STATE_FAULT),
    [PROTO_STATE_ARMED] = TO(PROTO_STATE_ARMED) | TO(PROTO_STATE_IDLE) | TO(PROTO_STATE_RUNNING) |
                          TO(PROTO_STATE_FAULT),
    [PROTO_STATE_RUNNING] = TO(PROTO_STATE_RUNNING) | TO(PROTO_STATE_STOPPING) |
                            TO(PROTO_STATE_ARMED) | TO(PROTO_STATE_FAULT),
    [PROTO_STATE_STOPPING] =
        TO(PROTO_STATE_STOPPING) | TO(PROTO_STATE_ARMED) | TO(PROTO_STATE_FAULT),
    [PROTO_STATE_FAULT] = TO(PROTO_STATE_FAULT) | TO(PROTO_STATE_IDLE) | TO(PROTO_STATE_ARMED),
};
#undef TO
#define STATE_COUNT (sizeof allowed_to / sizeof allowed_to[0])

bool core_state_allowed(proto_state_t from, proto_state_t to) {
    return (unsigned)from < STATE_COUNT && (unsigned)to < STATE_COUNT &&
           ((allowed_to[from] >> to) & 1u) != 0;
}

void core_state_enter(proto_state_t to) {
    proto_state_t from = (proto_state_t)g_core.state;
    if (!core_state_allowed(from, to)) {
        core_internal_fault((uint16_t)(0x4000u | ((unsigned)from << 4) | ((unsigned)to & 0xFu)));
        return;
    }
    g_core.state = (uint8_t)to;
}

bool core_run_active(void) {
    return g_core.state == PROTO_STATE_RUNNING || g_core.state == PROTO_STATE_STOPPING;
}

void core_seq_begin(const proto_seq_begin_t *b) {
    g_core.step_count = b->step_count;
    g_core.mode = b->mode;
    g_core.loop_count = b->loop_count;
    g_core.slave_delay_us = b->slave_delay_us;
    g_core.store = CORE_STORE_UPLOADING;
    g_core.upload_next = 0;
    core_state_enter(PROTO_STATE_IDLE);
}

void core_seq_commit(void) {
    g_core.store = CORE_STORE_COMMITTED;
    core_state_enter(PROTO_STATE_ARMED);
}

/* The last step of the last loop has been issued: the run ends when its outputs and strobe
 * windows are done (meaningful while a run is active). */
static bool last_step_issued(void) {
    return g_core.loop_count != 0 && g_core.loop >= g_core.loop_count;
}

void core_internal_fault(uint16_t line) {
    core_run_fault(PROTO_ERR_INTERNAL, line);
}

/* Places one hardware pulse. With `may_shift`, a start the timer can no longer honour (the core
 * was preempted) moves to the earliest exact start and the record is marked LATE, as long as
 * the pulse then still ends by `latest_end` (0: no bound, the rest of the step moves with it);
 * otherwise the step cannot be kept: the run stops with OVERRUN (detail: the line). */
static bool place_pulse(hal_line_t line, uint64_t *start, uint64_t width, bool may_shift,
                        uint64_t latest_end, uint16_t *flags) {
    for (unsigned attempt = 0; attempt < 4; attempt++) {
        hal_status_t st = hal_pulse_schedule(line, *start, (uint32_t)width);
        if (st == HAL_OK)
            return true;
        if (st != HAL_ERR_LATE) {
            /* Busy or refused: the core scheduled overlapping pulses, a core bug. */
            core_internal_fault((uint16_t)(0x8000u | ((unsigned)line << 8) | (unsigned)st));
            return false;
        }
        if (!may_shift)
            break;
        uint64_t moved = hal_clock_now() + g_core.notice;
        if (latest_end != 0 && moved + width > latest_end)
            break;
        *start = moved;
        *flags |= PROTO_EVT_LATE;
    }
    core_run_fault(PROTO_ERR_OVERRUN, (uint16_t)line);
    return false;
}

static void note_output_end(uint64_t end) {
    if (end > g_core.end_at)
        g_core.end_at = end;
}

/* ---- strobe windows ---- */

static void emit_pending_head(uint16_t add_flags) {
    core_pending_t *p = &g_core.pending[0];
    p->rec.flags |= add_flags;
    if (add_flags & PROTO_EVT_STROBE_MISSING) {
        g_core.strobe_missing++;
        g_core.run_strobe_missing++;
    }
    core_evlog_put(&p->rec);
    memmove(&g_core.pending[0], &g_core.pending[1],
            (g_core.pending_n - 1u) * sizeof g_core.pending[0]);
    g_core.pending_n--;
}

static void strobe_timer_update(void) {
    if (g_core.pending_n)
        core_timer_set(CORE_T_STROBE, g_core.pending[0].close);
    else
        core_timer_clear(CORE_T_STROBE);
}

static void maybe_finish(void);

static bool expose(uint64_t t, uint32_t exposure_us, proto_event_t *rec, bool may_shift,
                   uint64_t latest_end) {
    uint64_t width = core_us_to_ticks(exposure_us);
    if (!place_pulse(HAL_LINE_CAM_TRIG, &t, width, may_shift, latest_end, &rec->flags))
        return false;
    note_output_end(t + width);
    rec->timestamp = t;
    /* A strobe at or after this exposure's start belongs to it, not to an earlier one. */
    for (unsigned i = 0; i < g_core.pending_n; i++)
        if (g_core.pending[i].close > t)
            g_core.pending[i].close = t;
    if (g_core.pending_n == CORE_PENDING_MAX)
        emit_pending_head(PROTO_EVT_STROBE_MISSING);
    core_pending_t *p = &g_core.pending[g_core.pending_n++];
    p->rec = *rec;
    p->close = t + g_core.window_ticks + 1u;
    strobe_timer_update();
    return true;
}

/* Pending exposures and a step still waiting for PROJ_VSYNC are reported as they stand when a
 * run is cut (STOP, fault): without STROBE_OK, and not counted as missing strobes. */
static void flush_cut_records(void) {
    while (g_core.pending_n)
        emit_pending_head(0);
    if (g_core.vsync_wait) {
        g_core.vsync_wait = false;
        core_evlog_put(&g_core.vsync_rec);
    }
    core_timer_clear(CORE_T_STROBE);
    core_timer_clear(CORE_T_VSYNC);
}

/* ---- run end ---- */

static void send_done(proto_status_t reason) {
    uint8_t buf[PROTO_SEQ_DONE_SIZE];
    size_t n = 0;
    proto_seq_done_t d = {.reason = (uint16_t)reason,
                          .last_step = g_core.last_step,
                          .loops = g_core.loop,
                          .events = g_core.run_events,
                          .strobe_missing = g_core.run_strobe_missing};
    if (proto_seq_done_encode(&d, buf, sizeof buf, &n) == PROTO_OK)
        core_link_send(PROTO_MSG_SEQ_DONE, g_core.unsolicited_seq++, PROTO_FLAG_UNSOLICITED, buf,
                       n);
}

static void end_run(proto_status_t reason) {
    hal_gpio_all_idle();
    core_timer_clear(CORE_T_STEP);
    core_timer_clear(CORE_T_LINK);
    flush_cut_records();
    g_core.fault = (uint16_t)reason;
    core_state_enter(reason == PROTO_OK ? PROTO_STATE_ARMED : PROTO_STATE_FAULT);
    core_evlog_pump(true);
    send_done(reason);
}

static void maybe_finish(void) {
    if (g_core.state == PROTO_STATE_STOPPING && g_core.pending_n == 0 && !g_core.vsync_wait &&
        !g_core.timer_on[CORE_T_STEP])
        end_run(PROTO_OK);
}

/* ---- stepping ---- */

static void advance(void) {
    g_core.last_step = g_core.cur_step;
    g_core.cur_step++;
    if (g_core.cur_step >= g_core.step_count) {
        g_core.cur_step = 0;
        g_core.loop++;
    }
}

static proto_event_t make_record(const proto_step_t *s, uint16_t flags) {
    proto_event_t rec;
    memset(&rec, 0, sizeof rec);
    rec.loop = g_core.loop;
    rec.step = g_core.cur_step;
    rec.pattern = s->pattern;
    rec.flags = flags | (g_core.cur_step == 0 ? PROTO_EVT_LOOP_START : 0);
    return rec;
}

/* Latches the index of the current step (slave mode, or before the first vsync). */
static void slave_prepare(uint64_t not_before) {
    const proto_step_t *s = &g_core.steps[g_core.cur_step];
    if (!(s->flags & PROTO_STEP_SET_INDEX))
        return;
    uint64_t now = hal_clock_now();
    uint64_t t = not_before;
    if (t < now + g_core.lead)
        t = now + g_core.notice;
    if (t < g_core.latch_free)
        t = g_core.latch_free;
    hal_gpio_write_pattern((uint8_t)s->pattern);
    uint16_t ignored = 0;
    if (!place_pulse(HAL_LINE_PAT_LATCH, &t, g_core.trig_ticks, true, 0, &ignored))
        return;
    g_core.latch_free = t + g_core.trig_ticks;
    note_output_end(g_core.latch_free);
}

static void master_step(void) {
    const proto_step_t *s = &g_core.steps[g_core.cur_step];
    uint64_t now = hal_clock_now();
    uint16_t flags = 0;
    uint64_t t0 = g_core.t_next;
    /* Every pulse of the step starts at or after t0; checking t0 against the lead plus the time
     * the core needs to place them all covers every deadline of the step, not just the first. */
    if (t0 < now + g_core.place) {
        t0 = now + g_core.notice; /* the alarm came late: keep the step's own timing intact */
        flags |= PROTO_EVT_LATE;
    }
    const bool index = (s->flags & PROTO_STEP_SET_INDEX) != 0;
    const bool proj = (s->flags & PROTO_STEP_PROJ_TRIG) != 0;
    const bool cam = (s->flags & PROTO_STEP_CAMERA) != 0;
    const bool wait = (s->flags & PROTO_STEP_WAIT_VSYNC) != 0;
    proto_event_t rec = make_record(s, flags);
    uint64_t period = core_us_to_ticks(s->period_us);
    /* The first pulse of the step may still move, and the rest with it. A later pulse that the
     * core was preempted before placing may move alone (settle is a minimum, so PROJ_TRIG and
     * CAM_TRIG may come later than settle after PAT_LATCH), if it still ends by the next step's
     * alarm, when the next step needs the line again; else OVERRUN. Either way: LATE. */
    bool first = true;
    uint64_t t1 = t0;
    if (index) {
        hal_gpio_write_pattern((uint8_t)s->pattern);
        if (!place_pulse(HAL_LINE_PAT_LATCH, &t0, g_core.trig_ticks, true, 0, &rec.flags))
            return;
        first = false;
        note_output_end(t0 + g_core.trig_ticks);
        t1 = t0 + g_core.settle_ticks;
    }
    if (proj) {
        uint64_t bound = first ? 0 : t0 + period - g_core.notice;
        if (!place_pulse(HAL_LINE_PROJ_TRIG, &t1, g_core.trig_ticks, true, bound, &rec.flags))
            return;
        if (first)
            t0 = t1;
        first = false;
        note_output_end(t1 + g_core.trig_ticks);
    }
    if (cam && wait) {
        g_core.vsync_wait = true;
        g_core.vsync_from = t0;
        rec.timestamp = t0;
        g_core.vsync_rec = rec;
        g_core.vsync_exposure = s->exposure_us;
        /* Give up when the exposure could no longer end before the dead time. */
        g_core.vsync_latest = t0 + period - g_core.dead_ticks - core_us_to_ticks(s->exposure_us);
        core_timer_set(CORE_T_VSYNC, g_core.vsync_latest - g_core.delay_ticks + 1u);
    } else if (cam) {
        uint64_t t_cam = t1;
        if (!expose(t_cam, s->exposure_us, &rec, true, first ? 0 : t0 + period - g_core.notice))
            return;
        if (first)
            t0 = g_core.pending[g_core.pending_n - 1u].rec.timestamp;
    } else {
        rec.timestamp = t0;
        core_evlog_put(&rec);
    }
    g_core.t_next = t0 + period;
    note_output_end(g_core.t_next);
    advance();
    if (last_step_issued())
        core_timer_set(CORE_T_STEP, g_core.t_next); /* the run ends with the last period */
    else
        core_timer_set(CORE_T_STEP, g_core.t_next - g_core.notice);
}

static void slave_vsync(uint64_t tv) {
    if (last_step_issued())
        return;
    if (tv < g_core.busy_until) {
        /* The projector advanced while the previous exposure (or its dead time) ran. */
        g_core.vsync_overrun++;
        core_send_log(PROTO_LOG_WARN, PROTO_ERR_OVERRUN, "PROJ_VSYNC during exposure, step",
                      g_core.cur_step);
        return;
    }
    const proto_step_t *s = &g_core.steps[g_core.cur_step];
    uint64_t now = hal_clock_now();
    proto_event_t rec = make_record(s, PROTO_EVT_VSYNC);
    if (s->flags & PROTO_STEP_CAMERA) {
        uint64_t t = tv + g_core.delay_ticks;
        if (t < now + g_core.notice) {
            t = now + g_core.notice;
            rec.flags |= PROTO_EVT_LATE;
        }
        if (!expose(t, s->exposure_us, &rec, true, 0))
            return;
        t = g_core.pending[g_core.pending_n - 1u].rec.timestamp;
        g_core.busy_until = t + core_us_to_ticks(s->exposure_us) + g_core.dead_ticks;
    } else {
        rec.timestamp = tv;
        core_evlog_put(&rec);
        g_core.busy_until = tv + g_core.dead_ticks;
    }
    advance();
    if (last_step_issued()) {
        core_state_enter(PROTO_STATE_STOPPING);
        core_timer_set(CORE_T_STEP,
                       g_core.end_at > g_core.busy_until ? g_core.end_at : g_core.busy_until);
    } else {
        slave_prepare(g_core.busy_until - g_core.dead_ticks);
        /* The projector must not advance before the next index is latched. */
        if (g_core.latch_free > g_core.busy_until)
            g_core.busy_until = g_core.latch_free;
    }
}

/* ---- entry points ---- */

proto_status_t core_run_start(void) {
    uint64_t now = hal_clock_now();
    g_core.cur_step = 0;
    g_core.last_step = 0;
    g_core.loop = 0;
    g_core.vsync_wait = false;
    g_core.pending_n = 0;
    g_core.run_events = 0;
    g_core.run_strobe_missing = 0;
    g_core.end_at = now;
    g_core.busy_until = 0;
    g_core.latch_free = 0;
    g_core.fault = PROTO_OK;
    g_core.settle_ticks = (uint32_t)core_us_to_ticks(g_core.cfg.settle_us);
    g_core.dead_ticks = (uint32_t)core_us_to_ticks(g_core.cfg.dead_time_us);
    g_core.trig_ticks = (uint32_t)core_us_to_ticks(g_core.cfg.trig_pulse_us);
    g_core.window_ticks = (uint32_t)core_us_to_ticks(g_core.cfg.strobe_window_us);
    g_core.delay_ticks = (uint32_t)core_us_to_ticks(g_core.slave_delay_us);
    core_state_enter(PROTO_STATE_RUNNING);
    g_core.last_rx = now; /* the link-silence clock starts with the run */
    hal_capture_enable(HAL_LINE_CAM_STROBE, true);
    if (g_core.mode == PROTO_MODE_SLAVE) {
        hal_capture_enable(HAL_LINE_PROJ_VSYNC, true);
        slave_prepare(now + g_core.notice);
        g_core.busy_until = g_core.latch_free;
    } else {
        bool vsync = false;
        for (uint16_t i = 0; i < g_core.step_count; i++)
            if (g_core.steps[i].flags & PROTO_STEP_WAIT_VSYNC)
                vsync = true;
        if (vsync)
            hal_capture_enable(HAL_LINE_PROJ_VSYNC, true);
        /* First step one lead (plus the lead of this call) ahead, so it starts exactly. */
        g_core.t_next = now + 2u * (uint64_t)g_core.notice;
        core_timer_set(CORE_T_STEP, g_core.t_next - g_core.notice);
    }
    return PROTO_OK;
}

void core_run_stop(void) {
    if (core_run_active()) {
        hal_gpio_all_idle(); /* at once, before any bookkeeping */
        end_run(PROTO_OK);
    } else if (g_core.state == PROTO_STATE_FAULT) {
        core_state_enter(g_core.store == CORE_STORE_COMMITTED ? PROTO_STATE_ARMED
                                                              : PROTO_STATE_IDLE);
    }
}

void core_run_fault(proto_status_t why, uint16_t detail) {
    hal_gpio_all_idle(); /* at once, before any bookkeeping */
    bool was_active = core_run_active();
    if (was_active) {
        end_run(why);
    } else {
        g_core.fault = (uint16_t)why;
        core_state_enter(PROTO_STATE_FAULT);
    }
    core_send_error(why, detail, 0xFFFFu, 0);
    core_send_log(PROTO_LOG_ERROR, why, "outputs idled:", (uint32_t)why);
}

void core_run_on_timer(core_timer_t t, uint64_t now) {
    if (!core_run_active())
        return;
    if (t == CORE_T_STEP) {
        if (last_step_issued()) {
            core_state_enter(PROTO_STATE_STOPPING);
            maybe_finish();
        } else if (g_core.mode == PROTO_MODE_MASTER) {
            master_step();
        }
    } else if (t == CORE_T_STROBE) {
        while (g_core.pending_n && g_core.pending[0].close <= now)
            emit_pending_head(PROTO_EVT_STROBE_MISSING);
        strobe_timer_update();
        maybe_finish();
    } else if (t == CORE_T_VSYNC) {
        if (g_core.vsync_wait) {
            g_core.vsync_wait = false;
            core_evlog_put(&g_core.vsync_rec);
            core_send_log(PROTO_LOG_WARN, PROTO_ERR_TIMEOUT, "no PROJ_VSYNC for step",
                          g_core.vsync_rec.step);
        }
        maybe_finish();
    }
}

void core_run_on_edge(hal_line_t line, bool asserted, uint64_t tick) {
    if (!core_run_active() || !asserted)
        return;
    if (line == HAL_LINE_CAM_STROBE) {
        /* Exposures whose window closed before this strobe get no credit from it. */
        while (g_core.pending_n && g_core.pending[0].close <= tick)
            emit_pending_head(PROTO_EVT_STROBE_MISSING);
        if (g_core.pending_n && tick >= g_core.pending[0].rec.timestamp) {
            uint64_t d = tick - g_core.pending[0].rec.timestamp;
            g_core.pending[0].rec.strobe_delay = (uint16_t)(d > 0xFFFFu ? 0xFFFFu : d);
            emit_pending_head(PROTO_EVT_STROBE_OK);
        } else {
            g_core.strobe_spurious++;
        }
        strobe_timer_update();
        maybe_finish();
    } else if (line == HAL_LINE_PROJ_VSYNC) {
        if (g_core.mode == PROTO_MODE_SLAVE) {
            slave_vsync(tick);
        } else if (g_core.vsync_wait && tick >= g_core.vsync_from) {
            g_core.vsync_wait = false;
            core_timer_clear(CORE_T_VSYNC);
            uint64_t now = hal_clock_now();
            uint64_t t = tick + g_core.delay_ticks;
            proto_event_t rec = g_core.vsync_rec;
            rec.flags |= PROTO_EVT_VSYNC;
            if (t < now + g_core.notice) {
                t = now + g_core.notice;
                rec.flags |= PROTO_EVT_LATE;
            }
            if (t > g_core.vsync_latest) {
                /* Too late to expose inside this step's period: no exposure, and say so. */
                core_evlog_put(&rec);
                core_send_log(PROTO_LOG_WARN, PROTO_ERR_TIMEOUT, "PROJ_VSYNC too late for step",
                              rec.step);
            } else {
                expose(t, g_core.vsync_exposure, &rec, false, 0);
            }
            maybe_finish();
        }
    }
}
