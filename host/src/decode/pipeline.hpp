// The whole decode of a scan: manifest + frames + calibration -> projector coordinates -> points,
// with stage timings; and the files `fringe decode` writes.
#pragma once

#include "core/timer.hpp"
#include "decode/decoder.hpp"
#include "geometry/calibration.hpp"

#include <string>

namespace fringe::decode {

struct Reconstruction {
    DecodeResult decoded;
    cv::Mat points; // CV_32FC3 camera frame, mm; NaN where decoded.reason != kValid
    core::StageTimes times;
    std::string device;
};

// Checks that the set, frames and calibration belong together (sizes), decodes, triangulates
// and filters depth outliers. Throws fringe::Error naming what does not match.
Reconstruction reconstruct(const patterns::PatternSet &set, const io::FrameStack &frames,
                           const geometry::Calibration &calib, Device device,
                           DecodeParams params = {});

struct DecodeJob {
    std::string patterns_dir, frames_dir, calib_path, out_dir;
    Device device = Device::Auto;
    DecodeParams params;
};
// Runs a job and writes OUT/cloud.ply, depth.png (+ depth16.png, depth.tiff), phase.png,
// quality.png, reasons.png, report.json. Returns the report text.
std::string run_decode_job(const DecodeJob &job);

} // namespace fringe::decode
