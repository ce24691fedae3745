// `fringe flash` end to end on simulations (host/src/flash/flasher.cpp): the image file is
// checked before anything is contacted, the running firmware is asked for its bootloader, the
// DFU device is programmed and verified; the UART path drives BOOT0/NRST; failures never end
// in a success report.
#include "support/fake_bootloaders.hpp"
#include "flash/flasher.hpp"

#include <cstdio>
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
using fringe::gpio::Line;

static std::vector<std::uint8_t> make_image(std::size_t size) {
    std::vector<std::uint8_t> b(size);
    for (std::size_t k = 0; k < size; k++)
        b[k] = (std::uint8_t)(k * 31u + (k >> 7));
    const std::size_t h = FW_IMAGE_HEADER_OFFSET;
    std::fill(b.begin() + h, b.begin() + h + FW_IMAGE_HEADER_SIZE, 0);
    auto put32 = [&](std::size_t off, std::uint32_t v) {
        for (int k = 0; k < 4; k++)
            b[h + off + k] = (std::uint8_t)(v >> (8 * k));
    };
    put32(0, FW_IMAGE_MAGIC);
    b[h + 4] = FW_IMAGE_HEADER_VERSION;
    b[h + 6] = FW_IMAGE_HEADER_SIZE;
    put32(12, FW_IMAGE_TARGET_STM32F4);
    put32(16, 0x08000000u);
    assert_int_equal(fw_image_patch(b.data(), b.size()), FW_IMAGE_OK);
    return b;
}

static std::string write_file(const std::vector<std::uint8_t> &b) {
    std::string path = "/tmp/fringe_test_flash_flow_" + std::to_string(getpid()) + ".bin";
    std::ofstream f(path, std::ios::binary);
    f.write((const char *)b.data(), (std::streamsize)b.size());
    return path;
}

// Ownership adapters: the flasher owns its transports, the test keeps the simulations.
struct DfuRef : DfuTransport {
    FakeDfuse &d;
    explicit DfuRef(FakeDfuse &x) : d(x) {}
    void control_out(std::uint8_t r, std::uint16_t v, const std::uint8_t *p,
                     std::uint16_t n) override {
        d.control_out(r, v, p, n);
    }
    std::size_t control_in(std::uint8_t r, std::uint16_t v, std::uint8_t *p,
                           std::uint16_t n) override {
        return d.control_in(r, v, p, n);
    }
    std::string memory_layout() override { return d.memory_layout(); }
    void sleep_ms(unsigned ms) override { d.sleep_ms(ms); }
};
struct LinkRef : ByteLink {
    FakeRom &r;
    explicit LinkRef(FakeRom &x) : r(x) {}
    void write(const std::uint8_t *p, std::size_t n) override { r.write(p, n); }
    std::size_t read(std::uint8_t *p, std::size_t n, int t) override { return r.read(p, n, t); }
    void flush_input() override { r.flush_input(); }
};

struct LinesRef : fringe::gpio::Lines {
    fringe::gpio::FakeLines &l;
    explicit LinesRef(fringe::gpio::FakeLines &x) : l(x) {}
    bool has(Line x) const override { return l.has(x); }
    bool read(Line x) override { return l.read(x); }
    void write(Line x, bool a) override { l.write(x, a); }
    bool wait_edge(Line x, int t, fringe::gpio::Edge &e) override { return l.wait_edge(x, t, e); }
};

struct World {
    FakeDfuse dfu;
    FakeRom rom;
    bool controller_present = true;
    bool dfu_present = false; // appears after REBOOT_BOOT
    std::vector<std::string> requests;
    int dfu_opens = 0, serial_opens = 0;
    fringe::gpio::FakeLines fake_lines{std::vector<Line>{Line::Boot0, Line::Nrst}};
    fringe::gpio::FakeLines *lines = nullptr;

    FlashBackends backends() {
        FlashBackends b;
        b.request_bootloader = [this](const std::string &uri) {
            requests.push_back(uri);
            if (!controller_present)
                throw fringe::Error(uri + ": no controller found");
            dfu_present = true;
        };
        b.open_dfu = [this](int) -> std::unique_ptr<DfuTransport> {
            dfu_opens++;
            if (!dfu_present)
                throw fringe::Error("no STM32 DFU device (0483:df11) found");
            return std::make_unique<DfuRef>(dfu);
        };
        b.open_serial = [this](const std::string &, int) -> std::unique_ptr<ByteLink> {
            serial_opens++;
            return std::make_unique<LinkRef>(rom);
        };
        b.open_lines = [this](const std::string &) -> std::unique_ptr<fringe::gpio::Lines> {
            lines = &fake_lines;
            return std::make_unique<LinesRef>(fake_lines);
        };
        return b;
    }
};

