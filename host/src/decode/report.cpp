// Decode outputs and report.json (report.hpp).
#include "decode/report.hpp"

#include "core/json_text.hpp"
#include "decode/decoder.hpp"
#include "io/outputs.hpp"

#include <algorithm>
#include <filesystem>

namespace fringe::decode {

Geometry write_geometry(const std::string &dir, const cv::Mat &points, const cv::Mat &intensity,
                        const cv::Mat &quality, const cv::Mat &reason) {
    const std::filesystem::path out(dir);
    Geometry g;
    g.point_count = io::write_ply((out / "cloud.ply").string(), points, intensity, quality);
    cv::Mat depth(points.size(), CV_32F);
    for (int y = 0; y < depth.rows; ++y)
        for (int x = 0; x < depth.cols; ++x)
            depth.at<float>(y, x) = points.at<cv::Vec3f>(y, x)[2];
    g.depth_range_mm = io::write_depth_pictures(dir, depth);
    g.files = {"cloud.ply", "depth.png", "depth16.png", "depth.tiff"};
    if (!reason.empty()) {
        io::write_reason_png((out / "reasons.png").string(), reason);
        g.files.push_back("reasons.png");
    }
    return g;
}

nlohmann::json pixels_by_reason(const cv::Mat &reason) {
    std::vector<size_t> counts(kReasonCount, 0);
    for (int y = 0; y < reason.rows; ++y)
        for (int x = 0; x < reason.cols; ++x)
            counts[std::min<size_t>(reason.at<unsigned char>(y, x), kReasonCount - 1)]++;
    nlohmann::json j;
    for (int i = 0; i < kReasonCount; ++i)
        j[reason_name(static_cast<std::uint8_t>(i))] = counts[static_cast<size_t>(i)];
    return j;
}

nlohmann::json report_json(const Report &r) {
    nlohmann::json rep = r.extra.is_object() ? r.extra : nlohmann::json::object();
    rep["method"] = r.method;
    rep["version"] = r.version;
    rep["point_count"] = r.geometry.point_count;
    rep["device"] = r.device;
    rep["camera"] = {
        {"width", r.camera_width}, {"height", r.camera_height}, {"bits", r.camera_bits}};
    rep["frames"] = r.frames;
    rep["depth_range_mm"] = {r.geometry.depth_range_mm[0], r.geometry.depth_range_mm[1]};
    rep["pixels_by_reason"] = pixels_by_reason(r.reason);
    nlohmann::json st = nlohmann::json::object();
    for (const auto &s : r.times.stages)
        st[s.first] = s.second;
    rep["timings_ms"] = st;
    rep["total_ms"] = r.times.total_ms();
    rep["peak_memory_kib"] = core::peak_rss_kib();
    rep["outputs"] = r.outputs;
    return rep;
}

std::string write_report(const std::string &dir, const Report &r) {
    const std::string text = json_text(report_json(r), 2) + "\n";
    io::write_text((std::filesystem::path(dir) / "report.json").string(), text);
    return text;
}

} // namespace fringe::decode
