/* Frame encoder and byte-at-a-time decoder: vectors, minimum and maximum frames, exact fit,
 * oversize with a canary past the buffer, CRC errors, truncation, bad COBS, bad length and
 * version, resynchronisation on the next delimiter, garbage streams. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "common/vectors.h"
#include "fringe/crc32c.h"
#include "fringe/frame.h"

static uint8_t rxbuf[PROTO_MAX_ENCODED_FRAME + 8];

/* Pushes bytes; returns the last non-NONE result (and how many such results). */
static proto_rx_t push_all(proto_decoder_t *d, const uint8_t *b, size_t n, int *events) {
    proto_rx_t last = PROTO_RX_NONE;
    int ev = 0;
    for (size_t i = 0; i < n; i++) {
        proto_rx_t r = proto_decoder_push(d, b[i]);
        if (r != PROTO_RX_NONE) {
            last = r;
            ev++;
        }
    }
    if (events)
        *events = ev;
    return last;
}

static size_t make_frame(uint8_t type, uint16_t seq, const uint8_t *p, size_t n, uint8_t *out,
                         size_t cap) {
    proto_header_t h = {PROTO_VERSION, type, seq, 0, 0};
    size_t len = 0;
    assert_int_equal(proto_frame_encode(&h, p, n, out, cap, &len), PROTO_OK);
    return len;
}

static void vectors(void **state) {
    (void)state;
    FILE *f = vec_open("frames.txt");
    vec_line_t v;
    int n = 0;
    static uint8_t payload[PROTO_MAX_PAYLOAD], want[PROTO_MAX_ENCODED_FRAME],
        got[PROTO_MAX_ENCODED_FRAME];
    while (vec_next(f, &v)) {
        assert_int_equal(v.nfields, 7);
        proto_header_t h = {
            (uint8_t)strtoul(v.field[1], NULL, 0), (uint8_t)strtoul(v.field[2], NULL, 0),
            (uint16_t)strtoul(v.field[3], NULL, 0), (uint8_t)strtoul(v.field[4], NULL, 0), 0};
        long pn = vec_hex(v.field[5], payload, sizeof payload);
        long fn = vec_hex(v.field[6], want, sizeof want);
        assert_true(pn >= 0 && fn > 0);
        size_t len = 0;
        assert_int_equal(proto_frame_encode(&h, payload, (size_t)pn, got, sizeof got, &len),
                         PROTO_OK);
        assert_int_equal(len, (size_t)fn);
        assert_memory_equal(got, want, len);
        proto_decoder_t d;
        proto_decoder_init(&d, rxbuf, sizeof rxbuf);
        int ev = 0;
        assert_int_equal(push_all(&d, want, (size_t)fn, &ev), PROTO_RX_FRAME);
        assert_int_equal(ev, 1);
        const proto_header_t *rh = proto_decoder_header(&d);
        assert_int_equal(rh->type, h.type);
        assert_int_equal(rh->seq, h.seq);
        assert_int_equal(rh->flags, h.flags);
        assert_int_equal(rh->length, (uint16_t)pn);
        if (pn)
            assert_memory_equal(proto_decoder_payload(&d), payload, (size_t)pn);
        n++;
    }
    fclose(f);
    assert_true(n >= 10);
}

static void minimum_frame(void **state) {
    (void)state;
    uint8_t out[64];
    size_t len = make_frame(0x06, 1, NULL, 0, out, sizeof out);
    assert_int_equal(len, 1 + 12 + 1); /* COBS code byte(s) worst case here is 1 extra */
    proto_decoder_t d;
    proto_decoder_init(&d, rxbuf, sizeof rxbuf);
    assert_int_equal(push_all(&d, out, len, NULL), PROTO_RX_FRAME);
    assert_int_equal(proto_decoder_header(&d)->length, 0);
}

