/*
 * fw_conformance: drives a trigger-controller firmware over a UNIX socket and checks the
 * protocol end to end: HELLO, configuration, upload and every validation error, START, events
 * for every step, STOP, busy rules, malformed frames, host-link silence and a client that
 * disappears mid-sequence. Target agnostic (the sim's socket or a QEMU chardev socket);
 * scenarios that need the simulator's clock or fault options are skipped on --target qemu.
 *
 *   fw_conformance --connect PATH [--target sim|qemu] [--scenario NAME] [--verbose]
 *                  [--bench-socket PATH] [--late-allowed]
 *
 * LATE steps fail the run in virtual time and on QEMU (whose clock the wrapper ties to executed
 * instructions); --late-allowed reports them only (a real-time target on a loaded host).
 *
 * Scenarios: basic (default), strobe-drop, loss, watchdog, slave, corrupt, timing-master,
 * timing-master-inverted, timing-slave, bench (reads the sim's --bench-socket stream),
 * persist-set / persist-check (sim --settings FILE across a restart). Each
 * sim-only scenario expects the simulator started with matching options (see
 * tests/firmware/run_sim_conformance.sh). Exit status 0 when every check passed.
 */
#define _GNU_SOURCE
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include "fringe/crc32c.h"
#include "fringe/proto.h"
#include "fw_client.h"
#include "fw_scenarios.h"

static fw_client_t cl;
static const char *sock_path, *bench_path;
static bool target_sim = true;
static bool late_allowed; /* --late-allowed: a real-time target on a loaded host */
static bool virtual_time;
static unsigned checks, failures;
static proto_info_t info;
static proto_event_t events[70000];

