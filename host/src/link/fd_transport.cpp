// File-descriptor transports: UNIX stream sockets and serial ports (termios raw 8N1).
#include "link/transport.hpp"

#include <cerrno>
#include <cstring>

#include <fcntl.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <termios.h>
#include <unistd.h>

namespace fringe::link {

namespace {

class FdTransport : public Transport {
  public:
    FdTransport(int fd, std::string name) : fd_(fd), name_(std::move(name)) {
        int fl = fcntl(fd_, F_GETFL);
        if (fl >= 0)
            fcntl(fd_, F_SETFL, fl | O_NONBLOCK);
    }
    ~FdTransport() override {
        if (fd_ >= 0)
            ::close(fd_);
    }
    void write_all(const std::uint8_t *data, std::size_t len, int timeout_ms) override {
        std::size_t done = 0;
        while (done < len) {
            ssize_t w = ::send(fd_, data + done, len - done, MSG_NOSIGNAL | MSG_DONTWAIT);
            if (w < 0 && errno == ENOTSOCK)
                w = ::write(fd_, data + done, len - done);
            if (w > 0) {
                done += static_cast<std::size_t>(w);
                continue;
            }
            if (w < 0 && errno == EINTR)
                continue;
            if (w < 0 && errno != EAGAIN && errno != EWOULDBLOCK)
                throw LinkLost(name_ + ": write failed: " + std::strerror(errno));
            pollfd p{fd_, POLLOUT, 0};
            int r = ::poll(&p, 1, timeout_ms);
            if (r == 0)
                throw Error(name_ + ": write timed out after " + std::to_string(timeout_ms) +
                            " ms");
            if (r > 0 && (p.revents & (POLLERR | POLLHUP | POLLNVAL)))
                throw LinkLost(name_ + ": peer closed the link");
        }
    }
    std::size_t read_some(std::uint8_t *buf, std::size_t cap, int timeout_ms) override {
        pollfd p{fd_, POLLIN, 0};
        int r = ::poll(&p, 1, timeout_ms);
        if (r < 0) {
            if (errno == EINTR)
                return 0;
            throw LinkLost(name_ + ": poll failed: " + std::strerror(errno));
        }
        if (r == 0)
            return 0;
        ssize_t got = ::read(fd_, buf, cap);
        if (got > 0)
            return static_cast<std::size_t>(got);
        if (got < 0 && (errno == EAGAIN || errno == EINTR))
            return 0;
        if (got == 0)
            throw LinkLost(name_ + ": peer closed the link");
        throw LinkLost(name_ + ": read failed: " + std::strerror(errno));
    }
    std::string name() const override { return name_; }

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
        case 230400:
            return B230400;
        case 460800:
            return B460800;
        case 500000:
            return B500000;
        case 921600:
            return B921600;
        case 1000000:
            return B1000000;
        case 1500000:
            return B1500000;
        case 2000000:
            return B2000000;
        case 3000000:
            return B3000000;
        case 4000000:
            return B4000000;
        default:
            return 0;
    }
}

} // namespace

std::unique_ptr<Transport> fd_transport(int fd, std::string name) {
    return std::make_unique<FdTransport>(fd, std::move(name));
}

void configure_serial(int fd, int baud, const std::string &where) {
    speed_t sp = baud_constant(baud);
    if (!sp)
        throw Error(where + ": baud rate " + std::to_string(baud) +
                    " is not supported (9600 ... 4000000, standard rates)");
    termios t{};
    if (tcgetattr(fd, &t) != 0)
        throw Error(where + ": not a serial port: " + std::strerror(errno));
    cfmakeraw(&t);
    t.c_cflag &= ~static_cast<tcflag_t>(CSTOPB | PARENB | CRTSCTS | CSIZE);
    t.c_cflag |= CS8 | CLOCAL | CREAD;
    t.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
    t.c_cc[VMIN] = 0;
    t.c_cc[VTIME] = 0;
    cfsetispeed(&t, sp);
    cfsetospeed(&t, sp);
    if (tcsetattr(fd, TCSANOW, &t) != 0)
        throw Error(where + ": cannot configure the port: " + std::strerror(errno));
    tcflush(fd, TCIOFLUSH);
}

std::unique_ptr<Transport> open_usb_transport(const LinkUri &u); // usb_transport.cpp

std::unique_ptr<Transport> open_transport(const std::string &uri) {
    LinkUri u = parse_uri(uri);
    switch (u.kind) {
        case LinkUri::Kind::Unix: {
            int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
            if (fd < 0)
                throw Error(uri + ": socket: " + std::strerror(errno));
            sockaddr_un sa{};
            sa.sun_family = AF_UNIX;
            std::memcpy(sa.sun_path, u.path.c_str(), u.path.size() + 1);
            if (::connect(fd, reinterpret_cast<sockaddr *>(&sa), sizeof sa) != 0) {
                int e = errno;
                ::close(fd);
                throw Error(uri + ": cannot connect: " + std::strerror(e));
            }
            return fd_transport(fd, uri);
        }
        case LinkUri::Kind::Serial: {
            int fd = ::open(u.path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
            if (fd < 0)
                throw Error(uri + ": cannot open " + u.path + ": " + std::strerror(errno));
            try {
                configure_serial(fd, u.baud, uri);
            } catch (...) {
                ::close(fd);
                throw;
            }
            return fd_transport(fd, uri);
        }
        case LinkUri::Kind::Usb:
            return open_usb_transport(u);
    }
    throw Error(uri + ": unknown link kind");
}

} // namespace fringe::link
