// The fringed control server: see server.hpp and README.md.
#include "daemon/server.hpp"

#include "daemon/command.hpp"
#include "daemon/daemon.hpp"
#include "daemon/log.hpp"
#include "daemon/transport.hpp"

#include <chrono>
#include <csignal>

namespace fringe::daemon {

using nlohmann::json;

namespace {

volatile std::sig_atomic_t g_signal = 0;
void on_signal(int sig) {
    g_signal = sig;
}

} // namespace

struct Server::Impl {
    Transport transport;
    Daemon daemon;
    std::atomic<bool> stop{false};
    std::string status_line;
    std::chrono::steady_clock::time_point last_status;

    explicit Impl(DaemonConfig cfg) : transport(cfg.socket), daemon(std::move(cfg), transport) {}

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

    void notify_progress() {
        if (!daemon.busy())
            return notify_status("idle");
        const json p = daemon.progress();
        notify_status("scanning: " + p.value("stage", std::string()) + " " +
                          std::to_string(p.value("done", 0)) + "/" +
                          std::to_string(p.value("total", 0)),
                      true);
    }

    void service(int timeout_ms) {
        transport.service(timeout_ms, [this](int client, const json &req) {
            return dispatch(daemon, {req, client});
        });
    }
};

Server::Server(DaemonConfig cfg) {
    set_log_level(cfg.log_level);
    impl_ = std::make_unique<Impl>(std::move(cfg));
}

Server::~Server() = default;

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
    impl_->transport.wake();
}

int Server::run() {
    Impl &s = *impl_;
    const DaemonConfig &cfg = s.daemon.config();
    s.transport.listen();
    log(kInfo, "fringed listening on " + cfg.socket + " (controller " + cfg.scanner.controller +
                   ", camera " + cfg.scanner.camera + ", output " + cfg.output_dir + ")");
    s.daemon.open_gpio();
    s.daemon.ensure_scanner(); // start the sim bench / open devices now; retried on demand
    sd_notify("READY=1\nSTATUS=idle");
    s.status_line = "idle";
    const long long wd = watchdog_usec();
    auto last_watchdog = std::chrono::steady_clock::now();
    bool stopping = false;
    while (true) {
        s.service(100);
        if (wd > 0 &&
            std::chrono::steady_clock::now() - last_watchdog > std::chrono::microseconds(wd / 2)) {
            sd_notify("WATCHDOG=1");
            last_watchdog = std::chrono::steady_clock::now();
        }
        s.notify_progress();
        if ((g_signal || s.stop) && !stopping) {
            stopping = true;
            log(kInfo, g_signal ? std::string("signal ") + std::to_string(g_signal) + ": stopping"
                                : std::string("stopping"));
            sd_notify("STOPPING=1");
            s.daemon.cancel();
        }
        if (stopping && !s.daemon.busy()) {
            s.daemon.join();
            s.service(0); // deliver the last replies
            break;
        }
    }
    s.daemon.close_scanner(); // the controller's outputs are idle; the sim bench stops
    log(kInfo, "fringed stopped");
    return 0;
}

} // namespace fringe::daemon
