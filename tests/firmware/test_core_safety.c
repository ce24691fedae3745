/* Safety and robustness of the core on the fake HAL: watchdog reset, host-link silence and
 * loss, malformed frames and fields, settings persistence, queue overflow, reboot requests. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/core_priv.h"
#include "fake_hal.h"
#include "fringe/crc32c.h"

static fake_rx_t rx;

static int setup(void **state) {
    (void)state;
    memset(&fake, 0, sizeof fake);
    fake_boot();
    proto_config_t c = fake_default_config();
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    memset(&rx, 0, sizeof rx);
    fake_drain();
    return 0;
}

static void upload_running(uint32_t link_timeout_ms) {
    proto_config_t c = fake_default_config();
    c.link_timeout_ms = link_timeout_ms;
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    proto_step_t s = {.pattern = 1,
                      .flags = PROTO_STEP_SET_INDEX | PROTO_STEP_CAMERA,
                      .exposure_us = 100,
                      .period_us = 1000};
    assert_int_equal(fake_upload(&s, 1, PROTO_MODE_MASTER, 0, 0).status, PROTO_OK);
    assert_int_equal(fake_call(PROTO_MSG_START, NULL, 0).status, PROTO_OK);
    fake_drain();
}

static void test_watchdog_started_and_kicked(void **state) {
    (void)state;
    assert_true(fake.wd_started);
    assert_int_equal(fake.wd_ms, CORE_WATCHDOG_MS);
    unsigned kicks = fake.wd_kicks;
    core_task();
    assert_true(fake.wd_kicks > kicks);
}

static void test_watchdog_reset_reported(void **state) {
    (void)state;
    fake.reset_cause = HAL_RESET_WATCHDOG;
    unsigned idle = fake.idle_calls;
    fake_reboot();
    assert_true(fake.idle_calls > idle || fake.idle_calls >= 1);
    fake_collect(&rx);
    assert_int_equal(rx.last_error.status, PROTO_ERR_WATCHDOG);
    proto_status_report_t st = fake_status();
    assert_int_equal(st.state, PROTO_STATE_FAULT);
    assert_int_equal(st.fault, PROTO_ERR_WATCHDOG);
    /* INFO says so too */
    fake_drain();
    uint8_t hello[PROTO_HELLO_SIZE];
    size_t n = 0;
    proto_hello_t h = {.host_max_payload = PROTO_MAX_PAYLOAD};
    proto_hello_encode(&h, hello, sizeof hello, &n);
    uint16_t seq = fake_request(PROTO_MSG_HELLO, hello, n);
    fake_frame_t f;
    assert_true(fake_next_of(PROTO_MSG_HELLO, &f));
    assert_int_equal(f.h.seq, seq);
    assert_true(f.h.flags & PROTO_FLAG_RESPONSE);
    proto_info_t info;
    assert_int_equal(proto_info_decode(f.payload, f.len, &info), PROTO_OK);
    assert_int_equal(info.reset_cause, PROTO_ERR_WATCHDOG);
    assert_int_equal(info.max_steps, CORE_MAX_STEPS);
    assert_int_equal(info.timer_hz, 1000000u);
    /* START refused until STOP acknowledges */
    assert_int_equal(fake_call(PROTO_MSG_START, NULL, 0).status, PROTO_ERR_STATE);
    assert_int_equal(fake_call(PROTO_MSG_STOP, NULL, 0).status, PROTO_OK);
    assert_int_equal(fake_status().state, PROTO_STATE_IDLE);
    fake.reset_cause = HAL_RESET_POWER_ON;
}

