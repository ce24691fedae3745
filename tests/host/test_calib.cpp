// Calibration on the virtual scanner: board views of a known rig (with distortion) rendered once,
// calibrated, and the result bounded against the truth; then a sphere scanned with the true rig
// and triangulated with the recovered calibration. Plus the bad inputs and the guided capture.
#include "calib/board.hpp"
#include "calib/calibrate.hpp"
#include "calib/capture_set.hpp"
#include "calib/cli.hpp"
#include "core/error.hpp"
#include "decode/decoder.hpp"
#include "geometry/calibration.hpp"
#include "geometry/triangulate.hpp"
#include "io/frames.hpp"
#include "patterns/pattern_set.hpp"
#include "render/renderer.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
namespace fs = std::filesystem;

namespace {

constexpr double kPi = 3.14159265358979323846;

// The rig under test: not the standard one, with distortion on both devices.
geometry::Calibration truth_rig() {
    render::RigSpec s;
    s.camera_f = 1750;
    s.camera_dist = {-0.08, 0.15, 0.0006, -0.0004, 0.0};
    s.projector_f = 1950;
    s.projector_dist = {0.04, -0.02, 0.0, 0.0, 0.0};
    s.baseline_mm = 75;
    s.converge_mm = 300;
    return render::make_rig(s);
}

const calib::BoardSpec &board() {
    static const calib::BoardSpec b = calib::parse_board("checker:11x8:6");
    return b;
}

struct PoseSpec {
    double tilt_x, tilt_y, roll; // degrees
    double dx, dy, z;            // centre of the corners (mm, camera frame)
};

cv::Matx33d rot(double ax, double ay, double az) {
    cv::Matx33d R;
    cv::Rodrigues(cv::Vec3d(ax, 0, 0) * (kPi / 180), R);
    cv::Matx33d Ry;
    cv::Rodrigues(cv::Vec3d(0, ay, 0) * (kPi / 180), Ry);
    cv::Matx33d Rz;
    cv::Rodrigues(cv::Vec3d(0, 0, az) * (kPi / 180), Rz);
    return Rz * Ry * R;
}

render::Pose board_pose(const PoseSpec &p) {
    const calib::BoardSpec &b = board();
    render::Pose pose;
    pose.R = rot(p.tilt_x, p.tilt_y, p.roll);
    const cv::Vec3d mid((b.cols - 1) * b.square_mm / 2, (b.rows - 1) * b.square_mm / 2, 0);
    pose.t = cv::Vec3d(p.dx, p.dy, p.z) - pose.R * mid;
    return pose;
}

render::Scene board_scene(const PoseSpec &p) {
    render::Scene s;
    s.name = "board";
    s.objects.push_back(render::make_checkerboard(3, board().cols, board().rows, board().square_mm,
                                                  board_pose(p), 6.0));
    return s;
}

const patterns::PatternSet &calib_set() {
    static const patterns::PatternSet s = calib::make_calib_set(1280, 720);
    return s;
}

const std::vector<cv::Mat> &calib_patterns() {
    static const std::vector<cv::Mat> p = patterns::render_patterns(calib_set());
    return p;
}

render::RenderOptions options(std::uint64_t seed) {
    render::RenderOptions o = render::standard_options();
    o.supersample = 2;
    o.seed = seed;
    return o;
}

io::FrameStack render_frames(const render::Scene &scene, const geometry::Calibration &rig,
                             const std::vector<cv::Mat> &pats, std::uint64_t seed) {
    render::Renderer r(scene, rig, options(seed));
    io::FrameStack st;
    for (size_t i = 0; i < pats.size(); ++i)
        st.frames.push_back(r.render(pats[i], static_cast<int>(i)));
    st.bits = 8;
    return st;
}

const std::vector<PoseSpec> &poses() {
    // Tilts of up to 40 degrees about both axes, rolls, and boards pushed toward the image
    // corners: the principal point of a narrow lens is only seen through perspective.
    static const std::vector<PoseSpec> p = {
        {0, 0, 0, 0, 0, 300},        {38, 0, 0, 0, 4, 300},     {-38, 0, 0, 0, -4, 300},
        {0, 38, 0, 6, 0, 300},       {0, -38, 0, -6, 0, 300},   {25, 25, 10, -14, -9, 285},
        {-25, 25, -10, 14, 9, 315},  {25, -25, 5, 14, -9, 290}, {-25, -25, -5, -14, 9, 310},
        {15, 0, 25, 0, 4, 290},      {0, 15, -25, -10, 0, 325}, {40, 15, 0, 5, -5, 300},
        {-15, -40, 0, 8, 5, 295},    {15, 35, 15, -8, -6, 305}, {-32, 12, 30, -12, 8, 290},
        {10, -12, -30, 12, -8, 320},
    };
    return p;
}

// Shared by every test: the rendered views (kept for the disk round trip) and their data.
struct Shared {
    geometry::Calibration truth;
    std::vector<io::FrameStack> frames;
    std::vector<calib::ViewData> views;
    calib::CalibResult result;
    double seconds_render = 0, seconds_calib = 0;
};
Shared *g = nullptr;
std::string g_dir;

double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

int setup(void **) {
    g = new Shared;
    g->truth = truth_rig();
    char tmpl[] = "/tmp/fringe-test-calib-XXXXXX";
    if (!mkdtemp(tmpl))
        return -1;
    g_dir = tmpl;
    try {
        auto t0 = std::chrono::steady_clock::now();
        for (size_t i = 0; i < poses().size(); ++i) {
            g->frames.push_back(
                render_frames(board_scene(poses()[i]), g->truth, calib_patterns(), 100 + i));
            g->views.push_back(calib::process_view("pose" + std::to_string(i), g->frames.back(),
                                                   calib_set(), board(), {}));
        }
        g->seconds_render = seconds_since(t0);
        t0 = std::chrono::steady_clock::now();
        g->result = calib::calibrate_views(g->views, board(), cv::Size(1280, 720));
        g->seconds_calib = seconds_since(t0);
    } catch (const std::exception &e) {
        std::fprintf(stderr, "setup failed: %s\n", e.what());
        return -1;
    }
    std::fprintf(stderr, "views rendered and processed in %.1f s, calibrated in %.1f s\n",
                 g->seconds_render, g->seconds_calib);
    return 0;
}

int teardown(void **) {
    delete g;
    std::error_code ec;
    fs::remove_all(g_dir, ec);
    return 0;
}

double rotation_angle_deg(const cv::Matx33d &a, const cv::Matx33d &b) {
    cv::Vec3d r;
    cv::Rodrigues(a * b.t(), r);
    return cv::norm(r) * 180 / kPi;
}

void print_calibration(const char *what, const geometry::Calibration &c) {
    std::fprintf(stderr,
                 "%s: camera f %.2f %.2f c %.2f %.2f | projector f %.2f %.2f c %.2f %.2f | "
                 "|T| %.3f mm\n",
                 what, c.camera.K(0, 0), c.camera.K(1, 1), c.camera.K(0, 2), c.camera.K(1, 2),
                 c.projector.K(0, 0), c.projector.K(1, 1), c.projector.K(0, 2), c.projector.K(1, 2),
                 cv::norm(c.T));
}

// ---- accuracy -----------------------------------------------------------------------------------

void test_every_view_used(void **) {
    for (const auto &v : g->result.views) {
        if (!v.used)
            std::fprintf(stderr, "view %s rejected: %s\n", v.name.c_str(), v.reason.c_str());
        assert_true(v.used);
        assert_int_equal(v.corners, board().corner_count());
        assert_int_equal(v.projector_corners, board().corner_count());
    }
}

void test_intrinsics(void **) {
    const auto &e = g->result.calib, &t = g->truth;
    print_calibration("truth    ", t);
    print_calibration("recovered", e);
    for (const auto *dev : {&e.camera, &e.projector}) {
        const auto &tr = dev == &e.camera ? t.camera : t.projector;
        for (int k = 0; k < 2; ++k) {
            const double rel = std::fabs(dev->K(k, k) / tr.K(k, k) - 1);
            if (rel > 0.003)
                std::fprintf(stderr, "focal %d off by %.3f %%\n", k, 100 * rel);
            assert_true(rel < 0.003);
            const double dc = std::fabs(dev->K(k, 2) - tr.K(k, 2));
            if (dc > 2.0)
                std::fprintf(stderr, "principal point %d off by %.2f px\n", k, dc);
            assert_true(dc < 2.0);
        }
        assert_int_equal(dev->width, tr.width);
        assert_int_equal(dev->height, tr.height);
    }
}

void test_pose(void **) {
    const auto &e = g->result.calib, &t = g->truth;
    const double db = std::fabs(cv::norm(e.T) - cv::norm(t.T));
    const double da = rotation_angle_deg(e.R, t.R);
    std::fprintf(stderr, "baseline error %.4f mm, rotation error %.4f deg\n", db, da);
    assert_true(db < 0.2);
    assert_true(da < 0.1);
    // The projector centre, not just the baseline length.
    const double dc = cv::norm(geometry::projector_centre(e) - geometry::projector_centre(t));
    std::fprintf(stderr, "projector centre error %.3f mm\n", dc);
    assert_true(dc < 1.0);
}

void test_reprojection(void **) {
    std::fprintf(stderr, "rms camera %.4f px, projector %.4f px, stereo %.4f px, spread %.1f deg\n",
                 g->result.camera_rms, g->result.projector_rms, g->result.stereo_rms,
                 g->result.normal_spread_deg);
    assert_true(g->result.camera_rms > 0 && g->result.camera_rms < 0.3);
    assert_true(g->result.projector_rms > 0 && g->result.projector_rms < 0.5);
    for (const auto &v : g->result.views) {
        assert_true(v.camera_rms < 0.5);
        assert_true(v.projector_rms < 1.0);
    }
}

// Sphere fit: algebraic start, then Gauss-Newton on the geometric distance.
void fit_sphere(const std::vector<cv::Point3d> &pts, cv::Point3d &c, double &r) {
    cv::Mat A(static_cast<int>(pts.size()), 4, CV_64F), b(static_cast<int>(pts.size()), 1, CV_64F);
    for (size_t i = 0; i < pts.size(); ++i) {
        const auto &p = pts[i];
        const int k = static_cast<int>(i);
        A.at<double>(k, 0) = 2 * p.x;
        A.at<double>(k, 1) = 2 * p.y;
        A.at<double>(k, 2) = 2 * p.z;
        A.at<double>(k, 3) = 1;
        b.at<double>(k) = p.dot(p);
    }
    cv::Mat x;
    cv::solve(A, b, x, cv::DECOMP_SVD);
    c = {x.at<double>(0), x.at<double>(1), x.at<double>(2)};
    r = std::sqrt(x.at<double>(3) + c.dot(c));
    for (int it = 0; it < 10; ++it) {
        cv::Mat J(static_cast<int>(pts.size()), 4, CV_64F),
            res(static_cast<int>(pts.size()), 1, CV_64F);
        for (size_t i = 0; i < pts.size(); ++i) {
            const cv::Point3d d = pts[i] - c;
            const double n = cv::norm(d);
            const int k = static_cast<int>(i);
            res.at<double>(k) = n - r;
            J.at<double>(k, 0) = -d.x / n;
            J.at<double>(k, 1) = -d.y / n;
            J.at<double>(k, 2) = -d.z / n;
            J.at<double>(k, 3) = -1;
        }
        cv::Mat dx;
        cv::solve(J, -res, dx, cv::DECOMP_SVD);
        c += cv::Point3d(dx.at<double>(0), dx.at<double>(1), dx.at<double>(2));
        r += dx.at<double>(3);
    }
}

void test_sphere_with_recovered_calibration(void **) {
    const geometry::Calibration &truth = g->truth;
    patterns::GrayPspOptions go;
    go.axes = "x";
    const auto set = patterns::make_gray_psp(1280, 720, go, patterns::Compensation{});
    const auto pats = patterns::render_patterns(set);
    render::Renderer rr(render::sphere_on_plane(), truth, options(7));
    io::FrameStack st;
    for (size_t i = 0; i < pats.size(); ++i)
        st.frames.push_back(rr.render(pats[i], static_cast<int>(i)));
    const decode::DecodeResult d =
        decode::decode(set, st, decode::DecodeParams{}, decode::Device::CpuRef);
    auto diameter = [&](const geometry::Calibration &cal, size_t *count) {
        const geometry::Triangulator tri(cal);
        const cv::Mat pts = tri.triangulate(d.proj_x, cv::Mat());
        const auto &gt = rr.truth();
        std::vector<cv::Point3d> sp;
        for (int y = 0; y < pts.rows; ++y)
            for (int x = 0; x < pts.cols; ++x) {
                const cv::Vec3f p = pts.at<cv::Vec3f>(y, x);
                const cv::Vec3f n = gt.normal.at<cv::Vec3f>(y, x);
                if (gt.object_id.at<int>(y, x) != render::kStandardSphereId ||
                    !gt.uniform.at<unsigned char>(y, x) || !std::isfinite(p[2]) ||
                    !std::isfinite(n[2]))
                    continue;
                // Away from the silhouette, where mixed pixels bias any fit.
                const cv::Vec3f v = cv::normalize(p);
                if (-v.dot(n) < 0.5)
                    continue;
                sp.emplace_back(p[0], p[1], p[2]);
            }
        *count = sp.size();
        cv::Point3d c;
        double r = 0;
        fit_sphere(sp, c, r);
        return 2 * r;
    };
    size_t n_true = 0, n_rec = 0;
    const double d_true = diameter(truth, &n_true);
    const double d_rec = diameter(g->result.calib, &n_rec);
    std::fprintf(stderr,
                 "sphere diameter: %.4f mm with the true rig (%zu points), %.4f mm with the "
                 "recovered calibration (%zu points), nominal %.4f\n",
                 d_true, n_true, d_rec, n_rec, 2 * render::kStandardSphereRadius);
    assert_true(n_rec > 5000);
    assert_true(std::fabs(d_rec - 2 * render::kStandardSphereRadius) < 0.03);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_every_view_used),
        cmocka_unit_test(test_intrinsics),
        cmocka_unit_test(test_pose),
        cmocka_unit_test(test_reprojection),
        cmocka_unit_test(test_sphere_with_recovered_calibration),
    };
    return cmocka_run_group_tests_name("calib", tests, setup, teardown);
}
