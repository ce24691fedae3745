/*
 * Sequences shared by the conformance client (which runs them) and the VCD checker (which
 * verifies the trace against them): one definition, so the two cannot drift apart.
 */
#ifndef FRINGE_FW_SCENARIOS_H
#define FRINGE_FW_SCENARIOS_H

#include <stdint.h>

/* Configuration of the timing scenarios (microseconds; the sim's tick is 1 us). */
#define TS_SETTLE_US 20u
#define TS_DEAD_US 10u
#define TS_TRIG_US 2u
#define TS_WINDOW_US 40u
#define TS_MASTER_STEPS 64u
#define TS_MASTER_LOOPS 3u
#define TS_SLAVE_STEPS 16u
#define TS_SLAVE_LOOPS 4u
#define TS_SLAVE_DELAY_US 40u
#define TS_SLAVE_VSYNC_PERIOD_US 500u /* the sim's --vsync-period-us for the slave scenario */

typedef struct {
    uint16_t pattern;
    uint32_t exposure_us;
    uint32_t period_us;
} ts_step_t;

/* Master scenario step i: varied exposures and periods, every period as short as allowed plus
 * a varying margin (0..49 us). */
static inline ts_step_t ts_master_step(unsigned i) {
    ts_step_t s;
    s.pattern = (uint16_t)((i * 37u) % 256u);
    s.exposure_us = 10u + (i * 13u) % 90u;
    s.period_us = TS_SETTLE_US + s.exposure_us + TS_DEAD_US + (i * 7u) % 50u;
    return s;
}

/* Slave scenario step i: the projector's own period; exposures that fit after the delay. */
static inline ts_step_t ts_slave_step(unsigned i) {
    ts_step_t s;
    s.pattern = (uint16_t)((i * 5u + 1u) % 256u);
    s.exposure_us = 50u + (i * 11u) % 200u;
    s.period_us = TS_SLAVE_VSYNC_PERIOD_US;
    return s;
}

#endif
