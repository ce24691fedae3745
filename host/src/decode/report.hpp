// What every decode writes into its output folder, and the one writer of report.json: the
// structured-light pipeline (`fringe decode`), the FSI front end (fsi/cli.cpp) and scan jobs use
// it, so every method has the same file names and report keys (the table in
// host/src/decode/README.md, "Outputs and report.json").
#pragma once

#include "core/timer.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace fringe::decode {

// The cloud and the depth pictures of a decode.
struct Geometry {
    size_t point_count = 0;
    cv::Vec2d depth_range_mm{0, 0}; // valid [min, max]
    std::vector<std::string> files; // what was written, in order
};
// Writes DIR/cloud.ply (points CV_32FC3 mm, NaN where invalid; intensity and quality CV_32F in
// 0..1), depth.png, depth16.png, depth.tiff and, when `reason` is given (CV_8U codes),
// reasons.png.
Geometry write_geometry(const std::string &dir, const cv::Mat &points, const cv::Mat &intensity,
                        const cv::Mat &quality, const cv::Mat &reason = cv::Mat());

// Pixels per reason code, keyed by reason_name (every code, zeros included).
nlohmann::json pixels_by_reason(const cv::Mat &reason);

struct Report {
    std::string method; // the manifest's method
    int version = 1;    // the manifest's version
    std::string device; // the decoder that ran ("opencl: ...", "cpu-ref ...")
    int frames = 0;     // frames decoded
    int camera_width = 0, camera_height = 0, camera_bits = 8;
    Geometry geometry;                               // from write_geometry
    cv::Mat reason;                                  // CV_8U reason codes of the camera image
    core::StageTimes times;                          // per stage, ms
    std::vector<std::string> outputs;                // every file of the folder but report.json
    nlohmann::json extra = nlohmann::json::object(); // the method's own keys (README table)
};
// The report's JSON (strings that are not UTF-8 become U+FFFD, core/json_text.hpp).
nlohmann::json report_json(const Report &r);
// Writes DIR/report.json (indented, newline at the end) and returns its text.
std::string write_report(const std::string &dir, const Report &r);

} // namespace fringe::decode
