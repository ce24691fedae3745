/* Sequencer runs on the fake HAL: exact pulse placement, strobe confirmation, the state machine,
 * slave mode and WAIT_VSYNC, late alarms, event batching and loss counting. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/core_priv.h"
#include "fake_hal.h"

static fake_rx_t rx;
static fake_pulse_t pulses[FAKE_MAX_PULSES];
static proto_step_t steps[CORE_MAX_STEPS];
static const unsigned SETTLE = 20, TRIG = 2, WINDOW = 50;

static int setup(void **state) {
    (void)state;
    fake_boot();
    proto_config_t c = fake_default_config();
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    memset(&rx, 0, sizeof rx);
    fake_drain();
    return 0;
}

static proto_step_t step(uint16_t pattern, uint16_t flags, uint32_t exp, uint32_t period) {
    proto_step_t s = {.pattern = pattern, .flags = flags, .exposure_us = exp, .period_us = period};
    return s;
}

#define ALL (PROTO_STEP_SET_INDEX | PROTO_STEP_PROJ_TRIG | PROTO_STEP_CAMERA)

static void start(void) {
    assert_int_equal(fake_call(PROTO_MSG_START, NULL, 0).status, PROTO_OK);
}

static void test_master_pulses_exact(void **state) {
    (void)state;
    steps[0] = step(3, ALL, 100, 200);
    steps[1] = step(7, ALL, 37, 150);
    steps[2] = step(1, PROTO_STEP_CAMERA, 11, 61);
    assert_int_equal(fake_upload(steps, 3, PROTO_MODE_MASTER, 2, 0).status, PROTO_OK);
    uint64_t t_start = fake.now;
    start();
    assert_int_equal(g_core.state, PROTO_STATE_RUNNING);
    fake_run_until(t_start + 10000);
    fake_collect(&rx);
    assert_int_equal(g_core.state, PROTO_STATE_ARMED);
    size_t ncam = fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, FAKE_MAX_PULSES);
    assert_int_equal(ncam, 6);
    fake_pulse_t lat[8], pt[8];
    assert_int_equal(fake_pulses_on(HAL_LINE_PAT_LATCH, lat, 8), 4);
    assert_int_equal(fake_pulses_on(HAL_LINE_PROJ_TRIG, pt, 8), 4);
    uint64_t t0 = lat[0].start;
    assert_true(t0 >= t_start + fake.lead);
    /* step 0 */
    assert_int_equal(lat[0].width, TRIG);
    assert_int_equal(pt[0].start, t0 + SETTLE);
    assert_int_equal(pulses[0].start, t0 + SETTLE);
    assert_int_equal(pulses[0].width, 100);
    /* step 1 starts exactly one period later */
    assert_int_equal(lat[1].start, t0 + 200);
    assert_int_equal(pulses[1].start, t0 + 200 + SETTLE);
    assert_int_equal(pulses[1].width, 37);
    /* step 2: camera only, no settle */
    assert_int_equal(pulses[2].start, t0 + 350);
    assert_int_equal(pulses[2].width, 11);
    /* loop 2 starts after 200 + 150 + 61 */
    assert_int_equal(lat[2].start, t0 + 411);
    assert_int_equal(pulses[3].start, t0 + 411 + SETTLE);
    /* every pulse was programmed at least `lead` ahead */
    for (size_t i = 0; i < ncam; i++)
        assert_true(pulses[i].start >= pulses[i].called_at + fake.lead);
    /* one record per step, in order, all unconfirmed (no strobe was injected) */
    assert_int_equal(rx.n, 6);
    for (size_t i = 0; i < rx.n; i++) {
        assert_int_equal(rx.index[i], i);
        assert_int_equal(rx.rec[i].step, i % 3);
        assert_int_equal(rx.rec[i].loop, i / 3);
        assert_int_equal(rx.rec[i].timestamp, pulses[i].start);
        assert_true(rx.rec[i].flags & PROTO_EVT_STROBE_MISSING);
    }
    assert_true(rx.rec[0].flags & PROTO_EVT_LOOP_START);
    assert_true(rx.rec[3].flags & PROTO_EVT_LOOP_START);
    assert_false(rx.rec[1].flags & PROTO_EVT_LOOP_START);
    assert_int_equal(rx.rec[1].pattern, 7);
    assert_true(rx.done);
    assert_int_equal(rx.done_msg.reason, PROTO_OK);
    assert_int_equal(rx.done_msg.loops, 2);
    assert_int_equal(rx.done_msg.events, 6);
    assert_int_equal(rx.done_msg.strobe_missing, 6);
    assert_int_equal(fake_status().strobe_missing, 6);
}