#define CHECK(cond, ...)                                                                           \
    do {                                                                                           \
        checks++;                                                                                  \
        if (!(cond)) {                                                                             \
            failures++;                                                                            \
            fprintf(stderr, "FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond);                        \
            fprintf(stderr, __VA_ARGS__);                                                          \
            fputc('\n', stderr);                                                                   \
        }                                                                                          \
    } while (0)

/* Evaluates `expr` (a request) exactly once. */
#define CHECK_RESULT(expr, st, det)                                                                \
    do {                                                                                           \
        proto_result_t r_ = (expr);                                                                \
        CHECK(r_.status == (st) && r_.detail == (det), "got status %u (%s) detail %u, want %u/%u", \
              r_.status, proto_status_str((proto_status_t)r_.status), r_.detail, (unsigned)(st),   \
              (unsigned)(det));                                                                    \
    } while (0)

static const uint16_t ALL = PROTO_STEP_SET_INDEX | PROTO_STEP_PROJ_TRIG | PROTO_STEP_CAMERA;

/* Timing of the generic run scenarios: short in virtual time, human-scale in real time. */
typedef struct {
    uint32_t settle, dead, exposure, period, window, steps;
} timing_t;

static timing_t timing(void) {
    if (virtual_time)
        return (timing_t){20, 10, 100, 200, 40, 500};
    return (timing_t){2000, 5000, 3000, 12000, 1500, 20};
}

static proto_config_t base_config(void) {
    timing_t t = timing();
    proto_config_t c = {.polarity = 0,
                        .min_exposure_us = 10,
                        .max_exposure_us = 1000000,
                        .settle_us = t.settle,
                        .dead_time_us = t.dead,
                        .strobe_window_us = t.window,
                        .link_timeout_ms = 0,
                        .pattern_count = 256,
                        .trig_pulse_us = 2};
    return c;
}

static void configure(const proto_config_t *c) {
    proto_result_t r = fw_config_set(&cl, c);
    CHECK_RESULT(r, PROTO_OK, 0);
}

static void fill_steps(proto_step_t *s, unsigned n, uint16_t flags) {
    timing_t t = timing();
    for (unsigned i = 0; i < n; i++)
        s[i] = (proto_step_t){.pattern = (uint16_t)(i % 256),
                              .flags = flags,
                              .exposure_us = t.exposure,
                              .period_us = t.period};
}

static int reconnect(void) {
    fw_close(&cl);
    if (fw_connect(&cl, sock_path, 5000) != 0)
        return -1;
    cl.events = events;
    cl.events_cap = sizeof events / sizeof events[0];
    return 0;
}

static void expect_idle_ok(void) {
    proto_status_report_t st;
    proto_result_t r = fw_status(&cl, &st);
    CHECK_RESULT(r, PROTO_OK, 0);
    CHECK(st.state == PROTO_STATE_ARMED || st.state == PROTO_STATE_IDLE, "state %u", st.state);
}

/* ---------------------------------------------------------------- basic ---- */

static void sc_hello(void) {
    proto_result_t r = fw_hello(&cl, &info);
    CHECK_RESULT(r, PROTO_OK, 0);
    CHECK(info.proto_version == PROTO_VERSION, "version %u", info.proto_version);
    CHECK(info.max_steps >= 4096, "max_steps %u", info.max_steps);
    CHECK(info.timer_hz >= 1000000u, "timer_hz %u", info.timer_hz);
    CHECK((info.capabilities & (PROTO_CAP_MASTER | PROTO_CAP_SLAVE)) ==
              (PROTO_CAP_MASTER | PROTO_CAP_SLAVE),
          "capabilities 0x%x", info.capabilities);
    virtual_time = (info.capabilities & PROTO_CAP_VIRTUAL_TIME) != 0;
    /* the response echoes the seq and carries RESPONSE */
    fw_frame_t f;
    uint8_t b[2] = {0x00, 0x04};
    int seq = fw_send(&cl, PROTO_MSG_HELLO, b, 2);
    int got = 0;
    for (int i = 0; i < 50 && !got; i++)
        if (fw_recv(&cl, &f, 2000) == 1 && (f.h.flags & PROTO_FLAG_RESPONSE))
            got = 1;
    CHECK(got && f.h.seq == seq && f.h.type == PROTO_MSG_HELLO, "seq %u type %u", f.h.seq,
          f.h.type);
}

static void sc_ping(void) {
    fw_frame_t f;
    uint64_t last = 0;
    for (uint32_t i = 0; i < 3; i++) {
        uint8_t b[PROTO_PING_SIZE];
        size_t n = 0;
        proto_ping_t p = {.token = 0xA5A50000u + i};
        proto_ping_encode(&p, b, sizeof b, &n);
        int r = fw_request(&cl, PROTO_MSG_PING, b, n, &f, 3000);
        proto_pong_t pong;
        CHECK(r == 1 && proto_pong_decode(f.payload, f.len, &pong) == PROTO_OK, "no PONG");
        if (r == 1) {
            CHECK(pong.token == p.token, "token 0x%x", pong.token);
            CHECK(pong.device_ticks >= last, "device time went back");
            last = pong.device_ticks;
        }
    }
}

static void sc_config(void) {
    proto_config_t c = base_config(), got;
    c.settle_us += 3;
    configure(&c);
    proto_result_t r = fw_config_get(&cl, &got);
    CHECK_RESULT(r, PROTO_OK, 0);
    CHECK(c.polarity == got.polarity && c.min_exposure_us == got.min_exposure_us &&
              c.max_exposure_us == got.max_exposure_us && c.settle_us == got.settle_us &&
              c.dead_time_us == got.dead_time_us && c.strobe_window_us == got.strobe_window_us &&
              c.link_timeout_ms == got.link_timeout_ms && c.pattern_count == got.pattern_count &&
              c.trig_pulse_us == got.trig_pulse_us,
          "CONFIG_GET differs from CONFIG_SET");
    proto_config_t bad = c;
    bad.max_exposure_us = bad.min_exposure_us - 1;
    r = fw_config_set(&cl, &bad);
    CHECK_RESULT(r, PROTO_ERR_CONFIG, 8);
    uint8_t raw[10] = {0};
    fw_frame_t f;
    CHECK(fw_request(&cl, PROTO_MSG_CONFIG_SET, raw, sizeof raw, &f, 3000) == 1, "no answer");
    r = fw_result(&f);
    CHECK_RESULT(r, PROTO_ERR_LENGTH, PROTO_CONFIG_SIZE);
    c = base_config();
    configure(&c);
}

static void sc_validation(void) {
    static proto_step_t s[4200];
    fill_steps(s, 4200, ALL);
    timing_t t = timing();
    proto_config_t c = base_config();
    configure(&c);
    fw_frame_t f;
    uint8_t b[PROTO_MAX_PAYLOAD];
    size_t n = 0;
    proto_result_t r;
    /* START before anything */
    r = fw_simple(&cl, PROTO_MSG_SEQ_BEGIN); /* empty payload: wrong length */
    CHECK_RESULT(r, PROTO_ERR_LENGTH, PROTO_SEQ_BEGIN_SIZE);
    r = fw_upload(&cl, s, 0, PROTO_MODE_MASTER, 1, 0);
    CHECK_RESULT(r, PROTO_ERR_SEQ_EMPTY, 0);
    r = fw_upload(&cl, s, (uint16_t)(info.max_steps + 1), PROTO_MODE_MASTER, 1, 0);
    CHECK(r.status == PROTO_ERR_SEQ_TOO_LONG, "too long: status %u", r.status);
    r = fw_upload(&cl, s, 4096, PROTO_MODE_MASTER, 1, 0);
    CHECK_RESULT(r, PROTO_OK, 0);
    /* bad mode */
    proto_seq_begin_t m = {.step_count = 4, .mode = PROTO_MODE_MASTER, .loop_count = 1};
    proto_seq_begin_encode(&m, b, sizeof b, &n);
    b[2] = 9;
    fw_request(&cl, PROTO_MSG_SEQ_BEGIN, b, n, &f, 3000);
    r = fw_result(&f);
    CHECK(r.status == PROTO_ERR_MODE, "mode: status %u", r.status);
    /* chunks out of order, incomplete commit, CRC mismatch */
    m.mode = PROTO_MODE_MASTER;
    m.step_count = 10;
    proto_seq_begin_encode(&m, b, sizeof b, &n);
    fw_request(&cl, PROTO_MSG_SEQ_BEGIN, b, n, &f, 3000);
    CHECK_RESULT(fw_result(&f), PROTO_OK, 0);
    proto_seq_chunk_encode(2, s + 2, 3, b, sizeof b, &n);
    fw_request(&cl, PROTO_MSG_SEQ_CHUNK, b, n, &f, 3000);
    CHECK_RESULT(fw_result(&f), PROTO_ERR_SEQ_CHUNK, 0);
    proto_seq_chunk_encode(0, s, 4, b, sizeof b, &n);
    fw_request(&cl, PROTO_MSG_SEQ_CHUNK, b, n, &f, 3000);
    CHECK_RESULT(fw_result(&f), PROTO_OK, 0);
    proto_seq_chunk_encode(0, s, 4, b, sizeof b, &n);
    fw_request(&cl, PROTO_MSG_SEQ_CHUNK, b, n, &f, 3000);
    CHECK_RESULT(fw_result(&f), PROTO_ERR_SEQ_CHUNK, 4);
    proto_seq_commit_t cm = {.steps_crc = 0};
    proto_seq_commit_encode(&cm, b, sizeof b, &n);
    fw_request(&cl, PROTO_MSG_SEQ_COMMIT, b, n, &f, 3000);
    CHECK_RESULT(fw_result(&f), PROTO_ERR_SEQ_INCOMPLETE, 4);
    proto_seq_chunk_encode(4, s + 4, 6, b, sizeof b, &n);
    fw_request(&cl, PROTO_MSG_SEQ_CHUNK, b, n, &f, 3000);
    CHECK_RESULT(fw_result(&f), PROTO_OK, 0);
    cm.steps_crc = 0x12345678u;
    proto_seq_commit_encode(&cm, b, sizeof b, &n);
    fw_request(&cl, PROTO_MSG_SEQ_COMMIT, b, n, &f, 3000);
    CHECK_RESULT(fw_result(&f), PROTO_ERR_SEQ_CRC, 0);
    r = fw_simple(&cl, PROTO_MSG_START);
    CHECK_RESULT(r, PROTO_ERR_NOT_READY, 0);
    /* limits, each naming its step */
    fill_steps(s, 20, ALL);
    s[11].exposure_us = c.min_exposure_us - 1;
    r = fw_upload(&cl, s, 20, PROTO_MODE_MASTER, 1, 0);
    CHECK_RESULT(r, PROTO_ERR_EXPOSURE, 11);
    fill_steps(s, 20, ALL);
    s[13].period_us = t.settle + t.exposure + t.dead - 1;
    r = fw_upload(&cl, s, 20, PROTO_MODE_MASTER, 1, 0);
    CHECK_RESULT(r, PROTO_ERR_PERIOD, 13);
    fill_steps(s, 20, ALL);
    s[17].pattern = c.pattern_count;
    r = fw_upload(&cl, s, 20, PROTO_MODE_MASTER, 1, 0);
    CHECK_RESULT(r, PROTO_ERR_PATTERN, 17);
    fill_steps(s, 20, ALL);
    s[5].flags = PROTO_STEP_WAIT_VSYNC;
    r = fw_upload(&cl, s, 20, PROTO_MODE_MASTER, 1, 1000);
    CHECK_RESULT(r, PROTO_ERR_STEP_FLAGS, 5);
}

static void sc_run(void) {
    timing_t t = timing();
    static proto_step_t s[1000];
    fill_steps(s, t.steps, ALL);
    for (unsigned i = 0; i < t.steps; i++)
        s[i].exposure_us = t.exposure - (i % 7u);
    const uint32_t loops = 2;
    proto_result_t r = fw_upload(&cl, s, (uint16_t)t.steps, PROTO_MODE_MASTER, loops, 0);
    CHECK_RESULT(r, PROTO_OK, 0);
    fw_reset_collect(&cl);
    r = fw_simple(&cl, PROTO_MSG_START);
    CHECK_RESULT(r, PROTO_OK, 0);
    CHECK(fw_wait_done(&cl, 20000) == 1, "no SEQ_DONE");
    uint64_t want = (uint64_t)t.steps * loops;
    CHECK(cl.done_msg.reason == PROTO_OK, "reason %u", cl.done_msg.reason);
    CHECK(cl.done_msg.events == want, "SEQ_DONE events %u, want %llu", cl.done_msg.events,
          (unsigned long long)want);
    CHECK(cl.events_n == want, "received %llu records, want %llu", (unsigned long long)cl.events_n,
          (unsigned long long)want);
    CHECK(cl.index_gaps == 0 && cl.index_errors == 0 && cl.lost_reported == 0,
          "gaps %llu errors %llu lost %llu", (unsigned long long)cl.index_gaps,
          (unsigned long long)cl.index_errors, (unsigned long long)cl.lost_reported);
    unsigned bad_order = 0, bad_dt = 0, unconfirmed = 0, late = 0;
    uint64_t ticks_per_us = info.timer_hz / 1000000u;
    for (uint64_t i = 0; i < cl.events_n && i < want; i++) {
        const proto_event_t *e = &events[i];
        if (e->step != i % t.steps || e->loop != i / t.steps || e->pattern != s[e->step].pattern)
            bad_order++;
        /* A step moved by a late core (real time on a loaded host) is flagged, never silent. */
        late += (e->flags & PROTO_EVT_LATE) != 0;
        if (!(e->flags & PROTO_EVT_STROBE_OK) && !(e->flags & PROTO_EVT_LATE))
            unconfirmed++;
        if (i > 0 && !(e->flags & PROTO_EVT_LATE) &&
            e->timestamp - events[i - 1].timestamp != (uint64_t)t.period * ticks_per_us)
            bad_dt++;
    }
    CHECK(bad_order == 0, "%u records out of order", bad_order);
    CHECK(bad_dt == 0, "%u trigger intervals differ from the period", bad_dt);
    if (virtual_time || (!target_sim && !late_allowed))
        CHECK(late == 0, "%u steps late", late);
    if (target_sim)
        CHECK(unconfirmed == 0, "%u exposures unconfirmed by the simulated camera", unconfirmed);
    expect_idle_ok();
}

static void sc_wait_vsync(void) {
    /* The simulated projector answers PROJ_TRIG with PROJ_VSYNC (sim only). */
    timing_t t = timing();
    static proto_step_t s[64];
    fill_steps(s, 64, ALL | PROTO_STEP_WAIT_VSYNC);
    uint32_t delay = virtual_time ? 15 : 2000;
    for (unsigned i = 0; i < 64; i++)
        s[i].period_us = t.period + delay + 30;
    proto_result_t r = fw_upload(&cl, s, 64, PROTO_MODE_MASTER, 1, delay);
    CHECK_RESULT(r, PROTO_OK, 0);
    fw_reset_collect(&cl);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    CHECK(fw_wait_done(&cl, 20000) == 1, "no SEQ_DONE");
    unsigned vs = 0, ok = 0, late = 0;
    for (uint64_t i = 0; i < cl.events_n && i < 64; i++) {
        bool is_late = (events[i].flags & PROTO_EVT_LATE) != 0;
        late += is_late;
        vs += (events[i].flags & PROTO_EVT_VSYNC) != 0;
        ok += (events[i].flags & PROTO_EVT_STROBE_OK) != 0 || is_late;
    }
    CHECK(cl.events_n == 64 && vs == 64 && ok == 64,
          "records %llu, vsync %u, confirmed or flagged late %u", (unsigned long long)cl.events_n,
          vs, ok);
    if (virtual_time)
        CHECK(late == 0, "%u steps late in virtual time", late);
}

static void sc_busy_and_stop(void) {
    static proto_step_t s[8];
    fill_steps(s, 8, ALL);
    proto_result_t r = fw_upload(&cl, s, 8, PROTO_MODE_MASTER, 0, 0); /* until STOP */
    CHECK_RESULT(r, PROTO_OK, 0);
    fw_reset_collect(&cl);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_ERR_BUSY, 0);
    uint8_t b[PROTO_SEQ_BEGIN_SIZE];
    size_t n = 0;
    proto_seq_begin_t m = {.step_count = 4, .mode = PROTO_MODE_MASTER, .loop_count = 1};
    proto_seq_begin_encode(&m, b, sizeof b, &n);
    fw_frame_t f;
    fw_request(&cl, PROTO_MSG_SEQ_BEGIN, b, n, &f, 3000);
    CHECK_RESULT(fw_result(&f), PROTO_ERR_BUSY, 0);
    proto_config_t c = base_config();
    CHECK_RESULT(fw_config_set(&cl, &c), PROTO_ERR_BUSY, 0);
    proto_status_report_t st;
    fw_status(&cl, &st);
    CHECK(st.state == PROTO_STATE_RUNNING, "state %u while running", st.state);
    fw_pump(&cl, 100);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_STOP), PROTO_OK, 0);
    CHECK(fw_wait_done(&cl, 5000) == 1, "no SEQ_DONE after STOP");
    CHECK(cl.done_msg.reason == PROTO_OK, "reason %u", cl.done_msg.reason);
    fw_status(&cl, &st);
    CHECK(st.state == PROTO_STATE_ARMED, "state %u after STOP", st.state);
    /* the sequence stays committed: START again, STOP again */
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_STOP), PROTO_OK, 0);
    fw_wait_done(&cl, 5000);
}

