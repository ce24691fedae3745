/*
 * Critical sections: short regions where no upcall of hal_port.h may run.
 * Used sparingly by the core (queues are lock-free); they nest.
 */
#ifndef FRINGE_HAL_CRITICAL_H
#define FRINGE_HAL_CRITICAL_H

#include "hal/hal.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Opaque saved interrupt state. */
typedef uint32_t hal_irq_state_t;

/** Masks the interrupts that call upcalls; returns the previous state for hal_critical_exit(). */
hal_irq_state_t hal_critical_enter(void);

/** Restores the state returned by the matching hal_critical_enter(). */
void hal_critical_exit(hal_irq_state_t state);

#ifdef __cplusplus
}
#endif

#endif
