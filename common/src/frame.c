/* Frame encoder and the byte-at-a-time frame decoder. */
#include "fringe/frame.h"

#include <string.h>

#include "fringe/crc32c.h"
#include "wire.h"

void proto_header_write(const proto_header_t *h, uint8_t out[PROTO_HEADER_SIZE]) {
    out[0] = h->version;
    out[1] = h->type;
    wr_u16(out + 2, h->seq);
    out[4] = h->flags;
    out[5] = 0;
    wr_u16(out + 6, h->length);
}

void proto_header_read(const uint8_t in[PROTO_HEADER_SIZE], proto_header_t *h) {
    h->version = in[0];
    h->type = in[1];
    h->seq = rd_u16(in + 2);
    h->flags = in[4];
    h->length = rd_u16(in + 6);
}

proto_status_t proto_frame_encode(const proto_header_t *h, const uint8_t *payload,
                                  size_t payload_len, uint8_t *out, size_t cap, size_t *out_len) {
    if (payload_len > PROTO_MAX_PAYLOAD)
        return PROTO_ERR_TOO_BIG;
    if (payload_len > 0 && payload == NULL)
        return PROTO_ERR_FIELD;
    if (cap < 2)
        return PROTO_ERR_BUFFER;
    proto_header_t hh = *h;
    hh.length = (uint16_t)payload_len;
    uint8_t head[PROTO_HEADER_SIZE];
    proto_header_write(&hh, head);
    uint32_t crc = proto_crc32c_init();
    crc = proto_crc32c_update(crc, head, sizeof head);
    if (payload_len)
        crc = proto_crc32c_update(crc, payload, payload_len);
    crc = proto_crc32c_final(crc);
    uint8_t tail[PROTO_CRC_SIZE];
    wr_u32(tail, crc);

    /* One encoder state over header, payload and CRC: the raw frame is never materialised.
     * The last byte of `out` is kept for the delimiter. */
    proto_cobs_stream_t s;
    proto_cobs_stream_init(&s, out, cap - 1);
    proto_cobs_stream_put(&s, head, sizeof head);
    proto_cobs_stream_put(&s, payload, payload_len);
    proto_cobs_stream_put(&s, tail, sizeof tail);
    size_t n = 0;
    if (proto_cobs_stream_finish(&s, &n) != PROTO_OK)
        return PROTO_ERR_BUFFER;
    out[n++] = 0x00;
    *out_len = n;
    return PROTO_OK;
}

void proto_decoder_init(proto_decoder_t *d, uint8_t *buf, size_t cap) {
    memset(d, 0, sizeof *d);
    d->buf = buf;
    d->cap = cap;
}

void proto_decoder_reset(proto_decoder_t *d) {
    d->fill = 0;
    d->overflow = false;
}

static proto_rx_t finish_frame(proto_decoder_t *d) {
    size_t n = 0;
    d->header_valid = false;
    proto_status_t st = proto_cobs_decode(d->buf, d->fill, d->buf, d->cap, &n);
    d->fill = 0;
    if (st != PROTO_OK) {
        d->bad_cobs++;
        return PROTO_RX_BAD_COBS;
    }
    if (n < PROTO_HEADER_SIZE + PROTO_CRC_SIZE) {
        d->truncated++;
        return PROTO_RX_TRUNCATED;
    }
    uint32_t want = rd_u32(d->buf + n - PROTO_CRC_SIZE);
    if (proto_crc32c(d->buf, n - PROTO_CRC_SIZE) != want) {
        d->crc_errors++;
        return PROTO_RX_CRC_ERROR;
    }
    /* From here the CRC vouches for the header: every later error names the frame's seq. */
    proto_header_read(d->buf, &d->header);
    d->header_valid = true;
    d->frame_len = n;
    if (d->header.version != PROTO_VERSION) {
        d->bad_version++;
        return PROTO_RX_VERSION;
    }
    size_t have = n - PROTO_HEADER_SIZE - PROTO_CRC_SIZE;
    /* The protocol's limit, whatever the buffer holds: the length field and the bytes. */
    if (d->header.length > PROTO_MAX_PAYLOAD || have > PROTO_MAX_PAYLOAD) {
        d->too_big++;
        return PROTO_RX_TOO_BIG;
    }
    if (have < d->header.length) {
        d->truncated++;
        return PROTO_RX_TRUNCATED;
    }
    if (have > d->header.length) {
        d->bad_length++;
        return PROTO_RX_LENGTH;
    }
    d->frames++;
    return PROTO_RX_FRAME;
}

proto_rx_t proto_decoder_push(proto_decoder_t *d, uint8_t byte) {
    if (byte != 0x00) {
        if (d->fill < d->cap)
            d->buf[d->fill++] = byte;
        else
            d->overflow = true;
        return PROTO_RX_NONE;
    }
    if (d->overflow) {
        d->overflow = false;
        d->header_valid = false;
        d->fill = 0;
        d->too_big++;
        return PROTO_RX_TOO_BIG;
    }
    if (d->fill == 0)
        return PROTO_RX_NONE; /* empty frame: resync marker */
    return finish_frame(d);
}

const proto_header_t *proto_decoder_header(const proto_decoder_t *d) {
    return &d->header;
}

bool proto_decoder_header_valid(const proto_decoder_t *d) {
    return d->header_valid;
}

const uint8_t *proto_decoder_payload(const proto_decoder_t *d) {
    return d->buf + PROTO_HEADER_SIZE;
}

proto_status_t proto_rx_status(proto_rx_t rx) {
    switch (rx) {
        case PROTO_RX_NONE:
        case PROTO_RX_FRAME:
            return PROTO_OK;
        case PROTO_RX_CRC_ERROR:
            return PROTO_ERR_CRC;
        case PROTO_RX_TOO_BIG:
            return PROTO_ERR_TOO_BIG;
        case PROTO_RX_TRUNCATED:
            return PROTO_ERR_TRUNCATED;
        case PROTO_RX_BAD_COBS:
            return PROTO_ERR_FRAME;
        case PROTO_RX_LENGTH:
            return PROTO_ERR_LENGTH;
        case PROTO_RX_VERSION:
            return PROTO_ERR_VERSION;
    }
    return PROTO_ERR_INTERNAL;
}