static void test_strobe_confirms_within_window(void **state) {
    (void)state;
    steps[0] = step(0, ALL, 100, 300);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 3, 0).status, PROTO_OK);
    start();
    /* exposure 0: strobe 3 ticks after CAM_TRIG rises -> confirmed, delay 3 */
    fake_run_until(fake.now + 30);
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 1);
    uint64_t t = pulses[0].start;
    fake_run_until(t + 3);
    core_isr_edge(HAL_LINE_CAM_STROBE, true, t + 3);
    core_isr_edge(HAL_LINE_CAM_STROBE, false, t + 103);
    fake_run_until(t + 299);
    /* exposure 1: strobe after the window (50) closes -> missing */
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 2);
    t = pulses[1].start;
    fake_run_until(t + WINDOW + 2);
    core_isr_edge(HAL_LINE_CAM_STROBE, true, t + WINDOW + 1);
    fake_run_until(t + 299);
    /* exposure 2: a strobe before CAM_TRIG rises is no proof; the one at the window edge is */
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 3);
    t = pulses[2].start;
    core_isr_edge(HAL_LINE_CAM_STROBE, true, t - 1);
    fake_run_until(t + WINDOW);
    core_isr_edge(HAL_LINE_CAM_STROBE, true, t + WINDOW);
    fake_run_until(t + 1000);
    fake_collect(&rx);
    assert_int_equal(rx.n, 3);
    assert_true(rx.rec[0].flags & PROTO_EVT_STROBE_OK);
    assert_int_equal(rx.rec[0].strobe_delay, 3);
    assert_true(rx.rec[1].flags & PROTO_EVT_STROBE_MISSING);
    assert_false(rx.rec[1].flags & PROTO_EVT_STROBE_OK);
    assert_true(rx.rec[2].flags & PROTO_EVT_STROBE_OK);
    assert_int_equal(rx.rec[2].strobe_delay, WINDOW);
    assert_int_equal(rx.done_msg.strobe_missing, 1);
}

static void test_stopping_waits_for_window(void **state) {
    (void)state;
    proto_config_t c = fake_default_config();
    c.strobe_window_us = 5000;
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    steps[0] = step(0, ALL, 100, 200);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 1, 0).status, PROTO_OK);
    start();
    fake_run_until(fake.now + 400);
    assert_int_equal(g_core.state, PROTO_STATE_STOPPING);
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 1);
    core_isr_edge(HAL_LINE_CAM_STROBE, true, fake.now);
    fake_task();
    assert_int_equal(g_core.state, PROTO_STATE_ARMED);
    fake_collect(&rx);
    assert_int_equal(rx.n, 1);
    assert_true(rx.rec[0].flags & PROTO_EVT_STROBE_OK);
    assert_true(rx.done);
}

static void test_stop_idles_at_once(void **state) {
    (void)state;
    steps[0] = step(5, ALL, 100, 200);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 0, 0).status, PROTO_OK);
    start();
    fake_run_until(fake.now + 1000);
    unsigned idle_before = fake.idle_calls;
    size_t before = fake.n_pulses;
    assert_int_equal(fake_call(PROTO_MSG_STOP, NULL, 0).status, PROTO_OK);
    assert_true(fake.idle_calls > idle_before);
    assert_int_equal(fake.pattern, 0);
    assert_false(fake.capture[HAL_LINE_CAM_STROBE]);
    fake_run_until(fake.now + 5000);
    assert_int_equal(fake.n_pulses, before); /* nothing scheduled after STOP */
    assert_int_equal(g_core.state, PROTO_STATE_ARMED);
    assert_false(fake.alarm_armed);
    fake_collect(&rx);
    assert_true(rx.done);
    assert_int_equal(rx.done_msg.reason, PROTO_OK);
    /* STOP when idle is harmless; a second START works */
    assert_int_equal(fake_call(PROTO_MSG_STOP, NULL, 0).status, PROTO_OK);
    start();
    assert_int_equal(g_core.state, PROTO_STATE_RUNNING);
}

