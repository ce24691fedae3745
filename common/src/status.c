/* Names of the shared status codes, generated from PROTO_STATUSES. */
#include "fringe/status.h"

static const char unknown_status[] = "unknown status";

const char *proto_status_str(proto_status_t status) {
    switch (status) {
#define X_STR(name, code, text, detail)                                                            \
    case PROTO_##name:                                                                             \
        return text;
        PROTO_STATUSES(X_STR)
#undef X_STR
    }
    return unknown_status;
}

const char *proto_status_name(uint16_t code) {
    switch (code) {
#define X_NAME(name, code, text, detail)                                                           \
    case code:                                                                                     \
        return #name;
        PROTO_STATUSES(X_NAME)
#undef X_NAME
    }
    return "?";
}

proto_detail_t proto_status_detail(uint16_t code) {
    switch (code) {
#define X_DETAIL(name, code, text, detail)                                                         \
    case code:                                                                                     \
        return detail;
        PROTO_STATUSES(X_DETAIL)
#undef X_DETAIL
    }
    return PROTO_DETAIL_NONE;
}

const char *proto_detail_name(proto_detail_t d) {
    static const char *const names[PROTO_DETAIL_KINDS] = {
        "none",  "offset", "step", "next_step", "length",     "version",
        "limit", "fault",  "line", "link",      "source_line"};
    return (unsigned)d < (unsigned)PROTO_DETAIL_KINDS ? names[d] : "?";
}

int proto_status_known(uint16_t code) {
    return proto_status_str((proto_status_t)code) != unknown_status;
}
