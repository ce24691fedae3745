/* COBS: vectors (254/255/256 sweeps, all-zero, all-0xFF), exact fit, overflow with a canary,
 * malformed input, in-place decode, random round trips. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <cmocka.h>

#include "common/vectors.h"
#include "fringe/cobs.h"

#define BIG 1200

static void vectors_encode_and_decode(void **state) {
    (void)state;
    FILE *f = vec_open("cobs.txt");
    vec_line_t v;
    int n = 0;
    static uint8_t raw[BIG], enc[BIG + 16], out[BIG + 16], dec[BIG];
    while (vec_next(f, &v)) {
        assert_int_equal(v.nfields, 3);
        long rn = vec_hex(v.field[1], raw, sizeof raw);
        long en = vec_hex(v.field[2], enc, sizeof enc);
        assert_true(rn >= 0 && en > 0);
        size_t len = 0;
        assert_int_equal(proto_cobs_encode(raw, (size_t)rn, out, sizeof out, &len), PROTO_OK);
        assert_int_equal(len, (size_t)en);
        assert_memory_equal(out, enc, len);
        assert_true(len <= PROTO_COBS_MAX_ENCODED((size_t)rn));
        for (size_t i = 0; i < len; i++)
            assert_int_not_equal(out[i], 0);
        size_t dlen = 0;
        assert_int_equal(proto_cobs_decode(enc, (size_t)en, dec, sizeof dec, &dlen), PROTO_OK);
        assert_int_equal(dlen, (size_t)rn);
        if (rn)
            assert_memory_equal(dec, raw, dlen);
        n++;
    }
    fclose(f);
    assert_true(n >= 30);
}

static void exact_fit_and_canary(void **state) {
    (void)state;
    uint8_t raw[256];
    for (int i = 0; i < 256; i++)
        raw[i] = (uint8_t)(i ^ 0x5A);
    for (size_t n = 0; n <= sizeof raw; n++) {
        uint8_t out[300];
        size_t need = 0;
        assert_int_equal(proto_cobs_encode(raw, n, out, sizeof out, &need), PROTO_OK);
        /* exact fit works */
        uint8_t fit[300];
        memset(fit, 0xEE, sizeof fit);
        size_t len = 0;
        assert_int_equal(proto_cobs_encode(raw, n, fit, need, &len), PROTO_OK);
        assert_int_equal(len, need);
        assert_int_equal(fit[need], 0xEE);
        /* one byte short fails and never writes past the buffer */
        memset(fit, 0xEE, sizeof fit);
        assert_int_equal(proto_cobs_encode(raw, n, fit, need - 1, &len), PROTO_ERR_BUFFER);
        assert_int_equal(fit[need - 1], 0xEE);
        /* decode exact fit and short */
        uint8_t dec[300];
        memset(dec, 0xEE, sizeof dec);
        size_t dl = 0;
        assert_int_equal(proto_cobs_decode(out, need, dec, n, &dl), PROTO_OK);
        assert_int_equal(dl, n);
        assert_int_equal(dec[n], 0xEE);
        if (n > 0) {
            memset(dec, 0xEE, sizeof dec);
            assert_int_equal(proto_cobs_decode(out, need, dec, n - 1, &dl), PROTO_ERR_BUFFER);
            assert_int_equal(dec[n - 1], 0xEE);
        }
    }
}

static void zero_capacity(void **state) {
    (void)state;
    uint8_t out[1];
    size_t len = 0;
    assert_int_equal(proto_cobs_encode((const uint8_t *)"", 0, out, 0, &len), PROTO_ERR_BUFFER);
}

static void malformed(void **state) {
    (void)state;
    uint8_t out[32];
    size_t len;
    const uint8_t zero_inside[] = {0x03, 0x11, 0x00};
    assert_int_equal(proto_cobs_decode(zero_inside, sizeof zero_inside, out, sizeof out, &len),
                     PROTO_ERR_FRAME);
    const uint8_t past_end[] = {0x05, 0x11, 0x22};
    assert_int_equal(proto_cobs_decode(past_end, sizeof past_end, out, sizeof out, &len),
                     PROTO_ERR_FRAME);
    const uint8_t zero_code[] = {0x00};
    assert_int_equal(proto_cobs_decode(zero_code, sizeof zero_code, out, sizeof out, &len),
                     PROTO_ERR_FRAME);
    const uint8_t ok[] = {0x01, 0x01};
    assert_int_equal(proto_cobs_decode(ok, sizeof ok, out, sizeof out, &len), PROTO_OK);
    assert_int_equal(len, 1);
    assert_int_equal(out[0], 0);
}

