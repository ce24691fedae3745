// Image checks and the DfuSe programmer against a simulated STM32 ROM DFU device (device side
// byte for byte: DFU state machine, DfuSe erase / set-address commands, block addressing,
// upload, manifest), including its error states, a device that vanishes mid-download, a
// verify mismatch, a wrong chip, and a corrupted image that must be refused before any erase.
#include "flash/dfuse.hpp"
#include "support/fake_bootloaders.hpp"
#include "flash/image.hpp"

#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <unistd.h>
#include <vector>

// cmocka last: its macros clash with the standard library headers.
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe::flash;

// ---- synthetic images ---------------------------------------------------------------------

static void put32(std::vector<std::uint8_t> &b, std::size_t off, std::uint32_t v) {
    for (int k = 0; k < 4; k++)
        b[off + k] = (std::uint8_t)(v >> (8 * k));
}

static std::vector<std::uint8_t> make_image(std::size_t size, std::uint32_t target = 1,
                                            bool patch = true) {
    std::vector<std::uint8_t> b(size);
    std::uint32_t x = 12345;
    for (auto &c : b) {
        x = x * 1103515245u + 12345u;
        c = (std::uint8_t)(x >> 16);
    }
    const std::size_t h = FW_IMAGE_HEADER_OFFSET;
    std::memset(&b[h], 0, FW_IMAGE_HEADER_SIZE);
    put32(b, h + 0, FW_IMAGE_MAGIC);
    b[h + 4] = FW_IMAGE_HEADER_VERSION;
    b[h + 6] = FW_IMAGE_HEADER_SIZE;
    put32(b, h + 8, 0x010000);
    put32(b, h + 12, target);
    put32(b, h + 16, 0x08000000u);
    std::memcpy(&b[h + 28], "test build", 10);
    if (patch)
        assert_int_equal(fw_image_patch(b.data(), b.size()), FW_IMAGE_OK);
    return b;
}

static FirmwareImage image_of(std::vector<std::uint8_t> bytes) {
    FirmwareImage img;
    img.path = "mem.bin";
    img.bytes = std::move(bytes);
    fw_image_header_read(img.bytes.data(), img.bytes.size(), &img.header);
    return img;
}

static std::string error_of(void (*fn)(void *), void *arg) {
    try {
        fn(arg);
    } catch (const fringe::Error &e) {
        return e.what();
    }
    return "";
}

static bool contains(const std::string &s, const char *part) {
    return s.find(part) != std::string::npos;
}

// ---- tests ----------------------------------------------------------------------------------

static int progress_calls;
static void count_progress(void *, const char *, std::size_t, std::size_t) {
    progress_calls++;
}

static void test_program_and_verify(void **) {
    FakeDfuse dev;
    FirmwareImage img = image_of(make_image(40000));
    progress_calls = 0;
    DfuseProgrammer p(dev, count_progress);
    p.program(img);
    assert_memory_equal(dev.flash.data(), img.bytes.data(), img.bytes.size());
    // 40000 bytes: sectors 0..2 (16 KiB each), nothing else.
    assert_int_equal(dev.erased.size(), 3);
    assert_int_equal(dev.erased[0], 0x08000000u);
    assert_int_equal(dev.erased[2], 0x08008000u);
    assert_int_equal(dev.flash[49152], 0x00); // sector 3 untouched
    assert_int_equal(dev.blocks_written, 20); // ceil(40000 / 2048)
    assert_int_equal(dev.uploads, 20);
    assert_true(dev.manifested);
    assert_true(dev.sleeps > 0); // honoured the poll timeout
    assert_true(progress_calls > 40);
}

static void test_recovers_from_error_state(void **) {
    FakeDfuse dev;
    dev.state = DFU_STATE_ERROR;
    dev.status = 10;
    FirmwareImage img = image_of(make_image(5000));
    DfuseProgrammer(dev).program(img);
    assert_memory_equal(dev.flash.data(), img.bytes.data(), img.bytes.size());
}

static void test_corrupted_image_refused_before_erase(void **) {
    FakeDfuse dev;
    std::vector<std::uint8_t> b = make_image(30000);
    b[20000] ^= 0x01;
    FirmwareImage img = image_of(b);
    struct Ctx {
        FakeDfuse *d;
        FirmwareImage *i;
    } c{&dev, &img};
    std::string e = error_of(
        [](void *a) {
            auto *x = static_cast<Ctx *>(a);
            DfuseProgrammer(*x->d).program(*x->i);
        },
        &c);
    assert_true(contains(e, "CRC mismatch"));
    assert_true(dev.erased.empty());
    assert_int_equal(dev.blocks_written, 0);
}

static void test_device_vanishes_mid_download(void **) {
    FakeDfuse dev;
    dev.vanish_after_blocks = 5;
    FirmwareImage img = image_of(make_image(40000));
    bool gone = false;
    try {
        DfuseProgrammer(dev).program(img);
    } catch (const DeviceGone &e) {
        gone = true;
        assert_true(contains(e.what(), "gone"));
    }
    assert_true(gone);
    assert_false(dev.manifested);
}

static void test_verify_mismatch(void **) {
    FakeDfuse dev;
    dev.corrupt_write = true;
    FirmwareImage img = image_of(make_image(20000));
    std::string e;
    try {
        DfuseProgrammer(dev).program(img);
    } catch (const fringe::Error &x) {
        e = x.what();
    }
    assert_true(contains(e, "verify mismatch at 0x08001864"));
    assert_false(dev.manifested); // never left DFU for a board it could not verify
}

