// Geometric calibration of the camera-projector rig from board poses captured under the calib
// set (capture_set.hpp):
//   camera    corners in the white frame -> cv::calibrateCamera;
//   projector for every corner, the decoded (camera pixel -> projector pixel) pairs in a window
//             around it give a robust local homography that maps the corner into the projector
//             (Moreno and Taubin, 3DIMPVT 2012) -> cv::calibrateCamera at projector resolution;
//   pose      cv::stereoCalibrate of the two (joint refinement of everything by default), giving
//             X_projector = R * X_camera + T with T in millimetres (the board's unit).
// Views that cannot be used are rejected with a reason; a calibration needs min_views of them.
#pragma once

#include "calib/board.hpp"
#include "decode/decoder.hpp"
#include "geometry/calibration.hpp"
#include "io/frames.hpp"
#include "patterns/pattern_set.hpp"

#include <opencv2/core.hpp>

#include <cstdio>
#include <string>
#include <vector>

namespace fringe::calib {

struct CalibParams {
    // Decoding thresholds: lower than a scan's, so that the dark squares of the board decode too
    // (their coordinates are noisier; the robust homography fit weeds out the bad ones).
    decode::DecodeParams decode = lenient_decode();
    DetectParams detect;
    int window = 15;            // half size of the local homography window (camera pixels)
    int min_window_points = 40; // decoded pixels a window needs
    double ransac_px = 1.0;     // inlier threshold of the homography fit (projector pixels)
    double min_projector_fraction = 0.5; // of a view's corners that must map into the projector
    int min_views = 3;                   // usable views a calibration needs
    double min_normal_spread_deg = 5.0;  // widest angle between two board normals, at least
    bool estimate_k3 = false; // k3 is poorly observable in a narrow field of view; 0 when false
    bool refine_intrinsics = true; // stereoCalibrate refines both intrinsics with the pose
    // A view whose RMS reprojection error exceeds max(outlier_factor x median, floor) is
    // rejected and the calibration repeated without it. The floors only matter for very clean
    // sets (median well under 0.1 px); a projector bumped by 3 px in one view shows as about
    // 0.6 px there, because the joint fit spreads most of the shift over every view.
    double outlier_factor = 3.0;
    double outlier_floor_camera_px = 0.25;
    double outlier_floor_projector_px = 0.25;

    static decode::DecodeParams lenient_decode() {
        decode::DecodeParams d;
        d.shadow_level = 0.015;
        d.min_modulation = 0.006;
        return d;
    }
};

// One board pose after detection and decoding.
struct ViewData {
    std::string name;
    cv::Size camera_size;
    BoardDetection board;               // corners in the camera (white frame)
    std::vector<cv::Point2f> projector; // per board corner; NaN where it could not be mapped
    int projector_corners = 0;          // corners with projector coordinates
    std::string rejected;               // why the view is not used (empty: usable)
};

// Projector coordinates of camera points from the decoded maps (CV_32F, NaN invalid), by a robust
// local homography in a (2 window + 1)^2 neighbourhood of each point. NaN where the window has
// too few decoded pixels or the fit fails.
std::vector<cv::Point2f> map_to_projector(const cv::Mat &proj_x, const cv::Mat &proj_y,
                                          const std::vector<cv::Point2f> &camera_points,
                                          const CalibParams &p);

// Detects the board in the white frame, decodes both axes and maps every corner. Never throws
// for bad captures: the reason lands in ViewData::rejected.
ViewData process_view(const std::string &name, const io::FrameStack &frames,
                      const patterns::PatternSet &set, const BoardSpec &board,
                      const CalibParams &p);

struct ViewReport {
    std::string name;
    bool used = false;
    std::string reason; // why rejected
    int corners = 0, projector_corners = 0;
    double camera_rms = 0, projector_rms = 0; // px, with the final calibration
    cv::Vec3d normal{0, 0, 0};                // board normal in the camera frame
    double distance_mm = 0;                   // board origin distance from the camera
    // Measured points and residuals (measured - reprojected) of the used corners.
    std::vector<cv::Point2f> camera_points, camera_residuals;
    std::vector<cv::Point2f> projector_points, projector_residuals;
};

struct CalibResult {
    geometry::Calibration calib;
    double camera_rms = 0, projector_rms = 0; // px, over every used corner
    double stereo_rms = 0;                    // stereoCalibrate's joint RMS
    double normal_spread_deg = 0;
    std::vector<ViewReport> views; // every view, used or not, in input order
};

// Calibrates from processed views. Throws fringe::Error when fewer than min_views are usable
// (naming every rejected view and why), when the poses are degenerate (board normals all
// parallel) or when OpenCV's optimisation fails.
CalibResult calibrate_views(const std::vector<ViewData> &views, const BoardSpec &board,
                            cv::Size projector_size, const CalibParams &p = {});

// The report (calib_report.json): per-view and overall errors, the rejected views and why.
std::string report_json(const CalibResult &r, const BoardSpec &board);
// Residual vectors (scaled), camera panel left, projector panel right, one colour per view.
cv::Mat residual_picture(const CalibResult &r, double *scale_used = nullptr);

// `fringe calibrate` without --response: the pose folders of `views_dir` (sorted by name, each
// with the frames of the calib set of `patterns_dir`) -> `out_path` (DESIGN.md calibration
// file), calib_report.json and calib_residuals.png beside it. Warnings about rejected views go to
// `log` (may be null).
CalibResult run_calibration(const BoardSpec &board, const std::string &patterns_dir,
                            const std::string &views_dir, const std::string &out_path,
                            const CalibParams &p = {}, std::FILE *log = nullptr);

// ---- guided capture ----------------------------------------------------------------------------

// What a pose contributes, summarised for comparison with later poses.
struct PoseSummary {
    cv::Vec3d normal{0, 0, 0}; // board normal in the camera frame (unit, facing the camera)
    cv::Point2d centre;        // centre of the detected corners (camera pixels)
    double extent_px = 0;      // diagonal of the corners' bounding box (camera pixels)
};

struct PoseCheck {
    bool found = false;            // board found and enough corners map into the projector
    bool adds_information = false; // differs enough from every previous pose
    std::string message;           // one line for the operator
    PoseSummary pose;
    int corners = 0, projector_corners = 0;
};

struct PoseCheckParams {
    CalibParams calib;
    double new_angle_deg = 8.0;    // normal this far from every previous one: new orientation
    double new_offset_frac = 0.15; // or centre moved this fraction of the image diagonal
    double new_scale_frac = 0.2;   // or apparent size changed this much
    double focal_px = 0;           // camera focal length guess; 0: estimated from the view
};

// For a daemon's guided capture: checks one pose (its frames of the calib set) against the poses
// accepted so far.
PoseCheck check_pose(const io::FrameStack &frames, const patterns::PatternSet &set,
                     const BoardSpec &board, const std::vector<PoseSummary> &previous,
                     const PoseCheckParams &p = {});

} // namespace fringe::calib
