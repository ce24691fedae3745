/* One status enum for the firmware and the host. 0 is success; every other code has one meaning,
 * documented here and in common/PROTOCOL.md. On the wire a status is a little-endian uint16. */
#ifndef FRINGE_STATUS_H
#define FRINGE_STATUS_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum {
    PROTO_OK = 0, /* success */

    /* Framing and message structure (1..15) */
    PROTO_ERR_CRC = 1,          /* frame CRC-32C mismatch */
    PROTO_ERR_FRAME = 2,        /* COBS encoding invalid */
    PROTO_ERR_TOO_BIG = 3,      /* frame larger than the receiver's buffer */
    PROTO_ERR_TRUNCATED = 4,    /* frame shorter than its header says, or than a header + CRC */
    PROTO_ERR_VERSION = 5,      /* protocol version not supported */
    PROTO_ERR_UNKNOWN_TYPE = 6, /* message type not known to the receiver */
    PROTO_ERR_LENGTH = 7,       /* payload length wrong for the message type */
    PROTO_ERR_FIELD = 8,        /* a field holds a value outside its domain (detail: byte offset) */
    PROTO_ERR_BUFFER = 9,       /* caller's output buffer too small (local error, never sent) */
    PROTO_ERR_DIRECTION = 10,   /* a response or device-only message sent to the device */

    /* Device state (16..31) */
    PROTO_ERR_BUSY = 16,  /* a sequence is running (START while running, upload while running) */
    PROTO_ERR_STATE = 17, /* request not valid in the current state */
    PROTO_ERR_NOT_READY = 18, /* START without a committed, valid sequence */

    /* Sequence validation (32..47); detail carries the failing step index */
    PROTO_ERR_SEQ_EMPTY = 32,      /* sequence with zero steps */
    PROTO_ERR_SEQ_TOO_LONG = 33,   /* more steps than the device's max_steps */
    PROTO_ERR_SEQ_CHUNK = 34,      /* chunk out of order, overlapping, or past step_count */
    PROTO_ERR_SEQ_INCOMPLETE = 35, /* commit before every step was uploaded */
    PROTO_ERR_SEQ_CRC = 36,        /* commit CRC differs from the uploaded steps */
    PROTO_ERR_EXPOSURE = 37,       /* exposure outside [min_exposure_us, max_exposure_us] */
    PROTO_ERR_PERIOD = 38,         /* period shorter than settle + exposure + dead time */
    PROTO_ERR_PATTERN = 39,        /* pattern index >= configured pattern_count */
    PROTO_ERR_STEP_FLAGS = 40,     /* step flags inconsistent with the mode */
    PROTO_ERR_MODE = 41,           /* sequencer mode not supported by this device */

    /* Runtime (48..63) */
    PROTO_ERR_TIMEOUT = 48,        /* an awaited input (PROJ_VSYNC, response) did not come */
    PROTO_ERR_LINK_TIMEOUT = 49,   /* host link silent longer than link_timeout_ms: outputs idled */
    PROTO_ERR_WATCHDOG = 50,       /* the previous reset came from the watchdog */
    PROTO_ERR_OVERRUN = 51,        /* a step could not be scheduled in time */
    PROTO_ERR_STROBE_MISSING = 52, /* CAM_STROBE did not confirm an exposure within the window */
    PROTO_ERR_INTERNAL = 53,       /* firmware fault (a bug): outputs idled */
    PROTO_ERR_UNSUPPORTED = 54,    /* request understood but not supported by this build */
    PROTO_ERR_CONFIG = 55,         /* configuration values inconsistent (detail: field offset) */
    PROTO_ERR_LOG_OVERFLOW = 56,   /* event records were dropped (see EVENT_LOSS) */
    PROTO_ERR_CLOCK_FALLBACK = 57  /* external clock failed to start, running on the internal one */
} proto_status_t;

/* True when `code` is one of the codes above (a receiver checks statuses it decodes). */
int proto_status_known(uint16_t code);

/* Short, stable, human-readable name of a status ("ok", "crc mismatch", ...); never NULL. */
const char *proto_status_str(proto_status_t status);

#ifdef __cplusplus
}
#endif

#endif