/* Collects traffic until an ERROR arrives (or `ms` pass): a slow link answers late. */
static void wait_error(int ms) {
    uint64_t end = fw_ms() + (uint64_t)ms;
    fw_frame_t f;
    unsigned before = cl.errors;
    while (cl.errors == before && fw_ms() < end)
        if (fw_recv(&cl, &f, (int)(end - fw_ms())) < 0)
            return;
}

/* Sends one frame and waits for the ERROR naming it (ref_seq = its seq). Checks the ERROR is
 * unsolicited with a running seq (PROTOCOL.md §4.12). */
static bool send_for_error(const proto_header_t *h, const void *payload, size_t len,
                           proto_error_t *out) {
    memset(out, 0, sizeof *out);
    if (fw_send_hdr(&cl, h, payload, len) < 0)
        return false;
    fw_frame_t f;
    uint64_t end = fw_ms() + 3000;
    while (fw_ms() < end) {
        if (fw_recv(&cl, &f, (int)(end - fw_ms())) != 1)
            continue;
        if (f.h.flags & PROTO_FLAG_RESPONSE) {
            CHECK(!(f.h.seq == h->seq && f.h.type == h->type), "type 0x%02x answered, not refused",
                  h->type);
            continue;
        }
        if (f.h.type == PROTO_MSG_ERROR && proto_error_decode(f.payload, f.len, out) == PROTO_OK &&
            out->ref_seq == h->seq) {
            CHECK((f.h.flags & PROTO_FLAG_UNSOLICITED) != 0, "ERROR without UNSOLICITED");
            return true;
        }
    }
    return false;
}

/* COBS-encodes header + payload + CRC by hand: the library refuses to build an oversized frame. */
static size_t raw_frame(const proto_header_t *h, uint16_t length_field, const uint8_t *payload,
                        size_t n, uint8_t *out, size_t cap) {
    static uint8_t raw[PROTO_MAX_RAW_FRAME + 64];
    proto_header_t hh = *h;
    hh.length = length_field;
    proto_header_write(&hh, raw);
    memcpy(raw + PROTO_HEADER_SIZE, payload, n);
    uint32_t crc = proto_crc32c(raw, PROTO_HEADER_SIZE + n);
    for (unsigned i = 0; i < 4; i++)
        raw[PROTO_HEADER_SIZE + n + i] = (uint8_t)(crc >> (8 * i));
    size_t len = 0;
    out[0] = 0;
    if (proto_cobs_encode(raw, PROTO_HEADER_SIZE + n + 4, out + 1, cap - 2, &len) != PROTO_OK)
        return 0;
    out[1 + len] = 0;
    return len + 2;
}

/* B.1: a payload over 1024 bytes (by its length field or its bytes) is refused with TOO_BIG
 * naming the frame; 1024 bytes (a PING with trailing bytes) are answered. */
