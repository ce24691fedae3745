/* fringe wire protocol, version 1: message types, their fields, and explicit little-endian
 * encode/decode functions with bounds checks (no struct casts onto the wire).
 * The specification is common/PROTOCOL.md; sizes here are checked with _Static_assert.
 *
 * Every encode function writes a payload into a caller buffer and returns PROTO_OK or
 * PROTO_ERR_BUFFER (or PROTO_ERR_FIELD for a value it refuses to put on the wire).
 * Every decode function reads a payload of `len` bytes and returns PROTO_OK, PROTO_ERR_LENGTH
 * (too short, or inconsistent with a count) or a field status (a value outside its domain);
 * the decoders of requests and device messages run proto_check_<NAME>() first, which also
 * names the offending field's offset. Fixed-size payloads may be longer than their version-1
 * size: the extra bytes are fields of a later minor revision and are ignored (see
 * "Compatibility" in PROTOCOL.md). */
#ifndef FRINGE_PROTO_H
#define FRINGE_PROTO_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fringe/frame.h"
#include "fringe/status.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- Message types ----
 * The single list of message types:
 *   X(NAME, code, layout, size, elem, max_elems, response, retry).
 *   layout   FIXED: `size` bytes; a longer payload is a later minor revision and the bytes past
 *                   `size` are ignored (one rule for every fixed-size type, applied by
 *                   proto_msg_check(), never by a handler).
 *            ARRAY: `size` header bytes, then exactly count * `elem` bytes (count 1..max_elems).
 *            TEXT:  `size` header bytes, then 0..max_elems bytes of text.
 *   response payload size of the successful response (requests only; a refused request is
 *            answered with the 4-byte result alone).
 *   retry    1: a request the host may send again after a timeout (it changes nothing on the
 *            device); 0 for every other type.
 * PROTO_REQUESTS go host -> device, PROTO_DEVICE_MESSAGES device -> host (unsolicited). They
 * generate proto_type_t, the names, the direction, the sizes, the per-type payload check
 * (proto_check_<NAME>, which every entry must define) and the firmware's dispatch, so a type
 * cannot be listed without all of them. PROTOCOL.md §4.0 is the same table (tests/common/
 * test_spec.c compares the two). */
/* clang-format off */
#define PROTO_REQUESTS(X)                                                                          \
    X(HELLO,       0x01, FIXED, PROTO_HELLO_SIZE,        0,                0,  PROTO_INFO_SIZE, 1) \
    X(PING,        0x02, FIXED, PROTO_PING_SIZE,         0,                0,  PROTO_PONG_SIZE, 1) \
    X(SEQ_BEGIN,   0x03, FIXED, PROTO_SEQ_BEGIN_SIZE,    0,                0,  PROTO_RESULT_SIZE, 0) \
    X(SEQ_CHUNK,   0x04, ARRAY, PROTO_CHUNK_HEADER_SIZE, PROTO_STEP_SIZE,  PROTO_MAX_CHUNK_STEPS, PROTO_RESULT_SIZE, 0) \
    X(SEQ_COMMIT,  0x05, FIXED, PROTO_SEQ_COMMIT_SIZE,   0,                0,  PROTO_RESULT_SIZE, 0) \
    X(START,       0x06, FIXED, 0,                       0,                0,  PROTO_RESULT_SIZE, 0) \
    X(STOP,        0x07, FIXED, 0,                       0,                0,  PROTO_RESULT_SIZE, 0) \
    X(STATUS,      0x08, FIXED, 0,                       0,                0,  PROTO_STATUS_REPORT_SIZE, 1) \
    X(CONFIG_SET,  0x0D, FIXED, PROTO_CONFIG_SIZE,       0,                0,  PROTO_RESULT_SIZE, 0) \
    X(CONFIG_GET,  0x0E, FIXED, 0,                       0,                0,  PROTO_CONFIG_RESP_SIZE, 1) \
    X(REBOOT_BOOT, 0x0F, FIXED, PROTO_REBOOT_SIZE,       0,                0,  PROTO_RESULT_SIZE, 0)
