// The fringed control server: the transport (daemon/transport.hpp) answering each request line
// through the command table (daemon/command.hpp) with the daemon's state (daemon/daemon.hpp),
// plus the systemd notifications and a clean stop. One job runs at a time in a worker thread; any
// number of clients may watch its progress. Protocol and examples: host/src/daemon/README.md.
#pragma once

#include "daemon/config.hpp"

#include <nlohmann/json.hpp>

#include <atomic>
#include <functional>
#include <memory>
#include <string>

namespace fringe::daemon {

class Server {
  public:
    explicit Server(DaemonConfig cfg);
    ~Server();
    // Runs until request_stop() (or SIGTERM/SIGINT when install_signals() was called).
    // Returns the exit status.
    int run();
    void request_stop();
    // SIGTERM/SIGINT stop the server cleanly (a running scan is cancelled: outputs idle).
    static void install_signals();

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

// Sends one request line to the daemon at `socket` and returns every reply line until one with
// "final": true (or the daemon closes). `on_line` sees each line as it arrives. Throws
// fringe::Error when the daemon is not reachable.
nlohmann::json call_daemon(const std::string &socket, const nlohmann::json &request,
                           const std::function<void(const nlohmann::json &)> &on_line = nullptr,
                           int timeout_ms = 600000);

// The socket path clients use: $FRINGE_SOCKET, else /run/fringe/fringed.sock.
std::string default_socket();

} // namespace fringe::daemon
