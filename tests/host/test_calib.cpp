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
#include <functional>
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
        {-15, -40, 0, 8, 5, 295},    {15, 35, 15, -8, -6, 305}, {-30, 12, 28, -8, 5, 300},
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

// ---- synthetic correspondences: conventions without rendering ----------------------------------

// Exact projections of the board through a rig for the given poses.
std::vector<calib::ViewData> synthetic_views(const geometry::Calibration &rig,
                                             const std::vector<PoseSpec> &ps) {
    std::vector<calib::ViewData> out;
    for (size_t i = 0; i < ps.size(); ++i) {
        const render::Pose pose = board_pose(ps[i]);
        calib::ViewData v;
        v.name = "syn" + std::to_string(i);
        v.camera_size = cv::Size(rig.camera.width, rig.camera.height);
        for (int id = 0; id < board().corner_count(); ++id) {
            const cv::Point3f o = calib::board_corner(board(), id);
            const cv::Vec3d X = pose.t + pose.R * cv::Vec3d(o.x, o.y, o.z);
            const cv::Point2d c = geometry::project_point(rig.camera, cv::Point3d(X));
            const cv::Vec3d Xp = rig.R * X + rig.T;
            const cv::Point2d q = geometry::project_point(rig.projector, cv::Point3d(Xp));
            v.board.image.emplace_back(static_cast<float>(c.x), static_cast<float>(c.y));
            v.board.ids.push_back(id);
            v.projector.emplace_back(static_cast<float>(q.x), static_cast<float>(q.y));
        }
        v.projector_corners = board().corner_count();
        out.push_back(v);
    }
    return out;
}

void test_synthetic_exact(void **) {
    const auto views = synthetic_views(g->truth, poses());
    const auto r = calib::calibrate_views(views, board(), cv::Size(1280, 720));
    const auto &e = r.calib, &t = g->truth;
    // float corner coordinates limit the agreement
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            assert_true(std::fabs(e.camera.K(i, j) - t.camera.K(i, j)) < 0.05);
            assert_true(std::fabs(e.projector.K(i, j) - t.projector.K(i, j)) < 0.05);
        }
    assert_true(rotation_angle_deg(e.R, t.R) < 1e-3);
    assert_true(cv::norm(e.T - t.T) < 0.01);
    for (int k = 0; k < 4; ++k) {
        assert_true(std::fabs(e.camera.dist[k] - t.camera.dist[k]) < 1e-3);
        assert_true(std::fabs(e.projector.dist[k] - t.projector.dist[k]) < 1e-3);
    }
    assert_true(r.camera_rms < 0.01 && r.projector_rms < 0.01);
}

void expect_error(const std::function<void()> &fn, const std::vector<std::string> &parts) {
    try {
        fn();
    } catch (const Error &e) {
        const std::string m = e.what();
        for (const auto &p : parts) {
            if (m.find(p) == std::string::npos)
                std::fprintf(stderr, "message '%s' lacks '%s'\n", m.c_str(), p.c_str());
            assert_true(m.find(p) != std::string::npos);
        }
        return;
    }
    fail_msg("no error thrown");
}

void test_degenerate_poses(void **) {
    // Parallel boards at different places: the focal length is not observable.
    const std::vector<PoseSpec> ps = {{20, 10, 0, 0, 0, 300},
                                      {20, 10, 0, -10, 5, 280},
                                      {20, 10, 0, 10, -5, 320},
                                      {20, 10, 0, 5, 8, 300}};
    const auto views = synthetic_views(g->truth, ps);
    expect_error([&] { calib::calibrate_views(views, board(), cv::Size(1280, 720)); },
                 {"degenerate poses", "syn0", "syn3", "tilt the board"});
}

void test_too_few_views(void **) {
    std::vector<calib::ViewData> views(g->views.begin(), g->views.begin() + 2);
    calib::ViewData bad = g->views[2];
    bad.name = "blank";
    bad.rejected = "board not found in the white frame frame_0000.png";
    views.push_back(bad);
    expect_error([&] { calib::calibrate_views(views, board(), cv::Size(1280, 720)); },
                 {"too few usable views: 2 of 3", "view blank: board not found"});
}

void test_board_not_found(void **) {
    io::FrameStack st = g->frames[0];
    st.frames[static_cast<size_t>(calib_set().white_frame)] =
        cv::Mat(st.frames[0].size(), CV_8U, cv::Scalar(128));
    const auto v = calib::process_view("grey", st, calib_set(), board(), {});
    assert_false(v.rejected.empty());
    assert_true(v.rejected.find("board not found in the white frame frame_0000.png") !=
                std::string::npos);
}