static void sc_oversize(void) {
    static uint8_t pay[PROTO_MAX_PAYLOAD + 8], fr[PROTO_MAX_ENCODED_FRAME + 64];
    memset(pay, 0x3C, sizeof pay);
    proto_header_t h = {.version = PROTO_VERSION, .type = PROTO_MSG_PING, .seq = 610};
    const struct {
        uint16_t length;
        size_t bytes;
        proto_status_t want;
    } cases[] = {{1025, 1025, PROTO_ERR_TOO_BIG}, {1026, 1026, PROTO_ERR_TOO_BIG},
                 {1025, 1024, PROTO_ERR_TOO_BIG}, {0xFFFF, 16, PROTO_ERR_TOO_BIG},
                 {1024, 1025, PROTO_ERR_TOO_BIG}, {8, 4, PROTO_ERR_TRUNCATED},
                 {4, 8, PROTO_ERR_LENGTH}};
    for (unsigned i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        h.seq = (uint16_t)(610 + i);
        size_t n = raw_frame(&h, cases[i].length, pay, cases[i].bytes, fr, sizeof fr);
        fw_reset_collect(&cl);
        fw_send_raw(&cl, fr, n);
        wait_error(3000);
        /* CRC good: the header is trustworthy, so the ERROR names the frame's seq and type */
        CHECK(cl.errors == 1 && cl.last_error.status == cases[i].want &&
                  cl.last_error.ref_seq == h.seq && cl.last_error.ref_type == PROTO_MSG_PING,
              "length field %u, %zu bytes: errors %u status %u ref_seq %u (want %u, seq %u)",
              cases[i].length, cases[i].bytes, cl.errors, cl.last_error.status,
              cl.last_error.ref_seq, cases[i].want, h.seq);
    }
    /* exactly 1024 bytes: a PING with 1020 trailing bytes is a PING */
    fw_frame_t f;
    proto_pong_t pong;
    CHECK(fw_request(&cl, PROTO_MSG_PING, pay, PROTO_MAX_PAYLOAD, &f, 3000) == 1 &&
              f.h.type == PROTO_MSG_PING &&
              proto_pong_decode(f.payload, f.len, &pong) == PROTO_OK && pong.token == 0x3C3C3C3Cu,
          "1024-byte PING not answered with PONG");
}

/* A valid payload of each request type, at its version-1 size (0 when it has no fields). */
static size_t sample_request(uint8_t type, uint8_t *b) {
    size_t n = 0;
    switch (type) {
        case PROTO_MSG_HELLO: {
            proto_hello_t m = {.host_max_payload = PROTO_MAX_PAYLOAD};
            proto_hello_encode(&m, b, 64, &n);
            break;
        }
        case PROTO_MSG_PING: {
            proto_ping_t m = {.token = 77};
            proto_ping_encode(&m, b, 64, &n);
            break;
        }
        case PROTO_MSG_SEQ_BEGIN: {
            proto_seq_begin_t m = {.step_count = 4, .mode = PROTO_MODE_MASTER, .loop_count = 1};
            proto_seq_begin_encode(&m, b, 64, &n);
            break;
        }
        case PROTO_MSG_SEQ_COMMIT: {
            proto_seq_commit_t m = {.steps_crc = 0};
            proto_seq_commit_encode(&m, b, 64, &n);
            break;
        }
        case PROTO_MSG_CONFIG_SET: {
            proto_config_t c = base_config();
            proto_config_encode(&c, b, 64, &n);
            break;
        }
        case PROTO_MSG_REBOOT_BOOT:
            memset(b, 0, PROTO_REBOOT_SIZE); /* a wrong key: FIELD, no reboot */
            n = PROTO_REBOOT_SIZE;
            break;
        case PROTO_MSG_SEQ_CHUNK: {
            proto_step_t s = {.pattern = 1, .flags = ALL, .exposure_us = 100, .period_us = 20000};
            proto_seq_chunk_encode(0, &s, 1, b, 64, &n);
            break;
        }
        default:
            break;
    }
    return n;
}

static proto_result_t request_raw(uint8_t type, const uint8_t *b, size_t n) {
    fw_frame_t f;
    proto_result_t none = {0xFFFF, 0xFFFF};
    if (fw_request(&cl, type, b, n, &f, 3000) != 1)
        return none;
    return fw_result(&f);
}

/* B.2 and B.6, from the message list (the same list PROTOCOL.md §4.0 is checked against):
 * every fixed-size request one byte short is LENGTH with its size as detail, one byte long is
 * answered as if exact (trailing bytes ignored); an array request must match its count; every
 * device-only type and every unlisted code is refused with an unsolicited ERROR naming it. */
static void sc_message_table(void) {
    size_t count = 0;
    const proto_msg_info_t *tab = proto_msg_table(&count);
    CHECK(count == 16, "message list has %zu types", count);
    uint8_t b[256];
    for (size_t i = 0; i < count; i++) {
        const proto_msg_info_t *m = &tab[i];
        if (m->dir != PROTO_DIR_REQUEST)
            continue;
        if (m->layout == PROTO_LAYOUT_FIXED) {
            if (m->size > 0) {
                memset(b, 0, sizeof b);
                proto_result_t r = request_raw(m->type, b, m->size - 1u);
                CHECK(r.status == PROTO_ERR_LENGTH && r.detail == m->size,
                      "%s, %u bytes: status %u detail %u, want LENGTH %u", m->name, m->size - 1u,
                      r.status, r.detail, m->size);
            }
            size_t n = sample_request(m->type, b);
            CHECK(n == m->size, "%s sample %zu bytes, list says %u", m->name, n, m->size);
            proto_result_t exact = request_raw(m->type, b, n);
            b[n] = 0xA5;
            proto_result_t longer = request_raw(m->type, b, n + 1);
            CHECK(exact.status == longer.status && exact.detail == longer.detail &&
                      exact.status != 0xFFFF,
                  "%s: %zu bytes -> %u/%u, one trailing byte -> %u/%u", m->name, n, exact.status,
                  exact.detail, longer.status, longer.detail);
        } else {
            size_t n = sample_request(m->type, b);
            b[n] = 0;
            proto_result_t r = request_raw(m->type, b, n + 1);
            CHECK(r.status == PROTO_ERR_LENGTH && r.detail == n,
                  "%s with a trailing byte: status %u detail %u, want LENGTH %zu", m->name,
                  r.status, r.detail, n);
        }
        /* a request's type flagged as a response is the wrong direction */
        proto_header_t h = {.version = PROTO_VERSION,
                            .type = m->type,
                            .seq = (uint16_t)(700 + m->type),
                            .flags = PROTO_FLAG_RESPONSE};
        proto_error_t e;
        CHECK(send_for_error(&h, NULL, 0, &e) && e.status == PROTO_ERR_DIRECTION &&
                  e.ref_type == m->type,
              "%s flagged RESPONSE: status %u", m->name, e.status);
    }
    for (unsigned t = 0; t < 256; t++) {
        const proto_msg_info_t *m = proto_msg_info((uint8_t)t);
        if (m && m->dir == PROTO_DIR_REQUEST)
            continue;
        if (!m && t > PROTO_MSG_MAX + 3u && t != 0xFF && t % 37u != 0)
            continue; /* a sample of the unlisted codes */
        proto_header_t h = {
            .version = PROTO_VERSION, .type = (uint8_t)t, .seq = (uint16_t)(800 + t)};
        proto_error_t e;
        proto_status_t want = m ? PROTO_ERR_DIRECTION : PROTO_ERR_UNKNOWN_TYPE;
        CHECK(send_for_error(&h, NULL, 0, &e) && e.status == want && e.ref_type == t,
              "type 0x%02x: status %u, want %u", t, e.status, want);
    }
    CHECK_RESULT(fw_hello(&cl, NULL), PROTO_OK, 0);
}

