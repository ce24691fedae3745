/* The board's timer driver (timer.c) on a fake register file: what timer_init() programs, how
 * pulses, captures and the alarm use the channels of the pin map (pins.h), and what the
 * interrupt handlers dispatch. FRINGE_TIMER_TRACE=1 prints every register after each step (to
 * compare two versions of the driver). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "hal/hal.h"
#include "port/stm32f4/board.h"
#include "port/stm32f4/pins.h"
#include "port/stm32f4/regs.h"

/* ---- the fake register file ---- */

#define NREG 256
static struct {
    uint32_t addr;
    uint32_t val;
} reg[NREG];
static unsigned nreg;
static struct {
    uint32_t addr;
    uint8_t val;
} reg8[64];
static unsigned nreg8;
/* TIMx_SR is rc_w0: a write of 0 clears a flag, 1 leaves it. The write lands in the cell; the
 * next access (or fake_sync) applies it as old & written. */
static int sr_pending = -1;
static uint32_t sr_before;

static bool is_tim_sr(uint32_t addr) {
    return addr == TIM2_BASE + 0x10u || addr == TIM3_BASE + 0x10u || addr == TIM4_BASE + 0x10u ||
           addr == TIM5_BASE + 0x10u;
}

static void fake_sync(void) {
    if (sr_pending >= 0 && reg[sr_pending].val != sr_before)
        reg[sr_pending].val = sr_before & reg[sr_pending].val;
    sr_pending = -1;
}

volatile uint32_t *fake_reg32(uint32_t addr) {
    fake_sync();
    unsigned i = 0;
    while (i < nreg && reg[i].addr != addr)
        i++;
    if (i == nreg) {
        if (nreg == NREG)
            abort();
        reg[nreg].addr = addr;
        reg[nreg].val = 0;
        nreg++;
    }
    if (is_tim_sr(addr)) {
        sr_pending = (int)i;
        sr_before = reg[i].val;
    }
    /* Reading a capture's CCRx clears its CCxIF (the driver touches CCRx of a compare channel
     * only after clearing the flag itself). */
    uint32_t off = addr & 0x3FFu, tim = addr & ~0x3FFu;
    if (off >= 0x34u && off <= 0x40u && is_tim_sr(tim + 0x10u)) {
        uint32_t *sr = (uint32_t *)fake_reg32(tim + 0x10u);
        fake_sync();
        *sr &= ~(1u << ((off - 0x34u) / 4u + 1u));
    }
    return &reg[i].val;
}

volatile uint8_t *fake_reg8(uint32_t addr) {
    unsigned i = 0;
    while (i < nreg8 && reg8[i].addr != addr)
        i++;
    if (i == nreg8) {
        reg8[nreg8].addr = addr;
        reg8[nreg8].val = 0;
        nreg8++;
    }
    return &reg8[i].val;
}

static uint32_t rd(uint32_t addr) {
    fake_sync();
    return *fake_reg32(addr);
}
static void wr(uint32_t addr, uint32_t v) {
    fake_sync();
    *fake_reg32(addr) = v;
    sr_pending = -1; /* a test setting flags is not a driver write */
}

/* ---- what the driver calls ---- */

volatile uint32_t board_events_posted;
volatile uint32_t board_active_low;
static unsigned crit_depth;
hal_irq_state_t hal_critical_enter(void) {
    crit_depth++;
    return 0;
}
void hal_critical_exit(hal_irq_state_t s) {
    (void)s;
    crit_depth--;
}

#define MAX_CALLS 64
static struct {
    char what[16];
    int line;
    int asserted;
    uint64_t tick;
} calls[MAX_CALLS];
static unsigned ncalls;

