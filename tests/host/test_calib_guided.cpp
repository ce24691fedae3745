// Guided calibration through fringed on the sim bench (320x240 sim camera, a 7x5 checkerboard
// moved between captures with sim_scene): the first pose is kept, a repeat adds no information, a
// board out of view is not found, a second request while a pose is captured is refused as busy, a
// restarted daemon carries on with the poses in the folder, `fringe calibrate --guided --poses N`
// adds more and calibrates, and calib-finish reports sane RMS figures and focal length. Also the
// error replies (bad board spec, bad folder, another board, bad sim scene, unknown field).
#include "daemon/server.hpp"
#include "host/programs.hpp"
#include "render/scene.hpp"
#include "scan/bench.hpp"

#include <opencv2/calib3d.hpp>

#include <chrono>
#include <cstdlib>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <thread>

#include <csignal>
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

using namespace fringe;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

std::string g_dir;
const std::string g_daemon_path = fringe::test::daemon_path();
const char *kDaemon = g_daemon_path.c_str();
const std::string g_cli_path = fringe::test::cli_path();
const char *kCli = g_cli_path.c_str();
const char *kSim = "build/bin/fringe-trigger-sim";
const char *kBoard = "checker:7x5:8";
constexpr int kCols = 7, kRows = 5;
constexpr double kSquare = 8.0;

bool have_binaries() {
    for (const char *b : {kDaemon, kCli, kSim})
        if (access(b, X_OK) != 0) {
            std::fprintf(stderr, "skipping: %s not built\n", b);
            return false;
        }
    return true;
}

// Board pose: tilts and roll in degrees (R = Rz Ry Rx), corner centre at (x, y, z) mm.
render::Scene board_scene(double rx, double ry, double rz, double x, double y, double z) {
    auto r = [](double a, int axis) {
        cv::Vec3d v(0, 0, 0);
        v[axis] = a * CV_PI / 180;
        cv::Matx33d R;
        cv::Rodrigues(v, R);
        return R;
    };
    render::Pose pose;
    pose.R = r(rz, 2) * r(ry, 1) * r(rx, 0);
    const cv::Vec3d mid((kCols - 1) * kSquare / 2, (kRows - 1) * kSquare / 2, 0);
    pose.t = cv::Vec3d(x, y, z) - pose.R * mid;
    render::Scene s;
    s.name = "board";
    s.objects.push_back(render::make_checkerboard(3, kCols, kRows, kSquare, pose, 8.0));
    return s;
}

json scene_json(const render::Scene &s) {
    return json::parse(render::scene_to_json(s));
}

std::string write_scene(const std::string &name, const render::Scene &s) {
    const std::string path = g_dir + "/" + name + ".json";
    std::ofstream(path) << render::scene_to_json(s);
    return path;
}

// The poses: A (fronto-parallel, also the daemon's sim_scene), then tilted ones.
render::Scene pose_a() {
    return board_scene(0, 0, 0, 0, 0, 300);
}
render::Scene pose_b() {
    return board_scene(25, 0, 0, 0, 0, 300);
}
render::Scene pose_out_of_view() {
    return board_scene(0, 0, 0, 200, 0, 300);
}
const std::vector<render::Scene> &more_poses() {
    static const std::vector<render::Scene> p = {board_scene(0, 25, 0, 0, 0, 300),
                                                 board_scene(-20, -20, 10, 0, 0, 290),
                                                 board_scene(20, -15, -10, 0, 0, 310)};
    return p;
}

