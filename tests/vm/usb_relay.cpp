// Inside the test VM: lets a client that speaks the controller protocol over a UNIX socket (the
// firmware conformance client) reach the controller through the host's own USB link
// (host/src/link, libusb, usbfs, vhci_hcd): accepts clients on PATH one at a time and relays
// bytes both ways.
//
//   usb_relay --listen PATH [--uri usb://...]
#include "link/transport.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>

#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

int main(int argc, char **argv) {
    std::string path, uri = "usb://";
    for (int i = 1; i < argc; i++) {
        if (!std::strcmp(argv[i], "--listen") && i + 1 < argc)
            path = argv[++i];
        else if (!std::strcmp(argv[i], "--uri") && i + 1 < argc)
            uri = argv[++i];
        else {
            std::fprintf(stderr, "usage: usb_relay --listen PATH [--uri usb://...]\n");
            return 2;
        }
    }
    if (path.empty()) {
        std::fprintf(stderr, "usb_relay: --listen PATH is required\n");
        return 2;
    }
    ::signal(SIGPIPE, SIG_IGN);
    try {
        auto link = fringe::link::open_transport(uri);
        int ls = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
        sockaddr_un sun{};
        sun.sun_family = AF_UNIX;
        std::snprintf(sun.sun_path, sizeof sun.sun_path, "%s", path.c_str());
        ::unlink(path.c_str());
        if (::bind(ls, reinterpret_cast<sockaddr *>(&sun), sizeof sun) != 0 || ::listen(ls, 1) != 0)
            throw fringe::Error(path + ": " + std::strerror(errno));
        // One client after another (the conformance client reconnects, as a host program
        // restarted on a board that stays plugged in); ends when the link ends or on SIGTERM.
        std::uint8_t buf[4096];
        for (;;) {
            int c = ::accept(ls, nullptr, nullptr);
            if (c < 0)
                throw fringe::Error(path + ": accept: " + std::strerror(errno));
            bool open = true;
            while (open) {
                pollfd p{c, POLLIN, 0};
                if (::poll(&p, 1, 2) > 0) {
                    ssize_t n = ::read(c, buf, sizeof buf);
                    if (n <= 0)
                        break; // this client is done
                    link->write_all(buf, static_cast<std::size_t>(n), 2000);
                }
                std::size_t m = link->read_some(buf, sizeof buf, 2);
                for (std::size_t off = 0; off < m && open;) {
                    ssize_t w = ::write(c, buf + off, m - off);
                    if (w <= 0)
                        open = false;
                    else
                        off += static_cast<std::size_t>(w);
                }
            }
            ::close(c);
        }
    } catch (const std::exception &e) {
        std::fprintf(stderr, "usb_relay: %s\n", e.what());
        return 1;
    }
    return 0;
}
