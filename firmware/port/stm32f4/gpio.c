/* GPIO of the pin map (pins.h): pattern bus, direct writes, polarity, safe idle (hal_gpio.h).
 * Outputs are push-pull; plain GPIO outputs are written through BSRR (one write = atomic), the
 * timer-driven outputs through their compare channel's forced modes. Inputs have pull-downs. */
#include "hal/hal.h"
#include "port/stm32f4/board.h"
#include "port/stm32f4/pins.h"
#include "port/stm32f4/regs.h"

volatile uint32_t board_active_low;
/* Logical level last written to each plain output (read-back where the pins cannot be read). */
static volatile uint32_t out_shadow;

static void pin_mode(const pin_t *p, uint32_t mode, uint32_t pull) {
    uint32_t b = p->port;
    unsigned s2 = 2u * p->pin;
    GPIO_MODER(b) = (GPIO_MODER(b) & ~(0x3u << s2)) | (mode << s2);
    GPIO_PUPDR(b) = (GPIO_PUPDR(b) & ~(0x3u << s2)) | (pull << s2);
    GPIO_OSPEEDR(b) = (GPIO_OSPEEDR(b) & ~(0x3u << s2)) | (GPIO_SPEED_HIGH << s2);
    GPIO_OTYPER(b) &= ~(1u << p->pin);
    if (mode == GPIO_MODE_AF) {
        volatile uint32_t *afr = p->pin < 8 ? &GPIO_AFRL(b) : &GPIO_AFRH(b);
        unsigned s4 = 4u * (p->pin % 8u);
        *afr = (*afr & ~(0xFu << s4)) | ((uint32_t)p->af << s4);
    }
}

static bool active_low(unsigned line) {
    return (board_active_low >> line) & 1u;
}

static void plain_write(unsigned line, bool asserted) {
    const pin_t *p = &board_pins[line];
    bool high = asserted != active_low(line);
    GPIO_BSRR(p->port) = high ? (1u << p->pin) : (1u << (p->pin + 16u));
    if (asserted)
        out_shadow |= 1u << line;
    else
        out_shadow &= ~(1u << line);
}

bool gpio_idle_level(unsigned line) {
    return active_low(line); /* released = deasserted */
}

void gpio_init(void) {
    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOAEN | RCC_AHB1ENR_GPIOBEN | RCC_AHB1ENR_GPIOCEN;
    (void)RCC_AHB1ENR;
    board_active_low = 0;
    for (unsigned l = 0; l < HAL_LINE_COUNT; l++) {
        const pin_t *p = &board_pins[l];
        if (!hal_line_is_output((hal_line_t)l)) {
            pin_mode(p, GPIO_MODE_AF, GPIO_PULL_DOWN); /* timer input capture */
        } else if (p->timer != 0) {
            timer_force((int)l, false);
            pin_mode(p, GPIO_MODE_AF, GPIO_PULL_NONE);
        } else {
            plain_write(l, false); /* level first, then drive */
            pin_mode(p, GPIO_MODE_OUTPUT, GPIO_PULL_NONE);
        }
    }
}

void hal_gpio_set_polarity(uint32_t active_low_mask) {
    hal_irq_state_t s = hal_critical_enter();
    board_active_low = active_low_mask & ((1u << HAL_LINE_COUNT) - 1u);
    for (unsigned l = 0; l < HAL_OUTPUT_COUNT; l++) {
        const pin_t *p = &board_pins[l];
        if (p->timer != 0)
            timer_apply_polarity((int)l, active_low(l));
        else
            plain_write(l, (out_shadow >> l) & 1u); /* keep the logical level */
    }
    hal_critical_exit(s);
}

void hal_gpio_write_pattern(uint8_t index) {
    uint32_t lowmask = (board_active_low >> HAL_LINE_PAT0) & 0xFFu;
    uint32_t high = ((uint32_t)index ^ lowmask) & 0xFFu;
    uint32_t low = ~high & 0xFFu;
    GPIO_BSRR(BOARD_PAT_PORT) = (high << BOARD_PAT_SHIFT) | (low << (BOARD_PAT_SHIFT + 16u));
    hal_irq_state_t s = hal_critical_enter();
    out_shadow = (out_shadow & ~0xFFu) | index;
    hal_critical_exit(s);
}

void hal_gpio_write(hal_line_t line, bool asserted) {
    if (!hal_line_is_output(line))
        return;
    const pin_t *p = &board_pins[line];
    hal_irq_state_t s = hal_critical_enter();
    if (p->timer == 0) {
        plain_write(line, asserted);
    } else if (timer_force((int)line, asserted)) {
        if (asserted)
            out_shadow |= 1u << line;
        else
            out_shadow &= ~(1u << line);
    }
    hal_critical_exit(s);
}

bool hal_gpio_read(hal_line_t line) {
    if ((unsigned)line >= HAL_LINE_COUNT)
        return false;
    if (hal_line_is_output(line)) {
        if (board_pins[line].timer != 0 && timer_pulse_active((int)line))
            return true;
        return (out_shadow >> line) & 1u;
    }
    const pin_t *p = &board_pins[line];
    bool high = (GPIO_IDR(p->port) >> p->pin) & 1u;
    return high != active_low(line);
}

void hal_gpio_all_idle(void) {
    timer_all_idle();
    for (unsigned l = 0; l < HAL_OUTPUT_COUNT; l++) {
        if (board_pins[l].timer == 0)
            plain_write(l, false);
    }
    out_shadow = 0;
}
