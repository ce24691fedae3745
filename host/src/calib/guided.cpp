// Guided calibration capture: see guided.hpp.
#include "calib/guided.hpp"

#include "core/error.hpp"
#include "core/json_text.hpp"
#include "io/outputs.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace fringe::calib {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char *kState = "guided.json";
constexpr const char *kPatterns = ".patterns";
constexpr const char *kRejected = ".rejected";

std::string read_all(const std::string &path) {
    std::ifstream in(path);
    if (!in)
        throw Error(path + ": cannot read");
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

json pose_json(const GuidedPose &g) {
    return {{"name", g.name},
            {"normal", {g.pose.normal[0], g.pose.normal[1], g.pose.normal[2]}},
            {"centre", {g.pose.centre.x, g.pose.centre.y}},
            {"extent_px", g.pose.extent_px},
            {"corners", g.corners},
            {"projector_corners", g.projector_corners},
            {"message", g.message}};
}

GuidedPose pose_from_json(const json &j, const std::string &where) {
    try {
        GuidedPose g;
        g.name = j.at("name").get<std::string>();
        const auto &n = j.at("normal");
        g.pose.normal = {n.at(0).get<double>(), n.at(1).get<double>(), n.at(2).get<double>()};
        const auto &c = j.at("centre");
        g.pose.centre = {c.at(0).get<double>(), c.at(1).get<double>()};
        g.pose.extent_px = j.at("extent_px").get<double>();
        g.corners = j.value("corners", 0);
        g.projector_corners = j.value("projector_corners", 0);
        g.message = j.value("message", std::string());
        if (g.name.rfind("pose_", 0) != 0 || g.name.find('/') != std::string::npos)
            throw Error("bad pose name '" + g.name + "'");
        return g;
    } catch (const std::exception &e) {
        throw Error(where + ": a pose entry is malformed (" + e.what() + ")");
    }
}

void save_state(const GuidedSession &s) {
    json j;
    j["version"] = 1;
    j["board"] = board_to_string(s.board);
    j["projector"] = {s.set.width, s.set.height};
    j["camera"] = {s.camera.width, s.camera.height};
    json poses = json::array();
    for (const auto &g : s.poses)
        poses.push_back(pose_json(g));
    j["poses"] = poses;
    const std::string path = s.state_path(), tmp = path + ".tmp";
    io::write_text(tmp, json_text(j, 2) + "\n");
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec)
        throw Error(path + ": cannot write (" + ec.message() + ")");
}

int pose_number(const std::string &name) {
    if (name.rfind("pose_", 0) != 0)
        return -1;
    const std::string d = name.substr(5);
    if (d.empty() || d.find_first_not_of("0123456789") != std::string::npos)
        return -1;
    return std::atoi(d.c_str());
}

std::string pose_name(int k) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "pose_%02d", k);
    return buf;
}

// The session's set and board against what a request asks for.
void check_board(const GuidedSession &s, const std::string &board) {
    if (board.empty())
        return;
    const BoardSpec b = parse_board(board);
    if (board_to_string(b) != board_to_string(s.board))
        throw Error(s.dir + " holds poses of board " + board_to_string(s.board) + ", not " +
                    board_to_string(b) + " (use that board or a new folder)");
}

