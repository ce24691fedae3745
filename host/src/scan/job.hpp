// Scan jobs: a pattern set + a sequence + capture settings -> a scan folder.
//
// The job configures the controller, uploads one step per pattern (SET_INDEX + CAMERA), starts
// the run, collects the controller's event records and the camera's frames, and attributes
// frames to steps (scan/matcher.hpp). Steps left without a trustworthy frame (dropped frame,
// unconfirmed strobe, lost records, a controller reset) are captured again in a bounded number
// of retry rounds; if any remain, the scan fails with a report of every step that failed and
// why. Decoding runs on the frames in memory as soon as the last one is attributed. Results go
// to OUT.partial and are renamed to OUT only when everything is written.
#pragma once

#include "camera/camera.hpp"
#include "geometry/calibration.hpp"
#include "io/frames.hpp"
#include "link/client.hpp"

#include <nlohmann/json.hpp>

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace fringe::scan {

struct ScanRequest {
    std::string method = "psp"; // a scannable row of patterns/methods.hpp
    std::string axes = "x";     // x, y, xy (not for ftp)
    int exposure_us = 4000;
    int period_us = 0;           // 0: the shortest the controller accepts plus 10 %
    int dead_time_us = 2000;     // at least the controller's timer notice
    int max_retries = 3;         // retry rounds for steps without a frame
    int frame_timeout_ms = 2000; // wait for outstanding frames after the run ended
    bool require_strobe = true;  // false: the camera has no strobe output wired to CAM_STROBE
    bool keep_frames = false;    // also write frames/frame_NNNN.png
    bool overwrite = false;      // replace an existing OUT
    std::string device = "auto"; // decoder: a word of decode/device.hpp
    std::string out_dir;
};

// The one place of the scan option rules (the control socket, `fringe scan`, the daemon's
// `method` setting): a scannable method of the method table (patterns/methods.hpp: psp, gray,
// gray-psp, heterodyne, ftp); axes x, y or xy (x only for a method that codes columns only);
// device auto, opencl, cpu-ref or cpu (decode/device.hpp); out without NUL bytes. Each throws
// fringe::Error naming `where` and the value.
void check_method(const std::string &method, const std::string &where);
void check_scan_request(const ScanRequest &r, const std::string &where = "scan request");

// Parses and checks a request from JSON (control socket) with the same field names, unknown
// fields refused; throws fringe::Error naming the field. Everything a scan could fail on later
// because of its options is checked here, before a daemon accepts it.
ScanRequest request_from_json(const nlohmann::json &j);
nlohmann::json request_to_json(const ScanRequest &r);

struct ScanEnv {
    // The controller link; `reconnect` drops it and opens a new one (waiting up to wait_ms for
    // the controller to come back), throwing fringe::Error when it does not.
    std::function<link::Client &()> client;
    std::function<link::Client &(int wait_ms)> reconnect;
    camera::Camera *camera = nullptr;
    geometry::Calibration calib;
    // Loads the pattern images into the projector (the sim bench's DMD); may be empty when the
    // projector already holds them.
    std::function<void(const std::vector<cv::Mat> &)> load_patterns;
    // Sees every event record of a run as it arrives (a camera wired to CAM_TRIG in simulation).
    std::function<void(const proto_event_t &, std::uint32_t timer_hz)> on_record;
    int reconnect_wait_ms = 5000;
};

struct ScanProgress {
    std::string stage; // prepare, capture, retry, decode, write, done
    int done = 0, total = 0;
    std::string detail;
};

struct ScanResult {
    bool ok = false;
    bool cancelled = false;
    std::string out_dir; // the finished folder (ok only)
    std::string error;   // one line when !ok
    nlohmann::json report;
};

// Never throws for scan failures: they are in the result. `cancel` is polled throughout; a
// cancelled scan stops the controller (outputs idle) and leaves no OUT behind.
ScanResult run_scan(const ScanRequest &req, ScanEnv &env,
                    const std::function<void(const ScanProgress &)> &progress,
                    const std::atomic<bool> *cancel);

// The capture half of a scan, for jobs that decode otherwise (the guided calibration of the
// daemon): one trustworthy frame per image (step i shows image i on DMD index i), with the same
// retries, strobe proof, reconnects and cancel. Never throws for capture failures.
struct CaptureResult {
    bool ok = false;
    bool cancelled = false;
    std::string error;      // one line when !ok
    io::FrameStack frames;  // in image order (ok only)
    nlohmann::json capture; // the "capture" part of a scan report (attempts, incidents, ...)
};
CaptureResult capture_patterns(const std::vector<cv::Mat> &images, const ScanRequest &req,
                               ScanEnv &env,
                               const std::function<void(const ScanProgress &)> &progress,
                               const std::atomic<bool> *cancel);

} // namespace fringe::scan