static void maximum_frame_exact_fit(void **state) {
    (void)state;
    static uint8_t p[PROTO_MAX_PAYLOAD], out[PROTO_MAX_ENCODED_FRAME + 4];
    for (size_t i = 0; i < sizeof p; i++)
        p[i] = (uint8_t)(i + 1); /* no zeros: worst-case COBS overhead */
    proto_header_t h = {PROTO_VERSION, 0x02, 9, 0, 0};
    size_t len = 0;
    assert_int_equal(proto_frame_encode(&h, p, sizeof p, out, sizeof out, &len), PROTO_OK);
    assert_true(len <= PROTO_MAX_ENCODED_FRAME);
    /* exact-fit output buffer works, one less fails without writing past it */
    static uint8_t fit[PROTO_MAX_ENCODED_FRAME + 4];
    memset(fit, 0xEE, sizeof fit);
    size_t l2 = 0;
    assert_int_equal(proto_frame_encode(&h, p, sizeof p, fit, len, &l2), PROTO_OK);
    assert_int_equal(l2, len);
    assert_int_equal(fit[len], 0xEE);
    memset(fit, 0xEE, sizeof fit);
    assert_int_equal(proto_frame_encode(&h, p, sizeof p, fit, len - 1, &l2), PROTO_ERR_BUFFER);
    assert_int_equal(fit[len - 1], 0xEE);
    /* a decoder whose buffer is exactly the encoded size (without delimiter) accepts it */
    static uint8_t exact[PROTO_MAX_ENCODED_FRAME];
    proto_decoder_t d;
    proto_decoder_init(&d, exact, len - 1);
    assert_int_equal(push_all(&d, out, len, NULL), PROTO_RX_FRAME);
    assert_int_equal(proto_decoder_header(&d)->length, PROTO_MAX_PAYLOAD);
    assert_memory_equal(proto_decoder_payload(&d), p, sizeof p);
}

static void oversize_payload_refused(void **state) {
    (void)state;
    static uint8_t p[PROTO_MAX_PAYLOAD + 1], out[PROTO_MAX_ENCODED_FRAME + 16];
    proto_header_t h = {PROTO_VERSION, 0x02, 9, 0, 0};
    size_t len = 0;
    assert_int_equal(proto_frame_encode(&h, p, sizeof p, out, sizeof out, &len), PROTO_ERR_TOO_BIG);
}

static void too_big_for_decoder_then_recovers(void **state) {
    (void)state;
    uint8_t small[40 + 1];
    small[40] = 0xA5; /* canary past the decoder's buffer */
    proto_decoder_t d;
    proto_decoder_init(&d, small, 40);
    uint8_t p[100], f1[200], f2[64];
    memset(p, 0x33, sizeof p);
    size_t n1 = make_frame(0x02, 1, p, sizeof p, f1, sizeof f1);
    size_t n2 = make_frame(0x02, 2, p, 8, f2, sizeof f2);
    assert_int_equal(push_all(&d, f1, n1, NULL), PROTO_RX_TOO_BIG);
    assert_int_equal(small[40], 0xA5);
    assert_int_equal(push_all(&d, f2, n2, NULL), PROTO_RX_FRAME);
    assert_int_equal(proto_decoder_header(&d)->seq, 2);
    assert_int_equal(d.too_big, 1);
    assert_int_equal(d.frames, 1);
}

static void crc_error_then_recovers(void **state) {
    (void)state;
    uint8_t p[20], f[64], g[64];
    memset(p, 0x42, sizeof p);
    size_t n = make_frame(0x02, 1, p, sizeof p, f, sizeof f);
    size_t m = make_frame(0x02, 2, p, sizeof p, g, sizeof g);
    for (size_t at = 1; at + 1 < n; at++) {
        uint8_t bad[64];
        memcpy(bad, f, n);
        bad[at] ^= 0x10;
        if (bad[at] == 0)
            continue; /* would split the frame: covered by the truncation test */
        proto_decoder_t d;
        proto_decoder_init(&d, rxbuf, sizeof rxbuf);
        proto_rx_t r = push_all(&d, bad, n, NULL);
        assert_true(r == PROTO_RX_CRC_ERROR || r == PROTO_RX_BAD_COBS);
        assert_int_equal(push_all(&d, g, m, NULL), PROTO_RX_FRAME);
        assert_int_equal(proto_decoder_header(&d)->seq, 2);
    }
}

