// libusb-1.0 transport for the STM32 ROM's DfuSe interface (dfuse.hpp).
#include "flash/dfuse.hpp"

#include <libusb-1.0/libusb.h>

#include <chrono>
#include <thread>

namespace fringe::flash {

namespace {

constexpr unsigned TIMEOUT_MS = 5000;

class UsbDfu : public DfuTransport {
  public:
    UsbDfu(libusb_context *ctx, libusb_device_handle *h, std::string layout)
        : ctx_(ctx), h_(h), layout_(std::move(layout)) {}
    ~UsbDfu() override {
        libusb_release_interface(h_, 0);
        libusb_close(h_);
        libusb_exit(ctx_);
    }
    void control_out(std::uint8_t req, std::uint16_t value, const std::uint8_t *data,
                     std::uint16_t len) override {
        int r = libusb_control_transfer(h_, 0x21, req, value, 0, const_cast<std::uint8_t *>(data),
                                        len, TIMEOUT_MS);
        check(r, req);
    }
    std::size_t control_in(std::uint8_t req, std::uint16_t value, std::uint8_t *buf,
                           std::uint16_t len) override {
        int r = libusb_control_transfer(h_, 0xA1, req, value, 0, buf, len, TIMEOUT_MS);
        check(r, req);
        return (std::size_t)r;
    }
    std::string memory_layout() override { return layout_; }
    void sleep_ms(unsigned ms) override {
        std::this_thread::sleep_for(std::chrono::milliseconds(ms));
    }

  private:
    static void check(int r, std::uint8_t req) {
        if (r >= 0)
            return;
        std::string what = "DFU request " + std::to_string(req) + ": " + libusb_strerror(r);
        if (r == LIBUSB_ERROR_NO_DEVICE || r == LIBUSB_ERROR_IO)
            throw DeviceGone("the DFU device went away (" + what + ")");
        throw Error(what);
    }
    libusb_context *ctx_;
    libusb_device_handle *h_;
    std::string layout_;
};

} // namespace

std::unique_ptr<DfuTransport> open_usb_dfu(int wait_ms) {
    libusb_context *ctx = nullptr;
    if (libusb_init(&ctx) != 0)
        throw Error("libusb initialisation failed");
    auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(wait_ms);
    libusb_device_handle *h = nullptr;
    for (;;) {
        h = libusb_open_device_with_vid_pid(ctx, STM32_DFU_VID, STM32_DFU_PID);
        if (h || std::chrono::steady_clock::now() >= deadline)
            break;
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    if (!h) {
        libusb_exit(ctx);
        throw Error("no STM32 DFU device (0483:df11) found within " + std::to_string(wait_ms) +
                    " ms (is the board on USB, and may this user open it?)");
    }
    int r = libusb_claim_interface(h, 0);
    if (r == 0)
        r = libusb_set_interface_alt_setting(h, 0, 0);
    if (r != 0) {
        libusb_close(h);
        libusb_exit(ctx);
        throw Error(std::string("cannot claim the DFU interface: ") + libusb_strerror(r));
    }
    // The memory layout is the string of interface 0, alternate setting 0.
    std::string layout;
    libusb_config_descriptor *cfg = nullptr;
    if (libusb_get_active_config_descriptor(libusb_get_device(h), &cfg) == 0 && cfg &&
        cfg->bNumInterfaces > 0 && cfg->interface[0].num_altsetting > 0) {
        unsigned char s[256];
        int n = libusb_get_string_descriptor_ascii(h, cfg->interface[0].altsetting[0].iInterface, s,
                                                   sizeof s);
        if (n > 0)
            layout.assign((const char *)s, (std::size_t)n);
    }
    if (cfg)
        libusb_free_config_descriptor(cfg);
    return std::make_unique<UsbDfu>(ctx, h, layout);
}

} // namespace fringe::flash