void test_decode_failure(void **) {
    // The projector never showed the patterns: every frame is the white one.
    io::FrameStack st = g->frames[0];
    for (auto &f : st.frames)
        f = st.frames[static_cast<size_t>(calib_set().white_frame)].clone();
    const auto v = calib::process_view("frozen", st, calib_set(), board(), {});
    std::fprintf(stderr, "frozen projector: %s\n", v.rejected.c_str());
    assert_true(v.rejected.find("decode failed") != std::string::npos);
}

void test_outlier_view_rejected(void **) {
    // One view whose projector corners are shifted by 3 px (a bumped projector).
    auto views = g->views;
    for (auto &q : views[4].projector)
        q.x += 3.0f;
    const auto r = calib::calibrate_views(views, board(), cv::Size(1280, 720));
    std::fprintf(stderr, "shifted view: used %d, camera RMS %.3f px, projector RMS %.3f px, %s\n",
                 int(r.views[4].used), r.views[4].camera_rms, r.views[4].projector_rms,
                 r.views[4].reason.c_str());
    assert_false(r.views[4].used);
    assert_true(r.views[4].reason.find("outlier") != std::string::npos);
    int used = 0;
    for (const auto &v : r.views)
        used += v.used;
    int usable = 0;
    for (const auto &v : views)
        usable += v.rejected.empty();
    assert_int_equal(used, usable - 1);
}

void test_check_pose(void **) {
    const auto first = calib::check_pose(g->frames[0], calib_set(), board(), {});
    std::fprintf(stderr, "pose 1: %s\n", first.message.c_str());
    assert_true(first.found);
    assert_true(first.adds_information);
    assert_true(std::fabs(first.pose.normal[2] + 1) < 0.01); // fronto-parallel
    const auto again = calib::check_pose(g->frames[0], calib_set(), board(), {first.pose});
    std::fprintf(stderr, "same pose: %s\n", again.message.c_str());
    assert_true(again.found);
    assert_false(again.adds_information);
    assert_true(again.message.find("too close to pose 1") != std::string::npos);
    const auto tilted = calib::check_pose(g->frames[1], calib_set(), board(), {first.pose});
    std::fprintf(stderr, "tilted pose: %s\n", tilted.message.c_str());
    assert_true(tilted.found);
    assert_true(tilted.adds_information);
    // The estimated tilt of pose 1 (38 degrees about x).
    const double tilt = std::acos(-tilted.pose.normal[2]) * 180 / kPi;
    assert_true(std::fabs(tilt - 38) < 4);
    io::FrameStack blank = g->frames[0];
    blank.frames[0] = cv::Mat(blank.frames[0].size(), CV_8U, cv::Scalar(40));
    const auto none = calib::check_pose(blank, calib_set(), board(), {first.pose});
    assert_false(none.found);
    assert_false(none.adds_information);
    assert_true(none.message.find("board not found") != std::string::npos);
    io::FrameStack shortstack = g->frames[0];
    shortstack.frames.pop_back();
    const auto short_check = calib::check_pose(shortstack, calib_set(), board(), {});
    assert_false(short_check.found);
    assert_true(short_check.message.find("39 frames captured, the calib set has 40") !=
                std::string::npos);
    io::FrameStack odd = g->frames[0];
    odd.frames[5] = cv::Mat(10, 10, CV_8U, cv::Scalar(0));
    const auto odd_check = calib::check_pose(odd, calib_set(), board(), {});
    assert_false(odd_check.found);
    assert_true(odd_check.message.find("frame_0005.png") != std::string::npos);
}

// ---- files and command line --------------------------------------------------------------------

int run_cli(int (*fn)(int, char **), std::vector<std::string> args) {
    std::vector<char *> argv;
    for (auto &a : args)
        argv.push_back(a.data());
    try {
        return fn(static_cast<int>(argv.size()), argv.data());
    } catch (const Error &e) {
        std::fprintf(stderr, "cli error: %s\n", e.what());
        return 1;
    }
}

