// The translucent material of the virtual scanner: a direct reflection plus a subsurface tail.
#include "core/error.hpp"
#include "geometry/calibration.hpp"
#include "render/renderer.hpp"
#include "render/scene.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using namespace fringe::render;

namespace {

geometry::Calibration small_rig() {
    RigSpec s;
    s.camera = {320, 240};
    s.camera_f = 900;
    s.projector = {640, 360};
    s.projector_f = 1000;
    return make_rig(s);
}

Scene translucent_scene(double mfp, double direct) {
    Scene s = sphere_on_plane();
    Material &m = s.objects[1].material;
    m.kind = MaterialKind::Translucent;
    m.mean_free_path_mm = mfp;
    m.direct_fraction = direct;
    return s;
}

RenderOptions quiet() {
    RenderOptions o;
    o.noise_sigma = 0;
    o.ambient = 0;
    return o;
}

// Four-step phase shifting of vertical fringes of `period` projector pixels: modulation and
// phase (rad) per camera pixel.
void phase_shift(const Renderer &r, double period, cv::Mat &mod, cv::Mat &phase) {
    const geometry::Intrinsics &P = r.calibration().projector;
    cv::Mat I[4];
    for (int k = 0; k < 4; ++k) {
        cv::Mat p(P.height, P.width, CV_32F);
        for (int y = 0; y < P.height; ++y)
            for (int x = 0; x < P.width; ++x)
                p.at<float>(y, x) =
                    float(0.5 + 0.5 * std::cos(2 * CV_PI * x / period + k * CV_PI / 2));
        I[k] = r.render_linear(p);
    }
    // I_k = A + B cos(phi + k pi / 2): I0 - I2 = 2B cos(phi), I3 - I1 = 2B sin(phi).
    cv::Mat c = I[0] - I[2], s = I[3] - I[1];
    cv::magnitude(c, s, mod);
    mod *= 0.5;
    cv::phase(c, s, phase);
}

// Mean over sphere pixels facing the camera (away from the limb), lit and uniform.
cv::Mat sphere_mask(const Renderer &r) {
    const GroundTruth &t = r.truth();
    cv::Mat m(t.depth.size(), CV_8U, cv::Scalar(0));
    for (int y = 0; y < m.rows; ++y)
        for (int x = 0; x < m.cols; ++x) {
            if (t.object_id.at<int>(y, x) != kStandardSphereId || !t.uniform.at<uchar>(y, x))
                continue;
            const cv::Vec3d X(t.points.at<cv::Vec3f>(y, x)), N(t.normal.at<cv::Vec3f>(y, x));
            if (-N.dot(cv::normalize(X)) > 0.8)
                m.at<uchar>(y, x) = 255;
        }
    return m;
}

void test_direct_only_is_lambertian(void **) {
    const geometry::Calibration c = small_rig();
    Renderer a(sphere_on_plane(), c, quiet());
    Renderer b(translucent_scene(0.5, 1.0), c, quiet());
    const cv::Mat p = cv::Mat(c.projector.height, c.projector.width, CV_8U, cv::Scalar(200));
    assert_true(cv::norm(a.render_linear(p), b.render_linear(p), cv::NORM_INF) < 1e-4);
}

void test_energy_and_modulation(void **) {
    const geometry::Calibration c = small_rig();
    Renderer opaque(sphere_on_plane(), c, quiet());
    Renderer tr(translucent_scene(0.5, 0.3), c, quiet());
    const cv::Mat mask = sphere_mask(opaque);
    assert_true(cv::countNonZero(mask) > 1000);
    // Under uniform light the tail returns the light the direct part lacks.
    const cv::Mat w(c.projector.height, c.projector.width, CV_32F, cv::Scalar(1));
    const double eo = cv::mean(opaque.render_linear(w), mask)[0];
    const double et = cv::mean(tr.render_linear(w), mask)[0];
    std::printf("  white level: opaque %.2f DN, translucent %.2f DN\n", eo, et);
    assert_true(std::fabs(et / eo - 1) < 0.01);
    // Fine fringes lose part of the tail's modulation (it is blurred), coarse ones keep it.
    cv::Mat mo, mt, po, pt;
    double ratio[2];
    const double periods[2] = {6, 96};
    for (int k = 0; k < 2; ++k) {
        phase_shift(opaque, periods[k], mo, po);
        phase_shift(tr, periods[k], mt, pt);
        ratio[k] = cv::mean(mt, mask)[0] / cv::mean(mo, mask)[0];
    }
    std::printf("  modulation ratio translucent/opaque: %.3f (period 6), %.3f (period 96)\n",
                ratio[0], ratio[1]);
    // The direct 30 % always keeps its modulation; the tail keeps less of it the finer the
    // fringes (its blur sigma, ~1.7 projector px at the mean depth, is a quarter of period 6).
    assert_true(ratio[0] > 0.3);
    assert_true(ratio[0] < ratio[1] - 0.2);
    assert_true(ratio[1] > 0.95);
}

// The tail lies below the surface, so its light comes from other projector columns: the
// decoded phase is biased, more so for a longer mean free path.
void test_phase_bias_grows_with_path(void **) {
    const geometry::Calibration c = small_rig();
    Renderer opaque(sphere_on_plane(), c, quiet());
    const cv::Mat mask = sphere_mask(opaque);
    const double period = 24;
    cv::Mat mo, po;
    phase_shift(opaque, period, mo, po);
    double bias[2];
    const double mfp[2] = {0.2, 1.0};
    for (int k = 0; k < 2; ++k) {
        Renderer tr(translucent_scene(mfp[k], 0.3), c, quiet());
        cv::Mat mt, pt;
        phase_shift(tr, period, mt, pt);
        double sum = 0;
        int n = 0;
        for (int y = 0; y < mask.rows; ++y)
            for (int x = 0; x < mask.cols; ++x) {
                if (!mask.at<uchar>(y, x))
                    continue;
                double d = pt.at<float>(y, x) - po.at<float>(y, x);
                d = std::remainder(d, 2 * CV_PI);
                sum += std::fabs(d) * period / (2 * CV_PI); // projector pixels
                ++n;
            }
        bias[k] = sum / n;
    }
    std::printf("  mean |phase bias|: %.3f px (mfp 0.2 mm), %.3f px (mfp 1.0 mm)\n", bias[0],
                bias[1]);
    assert_true(bias[0] > 0.01);
    assert_true(bias[1] > 2 * bias[0]);
    assert_true(bias[1] < period / 4);
}

// Wide tail levels are blurred and sampled on a coarse grid: against the full-resolution blur,
// sampled at random points, the error stays within 2 % of the pattern amplitude for every fringe
// period (the worst is where the blur leaves about a third of the amplitude).
void test_coarse_grid_blur(void **) {
    cv::RNG rng(7);
    for (double sigma : {5.0, 12.8, 28.8})
        for (double period : {4.0, 8.0, 16.0, 2.2 * sigma, 4.0 * sigma, 10.0 * sigma}) {
            int step = 1;
            while (step * 2 <= 16 && step * 2 * 2.5 <= sigma)
                step *= 2;
            const int n = 512;
            cv::Mat img(n, n, CV_32F);
            const double th = rng.uniform(0.0, CV_PI);
            for (int y = 0; y < n; ++y)
                for (int x = 0; x < n; ++x)
                    img.at<float>(y, x) =
                        float(0.5 + 0.5 * std::cos(2 * CV_PI *
                                                   (x * std::cos(th) + y * std::sin(th)) / period));
            cv::Mat full, coarse = render::blur_on_grid(img, sigma, step);
            cv::GaussianBlur(img, full, cv::Size(0, 0), sigma, sigma, cv::BORDER_CONSTANT);
            const cv::Mat exact = render::blur_on_grid(img, sigma, 1);
            assert_true(cv::norm(exact, full, cv::NORM_INF) < 1e-6);
            double worst = 0;
            for (int k = 0; k < 2000; ++k) {
                const float x = float(rng.uniform(150.0, n - 150.0)),
                            y = float(rng.uniform(150.0, n - 150.0));
                const float want = render::sample_on_grid(full, 1, x, y);
                worst = std::max(
                    worst, double(std::fabs(render::sample_on_grid(coarse, step, x, y) - want)));
            }
            assert_true(worst < 0.02 * 0.5); // amplitude 0.5
        }
    bool threw = false;
    try {
        render::blur_on_grid(cv::Mat(30, 30, CV_32F, cv::Scalar(0)), 4, 4);
    } catch (const fringe::Error &) {
        threw = true;
    }
    assert_true(threw);
}

void test_translucent_bad_input(void **) {
    const geometry::Calibration c = small_rig();
    bool threw = false;
    try {
        Renderer r(translucent_scene(0, 0.5), c);
    } catch (const Error &e) {
        threw = std::string(e.what()).find("mean_free_path_mm") != std::string::npos;
    }
    assert_true(threw);
    threw = false;
    try {
        Renderer r(translucent_scene(1, 1.5), c);
    } catch (const Error &e) {
        threw = std::string(e.what()).find("direct_fraction") != std::string::npos;
    }
    assert_true(threw);
    RenderOptions o;
    o.subsurface_slices = 0;
    threw = false;
    try {
        Renderer r(translucent_scene(1, 0.5), c, o);
    } catch (const Error &e) {
        threw = std::string(e.what()).find("subsurface_slices") != std::string::npos;
    }
    assert_true(threw);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_direct_only_is_lambertian),
        cmocka_unit_test(test_energy_and_modulation),
        cmocka_unit_test(test_phase_bias_grows_with_path),
        cmocka_unit_test(test_coarse_grid_blur),
        cmocka_unit_test(test_translucent_bad_input),
    };
    return cmocka_run_group_tests_name("render-translucent", tests, nullptr, nullptr);
}
