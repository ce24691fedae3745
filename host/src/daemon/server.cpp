// The fringed control server: see server.hpp and README.md.
#include "daemon/server.hpp"

#include "calib/guided.hpp"
#include "core/json_text.hpp"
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
#include <set>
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

// Error text on one line (OpenCV and multi-view messages may hold line breaks).
std::string one_line(std::string s) {
    for (auto &ch : s)
        if (ch == '\n' || ch == '\r')
            ch = ' ';
    return s;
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
    std::string job = "scan"; // the running (or last) job: scan, calib-pose, calib-finish
    std::mutex mutex;         // events, progress, last_result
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

    // Every reply goes out here; json_text cannot throw over bytes that are not UTF-8.
    void send(Conn &c, const json &j) {
        c.out += json_text(j) + "\n";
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
        if (busy)
            j["job"] = job;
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
        if (busy)
            return refuse(c, busy_error());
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
        const std::string out = sr.out_dir;
        start_job(c, "scan", out, [this, sr](int id, const ProgressFn &on_progress) {
            scan::ScanEnv env = scanner->env();
            scan::ScanResult res = scan::run_scan(sr, env, on_progress, &cancel);
            json fin = {{"event", "finished"},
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
            std::lock_guard<std::mutex> lk(mutex);
            last_result = fin;
            last_result["id"] = id;
            return fin;
        });
    }

    using ProgressFn = std::function<void(const scan::ScanProgress &)>;

    // Runs `work` in the worker thread as job `kind`: "accepted" to the requester now, then its
    // progress lines and the final line `work` returns (an exception becomes ok false + error).
    void start_job(Conn &c, const std::string &kind, const std::string &out,
                   std::function<json(int id, const ProgressFn &)> work) {
        if (worker.joinable())
            worker.join();
        const int id = ++scan_id;
        busy = true;
        cancel = false;
        job = kind;
        {
            std::lock_guard<std::mutex> lk(mutex);
            progress = {{"id", id}, {"job", kind}, {"stage", "prepare"}, {"out", out}};
        }
        send(c, {{"ok", true}, {"event", "accepted"}, {"id", id}, {"job", kind}, {"out", out}});
        log(kInfo, kind + " " + std::to_string(id) + " -> " + out);
        int requester = c.fd;
        worker = std::thread([this, id, kind, out, requester, work] {
            auto on_progress = [&](const scan::ScanProgress &p) {
                json ev = {{"event", "progress"}, {"id", id},         {"stage", p.stage},
                           {"done", p.done},      {"total", p.total}, {"detail", p.detail}};
                if (kind != "scan")
                    ev["job"] = kind;
                std::lock_guard<std::mutex> lk(mutex);
                progress = ev;
                progress["out"] = out;
                progress["job"] = kind;
                ev["to"] = requester;
                events.push_back(ev);
            };
            json fin;
            try {
                fin = work(id, on_progress);
            } catch (const std::exception &e) {
                fin = {{"ok", false}, {"error", one_line(e.what())}};
                log(kErr, kind + " " + std::to_string(id) + ": " + fin["error"].get<std::string>());
            } catch (...) {
                fin = {{"ok", false}, {"error", "internal error: unknown exception"}};
                log(kErr, kind + " " + std::to_string(id) + ": unknown exception");
            }
            if (!fin.contains("event"))
                fin["event"] = "finished";
            fin["final"] = true;
            fin["id"] = id;
            {
                std::lock_guard<std::mutex> lk(mutex);
                fin["to"] = requester;
                events.push_back(fin);
            }
            busy = false;
            std::uint64_t one = 1;
            ssize_t w = ::write(wake_fd, &one, sizeof one);
            (void)w;
        });
    }

    void refuse(Conn &c, const std::string &error) {
        send(c, {{"ok", false}, {"final", true}, {"error", one_line(error)}});
    }

    std::string busy_error() const {
        return "busy: " + job + " " + std::to_string(scan_id) + " is running";
    }

    // The folder of a calib request: relative names are under output_dir.
    std::string views_dir(const json &req) {
        if (!req.contains("views") || !req["views"].is_string() ||
            req["views"].get<std::string>().empty())
            throw Error("needs \"views\": the folder of the calibration poses");
        fs::path d(req["views"].get<std::string>());
        if (d.is_relative())
            d = fs::path(cfg.output_dir) / d;
        return d.lexically_normal().string();
    }

    static void check_fields(const json &req, const std::set<std::string> &known,
                             const std::string &cmd) {
        for (auto it = req.begin(); it != req.end(); ++it)
            if (!known.count(it.key())) {
                std::string list;
                for (const auto &k : known)
                    if (k != "cmd")
                        list += (list.empty() ? "" : ", ") + k;
                throw Error("unknown field '" + it.key() + "' (" + cmd + " takes " + list + ")");
            }
    }

    // `calib-pose`: one board pose of a guided calibration (daemon README).
    void start_calib_pose(Conn &c, const json &req) {
        if (busy)
            return refuse(c, busy_error());
        std::string dir;
        calib::GuidedSession session;
        std::shared_ptr<render::Scene> scene;
        scan::ScanRequest sr;
        calib::PoseCheckParams pp;
        try {
            check_fields(req,
                         {"cmd", "views", "board", "sim_scene", "min_poses", "exposure_us",
                          "period_us", "dead_time_us", "max_retries", "frame_timeout_ms",
                          "require_strobe"},
                         "calib-pose");
            dir = views_dir(req);
            if (req.contains("board") && !req["board"].is_string())
                throw Error("'board' must be a string such as checker:9x6:7");
            const std::string board = req.value("board", std::string());
            if (!board.empty())
                calib::parse_board(board); // a bad spec before anything is touched
            if (req.contains("min_poses")) {
                if (!req["min_poses"].is_number_integer() ||
                    req["min_poses"].get<long long>() < 3 ||
                    req["min_poses"].get<long long>() > 1000)
                    throw Error("'min_poses' must be an integer in 3..1000");
                pp.calib.min_views = req["min_poses"].get<int>();
            }
            json r = json::object();
            for (const char *k : {"exposure_us", "period_us", "dead_time_us", "max_retries",
                                  "frame_timeout_ms", "require_strobe"})
                if (req.contains(k))
                    r[k] = req[k];
            if (!r.contains("exposure_us"))
                r["exposure_us"] = cfg.exposure_us;
            if (!r.contains("max_retries"))
                r["max_retries"] = cfg.max_retries;
            sr = scan::request_from_json(r);
            if (req.contains("sim_scene"))
                scene = std::make_shared<render::Scene>(sim_scene(req["sim_scene"]));
            if (!ensure_scanner())
                throw Error("scanner unavailable: " + scanner_error);
            if (scene && !scanner->sim_camera())
                throw Error("sim_scene: the camera is " + cfg.scanner.camera +
                            ", not the sim camera (sim only)");
            const auto &pj = scanner->calibration().projector;
            session = calib::open_guided(dir, board, pj.width, pj.height);
        } catch (const std::exception &e) {
            return refuse(c, "calib-pose: " + std::string(e.what()));
        }
        start_job(
            c, "calib-pose", dir, [this, session, scene, sr, pp](int id, const ProgressFn &say) {
                calib::GuidedSession s = session;
                if (scene) {
                    say({"prepare", 0, 0, "sim scene"});
                    scanner->set_sim_scene(*scene);
                }
                say({"prepare", 0, 0, "patterns"});
                const std::vector<cv::Mat> images = patterns::render_patterns(s.set);
                scan::ScanEnv env = scanner->env();
                scan::CaptureResult cap = scan::capture_patterns(images, sr, env, say, &cancel);
                json fin = {{"event", "pose"}, {"views", s.dir}};
                if (!cap.ok) {
                    fin["ok"] = false;
                    fin["cancelled"] = cap.cancelled;
                    fin["error"] = "calib-pose: " + one_line(cap.error);
                    fin["capture"] = cap.capture;
                    log(cap.cancelled ? kWarning : kErr,
                        "calib-pose " + std::to_string(id) + ": " + cap.error);
                    return fin;
                }
                say({"check", 0, 0, "board"});
                const calib::GuidedPoseResult g = calib::add_guided_pose(s, cap.frames, pp);
                fin["ok"] = g.check.found;
                fin["found"] = g.check.found;
                fin["adds_information"] = g.check.found && g.check.adds_information;
                fin["kept"] = g.kept;
                fin["pose"] = g.kept ? json(g.name) : json(nullptr);
                fin["message"] = one_line(g.check.message);
                fin["corners"] = g.check.corners;
                fin["projector_corners"] = g.check.projector_corners;
                fin["poses"] = g.poses;
                fin["enough"] = g.enough;
                fin["enough_message"] = g.enough_message;
                if (!g.check.found)
                    fin["error"] = "calib-pose: board not found: " + one_line(g.check.message) +
                                   " (pose not kept)";
                log(kInfo, "calib-pose " + std::to_string(id) + ": " +
                               (g.kept ? g.name + " kept: " : std::string("not kept: ")) +
                               g.check.message + " (" + std::to_string(g.poses) + " poses)");
                return fin;
            });
    }

    // `calib-finish`: calibrates from the kept poses of a guided calibration.
    void start_calib_finish(Conn &c, const json &req) {
        if (busy)
            return refuse(c, busy_error());
        calib::GuidedSession session;
        calib::CalibParams p;
        std::string out;
        try {
            check_fields(
                req,
                {"cmd", "views", "board", "out", "min_views", "window", "k3", "fix_intrinsics"},
                "calib-finish");
            const std::string dir = views_dir(req);
            if (req.contains("board") && !req["board"].is_string())
                throw Error("'board' must be a string such as checker:9x6:7");
            session = calib::load_guided(dir, req.value("board", std::string()));
            auto integer = [&](const char *k, int &v, int lo, int hi) {
                if (!req.contains(k))
                    return;
                if (!req[k].is_number_integer() || req[k].get<long long>() < lo ||
                    req[k].get<long long>() > hi)
                    throw Error(std::string("'") + k + "' must be an integer in " +
                                std::to_string(lo) + ".." + std::to_string(hi));
                v = req[k].get<int>();
            };
            auto flag = [&](const char *k, bool &v) {
                if (!req.contains(k))
                    return;
                if (!req[k].is_boolean())
                    throw Error(std::string("'") + k + "' must be true or false");
                v = req[k].get<bool>();
            };
            integer("min_views", p.min_views, 3, 1000);
            integer("window", p.window, 3, 100);
            flag("k3", p.estimate_k3);
            bool fix = false;
            flag("fix_intrinsics", fix);
            p.refine_intrinsics = !fix;
            out = (fs::path(dir) / "calib.yml").string();
            if (req.contains("out")) {
                if (!req["out"].is_string() || req["out"].get<std::string>().empty())
                    throw Error("'out' must be a file name");
                fs::path o(req["out"].get<std::string>());
                out = (o.is_relative() ? fs::path(dir) / o : o).lexically_normal().string();
            }
            std::error_code ec;
            if (!fs::is_directory(fs::path(out).parent_path(), ec))
                throw Error(fs::path(out).parent_path().string() + ": no such folder for 'out'");
        } catch (const std::exception &e) {
            return refuse(c, "calib-finish: " + std::string(e.what()));
        }
        start_job(c, "calib-finish", out, [this, session, p, out](int id, const ProgressFn &say) {
            say({"calibrate", 0, static_cast<int>(session.poses.size()), ""});
            calib::CalibResult r;
            try {
                r = calib::finish_guided(session, out, p);
            } catch (const std::exception &e) {
                throw Error("calib-finish: " + std::string(e.what()));
            }
            int used = 0;
            json rejected = json::array();
            for (const auto &v : r.views) {
                used += v.used;
                if (!v.used)
                    rejected.push_back({{"view", v.name}, {"reason", one_line(v.reason)}});
            }
            json fin = {{"event", "calibrated"},
                        {"ok", true},
                        {"out", out},
                        {"report", (fs::path(out).parent_path() / "calib_report.json").string()},
                        {"camera_rms_px", r.camera_rms},
                        {"projector_rms_px", r.projector_rms},
                        {"stereo_rms_px", r.stereo_rms},
                        {"baseline_mm", cv::norm(r.calib.T)},
                        {"normal_spread_deg", r.normal_spread_deg},
                        {"views_used", used},
                        {"views", r.views.size()},
                        {"rejected", rejected}};
            log(kInfo,
                cv::format("calib-finish %d: %d of %zu views, camera rms %.3f px, "
                           "projector rms %.3f px -> %s",
                           id, used, r.views.size(), r.camera_rms, r.projector_rms, out.c_str()));
            return fin;
        });
    }

    // A request's sim_scene: a scene object (render/README.md) or the path of a scene file.
    static render::Scene sim_scene(const json &j) {
        if (j.is_string())
            return render::load_scene(j.get<std::string>());
        if (j.is_object())
            return render::parse_scene(json_text(j), "sim_scene");
        throw Error("sim_scene must be a scene object or the path of a scene file");
    }

    // One request line. Whatever a handler throws becomes an error reply: no client input can
    // end the daemon.
    void handle_line(Conn &c, const std::string &line) {
        try {
            dispatch(c, line);
        } catch (const std::exception &e) {
            log(kErr, std::string("request failed: ") + one_line(e.what()));
            refuse(c, std::string("internal error: ") + e.what());
        } catch (...) {
            log(kErr, "request failed: unknown exception");
            refuse(c, "internal error: unknown exception");
        }
    }

    void dispatch(Conn &c, const std::string &line) {
        if (line.find('\0') != std::string::npos) // the JSON parser would stop at it
            return refuse(c, "bad request: the line holds a NUL byte");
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
        } else if (cmd == "calib-pose") {
            start_calib_pose(c, req);
        } else if (cmd == "calib-finish") {
            start_calib_finish(c, req);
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
                send(c, {{"ok", false}, {"final", true}, {"error", busy_error()}});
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
                                   "' (ping, status, devices, scan, calib-pose, calib-finish, "
                                   "cancel, watch, result, reset-controller)"}});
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
                } else if (c.close_after_write) {
                    // After "request line too long": the rest of that line is not a request.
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
