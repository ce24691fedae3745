/* COBS: one encoder, fed a byte run at a time (the frame encoder streams header, payload and
 * CRC through it; proto_cobs_encode() feeds one buffer), and the block decoder. Every write is
 * bounds-checked. */
#include "fringe/cobs.h"

void proto_cobs_stream_init(proto_cobs_stream_t *s, uint8_t *out, size_t cap) {
    s->out = out;
    s->cap = cap;
    s->o = 1;
    s->code_at = 0;
    s->code = 1;
    s->just_full = false;
    s->error = cap == 0;
}

/* The open block ends (at a zero, or full): its code byte goes in, a new block opens. The new
 * block's code position is checked when something is written there, not here: a full block at
 * the very end needs no successor. */
static void close_block(proto_cobs_stream_t *s) {
    s->out[s->code_at] = s->code;
    s->code_at = s->o++;
    s->code = 1;
}

void proto_cobs_stream_put(proto_cobs_stream_t *s, const uint8_t *in, size_t len) {
    for (size_t i = 0; i < len && !s->error; i++) {
        if (in[i] == 0) {
            if (s->code_at >= s->cap) {
                s->error = true;
                return;
            }
            close_block(s);
            s->just_full = false;
            continue;
        }
        if (s->o >= s->cap) { /* also covers code_at, which is below o */
            s->error = true;
            return;
        }
        s->out[s->o++] = in[i];
        s->just_full = ++s->code == 0xFF;
        if (s->just_full)
            close_block(s);
    }
}

proto_status_t proto_cobs_stream_finish(proto_cobs_stream_t *s, size_t *out_len) {
    if (s->error)
        return PROTO_ERR_BUFFER;
    if (s->just_full) { /* COBS omits the empty block after a full one at the end */
        *out_len = s->code_at;
        return PROTO_OK;
    }
    if (s->code_at >= s->cap)
        return PROTO_ERR_BUFFER;
    s->out[s->code_at] = s->code;
    *out_len = s->o;
    return PROTO_OK;
}

proto_status_t proto_cobs_encode(const uint8_t *in, size_t len, uint8_t *out, size_t cap,
                                 size_t *out_len) {
    proto_cobs_stream_t s;
    proto_cobs_stream_init(&s, out, cap);
    proto_cobs_stream_put(&s, in, len);
    return proto_cobs_stream_finish(&s, out_len);
}
proto_status_t proto_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap,
                                 size_t *out_len) {
    size_t i = 0, o = 0;
    while (i < len) {
        uint8_t code = in[i++];
        if (code == 0)
            return PROTO_ERR_FRAME;
        size_t run = (size_t)code - 1u;
        if (run > len - i)
            return PROTO_ERR_FRAME;
        for (size_t k = 0; k < run; k++) {
            uint8_t b = in[i++];
            if (b == 0)
                return PROTO_ERR_FRAME;
            if (o >= cap)
                return PROTO_ERR_BUFFER;
            out[o++] = b;
        }
        /* A code below 0xFF marks a zero, except after the last block. */
        if (code != 0xFF && i < len) {
            if (o >= cap)
                return PROTO_ERR_BUFFER;
            out[o++] = 0;
        }
    }
    *out_len = o;
    return PROTO_OK;
}