static void test_slave_mode_delay_exact(void **state) {
    (void)state;
    for (unsigned i = 0; i < 3; i++)
        steps[i] = step((uint16_t)(i + 1), PROTO_STEP_SET_INDEX | PROTO_STEP_CAMERA, 100, 1000);
    assert_int_equal(fake_upload(steps, 3, PROTO_MODE_SLAVE, 1, 40).status, PROTO_OK);
    start();
    assert_true(fake.capture[HAL_LINE_PROJ_VSYNC]);
    assert_int_equal(fake.pattern, 1); /* index for step 0 latched before the first vsync */
    uint64_t tv = fake.now + 100;
    fake_run_until(tv);
    core_isr_edge(HAL_LINE_PROJ_VSYNC, true, tv);
    fake_task();
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 1);
    assert_int_equal(pulses[0].start, tv + 40);
    assert_int_equal(pulses[0].width, 100);
    assert_int_equal(fake.pattern, 2); /* next index on the bus ... */
    fake_pulse_t lat[8];
    size_t nl = fake_pulses_on(HAL_LINE_PAT_LATCH, lat, 8);
    assert_int_equal(nl, 2);
    assert_int_equal(lat[1].start, tv + 40 + 100); /* ... latched when the exposure ends */
    /* a vsync during the exposure (or dead time) is an overrun, not a trigger */
    core_isr_edge(HAL_LINE_PROJ_VSYNC, true, tv + 145);
    fake_task();
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 1);
    assert_int_equal(g_core.vsync_overrun, 1);
    fake_run_until(tv + 1000);
    core_isr_edge(HAL_LINE_PROJ_VSYNC, true, tv + 1000);
    fake_run_until(tv + 2000);
    core_isr_edge(HAL_LINE_PROJ_VSYNC, true, tv + 2000);
    fake_run_until(tv + 5000);
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 3);
    assert_int_equal(pulses[1].start, tv + 1040);
    assert_int_equal(pulses[2].start, tv + 2040);
    fake_collect(&rx);
    assert_int_equal(rx.n, 3);
    for (size_t i = 0; i < 3; i++)
        assert_true(rx.rec[i].flags & PROTO_EVT_VSYNC);
    assert_int_equal(g_core.state, PROTO_STATE_ARMED);
}

static void test_master_wait_vsync(void **state) {
    (void)state;
    steps[0] = step(0, ALL | PROTO_STEP_WAIT_VSYNC, 100, 1000);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 2, 30).status, PROTO_OK);
    start();
    fake_run_until(fake.now + 50);
    fake_pulse_t lat[4];
    assert_int_equal(fake_pulses_on(HAL_LINE_PAT_LATCH, lat, 4), 1);
    uint64_t t0 = lat[0].start;
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 0);
    fake_run_until(t0 + 60);
    core_isr_edge(HAL_LINE_PROJ_VSYNC, true, t0 + 57);
    fake_task();
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 1);
    assert_int_equal(pulses[0].start, t0 + 57 + 30);
    /* second loop: no vsync comes -> the step is reported without an exposure */
    fake_run_until(t0 + 5000);
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 1);
    fake_collect(&rx);
    assert_int_equal(rx.n, 2);
    assert_true(rx.rec[0].flags & PROTO_EVT_VSYNC);
    assert_false(rx.rec[1].flags & (PROTO_EVT_VSYNC | PROTO_EVT_STROBE_OK));
    assert_int_equal(rx.rec[1].timestamp, t0 + 1000);
    assert_int_equal(rx.last_log_code, PROTO_ERR_TIMEOUT);
}

