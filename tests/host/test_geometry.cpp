// Geometry: calibration file I/O and validation, the distortion model, triangulation.
#include "core/error.hpp"
#include "geometry/calibration.hpp"
#include "geometry/triangulate.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe::geometry;

namespace {

std::string g_dir;

// A rig like the standard one: projector to the side (and, with `vertical`, also above) of
// the camera, turned toward a point 300 mm ahead, both devices with distortion.
Calibration test_rig(bool vertical = false) {
    Calibration c;
    c.camera.width = 640;
    c.camera.height = 480;
    c.camera.K = cv::Matx33d(1800, 0, 319.5, 0, 1800, 239.5, 0, 0, 1);
    c.camera.dist = cv::Vec<double, 5>(-0.05, 0.02, 0.0005, -0.0003, 0.001);
    c.projector.width = 1280;
    c.projector.height = 720;
    c.projector.K = cv::Matx33d(2000, 0, 639.5, 0, 2010, 359.5, 0, 0, 1);
    c.projector.dist = cv::Vec<double, 5>(0.03, -0.01, -0.0004, 0.0002, 0.0);
    cv::Vec3d C(80, vertical ? -60 : 0, 0);
    cv::Vec3d z = cv::normalize(cv::Vec3d(0, 0, 300) - C);
    cv::Vec3d x = cv::normalize(cv::Vec3d(0, 1, 0).cross(z));
    cv::Vec3d y = z.cross(x);
    c.R = cv::Matx33d(x[0], x[1], x[2], y[0], y[1], y[2], z[0], z[1], z[2]);
    c.T = -(c.R * C);
    return c;
}

std::string path_of(const char *name) {
    return g_dir + "/" + name;
}

void write_text(const std::string &path, const std::string &text) {
    std::ofstream f(path);
    f << text;
}

std::string read_text(const std::string &path) {
    std::ifstream f(path);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
}

// Expects load_calibration(path) to throw an Error whose message contains every needle.
void expect_load_error(const std::string &path, std::initializer_list<const char *> needles) {
    try {
        load_calibration(path);
    } catch (const fringe::Error &e) {
        std::string m = e.what();
        for (const char *n : needles) {
            if (m.find(n) == std::string::npos) {
                std::fprintf(stderr, "message '%s' lacks '%s'\n", m.c_str(), n);
                fail();
            }
        }
        return;
    }
    std::fprintf(stderr, "no error for %s\n", path.c_str());
    fail();
}

// Replaces the first occurrence of `from` (which must exist) in the saved rig's text.
std::string edited_rig(const std::string &from, const std::string &to) {
    std::string good = path_of("good.yml");
    save_calibration(test_rig(), good);
    std::string t = read_text(good);
    size_t at = t.find(from);
    assert_true(at != std::string::npos);
    t.replace(at, from.size(), to);
    return t;
}

void test_save_load_round_trip(void **) {
    Calibration c = test_rig(true);
    std::string p = path_of("rt.yml");
    save_calibration(c, p);
    Calibration d = load_calibration(p);
    assert_int_equal(d.camera.width, 640);
    assert_int_equal(d.projector.height, 720);
    assert_true(cv::norm(cv::Mat(c.camera.K), cv::Mat(d.camera.K)) < 1e-12);
    assert_true(cv::norm(cv::Mat(c.projector.dist), cv::Mat(d.projector.dist)) < 1e-15);
    assert_true(cv::norm(cv::Mat(c.R), cv::Mat(d.R)) < 1e-12);
    assert_true(cv::norm(cv::Mat(c.T), cv::Mat(d.T)) < 1e-12);
}

void test_load_errors(void **) {
    expect_load_error(path_of("does-not-exist.yml"), {"does-not-exist.yml", "cannot open"});

    write_text(path_of("garbage.yml"), "%YAML:1.0\n---\ncamera_width: [1, 2\n");
    expect_load_error(path_of("garbage.yml"), {"garbage.yml"});

    const char *nodes[] = {"camera_width",
                           "camera_height",
                           "camera_matrix",
                           "camera_distortion",
                           "projector_width",
                           "projector_height",
                           "projector_matrix",
                           "projector_distortion",
                           "R",
                           "T"};
    for (const char *n : nodes) {
        // Rename the node so it is missing.
        std::string t = edited_rig(std::string("\n") + n + ":", std::string("\nx_") + n + ":");
        write_text(path_of("missing.yml"), t);
        expect_load_error(path_of("missing.yml"), {"missing.yml", "missing node", n});
    }

    write_text(path_of("w.yml"), edited_rig("camera_width: 640", "camera_width: 0"));
    expect_load_error(path_of("w.yml"), {"w.yml", "camera_width", "positive"});
    write_text(path_of("w2.yml"), edited_rig("camera_width: 640", "camera_width: 640.5"));
    expect_load_error(path_of("w2.yml"), {"camera_width", "integer"});
    write_text(path_of("w3.yml"), edited_rig("camera_width: 640", "camera_width: abc"));
    expect_load_error(path_of("w3.yml"), {"camera_width", "integer"});

    // Wrong shape: camera_matrix 3x3 -> declared 1x9.
    {
        std::string t = edited_rig("camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3",
                                   "camera_matrix: !!opencv-matrix\n   rows: 1\n   cols: 9");
        write_text(path_of("shape.yml"), t);
        expect_load_error(path_of("shape.yml"), {"camera_matrix", "3x3", "1x9"});
    }
    {
        std::string t = edited_rig("T: !!opencv-matrix\n   rows: 3\n   cols: 1",
                                   "T: !!opencv-matrix\n   rows: 2\n   cols: 1");
        // Two rows declared, three values present: OpenCV rejects it, or the shape is wrong.
        write_text(path_of("shapeT.yml"), t);
        expect_load_error(path_of("shapeT.yml"), {"'T'"});
    }
    write_text(path_of("scalar.yml"),
               edited_rig("R: !!opencv-matrix", "R: 5\nRx: !!opencv-matrix"));
    expect_load_error(path_of("scalar.yml"), {"'R'", "3x3"});

    // Non-finite values, bad focal length, skew, not a rotation, no baseline.
    auto bad = [&](Calibration c, std::initializer_list<const char *> needles) {
        std::string p = path_of("bad.yml");
        save_calibration(c, p);
        expect_load_error(p, needles);
    };
    Calibration c = test_rig();
    c.camera.K(0, 2) = std::nan("");
    bad(c, {"bad.yml", "camera_matrix", "non-finite"});
    c = test_rig();
    c.projector.dist[1] = std::numeric_limits<double>::infinity();
    bad(c, {"projector_distortion", "non-finite"});
    c = test_rig();
    c.camera.K(1, 1) = -5;
    bad(c, {"camera_matrix", "focal"});
    c = test_rig();
    c.projector.K(0, 0) = 0;
    bad(c, {"projector_matrix", "focal"});
    c = test_rig();
    c.camera.K(0, 1) = 0.5;
    bad(c, {"camera_matrix", "skew"});
    c = test_rig();
    c.R(0, 0) *= 1.01;
    bad(c, {"R is not orthonormal"});
    c = test_rig();
    c.R = cv::Matx33d(1, 0, 0, 0, 1, 0, 0, 0, -1);
    bad(c, {"R", "reflection"});
    c = test_rig();
    c.T = cv::Vec3d(0, 0, 0);
    bad(c, {"T is zero"});
    c = test_rig();
    c.T[2] = std::nan("");
    bad(c, {"'T'", "non-finite"});
    c = test_rig();
    c.projector.height = -720;
    bad(c, {"projector_width/projector_height", "positive"});
}

void test_distortion_round_trip(void **) {
    Calibration c = test_rig();
    for (const Intrinsics *in : {&c.camera, &c.projector}) {
        double worst = 0;
        for (int y = -10; y <= in->height + 10; y += 7) {
            for (int x = -10; x <= in->width + 10; x += 7) {
                cv::Point2d px(x + 0.37, y + 0.61);
                cv::Point2d n = undistort_point(*in, px);
                assert_true(std::isfinite(n.x) && std::isfinite(n.y));
                cv::Point2d back = project_point(*in, {n.x * 250, n.y * 250, 250});
                worst = std::max(worst, cv::norm(back - px));
                // Started from a neighbour's solution (or a poor guess): the same point.
                cv::Point2d g = undistort_point(*in, px, {n.x + 3e-4, n.y - 2e-4});
                assert_true(cv::norm(g - n) * in->K(0, 0) < 1e-9);
                g = undistort_point(*in, px, {5.0, -7.0});
                assert_true(cv::norm(g - n) * in->K(0, 0) < 1e-9);
            }
        }
        assert_true(worst < 1e-9);
    }
    // project_point agrees with OpenCV's model.
    std::vector<cv::Point3d> pts = {{10, -20, 300}, {-40, 30, 280}, {0, 0, 500}, {55, 41, 310}};
    std::vector<cv::Point2d> ocv;
    cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cv::Mat(c.camera.K),
                      cv::Mat(c.camera.dist), ocv);
    for (size_t i = 0; i < pts.size(); ++i)
        assert_true(cv::norm(project_point(c.camera, pts[i]) - ocv[i]) < 1e-9);
    // Behind the device: NaN; NaN in: NaN out.
    assert_true(std::isnan(project_point(c.camera, {1, 2, -3}).x));
    assert_true(std::isnan(undistort_point(c.camera, {std::nan(""), 3}).x));
    cv::Point3d pc = projector_centre(c);
    assert_true(cv::norm(pc - cv::Point3d(80, 0, 0)) < 1e-9);
}

