/* Wrap logic of the 64-bit timebase (firmware/port/stm32f4/timebase.h) on the host. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "port/stm32f4/timebase.h"

static void test_compose_no_wrap(void **state) {
    (void)state;
    assert_true(timebase_compose(0, 5, false) == 5u);
    assert_true(timebase_compose(3, 0x12345678u, false) == 0x312345678ull);
}

/* Counter wrapped, interrupt not yet run: flag set, small reading -> one more high word. */
static void test_compose_pending_wrap(void **state) {
    (void)state;
    assert_true(timebase_compose(7, 0, true) == 0x800000000ull);
    assert_true(timebase_compose(7, 3, true) == 0x800000003ull);
    assert_true(timebase_compose(0xFFFFFFFEu, 0x10, true) == 0xFFFFFFFF00000010ull);
}

/* Reading taken just before the wrap, flag seen set right after: no increment. */
static void test_compose_read_before_wrap(void **state) {
    (void)state;
    assert_true(timebase_compose(7, 0xFFFFFFFFu, true) == 0x7FFFFFFFFull);
    assert_true(timebase_compose(7, 0x80000000u, true) == 0x780000000ull);
}

/* Monotonic across a simulated wrap, with the interrupt at every possible moment. */
static void test_compose_monotonic_sweep(void **state) {
    (void)state;
    for (int isr_delay = 0; isr_delay < 6; isr_delay++) {
        uint32_t hi = 41;
        uint64_t prev = 0;
        for (int k = 0; k < 12; k++) {
            uint32_t lo = 0xFFFFFFFAu + (uint32_t)k; /* wraps at k == 6 */
            bool wrapped = k >= 6;
            bool isr_ran = k >= 6 + isr_delay;
            uint32_t h = hi + (isr_ran ? 1u : 0u);
            uint64_t t = timebase_compose(h, lo, wrapped && !isr_ran);
            assert_true(t == (((uint64_t)41 << 32) | 0xFFFFFFFAu) + (uint64_t)k);
            assert_true(t > prev);
            prev = t;
        }
    }
}

static void test_extend_past(void **state) {
    (void)state;
    /* Same epoch. */
    assert_true(timebase_extend_past(0x500001000ull, 0x00000800u) == 0x500000800ull);
    /* Captured before the wrap, read after it. */
    assert_true(timebase_extend_past(0x500000010ull, 0xFFFFFFF0u) == 0x4FFFFFFF0ull);
    /* Captured in the very tick of now. */
    assert_true(timebase_extend_past(0x123456789ull, 0x23456789u) == 0x123456789ull);
    /* Oldest representable: 2^32 - 1 ticks ago. */
    assert_true(timebase_extend_past(0x200000000ull, 0x00000001u) == 0x100000001ull);
    /* Near time zero. */
    assert_true(timebase_extend_past(5, 2) == 2u);
}

static void test_track(void **state) {
    (void)state;
    uint64_t s = 0;
    assert_true(timebase_track(&s, 100) == 100u);
    assert_true(timebase_track(&s, 0xFFFFFF00u) == 0xFFFFFF00u);
    assert_true(timebase_track(&s, 0x10) == 0x100000010ull); /* wrap */
    assert_true(timebase_track(&s, 0x10) == 0x100000010ull); /* same reading */
    assert_true(timebase_track(&s, 0x20) == 0x100000020ull);
    s = 0xFFFFFFFFFFFFFF00ull;
    assert_true(timebase_track(&s, 0xFFFFFFF0u) == 0xFFFFFFFFFFFFFFF0ull);
}

static void test_until(void **state) {
    (void)state;
    assert_int_equal(timebase_until(100, 50), 0);
    assert_int_equal(timebase_until(100, 100), 0);
    assert_int_equal(timebase_until(100, 150), 50);
    assert_int_equal(timebase_until(0, 0x1FFFFFFFFull), 0xFFFFFFFFu);
    assert_int_equal(timebase_until(0xFFFFFFF0ull, 0x100000010ull), 0x20);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_compose_no_wrap),
        cmocka_unit_test(test_compose_pending_wrap),
        cmocka_unit_test(test_compose_read_before_wrap),
        cmocka_unit_test(test_compose_monotonic_sweep),
        cmocka_unit_test(test_extend_past),
        cmocka_unit_test(test_track),
        cmocka_unit_test(test_until),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
