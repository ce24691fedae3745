// Accuracy of every method on the virtual scanner: the standard rig, sphere-on-plane, noise 1 DN.
// Measured against the scene's true geometry. The renderer is built once per binary and each
// method's frames rendered once.
#include "core/error.hpp"
#include "decode/pipeline.hpp"
#include "host/gray_sets.hpp"
#include "patterns/pattern_set.hpp"
#include "render/renderer.hpp"

#include <Eigen/Dense>

#include <cmath>
#include <cstdio>
#include <memory>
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

struct Metrics {
    double diameter = 0;   // fitted sphere diameter (mm)
    double rms_sphere = 0; // RMS distance of sphere points to the true sphere (mm)
    double rms_plane = 0;  // RMS distance of plane points to the true plane (mm)
    double coverage = 0;   // reconstructed fraction of lit, visible, uniform sphere pixels
    double worst = 0;      // largest distance of any point to the nearest true surface (mm)
    size_t points = 0;
};

const Renderer &renderer(double gamma) {
    static std::unique_ptr<Renderer> linear, gamma22;
    auto &r = gamma == 1.0 ? linear : gamma22;
    if (!r) {
        RenderOptions o = standard_options();
        o.projector_gamma = gamma;
        r.reset(new Renderer(sphere_on_plane(), standard_rig(), o));
    }
    return *r;
}

io::FrameStack capture(const patterns::PatternSet &set, const Renderer &r) {
    io::FrameStack st;
    st.bits = 8;
    const auto pats = patterns::render_patterns(set);
    for (size_t i = 0; i < pats.size(); ++i)
        st.frames.push_back(r.render(pats[i], static_cast<int>(i)));
    st.pack();
    return st;
}

// Geometric least-squares sphere fit (Gauss-Newton from the algebraic fit).
Eigen::Vector4d fit_sphere(const std::vector<Eigen::Vector3d> &p) {
    Eigen::MatrixXd A(p.size(), 4);
    Eigen::VectorXd b(p.size());
    for (size_t i = 0; i < p.size(); ++i) {
        A.row(static_cast<Eigen::Index>(i)) << 2 * p[i].x(), 2 * p[i].y(), 2 * p[i].z(), 1;
        b(static_cast<Eigen::Index>(i)) = p[i].squaredNorm();
    }
    const Eigen::Vector4d s = A.colPivHouseholderQr().solve(b);
    Eigen::Vector3d c = s.head<3>();
    double r = std::sqrt(s(3) + c.squaredNorm());
    for (int it = 0; it < 10; ++it) {
        Eigen::MatrixXd J(p.size(), 4);
        Eigen::VectorXd res(p.size());
        for (size_t i = 0; i < p.size(); ++i) {
            const Eigen::Vector3d d = p[i] - c;
            const double n = d.norm();
            res(static_cast<Eigen::Index>(i)) = n - r;
            J.row(static_cast<Eigen::Index>(i)) << -d.x() / n, -d.y() / n, -d.z() / n, -1;
        }
        const Eigen::Vector4d step = J.colPivHouseholderQr().solve(-res);
        c += step.head<3>();
        r += step(3);
        if (step.norm() < 1e-9)
            break;
    }
    return {c.x(), c.y(), c.z(), r};
}

