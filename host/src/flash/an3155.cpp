// AN3155 UART bootloader protocol (an3155.hpp) and its serial-port link.
#include "flash/an3155.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

namespace fringe::flash {

static std::string hex32(std::uint32_t v) {
    char b[16];
    std::snprintf(b, sizeof b, "0x%08x", (unsigned)v);
    return b;
}

std::uint8_t UartBootloader::read_byte(const char *what, int timeout_ms) {
    std::uint8_t b = 0;
    if (l_.read(&b, 1, timeout_ms < 0 ? to_ : timeout_ms) != 1)
        throw Error(std::string("UART bootloader: no answer to ") + what +
                    " (board not in its bootloader, or wrong port/baud rate)");
    return b;
}

void UartBootloader::expect_ack(const char *what, int timeout_ms) {
    std::uint8_t b = read_byte(what, timeout_ms);
    if (b == AN3155_NACK)
        throw Error(std::string("UART bootloader refused ") + what + " (NACK)");
    if (b != AN3155_ACK) {
        char msg[120];
        std::snprintf(msg, sizeof msg, "UART bootloader: unexpected byte 0x%02x after %s", b, what);
        throw Error(msg);
    }
}

void UartBootloader::send_cmd(std::uint8_t cmd, const char *what) {
    std::uint8_t b[2] = {cmd, (std::uint8_t)(cmd ^ 0xFFu)};
    l_.write(b, 2);
    expect_ack(what);
}

void UartBootloader::send_address(std::uint32_t addr, const char *what) {
    std::uint8_t b[5] = {(std::uint8_t)(addr >> 24), (std::uint8_t)(addr >> 16),
                         (std::uint8_t)(addr >> 8), (std::uint8_t)addr, 0};
    b[4] = b[0] ^ b[1] ^ b[2] ^ b[3];
    l_.write(b, 5);
    expect_ack(what);
}

void UartBootloader::sync(int attempts) {
    for (int k = 0; k < attempts; k++) {
        l_.flush_input();
        std::uint8_t s = AN3155_SYNC;
        l_.write(&s, 1);
        std::uint8_t b = 0;
        if (l_.read(&b, 1, to_) == 1 && (b == AN3155_ACK || b == AN3155_NACK))
            return; // NACK: already synchronised (the 0x7F was taken as a bad command)
    }
    throw Error("UART bootloader: no answer to the 0x7F sync byte after " +
                std::to_string(attempts) + " tries (is BOOT0 high and the board reset?)");
}

std::vector<std::uint8_t> UartBootloader::get(std::uint8_t *version) {
    send_cmd(AN3155_GET, "GET");
    std::uint8_t n = read_byte("GET");
    std::uint8_t v = read_byte("GET");
    if (version)
        *version = v;
    std::vector<std::uint8_t> cmds;
    for (unsigned k = 0; k < n; k++)
        cmds.push_back(read_byte("GET"));
    expect_ack("GET");
    return cmds;
}

std::uint16_t UartBootloader::get_id() {
    send_cmd(AN3155_GET_ID, "GET ID");
    std::uint8_t n = read_byte("GET ID");
    if (n != 1)
        throw Error("UART bootloader: GET ID returned " + std::to_string(n + 1) +
                    " bytes instead of 2");
    std::uint16_t pid = (std::uint16_t)(read_byte("GET ID") << 8);
    pid = (std::uint16_t)(pid | read_byte("GET ID"));
    expect_ack("GET ID");
    return pid;
}

void UartBootloader::read_memory(std::uint32_t addr, std::uint8_t *out, std::size_t n) {
    if (n == 0 || n > 256)
        throw Error("READ MEMORY of " + std::to_string(n) + " bytes (1..256)");
    send_cmd(AN3155_READ, "READ MEMORY (read protection active?)");
    send_address(addr, "the READ MEMORY address");
    std::uint8_t b[2] = {(std::uint8_t)(n - 1), (std::uint8_t)((n - 1) ^ 0xFFu)};
    l_.write(b, 2);
    expect_ack("the READ MEMORY length");
    std::size_t got = 0;
    while (got < n) {
        std::size_t r = l_.read(out + got, n - got, to_);
        if (r == 0)
            throw Error("UART bootloader: READ MEMORY at " + hex32(addr) + " stopped after " +
                        std::to_string(got) + " of " + std::to_string(n) + " bytes");
        got += r;
    }
}

void UartBootloader::write_memory(std::uint32_t addr, const std::uint8_t *data, std::size_t n) {
    if (n == 0 || n > 256 || n % 4 != 0)
        throw Error("WRITE MEMORY of " + std::to_string(n) + " bytes (multiple of 4, <= 256)");
    send_cmd(AN3155_WRITE, "WRITE MEMORY");
    send_address(addr, "the WRITE MEMORY address");
    std::vector<std::uint8_t> b(n + 2);
    b[0] = (std::uint8_t)(n - 1);
    std::uint8_t cs = b[0];
    for (std::size_t k = 0; k < n; k++) {
        b[1 + k] = data[k];
        cs ^= data[k];
    }
    b[n + 1] = cs;
    l_.write(b.data(), b.size());
    expect_ack(("WRITE MEMORY data at " + hex32(addr)).c_str());
}

void UartBootloader::extended_erase(const std::vector<unsigned> &sectors, int timeout_ms) {
    if (sectors.empty() || sectors.size() > 0xFFF0u)
        throw Error("EXTENDED ERASE of " + std::to_string(sectors.size()) + " sectors");
    send_cmd(AN3155_EXT_ERASE, "EXTENDED ERASE");
    std::vector<std::uint8_t> b;
    std::uint16_t n = (std::uint16_t)(sectors.size() - 1);
    b.push_back((std::uint8_t)(n >> 8));
    b.push_back((std::uint8_t)n);
    for (unsigned s : sectors) {
        b.push_back((std::uint8_t)(s >> 8));
        b.push_back((std::uint8_t)s);
    }
    std::uint8_t cs = 0;
    for (std::uint8_t x : b)
        cs ^= x;
    b.push_back(cs);
    l_.write(b.data(), b.size());
    expect_ack("EXTENDED ERASE", timeout_ms);
}

void UartBootloader::go(std::uint32_t addr) {
    send_cmd(AN3155_GO, "GO");
    send_address(addr, "the GO address");
}

void program_uart(ByteLink &link, const FirmwareImage &img, Progress progress, void *ctx, bool go) {
    FlashLayout layout;
    check_image(img, FW_IMAGE_TARGET_STM32F4, layout);
    UartBootloader bl(link);
    bl.sync();
    std::vector<std::uint8_t> cmds = bl.get();
    for (std::uint8_t need : {AN3155_READ, AN3155_WRITE, AN3155_EXT_ERASE, AN3155_GET_ID}) {
        bool have = false;
        for (std::uint8_t c : cmds)
            have = have || c == need;
        if (!have) {
            char msg[120];
            std::snprintf(msg, sizeof msg,
                          "UART bootloader does not offer command 0x%02x (not an STM32F4 ROM?)",
                          need);
            throw Error(msg);
        }
    }
    std::uint16_t pid = bl.get_id();
    if (pid != STM32F405_407_PID) {
        char msg[120];
        std::snprintf(msg, sizeof msg,
                      "wrong chip: product id 0x%03x, expected 0x%03x (STM32F405/407)", pid,
                      STM32F405_407_PID);
        throw Error(msg);
    }
    const std::uint32_t len = (std::uint32_t)img.bytes.size();
    std::vector<unsigned> sectors = layout.sectors_for(len);
    if (progress)
        progress(ctx, "erase", 0, sectors.size());
    bl.extended_erase(sectors, 30000); // up to 2 s per 128 KiB sector
    if (progress)
        progress(ctx, "erase", sectors.size(), sectors.size());

    std::vector<std::uint8_t> padded = img.bytes;
    padded.resize((padded.size() + 3u) & ~std::size_t(3), 0xFF);
    for (std::size_t off = 0; off < padded.size(); off += 256) {
        if (progress)
            progress(ctx, "write", off, padded.size());
        std::size_t n = std::min<std::size_t>(256, padded.size() - off);
        bl.write_memory(layout.base + (std::uint32_t)off, padded.data() + off, n);
    }
    if (progress)
        progress(ctx, "write", padded.size(), padded.size());
    std::uint8_t back[256];
    for (std::size_t off = 0; off < len; off += 256) {
        if (progress)
            progress(ctx, "verify", off, len);
        std::size_t n = std::min<std::size_t>(256, len - off);
        bl.read_memory(layout.base + (std::uint32_t)off, back, n);
        for (std::size_t k = 0; k < n; k++) {
            if (back[k] != img.bytes[off + k]) {
                char msg[160];
                std::snprintf(msg, sizeof msg,
                              "verify mismatch at 0x%08x: flash holds 0x%02x, image has 0x%02x",
                              (unsigned)(layout.base + off + k), back[k], img.bytes[off + k]);
                throw Error(msg);
            }
        }
    }
    if (progress)
        progress(ctx, "verify", len, len);
    if (go)
        bl.go(layout.base);
}

namespace {

class SerialLink : public ByteLink {
  public:
    SerialLink(int fd, std::string name) : fd_(fd), name_(std::move(name)) {}
    ~SerialLink() override { ::close(fd_); }
    void write(const std::uint8_t *data, std::size_t len) override {
        std::size_t off = 0;
        while (off < len) {
            ssize_t w = ::write(fd_, data + off, len - off);
            if (w < 0 && errno == EINTR)
                continue;
            if (w < 0)
                throw Error(name_ + ": write failed: " + std::strerror(errno));
            off += (std::size_t)w;
        }
        tcdrain(fd_);
    }
    std::size_t read(std::uint8_t *buf, std::size_t cap, int timeout_ms) override {
        struct pollfd p = {fd_, POLLIN, 0};
        int r = poll(&p, 1, timeout_ms);
        if (r < 0 && errno != EINTR)
            throw Error(name_ + ": poll failed: " + std::strerror(errno));
        if (r <= 0)
            return 0;
        if (p.revents & (POLLERR | POLLHUP | POLLNVAL))
            throw Error(name_ + ": the serial port went away");
        ssize_t n = ::read(fd_, buf, cap);
        if (n < 0 && errno != EAGAIN && errno != EINTR)
            throw Error(name_ + ": read failed: " + std::strerror(errno));
        return n < 0 ? 0 : (std::size_t)n;
    }
    void flush_input() override { tcflush(fd_, TCIFLUSH); }

