/* Sequence upload and validation: every bad sequence is rejected with the precise status and
 * the failing step (or field) in `detail`. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/core_priv.h"
#include "fake_hal.h"

static proto_step_t steps[CORE_MAX_STEPS];

/* A valid master step: settle 20 + exposure + dead 10 <= period. */
static proto_step_t good_step(uint16_t pattern) {
    proto_step_t s = {.pattern = pattern,
                      .flags = PROTO_STEP_SET_INDEX | PROTO_STEP_PROJ_TRIG | PROTO_STEP_CAMERA,
                      .exposure_us = 100,
                      .period_us = 200};
    return s;
}

static int setup(void **state) {
    (void)state;
    fake_boot();
    proto_config_t c = fake_default_config();
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    for (unsigned i = 0; i < CORE_MAX_STEPS; i++)
        steps[i] = good_step((uint16_t)(i % 32));
    return 0;
}

static void expect(proto_result_t r, proto_status_t st, uint16_t detail) {
    assert_int_equal(r.status, st);
    assert_int_equal(r.detail, detail);
}

static void test_valid_upload_arms(void **state) {
    (void)state;
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
    assert_int_equal(fake_status().state, PROTO_STATE_ARMED);
}

static void test_max_steps_upload(void **state) {
    (void)state;
    expect(fake_upload(steps, CORE_MAX_STEPS, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
    assert_int_equal(fake_status().step_count, CORE_MAX_STEPS);
}

static void test_empty_sequence(void **state) {
    (void)state;
    expect(fake_seq_begin(0, PROTO_MODE_MASTER, 1, 0), PROTO_ERR_SEQ_EMPTY, 0);
}

static void test_too_long(void **state) {
    (void)state;
    expect(fake_seq_begin(CORE_MAX_STEPS + 1, PROTO_MODE_MASTER, 1, 0), PROTO_ERR_SEQ_TOO_LONG,
           CORE_MAX_STEPS);
}

static void test_bad_mode(void **state) {
    (void)state;
    uint8_t raw[PROTO_SEQ_BEGIN_SIZE] = {4, 0, 7};
    expect(fake_call(PROTO_MSG_SEQ_BEGIN, raw, sizeof raw), PROTO_ERR_MODE, 2);
}

static void test_short_begin(void **state) {
    (void)state;
    uint8_t raw[3] = {4, 0, 0};
    expect(fake_call(PROTO_MSG_SEQ_BEGIN, raw, sizeof raw), PROTO_ERR_LENGTH, PROTO_SEQ_BEGIN_SIZE);
}

static void test_chunk_without_begin(void **state) {
    (void)state;
    expect(fake_seq_chunk(0, steps, 2), PROTO_ERR_STATE, 0);
}

static void test_chunk_out_of_order(void **state) {
    (void)state;
    expect(fake_seq_begin(10, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
    expect(fake_seq_chunk(0, steps, 4), PROTO_OK, 0);
    expect(fake_seq_chunk(6, steps + 6, 4), PROTO_ERR_SEQ_CHUNK, 4); /* gap: 4 expected */
    expect(fake_seq_chunk(2, steps + 2, 2), PROTO_ERR_SEQ_CHUNK, 4); /* overlap */
    expect(fake_seq_chunk(4, steps + 4, 7), PROTO_ERR_SEQ_CHUNK, 4); /* past step_count */
    expect(fake_seq_chunk(4, steps + 4, 6), PROTO_OK, 0);
    expect(fake_seq_commit(steps, 10), PROTO_OK, 0);
}

static void test_commit_incomplete(void **state) {
    (void)state;
    expect(fake_seq_begin(10, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
    expect(fake_seq_chunk(0, steps, 3), PROTO_OK, 0);
    expect(fake_seq_commit(steps, 3), PROTO_ERR_SEQ_INCOMPLETE, 3);
}

static void test_commit_crc_mismatch(void **state) {
    (void)state;
    expect(fake_seq_begin(4, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
    expect(fake_seq_chunk(0, steps, 4), PROTO_OK, 0);
    proto_step_t other[4];
    memcpy(other, steps, sizeof other);
    other[3].pattern = 9;
    expect(fake_seq_commit(other, 4), PROTO_ERR_SEQ_CRC, 0);
}

static void test_commit_without_begin(void **state) {
    (void)state;
    expect(fake_seq_commit(steps, 4), PROTO_ERR_STATE, 0);
}

static void test_exposure_limits(void **state) {
    (void)state;
    steps[5].exposure_us = 9; /* min is 10 */
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 0), PROTO_ERR_EXPOSURE, 5);
    steps[5] = good_step(5);
    steps[7].exposure_us = 100001;
    steps[7].period_us = 200000;
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 0), PROTO_ERR_EXPOSURE, 7);
    /* Without the camera flag the exposure is not used and not checked. */
    steps[7].flags = PROTO_STEP_SET_INDEX;
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
}

static void test_period_too_short(void **state) {
    (void)state;
    steps[3].period_us = 129; /* settle 20 + exposure 100 + dead 10 = 130 */
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 0), PROTO_ERR_PERIOD, 3);
    steps[3].period_us = 130;
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
}

static void test_wait_vsync_period_includes_delay(void **state) {
    (void)state;
    steps[2].flags |= PROTO_STEP_WAIT_VSYNC;
    steps[2].period_us = 169; /* 20 + 40 delay + 100 + 10 = 170 */
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 40), PROTO_ERR_PERIOD, 2);
    steps[2].period_us = 170;
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 40), PROTO_OK, 0);
}