std::string read_file(const std::string &p) {
    std::ifstream in(p);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

void test_cli_round_trip(void **) {
    const std::string pat = g_dir + "/pat", views = g_dir + "/views", out = g_dir + "/out";
    assert_int_equal(run_cli(calib::patterns_main, {"patterns", "--method", "calib", "--projector",
                                                    "1280x720", "--out", pat}),
                     0);
    const auto set = calib::load_calib_set(pat);
    assert_int_equal(static_cast<int>(set.files.size()),
                     static_cast<int>(calib_set().files.size()));
    const std::vector<size_t> pick = {0, 1, 2, 3, 4, 5, 6};
    for (size_t i : pick)
        io::write_frames(views + "/pose" + std::to_string(10 + i), g->frames[i].frames);
    // A pose whose board is out of view and one with a frame missing.
    std::vector<cv::Mat> grey(g->frames[0].frames.size(),
                              cv::Mat(g->frames[0].size(), CV_8U, cv::Scalar(90)));
    io::write_frames(views + "/pose90_empty", grey);
    io::write_frames(views + "/pose91_short", std::vector<cv::Mat>(g->frames[1].frames.begin(),
                                                                   g->frames[1].frames.end() - 1));
    fs::create_directories(out);
    assert_int_equal(
        run_cli(calib::calibrate_main, {"calibrate", "--board", "checker:11x8:6", "--patterns", pat,
                                        "--views", views, "--out", out + "/calib.yml"}),
        0);
    const auto c = geometry::load_calibration(out + "/calib.yml");
    assert_true(std::fabs(c.camera.K(0, 0) - g->truth.camera.K(0, 0)) < 0.01 * 1750);
    assert_true(std::fabs(cv::norm(c.T) - cv::norm(g->truth.T)) < 0.5);
    const auto rep = nlohmann::json::parse(read_file(out + "/calib_report.json"));
    assert_int_equal(rep["views"].size(), pick.size() + 2);
    assert_int_equal(rep["views_used"].get<int>(), static_cast<int>(pick.size()));
    assert_int_equal(rep["rejected"].size(), 2);
    assert_string_equal(rep["rejected"][0]["view"].get<std::string>().c_str(), "pose90_empty");
    assert_true(rep["rejected"][0]["reason"].get<std::string>().find("board not found") !=
                std::string::npos);
    assert_true(rep["rejected"][1]["reason"].get<std::string>().find("frame_0039.png") !=
                std::string::npos);
    assert_true(rep["camera_rms_px"].get<double>() < 0.3);
    const cv::Mat pic = cv::imread(out + "/calib_residuals.png", cv::IMREAD_UNCHANGED);
    assert_false(pic.empty());
    assert_int_equal(pic.rows, 480 + 24);
    // Bad command lines: a clear error, no crash.
    assert_int_equal(
        run_cli(calib::calibrate_main, {"calibrate", "--board", "checker:11x8", "--patterns", pat,
                                        "--views", views, "--out", out + "/c2.yml"}),
        1);
    assert_int_equal(
        run_cli(calib::calibrate_main, {"calibrate", "--board", "checker:11x8:6", "--patterns",
                                        views, "--views", views, "--out", out + "/c2.yml"}),
        1);
    assert_int_equal(run_cli(calib::calibrate_main, {"calibrate", "--bogus"}), 1);
    assert_int_equal(run_cli(calib::patterns_main,
                             {"patterns", "--method", "calib", "--projector", "12x", "--out", pat}),
                     1);
    expect_error(
        [&] { calib::run_calibration(board(), pat, g_dir + "/nothing-here", out + "/c3.yml"); },
        {"nothing-here", "not a directory"});
}

void test_manifests(void **) {
    const std::string m = calib::calib_manifest_json(calib_set());
    const auto back = calib::parse_calib_manifest(m, "m.json");
    assert_int_equal(back.white_frame, calib_set().white_frame);
    assert_int_equal(static_cast<int>(back.levels.size()), 2);
    assert_int_equal(static_cast<int>(back.gray.size()), 2);
    auto j = nlohmann::json::parse(m);
    j["method"] = "gray-psp";
    expect_error([&] { calib::parse_calib_manifest(j.dump(), "m.json"); },
                 {"m.json", "method is \"gray-psp\""});
    j = nlohmann::json::parse(m);
    j["axes"] = "x";
    expect_error([&] { calib::parse_calib_manifest(j.dump(), "m.json"); }, {"m.json"});
    expect_error([&] { calib::parse_calib_manifest("{", "m.json"); }, {"m.json", "not valid JSON"});
    j = nlohmann::json::parse(m);
    j["patterns"].erase(0);
    expect_error([&] { calib::parse_calib_manifest(j.dump(), "m.json"); }, {"m.json"});
}

void test_board_specs(void **) {
    const auto b = calib::parse_board("charuco:7x5:10:7:4X4_50");
    assert_true(b.kind == calib::BoardKind::Charuco);
    assert_int_equal(b.cols, 7);
    assert_string_equal(b.dictionary.c_str(), "DICT_4X4_50");
    assert_string_equal(calib::board_to_string(b).c_str(), "charuco:7x5:10:7:DICT_4X4_50");
    expect_error([] { calib::parse_board("checker:9x6"); }, {"checker:COLSxROWS:SQUARE_MM"});
    expect_error([] { calib::parse_board("checker:9y6:5"); }, {"COLSxROWS"});
    expect_error([] { calib::parse_board("checker:1x1:5"); }, {"COLSxROWS"});
    expect_error([] { calib::parse_board("checker:9x6:-5"); }, {"SQUARE_MM"});
    expect_error([] { calib::parse_board("checker:9x6:abc"); }, {"SQUARE_MM"});
    expect_error([] { calib::parse_board("circles:9x6:5"); }, {"unknown board type"});
    expect_error([] { calib::parse_board("charuco:7x5:10:12"); }, {"MARKER_MM must be smaller"});
    expect_error([] { calib::parse_board("charuco:7x5:10:7:DICT_9X9_1"); }, {"unknown dictionary"});
    expect_error([] { calib::parse_board("charuco:20x20:10:7:DICT_4X4_50"); },
                 {"needs 220 markers"});
}

// A ChArUco board drawn, seen through a homography: every detected corner where it should be.
void test_charuco_detection(void **) {
    const auto b = calib::parse_board("charuco:7x5:10:7:DICT_4X4_50");
    const double ppm = 8; // px per mm in the flat drawing
    const double margin = 8;
    const cv::Mat flat = calib::draw_board(b, ppm, margin);
    // Board plane (mm) -> drawing pixels, then drawing -> camera image by a perspective warp.
    const std::vector<cv::Point2f> src = {
        {0, 0},
        {static_cast<float>(flat.cols), 0},
        {static_cast<float>(flat.cols), static_cast<float>(flat.rows)},
        {0, static_cast<float>(flat.rows)}};
    const std::vector<cv::Point2f> dst = {{80, 60}, {560, 90}, {590, 420}, {60, 400}};
    const cv::Mat H = cv::getPerspectiveTransform(src, dst);
    cv::Mat img;
    cv::warpPerspective(flat, img, H, cv::Size(640, 480), cv::INTER_AREA, cv::BORDER_CONSTANT,
                        cv::Scalar(255));
    const auto d = calib::detect_board(b, img);
    assert_true(d.found());
    assert_int_equal(static_cast<int>(d.ids.size()), b.corner_count());
    double worst = 0;
    for (size_t k = 0; k < d.ids.size(); ++k) {
        // Inner corner (i, j) is at (margin + (i + 1) s, margin + (j + 1) s) in the drawing
        // (pixel edges at integers: subtract half a pixel for the centre convention).
        const cv::Point3f o = calib::board_corner(b, d.ids[k]);
        const cv::Point2d q((margin + b.square_mm + o.x) * ppm - 0.5,
                            (margin + b.square_mm + o.y) * ppm - 0.5);
        std::vector<cv::Point2d> in = {q}, outp;
        cv::perspectiveTransform(in, outp, H);
        worst = std::max(worst, cv::norm(outp[0] - cv::Point2d(d.image[k])));
    }
    std::fprintf(stderr, "charuco: %zu corners, worst error %.3f px\n", d.ids.size(), worst);
    // ChArUco corners land within about a pixel (OpenCV's interpolation refines them less than
    // the chessboard detector); a wrong id would be off by a whole square (> 40 px here).
    assert_true(worst < 1.5);
    // The same image read as the wrong dictionary: not found, and said so.
    const auto wrong = calib::detect_board(calib::parse_board("charuco:7x5:10:7:DICT_6X6_50"), img);
    assert_false(wrong.found());
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_every_view_used),
        cmocka_unit_test(test_intrinsics),
        cmocka_unit_test(test_pose),
        cmocka_unit_test(test_reprojection),
        cmocka_unit_test(test_sphere_with_recovered_calibration),
        cmocka_unit_test(test_synthetic_exact),
        cmocka_unit_test(test_degenerate_poses),
        cmocka_unit_test(test_too_few_views),
        cmocka_unit_test(test_board_not_found),
        cmocka_unit_test(test_decode_failure),
        cmocka_unit_test(test_outlier_view_rejected),
        cmocka_unit_test(test_check_pose),
        cmocka_unit_test(test_cli_round_trip),
        cmocka_unit_test(test_manifests),
        cmocka_unit_test(test_board_specs),
        cmocka_unit_test(test_charuco_detection),
    };
    return cmocka_run_group_tests_name("calib", tests, setup, teardown);
}
