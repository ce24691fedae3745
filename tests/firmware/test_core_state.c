/* The run state machine and the soft timers: the transitions core_state_enter() allows, that a
 * forbidden one is a core bug (outputs idle, FAULT / INTERNAL), that a stop from FAULT returns
 * to the state the stored sequence allows, and that timers come due earliest first on the one
 * HAL alarm. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/core_priv.h"
#include "fake_hal.h"

static fake_rx_t rx;

static int setup(void **state) {
    (void)state;
    fake_boot();
    proto_config_t c = fake_default_config();
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    fake_drain();
    memset(&rx, 0, sizeof rx);
    return 0;
}

enum { I = PROTO_STATE_IDLE, A = PROTO_STATE_ARMED, R = PROTO_STATE_RUNNING };
enum { S = PROTO_STATE_STOPPING, F = PROTO_STATE_FAULT, N = 5 };

static void test_allowed_transitions(void **state) {
    (void)state;
    /* expected[from][to], as PROTOCOL.md §5 and firmware/README.md "States" describe them */
    static const bool expected[N][N] = {
        /*          I  A  R  S  F */
        [I] = {1, 1, 0, 0, 1}, [A] = {1, 1, 1, 0, 1}, [R] = {0, 1, 1, 1, 1},
        [S] = {0, 1, 0, 1, 1}, [F] = {1, 1, 0, 0, 1},
    };
    for (int from = 0; from < N; from++)
        for (int to = 0; to < N; to++)
            assert_int_equal(core_state_allowed((proto_state_t)from, (proto_state_t)to),
                             expected[from][to]);
    assert_false(core_state_allowed(PROTO_STATE_IDLE, (proto_state_t)N));
    assert_false(core_state_allowed((proto_state_t)N, PROTO_STATE_IDLE));
}

static void test_forbidden_transition_is_a_core_bug(void **state) {
    (void)state;
    assert_int_equal(g_core.state, PROTO_STATE_IDLE);
    unsigned idle = fake.idle_calls;
    core_state_enter(PROTO_STATE_RUNNING); /* IDLE -> RUNNING skips START and ARMED */
    assert_int_equal(g_core.state, PROTO_STATE_FAULT);
    assert_int_equal(g_core.fault, PROTO_ERR_INTERNAL);
    assert_true(fake.idle_calls > idle);
    fake_task(); /* the ERROR goes out */
    fake_collect(&rx);
    assert_int_equal(rx.errors, 1);
    assert_int_equal(rx.last_error.status, PROTO_ERR_INTERNAL);
    assert_int_equal(rx.last_error.detail, 0x4000u | (PROTO_STATE_IDLE << 4) | PROTO_STATE_RUNNING);
    /* STATUS tells the host; START is refused with the fault until STOP. */
    assert_int_equal(fake_status().state, PROTO_STATE_FAULT);
    proto_result_t r = fake_call(PROTO_MSG_START, NULL, 0);
    assert_int_equal(r.status, PROTO_ERR_STATE);
    assert_int_equal(r.detail, PROTO_ERR_INTERNAL);
    assert_int_equal(fake_call(PROTO_MSG_STOP, NULL, 0).status, PROTO_OK);
    assert_int_equal(fake_status().state, PROTO_STATE_IDLE); /* nothing was stored */
}

static void test_stop_from_fault_returns_to_the_stored_sequence(void **state) {
    (void)state;
    proto_step_t s = {.pattern = 1,
                      .flags = PROTO_STEP_SET_INDEX | PROTO_STEP_CAMERA,
                      .exposure_us = 100,
                      .period_us = 300};
    assert_int_equal(fake_upload(&s, 1, PROTO_MODE_MASTER, 1, 0).status, PROTO_OK);
    assert_int_equal(g_core.store, CORE_STORE_COMMITTED);
    core_internal_fault(1);
    assert_int_equal(g_core.state, PROTO_STATE_FAULT);
    assert_int_equal(fake_call(PROTO_MSG_STOP, NULL, 0).status, PROTO_OK);
    assert_int_equal(g_core.state, PROTO_STATE_ARMED);
    /* An upload in progress is not a sequence START may run. */
    assert_int_equal(fake_seq_begin(2, PROTO_MODE_MASTER, 1, 0).status, PROTO_OK);
    assert_int_equal(g_core.store, CORE_STORE_UPLOADING);
    core_internal_fault(2);
    assert_int_equal(fake_call(PROTO_MSG_STOP, NULL, 0).status, PROTO_OK);
    assert_int_equal(g_core.state, PROTO_STATE_IDLE);
}

static void test_timers_due_earliest_first(void **state) {
    (void)state;
    uint64_t base = fake.now + 1000;
    core_timer_set(CORE_T_VSYNC, base + 30);
    core_timer_set(CORE_T_STROBE, base + 10);
    core_timer_set(CORE_T_FLUSH, base + 20);
    core_timer_rearm_alarm();
    assert_true(fake.alarm_armed);
    assert_int_equal(fake.alarm_at, base + 10);
    core_timer_t t;
    assert_false(core_timer_take_due(base + 9, &t));
    assert_true(core_timer_take_due(base + 25, &t));
    assert_int_equal(t, CORE_T_STROBE);
    assert_true(core_timer_take_due(base + 25, &t));
    assert_int_equal(t, CORE_T_FLUSH);
    assert_false(core_timer_take_due(base + 25, &t));
    core_timer_rearm_alarm();
    assert_int_equal(fake.alarm_at, base + 30);
    core_timer_clear(CORE_T_VSYNC);
    core_timer_rearm_alarm();
    assert_false(fake.alarm_armed);
    assert_false(core_timer_take_due(base + 1000, &t));
}

static void test_tick_conversions(void **state) {
    (void)state;
    assert_int_equal(g_core.hz, 1000000u);
    assert_int_equal(core_us_to_ticks(1234), 1234);
    g_core.hz = 10000000u;
    assert_int_equal(core_us_to_ticks(7), 70);
    g_core.notice = 15; /* 1.5 us: INFO rounds up */
    assert_int_equal(core_notice_us(), 2);
    g_core.hz = 1000000u;
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_allowed_transitions, setup),
        cmocka_unit_test_setup(test_forbidden_transition_is_a_core_bug, setup),
        cmocka_unit_test_setup(test_stop_from_fault_returns_to_the_stored_sequence, setup),
        cmocka_unit_test_setup(test_timers_due_earliest_first, setup),
        cmocka_unit_test_setup(test_tick_conversions, setup),
    };
    return cmocka_run_group_tests_name("firmware core: run state and timers", tests, NULL, NULL);
}