#define PROTO_DEVICE_MESSAGES(X)                                                                   \
    X(EVENT,       0x09, ARRAY, PROTO_EVENT_HEADER_SIZE, PROTO_EVENT_SIZE, PROTO_MAX_EVENTS_PER_BATCH, 0, 0) \
    X(EVENT_LOSS,  0x0A, FIXED, PROTO_EVENT_LOSS_SIZE,   0,                0,   0, 0) \
    X(LOG,         0x0B, TEXT,  PROTO_LOG_HEADER_SIZE,   1,                PROTO_LOG_MAX_TEXT, 0, 0) \
    X(ERROR,       0x0C, FIXED, PROTO_ERROR_SIZE,        0,                0,   0, 0) \
    X(SEQ_DONE,    0x10, FIXED, PROTO_SEQ_DONE_SIZE,     0,                0,   0, 0)
/* clang-format on */
#define PROTO_MESSAGES(X) PROTO_REQUESTS(X) PROTO_DEVICE_MESSAGES(X)

typedef enum {
#define PROTO_X_MSG_ENUM(name, code, layout, size, elem, max_elems, response, retry)               \
    PROTO_MSG_##name = code,
    PROTO_MESSAGES(PROTO_X_MSG_ENUM)
#undef PROTO_X_MSG_ENUM
} proto_type_t;

/* Highest type code in the list (tables indexed by type use PROTO_MSG_MAX + 1 entries). */
#define PROTO_MSG_MAX 0x10u

typedef enum { PROTO_DIR_REQUEST = 1, PROTO_DIR_DEVICE = 2 } proto_dir_t;
typedef enum { PROTO_LAYOUT_FIXED = 0, PROTO_LAYOUT_ARRAY, PROTO_LAYOUT_TEXT } proto_layout_t;

/* Checks a payload of `len` bytes of one type, field by field in the order of its layout, and
 * returns PROTO_OK or the first failure: PROTO_ERR_LENGTH (*detail = the length the type needs),
 * or the field's status (PROTO_ERR_FIELD, PROTO_ERR_MODE, PROTO_ERR_CONFIG) with *detail = the
 * byte offset of the offending field in the payload. */
typedef proto_status_t (*proto_check_fn)(const uint8_t *p, size_t len, uint16_t *detail);

typedef struct {
    uint8_t type;
    const char *name; /* "HELLO" */
    proto_dir_t dir;
    proto_layout_t layout;
    uint16_t size;      /* FIXED: payload size; ARRAY / TEXT: header size */
    uint16_t elem;      /* ARRAY: element size; TEXT: 1 */
    uint16_t max_elems; /* ARRAY: most elements; TEXT: most text bytes */
    uint16_t response;  /* requests: size of the successful response payload */
    bool retry;         /* requests the host may re-send after a timeout */
    proto_check_fn check;
} proto_msg_info_t;

#define PROTO_X_MSG_CHECK(name, code, layout, size, elem, max_elems, response, retry)              \
    proto_status_t proto_check_##name(const uint8_t *p, size_t len, uint16_t *detail);
PROTO_MESSAGES(PROTO_X_MSG_CHECK)
#undef PROTO_X_MSG_CHECK

/* The list's entry for `type`, NULL when the type is unknown. */
const proto_msg_info_t *proto_msg_info(uint8_t type);
/* Entries of the list in code order (for tests and tools): *count receives their number. */
const proto_msg_info_t *proto_msg_table(size_t *count);
/* proto_msg_info(type)->check, or PROTO_ERR_UNKNOWN_TYPE (detail 0). */
proto_status_t proto_msg_check(uint8_t type, const uint8_t *p, size_t len, uint16_t *detail);

/* True for types a host sends (requests). */
bool proto_type_is_request(uint8_t type);
/* Name of a type ("HELLO", ...), "?" when unknown. */
const char *proto_type_str(uint8_t type);

/* ---- Lines (bit positions in polarity masks and line identifiers) ---- */
typedef enum {
    PROTO_LINE_PAT0 = 0, /* PAT0..PAT7 are 0..7 */
    PROTO_LINE_PAT_LATCH = 8,
    PROTO_LINE_PROJ_TRIG = 9,
    PROTO_LINE_CAM_TRIG = 10,
    PROTO_LINE_PROJ_VSYNC = 11,
    PROTO_LINE_CAM_STROBE = 12,
    PROTO_LINE_COUNT = 13
} proto_line_t;
#define PROTO_LINE_MASK ((uint16_t)((1u << PROTO_LINE_COUNT) - 1u))

/* ---- Every response starts with this 4-byte prefix ---- */
typedef struct {
    uint16_t status; /* proto_status_t */
    uint16_t detail; /* failing step index, field offset, ... (0 when none) */
} proto_result_t;
#define PROTO_RESULT_SIZE 4u
proto_status_t proto_result_encode(const proto_result_t *m, uint8_t *buf, size_t cap, size_t *len);
proto_status_t proto_result_decode(const uint8_t *p, size_t len, proto_result_t *m);

