// The transport of the control socket: a UNIX stream socket (mode 0660, no network listener),
// poll, JSON-line framing and the rules every request line meets before a command sees it (at
// most 64 KiB, no NUL byte, a JSON object with a string "cmd"), and the one catch-all that turns
// anything a handler throws into an error reply. It knows no command.
#pragma once

#include <nlohmann/json.hpp>

#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

namespace fringe::daemon {

class Transport {
  public:
    // A request from client `client` (an id valid until the client goes away); returns the
    // reply line for it.
    using Handler = std::function<nlohmann::json(int client, const nlohmann::json &req)>;

    explicit Transport(std::string socket_path);
    ~Transport(); // closes every connection, removes the socket
    Transport(const Transport &) = delete;
    Transport &operator=(const Transport &) = delete;

    // Creates the socket (a stale one is replaced, a live one is an error); throws fringe::Error.
    void listen();
    // Waits up to timeout_ms, accepts clients, answers every complete request line through
    // `handler`, delivers the posted lines and writes what the sockets accept.
    void service(int timeout_ms, const Handler &handler);

    // From any thread: a line for the watchers and for client `requester` (-1: watchers only),
    // delivered by the next service(); wake() makes a waiting service() return now.
    void post(nlohmann::json line, int requester);
    void wake();
    // The client also gets every posted line from now on.
    void watch(int client);

  private:
    struct Conn {
        int fd = -1;
        std::string in, out;
        bool watching = false;
        bool close_after_write = false;
    };
    void send(Conn &c, const nlohmann::json &j);
    void answer(Conn &c, const std::string &line, const Handler &handler);
    static nlohmann::json parse_and_handle(int client, const std::string &line,
                                           const Handler &handler);
    void read_from(Conn &c, const Handler &handler);
    void write_to(Conn &c);
    void deliver_posted();

    std::string path_;
    int listen_fd_ = -1, wake_fd_ = -1;
    std::vector<Conn> conns_;
    std::mutex mutex_; // posted_
    std::deque<std::pair<nlohmann::json, int>> posted_;
};

} // namespace fringe::daemon
