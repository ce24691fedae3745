/* Names of the shared status codes. */
#include "fringe/status.h"

static const char unknown_status[] = "unknown status";

const char *proto_status_str(proto_status_t status) {
    switch (status) {
        case PROTO_OK:
            return "ok";
        case PROTO_ERR_CRC:
            return "crc mismatch";
        case PROTO_ERR_FRAME:
            return "bad framing";
        case PROTO_ERR_TOO_BIG:
            return "frame too big";
        case PROTO_ERR_TRUNCATED:
            return "frame truncated";
        case PROTO_ERR_VERSION:
            return "unsupported protocol version";
        case PROTO_ERR_UNKNOWN_TYPE:
            return "unknown message type";
        case PROTO_ERR_LENGTH:
            return "bad payload length";
        case PROTO_ERR_FIELD:
            return "bad field value";
        case PROTO_ERR_BUFFER:
            return "buffer too small";
        case PROTO_ERR_DIRECTION:
            return "message not valid in this direction";
        case PROTO_ERR_BUSY:
            return "busy: sequence running";
        case PROTO_ERR_STATE:
            return "not valid in this state";
        case PROTO_ERR_NOT_READY:
            return "no committed sequence";
        case PROTO_ERR_SEQ_EMPTY:
            return "empty sequence";
        case PROTO_ERR_SEQ_TOO_LONG:
            return "sequence too long";
        case PROTO_ERR_SEQ_CHUNK:
            return "sequence chunk out of order";
        case PROTO_ERR_SEQ_INCOMPLETE:
            return "sequence incomplete";
        case PROTO_ERR_SEQ_CRC:
            return "sequence crc mismatch";
        case PROTO_ERR_EXPOSURE:
            return "exposure out of range";
        case PROTO_ERR_PERIOD:
            return "period too short";
        case PROTO_ERR_PATTERN:
            return "pattern index out of range";
        case PROTO_ERR_STEP_FLAGS:
            return "bad step flags";
        case PROTO_ERR_MODE:
            return "unsupported mode";
        case PROTO_ERR_TIMEOUT:
            return "timeout";
        case PROTO_ERR_LINK_TIMEOUT:
            return "host link timeout";
        case PROTO_ERR_WATCHDOG:
            return "watchdog reset";
        case PROTO_ERR_OVERRUN:
            return "timing overrun";
        case PROTO_ERR_STROBE_MISSING:
            return "camera strobe missing";
        case PROTO_ERR_INTERNAL:
            return "internal firmware error";
        case PROTO_ERR_UNSUPPORTED:
            return "unsupported";
        case PROTO_ERR_CONFIG:
            return "bad configuration";
        case PROTO_ERR_LOG_OVERFLOW:
            return "event log overflow";
        case PROTO_ERR_CLOCK_FALLBACK:
            return "clock fallback to internal oscillator";
    }
    return unknown_status;
}

int proto_status_known(uint16_t code) {
    return proto_status_str((proto_status_t)code) != unknown_status;
}