/* ---- HELLO (request) ---- */
typedef struct {
    uint16_t host_max_payload; /* largest payload the host accepts (>= 64) */
} proto_hello_t;
#define PROTO_HELLO_SIZE 2u
proto_status_t proto_hello_encode(const proto_hello_t *m, uint8_t *buf, size_t cap, size_t *len);
proto_status_t proto_hello_decode(const uint8_t *p, size_t len, proto_hello_t *m);

/* ---- INFO (response to HELLO) ---- */
#define PROTO_CAP_MASTER 0x0001u       /* master (timer-driven) mode */
#define PROTO_CAP_SLAVE 0x0002u        /* projector-slave mode */
#define PROTO_CAP_USB 0x0004u          /* link is USB bulk */
#define PROTO_CAP_UART 0x0008u         /* link is a UART */
#define PROTO_CAP_SIM 0x0010u          /* host simulation build */
#define PROTO_CAP_BOOTLOADER 0x0020u   /* REBOOT_BOOT supported */
#define PROTO_CAP_VIRTUAL_TIME 0x0040u /* clock is virtual (simulation) */
#define PROTO_CAP_EMULATED 0x0080u     /* running under an emulator (QEMU) */
/* A condition, not a feature: the external clock failed at boot and the controller runs on its
 * internal oscillator (PROTO_ERR_CLOCK_FALLBACK); timer_hz is right for that clock, but its
 * accuracy is the internal oscillator's (about 1 %), not the crystal's. */
#define PROTO_CAP_CLOCK_FALLBACK 0x0100u
#define PROTO_BOARD_LEN 16u
#define PROTO_UID_LEN 12u
typedef struct {
    proto_result_t result;
    uint8_t proto_version;
    uint8_t fw_major, fw_minor, fw_patch;
    uint32_t build_id;
    char board[PROTO_BOARD_LEN + 1]; /* NUL-terminated here; NUL-padded on the wire */
    uint8_t uid[PROTO_UID_LEN];
    uint32_t capabilities; /* PROTO_CAP_* */
    uint16_t max_steps;
    uint16_t max_payload;
    uint32_t timer_hz; /* timestamp tick rate */
    uint16_t event_capacity;
    uint16_t reset_cause; /* proto_status_t of the last reset: 0, WATCHDOG, ... */
    uint32_t min_exposure_us, max_exposure_us;
    /* How far ahead (us) the device programs the lines of a master-mode step: dead_time_us
     * must be at least this in master mode (SEQ_COMMIT / START answer CONFIG, detail 16).
     * Appended in revision 1.1; 0 when an older device sent the 64-byte INFO. */
    uint32_t notice_us;
} proto_info_t;
#define PROTO_INFO_SIZE 68u
#define PROTO_INFO_SIZE_1_0 64u /* INFO of revision 1.0 (no notice_us) */
proto_status_t proto_info_encode(const proto_info_t *m, uint8_t *buf, size_t cap, size_t *len);
proto_status_t proto_info_decode(const uint8_t *p, size_t len, proto_info_t *m);

/* ---- PING / PONG ---- */
typedef struct {
    uint32_t token;
} proto_ping_t;
#define PROTO_PING_SIZE 4u
typedef struct {
    proto_result_t result;
    uint32_t token;
    uint64_t device_ticks; /* device timebase when the PING was handled */
} proto_pong_t;
#define PROTO_PONG_SIZE 16u
proto_status_t proto_ping_encode(const proto_ping_t *m, uint8_t *buf, size_t cap, size_t *len);
proto_status_t proto_ping_decode(const uint8_t *p, size_t len, proto_ping_t *m);
proto_status_t proto_pong_encode(const proto_pong_t *m, uint8_t *buf, size_t cap, size_t *len);
proto_status_t proto_pong_decode(const uint8_t *p, size_t len, proto_pong_t *m);

/* ---- SEQ_BEGIN ---- */
typedef enum { PROTO_MODE_MASTER = 0, PROTO_MODE_SLAVE = 1 } proto_mode_t;
typedef struct {
    uint16_t step_count;     /* 1..max_steps (0 is encoded but rejected by the device) */
    uint8_t mode;            /* proto_mode_t */
    uint32_t loop_count;     /* 0 = until STOP */
    uint32_t slave_delay_us; /* slave mode: PROJ_VSYNC edge -> CAM_TRIG rise */
} proto_seq_begin_t;
#define PROTO_SEQ_BEGIN_SIZE 16u
proto_status_t proto_seq_begin_encode(const proto_seq_begin_t *m, uint8_t *buf, size_t cap,
                                      size_t *len);
