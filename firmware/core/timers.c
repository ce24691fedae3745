/*
 * Time: microseconds <-> core ticks, and the soft timers multiplexed on the single HAL alarm.
 * A leaf of the core: it uses only g_core's clock rate and timer slots and the HAL alarm.
 */
#include "core/core_priv.h"

uint64_t core_us_to_ticks(uint64_t us) {
    return us * g_core.hz / 1000000u;
}

static uint32_t ticks_to_us_ceil(uint64_t ticks) {
    return (uint32_t)((ticks * 1000000u + g_core.hz - 1u) / g_core.hz);
}

uint32_t core_notice_us(void) {
    return ticks_to_us_ceil(g_core.notice);
}

void core_timer_set(core_timer_t t, uint64_t at) {
    g_core.timer_at[t] = at;
    g_core.timer_on[t] = true;
}

void core_timer_clear(core_timer_t t) {
    g_core.timer_on[t] = false;
}

bool core_timer_take_due(uint64_t now, core_timer_t *due) {
    int best = -1;
    for (unsigned i = 0; i < CORE_T_COUNT; i++) {
        if (g_core.timer_on[i] && g_core.timer_at[i] <= now &&
            (best < 0 || g_core.timer_at[i] < g_core.timer_at[best]))
            best = (int)i;
    }
    if (best < 0)
        return false;
    g_core.timer_on[best] = false;
    *due = (core_timer_t)best;
    return true;
}

void core_timer_rearm_alarm(void) {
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