  private:
    int fd_;
    std::string name_;
};

speed_t baud_constant(int baud) {
    switch (baud) {
        case 9600:
            return B9600;
        case 19200:
            return B19200;
        case 38400:
            return B38400;
        case 57600:
            return B57600;
        case 115200:
            return B115200;
        default:
            throw Error("UART bootloader: baud rate " + std::to_string(baud) +
                        " not supported (9600..115200)");
    }
}

} // namespace

std::unique_ptr<ByteLink> open_serial_bootloader(const std::string &device, int baud) {
    speed_t sp = baud_constant(baud);
    int fd = ::open(device.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0)
        throw Error(device + ": cannot open: " + std::strerror(errno));
    struct termios t;
    if (tcgetattr(fd, &t) != 0) {
        ::close(fd);
        throw Error(device + ": not a serial port: " + std::strerror(errno));
    }
    cfmakeraw(&t);
    t.c_cflag |= PARENB | CLOCAL | CREAD; // 8E1
    t.c_cflag &= ~(PARODD | CSTOPB | CRTSCTS);
    t.c_cc[VMIN] = 0;
    t.c_cc[VTIME] = 0;
    cfsetispeed(&t, sp);
    cfsetospeed(&t, sp);
    if (tcsetattr(fd, TCSANOW, &t) != 0) {
        ::close(fd);
        throw Error(device + ": cannot configure 8E1: " + std::strerror(errno));
    }
    return std::make_unique<SerialLink>(fd, device);
}

} // namespace fringe::flash
