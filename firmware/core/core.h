/*
 * The trigger-controller core: limits and identity that ports and tests may read.
 * Entry points for ports are in hal/hal_port.h.
 */
#ifndef FRINGE_CORE_H
#define FRINGE_CORE_H

#include <stdint.h>

/** Most steps a sequence may hold. */
#define CORE_MAX_STEPS 4096u
/** Firmware version reported in INFO. */
#define CORE_FW_MAJOR 1u
#define CORE_FW_MINOR 0u
#define CORE_FW_PATCH 0u
/** Watchdog timeout the core starts (ms); ports wake core_task() well within it. */
#define CORE_WATCHDOG_MS 500u
/** Event records are batched and sent at the latest this long after they were produced. */
#define CORE_FLUSH_US 2000u

#endif