/* B.3: field errors name the offending field's byte offset. */
static void sc_field_offsets(void) {
    uint8_t b[PROTO_MAX_PAYLOAD];
    size_t n = 0;
    proto_seq_begin_t m = {.step_count = 4, .mode = PROTO_MODE_MASTER, .loop_count = 1};
    proto_seq_begin_encode(&m, b, sizeof b, &n);
    CHECK_RESULT(request_raw(PROTO_MSG_SEQ_BEGIN, b, n), PROTO_OK, 0);
    static proto_step_t s[4];
    fill_steps(s, 4, ALL);
    proto_seq_chunk_encode(0, s, 4, b, sizeof b, &n);
    b[2] = 0; /* count 0 */
    b[3] = 0;
    CHECK_RESULT(request_raw(PROTO_MSG_SEQ_CHUNK, b, n), PROTO_ERR_FIELD, 2);
    proto_seq_chunk_encode(0, s, 4, b, sizeof b, &n);
    b[2] = 86; /* count over 85 */
    CHECK_RESULT(request_raw(PROTO_MSG_SEQ_CHUNK, b, n), PROTO_ERR_FIELD, 2);
    proto_seq_chunk_encode(0, s, 4, b, sizeof b, &n);
    b[4 + 2 * 12 + 2] |= 0x40; /* reserved flag in step 2 */
    CHECK_RESULT(request_raw(PROTO_MSG_SEQ_CHUNK, b, n), PROTO_ERR_FIELD, 30);
    proto_seq_chunk_encode(0, s, 4, b, sizeof b, &n);
    b[4 + 3 * 12 + 3] = 0x80; /* reserved flag (high byte) in step 3 */
    CHECK_RESULT(request_raw(PROTO_MSG_SEQ_CHUNK, b, n), PROTO_ERR_FIELD, 42);
    proto_seq_begin_encode(&m, b, sizeof b, &n);
    b[2] = 2; /* mode */
    CHECK_RESULT(request_raw(PROTO_MSG_SEQ_BEGIN, b, n), PROTO_ERR_MODE, 2);
    uint8_t hello[2] = {63, 0};
    CHECK_RESULT(request_raw(PROTO_MSG_HELLO, hello, 2), PROTO_ERR_FIELD, 0);
    proto_config_t c = base_config();
    proto_config_encode(&c, b, sizeof b, &n);
    b[1] = 0x80; /* reserved polarity bit 15 */
    CHECK_RESULT(request_raw(PROTO_MSG_CONFIG_SET, b, n), PROTO_ERR_CONFIG, 0);
    c.trig_pulse_us = 0;
    CHECK_RESULT(fw_config_set(&cl, &c), PROTO_ERR_CONFIG, 30);
    CHECK_RESULT(fw_upload(&cl, s, (uint16_t)(info.max_steps + 1), PROTO_MODE_MASTER, 1, 0),
                 PROTO_ERR_SEQ_TOO_LONG, info.max_steps);
}

/* B.5: the device's own defaults run in master mode; the dead-time floor is INFO notice_us and
 * a dead time below it is refused with CONFIG, detail 16 (PROTOCOL.md §4.5). */
static proto_config_t defaults;
static bool have_defaults;

static void sc_defaults(void) {
    CHECK(have_defaults, "no CONFIG_GET at connect");
    CHECK(info.notice_us > 0, "INFO notice_us is 0");
    CHECK(defaults.dead_time_us >= info.notice_us, "default dead time %u < notice %u",
          defaults.dead_time_us, info.notice_us);
    configure(&defaults);
    static proto_step_t s[16];
    uint32_t exposure = defaults.min_exposure_us < 100 ? 100 : defaults.min_exposure_us;
    uint32_t period = defaults.settle_us + exposure + defaults.dead_time_us;
    if (period < defaults.settle_us + defaults.trig_pulse_us + defaults.dead_time_us)
        period = defaults.settle_us + defaults.trig_pulse_us + defaults.dead_time_us;
    for (unsigned i = 0; i < 16; i++)
        s[i] = (proto_step_t){
            .pattern = (uint16_t)i, .flags = ALL, .exposure_us = exposure, .period_us = period};
    const unsigned loops = 4;
    CHECK_RESULT(fw_upload(&cl, s, 16, PROTO_MODE_MASTER, loops, 0), PROTO_OK, 0);
    fw_reset_collect(&cl);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    CHECK(fw_wait_done(&cl, 20000) == 1, "no SEQ_DONE");
    CHECK(cl.done_msg.reason == PROTO_OK, "defaults: run ended with %u (%s)", cl.done_msg.reason,
          proto_status_str((proto_status_t)cl.done_msg.reason));
    unsigned late = 0, late_first = 0;
    for (uint64_t i = 0; i < cl.events_n; i++)
        if (events[i].flags & PROTO_EVT_LATE) {
            late++;
            late_first += i < 16;
        }
    CHECK(cl.events_n == 16u * loops, "defaults: %llu records", (unsigned long long)cl.events_n);
    /* B.4: the first steps are as robust as the rest (reported per run, asserted on QEMU and in
     * virtual time; the real-time sim on a loaded host may be preempted for milliseconds) */
    printf("fw_conformance: defaults run: %u of %u steps LATE (%u in the first loop)\n", late,
           16u * loops, late_first);
    if (virtual_time || (!target_sim && !late_allowed))
        CHECK(late == 0, "defaults: %u steps LATE (%u in the first loop)", late, late_first);
    /* below the notice: refused at commit with the documented status and detail */
    proto_config_t c = defaults;
    c.dead_time_us = info.notice_us - 1;
    configure(&c);
    CHECK_RESULT(fw_upload(&cl, s, 16, PROTO_MODE_MASTER, 1, 0), PROTO_ERR_CONFIG, 16);
    configure(&defaults);
}

static void sc_malformed(void) {
    static uint8_t fr[PROTO_MAX_ENCODED_FRAME + 64];
    size_t n = 0;
    proto_header_t h = {.version = PROTO_VERSION, .type = PROTO_MSG_STATUS, .seq = 500};
    fw_frame_t f;
    /* bad CRC */
    fw_reset_collect(&cl);
    proto_frame_encode(&h, NULL, 0, fr, sizeof fr, &n);
    fr[2] ^= 0x20;
    fw_send_raw(&cl, fr, n);
    wait_error(3000);
    CHECK(cl.errors >= 1 && cl.last_error.status == PROTO_ERR_CRC, "CRC: errors %u status %u",
          cl.errors, cl.last_error.status);
    /* too big */
    fw_reset_collect(&cl);
    memset(fr, 0x5A, sizeof fr);
    fw_send_raw(&cl, fr, sizeof fr);
    uint8_t z = 0;
    fw_send_raw(&cl, &z, 1);
    wait_error(3000);
    CHECK(cl.errors >= 1 && cl.last_error.status == PROTO_ERR_TOO_BIG, "too big: status %u",
          cl.last_error.status);
    /* truncated */
    fw_reset_collect(&cl);
    uint8_t tiny[] = {0x03, 0x01, 0x02, 0x00};
    fw_send_raw(&cl, tiny, sizeof tiny);
    wait_error(3000);
    CHECK(cl.errors >= 1 && cl.last_error.status == PROTO_ERR_TRUNCATED, "truncated: %u",
          cl.last_error.status);
    /* unsupported version, unknown type, wrong direction: ERROR answers with the seq */
    h.version = 7;
    h.seq = 501;
    fw_send_hdr(&cl, &h, NULL, 0);
    fw_reset_collect(&cl);
    wait_error(3000);
    CHECK(cl.last_error.status == PROTO_ERR_VERSION && cl.last_error.ref_seq == 501,
          "version: status %u ref_seq %u", cl.last_error.status, cl.last_error.ref_seq);
    CHECK(cl.last_error.detail == 7, "version: detail %u, want the frame's version 7",
          cl.last_error.detail);
    h.version = PROTO_VERSION;
    h.type = 0x6E;
    h.seq = 502;
    proto_error_t e;
    CHECK(send_for_error(&h, NULL, 0, &e) && e.status == PROTO_ERR_UNKNOWN_TYPE &&
              e.ref_type == 0x6E,
          "unknown type not answered (status %u)", e.status);
    h.type = PROTO_MSG_EVENT;
    h.seq = 503;
    CHECK(send_for_error(&h, NULL, 0, &e) && e.status == PROTO_ERR_DIRECTION,
          "direction not answered (status %u)", e.status);
    (void)f;
    /* and the link still works */
    CHECK_RESULT(fw_hello(&cl, NULL), PROTO_OK, 0);
}

