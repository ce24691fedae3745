/* Randomised robustness: thousands of well-framed requests with random types, flags and
 * payloads (and some valid uploads and starts), random input edges, link drops and time jumps.
 * The core must answer every request exactly once, never hit an internal fault, and never ask
 * the HAL for overlapping pulses. Seeded: every run is the same. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/core_priv.h"
#include "fake_hal.h"
#include "fringe/crc32c.h"

static uint64_t rng = 0x2545F4914F6CDD1Dull;
static uint32_t rnd(void) {
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return (uint32_t)(rng >> 16);
}

static const uint8_t types[] = {PROTO_MSG_HELLO,
                                PROTO_MSG_PING,
                                PROTO_MSG_SEQ_BEGIN,
                                PROTO_MSG_SEQ_CHUNK,
                                PROTO_MSG_SEQ_COMMIT,
                                PROTO_MSG_START,
                                PROTO_MSG_STOP,
                                PROTO_MSG_STATUS,
                                PROTO_MSG_CONFIG_SET,
                                PROTO_MSG_CONFIG_GET,
                                PROTO_MSG_EVENT,
                                PROTO_MSG_LOG,
                                0x00,
                                0x55,
                                PROTO_MSG_REBOOT_BOOT};

static unsigned send(uint8_t type, uint16_t seq, const uint8_t *payload, size_t len) {
    static uint8_t frame[PROTO_MAX_ENCODED_FRAME];
    proto_header_t h = {.version = PROTO_VERSION, .type = type, .seq = seq, .flags = 0};
    size_t n = 0;
    assert_int_equal(proto_frame_encode(&h, payload, len, frame, sizeof frame, &n), PROTO_OK);
    core_isr_rx(frame, n);
    fake_task();
    return 1;
}

/* A valid sequence for the current configuration, uploaded and started: 4 requests. */
static unsigned valid_run(uint16_t seq) {
    const proto_config_t *c = &g_core.cfg;
    proto_step_t s[10];
    uint16_t n = (uint16_t)(1 + rnd() % 10);
    uint8_t mode = (uint8_t)(rnd() % 2);
    uint32_t delay = 10 + rnd() % 20;
    uint32_t crc = proto_crc32c_init();
    for (unsigned i = 0; i < n; i++) {
        uint32_t exp = c->min_exposure_us + rnd() % 100;
        s[i] = (proto_step_t){.pattern = (uint16_t)(rnd() % c->pattern_count),
                              .flags = (uint16_t)(mode ? (PROTO_STEP_SET_INDEX | PROTO_STEP_CAMERA)
                                                       : (rnd() % 8) | PROTO_STEP_CAMERA),
                              .exposure_us = exp,
                              .period_us = c->settle_us + exp + c->dead_time_us + delay +
                                           c->trig_pulse_us + 20 + rnd() % 100};
        crc = proto_steps_crc_update(crc, &s[i]);
    }
    uint8_t b[PROTO_MAX_PAYLOAD];
    size_t len = 0;
    proto_seq_begin_t m = {
        .step_count = n, .mode = mode, .loop_count = rnd() % 3, .slave_delay_us = delay};
    proto_seq_begin_encode(&m, b, sizeof b, &len);
    unsigned sent = send(PROTO_MSG_SEQ_BEGIN, seq, b, len);
    proto_seq_chunk_encode(0, s, n, b, sizeof b, &len);
    sent += send(PROTO_MSG_SEQ_CHUNK, seq, b, len);
    proto_seq_commit_t cm = {.steps_crc = proto_crc32c_final(crc)};
    proto_seq_commit_encode(&cm, b, sizeof b, &len);
    sent += send(PROTO_MSG_SEQ_COMMIT, seq, b, len);
    sent += send(PROTO_MSG_START, seq, NULL, 0);
    return sent;
}

