// Hostile input, table-driven: every bad case found from outside (the CLI and the daemon given
// malformed, oversized, non-UTF-8 or wrongly typed input, full disks, devices and symlinks in place
// of files) is one row: a command line or a request, the expected exit status or reply, the
// message it must name, and what must not be left on disk. After every daemon row the daemon must
// still answer `status`.
//
// A full disk is simulated with RLIMIT_FSIZE (`ulimit -f`, SIGXFSZ ignored, so a write past the
// limit fails with EFBIG like ENOSPC), which needs no privileges; /dev/full is the failing device.
#include "core/error.hpp"
#include "geometry/calibration.hpp"
#include "io/outputs.hpp"
#include "host/programs.hpp"
#include "scan/bench.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/core/persistence.hpp>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <glob.h>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <csignal>
#include <fcntl.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

std::string g_tmp;
const std::string g_fringe = fringe::test::cli_path();
const std::string g_fringed = fringe::test::daemon_path();
const char *kSim = "build/bin/fringe-trigger-sim";

std::string expand(std::string s) {
    const std::pair<const char *, std::string> subst[] = {
        {"{fringe}", g_fringe}, {"{fringed}", g_fringed}, {"{sim}", kSim}, {"{t}", g_tmp}};
    for (const auto &[key, value] : subst)
        for (size_t at; (at = s.find(key)) != std::string::npos;)
            s.replace(at, std::strlen(key), value);
    return s;
}

