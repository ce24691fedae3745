/*
 * Clock: the 64-bit timebase every timestamp of the controller uses.
 * The same counter drives the alarm, the one-pulse outputs and the input captures
 * (hal_timer.h), so a capture tick and a pulse start tick are directly comparable.
 */
#ifndef FRINGE_HAL_CLOCK_H
#define FRINGE_HAL_CLOCK_H

#include "hal/hal.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Ticks per second of the timebase (constant after boot, at least 1 MHz). */
uint32_t hal_clock_hz(void);

/** The current tick count. Monotonic, starts near 0 at boot, never wraps in practice. */
uint64_t hal_clock_now(void);

#ifdef __cplusplus
}
#endif

#endif
