// `fringe flash IMAGE`: update the trigger controller's firmware (host/src/flash/flasher.hpp).
#include "command.hpp"

#include "core/options.hpp"

#include "flash/flasher.hpp"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <unistd.h>

namespace {

void usage(FILE *out) {
    std::fprintf(
        out,
        "usage: fringe flash IMAGE [options]\n"
        "  IMAGE is build/firmware/stm32f4/fringe-trigger.bin (header and CRC checked)\n"
        "  --link URI       running controller to send REBOOT_BOOT (default usb://;\n"
        "                   'none' when the board is already in its bootloader)\n"
        "  --dfu-wait MS    wait for the DFU device (0483:df11), default 10000\n"
        "  --uart DEV       program over the ROM's USART bootloader (AN3155) instead\n"
        "  --baud N         UART bootloader baud rate, default 115200\n"
        "  --gpio SPEC      host lines for BOOT0/NRST, e.g. boot0=gpiochip0:16,nrst=!gpiochip0:17\n"
        "  --check          only check the image\n"
        "  --no-progress    no progress bar\n");
}

int parse_int(const char *opt, const char *v) {
    return static_cast<int>(fringe::options::integer(opt, v, 0, 100000000));
}

int run(int argc, char **argv) {
    fringe::flash::FlashOptions opt;
    opt.progress = isatty(2);
    for (int i = 1; i < argc; i++) {
        std::string a = argv[i];
        auto value = [&]() -> const char * {
            if (i + 1 >= argc)
                throw fringe::Error(a + " needs a value");
            return argv[++i];
        };
        if (a == "--help" || a == "-h") {
            usage(stdout);
            return 0;
        } else if (a == "--link") {
            opt.link = value();
        } else if (a == "--dfu-wait") {
            opt.dfu_wait_ms = parse_int("--dfu-wait", value());
        } else if (a == "--uart") {
            opt.uart = value();
        } else if (a == "--baud") {
            opt.uart_baud = parse_int("--baud", value());
        } else if (a == "--gpio") {
            opt.gpio = value();
        } else if (a == "--check") {
            opt.check_only = true;
        } else if (a == "--no-progress") {
            opt.progress = false;
        } else if (!a.empty() && a[0] == '-') {
            throw fringe::Error("unknown option " + a + " (fringe flash --help)");
        } else if (opt.image.empty()) {
            opt.image = a;
        } else {
            throw fringe::Error("more than one IMAGE given ('" + opt.image + "', '" + a + "')");
        }
    }
    if (opt.image.empty()) {
        usage(stderr);
        return 2;
    }
    fringe::flash::flash_controller(opt);
    return 0;
}

fringe::cli::Registration reg("flash", "update the trigger controller's firmware (USB DFU or UART)",
                              run);

} // namespace
