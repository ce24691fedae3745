// Guided calibration capture: a folder that grows pose by pose (the daemon's calib-pose
// request), checked live by check_pose() against the poses kept so far, and calibrated at the
// end (calib-finish) with run_calibration(). The folder is the whole state, so a restarted
// daemon or a new session carries on where the last one stopped:
//
//   DIR/guided.json          board, projector and camera size, one summary per kept pose
//   DIR/.patterns/           the calib set (manifest.json + pattern images), made once
//   DIR/pose_NN/             frame_NNNN.png of every kept pose (what `fringe calibrate` reads)
//   DIR/.rejected/           the frames of the last pose that was not kept (for inspection)
//
// Only poses whose board was found and that add information land in pose_NN, so
// `fringe calibrate --board SPEC --patterns DIR/.patterns --views DIR` sees exactly those
// (folders starting with '.' are not views). Layout and rules: host/src/calib/README.md.
#pragma once

#include "calib/calibrate.hpp"
#include "calib/capture_set.hpp"

#include <string>
#include <vector>

namespace fringe::calib {

struct GuidedPose {
    std::string name; // pose_NN
    PoseSummary pose;
    int corners = 0, projector_corners = 0;
    std::string message;
};

struct GuidedSession {
    std::string dir;
    BoardSpec board;
    patterns::PatternSet set; // the calib set of the projector
    cv::Size camera{0, 0};    // of the first kept pose (0 x 0: none yet)
    std::vector<GuidedPose> poses;
    std::string patterns_dir() const;
    std::string state_path() const; // DIR/guided.json
};

// Opens the folder, creating it (with .patterns and guided.json) when it holds no session yet.
// `board` may be empty for an existing session; when given it must be the session's board.
// The session's calib set must be the one of a projector_w x projector_h projector. Poses on
// disk that guided.json does not list (a daemon stopped between the two writes) are checked
// again and listed; listed poses whose folder is gone are dropped. Throws fringe::Error with one
// line (bad board spec, a folder that is a file or not writable, another board or projector).
GuidedSession open_guided(const std::string &dir, const std::string &board, int projector_w,
                          int projector_h, const CalibSetOptions &opt = {});
// An existing session only (calib-finish); throws fringe::Error when DIR holds none.
GuidedSession load_guided(const std::string &dir, const std::string &board = "");

struct GuidedPoseResult {
    PoseCheck check;
    bool kept = false;
    std::string name; // pose_NN when kept
    int poses = 0;    // kept poses after this one
    bool enough = false;
    std::string enough_message; // what is still missing, or that the poses suffice
};

// Checks a pose (frames of the session's calib set, in manifest order) and keeps it when its
// board was found and it adds information: written to DIR/.pose_NN.partial, renamed to
// DIR/pose_NN, then listed in guided.json (written through a temporary file and a rename).
GuidedPoseResult add_guided_pose(GuidedSession &s, const io::FrameStack &frames,
                                 const PoseCheckParams &p = {});

// Whether the kept poses can calibrate: at least p.min_views of them with board normals spread
// by p.min_normal_spread_deg (the estimates of check_pose). `message` says what is missing.
bool enough_poses(const GuidedSession &s, const CalibParams &p, std::string *message = nullptr);

// run_calibration() on the session's folder: writes `out` (default DIR/calib.yml when empty),
// calib_report.json and calib_residuals.png beside it.
CalibResult finish_guided(const GuidedSession &s, const std::string &out,
                          const CalibParams &p = {});

} // namespace fringe::calib