static void test_late_alarm_keeps_step_timing(void **state) {
    (void)state;
    steps[0] = step(0, ALL, 100, 300);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 2, 0).status, PROTO_OK);
    start();
    uint64_t at = fake.alarm_at;
    fake.now = at + 77; /* the alarm interrupt came 77 ticks late */
    fake.alarm_armed = false;
    core_isr_alarm(fake.now);
    fake_task();
    fake_pulse_t lat[4];
    assert_int_equal(fake_pulses_on(HAL_LINE_PAT_LATCH, lat, 4), 1);
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 1);
    assert_int_equal(lat[0].start, fake.now + g_core.notice);
    assert_int_equal(pulses[0].start, lat[0].start + SETTLE);
    fake_run_until(fake.now + 2000);
    assert_int_equal(fake_pulses_on(HAL_LINE_PAT_LATCH, lat, 4), 2);
    assert_int_equal(lat[1].start, lat[0].start + 300);
    fake_collect(&rx);
    assert_int_equal(rx.n, 2);
    assert_true(rx.rec[0].flags & PROTO_EVT_LATE);
    assert_false(rx.rec[1].flags & PROTO_EVT_LATE);
}

static void test_preempted_first_pulse_shifts_step(void **state) {
    (void)state;
    steps[0] = step(0, ALL, 100, 300);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 2, 0).status, PROTO_OK);
    start();
    fake.late_next = 1;
    fake.late_line = HAL_LINE_PAT_LATCH;
    fake_run_until(fake.now + 2000);
    fake_pulse_t lat[4];
    assert_int_equal(fake_pulses_on(HAL_LINE_PAT_LATCH, lat, 4), 2);
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, pulses, 8), 2);
    assert_int_equal(pulses[0].start, lat[0].start + SETTLE); /* the step moved as a whole */
    assert_int_equal(lat[1].start, lat[0].start + 300);
    fake_collect(&rx);
    assert_int_equal(rx.n, 2);
    assert_true(rx.rec[0].flags & PROTO_EVT_LATE);
    assert_int_equal(g_core.state, PROTO_STATE_ARMED);
}

/* Preempted between the step's pulses, with room left in the period: the camera pulse moves
 * alone (LATE), the latch keeps its time and the next step keeps its schedule. */
static void test_preempted_later_pulse_moves_alone(void **state) {
    (void)state;
    steps[0] = step(0, ALL, 100, 300);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 2, 0).status, PROTO_OK);
    start();
    fake.late_next = 1;
    fake.late_line = HAL_LINE_CAM_TRIG; /* the latch is placed, then the camera is late */
    fake_run_until(fake.now + 2000);
    fake_collect(&rx);
    assert_true(rx.done);
    assert_int_equal(rx.done_msg.reason, PROTO_OK);
    assert_int_equal(rx.n, 2);
    assert_true(rx.rec[0].flags & PROTO_EVT_LATE);
    assert_false(rx.rec[1].flags & PROTO_EVT_LATE);
    fake_pulse_t lat[4], cam[4];
    assert_int_equal(fake_pulses_on(HAL_LINE_PAT_LATCH, lat, 4), 2);
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, cam, 4), 2);
    assert_true(cam[0].start >= lat[0].start + SETTLE); /* settle is kept as a minimum */
    assert_true(rx.rec[0].timestamp == cam[0].start);
    assert_true(lat[1].start - lat[0].start == 300); /* the schedule is kept */
    assert_true(cam[1].start == lat[1].start + SETTLE);
}

/* Preempted between the step's pulses with no room left (the minimum period): OVERRUN. */
static void test_preempted_later_pulse_is_overrun(void **state) {
    (void)state;
    steps[0] = step(0, ALL, 100, 130); /* settle 20 + exposure 100 + dead 10 */
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 2, 0).status, PROTO_OK);
    start();
    fake.late_next = 2; /* 40 ticks lost: the exposure would run into the next step */
    fake.late_line = HAL_LINE_CAM_TRIG; /* the latch is placed, then the camera cannot be */
    unsigned idle = fake.idle_calls;
    fake_run_until(fake.now + 2000);
    assert_int_equal(g_core.state, PROTO_STATE_FAULT);
    assert_int_equal(g_core.fault, PROTO_ERR_OVERRUN);
    assert_true(fake.idle_calls > idle);
    fake_collect(&rx);
    assert_int_equal(rx.last_error.status, PROTO_ERR_OVERRUN);
}

