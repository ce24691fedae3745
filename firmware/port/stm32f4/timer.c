/* Timebase, alarm, hardware pulses and input capture on TIM5 and TIM2 (hal_clock.h, hal_timer.h).
 *
 * TIM5 (32-bit) is the timebase; its update interrupt counts wraps into the high word.
 *   CH1 capture CAM_STROBE (PA0), CH2 capture PROJ_VSYNC (PA1), both edges;
 *   CH3 compare output CAM_TRIG (PA2); CH4 compare without pin: the core alarm.
 * TIM2 (32-bit) runs from the same clock and prescaler, started in the same instant:
 *   CH2 compare output PROJ_TRIG (PB3), CH3 compare output PAT_LATCH (PB10).
 * A pulse is two compare matches: "set active on match" at start, then, from the match interrupt,
 * "set inactive on match" at start + width, so both edges are placed by the hardware on the tick.
 * A pulse shorter than the interrupt latency is finished by polling the counter in the interrupt
 * (release within the same tick), and a release the interrupt could not program in time is forced
 * at once and counted in timer_late_releases. */
#include "hal/hal.h"
#include "port/stm32f4/board.h"
#include "port/stm32f4/pins.h"
#include "port/stm32f4/regs.h"
#include "port/stm32f4/timebase.h"

#define OCM_FROZEN 0x0u
#define OCM_SET_ACTIVE 0x1u
#define OCM_SET_INACTIVE 0x2u
#define OCM_FORCE_INACTIVE 0x4u
#define OCM_FORCE_ACTIVE 0x5u
/* Below this many ticks of remaining width the interrupt waits for the release itself. */
#define SPIN_TICKS 8u
/* Compare values further ahead than this are reached in two steps (wrap-safe). */
#define FAR_TICKS 0x80000000u
#define MIN_LEAD_TICKS 20u

typedef enum { P_IDLE = 0, P_FAR, P_ARMED, P_ACTIVE } pulse_state_t;

typedef struct {
    volatile pulse_state_t state;
    uint64_t start;
    uint64_t end;
} pulse_t;

static volatile uint32_t tb_hi;
static pulse_t pulses[HAL_OUTPUT_COUNT];
static volatile bool alarm_armed;
static uint64_t alarm_at;
static volatile bool capture_on[HAL_LINE_COUNT];
volatile uint32_t timer_late_releases;
volatile uint32_t timer_capture_overruns;

uint32_t hal_clock_hz(void) {
    return BOARD_TICK_HZ;
}

static uint64_t now_locked(void) {
    uint32_t lo = TIM_CNT(TIM5_BASE);
    bool uif = (TIM_SR(TIM5_BASE) & TIM_SR_UIF) != 0;
    return timebase_compose(tb_hi, lo, uif);
}

uint64_t hal_clock_now(void) {
    hal_irq_state_t s = hal_critical_enter();
    uint64_t t = now_locked();
    hal_critical_exit(s);
    return t;
}

uint32_t hal_timer_min_lead(void) {
    return MIN_LEAD_TICKS;
}

static void set_ocm(uint32_t tim, unsigned ch, uint32_t mode) {
    volatile uint32_t *ccmr = ch <= 2 ? &TIM_CCMR1(tim) : &TIM_CCMR2(tim);
    unsigned shift = ((ch - 1u) % 2u) * 8u + TIM_CCMR_OCM_SHIFT;
    *ccmr = (*ccmr & ~(0x7u << shift)) | (mode << shift);
}

static volatile uint32_t *ccr(uint32_t tim, unsigned ch) {
    return (volatile uint32_t *)(uintptr_t)(tim + 0x34u + 4u * (ch - 1u));
}

static void irq_enable_ch(uint32_t tim, unsigned ch, bool on) {
    if (on)
        TIM_DIER(tim) |= 1u << ch;
    else
        TIM_DIER(tim) &= ~(1u << ch);
}

static void clear_flag(uint32_t tim, uint32_t flags) {
    TIM_SR(tim) = ~flags; /* rc_w0: writing 1 leaves a flag alone */
}