proto_status_t proto_seq_begin_decode(const uint8_t *p, size_t len, proto_seq_begin_t *m);

/* ---- Steps and SEQ_CHUNK ---- */
#define PROTO_STEP_SET_INDEX 0x0001u  /* drive PAT[0..7] with the index and pulse PAT_LATCH */
#define PROTO_STEP_PROJ_TRIG 0x0002u  /* pulse PROJ_TRIG (advance the projector) */
#define PROTO_STEP_CAMERA 0x0004u     /* pulse CAM_TRIG for exposure_us */
#define PROTO_STEP_WAIT_VSYNC 0x0008u /* wait for PROJ_VSYNC before exposing */
#define PROTO_STEP_FLAGS_MASK 0x000Fu
typedef struct {
    uint16_t pattern; /* pattern index on the DMD bus (0..pattern_count-1) */
    uint16_t flags;   /* PROTO_STEP_* */
    uint32_t exposure_us;
    uint32_t period_us; /* step start to next step start (master mode) */
} proto_step_t;
#define PROTO_STEP_SIZE 12u
#define PROTO_CHUNK_HEADER_SIZE 4u
#define PROTO_MAX_CHUNK_STEPS ((PROTO_MAX_PAYLOAD - PROTO_CHUNK_HEADER_SIZE) / PROTO_STEP_SIZE)
void proto_step_write(const proto_step_t *s, uint8_t out[PROTO_STEP_SIZE]);
void proto_step_read(const uint8_t in[PROTO_STEP_SIZE], proto_step_t *s);
typedef struct {
    uint16_t first_step;
    uint16_t count;
    const uint8_t *steps; /* decode: points into the payload; read with proto_chunk_step() */
} proto_seq_chunk_t;
proto_status_t proto_seq_chunk_encode(uint16_t first_step, const proto_step_t *steps,
                                      uint16_t count, uint8_t *buf, size_t cap, size_t *len);
/* proto_check_SEQ_CHUNK(): the count against the length, every step's flags for reserved bits. */
proto_status_t proto_seq_chunk_decode(const uint8_t *p, size_t len, proto_seq_chunk_t *m);
void proto_chunk_step(const proto_seq_chunk_t *m, uint16_t i, proto_step_t *out);

/* ---- SEQ_COMMIT ---- */
typedef struct {
    uint32_t steps_crc; /* CRC-32C over every step's 12 wire bytes, in order */
} proto_seq_commit_t;
#define PROTO_SEQ_COMMIT_SIZE 4u
proto_status_t proto_seq_commit_encode(const proto_seq_commit_t *m, uint8_t *buf, size_t cap,
                                       size_t *len);
proto_status_t proto_seq_commit_decode(const uint8_t *p, size_t len, proto_seq_commit_t *m);
/* Running CRC of steps as the device and the host compute it. */
uint32_t proto_steps_crc_update(uint32_t state, const proto_step_t *s);

/* ---- STATUS report (response to STATUS) ---- */
typedef enum {
    PROTO_STATE_IDLE = 0,     /* no committed sequence */
    PROTO_STATE_ARMED = 1,    /* sequence committed, ready to START */
    PROTO_STATE_RUNNING = 2,  /* sequence running */
    PROTO_STATE_STOPPING = 3, /* finishing the current exposure before idling */
    PROTO_STATE_FAULT = 4     /* outputs idled after a fault; see `fault` */
} proto_state_t;
typedef struct {
    proto_result_t result;
    uint8_t state;         /* proto_state_t */
    uint8_t mode;          /* proto_mode_t */
    uint16_t fault;        /* proto_status_t: why the last run ended or the fault */
    uint16_t current_step; /* step being executed (or last executed) */
    uint16_t step_count;
    uint32_t loop; /* completed loops */
    uint32_t events_produced;
    uint32_t events_lost;
    uint32_t strobe_missing; /* exposures CAM_STROBE did not confirm */
    uint64_t uptime_ticks;
} proto_status_report_t;
#define PROTO_STATUS_REPORT_SIZE 36u
proto_status_t proto_status_report_encode(const proto_status_report_t *m, uint8_t *buf, size_t cap,
                                          size_t *len);