static void test_pattern_beyond_count(void **state) {
    (void)state;
    steps[8].pattern = 32; /* pattern_count is 32 */
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 0), PROTO_ERR_PATTERN, 8);
}

static void test_reserved_step_flags(void **state) {
    (void)state;
    expect(fake_seq_begin(2, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
    uint8_t raw[PROTO_CHUNK_HEADER_SIZE + 2 * PROTO_STEP_SIZE];
    size_t n = 0;
    proto_seq_chunk_encode(0, steps, 2, raw, sizeof raw, &n);
    raw[PROTO_CHUNK_HEADER_SIZE + PROTO_STEP_SIZE + 2] = 0x80; /* step 1: reserved flag */
    /* detail: the offset of step 1's flags in the payload */
    expect(fake_call(PROTO_MSG_SEQ_CHUNK, raw, n), PROTO_ERR_FIELD,
           PROTO_CHUNK_HEADER_SIZE + PROTO_STEP_SIZE + 2);
}

static void test_inconsistent_flags(void **state) {
    (void)state;
    steps[2].flags = 0; /* no action at all */
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 40), PROTO_ERR_STEP_FLAGS, 2);
    steps[2] = good_step(2);
    steps[4].flags = PROTO_STEP_WAIT_VSYNC | PROTO_STEP_SET_INDEX; /* waiting without camera */
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 40), PROTO_ERR_STEP_FLAGS, 4);
    steps[4] = good_step(4);
    /* Slave mode: the projector runs itself, PROJ_TRIG is not ours to pulse. */
    for (unsigned i = 0; i < 10; i++)
        steps[i].flags = PROTO_STEP_CAMERA;
    steps[6].flags |= PROTO_STEP_PROJ_TRIG;
    expect(fake_upload(steps, 10, PROTO_MODE_SLAVE, 1, 40), PROTO_ERR_STEP_FLAGS, 6);
}

static void test_slave_delay_below_lead(void **state) {
    (void)state;
    for (unsigned i = 0; i < 10; i++)
        steps[i].flags = PROTO_STEP_CAMERA;
    expect(fake_upload(steps, 10, PROTO_MODE_SLAVE, 1, 4), PROTO_ERR_FIELD, 8); /* lead is 5 */
    expect(fake_upload(steps, 10, PROTO_MODE_SLAVE, 1, 5), PROTO_OK, 0);
}

