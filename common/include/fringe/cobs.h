/* Consistent Overhead Byte Stuffing (Cheshire & Baker): removes every 0x00 from a block so that
 * 0x00 can delimit frames. Caller-owned buffers, no heap. Encoded size is at most
 * PROTO_COBS_MAX_ENCODED(n) = n + n/254 + 1 bytes (without the delimiter). */
#ifndef FRINGE_COBS_H
#define FRINGE_COBS_H

#include <stddef.h>
#include <stdint.h>

#include "fringe/status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PROTO_COBS_MAX_ENCODED(n) ((n) + ((n) / 254u) + 1u)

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
