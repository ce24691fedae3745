// STM32 ROM bootloader over USB (DfuSe: DFU 1.1a with ST's extensions, ST AN3156): the
// transport interface (DFU class requests on interface 0), the programmer (erase the needed
// sectors, download, read back and verify, leave), and the libusb transport.
#pragma once

#include "flash/image.hpp"

#include <cstdint>
#include <memory>
#include <string>

namespace fringe::flash {

// The device disappeared (unplugged, reset) in the middle of an operation.
struct DeviceGone : Error {
    explicit DeviceGone(const std::string &what) : Error(what) {}
};

enum : std::uint8_t {
    DFU_DNLOAD = 1,
    DFU_UPLOAD = 2,
    DFU_GETSTATUS = 3,
    DFU_CLRSTATUS = 4,
    DFU_GETSTATE = 5,
    DFU_ABORT = 6,
};
enum : std::uint8_t {
    DFU_STATE_IDLE = 2,
    DFU_STATE_DNLOAD_SYNC = 3,
    DFU_STATE_DNBUSY = 4,
    DFU_STATE_DNLOAD_IDLE = 5,
    DFU_STATE_MANIFEST_SYNC = 6,
    DFU_STATE_MANIFEST = 7,
    DFU_STATE_MANIFEST_WAIT_RESET = 8,
    DFU_STATE_UPLOAD_IDLE = 9,
    DFU_STATE_ERROR = 10,
};
enum : std::uint8_t { DFUSE_CMD_SET_ADDRESS = 0x21, DFUSE_CMD_ERASE = 0x41 };
constexpr std::uint16_t STM32_DFU_VID = 0x0483, STM32_DFU_PID = 0xDF11;

// DFU class requests to interface 0 of a DfuSe device.
class DfuTransport {
  public:
    virtual ~DfuTransport() = default;
    // Host-to-device request with `len` bytes of data. Throws DeviceGone or Error (stall...).
    virtual void control_out(std::uint8_t request, std::uint16_t value, const std::uint8_t *data,
                             std::uint16_t len) = 0;
    // Device-to-host request; returns the bytes received. Throws DeviceGone or Error.
    virtual std::size_t control_in(std::uint8_t request, std::uint16_t value, std::uint8_t *buf,
                                   std::uint16_t len) = 0;
    // The memory description of alternate setting 0 (its interface string), e.g.
    // "@Internal Flash  /0x08000000/04*016Kg,01*064Kg,07*128Kg".
    virtual std::string memory_layout() = 0;
    // Waits (the poll timeout the device asked for); a fake returns at once.
    virtual void sleep_ms(unsigned ms) = 0;
};

struct DfuStatus {
    std::uint8_t status = 0, state = 0;
    unsigned poll_ms = 0;
};

// Parses a DfuSe memory layout string into a FlashLayout (base and sector sizes); throws
// Error when it is not one.
FlashLayout parse_dfuse_layout(const std::string &text);

class DfuseProgrammer {
  public:
    DfuseProgrammer(DfuTransport &t, Progress progress = nullptr, void *ctx = nullptr)
        : t_(t), progress_(progress), ctx_(ctx) {}
    // Checks the chip (its memory layout must be the STM32F405/407 one), erases the sectors
    // the image needs, writes it, reads it back and compares, then leaves DFU (the device
    // resets into the new firmware). Throws Error / DeviceGone; returns only after the
    // read-back matched.
    void program(const FirmwareImage &img, bool leave = true);

    DfuStatus get_status();
    static std::string status_text(std::uint8_t status);

  private:
    void to_idle();
    void command(std::uint8_t cmd, std::uint32_t addr, const char *what);
    void wait_idle(const char *what, std::uint8_t want_state);
    DfuTransport &t_;
    Progress progress_;
    void *ctx_;
};

// libusb: the first 0483:DF11 device (waiting up to wait_ms for it to appear).
// Throws Error "no STM32 DFU device (0483:df11) found ..." when none comes.
std::unique_ptr<DfuTransport> open_usb_dfu(int wait_ms);

} // namespace fringe::flash
