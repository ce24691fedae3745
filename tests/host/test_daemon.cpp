// fringed end to end on the sim bench, as a separate process: readiness over $NOTIFY_SOCKET,
// socket permissions, a scan through the control socket, bad requests, "busy", watchers, a
// client that vanishes mid-scan, cancel, a controller reset mid-scan, an unusable camera, SIGTERM
// during a scan (clean stop, nothing partial left), and restarts (also over a stale socket).
#include "daemon/server.hpp"
#include "host/programs.hpp"
#include "scan/bench.hpp"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include <csignal>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

std::string g_dir;
const std::string g_daemon_path = fringe::test::daemon_path();
const char *kDaemon = g_daemon_path.c_str();
const char *kSim = "build/bin/fringe-trigger-sim";

bool have_binaries() {
    if (access(kDaemon, X_OK) != 0 || access(kSim, X_OK) != 0) {
        std::fprintf(stderr, "skipping: %s or %s not built\n", kDaemon, kSim);
        return false;
    }
    return true;
}

// The commands of the protocol table in the daemon README (`{"cmd":"NAME"...}` rows).
std::set<std::string> documented_commands() {
    const fs::path readme = fs::path(__FILE__).parent_path() / "../../host/src/daemon/README.md";
    std::ifstream in(readme);
    if (!in)
        fail_msg("cannot read %s", readme.c_str());
    std::set<std::string> names;
    const std::string key = "| `{\"cmd\":\"";
    std::string line;
    while (std::getline(in, line))
        if (line.rfind(key, 0) == 0)
            names.insert(line.substr(key.size(), line.find('"', key.size()) - key.size()));
    return names;
}

// The unknown-command error names every command of the daemon's table, sorted, and exactly the
// documented ones: "unknown command 'fly' (calib-finish, calib-pose, ...)".
void check_announced_commands(const std::string &error) {
    const size_t open = error.find('('), close = error.rfind(')');
    assert_true(open != std::string::npos && close != std::string::npos && open < close);
    std::vector<std::string> listed;
    std::stringstream list(error.substr(open + 1, close - open - 1));
    for (std::string name; std::getline(list, name, ',');)
        listed.push_back(name.substr(name.find_first_not_of(' ')));
    assert_true(std::is_sorted(listed.begin(), listed.end()));
    const std::set<std::string> announced(listed.begin(), listed.end());
    assert_int_equal(announced.size(), listed.size());
    const std::set<std::string> documented = documented_commands();
    assert_true(documented.size() >= 10);
    for (const auto &n : documented)
        if (!announced.count(n))
            fail_msg("documented command '%s' is not in the daemon's table: %s", n.c_str(),
                     error.c_str());
    for (const auto &n : announced)
        if (!documented.count(n))
            fail_msg("command '%s' is not documented in host/src/daemon/README.md", n.c_str());
}