std::string read_all(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

struct Outcome {
    int status = -1; // exit status; 128 + N for signal N
    std::string err; // stderr
};

Outcome sh(const std::string &cmd) {
    const std::string err = g_tmp + "/stderr.txt";
    const std::string line = "( " + expand(cmd) + " ) >/dev/null 2>" + err;
    const int rc = std::system(line.c_str());
    Outcome o;
    o.status = WIFEXITED(rc) ? WEXITSTATUS(rc) : 128 + WTERMSIG(rc);
    o.err = read_all(err);
    return o;
}

// Paths (globs under the scratch folder) that exist.
std::vector<std::string> existing(const std::vector<std::string> &patterns) {
    std::vector<std::string> found;
    for (const auto &p : patterns) {
        glob_t g{};
        if (::glob(expand(p).c_str(), GLOB_PERIOD, nullptr, &g) == 0)
            for (size_t i = 0; i < g.gl_pathc; ++i)
                found.emplace_back(g.gl_pathv[i]);
        ::globfree(&g);
    }
    return found;
}

constexpr int kFails = -1; // any non-zero exit status (but no signal, no timeout)

// One CLI row. `cmd` runs under /bin/sh with {fringe}, {fringed}, {t} expanded.
struct CliRow {
    const char *finding;
    std::string cmd;
    int status;                            // expected exit status, or kFails
    std::vector<std::string> message = {}; // substrings of stderr (failures: of its one line)
    std::vector<std::string> absent = {};  // globs that must not exist afterwards
    std::function<std::string()> check = nullptr; // extra check: "" or what is wrong
};

// Prefixes: a full disk for files over N blocks of 512 bytes; a memory bound for rows that
// would otherwise read a device until memory runs out.
std::string full_disk(int blocks) {
    return "ulimit -f " + std::to_string(blocks) + "; trap '' XFSZ; ";
}
const std::string kBounded = "ulimit -v 1500000; timeout 60 ";

// Runs the rows; returns the number that failed (each printed with what was wrong).
int run_cli_rows(const std::vector<CliRow> &rows) {
    int failed = 0;
    for (const auto &r : rows) {
        const Outcome o = sh(r.cmd);
        std::string why;
        if (r.status == kFails) {
            if (o.status == 0)
                why = "exit status 0";
            else if (o.status >= 124)
                why = "exit status " + std::to_string(o.status) + " (signal or timeout)";
        } else if (o.status != r.status) {
            why = "exit status " + std::to_string(o.status) + ", expected " +
                  std::to_string(r.status);
        }
        std::string err = o.err;
        while (!err.empty() && err.back() == '\n')
            err.pop_back();
        if (why.empty() && r.status != 0 && err.find('\n') != std::string::npos)
            why = "stderr is not one line";
        for (const auto &m : r.message)
            if (why.empty() && err.find(expand(m)) == std::string::npos)
                why = "stderr lacks '" + expand(m) + "'";
        for (const auto &left : existing(r.absent))
            if (why.empty())
                why = "left behind: " + left;
        if (why.empty() && r.check)
            why = r.check();
        std::printf("%s %-62s %s\n", why.empty() ? "ok  " : "FAIL", r.finding,
                    why.empty() ? "" : (why + " | stderr: " + err.substr(0, 300)).c_str());
        failed += !why.empty();
    }
    return failed;
}

void write_file(const std::string &path, const std::string &text) {
    std::ofstream out(path, std::ios::binary);
    out << text;
    assert_true(static_cast<bool>(out));
}

// A binary PLY whose header claims `count` vertices and holds three.
void write_lying_ply(const std::string &path, const std::string &count) {
    std::string s = "ply\nformat binary_little_endian 1.0\nelement vertex " + count +
                    "\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    const float v[9] = {0, 0, 300, 1, 0, 300, 0, 1, 300};
    s.append(reinterpret_cast<const char *>(v), sizeof v);
    write_file(path, s);
}

// A binary PLY cloud of `n` points near z = 300 mm with extra properties after x y z.
void write_cloud_ply(const std::string &path, int n) {
    std::string s = "ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(n) +
                    "\nproperty float x\nproperty float y\nproperty float z\nproperty float u\n"
                    "property float v\nproperty uchar red\nend_header\n";
    for (int i = 0; i < n; ++i) {
        const float v[5] = {float(i % 10) - 5, float(i / 10) - 5, 320, float(i), float(i)};
        s.append(reinterpret_cast<const char *>(v), sizeof v);
        s.push_back('\x80');
    }
    write_file(path, s);
}

int group_setup(void **) {
    char tmpl[] = "/tmp/fringe-hostile-XXXXXX";
    if (!::mkdtemp(tmpl))
        return -1;
    g_tmp = tmpl;
    if (::access(g_fringe.c_str(), X_OK) != 0 || ::access(g_fringed.c_str(), X_OK) != 0 ||
        ::access(kSim, X_OK) != 0) {
        std::fprintf(stderr, "%s, %s or %s is not built (make all first)\n", g_fringe.c_str(),
                     g_fringed.c_str(), kSim);
        return -1;
    }
    // Fixtures: the sim bench's rig at two camera sizes, a Gray set and its frames, a cloud, a
    // response set and its frames.
    fringe::geometry::save_calibration(fringe::scan::bench_rig(160, 120), g_tmp + "/rig.yml");
    fringe::geometry::save_calibration(fringe::scan::bench_rig(80, 60), g_tmp + "/rig_small.yml");
    for (const char *cmd :
         {"{fringe} patterns --method gray --projector 640x360 --out {t}/pat",
          "{fringe} render --scene sphere-on-plane --calib {t}/rig.yml --patterns {t}/pat "
          "--out {t}/frames --supersample 1",
          "{fringe} patterns --method response --projector 640x360 --levels 5 --out {t}/rpat",
          "{fringe} render --scene flat-plane --calib {t}/rig.yml --patterns {t}/rpat --out "
          "{t}/rframes --supersample 1"}) {
        const Outcome o = sh(cmd);
        if (o.status != 0) {
            std::fprintf(stderr, "fixture failed: %s: %s\n", expand(cmd).c_str(), o.err.c_str());
            return -1;
        }
    }
    write_cloud_ply(g_tmp + "/cloud.ply", 100);
    write_lying_ply(g_tmp + "/huge.ply", "4000000000");
    write_lying_ply(g_tmp + "/long.ply", "150000000");
    fs::create_symlink("/dev/zero", g_tmp + "/zero.ply");
    write_file(g_tmp + "/mesh_zero.json",
               R"({"objects": [{"type": "mesh", "id": 1, "ply": "zero.ply"}]})");
    write_file(g_tmp + "/mesh_huge.json",
               R"({"objects": [{"type": "mesh", "id": 1, "ply": "huge.ply"}]})");
    fs::create_directories(g_tmp + "/confdir");
    write_file(g_tmp + "/bogus.conf", "# a comment\nmethod = bogus\n");
    write_file(g_tmp + "/huge.conf", "output_dir = " + std::string(10 * 1024 * 1024, 'a') + "\n");
    write_file(g_tmp + "/long_value.conf",
               "# fits the file size limit\ncontroller = " + std::string(8000, 'b') + "\n");
    write_file(g_tmp + "/format.conf", "camera_format = bogus\n");
    write_file(g_tmp + "/camera.conf", "\n\ncamera = webcam\n");
    fs::copy_file(g_tmp + "/rig.yml", g_tmp + "/calib_resp.yml");
    fs::create_directories(g_tmp + "/existing");
    write_file(g_tmp + "/existing/keep.txt", "not the decoder's\n");
    return 0;
}

int group_teardown(void **) {
    if (!g_tmp.empty() && !std::getenv("FRINGE_KEEP_TMP")) {
        std::error_code ec;
        fs::remove_all(g_tmp, ec);
    }
    return 0;
}

// calibrate --response --calib: one YAML document that FileStorage sees whole.
std::string response_is_one_document() {
    const std::string path = g_tmp + "/calib_resp.yml";
    const std::string text = read_all(path);
    size_t docs = 0;
    for (size_t at = 0; (at = text.find("%YAML", at)) != std::string::npos; ++at)
        ++docs;
    if (docs != 1)
        return path + " holds " + std::to_string(docs) + " YAML documents";
    cv::FileStorage f(path, cv::FileStorage::READ);
    std::vector<std::string> keys = f.root().keys();
    for (const char *k : {"camera_matrix", "R", "T", "projector_response"})
        if (std::find(keys.begin(), keys.end(), k) == keys.end())
            return std::string("root().keys() lacks ") + k;
    cv::Mat m;
    f["projector_response"] >> m;
    if (m.total() != 256)
        return "projector_response holds " + std::to_string(m.total()) + " values";
    fringe::geometry::load_calibration(path); // still a calibration
    return "";
}

const std::string kDecode = "{fringe} decode --patterns {t}/pat --frames {t}/frames --calib "
                            "{t}/rig.yml --device cpu-ref --out ";
const std::string kRender = "{fringe} render --scene sphere-on-plane --calib {t}/rig.yml "
                            "--patterns {t}/pat --supersample 1 --out ";

void cli_rows(void **) {
    const std::string daemon_args =
        " --socket {t}/d.sock --output-dir {t}/dscans --set sim_binary={sim}";
    const std::vector<CliRow> rows = {
        // C.2: bad configuration values stop the daemon at start-up with one line.
        {"C.2 fringed --config naming a folder",
         "timeout 10 {fringed} --config {t}/confdir" + daemon_args,
         kFails,
         {"{t}/confdir", "not a regular file"},
         {"{t}/d.sock"}},
        {"C.2 fringed config file method = bogus",
         "timeout 10 {fringed} --config {t}/bogus.conf" + daemon_args,
         kFails,
         {"{t}/bogus.conf:2: method", "bogus"},
         {"{t}/d.sock"}},
        {"C.2 fringed --set method=bogus",
         "timeout 10 {fringed} --set method=bogus" + daemon_args,
         kFails,
         {"command line: method", "bogus"},
         {"{t}/d.sock"}},
        {"C.2 fringed config file of 10 MB",
         "timeout 10 {fringed} --config {t}/huge.conf" + daemon_args,
         kFails,
         {"{t}/huge.conf", "bytes"},
         {"{t}/d.sock"}},
        {"C.2 fringed config value of 8000 bytes",
         "timeout 10 {fringed} --config "
         "{t}/long_value.conf" +
             daemon_args,
         kFails,
         {"{t}/long_value.conf:2: controller", "bytes long"},
         {"{t}/d.sock"}},
        {"C.2 fringed --set output_dir=<100 kB>",
         "timeout 10 {fringed} --set "
         "output_dir=$(head -c 100000 /dev/zero | tr '\\0' a)" +
             daemon_args,
         kFails,
         {"command line: output_dir", "bytes long"},
         {"{t}/d.sock"}},
        {"C.2 fringed camera_format = bogus",
         "timeout 10 {fringed} --config {t}/format.conf" + daemon_args,
         kFails,
         {"{t}/format.conf:1: camera_format", "bogus"},
         {"{t}/d.sock"}},
        {"C.2 fringed camera = webcam",
         "timeout 10 {fringed} --config {t}/camera.conf" + daemon_args,
         kFails,
         {"{t}/camera.conf:3: camera", "webcam"},
         {"{t}/d.sock"}},
        {"C.2 fringed controller = bogus://x",
         "timeout 10 {fringed} --set controller=bogus://x" + daemon_args,
         kFails,
         {"command line: controller"},
         {"{t}/d.sock"}},
        {"C.2 fringed gpio = nonsense",
         "timeout 10 {fringed} --set gpio=nonsense" + daemon_args,
         kFails,
         {"command line: gpio"},
         {"{t}/d.sock"}},
        // C.3: write failures exit non-zero and name the file.
        {"C.3 evaluate --json /dev/full",
         "{fringe} evaluate --cloud {t}/cloud.ply --scene "
         "sphere-on-plane --json /dev/full",
         kFails,
         {"/dev/full"}},
        {"C.3 render --write-rig /dev/full",
         "{fringe} render --write-rig /dev/full",
         kFails,
         {"/dev/full"}},
        {"C.3 render --write-rig on a full disk",
         full_disk(1) + "{fringe} render --write-rig "
                        "{t}/rig_full.yml",
         kFails,
         {"{t}/rig_full.yml"},
         {"{t}/rig_full.yml*", "{t}/.rig_full*"}},
        {"C.3 decode on a full disk (report.json too)",
         full_disk(8) + kDecode + "{t}/dec_full",
         kFails,
         {"{t}/dec_full"},
         {"{t}/dec_full*"}},
        {"C.3 calibrate --response --out /dev/full",
         "{fringe} calibrate --response --patterns "
         "{t}/rpat --frames {t}/rframes --out /dev/full",
         kFails,
         {"/dev/full"}},
        // C.4: offline commands leave nothing partial on a full disk or an error.
        {"C.4 patterns on a full disk",
         full_disk(1) + "{fringe} patterns --method gray "
                        "--projector 640x360 --out {t}/pat_full",
         kFails,
         {"{t}/pat_full"},
         {"{t}/pat_full*"}},
        {"C.4 patterns --method calib on a full disk",
         full_disk(1) + "{fringe} patterns --method "
                        "calib --projector 640x360 --out {t}/cal_full",
         kFails,
         {"{t}/cal_full"},
         {"{t}/cal_full*"}},
        {"C.4 render on a full disk",
         full_disk(4) + kRender + "{t}/ren_full",
         kFails,
         {"{t}/ren_full"},
         {"{t}/ren_full*"}},
        {"C.4 decode into a new nested folder on a full disk",
         full_disk(8) + kDecode + "{t}/nest/a/b",
         kFails,
         {"{t}/nest/a/b"},
         {"{t}/nest"}},
        {"C.4 decode with a bad calibration leaves nothing",
         kDecode + "{t}/dec_bad --calib "
                   "{t}/cloud.ply",
         kFails,
         {"{t}/cloud.ply"},
         {"{t}/dec_bad*"}},
        {"C.4 decode succeeds whole",
         kDecode + "{t}/dec_ok",
         0,
         {},
         {"{t}/dec_ok.partial*"},
         [] {
             for (const char *f : {"cloud.ply", "depth.png", "report.json", "reasons.png"})
                 if (!fs::is_regular_file(g_tmp + "/dec_ok/" + f))
                     return std::string("dec_ok/") + f + " missing";
             return std::string();
         }},
        {"C.4 decode into a folder with other files keeps them",
         kDecode + "{t}/existing",
         0,
         {},
         {"{t}/existing.partial*"},
         [] {
             for (const char *f : {"keep.txt", "cloud.ply", "report.json"})
                 if (!fs::is_regular_file(g_tmp + "/existing/" + f))
                     return std::string("existing/") + f + " missing";
             return std::string();
         }},
        {"C.4 patterns --method fsi-local on a full disk",
         full_disk(1) + "{fringe} patterns "
                        "--method fsi-local --projector 640x360 --out {t}/fsi_full",
         kFails,
         {"{t}/fsi_full"},
         {"{t}/fsi_full*"}},
        {"C.4 --out naming a file",
         kDecode + "{t}/cloud.ply",
         kFails,
         {"{t}/cloud.ply", "not a folder"},
         {"{t}/cloud.ply.partial*"}},
        // C.5: sizes from untrusted headers are bounded by the file before allocating.
        {"C.5 evaluate: PLY header claims 4e9 vertices",
         kBounded + "{fringe} evaluate --cloud "
                    "{t}/huge.ply --scene sphere-on-plane",
         kFails,
         {"{t}/huge.ply", "4000000000"}},
        {"C.5 view: PLY header claims 1.5e8 vertices",
         kBounded + "{fringe} view --cloud "
                    "{t}/long.ply --out {t}/v.png",
         kFails,
         {"{t}/long.ply", "150000000"},
         {"{t}/v.png"}},
        {"C.5 evaluate: cloud is a symlink to /dev/zero",
         kBounded + "{fringe} evaluate --cloud "
                    "{t}/zero.ply --scene sphere-on-plane",
         kFails,
         {"{t}/zero.ply", "regular file"}},
        {"C.5 render scene: mesh PLY claims 4e9 vertices",
         kBounded + "{fringe} evaluate --cloud "
                    "{t}/cloud.ply --scene {t}/mesh_huge.json",
         kFails,
         {"huge.ply"}},
        {"C.5 render scene: mesh PLY is /dev/zero",
         kBounded + "{fringe} evaluate --cloud "
                    "{t}/cloud.ply --scene {t}/mesh_zero.json",
         kFails,
         {"zero.ply", "regular file"}},
        {"C.5 evaluate reads a cloud with u, v after x y z",
         "{fringe} evaluate --cloud "
         "{t}/cloud.ply --scene sphere-on-plane --json {t}/eval.json",
         0,
         {},
         {},
         [] {
             const json j = json::parse(read_all(g_tmp + "/eval.json"));
             return j.is_object() ? std::string() : std::string("eval.json is not an object");
         }},
        // C.6 (view): the message names the file; the write is checked.
        {"C.6 view --out without an extension",
         "{fringe} view --cloud {t}/cloud.ply --out "
         "{t}/view_noext",
         kFails,
         {"{t}/view_noext", "extension"},
         {"{t}/view_noext*"}},
        {"C.6 view --out /dev/full",
         "{fringe} view --cloud {t}/cloud.ply --out /dev/full",
         kFails,
         {"/dev/full"}},
        {"C.6 view --out /dev/full (png by name)",
         "ln -sf /dev/full {t}/full.png && {fringe} "
         "view --cloud {t}/cloud.ply --out {t}/full.png",
         kFails,
         {"{t}/full.png"}},
        // C.8 / C.1 (fringe scan): the daemon's option rules apply before connecting.
        {"C.8 fringe scan --axes z",
         "{fringe} scan --socket {t}/nobody.sock --axes z --out "
         "{t}/sc",
         kFails,
         {"axes", "'z'"},
         {"{t}/sc*"}},
        {"C.1 fringe scan --out not UTF-8",
         "{fringe} scan --socket {t}/nobody.sock --out "
         "\"$(printf '{t}/\\377')\"",
         kFails,
         {"UTF-8"}},
        // C.9: the response joins the calibration as one document.
        {"C.9 calibrate --response --calib: one document",
         "{fringe} calibrate --response "
         "--patterns {t}/rpat --frames {t}/rframes --out {t}/resp.txt --calib {t}/calib_resp.yml",
         0,
         {},
         {"{t}/.calib_resp*"},
         response_is_one_document},
    };
    assert_int_equal(run_cli_rows(rows), 0);
}

// ---- the daemon ----------------------------------------------------------------------------

struct Daemon {
    std::string sock, out;
    pid_t pid = -1;
    Daemon(const std::string &name, const std::string &out_dir) {
        sock = g_tmp + "/" + name + ".sock";
        out = out_dir;
        start();
    }
    void start() {
        pid = ::fork();
        if (pid == 0) {
            const std::string log = g_tmp + "/" + fs::path(sock).stem().string() + ".log";
            const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
            ::dup2(fd, 2);
            ::execl(g_fringed.c_str(), g_fringed.c_str(), "--socket", sock.c_str(), "--output-dir",
                    out.c_str(), "--set", ("sim_binary=" + std::string(kSim)).c_str(), "--set",
                    "log_level=7", static_cast<char *>(nullptr));
            ::_exit(127);
        }
        for (int i = 0; i < 1200; ++i) { // up to 60 s for the sim bench (under valgrind)
            const int fd = alive() ? connect_fd() : -1;
            if (fd >= 0) {
                ::close(fd);
                return;
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
        fail_msg("fringed did not start (log in %s)", g_tmp.c_str());
    }
    bool alive() {
        int st = 0;
        return pid > 0 && ::waitpid(pid, &st, WNOHANG) == 0;
    }
    int connect_fd() {
        int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
        sockaddr_un sa{};
        sa.sun_family = AF_UNIX;
        std::strcpy(sa.sun_path, sock.c_str());
        if (::connect(fd, reinterpret_cast<sockaddr *>(&sa), sizeof sa) != 0) {
            ::close(fd);
            return -1;
        }
        return fd;
    }
    // SIGTERM, and SIGKILL when it has not ended within 10 s.
    void stop() {
        if (pid <= 0)
            return;
        ::kill(pid, SIGTERM);
        int st = 0;
        for (int i = 0; i < 200 && ::waitpid(pid, &st, WNOHANG) == 0; ++i)
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
        if (::kill(pid, 0) == 0) {
            ::kill(pid, SIGKILL);
            ::waitpid(pid, &st, 0);
        }
        pid = -1;
    }
    ~Daemon() { stop(); }
};

// Sends `bytes` on a fresh connection; returns the reply lines up to the final one (or EOF, or
// 30 s). A line that is not JSON is returned as {"not_json": true}.
std::vector<json> exchange(Daemon &d, const std::string &bytes) {
    std::vector<json> lines;
    const int fd = d.connect_fd();
    if (fd < 0)
        return lines;
    size_t sent = 0;
    std::string buf;
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    bool done = false;
    while (!done && std::chrono::steady_clock::now() < until) {
        pollfd p{fd, static_cast<short>(POLLIN | (sent < bytes.size() ? POLLOUT : 0)), 0};
        if (::poll(&p, 1, 200) <= 0)
            continue;
        if ((p.revents & POLLOUT) && sent < bytes.size()) {
            const ssize_t n =
                ::send(fd, bytes.data() + sent, std::min<size_t>(65536, bytes.size() - sent),
                       MSG_NOSIGNAL | MSG_DONTWAIT);
            if (n > 0)
                sent += static_cast<size_t>(n);
            else if (n < 0 && errno != EAGAIN)
                sent = bytes.size(); // the daemon closed its end: read what it said
        }
        if (p.revents & (POLLIN | POLLHUP | POLLERR)) {
            char tmp[8192];
            const ssize_t n = ::recv(fd, tmp, sizeof tmp, MSG_DONTWAIT);
            if (n <= 0 && !(n < 0 && errno == EAGAIN))
                break;
            if (n > 0)
                buf.append(tmp, static_cast<size_t>(n));
            for (size_t nl; (nl = buf.find('\n')) != std::string::npos;) {
                const std::string line = buf.substr(0, nl);
                buf.erase(0, nl + 1);
                json j;
                try {
                    j = json::parse(line);
                } catch (const std::exception &) {
                    j = {{"not_json", true}};
                }
                lines.push_back(j);
                if (j.value("final", false))
                    done = true;
            }
        }
    }
    ::close(fd);
    return lines;
}

std::string status_answers(Daemon &d) {
    if (!d.alive())
        return "fringed exited";
    const auto r = exchange(d, "{\"cmd\":\"status\"}\n");
    if (r.empty())
        return "no reply to status";
    if (!r.back().value("ok", false) || !r.back().contains("config"))
        return "status reply: " + r.back().dump();
    return "";
}

struct DaemonRow {
    std::string finding;
    std::string bytes; // sent as is (a request line ends with \n)
    std::string error; // the final reply has ok false and an error holding this
};

int run_daemon_rows(Daemon &d, const std::vector<DaemonRow> &rows) {
    int failed = 0;
    for (const auto &r : rows) {
        const auto lines = exchange(d, r.bytes);
        std::string why;
        for (const auto &l : lines) {
            if (l.contains("not_json"))
                why = "a reply line is not JSON";
            else if (l.value("event", "") == "accepted")
                why = "accepted (must be refused before it starts)";
        }
        if (why.empty() && lines.empty())
            why = "no reply";
        if (why.empty()) {
            const json &f = lines.back();
            if (f.value("ok", true) || !f.value("final", false))
                why = "final reply is not an error: " + f.dump();
            else if (f.value("error", "").find(r.error) == std::string::npos)
                why = "error lacks '" + r.error + "': " + f.value("error", "");
        }
        if (why.empty())
            why = status_answers(d);
        std::printf("%s %-62s %s\n", why.empty() ? "ok  " : "FAIL", r.finding.c_str(), why.c_str());
        if (!why.empty()) {
            ++failed;
            d.stop();  // a daemon that died, or is dying, is replaced:
            d.start(); // the next rows are checked on their own
        }
    }
    return failed;
}

std::string nested(int depth, const std::string &inner) {
    return std::string(static_cast<size_t>(depth), '[') + inner +
           std::string(static_cast<size_t>(depth), ']');
}

void daemon_rows(void **) {
    Daemon d("hostile", g_tmp + "/scans");
    const std::string bad_utf8 = "\xff\xfe\xc3\x28";
    std::vector<DaemonRow> rows = {
        // C.1: no client input ends the daemon.
        {"C.1 a line of invalid UTF-8", bad_utf8 + "\n", "bad request"},
        {"C.1 invalid UTF-8 inside a JSON string", "{\"cmd\":\"st" + bad_utf8 + "\"}\n",
         "bad request"},
        {"C.1 scan with invalid UTF-8 in out", "{\"cmd\":\"scan\",\"out\":\"a" + bad_utf8 + "\"}\n",
         "bad request"},
        {"C.1 NUL bytes in a request", std::string("{\"cmd\":\"ping\"}\0\0x\n", 18), "bad request"},
        {"C.1 a 1 MB line", std::string(1 << 20, 'a') + "\n", "too long"},
        {"C.1 a 1 MB JSON string",
         "{\"cmd\":\"scan\",\"out\":\"" + std::string(1 << 20, 'o') + "\"}\n", "too long"},
        {"C.1 not JSON", "hello fringed\n", "bad request"},
        {"C.1 a JSON array", "[1,2,3]\n", "bad request"},
        {"C.1 a JSON string", "\"status\"\n", "bad request"},
        {"C.1 null", "null\n", "bad request"},
        {"C.1 cmd of the wrong type", "{\"cmd\":5}\n", "bad request"},
        {"C.1 unknown cmd with bad bytes escaped", "{\"cmd\":\"\\u00ff\\ud83d\\ude00\"}\n",
         "unknown command"},
        {"C.1 30000-deep nesting", nested(30000, "") + "\n", "bad request"},
        {"C.1 deep nesting inside a scan field",
         "{\"cmd\":\"scan\",\"out\":" + nested(20000, "1") + "}\n", "'out' must be a string"},
        {"C.1 scan method of the wrong type", "{\"cmd\":\"scan\",\"method\":5}\n", "'method'"},
        {"C.1 scan axes of the wrong type", "{\"cmd\":\"scan\",\"axes\":[\"x\"]}\n", "'axes'"},
        {"C.1 scan out of the wrong type", "{\"cmd\":\"scan\",\"out\":{}}\n", "'out'"},
        {"C.1 scan device null", "{\"cmd\":\"scan\",\"device\":null}\n", "'device'"},
        {"C.1 scan exposure_us a string", "{\"cmd\":\"scan\",\"exposure_us\":\"4000\"}\n",
         "'exposure_us'"},
        {"C.1 scan exposure_us 1e300", "{\"cmd\":\"scan\",\"exposure_us\":1e300}\n",
         "'exposure_us'"},
        {"C.1 scan exposure_us beyond 64 bits",
         "{\"cmd\":\"scan\",\"exposure_us\":123456789012345678901234567890}\n", "'exposure_us'"},
        {"C.1 scan exposure_us negative", "{\"cmd\":\"scan\",\"exposure_us\":-1}\n",
         "'exposure_us'"},
        {"C.1 scan period_us 2^63", "{\"cmd\":\"scan\",\"period_us\":9223372036854775808}\n",
         "'period_us'"},
        {"C.1 scan keep_frames a string", "{\"cmd\":\"scan\",\"keep_frames\":\"yes\"}\n",
         "'keep_frames'"},
        {"C.1 scan max_retries a float", "{\"cmd\":\"scan\",\"max_retries\":1.5}\n",
         "'max_retries'"},
        {"C.1 scan out with a NUL", "{\"cmd\":\"scan\",\"out\":\"a\\u0000b\"}\n", "NUL"},
        {"C.1 scan unknown field", "{\"cmd\":\"scan\",\"metod\":\"psp\"}\n", "unknown field"},
        {"C.1 calib-pose views a number", "{\"cmd\":\"calib-pose\",\"views\":5}\n", "views"},
        {"C.1 calib-pose board a number", "{\"cmd\":\"calib-pose\",\"views\":\"v\",\"board\":5}\n",
         "board"},
        {"C.1 calib-pose min_poses 1e20",
         "{\"cmd\":\"calib-pose\",\"views\":\"v\",\"min_poses\":100000000000000000000}\n",
         "min_poses"},
        {"C.1 calib-pose min_poses 2^32+5",
         "{\"cmd\":\"calib-pose\",\"views\":\"v\",\"board\":\"checker:7x5:8\",\"min_poses\":"
         "4294967301}\n",
         "min_poses"},
        {"C.1 calib-pose sim_scene a number",
         "{\"cmd\":\"calib-pose\",\"views\":\"v\",\"board\":\"checker:7x5:8\",\"sim_scene\":5}\n",
         "sim_scene"},
        {"C.1 calib-finish views an array", "{\"cmd\":\"calib-finish\",\"views\":[]}\n", "views"},
        {"C.1 calib-finish window 2^32+5",
         "{\"cmd\":\"calib-finish\",\"views\":\"nowhere\",\"window\":4294967301}\n",
         "calib-finish"},
        // C.8: scan options are checked before "accepted".
        {"C.8 scan axes z", "{\"cmd\":\"scan\",\"axes\":\"z\",\"out\":\"c8a\"}\n", "axes"},
        {"C.8 scan device gpu", "{\"cmd\":\"scan\",\"device\":\"gpu\",\"out\":\"c8b\"}\n",
         "device"},
        {"C.8 scan method bogus", "{\"cmd\":\"scan\",\"method\":\"bogus\",\"out\":\"c8c\"}\n",
         "method"},
        {"C.8 scan ftp on axis y",
         "{\"cmd\":\"scan\",\"method\":\"ftp\",\"axes\":\"y\",\"out\":\"c8d\"}\n", "ftp"},
    };
    // C.1: JSON of a wrong type in every field of scan and calib-pose.
    const char *wrong_string[] = {"5", "[]", "{}", "null", "true"};
    const char *wrong_integer[] = {"\"1\"", "1.5", "true", "null", "[]", "1e300"};
    const char *wrong_flag[] = {"1", "\"true\"", "null", "{}"};
    struct Field {
        const char *cmd, *name;
        const char *const *wrong;
        size_t n;
    };
    const std::string prefix_pose = "\"views\":\"v\",\"board\":\"checker:7x5:8\",";
    std::vector<Field> fields;
    for (const char *f : {"method", "axes", "device", "out"})
        fields.push_back({"scan", f, wrong_string, 5});
    for (const char *f :
         {"exposure_us", "period_us", "dead_time_us", "max_retries", "frame_timeout_ms"}) {
        fields.push_back({"scan", f, wrong_integer, 6});
        fields.push_back({"calib-pose", f, wrong_integer, 6});
    }
    for (const char *f : {"keep_frames", "require_strobe", "overwrite"})
        fields.push_back({"scan", f, wrong_flag, 4});
    fields.push_back({"calib-pose", "require_strobe", wrong_flag, 4});
    fields.push_back({"calib-pose", "min_poses", wrong_integer, 6});
    fields.push_back({"calib-pose", "board", wrong_string, 5});
    for (const auto &f : fields)
        for (size_t i = 0; i < f.n; ++i) {
            const bool pose = !std::strcmp(f.cmd, "calib-pose");
            std::string pre = pose ? prefix_pose : std::string();
            if (pose && !std::strcmp(f.name, "board"))
                pre = "\"views\":\"v\",";
            rows.push_back({"C.1 " + std::string(f.cmd) + " " + f.name + " = " + f.wrong[i],
                            "{\"cmd\":\"" + std::string(f.cmd) + "\"," + pre + "\"" + f.name +
                                "\":" + f.wrong[i] + "}\n",
                            f.name});
        }
    const int failed = run_daemon_rows(d, rows);
    int left = 0;
    for (const char *f : {"c8a", "c8b", "c8c", "c8d", "a"})
        if (fs::exists(g_tmp + "/scans/" + f) || fs::exists(g_tmp + "/scans/" + f + ".partial")) {
            std::printf("FAIL left behind: %s/scans/%s\n", g_tmp.c_str(), f);
            ++left;
        }
    d.stop();

    // C.1: an output_dir that is not UTF-8, then status.
    Daemon odd("odd", g_tmp + "/scans-\xff\xfe");
    std::string why = status_answers(odd);
    std::printf("%s %-62s %s\n", why.empty() ? "ok  " : "FAIL", "C.1 non-UTF-8 output_dir, status",
                why.c_str());
    // ... and a scan into it: the reply and report.json carry the name as U+FFFD, the folder
    // keeps its bytes.
    const auto scan = exchange(odd, "{\"cmd\":\"scan\",\"out\":\"s1\"}\n");
    std::string scan_why;
    if (scan.empty() || !scan.back().value("ok", false))
        scan_why = "scan failed: " + (scan.empty() ? std::string("no reply") : scan.back().dump());
    else if (scan.back().value("out", "").find("\xef\xbf\xbd") == std::string::npos)
        scan_why = "out lacks U+FFFD: " + scan.back().value("out", "");
    else if (!fs::is_regular_file(odd.out + "/s1/report.json"))
        scan_why = odd.out + "/s1/report.json missing";
    std::printf("%s %-62s %s\n", scan_why.empty() ? "ok  " : "FAIL",
                "C.1 non-UTF-8 output_dir, a scan", scan_why.c_str());
    why += scan_why;
    odd.stop();
    assert_int_equal(failed + left + !why.empty(), 0);
}

// ---- rows whose fixes belong to other parts of the decoder (frames and manifests, frame-size
// messages, render's manifest rule): they pass once those parts are merged.

void rows_of_other_parts(void **) {
    fs::create_directories(g_tmp + "/zframes");
    fs::create_directories(g_tmp + "/zpat");
    for (const auto &e : fs::directory_iterator(g_tmp + "/frames"))
        fs::copy_file(e.path(), g_tmp + "/zframes/" + e.path().filename().string(),
                      fs::copy_options::overwrite_existing);
    fs::remove(g_tmp + "/zframes/frame_0000.png");
    fs::create_symlink("/dev/zero", g_tmp + "/zframes/frame_0000.png");
    fs::create_symlink("/dev/zero", g_tmp + "/zpat/manifest.json");
    // A manifest whose first pattern climbs out of its folder.
    fs::create_directories(g_tmp + "/dotdot");
    json m = json::parse(read_all(g_tmp + "/pat/manifest.json"));
    const std::string first = m["patterns"][0].get<std::string>();
    m["patterns"][0] = "../pat/" + first;
    for (size_t i = 1; i < m["patterns"].size(); ++i) {
        const std::string f = m["patterns"][i].get<std::string>();
        fs::copy_file(g_tmp + "/pat/" + f, g_tmp + "/dotdot/" + f);
    }
    write_file(g_tmp + "/dotdot/manifest.json", m.dump(2));
    const std::vector<CliRow> rows = {
        {"C.5 decode: a frame is a symlink to /dev/zero",
         kBounded +
             "{fringe} decode --patterns {t}/pat --frames {t}/zframes --calib {t}/rig.yml --device "
             "cpu-ref --out {t}/zdec",
         kFails,
         {"frame_0000.png"},
         {"{t}/zdec*"}},
        {"C.5 decode: manifest.json is a symlink to /dev/zero",
         kBounded +
             "{fringe} decode --patterns {t}/zpat --frames {t}/frames --calib {t}/rig.yml --device "
             "cpu-ref --out {t}/zdec2",
         kFails,
         {"manifest.json"},
         {"{t}/zdec2*"}},
        {"C.5 render: manifest.json is a symlink to /dev/zero",
         kBounded +
             "{fringe} render "
             "--scene sphere-on-plane --calib {t}/rig.yml --patterns {t}/zpat --out {t}/zren",
         kFails,
         {"manifest.json"},
         {"{t}/zren*"}},
        {"C.6 decode: frames of another camera size name frame and calibration",
         "{fringe} decode --patterns {t}/pat --frames {t}/frames --calib {t}/rig_small.yml --out "
         "{t}/sdec",
         kFails,
         {"frame_0000.png", "rig_small.yml"},
         {"{t}/sdec*"}},
        {"C.7 render refuses ../ in a manifest like decode",
         kRender + "{t}/dren --patterns "
                   "{t}/dotdot",
         kFails,
         {"manifest.json", first},
         {"{t}/dren*"}},
    };
    assert_int_equal(run_cli_rows(rows), 0);
}

// A cloud small enough to sit in a stream buffer until the file is closed: the failure of the last
// write must still reach the caller.
void cloud_writer_checks_the_close(void **) {
    cv::Mat points(2, 3, CV_32FC3, cv::Scalar(1, 2, 300));
    bool thrown = false;
    try {
        fringe::io::write_ply("/dev/full", points, cv::Mat(), cv::Mat());
    } catch (const fringe::Error &e) {
        thrown = std::strstr(e.what(), "/dev/full") != nullptr;
    }
    assert_true(thrown);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(cli_rows),
        cmocka_unit_test(daemon_rows),
        cmocka_unit_test(rows_of_other_parts),
        cmocka_unit_test(cloud_writer_checks_the_close),
    };
    return cmocka_run_group_tests_name("hostile", tests, group_setup, group_teardown);
}