static void sc_silence(void) {
    proto_config_t c = base_config();
    c.link_timeout_ms = 300;
    configure(&c);
    static proto_step_t s[8];
    fill_steps(s, 8, ALL);
    CHECK_RESULT(fw_upload(&cl, s, 8, PROTO_MODE_MASTER, 0, 0), PROTO_OK, 0);
    fw_reset_collect(&cl);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    CHECK(fw_wait_done(&cl, 10000) == 1, "no SEQ_DONE after link silence");
    CHECK(cl.done_msg.reason == PROTO_ERR_LINK_TIMEOUT, "reason %u", cl.done_msg.reason);
    fw_pump(&cl, 100);
    CHECK(cl.errors >= 1 && cl.last_error.status == PROTO_ERR_LINK_TIMEOUT, "ERROR %u",
          cl.last_error.status);
    proto_status_report_t st;
    fw_status(&cl, &st);
    CHECK(st.state == PROTO_STATE_FAULT && st.fault == PROTO_ERR_LINK_TIMEOUT, "state %u fault %u",
          st.state, st.fault);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_ERR_STATE, PROTO_ERR_LINK_TIMEOUT);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_STOP), PROTO_OK, 0);
    fw_status(&cl, &st);
    CHECK(st.state == PROTO_STATE_ARMED, "state %u after STOP", st.state);
    c.link_timeout_ms = 0;
    configure(&c);
}

/* B.6: host slack well inside link_timeout_ms never trips it, even in virtual time (whose clock
 * may run many times faster than the host's): 150 ms pauses under a 300 ms limit. */
static void sc_host_slack(void) {
    proto_config_t c = base_config();
    c.link_timeout_ms = 300;
    configure(&c);
    static proto_step_t s[8];
    fill_steps(s, 8, ALL);
    CHECK_RESULT(fw_upload(&cl, s, 8, PROTO_MODE_MASTER, 0, 0), PROTO_OK, 0);
    fw_reset_collect(&cl);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    for (int i = 0; i < 5; i++) {
        usleep(150 * 1000);
        proto_status_report_t st;
        CHECK_RESULT(fw_status(&cl, &st), PROTO_OK, 0);
        CHECK(st.state == PROTO_STATE_RUNNING, "after %d x 150 ms of host slack: state %u fault %u",
              i + 1, st.state, st.fault);
    }
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_STOP), PROTO_OK, 0);
    CHECK(fw_wait_done(&cl, 5000) == 1 && cl.done_msg.reason == PROTO_OK, "SEQ_DONE reason %u",
          cl.done_msg.reason);
    c.link_timeout_ms = 0;
    configure(&c);
}

static void sc_disconnect(void) {
    proto_config_t c = base_config();
    c.link_timeout_ms = 300;
    configure(&c);
    static proto_step_t s[8];
    fill_steps(s, 8, ALL);
    CHECK_RESULT(fw_upload(&cl, s, 8, PROTO_MODE_MASTER, 0, 0), PROTO_OK, 0);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    fw_pump(&cl, 50);
    fw_close(&cl); /* the host vanishes mid-sequence */
    usleep(800 * 1000);
    CHECK(reconnect() == 0, "cannot reconnect");
    fw_pump(&cl, 200);
    proto_status_report_t st;
    proto_result_t r = fw_status(&cl, &st);
    CHECK_RESULT(r, PROTO_OK, 0);
    CHECK(st.state == PROTO_STATE_FAULT && st.fault == PROTO_ERR_LINK_TIMEOUT,
          "after disconnect: state %u fault %u", st.state, st.fault);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_STOP), PROTO_OK, 0);
    CHECK_RESULT(fw_hello(&cl, NULL), PROTO_OK, 0);
    c.link_timeout_ms = 0;
    configure(&c);
}

/* ------------------------------------------------------------ sim-only ---- */

static void sc_strobe_drop(void) {
    /* sim --drop-strobe-every 4 */
    static proto_step_t s[40];
    fill_steps(s, 40, ALL);
    CHECK_RESULT(fw_upload(&cl, s, 40, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
    fw_reset_collect(&cl);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    CHECK(fw_wait_done(&cl, 20000) == 1, "no SEQ_DONE");
    unsigned missing = 0, wrong = 0;
    for (uint64_t i = 0; i < cl.events_n && i < 40; i++) {
        bool miss = (events[i].flags & PROTO_EVT_STROBE_MISSING) != 0;
        missing += miss;
        if (miss != (i % 4 == 3))
            wrong++;
    }
    CHECK(cl.events_n == 40, "records %llu", (unsigned long long)cl.events_n);
    CHECK(missing == 10 && wrong == 0, "missing %u, misattributed %u", missing, wrong);
    CHECK(cl.done_msg.strobe_missing == 10, "SEQ_DONE strobe_missing %u",
          cl.done_msg.strobe_missing);
    proto_status_report_t st;
    fw_status(&cl, &st);
    CHECK(st.strobe_missing >= 10, "STATUS strobe_missing %u", st.strobe_missing);
}

static void sc_loss(void) {
    /* sim --link-bytes-per-s 20000: records outrun the link, the loss is counted */
    proto_config_t c = base_config();
    c.settle_us = 10;
    c.dead_time_us = 10;
    configure(&c);
    static proto_step_t s[1];
    s[0] = (proto_step_t){.pattern = 1, .flags = ALL, .exposure_us = 20, .period_us = 50};
    CHECK_RESULT(fw_upload(&cl, s, 1, PROTO_MODE_MASTER, 4000, 0), PROTO_OK, 0);
    fw_reset_collect(&cl);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    CHECK(fw_wait_done(&cl, 30000) == 1, "no SEQ_DONE");
    fw_pump(&cl, 1500); /* the rest of the log, at link speed */
    proto_status_report_t st;
    fw_status(&cl, &st);
    CHECK(cl.lost_reported > 0, "nothing lost (is --link-bytes-per-s set?)");
    CHECK(cl.events_n + cl.lost_reported == 4000, "received %llu + lost %llu != 4000",
          (unsigned long long)cl.events_n, (unsigned long long)cl.lost_reported);
    /* Gaps in the running index (inside the stream and after its last record) are the loss. */
    uint64_t trailing = 4000u - cl.next_index;
    CHECK(cl.index_gaps + trailing == cl.lost_reported && cl.index_errors == 0,
          "index gaps %llu + %llu, reported %llu", (unsigned long long)cl.index_gaps,
          (unsigned long long)trailing, (unsigned long long)cl.lost_reported);
    CHECK(st.events_lost == cl.lost_reported, "STATUS lost %u", st.events_lost);
}

static void sc_watchdog(void) {
    /* sim --stall-at-ms 50 --stall-ms 800: the core stops, the watchdog resets it */
    static proto_step_t s[4];
    fill_steps(s, 4, ALL);
    for (unsigned i = 0; i < 4; i++)
        s[i].period_us = 1000;
    CHECK_RESULT(fw_upload(&cl, s, 4, PROTO_MODE_MASTER, 0, 0), PROTO_OK, 0);
    fw_reset_collect(&cl);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    fw_frame_t f;
    uint64_t end = fw_ms() + 10000;
    while (fw_ms() < end && !(cl.errors && cl.last_error.status == PROTO_ERR_WATCHDOG))
        if (fw_recv(&cl, &f, 500) < 0)
            break;
    CHECK(cl.last_error.status == PROTO_ERR_WATCHDOG, "no ERROR WATCHDOG (last %u)",
          cl.last_error.status);
    proto_info_t i2;
    CHECK_RESULT(fw_hello(&cl, &i2), PROTO_OK, 0);
    CHECK(i2.reset_cause == PROTO_ERR_WATCHDOG, "INFO reset_cause %u", i2.reset_cause);
    proto_status_report_t st;
    fw_status(&cl, &st);
    CHECK(st.state == PROTO_STATE_FAULT && st.fault == PROTO_ERR_WATCHDOG, "state %u fault %u",
          st.state, st.fault);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_STOP), PROTO_OK, 0);
    fw_status(&cl, &st);
    CHECK(st.state == PROTO_STATE_IDLE, "state %u after STOP", st.state);
}

