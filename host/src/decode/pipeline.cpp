// Decode pipeline and its outputs.
#include "decode/pipeline.hpp"

#include "core/error.hpp"
#include "decode/report.hpp"
#include "geometry/triangulate.hpp"
#include "io/outputs.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <vector>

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

// Refuses (or warns about) a single coded axis that runs nearly along the epipolar lines: its
// coordinate hardly changes with depth, so every decoding error becomes a huge depth error.
void check_coded_axis(const patterns::PatternSet &set, const geometry::Calibration &calib,
                      const DecodeParams &p, Reconstruction &r) {
    const geometry::AxisSensitivity a = geometry::axis_sensitivity(calib);
    if (set.axes == "xy") {
        r.axis_disparity = 1.0;
        r.axis_mm_per_px = 1.0 / std::hypot(a.rate_x, a.rate_y);
        return;
    }
    const bool y = set.axes == "y";
    r.axis_disparity = a.fraction(y);
    r.axis_mm_per_px = a.mm_per_pixel(y);
    const char *axis = y ? "y" : "x", *other = y ? "x" : "y";
    char what[400];
    std::snprintf(what, sizeof what,
                  "the coded axis %s (projector %s) carries %.1f%% of the disparity of this "
                  "calibration (%.3g mm of depth per projector pixel at the image centre, "
                  "%.3g mm for axis %s, at %.0f mm)",
                  axis, y ? "rows" : "columns", 100.0 * r.axis_disparity, r.axis_mm_per_px,
                  a.mm_per_pixel(!y), other, a.depth_mm);
    if (r.axis_disparity < p.min_axis_disparity)
        throw Error(std::string(what) +
                    ": it runs along the epipolar lines and gives no depth; "
                    "code axis " +
                    other + " (fringe patterns --axes " + other + " or xy)");
    if (r.axis_disparity < p.warn_axis_disparity)
        r.warnings.push_back(std::string(what) + ": depth noise is " +
                             std::to_string(static_cast<int>(std::lround(1.0 / r.axis_disparity))) +
                             "x that of the best direction; axis " + other + " (or xy) is better");
}

namespace {

double percentile(std::vector<float> &v, double q) {
    if (v.empty())
        return NAN;
    const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
    return v[k];
}
} // namespace

