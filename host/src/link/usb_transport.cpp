// USB link: the bulk IN/OUT pair of the controller's vendor-specific interface, via libusb-1.0.
// Hotplug: wait_for_usb() uses libusb's hotplug callbacks where the platform supports them and
// polls the device list otherwise; a transfer failing with NO_DEVICE/IO/PIPE is a LinkLost.
#include "link/transport.hpp"

#include <libusb.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <thread>
#include <vector>

namespace fringe::link {

namespace {

std::string usb_err(int rc) {
    return libusb_error_name(rc);
}

struct UsbContext {
    libusb_context *ctx = nullptr;
    UsbContext() {
        int rc = libusb_init(&ctx);
        if (rc != 0)
            throw Error(std::string("usb: libusb_init failed: ") + usb_err(rc));
    }
    ~UsbContext() {
        if (ctx)
            libusb_exit(ctx);
    }
};

std::string string_descriptor(libusb_device_handle *h, std::uint8_t index) {
    if (!index)
        return "";
    unsigned char buf[256];
    int n = libusb_get_string_descriptor_ascii(h, index, buf, sizeof buf);
    return n > 0 ? std::string(reinterpret_cast<char *>(buf), static_cast<size_t>(n)) : "";
}

// The vendor interface (class 0xFF) with one bulk IN and one bulk OUT endpoint.
bool find_bulk_interface(libusb_device *dev, int &iface, std::uint8_t &ep_in,
                         std::uint8_t &ep_out) {
    libusb_config_descriptor *cfg = nullptr;
    if (libusb_get_active_config_descriptor(dev, &cfg) != 0 &&
        libusb_get_config_descriptor(dev, 0, &cfg) != 0)
        return false;
    bool found = false;
    for (int i = 0; i < cfg->bNumInterfaces && !found; i++) {
        const libusb_interface &itf = cfg->interface[i];
        for (int a = 0; a < itf.num_altsetting && !found; a++) {
            const libusb_interface_descriptor &d = itf.altsetting[a];
            if (d.bInterfaceClass != LIBUSB_CLASS_VENDOR_SPEC)
                continue;
            std::uint8_t in = 0, out = 0;
            for (int e = 0; e < d.bNumEndpoints; e++) {
                const libusb_endpoint_descriptor &ep = d.endpoint[e];
                if ((ep.bmAttributes & 3) != LIBUSB_TRANSFER_TYPE_BULK)
                    continue;
                if (ep.bEndpointAddress & LIBUSB_ENDPOINT_IN)
                    in = ep.bEndpointAddress;
                else
                    out = ep.bEndpointAddress;
            }
            if (in && out) {
                iface = d.bInterfaceNumber;
                ep_in = in;
                ep_out = out;
                found = true;
            }
        }
    }
    libusb_free_config_descriptor(cfg);
    return found;
}

class UsbTransport : public Transport {
  public:
    explicit UsbTransport(const LinkUri &u) : name_(u.text) {
        libusb_device **list = nullptr;
        ssize_t n = libusb_get_device_list(ctx_.ctx, &list);
        if (n < 0)
            throw Error(name_ + ": cannot list USB devices: " + usb_err(static_cast<int>(n)));
        std::string seen;
        int last_rc = 0;
        for (ssize_t i = 0; i < n && !handle_; i++) {
            libusb_device_descriptor dd{};
            if (libusb_get_device_descriptor(list[i], &dd) != 0 || dd.idVendor != u.vid ||
                dd.idProduct != u.pid)
                continue;
            libusb_device_handle *h = nullptr;
            int rc = libusb_open(list[i], &h);
            if (rc != 0) {
                last_rc = rc;
                continue;
            }
            std::string serial = string_descriptor(h, dd.iSerialNumber);
            if (!u.serial_number.empty() && serial != u.serial_number) {
                seen += (seen.empty() ? "" : ", ") + serial;
                libusb_close(h);
                continue;
            }
            if (!find_bulk_interface(list[i], iface_, ep_in_, ep_out_)) {
                libusb_close(h);
                libusb_free_device_list(list, 1);
                throw Error(name_ + ": the device has no vendor interface with bulk IN/OUT");
            }
            libusb_set_auto_detach_kernel_driver(h, 1);
            rc = libusb_claim_interface(h, iface_);
            if (rc != 0) {
                libusb_close(h);
                libusb_free_device_list(list, 1);
                throw Error(name_ + ": cannot claim interface " + std::to_string(iface_) + ": " +
                            usb_err(rc) +
                            (rc == LIBUSB_ERROR_BUSY ? " (in use by another program)" : ""));
            }
            handle_ = h;
        }
        libusb_free_device_list(list, 1);
        if (!handle_) {
            if (last_rc == LIBUSB_ERROR_ACCESS)
                throw Error(name_ + ": permission denied opening the controller (install the "
                                    "udev rule or run as a member of the plugdev group)");
            if (!seen.empty())
                throw Error(name_ + ": no controller with serial " + u.serial_number +
                            " (present: " + seen + ")");
            throw Error(name_ + ": no controller found");
        }
    }
    ~UsbTransport() override {
        if (handle_) {
            libusb_release_interface(handle_, iface_);
            libusb_close(handle_);
        }
    }
    void write_all(const std::uint8_t *data, std::size_t len, int timeout_ms) override {
        std::size_t done = 0;
        while (done < len) {
            int sent = 0;
            int rc = libusb_bulk_transfer(handle_, ep_out_, const_cast<std::uint8_t *>(data + done),
                                          static_cast<int>(len - done), &sent,
                                          static_cast<unsigned>(timeout_ms));
            done += static_cast<std::size_t>(sent);
            if (rc == LIBUSB_ERROR_TIMEOUT && done < len)
                throw Error(name_ + ": bulk OUT timed out after " + std::to_string(timeout_ms) +
                            " ms");
            if (rc != 0 && rc != LIBUSB_ERROR_TIMEOUT)
                lost(rc);
        }
    }
    std::size_t read_some(std::uint8_t *buf, std::size_t cap, int timeout_ms) override {
        if (pending_pos_ < pending_.size()) {
            std::size_t n = std::min(cap, pending_.size() - pending_pos_);
            std::memcpy(buf, pending_.data() + pending_pos_, n);
            pending_pos_ += n;
            return n;
        }
        // Read whole packets into a buffer of many max-size packets (no overflow babble).
        pending_.resize(4096);
        int got = 0;
        int rc = libusb_bulk_transfer(handle_, ep_in_, pending_.data(),
                                      static_cast<int>(pending_.size()), &got,
                                      static_cast<unsigned>(timeout_ms > 0 ? timeout_ms : 1));
        if (rc != 0 && rc != LIBUSB_ERROR_TIMEOUT)
            lost(rc);
        pending_.resize(static_cast<std::size_t>(got));
        pending_pos_ = 0;
        std::size_t n = std::min(cap, pending_.size());
        std::memcpy(buf, pending_.data(), n);
        pending_pos_ = n;
        return n;
    }
    std::string name() const override { return name_; }

