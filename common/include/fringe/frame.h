/* Frames on the byte stream (USB bulk pipe, USART, UNIX socket):
 *
 *   0x00? COBS( header[8] | payload[length] | crc32c[4] ) 0x00
 *
 * The CRC-32C (little-endian) covers header and payload. A leading 0x00 is allowed (and sent by
 * hosts on connect) so that a receiver resynchronises; empty frames are ignored.
 * The decoder takes one byte at a time and reports a frame, a CRC error, a frame too big (for its
 * buffer, or over PROTO_MAX_PAYLOAD), a truncated frame, or bad COBS, and always resynchronises
 * on the next delimiter. It never delivers a payload over PROTO_MAX_PAYLOAD bytes. */
#ifndef FRINGE_FRAME_H
#define FRINGE_FRAME_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fringe/cobs.h"
#include "fringe/status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PROTO_VERSION 1u
#define PROTO_HEADER_SIZE 8u
#define PROTO_CRC_SIZE 4u
#define PROTO_MAX_PAYLOAD 1024u
#define PROTO_MAX_RAW_FRAME (PROTO_HEADER_SIZE + PROTO_MAX_PAYLOAD + PROTO_CRC_SIZE)
/* Largest encoded frame including its trailing delimiter (and an optional leading one). */
#define PROTO_MAX_ENCODED_FRAME (PROTO_COBS_MAX_ENCODED(PROTO_MAX_RAW_FRAME) + 2u)

/* Header flag bits. Bits not listed are reserved: sent as 0, ignored on receipt. */
#define PROTO_FLAG_RESPONSE 0x01u    /* answer to the request with the same seq */
#define PROTO_FLAG_UNSOLICITED 0x02u /* device-initiated (EVENT, EVENT_LOSS, LOG, ERROR) */

typedef struct {
    uint8_t version; /* PROTO_VERSION */
    uint8_t type;    /* proto_type_t */
    uint16_t seq;    /* chosen by the requester; echoed in the response */
    uint8_t flags;   /* PROTO_FLAG_* */
    uint16_t length; /* payload bytes, <= PROTO_MAX_PAYLOAD */
} proto_header_t;

/* Header <-> 8 wire bytes: version u8, type u8, seq u16le, flags u8, reserved u8 (0), length u16le.
 */
void proto_header_write(const proto_header_t *h, uint8_t out[PROTO_HEADER_SIZE]);
void proto_header_read(const uint8_t in[PROTO_HEADER_SIZE], proto_header_t *h);

/* Encodes a whole frame (header.length is taken from `payload_len`) into `out`, with the trailing
 * 0x00 delimiter. Returns PROTO_OK, PROTO_ERR_TOO_BIG (payload > PROTO_MAX_PAYLOAD) or
 * PROTO_ERR_BUFFER. `out` needs at most PROTO_MAX_ENCODED_FRAME bytes. */
proto_status_t proto_frame_encode(const proto_header_t *h, const uint8_t *payload,
                                  size_t payload_len, uint8_t *out, size_t cap, size_t *out_len);

typedef enum {
    PROTO_RX_NONE = 0,  /* byte consumed, no complete frame yet */
    PROTO_RX_FRAME,     /* a valid frame: see proto_decoder_header()/payload() */
    PROTO_RX_CRC_ERROR, /* delimiter reached, CRC mismatch */
    PROTO_RX_TOO_BIG,   /* more bytes than the buffer holds, or (CRC good) a length field or
                           payload over PROTO_MAX_PAYLOAD */
    PROTO_RX_TRUNCATED, /* shorter than header + CRC, or than the header's length says */
    PROTO_RX_BAD_COBS,  /* invalid COBS block */
    PROTO_RX_LENGTH,    /* longer than the header's length says */
    PROTO_RX_VERSION    /* CRC good, but an unsupported protocol version (header is readable) */
} proto_rx_t;

typedef struct {
    uint8_t *buf;
    size_t cap;
    size_t fill;
    bool overflow;
    proto_header_t header;
    size_t frame_len;  /* decoded bytes of the last frame */
    bool header_valid; /* the last frame's CRC was good: its header is trustworthy */
    /* Counters since init; never reset by the decoder itself. */
    uint32_t frames, crc_errors, too_big, truncated, bad_cobs, bad_length, bad_version;
} proto_decoder_t;

/* `buf` must hold the largest encoded frame to accept (PROTO_MAX_ENCODED_FRAME for any). */
void proto_decoder_init(proto_decoder_t *d, uint8_t *buf, size_t cap);
/* Drops any partial frame (e.g. on reconnect). */
void proto_decoder_reset(proto_decoder_t *d);
proto_rx_t proto_decoder_push(proto_decoder_t *d, uint8_t byte);
/* True after a frame whose CRC was good, whatever came after (FRAME, VERSION, TOO_BIG over
 * PROTO_MAX_PAYLOAD, TRUNCATED or LENGTH against the length field): proto_decoder_header() is
 * then the frame's header, and an ERROR about it carries its seq and type. Until the next push. */
bool proto_decoder_header_valid(const proto_decoder_t *d);
/* Valid while proto_decoder_header_valid(), until the next push. */
const proto_header_t *proto_decoder_header(const proto_decoder_t *d);
const uint8_t *proto_decoder_payload(const proto_decoder_t *d);
/* Maps a receive error to the status code sent back in an ERROR message. */
proto_status_t proto_rx_status(proto_rx_t rx);

#ifdef __cplusplus
}
#endif

#endif