// Random points in front of the rig, projected into both devices (with distortion) and
// triangulated back.
void check_triangulation(bool vertical) {
    Calibration c = test_rig(vertical);
    Triangulator tri(c);
    cv::RNG rng(7);
    double worst_col = 0, worst_row = 0, worst_pt = 0;
    int n = 0;
    for (int i = 0; i < 2000; ++i) {
        cv::Point3d X(rng.uniform(-40.0, 40.0), rng.uniform(-30.0, 30.0),
                      rng.uniform(220.0, 420.0));
        cv::Point2d cp = project_point(c.camera, X);
        cv::Vec3d Xp = c.R * cv::Vec3d(X.x, X.y, X.z) + c.T;
        cv::Point2d pp = project_point(c.projector, {Xp[0], Xp[1], Xp[2]});
        if (cp.x < 0 || cp.y < 0 || cp.x > 639 || cp.y > 479)
            continue;
        ++n;
        cv::Point3d Y;
        assert_true(tri.from_column(cp, pp.x, Y));
        worst_col = std::max(worst_col, cv::norm(Y - X));
        if (vertical) {
            assert_true(tri.from_row(cp, pp.y, Y));
            worst_row = std::max(worst_row, cv::norm(Y - X));
        }
        double gap = -1;
        assert_true(tri.from_point(cp, pp, Y, &gap));
        worst_pt = std::max(worst_pt, cv::norm(Y - X));
        assert_true(gap >= 0 && gap < 1e-6);
    }
    assert_true(n > 1000);
    std::printf("  triangulation (vertical=%d): worst column %.2e mm, row %.2e mm, point %.2e mm\n",
                int(vertical), worst_col, worst_row, worst_pt);
    assert_true(worst_col < 1e-6);
    assert_true(worst_row < 1e-6);
    assert_true(worst_pt < 1e-6);
}