  private:
    [[noreturn]] void lost(int rc) {
        if (rc == LIBUSB_ERROR_NO_DEVICE || rc == LIBUSB_ERROR_IO || rc == LIBUSB_ERROR_PIPE)
            throw LinkLost(name_ + ": controller gone (" + usb_err(rc) + ")");
        throw LinkLost(name_ + ": transfer failed: " + usb_err(rc));
    }
    UsbContext ctx_;
    std::string name_;
    libusb_device_handle *handle_ = nullptr;
    int iface_ = -1;
    std::uint8_t ep_in_ = 0, ep_out_ = 0;
    std::vector<std::uint8_t> pending_;
    std::size_t pending_pos_ = 0;
};

int hotplug_arrived(libusb_context *, libusb_device *, libusb_hotplug_event, void *user) {
    *static_cast<bool *>(user) = true;
    return 0; // stay registered: the arrival may be another controller
}

} // namespace

std::unique_ptr<Transport> open_usb_transport(const LinkUri &u) {
    return std::make_unique<UsbTransport>(u);
}

std::vector<UsbDeviceInfo> list_usb_controllers(std::uint16_t vid, std::uint16_t pid) {
    UsbContext c;
    std::vector<UsbDeviceInfo> out;
    libusb_device **list = nullptr;
    ssize_t n = libusb_get_device_list(c.ctx, &list);
    for (ssize_t i = 0; i < n; i++) {
        libusb_device_descriptor dd{};
        if (libusb_get_device_descriptor(list[i], &dd) != 0 || dd.idVendor != vid ||
            dd.idProduct != pid)
            continue;
        UsbDeviceInfo info;
        info.bus = libusb_get_bus_number(list[i]);
        info.address = libusb_get_device_address(list[i]);
        char ids[16];
        std::snprintf(ids, sizeof ids, "%04x:%04x", vid, pid);
        libusb_device_handle *h = nullptr;
        if (libusb_open(list[i], &h) == 0) {
            info.product = string_descriptor(h, dd.iProduct);
            info.serial_number = string_descriptor(h, dd.iSerialNumber);
            libusb_close(h);
        } else {
            info.product = "(no access)";
        }
        info.uri = std::string("usb://") + ids +
                   (info.serial_number.empty() ? "" : "/" + info.serial_number);
        out.push_back(info);
    }
    if (n >= 0)
        libusb_free_device_list(list, 1);
    return out;
}

bool wait_for_usb(const LinkUri &u, int timeout_ms) {
    auto present = [&] {
        for (const auto &d : list_usb_controllers(u.vid, u.pid))
            if (u.serial_number.empty() || d.serial_number == u.serial_number)
                return true;
        return false;
    };
    if (present())
        return true;
    auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    UsbContext c;
    if (libusb_has_capability(LIBUSB_CAP_HAS_HOTPLUG)) {
        bool arrived = false;
        libusb_hotplug_callback_handle cb;
        if (libusb_hotplug_register_callback(
                c.ctx, LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED, LIBUSB_HOTPLUG_NO_FLAGS, u.vid, u.pid,
                LIBUSB_HOTPLUG_MATCH_ANY, hotplug_arrived, &arrived, &cb) == 0) {
            bool ok = false;
            while (!ok && std::chrono::steady_clock::now() < deadline) {
                timeval tv{0, 100000};
                libusb_handle_events_timeout_completed(c.ctx, &tv, nullptr);
                if (arrived)
                    ok = present();
                arrived = false;
            }
            libusb_hotplug_deregister_callback(c.ctx, cb);
            return ok || present();
        }
    }
    while (std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
        if (present())
            return true;
    }
    return false;
}

} // namespace fringe::link
