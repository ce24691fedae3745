/*
 * Watchdog: resets the controller when core_task() stops running.
 * After such a reset, hal_system_reset_cause() reports HAL_RESET_WATCHDOG and the core reports
 * it to the host; all outputs start idle as after every reset.
 */
#ifndef FRINGE_HAL_WATCHDOG_H
#define FRINGE_HAL_WATCHDOG_H

#include "hal/hal.h"

#ifdef __cplusplus
extern "C" {
#endif

/**
 * Starts the watchdog with a timeout of about `timeout_ms` milliseconds (the port rounds to
 * what the hardware offers, never below `timeout_ms`). Once started it cannot be stopped.
 */
void hal_watchdog_start(uint32_t timeout_ms);

/**
 * Restarts the watchdog countdown. The core calls this from core_task(); the port's main loop
 * must therefore run core_task() periodically even when idle (wake from sleep at least every
 * 50 ms, e.g. with a SysTick interrupt).
 */
void hal_watchdog_kick(void);

#ifdef __cplusplus
}
#endif

#endif