static std::string run(World &w, const FlashOptions &o) {
    try {
        flash_controller(o, w.backends());
    } catch (const fringe::Error &e) {
        return e.what();
    }
    return "";
}

static void test_usb_update(void **) {
    std::vector<std::uint8_t> img = make_image(50000);
    World w;
    FlashOptions o;
    o.image = write_file(img);
    assert_string_equal(run(w, o).c_str(), "");
    assert_int_equal(w.requests.size(), 1);
    assert_string_equal(w.requests[0].c_str(), "usb://");
    assert_memory_equal(w.dfu.flash.data(), img.data(), img.size());
    assert_true(w.dfu.manifested);
    std::remove(o.image.c_str());
}

static void test_corrupted_file_touches_nothing(void **) {
    std::vector<std::uint8_t> img = make_image(50000);
    img[40000] ^= 0xFF;
    World w;
    FlashOptions o;
    o.image = write_file(img);
    std::string e = run(w, o);
    assert_true(e.find("CRC mismatch") != std::string::npos);
    assert_true(w.requests.empty());
    assert_int_equal(w.dfu_opens, 0);
    assert_int_equal(w.serial_opens, 0);
    std::remove(o.image.c_str());
}

static void test_no_controller_no_dfu(void **) {
    World w;
    w.controller_present = false;
    FlashOptions o;
    o.image = write_file(make_image(3000));
    std::string e = run(w, o);
    assert_true(e.find("cannot ask the controller for its bootloader") != std::string::npos);
    assert_true(w.dfu.erased.empty());
    std::remove(o.image.c_str());
}

static void test_already_in_dfu(void **) {
    World w;
    w.controller_present = false;
    w.dfu_present = true;
    FlashOptions o;
    o.image = write_file(make_image(3000));
    assert_string_equal(run(w, o).c_str(), "");
    assert_true(w.dfu.manifested);
    std::remove(o.image.c_str());
}

static void test_dfu_vanishes(void **) {
    World w;
    w.dfu.vanish_after_blocks = 3;
    FlashOptions o;
    o.image = write_file(make_image(30000));
    std::string e = run(w, o);
    assert_true(e.find("gone") != std::string::npos);
    std::remove(o.image.c_str());
}

static void test_uart_update_with_reset_lines(void **) {
    std::vector<std::uint8_t> img = make_image(20000);
    World w;
    FlashOptions o;
    o.image = write_file(img);
    o.uart = "/dev/ttyFAKE";
    o.gpio = "boot0=gpiochip0:16,nrst=!gpiochip0:17";
    assert_string_equal(run(w, o).c_str(), "");
    assert_memory_equal(w.rom.flash.data(), img.data(), img.size());
    assert_false(w.rom.jumped); // restarted through NRST with BOOT0 low, not GO
    assert_non_null(w.lines);
    bool boot0_high = false, boot0_low_after = false, nrst_pulsed = false;
    for (auto &wr : w.lines->writes) {
        if (wr.first == Line::Boot0 && wr.second)
            boot0_high = true;
        if (wr.first == Line::Boot0 && !wr.second && boot0_high)
            boot0_low_after = true;
        if (wr.first == Line::Nrst && wr.second)
            nrst_pulsed = true;
    }
    assert_true(boot0_high && boot0_low_after && nrst_pulsed);
    assert_false(w.lines->writes.back().first == Line::Boot0 && w.lines->writes.back().second);
    assert_true(w.requests.empty());
    std::remove(o.image.c_str());
}

static void test_uart_wrong_chip(void **) {
    World w;
    w.rom.pid = 0x0419; // STM32F42x
    FlashOptions o;
    o.image = write_file(make_image(20000));
    o.uart = "/dev/ttyFAKE";
    std::string e = run(w, o);
    assert_true(e.find("wrong chip") != std::string::npos);
    assert_int_equal(w.rom.erases, 0);
    std::remove(o.image.c_str());
}

static void test_check_only(void **) {
    World w;
    FlashOptions o;
    o.image = write_file(make_image(3000));
    o.check_only = true;
    assert_string_equal(run(w, o).c_str(), "");
    assert_true(w.requests.empty());
    assert_int_equal(w.dfu_opens + w.serial_opens, 0);
    std::remove(o.image.c_str());
}

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_usb_update),
        cmocka_unit_test(test_corrupted_file_touches_nothing),
        cmocka_unit_test(test_no_controller_no_dfu),
        cmocka_unit_test(test_already_in_dfu),
        cmocka_unit_test(test_dfu_vanishes),
        cmocka_unit_test(test_uart_update_with_reset_lines),
        cmocka_unit_test(test_uart_wrong_chip),
        cmocka_unit_test(test_check_only),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
