// The virtual scanner: ground truth, radiometry, shadows, defocus, noise, checkerboards seen by
// OpenCV, lens distortion, meshes, bad input.
#include "core/error.hpp"
#include "geometry/calibration.hpp"
#include "render/renderer.hpp"
#include "render/scene.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <functional>
#include <string>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using namespace fringe::render;

namespace {

// The standard geometry at half resolution (same fields of view), for fast tests.
geometry::Calibration small_rig() {
    RigSpec s;
    s.camera = {320, 240};
    s.camera_f = 900;
    s.projector = {640, 360};
    s.projector_f = 1000;
    return make_rig(s);
}

RenderOptions quiet() {
    RenderOptions o;
    o.noise_sigma = 0;
    o.ambient = 0;
    return o;
}

cv::Mat fringe_pattern(cv::Size sz, double period, double phase, bool vertical_fringes = true) {
    cv::Mat p(sz, CV_32F);
    for (int y = 0; y < sz.height; ++y)
        for (int x = 0; x < sz.width; ++x) {
            const double c = vertical_fringes ? x : y;
            p.at<float>(y, x) = float(0.5 + 0.5 * std::cos(2 * CV_PI * c / period + phase));
        }
    return p;
}

cv::Size proj_size(const geometry::Calibration &c) {
    return {c.projector.width, c.projector.height};
}

template <class F> bool throws_with(F f, const char *needle) {
    try {
        f();
    } catch (const Error &e) {
        if (std::string(e.what()).find(needle) != std::string::npos)
            return true;
        std::fprintf(stderr, "error '%s' lacks '%s'\n", e.what(), needle);
        return false;
    }
    std::fprintf(stderr, "no error (wanted '%s')\n", needle);
    return false;
}

// ---- Ground truth ---------------------------------------------------------------------------

// The standard scene on the standard rig, noiseless, ambient 0.05: built once, shared.
const Renderer &standard_renderer() {
    static const Renderer r = [] {
        RenderOptions o = quiet();
        o.ambient = 0.05;
        return Renderer(sphere_on_plane(), standard_rig(), o);
    }();
    return r;
}

void test_truth_consistent(void **) {
    const geometry::Calibration c = standard_rig();
    const Renderer &r = standard_renderer();
    const GroundTruth &t = r.truth();
    int sphere = 0, plane = 0, checked = 0;
    double worst_proj = 0, worst_cam = 0, worst_shape = 0;
    for (int y = 0; y < 480; y += 2)
        for (int x = 0; x < 640; x += 2) {
            const int id = t.object_id.at<int>(y, x);
            assert_true(id == kStandardPlaneId || id == kStandardSphereId);
            const cv::Vec3f P = t.points.at<cv::Vec3f>(y, x);
            assert_true(std::fabs(P[2] - t.depth.at<float>(y, x)) < 1e-6);
            const cv::Vec3d X(P);
            if (id == kStandardSphereId) {
                ++sphere;
                worst_shape = std::max(worst_shape, std::fabs(cv::norm(X - cv::Vec3d(0, 0, 300)) -
                                                              kStandardSphereRadius));
            } else {
                ++plane;
                worst_shape = std::max(worst_shape, std::fabs(X[2] - kStandardPlaneZ));
            }
            // The point lies on the pixel's camera ray.
            cv::Point2d cp = geometry::project_point(c.camera, {X[0], X[1], X[2]});
            worst_cam = std::max(worst_cam, cv::norm(cp - cv::Point2d(x, y)));
            // The projector coordinate is the projection of the point.
            const cv::Vec3d Xp = c.R * X + c.T;
            cv::Point2d pp = geometry::project_point(c.projector, {Xp[0], Xp[1], Xp[2]});
            const cv::Vec2f tp = t.projector.at<cv::Vec2f>(y, x);
            worst_proj = std::max(worst_proj, cv::norm(pp - cv::Point2d(tp[0], tp[1])));
            ++checked;
        }
    std::printf("  truth: worst shape %.1e mm, camera reprojection %.1e px, projector %.1e px\n",
                worst_shape, worst_cam, worst_proj);
    // The sphere covers about pi * 76^2 pixels of 640x480 (every second pixel counted).
    assert_true(sphere > 3500 && sphere < 5500);
    assert_true(plane > 60000);
    assert_true(worst_shape < 1e-3);
    assert_true(worst_cam < 2e-3); // float storage of the point
    assert_true(worst_proj < 2e-3);
}

// A pattern that encodes the projector column (a linear ramp) decodes, through the rendered
// frames, to the ground-truth projector column.
void test_ramp_round_trip(void **) {
    const geometry::Calibration c = small_rig();
    Renderer r(sphere_on_plane(), c, quiet());
    const cv::Size ps = proj_size(c);
    cv::Mat ramp_x(ps, CV_32F), ramp_y(ps, CV_32F), white(ps, CV_32F, cv::Scalar(1));
    for (int y = 0; y < ps.height; ++y)
        for (int x = 0; x < ps.width; ++x) {
            ramp_x.at<float>(y, x) = float(x) / float(ps.width - 1);
            ramp_y.at<float>(y, x) = float(y) / float(ps.height - 1);
        }
    cv::Mat lx = r.render_linear(ramp_x), ly = r.render_linear(ramp_y), lw = r.render_linear(white);
    const GroundTruth &t = r.truth();
    double worst_plane = 0, worst_sphere = 0;
    int n = 0;
    for (int y = 0; y < lx.rows; ++y)
        for (int x = 0; x < lx.cols; ++x) {
            if (!t.uniform.at<uchar>(y, x))
                continue;
            const double ex = lx.at<float>(y, x) / lw.at<float>(y, x) * (ps.width - 1);
            const double ey = ly.at<float>(y, x) / lw.at<float>(y, x) * (ps.height - 1);
            const cv::Vec2f tp = t.projector.at<cv::Vec2f>(y, x);
            const double e = std::max(std::fabs(ex - tp[0]), std::fabs(ey - tp[1]));
            if (t.object_id.at<int>(y, x) == kStandardPlaneId) {
                worst_plane = std::max(worst_plane, e);
            } else {
                // Away from the limb, where the mapping is smooth over a pixel.
                const cv::Vec3d X(t.points.at<cv::Vec3f>(y, x)), N(t.normal.at<cv::Vec3f>(y, x));
                if (-N.dot(cv::normalize(X)) > 0.5)
                    worst_sphere = std::max(worst_sphere, e);
            }
            ++n;
        }
    std::printf("  ramp round trip: %d pixels, worst %.5f (plane), %.5f (sphere) projector px\n", n,
                worst_plane, worst_sphere);
    assert_true(n > 60000);
    // The pixel integrates the ramp over its footprint, which equals the value at the centre up
    // to the curvature of the camera-to-projector mapping (tiny on the plane, larger on the
    // sphere) and the shading variation over the pixel.
    assert_true(worst_plane < 0.005);
    assert_true(worst_sphere < 0.05);
}

// ---- Radiometry -----------------------------------------------------------------------------

void test_flat_plane_intensity(void **) {
    const geometry::Calibration c = small_rig();
    RenderOptions o = quiet();
    o.ambient = 0.1;
    o.gain = 0.9;
    const double albedo = 0.5;
    Renderer r(flat_plane(300, albedo), c, o);
    const cv::Vec3d Cp(geometry::projector_centre(c));
    const cv::Size ps = proj_size(c);
    const cv::Mat white(ps, CV_8U, cv::Scalar(255)), half(ps, CV_8U, cv::Scalar(128));
    const cv::Mat lw = r.render_linear(white);
    const cv::Mat f = r.render(white);
    double worst = 0, worst_q = 0;
    for (int y = 5; y < 240; y += 20)
        for (int x = 5; x < 320; x += 20) {
            const cv::Vec3d X(r.truth().points.at<cv::Vec3f>(y, x));
            const double cosp = cv::normalize(Cp - X).dot(cv::Vec3d(0, 0, -1));
            const double expect = 255 * 0.9 * albedo * (cosp + 0.1);
            worst = std::max(worst, std::fabs(lw.at<float>(y, x) - expect));
            worst_q = std::max(worst_q, std::fabs(f.at<uchar>(y, x) - expect));
        }
    std::printf("  flat plane: worst %.4f DN (linear), %.3f DN (8-bit frame)\n", worst, worst_q);
    assert_true(worst < 0.02);
    assert_true(worst_q <= 0.5 + 0.02);

    // Projector gamma: emitted = v^gamma.
    RenderOptions og = o;
    og.projector_gamma = 2.2;
    og.ambient = 0;
    Renderer rg(flat_plane(300, albedo), c, og);
    const double ratio =
        rg.render_linear(half).at<float>(120, 160) / rg.render_linear(white).at<float>(120, 160);
    assert_true(std::fabs(ratio - std::pow(128 / 255.0, 2.2)) < 1e-5);

    // Inverse-square falloff: relative to reference_distance_mm.
    RenderOptions oi = o;
    oi.ambient = 0;
    oi.inverse_square = true;
    oi.reference_distance_mm = 150;
    Renderer ri(flat_plane(300, albedo), c, oi);
    RenderOptions on = oi;
    on.inverse_square = false;
    Renderer rn(flat_plane(300, albedo), c, on);
    const cv::Vec3d X(ri.truth().points.at<cv::Vec3f>(120, 160));
    const double d = cv::norm(Cp - X);
    const double fall =
        ri.render_linear(white).at<float>(120, 160) / rn.render_linear(white).at<float>(120, 160);
    assert_true(std::fabs(fall - 150.0 * 150.0 / (d * d)) < 1e-4);

    // Saturation and 16-bit output.
    RenderOptions os = o;
    os.gain = 3;
    Renderer rs(flat_plane(300, albedo), c, os);
    assert_int_equal(rs.render(white).at<uchar>(120, 160), 255);
    RenderOptions o16 = o;
    o16.bits = 16;
    Renderer r16(flat_plane(300, albedo), c, o16);
    const cv::Mat f16 = r16.render(white);
    assert_int_equal(f16.type(), CV_16U);
    assert_true(std::fabs(f16.at<ushort>(120, 160) / 257.0 - lw.at<float>(120, 160)) < 0.01);
    // Exposure scales linearly.
    RenderOptions oe = o;
    oe.exposure = 0.5;
    Renderer re(flat_plane(300, albedo), c, oe);
    assert_true(std::fabs(re.render_linear(white).at<float>(50, 50) - 0.5 * lw.at<float>(50, 50)) <
                1e-3);
}

void test_shadow_behind_sphere(void **) {
    const geometry::Calibration c = standard_rig();
    const Renderer &r = standard_renderer();
    const GroundTruth &t = r.truth();
    const cv::Mat white = r.render_linear(cv::Mat(proj_size(c), CV_8U, cv::Scalar(255)));
    const cv::Vec3d Cp(geometry::projector_centre(c));
    int shadow = 0, wrong = 0;
    for (int y = 0; y < 480; ++y)
        for (int x = 0; x < 640; ++x) {
            if (t.object_id.at<int>(y, x) != kStandardPlaneId)
                continue;
            const cv::Vec3d X(t.points.at<cv::Vec3f>(y, x));
            // Analytic shadow: does the segment X -> projector centre cross the sphere?
            const cv::Vec3d d = cv::normalize(Cp - X), oc = X - cv::Vec3d(0, 0, 300);
            const double b = oc.dot(d), disc = b * b - (oc.dot(oc) - 12.7 * 12.7);
            const bool blocked = disc > 0 && (-b - std::sqrt(disc)) > 0;
            const bool lit = t.lit.at<uchar>(y, x) != 0;
            // Ignore pixels within a hair of the shadow boundary.
            if (disc > 0.05 || disc < -0.05)
                wrong += (blocked == lit);
            if (!lit) {
                ++shadow;
                // Only ambient light reaches a shadowed plane pixel.
                if (t.uniform.at<uchar>(y, x) == 0 && x > 0 && x < 639)
                    continue;
                assert_true(std::fabs(white.at<float>(y, x) - 255 * 0.85 * 0.6 * 0.05) < 0.01);
            }
        }
    std::printf("  shadow: %d plane pixels in shadow, %d disagree with the analytic test\n", shadow,
                wrong);
    assert_int_equal(wrong, 0);
    assert_true(shadow > 3000);
    // The shadow falls on the side away from the projector (projector at +x).
    int left = 0, right = 0;
    for (int y = 0; y < 480; ++y)
        for (int x = 0; x < 640; ++x)
            if (t.object_id.at<int>(y, x) == kStandardPlaneId && !t.lit.at<uchar>(y, x))
                (x < 320 ? left : right)++;
    assert_true(left > 10 * (right + 1));
}

// Four-step phase shifting: modulation amplitude at each pixel.
cv::Mat modulation(const Renderer &r, double period, bool camera_frame = false) {
    cv::Mat I[4];
    for (int k = 0; k < 4; ++k) {
        cv::Mat p = fringe_pattern(proj_size(r.calibration()), period, k * CV_PI / 2);
        if (camera_frame)
            r.render(p, k).convertTo(I[k], CV_32F);
        else
            I[k] = r.render_linear(p);
    }
    cv::Mat a = I[0] - I[2], b = I[1] - I[3], m;
    cv::magnitude(a, b, m);
    return m * 0.5;
}

void test_projector_defocus(void **) {
    const geometry::Calibration c = small_rig();
    RenderOptions o = quiet();
    Renderer sharp(flat_plane(300), c, o);
    o.projector_defocus = 2.0;
    Renderer blurred(flat_plane(300), c, o);
    const double period = 16;
    const cv::Mat ms = modulation(sharp, period), mb = modulation(blurred, period);
    const cv::Rect roi(100, 80, 120, 80);
    const double ratio = cv::mean(mb(roi))[0] / cv::mean(ms(roi))[0];
    // A Gaussian blur attenuates a sinusoid of period P by exp(-2 pi^2 sigma^2 / P^2).
    const double expect = std::exp(-2 * CV_PI * CV_PI * 4.0 / (period * period));
    std::printf("  projector defocus: modulation ratio %.4f, expected %.4f\n", ratio, expect);
    assert_true(std::fabs(ratio - expect) < 0.01);
    // The mean light is unchanged.
    const cv::Mat w(proj_size(c), CV_32F, cv::Scalar(0.5));
    assert_true(std::fabs(cv::mean(sharp.render_linear(w)(roi))[0] -
                          cv::mean(blurred.render_linear(w)(roi))[0]) < 1e-3);
}

void test_camera_defocus_and_noise(void **) {
    const geometry::Calibration c = small_rig();
    RenderOptions o = quiet();
    o.noise_sigma = 0;
    Renderer sharp(flat_plane(300), c, o);
    o.camera_defocus = 1.5;
    Renderer blurred(flat_plane(300), c, o);
    const cv::Rect roi(100, 80, 120, 80);
    const double ms = cv::mean(modulation(sharp, 12, true)(roi))[0];
    const double mb = cv::mean(modulation(blurred, 12, true)(roi))[0];
    std::printf("  camera defocus: modulation %.2f -> %.2f DN\n", ms, mb);
    assert_true(mb < 0.8 * ms);
    assert_true(mb > 0.05 * ms);

    // Noise: deterministic per (seed, frame), sigma as asked.
    RenderOptions on = quiet();
    on.noise_sigma = 2.0;
    on.ambient = 0.2;
    Renderer rn(flat_plane(300, 0.4), c, on);
    const cv::Mat w(proj_size(c), CV_8U, cv::Scalar(200));
    const cv::Mat a = rn.render(w, 0), a2 = rn.render(w, 0), b = rn.render(w, 1);
    assert_int_equal(cv::norm(a, a2, cv::NORM_INF), 0);
    assert_true(cv::norm(a, b, cv::NORM_INF) > 0);
    cv::Mat d;
    cv::subtract(a, b, d, cv::noArray(), CV_32F);
    cv::Scalar mean, sd;
    cv::meanStdDev(d, mean, sd);
    const double sigma = sd[0] / std::sqrt(2.0);
    std::printf("  noise: measured sigma %.3f DN (asked 2, plus quantisation)\n", sigma);
    assert_true(std::fabs(sigma - std::sqrt(4 + 1 / 12.0)) < 0.1);
    RenderOptions other = on;
    other.seed = 99;
    Renderer ro(flat_plane(300, 0.4), c, other);
    assert_true(cv::norm(a, ro.render(w, 0), cv::NORM_INF) > 0);
    // Shot noise grows with the signal.
    RenderOptions os = quiet();
    os.electrons_per_dn = 0.5; // variance = signal * 2
    Renderer rs(flat_plane(300, 0.4), c, os);
    cv::subtract(rs.render(w, 0), rs.render(w, 1), d, cv::noArray(), CV_32F);
    cv::meanStdDev(d(roi), mean, sd);
    const double level = cv::mean(rs.render_linear(w)(roi))[0];
    const double shot = sd[0] / std::sqrt(2.0);
    std::printf("  shot noise: %.2f DN at %.1f DN (expected %.2f)\n", shot, level,
                std::sqrt(level / 0.5));
    assert_true(std::fabs(shot - std::sqrt(level / 0.5)) < 0.1 * std::sqrt(level / 0.5));
}

// ---- Checkerboards ----------------------------------------------------------------------------

struct BoardView {
    std::vector<cv::Point2f> found;
    std::vector<cv::Point2d> truth;
    double worst = 1e9;
};

BoardView render_board(const geometry::Calibration &c, const Pose &pose, int cols, int rows,
                       double square) {
    Scene s;
    s.name = "board";
    s.objects.push_back(make_checkerboard(7, cols, rows, square, pose, 1.2 * square));
    RenderOptions o;
    o.supersample = 4;
    o.noise_sigma = 1;
    o.ambient = 0.3;
    // A real lens blurs about a pixel. Without it, cv::cornerSubPix (which resamples the
    // window bilinearly) is biased by up to ~0.15 px on perfectly sharp oblique edges, as it is
    // on an independent homography rendering of the same board.
    o.camera_defocus = 1.0;
    Renderer r(s, c, o);
    const cv::Mat img = r.render_uniform(0.8);
    BoardView v;
    for (const cv::Point3d &X : checkerboard_corners(cols, rows, square, pose))
        v.truth.push_back(geometry::project_point(c.camera, X));
    if (!cv::findChessboardCorners(img, cv::Size(cols, rows), v.found,
                                   cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE))
        return v;
    cv::cornerSubPix(img, v.found, cv::Size(9, 9), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 100, 1e-4));
    v.worst = 0;
    for (const cv::Point2f &f : v.found) {
        double best = 1e9;
        for (const cv::Point2d &t : v.truth)
            best = std::min(best, cv::norm(cv::Point2d(f) - t));
        v.worst = std::max(v.worst, best);
    }
    return v;
}