/* A slow first step (QEMU translating the sequencer's code on its first run): placing the
 * step's three pulses takes 60 ticks of a 100-tick lead. Every pulse of the step must still be
 * placed exactly: the step's check covers all its deadlines, not only the first pulse's. */
static void test_slow_first_step_keeps_timing(void **state) {
    (void)state;
    fake.lead = 100;
    core_init(); /* the core reads the lead at boot */
    fake_task();
    proto_config_t c = fake_default_config();
    c.settle_us = 0; /* CAM_TRIG and PROJ_TRIG at the step start, as close as it gets */
    c.dead_time_us = 2u * fake.lead;
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    for (unsigned i = 0; i < 4; i++)
        steps[i] = step((uint16_t)i, ALL, 50, 500);
    assert_int_equal(fake_upload(steps, 4, PROTO_MODE_MASTER, 1, 0).status, PROTO_OK);
    fake_drain();
    start();
    fake.slow_calls = 3; /* the first step's PAT_LATCH, PROJ_TRIG and CAM_TRIG */
    fake.slow_cost = 20;
    fake_run_until(fake.now + 20000);
    fake_collect(&rx);
    assert_true(rx.done);
    assert_int_equal(rx.done_msg.reason, PROTO_OK);
    assert_int_equal(rx.errors, 0);
    assert_int_equal(rx.n, 4);
    fake_pulse_t lat[8], cam[8];
    assert_int_equal(fake_pulses_on(HAL_LINE_PAT_LATCH, lat, 8), 4);
    assert_int_equal(fake_pulses_on(HAL_LINE_CAM_TRIG, cam, 8), 4);
    for (unsigned i = 0; i < 4; i++) {
        assert_false(rx.rec[i].flags & PROTO_EVT_LATE);
        assert_true(cam[i].start == lat[i].start); /* settle 0: the step's own timing */
        if (i)
            assert_true(lat[i].start - lat[i - 1].start == 500);
    }
}

static void test_batches_and_flush(void **state) {
    (void)state;
    /* Records without exposure are produced at once: 120 of them in 120 steps. */
    steps[0] = step(0, PROTO_STEP_SET_INDEX, 0, 32);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 120, 0).status, PROTO_OK);
    start();
    fake_run_until(fake.now + 120 * 32 + 50);
    fake_collect(&rx);
    assert_int_equal(rx.n, 120);
    assert_int_equal(rx.max_batch, PROTO_MAX_EVENTS_PER_BATCH);
    for (size_t i = 0; i < rx.n; i++)
        assert_int_equal(rx.index[i], i);
    assert_int_equal(rx.lost, 0);

    /* A slow sequence: a lone record waits CORE_FLUSH_US, then goes out by itself. */
    memset(&rx, 0, sizeof rx);
    steps[0] = step(0, PROTO_STEP_SET_INDEX, 0, 10000);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 0, 0).status, PROTO_OK);
    start();
    fake_run_until(fake.now + 20);
    fake_collect(&rx);
    assert_int_equal(rx.n, 0);
    uint64_t produced = fake.now;
    fake_run_until(produced + CORE_FLUSH_US - 30);
    fake_collect(&rx);
    assert_int_equal(rx.n, 0);
    fake_run_until(produced + CORE_FLUSH_US + 10);
    fake_collect(&rx);
    assert_int_equal(rx.n, 1);
    assert_int_equal(rx.batches, 1);
}