static void test_wrong_chip(void **) {
    FakeDfuse dev;
    dev.layout = "@Internal Flash  /0x08000000/04*016Kg,01*064Kg,01*128Kg"; // STM32F401
    FirmwareImage img = image_of(make_image(20000));
    std::string e;
    try {
        DfuseProgrammer(dev).program(img);
    } catch (const fringe::Error &x) {
        e = x.what();
    }
    assert_true(contains(e, "wrong chip"));
    assert_true(dev.erased.empty());
}

static void test_erase_failure(void **) {
    FakeDfuse dev;
    dev.fail_erase = true;
    FirmwareImage img = image_of(make_image(20000));
    std::string e;
    try {
        DfuseProgrammer(dev).program(img);
    } catch (const fringe::Error &x) {
        e = x.what();
    }
    assert_true(contains(e, "erase failed: errERASE"));
    assert_int_equal(dev.blocks_written, 0);
}

static void test_layout_parser(void **) {
    FlashLayout l = parse_dfuse_layout("@Internal Flash  /0x08000000/04*016Kg,01*064Kg,07*128Kg");
    assert_int_equal(l.base, 0x08000000u);
    assert_int_equal(l.sector_sizes.size(), 12);
    assert_int_equal(l.sector_sizes[4], 65536);
    assert_int_equal(l.image_capacity(), 1024u * 1024u - 131072u);
    for (const char *bad : {"", "Internal", "@Flash /0x08000000/", "@F /zz/04*016Kg",
                            "@F /0x08000000/04x016Kg", "@F /0x08000000/00*016Kg"}) {
        bool threw = false;
        try {
            parse_dfuse_layout(bad);
        } catch (const fringe::Error &) {
            threw = true;
        }
        assert_true(threw);
    }
}

static void test_sectors_for(void **) {
    FlashLayout l;
    assert_int_equal(l.sectors_for(1).size(), 1);
    assert_int_equal(l.sectors_for(16384).size(), 1);
    assert_int_equal(l.sectors_for(16385).size(), 2);
    assert_int_equal(l.sectors_for(131072).size(), 5);
    assert_int_equal(l.sectors_for(l.image_capacity()).size(), 11);
    bool threw = false;
    try {
        l.sectors_for(l.image_capacity() + 1);
    } catch (const fringe::Error &e) {
        threw = contains(e.what(), "does not fit");
    }
    assert_true(threw);
}

static std::string check_msg(const std::vector<std::uint8_t> &b,
                             fw_image_target_t t = FW_IMAGE_TARGET_STM32F4) {
    try {
        check_image(image_of(b), t, FlashLayout{});
    } catch (const fringe::Error &e) {
        return e.what();
    }
    return "";
}

static void test_image_checks(void **) {
    assert_string_equal(check_msg(make_image(3000)).c_str(), "");
    assert_true(contains(check_msg(make_image(3000, 1, false)), "never patched"));
    assert_true(contains(check_msg(make_image(3000, 2)), "QEMU"));
    std::vector<std::uint8_t> b = make_image(3000);
    b.resize(2000);
    assert_true(contains(check_msg(b), "header says 3000 bytes, file has 2000"));
    b = make_image(3000);
    b.push_back(0);
    assert_true(contains(check_msg(b), "differs from the file size"));
    b = make_image(3000);
    b[FW_IMAGE_HEADER_OFFSET] = 'X';
    assert_true(contains(check_msg(b), "bad magic"));
    b = make_image(3000);
    b[FW_IMAGE_HEADER_OFFSET + 4] = 9;
    assert_true(contains(check_msg(b), "header version"));
    assert_true(contains(check_msg(std::vector<std::uint8_t>(100, 0)), "too short"));
    b = make_image(3000);
    b[2999] ^= 0x80;
    assert_true(contains(check_msg(b), "CRC mismatch"));
    b = make_image(3000);
    std::memset(&b[FW_IMAGE_HEADER_OFFSET + FW_IMAGE_OFF_BUILD_ID], 'A', FW_IMAGE_BUILD_ID_LEN);
    fw_image_patch(b.data(), b.size());
    assert_true(contains(check_msg(b), "NUL"));
    b = make_image(1024 * 1024);
    assert_true(contains(check_msg(b), "does not fit"));
}

static void test_load_image_file(void **) {
    std::string path = "/tmp/fringe_test_flash_" + std::to_string(getpid()) + ".bin";
    std::vector<std::uint8_t> b = make_image(10000);
    {
        std::ofstream f(path, std::ios::binary);
        f.write((const char *)b.data(), (std::streamsize)b.size());
    }
    FirmwareImage img = load_image(path);
    assert_int_equal(img.bytes.size(), 10000);
    assert_int_equal(img.header.image_length, 10000);
    assert_string_equal(img.header.build_id, "test build");
    b[5000] ^= 1;
    {
        std::ofstream f(path, std::ios::binary);
        f.write((const char *)b.data(), (std::streamsize)b.size());
    }
    std::string e;
    try {
        load_image(path);
    } catch (const fringe::Error &x) {
        e = x.what();
    }
    assert_true(contains(e, path.c_str()) && contains(e, "CRC"));
    std::remove(path.c_str());
    e.clear();
    try {
        load_image(path);
    } catch (const fringe::Error &x) {
        e = x.what();
    }
    assert_true(contains(e, "cannot open"));
}

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_program_and_verify),
        cmocka_unit_test(test_recovers_from_error_state),
        cmocka_unit_test(test_corrupted_image_refused_before_erase),
        cmocka_unit_test(test_device_vanishes_mid_download),
        cmocka_unit_test(test_verify_mismatch),
        cmocka_unit_test(test_wrong_chip),
        cmocka_unit_test(test_erase_failure),
        cmocka_unit_test(test_layout_parser),
        cmocka_unit_test(test_sectors_for),
        cmocka_unit_test(test_image_checks),
        cmocka_unit_test(test_load_image_file),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
