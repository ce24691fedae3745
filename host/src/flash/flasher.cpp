// Firmware update orchestration (flasher.hpp).
#include "flash/flasher.hpp"

#include "core/progress.hpp"
#include "link/client.hpp"
#include "link/transport.hpp"

#include "fringe/proto.h"

#include <cstdio>
#include <cstring>

namespace fringe::flash {

void progress_bar(void *, const char *phase, std::size_t done, std::size_t total) {
    static ProgressBar bar(true);
    bar.show(phase, static_cast<long>(done), static_cast<long>(total));
}

namespace {

void request_bootloader(const std::string &uri) {
    std::unique_ptr<link::Transport> t = link::open_transport(uri);
    link::Client client(std::move(t));
    proto_info_t info = client.hello();
    std::fprintf(stderr, "controller: %s, firmware %u.%u.%u build %08x\n", info.board,
                 info.fw_major, info.fw_minor, info.fw_patch, (unsigned)info.build_id);
    if (!(info.capabilities & PROTO_CAP_BOOTLOADER))
        throw Error(uri + ": the controller reports no ROM bootloader (an emulated board?)");
    proto_reboot_t rb{PROTO_REBOOT_KEY};
    std::vector<std::uint8_t> p(PROTO_REBOOT_SIZE);
    std::size_t n = 0;
    proto_reboot_encode(&rb, p.data(), p.size(), &n);
    try {
        client.request(PROTO_MSG_REBOOT_BOOT, p);
    } catch (const link::LinkLost &) {
        // The board may reset before its answer gets out; the DFU device shows whether it did.
    }
}

} // namespace

FlashBackends default_backends() {
    FlashBackends b;
    b.request_bootloader = request_bootloader;
    b.open_dfu = open_usb_dfu;
    b.open_serial = open_serial_bootloader;
    b.open_lines = [](const std::string &spec) {
        return gpio::open_gpiod(gpio::parse_line_config(spec));
    };
    return b;
}

void flash_controller(const FlashOptions &opt, const FlashBackends &io) {
    // 1. The image, completely checked before anything touches the board.
    FirmwareImage img = load_image(opt.image);
    std::fprintf(stderr, "image: %s, %zu bytes, CRC-32C %08x, build '%s'\n", opt.image.c_str(),
                 img.bytes.size(), (unsigned)img.header.image_crc, img.header.build_id);
    if (opt.check_only)
        return;
    Progress prog = opt.progress ? progress_bar : nullptr;

    std::unique_ptr<gpio::Lines> lines;
    if (!opt.gpio.empty()) {
        lines = io.open_lines(opt.gpio);
        if (!lines->has(gpio::Line::Boot0) || !lines->has(gpio::Line::Nrst))
            throw Error("--gpio needs both boot0= and nrst= lines");
    }

    if (!opt.uart.empty()) {
        // 2a. UART: BOOT0 high + reset puts the ROM's USART bootloader in charge.
        if (lines)
            gpio::enter_bootloader(*lines);
        std::unique_ptr<ByteLink> link = io.open_serial(opt.uart, opt.uart_baud);
        program_uart(*link, img, prog, nullptr, !lines);
        if (lines)
            gpio::reset_controller(*lines); // BOOT0 low again: starts the new firmware
        std::fprintf(stderr, "flashed and verified %zu bytes over %s\n", img.bytes.size(),
                     opt.uart.c_str());
        return;
    }

    // 2b. USB: into the ROM (by request, or by the reset lines), then DfuSe.
    if (lines) {
        gpio::enter_bootloader(*lines);
    } else if (opt.link != "none") {
        try {
            io.request_bootloader(opt.link);
        } catch (const Error &e) {
            // Already in DFU mode is fine; anything else is the error to report.
            try {
                auto probe = io.open_dfu(0);
                std::fprintf(stderr, "controller not reachable (%s); a DFU device is present\n",
                             e.what());
            } catch (const Error &) {
                throw Error(std::string("cannot ask the controller for its bootloader: ") +
                            e.what());
            }
        }
    }
    std::unique_ptr<DfuTransport> dfu = io.open_dfu(opt.dfu_wait_ms);
    DfuseProgrammer programmer(*dfu, prog);
    programmer.program(img);
    if (lines)
        gpio::reset_controller(*lines);
    std::fprintf(stderr, "flashed and verified %zu bytes over USB DFU\n", img.bytes.size());
}

} // namespace fringe::flash