proto_status_t proto_status_report_decode(const uint8_t *p, size_t len, proto_status_report_t *m);

/* ---- EVENT batch ---- */
#define PROTO_EVT_STROBE_OK 0x0001u      /* CAM_STROBE confirmed the exposure within the window */
#define PROTO_EVT_STROBE_MISSING 0x0002u /* no CAM_STROBE within the window */
#define PROTO_EVT_VSYNC 0x0004u          /* triggered by a PROJ_VSYNC edge (slave / wait) */
#define PROTO_EVT_LOOP_START 0x0008u     /* first step of a loop iteration */
#define PROTO_EVT_LATE 0x0010u           /* the step started later than scheduled */
#define PROTO_EVT_FLAGS_MASK 0x001Fu
typedef struct {
    uint64_t timestamp;    /* CAM_TRIG rise (or step start without camera), timer ticks */
    uint32_t loop;         /* loop iteration */
    uint16_t step;         /* step index */
    uint16_t pattern;      /* pattern index shown */
    uint16_t flags;        /* PROTO_EVT_* */
    uint16_t strobe_delay; /* CAM_TRIG rise -> CAM_STROBE rise, ticks, saturated at 0xFFFF */
} proto_event_t;
#define PROTO_EVENT_SIZE 20u
#define PROTO_EVENT_HEADER_SIZE 8u
#define PROTO_MAX_EVENTS_PER_BATCH                                                                 \
    ((PROTO_MAX_PAYLOAD - PROTO_EVENT_HEADER_SIZE) / PROTO_EVENT_SIZE)
typedef struct {
    uint32_t first_index; /* running index of the first record (gaps = loss) */
    uint16_t count;
    const uint8_t *records; /* decode: points into the payload; read with proto_batch_event() */
} proto_event_batch_t;
void proto_event_write(const proto_event_t *e, uint8_t out[PROTO_EVENT_SIZE]);
void proto_event_read(const uint8_t in[PROTO_EVENT_SIZE], proto_event_t *e);
proto_status_t proto_event_batch_encode(uint32_t first_index, const proto_event_t *events,
                                        uint16_t count, uint8_t *buf, size_t cap, size_t *len);
proto_status_t proto_event_batch_decode(const uint8_t *p, size_t len, proto_event_batch_t *m);
void proto_batch_event(const proto_event_batch_t *m, uint16_t i, proto_event_t *out);

/* ---- EVENT_LOSS ---- */
typedef struct {
    uint32_t lost;             /* records dropped since the previous EVENT_LOSS */
    uint32_t first_lost_index; /* running index of the first dropped record */
    uint64_t total_lost;       /* since boot */
} proto_event_loss_t;
#define PROTO_EVENT_LOSS_SIZE 16u
proto_status_t proto_event_loss_encode(const proto_event_loss_t *m, uint8_t *buf, size_t cap,
                                       size_t *len);
proto_status_t proto_event_loss_decode(const uint8_t *p, size_t len, proto_event_loss_t *m);

/* ---- LOG ---- */
typedef enum {
    PROTO_LOG_DEBUG = 0,
    PROTO_LOG_INFO = 1,
    PROTO_LOG_WARN = 2,
    PROTO_LOG_ERROR = 3
} proto_log_level_t;
#define PROTO_LOG_HEADER_SIZE 12u
#define PROTO_LOG_MAX_TEXT 200u
typedef struct {
    uint8_t level; /* proto_log_level_t */
    uint16_t code; /* proto_status_t the message is about, 0 when none */
    uint64_t timestamp;
    const char *text; /* not NUL-terminated on the wire; decode: points into the payload */
    uint16_t text_len;
} proto_log_t;
proto_status_t proto_log_encode(const proto_log_t *m, uint8_t *buf, size_t cap, size_t *len);
proto_status_t proto_log_decode(const uint8_t *p, size_t len, proto_log_t *m);

/* ---- ERROR ---- */
typedef struct {
    uint16_t status; /* proto_status_t */
    uint16_t detail;
    uint16_t ref_seq; /* seq of the offending frame, 0xFFFF when unknown (bad CRC, ...) */
    uint8_t ref_type; /* its type, 0 when unknown */
} proto_error_t;
#define PROTO_ERROR_SIZE 8u
proto_status_t proto_error_encode(const proto_error_t *m, uint8_t *buf, size_t cap, size_t *len);
proto_status_t proto_error_decode(const uint8_t *p, size_t len, proto_error_t *m);

