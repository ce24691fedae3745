/* COBS encode/decode with bounds checks on every write. */
#include "fringe/cobs.h"

proto_status_t proto_cobs_encode(const uint8_t *in, size_t len, uint8_t *out, size_t cap,
                                 size_t *out_len) {
    if (cap == 0)
        return PROTO_ERR_BUFFER;
    size_t code_at = 0; /* where the current block's code byte goes */
    size_t o = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < len; i++) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
            if (code_at >= cap)
                return PROTO_ERR_BUFFER;
        } else {
            if (o >= cap)
                return PROTO_ERR_BUFFER;
            out[o++] = in[i];
            code++;
            if (code == 0xFF) {
                out[code_at] = code;
                code_at = o++;
                code = 1;
                /* A full block at the very end still needs its (empty) successor only
                 * when more input follows; COBS omits it otherwise. */
                if (i + 1 == len) {
                    *out_len = code_at;
                    return PROTO_OK;
                }
                if (code_at >= cap)
                    return PROTO_ERR_BUFFER;
            }
        }
    }
    out[code_at] = code;
    *out_len = o;
    return PROTO_OK;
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