static void truncated_frames(void **state) {
    (void)state;
    uint8_t p[30], f[64];
    memset(p, 0x11, sizeof p);
    size_t n = make_frame(0x02, 1, p, sizeof p, f, sizeof f);
    /* A delimiter arriving early cuts the frame: never a FRAME, always an error or nothing. */
    for (size_t cut = 1; cut < n - 1; cut++) {
        proto_decoder_t d;
        proto_decoder_init(&d, rxbuf, sizeof rxbuf);
        int ev = 0;
        proto_rx_t r = push_all(&d, f, cut, &ev);
        assert_int_equal(ev, 0);
        r = proto_decoder_push(&d, 0x00);
        assert_true(r == PROTO_RX_TRUNCATED || r == PROTO_RX_CRC_ERROR || r == PROTO_RX_BAD_COBS);
    }
    /* shorter than header + CRC with valid COBS */
    proto_decoder_t d;
    proto_decoder_init(&d, rxbuf, sizeof rxbuf);
    const uint8_t tiny[] = {0x04, 0x01, 0x02, 0x03, 0x00};
    assert_int_equal(push_all(&d, tiny, sizeof tiny, NULL), PROTO_RX_TRUNCATED);
}

/* Builds a raw frame with an arbitrary header (to test what a broken peer might send). */
static size_t raw_frame(const uint8_t *head8, const uint8_t *p, size_t n, uint8_t *out,
                        size_t cap) {
    uint8_t raw[PROTO_MAX_RAW_FRAME + 8];
    memcpy(raw, head8, 8);
    if (n)
        memcpy(raw + 8, p, n);
    uint32_t c = proto_crc32c(raw, 8 + n);
    raw[8 + n] = (uint8_t)c;
    raw[9 + n] = (uint8_t)(c >> 8);
    raw[10 + n] = (uint8_t)(c >> 16);
    raw[11 + n] = (uint8_t)(c >> 24);
    size_t len = 0;
    assert_int_equal(proto_cobs_encode(raw, 12 + n, out, cap - 1, &len), PROTO_OK);
    out[len++] = 0;
    return len;
}

static void length_field_mismatch(void **state) {
    (void)state;
    uint8_t p[10] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10}, f[64];
    const uint8_t says_more[8] = {1, 2, 0, 0, 0, 0, 11, 0};
    const uint8_t says_less[8] = {1, 2, 0, 0, 0, 0, 9, 0};
    proto_decoder_t d;
    proto_decoder_init(&d, rxbuf, sizeof rxbuf);
    size_t n = raw_frame(says_more, p, sizeof p, f, sizeof f);
    assert_int_equal(push_all(&d, f, n, NULL), PROTO_RX_TRUNCATED);
    n = raw_frame(says_less, p, sizeof p, f, sizeof f);
    assert_int_equal(push_all(&d, f, n, NULL), PROTO_RX_LENGTH);
    assert_int_equal(proto_rx_status(PROTO_RX_LENGTH), PROTO_ERR_LENGTH);
}

/* The protocol's 1024-byte limit holds whatever the decoder buffer could take: a length field
 * over 1024, or more than 1024 payload bytes, is TOO_BIG with the (CRC-vouched) header readable;
 * 1024 is a frame. Also: the header is trustworthy exactly when the CRC was good. */