void core_isr_edge(hal_line_t line, bool asserted, uint64_t tick) {
    snprintf(calls[ncalls].what, sizeof calls[0].what, "edge");
    calls[ncalls].line = (int)line;
    calls[ncalls].asserted = asserted;
    calls[ncalls].tick = tick;
    ncalls++;
}
void core_isr_alarm(uint64_t now) {
    snprintf(calls[ncalls].what, sizeof calls[0].what, "alarm");
    calls[ncalls].line = -1;
    calls[ncalls].asserted = 0;
    calls[ncalls].tick = now;
    ncalls++;
}

void TIM5_IRQHandler(void);
void TIM2_IRQHandler(void);

/* ---- trace ---- */

static int cmp_reg(const void *a, const void *b) {
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return x < y ? -1 : x > y;
}

static void trace(const char *step) {
    fake_sync();
    if (!getenv("FRINGE_TIMER_TRACE"))
        return;
    qsort(reg, nreg, sizeof reg[0], cmp_reg);
    printf("== %s\n", step);
    for (unsigned i = 0; i < nreg; i++)
        printf("  %08x = %08x\n", reg[i].addr, reg[i].val);
    for (unsigned i = 0; i < nreg8; i++)
        printf("  %08x = %02x (byte)\n", reg8[i].addr, reg8[i].val);
    for (unsigned i = 0; i < ncalls; i++)
        printf("  call %s line %d asserted %d tick %llu\n", calls[i].what, calls[i].line,
               calls[i].asserted, (unsigned long long)calls[i].tick);
    printf("  late_releases %u capture_overruns %u posted %u\n", (unsigned)timer_late_releases,
           (unsigned)timer_capture_overruns, (unsigned)board_events_posted);
}

static void set_cnt(uint32_t v) {
    wr(TIM5_BASE + 0x24u, v);
    wr(TIM2_BASE + 0x24u, v);
}

/* CCMR output-compare mode of channel `ch`. */
static uint32_t ocm(uint32_t tim, unsigned ch) {
    uint32_t ccmr = rd(tim + (ch <= 2 ? 0x18u : 0x1Cu));
    return (ccmr >> (((ch - 1u) % 2u) * 8u + 4u)) & 0x7u;
}

static void irq(uint32_t tim, uint32_t flags) {
    wr(tim + 0x10u, rd(tim + 0x10u) | flags);
    if (tim == TIM5_BASE)
        TIM5_IRQHandler();
    else
        TIM2_IRQHandler();
    fake_sync();
}

