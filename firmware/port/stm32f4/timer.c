/* Timebase, alarm, hardware pulses and input capture (hal_clock.h, hal_timer.h) on the timers
 * and channels of the pin map (pins.h: board_pins, board_timers, BOARD_TIMEBASE, BOARD_ALARM_*).
 * On this board: TIM5 (32-bit) is the timebase, its update interrupt counts wraps into the high
 * word; CH1 / CH2 capture CAM_STROBE / PROJ_VSYNC (both edges), CH3 is CAM_TRIG, CH4 (no pin)
 * the core alarm; TIM2 (32-bit, same clock and prescaler, started in the same instant) has
 * PROJ_TRIG on CH2 and PAT_LATCH on CH3.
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

#define OCM_FROZEN TIM_CCMR_OCM_FROZEN
#define OCM_SET_ACTIVE TIM_CCMR_OCM_SET_ACTIVE
#define OCM_SET_INACTIVE TIM_CCMR_OCM_SET_INACTIVE
#define OCM_FORCE_INACTIVE TIM_CCMR_OCM_FORCE_INACTIVE
#define OCM_FORCE_ACTIVE TIM_CCMR_OCM_FORCE_ACTIVE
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
    uint32_t lo = TIM_CNT(BOARD_TIMEBASE);
    bool uif = (TIM_SR(BOARD_TIMEBASE) & TIM_SR_UIF) != 0;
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

static volatile uint32_t *ccmr(uint32_t tim, unsigned ch) {
    return ch <= 2 ? &TIM_CCMR1(tim) : &TIM_CCMR2(tim);
}

static void set_ocm(uint32_t tim, unsigned ch, uint32_t mode) {
    unsigned shift = TIM_CCMR_CH_SHIFT(ch) + TIM_CCMR_OCM_SHIFT;
    *ccmr(tim, ch) = (*ccmr(tim, ch) & ~(TIM_CCMR_OCM_MASK << shift)) | (mode << shift);
}

/* Input capture from the channel's own pin, filter 8 samples at f_CK_INT / 1. */
static void set_capture_input(uint32_t tim, unsigned ch) {
    uint32_t cfg = TIM_CCMR_CCS_TI_SAME | (TIM_CCMR_ICF_CK_INT_N8 << TIM_CCMR_ICF_SHIFT);
    *ccmr(tim, ch) =
        (*ccmr(tim, ch) & ~(0xFFu << TIM_CCMR_CH_SHIFT(ch))) | (cfg << TIM_CCMR_CH_SHIFT(ch));
}

static void irq_enable_ch(uint32_t tim, unsigned ch, bool on) {
    if (on)
        TIM_DIER(tim) |= TIM_DIER_CCIE(ch);
    else
        TIM_DIER(tim) &= ~TIM_DIER_CCIE(ch);
}

static void clear_flag(uint32_t tim, uint32_t flags) {
    TIM_SR(tim) = ~flags; /* rc_w0: writing 1 leaves a flag alone */
}

static void map_channels(void);

