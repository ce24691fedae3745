/*
 * Command handler: every request of fringe/proto.h. Each answer carries the request's type and
 * seq with PROTO_FLAG_RESPONSE; a failed request is answered with the 4-byte result alone
 * (status + detail: failing step, field offset). Requests the device cannot understand (unknown
 * type, a response or device-only type) are answered with an unsolicited ERROR whose ref_seq
 * is the request's seq.
 *
 * The receiver's checks run in one order for every request (PROTOCOL.md §3.1): type, direction,
 * then the type's payload check from the message list (length and every field, with the
 * field's offset as detail; bytes past a fixed-size payload are ignored there, never here),
 * then the handler's state and semantic checks. Handlers are named on_<TYPE> and dispatched
 * from PROTO_REQUESTS, so a request type without a handler does not compile.
 */
#include <string.h>

#include "core/core_priv.h"
#include "fringe/crc32c.h"

static void respond(const proto_header_t *h, const uint8_t *buf, size_t n) {
    core_link_send(h->type, h->seq, PROTO_FLAG_RESPONSE, buf, n);
}

/* A payload the list's check accepted: the decoders cannot fail on it. */
#define DECODE(fn, req)                                                                            \
    do {                                                                                           \
        if (fn(p, h->length, (req)) != PROTO_OK) {                                                 \
            core_internal_fault((uint16_t)__LINE__);                                               \
            return;                                                                                \
        }                                                                                          \
    } while (0)

/* STATE carries the fault when the device is in FAULT (PROTOCOL.md §5). */
static uint16_t state_detail(void) {
    return g_core.state == PROTO_STATE_FAULT ? g_core.fault : 0u;
}

static void on_HELLO(const proto_header_t *h, const uint8_t *p) {
    proto_hello_t req;
    DECODE(proto_hello_decode, &req);
    g_core.host_max_payload = req.host_max_payload;
    hal_board_info_t board;
    memset(&board, 0, sizeof board);
    hal_system_info(&board);
    proto_info_t info;
    memset(&info, 0, sizeof info);
    info.proto_version = PROTO_VERSION;
    info.fw_major = CORE_FW_MAJOR;
    info.fw_minor = CORE_FW_MINOR;
    info.fw_patch = CORE_FW_PATCH;
    info.build_id = board.build_id;
    memcpy(info.board, board.board, PROTO_BOARD_LEN);
    info.board[PROTO_BOARD_LEN] = 0;
    memcpy(info.uid, board.uid, PROTO_UID_LEN);
    info.capabilities = board.capabilities | PROTO_CAP_MASTER | PROTO_CAP_SLAVE;
    info.max_steps = CORE_MAX_STEPS;
    info.max_payload = PROTO_MAX_PAYLOAD;
    info.timer_hz = g_core.hz;
    info.event_capacity = CORE_EVLOG_SIZE;
    info.reset_cause = g_core.reset_cause;
    info.min_exposure_us = g_core.cfg.min_exposure_us;
    info.max_exposure_us = g_core.cfg.max_exposure_us;
    info.notice_us = core_notice_us();
    uint8_t buf[PROTO_INFO_SIZE];
    size_t n = 0;
    if (proto_info_encode(&info, buf, sizeof buf, &n) == PROTO_OK)
        respond(h, buf, n);
}

static void on_PING(const proto_header_t *h, const uint8_t *p) {
    proto_ping_t req;
    DECODE(proto_ping_decode, &req);
    proto_pong_t pong = {
        .result = {PROTO_OK, 0}, .token = req.token, .device_ticks = hal_clock_now()};
    uint8_t buf[PROTO_PONG_SIZE];
    size_t n = 0;
    if (proto_pong_encode(&pong, buf, sizeof buf, &n) == PROTO_OK)
        respond(h, buf, n);
}