GuidedSession load_existing(const std::string &dir) {
    GuidedSession s;
    s.dir = fs::path(dir).lexically_normal().string();
    const std::string where = s.state_path();
    json j;
    try {
        j = json::parse(read_all(where));
    } catch (const json::exception &e) {
        throw Error(where + ": not JSON (" + e.what() + ")");
    }
    if (!j.is_object() || j.value("version", 0) != 1 || !j.contains("board") ||
        !j["board"].is_string() || !j.contains("poses") || !j["poses"].is_array())
        throw Error(where + ": not a guided calibration state (version 1, board, poses)");
    s.board = parse_board(j["board"].get<std::string>());
    if (j.contains("camera") && j["camera"].is_array() && j["camera"].size() == 2)
        s.camera = {j["camera"][0].get<int>(), j["camera"][1].get<int>()};
    s.set = load_calib_set(s.patterns_dir());
    for (const auto &p : j["poses"])
        s.poses.push_back(pose_from_json(p, where));
    // Reconcile with the folders on disk.
    bool changed = false;
    std::vector<GuidedPose> listed;
    for (const auto &g : s.poses) {
        if (fs::is_directory(fs::path(s.dir) / g.name))
            listed.push_back(g);
        else
            changed = true;
    }
    s.poses = listed;
    std::vector<std::string> unlisted;
    std::error_code ec;
    for (const auto &e : fs::directory_iterator(s.dir, ec)) {
        const std::string name = e.path().filename().string();
        if (!e.is_directory() || pose_number(name) < 0)
            continue;
        if (std::none_of(s.poses.begin(), s.poses.end(),
                         [&](const GuidedPose &g) { return g.name == name; }))
            unlisted.push_back(name);
    }
    std::sort(unlisted.begin(), unlisted.end());
    const int count = patterns::expected_frames(s.set, where);
    for (const auto &name : unlisted) {
        std::vector<PoseSummary> prev;
        for (const auto &g : s.poses)
            prev.push_back(g.pose);
        PoseCheck pc;
        try {
            pc = check_pose(io::load_frames((fs::path(s.dir) / name).string(), count), s.set,
                            s.board, prev);
        } catch (const Error &e) {
            pc.message = e.what();
        }
        if (!pc.found) { // not a usable pose: out of the views
            const fs::path rej = fs::path(s.dir) / kRejected;
            fs::create_directories(rej, ec);
            fs::remove_all(rej / name, ec);
            fs::rename(fs::path(s.dir) / name, rej / name, ec);
            if (ec)
                throw Error((fs::path(s.dir) / name).string() + ": unusable (" + pc.message +
                            ") and cannot be moved to " + rej.string());
        } else
            s.poses.push_back({name, pc.pose, pc.corners, pc.projector_corners, pc.message});
        changed = true;
    }
    std::sort(s.poses.begin(), s.poses.end(),
              [](const GuidedPose &a, const GuidedPose &b) { return a.name < b.name; });
    if (changed)
        save_state(s);
    return s;
}

} // namespace

std::string GuidedSession::patterns_dir() const {
    return (fs::path(dir) / kPatterns).string();
}

std::string GuidedSession::state_path() const {
    return (fs::path(dir) / kState).string();
}

GuidedSession load_guided(const std::string &dir, const std::string &board) {
    std::error_code ec;
    if (!fs::is_directory(dir, ec))
        throw Error(dir + ": no such folder of guided calibration poses");
    if (!fs::exists(fs::path(dir) / kState, ec))
        throw Error(dir + ": no guided calibration here (no " + kState + ")");
    GuidedSession s = load_existing(dir);
    check_board(s, board);
    return s;
}

GuidedSession open_guided(const std::string &dir, const std::string &board, int projector_w,
                          int projector_h, const CalibSetOptions &opt) {
    if (dir.empty())
        throw Error("no folder of calibration poses given");
    std::error_code ec;
    if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
        throw Error(dir + ": exists and is not a folder");
    const patterns::PatternSet want = make_calib_set(projector_w, projector_h, opt);
    if (fs::exists(fs::path(dir) / kState, ec)) {
        GuidedSession s = load_guided(dir, board);
        if (calib_manifest_json(s.set) != calib_manifest_json(want))
            throw Error(s.patterns_dir() + " is the calib set of a " + std::to_string(s.set.width) +
                        "x" + std::to_string(s.set.height) + " projector, not of this " +
                        std::to_string(projector_w) + "x" + std::to_string(projector_h) +
                        " one (use a new folder)");
        return s;
    }
    if (board.empty())
        throw Error(dir + ": a new guided calibration needs a board (checker:COLSxROWS:SQUARE_MM "
                          "or charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT])");
    GuidedSession s;
    s.board = parse_board(board);
    s.dir = fs::path(dir).lexically_normal().string();
    fs::create_directories(s.dir, ec);
    if (ec)
        throw Error(s.dir + ": cannot create (" + ec.message() + ")");
    for (const auto &e : fs::directory_iterator(s.dir, ec))
        if (e.is_directory() && pose_number(e.path().filename().string()) >= 0)
            throw Error(s.dir + " already holds pose folders but no " + std::string(kState) +
                        " (not a guided calibration; use a new folder)");
    s.set = want;
    const std::string pat = s.patterns_dir(),
                      tmp = (fs::path(s.dir) / ".patterns.partial").string();
    fs::remove_all(tmp, ec);
    write_calib_set(s.set, tmp);
    fs::remove_all(pat, ec);
    fs::rename(tmp, pat, ec);
    if (ec)
        throw Error(pat + ": cannot write (" + ec.message() + ")");
    save_state(s);
    return s;
}

