// The fringed control server: see server.hpp and README.md.
#include "daemon/server.hpp"

#include "daemon/log.hpp"
#include "gpio/gpio.hpp"
#include "scan/job.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstring>
#include <ctime>
#include <deque>
#include <filesystem>
#include <mutex>
#include <thread>

#include <fcntl.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

namespace fringe::daemon {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

volatile std::sig_atomic_t g_signal = 0;
void on_signal(int sig) {
    g_signal = sig;
}

constexpr size_t kMaxLine = 64 * 1024;
constexpr size_t kMaxBacklog = 4 * 1024 * 1024;

struct Conn {
    int fd = -1;
    std::string in, out;
    bool watching = false;
    bool close_after_write = false;
};

sockaddr_un unix_addr(const std::string &path) {
    sockaddr_un sa{};
    sa.sun_family = AF_UNIX;
    if (path.size() >= sizeof sa.sun_path)
        throw Error("socket path too long (" + std::to_string(path.size()) + " bytes): " + path);
    std::memcpy(sa.sun_path, path.c_str(), path.size() + 1);
    return sa;
}

std::string timestamp_name() {
    std::time_t t = std::time(nullptr);
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buf[64];
    std::strftime(buf, sizeof buf, "scan-%Y%m%d-%H%M%S", &tm);
    return buf;
}

} // namespace

std::string default_socket() {
    const char *s = std::getenv("FRINGE_SOCKET");
    return s && *s ? s : "/run/fringe/fringed.sock";
}

struct Server::Impl {
    DaemonConfig cfg;
    int listen_fd = -1, wake_fd = -1;
    std::vector<Conn> conns;
    std::unique_ptr<scan::Scanner> scanner;
    std::unique_ptr<gpio::Lines> lines; // optional host GPIO (BOOT0/NRST, trigger monitors)
    std::string gpio_error;
    std::string scanner_error;
    std::thread worker;
    std::atomic<bool> busy{false}, cancel{false}, stop{false};
    int scan_id = 0;
    std::mutex mutex; // events, progress, last_result
    std::deque<json> events;
    json progress, last_result;
    std::string status_line;
    std::chrono::steady_clock::time_point last_watchdog;

    std::chrono::steady_clock::time_point last_status;

    // STATUS= on a change, at most every 250 ms while the text only counts frames.
    void notify_status(const std::string &s, bool rate_limited = false) {
        const auto now = std::chrono::steady_clock::now();
        if (s == status_line ||
            (rate_limited && now - last_status < std::chrono::milliseconds(250)))
            return;
        status_line = s;
        last_status = now;
        sd_notify("STATUS=" + s);
    }

    void listen_socket() {
        fs::path p(cfg.socket);
        std::error_code ec;
        if (p.has_parent_path() && !fs::exists(p.parent_path()))
            fs::create_directories(p.parent_path(), ec);
        sockaddr_un sa = unix_addr(cfg.socket);
        struct stat st {};
        if (::lstat(cfg.socket.c_str(), &st) == 0) {
            if (!S_ISSOCK(st.st_mode))
                throw Error(cfg.socket + ": exists and is not a socket");
            int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
            bool alive = ::connect(probe, reinterpret_cast<sockaddr *>(&sa), sizeof sa) == 0;
            ::close(probe);
            if (alive)
                throw Error(cfg.socket + ": another fringed is listening there");
            ::unlink(cfg.socket.c_str()); // stale, from a daemon that died
        }
        listen_fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
        if (listen_fd < 0)
            throw Error("socket: " + std::string(std::strerror(errno)));
        mode_t old = ::umask(0117);
        int rc = ::bind(listen_fd, reinterpret_cast<sockaddr *>(&sa), sizeof sa);
        ::umask(old);
        if (rc != 0)
            throw Error(cfg.socket + ": cannot bind: " + std::strerror(errno));
        ::chmod(cfg.socket.c_str(), 0660);
        if (::listen(listen_fd, 16) != 0)
            throw Error(cfg.socket + ": cannot listen: " + std::strerror(errno));
    }

    scan::Scanner *ensure_scanner() {
        if (!scanner) {
            try {
                scanner = std::make_unique<scan::Scanner>(cfg.scanner);
                scanner_error.clear();
                log(kInfo, "scanner ready: controller " + scanner->controller_uri() + ", camera " +
                               scanner->camera().name());
                json st = scanner->status();
                for (const auto &w : st["controller"].value("warnings", json::array()))
                    log(kWarning, w.get<std::string>());
            } catch (const std::exception &e) {
                if (scanner_error != e.what())
                    log(kErr, std::string("scanner unavailable: ") + e.what());
                scanner_error = e.what();
                return nullptr;
            }
        }
        return scanner.get();
    }

