/* Encode/decode of every protocol-1 message. Offsets are spelled out per field; sizes are checked
 * at compile time against the layout comments. */
#include "fringe/proto.h"

#include <string.h>

#include "fringe/crc32c.h"
#include "wire.h"

_Static_assert(PROTO_HEADER_SIZE == 8, "header size");
_Static_assert(PROTO_RESULT_SIZE == 4, "result size");
_Static_assert(PROTO_HELLO_SIZE == 2, "hello size");
_Static_assert(PROTO_INFO_SIZE_1_0 ==
                   4 + 4 + 4 + PROTO_BOARD_LEN + PROTO_UID_LEN + 4 + 4 + 4 + 4 + 8,
               "info size (1.0)");
_Static_assert(PROTO_INFO_SIZE == PROTO_INFO_SIZE_1_0 + 4, "info size");
_Static_assert(PROTO_PONG_SIZE == 4 + 4 + 8, "pong size");
_Static_assert(PROTO_SEQ_BEGIN_SIZE == 2 + 1 + 1 + 4 + 4 + 4, "seq begin size");
_Static_assert(PROTO_STEP_SIZE == 2 + 2 + 4 + 4, "step size");
_Static_assert(PROTO_MAX_CHUNK_STEPS == 85, "chunk steps");
_Static_assert(PROTO_STATUS_REPORT_SIZE == 4 + 1 + 1 + 2 + 2 + 2 + 4 * 4 + 8, "status size");
_Static_assert(PROTO_EVENT_SIZE == 8 + 4 + 2 + 2 + 2 + 2, "event size");
_Static_assert(PROTO_MAX_EVENTS_PER_BATCH == 50, "events per batch");
_Static_assert(PROTO_EVENT_LOSS_SIZE == 4 + 4 + 8, "loss size");
_Static_assert(PROTO_LOG_HEADER_SIZE + PROTO_LOG_MAX_TEXT <= PROTO_MAX_PAYLOAD, "log size");
_Static_assert(PROTO_ERROR_SIZE == 2 + 2 + 2 + 1 + 1, "error size");
_Static_assert(PROTO_SEQ_DONE_SIZE == 2 + 2 + 4 + 4 + 4, "done size");
_Static_assert(PROTO_CONFIG_SIZE == 2 + 2 + 6 * 4 + 2 + 2, "config size");
_Static_assert(PROTO_CONFIG_OFF_trig_pulse_us + 2 == PROTO_CONFIG_SIZE,
               "config fields fill the payload");
_Static_assert(PROTO_MAX_ENCODED_FRAME <= 1100, "encoded frame bound");