static void test_random_requests(void **state) {
    (void)state;
    /* FRINGE_RANDOM_SEED / FRINGE_RANDOM_ITERS explore further than the default run. */
    const char *seed = getenv("FRINGE_RANDOM_SEED"), *iters = getenv("FRINGE_RANDOM_ITERS");
    if (seed)
        rng = strtoull(seed, NULL, 0) | 1u;
    unsigned n_iter = iters ? (unsigned)strtoul(iters, NULL, 0) : 20000u;
    fake_boot();
    proto_config_t c = fake_default_config();
    c.link_timeout_ms = 50;
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    fake_drain();
    static uint8_t frame[PROTO_MAX_ENCODED_FRAME];
    uint8_t payload[PROTO_MAX_PAYLOAD];
    unsigned requests = 0, responses = 0;
    for (unsigned iter = 0; iter < n_iter; iter++) {
        uint32_t what = rnd() % 100;
        if (what < 4) {
            requests += valid_run((uint16_t)iter);
        } else if (what < 70) {
            proto_header_t h = {.version = PROTO_VERSION,
                                .type = types[rnd() % sizeof types],
                                .seq = (uint16_t)iter,
                                .flags = (uint8_t)((rnd() % 8) == 0 ? PROTO_FLAG_RESPONSE : 0)};
            if (h.type == PROTO_MSG_REBOOT_BOOT)
                h.type = PROTO_MSG_STATUS; /* a reboot would end the run */
            size_t len = rnd() % 4 == 0 ? rnd() % 80 : 0;
            if (h.type == PROTO_MSG_SEQ_BEGIN && rnd() % 2) {
                proto_seq_begin_t m = {.step_count = (uint16_t)(1 + rnd() % 20),
                                       .mode = (uint8_t)(rnd() % 2),
                                       .loop_count = rnd() % 3,
                                       .slave_delay_us = rnd() % 50};
                proto_seq_begin_encode(&m, payload, sizeof payload, &len);
            } else if (h.type == PROTO_MSG_SEQ_CHUNK && rnd() % 2) {
                proto_step_t s[8];
                for (unsigned i = 0; i < 8; i++)
                    s[i] = (proto_step_t){.pattern = (uint16_t)(rnd() % 40),
                                          .flags = (uint16_t)(rnd() % 16),
                                          .exposure_us = 5 + rnd() % 200,
                                          .period_us = 20 + rnd() % 600};
                proto_seq_chunk_encode((uint16_t)(rnd() % 12), s, (uint16_t)(1 + rnd() % 8),
                                       payload, sizeof payload, &len);
            } else if (h.type == PROTO_MSG_CONFIG_SET && rnd() % 2) {
                proto_config_t rc = fake_default_config();
                rc.settle_us = rnd() % 40;
                rc.dead_time_us = rnd() % 40;
                rc.strobe_window_us = rnd() % 100;
                rc.pattern_count = (uint16_t)(rnd() % 300);
                rc.link_timeout_ms = 50;
                proto_config_encode(&rc, payload, sizeof payload, &len);
            } else {
                for (size_t i = 0; i < len; i++)
                    payload[i] = (uint8_t)rnd();
            }
            size_t n = 0;
            assert_int_equal(proto_frame_encode(&h, payload, len, frame, sizeof frame, &n),
                             PROTO_OK);
            core_isr_rx(frame, n);
            fake_task();
            requests++;
        } else if (what < 85) {
            fake_run_until(fake.now + rnd() % 3000);
        } else if (what < 97) {
            core_isr_edge(rnd() % 2 ? HAL_LINE_CAM_STROBE : HAL_LINE_PROJ_VSYNC, rnd() % 2 != 0,
                          fake.now - (rnd() % 10));
            fake_task();
        } else {
            core_isr_link_down();
            fake_task();
        }
        fake_frame_t f;
        while (fake_next_frame(&f)) {
            proto_error_t e;
            if (f.h.flags & PROTO_FLAG_RESPONSE)
                responses++;
            else if (f.h.type == PROTO_MSG_ERROR &&
                     proto_error_decode(f.payload, f.len, &e) == PROTO_OK && e.ref_seq != 0xFFFF)
                responses++; /* a request the device refused to read, named by its seq */
        }
        assert_int_not_equal(g_core.fault, PROTO_ERR_INTERNAL);
        assert_true(g_core.tx_dropped == 0);
    }
    assert_int_equal(responses, requests);
    assert_true(fake.bootloader_entries == 0);
    printf("random: %u requests answered, %u events produced, %llu lost\n", requests,
           g_core.events_produced, (unsigned long long)g_core.total_lost);
    assert_true(g_core.events_produced > 100); /* sequences really ran */
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_random_requests),
    };
    return cmocka_run_group_tests_name("firmware core: randomised requests", tests, NULL, NULL);
}