/* One scenario through every entry point; the checks name what the pin map implies. */
static void test_timer_driver(void **state) {
    (void)state;
    timer_init(84000000u);
    trace("init");
    for (int t = 0; t < 2; t++) {
        uint32_t tim = t ? TIM5_BASE : TIM2_BASE;
        assert_int_equal(rd(tim + 0x28u), 83); /* PSC: 1 MHz ticks */
        assert_int_equal(rd(tim + 0x2Cu), 0xFFFFFFFFu);
        assert_int_equal(rd(tim + 0x00u) & 1u, 1); /* CEN */
    }
    /* CAM_TRIG on TIM5 CH3, PROJ_TRIG / PAT_LATCH on TIM2 CH2 / CH3: compare outputs enabled */
    assert_int_equal(rd(TIM5_BASE + 0x20u), 1u << 8);
    assert_int_equal(rd(TIM2_BASE + 0x20u), (1u << 4) | (1u << 8));
    assert_int_equal(ocm(TIM5_BASE, 3), 4); /* forced inactive */
    assert_int_equal(ocm(TIM2_BASE, 2), 4);
    assert_int_equal(ocm(TIM2_BASE, 3), 4);
    /* CAM_STROBE / PROJ_VSYNC: TIM5 CH1 / CH2 capture from their own pins, filter N = 8 */
    assert_int_equal(rd(TIM5_BASE + 0x18u) & 0xFFFFu, 0x3131u);
    assert_int_equal(rd(TIM5_BASE + 0x0Cu), 1u); /* UIE only */
    assert_int_equal(*fake_reg8(0xE000E400u + IRQ_TIM5), BOARD_IRQ_PRIORITY);
    assert_int_equal(*fake_reg8(0xE000E400u + IRQ_TIM2), BOARD_IRQ_PRIORITY);
    assert_int_equal(rd(0xE000E100u + 4u * (IRQ_TIM5 / 32u)) & (1u << (IRQ_TIM5 % 32u)),
                     1u << (IRQ_TIM5 % 32u));

    timer_apply_polarity(HAL_LINE_PROJ_TRIG, true);
    assert_true(rd(TIM2_BASE + 0x20u) & (1u << 5)); /* CC2P */
    timer_apply_polarity(HAL_LINE_PROJ_TRIG, false);
    trace("polarity");

    set_cnt(1000);
    assert_int_equal(hal_pulse_schedule(HAL_LINE_CAM_TRIG, 1100, 50), HAL_OK);
    assert_int_equal(rd(TIM5_BASE + 0x3Cu), 1100);  /* CCR3 */
    assert_int_equal(ocm(TIM5_BASE, 3), 1);         /* set active on match */
    assert_true(rd(TIM5_BASE + 0x0Cu) & (1u << 3)); /* CC3IE */
    assert_int_equal(hal_pulse_schedule(HAL_LINE_CAM_TRIG, 1200, 5), HAL_ERR_BUSY);
    assert_int_equal(hal_pulse_schedule(HAL_LINE_PAT_LATCH, 1010, 5), HAL_ERR_LATE);
    assert_int_equal(hal_pulse_schedule(HAL_LINE_PROJ_VSYNC, 1200, 5), HAL_ERR_ARG);
    assert_int_equal(hal_pulse_schedule(HAL_LINE_PAT0, 1200, 5), HAL_ERR_ARG);
    assert_int_equal(hal_pulse_schedule(HAL_LINE_PAT_LATCH, 1100, 10), HAL_OK);
    assert_int_equal(hal_pulse_schedule(HAL_LINE_PROJ_TRIG, 1200, 30), HAL_OK);
    assert_int_equal(rd(TIM2_BASE + 0x3Cu), 1100); /* PAT_LATCH: TIM2 CCR3 */
    assert_int_equal(rd(TIM2_BASE + 0x38u), 1200); /* PROJ_TRIG: TIM2 CCR2 */
    trace("scheduled");

    set_cnt(1100);
    irq(TIM5_BASE, 1u << 3); /* CAM_TRIG rose: the release is programmed */
    assert_int_equal(rd(TIM5_BASE + 0x3Cu), 1150);
    assert_int_equal(ocm(TIM5_BASE, 3), 2);
    assert_true(timer_pulse_active(HAL_LINE_CAM_TRIG));
    irq(TIM2_BASE, 1u << 3); /* PAT_LATCH rose */
    assert_int_equal(rd(TIM2_BASE + 0x3Cu), 1110);
    trace("rose");
    set_cnt(1150);
    irq(TIM5_BASE, 1u << 3); /* CAM_TRIG released */
    assert_false(timer_pulse_active(HAL_LINE_CAM_TRIG));
    assert_int_equal(ocm(TIM5_BASE, 3), 4);
    assert_false(rd(TIM5_BASE + 0x0Cu) & (1u << 3));
    set_cnt(1200);
    irq(TIM2_BASE, (1u << 2) | (1u << 3)); /* PROJ_TRIG rises, PAT_LATCH ends */
    trace("released");

    /* A release the interrupt programs too late is forced and counted. */
    set_cnt(2000);
    assert_int_equal(hal_pulse_schedule(HAL_LINE_CAM_TRIG, 2100, 3), HAL_OK);
    set_cnt(2200);
    irq(TIM5_BASE, 1u << 3);
    assert_int_equal(timer_late_releases, 1);
    assert_false(timer_pulse_active(HAL_LINE_CAM_TRIG));
    trace("late release");

    /* Captures: CAM_STROBE on CH1, PROJ_VSYNC on CH2, both edges. */
    assert_int_equal(hal_capture_enable(HAL_LINE_CAM_TRIG, true), HAL_ERR_ARG);
    assert_int_equal(hal_capture_enable(HAL_LINE_CAM_STROBE, true), HAL_OK);
    assert_int_equal(hal_capture_enable(HAL_LINE_PROJ_VSYNC, true), HAL_OK);
    assert_int_equal(rd(TIM5_BASE + 0x20u) & 0xFFu, 0xBBu); /* CC1E|CC1P|CC1NP, CC2 the same */
    assert_true(rd(TIM5_BASE + 0x0Cu) & (1u << 1));
    assert_true(rd(TIM5_BASE + 0x0Cu) & (1u << 2));
    trace("capture on");
    wr(TIM5_BASE + 0x34u, 2500); /* CCR1 */
    wr(GPIOA_BASE + 0x10u, 1u);  /* PA0 high */
    set_cnt(2600);
    irq(TIM5_BASE, 1u << 1);
    wr(TIM5_BASE + 0x38u, 2550); /* CCR2, with an overrun */
    wr(GPIOA_BASE + 0x10u, 0u);
    irq(TIM5_BASE, (1u << 2) | (1u << 10));
    assert_int_equal(ncalls, 2);
    assert_string_equal(calls[0].what, "edge");
    assert_int_equal(calls[0].line, HAL_LINE_CAM_STROBE);
    assert_int_equal(calls[0].asserted, 1);
    assert_int_equal(calls[0].tick, 2500);
    assert_int_equal(calls[1].line, HAL_LINE_PROJ_VSYNC);
    assert_int_equal(calls[1].asserted, 0);
    assert_int_equal(calls[1].tick, 2550);
    assert_int_equal(timer_capture_overruns, 1);
    trace("captured");

    /* Alarm: TIM5 CH4, no pin. */
    hal_alarm_set(5000);
    assert_int_equal(rd(TIM5_BASE + 0x40u), 5000);
    assert_true(rd(TIM5_BASE + 0x0Cu) & (1u << 4));
    set_cnt(5000);
    irq(TIM5_BASE, 1u << 4);
    assert_int_equal(ncalls, 3);
    assert_string_equal(calls[2].what, "alarm");
    assert_int_equal(calls[2].tick, 5000);
    assert_false(rd(TIM5_BASE + 0x0Cu) & (1u << 4));
    hal_alarm_set(4000); /* already passed: a software compare event */
    assert_int_equal(rd(TIM5_BASE + 0x14u), 1u << 4);
    hal_alarm_cancel();
    assert_false(rd(TIM5_BASE + 0x0Cu) & (1u << 4));
    trace("alarm");

    /* The timebase's wrap interrupt counts into the high word. */
    set_cnt(7);
    irq(TIM5_BASE, 1u);
    assert_int_equal(hal_clock_now(), (1ull << 32) + 7u);
    trace("wrap");

    assert_true(timer_force(HAL_LINE_PROJ_TRIG, false) || timer_pulse_active(HAL_LINE_PROJ_TRIG));
    timer_all_idle();
    assert_false(timer_pulse_active(HAL_LINE_PROJ_TRIG));
    assert_int_equal(rd(TIM5_BASE + 0x20u) & 0x11u, 0); /* captures off */
    assert_true(timer_force(HAL_LINE_CAM_TRIG, true));
    assert_int_equal(ocm(TIM5_BASE, 3), 5);
    assert_false(timer_force(HAL_LINE_PAT0, true));
    timer_all_idle();
    assert_int_equal(ocm(TIM5_BASE, 3), 4);
    assert_int_equal(crit_depth, 0);
    trace("idle");
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_timer_driver),
    };
    return cmocka_run_group_tests_name("stm32f4 timer driver on fake registers", tests, NULL, NULL);
}
