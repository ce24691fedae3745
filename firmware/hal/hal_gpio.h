/*
 * GPIO: the pattern index bus, direct output writes, polarity, and the safe idle state.
 */
#ifndef FRINGE_HAL_GPIO_H
#define FRINGE_HAL_GPIO_H

#include "hal/hal.h"

#ifdef __cplusplus
extern "C" {
#endif

/**
 * Sets the electrical polarity of every line: bit HAL_LINE_BIT(l) set means line `l` is
 * active-low (asserted = electrical low). Applies to outputs (writes and pulses) and inputs
 * (reported edge levels). Outputs keep their logical level across the change.
 * Called by the core at boot and on configuration changes while no sequence runs.
 */
void hal_gpio_set_polarity(uint32_t active_low_mask);

/**
 * Writes the pattern index bus PAT[0..7] in one operation (bit i -> PAT i, 1 = asserted),
 * so that no intermediate index is ever visible on the bus.
 */
void hal_gpio_write_pattern(uint8_t index);

/**
 * Writes one output line immediately (true = asserted). Ignored for input lines.
 * A pulse pending on that line is not affected.
 */
void hal_gpio_write(hal_line_t line, bool asserted);

/** Reads the logical level of any line (an output reads back what it drives). */
bool hal_gpio_read(hal_line_t line);

/**
 * Safe state, at once: cancels every pending pulse, releases every output line (PAT bus = 0,
 * PAT_LATCH, PROJ_TRIG, CAM_TRIG deasserted) and disables both input captures.
 * Must be callable at any time, including from a fault path; never fails.
 */
void hal_gpio_all_idle(void);

#ifdef __cplusplus
}
#endif

#endif