// fringed as a child process with its own socket, output folder and notify socket.
struct Daemon {
    std::string sock, out, notify;
    int notify_fd = -1;
    pid_t pid = -1;
    Daemon(const std::string &name, std::vector<std::string> extra) {
        sock = g_dir + "/" + name + ".sock";
        out = g_dir + "/" + name + "-scans";
        notify = g_dir + "/" + name + ".notify";
        start(extra);
    }
    void start(std::vector<std::string> extra) {
        ::unlink(notify.c_str());
        notify_fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
        sockaddr_un sa{};
        sa.sun_family = AF_UNIX;
        std::strcpy(sa.sun_path, notify.c_str());
        assert_int_equal(::bind(notify_fd, reinterpret_cast<sockaddr *>(&sa), sizeof sa), 0);
        std::vector<std::string> argv = {kDaemon,
                                         "--socket",
                                         sock,
                                         "--output-dir",
                                         out,
                                         "--set",
                                         "sim_binary=" + std::string(kSim),
                                         "--set",
                                         "log_level=7"};
        argv.insert(argv.end(), extra.begin(), extra.end());
        pid = ::fork();
        if (pid == 0) {
            ::setenv("NOTIFY_SOCKET", notify.c_str(), 1);
            ::setenv("WATCHDOG_USEC", "200000", 1); // WATCHDOG=1 expected every 100 ms
            std::vector<char *> a;
            for (auto &s : argv)
                a.push_back(const_cast<char *>(s.c_str()));
            a.push_back(nullptr);
            std::string log = g_dir + "/daemon.log";
            FILE *f = std::freopen(log.c_str(), "a", stderr);
            (void)f;
            ::execv(a[0], a.data());
            ::_exit(127);
        }
    }
    // Next notification datagram within timeout_ms ("" on timeout).
    std::string notification(int timeout_ms) {
        pollfd p{notify_fd, POLLIN, 0};
        if (::poll(&p, 1, timeout_ms) <= 0)
            return "";
        char buf[512];
        ssize_t n = ::recv(notify_fd, buf, sizeof buf, 0);
        return n > 0 ? std::string(buf, static_cast<size_t>(n)) : "";
    }
    bool wait_ready() {
        for (int i = 0; i < 100; i++) {
            std::string n = notification(100);
            if (n.find("READY=1") != std::string::npos)
                return true;
        }
        return false;
    }
    json call(const json &req, int timeout_ms = 60000) {
        return daemon::call_daemon(sock, req, nullptr, timeout_ms);
    }
    // SIGTERM and wait; returns the exit status (-1 on timeout, after SIGKILL).
    int stop(int timeout_ms = 10000) {
        if (pid <= 0)
            return -1;
        ::kill(pid, SIGTERM);
        for (int i = 0; i < timeout_ms / 10; i++) {
            int st;
            if (::waitpid(pid, &st, WNOHANG) == pid) {
                pid = -1;
                ::close(notify_fd);
                return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
        }
        ::kill(pid, SIGKILL);
        ::waitpid(pid, nullptr, 0);
        pid = -1;
        ::close(notify_fd);
        return -1;
    }
    void kill_hard() {
        ::kill(pid, SIGKILL);
        ::waitpid(pid, nullptr, 0);
        pid = -1;
        ::close(notify_fd);
    }
    ~Daemon() {
        if (pid > 0)
            stop();
    }
};

int connect_raw(const std::string &sock) {
    int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un sa{};
    sa.sun_family = AF_UNIX;
    std::strcpy(sa.sun_path, sock.c_str());
    assert_int_equal(::connect(fd, reinterpret_cast<sockaddr *>(&sa), sizeof sa), 0);
    return fd;
}

void send_line(int fd, const json &j) {
    std::string s = j.dump() + "\n";
    assert_int_equal(::send(fd, s.data(), s.size(), MSG_NOSIGNAL), static_cast<ssize_t>(s.size()));
}

// Reads lines from fd until one satisfies `want` (or timeout); returns it (null on timeout).
json read_until(int fd, const std::function<bool(const json &)> &want, int timeout_ms) {
    std::string buf;
    auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (std::chrono::steady_clock::now() < end) {
        size_t nl;
        while ((nl = buf.find('\n')) != std::string::npos) {
            json j = json::parse(buf.substr(0, nl));
            buf.erase(0, nl + 1);
            if (want(j))
                return j;
        }
        pollfd p{fd, POLLIN, 0};
        if (::poll(&p, 1, 100) <= 0)
            continue;
        char tmp[4096];
        ssize_t n = ::recv(fd, tmp, sizeof tmp, 0);
        if (n <= 0)
            break;
        buf.append(tmp, static_cast<size_t>(n));
    }
    return nullptr;
}

// Whether a live process has `arg` among its arguments (zombies have an empty cmdline).
bool process_with_argument(const std::string &arg) {
    for (const auto &e : fs::directory_iterator("/proc")) {
        const std::string name = e.path().filename();
        if (name.find_first_not_of("0123456789") != std::string::npos)
            continue;
        FILE *f = std::fopen((e.path() / "cmdline").c_str(), "rb");
        if (!f)
            continue;
        char buf[4096];
        size_t n = std::fread(buf, 1, sizeof buf, f);
        std::fclose(f);
        for (size_t i = 0; i < n;) {
            size_t len = ::strnlen(buf + i, n - i);
            if (std::string(buf + i, len) == arg)
                return true;
            i += len + 1;
        }
    }
    return false;
}

void test_scan_and_requests(void **) {
    if (!have_binaries())
        return skip();
    Daemon d("a", {});
    assert_true(d.wait_ready());
    bool kicked = false;
    for (int i = 0; i < 20 && !kicked; i++)
        kicked = d.notification(100).find("WATCHDOG=1") != std::string::npos;
    assert_true(kicked);
    struct stat st {};
    assert_int_equal(::stat(d.sock.c_str(), &st), 0);
    assert_int_equal(st.st_mode & 0777, 0660);
    json s = d.call({{"cmd", "status"}});
    assert_true(s["ok"].get<bool>());
    assert_string_equal(s["state"].get<std::string>().c_str(), "idle");
    assert_true(s["controller"]["connected"].get<bool>());
    // A scan with a relative folder lands under the output directory.
    json fin = d.call({{"cmd", "scan"}, {"method", "psp"}, {"out", "first"}});
    assert_true(fin["ok"].get<bool>());
    std::string out = fin["out"];
    assert_string_equal(out.c_str(), (d.out + "/first").c_str());
    assert_true(fs::exists(out + "/cloud.ply"));
    assert_true(fin["report"]["point_count"].get<int>() > 1000);
    json r = d.call({{"cmd", "result"}});
    assert_int_equal(r["result"]["id"].get<int>(), 1);
    // Bad requests get clear errors; the daemon stays up.
    json e = d.call({{"cmd", "scan"}, {"method", "moire"}, {"out", "x"}});
    assert_false(e["ok"].get<bool>());
    assert_true(e["error"].get<std::string>().find("moire") != std::string::npos);
    e = d.call({{"cmd", "scan"}, {"exposure_us", "long"}});
    assert_true(e["error"].get<std::string>().find("exposure_us") != std::string::npos);
    e = d.call({{"cmd", "fly"}});
    assert_true(e["error"].get<std::string>().find("unknown command") != std::string::npos);
    check_announced_commands(e["error"].get<std::string>());
    int fd = connect_raw(d.sock);
    std::string junk = "{not json\n";
    assert_true(::send(fd, junk.data(), junk.size(), 0) > 0);
    json bad = read_until(
        fd, [](const json &) { return true; }, 5000);
    assert_true(bad["error"].get<std::string>().find("bad request") != std::string::npos);
    ::close(fd);
    e = d.call({{"cmd", "cancel"}});
    assert_true(e["error"].get<std::string>().find("no scan") != std::string::npos);
    // The same folder again is refused (never overwritten silently).
    e = d.call({{"cmd", "scan"}, {"out", "first"}});
    assert_false(e["ok"].get<bool>());
    assert_true(e["error"].get<std::string>().find("already exists") != std::string::npos);
    // Restart: a clean stop removes the socket; a new daemon serves the same path.
    assert_int_equal(d.stop(), 0);
    assert_false(fs::exists(d.sock));
    d.start({});
    assert_true(d.wait_ready());
    assert_true(d.call({{"cmd", "ping"}})["ok"].get<bool>());
    // A daemon killed hard leaves a stale socket: the next one takes it over. Its sim bench
    // firmware goes with it.
    std::string uri = d.call({{"cmd", "status"}})["controller"]["uri"];
    assert_true(process_with_argument(uri.substr(5)));
    d.kill_hard();
    assert_true(fs::exists(d.sock));
    bool gone = false;
    for (int i = 0; i < 100 && !gone; i++) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        gone = !process_with_argument(uri.substr(5));
    }
    assert_true(gone);
    d.start({});
    assert_true(d.wait_ready());
    fin = d.call({{"cmd", "scan"}, {"out", "after-restart"}});
    assert_true(fin["ok"].get<bool>());
}

