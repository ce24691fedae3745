/* libFuzzer: the frame decoder against the specification (PROTOCOL.md §1, §3.1 step 1).
 *
 * Input byte 0 picks the mode. Stream mode (even): arbitrary bytes through the decoder; every
 * decoded frame's payload goes through the message decoder of its type. Raw mode (odd): the rest
 * of the input is a frame's header and payload; the harness appends a good CRC, COBS-encodes
 * it and checks the decoder's verdict against an independent oracle of the spec's rules, so
 * that frames a plain byte fuzzer never reaches (a good CRC over 1025 bytes) are judged too.
 *
 * Invariants: no crash, no sanitizer report; a FRAME's payload is at most 1024 bytes, lies
 * inside the decoder buffer and matches its length field; encode(decode(x)) decodes to the same
 * header and payload; the raw-mode verdict is exactly the oracle's. */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fringe/crc32c.h"
#include "fringe/proto.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* One decoder run per type of the message list (PROTO_MESSAGES): a type added to the list
 * without its fuzz_<NAME> here does not compile. A request's payload also goes through the
 * decoder of its response. */
typedef void (*fuzz_fn)(const uint8_t *p, size_t n);

static void fuzz_HELLO(const uint8_t *p, size_t n) {
    proto_hello_t h;
    proto_info_t i;
    proto_hello_decode(p, n, &h);
    proto_info_decode(p, n, &i);
}
static void fuzz_PING(const uint8_t *p, size_t n) {
    proto_ping_t pi;
    proto_pong_t po;
    proto_ping_decode(p, n, &pi);
    proto_pong_decode(p, n, &po);
}
static void fuzz_SEQ_BEGIN(const uint8_t *p, size_t n) {
    proto_seq_begin_t m;
    proto_seq_begin_decode(p, n, &m);
}
static void fuzz_SEQ_CHUNK(const uint8_t *p, size_t n) {
    proto_seq_chunk_t m;
    if (proto_seq_chunk_decode(p, n, &m) == PROTO_OK) {
        for (uint16_t k = 0; k < m.count; k++) {
            proto_step_t s;
            proto_chunk_step(&m, k, &s);
        }
    }
}
static void fuzz_SEQ_COMMIT(const uint8_t *p, size_t n) {
    proto_seq_commit_t m;
    proto_seq_commit_decode(p, n, &m);
}
static void fuzz_result(const uint8_t *p, size_t n) {
    proto_result_t m;
    proto_result_decode(p, n, &m);
}
static void fuzz_START(const uint8_t *p, size_t n) {
    fuzz_result(p, n);
}
static void fuzz_STOP(const uint8_t *p, size_t n) {
    fuzz_result(p, n);
}
static void fuzz_STATUS(const uint8_t *p, size_t n) {
    proto_status_report_t m;
    proto_status_report_decode(p, n, &m);
}
static void fuzz_CONFIG_SET(const uint8_t *p, size_t n) {
    proto_config_t m;
    proto_config_decode(p, n, &m);
}
static void fuzz_CONFIG_GET(const uint8_t *p, size_t n) {
    proto_config_resp_t m;
    proto_config_resp_decode(p, n, &m);
}
static void fuzz_REBOOT_BOOT(const uint8_t *p, size_t n) {
    proto_reboot_t m;
    proto_reboot_decode(p, n, &m);
}
static void fuzz_EVENT(const uint8_t *p, size_t n) {
    proto_event_batch_t m;
    if (proto_event_batch_decode(p, n, &m) == PROTO_OK) {
        for (uint16_t k = 0; k < m.count; k++) {
            proto_event_t e;
            proto_batch_event(&m, k, &e);
        }
    }
}
static void fuzz_EVENT_LOSS(const uint8_t *p, size_t n) {
    proto_event_loss_t m;
    proto_event_loss_decode(p, n, &m);
}
static void fuzz_LOG(const uint8_t *p, size_t n) {
    proto_log_t m;
    proto_log_decode(p, n, &m);
}
static void fuzz_ERROR(const uint8_t *p, size_t n) {
    proto_error_t m;
    proto_error_decode(p, n, &m);
}
static void fuzz_SEQ_DONE(const uint8_t *p, size_t n) {
    proto_seq_done_t m;
    proto_seq_done_decode(p, n, &m);
}

static void decode_message(uint8_t type, const uint8_t *p, size_t n) {
    static const fuzz_fn by_type[PROTO_MSG_MAX + 1u] = {
#define X_FUZZ(name, code, layout, size, elem, max_elems, response, retry) [code] = fuzz_##name,
        PROTO_MESSAGES(X_FUZZ)
#undef X_FUZZ
    };
    if (type <= PROTO_MSG_MAX && by_type[type])
        by_type[type](p, n);
    else
        fuzz_result(p, n); /* an unknown type: the 4-byte result prefix */
}