void timer_init(uint32_t timer_clock_hz) {
    map_channels();
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN | RCC_APB1ENR_TIM5EN;
    (void)RCC_APB1ENR;
    uint32_t psc = timer_clock_hz / BOARD_TICK_HZ - 1u;
    for (unsigned k = 0; k < BOARD_TIMER_COUNT; k++) {
        uint32_t t = board_timers[k].base;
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
    /* Inputs capture, outputs start forced inactive with their compare output enabled. */
    for (unsigned l = 0; l < HAL_LINE_COUNT; l++) {
        const pin_t *p = &board_pins[l];
        if (p->timer == 0)
            continue;
        if (hal_line_is_output((hal_line_t)l)) {
            set_ocm(p->timer, p->ch, OCM_FORCE_INACTIVE);
            TIM_CCER(p->timer) |= TIM_CCER_CCE(p->ch);
        } else {
            set_capture_input(p->timer, p->ch);
        }
    }
    set_ocm(BOARD_ALARM_TIMER, BOARD_ALARM_CH, OCM_FROZEN);
    TIM_DIER(BOARD_TIMEBASE) = TIM_DIER_UIE;
    for (unsigned k = 0; k < BOARD_TIMER_COUNT; k++)
        NVIC_IPR_BYTE(board_timers[k].irq) = BOARD_IRQ_PRIORITY;
    for (unsigned k = 0; k < BOARD_TIMER_COUNT; k++)
        NVIC_ISER(board_timers[k].irq / 32u) = 1u << (board_timers[k].irq % 32u);
    /* Start all in the same instant: consecutive writes with interrupts masked. The
     * prescalers are then a few bus cycles apart, far below one tick. */
    hal_irq_state_t s = hal_critical_enter();
    for (unsigned k = 0; k < BOARD_TIMER_COUNT; k++)
        TIM_CR1(board_timers[k].base) = TIM_CR1_CEN;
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
    for (unsigned l = 0; l < HAL_OUTPUT_COUNT; l++) {
        const pin_t *p = &board_pins[l];
        if (p->timer == 0)
            continue; /* plain GPIO: gpio.c idles it */
        irq_enable_ch(p->timer, p->ch, false);
        set_ocm(p->timer, p->ch, OCM_FORCE_INACTIVE);
        pulses[l].state = P_IDLE;
    }
    for (unsigned l = HAL_OUTPUT_COUNT; l < HAL_LINE_COUNT; l++) {
        const pin_t *p = &board_pins[l];
        if (p->timer == 0)
            continue;
        TIM_CCER(p->timer) &= ~TIM_CCER_CCE(p->ch);
        irq_enable_ch(p->timer, p->ch, false);
        capture_on[l] = false;
    }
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
        clear_flag(p->timer, TIM_SR_CCIF(p->ch));
        if (start - now >= FAR_TICKS) {
            pl->state = P_FAR;
            set_ocm(p->timer, p->ch, OCM_FORCE_INACTIVE);
            TIM_CCR(p->timer, p->ch) = (uint32_t)(start - FAR_TICKS / 2u);
        } else {
            pl->state = P_ARMED;
            TIM_CCR(p->timer, p->ch) = (uint32_t)start;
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
                TIM_CCR(p->timer, p->ch) = (uint32_t)pl->start;
                set_ocm(p->timer, p->ch, OCM_SET_ACTIVE);
            }
            break;
        case P_ARMED: {
            /* The hardware has just asserted the line at `start`: program the release. */
            uint32_t end = (uint32_t)pl->end;
            TIM_CCR(p->timer, p->ch) = end;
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
    TIM_CCR(BOARD_ALARM_TIMER, BOARD_ALARM_CH) = (uint32_t)target;
    clear_flag(BOARD_ALARM_TIMER, TIM_SR_CCIF(BOARD_ALARM_CH));
    irq_enable_ch(BOARD_ALARM_TIMER, BOARD_ALARM_CH, true);
    /* A target already reached (or passed while programming) fires through a software event. */
    if ((int32_t)((uint32_t)target - TIM_CNT(BOARD_ALARM_TIMER)) <= 0)
        TIM_EGR(BOARD_ALARM_TIMER) = TIM_EGR_CCG(BOARD_ALARM_CH);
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
    irq_enable_ch(BOARD_ALARM_TIMER, BOARD_ALARM_CH, false);
    clear_flag(BOARD_ALARM_TIMER, TIM_SR_CCIF(BOARD_ALARM_CH));
    hal_critical_exit(s);
}

/* ---- capture -------------------------------------------------------------------------------- */

hal_status_t hal_capture_enable(hal_line_t line, bool enable) {
    if ((unsigned)line >= HAL_LINE_COUNT || hal_line_is_output(line) || board_pins[line].timer == 0)
        return HAL_ERR_ARG;
    const uint32_t tim = board_pins[line].timer;
    const unsigned ch = board_pins[line].ch;
    hal_irq_state_t s = hal_critical_enter();
    capture_on[line] = enable;
    uint32_t bits = TIM_CCER_CCE(ch) | TIM_CCER_CCP(ch) | TIM_CCER_CCNP(ch); /* both edges */
    if (enable) {
        (void)TIM_CCR(tim, ch); /* drop a stale capture */
        clear_flag(tim, TIM_SR_CCIF(ch) | TIM_SR_CCOF(ch));
        TIM_CCER(tim) |= bits;
        irq_enable_ch(tim, ch, true);
    } else {
        irq_enable_ch(tim, ch, false);
        TIM_CCER(tim) &= ~bits;
    }
    hal_critical_exit(s);
    return HAL_OK;
}

static void capture_event(hal_line_t line, uint64_t now) {
    const pin_t *p = &board_pins[line];
    uint32_t sr = TIM_SR(p->timer);
    uint32_t cap = TIM_CCR(p->timer, p->ch); /* reading clears CCxIF */
    if (sr & TIM_SR_CCOF(p->ch)) {
        timer_capture_overruns++;
        clear_flag(p->timer, TIM_SR_CCOF(p->ch));
    }
    if (!capture_on[line])
        return;
    bool level = (GPIO_IDR(p->port) >> p->pin) & 1u;
    bool asserted = level != ((board_active_low >> line) & 1u);
    board_events_posted = 1;
    core_isr_edge(line, asserted, timebase_extend_past(now, cap));
}

/* ---- interrupts ----------------------------------------------------------------------------- */

/* The line on each timer's channel (pins.h), -1 where none; filled by timer_init(). */
static int8_t channel_line[BOARD_TIMER_COUNT][5];

static void map_channels(void) {
    for (unsigned k = 0; k < BOARD_TIMER_COUNT; k++)
        for (unsigned ch = 0; ch < 5; ch++)
            channel_line[k][ch] = -1;
    for (unsigned l = 0; l < HAL_LINE_COUNT; l++)
        for (unsigned k = 0; k < BOARD_TIMER_COUNT; k++)
            if (board_pins[l].timer == board_timers[k].base)
                channel_line[k][board_pins[l].ch] = (int8_t)l;
}

static void alarm_event(uint64_t now) {
    if (!alarm_armed)
        return;
    if (now >= alarm_at) {
        alarm_armed = false;
        irq_enable_ch(BOARD_ALARM_TIMER, BOARD_ALARM_CH, false);
        board_events_posted = 1;
        core_isr_alarm(now);
    } else {
        alarm_program(now);
    }
}

/* One timer's interrupt: the timebase's wrap first, then channels 1..4 in order: a capture, a
 * pulse's compare match, or the alarm. */
static void timer_irq(uint32_t tim) {
    unsigned k = 0;
    while (k + 1u < BOARD_TIMER_COUNT && board_timers[k].base != tim)
        k++;
    uint32_t sr = TIM_SR(tim) & TIM_DIER(tim);
    if (tim == BOARD_TIMEBASE && (sr & TIM_SR_UIF)) {
        clear_flag(tim, TIM_SR_UIF);
        tb_hi++;
    }
    uint64_t now = now_locked();
    for (unsigned ch = 1; ch <= 4; ch++) {
        if (!(sr & TIM_SR_CCIF(ch)))
            continue;
        int line = channel_line[k][ch];
        if (tim == BOARD_ALARM_TIMER && ch == BOARD_ALARM_CH) {
            clear_flag(tim, TIM_SR_CCIF(ch));
            alarm_event(now);
        } else if (line >= 0 && !hal_line_is_output((hal_line_t)line)) {
            capture_event((hal_line_t)line, now); /* reading the capture clears the flag */
        } else if (line >= 0) {
            clear_flag(tim, TIM_SR_CCIF(ch));
            pulse_match((hal_line_t)line);
        }
    }
}

void TIM5_IRQHandler(void);
void TIM2_IRQHandler(void);

void TIM5_IRQHandler(void) {
    timer_irq(TIM5_BASE);
}

void TIM2_IRQHandler(void) {
    timer_irq(TIM2_BASE);
}

void board_idle_poll(void) {
    /* The hardware timers interrupt; nothing to poll. */
}
