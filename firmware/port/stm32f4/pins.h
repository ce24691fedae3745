/* Pin map of the controller (the table in firmware/README.md, "Pin map"). One entry per HAL line:
 * port, pin, and for timer-driven lines the timer channel and alternate function. */
#ifndef FRINGE_STM32F4_PINS_H
#define FRINGE_STM32F4_PINS_H

#include <stdint.h>

#include "hal/hal.h"
#include "port/stm32f4/regs.h"

typedef struct {
    uint32_t port;  /* GPIOx base */
    uint8_t pin;    /* 0..15 */
    uint8_t af;     /* alternate function number, 0 = plain GPIO */
    uint32_t timer; /* TIMx base of a timer-driven line, 0 for plain GPIO */
    uint8_t ch;     /* timer channel 1..4 */
} pin_t;

static const pin_t board_pins[HAL_LINE_COUNT] = {
    [HAL_LINE_PAT0] = {GPIOC_BASE, 0, 0, 0, 0},
    [HAL_LINE_PAT1] = {GPIOC_BASE, 1, 0, 0, 0},
    [HAL_LINE_PAT2] = {GPIOC_BASE, 2, 0, 0, 0},
    [HAL_LINE_PAT3] = {GPIOC_BASE, 3, 0, 0, 0},
    [HAL_LINE_PAT4] = {GPIOC_BASE, 4, 0, 0, 0},
    [HAL_LINE_PAT5] = {GPIOC_BASE, 5, 0, 0, 0},
    [HAL_LINE_PAT6] = {GPIOC_BASE, 6, 0, 0, 0},
    [HAL_LINE_PAT7] = {GPIOC_BASE, 7, 0, 0, 0},
    [HAL_LINE_PAT_LATCH] = {GPIOB_BASE, 10, 1, TIM2_BASE, 3},
    [HAL_LINE_PROJ_TRIG] = {GPIOB_BASE, 3, 1, TIM2_BASE, 2},
    [HAL_LINE_CAM_TRIG] = {GPIOA_BASE, 2, 2, TIM5_BASE, 3},
    [HAL_LINE_PROJ_VSYNC] = {GPIOA_BASE, 1, 2, TIM5_BASE, 2},
    [HAL_LINE_CAM_STROBE] = {GPIOA_BASE, 0, 2, TIM5_BASE, 1},
};

/* PAT[0..7] are PC0..PC7: one BSRR write sets the whole index. */
#define BOARD_PAT_PORT GPIOC_BASE
#define BOARD_PAT_SHIFT 0u

#endif