void test_checkerboard_found_at_truth(void **) {
    const geometry::Calibration c = standard_rig();
    Pose pose;
    pose.R = look_rotation(cv::Vec3d(0.25, -0.15, 1));
    const double sq = 7;
    pose.t = cv::Vec3d(-4 * sq, -2.5 * sq, 300);
    const BoardView v = render_board(c, pose, 9, 6, sq);
    std::printf("  checkerboard: %zu corners found, worst %.4f px from the projected truth\n",
                v.found.size(), v.worst);
    assert_int_equal(v.found.size(), 54);
    assert_true(v.worst < 0.1);
}

// Residual (px) of the straight-line fit through points.
double line_residual(const std::vector<cv::Point2d> &pts) {
    cv::Vec4f l;
    std::vector<cv::Point2f> f(pts.begin(), pts.end());
    cv::fitLine(f, l, cv::DIST_L2, 0, 1e-6, 1e-6);
    double worst = 0;
    for (const cv::Point2d &p : pts)
        worst = std::max(worst, std::fabs((p.x - l[2]) * l[1] - (p.y - l[3]) * l[0]));
    return worst;
}

void test_distortion_bends_lines(void **) {
    RigSpec s;
    s.camera_dist = cv::Vec<double, 5>(-0.4, 0.1, 0, 0, 0); // strong barrel distortion
    const geometry::Calibration c = make_rig(s);
    Pose pose;
    const double sq = 8;
    pose.t = cv::Vec3d(-5 * sq, -3.5 * sq, 250);
    const BoardView v = render_board(c, pose, 11, 8, sq);
    std::printf("  distorted board: %zu corners, worst %.4f px from the distorted projection\n",
                v.found.size(), v.worst);
    assert_int_equal(v.found.size(), 88);
    assert_true(v.worst < 0.1);
    // Rows of corners: straight in space, bent in the image by the lens; undistorting the
    // detected corners with the model straightens them.
    double bent = 0, straight = 0;
    for (int j = 0; j < 8; j += 7) {
        std::vector<cv::Point2d> row, und;
        for (int i = 0; i < 11; ++i) {
            const cv::Point2d t = v.truth[size_t(j * 11 + i)];
            cv::Point2d f;
            double best = 1e9;
            for (const cv::Point2f &p : v.found)
                if (cv::norm(cv::Point2d(p) - t) < best) {
                    best = cv::norm(cv::Point2d(p) - t);
                    f = p;
                }
            row.push_back(f);
            const cv::Point2d n = geometry::undistort_point(c.camera, f);
            und.emplace_back(n.x * c.camera.K(0, 0), n.y * c.camera.K(1, 1));
        }
        bent = std::max(bent, line_residual(row));
        straight = std::max(straight, line_residual(und));
    }
    std::printf("  line residual: %.2f px as imaged, %.3f px undistorted\n", bent, straight);
    assert_true(bent > 1.0);
    assert_true(straight < 0.1);
}