Reconstruction reconstruct(const patterns::PatternSet &set, const io::FrameStack &frames,
                           const geometry::Calibration &calib, Device device, DecodeParams params,
                           bool allow_misfit) {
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
    check_coded_axis(set, calib, params, r);
    r.unit_px = coordinate_unit(set, params);
    core::Stopwatch sw;
    r.decoded = decode(set, frames, params, device, &r.device);
    if (set.method != patterns::Method::Gray) {
        // The phase methods' unit: what the decoded coordinate's own noise says, not less than
        // the floor (a noiseless render).
        r.coordinate_noise_px =
            coordinate_noise(r.decoded.proj_x, r.decoded.proj_y, r.decoded.reason == kValid);
        if (std::isfinite(r.coordinate_noise_px))
            r.unit_px = std::max(r.unit_px, params.phase_noise_sigmas * r.coordinate_noise_px);
    }
    r.times.add("decode", sw.elapsed_ms());
    sw.reset();
    geometry::Triangulator tri(calib);
    r.times.add("triangulator_setup", sw.elapsed_ms());
    sw.reset();
    cv::Mat gap;
    r.points = tri.triangulate(r.decoded.proj_x, r.decoded.proj_y, &gap);
    auto &reason = r.decoded.reason;
    const bool both = !gap.empty();
    std::vector<float> gaps;
    if (both)
        gaps.reserve(static_cast<size_t>(reason.total()));
    // Off-ray distances measure the calibration, not the coordinate noise: at least 1 px units.
    const double gap_unit = std::max(r.unit_px, 1.0);
    const float gap_limit = static_cast<float>(params.ray_gap_units * gap_unit);
    for (int y = 0; y < reason.rows; ++y)
        for (int x = 0; x < reason.cols; ++x) {
            auto &pt = r.points.at<cv::Vec3f>(y, x);
            auto &why = reason.at<unsigned char>(y, x);
            if (why != kValid) {
                pt = cv::Vec3f(NAN, NAN, NAN);
                continue;
            }
            if (both) {
                const float g = gap.at<float>(y, x);
                if (std::isfinite(g))
                    gaps.push_back(g);
                if (!(g <= gap_limit)) {
                    pt = cv::Vec3f(NAN, NAN, NAN);
                    why = kRayGap;
                    continue;
                }
            }
            if (!std::isfinite(pt[2]))
                why = kTriangulation;
        }
    if (both) {
        r.ray_gap_median = percentile(gaps, 0.5);
        r.ray_gap_p95 = percentile(gaps, 0.95);
        r.ray_gap_fit_limit = std::max(0.5, params.ray_gap_fit_units * gap_unit);
        if (r.ray_gap_median > r.ray_gap_fit_limit) {
            char msg[400];
            std::snprintf(msg, sizeof msg,
                          "the calibration does not fit the frames: the decoded projector points "
                          "lie a median %.2f px (95%%: %.2f px) off their epipolar lines, the "
                          "limit is %.2f px (wrong calibration file, or the rig moved since)",
                          r.ray_gap_median, r.ray_gap_p95, r.ray_gap_fit_limit);
            r.fit_error = msg;
            if (!allow_misfit)
                throw Error(r.fit_error);
        }
    }
    // Depth thresholds: outlier_steps x the depth of one coordinate unit at each point, for the
    // distance from the surface of the neighbours (reject_depth_outliers). Jumps between
    // neighbours (depth edges, regions) are measured in at least whole projector pixels: on any
    // surface that is not square to the camera, neighbouring camera pixels see projector
    // coordinates about a pixel apart, so a smaller jump limit would cut tilted surfaces apart.
    cv::Mat limit = tri.depth_per_projector_pixel(r.points, !r.decoded.proj_x.empty(),
                                                  !r.decoded.proj_y.empty());
    std::vector<float> steps;
    steps.reserve(static_cast<size_t>(limit.total()));
    cv::Mat jump(limit.size(), CV_32F);
    const float per_unit = static_cast<float>(r.unit_px);
    const float steps_k = static_cast<float>(params.outlier_steps);
    const float jump_unit = static_cast<float>(std::max(r.unit_px, 1.0));
    // The phase noise of a pixel goes as 1 / B: the unit (measured over the scan) is scaled by
    // the median B over the pixel's own, within [1/2, 8] (a sphere's limb, dim and blurred,
    // is noisier than the scan's median pixel).
    const bool phase = set.method != patterns::Method::Gray && !r.decoded.modulation.empty();
    float b_median = 0;
    if (phase) {
        std::vector<float> bs;
        bs.reserve(static_cast<size_t>(reason.total()));
        for (int y = 0; y < reason.rows; ++y)
            for (int x = 0; x < reason.cols; ++x)
                if (reason.at<unsigned char>(y, x) == kValid)
                    bs.push_back(r.decoded.modulation.at<float>(y, x));
        b_median = static_cast<float>(percentile(bs, 0.5));
    }
    for (int y = 0; y < limit.rows; ++y) {
        auto *l = limit.ptr<float>(y);
        auto *j = jump.ptr<float>(y);
        for (int x = 0; x < limit.cols; ++x) {
            const float mm_per_px = l[x];
            if (std::isfinite(mm_per_px))
                steps.push_back(mm_per_px * per_unit);
            float noise = 1.0f;
            if (phase && b_median > 0) {
                const float b = r.decoded.modulation.at<float>(y, x);
                noise = b > 0 ? std::fmin(4.0f, std::fmax(0.5f, b_median / b)) : 4.0f;
            }
            l[x] = steps_k * per_unit * noise * mm_per_px;
            j[x] = steps_k * jump_unit * mm_per_px;
        }
    }
    r.step_mm = percentile(steps, 0.5);
    reject_mixed_depth_edges(r.points, r.decoded.modulation, reason, jump,
                             static_cast<float>(params.edge_contrast_ratio));
    reject_depth_outliers(r.points, reason, limit, params.outlier_radius, params.outlier_support);
    reject_isolated(r.points, reason, jump, params.speckle_size, params.speckle_radius);
    r.times.add("triangulate", sw.elapsed_ms());
    return r;
}