Metrics measure(const decode::Reconstruction &rec, const Renderer &r) {
    const GroundTruth &t = r.truth();
    const cv::Vec3d centre(0, 0, kStandardSphereZ);
    Metrics m;
    std::vector<Eigen::Vector3d> sphere_pts;
    double ss = 0, sp = 0;
    size_t ns = 0, np = 0, eligible = 0, got = 0;
    for (int y = 0; y < rec.points.rows; ++y)
        for (int x = 0; x < rec.points.cols; ++x) {
            const cv::Vec3f p = rec.points.at<cv::Vec3f>(y, x);
            const bool valid = std::isfinite(p[2]);
            const int id = t.object_id.at<int>(y, x);
            const bool pure = t.uniform.at<unsigned char>(y, x) && t.lit.at<unsigned char>(y, x);
            if (id == kStandardSphereId && pure) {
                ++eligible;
                got += valid;
            }
            if (!valid)
                continue;
            ++m.points;
            const cv::Vec3d q(p[0], p[1], p[2]);
            const double ds = std::fabs(cv::norm(q - centre) - kStandardSphereRadius);
            const double dp = std::fabs(q[2] - kStandardPlaneZ);
            m.worst = std::fmax(m.worst, std::fmin(ds, dp));
            if (id == kStandardSphereId && pure) {
                ss += ds * ds;
                ++ns;
                sphere_pts.emplace_back(q[0], q[1], q[2]);
            } else if (id == kStandardPlaneId && pure) {
                sp += dp * dp;
                ++np;
            }
        }
    m.rms_sphere = ns ? std::sqrt(ss / ns) : 1e9;
    m.rms_plane = np ? std::sqrt(sp / np) : 1e9;
    m.coverage = eligible ? static_cast<double>(got) / eligible : 0;
    m.diameter = sphere_pts.size() > 10 ? 2 * fit_sphere(sphere_pts)(3) : 0;
    return m;
}

Metrics run(const patterns::PatternSet &set, double gamma, const char *name) {
    const Renderer &r = renderer(gamma);
    const io::FrameStack st = capture(set, r);
    const auto rec = decode::reconstruct(set, st, r.calibration(), decode::Device::Auto);
    const Metrics m = measure(rec, r);
    std::printf("%-28s gamma %.1f: diameter %.4f mm, sphere RMS %.4f mm, plane RMS %.4f mm, "
                "coverage %.2f%%, worst %.3f mm, %zu points (%s)\n",
                name, gamma, m.diameter, m.rms_sphere, m.rms_plane, 100 * m.coverage, m.worst,
                m.points, rec.device.c_str());
    return m;
}

patterns::PatternSet psp_default(const patterns::Compensation &c = {}) {
    return patterns::make_psp(1280, 720, patterns::PspOptions{}, c);
}

void check(const Metrics &m, double diam_tol, double rms, double coverage, double worst,
           const char *what) {
    if (!(std::fabs(m.diameter - 25.4) <= diam_tol && m.rms_sphere <= rms &&
          m.coverage >= coverage && m.worst <= worst))
        fail_msg("%s: diameter %.4f (25.4 +- %g), RMS %.4f (<= %g), coverage %.4f (>= %g), "
                 "worst %.3f (<= %g)",
                 what, m.diameter, diam_tol, m.rms_sphere, rms, m.coverage, coverage, m.worst,
                 worst);
}

Metrics g_psp, g_gray, g_gray_psp, g_het; // gamma-free figures: references of the gamma test

void psp_default_meets_the_spec(void **) {
    g_psp = run(psp_default(), 1.0, "psp default");
    check(g_psp, 0.01, 0.02, 0.97, 0.5, "psp default");
}

void gray_meets_its_bound(void **) {
    const Metrics m = run(patterns::make_gray(1280, 720, patterns::GrayOptions{}), 1.0, "gray");
    g_gray = m;
    // Sub-pixel stripe edges: diameter 25.397, RMS 0.027 mm (integer codes: 25.366, 0.117).
    check(m, 0.015, 0.04, 0.95, 1.0, "gray");
}

void gray_psp_meets_its_bound(void **) {
    const Metrics m =
        run(patterns::make_gray_psp(1280, 720, patterns::GrayPspOptions{}, {}), 1.0, "gray-psp");
    g_gray_psp = m;
    check(m, 0.02, 0.03, 0.95, 0.5, "gray-psp");
}

// Captures without inverse patterns (each bit against a per-pixel threshold) meet the bounds
// of the complementary sets: gray against (white + black) / 2; gray-psp against the mean A of
// its phase level, with no white or black frame at all.
void gray_without_inverse_meets_the_bounds(void **) {
    const auto gray = testing::without_inverse(patterns::make_gray(1280, 720, {}));
    check(run(gray.set, 1.0, "gray, no inverse"), 0.015, 0.04, 0.95, 1.0, "gray, no inverse");
    const auto gp = testing::without_inverse(patterns::make_gray_psp(1280, 720, {}, {}), false);
    check(run(gp.set, 1.0, "gray-psp, no inverse/white/black"), 0.02, 0.03, 0.95, 0.5,
          "gray-psp, no inverse, white or black");
}

