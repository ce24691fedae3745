/*
 * Sequence validation: the whole committed sequence against the configuration, before START.
 * The first failing step is reported in `detail` with the status naming the violated limit.
 */
#include "core/core_priv.h"

/* Shortest period step `s` can have: time from its start to the end of its exposure, plus the
 * dead time, in microseconds (64-bit: the sum of 32-bit fields cannot overflow). */
static uint64_t min_period_us(const proto_step_t *s) {
    const proto_config_t *c = &g_core.cfg;
    uint64_t need = c->dead_time_us;
    if (g_core.mode == PROTO_MODE_SLAVE) {
        need += g_core.slave_delay_us;
    } else {
        need += c->settle_us; /* CAM_TRIG never rises before settle after PAT_LATCH */
        if (s->flags & PROTO_STEP_WAIT_VSYNC)
            need += g_core.slave_delay_us;
    }
    if (s->flags & PROTO_STEP_CAMERA)
        need += s->exposure_us;
    /* The PAT_LATCH and PROJ_TRIG pulses end before the next step starts. */
    uint64_t pulses = (uint64_t)c->settle_us + c->trig_pulse_us + c->dead_time_us;
    return need > pulses ? need : pulses;
}

proto_status_t core_seq_validate(uint16_t *detail) {
    const proto_config_t *c = &g_core.cfg;
    *detail = 0;
    /* SEQ_BEGIN took step_count (1..CORE_MAX_STEPS) and the mode, and the payload checks took
     * every step's flags (no reserved bit): only what depends on the configuration is left. */
    /* The delay after PROJ_VSYNC must leave the timer enough notice to place CAM_TRIG exactly. */
    bool any_vsync = g_core.mode == PROTO_MODE_SLAVE;
    for (uint16_t i = 0; i < g_core.step_count; i++)
        if (g_core.steps[i].flags & PROTO_STEP_WAIT_VSYNC)
            any_vsync = true;
    if (any_vsync && core_us_to_ticks(g_core.slave_delay_us) < g_core.lead) {
        *detail = 8; /* slave_delay_us in SEQ_BEGIN */
        return PROTO_ERR_FIELD;
    }
    /* Master mode programs the next step's pulses `notice` ticks ahead, while the dead time
     * runs: the dead time must cover that notice (detail: the dead_time_us field offset). */
    if (g_core.mode == PROTO_MODE_MASTER && core_us_to_ticks(c->dead_time_us) < g_core.notice) {
        *detail = PROTO_CONFIG_OFF_dead_time_us;
        return PROTO_ERR_CONFIG;
    }
    for (uint16_t i = 0; i < g_core.step_count; i++) {
        const proto_step_t *s = &g_core.steps[i];
        *detail = i;
        if (s->flags == 0)
            return PROTO_ERR_STEP_FLAGS; /* a step that does nothing is a mistake */
        if (g_core.mode == PROTO_MODE_SLAVE &&
            (s->flags & (PROTO_STEP_PROJ_TRIG | PROTO_STEP_WAIT_VSYNC)))
            return PROTO_ERR_STEP_FLAGS; /* the projector runs itself; every step waits */
        if ((s->flags & PROTO_STEP_WAIT_VSYNC) && !(s->flags & PROTO_STEP_CAMERA))
            return PROTO_ERR_STEP_FLAGS; /* waiting only delays an exposure */
        if ((s->flags & PROTO_STEP_CAMERA) &&
            (s->exposure_us < c->min_exposure_us || s->exposure_us > c->max_exposure_us))
            return PROTO_ERR_EXPOSURE;
        if (s->pattern >= c->pattern_count)
            return PROTO_ERR_PATTERN;
        uint64_t period_ticks = core_us_to_ticks(s->period_us);
        if (s->period_us < min_period_us(s) || period_ticks < g_core.notice ||
            period_ticks > 0xFFFFFFFFu)
            return PROTO_ERR_PERIOD;
    }
    *detail = 0;
    return PROTO_OK;
}
