// The client side of the control socket: see server.hpp.
#include "daemon/server.hpp"

#include "core/json_text.hpp"
#include "daemon/socket_addr.hpp"

#include <cerrno>
#include <cstdlib>
#include <cstring>

#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

namespace fringe::daemon {

using nlohmann::json;

std::string default_socket() {
    const char *s = std::getenv("FRINGE_SOCKET");
    return s && *s ? s : "/run/fringe/fringed.sock";
}

json call_daemon(const std::string &socket, const json &request,
                 const std::function<void(const json &)> &on_line, int timeout_ms) {
    sockaddr_un sa = unix_addr(socket);
    int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0 || ::connect(fd, reinterpret_cast<sockaddr *>(&sa), sizeof sa) != 0) {
        int e = errno;
        if (fd >= 0)
            ::close(fd);
        throw Error("cannot reach fringed at " + socket + ": " + std::strerror(e) +
                    " (is the daemon running? use --socket PATH or --local)");
    }
    std::string line = json_text(request) + "\n";
    if (::send(fd, line.data(), line.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(line.size())) {
        ::close(fd);
        throw Error("fringed at " + socket + ": send failed");
    }
    std::string buf;
    json last;
    for (;;) {
        size_t nl;
        while ((nl = buf.find('\n')) != std::string::npos) {
            std::string l = buf.substr(0, nl);
            buf.erase(0, nl + 1);
            json j;
            try {
                j = json::parse(l);
            } catch (const std::exception &) {
                ::close(fd);
                throw Error("fringed at " + socket + ": malformed reply line");
            }
            if (on_line)
                on_line(j);
            last = j;
            if (j.value("final", false)) {
                ::close(fd);
                return j;
            }
        }
        pollfd p{fd, POLLIN, 0};
        int r = ::poll(&p, 1, timeout_ms);
        if (r <= 0) {
            ::close(fd);
            throw Error("fringed at " + socket + ": no reply within " + std::to_string(timeout_ms) +
                        " ms");
        }
        char tmp[8192];
        ssize_t n = ::recv(fd, tmp, sizeof tmp, 0);
        if (n <= 0) {
            ::close(fd);
            throw Error("fringed at " + socket + ": the daemon closed the connection");
        }
        buf.append(tmp, static_cast<size_t>(n));
    }
}

} // namespace fringe::daemon