void test_triangulate_points(void **) {
    check_triangulation(false);
    check_triangulation(true);
}

void test_triangulate_integer_pixels_and_images(void **) {
    Calibration c = test_rig(true);
    Triangulator tri(c);
    // A plane z = 300 + 0.1 x: for each camera pixel the true point, then its projector pixel.
    cv::Mat px(480, 640, CV_32F), py(480, 640, CV_32F);
    cv::Mat truth(480, 640, CV_64FC3);
    for (int y = 0; y < 480; ++y) {
        for (int x = 0; x < 640; ++x) {
            cv::Point2d n = undistort_point(c.camera, {double(x), double(y)});
            double s = 300 / (1 - 0.1 * n.x); // z = s, x = s n.x: z = 300 + 0.1 x
            cv::Vec3d X(s * n.x, s * n.y, s);
            truth.at<cv::Vec3d>(y, x) = X;
            cv::Vec3d Xp = c.R * X + c.T;
            cv::Point2d pp = project_point(c.projector, {Xp[0], Xp[1], Xp[2]});
            px.at<float>(y, x) = float(pp.x);
            py.at<float>(y, x) = float(pp.y);
        }
    }
    px.at<float>(10, 10) = std::nanf("");
    cv::Mat cloud = tri.triangulate(px, cv::Mat());
    assert_int_equal(cloud.type(), CV_32FC3);
    assert_true(std::isnan(cloud.at<cv::Vec3f>(10, 10)[0]));
    double worst = 0;
    for (int y = 0; y < 480; y += 3)
        for (int x = 0; x < 640; x += 3) {
            if (x == 10 && y == 10)
                continue;
            cv::Vec3f p = cloud.at<cv::Vec3f>(y, x);
            worst = std::max(worst, cv::norm(cv::Vec3d(p) - truth.at<cv::Vec3d>(y, x)));
        }
    // Float projector coordinates (~3e-5 px) bound the accuracy here.
    assert_true(worst < 5e-3);
    cv::Mat both = tri.triangulate(px, py);
    cv::Mat rows = tri.triangulate(cv::Mat(), py);
    assert_true(std::isfinite(both.at<cv::Vec3f>(100, 100)[2]));
    assert_true(std::isfinite(rows.at<cv::Vec3f>(100, 100)[2]));
    assert_true(std::fabs(both.at<cv::Vec3f>(100, 100)[2] - truth.at<cv::Vec3d>(100, 100)[2]) <
                5e-3);
    // Bad input: a clear error.
    bool threw = false;
    try {
        tri.triangulate(cv::Mat(480, 320, CV_32F), cv::Mat());
    } catch (const fringe::Error &e) {
        threw = std::string(e.what()).find("proj_x") != std::string::npos;
    }
    assert_true(threw);
    threw = false;
    try {
        tri.triangulate(cv::Mat(480, 640, CV_64F), cv::Mat());
    } catch (const fringe::Error &e) {
        threw = std::string(e.what()).find("CV_32F") != std::string::npos;
    }
    assert_true(threw);
    threw = false;
    try {
        tri.triangulate(cv::Mat(), cv::Mat());
    } catch (const fringe::Error &) {
        threw = true;
    }
    assert_true(threw);
}