/* ---- SEQ_DONE ---- */
typedef struct {
    uint16_t reason; /* proto_status_t: OK (loops complete or STOP) or the fault */
    uint16_t last_step;
    uint32_t loops;  /* completed loops */
    uint32_t events; /* records produced by the run */
    uint32_t strobe_missing;
} proto_seq_done_t;
#define PROTO_SEQ_DONE_SIZE 16u
proto_status_t proto_seq_done_encode(const proto_seq_done_t *m, uint8_t *buf, size_t cap,
                                     size_t *len);
proto_status_t proto_seq_done_decode(const uint8_t *p, size_t len, proto_seq_done_t *m);

/* ---- CONFIG_SET / CONFIG response ----
 * The payload's fields, X(name, offset, size): PROTOCOL.md §4.13 is the same table (tests/common/
 * test_spec.c compares the two). They name the offsets the codec reads and writes and the
 * `detail` of a CONFIG refusal (PROTO_CONFIG_OFF_<name>). */
/* clang-format off */
#define PROTO_CONFIG_FIELDS(X)                                                                     \
    X(polarity,          0, 2)                                                                     \
    X(reserved,          2, 2)                                                                     \
    X(min_exposure_us,   4, 4)                                                                     \
    X(max_exposure_us,   8, 4)                                                                     \
    X(settle_us,        12, 4)                                                                     \
    X(dead_time_us,     16, 4)                                                                     \
    X(strobe_window_us, 20, 4)                                                                     \
    X(link_timeout_ms,  24, 4)                                                                     \
    X(pattern_count,    28, 2)                                                                     \
    X(trig_pulse_us,    30, 2)
/* clang-format on */
enum {
#define PROTO_X_CONFIG_OFF(name, off, size) PROTO_CONFIG_OFF_##name = off,
    PROTO_CONFIG_FIELDS(PROTO_X_CONFIG_OFF)
#undef PROTO_X_CONFIG_OFF
};
typedef struct {
    uint16_t polarity;         /* bit per proto_line_t: 1 = active low */
    uint32_t min_exposure_us;  /* >= 1 */
    uint32_t max_exposure_us;  /* >= min */
    uint32_t settle_us;        /* PAT_LATCH -> CAM_TRIG rise, at least */
    uint32_t dead_time_us;     /* CAM_TRIG fall -> next step, at least */
    uint32_t strobe_window_us; /* CAM_TRIG rise -> CAM_STROBE must rise within this */
    uint32_t link_timeout_ms;  /* host silence that idles outputs while running; 0 = off */
    uint16_t pattern_count;    /* valid pattern indices 0..pattern_count-1, 1..256 */
    uint16_t trig_pulse_us;    /* width of PROJ_TRIG and PAT_LATCH pulses, >= 1 */
} proto_config_t;
#define PROTO_CONFIG_SIZE 32u
proto_status_t proto_config_encode(const proto_config_t *m, uint8_t *buf, size_t cap, size_t *len);
/* Rejects reserved polarity bits (PROTO_ERR_FIELD); the consistency of the values is checked by
 * proto_config_check(), which the device applies before taking a configuration. */
proto_status_t proto_config_decode(const uint8_t *p, size_t len, proto_config_t *m);
/* PROTO_OK or PROTO_ERR_CONFIG with *field_offset set to the offending field's byte offset. */
proto_status_t proto_config_check(const proto_config_t *m, uint16_t *field_offset);
typedef struct {
    proto_result_t result;
    proto_config_t config;
} proto_config_resp_t;
#define PROTO_CONFIG_RESP_SIZE (PROTO_RESULT_SIZE + PROTO_CONFIG_SIZE)
proto_status_t proto_config_resp_encode(const proto_config_resp_t *m, uint8_t *buf, size_t cap,
                                        size_t *len);
proto_status_t proto_config_resp_decode(const uint8_t *p, size_t len, proto_config_resp_t *m);

/* ---- REBOOT_BOOT ---- */
#define PROTO_REBOOT_KEY 0xB007100Du /* guards against accidental reboots */
typedef struct {
    uint32_t key; /* must equal PROTO_REBOOT_KEY */
} proto_reboot_t;
#define PROTO_REBOOT_SIZE 4u
proto_status_t proto_reboot_encode(const proto_reboot_t *m, uint8_t *buf, size_t cap, size_t *len);
proto_status_t proto_reboot_decode(const uint8_t *p, size_t len, proto_reboot_t *m);

#ifdef __cplusplus
}
#endif

#endif
