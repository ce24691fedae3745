/*
 * Link, transmit side: outgoing frames -> transmit ring -> hal_transport_write(), and the
 * senders of results, ERROR and LOG (the receive side is core/receive.c).
 */
#include <string.h>

#include "core/core_priv.h"

void core_link_init(void) {
    ring_init(&g_core.tx, g_core.tx_buf, CORE_TX_SIZE, 1);
    g_core.tx_blocked = false;
}

uint32_t core_link_free(void) {
    return ring_space(&g_core.tx);
}

bool core_link_send(uint8_t type, uint16_t seq, uint8_t flags, const uint8_t *payload, size_t len) {
    static uint8_t frame[PROTO_MAX_ENCODED_FRAME];
    proto_header_t h = {.version = PROTO_VERSION,
                        .type = type,
                        .seq = seq,
                        .flags = flags,
                        .length = (uint16_t)len};
    size_t n = 0;
    if (proto_frame_encode(&h, payload, len, frame, sizeof frame, &n) != PROTO_OK) {
        core_internal_fault((uint16_t)__LINE__);
        return false;
    }
    if (n > core_link_free()) {
        g_core.tx_dropped++;
        return false;
    }
    ring_put(&g_core.tx, frame, (uint32_t)n); /* fits: checked above, one producer */
    return true;
}

void core_link_flush(void) {
    const uint8_t *at;
    uint32_t chunk;
    while (!g_core.tx_blocked && (chunk = ring_peek(&g_core.tx, &at)) > 0) {
        size_t done = hal_transport_write(at, chunk);
        if (done > chunk)
            done = chunk;
        ring_skip(&g_core.tx, (uint32_t)done);
        if (done < chunk)
            g_core.tx_blocked = true; /* core_isr_tx_ready() clears it */
    }
}

void core_send_result(uint8_t type, uint16_t seq, proto_status_t st, uint16_t detail) {
    uint8_t buf[PROTO_RESULT_SIZE];
    size_t n = 0;
    proto_result_t r = {.status = (uint16_t)st, .detail = detail};
    if (proto_result_encode(&r, buf, sizeof buf, &n) == PROTO_OK)
        core_link_send(type, seq, PROTO_FLAG_RESPONSE, buf, n);
}

void core_send_error(proto_status_t st, uint16_t detail, uint16_t ref_seq, uint8_t ref_type) {
    uint8_t buf[PROTO_ERROR_SIZE];
    size_t n = 0;
    proto_error_t e = {
        .status = (uint16_t)st, .detail = detail, .ref_seq = ref_seq, .ref_type = ref_type};
    if (proto_error_encode(&e, buf, sizeof buf, &n) != PROTO_OK)
        return;
    core_link_send(PROTO_MSG_ERROR, g_core.unsolicited_seq++, PROTO_FLAG_UNSOLICITED, buf, n);
}

/* Appends the decimal form of `v` to `out` at `*pos` (capacity `cap`). */
static void append_u32(char *out, size_t cap, size_t *pos, uint32_t v) {
    char digits[10];
    size_t nd = 0;
    do {
        digits[nd++] = (char)('0' + (char)(v % 10u));
        v /= 10u;
    } while (v && nd < sizeof digits);
    while (nd && *pos < cap)
        out[(*pos)++] = digits[--nd];
}

void core_send_log(uint8_t level, proto_status_t code, const char *text, uint32_t number) {
    char msg[PROTO_LOG_MAX_TEXT];
    size_t pos = 0;
    while (text[pos] && pos < 160u) {
        msg[pos] = text[pos];
        pos++;
    }
    if (number) {
        if (pos < sizeof msg)
            msg[pos++] = ' ';
        append_u32(msg, sizeof msg, &pos, number);
    }
    uint8_t buf[PROTO_LOG_HEADER_SIZE + PROTO_LOG_MAX_TEXT];
    size_t n = 0;
    proto_log_t m = {.level = level,
                     .code = (uint16_t)code,
                     .timestamp = hal_clock_now(),
                     .text = msg,
                     .text_len = (uint16_t)pos};
    if (proto_log_encode(&m, buf, sizeof buf, &n) == PROTO_OK)
        core_link_send(PROTO_MSG_LOG, g_core.unsolicited_seq++, PROTO_FLAG_UNSOLICITED, buf, n);
}
