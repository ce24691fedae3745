// The AN3155 UART bootloader client against a simulated STM32 ROM bootloader that parses the
// byte stream exactly as the device does (sync, command + complement, XOR checksums, ACK/NACK),
// with its error states: bad checksums, read protection, wrong chip, a device that stops
// answering mid-write, a flash that does not keep what was written, and a corrupted image
// that must be refused before anything is erased.
#include "flash/an3155.hpp"
#include "support/fake_bootloaders.hpp"
#include "flash/image.hpp"

#include <cstring>
#include <deque>
#include <string>
#include <vector>

// cmocka last: its macros clash with the standard library headers.
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe::flash;

static void put32(std::vector<std::uint8_t> &b, std::size_t off, std::uint32_t v) {
    for (int k = 0; k < 4; k++)
        b[off + k] = (std::uint8_t)(v >> (8 * k));
}

static FirmwareImage make_image(std::size_t size) {
    std::vector<std::uint8_t> b(size);
    std::uint32_t x = 777;
    for (auto &c : b) {
        x = x * 1664525u + 1013904223u;
        c = (std::uint8_t)(x >> 24);
    }
    const std::size_t h = FW_IMAGE_HEADER_OFFSET;
    std::memset(&b[h], 0, FW_IMAGE_HEADER_SIZE);
    put32(b, h + 0, FW_IMAGE_MAGIC);
    b[h + 4] = FW_IMAGE_HEADER_VERSION;
    b[h + 6] = FW_IMAGE_HEADER_SIZE;
    put32(b, h + 12, FW_IMAGE_TARGET_STM32F4);
    put32(b, h + 16, 0x08000000u);
    std::memcpy(&b[h + 28], "uart test", 9);
    assert_int_equal(fw_image_patch(b.data(), b.size()), FW_IMAGE_OK);
    FirmwareImage img;
    img.path = "uart.bin";
    img.bytes = b;
    fw_image_header_read(b.data(), b.size(), &img.header);
    return img;
}

static std::string run_program(FakeRom &rom, const FirmwareImage &img) {
    try {
        program_uart(rom, img);
    } catch (const fringe::Error &e) {
        return e.what();
    }
    return "";
}

static bool contains(const std::string &s, const char *part) {
    return s.find(part) != std::string::npos;
}

// ---- tests ----------------------------------------------------------------------------------

static void test_program_verify_go(void **) {
    FakeRom rom;
    FirmwareImage img = make_image(70001); // not a multiple of 4: padded with 0xFF
    assert_string_equal(run_program(rom, img).c_str(), "");
    assert_memory_equal(rom.flash.data(), img.bytes.data(), img.bytes.size());
    assert_int_equal(rom.flash[70001], 0xFF);
    // 70001 bytes: sectors 0..4 (4 x 16 KiB + 64 KiB); one EXTENDED ERASE command.
    assert_int_equal(rom.erases, 1);
    assert_int_equal(rom.erased.size(), 5);
    assert_int_equal(rom.erased[4], 4);
    assert_int_equal(rom.flash[131072], 0x00); // sector 5 untouched
    assert_true(rom.jumped);
}

static void test_primitives(void **) {
    FakeRom rom;
    UartBootloader bl(rom, 10);
    bl.sync();
    std::uint8_t ver = 0;
    std::vector<std::uint8_t> cmds = bl.get(&ver);
    assert_int_equal(ver, 0x31);
    assert_int_equal(cmds.size(), 11);
    assert_int_equal(bl.get_id(), 0x0413);
    bl.extended_erase({0}, 10);
    const std::uint8_t data[8] = {1, 2, 3, 4, 5, 6, 7, 8};
    bl.write_memory(0x08000010u, data, 8);
    std::uint8_t back[8] = {};
    bl.read_memory(0x08000010u, back, 8);
    assert_memory_equal(back, data, 8);
    // A second sync byte after synchronisation is a bad command: NACK, still accepted.
    bl.sync();
    // Out-of-range address: NACK, reported as such.
    bool threw = false;
    try {
        bl.read_memory(0x20000000u, back, 4);
    } catch (const fringe::Error &e) {
        threw = contains(e.what(), "NACK");
    }
    assert_true(threw);
}

static void test_no_bootloader(void **) {
    FakeRom rom;
    rom.stop_answering = true;
    std::string e = run_program(rom, make_image(4000));
    assert_true(contains(e, "no answer to the 0x7F sync"));
}

static void test_wrong_chip(void **) {
    FakeRom rom;
    rom.pid = 0x0423; // STM32F401xB/C
    std::string e = run_program(rom, make_image(4000));
    assert_true(contains(e, "wrong chip: product id 0x423"));
    assert_int_equal(rom.erases, 0);
}

static void test_read_protected(void **) {
    FakeRom rom;
    rom.read_protected = true;
    std::string e = run_program(rom, make_image(4000));
    assert_true(contains(e, "NACK"));
}

static void test_device_stops_mid_write(void **) {
    FakeRom rom;
    rom.stop_after_writes = 10;
    std::string e = run_program(rom, make_image(20000));
    assert_true(contains(e, "no answer to WRITE MEMORY"));
    assert_false(rom.jumped);
}

static void test_verify_mismatch(void **) {
    FakeRom rom;
    rom.bad_flash = true;
    std::string e = run_program(rom, make_image(20000));
    assert_true(contains(e, "verify mismatch at 0x08000207"));
    assert_false(rom.jumped); // never started a board it could not verify
}

static void test_corrupted_image_refused_before_erase(void **) {
    FakeRom rom;
    FirmwareImage img = make_image(20000);
    img.bytes[12345] ^= 0x04;
    std::string e = run_program(rom, img);
    assert_true(contains(e, "CRC mismatch"));
    assert_int_equal(rom.erases, 0);
    assert_true(rom.in.empty() && rom.writes == 0);
    assert_int_equal(rom.st, FakeRom::WAIT_SYNC); // not a byte was sent
}

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_program_verify_go),
        cmocka_unit_test(test_primitives),
        cmocka_unit_test(test_no_bootloader),
        cmocka_unit_test(test_wrong_chip),
        cmocka_unit_test(test_read_protected),
        cmocka_unit_test(test_device_stops_mid_write),
        cmocka_unit_test(test_verify_mismatch),
        cmocka_unit_test(test_corrupted_image_refused_before_erase),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
