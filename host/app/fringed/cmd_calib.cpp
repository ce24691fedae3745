// Control socket commands of a guided calibration: `calib-pose` (capture and check one board
// pose) and `calib-finish` (calibrate from the kept poses). See "Guided calibration" in the
// daemon README.
#include "calib/guided.hpp"
#include "core/json_text.hpp"
#include "daemon/command.hpp"
#include "daemon/daemon.hpp"
#include "daemon/log.hpp"
#include "daemon/reply.hpp"
#include "scan/job.hpp"

#include <filesystem>
#include <memory>

using nlohmann::json;
using namespace fringe;
using namespace fringe::daemon;
namespace fs = std::filesystem;

namespace {

// The folder of a calib request: relative names are under output_dir.
std::string views_dir(const Daemon &d, const json &req) {
    if (!req.contains("views") || !req["views"].is_string() ||
        req["views"].get<std::string>().empty())
        throw Error("needs \"views\": the folder of the calibration poses");
    fs::path dir(req["views"].get<std::string>());
    if (dir.is_relative())
        dir = fs::path(d.config().output_dir) / dir;
    return dir.lexically_normal().string();
}

std::string board_of(const json &req) {
    if (req.contains("board") && !req["board"].is_string())
        throw Error("'board' must be a string such as checker:9x6:7");
    return req.value("board", std::string());
}

// An optional integer field in lo..hi.
void integer(const json &req, const char *k, int &v, int lo, int hi) {
    if (!req.contains(k))
        return;
    if (!req[k].is_number_integer() || req[k].get<long long>() < lo || req[k].get<long long>() > hi)
        throw Error(std::string("'") + k + "' must be an integer in " + std::to_string(lo) + ".." +
                    std::to_string(hi));
    v = req[k].get<int>();
}

// An optional boolean field.
void flag(const json &req, const char *k, bool &v) {
    if (!req.contains(k))
        return;
    if (!req[k].is_boolean())
        throw Error(std::string("'") + k + "' must be true or false");
    v = req[k].get<bool>();
}

// A request's sim_scene: a scene object (render/README.md) or the path of a scene file.
render::Scene sim_scene(const json &j) {
    if (j.is_string())
        return render::load_scene(j.get<std::string>());
    if (j.is_object())
        return render::parse_scene(json_text(j), "sim_scene");
    throw Error("sim_scene must be a scene object or the path of a scene file");
}

// --- calib-pose ---

const char *const kCaptureFields[] = {"exposure_us", "period_us",        "dead_time_us",
                                      "max_retries", "frame_timeout_ms", "require_strobe"};

struct PoseJob {
    std::string dir; // the views folder, as the request names it
    calib::GuidedSession session;
    std::shared_ptr<render::Scene> scene;
    scan::ScanRequest capture;
    calib::PoseCheckParams check;
};

// Everything checked before anything is touched; throws fringe::Error.
PoseJob pose_job(Daemon &d, const json &req) {
    PoseJob job;
    job.dir = views_dir(d, req);
    const std::string board = board_of(req);
    if (!board.empty())
        calib::parse_board(board); // a bad spec before anything is touched
    integer(req, "min_poses", job.check.calib.min_views, 3, 1000);
    json r = json::object();
    for (const char *k : kCaptureFields)
        if (req.contains(k))
            r[k] = req[k];
    apply_scan_defaults(r, d.config());
    job.capture = scan::request_from_json(r);
    if (req.contains("sim_scene"))
        job.scene = std::make_shared<render::Scene>(sim_scene(req["sim_scene"]));
    scan::Scanner *scanner = d.ensure_scanner();
    if (!scanner)
        throw Error("scanner unavailable: " + d.scanner_error());
    if (job.scene && !scanner->sim_camera())
        throw Error("sim_scene: the camera is " + d.config().scanner.camera +
                    ", not the sim camera (sim only)");
    const auto &pj = scanner->calibration().projector;
    job.session = calib::open_guided(job.dir, board, pj.width, pj.height);
    return job;
}

// The final line of a pose whose capture succeeded.
json pose_checked(int id, const calib::GuidedPoseResult &g, json fin) {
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
        fin["error"] =
            "calib-pose: board not found: " + one_line(g.check.message) + " (pose not kept)";
    log(kInfo, "calib-pose " + std::to_string(id) + ": " +
                   (g.kept ? g.name + " kept: " : std::string("not kept: ")) + g.check.message +
                   " (" + std::to_string(g.poses) + " poses)");
    return fin;
}

json run_pose(Daemon &d, const PoseJob &job, int id, const Daemon::ProgressFn &say) {
    calib::GuidedSession s = job.session;
    scan::Scanner &scanner = *d.scanner();
    if (job.scene) {
        say({"prepare", 0, 0, "sim scene"});
        scanner.set_sim_scene(*job.scene);
    }
    say({"prepare", 0, 0, "patterns"});
    const std::vector<cv::Mat> images = patterns::render_patterns(s.set);
    scan::ScanEnv env = scanner.env();
    scan::CaptureResult cap =
        scan::capture_patterns(images, job.capture, env, say, d.cancel_flag());
    json fin = {{"event", "pose"}, {"views", s.dir}};
    if (!cap.ok) {
        fin["ok"] = false;
        fin["cancelled"] = cap.cancelled;
        fin["error"] = "calib-pose: " + one_line(cap.error);
        fin["capture"] = cap.capture;
        log(cap.cancelled ? kWarning : kErr, "calib-pose " + std::to_string(id) + ": " + cap.error);
        return fin;
    }
    say({"check", 0, 0, "board"});
    return pose_checked(id, calib::add_guided_pose(s, cap.frames, job.check), fin);
}

json calib_pose(Daemon &d, const Call &call) {
    PoseJob job;
    try {
        job = pose_job(d, call.req);
    } catch (const std::exception &e) {
        return refusal("calib-pose: " + std::string(e.what()));
    }
    return d.start_job(
        call.client, "calib-pose", job.dir,
        [&d, job](int id, const Daemon::ProgressFn &say) { return run_pose(d, job, id, say); });
}

// --- calib-finish ---

struct FinishJob {
    calib::GuidedSession session;
    calib::CalibParams params;
    std::string out;
};

FinishJob finish_job(Daemon &d, const json &req) {
    FinishJob job;
    const std::string dir = views_dir(d, req);
    job.session = calib::load_guided(dir, board_of(req));
    integer(req, "min_views", job.params.min_views, 3, 1000);
    integer(req, "window", job.params.window, 3, 100);
    flag(req, "k3", job.params.estimate_k3);
    bool fix = false;
    flag(req, "fix_intrinsics", fix);
    job.params.refine_intrinsics = !fix;
    job.out = (fs::path(dir) / "calib.yml").string();
    if (req.contains("out")) {
        if (!req["out"].is_string() || req["out"].get<std::string>().empty())
            throw Error("'out' must be a file name");
        fs::path o(req["out"].get<std::string>());
        job.out = (o.is_relative() ? fs::path(dir) / o : o).lexically_normal().string();
    }
    std::error_code ec;
    if (!fs::is_directory(fs::path(job.out).parent_path(), ec))
        throw Error(fs::path(job.out).parent_path().string() + ": no such folder for 'out'");
    return job;
}

json run_finish(const FinishJob &job, int id, const Daemon::ProgressFn &say) {
    say({"calibrate", 0, static_cast<int>(job.session.poses.size()), ""});
    calib::CalibResult r;
    try {
        r = calib::finish_guided(job.session, job.out, job.params);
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
    log(kInfo,
        cv::format("calib-finish %d: %d of %zu views, camera rms %.3f px, "
                   "projector rms %.3f px -> %s",
                   id, used, r.views.size(), r.camera_rms, r.projector_rms, job.out.c_str()));
    return {{"event", "calibrated"},
            {"ok", true},
            {"out", job.out},
            {"report", (fs::path(job.out).parent_path() / "calib_report.json").string()},
            {"camera_rms_px", r.camera_rms},
            {"projector_rms_px", r.projector_rms},
            {"stereo_rms_px", r.stereo_rms},
            {"baseline_mm", cv::norm(r.calib.T)},
            {"normal_spread_deg", r.normal_spread_deg},
            {"views_used", used},
            {"views", r.views.size()},
            {"rejected", rejected}};
}

json calib_finish(Daemon &d, const Call &call) {
    FinishJob job;
    try {
        job = finish_job(d, call.req);
    } catch (const std::exception &e) {
        return refusal("calib-finish: " + std::string(e.what()));
    }
    return d.start_job(
        call.client, "calib-finish", job.out,
        [job](int id, const Daemon::ProgressFn &say) { return run_finish(job, id, say); });
}

Registration pose_reg({"calib-pose", true,
                       std::set<std::string>{"views", "board", "sim_scene", "min_poses",
                                             "exposure_us", "period_us", "dead_time_us",
                                             "max_retries", "frame_timeout_ms", "require_strobe"},
                       calib_pose});
Registration finish_reg({"calib-finish", true,
                         std::set<std::string>{"views", "board", "out", "min_views", "window", "k3",
                                               "fix_intrinsics"},
                         calib_finish});

} // namespace