struct Daemon {
    std::string sock, out;
    pid_t pid = -1;
    std::vector<std::string> argv;
    explicit Daemon(const std::string &name) {
        sock = g_dir + "/" + name + ".sock";
        out = g_dir + "/" + name + "-out";
        argv = {kDaemon,
                "--socket",
                sock,
                "--output-dir",
                out,
                "--set",
                "sim_binary=" + std::string(kSim),
                "--set",
                "sim_width=320",
                "--set",
                "sim_height=240",
                "--set",
                "sim_scene=" + write_scene("pose_a", pose_a()),
                "--set",
                "log_level=7"};
        start();
    }
    void start() {
        pid = ::fork();
        if (pid == 0) {
            std::vector<char *> a;
            for (auto &s : argv)
                a.push_back(const_cast<char *>(s.c_str()));
            a.push_back(nullptr);
            const std::string log = g_dir + "/daemon.log";
            FILE *f = std::freopen(log.c_str(), "a", stderr);
            (void)f;
            ::execv(a[0], a.data());
            ::_exit(127);
        }
        for (int i = 0; i < 200; i++) {
            try {
                if (call({{"cmd", "ping"}}, 2000).value("ok", false))
                    return;
            } catch (const std::exception &) {
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
        fail_msg("fringed did not answer a ping within 10 s (see %s/daemon.log)", g_dir.c_str());
    }
    json call(const json &req, int timeout_ms = 60000) {
        return daemon::call_daemon(sock, req, nullptr, timeout_ms);
    }
    void stop() {
        if (pid <= 0)
            return;
        ::kill(pid, SIGTERM);
        int st = 0;
        ::waitpid(pid, &st, 0);
        pid = -1;
        assert_true(WIFEXITED(st) && WEXITSTATUS(st) == 0);
    }
    ~Daemon() {
        if (pid > 0) {
            ::kill(pid, SIGKILL);
            ::waitpid(pid, nullptr, 0);
        }
    }
};

Daemon *g_daemon = nullptr;

json pose_request(const std::string &views, const json &scene) {
    json r = {{"cmd", "calib-pose"}, {"views", views}, {"board", kBoard}};
    if (!scene.is_null())
        r["sim_scene"] = scene;
    return r;
}

void expect_error(const json &r, const char *contains) {
    assert_false(r.value("ok", true));
    assert_true(r.value("final", false));
    const std::string e = r.value("error", std::string());
    if (e.find(contains) == std::string::npos || e.find('\n') != std::string::npos)
        fail_msg("error '%s' does not say '%s' on one line", e.c_str(), contains);
}

int pose_folders(const std::string &dir) {
    int n = 0;
    for (const auto &e : fs::directory_iterator(dir))
        n += e.is_directory() && e.path().filename().string().rfind("pose_", 0) == 0;
    return n;
}

int setup(void **) {
    char tmpl[] = "/tmp/fringe-test-guided-XXXXXX";
    if (!::mkdtemp(tmpl))
        return -1;
    g_dir = tmpl;
    if (!have_binaries())
        return 0;
    g_daemon = new Daemon("d");
    return 0;
}

int teardown(void **) {
    delete g_daemon;
    std::error_code ec;
    fs::remove_all(g_dir, ec);
    return 0;
}

void test_errors(void **) {
    if (!g_daemon)
        skip();
    Daemon &d = *g_daemon;
    const std::string views = g_dir + "/err-views";
    json r = pose_request(views, nullptr);
    r["board"] = "checker:7y5:8";
    expect_error(d.call(r), "calib-pose:");
    assert_false(fs::exists(views)); // nothing touched for a bad spec
    r["board"] = "hexagon:7x5:8";
    expect_error(d.call(r), "calib-pose:");
    expect_error(d.call({{"cmd", "calib-pose"}, {"board", kBoard}}), "views");
    std::ofstream(g_dir + "/a-file") << "x";
    expect_error(d.call(pose_request(g_dir + "/a-file", nullptr)), "not a folder");
    expect_error(d.call({{"cmd", "calib-pose"}, {"views", views}}), "needs a board");
    expect_error(d.call(pose_request(views, json{{"objects", 3}})), "sim_scene");
    json typo = pose_request(views, nullptr);
    typo["exposure"] = 4000;
    expect_error(d.call(typo), "unknown field 'exposure'");
    expect_error(d.call({{"cmd", "calib-finish"}, {"views", views}}), "calib-finish:");
    expect_error(d.call({{"cmd", "calib-finish"}, {"views", g_dir}}), "no guided calibration");
    assert_true(d.call({{"cmd", "ping"}}).value("ok", false)); // still alive
}

void test_guided_session(void **) {
    if (!g_daemon)
        skip();
    Daemon &d = *g_daemon;
    const auto t0 = std::chrono::steady_clock::now();
    const std::string views = "guided"; // relative: under output_dir
    const std::string dir = d.out + "/guided";

    // The first pose (the daemon's own sim_scene): found, adds information, kept.
    json r = d.call(pose_request(views, nullptr));
    assert_true(r.value("ok", false));
    assert_string_equal(r.value("event", "").c_str(), "pose");
    assert_true(r.value("found", false));
    assert_true(r.value("adds_information", false));
    assert_true(r.value("kept", false));
    assert_string_equal(r.value("pose", "").c_str(), "pose_01");
    assert_int_equal(r.value("poses", 0), 1);
    assert_false(r.value("enough", true));
    assert_int_equal(r.value("corners", 0), kCols * kRows);
    assert_true(fs::exists(dir + "/pose_01/frame_0000.png"));
    assert_true(fs::exists(dir + "/.patterns/manifest.json"));
    assert_true(fs::exists(dir + "/guided.json"));
    const size_t frames = static_cast<size_t>(
        std::distance(fs::directory_iterator(dir + "/pose_01"), fs::directory_iterator()));
    assert_true(frames > 20); // the calib set: white, black, Gray code + phases along x and y

    // The same pose again: found, but no new information; not kept.
    r = d.call(pose_request(views, scene_json(pose_a())));
    assert_true(r.value("ok", false));
    assert_true(r.value("found", false));
    assert_false(r.value("adds_information", true));
    assert_false(r.value("kept", true));
    assert_true(r["pose"].is_null());
    assert_int_equal(r.value("poses", 0), 1);
    assert_non_null(std::strstr(r.value("message", "").c_str(), "too close to pose 1"));
    assert_int_equal(pose_folders(dir), 1);

    // The board out of view: not found, a one-line error, not kept.
    r = d.call(pose_request(views, scene_json(pose_out_of_view())));
    expect_error(r, "board not found");
    assert_false(r.value("found", true));
    assert_int_equal(r.value("poses", 0), 1);
    assert_int_equal(pose_folders(dir), 1);
    assert_true(fs::exists(dir + "/.rejected/frame_0000.png"));

    // Another board for the same folder is refused.
    json other = pose_request(views, nullptr);
    other["board"] = "checker:9x6:7";
    expect_error(d.call(other), "not checker:9x6:7");

    // Busy: a second request while a pose is being captured.
    {
        int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
        sockaddr_un sa{};
        sa.sun_family = AF_UNIX;
        std::strcpy(sa.sun_path, d.sock.c_str());
        assert_int_equal(::connect(fd, reinterpret_cast<sockaddr *>(&sa), sizeof sa), 0);
        const std::string line = pose_request(views, scene_json(pose_b())).dump() + "\n";
        assert_int_equal(::send(fd, line.data(), line.size(), MSG_NOSIGNAL),
                         static_cast<ssize_t>(line.size()));
        std::string buf;
        json fin, accepted;
        bool refused = false;
        auto end = std::chrono::steady_clock::now() + std::chrono::seconds(60);
        while (fin.is_null() && std::chrono::steady_clock::now() < end) {
            size_t nl;
            while ((nl = buf.find('\n')) != std::string::npos) {
                json j = json::parse(buf.substr(0, nl));
                buf.erase(0, nl + 1);
                if (j.value("event", "") == "accepted" && !refused) {
                    accepted = j;
                    expect_error(d.call(pose_request(views, nullptr)), "busy: calib-pose");
                    expect_error(d.call({{"cmd", "calib-finish"}, {"views", views}}), "busy:");
                    refused = true;
                }
                if (j.value("final", false))
                    fin = j;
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
        ::close(fd);
        assert_true(refused);
        assert_true(fin.value("kept", false));
        assert_string_equal(fin.value("pose", "").c_str(), "pose_02");
    }

    // A restarted daemon carries on from the folder: pose A is still known.
    d.stop();
    d.start();
    r = d.call(pose_request(views, scene_json(pose_a())));
    assert_true(r.value("found", false));
    assert_false(r.value("kept", true));
    assert_int_equal(r.value("poses", 0), 2);

    // The command line adds three more poses and calibrates.
    std::string scenes;
    for (size_t i = 0; i < more_poses().size(); ++i)
        scenes += (i ? "," : "") + write_scene("more" + std::to_string(i), more_poses()[i]);
    const std::string cmd = std::string(kCli) + " calibrate --guided --socket " + d.sock +
                            " --board " + kBoard + " --views " + dir + " --poses 3 --sim-scenes " +
                            scenes + " 2>&1";
    FILE *p = ::popen(cmd.c_str(), "r");
    assert_non_null(p);
    std::string out;
    char buf[4096];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, p)) > 0)
        out.append(buf, n);
    const int st = ::pclose(p);
    std::fprintf(stderr, "%s", out.c_str());
    assert_int_equal(st, 0);
    assert_non_null(std::strstr(out.c_str(), "capture 3: pose_05"));
    assert_non_null(std::strstr(out.c_str(), "calibrated from 5 of 5 views"));
    assert_int_equal(pose_folders(dir), 5);
    assert_true(fs::exists(dir + "/calib.yml"));
    assert_true(fs::exists(dir + "/calib_report.json"));

    // calib-finish through the socket: the figures.
    r = d.call({{"cmd", "calib-finish"}, {"views", views}, {"out", "again.yml"}});
    assert_true(r.value("ok", false));
    assert_string_equal(r.value("event", "").c_str(), "calibrated");
    assert_string_equal(r.value("out", "").c_str(), (dir + "/again.yml").c_str());
    assert_int_equal(r.value("views_used", 0), 5);
    const double cam = r.value("camera_rms_px", 99.0), proj = r.value("projector_rms_px", 99.0);
    const double base = r.value("baseline_mm", 0.0);
    std::fprintf(stderr, "guided: camera rms %.3f px, projector rms %.3f px, baseline %.2f mm\n",
                 cam, proj, base);
    assert_true(cam > 0 && cam < 0.5);
    assert_true(proj > 0 && proj < 1.0);
    const geometry::Calibration truth = scan::bench_rig(320, 240);
    assert_true(std::fabs(base - cv::norm(truth.T)) < 0.05 * cv::norm(truth.T));
    const geometry::Calibration got = geometry::load_calibration(dir + "/again.yml");
    assert_true(std::fabs(got.camera.K(0, 0) / truth.camera.K(0, 0) - 1) < 0.05);
    assert_int_equal(got.camera.width, 320);
    std::fprintf(stderr, "guided session: %.1f s\n",
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_errors),
        cmocka_unit_test(test_guided_session),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
