// FSI accuracy on the virtual scanner: the standard rig and the standard sphere made translucent
// (mean free path 1.2 mm, direct fraction 0.3). The projector is windowed to the part that lights
// the sphere (the window's pixels keep their standard-rig geometry; outside it the projector is
// black), which keeps the renders fast without changing the light paths inside it.
#include "core/error.hpp"
#include "decode/decoder.hpp"
#include "fsi/accumulator.hpp"
#include "fsi/decode.hpp"
#include "fsi/fsi_set.hpp"
#include "geometry/triangulate.hpp"
#include "patterns/pattern_set.hpp"
#include "render/renderer.hpp"

#include <opencv2/core.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;

namespace {

// The standard rig with the projector image restricted to `win` (principal point shifted) and
// the camera image to `cam` (likewise): the same rays for every pixel that remains.
geometry::Calibration windowed_rig(cv::Rect win, cv::Rect cam) {
    geometry::Calibration c = render::standard_rig();
    c.projector.width = win.width;
    c.projector.height = win.height;
    c.projector.K(0, 2) -= win.x;
    c.projector.K(1, 2) -= win.y;
    c.camera.width = cam.width;
    c.camera.height = cam.height;
    c.camera.K(0, 2) -= cam.x;
    c.camera.K(1, 2) -= cam.y;
    return c;
}

render::Scene translucent_sphere() {
    render::Scene s = render::sphere_on_plane();
    for (auto &o : s.objects)
        if (o.id == render::kStandardSphereId) {
            o.material.kind = render::MaterialKind::Translucent;
            o.material.mean_free_path_mm = 1.2;
            o.material.direct_fraction = 0.3;
        }
    return s;
}

struct Stats {
    int n = 0, total = 0;
    double mean = 0, rms = 0, diameter = 0;
};

// Signed distance of each point to the true sphere (positive outside), over the sphere pixels
// away from edges whose direct spot is lit (`mask` optional: further restriction).
Stats sphere_stats(const render::Renderer &r, const cv::Mat &points, const cv::Mat &mask = {}) {
    const auto &T = r.truth();
    const cv::Vec3d c(0, 0, render::kStandardSphereZ);
    Stats s;
    double sum = 0, sum2 = 0;
    cv::Mat A(0, 4, CV_64F), b(0, 1, CV_64F);
    for (int y = 0; y < points.rows; ++y)
        for (int x = 0; x < points.cols; ++x) {
            if (T.object_id.at<int>(y, x) != render::kStandardSphereId ||
                !T.uniform.at<uchar>(y, x))
                continue;
            if (!mask.empty() && !mask.at<uchar>(y, x))
                continue;
            ++s.total;
            const cv::Vec3f p = points.at<cv::Vec3f>(y, x);
            if (!std::isfinite(p[2]))
                continue;
            const cv::Vec3d q(p[0], p[1], p[2]);
            const double d = cv::norm(q - c) - render::kStandardSphereRadius;
            sum += d;
            sum2 += d * d;
            ++s.n;
            // Algebraic sphere fit: |q|^2 = 2 q.c + (r^2 - |c|^2).
            const double row[4] = {2 * q[0], 2 * q[1], 2 * q[2], 1};
            A.push_back(cv::Mat(1, 4, CV_64F, const_cast<double *>(row)));
            b.push_back(q.dot(q));
        }
    if (s.n > 10) {
        s.mean = sum / s.n;
        s.rms = std::sqrt(sum2 / s.n);
        cv::Mat sol;
        cv::solve(A, b, sol, cv::DECOMP_SVD);
        const cv::Vec3d cc(sol.at<double>(0), sol.at<double>(1), sol.at<double>(2));
        s.diameter = 2 * std::sqrt(sol.at<double>(3) + cc.dot(cc));
    }
    return s;
}

// Renders every frame of an FSI set and streams it into the accumulator.
fsi::Spectra scan(const fsi::FsiSet &set, const render::Renderer &r) {
    fsi::Accumulator acc(set);
    const std::vector<cv::Mat> coarse = fsi::render_coarse(set);
    for (int i = 0; i < set.total_frames(); ++i) {
        const cv::Mat pat = i < set.fsi_frames ? fsi::render_frame(set, i)
                                               : coarse[static_cast<size_t>(i - set.fsi_frames)];
        acc.push(i, r.render(pat, i));
    }
    return acc.finish();
}

// The projector window around the sphere (it projects to the projector centre, 639.5, 359.5).
const cv::Rect kWindow(512, 232, 256, 256);

struct LocalScan {
    geometry::Calibration calib;
    std::unique_ptr<render::Renderer> r;
    fsi::FsiSet set;
    fsi::Spectra sp;
};
LocalScan &local_scan() {
    static LocalScan s;
    if (!s.r) {
        s.calib = windowed_rig(kWindow, cv::Rect(0, 0, 640, 480));
        s.r = std::make_unique<render::Renderer>(translucent_sphere(), s.calib,
                                                 render::standard_options());
        fsi::FsiOptions o;
        o.method = fsi::Method::Local;
        o.period = 16;
        s.set = fsi::make_fsi_set(kWindow.width, kWindow.height, o, patterns::Compensation{});
        s.sp = scan(s.set, *s.r);
    }
    return s;
}

// psp on the translucent sphere: subsurface light re-emerges deeper along the camera ray, i.e.
// displaced along the epipolar line toward larger depth, so the phase of the sum is pulled that
// way and the points lie inside the sphere. Asserted: a systematic (not noise) negative mean,
// and the coordinate error along the epipolar line pointing toward depth for most pixels.
void test_psp_biased_too_deep(void **) {
    LocalScan &s = local_scan();
    patterns::PspOptions po;
    po.axes = "x";
    const patterns::PatternSet set =
        patterns::make_psp(kWindow.width, kWindow.height, po, patterns::Compensation{});
    const std::vector<cv::Mat> pats = patterns::render_patterns(set);
    io::FrameStack st;
    for (size_t i = 0; i < pats.size(); ++i)
        st.frames.push_back(s.r->render(pats[i], int(i)));
    // The default decode rejects most translucent pixels as mixed (their fine fringes lose
    // contrast); with that test off the same phases give the coordinates whose bias we measure.
    const decode::DecodeResult def = decode::decode(set, st, {}, decode::Device::CpuRef);
    decode::DecodeParams dp;
    dp.min_modulation_ratio = 0;
    const decode::DecodeResult res = decode::decode(set, st, dp, decode::Device::CpuRef);
    const geometry::Triangulator tri(s.calib);
    const Stats st_def = sphere_stats(*s.r, tri.triangulate(def.proj_x, cv::Mat()));
    const cv::Mat pts = tri.triangulate(res.proj_x, cv::Mat());
    const Stats ps = sphere_stats(*s.r, pts);
    // Projector column error: deeper points of the camera ray have larger projector x here
    // (projector to the +x side of the camera), so "too deep" is a positive error.
    const auto &T = s.r->truth();
    int pos = 0, cnt = 0;
    double var = 0;
    for (int y = 0; y < pts.rows; ++y)
        for (int x = 0; x < pts.cols; ++x) {
            if (T.object_id.at<int>(y, x) != render::kStandardSphereId ||
                !T.uniform.at<uchar>(y, x))
                continue;
            const float px = res.proj_x.at<float>(y, x);
            if (!std::isfinite(px) || !std::isfinite(pts.at<cv::Vec3f>(y, x)[2]))
                continue;
            const cv::Vec3f q = pts.at<cv::Vec3f>(y, x);
            const double d =
                cv::norm(cv::Vec3d(q[0], q[1], q[2]) - cv::Vec3d(0, 0, render::kStandardSphereZ)) -
                render::kStandardSphereRadius;
            var += (d - ps.mean) * (d - ps.mean);
            ++cnt;
            pos += px > T.projector.at<cv::Vec2f>(y, x)[0];
        }
    const double se = std::sqrt(var / cnt) / std::sqrt(double(cnt));
    std::printf("psp default: %d of %d sphere pixels kept; mixed-pixel test off: %d pixels, mean "
                "%.4f mm (se %.4f), rms %.4f mm, diameter %.3f mm, %.1f%% shifted toward depth\n",
                st_def.n, st_def.total, ps.n, ps.mean, se, ps.rms, ps.diameter, 100.0 * pos / cnt);
    assert_true(ps.n > ps.total / 2);
    assert_true(ps.mean < -5 * se);
    assert_true(ps.mean < 0);
    assert_true(pos > 0.8 * cnt);
}

void test_fsi_local_accuracy(void **) {
    LocalScan &s = local_scan();
    const fsi::Estimator ests[3] = {fsi::Estimator::Parabolic, fsi::Estimator::FloorCentroid,
                                    fsi::Estimator::Centroid};
    fsi::FsiResult def;
    for (fsi::Estimator e : ests) {
        fsi::FsiParams prm;
        prm.estimator = e;
        fsi::FsiResult res = fsi::decode(s.set, s.sp, s.calib, prm, decode::Device::Auto);
        const Stats st = sphere_stats(*s.r, res.points);
        std::printf("fsi-local p=16 %-15s: %d/%d sphere pixels (%.1f%%), mean %+.4f mm, rms %.4f "
                    "mm, diameter %.4f mm (%s)\n",
                    fsi::estimator_name(e), st.n, st.total, 100.0 * st.n / st.total, st.mean,
                    st.rms, st.diameter, res.device.c_str());
        if (e == fsi::FsiParams{}.estimator) {
            assert_true(st.n >= 0.95 * st.total);
            assert_true(std::fabs(st.mean) <= 0.03);
            assert_true(st.rms <= 0.06);
            assert_true(std::fabs(st.diameter - 25.4) <= 0.03);
            def = res;
        }
    }
    // Separation: on the sphere the global (scattered) component dominates (direct fraction
    // 0.3 of the diffuse total), on the opaque plane the direct one does.
    const auto &T = s.r->truth();
    double gs = 0, ds = 0, gp = 0, dpl = 0;
    for (int y = 0; y < 480; ++y)
        for (int x = 0; x < 640; ++x) {
            if (!T.uniform.at<uchar>(y, x) || def.reason.at<uchar>(y, x) != decode::kValid)
                continue;
            if (T.object_id.at<int>(y, x) == render::kStandardSphereId) {
                gs += def.global.at<float>(y, x);
                ds += def.direct.at<float>(y, x);
            } else {
                gp += def.global.at<float>(y, x);
                dpl += def.direct.at<float>(y, x);
            }
        }
    std::printf("direct / (direct + global): sphere %.3f, plane %.3f\n", ds / (ds + gs),
                dpl / (dpl + gp));
    assert_true(ds / (ds + gs) < 0.5);
    assert_true(dpl / (dpl + gp) > 0.8);
}

// The OpenCL kernel against the C++ reference on the sphere's real spectra (a camera crop).
void test_kernel_matches_reference(void **) {
    LocalScan &s = local_scan();
    const fsi::FsiParams prm;
    const fsi::PixelGeometry geo = fsi::pixel_geometry(s.set, s.sp, s.calib, prm);
    std::vector<fsi::Spot> gpu;
    std::string dev;
    const bool ok = fsi::transform_opencl(s.set, s.sp, geo, prm, gpu, &dev);
    if (!ok)
        std::printf("OpenCL unusable: %s\n", dev.c_str());
    assert_true(ok);
    // Reference on a 48 x 48 crop around the sphere centre.
    const cv::Rect roi(296, 216, 48, 48);
    fsi::Spectra c;
    c.size = roi.size();
    c.bits = s.sp.bits;
    c.planes = s.sp.planes;
    c.c16.resize(static_cast<size_t>(c.planes) * c.pixels());
    for (int p = 0; p < c.planes; ++p)
        for (int y = 0; y < roi.height; ++y)
            for (int x = 0; x < roi.width; ++x)
                c.c16[static_cast<size_t>(p) * c.pixels() + static_cast<size_t>(y) * roi.width +
                      x] = s.sp.c16[static_cast<size_t>(p) * s.sp.pixels() +
                                    static_cast<size_t>(y + roi.y) * 640 + x + roi.x];
    fsi::PixelGeometry g2;
    g2.line = geo.line(roi).clone();
    g2.coarse = geo.coarse(roi).clone();
    std::vector<fsi::Spot> ref;
    fsi::transform_reference(s.set, c, g2, prm, ref);
    double du = 0, dpk = 0;
    int found = 0;
    for (int y = 0; y < roi.height; ++y)
        for (int x = 0; x < roi.width; ++x) {
            const fsi::Spot &a = ref[static_cast<size_t>(y) * roi.width + x];
            const fsi::Spot &b = gpu[static_cast<size_t>(y + roi.y) * 640 + x + roi.x];
            assert_int_equal(a.found, b.found);
            assert_true(std::fabs(a.total - b.total) <= 1e-3 * std::max(1.f, std::fabs(a.total)));
            if (!a.found)
                continue;
            ++found;
            du = std::max(du, double(std::max(std::fabs(a.u - b.u), std::fabs(a.v - b.v))));
            dpk = std::max(dpk, double(std::fabs(a.peak - b.peak)));
        }
    std::printf("kernel vs reference on %d pixels: max |du| %.2g cells, max |dpeak| %.2g DN (%s)\n",
                found, du, dpk, dev.c_str());
    assert_true(found > 1000);
    assert_true(du < 1e-3);
    assert_true(dpk < 1e-2);
}

// fsi (no folding) at a coarse grid of 2 x 2 px blocks over a small projector region.
void test_fsi_coarse_grid(void **) {
    const cv::Rect win(608, 328, 64, 64), cam(256, 176, 128, 128);
    const geometry::Calibration calib = windowed_rig(win, cam);
    const render::Renderer r(translucent_sphere(), calib, render::standard_options());
    fsi::FsiOptions o;
    o.method = fsi::Method::Full;
    o.block = 2;
    o.region = cv::Rect(20, 20, 24, 24);
    const fsi::FsiSet set = fsi::make_fsi_set(win.width, win.height, o, patterns::Compensation{});
    assert_int_equal(set.grid_w, 12);
    const fsi::Spectra sp = scan(set, r);
    // Sphere pixels whose true direct spot lies inside the region, a cell away from its border
    // (the spot window must fit).
    const auto &T = r.truth();
    cv::Mat mask(T.projector.size(), CV_8U, cv::Scalar(0));
    const cv::Rect inner(o.region.x + 2, o.region.y + 2, o.region.width - 4, o.region.height - 4);
    for (int y = 0; y < mask.rows; ++y)
        for (int x = 0; x < mask.cols; ++x) {
            const cv::Vec2f p = T.projector.at<cv::Vec2f>(y, x);
            mask.at<uchar>(y, x) =
                std::isfinite(p[0]) && inner.contains(cv::Point(int(p[0]), int(p[1])));
        }
    for (fsi::Estimator e :
         {fsi::Estimator::Parabolic, fsi::Estimator::FloorCentroid, fsi::Estimator::Centroid}) {
        fsi::FsiParams prm;
        prm.estimator = e;
        const fsi::FsiResult res = fsi::decode(set, sp, calib, prm, decode::Device::Auto);
        const Stats st = sphere_stats(r, res.points, mask);
        std::printf("fsi block 2, 12x12 grid, %-15s: %d/%d pixels, mean %+.4f mm, rms %.4f mm\n",
                    fsi::estimator_name(e), st.n, st.total, st.mean, st.rms);
        if (getenv("FSI_NO_ASSERT"))
            continue;
        if (e == fsi::FsiParams{}.estimator) {
            assert_true(st.total > 150);
            assert_true(st.n >= 0.95 * st.total);
            assert_true(std::fabs(st.mean) <= 0.03);
            // Cells of b = 2 px are wider than the direct spot (~1.1 px footprint), so the
            // subcell position is known only from the light leaking into neighbouring cells:
            // a position error up to ~b/4 = 0.5 px, RMS ~0.3 px, about 0.17 mm along the ray at
            // 1.8 px/mm. Bound: 0.25 mm.
            assert_true(st.rms <= 0.25);
        }
    }
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fsi_local_accuracy),
        cmocka_unit_test(test_psp_biased_too_deep),
        cmocka_unit_test(test_kernel_matches_reference),
        cmocka_unit_test(test_fsi_coarse_grid),
    };
    if (const char *f = getenv("FSI_TEST_FILTER"))
        cmocka_set_test_filter(f);
    return cmocka_run_group_tests_name("fsi_sphere", tests, nullptr, nullptr);
}
