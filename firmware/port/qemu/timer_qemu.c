/* Timers of the QEMU build (replaces the board's timer.c). QEMU 7.2's stm32f2xx_timer models the
 * counter (1 GHz of virtual time before the prescaler) but no compare, capture or output
 * hardware, and its update interrupt is not periodic; so here:
 *   - the timebase is TIM5 at 1 MHz, widened to 64 bits by the main loop's frequent reads;
 *   - the alarm is checked by the main loop on every pass (board_idle_poll);
 *   - pulses are kept as time windows (busy / read-back follow them, no pin exists);
 *   - edge capture can be enabled but no edge ever arrives (no GPIO model). */
#include "hal/hal.h"
#include "port/stm32f4/board.h"
#include "port/stm32f4/pins.h"
#include "port/stm32f4/regs.h"
#include "port/stm32f4/timebase.h"

/* The emulated CPU shares the host with other work: its reaction time to an alarm includes the
 * host's scheduling delays, so the core acts 1 ms ahead (the smallest projector-slave delay it
 * then accepts is 1 ms, too). */
#define MIN_LEAD_TICKS 1000u
/* Register reads take QEMU's global lock, which the USART's input path needs for every byte:
 * between polls the idle loop computes without touching a register (a few microseconds). */
#define IDLE_SPIN 2000u

typedef struct {
    bool pending;
    uint64_t start;
    uint64_t end;
} window_t;

static uint64_t tb_state;
static window_t pulses[HAL_OUTPUT_COUNT];
static bool forced[HAL_OUTPUT_COUNT];
static bool alarm_armed;
static uint64_t alarm_at;
static bool capture_on[HAL_LINE_COUNT];
volatile uint32_t timer_late_releases;
volatile uint32_t timer_capture_overruns;

void timer_init(uint32_t timer_clock_hz) {
    RCC_APB1ENR |= RCC_APB1ENR_TIM5EN;
    TIM_CR1(BOARD_TIMEBASE) = 0;
    TIM_PSC(BOARD_TIMEBASE) = timer_clock_hz / BOARD_TICK_HZ - 1u;
    TIM_ARR(BOARD_TIMEBASE) = 0xFFFFFFFFu;
    TIM_EGR(BOARD_TIMEBASE) = TIM_EGR_UG;
    TIM_CNT(BOARD_TIMEBASE) = 0;
    TIM_CR1(BOARD_TIMEBASE) = TIM_CR1_CEN;
    tb_state = 0;
}

uint32_t hal_clock_hz(void) {
    return BOARD_TICK_HZ;
}

uint64_t hal_clock_now(void) {
    hal_irq_state_t s = hal_critical_enter();
    uint64_t t = timebase_track(&tb_state, TIM_CNT(BOARD_TIMEBASE));
    hal_critical_exit(s);
    return t;
}

uint32_t hal_timer_min_lead(void) {
    return MIN_LEAD_TICKS;
}

void hal_alarm_set(uint64_t at) {
    alarm_at = at;
    alarm_armed = true;
}

void hal_alarm_cancel(void) {
    alarm_armed = false;
}

static bool has_pulse_hw(hal_line_t line) {
    return line == HAL_LINE_PAT_LATCH || line == HAL_LINE_PROJ_TRIG || line == HAL_LINE_CAM_TRIG;
}

hal_status_t hal_pulse_schedule(hal_line_t line, uint64_t start, uint32_t width) {
    if ((unsigned)line >= HAL_OUTPUT_COUNT || !has_pulse_hw(line) || width == 0)
        return HAL_ERR_ARG;
    uint64_t now = hal_clock_now();
    window_t *w = &pulses[line];
    if (w->pending && now < w->end)
        return HAL_ERR_BUSY;
    if (start < now + MIN_LEAD_TICKS)
        return HAL_ERR_LATE;
    w->pending = true;
    w->start = start;
    w->end = start + width;
    return HAL_OK;
}

hal_status_t hal_capture_enable(hal_line_t line, bool enable) {
    if (line != HAL_LINE_PROJ_VSYNC && line != HAL_LINE_CAM_STROBE)
        return HAL_ERR_ARG;
    capture_on[line] = enable;
    return HAL_OK;
}

void timer_apply_polarity(int line, bool active_low) {
    (void)line;
    (void)active_low;
}

bool timer_force(int line, bool asserted) {
    if (timer_pulse_active(line))
        return false;
    forced[line] = asserted;
    return true;
}

bool timer_pulse_active(int line) {
    const window_t *w = &pulses[line];
    if (!w->pending)
        return false;
    uint64_t now = hal_clock_now();
    return now >= w->start && now < w->end;
}

void timer_all_idle(void) {
    for (unsigned l = 0; l < HAL_OUTPUT_COUNT; l++) {
        pulses[l].pending = false;
        forced[l] = false;
    }
    capture_on[HAL_LINE_PROJ_VSYNC] = false;
    capture_on[HAL_LINE_CAM_STROBE] = false;
}

void board_idle_poll(void) {
    for (volatile uint32_t spin = 0; spin < IDLE_SPIN; spin++) {
    }
    uint64_t now = hal_clock_now();
    for (unsigned l = 0; l < HAL_OUTPUT_COUNT; l++)
        if (pulses[l].pending && now >= pulses[l].end)
            pulses[l].pending = false;
    if (alarm_armed && now >= alarm_at) {
        alarm_armed = false;
        /* Thread context: mask interrupts so the upcall has the interrupts' single-producer
         * guarantee (hal_port.h). */
        hal_irq_state_t s = hal_critical_enter();
        board_events_posted = 1;
        core_isr_alarm(now);
        hal_critical_exit(s);
    }
}
