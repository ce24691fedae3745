/* libFuzzer: arbitrary byte streams through the frame decoder; every decoded frame's payload goes
 * through the message decoder of its type. Invariants: no crash, no sanitizer report, a FRAME's
 * payload lies inside the decoder buffer, and a decoded frame re-encodes to a frame that decodes
 * to the same header and payload. */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fringe/proto.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void decode_message(uint8_t type, const uint8_t *p, size_t n) {
    union {
        proto_result_t r;
        proto_hello_t h;
        proto_info_t i;
        proto_ping_t pi;
        proto_pong_t po;
        proto_seq_begin_t sb;
        proto_seq_chunk_t sc;
        proto_seq_commit_t cm;
        proto_status_report_t st;
        proto_event_batch_t eb;
        proto_event_loss_t el;
        proto_log_t lg;
        proto_error_t er;
        proto_seq_done_t sd;
        proto_config_t cf;
        proto_config_resp_t cr;
        proto_reboot_t rb;
    } u;
    switch (type) {
        case PROTO_MSG_HELLO:
            proto_hello_decode(p, n, &u.h);
            proto_info_decode(p, n, &u.i);
            break;
        case PROTO_MSG_PING:
            proto_ping_decode(p, n, &u.pi);
            proto_pong_decode(p, n, &u.po);
            break;
        case PROTO_MSG_SEQ_BEGIN:
            proto_seq_begin_decode(p, n, &u.sb);
            break;
        case PROTO_MSG_SEQ_CHUNK:
            if (proto_seq_chunk_decode(p, n, &u.sc) == PROTO_OK) {
                for (uint16_t k = 0; k < u.sc.count; k++) {
                    proto_step_t s;
                    proto_chunk_step(&u.sc, k, &s);
                }
            }
            break;
        case PROTO_MSG_SEQ_COMMIT:
            proto_seq_commit_decode(p, n, &u.cm);
            break;
        case PROTO_MSG_STATUS:
            proto_status_report_decode(p, n, &u.st);
            break;
        case PROTO_MSG_EVENT:
            if (proto_event_batch_decode(p, n, &u.eb) == PROTO_OK) {
                for (uint16_t k = 0; k < u.eb.count; k++) {
                    proto_event_t e;
                    proto_batch_event(&u.eb, k, &e);
                }
            }
            break;
        case PROTO_MSG_EVENT_LOSS:
            proto_event_loss_decode(p, n, &u.el);
            break;
        case PROTO_MSG_LOG:
            proto_log_decode(p, n, &u.lg);
            break;
        case PROTO_MSG_ERROR:
            proto_error_decode(p, n, &u.er);
            break;
        case PROTO_MSG_SEQ_DONE:
            proto_seq_done_decode(p, n, &u.sd);
            break;
        case PROTO_MSG_CONFIG_SET:
            proto_config_decode(p, n, &u.cf);
            break;
        case PROTO_MSG_CONFIG_GET:
            proto_config_resp_decode(p, n, &u.cr);
            break;
        case PROTO_MSG_REBOOT_BOOT:
            proto_reboot_decode(p, n, &u.rb);
            break;
        default:
            proto_result_decode(p, n, &u.r);
            break;
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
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
