// Logging and sd_notify: see log.hpp.
#include "daemon/log.hpp"

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

namespace fringe::daemon {

namespace {
std::atomic<int> g_level{kInfo};
std::mutex g_log_mutex;
} // namespace

void set_log_level(int level) {
    g_level = level;
}

void log(Level level, const std::string &message) {
    if (static_cast<int>(level) > g_level.load())
        return;
    std::lock_guard<std::mutex> lk(g_log_mutex);
    // One line per record: newlines in messages would split them in the journal.
    std::string m = message;
    for (char &c : m)
        if (c == '\n')
            c = ' ';
    std::fprintf(stderr, "<%d>%s\n", static_cast<int>(level), m.c_str());
    std::fflush(stderr);
}

bool sd_notify(const std::string &state) {
    const char *path = std::getenv("NOTIFY_SOCKET");
    if (!path || !*path)
        return false;
    sockaddr_un sa{};
    sa.sun_family = AF_UNIX;
    size_t len = std::strlen(path);
    if (len >= sizeof sa.sun_path)
        return false;
    std::memcpy(sa.sun_path, path, len);
    if (path[0] == '@')
        sa.sun_path[0] = '\0'; // abstract namespace
    int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    if (fd < 0)
        return false;
    socklen_t salen = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + len);
    // Never blocks: a service manager (or a test) that does not drain its socket must not stall
    // the daemon's loop; a notification that does not fit is dropped.
    ssize_t n = ::sendto(fd, state.data(), state.size(), MSG_NOSIGNAL | MSG_DONTWAIT,
                         reinterpret_cast<sockaddr *>(&sa), salen);
    ::close(fd);
    return n == static_cast<ssize_t>(state.size());
}

long long watchdog_usec() {
    const char *us = std::getenv("WATCHDOG_USEC");
    if (!us)
        return 0;
    const char *pid = std::getenv("WATCHDOG_PID");
    if (pid && std::atoll(pid) != static_cast<long long>(::getpid()))
        return 0;
    long long v = std::atoll(us);
    return v > 0 ? v : 0;
}

} // namespace fringe::daemon
