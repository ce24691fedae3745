/*
 * The other direction: what a port calls in the core.
 *
 * Boot and main loop (thread context):
 *     core_init();                 // after clocks, timers, GPIO and transport are set up
 *     for (;;) {
 *         if (!core_task())        // runs every pending event; false when nothing is left
 *             wait_for_interrupt();
 *     }
 *
 * Upcalls (interrupt or thread context; they only post to lock-free single-producer queues
 * and return at once). There are two queues, each with one producer: core_isr_rx() feeds the
 * byte queue, and may be called from its own priority level (the USB or USART interrupt);
 * core_isr_alarm(), core_isr_edge(), core_isr_tx_ready() and core_isr_link_down() feed the
 * event queue and must all come from one priority level (or from thread context with that
 * level masked). A full queue is counted and reported by the core, never blocks.
 */
#ifndef FRINGE_HAL_PORT_H
#define FRINGE_HAL_PORT_H

#include "hal/hal.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Starts (or restarts) the core: all outputs idle, configuration loaded from hal_nv. */
void core_init(void);

/**
 * Runs every pending event and returns whether there may be more work right away (true) or
 * the core waits for an upcall (false). Kicks the watchdog.
 */
bool core_task(void);

/** The alarm armed with hal_alarm_set() fired; `now` is the tick it fired at. */
void core_isr_alarm(uint64_t now);

/** An edge on an input line: `asserted` is the new logical level, `tick` the capture time. */
void core_isr_edge(hal_line_t line, bool asserted, uint64_t tick);

/** Bytes received from the host, in order. */
void core_isr_rx(const uint8_t *data, size_t len);

/** The transport can accept bytes again after having refused some. */
void core_isr_tx_ready(void);

/** The host link closed (cable, socket). The core treats it like link silence. */
void core_isr_link_down(void);

/**
 * True while host-link silence can end a run (a run is active and link_timeout_ms is not 0).
 * A port whose clock is not the wall clock (the virtual-time sim) keeps its clock from running
 * ahead of the host while this holds, so that host slack is not mistaken for silence.
 */
bool core_link_watch_armed(void);

#ifdef __cplusplus
}
#endif

#endif
