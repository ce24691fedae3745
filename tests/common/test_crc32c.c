/* CRC-32C: catalogue check value, incremental use, sensitivity. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "fringe/crc32c.h"

static void check_value(void **state) {
    (void)state;
    assert_int_equal(proto_crc32c("123456789", 9), PROTO_CRC32C_CHECK);
    assert_int_equal(PROTO_CRC32C_CHECK, 0xE3069283u);
}

static void empty_input(void **state) {
    (void)state;
    assert_int_equal(proto_crc32c("", 0), 0x00000000u);
}

static void known_vectors(void **state) {
    (void)state;
    /* RFC 3720 (iSCSI) B.4: 32 bytes of zeros -> 0x8A9136AA, of 0xFF -> 0x62A8AB43. */
    uint8_t z[32] = {0}, ff[32];
    for (int i = 0; i < 32; i++)
        ff[i] = 0xFF;
    assert_int_equal(proto_crc32c(z, sizeof z), 0x8A9136AAu);
    assert_int_equal(proto_crc32c(ff, sizeof ff), 0x62A8AB43u);
    uint8_t inc[32];
    for (int i = 0; i < 32; i++)
        inc[i] = (uint8_t)i;
    assert_int_equal(proto_crc32c(inc, sizeof inc), 0x46DD794Eu);
}

static void incremental_equals_oneshot(void **state) {
    (void)state;
    uint8_t buf[300];
    for (int i = 0; i < 300; i++)
        buf[i] = (uint8_t)(i * 31 + 7);
    uint32_t whole = proto_crc32c(buf, sizeof buf);
    for (size_t cut = 0; cut <= sizeof buf; cut += 13) {
        uint32_t s = proto_crc32c_init();
        s = proto_crc32c_update(s, buf, cut);
        s = proto_crc32c_update(s, buf + cut, sizeof buf - cut);
        assert_int_equal(proto_crc32c_final(s), whole);
    }
}

static void single_bit_flips_detected(void **state) {
    (void)state;
    uint8_t buf[64] = {0};
    uint32_t base = proto_crc32c(buf, sizeof buf);
    for (size_t bit = 0; bit < sizeof buf * 8; bit++) {
        buf[bit / 8] ^= (uint8_t)(1u << (bit % 8));
        assert_int_not_equal(proto_crc32c(buf, sizeof buf), base);
        buf[bit / 8] ^= (uint8_t)(1u << (bit % 8));
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(check_value),
        cmocka_unit_test(empty_input),
        cmocka_unit_test(known_vectors),
        cmocka_unit_test(incremental_equals_oneshot),
        cmocka_unit_test(single_bit_flips_detected),
    };
    return cmocka_run_group_tests_name("crc32c", tests, NULL, NULL);
}