void timer_init(uint32_t timer_clock_hz) {
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN | RCC_APB1ENR_TIM5EN;
    (void)RCC_APB1ENR;
    uint32_t psc = timer_clock_hz / BOARD_TICK_HZ - 1u;
    const uint32_t tims[2] = {TIM2_BASE, TIM5_BASE};
    for (unsigned k = 0; k < 2; k++) {
        uint32_t t = tims[k];
        TIM_CR1(t) = 0;
        TIM_DIER(t) = 0;
        TIM_PSC(t) = psc;
        TIM_ARR(t) = 0xFFFFFFFFu;
        TIM_CCMR1(t) = 0;
        TIM_CCMR2(t) = 0;
        TIM_CCER(t) = 0;
        TIM_EGR(t) = TIM_EGR_UG; /* load the prescaler, zero both counters */
        TIM_CNT(t) = 0;
        TIM_SR(t) = 0;
    }
    /* Input capture from the channel's own pin, filter 8 samples at f_CK_INT / 1. */
    TIM_CCMR1(TIM5_BASE) = (TIM_CCMR_CCS_TI_SAME | (0x3u << TIM_CCMR_ICF_SHIFT)) |
                           ((TIM_CCMR_CCS_TI_SAME | (0x3u << TIM_CCMR_ICF_SHIFT)) << 8);
    set_ocm(TIM5_BASE, 3, OCM_FORCE_INACTIVE);
    set_ocm(TIM5_BASE, 4, OCM_FROZEN);
    set_ocm(TIM2_BASE, 2, OCM_FORCE_INACTIVE);
    set_ocm(TIM2_BASE, 3, OCM_FORCE_INACTIVE);
    TIM_CCER(TIM5_BASE) = TIM_CCER_CCE(3);
    TIM_CCER(TIM2_BASE) = TIM_CCER_CCE(2) | TIM_CCER_CCE(3);
    TIM_DIER(TIM5_BASE) = TIM_DIER_UIE;
    NVIC_IPR_BYTE(IRQ_TIM5) = BOARD_IRQ_PRIORITY;
    NVIC_IPR_BYTE(IRQ_TIM2) = BOARD_IRQ_PRIORITY;
    NVIC_ISER(IRQ_TIM5 / 32u) = 1u << (IRQ_TIM5 % 32u);
    NVIC_ISER(IRQ_TIM2 / 32u) = 1u << (IRQ_TIM2 % 32u);
    /* Start both in the same instant: consecutive writes with interrupts masked. The two
     * prescalers are then a few bus cycles apart, far below one tick. */
    hal_irq_state_t s = hal_critical_enter();
    TIM_CR1(TIM5_BASE) = TIM_CR1_CEN;
    TIM_CR1(TIM2_BASE) = TIM_CR1_CEN;
    hal_critical_exit(s);
}

/* ---- output polarity (gpio.c keeps the mask) ------------------------------------------------ */

void timer_apply_polarity(int line, bool active_low) {
    const pin_t *p = &board_pins[line];
    if (p->timer == 0 || !hal_line_is_output((hal_line_t)line))
        return;
    if (active_low)
        TIM_CCER(p->timer) |= TIM_CCER_CCP(p->ch);
    else
        TIM_CCER(p->timer) &= ~TIM_CCER_CCP(p->ch);
}

bool timer_force(int line, bool asserted) {
    const pin_t *p = &board_pins[line];
    if (p->timer == 0 || pulses[line].state != P_IDLE)
        return false;
    set_ocm(p->timer, p->ch, asserted ? OCM_FORCE_ACTIVE : OCM_FORCE_INACTIVE);
    return true;
}

bool timer_pulse_active(int line) {
    return pulses[line].state == P_ACTIVE;
}

void timer_all_idle(void) {
    for (unsigned l = HAL_LINE_PAT_LATCH; l < HAL_OUTPUT_COUNT; l++) {
        const pin_t *p = &board_pins[l];
        irq_enable_ch(p->timer, p->ch, false);
        set_ocm(p->timer, p->ch, OCM_FORCE_INACTIVE);
        pulses[l].state = P_IDLE;
    }
    TIM_CCER(TIM5_BASE) &= ~(TIM_CCER_CCE(1) | TIM_CCER_CCE(2));
    irq_enable_ch(TIM5_BASE, 1, false);
    irq_enable_ch(TIM5_BASE, 2, false);
    capture_on[HAL_LINE_PROJ_VSYNC] = false;
    capture_on[HAL_LINE_CAM_STROBE] = false;
}