static void on_SEQ_BEGIN(const proto_header_t *h, const uint8_t *p) {
    proto_seq_begin_t req;
    DECODE(proto_seq_begin_decode, &req);
    if (core_run_active()) {
        core_send_result(h->type, h->seq, PROTO_ERR_BUSY, 0);
        return;
    }
    if (req.step_count == 0) {
        core_send_result(h->type, h->seq, PROTO_ERR_SEQ_EMPTY, 0);
        return;
    }
    if (req.step_count > CORE_MAX_STEPS) {
        core_send_result(h->type, h->seq, PROTO_ERR_SEQ_TOO_LONG, CORE_MAX_STEPS);
        return;
    }
    /* A new upload replaces the committed sequence (and acknowledges a fault). */
    g_core.step_count = req.step_count;
    g_core.mode = req.mode;
    g_core.loop_count = req.loop_count;
    g_core.slave_delay_us = req.slave_delay_us;
    g_core.uploading = true;
    g_core.committed = false;
    g_core.upload_next = 0;
    g_core.state = PROTO_STATE_IDLE;
    core_send_result(h->type, h->seq, PROTO_OK, 0);
}

static void on_SEQ_CHUNK(const proto_header_t *h, const uint8_t *p) {
    proto_seq_chunk_t req;
    DECODE(proto_seq_chunk_decode, &req);
    if (core_run_active()) {
        core_send_result(h->type, h->seq, PROTO_ERR_BUSY, 0);
        return;
    }
    if (!g_core.uploading) {
        core_send_result(h->type, h->seq, PROTO_ERR_STATE, state_detail());
        return;
    }
    /* Chunks come in order, without gaps or overlaps; detail names the step expected next. */
    if (req.first_step != g_core.upload_next ||
        (uint32_t)req.first_step + req.count > g_core.step_count) {
        core_send_result(h->type, h->seq, PROTO_ERR_SEQ_CHUNK, g_core.upload_next);
        return;
    }
    for (uint16_t i = 0; i < req.count; i++)
        proto_chunk_step(&req, i, &g_core.steps[req.first_step + i]);
    g_core.upload_next = (uint16_t)(g_core.upload_next + req.count);
    core_send_result(h->type, h->seq, PROTO_OK, 0);
}

static void on_SEQ_COMMIT(const proto_header_t *h, const uint8_t *p) {
    proto_seq_commit_t req;
    DECODE(proto_seq_commit_decode, &req);
    if (core_run_active()) {
        core_send_result(h->type, h->seq, PROTO_ERR_BUSY, 0);
        return;
    }
    if (!g_core.uploading) {
        core_send_result(h->type, h->seq, PROTO_ERR_STATE, state_detail());
        return;
    }
    if (g_core.upload_next != g_core.step_count) {
        core_send_result(h->type, h->seq, PROTO_ERR_SEQ_INCOMPLETE, g_core.upload_next);
        return;
    }
    uint32_t crc = proto_crc32c_init();
    for (uint16_t i = 0; i < g_core.step_count; i++)
        crc = proto_steps_crc_update(crc, &g_core.steps[i]);
    if (proto_crc32c_final(crc) != req.steps_crc) {
        core_send_result(h->type, h->seq, PROTO_ERR_SEQ_CRC, 0);
        return;
    }
    uint16_t detail = 0;
    proto_status_t st = core_seq_validate(&detail);
    if (st != PROTO_OK) {
        core_send_result(h->type, h->seq, st, detail);
        return;
    }
    g_core.uploading = false;
    g_core.committed = true;
    g_core.state = PROTO_STATE_ARMED;
    core_send_result(h->type, h->seq, PROTO_OK, 0);
}

static void on_START(const proto_header_t *h, const uint8_t *p) {
    (void)p;
    if (core_run_active()) {
        core_send_result(h->type, h->seq, PROTO_ERR_BUSY, 0);
        return;
    }
    if (g_core.state == PROTO_STATE_FAULT) {
        core_send_result(h->type, h->seq, PROTO_ERR_STATE, g_core.fault);
        return;
    }
    if (!g_core.committed) {
        core_send_result(h->type, h->seq, PROTO_ERR_NOT_READY, 0);
        return;
    }
    /* The configuration may have changed since the commit: validate the whole again. */
    uint16_t detail = 0;
    proto_status_t st = core_seq_validate(&detail);
    if (st != PROTO_OK) {
        core_send_result(h->type, h->seq, st, detail);
        return;
    }
    core_send_result(h->type, h->seq, PROTO_OK, 0);
    core_run_start();
}