bool enough_poses(const GuidedSession &s, const CalibParams &p, std::string *message) {
    const int n = static_cast<int>(s.poses.size());
    double spread = 0;
    for (size_t i = 0; i < s.poses.size(); ++i)
        for (size_t j = i + 1; j < s.poses.size(); ++j) {
            const double c = s.poses[i].pose.normal.dot(s.poses[j].pose.normal);
            spread = std::max(spread, std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / CV_PI);
        }
    std::string m;
    bool ok = false;
    if (n < p.min_views)
        m = std::to_string(p.min_views - n) + " more pose(s) needed";
    else if (spread < p.min_normal_spread_deg)
        m = cv::format("the board normals are within %.1f deg: tilt the board", spread);
    else {
        ok = true;
        m = "enough to calibrate";
    }
    if (message)
        *message = m;
    return ok;
}

GuidedPoseResult add_guided_pose(GuidedSession &s, const io::FrameStack &frames,
                                 const PoseCheckParams &p) {
    GuidedPoseResult r;
    std::vector<PoseSummary> prev;
    for (const auto &g : s.poses)
        prev.push_back(g.pose);
    if (!frames.frames.empty() && s.camera.area() > 0 && frames.frames[0].size() != s.camera)
        throw Error("the camera delivers " + std::to_string(frames.frames[0].cols) + "x" +
                    std::to_string(frames.frames[0].rows) + " but the poses in " + s.dir + " are " +
                    std::to_string(s.camera.width) + "x" + std::to_string(s.camera.height) +
                    " (use a new folder)");
    r.check = check_pose(frames, s.set, s.board, prev, p);
    std::error_code ec;
    if (r.check.found && r.check.adds_information) {
        int next = 1;
        for (const auto &e : fs::directory_iterator(s.dir, ec))
            next = std::max(next, pose_number(e.path().filename().string()) + 1);
        r.name = pose_name(next);
        const fs::path final_dir = fs::path(s.dir) / r.name;
        const fs::path partial = fs::path(s.dir) / ("." + r.name + ".partial");
        fs::remove_all(partial, ec);
        io::write_frames(partial.string(), frames.frames);
        fs::rename(partial, final_dir, ec);
        if (ec)
            throw Error(final_dir.string() + ": cannot write (" + ec.message() + ")");
        s.poses.push_back(
            {r.name, r.check.pose, r.check.corners, r.check.projector_corners, r.check.message});
        if (s.camera.area() == 0 && !frames.frames.empty())
            s.camera = frames.frames[0].size();
        save_state(s);
        r.kept = true;
    } else {
        // Kept out of the views, but at hand for a look at what the camera saw.
        const fs::path rej = fs::path(s.dir) / kRejected;
        fs::remove_all(rej, ec);
        io::write_frames(rej.string(), frames.frames);
    }
    r.poses = static_cast<int>(s.poses.size());
    r.enough = enough_poses(s, p.calib, &r.enough_message);
    return r;
}

CalibResult finish_guided(const GuidedSession &s, const std::string &out, const CalibParams &p) {
    const std::string path = out.empty() ? (fs::path(s.dir) / "calib.yml").string() : out;
    return run_calibration(s.board, s.patterns_dir(), s.dir, path, p, nullptr);
}

} // namespace fringe::calib