/* ---- pulses --------------------------------------------------------------------------------- */

hal_status_t hal_pulse_schedule(hal_line_t line, uint64_t start, uint32_t width) {
    if ((unsigned)line >= HAL_OUTPUT_COUNT || board_pins[line].timer == 0 || width == 0)
        return HAL_ERR_ARG;
    const pin_t *p = &board_pins[line];
    pulse_t *pl = &pulses[line];
    hal_status_t st = HAL_OK;
    hal_irq_state_t s = hal_critical_enter();
    uint64_t now = now_locked();
    if (pl->state != P_IDLE) {
        st = HAL_ERR_BUSY;
    } else if (start < now + MIN_LEAD_TICKS) {
        st = HAL_ERR_LATE;
    } else {
        pl->start = start;
        pl->end = start + width;
        clear_flag(p->timer, 1u << p->ch);
        if (start - now >= FAR_TICKS) {
            pl->state = P_FAR;
            set_ocm(p->timer, p->ch, OCM_FORCE_INACTIVE);
            *ccr(p->timer, p->ch) = (uint32_t)(start - FAR_TICKS / 2u);
        } else {
            pl->state = P_ARMED;
            *ccr(p->timer, p->ch) = (uint32_t)start;
            set_ocm(p->timer, p->ch, OCM_SET_ACTIVE);
        }
        irq_enable_ch(p->timer, p->ch, true);
    }
    hal_critical_exit(s);
    return st;
}

static void pulse_match(hal_line_t line) {
    const pin_t *p = &board_pins[line];
    pulse_t *pl = &pulses[line];
    uint64_t now = now_locked();
    switch (pl->state) {
        case P_FAR:
            if (pl->start - now < FAR_TICKS) {
                pl->state = P_ARMED;
                *ccr(p->timer, p->ch) = (uint32_t)pl->start;
                set_ocm(p->timer, p->ch, OCM_SET_ACTIVE);
            }
            break;
        case P_ARMED: {
            /* The hardware has just asserted the line at `start`: program the release. */
            uint32_t end = (uint32_t)pl->end;
            *ccr(p->timer, p->ch) = end;
            set_ocm(p->timer, p->ch, OCM_SET_INACTIVE);
            int32_t left = (int32_t)(end - TIM_CNT(p->timer));
            if (left <= 0) {
                set_ocm(p->timer, p->ch, OCM_FORCE_INACTIVE);
                timer_late_releases++;
                pl->state = P_IDLE;
            } else if ((uint32_t)left <= SPIN_TICKS) {
                while ((int32_t)(end - TIM_CNT(p->timer)) > 0) {
                }
                set_ocm(p->timer, p->ch, OCM_FORCE_INACTIVE);
                pl->state = P_IDLE;
            } else {
                pl->state = P_ACTIVE;
                return;
            }
            irq_enable_ch(p->timer, p->ch, false);
            break;
        }
        case P_ACTIVE:
            set_ocm(p->timer, p->ch, OCM_FORCE_INACTIVE);
            pl->state = P_IDLE;
            irq_enable_ch(p->timer, p->ch, false);
            break;
        default:
            irq_enable_ch(p->timer, p->ch, false);
            break;
    }
}

/* ---- alarm ---------------------------------------------------------------------------------- */

static void alarm_program(uint64_t now) {
    uint64_t target = alarm_at;
    if (target > now && target - now >= FAR_TICKS)
        target = now + FAR_TICKS / 2u;
    TIM_CCR4(TIM5_BASE) = (uint32_t)target;
    clear_flag(TIM5_BASE, 1u << 4);
    irq_enable_ch(TIM5_BASE, 4, true);
    /* A target already reached (or passed while programming) fires through a software event. */
    if ((int32_t)((uint32_t)target - TIM_CNT(TIM5_BASE)) <= 0)
        TIM_EGR(TIM5_BASE) = 1u << 4; /* CC4G */
}

