// The whole decode of a scan: manifest + frames + calibration -> projector coordinates -> points,
// with stage timings; and the files `fringe decode` writes.
#pragma once

#include "core/timer.hpp"
#include "decode/decoder.hpp"
#include "geometry/calibration.hpp"

#include <cmath>
#include <string>
#include <vector>

namespace fringe::decode {

struct Reconstruction {
    DecodeResult decoded;
    cv::Mat points; // CV_32FC3 camera frame, mm; NaN where decoded.reason != kValid
    core::StageTimes times;
    std::string device;
    double unit_px = 0; // one coordinate unit: coordinate_unit() of the set, for the phase
                        // methods at least phase_noise_sigmas x coordinate_noise_px
    double coordinate_noise_px = NAN; // phase methods: coordinate_noise() of the decode
    double step_mm = NAN; // median depth of one coordinate unit over the points (NaN: none)
    // Coded axis at the image centre (geometry::axis_sensitivity): fraction of the disparity
    // it carries (1 with both axes) and its depth per projector pixel (mm).
    double axis_disparity = 0, axis_mm_per_px = 0;
    // Both axes: the decoded points' distances from their epipolar lines (projector pixels),
    // over the pixels with both coordinates; NaN with one axis.
    double ray_gap_median = NAN, ray_gap_p95 = NAN;
    double ray_gap_fit_limit = NAN; // the median above which the calibration does not fit
    std::string fit_error;          // non-empty: the calibration does not fit the frames
    std::vector<std::string> warnings;
};

// Checks that the set, frames and calibration belong together (sizes) and that the coded axis
// carries depth (refused below params.min_axis_disparity, a warning below
// warn_axis_disparity), decodes, triangulates and filters: ray gap (both axes), depth outliers,
// isolated points and speckle regions (see decoder.hpp). Throws fringe::Error naming what does
// not match; also when the calibration evidently does not fit the frames (median ray gap above
// the limit), unless `allow_misfit` (then Reconstruction::fit_error says so).
Reconstruction reconstruct(const patterns::PatternSet &set, const io::FrameStack &frames,
                           const geometry::Calibration &calib, Device device,
                           DecodeParams params = {}, bool allow_misfit = false);

// The coded-axis check of reconstruct(): sets r.axis_disparity, r.axis_mm_per_px and appends to
// r.warnings; throws fringe::Error naming the axis when it carries less than
// params.min_axis_disparity of the disparity (geometry::axis_sensitivity).
void check_coded_axis(const patterns::PatternSet &set, const geometry::Calibration &calib,
                      const DecodeParams &params, Reconstruction &r);

struct DecodeJob {
    std::string patterns_dir, frames_dir, calib_path, out_dir;
    // Where the report goes when the calibration does not fit (no OUT is made); empty:
    // OUT.report.json. Set it when out_dir is a temporary name that is renamed on success.
    std::string report_aside;
    Device device = Device::Auto;
    DecodeParams params;
};
// Runs a job and writes OUT/cloud.ply, depth.png (+ depth16.png, depth.tiff), phase.png,
// quality.png, reasons.png, report.json. Returns the report text. When the calibration does not
// fit the frames, writes the report to OUT.report.json beside OUT instead, creates no OUT and
// throws fringe::Error.
std::string run_decode_job(const DecodeJob &job);

} // namespace fringe::decode