static void on_STOP(const proto_header_t *h, const uint8_t *p) {
    (void)p;
    /* Idle first, answer second: the answer proves the outputs are idle. */
    bool active = core_run_active();
    if (active)
        hal_gpio_all_idle();
    core_send_result(h->type, h->seq, PROTO_OK, 0);
    core_run_stop();
}

static void on_STATUS(const proto_header_t *h, const uint8_t *p) {
    (void)p;
    proto_status_report_t r;
    memset(&r, 0, sizeof r);
    r.state = g_core.state;
    r.mode = g_core.mode;
    r.fault = g_core.fault;
    r.current_step = g_core.cur_step;
    r.step_count = g_core.step_count;
    r.loop = g_core.loop;
    r.events_produced = g_core.events_produced;
    r.events_lost = (uint32_t)g_core.total_lost;
    r.strobe_missing = g_core.strobe_missing;
    r.uptime_ticks = hal_clock_now();
    uint8_t buf[PROTO_STATUS_REPORT_SIZE];
    size_t n = 0;
    if (proto_status_report_encode(&r, buf, sizeof buf, &n) == PROTO_OK)
        respond(h, buf, n);
}

static void on_CONFIG_SET(const proto_header_t *h, const uint8_t *p) {
    proto_config_t cfg;
    DECODE(proto_config_decode, &cfg);
    if (core_run_active()) {
        core_send_result(h->type, h->seq, PROTO_ERR_BUSY, 0);
        return;
    }
    proto_config_t old = g_core.cfg;
    uint16_t detail = 0;
    proto_status_t st = core_config_apply(&cfg, &detail);
    if (st != PROTO_OK) {
        g_core.cfg = old;
        core_send_result(h->type, h->seq, st, detail);
        return;
    }
    core_settings_save();
    core_send_result(h->type, h->seq, PROTO_OK, 0);
}

static void on_CONFIG_GET(const proto_header_t *h, const uint8_t *p) {
    (void)p;
    proto_config_resp_t r = {.result = {PROTO_OK, 0}, .config = g_core.cfg};
    uint8_t buf[PROTO_CONFIG_RESP_SIZE];
    size_t n = 0;
    if (proto_config_resp_encode(&r, buf, sizeof buf, &n) == PROTO_OK)
        respond(h, buf, n);
}

static void on_REBOOT_BOOT(const proto_header_t *h, const uint8_t *p) {
    proto_reboot_t req;
    DECODE(proto_reboot_decode, &req);
    if (core_run_active()) {
        core_send_result(h->type, h->seq, PROTO_ERR_BUSY, 0);
        return;
    }
    core_send_result(h->type, h->seq, PROTO_OK, 0);
    g_core.bootloader_requested = true;
}

void core_cmd_handle(const proto_header_t *h, const uint8_t *payload) {
    /* 1. type, 2. direction: an unsolicited ERROR naming the request (ref_seq, ref_type). */
    const proto_msg_info_t *m = proto_msg_info(h->type);
    if (m == NULL) {
        core_send_error(PROTO_ERR_UNKNOWN_TYPE, 0, h->seq, h->type);
        return;
    }
    if (m->dir != PROTO_DIR_REQUEST || (h->flags & PROTO_FLAG_RESPONSE)) {
        core_send_error(PROTO_ERR_DIRECTION, 0, h->seq, h->type);
        return;
    }
    /* 3. length and fields, by the list's check for the type. */
    uint16_t detail = 0;
    proto_status_t st = m->check(payload, h->length, &detail);
    if (st != PROTO_OK) {
        core_send_result(h->type, h->seq, st, detail);
        return;
    }
    /* 4. the handler: state, then meaning. */
    switch (h->type) {
#define X_DISPATCH(name, code, layout, size, elem, max_elems, response, retry)                     \
    case PROTO_MSG_##name:                                                                         \
        on_##name(h, payload);                                                                     \
        break;
        PROTO_REQUESTS(X_DISPATCH)
#undef X_DISPATCH
        default:
            core_internal_fault((uint16_t)__LINE__); /* a request of the list without a case */
            break;
    }
}
