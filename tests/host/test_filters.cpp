// The point filters of the decode pipeline on the virtual scanner, each against the defect it
// removes: gross errors without support (lone points, small speckle regions), depth thresholds
// that scale with one code step, the mixed-pixel test on printed albedo edges, the ray gap of two
// coded axes (and a calibration that does not fit), a coded axis without disparity, and the
// camera pixel of every point in cloud.ply.
#include "core/error.hpp"
#include "decode/pipeline.hpp"
#include "eval/evaluate.hpp"
#include "geometry/calibration.hpp"
#include "geometry/triangulate.hpp"
#include "host/programs.hpp"
#include "io/outputs.hpp"
#include "patterns/pattern_set.hpp"
#include "render/renderer.hpp"
#include "render/scene.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>
#include <string>
#include <unistd.h>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
namespace fs = std::filesystem;

namespace {

constexpr int kBoardId = 5; // the checkerboard of tests/scenes/board.json

const render::Renderer &board(const geometry::Calibration &calib, int which) {
    static std::unique_ptr<render::Renderer> r[2];
    if (!r[which])
        r[which].reset(new render::Renderer(render::load_scene("tests/scenes/board.json"), calib,
                                            render::standard_options()));
    return *r[which];
}
const render::Renderer &standard_board() {
    return board(render::standard_rig(), 0);
}

// A rig where one projector column is several mm deep at the board (300 mm): a short baseline
// and a wide projector lens.
geometry::Calibration deep_column_rig() {
    render::RigSpec s;
    s.projector_f = 800;
    s.baseline_mm = 25;
    return render::make_rig(s);
}

std::vector<cv::Mat> render_frames(const patterns::PatternSet &set, const render::Renderer &r) {
    std::vector<cv::Mat> out;
    const auto pats = patterns::render_patterns(set);
    for (size_t i = 0; i < pats.size(); ++i)
        out.push_back(r.render(pats[i], static_cast<int>(i)));
    return out;
}

io::FrameStack stack_of(std::vector<cv::Mat> frames) {
    io::FrameStack st;
    st.bits = 8;
    for (auto &f : frames)
        st.frames.push_back(f.clone());
    st.pack();
    return st;
}

patterns::PatternSet psp_set(const char *axes) {
    patterns::PspOptions o;
    o.axes = axes;
    return patterns::make_psp(1280, 720, o, {});
}
patterns::PatternSet gray_set(int w = 1280, int h = 720) {
    return patterns::make_gray(w, h, patterns::GrayOptions{});
}

bool is_board(const render::GroundTruth &t, int x, int y) {
    return t.object_id.at<int>(y, x) == kBoardId && t.uniform.at<unsigned char>(y, x) &&
           t.lit.at<unsigned char>(y, x);
}

size_t count_reason(const decode::Reconstruction &rec, const render::GroundTruth &t,
                    const char *name, size_t *board_pixels = nullptr) {
    size_t n = 0, total = 0;
    for (int y = 0; y < rec.points.rows; ++y)
        for (int x = 0; x < rec.points.cols; ++x)
            if (is_board(t, x, y)) {
                ++total;
                n += std::strcmp(decode::reason_name(rec.decoded.reason.at<unsigned char>(y, x)),
                                 name) == 0;
            }
    if (board_pixels)
        *board_pixels = total;
    return n;
}

// Injected gross errors: every frame of pixel (x, y) replaced by that of pixel (x + 40, y), so
// the pixel decodes to another projector column (tens of mm off in depth). `dark` pixels
// around it get no light at all (a shadow, as around gross errors in dark image regions).
struct Site {
    int x, y;
};
void inject(std::vector<cv::Mat> &frames, const std::vector<Site> &sites, int block, int dark) {
    for (auto &f : frames) {
        const cv::Mat src = f.clone(); // the sources lie outside every dark patch
        for (const Site &s : sites) {
            for (int dy = -dark; dy <= dark; ++dy)
                for (int dx = -dark; dx <= dark; ++dx)
                    f.at<unsigned char>(s.y + dy, s.x + dx) = 0;
            for (int dy = 0; dy < block; ++dy)
                for (int dx = 0; dx < block; ++dx)
                    f.at<unsigned char>(s.y + dy, s.x + dx) =
                        src.at<unsigned char>(s.y + dy, s.x + dx + 40);
        }
    }
}

// Sites on a grid over the board, with the whole neighbourhood and its source on the board.
std::vector<Site> board_sites(const render::GroundTruth &t, int step, int margin) {
    std::vector<Site> s;
    for (int y = 40; y < t.depth.rows - 40; y += step)
        for (int x = 40; x < t.depth.cols - 90; x += step) {
            bool ok = true;
            for (int dy = -margin; dy <= margin && ok; ++dy)
                for (int dx = -margin; dx <= margin + 40 && ok; ++dx)
                    ok = is_board(t, x + dx, y + dy);
            if (ok)
                s.push_back({x, y});
        }
    return s;
}

// Injected pixels that stay valid more than 10 mm from the true surface.
size_t gross_kept(const decode::Reconstruction &rec, const render::GroundTruth &t,
                  const std::vector<Site> &sites, int block) {
    size_t n = 0;
    for (const Site &s : sites)
        for (int dy = 0; dy < block; ++dy)
            for (int dx = 0; dx < block; ++dx) {
                const float z = rec.points.at<cv::Vec3f>(s.y + dy, s.x + dx)[2];
                n += std::isfinite(z) &&
                     std::fabs(z - t.depth.at<float>(s.y + dy, s.x + dx)) > 10.0f;
            }
    return n;
}

// 1. Gross errors without a valid neighbour (lone points in a dark patch) and small coherent
// speckle regions (3x3 blocks from elsewhere of the image) are rejected; gray and psp.
void gross_errors_without_support_are_rejected(void **) {
    const render::Renderer &r = standard_board();
    const auto &t = r.truth();
    const std::vector<Site> sites = board_sites(t, 24, 5);
    assert_true(sites.size() >= 40);
    for (const auto &set : {gray_set(), psp_set("x")}) {
        const std::vector<cv::Mat> clean = render_frames(set, r);
        for (const int block : {1, 3}) {
            std::vector<cv::Mat> frames = clean;
            for (auto &f : frames)
                f = f.clone();
            inject(frames, sites, block, block == 1 ? 2 : 4);
            const auto rec =
                decode::reconstruct(set, stack_of(frames), r.calibration(), decode::Device::Auto);
            const size_t kept = gross_kept(rec, t, sites, block);
            size_t board_px = 0;
            const size_t isolated = count_reason(rec, t, "isolated", &board_px);
            std::printf("%s, %zu injected %dx%d gross errors: %zu kept; %zu isolated of %zu "
                        "board pixels\n",
                        patterns::method_name(set.method), sites.size(), block, block, kept,
                        isolated, board_px);
            if (kept != 0)
                fail_msg("%s: %zu of %zu injected gross errors (%dx%d) kept",
                         patterns::method_name(set.method), kept, sites.size() * block * block,
                         block, block);
        }
    }
}

// 2. Gray-only on a rig where one projector column is ~4.5 mm deep: the depth filter scales
// with the code step and keeps (almost) the whole board; gross errors amid valid neighbours
// still go.
void depth_threshold_scales_with_the_code_step(void **) {
    const render::Renderer &r = board(deep_column_rig(), 1);
    const auto &t = r.truth();
    const patterns::PatternSet set = gray_set();
    std::vector<cv::Mat> frames = render_frames(set, r);
    const std::vector<Site> sites = board_sites(t, 30, 2);
    assert_true(sites.size() >= 40);
    for (auto &f : frames) // lone gross errors on the board, amid valid neighbours
        for (const Site &s : sites)
            f.at<unsigned char>(s.y, s.x) = f.at<unsigned char>(s.y, s.x + 40);
    const auto rec =
        decode::reconstruct(set, stack_of(frames), r.calibration(), decode::Device::Auto);
    size_t board_px = 0;
    const size_t outliers = count_reason(rec, t, "depth_outlier", &board_px);
    const size_t kept = gross_kept(rec, t, sites, 1);
    // One projector column, in depth, at the centre of the board.
    geometry::Triangulator tri(r.calibration());
    cv::Point3d a, b;
    const int cx = t.depth.cols / 2, cy = t.depth.rows / 2;
    const float c = t.projector.at<cv::Vec2f>(cy, cx)[0];
    assert_true(tri.from_column({double(cx), double(cy)}, c, a));
    assert_true(tri.from_column({double(cx), double(cy)}, c + 1, b));
    const double column_mm = std::fabs(a.z - b.z);
    std::printf("gray, %.2f mm per projector column: %zu of %zu board pixels depth outliers "
                "(%.3f%%), %zu of %zu injected gross errors kept\n",
                column_mm, outliers, board_px, 100.0 * outliers / board_px, kept, sites.size());
    assert_true(column_mm > 3.0);
    const size_t allowed = board_px / 1000; // 0.1 %
    if (outliers > allowed)
        fail_msg("%zu board pixels (%.2f%%) lost to the depth filter", outliers,
                 100.0 * outliers / board_px);
    assert_int_equal(kept, 0);
}

// The filters on hand-made points. The depth limit is per pixel: a point 3 mm off the surface
// goes where the limit is 1 mm and stays where it is 5 mm. Support: lone points, a 3x3 and a
// 4x4 island 20 mm off the surface go; a 5x5 island (25 >= speckle size 20), the surface, and
// small speckles a few pixels from it at its depth stay.
void support_rules_on_hand_made_points(void **) {
    cv::Mat pts(30, 40, CV_32FC3, cv::Scalar(NAN, NAN, NAN));
    cv::Mat reason(30, 40, CV_8U, cv::Scalar(decode::kShadow));
    auto put = [&](int x0, int y0, int w, int h, float z) {
        for (int y = y0; y < y0 + h; ++y)
            for (int x = x0; x < x0 + w; ++x) {
                pts.at<cv::Vec3f>(y, x) = cv::Vec3f(float(x), float(y), z);
                reason.at<unsigned char>(y, x) = decode::kValid;
            }
    };
    put(0, 0, 40, 10, 300); // a surface
    put(5, 20, 1, 1, 350);  // lone
    put(10, 20, 3, 3, 320); // islands
    put(16, 20, 4, 4, 320);
    put(24, 20, 5, 5, 320);
    pts.at<cv::Vec3f>(4, 10)[2] = 303;
    pts.at<cv::Vec3f>(4, 30)[2] = 303;
    cv::Mat limit(30, 40, CV_32F, cv::Scalar(1.0f));
    limit(cv::Rect(20, 0, 20, 10)).setTo(5.0f); // the right half: 5 mm
    decode::reject_depth_outliers(pts, reason, limit);
    assert_int_equal(reason.at<unsigned char>(4, 10), decode::kDepthOutlier);
    assert_int_equal(reason.at<unsigned char>(4, 30), decode::kValid);
    put(8, 12, 3, 3, 300.5f); // a speckle 2 px below the surface, at its depth: joined
    put(34, 13, 2, 2, 300);   // a 2x2 speckle 3 px below it: joined
    put(1, 11, 1, 1, 300);    // a lone point 1 px below it: no 8-neighbour, goes
    const size_t gone = decode::reject_isolated(pts, reason, limit, 20, 4);
    assert_int_equal(gone, 1 + 1 + 9 + 16);
    assert_int_equal(reason.at<unsigned char>(13, 9), decode::kValid);
    assert_int_equal(reason.at<unsigned char>(14, 35), decode::kValid);
    assert_int_equal(reason.at<unsigned char>(11, 1), decode::kIsolated);
    assert_int_equal(reason.at<unsigned char>(20, 5), decode::kIsolated);
    assert_int_equal(reason.at<unsigned char>(21, 11), decode::kIsolated);
    assert_int_equal(reason.at<unsigned char>(23, 19), decode::kIsolated);
    assert_true(std::isnan(pts.at<cv::Vec3f>(21, 11)[2]));
    assert_int_equal(reason.at<unsigned char>(22, 26), decode::kValid);
    assert_int_equal(reason.at<unsigned char>(5, 25), decode::kValid);
    assert_int_equal(reason.at<unsigned char>(4, 30), decode::kValid); // bridged by 5 mm
}

// The surface test on hand-made points: a steep plane (0.8 mm per pixel, far more than the
// 0.3 mm limit between neighbours) and its border stay whole; a point 0.5 mm off it, a 4x4
// cluster 3 mm off it (its 15 neighbours agree with it, too few of the 48 around it) and a
// scatter of points that fits no plane go.
void plane_test_keeps_slopes_and_drops_clusters(void **) {
    cv::Mat pts(40, 60, CV_32FC3, cv::Scalar(NAN, NAN, NAN));
    cv::Mat reason(40, 60, CV_8U, cv::Scalar(decode::kShadow));
    for (int y = 0; y < 30; ++y)
        for (int x = 0; x < 60; ++x) {
            pts.at<cv::Vec3f>(y, x) = cv::Vec3f(float(x), float(y), 300.0f + 0.8f * x + 0.1f * y);
            reason.at<unsigned char>(y, x) = decode::kValid;
        }
    const cv::Mat limit(40, 60, CV_32F, cv::Scalar(0.3f));
    cv::Mat clean_pts = pts.clone(), clean_reason = reason.clone();
    assert_int_equal(decode::reject_depth_outliers(clean_pts, clean_reason, limit, 3, 0.5), 0);
    pts.at<cv::Vec3f>(10, 10)[2] += 0.5f;
    for (int y = 12; y < 16; ++y)
        for (int x = 30; x < 34; ++x)
            pts.at<cv::Vec3f>(y, x)[2] += 3.0f;
    cv::RNG rng(7); // rows 30..39: scattered depths
    for (int y = 30; y < 40; ++y)
        for (int x = 40; x < 60; ++x) {
            pts.at<cv::Vec3f>(y, x) =
                cv::Vec3f(float(x), float(y), 330.0f + rng.uniform(-5.f, 5.f));
            reason.at<unsigned char>(y, x) = decode::kValid;
        }
    const size_t gone = decode::reject_depth_outliers(pts, reason, limit, 3, 0.5);
    assert_int_equal(reason.at<unsigned char>(10, 10), decode::kDepthOutlier);
    for (int y = 12; y < 16; ++y)
        for (int x = 30; x < 34; ++x)
            assert_int_equal(reason.at<unsigned char>(y, x), decode::kDepthOutlier);
    size_t scatter = 0;
    for (int y = 33; y < 40; ++y) // away from the plane's border
        for (int x = 43; x < 60; ++x)
            scatter += reason.at<unsigned char>(y, x) == decode::kDepthOutlier;
    std::printf("plane test: %zu rejected, %zu of %d scattered points\n", gone, scatter, 7 * 17);
    assert_true(scatter >= 7 * 17 * 9 / 10);
    for (int y = 0; y < 28; ++y) // the plane, its border rows and columns included
        for (int x = 0; x < 60; ++x) {
            const bool bad = (y == 10 && x == 10) || (y >= 12 && y < 16 && x >= 30 && x < 34);
            if (!bad && reason.at<unsigned char>(y, x) != decode::kValid)
                fail_msg("plane point %d,%d rejected", x, y);
        }
}

// The measured coordinate noise: a curved, sloped coordinate with noise of 0.2 px is measured
// as 0.2 px within 10 %, and next to nothing without noise.
void coordinate_noise_is_measured(void **) {
    cv::Mat c(200, 300, CV_32F), clean(200, 300, CV_32F);
    cv::RNG rng(3);
    for (int y = 0; y < c.rows; ++y)
        for (int x = 0; x < c.cols; ++x) {
            clean.at<float>(y, x) = 1.5f * x + 0.002f * x * x + 0.3f * y;
            c.at<float>(y, x) = clean.at<float>(y, x) + static_cast<float>(rng.gaussian(0.2));
        }
    const double s = decode::coordinate_noise(c, cv::Mat(), cv::Mat());
    std::printf("coordinate noise: %.4f px (true 0.2)\n", s);
    assert_true(std::fabs(s - 0.2) < 0.02);
    // Without noise only the curvature's second difference (0.004 px) is left: 0.0024 px.
    assert_true(decode::coordinate_noise(clean, cv::Mat(), cv::Mat()) < 0.003);
    assert_true(
        std::isnan(decode::coordinate_noise(c(cv::Rect(0, 0, 5, 5)), cv::Mat(), cv::Mat())));
}

// 3. A flat printed board loses < 0.5 % to the mixed-pixel test, psp and gray.
void printed_edges_are_not_mixed_pixels(void **) {
    const render::Renderer &r = standard_board();
    for (const auto &set : {psp_set("x"), gray_set()}) {
        const auto rec = decode::reconstruct(set, stack_of(render_frames(set, r)), r.calibration(),
                                             decode::Device::Auto);
        size_t board_px = 0;
        const size_t mixed = count_reason(rec, r.truth(), "mixed_pixel", &board_px);
        std::printf("%s: %zu of %zu board pixels mixed (%.3f%%)\n",
                    patterns::method_name(set.method), mixed, board_px, 100.0 * mixed / board_px);
        assert_true(board_px > 50000);
        if (mixed * 200 >= board_px)
            fail_msg("%s: %.2f%% of the board lost to mixed_pixel",
                     patterns::method_name(set.method), 100.0 * mixed / board_px);
    }
}

// The mixed-pixel rule itself: a pixel whose B drops with its A (albedo) stays, one whose B drops
// alone (two phases blended) goes, and so does a half-lit pixel beside a shadow.
void mixed_pixel_rule_measures_contrast(void **) {
    cv::Mat mod(7, 7, CV_32F, cv::Scalar(40)), mean(7, 7, CV_32F, cv::Scalar(50));
    for (int y = 0; y < 7; ++y) // a printed edge: the right part 5x darker, contrast the same
        for (int x = 4; x < 7; ++x) {
            mod.at<float>(y, x) = 8;
            mean.at<float>(y, x) = 10;
        }
    mod.at<float>(1, 1) = 15; // blended: B lower, A the same
    cv::Mat reason(7, 7, CV_8U, cv::Scalar(decode::kValid)), px(7, 7, CV_32F, cv::Scalar(1)), py;
    decode::mixed_pixels_reference(mod, mean, 0.5f, 3.8f, reason, px, py);
    assert_int_equal(reason.at<unsigned char>(1, 1), decode::kMixedPixel);
    assert_true(std::isnan(px.at<float>(1, 1)));
    int mixed = 0;
    for (int y = 0; y < 7; ++y)
        for (int x = 0; x < 7; ++x)
            mixed += reason.at<unsigned char>(y, x) == decode::kMixedPixel;
    assert_int_equal(mixed, 1);
    // A shadow on the right (no modulation, ambient only); the border pixel is half lit.
    cv::Mat m2(5, 5, CV_32F, cv::Scalar(40)), a2(5, 5, CV_32F, cv::Scalar(50));
    for (int y = 0; y < 5; ++y)
        for (int x = 3; x < 5; ++x) {
            m2.at<float>(y, x) = 0.5f;
            a2.at<float>(y, x) = 2;
        }
    for (int y = 0; y < 5; ++y) {
        m2.at<float>(y, 2) = 16;
        a2.at<float>(y, 2) = 20;
    }
    cv::Mat r2(5, 5, CV_8U, cv::Scalar(decode::kValid)), none;
    for (int y = 0; y < 5; ++y)
        for (int x = 3; x < 5; ++x)
            r2.at<unsigned char>(y, x) = decode::kShadow;
    decode::mixed_pixels_reference(m2, a2, 0.5f, 3.8f, r2, none, none);
    for (int y = 0; y < 5; ++y) {
        assert_int_equal(r2.at<unsigned char>(y, 2), decode::kMixedPixel);
        assert_int_equal(r2.at<unsigned char>(y, 1), decode::kValid);
    }
}

// 4. Both axes coded: the right calibration puts the decoded points within 0.1 px (median) of
// their epipolar lines, and a pixel whose row code comes from elsewhere is rejected (ray_gap).
void crossed_codes_off_the_ray_are_rejected(void **) {
    const render::Renderer &r = standard_board();
    const auto &t = r.truth();
    const patterns::PatternSet set = psp_set("xy");
    std::vector<cv::Mat> frames = render_frames(set, r);
    // Sites where the clean decode and the source pixel 40 rows below are valid.
    const auto clean =
        decode::reconstruct(set, stack_of(frames), r.calibration(), decode::Device::Auto);
    std::vector<Site> sites;
    for (const Site &s : board_sites(t, 30, 2))
        if (is_board(t, s.x, s.y + 40) &&
            clean.decoded.reason.at<unsigned char>(s.y, s.x) == decode::kValid &&
            clean.decoded.reason.at<unsigned char>(s.y + 40, s.x) == decode::kValid)
            sites.push_back(s);
    // The y axis frames of each site from 40 rows below: its row is wrong, its column right.
    for (const auto &l : set.levels)
        if (l.axis == patterns::Axis::Y)
            for (int k = 0; k < l.steps; ++k) {
                cv::Mat &f = frames[static_cast<size_t>(l.first_frame + k)];
                for (const Site &s : sites)
                    f.at<unsigned char>(s.y, s.x) = f.at<unsigned char>(s.y + 40, s.x);
            }
    const auto rec =
        decode::reconstruct(set, stack_of(frames), r.calibration(), decode::Device::Auto);
    size_t gap = 0, valid = 0;
    for (const Site &s : sites) {
        const unsigned char why = rec.decoded.reason.at<unsigned char>(s.y, s.x);
        gap += std::strcmp(decode::reason_name(why), "ray_gap") == 0;
        valid += why == decode::kValid;
    }
    std::printf("psp xy: ray gap median %.4f px, p95 %.4f px; of %zu crossed codes %zu rejected "
                "for the ray gap, %zu valid\n",
                rec.ray_gap_median, rec.ray_gap_p95, sites.size(), gap, valid);
    assert_true(rec.ray_gap_median < 0.1);
    assert_true(rec.ray_gap_p95 < 0.5);
    assert_int_equal(valid, 0);
    assert_int_equal(gap, sites.size());
    // One axis: no gap.
    const patterns::PatternSet one = psp_set("x");
    const auto r1 = decode::reconstruct(one, stack_of(render_frames(one, r)), r.calibration(),
                                        decode::Device::Auto);
    assert_true(std::isnan(r1.ray_gap_median));
}

std::string slurp(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

std::string tmpdir() {
    static std::string d;
    if (d.empty()) {
        char tmpl[] = "/tmp/fringe-filters-XXXXXX";
        d = mkdtemp(tmpl);
    }
    return d;
}

struct Run {
    int rc;
    std::string err;
};
Run run(const std::string &args) {
    const std::string e = tmpdir() + "/stderr.txt";
    const std::string cmd = test::cli_path() + " " + args + " >/dev/null 2>" + e;
    const int st = std::system(cmd.c_str());
    return {WIFEXITED(st) ? WEXITSTATUS(st) : 128, slurp(e)};
}

// 4. `fringe decode` with a calibration that does not fit the frames (T moved by 3 mm) fails:
// non-zero status, one line naming the calibration file, no output folder, the report beside
// it; the right calibration decodes with ray_gap_px in the report.
void wrong_calibration_fails_the_decode(void **) {
    const std::string d = tmpdir();
    Run r = run("patterns --method psp --axes xy --projector 1280x720 --out " + d + "/pat");
    assert_int_equal(r.rc, 0);
    r = run("render --scene tests/scenes/board.json --patterns " + d + "/pat --out " + d +
            "/frames");
    if (r.rc != 0)
        fail_msg("render: %s", r.err.c_str());
    geometry::Calibration c = render::standard_rig();
    geometry::save_calibration(c, d + "/right.yaml");
    c.T[1] += 3.0;
    geometry::save_calibration(c, d + "/wrong.yaml");
    const std::string common = "decode --patterns " + d + "/pat --frames " + d + "/frames";
    r = run(common + " --calib " + d + "/right.yaml --out " + d + "/good");
    if (r.rc != 0)
        fail_msg("right calibration: rc %d: %s", r.rc, r.err.c_str());
    const auto rep = nlohmann::json::parse(slurp(d + "/good/report.json"));
    assert_true(rep.contains("ray_gap_px") && rep["ray_gap_px"].is_object());
    const double median = rep["ray_gap_px"]["median"].get<double>();
    const double p95 = rep["ray_gap_px"]["p95"].get<double>();
    std::printf("right calibration: ray gap median %.4f px, p95 %.4f px\n", median, p95);
    assert_true(median < 0.1);
    r = run(common + " --calib " + d + "/wrong.yaml --out " + d + "/bad");
    std::printf("wrong calibration: rc %d: %s", r.rc, r.err.c_str());
    assert_true(r.rc != 0);
    assert_true(r.err.find("wrong.yaml") != std::string::npos);
    assert_true(r.err.find("calibration does not fit") != std::string::npos);
    assert_true(r.err.find('\n') == r.err.size() - 1); // one line
    assert_false(fs::exists(d + "/bad"));
    assert_true(fs::exists(d + "/bad.report.json"));
    const auto bad = nlohmann::json::parse(slurp(d + "/bad.report.json"));
    assert_true(bad["ray_gap_px"]["median"].get<double>() > 1.0);
    assert_true(bad.contains("error"));
    // A set coding only the rows (no disparity on this rig): refused, naming the files.
    r = run("patterns --method gray --axes y --projector 1280x720 --out " + d + "/paty");
    assert_int_equal(r.rc, 0);
    r = run("render --scene tests/scenes/board.json --patterns " + d + "/paty --out " + d +
            "/framesy");
    assert_int_equal(r.rc, 0);
    r = run("decode --patterns " + d + "/paty --frames " + d + "/framesy --calib " + d +
            "/right.yaml --out " + d + "/y");
    std::printf("rows only: rc %d: %s", r.rc, r.err.c_str());
    assert_true(r.rc != 0);
    assert_true(r.err.find("paty/manifest.json") != std::string::npos);
    assert_true(r.err.find("right.yaml") != std::string::npos);
    assert_true(r.err.find("axis y") != std::string::npos);
    assert_true(r.err.find('\n') == r.err.size() - 1);
    assert_false(fs::exists(d + "/y"));
}

// 5. The standard rig has a horizontal baseline: the projector rows carry no disparity, so a
// set coding only y is refused, naming the axis; a baseline at 70 degrees gets a warning for x.
void axis_without_disparity_is_refused(void **) {
    const render::Renderer &r = standard_board();
    const patterns::PatternSet set = psp_set("y");
    const io::FrameStack st = stack_of(render_frames(set, r));
    bool refused = false;
    try {
        decode::reconstruct(set, st, r.calibration(), decode::Device::Auto);
    } catch (const Error &e) {
        refused = true;
        const std::string m = e.what();
        std::printf("refused: %s\n", m.c_str());
        assert_true(m.find("axis y") != std::string::npos);
        assert_true(m.find("--axes x") != std::string::npos);
        assert_true(m.find('\n') == std::string::npos);
    }
    assert_true(refused);
    // The projector moved round the camera axis by 70 degrees (orientation kept): the columns
    // carry about cos 70 = 34 % of the disparity.
    geometry::Calibration c = r.calibration();
    const cv::Point3d pc = geometry::projector_centre(c);
    const double a = 70 * CV_PI / 180;
    const cv::Vec3d moved(pc.x * std::cos(a) - pc.y * std::sin(a),
                          pc.x * std::sin(a) + pc.y * std::cos(a), pc.z);
    c.T = -(c.R * moved);
    const patterns::PatternSet x = psp_set("x");
    const render::Renderer rr(render::load_scene("tests/scenes/board.json"), c,
                              render::standard_options());
    const auto rec =
        decode::reconstruct(x, stack_of(render_frames(x, rr)), c, decode::Device::Auto);
    std::printf("baseline at 70 deg: axis x carries %.1f%%; %zu warning(s)%s%s\n",
                100 * rec.axis_disparity, rec.warnings.size(), rec.warnings.empty() ? "" : ": ",
                rec.warnings.empty() ? "" : rec.warnings[0].c_str());
    assert_true(rec.axis_disparity > 0.2 && rec.axis_disparity < 0.5);
    assert_int_equal(rec.warnings.size(), 1);
    assert_true(rec.warnings[0].find("axis x") != std::string::npos);
    // The standard rig's x axis: no warning.
    const auto ok = decode::reconstruct(x, stack_of(render_frames(x, r)), r.calibration(),
                                        decode::Device::Auto);
    assert_true(ok.axis_disparity > 0.95);
    assert_true(ok.warnings.empty());
}

// 7. cloud.ply: float u v after x y z, the camera pixel of each point; the readers in the tree
// still read the file.
void cloud_points_carry_their_pixel(void **) {
    cv::Mat pts(6, 9, CV_32FC3, cv::Scalar(NAN, NAN, NAN));
    size_t expected = 0;
    for (int y = 0; y < pts.rows; ++y)
        for (int x = 0; x < pts.cols; ++x)
            if ((x + 2 * y) % 3) {
                pts.at<cv::Vec3f>(y, x) = cv::Vec3f(0.5f * x, -0.25f * y, 300.0f + x * y);
                ++expected;
            }
    const std::string path = tmpdir() + "/uv.ply";
    assert_int_equal(io::write_ply(path, pts, cv::Mat(), cv::Mat()), expected);
    const std::string ply = slurp(path);
    const size_t end = ply.find("end_header\n");
    assert_true(end != std::string::npos);
    const std::string header = ply.substr(0, end);
    assert_true(header.find("property float z\nproperty float u\nproperty float v\n") !=
                std::string::npos);
    // Record layout from the header.
    std::istringstream hs(header);
    std::string line;
    size_t stride = 0, off_u = 0, off_v = 0, off_z = 0;
    while (std::getline(hs, line)) {
        std::istringstream ls(line);
        std::string w, type, name;
        ls >> w >> type >> name;
        if (w != "property")
            continue;
        if (name == "z")
            off_z = stride;
        if (name == "u")
            off_u = stride;
        if (name == "v")
            off_v = stride;
        stride += type == "uchar" ? 1 : 4;
    }
    const char *body = ply.data() + end + 11;
    assert_int_equal(ply.size() - end - 11, expected * stride);
    for (size_t i = 0; i < expected; ++i) {
        float u, v, z;
        std::memcpy(&u, body + i * stride + off_u, 4);
        std::memcpy(&v, body + i * stride + off_v, 4);
        std::memcpy(&z, body + i * stride + off_z, 4);
        assert_true(u == std::floor(u) && v == std::floor(v) && u >= 0 && v >= 0 && u < pts.cols &&
                    v < pts.rows);
        assert_true(pts.at<cv::Vec3f>(int(v), int(u))[2] == z);
    }
    assert_int_equal(eval::read_ply_points(path).size(), expected);
    // The mesh reader: the same vertices with one face added.
    std::string mesh = ply.substr(0, end) +
                       "element face 1\nproperty list uchar int vertex_indices\nend_header\n" +
                       ply.substr(end + 11);
    const unsigned char three = 3;
    mesh.push_back(static_cast<char>(three));
    for (int k = 0; k < 3; ++k) {
        char b[4];
        std::memcpy(b, &k, 4);
        mesh.append(b, 4);
    }
    { std::ofstream(tmpdir() + "/mesh.ply", std::ios::binary) << mesh; }
    assert_int_equal(render::load_ply(tmpdir() + "/mesh.ply").vertices.size(), expected);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(gross_errors_without_support_are_rejected),
        cmocka_unit_test(depth_threshold_scales_with_the_code_step),
        cmocka_unit_test(support_rules_on_hand_made_points),
        cmocka_unit_test(plane_test_keeps_slopes_and_drops_clusters),
        cmocka_unit_test(coordinate_noise_is_measured),
        cmocka_unit_test(printed_edges_are_not_mixed_pixels),
        cmocka_unit_test(mixed_pixel_rule_measures_contrast),
        cmocka_unit_test(crossed_codes_off_the_ray_are_rejected),
        cmocka_unit_test(wrong_calibration_fails_the_decode),
        cmocka_unit_test(axis_without_disparity_is_refused),
        cmocka_unit_test(cloud_points_carry_their_pixel),
    };
    const int rc = cmocka_run_group_tests(tests, nullptr, nullptr);
    std::error_code ec;
    fs::remove_all(tmpdir(), ec);
    return rc;
}