static void payload_over_1024_refused(void **state) {
    (void)state;
    static uint8_t p[PROTO_MAX_PAYLOAD + 4], f[PROTO_MAX_ENCODED_FRAME + 64];
    static uint8_t big[2 * PROTO_MAX_ENCODED_FRAME];
    memset(p, 0x42, sizeof p);
    const struct {
        uint16_t length;
        size_t bytes;
        proto_rx_t want;
    } cases[] = {{1025, 1025, PROTO_RX_TOO_BIG}, {1026, 1026, PROTO_RX_TOO_BIG},
                 {1025, 1024, PROTO_RX_TOO_BIG}, {1024, 1025, PROTO_RX_TOO_BIG},
                 {0xFFFF, 0, PROTO_RX_TOO_BIG},  {1024, 1024, PROTO_RX_FRAME},
                 {1023, 1024, PROTO_RX_LENGTH},  {1024, 1023, PROTO_RX_TRUNCATED}};
    for (unsigned i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        /* a buffer much larger than any frame: only the protocol limit can refuse */
        proto_decoder_t d;
        proto_decoder_init(&d, big, sizeof big);
        uint8_t h[8] = {
            1, 2, (uint8_t)i, 0x7, 0, 0, (uint8_t)cases[i].length, (uint8_t)(cases[i].length >> 8)};
        size_t n = raw_frame(h, p, cases[i].bytes, f, sizeof f);
        assert_int_equal(push_all(&d, f, n, NULL), cases[i].want);
        assert_true(proto_decoder_header_valid(&d));
        assert_int_equal(proto_decoder_header(&d)->seq, 0x0700 + i);
        if (cases[i].want == PROTO_RX_FRAME)
            assert_int_equal(proto_decoder_header(&d)->length, 1024);
    }
    assert_int_equal(proto_rx_status(PROTO_RX_TOO_BIG), PROTO_ERR_TOO_BIG);
    /* a CRC error leaves no trustworthy header, even a complete one */
    proto_decoder_t d;
    proto_decoder_init(&d, rxbuf, sizeof rxbuf);
    uint8_t h[8] = {1, 2, 9, 9, 0, 0, 4, 0};
    size_t n = raw_frame(h, p, 4, f, sizeof f);
    f[3] ^= 0x01;
    assert_int_equal(push_all(&d, f, n, NULL), PROTO_RX_CRC_ERROR);
    assert_false(proto_decoder_header_valid(&d));
}

static void wrong_version(void **state) {
    (void)state;
    uint8_t f[64];
    const uint8_t v2[8] = {2, 1, 0x34, 0x12, 0, 0, 0, 0};
    proto_decoder_t d;
    proto_decoder_init(&d, rxbuf, sizeof rxbuf);
    size_t n = raw_frame(v2, NULL, 0, f, sizeof f);
    assert_int_equal(push_all(&d, f, n, NULL), PROTO_RX_VERSION);
    assert_int_equal(proto_decoder_header(&d)->seq, 0x1234);
    assert_int_equal(proto_rx_status(PROTO_RX_VERSION), PROTO_ERR_VERSION);
}

static void bad_cobs(void **state) {
    (void)state;
    proto_decoder_t d;
    proto_decoder_init(&d, rxbuf, sizeof rxbuf);
    const uint8_t b[] = {0x20, 0x01, 0x02, 0x00};
    assert_int_equal(push_all(&d, b, sizeof b, NULL), PROTO_RX_BAD_COBS);
    assert_int_equal(d.bad_cobs, 1);
}

static void delimiters_and_garbage_resync(void **state) {
    (void)state;
    uint8_t p[16], f[64];
    memset(p, 0, sizeof p); /* all-zero payload */
    size_t n = make_frame(0x02, 77, p, sizeof p, f, sizeof f);
    proto_decoder_t d;
    proto_decoder_init(&d, rxbuf, sizeof rxbuf);
    const uint8_t zeros[] = {0, 0, 0, 0};
    int ev = 0;
    push_all(&d, zeros, sizeof zeros, &ev);
    assert_int_equal(ev, 0); /* empty frames are ignored */
    uint32_t s = 99;
    for (int k = 0; k < 50; k++) {
        uint8_t junk[300];
        size_t jn = 0;
        for (; jn < sizeof junk; jn++) {
            s = s * 1103515245u + 12345u;
            junk[jn] = (uint8_t)(s >> 16);
        }
        push_all(&d, junk, jn, NULL);
        proto_decoder_push(&d, 0); /* the line goes idle */
        assert_int_equal(push_all(&d, f, n, NULL), PROTO_RX_FRAME);
        assert_int_equal(proto_decoder_header(&d)->seq, 77);
        assert_memory_equal(proto_decoder_payload(&d), p, sizeof p);
    }
}

static void all_ff_payload(void **state) {
    (void)state;
    static uint8_t p[600], f[700];
    memset(p, 0xFF, sizeof p);
    size_t n = make_frame(0x02, 0xFFFF, p, sizeof p, f, sizeof f);
    proto_decoder_t d;
    proto_decoder_init(&d, rxbuf, sizeof rxbuf);
    assert_int_equal(push_all(&d, f, n, NULL), PROTO_RX_FRAME);
    assert_memory_equal(proto_decoder_payload(&d), p, sizeof p);
}