static void test_link_silence_idles(void **state) {
    (void)state;
    upload_running(100);
    uint64_t t0 = fake.now;
    fake_run_until(t0 + 99000);
    assert_int_equal(g_core.state, PROTO_STATE_RUNNING);
    /* a PING restarts the silence clock */
    uint8_t ping[PROTO_PING_SIZE];
    size_t n = 0;
    proto_ping_t p = {.token = 0x1234};
    proto_ping_encode(&p, ping, sizeof ping, &n);
    fake_request(PROTO_MSG_PING, ping, n);
    fake_run_until(t0 + 190000);
    assert_int_equal(g_core.state, PROTO_STATE_RUNNING);
    unsigned idle = fake.idle_calls;
    fake_run_until(t0 + 400000);
    assert_int_equal(g_core.state, PROTO_STATE_FAULT);
    assert_int_equal(g_core.fault, PROTO_ERR_LINK_TIMEOUT);
    assert_true(fake.idle_calls > idle);
    assert_false(fake.alarm_armed);
    fake_collect(&rx);
    assert_int_equal(rx.last_error.status, PROTO_ERR_LINK_TIMEOUT);
    assert_true(rx.done);
    assert_int_equal(rx.done_msg.reason, PROTO_ERR_LINK_TIMEOUT);
    assert_int_equal(rx.last_log_code, PROTO_ERR_LINK_TIMEOUT);
}

static void test_link_timeout_off(void **state) {
    (void)state;
    upload_running(0);
    fake_run_until(fake.now + 5000000);
    assert_int_equal(g_core.state, PROTO_STATE_RUNNING);
}

static void test_link_down_idles_at_once(void **state) {
    (void)state;
    upload_running(1000);
    fake_run_until(fake.now + 3000);
    unsigned idle = fake.idle_calls;
    core_isr_link_down();
    fake_task();
    assert_int_equal(g_core.state, PROTO_STATE_FAULT);
    assert_int_equal(g_core.fault, PROTO_ERR_LINK_TIMEOUT);
    assert_true(fake.idle_calls > idle);
    /* a new client finds the fault in STATUS */
    proto_status_report_t st = fake_status();
    assert_int_equal(st.state, PROTO_STATE_FAULT);
    assert_int_equal(st.fault, PROTO_ERR_LINK_TIMEOUT);
}

static void send_raw(const uint8_t *b, size_t n) {
    core_isr_rx(b, n);
    fake_task();
}

static size_t encode_frame(uint8_t version, uint8_t type, uint16_t seq, uint8_t flags,
                           const uint8_t *payload, size_t len, uint8_t *out) {
    proto_header_t h = {.version = version, .type = type, .seq = seq, .flags = flags};
    size_t n = 0;
    assert_int_equal(proto_frame_encode(&h, payload, len, out, PROTO_MAX_ENCODED_FRAME, &n),
                     PROTO_OK);
    return n;
}

static proto_error_t next_error(void) {
    fake_frame_t f;
    proto_error_t e;
    memset(&e, 0, sizeof e);
    assert_true(fake_next_of(PROTO_MSG_ERROR, &f));
    assert_int_equal(proto_error_decode(f.payload, f.len, &e), PROTO_OK);
    return e;
}

static void hello_still_works(void) {
    uint8_t hello[PROTO_HELLO_SIZE];
    size_t n = 0;
    proto_hello_t h = {.host_max_payload = 256};
    proto_hello_encode(&h, hello, sizeof hello, &n);
    assert_int_equal(fake_call(PROTO_MSG_HELLO, hello, n).status, PROTO_OK);
}