static void test_loss_counted_and_reported(void **state) {
    (void)state;
    steps[0] = step(0, PROTO_STEP_SET_INDEX, 0, 50);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 3000, 0).status, PROTO_OK);
    start();
    fake.tx_accept = 0; /* the host stops reading */
    fake_run_until(fake.now + 3000 * 50 + 100);
    assert_true(g_core.total_lost > 0);
    proto_status_report_t st;
    fake.tx_accept = -1;
    core_isr_tx_ready();
    fake_run_until(fake.now + 2 * CORE_FLUSH_US);
    fake_collect(&rx);
    st = fake_status();
    assert_int_equal(g_core.events_produced, 3000);
    assert_int_equal(rx.n + rx.lost, 3000);
    assert_true(rx.loss_msgs >= 1);
    assert_int_equal(st.events_lost, rx.lost);
    assert_int_equal(st.events_produced, 3000);
    /* Indices only grow; the gaps add up to the reported loss; the first gap is where the
     * first loss report says. */
    uint64_t gaps = rx.index[0];
    uint32_t first_gap = rx.index[0] != 0 ? 0 : UINT32_MAX;
    for (size_t i = 1; i < rx.n; i++) {
        assert_true(rx.index[i] > rx.index[i - 1]);
        if (rx.index[i] != rx.index[i - 1] + 1 && first_gap == UINT32_MAX)
            first_gap = rx.index[i - 1] + 1;
        gaps += rx.index[i] - rx.index[i - 1] - 1;
    }
    if (rx.index[rx.n - 1] != 2999 && first_gap == UINT32_MAX)
        first_gap = rx.index[rx.n - 1] + 1; /* the records dropped were the newest */
    gaps += 2999 - rx.index[rx.n - 1];
    assert_int_equal(gaps, rx.lost);
    assert_int_equal(first_gap, rx.first_lost);
}

static void test_fault_blocks_start_until_stop(void **state) {
    (void)state;
    proto_config_t c = fake_default_config();
    c.link_timeout_ms = 10;
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    steps[0] = step(0, ALL, 100, 200);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 0, 0).status, PROTO_OK);
    start();
    fake_run_until(fake.now + 20000);
    assert_int_equal(g_core.state, PROTO_STATE_FAULT);
    proto_result_t r = fake_call(PROTO_MSG_START, NULL, 0);
    assert_int_equal(r.status, PROTO_ERR_STATE);
    assert_int_equal(r.detail, PROTO_ERR_LINK_TIMEOUT);
    assert_int_equal(fake_call(PROTO_MSG_STOP, NULL, 0).status, PROTO_OK);
    assert_int_equal(fake_status().state, PROTO_STATE_ARMED);
    start();
}

static void test_internal_fault_idles(void **state) {
    (void)state;
    steps[0] = step(0, ALL, 100, 200);
    assert_int_equal(fake_upload(steps, 1, PROTO_MODE_MASTER, 0, 0).status, PROTO_OK);
    start();
    fake.busy_until[HAL_LINE_CAM_TRIG] = UINT64_MAX; /* the timer refuses: a core bug path */
    unsigned idle = fake.idle_calls;
    fake_run_until(fake.now + 1000);
    assert_int_equal(g_core.state, PROTO_STATE_FAULT);
    assert_int_equal(g_core.fault, PROTO_ERR_INTERNAL);
    assert_true(fake.idle_calls > idle);
    fake_collect(&rx);
    assert_int_equal(rx.last_error.status, PROTO_ERR_INTERNAL);
    assert_true(rx.done);
    assert_int_equal(rx.done_msg.reason, PROTO_ERR_INTERNAL);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_master_pulses_exact, setup),
        cmocka_unit_test_setup(test_strobe_confirms_within_window, setup),
        cmocka_unit_test_setup(test_stopping_waits_for_window, setup),
        cmocka_unit_test_setup(test_stop_idles_at_once, setup),
        cmocka_unit_test_setup(test_slave_mode_delay_exact, setup),
        cmocka_unit_test_setup(test_master_wait_vsync, setup),
        cmocka_unit_test_setup(test_late_alarm_keeps_step_timing, setup),
        cmocka_unit_test_setup(test_preempted_first_pulse_shifts_step, setup),
        cmocka_unit_test_setup(test_preempted_later_pulse_moves_alone, setup),
        cmocka_unit_test_setup(test_preempted_later_pulse_is_overrun, setup),
        cmocka_unit_test_setup(test_slow_first_step_keeps_timing, setup),
        cmocka_unit_test_setup(test_batches_and_flush, setup),
        cmocka_unit_test_setup(test_loss_counted_and_reported, setup),
        cmocka_unit_test_setup(test_fault_blocks_start_until_stop, setup),
        cmocka_unit_test_setup(test_internal_fault_idles, setup),
    };
    return cmocka_run_group_tests_name("firmware core: sequencer", tests, NULL, NULL);
}