static void run_timing_master(uint16_t polarity) {
    proto_config_t c = base_config();
    c.polarity = polarity;
    c.settle_us = TS_SETTLE_US;
    c.dead_time_us = TS_DEAD_US;
    c.trig_pulse_us = TS_TRIG_US;
    c.strobe_window_us = TS_WINDOW_US;
    configure(&c);
    static proto_step_t s[TS_MASTER_STEPS];
    for (unsigned i = 0; i < TS_MASTER_STEPS; i++) {
        ts_step_t t = ts_master_step(i);
        s[i] = (proto_step_t){.pattern = t.pattern,
                              .flags = ALL,
                              .exposure_us = t.exposure_us,
                              .period_us = t.period_us};
    }
    CHECK_RESULT(fw_upload(&cl, s, TS_MASTER_STEPS, PROTO_MODE_MASTER, TS_MASTER_LOOPS, 0),
                 PROTO_OK, 0);
    fw_reset_collect(&cl);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    CHECK(fw_wait_done(&cl, 20000) == 1, "no SEQ_DONE");
    CHECK(cl.events_n == TS_MASTER_STEPS * TS_MASTER_LOOPS, "records %llu",
          (unsigned long long)cl.events_n);
}

static void run_timing_slave(void) {
    proto_config_t c = base_config();
    c.settle_us = TS_SETTLE_US;
    c.dead_time_us = TS_DEAD_US;
    c.trig_pulse_us = TS_TRIG_US;
    c.strobe_window_us = TS_WINDOW_US;
    configure(&c);
    static proto_step_t s[TS_SLAVE_STEPS];
    for (unsigned i = 0; i < TS_SLAVE_STEPS; i++) {
        ts_step_t t = ts_slave_step(i);
        s[i] = (proto_step_t){.pattern = t.pattern,
                              .flags = PROTO_STEP_SET_INDEX | PROTO_STEP_CAMERA,
                              .exposure_us = t.exposure_us,
                              .period_us = t.period_us};
    }
    CHECK_RESULT(
        fw_upload(&cl, s, TS_SLAVE_STEPS, PROTO_MODE_SLAVE, TS_SLAVE_LOOPS, TS_SLAVE_DELAY_US),
        PROTO_OK, 0);
    fw_reset_collect(&cl);
    CHECK_RESULT(fw_simple(&cl, PROTO_MSG_START), PROTO_OK, 0);
    CHECK(fw_wait_done(&cl, 20000) == 1, "no SEQ_DONE");
    unsigned vs = 0, ok = 0;
    for (uint64_t i = 0; i < cl.events_n && i < TS_SLAVE_STEPS * TS_SLAVE_LOOPS; i++) {
        vs += (events[i].flags & PROTO_EVT_VSYNC) != 0;
        ok += (events[i].flags & PROTO_EVT_STROBE_OK) != 0;
    }
    CHECK(cl.events_n == TS_SLAVE_STEPS * TS_SLAVE_LOOPS, "records %llu",
          (unsigned long long)cl.events_n);
    CHECK(vs == cl.events_n && ok == cl.events_n, "vsync %u confirmed %u", vs, ok);
}

static void sc_persist(bool set) {
    /* sim --settings FILE: a configuration survives a restart of the sim */
    proto_config_t c = base_config(), got;
    c.settle_us = 33;
    c.polarity = (uint16_t)(1u << PROTO_LINE_PROJ_TRIG);
    if (set)
        configure(&c);
    CHECK_RESULT(fw_config_get(&cl, &got), PROTO_OK, 0);
    CHECK(got.settle_us == 33 && got.polarity == c.polarity, "settle %u polarity 0x%x",
          got.settle_us, got.polarity);
}

static void sc_corrupt(void) {
    /* sim --corrupt-rx-every 97: some requests arrive damaged; retries get through */
    unsigned answered = 0, crc_errors = 0;
    fw_reset_collect(&cl);
    for (uint32_t i = 0; i < 60; i++) {
        uint8_t b[PROTO_PING_SIZE];
        size_t n = 0;
        proto_ping_t p = {.token = i};
        proto_ping_encode(&p, b, sizeof b, &n);
        for (int attempt = 0; attempt < 8; attempt++) {
            fw_frame_t f;
            unsigned before = cl.errors;
            int r = fw_request(&cl, PROTO_MSG_PING, b, n, &f, 300);
            crc_errors += cl.errors - before;
            proto_pong_t pong;
            if (r == 1 && f.h.type == PROTO_MSG_PING &&
                proto_pong_decode(f.payload, f.len, &pong) == PROTO_OK && pong.token == i) {
                answered++;
                break;
            }
        }
    }
    CHECK(answered == 60, "%u of 60 pings answered", answered);
    /* damaged requests come back as ERROR (CRC); damaged answers fail the client's CRC check */
    CHECK(crc_errors > 0 || cl.errors > 0 || cl.rx_bad > 0,
          "no corruption was seen (is it enabled?)");
}

/* The bench stream (sim --bench-socket): a reader thread keeps it drained, since the sim waits
 * for its bench client. */
static char *bench_buf;
static size_t bench_len;
static int bench_fd = -1;
static pthread_mutex_t bench_mu = PTHREAD_MUTEX_INITIALIZER;

static void *bench_reader(void *arg) {
    (void)arg;
    char tmp[4096];
    for (;;) {
        ssize_t n = read(bench_fd, tmp, sizeof tmp);
        if (n <= 0)
            return NULL;
        pthread_mutex_lock(&bench_mu);
        if (bench_len + (size_t)n < (64u << 20)) {
            memcpy(bench_buf + bench_len, tmp, (size_t)n);
            bench_len += (size_t)n;
        }
        pthread_mutex_unlock(&bench_mu);
    }
}

static unsigned count_frames(void) {
    unsigned n = 0;
    pthread_mutex_lock(&bench_mu);
    for (size_t i = 0; i + 6 < bench_len; i++)
        if (!memcmp(bench_buf + i, " FRAME ", 7))
            n++;
    pthread_mutex_unlock(&bench_mu);
    return n;
}