// ---- Meshes, bad input ------------------------------------------------------------------------

void test_mesh_quad(void **) {
    // A 60 x 60 mm square at z = 280 made of two triangles, in front of the standard plane.
    Mesh m;
    m.vertices = {{-30, -30, 280}, {30, -30, 280}, {30, 30, 280}, {-30, 30, 280}};
    m.faces = {{0, 1, 2}, {0, 2, 3}};
    Scene s = flat_plane(330);
    Object o;
    o.id = 5;
    o.shape = m;
    o.material.albedo = 0.3;
    s.objects.push_back(o);
    const geometry::Calibration c = small_rig();
    Renderer r(s, c, quiet());
    assert_int_equal(r.truth().object_id.at<int>(120, 160), 5);
    assert_true(std::fabs(r.truth().depth.at<float>(120, 160) - 280) < 1e-3);
    assert_true(std::fabs(r.truth().depth.at<float>(5, 5) - 330) < 1e-3);
    assert_int_equal(r.truth().object_id.at<int>(5, 5), 1);
    // A larger mesh: a sphere tessellated finely matches the analytic sphere's depth.
    Mesh ball;
    const int nu = 96, nv = 48;
    for (int j = 0; j <= nv; ++j)
        for (int i = 0; i < nu; ++i) {
            const double th = CV_PI * j / nv, ph = 2 * CV_PI * i / nu;
            ball.vertices.emplace_back(12.7 * std::sin(th) * std::cos(ph), 12.7 * std::cos(th),
                                       300 + 12.7 * std::sin(th) * std::sin(ph));
        }
    for (int j = 0; j < nv; ++j)
        for (int i = 0; i < nu; ++i) {
            const int a = j * nu + i, b = j * nu + (i + 1) % nu;
            ball.faces.emplace_back(a, b, b + nu);
            ball.faces.emplace_back(a, b + nu, a + nu);
        }
    Scene sb = flat_plane(330);
    Object ob;
    ob.id = 2;
    ob.shape = ball;
    sb.objects.push_back(ob);
    Renderer rb(sb, c, quiet());
    Renderer ra(sphere_on_plane(), c, quiet());
    double worst = 0;
    for (int y = 100; y < 140; ++y)
        for (int x = 140; x < 180; ++x)
            worst = std::max(worst, double(std::fabs(rb.truth().depth.at<float>(y, x) -
                                                     ra.truth().depth.at<float>(y, x))));
    // Chord error of the tessellation: r (1 - cos(pi / 48)) ~ 0.03 mm.
    assert_true(worst < 0.05);
}