static void test_malformed_frames(void **state) {
    (void)state;
    static uint8_t fr[PROTO_MAX_ENCODED_FRAME + 64];
    size_t n;
    /* CRC error: flip a payload byte inside the COBS block */
    fake_drain();
    n = encode_frame(PROTO_VERSION, PROTO_MSG_STATUS, 7, 0, NULL, 0, fr);
    fr[3] ^= 0x40;
    send_raw(fr, n);
    proto_error_t e = next_error();
    assert_int_equal(e.status, PROTO_ERR_CRC);
    assert_int_equal(e.ref_seq, 0xFFFF);
    hello_still_works();
    /* bad COBS: a code byte pointing past the end */
    fake_drain();
    uint8_t bad_cobs[] = {0x00, 0x09, 0x01, 0x02, 0x00};
    send_raw(bad_cobs, sizeof bad_cobs);
    assert_int_not_equal(next_error().status, PROTO_OK);
    hello_still_works();
    /* truncated: shorter than header + CRC */
    fake_drain();
    uint8_t tiny[] = {0x03, 0x01, 0x01, 0x00};
    send_raw(tiny, sizeof tiny);
    assert_int_equal(next_error().status, PROTO_ERR_TRUNCATED);
    /* too big: more bytes than any frame before a delimiter */
    fake_drain();
    memset(fr, 0x11, sizeof fr);
    send_raw(fr, sizeof fr);
    uint8_t zero = 0;
    send_raw(&zero, 1);
    assert_int_equal(next_error().status, PROTO_ERR_TOO_BIG);
    hello_still_works();
    /* unsupported version: answered with the frame's seq and type */
    fake_drain();
    n = encode_frame(2, PROTO_MSG_STATUS, 99, 0, NULL, 0, fr);
    send_raw(fr, n);
    e = next_error();
    assert_int_equal(e.status, PROTO_ERR_VERSION);
    assert_int_equal(e.ref_seq, 99);
    /* unknown type */
    fake_drain();
    n = encode_frame(PROTO_VERSION, 0x77, 41, 0, NULL, 0, fr);
    send_raw(fr, n);
    fake_frame_t f;
    assert_true(fake_next_of(PROTO_MSG_ERROR, &f));
    /* every ERROR is unsolicited with the running seq; ref_seq names the request */
    assert_true(f.h.flags & PROTO_FLAG_UNSOLICITED);
    assert_false(f.h.flags & PROTO_FLAG_RESPONSE);
    proto_error_decode(f.payload, f.len, &e);
    assert_int_equal(e.status, PROTO_ERR_UNKNOWN_TYPE);
    assert_int_equal(e.ref_seq, 41);
    assert_int_equal(e.ref_type, 0x77);
    /* a device-only message, and a response, sent to the device */
    fake_drain();
    n = encode_frame(PROTO_VERSION, PROTO_MSG_EVENT, 42, 0, NULL, 0, fr);
    send_raw(fr, n);
    assert_int_equal(next_error().status, PROTO_ERR_DIRECTION);
    fake_drain();
    n = encode_frame(PROTO_VERSION, PROTO_MSG_STATUS, 43, PROTO_FLAG_RESPONSE, NULL, 0, fr);
    send_raw(fr, n);
    assert_int_equal(next_error().status, PROTO_ERR_DIRECTION);
    hello_still_works();
}

static void test_bad_lengths_and_fields(void **state) {
    (void)state;
    uint8_t junk[64];
    memset(junk, 0, sizeof junk);
    /* bytes past a fixed-size payload are a later revision's fields: ignored by every type */
    assert_int_equal(fake_call(PROTO_MSG_START, junk, 1).status, PROTO_ERR_NOT_READY);
    assert_int_equal(fake_call(PROTO_MSG_STOP, junk, 3).status, PROTO_OK);
    assert_int_equal(fake_call(PROTO_MSG_STATUS, junk, 2).status, PROTO_OK);
    assert_int_equal(fake_call(PROTO_MSG_CONFIG_GET, junk, 2).status, PROTO_OK);
    assert_int_equal(fake_call(PROTO_MSG_PING, junk, 3).status, PROTO_ERR_LENGTH);
    assert_int_equal(fake_call(PROTO_MSG_PING, junk, 3).detail, PROTO_PING_SIZE);
    assert_int_equal(fake_call(PROTO_MSG_HELLO, junk, 1).status, PROTO_ERR_LENGTH);
    assert_int_equal(fake_call(PROTO_MSG_CONFIG_SET, junk, 31).status, PROTO_ERR_LENGTH);
    assert_int_equal(fake_call(PROTO_MSG_SEQ_COMMIT, junk, 3).status, PROTO_ERR_LENGTH);
    assert_int_equal(fake_call(PROTO_MSG_SEQ_CHUNK, junk, 2).status, PROTO_ERR_LENGTH);
    assert_int_equal(fake_call(PROTO_MSG_REBOOT_BOOT, junk, 2).status, PROTO_ERR_LENGTH);
    /* HELLO with a host payload below 64 */
    uint8_t hello[2] = {10, 0};
    assert_int_equal(fake_call(PROTO_MSG_HELLO, hello, 2).status, PROTO_ERR_FIELD);
    /* configuration fields, with the offending field's offset */
    proto_config_t c = fake_default_config();
    c.max_exposure_us = c.min_exposure_us - 1;
    proto_result_t r = fake_config_set(&c);
    assert_int_equal(r.status, PROTO_ERR_CONFIG);
    assert_int_equal(r.detail, 8);
    c = fake_default_config();
    c.pattern_count = 0;
    r = fake_config_set(&c);
    assert_int_equal(r.status, PROTO_ERR_CONFIG);
    assert_int_equal(r.detail, 28);
    c = fake_default_config();
    c.trig_pulse_us = 0;
    assert_int_equal(fake_config_set(&c).detail, 30);
    /* a rejected configuration leaves the old one in place */
    assert_int_equal(g_core.cfg.pattern_count, fake_default_config().pattern_count);
    /* reboot with the wrong key does nothing */
    uint8_t key[4] = {1, 2, 3, 4};
    assert_int_equal(fake_call(PROTO_MSG_REBOOT_BOOT, key, 4).status, PROTO_ERR_FIELD);
    assert_int_equal(fake.bootloader_entries, 0);
}

