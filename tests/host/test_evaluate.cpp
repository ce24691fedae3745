// Cloud evaluation: PLY reading (binary and ASCII, bad files), sphere fit, signed distances and
// completeness against the standard scene's truth.
#include "core/error.hpp"
#include "eval/evaluate.hpp"
#include "render/renderer.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <string>

// cmocka last: it defines macros (fail, ...) that clash with the standard library.
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;

static std::string tmp(const char *name) {
    return std::string("/tmp/fringe_eval_") + name;
}

static void write_binary_ply(const std::string &path, const std::vector<cv::Point3f> &pts) {
    std::ofstream o(path, std::ios::binary);
    o << "ply\nformat binary_little_endian 1.0\nelement vertex " << pts.size()
      << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\n"
         "property float quality\nend_header\n";
    for (const auto &p : pts) {
        o.write(reinterpret_cast<const char *>(&p.x), 4);
        o.write(reinterpret_cast<const char *>(&p.y), 4);
        o.write(reinterpret_cast<const char *>(&p.z), 4);
        unsigned char r = 7;
        float q = 0.5f;
        o.write(reinterpret_cast<const char *>(&r), 1);
        o.write(reinterpret_cast<const char *>(&q), 4);
    }
}

static void ply_reading(void **) {
    std::vector<cv::Point3f> pts = {{1, 2, 3}, {-4.5f, 5, 600}};
    write_binary_ply(tmp("a.ply"), pts);
    auto got = eval::read_ply_points(tmp("a.ply"));
    assert_int_equal(got.size(), 2);
    assert_true(got[1].x == -4.5f && got[1].z == 600.f);
    {
        std::ofstream o(tmp("b.ply"));
        o << "ply\nformat ascii 1.0\nelement vertex 1\nproperty double x\nproperty double y\n"
             "property double z\nend_header\n1.5 2.5 3.5\n";
    }
    got = eval::read_ply_points(tmp("b.ply"));
    assert_int_equal(got.size(), 1);
    assert_true(std::abs(got[0].y - 2.5f) < 1e-6f);
    // errors: truncated, not PLY, y before x, missing file
    {
        std::ofstream o(tmp("c.ply"), std::ios::binary);
        o << "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
             "property float y\nproperty float z\nend_header\n"
          << std::string(20, '\0');
    }
    {
        std::ofstream o(tmp("d.ply"));
        o << "solid x\n";
    }
    {
        std::ofstream o(tmp("e.ply"));
        o << "ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nproperty float x\n"
             "property float z\nend_header\n1 2 3\n";
    }
    const char *bad[] = {"c.ply", "d.ply", "e.ply", "missing.ply"};
    for (const char *b : bad) {
        bool threw = false;
        try {
            eval::read_ply_points(tmp(b));
        } catch (const Error &e) {
            threw = std::string(e.what()).find(b) != std::string::npos;
        }
        assert_true(threw);
    }
}

static void sphere_fit(void **) {
    std::mt19937 rng(3);
    std::normal_distribution<double> n(0, 0.01);
    std::vector<cv::Point3d> pts;
    for (int i = 0; i < 2000; i++) {
        double th = 0.2 + 1.0 * i / 2000.0, ph = 0.37 * i;
        cv::Point3d d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), -std::cos(th));
        pts.push_back(cv::Point3d(1, 2, 300) + d * (12.7 + n(rng)));
    }
    auto f = eval::fit_sphere(pts);
    assert_true(f.ok);
    assert_true(std::abs(f.radius - 12.7) < 0.005);
    assert_true(std::abs(f.centre.z - 300) < 0.02);
    assert_true(f.rms < 0.02 && f.rms > 0.005);
    assert_false(eval::fit_sphere({{0, 0, 0}, {1, 0, 0}}).ok);
}

static void truth_cloud_scores_perfect(void **) {
    // The renderer's own ground-truth points are a perfect cloud; a shifted copy is biased.
    auto calib = render::standard_rig();
    auto scene = render::sphere_on_plane();
    render::RenderOptions opt;
    opt.supersample = 1;
    render::Renderer r(scene, calib, opt);
    std::vector<cv::Point3f> pts, deep;
    const cv::Mat &P = r.truth().points;
    for (int v = 0; v < P.rows; v++)
        for (int u = 0; u < P.cols; u++) {
            cv::Vec3f p = P.at<cv::Vec3f>(v, u);
            if (!std::isfinite(p[2]) || !r.truth().lit.at<uchar>(v, u))
                continue;
            pts.emplace_back(p[0], p[1], p[2]);
            float s = 1.0f + 0.1f / std::sqrt(p.dot(p)); // 0.1 mm further along the ray
            deep.emplace_back(p[0] * s, p[1] * s, p[2] * s);
        }
    auto rep = eval::evaluate(pts, scene, calib);
    assert_int_equal(rep.objects.size(), 2);
    const eval::ObjectStats *sphere = nullptr;
    for (const auto &o : rep.objects)
        if (o.shape == "sphere")
            sphere = &o;
    assert_non_null(sphere);
    assert_true(sphere->rms_mm < 1e-3);
    assert_true(std::abs(sphere->fitted_diameter_mm - 25.4) < 1e-3);
    assert_true(sphere->completeness > 0.99);
    assert_int_equal(rep.outliers, 0);
    auto rep2 = eval::evaluate(deep, scene, calib);
    for (const auto &o : rep2.objects) {
        assert_true(o.mean_signed_mm < -0.05); // too deep is negative
        assert_true(o.mean_signed_mm > -0.101);
    }
    assert_non_null(std::strstr(eval::report_json(rep).c_str(), "fitted_diameter_mm"));
    assert_non_null(std::strstr(eval::report_text(rep).c_str(), "sphere"));
}

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(ply_reading),
        cmocka_unit_test(sphere_fit),
        cmocka_unit_test(truth_cloud_scores_perfect),
    };
    return cmocka_run_group_tests_name("evaluate", tests, nullptr, nullptr);
}