void test_bad_input(void **) {
    const geometry::Calibration c = small_rig();
    Renderer r(flat_plane(300), c, quiet());
    assert_true(throws_with([&] { r.render(cv::Mat(100, 100, CV_8U)); }, "pattern is 100x100"));
    assert_true(throws_with([&] { r.render(cv::Mat(proj_size(c), CV_8UC3)); }, "one channel"));
    assert_true(throws_with([&] { r.render(cv::Mat()); }, "pattern"));
    assert_true(throws_with([&] { r.render_uniform(2); }, "[0, 1]"));
    RenderOptions o;
    o.bits = 12;
    assert_true(throws_with([&] { Renderer(flat_plane(300), c, o); }, "bits"));
    o = RenderOptions{};
    o.supersample = 0;
    assert_true(throws_with([&] { Renderer(flat_plane(300), c, o); }, "supersample"));
    o = RenderOptions{};
    o.noise_sigma = std::nan("");
    assert_true(throws_with([&] { Renderer(flat_plane(300), c, o); }, "noise_sigma"));
    o = RenderOptions{};
    o.projector_gamma = -1;
    assert_true(throws_with([&] { Renderer(flat_plane(300), c, o); }, "projector_gamma"));
    Scene s = sphere_on_plane();
    std::get<Sphere>(s.objects[1].shape).radius = -1;
    assert_true(throws_with([&] { Renderer(s, c); }, "sphere radius"));
    s = sphere_on_plane();
    s.objects[0].material.albedo = 1.5;
    assert_true(throws_with([&] { Renderer(s, c); }, "albedo"));
    s = flat_plane(300);
    Mesh m;
    m.vertices = {{0, 0, 300}, {1, 0, 300}};
    m.faces = {{0, 1, 2}};
    Object o2;
    o2.shape = m;
    s.objects.push_back(o2);
    assert_true(throws_with([&] { Renderer(s, c); }, "out of range"));
    geometry::Calibration bad = c;
    bad.camera.K(0, 0) = 0;
    assert_true(throws_with([&] { Renderer(flat_plane(300), bad); }, "focal"));
    assert_true(throws_with([&] { make_checkerboard(1, 1, 5, 10, Pose{}); }, "inner corners"));
    RigSpec huge;
    huge.camera = {20000, 20000};
    assert_true(throws_with([&] { Renderer(flat_plane(300), make_rig(huge)); }, "too much memory"));
}

// An empty scene renders black (plus nothing), with NaN depth.
void test_empty_scene(void **) {
    Scene s;
    Renderer r(s, small_rig(), quiet());
    assert_true(std::isnan(r.truth().depth.at<float>(10, 10)));
    assert_int_equal(r.truth().object_id.at<int>(10, 10), -1);
    assert_int_equal(cv::countNonZero(r.render_uniform(1)), 0);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_truth_consistent),
        cmocka_unit_test(test_ramp_round_trip),
        cmocka_unit_test(test_flat_plane_intensity),
        cmocka_unit_test(test_shadow_behind_sphere),
        cmocka_unit_test(test_projector_defocus),
        cmocka_unit_test(test_camera_defocus_and_noise),
        cmocka_unit_test(test_checkerboard_found_at_truth),
        cmocka_unit_test(test_distortion_bends_lines),
        cmocka_unit_test(test_mesh_quad),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_empty_scene),
    };
    return cmocka_run_group_tests_name("render", tests, nullptr, nullptr);
}