static void test_reboot_to_bootloader(void **state) {
    (void)state;
    uint8_t b[PROTO_REBOOT_SIZE];
    size_t n = 0;
    proto_reboot_t m = {.key = PROTO_REBOOT_KEY};
    proto_reboot_encode(&m, b, sizeof b, &n);
    unsigned idle = fake.idle_calls;
    assert_int_equal(fake_call(PROTO_MSG_REBOOT_BOOT, b, n).status, PROTO_OK);
    assert_int_equal(fake.bootloader_entries, 1);
    assert_true(fake.idle_calls > idle);
}

static void test_settings_persist(void **state) {
    (void)state;
    proto_config_t c = fake_default_config();
    c.polarity = (uint16_t)(1u << PROTO_LINE_CAM_TRIG);
    c.settle_us = 77;
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    assert_true(fake.nv_valid);
    assert_int_equal(fake.polarity, c.polarity);
    fake_reboot();
    assert_int_equal(g_core.cfg.settle_us, 77);
    assert_int_equal(fake.polarity, c.polarity);
    fake_drain();
    uint16_t seq = fake_request(PROTO_MSG_CONFIG_GET, NULL, 0);
    fake_frame_t f;
    assert_true(fake_next_of(PROTO_MSG_CONFIG_GET, &f));
    assert_int_equal(f.h.seq, seq);
    proto_config_resp_t resp;
    assert_int_equal(proto_config_resp_decode(f.payload, f.len, &resp), PROTO_OK);
    assert_int_equal(resp.config.settle_us, 77);
    assert_int_equal(resp.config.polarity, c.polarity);
    /* a damaged blob: defaults, and a warning naming the problem */
    fake.nv[10] ^= 0xFF;
    fake_reboot();
    assert_int_not_equal(g_core.cfg.settle_us, 77);
    fake_collect(&rx);
    assert_int_equal(rx.last_log_code, PROTO_ERR_CONFIG);
    /* a blob of another size */
    fake.nv_len = 3;
    memset(&rx, 0, sizeof rx);
    fake_reboot();
    fake_collect(&rx);
    assert_int_equal(rx.last_log_code, PROTO_ERR_CONFIG);
}

static void test_settings_write_failure_reported(void **state) {
    (void)state;
    fake.nv_fail_write = true;
    proto_config_t c = fake_default_config();
    uint8_t b[PROTO_CONFIG_SIZE];
    size_t n = 0;
    proto_config_encode(&c, b, sizeof b, &n);
    fake_drain();
    fake_request(PROTO_MSG_CONFIG_SET, b, n);
    fake_collect(&rx);
    assert_int_equal(rx.responses, 1);
    assert_true(rx.logs >= 1);
    fake.nv_fail_write = false;
}