/* ---- the message list ---- */
static const proto_msg_info_t msg_table[] = {
#define X_REQ(name, code, layout, size, elem, max_elems, response, retry)                          \
    {code,     #name, PROTO_DIR_REQUEST, PROTO_LAYOUT_##layout, size, elem, max_elems,             \
     response, retry, proto_check_##name},
#define X_DEV(name, code, layout, size, elem, max_elems, response, retry)                          \
    {code,     #name, PROTO_DIR_DEVICE,  PROTO_LAYOUT_##layout, size, elem, max_elems,             \
     response, retry, proto_check_##name},
    PROTO_REQUESTS(X_REQ) PROTO_DEVICE_MESSAGES(X_DEV)
#undef X_REQ
#undef X_DEV
};
#define MSG_COUNT (sizeof msg_table / sizeof msg_table[0])

/* Every code at most PROTO_MSG_MAX, and one of them equal to it. */
#define X_MAX(name, code, layout, size, elem, max_elems, response, retry)                          \
    _Static_assert((code) >= 1 && (code) <= PROTO_MSG_MAX, #name " outside 1..PROTO_MSG_MAX");
PROTO_MESSAGES(X_MAX)
#undef X_MAX

const proto_msg_info_t *proto_msg_info(uint8_t type) {
    for (size_t i = 0; i < MSG_COUNT; i++)
        if (msg_table[i].type == type)
            return &msg_table[i];
    return NULL;
}

const proto_msg_info_t *proto_msg_table(size_t *count) {
    *count = MSG_COUNT;
    return msg_table;
}

proto_status_t proto_msg_check(uint8_t type, const uint8_t *p, size_t len, uint16_t *detail) {
    const proto_msg_info_t *m = proto_msg_info(type);
    *detail = 0;
    if (m == NULL)
        return PROTO_ERR_UNKNOWN_TYPE;
    return m->check(p, len, detail);
}

bool proto_type_is_request(uint8_t type) {
    const proto_msg_info_t *m = proto_msg_info(type);
    return m != NULL && m->dir == PROTO_DIR_REQUEST;
}

const char *proto_type_str(uint8_t type) {
    const proto_msg_info_t *m = proto_msg_info(type);
    return m ? m->name : "?";
}

/* ---- payload checks: each returns the first failing field with its byte offset ---- */
#define FAIL_AT(st, off)                                                                           \
    do {                                                                                           \
        *detail = (uint16_t)(off);                                                                 \
        return (st);                                                                               \
    } while (0)
/* A fixed-size payload (or an array's header): shorter fails, longer is a later revision. */
#define NEED_AT_LEAST(n)                                                                           \
    do {                                                                                           \
        *detail = 0;                                                                               \
        if ((p == NULL && len > 0) || len < (n))                                                   \
            FAIL_AT(PROTO_ERR_LENGTH, (n));                                                        \
    } while (0)

/* Count at `count_off` (u16) in 1..max_elems, and the payload exactly header + count * elem. */
static proto_status_t check_array(const uint8_t *p, size_t len, size_t header, size_t count_off,
                                  size_t elem, size_t max_elems, uint16_t *detail,
                                  uint16_t *count) {
    NEED_AT_LEAST(header);
    uint16_t n = rd_u16(p + count_off);
    if (n == 0 || n > max_elems)
        FAIL_AT(PROTO_ERR_FIELD, count_off);
    size_t need = header + (size_t)n * elem;
    if (len != need)
        FAIL_AT(PROTO_ERR_LENGTH, need);
    *count = n;
    return PROTO_OK;
}

proto_status_t proto_check_HELLO(const uint8_t *p, size_t len, uint16_t *detail) {
    NEED_AT_LEAST(PROTO_HELLO_SIZE);
    if (rd_u16(p) < 64u)
        FAIL_AT(PROTO_ERR_FIELD, 0); /* host_max_payload */
    return PROTO_OK;
}
proto_status_t proto_check_PING(const uint8_t *p, size_t len, uint16_t *detail) {
    NEED_AT_LEAST(PROTO_PING_SIZE);
    return PROTO_OK;
}
proto_status_t proto_check_SEQ_BEGIN(const uint8_t *p, size_t len, uint16_t *detail) {
    NEED_AT_LEAST(PROTO_SEQ_BEGIN_SIZE);
    /* step_count's domain (1..max_steps) is the device's: SEQ_EMPTY / SEQ_TOO_LONG. */
    if (p[2] > PROTO_MODE_SLAVE)
        FAIL_AT(PROTO_ERR_MODE, 2);
    return PROTO_OK;
}
proto_status_t proto_check_SEQ_CHUNK(const uint8_t *p, size_t len, uint16_t *detail) {
    uint16_t n = 0;
    proto_status_t st = check_array(p, len, PROTO_CHUNK_HEADER_SIZE, 2, PROTO_STEP_SIZE,
                                    PROTO_MAX_CHUNK_STEPS, detail, &n);
    if (st != PROTO_OK)
        return st;
    if ((uint32_t)rd_u16(p) + n > 0xFFFFu)
        FAIL_AT(PROTO_ERR_FIELD, 0); /* first_step */
    for (uint16_t i = 0; i < n; i++) {
        size_t off = PROTO_CHUNK_HEADER_SIZE + (size_t)i * PROTO_STEP_SIZE + 2u;
        if (rd_u16(p + off) & (uint16_t)~PROTO_STEP_FLAGS_MASK)
            FAIL_AT(PROTO_ERR_FIELD, off); /* a reserved step flag */
    }
    return PROTO_OK;
}
proto_status_t proto_check_SEQ_COMMIT(const uint8_t *p, size_t len, uint16_t *detail) {
    NEED_AT_LEAST(PROTO_SEQ_COMMIT_SIZE);
    return PROTO_OK;
}
proto_status_t proto_check_START(const uint8_t *p, size_t len, uint16_t *detail) {
    (void)p;
    (void)len;
    *detail = 0;
    return PROTO_OK;
}
proto_status_t proto_check_STOP(const uint8_t *p, size_t len, uint16_t *detail) {
    return proto_check_START(p, len, detail);
}
proto_status_t proto_check_STATUS(const uint8_t *p, size_t len, uint16_t *detail) {
    return proto_check_START(p, len, detail);
}
proto_status_t proto_check_CONFIG_GET(const uint8_t *p, size_t len, uint16_t *detail) {
    return proto_check_START(p, len, detail);
}
static void config_read(const uint8_t *b, proto_config_t *m);
proto_status_t proto_check_CONFIG_SET(const uint8_t *p, size_t len, uint16_t *detail) {
    NEED_AT_LEAST(PROTO_CONFIG_SIZE);
    proto_config_t c;
    config_read(p, &c);
    return proto_config_check(&c, detail);
}
proto_status_t proto_check_REBOOT_BOOT(const uint8_t *p, size_t len, uint16_t *detail) {
    NEED_AT_LEAST(PROTO_REBOOT_SIZE);
    if (rd_u32(p) != PROTO_REBOOT_KEY)
        FAIL_AT(PROTO_ERR_FIELD, 0);
    return PROTO_OK;
}
proto_status_t proto_check_EVENT(const uint8_t *p, size_t len, uint16_t *detail) {
    uint16_t n = 0;
    proto_status_t st = check_array(p, len, PROTO_EVENT_HEADER_SIZE, 4, PROTO_EVENT_SIZE,
                                    PROTO_MAX_EVENTS_PER_BATCH, detail, &n);
    if (st != PROTO_OK)
        return st;
    for (uint16_t i = 0; i < n; i++) {
        size_t off = PROTO_EVENT_HEADER_SIZE + (size_t)i * PROTO_EVENT_SIZE + 16u;
        uint16_t flags = rd_u16(p + off);
        if ((flags & (uint16_t)~PROTO_EVT_FLAGS_MASK) ||
            ((flags & PROTO_EVT_STROBE_OK) && (flags & PROTO_EVT_STROBE_MISSING)))
            FAIL_AT(PROTO_ERR_FIELD, off);
    }
    return PROTO_OK;
}
proto_status_t proto_check_EVENT_LOSS(const uint8_t *p, size_t len, uint16_t *detail) {
    NEED_AT_LEAST(PROTO_EVENT_LOSS_SIZE);
    uint32_t lost = rd_u32(p);
    if (lost == 0)
        FAIL_AT(PROTO_ERR_FIELD, 0);
    if (rd_u64(p + 8) < lost)
        FAIL_AT(PROTO_ERR_FIELD, 8);
    return PROTO_OK;
}
proto_status_t proto_check_LOG(const uint8_t *p, size_t len, uint16_t *detail) {
    NEED_AT_LEAST(PROTO_LOG_HEADER_SIZE);
    if (len > PROTO_LOG_HEADER_SIZE + PROTO_LOG_MAX_TEXT)
        FAIL_AT(PROTO_ERR_LENGTH, PROTO_LOG_HEADER_SIZE + PROTO_LOG_MAX_TEXT);
    if (p[0] > PROTO_LOG_ERROR)
        FAIL_AT(PROTO_ERR_FIELD, 0);
    for (size_t i = PROTO_LOG_HEADER_SIZE; i < len; i++)
        if (p[i] == 0)
            FAIL_AT(PROTO_ERR_FIELD, i); /* text is UTF-8 without NUL */
    return PROTO_OK;
}
proto_status_t proto_check_ERROR(const uint8_t *p, size_t len, uint16_t *detail) {
    NEED_AT_LEAST(PROTO_ERROR_SIZE);
    uint16_t st = rd_u16(p);
    if (st == PROTO_OK || !proto_status_known(st))
        FAIL_AT(PROTO_ERR_FIELD, 0);
    return PROTO_OK;
}
proto_status_t proto_check_SEQ_DONE(const uint8_t *p, size_t len, uint16_t *detail) {
    NEED_AT_LEAST(PROTO_SEQ_DONE_SIZE);
    if (!proto_status_known(rd_u16(p)))
        FAIL_AT(PROTO_ERR_FIELD, 0);
    return PROTO_OK;
}

/* Common guards. */
#define NEED_CAP(n)                                                                                \
    do {                                                                                           \
        if (buf == NULL || cap < (n))                                                              \
            return PROTO_ERR_BUFFER;                                                               \
    } while (0)
/* Runs the type's payload check (the field offset is the check's business: see proto.h). */
#define CHECKED(name)                                                                              \
    do {                                                                                           \
        uint16_t detail_ = 0;                                                                      \
        proto_status_t st_ = proto_check_##name(p, len, &detail_);                                 \
        if (st_ != PROTO_OK)                                                                       \
            return st_;                                                                            \
    } while (0)
#define NEED_LEN(n)                                                                                \
    do {                                                                                           \
        if (p == NULL || len < (n))                                                                \
            return PROTO_ERR_LENGTH;                                                               \
    } while (0)

static bool status_known(uint16_t s) {
    return proto_status_known(s);
}

/* ---- result ---- */
static void result_write(const proto_result_t *r, uint8_t *b) {
    wr_u16(b, r->status);
    wr_u16(b + 2, r->detail);
}
static void result_read(const uint8_t *b, proto_result_t *r) {
    r->status = rd_u16(b);
    r->detail = rd_u16(b + 2);
}

proto_status_t proto_result_encode(const proto_result_t *m, uint8_t *buf, size_t cap, size_t *len) {
    NEED_CAP(PROTO_RESULT_SIZE);
    result_write(m, buf);
    *len = PROTO_RESULT_SIZE;
    return PROTO_OK;
}
proto_status_t proto_result_decode(const uint8_t *p, size_t len, proto_result_t *m) {
    NEED_LEN(PROTO_RESULT_SIZE);
    result_read(p, m);
    if (!status_known(m->status))
        return PROTO_ERR_FIELD;
    return PROTO_OK;
}

/* ---- HELLO ---- */
proto_status_t proto_hello_encode(const proto_hello_t *m, uint8_t *buf, size_t cap, size_t *len) {
    NEED_CAP(PROTO_HELLO_SIZE);
    wr_u16(buf, m->host_max_payload);
    *len = PROTO_HELLO_SIZE;
    return PROTO_OK;
}
proto_status_t proto_hello_decode(const uint8_t *p, size_t len, proto_hello_t *m) {
    CHECKED(HELLO);
    m->host_max_payload = rd_u16(p);
    return PROTO_OK;
}

/* ---- INFO ----
 * 0 result | 4 proto_version | 5 fw_major | 6 fw_minor | 7 fw_patch | 8 build_id
 * 12 board[16] | 28 uid[12] | 40 capabilities | 44 max_steps | 46 max_payload | 48 timer_hz
 * 52 event_capacity | 54 reset_cause | 56 min_exposure_us | 60 max_exposure_us */
proto_status_t proto_info_encode(const proto_info_t *m, uint8_t *buf, size_t cap, size_t *len) {
    NEED_CAP(PROTO_INFO_SIZE);
    result_write(&m->result, buf);
    buf[4] = m->proto_version;
    buf[5] = m->fw_major;
    buf[6] = m->fw_minor;
    buf[7] = m->fw_patch;
    wr_u32(buf + 8, m->build_id);
    memset(buf + 12, 0, PROTO_BOARD_LEN);
    for (size_t i = 0; i < PROTO_BOARD_LEN && m->board[i]; i++)
        buf[12 + i] = (uint8_t)m->board[i];
    memcpy(buf + 28, m->uid, PROTO_UID_LEN);
    wr_u32(buf + 40, m->capabilities);
    wr_u16(buf + 44, m->max_steps);
    wr_u16(buf + 46, m->max_payload);
    wr_u32(buf + 48, m->timer_hz);
    wr_u16(buf + 52, m->event_capacity);
    wr_u16(buf + 54, m->reset_cause);
    wr_u32(buf + 56, m->min_exposure_us);
    wr_u32(buf + 60, m->max_exposure_us);
    wr_u32(buf + 64, m->notice_us);
    *len = PROTO_INFO_SIZE;
    return PROTO_OK;
}
proto_status_t proto_info_decode(const uint8_t *p, size_t len, proto_info_t *m) {
    NEED_LEN(PROTO_INFO_SIZE_1_0); /* a 1.0 device sends no notice_us */
    memset(m, 0, sizeof *m);
    result_read(p, &m->result);
    m->proto_version = p[4];
    m->fw_major = p[5];
    m->fw_minor = p[6];
    m->fw_patch = p[7];
    m->build_id = rd_u32(p + 8);
    bool ended = false;
    for (size_t i = 0; i < PROTO_BOARD_LEN; i++) {
        uint8_t c = p[12 + i];
        if (c == 0) {
            ended = true;
        } else if (ended || c < 0x20 || c > 0x7E) {
            return PROTO_ERR_FIELD; /* printable ASCII, NUL padding only at the end */
        }
        m->board[i] = ended ? '\0' : (char)c;
    }
    m->board[PROTO_BOARD_LEN] = '\0';
    memcpy(m->uid, p + 28, PROTO_UID_LEN);
    m->capabilities = rd_u32(p + 40);
    m->max_steps = rd_u16(p + 44);
    m->max_payload = rd_u16(p + 46);
    m->timer_hz = rd_u32(p + 48);
    m->event_capacity = rd_u16(p + 52);
    m->reset_cause = rd_u16(p + 54);
    m->min_exposure_us = rd_u32(p + 56);
    m->max_exposure_us = rd_u32(p + 60);
    m->notice_us = len >= PROTO_INFO_SIZE ? rd_u32(p + 64) : 0u;
    if (!status_known(m->result.status) || m->timer_hz == 0 || m->max_payload < 64 ||
        m->min_exposure_us > m->max_exposure_us)
        return PROTO_ERR_FIELD;
    return PROTO_OK;
}

/* ---- PING / PONG ---- */
proto_status_t proto_ping_encode(const proto_ping_t *m, uint8_t *buf, size_t cap, size_t *len) {
    NEED_CAP(PROTO_PING_SIZE);
    wr_u32(buf, m->token);
    *len = PROTO_PING_SIZE;
    return PROTO_OK;
}
proto_status_t proto_ping_decode(const uint8_t *p, size_t len, proto_ping_t *m) {
    CHECKED(PING);
    m->token = rd_u32(p);
    return PROTO_OK;
}
proto_status_t proto_pong_encode(const proto_pong_t *m, uint8_t *buf, size_t cap, size_t *len) {
    NEED_CAP(PROTO_PONG_SIZE);
    result_write(&m->result, buf);
    wr_u32(buf + 4, m->token);
    wr_u64(buf + 8, m->device_ticks);
    *len = PROTO_PONG_SIZE;
    return PROTO_OK;
}
proto_status_t proto_pong_decode(const uint8_t *p, size_t len, proto_pong_t *m) {
    NEED_LEN(PROTO_PONG_SIZE);
    result_read(p, &m->result);
    m->token = rd_u32(p + 4);
    m->device_ticks = rd_u64(p + 8);
    if (!status_known(m->result.status))
        return PROTO_ERR_FIELD;
    return PROTO_OK;
}

/* ---- SEQ_BEGIN: 0 step_count | 2 mode | 3 reserved | 4 loop_count | 8 slave_delay_us | 12
 * reserved */
proto_status_t proto_seq_begin_encode(const proto_seq_begin_t *m, uint8_t *buf, size_t cap,
                                      size_t *len) {
    NEED_CAP(PROTO_SEQ_BEGIN_SIZE);
    if (m->mode > PROTO_MODE_SLAVE)
        return PROTO_ERR_FIELD;
    memset(buf, 0, PROTO_SEQ_BEGIN_SIZE);
    wr_u16(buf, m->step_count);
    buf[2] = m->mode;
    wr_u32(buf + 4, m->loop_count);
    wr_u32(buf + 8, m->slave_delay_us);
    *len = PROTO_SEQ_BEGIN_SIZE;
    return PROTO_OK;
}
proto_status_t proto_seq_begin_decode(const uint8_t *p, size_t len, proto_seq_begin_t *m) {
    CHECKED(SEQ_BEGIN);
    m->step_count = rd_u16(p);
    m->mode = p[2];
    m->loop_count = rd_u32(p + 4);
    m->slave_delay_us = rd_u32(p + 8);
    return PROTO_OK;
}

/* ---- steps: 0 pattern | 2 flags | 4 exposure_us | 8 period_us ---- */
void proto_step_write(const proto_step_t *s, uint8_t out[PROTO_STEP_SIZE]) {
    wr_u16(out, s->pattern);
    wr_u16(out + 2, s->flags);
    wr_u32(out + 4, s->exposure_us);
    wr_u32(out + 8, s->period_us);
}
void proto_step_read(const uint8_t in[PROTO_STEP_SIZE], proto_step_t *s) {
    s->pattern = rd_u16(in);
    s->flags = rd_u16(in + 2);
    s->exposure_us = rd_u32(in + 4);
    s->period_us = rd_u32(in + 8);
}

uint32_t proto_steps_crc_update(uint32_t state, const proto_step_t *s) {
    uint8_t b[PROTO_STEP_SIZE];
    proto_step_write(s, b);
    return proto_crc32c_update(state, b, sizeof b);
}

/* ---- SEQ_CHUNK: 0 first_step | 2 count | 4 steps[count] ---- */
proto_status_t proto_seq_chunk_encode(uint16_t first_step, const proto_step_t *steps,
                                      uint16_t count, uint8_t *buf, size_t cap, size_t *len) {
    if (count == 0 || count > PROTO_MAX_CHUNK_STEPS || (steps == NULL))
        return PROTO_ERR_FIELD;
    size_t need = PROTO_CHUNK_HEADER_SIZE + (size_t)count * PROTO_STEP_SIZE;
    NEED_CAP(need);
    wr_u16(buf, first_step);
    wr_u16(buf + 2, count);
    for (uint16_t i = 0; i < count; i++)
        proto_step_write(&steps[i], buf + PROTO_CHUNK_HEADER_SIZE + (size_t)i * PROTO_STEP_SIZE);
    *len = need;
    return PROTO_OK;
}
proto_status_t proto_seq_chunk_decode(const uint8_t *p, size_t len, proto_seq_chunk_t *m) {
    CHECKED(SEQ_CHUNK);
    m->first_step = rd_u16(p);
    m->count = rd_u16(p + 2);
    m->steps = p + PROTO_CHUNK_HEADER_SIZE;
    return PROTO_OK;
}
void proto_chunk_step(const proto_seq_chunk_t *m, uint16_t i, proto_step_t *out) {
    proto_step_read(m->steps + (size_t)i * PROTO_STEP_SIZE, out);
}

/* ---- SEQ_COMMIT ---- */
proto_status_t proto_seq_commit_encode(const proto_seq_commit_t *m, uint8_t *buf, size_t cap,
                                       size_t *len) {
    NEED_CAP(PROTO_SEQ_COMMIT_SIZE);
    wr_u32(buf, m->steps_crc);
    *len = PROTO_SEQ_COMMIT_SIZE;
    return PROTO_OK;
}
proto_status_t proto_seq_commit_decode(const uint8_t *p, size_t len, proto_seq_commit_t *m) {
    CHECKED(SEQ_COMMIT);
    m->steps_crc = rd_u32(p);
    return PROTO_OK;
}

/* ---- STATUS report:
 * 0 result | 4 state | 5 mode | 6 fault | 8 current_step | 10 step_count | 12 loop
 * 16 events_produced | 20 events_lost | 24 strobe_missing | 28 uptime_ticks */
proto_status_t proto_status_report_encode(const proto_status_report_t *m, uint8_t *buf, size_t cap,
                                          size_t *len) {
    NEED_CAP(PROTO_STATUS_REPORT_SIZE);
    if (m->state > PROTO_STATE_FAULT || m->mode > PROTO_MODE_SLAVE)
        return PROTO_ERR_FIELD;
    result_write(&m->result, buf);
    buf[4] = m->state;
    buf[5] = m->mode;
    wr_u16(buf + 6, m->fault);
    wr_u16(buf + 8, m->current_step);
    wr_u16(buf + 10, m->step_count);
    wr_u32(buf + 12, m->loop);
    wr_u32(buf + 16, m->events_produced);
    wr_u32(buf + 20, m->events_lost);
    wr_u32(buf + 24, m->strobe_missing);
    wr_u64(buf + 28, m->uptime_ticks);
    *len = PROTO_STATUS_REPORT_SIZE;
    return PROTO_OK;
}
proto_status_t proto_status_report_decode(const uint8_t *p, size_t len, proto_status_report_t *m) {
    NEED_LEN(PROTO_STATUS_REPORT_SIZE);
    result_read(p, &m->result);
    m->state = p[4];
    m->mode = p[5];
    m->fault = rd_u16(p + 6);
    m->current_step = rd_u16(p + 8);
    m->step_count = rd_u16(p + 10);
    m->loop = rd_u32(p + 12);
    m->events_produced = rd_u32(p + 16);
    m->events_lost = rd_u32(p + 20);
    m->strobe_missing = rd_u32(p + 24);
    m->uptime_ticks = rd_u64(p + 28);
    if (!status_known(m->result.status) || m->state > PROTO_STATE_FAULT ||
        m->mode > PROTO_MODE_SLAVE || !status_known(m->fault))
        return PROTO_ERR_FIELD;
    return PROTO_OK;
}

/* ---- EVENT: 0 first_index | 4 count | 6 reserved | 8 records[count]
 * record: 0 timestamp | 8 loop | 12 step | 14 pattern | 16 flags | 18 strobe_delay */
void proto_event_write(const proto_event_t *e, uint8_t out[PROTO_EVENT_SIZE]) {
    wr_u64(out, e->timestamp);
    wr_u32(out + 8, e->loop);
    wr_u16(out + 12, e->step);
    wr_u16(out + 14, e->pattern);
    wr_u16(out + 16, e->flags);
    wr_u16(out + 18, e->strobe_delay);
}
void proto_event_read(const uint8_t in[PROTO_EVENT_SIZE], proto_event_t *e) {
    e->timestamp = rd_u64(in);
    e->loop = rd_u32(in + 8);
    e->step = rd_u16(in + 12);
    e->pattern = rd_u16(in + 14);
    e->flags = rd_u16(in + 16);
    e->strobe_delay = rd_u16(in + 18);
}
proto_status_t proto_event_batch_encode(uint32_t first_index, const proto_event_t *events,
                                        uint16_t count, uint8_t *buf, size_t cap, size_t *len) {
    if (count == 0 || count > PROTO_MAX_EVENTS_PER_BATCH || events == NULL)
        return PROTO_ERR_FIELD;
    size_t need = PROTO_EVENT_HEADER_SIZE + (size_t)count * PROTO_EVENT_SIZE;
    NEED_CAP(need);
    wr_u32(buf, first_index);
    wr_u16(buf + 4, count);
    wr_u16(buf + 6, 0);
    for (uint16_t i = 0; i < count; i++)
        proto_event_write(&events[i], buf + PROTO_EVENT_HEADER_SIZE + (size_t)i * PROTO_EVENT_SIZE);
    *len = need;
    return PROTO_OK;
}
proto_status_t proto_event_batch_decode(const uint8_t *p, size_t len, proto_event_batch_t *m) {
    CHECKED(EVENT);
    m->first_index = rd_u32(p);
    m->count = rd_u16(p + 4);
    m->records = p + PROTO_EVENT_HEADER_SIZE;
    return PROTO_OK;
}
void proto_batch_event(const proto_event_batch_t *m, uint16_t i, proto_event_t *out) {
    proto_event_read(m->records + (size_t)i * PROTO_EVENT_SIZE, out);
}

/* ---- EVENT_LOSS: 0 lost | 4 first_lost_index | 8 total_lost ---- */
proto_status_t proto_event_loss_encode(const proto_event_loss_t *m, uint8_t *buf, size_t cap,
                                       size_t *len) {
    NEED_CAP(PROTO_EVENT_LOSS_SIZE);
    wr_u32(buf, m->lost);
    wr_u32(buf + 4, m->first_lost_index);
    wr_u64(buf + 8, m->total_lost);
    *len = PROTO_EVENT_LOSS_SIZE;
    return PROTO_OK;
}
proto_status_t proto_event_loss_decode(const uint8_t *p, size_t len, proto_event_loss_t *m) {
    CHECKED(EVENT_LOSS);
    m->lost = rd_u32(p);
    m->first_lost_index = rd_u32(p + 4);
    m->total_lost = rd_u64(p + 8);
    return PROTO_OK;
}

/* ---- LOG: 0 level | 1 reserved | 2 code | 4 timestamp | 12 text[n] ---- */
proto_status_t proto_log_encode(const proto_log_t *m, uint8_t *buf, size_t cap, size_t *len) {
    if (m->level > PROTO_LOG_ERROR || m->text_len > PROTO_LOG_MAX_TEXT ||
        (m->text_len && m->text == NULL))
        return PROTO_ERR_FIELD;
    size_t need = PROTO_LOG_HEADER_SIZE + m->text_len;
    NEED_CAP(need);
    buf[0] = m->level;
    buf[1] = 0;
    wr_u16(buf + 2, m->code);
    wr_u64(buf + 4, m->timestamp);
    if (m->text_len)
        memcpy(buf + PROTO_LOG_HEADER_SIZE, m->text, m->text_len);
    *len = need;
    return PROTO_OK;
}
proto_status_t proto_log_decode(const uint8_t *p, size_t len, proto_log_t *m) {
    CHECKED(LOG);
    m->level = p[0];
    m->code = rd_u16(p + 2);
    m->timestamp = rd_u64(p + 4);
    m->text = (const char *)(p + PROTO_LOG_HEADER_SIZE);
    m->text_len = (uint16_t)(len - PROTO_LOG_HEADER_SIZE);
    return PROTO_OK;
}

/* ---- ERROR: 0 status | 2 detail | 4 ref_seq | 6 ref_type | 7 reserved ---- */
proto_status_t proto_error_encode(const proto_error_t *m, uint8_t *buf, size_t cap, size_t *len) {
    NEED_CAP(PROTO_ERROR_SIZE);
    if (m->status == PROTO_OK)
        return PROTO_ERR_FIELD;
    wr_u16(buf, m->status);
    wr_u16(buf + 2, m->detail);
    wr_u16(buf + 4, m->ref_seq);
    buf[6] = m->ref_type;
    buf[7] = 0;
    *len = PROTO_ERROR_SIZE;
    return PROTO_OK;
}
proto_status_t proto_error_decode(const uint8_t *p, size_t len, proto_error_t *m) {
    CHECKED(ERROR);
    m->status = rd_u16(p);
    m->detail = rd_u16(p + 2);
    m->ref_seq = rd_u16(p + 4);
    m->ref_type = p[6];
    return PROTO_OK;
}

/* ---- SEQ_DONE: 0 reason | 2 last_step | 4 loops | 8 events | 12 strobe_missing ---- */
proto_status_t proto_seq_done_encode(const proto_seq_done_t *m, uint8_t *buf, size_t cap,
                                     size_t *len) {
    NEED_CAP(PROTO_SEQ_DONE_SIZE);
    wr_u16(buf, m->reason);
    wr_u16(buf + 2, m->last_step);
    wr_u32(buf + 4, m->loops);
    wr_u32(buf + 8, m->events);
    wr_u32(buf + 12, m->strobe_missing);
    *len = PROTO_SEQ_DONE_SIZE;
    return PROTO_OK;
}
proto_status_t proto_seq_done_decode(const uint8_t *p, size_t len, proto_seq_done_t *m) {
    CHECKED(SEQ_DONE);
    m->reason = rd_u16(p);
    m->last_step = rd_u16(p + 2);
    m->loops = rd_u32(p + 4);
    m->events = rd_u32(p + 8);
    m->strobe_missing = rd_u32(p + 12);
    return PROTO_OK;
}

/* ---- CONFIG: the fields of PROTO_CONFIG_FIELDS (§4.13) */
#define CFG_AT(b, name) ((b) + PROTO_CONFIG_OFF_##name)
static void config_write(const proto_config_t *m, uint8_t *b) {
    wr_u16(CFG_AT(b, polarity), m->polarity);
    wr_u16(CFG_AT(b, reserved), 0);
    wr_u32(CFG_AT(b, min_exposure_us), m->min_exposure_us);
    wr_u32(CFG_AT(b, max_exposure_us), m->max_exposure_us);
    wr_u32(CFG_AT(b, settle_us), m->settle_us);
    wr_u32(CFG_AT(b, dead_time_us), m->dead_time_us);
    wr_u32(CFG_AT(b, strobe_window_us), m->strobe_window_us);
    wr_u32(CFG_AT(b, link_timeout_ms), m->link_timeout_ms);
    wr_u16(CFG_AT(b, pattern_count), m->pattern_count);
    wr_u16(CFG_AT(b, trig_pulse_us), m->trig_pulse_us);
}
static void config_read(const uint8_t *b, proto_config_t *m) {
    m->polarity = rd_u16(CFG_AT(b, polarity));
    m->min_exposure_us = rd_u32(CFG_AT(b, min_exposure_us));
    m->max_exposure_us = rd_u32(CFG_AT(b, max_exposure_us));
    m->settle_us = rd_u32(CFG_AT(b, settle_us));
    m->dead_time_us = rd_u32(CFG_AT(b, dead_time_us));
    m->strobe_window_us = rd_u32(CFG_AT(b, strobe_window_us));
    m->link_timeout_ms = rd_u32(CFG_AT(b, link_timeout_ms));
    m->pattern_count = rd_u16(CFG_AT(b, pattern_count));
    m->trig_pulse_us = rd_u16(CFG_AT(b, trig_pulse_us));
}
#undef CFG_AT

proto_status_t proto_config_check(const proto_config_t *m, uint16_t *field_offset) {
    uint16_t off = 0xFFFF;
    if (m->polarity & (uint16_t)~PROTO_LINE_MASK)
        off = PROTO_CONFIG_OFF_polarity;
    else if (m->min_exposure_us == 0)
        off = PROTO_CONFIG_OFF_min_exposure_us;
    else if (m->max_exposure_us < m->min_exposure_us)
        off = PROTO_CONFIG_OFF_max_exposure_us;
    else if (m->strobe_window_us == 0)
        off = PROTO_CONFIG_OFF_strobe_window_us;
    else if (m->pattern_count == 0 || m->pattern_count > 256)
        off = PROTO_CONFIG_OFF_pattern_count;
    else if (m->trig_pulse_us == 0)
        off = PROTO_CONFIG_OFF_trig_pulse_us;
    if (off == 0xFFFF)
        return PROTO_OK;
    if (field_offset)
        *field_offset = off;
    return PROTO_ERR_CONFIG;
}

proto_status_t proto_config_encode(const proto_config_t *m, uint8_t *buf, size_t cap, size_t *len) {
    NEED_CAP(PROTO_CONFIG_SIZE);
    if (m->polarity & (uint16_t)~PROTO_LINE_MASK)
        return PROTO_ERR_FIELD;
    config_write(m, buf);
    *len = PROTO_CONFIG_SIZE;
    return PROTO_OK;
}
proto_status_t proto_config_decode(const uint8_t *p, size_t len, proto_config_t *m) {
    NEED_LEN(PROTO_CONFIG_SIZE);
    config_read(p, m);
    if (m->polarity & (uint16_t)~PROTO_LINE_MASK)
        return PROTO_ERR_FIELD;
    return PROTO_OK;
}
proto_status_t proto_config_resp_encode(const proto_config_resp_t *m, uint8_t *buf, size_t cap,
                                        size_t *len) {
    NEED_CAP(PROTO_CONFIG_RESP_SIZE);
    result_write(&m->result, buf);
    config_write(&m->config, buf + PROTO_RESULT_SIZE);
    *len = PROTO_CONFIG_RESP_SIZE;
    return PROTO_OK;
}
proto_status_t proto_config_resp_decode(const uint8_t *p, size_t len, proto_config_resp_t *m) {
    NEED_LEN(PROTO_CONFIG_RESP_SIZE);
    result_read(p, &m->result);
    config_read(p + PROTO_RESULT_SIZE, &m->config);
    if (!status_known(m->result.status) || proto_config_check(&m->config, NULL) != PROTO_OK)
        return PROTO_ERR_FIELD;
    return PROTO_OK;
}

/* ---- REBOOT_BOOT ---- */
proto_status_t proto_reboot_encode(const proto_reboot_t *m, uint8_t *buf, size_t cap, size_t *len) {
    NEED_CAP(PROTO_REBOOT_SIZE);
    wr_u32(buf, m->key);
    *len = PROTO_REBOOT_SIZE;
    return PROTO_OK;
}
proto_status_t proto_reboot_decode(const uint8_t *p, size_t len, proto_reboot_t *m) {
    CHECKED(REBOOT_BOOT);
    m->key = rd_u32(p);
    return PROTO_OK;
}