static void test_dead_time_below_lead(void **state) {
    (void)state;
    proto_config_t c = fake_default_config();
    c.dead_time_us = 4;
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 0), PROTO_ERR_CONFIG, 16);
}

static void test_start_rules(void **state) {
    (void)state;
    expect(fake_call(PROTO_MSG_START, NULL, 0), PROTO_ERR_NOT_READY, 0);
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 0, 0), PROTO_OK, 0);
    expect(fake_call(PROTO_MSG_START, NULL, 0), PROTO_OK, 0);
    expect(fake_call(PROTO_MSG_START, NULL, 0), PROTO_ERR_BUSY, 0);
    expect(fake_seq_begin(4, PROTO_MODE_MASTER, 1, 0), PROTO_ERR_BUSY, 0);
    expect(fake_seq_chunk(0, steps, 2), PROTO_ERR_BUSY, 0);
    uint8_t cfg[PROTO_CONFIG_SIZE];
    size_t n = 0;
    proto_config_t c = fake_default_config();
    proto_config_encode(&c, cfg, sizeof cfg, &n);
    expect(fake_call(PROTO_MSG_CONFIG_SET, cfg, n), PROTO_ERR_BUSY, 0);
    expect(fake_call(PROTO_MSG_STOP, NULL, 0), PROTO_OK, 0);
    assert_int_equal(fake_status().state, PROTO_STATE_ARMED);
}

static void test_start_revalidates_after_config_change(void **state) {
    (void)state;
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
    proto_config_t c = fake_default_config();
    c.pattern_count = 8; /* steps use patterns up to 9 */
    assert_int_equal(fake_config_set(&c).status, PROTO_OK);
    expect(fake_call(PROTO_MSG_START, NULL, 0), PROTO_ERR_PATTERN, 8);
}

static void test_new_begin_discards_committed(void **state) {
    (void)state;
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
    expect(fake_seq_begin(4, PROTO_MODE_MASTER, 1, 0), PROTO_OK, 0);
    expect(fake_call(PROTO_MSG_START, NULL, 0), PROTO_ERR_NOT_READY, 0);
}

/* A valid payload of each request type (what the list's check accepts). */
static size_t valid_payload(uint8_t type, uint8_t *buf, size_t cap) {
    size_t n = 0;
    switch (type) {
        case PROTO_MSG_HELLO: {
            proto_hello_t m = {.host_max_payload = PROTO_MAX_PAYLOAD};
            assert_int_equal(proto_hello_encode(&m, buf, cap, &n), PROTO_OK);
            break;
        }
        case PROTO_MSG_PING: {
            proto_ping_t m = {.token = 7};
            assert_int_equal(proto_ping_encode(&m, buf, cap, &n), PROTO_OK);
            break;
        }
        case PROTO_MSG_SEQ_BEGIN: {
            proto_seq_begin_t m = {.step_count = 4, .mode = PROTO_MODE_MASTER, .loop_count = 1};
            assert_int_equal(proto_seq_begin_encode(&m, buf, cap, &n), PROTO_OK);
            break;
        }
        case PROTO_MSG_SEQ_CHUNK:
            assert_int_equal(proto_seq_chunk_encode(0, steps, 1, buf, cap, &n), PROTO_OK);
            break;
        case PROTO_MSG_SEQ_COMMIT: {
            proto_seq_commit_t m = {.steps_crc = 0};
            assert_int_equal(proto_seq_commit_encode(&m, buf, cap, &n), PROTO_OK);
            break;
        }
        case PROTO_MSG_CONFIG_SET: {
            proto_config_t c = fake_default_config();
            assert_int_equal(proto_config_encode(&c, buf, cap, &n), PROTO_OK);
            break;
        }
        case PROTO_MSG_REBOOT_BOOT: {
            proto_reboot_t m = {.key = PROTO_REBOOT_KEY};
            assert_int_equal(proto_reboot_encode(&m, buf, cap, &n), PROTO_OK);
            break;
        }
        default:
            break; /* START, STOP, STATUS, CONFIG_GET: no payload */
    }
    return n;
}