static void test_event_queue_overflow_faults_run(void **state) {
    (void)state;
    upload_running(0);
    for (unsigned i = 0; i < CORE_EVQ_SIZE + 10; i++)
        core_isr_edge(HAL_LINE_CAM_STROBE, (i & 1u) != 0, fake.now);
    fake_task();
    assert_int_equal(g_core.state, PROTO_STATE_FAULT);
    assert_int_equal(g_core.fault, PROTO_ERR_OVERRUN);
    fake_collect(&rx);
    assert_int_equal(rx.last_error.status, PROTO_ERR_OVERRUN);
}

static void test_receive_overflow_reported(void **state) {
    (void)state;
    static uint8_t flood[CORE_RXQ_SIZE + 100];
    memset(flood, 0x22, sizeof flood);
    core_isr_rx(flood, sizeof flood); /* more than the queue holds before the task runs */
    fake_task();
    fake_collect(&rx);
    assert_int_equal(rx.last_log_code, PROTO_ERR_OVERRUN);
    uint8_t zero = 0;
    send_raw(&zero, 1);
    hello_still_works();
}

static void test_ping_echo(void **state) {
    (void)state;
    uint8_t ping[PROTO_PING_SIZE];
    size_t n = 0;
    proto_ping_t p = {.token = 0xCAFEF00D};
    proto_ping_encode(&p, ping, sizeof ping, &n);
    fake.now = 123456;
    fake_drain();
    uint16_t seq = fake_request(PROTO_MSG_PING, ping, n);
    fake_frame_t f;
    assert_true(fake_next_of(PROTO_MSG_PING, &f));
    assert_int_equal(f.h.seq, seq);
    assert_true(f.h.flags & PROTO_FLAG_RESPONSE);
    proto_pong_t pong;
    assert_int_equal(proto_pong_decode(f.payload, f.len, &pong), PROTO_OK);
    assert_int_equal(pong.token, 0xCAFEF00D);
    assert_int_equal(pong.device_ticks, 123456);
}

static void test_queue_wraps_and_counts_drops(void **state) {
    (void)state;
    static core_evq_t q;
    core_evq_init(&q);
    core_ev_t ev = {0}, out;
    for (unsigned round = 0; round < 5; round++) {
        for (unsigned i = 0; i < CORE_EVQ_SIZE; i++) {
            ev.tick = round * 1000u + i;
            assert_true(core_evq_push(&q, &ev));
        }
        assert_false(core_evq_push(&q, &ev));
        for (unsigned i = 0; i < CORE_EVQ_SIZE; i++) {
            assert_true(core_evq_pop(&q, &out));
            assert_int_equal(out.tick, round * 1000u + i);
        }
        assert_false(core_evq_pop(&q, &out));
    }
    assert_int_equal(atomic_load(&q.dropped), 5);
    static core_rxq_t b;
    core_rxq_init(&b);
    uint8_t data[100], got[100];
    for (unsigned i = 0; i < sizeof data; i++)
        data[i] = (uint8_t)i;
    for (unsigned round = 0; round < 100; round++) {
        assert_int_equal(core_rxq_push(&b, data, 77), 77);
        assert_int_equal(core_rxq_pop(&b, got, sizeof got), 77);
        assert_memory_equal(got, data, 77);
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_watchdog_started_and_kicked, setup),
        cmocka_unit_test_setup(test_watchdog_reset_reported, setup),
        cmocka_unit_test_setup(test_link_silence_idles, setup),
        cmocka_unit_test_setup(test_link_timeout_off, setup),
        cmocka_unit_test_setup(test_link_down_idles_at_once, setup),
        cmocka_unit_test_setup(test_malformed_frames, setup),
        cmocka_unit_test_setup(test_bad_lengths_and_fields, setup),
        cmocka_unit_test_setup(test_reboot_to_bootloader, setup),
        cmocka_unit_test_setup(test_settings_persist, setup),
        cmocka_unit_test_setup(test_settings_write_failure_reported, setup),
        cmocka_unit_test_setup(test_event_queue_overflow_faults_run, setup),
        cmocka_unit_test_setup(test_receive_overflow_reported, setup),
        cmocka_unit_test_setup(test_ping_echo, setup),
        cmocka_unit_test_setup(test_queue_wraps_and_counts_drops, setup),
    };
    return cmocka_run_group_tests_name("firmware core: safety and robustness", tests, NULL, NULL);
}
