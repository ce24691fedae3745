/* Consistent Overhead Byte Stuffing (Cheshire & Baker): removes every 0x00 from a block so that
 * 0x00 can delimit frames. Caller-owned buffers, no heap. Encoded size is at most
 * PROTO_COBS_MAX_ENCODED(n) = n + n/254 + 1 bytes (without the delimiter). */
#ifndef FRINGE_COBS_H
#define FRINGE_COBS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fringe/status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PROTO_COBS_MAX_ENCODED(n) ((n) + ((n) / 254u) + 1u)

/* The encoder: bytes are fed in runs of any length (a frame's header, payload and CRC without
 * materialising them in one buffer); the result equals proto_cobs_encode() of their
 * concatenation. Nothing past out[cap-1] is written; after a failed write every further put is
 * ignored and finish returns PROTO_ERR_BUFFER. */
typedef struct {
    uint8_t *out;
    size_t cap;
    size_t o;       /* next write position */
    size_t code_at; /* position of the open block's code byte */
    uint8_t code;   /* 1 + bytes in the open block */
    bool just_full; /* the last byte closed a full 254-byte block */
    bool error;
} proto_cobs_stream_t;
void proto_cobs_stream_init(proto_cobs_stream_t *s, uint8_t *out, size_t cap);
void proto_cobs_stream_put(proto_cobs_stream_t *s, const uint8_t *in, size_t len);
/* PROTO_OK with the encoded length (no delimiter), or PROTO_ERR_BUFFER. */
proto_status_t proto_cobs_stream_finish(proto_cobs_stream_t *s, size_t *out_len);

/* Encodes `len` bytes of `in` into `out` (capacity `cap`); no delimiter is written.
 * Returns PROTO_OK and sets *out_len, or PROTO_ERR_BUFFER (nothing past out[cap-1] is written).
 * `in` and `out` must not overlap. */
proto_status_t proto_cobs_encode(const uint8_t *in, size_t len, uint8_t *out, size_t cap,
                                 size_t *out_len);

/* Decodes one COBS block (without its delimiter) into `out`. `out` may equal `in` (in place).
 * Returns PROTO_OK, PROTO_ERR_FRAME (a 0x00 inside, or a code byte pointing past the end) or
 * PROTO_ERR_BUFFER. */
proto_status_t proto_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap,
                                 size_t *out_len);

#ifdef __cplusplus
}
#endif

#endif
