// `fringe flash`: updates the controller's firmware from the Pi-class host.
//   USB:  checks the image, asks the running firmware for REBOOT_BOOT (or drives BOOT0/NRST),
//         waits for the ROM's DFU device (0483:df11) and programs it with DfuSe.
//   UART: drives BOOT0/NRST through libgpiod lines and programs over the ROM's USART
//         bootloader (AN3155).
// Success is reported only after the read-back of the whole image matched.
#pragma once

#include "flash/an3155.hpp"
#include "flash/dfuse.hpp"
#include "flash/image.hpp"
#include "gpio/gpio.hpp"

#include <functional>
#include <memory>
#include <string>

namespace fringe::flash {

struct FlashOptions {
    std::string image;
    // Running firmware to ask for the bootloader ("usb://", "serial:/dev/ttyACM0", ...);
    // "none" when the board is already in its bootloader.
    std::string link = "usb://";
    std::string uart; // serial device of the ROM's USART bootloader: UART method
    int uart_baud = 115200;
    std::string gpio;        // "boot0=CHIP:N,nrst=!CHIP:M": BOOT0/NRST lines of the host
    int dfu_wait_ms = 10000; // how long to wait for the DFU device to appear
    bool progress = false;   // draw a progress bar on stderr
    bool check_only = false; // only check the image
};

// What the update talks to; the defaults are the real devices, tests pass simulations.
struct FlashBackends {
    // Asks the running firmware at `uri` to enter its ROM bootloader (REBOOT_BOOT).
    std::function<void(const std::string &uri)> request_bootloader;
    std::function<std::unique_ptr<DfuTransport>(int wait_ms)> open_dfu;
    std::function<std::unique_ptr<ByteLink>(const std::string &device, int baud)> open_serial;
    std::function<std::unique_ptr<gpio::Lines>(const std::string &spec)> open_lines;
};
FlashBackends default_backends();

// Runs the update; throws fringe::Error with one line saying what failed. Returns only after
// the whole image was read back and matched.
void flash_controller(const FlashOptions &opt, const FlashBackends &io = default_backends());

// The terminal progress bar (core/progress.hpp) labelled with the phase; ctx is ignored.
void progress_bar(void *ctx, const char *phase, std::size_t done, std::size_t total);

} // namespace fringe::flash
