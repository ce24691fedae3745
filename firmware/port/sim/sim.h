/*
 * Host simulation port: the HAL on a discrete-event engine. Output pulses, the alarm and the
 * simulated peripherals (camera, projector) are events on one time-ordered queue; the clock is
 * either real (monotonic) or virtual (jumps to the next event when the core is idle).
 */
#ifndef FRINGE_SIM_H
#define FRINGE_SIM_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "hal/hal.h"

typedef struct {
    /* clock */
    bool virtual_time;
    uint32_t tick_hz;
    uint32_t lead_ticks;
    /* camera: CAM_TRIG rise -> CAM_STROBE rise latency; drop faults */
    uint32_t cam_latency_us;
    uint32_t drop_every; /* drop every Nth strobe (0 = never) */
    double drop_prob;    /* drop with this probability */
    uint64_t seed;
    /* projector */
    uint32_t vsync_period_us;  /* free-running PROJ_VSYNC (0 = off) */
    uint32_t vsync_latency_us; /* PROJ_TRIG rise -> PROJ_VSYNC rise (0 = no response) */
    uint32_t vsync_width_us;
    /* link faults */
    uint32_t link_delay_us;
    uint32_t corrupt_rx_every;
    uint32_t corrupt_tx_every;
    uint32_t link_bytes_per_s; /* link bandwidth (0 = as fast as the host reads) */
    /* core stall: from stall_at_ms, for stall_ms, core_task() does not run */
    int64_t stall_at_ms;
    uint32_t stall_ms;
    bool watchdog_reset; /* reset cause reported after a simulated watchdog reset */
} sim_options_t;

extern sim_options_t sim_opt;

/* Clock and engine (hal_sim.c). */
void sim_engine_init(FILE *vcd, int bench_fd);
uint64_t sim_now(void);
uint64_t sim_wall_now(void);  /* real time: the wall clock in ticks */
void sim_set_now(uint64_t t); /* virtual time only */
/* Runs every event due at or before now. Returns how many ran. */
unsigned sim_run_due(void);
/* Tick of the earliest pending event; false when there is none. */
bool sim_next_event(uint64_t *tick);
/* Simulated hardware reset: every output idle, queued pulses and alarm gone. */
void sim_hw_reset(void);
void sim_engine_close(void);
uint64_t sim_watchdog_deadline(void);
bool sim_watchdog_started(void);
/* Delivers received bytes to the core, after the configured link delay and corruption. */
void sim_link_rx(const uint8_t *data, size_t len);
/* Transport hooks from main.c. Returns bytes accepted. */
size_t sim_transport_out(const uint8_t *data, size_t len);
extern bool sim_tx_refused;
extern bool sim_reset_pending;
extern bool sim_bootloader_pending;

#endif
