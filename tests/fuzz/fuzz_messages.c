/* libFuzzer: the message decoders on raw payloads (first byte = message type), and round trips:
 * a payload that decodes re-encodes to a payload that decodes to the same values. Every input
 * also goes through the message list's check of every type, with the spec's invariants
 * (PROTOCOL.md §3.1 step 4, §4.0): a field error's detail is an offset inside the payload, a
 * LENGTH detail is a length the payload does not have, a fixed-size type ignores trailing bytes
 * (the check of the first `size` bytes decides), arrays take exactly header + count x element,
 * and no payload over 1024 bytes is ever accepted. */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fringe/proto.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void check_every_type(const uint8_t *p, size_t n) {
    size_t count = 0;
    const proto_msg_info_t *tab = proto_msg_table(&count);
    for (size_t i = 0; i < count; i++) {
        const proto_msg_info_t *m = &tab[i];
        uint16_t d = 0;
        proto_status_t st = m->check(p, n, &d);
        if (st == PROTO_ERR_FIELD || st == PROTO_ERR_MODE || st == PROTO_ERR_CONFIG) {
            if (d >= n)
                abort(); /* the offending field lies in the payload */
        } else if (st == PROTO_ERR_LENGTH) {
            if (d == n)
                abort();
        } else if (st != PROTO_OK) {
            abort(); /* a check returns nothing else */
        } else if (n > PROTO_MAX_PAYLOAD && m->layout != PROTO_LAYOUT_FIXED) {
            abort();
        }
        if (m->layout == PROTO_LAYOUT_FIXED && n >= m->size) {
            uint16_t d2 = 0;
            if (m->check(p, m->size, &d2) != st || d2 != d)
                abort(); /* trailing bytes are ignored */
        }
        if (m->layout == PROTO_LAYOUT_ARRAY && st == PROTO_OK) {
            size_t at = m->type == PROTO_MSG_EVENT ? 4u : 2u; /* the count field (§4.4, §4.9) */
            if (n != m->size + (size_t)(p[at] | (p[at + 1] << 8)) * m->elem)
                abort();
        }
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    if (size < 1)
        return 0;
    check_every_type(data + 1, size - 1);
    uint8_t type = data[0];
    const uint8_t *p = data + 1;
    size_t n = size - 1;
    static uint8_t out[PROTO_MAX_PAYLOAD + 64];
    size_t len = 0;
    switch (type % 8) {
        case 0: {
            proto_info_t a, b;
            if (proto_info_decode(p, n, &a) == PROTO_OK) {
                if (proto_info_encode(&a, out, sizeof out, &len) != PROTO_OK ||
                    proto_info_decode(out, len, &b) != PROTO_OK || strcmp(a.board, b.board) ||
                    a.build_id != b.build_id || memcmp(a.uid, b.uid, sizeof a.uid))
                    abort();
            }
            break;
        }
        case 1: {
            proto_seq_chunk_t c;
            if (proto_seq_chunk_decode(p, n, &c) == PROTO_OK) {
                proto_step_t steps[PROTO_MAX_CHUNK_STEPS];
                for (uint16_t i = 0; i < c.count; i++)
                    proto_chunk_step(&c, i, &steps[i]);
                if (proto_seq_chunk_encode(c.first_step, steps, c.count, out, sizeof out, &len) !=
                        PROTO_OK ||
                    len != n || memcmp(out, p, n))
                    abort();
            }
            break;
        }
        case 2: {
            proto_event_batch_t b;
            if (proto_event_batch_decode(p, n, &b) == PROTO_OK) {
                proto_event_t ev[PROTO_MAX_EVENTS_PER_BATCH];
                for (uint16_t i = 0; i < b.count; i++)
                    proto_batch_event(&b, i, &ev[i]);
                if (proto_event_batch_encode(b.first_index, ev, b.count, out, sizeof out, &len) !=
                        PROTO_OK ||
                    len != n || memcmp(out + 8, p + 8, n - 8))
                    abort();
            }
            break;
        }
        case 3: {
            proto_status_report_t a, b;
            if (proto_status_report_decode(p, n, &a) == PROTO_OK) {
                if (proto_status_report_encode(&a, out, sizeof out, &len) != PROTO_OK ||
                    proto_status_report_decode(out, len, &b) != PROTO_OK ||
                    a.uptime_ticks != b.uptime_ticks || a.events_lost != b.events_lost)
                    abort();
            }
            break;
        }
        case 4: {
            proto_config_t a, b;
            if (proto_config_decode(p, n, &a) == PROTO_OK) {
                uint16_t off;
                (void)proto_config_check(&a, &off);
                if (proto_config_encode(&a, out, sizeof out, &len) != PROTO_OK ||
                    proto_config_decode(out, len, &b) != PROTO_OK ||
                    a.max_exposure_us != b.max_exposure_us)
                    abort();
            }
            break;
        }
        case 5: {
            proto_log_t a, b;
            if (proto_log_decode(p, n, &a) == PROTO_OK) {
                if (proto_log_encode(&a, out, sizeof out, &len) != PROTO_OK ||
                    proto_log_decode(out, len, &b) != PROTO_OK || a.text_len != b.text_len ||
                    memcmp(a.text, b.text, a.text_len))
                    abort();
            }
            break;
        }
        case 6: {
            proto_seq_begin_t a;
            proto_error_t e;
            proto_event_loss_t l;
            proto_seq_done_t sd;
            proto_pong_t po;
            proto_hello_t h;
            proto_reboot_t rb;
            proto_config_resp_t cr;
            (void)proto_seq_begin_decode(p, n, &a);
            (void)proto_error_decode(p, n, &e);
            (void)proto_event_loss_decode(p, n, &l);
            (void)proto_seq_done_decode(p, n, &sd);
            (void)proto_pong_decode(p, n, &po);
            (void)proto_hello_decode(p, n, &h);
            (void)proto_reboot_decode(p, n, &rb);
            (void)proto_config_resp_decode(p, n, &cr);
            break;
        }
        default: {
            uint8_t dec[PROTO_MAX_PAYLOAD * 2];
            size_t dl = 0;
            if (proto_cobs_decode(p, n, dec, sizeof dec, &dl) == PROTO_OK) {
                if (proto_cobs_encode(dec, dl, out, sizeof out, &len) == PROTO_OK) {
                    size_t d2 = 0;
                    uint8_t again[PROTO_MAX_PAYLOAD * 2];
                    if (proto_cobs_decode(out, len, again, sizeof again, &d2) != PROTO_OK ||
                        d2 != dl || memcmp(again, dec, dl))
                        abort();
                }
            }
            break;
        }
    }
    return 0;
}