namespace {
nlohmann::json number_or_null(double v) {
    return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}
} // namespace

std::string run_decode_job(const DecodeJob &job) {
    core::StageTimes times;
    core::Stopwatch sw;
    const patterns::PatternSet set = patterns::load_manifest(job.patterns_dir);
    times.add("load_manifest", sw.elapsed_ms());
    sw.reset();
    const geometry::Calibration calib = geometry::load_calibration(job.calib_path);
    times.add("load_calibration", sw.elapsed_ms());
    sw.reset();
    {
        Reconstruction probe; // the same check reconstruct() makes, here to name the files
        try {
            check_coded_axis(set, calib, job.params, probe);
        } catch (const Error &e) {
            throw Error(job.patterns_dir + "/manifest.json (axes \"" + set.axes + "\") with " +
                        job.calib_path + ": " + e.what());
        }
    }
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
    Reconstruction r = reconstruct(set, frames, calib, job.device, job.params, true);
    for (const auto &s : r.times.stages)
        times.add(s.first, s.second);
    for (const auto &w : r.warnings)
        std::fprintf(stderr, "warning: %s\n", w.c_str());

    nlohmann::json rep;
    rep["method"] = patterns::method_name(set.method);
    rep["version"] = set.version;
    rep["device"] = r.device;
    rep["camera"] = {
        {"width", frames.size().width}, {"height", frames.size().height}, {"bits", frames.bits}};
    rep["frames"] = count;
    rep["coordinate_unit_px"] = r.unit_px;
    rep["coordinate_noise_px"] = number_or_null(r.coordinate_noise_px);
    rep["depth_step_mm"] = number_or_null(r.step_mm);
    rep["coded_axis"] = {{"disparity_fraction", r.axis_disparity},
                         {"depth_per_pixel_mm", number_or_null(r.axis_mm_per_px)}};
    if (std::isfinite(r.ray_gap_median))
        rep["ray_gap_px"] = {{"median", r.ray_gap_median},
                             {"p95", number_or_null(r.ray_gap_p95)},
                             {"fit_limit", r.ray_gap_fit_limit}};
    else
        rep["ray_gap_px"] = nullptr;
    rep["warnings"] = r.warnings;
    rep["pixels_by_reason"] = pixels_by_reason(r.decoded.reason);

    if (!r.fit_error.empty()) {
        // No output folder: the report goes beside it, for the record.
        std::string aside = job.report_aside;
        if (aside.empty()) {
            aside = job.out_dir;
            while (aside.size() > 1 && aside.back() == '/')
                aside.pop_back();
            aside += ".report.json";
        }
        rep["error"] = r.fit_error;
        rep["point_count"] = 0;
        rep["depth_range_mm"] = nullptr;
        nlohmann::json st = nlohmann::json::object();
        for (const auto &s : times.stages)
            st[s.first] = s.second;
        rep["timings_ms"] = st;
        rep["total_ms"] = times.total_ms();
        rep["peak_memory_kib"] = core::peak_rss_kib();
        rep["outputs"] = nlohmann::json::array();
        std::string where;
        try {
            io::write_text(aside, rep.dump(2) + "\n");
            where = "report written to " + aside;
        } catch (const Error &e) {
            where = std::string("no report: ") + e.what();
        }
        throw Error(job.calib_path + ": " + r.fit_error + "; " + where);
    }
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
    Report out_rep;
    out_rep.geometry = write_geometry(job.out_dir, r.points, intensity, quality);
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

    // The keys of every decode (decode/report.hpp) with this pipeline's own.
    out_rep.method = rep["method"];
    out_rep.version = set.version;
    out_rep.device = r.device;
    out_rep.frames = count;
    out_rep.camera_width = frames.size().width;
    out_rep.camera_height = frames.size().height;
    out_rep.camera_bits = frames.bits;
    out_rep.reason = r.decoded.reason;
    out_rep.times = times;
    out_rep.outputs = out_rep.geometry.files;
    for (const char *f : {"phase.png", "quality.png", "reasons.png"})
        out_rep.outputs.push_back(f);
    out_rep.extra = rep;
    const std::string text = write_report(job.out_dir, out_rep);
    return text;
}

} // namespace fringe::decode
