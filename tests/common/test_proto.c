/* Messages: round trip of every message, exact wire layout of a few, rejection of every
 * malformed field and length, encode into short buffers (canary intact), forward-compatible
 * extra bytes. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <string.h>

#include "fringe/crc32c.h"
#include "fringe/proto.h"

static uint8_t buf[PROTO_MAX_PAYLOAD + 16];

/* Every encoder into a buffer one byte short must fail and leave the byte past it alone. */
#define CHECK_SHORT(call_with_cap)                                                                 \
    do {                                                                                           \
        size_t need_ = len;                                                                        \
        memset(buf, 0xEE, sizeof buf);                                                             \
        size_t cap = need_ - 1;                                                                    \
        assert_int_equal((call_with_cap), PROTO_ERR_BUFFER);                                       \
        assert_int_equal(buf[need_ - 1], 0xEE);                                                    \
        (void)cap;                                                                                 \
    } while (0)

static void result_round_trip(void **state) {
    (void)state;
    proto_result_t r = {PROTO_ERR_PERIOD, 17}, g;
    size_t len = 0;
    assert_int_equal(proto_result_encode(&r, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(len, PROTO_RESULT_SIZE);
    const uint8_t want[] = {38, 0, 17, 0};
    assert_memory_equal(buf, want, 4);
    assert_int_equal(proto_result_decode(buf, len, &g), PROTO_OK);
    assert_int_equal(g.status, r.status);
    assert_int_equal(g.detail, 17);
    assert_int_equal(proto_result_decode(buf, 3, &g), PROTO_ERR_LENGTH);
    buf[0] = 200; /* unknown status code */
    assert_int_equal(proto_result_decode(buf, 4, &g), PROTO_ERR_FIELD);
    CHECK_SHORT(proto_result_encode(&r, buf, cap, &len));
}

static void hello_round_trip(void **state) {
    (void)state;
    proto_hello_t h = {1024}, g;
    size_t len;
    assert_int_equal(proto_hello_encode(&h, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(len, PROTO_HELLO_SIZE);
    assert_int_equal(proto_hello_decode(buf, len, &g), PROTO_OK);
    assert_int_equal(g.host_max_payload, 1024);
    h.host_max_payload = 63;
    proto_hello_encode(&h, buf, sizeof buf, &len);
    assert_int_equal(proto_hello_decode(buf, len, &g), PROTO_ERR_FIELD);
    assert_int_equal(proto_hello_decode(buf, 1, &g), PROTO_ERR_LENGTH);
    assert_int_equal(proto_hello_decode(NULL, 2, &g), PROTO_ERR_LENGTH);
}

static proto_info_t sample_info(void) {
    proto_info_t m;
    memset(&m, 0, sizeof m);
    m.proto_version = PROTO_VERSION;
    m.fw_major = 1;
    m.fw_minor = 2;
    m.fw_patch = 3;
    m.build_id = 0xCAFEBABE;
    strcpy(m.board, "fringe-f405");
    for (int i = 0; i < 12; i++)
        m.uid[i] = (uint8_t)(0xA0 + i);
    m.capabilities = PROTO_CAP_MASTER | PROTO_CAP_SLAVE | PROTO_CAP_USB;
    m.max_steps = 4096;
    m.max_payload = PROTO_MAX_PAYLOAD;
    m.timer_hz = 84000000;
    m.event_capacity = 512;
    m.reset_cause = PROTO_ERR_WATCHDOG;
    m.min_exposure_us = 10;
    m.max_exposure_us = 2000000;
    m.notice_us = 2000;
    return m;
}

static void info_round_trip_and_fields(void **state) {
    (void)state;
    proto_info_t m = sample_info(), g;
    size_t len;
    assert_int_equal(proto_info_encode(&m, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(len, PROTO_INFO_SIZE);
    assert_int_equal(proto_info_decode(buf, len, &g), PROTO_OK);
    assert_string_equal(g.board, "fringe-f405");
    assert_memory_equal(g.uid, m.uid, 12);
    assert_int_equal(g.build_id, 0xCAFEBABE);
    assert_int_equal(g.capabilities, m.capabilities);
    assert_int_equal(g.max_steps, 4096);
    assert_int_equal(g.timer_hz, 84000000);
    assert_int_equal(g.event_capacity, 512);
    assert_int_equal(g.reset_cause, PROTO_ERR_WATCHDOG);
    assert_int_equal(g.min_exposure_us, 10);
    assert_int_equal(g.max_exposure_us, 2000000);
    /* board name: exactly 16 characters fits with no NUL on the wire */
    strcpy(m.board, "0123456789ABCDEF");
    proto_info_encode(&m, buf, sizeof buf, &len);
    assert_int_equal(proto_info_decode(buf, len, &g), PROTO_OK);
    assert_string_equal(g.board, "0123456789ABCDEF");
    /* forward compatibility: extra bytes ignored */
    assert_int_equal(proto_info_decode(buf, len + 8, &g), PROTO_OK);
    assert_int_equal(g.notice_us, m.notice_us);
    /* a revision-1.0 device sends 64 bytes: no notice_us */
    assert_int_equal(proto_info_decode(buf, PROTO_INFO_SIZE_1_0, &g), PROTO_OK);
    assert_int_equal(g.notice_us, 0);
    assert_int_equal(proto_info_decode(buf, PROTO_INFO_SIZE_1_0 - 1, &g), PROTO_ERR_LENGTH);
    /* malformed fields */
    uint8_t save[PROTO_INFO_SIZE];
    memcpy(save, buf, sizeof save);
    buf[12 + 3] = 0x01; /* non-printable in board */
    assert_int_equal(proto_info_decode(buf, len, &g), PROTO_ERR_FIELD);
    memcpy(buf, save, sizeof save);
    buf[12 + 2] = 0;
    buf[12 + 3] = 'x'; /* text after NUL padding */
    assert_int_equal(proto_info_decode(buf, len, &g), PROTO_ERR_FIELD);
    memcpy(buf, save, sizeof save);
    memset(buf + 48, 0, 4); /* timer_hz 0 */
    assert_int_equal(proto_info_decode(buf, len, &g), PROTO_ERR_FIELD);
    memcpy(buf, save, sizeof save);
    memset(buf + 46, 0, 2); /* max_payload 0 */
    assert_int_equal(proto_info_decode(buf, len, &g), PROTO_ERR_FIELD);
    memcpy(buf, save, sizeof save);
    memset(buf + 60, 0, 4); /* max exposure < min */
    assert_int_equal(proto_info_decode(buf, len, &g), PROTO_ERR_FIELD);
    memcpy(buf, save, sizeof save);
    buf[0] = 0xFF; /* status unknown */
    assert_int_equal(proto_info_decode(buf, len, &g), PROTO_ERR_FIELD);
    len = PROTO_INFO_SIZE;
    CHECK_SHORT(proto_info_encode(&m, buf, cap, &len));
}

static void ping_pong(void **state) {
    (void)state;
    proto_ping_t p = {0xDEADBEEF}, pg;
    size_t len;
    assert_int_equal(proto_ping_encode(&p, buf, sizeof buf, &len), PROTO_OK);
    const uint8_t want[] = {0xEF, 0xBE, 0xAD, 0xDE};
    assert_memory_equal(buf, want, 4);
    assert_int_equal(proto_ping_decode(buf, len, &pg), PROTO_OK);
    assert_int_equal(pg.token, 0xDEADBEEF);
    assert_int_equal(proto_ping_decode(buf, 3, &pg), PROTO_ERR_LENGTH);
    proto_pong_t o = {{PROTO_OK, 0}, 7, 0x0123456789ABCDEFull}, og;
    assert_int_equal(proto_pong_encode(&o, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(len, PROTO_PONG_SIZE);
    assert_int_equal(proto_pong_decode(buf, len, &og), PROTO_OK);
    assert_int_equal(og.token, 7);
    assert_true(og.device_ticks == 0x0123456789ABCDEFull);
    assert_int_equal(proto_pong_decode(buf, len - 1, &og), PROTO_ERR_LENGTH);
    buf[0] = 0xFE;
    assert_int_equal(proto_pong_decode(buf, len, &og), PROTO_ERR_FIELD);
    CHECK_SHORT(proto_pong_encode(&o, buf, cap, &len));
}

static void seq_begin(void **state) {
    (void)state;
    proto_seq_begin_t m = {4096, PROTO_MODE_SLAVE, 0, 1500}, g;
    size_t len;
    assert_int_equal(proto_seq_begin_encode(&m, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(len, PROTO_SEQ_BEGIN_SIZE);
    assert_int_equal(proto_seq_begin_decode(buf, len, &g), PROTO_OK);
    assert_int_equal(g.step_count, 4096);
    assert_int_equal(g.mode, PROTO_MODE_SLAVE);
    assert_int_equal(g.loop_count, 0);
    assert_int_equal(g.slave_delay_us, 1500);
    buf[2] = 2; /* unknown mode */
    assert_int_equal(proto_seq_begin_decode(buf, len, &g), PROTO_ERR_MODE);
    assert_int_equal(proto_seq_begin_decode(buf, len - 1, &g), PROTO_ERR_LENGTH);
    m.mode = 9;
    assert_int_equal(proto_seq_begin_encode(&m, buf, sizeof buf, &len), PROTO_ERR_FIELD);
    m.mode = 0;
    len = PROTO_SEQ_BEGIN_SIZE;
    CHECK_SHORT(proto_seq_begin_encode(&m, buf, cap, &len));
}

static void seq_chunk(void **state) {
    (void)state;
    proto_step_t steps[PROTO_MAX_CHUNK_STEPS];
    for (uint16_t i = 0; i < PROTO_MAX_CHUNK_STEPS; i++) {
        steps[i].pattern = i;
        steps[i].flags = PROTO_STEP_SET_INDEX | PROTO_STEP_CAMERA;
        steps[i].exposure_us = 1000u + i;
        steps[i].period_us = 20000u + i;
    }
    size_t len;
    assert_int_equal(
        proto_seq_chunk_encode(100, steps, PROTO_MAX_CHUNK_STEPS, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(len, PROTO_CHUNK_HEADER_SIZE + PROTO_MAX_CHUNK_STEPS * PROTO_STEP_SIZE);
    assert_true(len <= PROTO_MAX_PAYLOAD);
    proto_seq_chunk_t c;
    assert_int_equal(proto_seq_chunk_decode(buf, len, &c), PROTO_OK);
    assert_int_equal(c.first_step, 100);
    assert_int_equal(c.count, PROTO_MAX_CHUNK_STEPS);
    for (uint16_t i = 0; i < c.count; i++) {
        proto_step_t s;
        proto_chunk_step(&c, i, &s);
        assert_int_equal(s.pattern, steps[i].pattern);
        assert_int_equal(s.flags, steps[i].flags);
        assert_int_equal(s.exposure_us, steps[i].exposure_us);
        assert_int_equal(s.period_us, steps[i].period_us);
    }
    /* length inconsistent with count */
    assert_int_equal(proto_seq_chunk_decode(buf, len - 1, &c), PROTO_ERR_LENGTH);
    assert_int_equal(proto_seq_chunk_decode(buf, len + 1, &c), PROTO_ERR_LENGTH);
    assert_int_equal(proto_seq_chunk_decode(buf, 3, &c), PROTO_ERR_LENGTH);
    /* reserved step flag */
    buf[PROTO_CHUNK_HEADER_SIZE + 5 * PROTO_STEP_SIZE + 2] |= 0x40;
    assert_int_equal(proto_seq_chunk_decode(buf, len, &c), PROTO_ERR_FIELD);
    /* count zero / too many / wrapping first_step */
    assert_int_equal(proto_seq_chunk_encode(0, steps, 2, buf, sizeof buf, &len), PROTO_OK);
    buf[2] = 0;
    buf[3] = 0;
    assert_int_equal(proto_seq_chunk_decode(buf, 4, &c), PROTO_ERR_FIELD);
    assert_int_equal(proto_seq_chunk_encode(0xFFFF, steps, 2, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(proto_seq_chunk_decode(buf, len, &c), PROTO_ERR_FIELD);
    assert_int_equal(proto_seq_chunk_encode(0, steps, 0, buf, sizeof buf, &len), PROTO_ERR_FIELD);
    assert_int_equal(
        proto_seq_chunk_encode(0, steps, PROTO_MAX_CHUNK_STEPS + 1, buf, sizeof buf, &len),
        PROTO_ERR_FIELD);
    assert_int_equal(proto_seq_chunk_encode(0, NULL, 1, buf, sizeof buf, &len), PROTO_ERR_FIELD);
    len = PROTO_CHUNK_HEADER_SIZE + 3 * PROTO_STEP_SIZE;
    CHECK_SHORT(proto_seq_chunk_encode(0, steps, 3, buf, cap, &len));
}

static void seq_commit_and_steps_crc(void **state) {
    (void)state;
    proto_step_t s[3] = {{0, 7, 100, 1000}, {1, 7, 100, 1000}, {2, 7, 100, 1000}};
    uint32_t st = proto_crc32c_init();
    for (int i = 0; i < 3; i++)
        st = proto_steps_crc_update(st, &s[i]);
    uint32_t crc = proto_crc32c_final(st);
    uint8_t raw[36];
    for (int i = 0; i < 3; i++)
        proto_step_write(&s[i], raw + 12 * i);
    assert_int_equal(crc, proto_crc32c(raw, sizeof raw));
    proto_seq_commit_t m = {crc}, g;
    size_t len;
    assert_int_equal(proto_seq_commit_encode(&m, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(proto_seq_commit_decode(buf, len, &g), PROTO_OK);
    assert_int_equal(g.steps_crc, crc);
    assert_int_equal(proto_seq_commit_decode(buf, 2, &g), PROTO_ERR_LENGTH);
}

static void status_report(void **state) {
    (void)state;
    proto_status_report_t
        m = {{PROTO_OK, 0},  PROTO_STATE_RUNNING, PROTO_MODE_MASTER, PROTO_OK, 11, 12, 3, 40, 2, 1,
             123456789012ull},
        g;
    size_t len;
    assert_int_equal(proto_status_report_encode(&m, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(len, PROTO_STATUS_REPORT_SIZE);
    assert_int_equal(proto_status_report_decode(buf, len, &g), PROTO_OK);
    assert_int_equal(g.state, PROTO_STATE_RUNNING);
    assert_int_equal(g.current_step, 11);
    assert_int_equal(g.step_count, 12);
    assert_int_equal(g.loop, 3);
    assert_int_equal(g.events_produced, 40);
    assert_int_equal(g.events_lost, 2);
    assert_int_equal(g.strobe_missing, 1);
    assert_true(g.uptime_ticks == 123456789012ull);
    buf[4] = 5; /* state */
    assert_int_equal(proto_status_report_decode(buf, len, &g), PROTO_ERR_FIELD);
    buf[4] = 0;
    buf[5] = 3; /* mode */
    assert_int_equal(proto_status_report_decode(buf, len, &g), PROTO_ERR_FIELD);
    buf[5] = 0;
    buf[6] = 0xF0; /* fault code */
    assert_int_equal(proto_status_report_decode(buf, len, &g), PROTO_ERR_FIELD);
    assert_int_equal(proto_status_report_decode(buf, len - 1, &g), PROTO_ERR_LENGTH);
    m.state = 9;
    assert_int_equal(proto_status_report_encode(&m, buf, sizeof buf, &len), PROTO_ERR_FIELD);
    m.state = 0;
    len = PROTO_STATUS_REPORT_SIZE;
    CHECK_SHORT(proto_status_report_encode(&m, buf, cap, &len));
}

static void event_batch(void **state) {
    (void)state;
    proto_event_t ev[PROTO_MAX_EVENTS_PER_BATCH];
    for (uint16_t i = 0; i < PROTO_MAX_EVENTS_PER_BATCH; i++) {
        ev[i].timestamp = 0x100000000ull * i + 7;
        ev[i].loop = i / 10;
        ev[i].step = i;
        ev[i].pattern = (uint16_t)(i % 24);
        ev[i].flags = (i % 5) ? PROTO_EVT_STROBE_OK : PROTO_EVT_STROBE_MISSING;
        ev[i].strobe_delay = (uint16_t)(i * 3);
    }
    size_t len;
    assert_int_equal(
        proto_event_batch_encode(1000, ev, PROTO_MAX_EVENTS_PER_BATCH, buf, sizeof buf, &len),
        PROTO_OK);
    assert_true(len <= PROTO_MAX_PAYLOAD);
    proto_event_batch_t b;
    assert_int_equal(proto_event_batch_decode(buf, len, &b), PROTO_OK);
    assert_int_equal(b.first_index, 1000);
    assert_int_equal(b.count, PROTO_MAX_EVENTS_PER_BATCH);
    for (uint16_t i = 0; i < b.count; i++) {
        proto_event_t e;
        proto_batch_event(&b, i, &e);
        assert_true(e.timestamp == ev[i].timestamp);
        assert_int_equal(e.loop, ev[i].loop);
        assert_int_equal(e.step, ev[i].step);
        assert_int_equal(e.pattern, ev[i].pattern);
        assert_int_equal(e.flags, ev[i].flags);
        assert_int_equal(e.strobe_delay, ev[i].strobe_delay);
    }
    assert_int_equal(proto_event_batch_decode(buf, len - 1, &b), PROTO_ERR_LENGTH);
    assert_int_equal(proto_event_batch_decode(buf, 7, &b), PROTO_ERR_LENGTH);
    /* both strobe flags at once is contradictory */
    buf[PROTO_EVENT_HEADER_SIZE + 16] = PROTO_EVT_STROBE_OK | PROTO_EVT_STROBE_MISSING;
    assert_int_equal(proto_event_batch_decode(buf, len, &b), PROTO_ERR_FIELD);
    buf[PROTO_EVENT_HEADER_SIZE + 16] = 0x80; /* reserved */
    assert_int_equal(proto_event_batch_decode(buf, len, &b), PROTO_ERR_FIELD);
    buf[4] = 0;
    buf[5] = 0; /* count 0 */
    assert_int_equal(proto_event_batch_decode(buf, 8, &b), PROTO_ERR_FIELD);
    assert_int_equal(proto_event_batch_encode(0, ev, 0, buf, sizeof buf, &len), PROTO_ERR_FIELD);
    assert_int_equal(
        proto_event_batch_encode(0, ev, PROTO_MAX_EVENTS_PER_BATCH + 1, buf, sizeof buf, &len),
        PROTO_ERR_FIELD);
    len = PROTO_EVENT_HEADER_SIZE + 2 * PROTO_EVENT_SIZE;
    CHECK_SHORT(proto_event_batch_encode(0, ev, 2, buf, cap, &len));
}

static void event_loss(void **state) {
    (void)state;
    proto_event_loss_t m = {5, 100, 12}, g;
    size_t len;
    assert_int_equal(proto_event_loss_encode(&m, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(proto_event_loss_decode(buf, len, &g), PROTO_OK);
    assert_int_equal(g.lost, 5);
    assert_int_equal(g.first_lost_index, 100);
    assert_true(g.total_lost == 12);
    m.lost = 0;
    proto_event_loss_encode(&m, buf, sizeof buf, &len);
    assert_int_equal(proto_event_loss_decode(buf, len, &g), PROTO_ERR_FIELD);
    m.lost = 20; /* more than the total */
    proto_event_loss_encode(&m, buf, sizeof buf, &len);
    assert_int_equal(proto_event_loss_decode(buf, len, &g), PROTO_ERR_FIELD);
    assert_int_equal(proto_event_loss_decode(buf, 15, &g), PROTO_ERR_LENGTH);
}

static void log_message(void **state) {
    (void)state;
    const char *t = "clock: HSE failed, running on HSI";
    proto_log_t m = {PROTO_LOG_WARN, PROTO_ERR_CLOCK_FALLBACK, 99, t, (uint16_t)strlen(t)}, g;
    size_t len;
    assert_int_equal(proto_log_encode(&m, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(len, PROTO_LOG_HEADER_SIZE + strlen(t));
    assert_int_equal(proto_log_decode(buf, len, &g), PROTO_OK);
    assert_int_equal(g.level, PROTO_LOG_WARN);
    assert_int_equal(g.code, PROTO_ERR_CLOCK_FALLBACK);
    assert_int_equal(g.text_len, strlen(t));
    assert_memory_equal(g.text, t, g.text_len);
    buf[0] = 4;
    assert_int_equal(proto_log_decode(buf, len, &g), PROTO_ERR_FIELD);
    buf[0] = 1;
    buf[PROTO_LOG_HEADER_SIZE + 3] = 0; /* NUL in text */
    assert_int_equal(proto_log_decode(buf, len, &g), PROTO_ERR_FIELD);
    assert_int_equal(proto_log_decode(buf, 11, &g), PROTO_ERR_LENGTH);
    assert_int_equal(proto_log_decode(buf, PROTO_LOG_HEADER_SIZE + PROTO_LOG_MAX_TEXT + 1, &g),
                     PROTO_ERR_LENGTH);
    m.text_len = PROTO_LOG_MAX_TEXT + 1;
    assert_int_equal(proto_log_encode(&m, buf, sizeof buf, &len), PROTO_ERR_FIELD);
    m.text_len = 0;
    assert_int_equal(proto_log_encode(&m, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(proto_log_decode(buf, len, &g), PROTO_OK);
    assert_int_equal(g.text_len, 0);
    m.level = 7;
    assert_int_equal(proto_log_encode(&m, buf, sizeof buf, &len), PROTO_ERR_FIELD);
}

static void error_message(void **state) {
    (void)state;
    proto_error_t m = {PROTO_ERR_CRC, 0, 0xFFFF, 0}, g;
    size_t len;
    assert_int_equal(proto_error_encode(&m, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(len, PROTO_ERROR_SIZE);
    assert_int_equal(proto_error_decode(buf, len, &g), PROTO_OK);
    assert_int_equal(g.status, PROTO_ERR_CRC);
    assert_int_equal(g.ref_seq, 0xFFFF);
    buf[0] = 0;
    buf[1] = 0; /* OK is not an error */
    assert_int_equal(proto_error_decode(buf, len, &g), PROTO_ERR_FIELD);
    m.status = PROTO_OK;
    assert_int_equal(proto_error_encode(&m, buf, sizeof buf, &len), PROTO_ERR_FIELD);
    assert_int_equal(proto_error_decode(buf, 7, &g), PROTO_ERR_LENGTH);
}

static void seq_done(void **state) {
    (void)state;
    proto_seq_done_t m = {PROTO_ERR_LINK_TIMEOUT, 5, 2, 29, 1}, g;
    size_t len;
    assert_int_equal(proto_seq_done_encode(&m, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(proto_seq_done_decode(buf, len, &g), PROTO_OK);
    assert_int_equal(g.reason, PROTO_ERR_LINK_TIMEOUT);
    assert_int_equal(g.last_step, 5);
    assert_int_equal(g.events, 29);
    buf[0] = 0xEE;
    assert_int_equal(proto_seq_done_decode(buf, len, &g), PROTO_ERR_FIELD);
    assert_int_equal(proto_seq_done_decode(buf, len - 1, &g), PROTO_ERR_LENGTH);
}

static void assert_config_equal(const proto_config_t *a, const proto_config_t *b) {
    assert_int_equal(a->polarity, b->polarity);
    assert_int_equal(a->min_exposure_us, b->min_exposure_us);
    assert_int_equal(a->max_exposure_us, b->max_exposure_us);
    assert_int_equal(a->settle_us, b->settle_us);
    assert_int_equal(a->dead_time_us, b->dead_time_us);
    assert_int_equal(a->strobe_window_us, b->strobe_window_us);
    assert_int_equal(a->link_timeout_ms, b->link_timeout_ms);
    assert_int_equal(a->pattern_count, b->pattern_count);
    assert_int_equal(a->trig_pulse_us, b->trig_pulse_us);
}

static proto_config_t sample_config(void) {
    proto_config_t c = {(1u << PROTO_LINE_CAM_TRIG), 10, 1000000, 50, 20, 5000, 2000, 64, 10};
    return c;
}

static void config_messages(void **state) {
    (void)state;
    proto_config_t c = sample_config(), g;
    size_t len;
    uint16_t off = 0;
    assert_int_equal(proto_config_check(&c, &off), PROTO_OK);
    assert_int_equal(proto_config_encode(&c, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(len, PROTO_CONFIG_SIZE);
    assert_int_equal(proto_config_decode(buf, len, &g), PROTO_OK);
    assert_config_equal(&g, &c);
    buf[1] = 0x80; /* reserved polarity bit */
    assert_int_equal(proto_config_decode(buf, len, &g), PROTO_ERR_FIELD);
    assert_int_equal(proto_config_decode(buf, len - 1, &g), PROTO_ERR_LENGTH);
    c.polarity = 0x8000;
    assert_int_equal(proto_config_encode(&c, buf, sizeof buf, &len), PROTO_ERR_FIELD);
    /* every consistency rule names its field */
    proto_config_t k;
    k = sample_config();
    k.polarity = 0x4000;
    assert_int_equal(proto_config_check(&k, &off), PROTO_ERR_CONFIG);
    assert_int_equal(off, 0);
    k = sample_config();
    k.min_exposure_us = 0;
    assert_int_equal(proto_config_check(&k, &off), PROTO_ERR_CONFIG);
    assert_int_equal(off, 4);
    k = sample_config();
    k.max_exposure_us = 5;
    assert_int_equal(proto_config_check(&k, &off), PROTO_ERR_CONFIG);
    assert_int_equal(off, 8);
    k = sample_config();
    k.strobe_window_us = 0;
    assert_int_equal(proto_config_check(&k, &off), PROTO_ERR_CONFIG);
    assert_int_equal(off, 20);
    k = sample_config();
    k.pattern_count = 0;
    assert_int_equal(proto_config_check(&k, &off), PROTO_ERR_CONFIG);
    assert_int_equal(off, 28);
    k = sample_config();
    k.pattern_count = 257;
    assert_int_equal(proto_config_check(&k, &off), PROTO_ERR_CONFIG);
    assert_int_equal(off, 28);
    k = sample_config();
    k.trig_pulse_us = 0;
    assert_int_equal(proto_config_check(&k, &off), PROTO_ERR_CONFIG);
    assert_int_equal(off, 30);
    /* CONFIG response */
    proto_config_resp_t r = {{PROTO_OK, 0}, sample_config()}, rg;
    assert_int_equal(proto_config_resp_encode(&r, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(len, PROTO_CONFIG_RESP_SIZE);
    assert_int_equal(proto_config_resp_decode(buf, len, &rg), PROTO_OK);
    assert_config_equal(&rg.config, &r.config);
    buf[PROTO_RESULT_SIZE + 28] = 0;
    buf[PROTO_RESULT_SIZE + 29] = 0; /* pattern_count 0 in a device's answer */
    assert_int_equal(proto_config_resp_decode(buf, len, &rg), PROTO_ERR_FIELD);
    assert_int_equal(proto_config_resp_decode(buf, len - 1, &rg), PROTO_ERR_LENGTH);
}

static void reboot(void **state) {
    (void)state;
    proto_reboot_t m = {PROTO_REBOOT_KEY}, g;
    size_t len;
    assert_int_equal(proto_reboot_encode(&m, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(proto_reboot_decode(buf, len, &g), PROTO_OK);
    buf[0] ^= 1;
    assert_int_equal(proto_reboot_decode(buf, len, &g), PROTO_ERR_FIELD);
    assert_int_equal(proto_reboot_decode(buf, 3, &g), PROTO_ERR_LENGTH);
}

static void type_table(void **state) {
    (void)state;
    int requests = 0;
    for (unsigned t = 0; t <= 0xFF; t++) {
        if (proto_type_is_request((uint8_t)t))
            requests++;
        if (t >= 1 && t <= PROTO_MSG_MAX)
            assert_string_not_equal(proto_type_str((uint8_t)t), "?");
        else
            assert_string_equal(proto_type_str((uint8_t)t), "?");
    }
    assert_int_equal(requests, 11);
    assert_false(proto_type_is_request(PROTO_MSG_EVENT));
    assert_false(proto_type_is_request(PROTO_MSG_ERROR));
}

static void status_table(void **state) {
    (void)state;
    int known = 0;
    for (unsigned s = 0; s < 0x10000; s++) {
        const char *str = proto_status_str((proto_status_t)s);
        assert_non_null(str);
        if (proto_status_known((uint16_t)s)) {
            known++;
            assert_string_not_equal(str, "unknown status");
        }
    }
    assert_int_equal(known, 34);
    assert_string_equal(proto_status_str(PROTO_OK), "ok");
    assert_true(proto_status_known(PROTO_ERR_UNSUPPORTED));
    assert_true(proto_status_known(PROTO_ERR_VERSION));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(result_round_trip),
        cmocka_unit_test(hello_round_trip),
        cmocka_unit_test(info_round_trip_and_fields),
        cmocka_unit_test(ping_pong),
        cmocka_unit_test(seq_begin),
        cmocka_unit_test(seq_chunk),
        cmocka_unit_test(seq_commit_and_steps_crc),
        cmocka_unit_test(status_report),
        cmocka_unit_test(event_batch),
        cmocka_unit_test(event_loss),
        cmocka_unit_test(log_message),
        cmocka_unit_test(error_message),
        cmocka_unit_test(seq_done),
        cmocka_unit_test(config_messages),
        cmocka_unit_test(reboot),
        cmocka_unit_test(type_table),
        cmocka_unit_test(status_table),
    };
    return cmocka_run_group_tests_name("proto", tests, NULL, NULL);
}
