// Decode pipeline and its outputs.
#include "decode/pipeline.hpp"

#include "core/error.hpp"
#include "geometry/triangulate.hpp"
#include "io/outputs.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>

namespace fringe::decode {

namespace {
// +1 when the projector column grows with the camera column near the image centre.
int column_direction(const geometry::Calibration &c) {
    const double cx = c.camera.K(0, 2), cy = c.camera.K(1, 2);
    const double z = std::max(100.0, 3.0 * cv::norm(c.T));
    double xs[2];
    for (int i = 0; i < 2; ++i) {
        const cv::Point2d n = geometry::undistort_point(c.camera, {cx + (i ? 20.0 : -20.0), cy});
        const cv::Vec3d X = c.R * cv::Vec3d(n.x * z, n.y * z, z) + c.T;
        xs[i] = geometry::project_point(c.projector, cv::Point3d(X[0], X[1], X[2])).x;
    }
    return xs[1] >= xs[0] ? 1 : -1;
}
} // namespace

Reconstruction reconstruct(const patterns::PatternSet &set, const io::FrameStack &frames,
                           const geometry::Calibration &calib, Device device, DecodeParams params) {
    if (set.width != calib.projector.width || set.height != calib.projector.height)
        throw Error("pattern set is for a " + std::to_string(set.width) + "x" +
                    std::to_string(set.height) + " projector but the calibration has " +
                    std::to_string(calib.projector.width) + "x" +
                    std::to_string(calib.projector.height));
    const cv::Size fs = frames.size();
    if (fs.width != calib.camera.width || fs.height != calib.camera.height)
        throw Error("frames are " + std::to_string(fs.width) + "x" + std::to_string(fs.height) +
                    " but the calibrated camera is " + std::to_string(calib.camera.width) + "x" +
                    std::to_string(calib.camera.height));
    params.ftp_direction = column_direction(calib);
    Reconstruction r;
    core::Stopwatch sw;
    r.decoded = decode(set, frames, params, device, &r.device);
    r.times.add("decode", sw.elapsed_ms());
    sw.reset();
    geometry::Triangulator tri(calib);
    r.times.add("triangulator_setup", sw.elapsed_ms());
    sw.reset();
    r.points = tri.triangulate(r.decoded.proj_x, r.decoded.proj_y);
    auto &reason = r.decoded.reason;
    for (int y = 0; y < reason.rows; ++y)
        for (int x = 0; x < reason.cols; ++x) {
            auto &pt = r.points.at<cv::Vec3f>(y, x);
            if (reason.at<unsigned char>(y, x) != kValid) {
                pt = cv::Vec3f(NAN, NAN, NAN);
            } else if (!std::isfinite(pt[2])) {
                reason.at<unsigned char>(y, x) = kTriangulation;
            }
        }
    reject_depth_outliers(r.points, reason, params);
    r.times.add("triangulate", sw.elapsed_ms());
    return r;
}

std::string run_decode_job(const DecodeJob &job) {
    core::StageTimes times;
    core::Stopwatch sw;
    const patterns::PatternSet set = patterns::load_manifest(job.patterns_dir);
    times.add("load_manifest", sw.elapsed_ms());
    sw.reset();
    const geometry::Calibration calib = geometry::load_calibration(job.calib_path);
    times.add("load_calibration", sw.elapsed_ms());
    sw.reset();
    const int count = patterns::expected_frames(set, job.patterns_dir + "/manifest.json");
    io::FrameCheck check;
    check.camera = cv::Size(calib.camera.width, calib.camera.height);
    check.calib = job.calib_path;
    io::FrameFiles names{set.frame_files, set.ignored_files};
    std::error_code same_ec;
    if (std::filesystem::equivalent(job.patterns_dir, job.frames_dir, same_ec))
        names.ignored.insert(names.ignored.end(), set.files.begin(), set.files.end());
    const io::FrameStack frames = io::load_frames(job.frames_dir, count, names, check);
    times.add("load_frames", sw.elapsed_ms());
    Reconstruction r = reconstruct(set, frames, calib, job.device, job.params);
    for (const auto &s : r.times.stages)
        times.add(s.first, s.second);
    sw.reset();

    std::error_code ec;
    std::filesystem::create_directories(job.out_dir, ec);
    if (ec)
        throw Error(job.out_dir + ": cannot create the output directory (" + ec.message() + ")");
    const std::filesystem::path out(job.out_dir);
    const double full = frames.full_scale();
    cv::Mat intensity, quality;
    r.decoded.intensity.convertTo(intensity, CV_32F, 1.0 / full);
    r.decoded.modulation.convertTo(quality, CV_32F, 1.0 / full);
    const size_t n = io::write_ply((out / "cloud.ply").string(), r.points, intensity, quality);
    cv::Mat depth(r.points.size(), CV_32F);
    for (int y = 0; y < depth.rows; ++y)
        for (int x = 0; x < depth.cols; ++x)
            depth.at<float>(y, x) = r.points.at<cv::Vec3f>(y, x)[2];
    const cv::Vec2d range = io::write_depth_pictures(job.out_dir, depth);
    // Phase picture: the absolute projector coordinate where decoded, else the wrapped phase.
    const cv::Mat &coord = r.decoded.proj_x.empty() ? r.decoded.proj_y : r.decoded.proj_x;
    const int extent = r.decoded.proj_x.empty() ? set.height : set.width;
    io::write_scaled_png((out / "phase.png").string(), coord, 0, extent - 1);
    if (!r.decoded.phase.empty())
        io::write_scaled_png((out / "phase_wrapped.png").string(), r.decoded.phase, 0,
                             2 * 3.14159265358979);
    io::write_scaled_png((out / "quality.png").string(), r.decoded.modulation, 0, full / 2);
    io::write_reason_png((out / "reasons.png").string(), r.decoded.reason);
    times.add("write_outputs", sw.elapsed_ms());

    nlohmann::json rep;
    rep["method"] = patterns::method_name(set.method);
    rep["version"] = set.version;
    rep["point_count"] = n;
    rep["device"] = r.device;
    rep["camera"] = {
        {"width", frames.size().width}, {"height", frames.size().height}, {"bits", frames.bits}};
    rep["frames"] = count;
    rep["depth_range_mm"] = {range[0], range[1]};
    nlohmann::json reasons;
    std::vector<size_t> counts(kReasonCount, 0);
    for (int y = 0; y < r.decoded.reason.rows; ++y)
        for (int x = 0; x < r.decoded.reason.cols; ++x)
            counts[std::min<size_t>(r.decoded.reason.at<unsigned char>(y, x), kReasonCount - 1)]++;
    for (int i = 0; i < kReasonCount; ++i)
        reasons[reason_name(static_cast<std::uint8_t>(i))] = counts[static_cast<size_t>(i)];
    rep["pixels_by_reason"] = reasons;
    nlohmann::json st = nlohmann::json::object();
    for (const auto &s : times.stages)
        st[s.first] = s.second;
    rep["timings_ms"] = st;
    rep["total_ms"] = times.total_ms();
    rep["peak_memory_kib"] = core::peak_rss_kib();
    rep["outputs"] = {"cloud.ply", "depth.png",   "depth16.png", "depth.tiff",
                      "phase.png", "quality.png", "reasons.png"};
    const std::string text = rep.dump(2) + "\n";
    io::write_text((out / "report.json").string(), text);
    return text;
}

} // namespace fringe::decode
