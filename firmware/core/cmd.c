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
 * then the command's preconditions from its table entry (BUSY while a run is active), then the
 * handler's own state and semantic checks.
 *
 * Each request has one entry, `cmd_<TYPE>`: when it may run, how its payload is decoded, the
 * handler `on_<TYPE>` (which returns the answer's status and never sends it) and the work that
 * must follow the answer. core_cmd_handle() is the one place that answers. The table is built
 * from PROTO_REQUESTS, so a request type without an entry does not compile.
 */
#include <string.h>

#include "core/core_priv.h"
#include "fringe/crc32c.h"

/* ---- what a handler returns ---- */

/* The answer: a status with its detail; on success, optionally a full response payload in
 * reply_buf (reply_len bytes) instead of the 4-byte result. PROTO_ERR_INTERNAL is never an
 * answer: it is a core bug (detail: source line), and the device faults without answering. */
typedef struct {
    proto_status_t status;
    uint16_t detail;
    size_t reply_len;
} cmd_result_t;

/* Room for the largest successful response of the list. */
#define CMD_REPLY_MAX PROTO_INFO_SIZE /* INFO is the largest (asserted below) */
#define X_REPLY_FITS(name, code, layout, size, elem, max_elems, response, retry)                   \
    _Static_assert((response) <= CMD_REPLY_MAX, #name " response larger than CMD_REPLY_MAX");
PROTO_REQUESTS(X_REPLY_FITS)
#undef X_REPLY_FITS
static uint8_t reply_buf[CMD_REPLY_MAX];

#define CMD_OK ((cmd_result_t){PROTO_OK, 0, 0})
/* Bad input from outside (or a request the state does not allow): answer `st` with `det`. */
#define VERIFY(cond, st, det)                                                                      \
    do {                                                                                           \
        if (!(cond))                                                                               \
            return (cmd_result_t){(st), (uint16_t)(det), 0};                                       \
    } while (0)
/* A core bug: the device faults with PROTO_ERR_INTERNAL, detail the line. */
#define ENSURE(cond)                                                                               \
    do {                                                                                           \
        if (!(cond))                                                                               \
            return (cmd_result_t){PROTO_ERR_INTERNAL, (uint16_t)__LINE__, 0};                      \
    } while (0)
/* Encodes a full response into reply_buf and returns it as the answer. */
#define REPLY(encode, msg)                                                                         \
    do {                                                                                           \
        size_t n_ = 0;                                                                             \
        ENSURE(encode((msg), reply_buf, sizeof reply_buf, &n_) == PROTO_OK);                       \
        return (cmd_result_t){PROTO_OK, 0, n_};                                                    \
    } while (0)

/* ---- the table's entry type ---- */

/* A request's payload, decoded by its entry's decoder (the list's check accepted it). */
typedef union {
    proto_hello_t hello;
    proto_ping_t ping;
    proto_seq_begin_t seq_begin;
    proto_seq_chunk_t seq_chunk;
    proto_seq_commit_t seq_commit;
    proto_config_t config;
    proto_reboot_t reboot;
} cmd_request_t;

typedef proto_status_t (*cmd_decode_fn)(const uint8_t *p, size_t len, cmd_request_t *req);

typedef struct {
    bool idle_only;       /* refused with BUSY while a run is active */
    cmd_decode_fn decode; /* NULL: the request has no payload (bytes past 0 are ignored) */
    cmd_result_t (*handle)(const cmd_request_t *req);
    void (*after)(void); /* after a successful answer went out; NULL when nothing follows */
} cmd_t;

#define CMD_DECODER(fn, member)                                                                    \
    static proto_status_t decode_##member(const uint8_t *p, size_t len, cmd_request_t *req) {      \
        return fn(p, len, &req->member);                                                           \
    }
CMD_DECODER(proto_hello_decode, hello)
CMD_DECODER(proto_ping_decode, ping)
CMD_DECODER(proto_seq_begin_decode, seq_begin)
CMD_DECODER(proto_seq_chunk_decode, seq_chunk)
CMD_DECODER(proto_seq_commit_decode, seq_commit)
CMD_DECODER(proto_config_decode, config)
CMD_DECODER(proto_reboot_decode, reboot)
#undef CMD_DECODER

/* STATE carries the fault when the device is in FAULT (PROTOCOL.md §5). */
static uint16_t state_detail(void) {
    return g_core.state == PROTO_STATE_FAULT ? g_core.fault : 0u;
}

/* ---- the commands ---- */

static cmd_result_t on_HELLO(const cmd_request_t *req) {
    g_core.host_max_payload = req->hello.host_max_payload;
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
    REPLY(proto_info_encode, &info);
}
static const cmd_t cmd_HELLO = {false, decode_hello, on_HELLO, NULL};

static cmd_result_t on_PING(const cmd_request_t *req) {
    proto_pong_t pong = {
        .result = {PROTO_OK, 0}, .token = req->ping.token, .device_ticks = hal_clock_now()};
    REPLY(proto_pong_encode, &pong);
}
static const cmd_t cmd_PING = {false, decode_ping, on_PING, NULL};

static cmd_result_t on_SEQ_BEGIN(const cmd_request_t *req) {
    const proto_seq_begin_t *b = &req->seq_begin;
    VERIFY(b->step_count != 0, PROTO_ERR_SEQ_EMPTY, 0);
    VERIFY(b->step_count <= CORE_MAX_STEPS, PROTO_ERR_SEQ_TOO_LONG, CORE_MAX_STEPS);
    /* A new upload replaces the committed sequence (and acknowledges a fault). */
    core_seq_begin(b);
    return CMD_OK;
}
static const cmd_t cmd_SEQ_BEGIN = {true, decode_seq_begin, on_SEQ_BEGIN, NULL};

static cmd_result_t on_SEQ_CHUNK(const cmd_request_t *req) {
    const proto_seq_chunk_t *c = &req->seq_chunk;
    VERIFY(g_core.store == CORE_STORE_UPLOADING, PROTO_ERR_STATE, state_detail());
    /* Chunks come in order, without gaps or overlaps; detail names the step expected next. */
    VERIFY(c->first_step == g_core.upload_next &&
               (uint32_t)c->first_step + c->count <= g_core.step_count,
           PROTO_ERR_SEQ_CHUNK, g_core.upload_next);
    for (uint16_t i = 0; i < c->count; i++)
        proto_chunk_step(c, i, &g_core.steps[c->first_step + i]);
    g_core.upload_next = (uint16_t)(g_core.upload_next + c->count);
    return CMD_OK;
}
static const cmd_t cmd_SEQ_CHUNK = {true, decode_seq_chunk, on_SEQ_CHUNK, NULL};

static cmd_result_t on_SEQ_COMMIT(const cmd_request_t *req) {
    VERIFY(g_core.store == CORE_STORE_UPLOADING, PROTO_ERR_STATE, state_detail());
    VERIFY(g_core.upload_next == g_core.step_count, PROTO_ERR_SEQ_INCOMPLETE, g_core.upload_next);
    uint32_t crc = proto_crc32c_init();
    for (uint16_t i = 0; i < g_core.step_count; i++)
        crc = proto_steps_crc_update(crc, &g_core.steps[i]);
    VERIFY(proto_crc32c_final(crc) == req->seq_commit.steps_crc, PROTO_ERR_SEQ_CRC, 0);
    uint16_t detail = 0;
    proto_status_t st = core_seq_validate(&detail);
    VERIFY(st == PROTO_OK, st, detail);
    core_seq_commit();
    return CMD_OK;
}
static const cmd_t cmd_SEQ_COMMIT = {true, decode_seq_commit, on_SEQ_COMMIT, NULL};

static cmd_result_t on_START(const cmd_request_t *req) {
    (void)req;
    VERIFY(g_core.state != PROTO_STATE_FAULT, PROTO_ERR_STATE, g_core.fault);
    VERIFY(g_core.store == CORE_STORE_COMMITTED, PROTO_ERR_NOT_READY, 0);
    /* The configuration may have changed since the commit: validate the whole again. */
    uint16_t detail = 0;
    proto_status_t st = core_seq_validate(&detail);
    VERIFY(st == PROTO_OK, st, detail);
    return CMD_OK;
}
/* The run starts after its answer, so the answer precedes the run's first event. */
static void start_after(void) {
    core_run_start();
}
static const cmd_t cmd_START = {true, NULL, on_START, start_after};

static cmd_result_t on_STOP(const cmd_request_t *req) {
    (void)req;
    /* Idle first, answer second: the answer proves the outputs are idle. */
    if (core_run_active())
        hal_gpio_all_idle();
    return CMD_OK;
}
/* The cut run's records and SEQ_DONE follow the answer. */
static const cmd_t cmd_STOP = {false, NULL, on_STOP, core_run_stop};

static cmd_result_t on_STATUS(const cmd_request_t *req) {
    (void)req;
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
    REPLY(proto_status_report_encode, &r);
}
static const cmd_t cmd_STATUS = {false, NULL, on_STATUS, NULL};

static cmd_result_t on_CONFIG_SET(const cmd_request_t *req) {
    uint16_t detail = 0;
    proto_status_t st = core_config_apply(&req->config, &detail);
    VERIFY(st == PROTO_OK, st, detail); /* nothing was taken */
    core_settings_save();
    return CMD_OK;
}
static const cmd_t cmd_CONFIG_SET = {true, decode_config, on_CONFIG_SET, NULL};

static cmd_result_t on_CONFIG_GET(const cmd_request_t *req) {
    (void)req;
    proto_config_resp_t r = {.result = {PROTO_OK, 0}, .config = g_core.cfg};
    REPLY(proto_config_resp_encode, &r);
}
static const cmd_t cmd_CONFIG_GET = {false, NULL, on_CONFIG_GET, NULL};

static cmd_result_t on_REBOOT_BOOT(const cmd_request_t *req) {
    (void)req; /* the list's check verified the key */
    return CMD_OK;
}
/* core_task() enters the bootloader once the answer has been flushed. */
static void reboot_after(void) {
    g_core.bootloader_requested = true;
}
static const cmd_t cmd_REBOOT_BOOT = {true, decode_reboot, on_REBOOT_BOOT, reboot_after};

/* ---- dispatch ---- */

static const cmd_t *const cmd_table[PROTO_MSG_MAX + 1u] = {
#define X_ENTRY(name, code, layout, size, elem, max_elems, response, retry)                        \
    [PROTO_MSG_##name] = &cmd_##name,
    PROTO_REQUESTS(X_ENTRY)
#undef X_ENTRY
};

bool core_cmd_idle_only(uint8_t type) {
    return type <= PROTO_MSG_MAX && cmd_table[type] != NULL && cmd_table[type]->idle_only;
}

/* Steps 4 and 5 of the checks: the entry's preconditions, then its handler. */
static cmd_result_t run_command(const cmd_t *c, const proto_header_t *h, const uint8_t *payload) {
    VERIFY(!(c->idle_only && core_run_active()), PROTO_ERR_BUSY, 0);
    cmd_request_t req;
    memset(&req, 0, sizeof req);
    if (c->decode != NULL)
        ENSURE(c->decode(payload, h->length, &req) == PROTO_OK); /* the list's check passed */
    return c->handle(&req);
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
    /* 4. preconditions, 5. the handler: state, then meaning. */
    const cmd_t *c = cmd_table[h->type]; /* every request of the list has an entry */
    cmd_result_t r = run_command(c, h, payload);
    if (r.status == PROTO_ERR_INTERNAL) {
        core_internal_fault(r.detail);
        return;
    }
    /* The one place that answers. */
    if (r.status == PROTO_OK && r.reply_len > 0)
        core_link_send(h->type, h->seq, PROTO_FLAG_RESPONSE, reply_buf, r.reply_len);
    else
        core_send_result(h->type, h->seq, r.status, r.detail);
    if (r.status == PROTO_OK && c->after != NULL)
        c->after();
}