void test_busy_watch_vanish_cancel_sigterm(void **) {
    if (!have_binaries())
        return skip();
    // Every frame is lost: each round waits for the frame timeout, so scans take seconds.
    Daemon d("b", {"--set", "sim_drop_frame_every=1"});
    assert_true(d.wait_ready());
    json slow = {{"cmd", "scan"}, {"out", "slow"}, {"frame_timeout_ms", 1500}, {"max_retries", 4}};
    int watcher = connect_raw(d.sock);
    send_line(watcher, {{"cmd", "watch"}});
    // A client starts a scan and vanishes at once: the scan goes on.
    int vanishing = connect_raw(d.sock);
    send_line(vanishing, slow);
    json acc = read_until(
        vanishing, [](const json &j) { return j.value("event", "") == "accepted"; }, 5000);
    assert_false(acc.is_null());
    ::close(vanishing);
    json busy = d.call({{"cmd", "scan"}, {"out", "second"}});
    assert_false(busy["ok"].get<bool>());
    assert_true(busy["error"].get<std::string>().find("busy") != std::string::npos);
    json st = d.call({{"cmd", "status"}});
    assert_string_equal(st["state"].get<std::string>().c_str(), "scanning");
    json prog = read_until(
        watcher, [](const json &j) { return j.value("event", "") == "progress"; }, 5000);
    assert_false(prog.is_null());
    assert_true(d.call({{"cmd", "cancel"}})["ok"].get<bool>());
    json fin = read_until(
        watcher, [](const json &j) { return j.value("event", "") == "finished"; }, 10000);
    assert_false(fin.is_null());
    assert_true(fin["cancelled"].get<bool>());
    assert_false(fs::exists(d.out + "/slow"));
    assert_false(fs::exists(d.out + "/slow.partial"));
    ::close(watcher);
    // SIGTERM during a scan: clean stop, exit 0, nothing partial, the sim bench gone.
    std::string bench = d.call({{"cmd", "status"}})["controller"]["uri"];
    bench = fs::path(bench.substr(5)).parent_path().string();
    assert_true(fs::exists(bench));
    int c = connect_raw(d.sock);
    send_line(c,
              {{"cmd", "scan"}, {"out", "term"}, {"frame_timeout_ms", 1500}, {"max_retries", 4}});
    assert_false(read_until(
                     c, [](const json &j) { return j.value("event", "") == "progress"; }, 5000)
                     .is_null());
    auto t0 = std::chrono::steady_clock::now();
    assert_int_equal(d.stop(), 0);
    assert_true(std::chrono::steady_clock::now() - t0 < std::chrono::seconds(5));
    json last = read_until(
        c, [](const json &j) { return j.value("event", "") == "finished"; }, 1000);
    if (!last.is_null())
        assert_false(last["ok"].get<bool>());
    ::close(c);
    assert_false(fs::exists(d.out + "/term"));
    assert_false(fs::exists(d.out + "/term.partial"));
    assert_false(fs::exists(bench));
}