    void send(Conn &c, const json &j) {
        c.out += j.dump() + "\n";
        if (c.out.size() > kMaxBacklog) {
            log(kWarning, "dropping a client that does not read its replies");
            ::close(c.fd);
            c.fd = -1;
        }
    }

    void broadcast(const json &j, int requester_fd) {
        for (auto &c : conns)
            if (c.fd >= 0 && (c.watching || c.fd == requester_fd))
                send(c, j);
    }

    json status_json() {
        json j;
        j["ok"] = true;
        j["final"] = true;
        j["state"] = busy ? "scanning" : "idle";
        {
            std::lock_guard<std::mutex> lk(mutex);
            if (busy)
                j["scan"] = progress;
            if (!last_result.is_null())
                j["last_result"] = last_result;
        }
        j["config"] = describe(cfg);
        if (busy) {
            j["controller"] = {{"uri", scanner ? scanner->controller_uri() : ""}, {"in_use", true}};
        } else if (ensure_scanner()) {
            json s = scanner->status();
            j["controller"] = s["controller"];
            j["camera"] = s["camera"];
        } else {
            j["scanner_error"] = scanner_error;
        }
        return j;
    }

    void start_scan(Conn &c, const json &req) {
        if (busy) {
            send(c, {{"ok", false},
                     {"final", true},
                     {"error", "busy: scan " + std::to_string(scan_id) + " is running"}});
            return;
        }
        json r = req;
        r.erase("cmd");
        if (!r.contains("method"))
            r["method"] = cfg.method;
        if (!r.contains("exposure_us"))
            r["exposure_us"] = cfg.exposure_us;
        if (!r.contains("max_retries"))
            r["max_retries"] = cfg.max_retries;
        scan::ScanRequest sr;
        try {
            sr = scan::request_from_json(r);
            if (sr.out_dir.empty())
                sr.out_dir = timestamp_name() + "-" + std::to_string(scan_id + 1);
            fs::path out(sr.out_dir);
            if (out.is_relative())
                out = fs::path(cfg.output_dir) / out;
            sr.out_dir = out.lexically_normal().string();
            std::error_code ec;
            fs::create_directories(out.parent_path(), ec);
            if (ec)
                throw Error("cannot create " + out.parent_path().string() + ": " + ec.message());
        } catch (const std::exception &e) {
            send(c, {{"ok", false}, {"final", true}, {"error", e.what()}});
            return;
        }
        if (!ensure_scanner()) {
            send(c, {{"ok", false},
                     {"final", true},
                     {"error", "scanner unavailable: " + scanner_error}});
            return;
        }
        if (worker.joinable())
            worker.join();
        const int id = ++scan_id;
        busy = true;
        cancel = false;
        {
            std::lock_guard<std::mutex> lk(mutex);
            progress = {{"id", id}, {"stage", "prepare"}, {"out", sr.out_dir}};
        }
        send(c, {{"ok", true}, {"event", "accepted"}, {"id", id}, {"out", sr.out_dir}});
        log(kInfo, "scan " + std::to_string(id) + ": " + sr.method + " -> " + sr.out_dir);
        int requester = c.fd;
        worker = std::thread([this, sr, id, requester] {
            scan::ScanEnv env = scanner->env();
            auto on_progress = [&](const scan::ScanProgress &p) {
                json ev = {{"event", "progress"}, {"id", id},         {"stage", p.stage},
                           {"done", p.done},      {"total", p.total}, {"detail", p.detail}};
                std::lock_guard<std::mutex> lk(mutex);
                progress = ev;
                progress["out"] = sr.out_dir;
                ev["to"] = requester;
                events.push_back(ev);
            };
            scan::ScanResult res = scan::run_scan(sr, env, on_progress, &cancel);
            json fin = {{"event", "finished"},
                        {"final", true},
                        {"id", id},
                        {"ok", res.ok},
                        {"cancelled", res.cancelled},
                        {"out", res.out_dir},
                        {"report", res.report}};
            if (!res.ok)
                fin["error"] = res.error;
            if (res.ok)
                log(kInfo, "scan " + std::to_string(id) + " done: " + res.out_dir + " (" +
                               std::to_string(res.report.value("point_count", 0)) + " points)");
            else
                log(res.cancelled ? kWarning : kErr,
                    "scan " + std::to_string(id) + " " + res.error);
            {
                std::lock_guard<std::mutex> lk(mutex);
                last_result = fin;
                last_result.erase("final");
                fin["to"] = requester;
                events.push_back(fin);
            }
            busy = false;
            std::uint64_t one = 1;
            ssize_t w = ::write(wake_fd, &one, sizeof one);
            (void)w;
        });
    }