void heterodyne_meets_its_bound(void **) {
    const Metrics m = run(patterns::make_heterodyne(1280, 720, patterns::HeterodyneOptions{}, {}),
                          1.0, "heterodyne");
    g_het = m;
    check(m, 0.02, 0.03, 0.95, 0.5, "heterodyne");
}

void ftp_meets_its_bound(void **) {
    const Metrics m = run(patterns::make_ftp(1280, 720, patterns::FtpOptions{}, {}), 1.0, "ftp");
    check(m, 0.6, 0.1, 0.3, 1.0, "ftp");
}

void gamma_compensation_restores_psp(void **) {
    const Metrics raw = run(psp_default(), 2.2, "psp default, uncompensated");
    const Metrics comp =
        run(psp_default(patterns::gamma_compensation(2.2)), 2.2, "psp default, --gamma 2.2");
    if (!(comp.rms_sphere <= 2 * g_psp.rms_sphere && comp.coverage >= 0.97 &&
          std::fabs(comp.diameter - 25.4) <= 0.02))
        fail_msg("gamma 2.2 compensated: RMS %.4f vs %.4f without gamma, coverage %.3f, diameter "
                 "%.4f",
                 comp.rms_sphere, g_psp.rms_sphere, comp.coverage, comp.diameter);
    // Uncompensated gamma is measurably worse (that is what the compensation is for).
    assert_true(raw.rms_sphere > comp.rms_sphere);
}

void gamma_degradation_of_the_other_methods(void **) {
    // Binary Gray codes do not depend on the projector response; the phase methods do, and the
    // compensation brings each back within 2x of its gamma-free figure.
    const Metrics gray = run(patterns::make_gray(1280, 720, patterns::GrayOptions{}), 2.2, "gray");
    if (!(gray.rms_sphere <= 1.1 * g_gray.rms_sphere && gray.coverage >= 0.9))
        fail_msg("gray under gamma 2.2: RMS %.4f (gamma-free %.4f)", gray.rms_sphere,
                 g_gray.rms_sphere);
    const auto g22 = patterns::gamma_compensation(2.2);
    struct Case {
        const char *name;
        patterns::PatternSet raw, comp;
        const Metrics *ref;
    };
    const Case cases[] = {
        {"gray-psp", patterns::make_gray_psp(1280, 720, {}, {}),
         patterns::make_gray_psp(1280, 720, {}, g22), &g_gray_psp},
        {"heterodyne", patterns::make_heterodyne(1280, 720, {}, {}),
         patterns::make_heterodyne(1280, 720, {}, g22), &g_het},
    };
    for (const auto &c : cases) {
        const Metrics raw = run(c.raw, 2.2, (std::string(c.name) + ", uncompensated").c_str());
        const Metrics comp = run(c.comp, 2.2, (std::string(c.name) + ", --gamma 2.2").c_str());
        if (!(comp.rms_sphere <= 2 * c.ref->rms_sphere && comp.coverage >= 0.95))
            fail_msg("%s compensated: RMS %.4f vs %.4f gamma-free, coverage %.3f", c.name,
                     comp.rms_sphere, c.ref->rms_sphere, comp.coverage);
        (void)raw;
    }
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(psp_default_meets_the_spec),
        cmocka_unit_test(gray_meets_its_bound),
        cmocka_unit_test(gray_psp_meets_its_bound),
        cmocka_unit_test(gray_without_inverse_meets_the_bounds),
        cmocka_unit_test(heterodyne_meets_its_bound),
        cmocka_unit_test(ftp_meets_its_bound),
        cmocka_unit_test(gamma_compensation_restores_psp),
        cmocka_unit_test(gamma_degradation_of_the_other_methods),
    };
    return cmocka_run_group_tests_name("accuracy", tests, nullptr, nullptr);
}