void hal_alarm_set(uint64_t at) {
    hal_irq_state_t s = hal_critical_enter();
    alarm_at = at;
    alarm_armed = true;
    alarm_program(now_locked());
    hal_critical_exit(s);
}

void hal_alarm_cancel(void) {
    hal_irq_state_t s = hal_critical_enter();
    alarm_armed = false;
    irq_enable_ch(TIM5_BASE, 4, false);
    clear_flag(TIM5_BASE, 1u << 4);
    hal_critical_exit(s);
}

/* ---- capture -------------------------------------------------------------------------------- */

hal_status_t hal_capture_enable(hal_line_t line, bool enable) {
    if (line != HAL_LINE_PROJ_VSYNC && line != HAL_LINE_CAM_STROBE)
        return HAL_ERR_ARG;
    unsigned ch = board_pins[line].ch;
    hal_irq_state_t s = hal_critical_enter();
    capture_on[line] = enable;
    uint32_t bits = TIM_CCER_CCE(ch) | TIM_CCER_CCP(ch) | TIM_CCER_CCNP(ch); /* both edges */
    if (enable) {
        (void)*ccr(TIM5_BASE, ch); /* drop a stale capture */
        clear_flag(TIM5_BASE, (1u << ch) | (1u << (ch + 8u)));
        TIM_CCER(TIM5_BASE) |= bits;
        irq_enable_ch(TIM5_BASE, ch, true);
    } else {
        irq_enable_ch(TIM5_BASE, ch, false);
        TIM_CCER(TIM5_BASE) &= ~bits;
    }
    hal_critical_exit(s);
    return HAL_OK;
}

static void capture_event(hal_line_t line, uint64_t now) {
    const pin_t *p = &board_pins[line];
    uint32_t sr = TIM_SR(TIM5_BASE);
    uint32_t cap = *ccr(TIM5_BASE, p->ch); /* reading clears CCxIF */
    if (sr & (1u << (p->ch + 8u))) {
        timer_capture_overruns++;
        clear_flag(TIM5_BASE, 1u << (p->ch + 8u));
    }
    if (!capture_on[line])
        return;
    bool level = (GPIO_IDR(p->port) >> p->pin) & 1u;
    bool asserted = level != ((board_active_low >> line) & 1u);
    board_events_posted = 1;
    core_isr_edge(line, asserted, timebase_extend_past(now, cap));
}

/* ---- interrupts ----------------------------------------------------------------------------- */

void TIM5_IRQHandler(void);
void TIM2_IRQHandler(void);

void TIM5_IRQHandler(void) {
    uint32_t sr = TIM_SR(TIM5_BASE) & TIM_DIER(TIM5_BASE);
    if (sr & TIM_SR_UIF) {
        clear_flag(TIM5_BASE, TIM_SR_UIF);
        tb_hi++;
    }
    uint64_t now = now_locked();
    if (sr & (1u << 1))
        capture_event(HAL_LINE_CAM_STROBE, now);
    if (sr & (1u << 2))
        capture_event(HAL_LINE_PROJ_VSYNC, now);
    if (sr & (1u << 3)) {
        clear_flag(TIM5_BASE, 1u << 3);
        pulse_match(HAL_LINE_CAM_TRIG);
    }
    if (sr & (1u << 4)) {
        clear_flag(TIM5_BASE, 1u << 4);
        if (alarm_armed) {
            if (now >= alarm_at) {
                alarm_armed = false;
                irq_enable_ch(TIM5_BASE, 4, false);
                board_events_posted = 1;
                core_isr_alarm(now);
            } else {
                alarm_program(now);
            }
        }
    }
}

void TIM2_IRQHandler(void) {
    uint32_t sr = TIM_SR(TIM2_BASE) & TIM_DIER(TIM2_BASE);
    if (sr & (1u << 2)) {
        clear_flag(TIM2_BASE, 1u << 2);
        pulse_match(HAL_LINE_PROJ_TRIG);
    }
    if (sr & (1u << 3)) {
        clear_flag(TIM2_BASE, 1u << 3);
        pulse_match(HAL_LINE_PAT_LATCH);
    }
}

void board_idle_poll(void) {
    /* The hardware timers interrupt; nothing to poll. */
}
