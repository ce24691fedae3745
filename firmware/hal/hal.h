/*
 * fringe trigger controller: the hardware abstraction contract.
 *
 * The core (firmware/core/) is hardware independent and talks to the board only through the
 * functions declared in firmware/hal/hal_*.h. Every port (firmware/port/<name>/) implements all of
 * them; the core calls them from its task context (never from an interrupt). In the other
 * direction the port reports what happened by calling the upcalls in hal_port.h (from interrupt
 * or thread context); those only post to lock-free queues, the work runs in core_task().
 *
 * Conventions shared by every HAL header:
 *  - Time is a 64-bit monotonic tick count (hal_clock.h); it never wraps in practice.
 *  - Lines are named by hal_line_t and written/read as LOGICAL levels: true means "asserted".
 *    The port maps logical to electrical levels with the polarity mask set by
 *    hal_gpio_set_polarity() (hal_gpio.h), for outputs and inputs alike.
 *  - Functions that can fail return hal_status_t; HAL_OK is 0.
 */
#ifndef FRINGE_HAL_H
#define FRINGE_HAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Result of a HAL call. */
typedef enum {
    HAL_OK = 0,    /**< done */
    HAL_ERR_BUSY,  /**< the resource is still in use (a pulse on that line is pending) */
    HAL_ERR_LATE,  /**< the requested start time is already in the past (or too close) */
    HAL_ERR_ARG,   /**< an argument is out of range (unknown line, zero width, ...) */
    HAL_ERR_IO,    /**< the peripheral failed (non-volatile write, link) */
    HAL_ERR_EMPTY, /**< nothing stored (non-volatile settings never written) */
} hal_status_t;

/**
 * Every signal line of the controller. Outputs first, then inputs.
 * PAT0..PAT7 form the pattern index bus (PAT0 = least significant bit).
 */
typedef enum {
    HAL_LINE_PAT0 = 0,
    HAL_LINE_PAT1,
    HAL_LINE_PAT2,
    HAL_LINE_PAT3,
    HAL_LINE_PAT4,
    HAL_LINE_PAT5,
    HAL_LINE_PAT6,
    HAL_LINE_PAT7,
    HAL_LINE_PAT_LATCH,  /**< out: DMD controller latches PAT[0..7] */
    HAL_LINE_PROJ_TRIG,  /**< out: advance the projector */
    HAL_LINE_CAM_TRIG,   /**< out: camera exposure; the pulse width is the exposure */
    HAL_LINE_PROJ_VSYNC, /**< in: the projector shows a new pattern */
    HAL_LINE_CAM_STROBE, /**< in: camera exposure active (proof a frame was taken) */
    HAL_LINE_COUNT
} hal_line_t;

/** Number of output lines (HAL_LINE_PAT0 .. HAL_LINE_CAM_TRIG). */
#define HAL_OUTPUT_COUNT 11u
/** Bit mask of line `l` in the polarity masks of hal_gpio.h. */
#define HAL_LINE_BIT(l) (1u << (unsigned)(l))

/** True when `l` is an output line. */
static inline bool hal_line_is_output(hal_line_t l) {
    return (unsigned)l < HAL_OUTPUT_COUNT;
}

/** Short upper-case name of a line ("CAM_TRIG"), for logs and traces; "?" when out of range. */
const char *hal_line_name(hal_line_t line);

#ifdef __cplusplus
}
#endif

#include "hal/hal_clock.h"
#include "hal/hal_timer.h"
#include "hal/hal_gpio.h"
#include "hal/hal_transport.h"
#include "hal/hal_critical.h"
#include "hal/hal_watchdog.h"
#include "hal/hal_system.h"
#include "hal/hal_nv.h"
#include "hal/hal_port.h"

#endif
