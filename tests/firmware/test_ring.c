/* The firmware's ring buffer (core/ring.h): fill and drain, partial puts and gets, contiguous
 * peeks across the end of the storage, multi-byte elements, counters wrapping at 2^32, and one
 * producer thread against one consumer thread. */
#define _POSIX_C_SOURCE 200809L
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/ring.h"

static void test_fill_drain_partial(void **state) {
    (void)state;
    uint8_t buf[16], in[40], out[40];
    ring_t r;
    ring_init(&r, buf, sizeof buf, 1);
    for (unsigned i = 0; i < sizeof in; i++)
        in[i] = (uint8_t)(i + 1);
    assert_true(ring_empty(&r));
    assert_int_equal(ring_space(&r), 16);
    assert_int_equal(ring_put(&r, in, 10), 10);
    assert_int_equal(ring_put(&r, in + 10, 10), 6); /* only what fits */
    assert_int_equal(ring_used(&r), 16);
    assert_int_equal(ring_put(&r, in, 1), 0);
    assert_int_equal(ring_get(&r, out, 5), 5);
    assert_memory_equal(out, in, 5);
    assert_int_equal(ring_total_out(&r), 5);
    assert_int_equal(ring_put(&r, in + 16, 5), 5); /* wraps in the storage */
    assert_int_equal(ring_get(&r, out, sizeof out), 16);
    assert_memory_equal(out, in + 5, 16);
    assert_int_equal(ring_get(&r, out, 1), 0);
    assert_true(ring_empty(&r));
}

static void test_peek_is_contiguous(void **state) {
    (void)state;
    uint8_t buf[8], data[8] = {1, 2, 3, 4, 5, 6, 7, 8}, out[8];
    ring_t r;
    ring_init(&r, buf, sizeof buf, 1);
    const uint8_t *at = NULL;
    assert_int_equal(ring_peek(&r, &at), 0);
    assert_int_equal(ring_put(&r, data, 6), 6);
    assert_int_equal(ring_get(&r, out, 5), 5);
    assert_int_equal(ring_put(&r, data, 6), 6); /* slots 6, 7, then 0..3 */
    assert_int_equal(ring_peek(&r, &at), 3);    /* slot 5..7: up to the end of the storage */
    assert_ptr_equal(at, buf + 5);
    assert_int_equal(at[0], 6);
    ring_skip(&r, 3);
    assert_int_equal(ring_peek(&r, &at), 4);
    assert_ptr_equal(at, buf);
    assert_memory_equal(at, data + 2, 4);
    ring_skip(&r, 4);
    assert_true(ring_empty(&r));
}

typedef struct {
    uint64_t tick;
    uint32_t n;
} item_t;

static void test_elements_and_counter_wrap(void **state) {
    (void)state;
    item_t slots[4], it, got;
    ring_t r;
    ring_init(&r, slots, 4, sizeof slots[0]);
    /* the counters run freely: start them just below 2^32 */
    atomic_store(&r.head, 0xFFFFFFFEu);
    atomic_store(&r.tail, 0xFFFFFFFEu);
    for (uint32_t i = 0; i < 1000; i++) {
        it.tick = 1000u * i;
        it.n = i;
        assert_int_equal(ring_put(&r, &it, 1), 1);
        if (i % 3 == 2) {
            for (uint32_t k = i - 2; k <= i; k++) {
                assert_int_equal(ring_get(&r, &got, 1), 1);
                assert_int_equal(got.n, k);
                assert_int_equal(got.tick, 1000u * k);
            }
        }
    }
    assert_int_equal(ring_used(&r), 1);
    item_t many[4];
    for (uint32_t i = 0; i < 4; i++)
        many[i].n = 2000 + i;
    assert_int_equal(ring_put(&r, many, 4), 3);
    assert_int_equal(ring_space(&r), 0);
    item_t all[4];
    assert_int_equal(ring_get(&r, all, 4), 4);
    assert_int_equal(all[0].n, 999);
    assert_int_equal(all[3].n, 2002);
    ring_clear(&r);
    assert_true(ring_empty(&r));
}

#define STRESS_BYTES 300000u
static ring_t stress;
static uint8_t stress_buf[64];

static void *producer(void *arg) {
    (void)arg;
    uint32_t sent = 0;
    uint8_t chunk[13];
    while (sent < STRESS_BYTES) {
        uint32_t n = STRESS_BYTES - sent < sizeof chunk ? STRESS_BYTES - sent : sizeof chunk;
        for (uint32_t i = 0; i < n; i++)
            chunk[i] = (uint8_t)((sent + i) * 7u);
        uint32_t done = 0;
        while (done < n)
            done += ring_put(&stress, chunk + done, n - done);
        sent += n;
    }
    return NULL;
}

static void test_one_producer_one_consumer(void **state) {
    (void)state;
    ring_init(&stress, stress_buf, sizeof stress_buf, 1);
    pthread_t t;
    assert_int_equal(pthread_create(&t, NULL, producer, NULL), 0);
    uint32_t got = 0, bad = 0;
    uint8_t out[29];
    while (got < STRESS_BYTES) {
        uint32_t n = ring_get(&stress, out, sizeof out);
        for (uint32_t i = 0; i < n; i++)
            if (out[i] != (uint8_t)((got + i) * 7u))
                bad++;
        got += n;
        const uint8_t *at;
        uint32_t c = ring_peek(&stress, &at);
        if (c > 3)
            c = 3;
        for (uint32_t i = 0; i < c; i++)
            if (at[i] != (uint8_t)((got + i) * 7u))
                bad++;
        ring_skip(&stress, c);
        got += c;
    }
    assert_int_equal(pthread_join(t, NULL), 0);
    assert_int_equal(bad, 0);
    assert_int_equal(got, STRESS_BYTES);
    assert_true(ring_empty(&stress));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fill_drain_partial),
        cmocka_unit_test(test_peek_is_contiguous),
        cmocka_unit_test(test_elements_and_counter_wrap),
        cmocka_unit_test(test_one_producer_one_consumer),
    };
    return cmocka_run_group_tests_name("firmware ring buffer", tests, NULL, NULL);
}