/* While a run is active, exactly the requests whose table entry says "idle only" are refused
 * with BUSY (and change nothing); every other request is answered as usual. */
static void test_busy_preconditions_from_the_table(void **state) {
    (void)state;
    const uint8_t idle_only[] = {PROTO_MSG_SEQ_BEGIN, PROTO_MSG_SEQ_CHUNK,  PROTO_MSG_SEQ_COMMIT,
                                 PROTO_MSG_START,     PROTO_MSG_CONFIG_SET, PROTO_MSG_REBOOT_BOOT};
    expect(fake_upload(steps, 10, PROTO_MODE_MASTER, 0, 0), PROTO_OK, 0);
    expect(fake_call(PROTO_MSG_START, NULL, 0), PROTO_OK, 0);
    size_t count = 0;
    const proto_msg_info_t *table = proto_msg_table(&count);
    unsigned requests = 0, refused = 0;
    for (size_t i = 0; i < count; i++) {
        uint8_t type = table[i].type;
        if (table[i].dir != PROTO_DIR_REQUEST || type == PROTO_MSG_STOP)
            continue;
        requests++;
        bool listed = memchr(idle_only, type, sizeof idle_only) != NULL;
        assert_int_equal(core_cmd_idle_only(type), listed);
        uint8_t buf[PROTO_MAX_PAYLOAD];
        size_t n = valid_payload(type, buf, sizeof buf);
        proto_result_t r = fake_call(type, n ? buf : NULL, n);
        if (listed) {
            expect(r, PROTO_ERR_BUSY, 0);
            refused++;
        } else {
            expect(r, PROTO_OK, 0);
        }
        assert_int_equal(g_core.state, PROTO_STATE_RUNNING);
    }
    assert_int_equal(requests, 10);
    assert_int_equal(refused, sizeof idle_only);
    assert_int_equal(fake.bootloader_entries, 0);
    assert_int_equal(fake_status().step_count, 10);
    expect(fake_call(PROTO_MSG_STOP, NULL, 0), PROTO_OK, 0);
    assert_int_equal(g_core.state, PROTO_STATE_ARMED);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_valid_upload_arms, setup),
        cmocka_unit_test_setup(test_max_steps_upload, setup),
        cmocka_unit_test_setup(test_empty_sequence, setup),
        cmocka_unit_test_setup(test_too_long, setup),
        cmocka_unit_test_setup(test_bad_mode, setup),
        cmocka_unit_test_setup(test_short_begin, setup),
        cmocka_unit_test_setup(test_chunk_without_begin, setup),
        cmocka_unit_test_setup(test_chunk_out_of_order, setup),
        cmocka_unit_test_setup(test_commit_incomplete, setup),
        cmocka_unit_test_setup(test_commit_crc_mismatch, setup),
        cmocka_unit_test_setup(test_commit_without_begin, setup),
        cmocka_unit_test_setup(test_exposure_limits, setup),
        cmocka_unit_test_setup(test_period_too_short, setup),
        cmocka_unit_test_setup(test_wait_vsync_period_includes_delay, setup),
        cmocka_unit_test_setup(test_pattern_beyond_count, setup),
        cmocka_unit_test_setup(test_reserved_step_flags, setup),
        cmocka_unit_test_setup(test_inconsistent_flags, setup),
        cmocka_unit_test_setup(test_slave_delay_below_lead, setup),
        cmocka_unit_test_setup(test_dead_time_below_lead, setup),
        cmocka_unit_test_setup(test_start_rules, setup),
        cmocka_unit_test_setup(test_start_revalidates_after_config_change, setup),
        cmocka_unit_test_setup(test_new_begin_discards_committed, setup),
        cmocka_unit_test_setup(test_busy_preconditions_from_the_table, setup),
    };
    return cmocka_run_group_tests_name("firmware core: sequence validation", tests, NULL, NULL);
}