void test_triangulate_degenerate(void **) {
    // Without projector distortion the column surfaces are planes, so a ray can run parallel
    // to one (with distortion the surface bends and the same ray may cross it).
    Calibration c = test_rig();
    c.projector.dist = cv::Vec<double, 5>(0, 0, 0, 0, 0);
    Triangulator tri(c);
    cv::Point3d Y;
    const cv::Point2d cam(300.25, 200.5);
    cv::Point2d n = undistort_point(c.camera, cam);
    cv::Vec3d d(n.x, n.y, 1);
    // The column where the camera ray's point at infinity lands: the ray never reaches it.
    cv::Vec3d a = c.R * d;
    cv::Point2d vanish = project_point(c.projector, {a[0], a[1], a[2]});
    assert_false(tri.from_column(cam, vanish.x, Y));
    // A projector pixel whose ray is parallel to the camera ray.
    assert_false(tri.from_point(cam, vanish, Y));
    // A point behind the camera: its projector column is met only at negative camera depth.
    cv::Point3d B(-n.x * 200, -n.y * 200, -200);
    cv::Vec3d Bp = c.R * cv::Vec3d(B.x, B.y, B.z) + c.T;
    cv::Point2d bp = project_point(c.projector, {Bp[0], Bp[1], Bp[2]});
    if (std::isfinite(bp.x))
        assert_false(tri.from_point(cam, bp, Y));
    // Far outside the projector's field: no solution in front of both devices.
    assert_false(tri.from_column(cam, 1e9, Y));
    assert_false(tri.from_column(cam, std::nan(""), Y));
    assert_false(tri.from_point(cam, {std::nan(""), 5}, Y));
    // A calibration that is not usable is refused.
    Calibration bad = c;
    bad.T = cv::Vec3d(0, 0, 0);
    bool threw = false;
    try {
        Triangulator t2(bad);
    } catch (const fringe::Error &) {
        threw = true;
    }
    assert_true(threw);
}

} // namespace

int main() {
    char tmpl[] = "/tmp/fringe-test-geometry-XXXXXX";
    if (!mkdtemp(tmpl))
        return 1;
    g_dir = tmpl;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_save_load_round_trip),
        cmocka_unit_test(test_load_errors),
        cmocka_unit_test(test_distortion_round_trip),
        cmocka_unit_test(test_triangulate_points),
        cmocka_unit_test(test_triangulate_integer_pixels_and_images),
        cmocka_unit_test(test_triangulate_degenerate),
    };
    int rc = cmocka_run_group_tests_name("geometry", tests, nullptr, nullptr);
    std::string cmd = "rm -rf '" + g_dir + "'";
    if (std::system(cmd.c_str()) != 0)
        std::fprintf(stderr, "could not remove %s\n", g_dir.c_str());
    return rc;
}