static void in_place_decode(void **state) {
    (void)state;
    uint8_t raw[600], buf[700];
    for (int i = 0; i < 600; i++)
        raw[i] = (uint8_t)((i % 7) ? i : 0);
    size_t len = 0, dl = 0;
    assert_int_equal(proto_cobs_encode(raw, sizeof raw, buf, sizeof buf, &len), PROTO_OK);
    assert_int_equal(proto_cobs_decode(buf, len, buf, sizeof buf, &dl), PROTO_OK);
    assert_int_equal(dl, sizeof raw);
    assert_memory_equal(buf, raw, sizeof raw);
}

static uint32_t lcg(uint32_t *s) {
    *s = *s * 1664525u + 1013904223u;
    return *s >> 8;
}

static void random_round_trips(void **state) {
    (void)state;
    uint32_t seed = 12345;
    static uint8_t raw[1100], enc[1200], dec[1100];
    for (int iter = 0; iter < 2000; iter++) {
        size_t n = lcg(&seed) % sizeof raw;
        int density = (int)(lcg(&seed) % 4); /* 0: many zeros .. 3: none */
        for (size_t i = 0; i < n; i++) {
            uint8_t b = (uint8_t)lcg(&seed);
            raw[i] =
                (density < 3 && (lcg(&seed) % (unsigned)(density * 40 + 2)) == 0) ? 0 : (b ? b : 1);
        }
        size_t el = 0, dl = 0;
        assert_int_equal(proto_cobs_encode(raw, n, enc, sizeof enc, &el), PROTO_OK);
        assert_true(el <= PROTO_COBS_MAX_ENCODED(n));
        assert_int_equal(proto_cobs_decode(enc, el, dec, sizeof dec, &dl), PROTO_OK);
        assert_int_equal(dl, n);
        if (n)
            assert_memory_equal(dec, raw, n);
    }
}

/* The stream encoder fed in runs of any length (a frame's header, payload and CRC) writes exactly
 * what the one-buffer encoder writes, at exact fit too, and fails one byte short without
 * writing past the buffer. */
static void stream_in_pieces(void **state) {
    (void)state;
    uint32_t seed = 777;
    static uint8_t raw[800], whole[900], piece[900];
    for (int iter = 0; iter < 3000; iter++) {
        size_t n = lcg(&seed) % sizeof raw;
        int density = (int)(lcg(&seed) % 4);
        for (size_t i = 0; i < n; i++) {
            uint8_t b = (uint8_t)lcg(&seed);
            raw[i] =
                (density < 3 && (lcg(&seed) % (unsigned)(density * 60 + 2)) == 0) ? 0 : (b ? b : 1);
        }
        if (iter < 600) /* every length up to 599 with a run boundary on 254 */
            for (size_t i = 0; i < n; i++)
                raw[i] = (uint8_t)(i % 254 == 253 && iter % 2 ? 0 : 0x41);
        size_t wl = 0;
        assert_int_equal(proto_cobs_encode(raw, n, whole, sizeof whole, &wl), PROTO_OK);
        for (size_t short_by = 0; short_by < 2; short_by++) { /* exact fit, one byte short */
            size_t cap = wl - short_by;
            memset(piece, 0xEE, sizeof piece);
            proto_cobs_stream_t s;
            proto_cobs_stream_init(&s, piece, cap);
            size_t at = 0;
            while (at < n) {
                size_t run = 1 + lcg(&seed) % 300;
                if (run > n - at)
                    run = n - at;
                proto_cobs_stream_put(&s, raw + at, run);
                at += run;
            }
            size_t pl = 0;
            if (short_by == 0) {
                assert_int_equal(proto_cobs_stream_finish(&s, &pl), PROTO_OK);
                assert_int_equal(pl, wl);
                assert_memory_equal(piece, whole, wl);
            } else {
                assert_int_equal(proto_cobs_stream_finish(&s, &pl), PROTO_ERR_BUFFER);
            }
            assert_int_equal(piece[cap], 0xEE);
        }
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(vectors_encode_and_decode),
        cmocka_unit_test(exact_fit_and_canary),
        cmocka_unit_test(zero_capacity),
        cmocka_unit_test(malformed),
        cmocka_unit_test(in_place_decode),
        cmocka_unit_test(random_round_trips),
        cmocka_unit_test(stream_in_pieces),
    };
    return cmocka_run_group_tests_name("cobs", tests, NULL, NULL);
}
