/* One status enum for the firmware and the host. 0 is success; every other code has one meaning,
 * documented here and in common/PROTOCOL.md (§5, whose table tests/common/test_spec.c checks
 * against this list). On the wire a status is a little-endian uint16.
 *
 * PROTO_STATUSES is the single list: X(NAME, code, "short text", detail) generates the enum,
 * the names and proto_status_known(). `detail` says what the `detail` field of a result or
 * ERROR carrying the status holds (proto_detail_t, §5 of PROTOCOL.md). */
#ifndef FRINGE_STATUS_H
#define FRINGE_STATUS_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* What the detail field of a result / ERROR holds for a status. */
typedef enum {
    PROTO_DETAIL_NONE = 0,    /* 0 */
    PROTO_DETAIL_OFFSET,      /* byte offset of the offending field in the request's payload */
    PROTO_DETAIL_STEP,        /* index of the failing step */
    PROTO_DETAIL_NEXT_STEP,   /* index of the step the device expects next */
    PROTO_DETAIL_LENGTH,      /* payload length the type needs (array: for the count sent) */
    PROTO_DETAIL_VERSION,     /* the protocol version byte of the refused frame */
    PROTO_DETAIL_LIMIT,       /* the device's limit (max_steps) */
    PROTO_DETAIL_FAULT,       /* status of the fault the device is in */
    PROTO_DETAIL_LINE,        /* output line (proto_line_t) that could not be scheduled */
    PROTO_DETAIL_LINK,        /* 0 host silence, 1 link lost (disconnect, USB reset) */
    PROTO_DETAIL_SOURCE_LINE, /* firmware source line (for the bug report) */
    PROTO_DETAIL_KINDS        /* number of kinds (not a kind) */
} proto_detail_t;

/* clang-format off */
#define PROTO_STATUSES(X)                                                                          \
    X(OK,                 0, "ok",                                    PROTO_DETAIL_NONE)           \
    /* Framing and message structure (1..15) */                                                    \
    X(ERR_CRC,            1, "crc mismatch",                          PROTO_DETAIL_NONE)           \
    X(ERR_FRAME,          2, "bad framing",                           PROTO_DETAIL_NONE)           \
    X(ERR_TOO_BIG,        3, "frame too big",                         PROTO_DETAIL_NONE)           \
    X(ERR_TRUNCATED,      4, "frame truncated",                       PROTO_DETAIL_NONE)           \
    X(ERR_VERSION,        5, "unsupported protocol version",          PROTO_DETAIL_VERSION)        \
    X(ERR_UNKNOWN_TYPE,   6, "unknown message type",                  PROTO_DETAIL_NONE)           \
    X(ERR_LENGTH,         7, "bad payload length",                    PROTO_DETAIL_LENGTH)         \
    X(ERR_FIELD,          8, "bad field value",                       PROTO_DETAIL_OFFSET)         \
    X(ERR_BUFFER,         9, "buffer too small",                      PROTO_DETAIL_NONE)           \
    X(ERR_DIRECTION,     10, "message not valid in this direction",   PROTO_DETAIL_NONE)           \
    /* Device state (16..31) */                                                                    \
    X(ERR_BUSY,          16, "busy: sequence running",                PROTO_DETAIL_NONE)           \
    X(ERR_STATE,         17, "not valid in this state",               PROTO_DETAIL_FAULT)          \
    X(ERR_NOT_READY,     18, "no committed sequence",                 PROTO_DETAIL_NONE)           \
    /* Sequence validation (32..47) */                                                             \
    X(ERR_SEQ_EMPTY,     32, "empty sequence",                        PROTO_DETAIL_NONE)           \
    X(ERR_SEQ_TOO_LONG,  33, "sequence too long",                     PROTO_DETAIL_LIMIT)          \
    X(ERR_SEQ_CHUNK,     34, "sequence chunk out of order",           PROTO_DETAIL_NEXT_STEP)      \
    X(ERR_SEQ_INCOMPLETE, 35, "sequence incomplete",                  PROTO_DETAIL_NEXT_STEP)      \
    X(ERR_SEQ_CRC,       36, "sequence crc mismatch",                 PROTO_DETAIL_NONE)           \
    X(ERR_EXPOSURE,      37, "exposure out of range",                 PROTO_DETAIL_STEP)           \
    X(ERR_PERIOD,        38, "period too short",                      PROTO_DETAIL_STEP)           \
    X(ERR_PATTERN,       39, "pattern index out of range",            PROTO_DETAIL_STEP)           \
    X(ERR_STEP_FLAGS,    40, "bad step flags",                        PROTO_DETAIL_STEP)           \
    X(ERR_MODE,          41, "unsupported mode",                      PROTO_DETAIL_OFFSET)         \
    /* Runtime (48..63) */                                                                         \
    X(ERR_TIMEOUT,       48, "timeout",                               PROTO_DETAIL_NONE)           \
    X(ERR_LINK_TIMEOUT,  49, "host link timeout",                     PROTO_DETAIL_LINK)           \
    X(ERR_WATCHDOG,      50, "watchdog reset",                        PROTO_DETAIL_NONE)           \
    X(ERR_OVERRUN,       51, "timing overrun",                        PROTO_DETAIL_LINE)           \
    X(ERR_STROBE_MISSING, 52, "camera strobe missing",                PROTO_DETAIL_NONE)           \
    X(ERR_INTERNAL,      53, "internal firmware error",               PROTO_DETAIL_SOURCE_LINE)    \
    X(ERR_UNSUPPORTED,   54, "unsupported",                           PROTO_DETAIL_NONE)           \
    X(ERR_CONFIG,        55, "bad configuration",                     PROTO_DETAIL_OFFSET)         \
    X(ERR_LOG_OVERFLOW,  56, "event log overflow",                    PROTO_DETAIL_NONE)           \
    X(ERR_CLOCK_FALLBACK, 57, "clock fallback to internal oscillator", PROTO_DETAIL_NONE)
/* clang-format on */

typedef enum {
#define PROTO_X_STATUS_ENUM(name, code, text, detail) PROTO_##name = code,
    PROTO_STATUSES(PROTO_X_STATUS_ENUM)
#undef PROTO_X_STATUS_ENUM
} proto_status_t;

/* True when `code` is one of the codes above (a receiver checks statuses it decodes). */
int proto_status_known(uint16_t code);

/* Short, stable, human-readable name of a status ("ok", "crc mismatch", ...); never NULL. */
const char *proto_status_str(proto_status_t status);

/* The list's name of a status ("ERR_FIELD"), "?" when unknown. */
const char *proto_status_name(uint16_t code);

/* What the detail of a result / ERROR with this status holds (PROTO_DETAIL_NONE when unknown). */
proto_detail_t proto_status_detail(uint16_t code);

/* Name of a detail kind ("offset", "step", ...), "?" when unknown. */
const char *proto_detail_name(proto_detail_t d);

#ifdef __cplusplus
}
#endif

#endif
