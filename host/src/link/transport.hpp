// Byte-stream links to the trigger controller: the USB bulk pipe of its vendor interface
// (libusb-1.0), a serial port (termios, raw 8N1) or a UNIX stream socket (the sim and QEMU
// builds). A Transport only moves bytes; framing and messages are the Client's job.
//
// URIs:
//   usb://                    the first controller (default VID:PID 1209:F51F)
//   usb://VID:PID             hex ids, e.g. usb://1209:f51f
//   usb://VID:PID/SERIAL      the one with this serial number (its MCU uid)
//   serial:/dev/ttyACM0       raw 8N1 at 115200 baud
//   serial:/dev/ttyUSB0@921600
//   unix:/run/fringe/trigger.sock
#pragma once

#include "core/error.hpp"

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace fringe::link {

// The link went away (cable unplugged, peer closed the socket, device reset). A Client that
// sees it stops; the owner reconnects with open_transport().
struct LinkLost : Error {
    explicit LinkLost(const std::string &what) : Error(what) {}
};

struct LinkUri {
    enum class Kind { Usb, Serial, Unix } kind = Kind::Unix;
    std::string path;                         // serial device or socket path
    int baud = 115200;                        // serial
    std::uint16_t vid = 0x1209, pid = 0xF51F; // usb
    std::string serial_number;                // usb: empty = any
    std::string text;                         // the URI as given
};

// Parses a link URI; throws fringe::Error saying what is wrong with it.
LinkUri parse_uri(const std::string &uri);

class Transport {
  public:
    virtual ~Transport() = default;
    // Writes every byte within timeout_ms or throws (LinkLost when the peer is gone, Error on a
    // timeout).
    virtual void write_all(const std::uint8_t *data, std::size_t len, int timeout_ms) = 0;
    // Reads what is available within timeout_ms: 0 on timeout; throws LinkLost when the peer
    // is gone.
    virtual std::size_t read_some(std::uint8_t *buf, std::size_t cap, int timeout_ms) = 0;
    // Human-readable name of the link ("unix:/tmp/t.sock").
    virtual std::string name() const = 0;
};

// Opens the link a URI names. Throws fringe::Error naming the URI and what failed (no such
// device, permission, no controller with that serial number, ...).
std::unique_ptr<Transport> open_transport(const std::string &uri);

// A transport over a connected stream file descriptor (socket, tty, pipe); takes ownership.
std::unique_ptr<Transport> fd_transport(int fd, std::string name);

// Serial port setup: raw 8N1, no flow control, the given baud rate. Throws fringe::Error for a
// baud rate termios does not know.
void configure_serial(int fd, int baud, const std::string &where);

// USB: the controllers present (their URIs with serial numbers), for `fringe devices`.
struct UsbDeviceInfo {
    std::string uri;
    std::string product;
    std::string serial_number;
    int bus = 0, address = 0;
};
std::vector<UsbDeviceInfo> list_usb_controllers(std::uint16_t vid = 0x1209,
                                                std::uint16_t pid = 0xF51F);
// Waits up to timeout_ms for a controller matching `uri` to be present (libusb hotplug where the
// platform has it, polling otherwise). Returns true when one is there.
bool wait_for_usb(const LinkUri &uri, int timeout_ms);

} // namespace fringe::link