static void sc_bench(void) {
    CHECK(bench_path != NULL, "--bench-socket PATH is required for this scenario");
    if (!bench_path)
        return;
    struct sockaddr_un sa;
    memset(&sa, 0, sizeof sa);
    sa.sun_family = AF_UNIX;
    snprintf(sa.sun_path, sizeof sa.sun_path, "%s", bench_path);
    bench_fd = socket(AF_UNIX, SOCK_STREAM, 0);
    bench_buf = malloc(64u << 20);
    CHECK(bench_fd >= 0 && bench_buf && connect(bench_fd, (struct sockaddr *)&sa, sizeof sa) == 0,
          "cannot connect to the bench socket %s", bench_path);
    pthread_t th;
    pthread_create(&th, NULL, bench_reader, NULL);
    usleep(100 * 1000); /* let the sim accept the bench client */
    run_timing_master(0);
    const unsigned total = TS_MASTER_STEPS * TS_MASTER_LOOPS;
    for (int i = 0; i < 100 && count_frames() < total; i++)
        usleep(20 * 1000);
    shutdown(bench_fd, SHUT_RDWR);
    pthread_join(th, NULL);
    close(bench_fd);
    /* FRAME lines: one per exposure, naming the pattern shown and the exposure in ticks */
    unsigned k = 0, bad = 0, shown = 0, lines = 0;
    uint64_t tpu = info.timer_hz / 1000000u;
    bench_buf[bench_len < (64u << 20) ? bench_len : (64u << 20) - 1] = 0;
    for (char *line = strtok(bench_buf, "\n"); line; line = strtok(NULL, "\n")) {
        unsigned long long tick;
        char what[16];
        long long a, b;
        int got = sscanf(line, "%llu %15s %lld %lld", &tick, what, &a, &b);
        lines++;
        if (got >= 2 && !strcmp(what, "SHOWN"))
            shown++;
        if (got == 4 && !strcmp(what, "FRAME")) {
            ts_step_t st = ts_master_step(k % TS_MASTER_STEPS);
            if (a != st.pattern || b != (long long)(st.exposure_us * tpu))
                bad++;
            k++;
        }
    }
    CHECK(k == total && bad == 0, "bench stream: %u FRAME lines (want %u), %u wrong", k, total,
          bad);
    CHECK(shown == total, "bench stream: %u SHOWN lines, want %u", shown, total);
    CHECK(lines > 4 * total, "bench stream: only %u lines", lines);
    free(bench_buf);
}

int main(int argc, char **argv) {
    const char *scenario = "basic";
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--connect") && i + 1 < argc) {
            sock_path = argv[++i];
        } else if (!strcmp(argv[i], "--target") && i + 1 < argc) {
            const char *t = argv[++i];
            if (!strcmp(t, "sim"))
                target_sim = true;
            else if (!strcmp(t, "qemu"))
                target_sim = false;
            else {
                fprintf(stderr, "fw_conformance: --target: '%s' is not sim or qemu\n", t);
                return 2;
            }
        } else if (!strcmp(argv[i], "--bench-socket") && i + 1 < argc) {
            bench_path = argv[++i];
        } else if (!strcmp(argv[i], "--scenario") && i + 1 < argc) {
            scenario = argv[++i];
        } else if (!strcmp(argv[i], "--late-allowed")) {
            late_allowed = true;
        } else if (!strcmp(argv[i], "--verbose")) {
            cl.verbose = true;
        } else {
            fprintf(stderr,
                    "usage: fw_conformance --connect PATH [--target sim|qemu] [--scenario NAME] "
                    "[--bench-socket PATH] [--late-allowed] [--verbose]\n"
                    "scenarios: basic strobe-drop loss watchdog slave corrupt timing-master "
                    "timing-master-inverted timing-slave bench persist-set persist-check\n");
            return 2;
        }
    }
    if (!sock_path) {
        fprintf(stderr, "fw_conformance: --connect PATH is required\n");
        return 2;
    }
    bool verbose = cl.verbose;
    if (reconnect() != 0)
        return 1;
    cl.verbose = verbose;
    if (!strcmp(scenario, "corrupt")) {
        /* On a damaged link even HELLO may need a few tries; the rest is sc_corrupt's job. */
        proto_result_t r = {0xFFFF, 0};
        for (int i = 0; i < 10 && r.status != PROTO_OK; i++)
            r = fw_hello(&cl, &info);
        CHECK(r.status == PROTO_OK, "no HELLO answer in 10 tries");
        virtual_time = (info.capabilities & PROTO_CAP_VIRTUAL_TIME) != 0;
        if (target_sim)
            sc_corrupt();
        printf("fw_conformance corrupt: %u checks, %u failed\n", checks, failures);
        fw_close(&cl);
        return failures ? 1 : 0;
    }
    /* A device that has just booted may not have heard the first bytes: wait until it answers
     * (not counted as checks), then run the checks. */
    for (int i = 0; i < 10 && fw_hello(&cl, NULL).status != PROTO_OK; i++) {
    }
    sc_hello();
    if (failures) {
        fprintf(stderr, "fw_conformance: HELLO failed, stopping\n");
        return 1;
    }
    /* The device's own configuration before anything changes it (its defaults when fresh). */
    have_defaults = fw_config_get(&cl, &defaults).status == PROTO_OK;
    bool sim_only = strcmp(scenario, "basic") != 0;
    if (sim_only && !target_sim) {
        printf("fw_conformance: scenario %s needs the simulator: skipped on qemu\n", scenario);
        return 0;
    }
    if (sim_only && !virtual_time && strcmp(scenario, "corrupt") != 0) {
        printf("fw_conformance: scenario %s needs --virtual-time: skipped\n", scenario);
        return 0;
    }
    proto_config_t c = base_config();
    if (strncmp(scenario, "persist", 7) != 0)
        configure(&c);
    if (!strcmp(scenario, "basic")) {
        sc_ping();
        sc_config();
        sc_validation();
        sc_run();
        if (target_sim)
            sc_wait_vsync();
        sc_busy_and_stop();
        sc_malformed();
        sc_oversize();
        sc_message_table();
        sc_field_offsets();
        sc_defaults();
        sc_silence();
        sc_host_slack();
        sc_disconnect();
    } else if (!strcmp(scenario, "strobe-drop")) {
        sc_strobe_drop();
    } else if (!strcmp(scenario, "loss")) {
        sc_loss();
    } else if (!strcmp(scenario, "watchdog")) {
        sc_watchdog();
    } else if (!strcmp(scenario, "slave")) {
        run_timing_slave();
    } else if (!strcmp(scenario, "corrupt")) {
        sc_corrupt();
    } else if (!strcmp(scenario, "timing-master")) {
        run_timing_master(0);
    } else if (!strcmp(scenario, "timing-master-inverted")) {
        /* CAM_TRIG and PAT_LATCH active-low: the trace shows them inverted */
        run_timing_master((uint16_t)((1u << PROTO_LINE_CAM_TRIG) | (1u << PROTO_LINE_PAT_LATCH)));
    } else if (!strcmp(scenario, "persist-set")) {
        sc_persist(true);
    } else if (!strcmp(scenario, "persist-check")) {
        sc_persist(false);
    } else if (!strcmp(scenario, "bench")) {
        sc_bench();
    } else if (!strcmp(scenario, "timing-slave")) {
        run_timing_slave();
    } else {
        fprintf(stderr, "fw_conformance: unknown scenario '%s'\n", scenario);
        return 2;
    }
    if (cl.rx_bad)
        fprintf(stderr, "fw_conformance: %u frames from the device did not decode\n", cl.rx_bad);
    printf("fw_conformance %s (%s%s): %u checks, %u failed\n", scenario,
           target_sim ? "sim" : "qemu", virtual_time ? ", virtual time" : "", checks, failures);
    fw_close(&cl);
    return failures ? 1 : 0;
}