    void handle_line(Conn &c, const std::string &line) {
        json req;
        try {
            req = json::parse(line);
        } catch (const std::exception &e) {
            send(c, {{"ok", false},
                     {"final", true},
                     {"error", std::string("bad request: ") + e.what()}});
            return;
        }
        if (!req.is_object() || !req.contains("cmd") || !req["cmd"].is_string()) {
            send(c, {{"ok", false},
                     {"final", true},
                     {"error", "bad request: expected {\"cmd\": \"...\"}"}});
            return;
        }
        const std::string cmd = req["cmd"];
        log(kDebug, "request: " + cmd);
        if (cmd == "ping") {
            send(c, {{"ok", true}, {"final", true}});
        } else if (cmd == "status") {
            send(c, status_json());
        } else if (cmd == "devices") {
            json d = scan::list_devices();
            d["ok"] = true;
            d["final"] = true;
            d["configured"] = {{"controller", cfg.scanner.controller},
                               {"camera", cfg.scanner.camera}};
            send(c, d);
        } else if (cmd == "scan") {
            start_scan(c, req);
        } else if (cmd == "cancel") {
            if (busy) {
                cancel = true;
                send(c, {{"ok", true}, {"final", true}, {"cancelling", scan_id}});
            } else {
                send(c, {{"ok", false}, {"final", true}, {"error", "no scan is running"}});
            }
        } else if (cmd == "reset-controller") {
            // Hardware reset through NRST (a controller that stopped answering).
            if (busy) {
                send(c, {{"ok", false}, {"final", true}, {"error", "busy: a scan is running"}});
            } else if (!lines) {
                send(c, {{"ok", false},
                         {"final", true},
                         {"error", "no gpio lines configured" +
                                       (gpio_error.empty() ? std::string() : ": " + gpio_error)}});
            } else {
                try {
                    gpio::reset_controller(*lines);
                    log(kWarning, "controller reset through NRST");
                    send(c, {{"ok", true}, {"final", true}});
                } catch (const std::exception &e) {
                    send(c, {{"ok", false}, {"final", true}, {"error", e.what()}});
                }
            }
        } else if (cmd == "watch") {
            c.watching = true;
            send(c, {{"ok", true}, {"event", "watching"}});
        } else if (cmd == "result") {
            std::lock_guard<std::mutex> lk(mutex);
            if (last_result.is_null())
                send(c, {{"ok", false}, {"final", true}, {"error", "no scan has finished yet"}});
            else
                send(c, {{"ok", true}, {"final", true}, {"result", last_result}});
        } else {
            send(c, {{"ok", false},
                     {"final", true},
                     {"error", "unknown command '" + cmd +
                                   "' (ping, status, devices, scan, cancel, watch, result, "
                                   "reset-controller)"}});
        }
    }

    void flush_events() {
        std::deque<json> evs;
        {
            std::lock_guard<std::mutex> lk(mutex);
            evs.swap(events);
        }
        for (auto &e : evs) {
            int to = e.value("to", -1);
            e.erase("to");
            broadcast(e, to);
        }
    }