void test_controller_reset_and_bad_camera(void **) {
    if (!have_binaries())
        return skip();
    {
        Daemon d("c", {"--set", "sim_reset_at_frame=5"});
        assert_true(d.wait_ready());
        json fin = d.call({{"cmd", "scan"}, {"out", "reset"}});
        assert_true(fin["ok"].get<bool>());
        assert_true(fin["report"]["capture"]["incidents"].size() >= 1);
        assert_true(fin["report"]["capture"]["attempts"].size() >= 2);
        // After the reset the daemon talks to the new controller.
        assert_true(d.call({{"cmd", "status"}})["controller"]["connected"].get<bool>());
    }
    {
        Daemon d("d", {"--camera", "v4l2:/nonexistent/video7"});
        assert_true(d.wait_ready()); // the daemon runs without its camera
        json st = d.call({{"cmd", "status"}});
        assert_true(st["scanner_error"].get<std::string>().find("/nonexistent/video7") !=
                    std::string::npos);
        json e = d.call({{"cmd", "scan"}, {"out", "nocam"}});
        assert_false(e["ok"].get<bool>());
        assert_true(e["error"].get<std::string>().find("scanner unavailable") != std::string::npos);
        assert_int_equal(d.stop(), 0);
    }
    // A configuration error stops the daemon at once with a clear message.
    std::string cfg = g_dir + "/bad.conf";
    FILE *f = std::fopen(cfg.c_str(), "w");
    std::fprintf(f, "# comment\nmethod = psp\nexposure_us = lots\n");
    std::fclose(f);
    std::string cmd = std::string(kDaemon) + " --config " + cfg + " --socket " + g_dir +
                      "/e.sock 2>" + g_dir + "/e.err";
    int rc = std::system(cmd.c_str());
    assert_int_not_equal(rc, 0);
    FILE *err = std::fopen((g_dir + "/e.err").c_str(), "r");
    char line[512] = {0};
    assert_non_null(std::fgets(line, sizeof line, err));
    std::fclose(err);
    assert_true(std::strstr(line, "<3>") == line);
    assert_non_null(std::strstr(line, "bad.conf:3: exposure_us"));
}

} // namespace

int main() {
    char tmpl[] = "/tmp/fringe-daemon-XXXXXX";
    g_dir = mkdtemp(tmpl);
    std::signal(SIGPIPE, SIG_IGN);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_scan_and_requests),
        cmocka_unit_test(test_busy_watch_vanish_cancel_sigterm),
        cmocka_unit_test(test_controller_reset_and_bad_camera),
    };
    int rc = cmocka_run_group_tests_name("daemon", tests, nullptr, nullptr);
    if (rc != 0)
        std::system(("cat " + g_dir + "/daemon.log >&2").c_str());
    fs::remove_all(g_dir);
    return rc;
}
