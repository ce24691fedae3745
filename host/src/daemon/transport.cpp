// The control socket's transport: see transport.hpp.
#include "daemon/transport.hpp"

#include "core/error.hpp"
#include "core/json_text.hpp"
#include "daemon/log.hpp"
#include "daemon/reply.hpp"
#include "daemon/socket_addr.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>

#include <fcntl.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

namespace fringe::daemon {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {
constexpr size_t kMaxLine = 64 * 1024;
constexpr size_t kMaxBacklog = 4 * 1024 * 1024;
} // namespace

Transport::Transport(std::string socket_path) : path_(std::move(socket_path)) {}

Transport::~Transport() {
    for (auto &c : conns_)
        if (c.fd >= 0)
            ::close(c.fd);
    if (listen_fd_ >= 0) {
        ::close(listen_fd_);
        ::unlink(path_.c_str());
    }
    if (wake_fd_ >= 0)
        ::close(wake_fd_);
}

void Transport::listen() {
    wake_fd_ = ::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
    fs::path p(path_);
    std::error_code ec;
    if (p.has_parent_path() && !fs::exists(p.parent_path()))
        fs::create_directories(p.parent_path(), ec);
    sockaddr_un sa = unix_addr(path_);
    struct stat st {};
    if (::lstat(path_.c_str(), &st) == 0) {
        if (!S_ISSOCK(st.st_mode))
            throw Error(path_ + ": exists and is not a socket");
        int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
        bool alive = ::connect(probe, reinterpret_cast<sockaddr *>(&sa), sizeof sa) == 0;
        ::close(probe);
        if (alive)
            throw Error(path_ + ": another fringed is listening there");
        ::unlink(path_.c_str()); // stale, from a daemon that died
    }
    listen_fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    if (listen_fd_ < 0)
        throw Error("socket: " + std::string(std::strerror(errno)));
    mode_t old = ::umask(0117);
    int rc = ::bind(listen_fd_, reinterpret_cast<sockaddr *>(&sa), sizeof sa);
    ::umask(old);
    if (rc != 0)
        throw Error(path_ + ": cannot bind: " + std::strerror(errno));
    ::chmod(path_.c_str(), 0660);
    if (::listen(listen_fd_, 16) != 0)
        throw Error(path_ + ": cannot listen: " + std::strerror(errno));
}

// Every line goes out here; json_text cannot throw over bytes that are not UTF-8.
void Transport::send(Conn &c, const json &j) {
    c.out += json_text(j) + "\n";
    if (c.out.size() > kMaxBacklog) {
        log(kWarning, "dropping a client that does not read its replies");
        ::close(c.fd);
        c.fd = -1;
    }
}

// One request line. Whatever the handler throws becomes an error reply: no client input can
// end the daemon.
void Transport::answer(Conn &c, const std::string &line, const Handler &handler) {
    json out;
    try {
        out = parse_and_handle(c.fd, line, handler);
    } catch (const std::exception &e) {
        log(kErr, std::string("request failed: ") + one_line(e.what()));
        out = refusal(std::string("internal error: ") + e.what());
    } catch (...) {
        log(kErr, "request failed: unknown exception");
        out = refusal("internal error: unknown exception");
    }
    send(c, out);
}

json Transport::parse_and_handle(int client, const std::string &line, const Handler &handler) {
    if (line.find('\0') != std::string::npos) // the JSON parser would stop at it
        return refusal("bad request: the line holds a NUL byte");
    json req;
    try {
        req = json::parse(line);
    } catch (const std::exception &e) {
        return refusal(std::string("bad request: ") + e.what());
    }
    if (!req.is_object() || !req.contains("cmd") || !req["cmd"].is_string())
        return refusal("bad request: expected {\"cmd\": \"...\"}");
    return handler(client, req);
}

void Transport::read_from(Conn &c, const Handler &handler) {
    char buf[4096];
    ssize_t n = ::recv(c.fd, buf, sizeof buf, 0);
    if (n <= 0) {
        if (n == 0 || (errno != EAGAIN && errno != EINTR)) {
            ::close(c.fd); // the client went away; a job it started goes on
            c.fd = -1;
        }
        return;
    }
    if (c.close_after_write)
        return; // after "request line too long": the rest of that line is not a request
    c.in.append(buf, static_cast<size_t>(n));
    size_t nl;
    while (c.fd >= 0 && (nl = c.in.find('\n')) != std::string::npos) {
        std::string line = c.in.substr(0, nl);
        c.in.erase(0, nl + 1);
        if (!line.empty())
            answer(c, line, handler);
    }
    if (c.fd >= 0 && c.in.size() > kMaxLine) {
        send(c, refusal("request line too long"));
        c.in.clear();
        c.close_after_write = true;
    }
}

void Transport::write_to(Conn &c) {
    if (c.fd < 0 || c.out.empty())
        return;
    ssize_t n = ::send(c.fd, c.out.data(), c.out.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n > 0) {
        c.out.erase(0, static_cast<size_t>(n));
    } else if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK) {
        ::close(c.fd);
        c.fd = -1;
        return;
    }
    if (c.out.empty() && c.close_after_write) {
        ::close(c.fd);
        c.fd = -1;
    }
}

void Transport::post(json line, int requester) {
    std::lock_guard<std::mutex> lk(mutex_);
    posted_.emplace_back(std::move(line), requester);
}

void Transport::wake() {
    if (wake_fd_ < 0)
        return;
    std::uint64_t one = 1;
    ssize_t w = ::write(wake_fd_, &one, sizeof one);
    (void)w;
}

void Transport::watch(int client) {
    for (auto &c : conns_)
        if (c.fd == client)
            c.watching = true;
}

void Transport::deliver_posted() {
    std::deque<std::pair<json, int>> lines;
    {
        std::lock_guard<std::mutex> lk(mutex_);
        lines.swap(posted_);
    }
    for (auto &[line, to] : lines)
        for (auto &c : conns_)
            if (c.fd >= 0 && (c.watching || c.fd == to))
                send(c, line);
}

void Transport::service(int timeout_ms, const Handler &handler) {
    std::vector<pollfd> p;
    p.push_back({listen_fd_, POLLIN, 0});
    p.push_back({wake_fd_, POLLIN, 0});
    for (auto &c : conns_)
        p.push_back({c.fd, static_cast<short>(POLLIN | (c.out.empty() ? 0 : POLLOUT)), 0});
    int r = ::poll(p.data(), p.size(), timeout_ms);
    if (r < 0 && errno != EINTR)
        throw Error(std::string("poll: ") + std::strerror(errno));
    if (r > 0 && (p[1].revents & POLLIN)) {
        std::uint64_t v;
        ssize_t n = ::read(wake_fd_, &v, sizeof v);
        (void)n;
    }
    if (r > 0 && (p[0].revents & POLLIN)) {
        for (;;) {
            int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
            if (fd < 0)
                break;
            conns_.push_back({fd, "", "", false, false});
        }
    }
    for (size_t i = 0; r > 0 && i + 2 < p.size() && i < conns_.size(); i++) {
        Conn &c = conns_[i];
        if (c.fd >= 0 && c.fd == p[i + 2].fd && (p[i + 2].revents & (POLLIN | POLLHUP | POLLERR)))
            read_from(c, handler);
    }
    deliver_posted();
    for (auto &c : conns_)
        write_to(c);
    conns_.erase(
        std::remove_if(conns_.begin(), conns_.end(), [](const Conn &c) { return c.fd < 0; }),
        conns_.end());
}

} // namespace fringe::daemon
