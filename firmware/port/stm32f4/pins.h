/* Pin map of the controller (the table in firmware/README.md, "Pin map"), the one place that
 * says which line is on which pin, timer and channel. One entry per HAL line: port, pin, and
 * for timer-driven lines the alternate function, timer and channel (outputs: compare outputs
 * that place pulses; inputs: captures). gpio.c, timer.c and their interrupt handlers take every
 * line's pin, timer and channel from here. */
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

/* The timers the lines use, with their interrupts. The first is the timebase: a 32-bit count of
 * ticks whose update interrupt counts wraps; every timer here runs from the same clock and
 * prescaler and starts in the same instant, so all count the same ticks. A capture's tick is
 * widened with the timebase's high word. */
typedef struct {
    uint32_t base;
    uint8_t irq;
} board_timer_t;
static const board_timer_t board_timers[] = {{TIM5_BASE, IRQ_TIM5}, {TIM2_BASE, IRQ_TIM2}};
#define BOARD_TIMER_COUNT (sizeof board_timers / sizeof board_timers[0])
#define BOARD_TIMEBASE TIM5_BASE
/* The core's alarm: a compare channel without a pin. */
#define BOARD_ALARM_TIMER TIM5_BASE
#define BOARD_ALARM_CH 4u

/* The links' pins (no HAL line): USART1 TX / RX on PB6 / PB7 (AF7), USB DM / DP on PA11 / PA12
 * (AF10). */
#define BOARD_USART_PORT GPIOB_BASE
#define BOARD_USART_TX_PIN 6u
#define BOARD_USART_RX_PIN 7u
#define BOARD_USART_AF 7u
#define BOARD_USB_PORT GPIOA_BASE
#define BOARD_USB_DM_PIN 11u
#define BOARD_USB_DP_PIN 12u
#define BOARD_USB_AF 10u

/* PAT[0..7] are PC0..PC7: one BSRR write sets the whole index. */
#define BOARD_PAT_PORT GPIOC_BASE
#define BOARD_PAT_SHIFT 0u

#endif