/* What the spec says a frame with good CRC and COBS, of `n` raw bytes (header + payload), is. */
static proto_rx_t oracle(const uint8_t *raw, size_t n) {
    if (n < PROTO_HEADER_SIZE)
        return PROTO_RX_TRUNCATED; /* fewer than 12 decoded bytes with the CRC */
    if (raw[0] != PROTO_VERSION)
        return PROTO_RX_VERSION;
    size_t length = (size_t)raw[6] | ((size_t)raw[7] << 8);
    size_t have = n - PROTO_HEADER_SIZE;
    if (length > 1024u || have > 1024u)
        return PROTO_RX_TOO_BIG;
    if (have < length)
        return PROTO_RX_TRUNCATED;
    if (have > length)
        return PROTO_RX_LENGTH;
    return PROTO_RX_FRAME;
}

static void raw_mode(const uint8_t *raw, size_t n) {
    static uint8_t frame[3000], enc[3100], buf[3100];
    if (n > 2900)
        n = 2900;
    memcpy(frame, raw, n);
    uint32_t crc = proto_crc32c(frame, n);
    for (unsigned i = 0; i < 4; i++)
        frame[n + i] = (uint8_t)(crc >> (8 * i));
    size_t len = 0;
    if (proto_cobs_encode(frame, n + 4, enc, sizeof enc - 1, &len) != PROTO_OK)
        abort();
    enc[len++] = 0;
    proto_decoder_t d;
    proto_decoder_init(&d, buf, sizeof buf); /* larger than any frame: only the spec refuses */
    proto_rx_t got = PROTO_RX_NONE;
    for (size_t i = 0; i < len; i++) {
        proto_rx_t r = proto_decoder_push(&d, enc[i]);
        if (r != PROTO_RX_NONE) {
            if (got != PROTO_RX_NONE)
                abort(); /* one frame, one verdict */
            got = r;
        }
    }
    if (got != oracle(frame, n))
        abort();
    /* the header is trustworthy exactly when the CRC was good and 12 bytes arrived */
    if (proto_decoder_header_valid(&d) != (n >= PROTO_HEADER_SIZE))
        abort();
    if (got == PROTO_RX_FRAME &&
        (proto_decoder_header(&d)->length != n - PROTO_HEADER_SIZE ||
         memcmp(proto_decoder_payload(&d), frame + PROTO_HEADER_SIZE, n - PROTO_HEADER_SIZE)))
        abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    if (size > 0 && (data[0] & 1u)) {
        raw_mode(data + 1, size - 1);
        return 0;
    }
    static uint8_t rx[PROTO_MAX_ENCODED_FRAME];
    static uint8_t re[PROTO_MAX_ENCODED_FRAME];
    static uint8_t rx2[PROTO_MAX_ENCODED_FRAME];
    /* The first byte picks a decoder buffer size, to exercise TOO_BIG paths. */
    size_t cap = sizeof rx;
    if (size > 0) {
        cap = 16 + (size_t)data[0] * 4;
        if (cap > sizeof rx)
            cap = sizeof rx;
    }
    proto_decoder_t d;
    proto_decoder_init(&d, rx, cap);
    for (size_t i = 0; i < size; i++) {
        proto_rx_t r = proto_decoder_push(&d, data[i]);
        if (r != PROTO_RX_FRAME)
            continue;
        const proto_header_t *h = proto_decoder_header(&d);
        const uint8_t *p = proto_decoder_payload(&d);
        if (p < rx || p + h->length > rx + cap)
            abort();
        if (h->length > PROTO_MAX_PAYLOAD || !proto_decoder_header_valid(&d) ||
            d.frame_len != (size_t)h->length + PROTO_HEADER_SIZE + PROTO_CRC_SIZE)
            abort(); /* the spec's limit, whatever the buffer could hold */
        decode_message(h->type, p, h->length);
        size_t len = 0;
        if (proto_frame_encode(h, p, h->length, re, sizeof re, &len) != PROTO_OK)
            abort();
        proto_decoder_t d2;
        proto_decoder_init(&d2, rx2, sizeof rx2);
        proto_rx_t r2 = PROTO_RX_NONE;
        for (size_t k = 0; k < len; k++)
            r2 = proto_decoder_push(&d2, re[k]);
        if (r2 != PROTO_RX_FRAME || d2.header.length != h->length || d2.header.type != h->type ||
            d2.header.seq != h->seq || memcmp(proto_decoder_payload(&d2), p, h->length) != 0)
            abort();
    }
    return 0;
}