    void service(int timeout_ms) {
        std::vector<pollfd> p;
        p.push_back({listen_fd, POLLIN, 0});
        p.push_back({wake_fd, POLLIN, 0});
        for (auto &c : conns)
            p.push_back({c.fd, static_cast<short>(POLLIN | (c.out.empty() ? 0 : POLLOUT)), 0});
        int r = ::poll(p.data(), p.size(), timeout_ms);
        if (r < 0 && errno != EINTR)
            throw Error(std::string("poll: ") + std::strerror(errno));
        if (r > 0 && (p[1].revents & POLLIN)) {
            std::uint64_t v;
            ssize_t n = ::read(wake_fd, &v, sizeof v);
            (void)n;
        }
        if (r > 0 && (p[0].revents & POLLIN)) {
            for (;;) {
                int fd = ::accept4(listen_fd, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
                if (fd < 0)
                    break;
                conns.push_back({fd, "", "", false, false});
            }
        }
        for (size_t i = 0; r > 0 && i + 2 < p.size() && i < conns.size(); i++) {
            Conn &c = conns[i];
            if (c.fd < 0 || c.fd != p[i + 2].fd)
                continue;
            short ev = p[i + 2].revents;
            if (ev & (POLLIN | POLLHUP | POLLERR)) {
                char buf[4096];
                ssize_t n = ::recv(c.fd, buf, sizeof buf, 0);
                if (n <= 0) {
                    if (n == 0 || (errno != EAGAIN && errno != EINTR)) {
                        ::close(c.fd); // the client went away; a scan it started goes on
                        c.fd = -1;
                        continue;
                    }
                } else {
                    c.in.append(buf, static_cast<size_t>(n));
                    size_t nl;
                    while (c.fd >= 0 && (nl = c.in.find('\n')) != std::string::npos) {
                        std::string line = c.in.substr(0, nl);
                        c.in.erase(0, nl + 1);
                        if (!line.empty())
                            handle_line(c, line);
                    }
                    if (c.fd >= 0 && c.in.size() > kMaxLine) {
                        send(c,
                             {{"ok", false}, {"final", true}, {"error", "request line too long"}});
                        c.in.clear();
                        c.close_after_write = true;
                    }
                }
            }
        }
        flush_events();
        for (auto &c : conns) {
            if (c.fd < 0 || c.out.empty())
                continue;
            ssize_t n = ::send(c.fd, c.out.data(), c.out.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
            if (n > 0)
                c.out.erase(0, static_cast<size_t>(n));
            else if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK) {
                ::close(c.fd);
                c.fd = -1;
                continue;
            }
            if (c.out.empty() && c.close_after_write) {
                ::close(c.fd);
                c.fd = -1;
            }
        }
        conns.erase(
            std::remove_if(conns.begin(), conns.end(), [](const Conn &c) { return c.fd < 0; }),
            conns.end());
    }
};

Server::Server(DaemonConfig cfg) : impl_(std::make_unique<Impl>()) {
    impl_->cfg = std::move(cfg);
    set_log_level(impl_->cfg.log_level);
}

Server::~Server() {
    if (impl_->worker.joinable()) {
        impl_->cancel = true;
        impl_->worker.join();
    }
    for (auto &c : impl_->conns)
        if (c.fd >= 0)
            ::close(c.fd);
    if (impl_->listen_fd >= 0) {
        ::close(impl_->listen_fd);
        ::unlink(impl_->cfg.socket.c_str());
    }
    if (impl_->wake_fd >= 0)
        ::close(impl_->wake_fd);
}

void Server::install_signals() {
    struct sigaction sa {};
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    ::sigaction(SIGTERM, &sa, nullptr);
    ::sigaction(SIGINT, &sa, nullptr);
    std::signal(SIGPIPE, SIG_IGN);
}

void Server::request_stop() {
    impl_->stop = true;
    if (impl_->wake_fd >= 0) {
        std::uint64_t one = 1;
        ssize_t w = ::write(impl_->wake_fd, &one, sizeof one);
        (void)w;
    }
}

int Server::run() {
    Impl &s = *impl_;
    s.wake_fd = ::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
    s.listen_socket();
    log(kInfo, "fringed listening on " + s.cfg.socket + " (controller " + s.cfg.scanner.controller +
                   ", camera " + s.cfg.scanner.camera + ", output " + s.cfg.output_dir + ")");
    if (!s.cfg.gpio.empty()) {
        try {
            s.lines = gpio::open_gpiod(gpio::parse_line_config(s.cfg.gpio));
        } catch (const std::exception &e) {
            s.gpio_error = e.what();
            log(kErr, std::string("gpio unavailable: ") + e.what());
        }
    }
    s.ensure_scanner(); // start the sim bench / open devices now; retried on demand
    sd_notify("READY=1\nSTATUS=idle");
    s.status_line = "idle";
    const long long wd = watchdog_usec();
    s.last_watchdog = std::chrono::steady_clock::now();
    bool stopping = false;
    while (true) {
        s.service(100);
        if (wd > 0 && std::chrono::steady_clock::now() - s.last_watchdog >
                          std::chrono::microseconds(wd / 2)) {
            sd_notify("WATCHDOG=1");
            s.last_watchdog = std::chrono::steady_clock::now();
        }
        if (s.busy) {
            std::lock_guard<std::mutex> lk(s.mutex);
            s.notify_status("scanning: " + s.progress.value("stage", std::string()) + " " +
                                std::to_string(s.progress.value("done", 0)) + "/" +
                                std::to_string(s.progress.value("total", 0)),
                            true);
        } else {
            s.notify_status("idle");
        }
        if ((g_signal || s.stop) && !stopping) {
            stopping = true;
            log(kInfo, g_signal ? std::string("signal ") + std::to_string(g_signal) + ": stopping"
                                : std::string("stopping"));
            sd_notify("STOPPING=1");
            s.cancel = true;
        }
        if (stopping && !s.busy) {
            if (s.worker.joinable())
                s.worker.join();
            s.flush_events();
            s.service(0); // deliver the last replies
            break;
        }
    }
    s.scanner.reset(); // the controller's outputs are idle; the sim bench stops
    log(kInfo, "fringed stopped");
    return 0;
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
    std::string line = request.dump() + "\n";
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