static void payload_sweep_254_255_256(void **state) {
    (void)state;
    static uint8_t p[PROTO_MAX_PAYLOAD], f[PROTO_MAX_ENCODED_FRAME];
    for (size_t n = 240; n <= 270; n++) {
        for (int fill = 0; fill < 3; fill++) {
            for (size_t i = 0; i < n; i++)
                p[i] = fill == 0 ? 0 : fill == 1 ? 0xFF : (uint8_t)(i % 251 + 1);
            size_t len = make_frame(0x02, (uint16_t)n, p, n, f, sizeof f);
            proto_decoder_t d;
            proto_decoder_init(&d, rxbuf, sizeof rxbuf);
            assert_int_equal(push_all(&d, f, len, NULL), PROTO_RX_FRAME);
            assert_int_equal(proto_decoder_header(&d)->length, n);
            assert_memory_equal(proto_decoder_payload(&d), p, n);
        }
    }
}

static void back_to_back_frames(void **state) {
    (void)state;
    uint8_t stream[4096];
    size_t at = 0;
    for (uint16_t i = 0; i < 40; i++) {
        uint8_t p[40];
        memset(p, (int)i, sizeof p);
        at += make_frame(0x02, i, p, i, stream + at, sizeof stream - at);
    }
    proto_decoder_t d;
    proto_decoder_init(&d, rxbuf, sizeof rxbuf);
    uint16_t next = 0;
    for (size_t i = 0; i < at; i++) {
        if (proto_decoder_push(&d, stream[i]) == PROTO_RX_FRAME) {
            assert_int_equal(proto_decoder_header(&d)->seq, next);
            assert_int_equal(proto_decoder_header(&d)->length, next);
            next++;
        }
    }
    assert_int_equal(next, 40);
    proto_decoder_reset(&d);
}

static void header_round_trip(void **state) {
    (void)state;
    proto_header_t h = {1, 0xAB, 0xBEEF, 0x03, 0x0123}, g;
    uint8_t b[PROTO_HEADER_SIZE];
    proto_header_write(&h, b);
    const uint8_t want[PROTO_HEADER_SIZE] = {1, 0xAB, 0xEF, 0xBE, 0x03, 0x00, 0x23, 0x01};
    assert_memory_equal(b, want, sizeof want);
    proto_header_read(b, &g);
    assert_int_equal(g.type, h.type);
    assert_int_equal(g.seq, h.seq);
    assert_int_equal(g.flags, h.flags);
    assert_int_equal(g.length, h.length);
}

static void encode_argument_errors(void **state) {
    (void)state;
    proto_header_t h = {PROTO_VERSION, 2, 0, 0, 0};
    uint8_t out[8];
    size_t len;
    assert_int_equal(proto_frame_encode(&h, NULL, 5, out, sizeof out, &len), PROTO_ERR_FIELD);
    assert_int_equal(proto_frame_encode(&h, NULL, 0, out, 1, &len), PROTO_ERR_BUFFER);
    assert_int_equal(proto_frame_encode(&h, NULL, 0, out, sizeof out, &len), PROTO_ERR_BUFFER);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(vectors),
        cmocka_unit_test(minimum_frame),
        cmocka_unit_test(maximum_frame_exact_fit),
        cmocka_unit_test(oversize_payload_refused),
        cmocka_unit_test(too_big_for_decoder_then_recovers),
        cmocka_unit_test(crc_error_then_recovers),
        cmocka_unit_test(truncated_frames),
        cmocka_unit_test(length_field_mismatch),
        cmocka_unit_test(payload_over_1024_refused),
        cmocka_unit_test(wrong_version),
        cmocka_unit_test(bad_cobs),
        cmocka_unit_test(delimiters_and_garbage_resync),
        cmocka_unit_test(all_ff_payload),
        cmocka_unit_test(payload_sweep_254_255_256),
        cmocka_unit_test(back_to_back_frames),
        cmocka_unit_test(header_round_trip),
        cmocka_unit_test(encode_argument_errors),
    };
    return cmocka_run_group_tests_name("frame", tests, NULL, NULL);
}
