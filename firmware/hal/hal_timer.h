/*
 * Timers: one alarm (compare) for the core's schedule, hardware one-pulse outputs for the
 * output lines, and input capture for PROJ_VSYNC and CAM_STROBE.
 *
 * All timing comes from the timer hardware: a pulse scheduled for [start, start + width) is
 * asserted at exactly `start` and released at exactly `start + width` ticks of hal_clock_now(),
 * whatever the interrupt latency. The core schedules with at least hal_timer_min_lead() ticks
 * of notice.
 */
#ifndef FRINGE_HAL_TIMER_H
#define FRINGE_HAL_TIMER_H

#include "hal/hal.h"

#ifdef __cplusplus
extern "C" {
#endif

/**
 * Smallest notice, in ticks, between the call and the start of a pulse (or an alarm) that the
 * port can honour exactly: covers programming the compare registers and the core's own
 * worst-case reaction time to an alarm. Constant after boot.
 */
uint32_t hal_timer_min_lead(void);

/**
 * Arms the single core alarm for absolute tick `at` (replacing any alarm armed before).
 * When the counter reaches `at` the port calls core_isr_alarm(now) (hal_port.h) once.
 * An `at` already in the past fires as soon as possible. Never fails.
 */
void hal_alarm_set(uint64_t at);

/** Disarms the alarm; no core_isr_alarm() follows for the alarm armed before. */
void hal_alarm_cancel(void);

/**
 * Schedules one hardware pulse on output `line`: asserted at tick `start`, released at
 * `start + width`. One pending or running pulse per line.
 * Returns HAL_OK; HAL_ERR_ARG for an input line, a pattern bus line or width 0;
 * HAL_ERR_BUSY when a pulse on that line has not ended yet; HAL_ERR_LATE when
 * `start < hal_clock_now() + hal_timer_min_lead()` (nothing is scheduled then).
 * Lines with pulse hardware: HAL_LINE_PAT_LATCH, HAL_LINE_PROJ_TRIG, HAL_LINE_CAM_TRIG.
 */
hal_status_t hal_pulse_schedule(hal_line_t line, uint64_t start, uint32_t width);

/**
 * Enables (true) or disables edge capture on input `line` (HAL_LINE_PROJ_VSYNC or
 * HAL_LINE_CAM_STROBE). While enabled, each edge in either direction is reported with its
 * hardware capture tick through core_isr_edge() (hal_port.h).
 * Returns HAL_OK, or HAL_ERR_ARG for a line that is not an input.
 */
hal_status_t hal_capture_enable(hal_line_t line, bool enable);

#ifdef __cplusplus
}
#endif

#endif
