// Every OpenCL kernel against its C++ reference on the lossless fixtures of tests/fixtures/decode
// (the standard scene rendered on a small rig): coordinates within 2e-3 projector pixels where
// both accept a pixel, and the same accept/reject decision on all but 0.2% of the pixels (those
// sitting on a threshold). Also: the program binary cache.
#include "core/error.hpp"
#include "decode/decode_shared.h"
#include "decode/decoder.hpp"
#include "host/gray_sets.hpp"
#include "io/frames.hpp"
#include "decode/ocl_decode.hpp"
#include "ocl/runtime.hpp"
#include "patterns/pattern_set.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using patterns::Axis;

namespace {
const std::string kRoot = "tests/fixtures/decode/";
std::string g_cache;

struct Fixture {
    patterns::PatternSet set;
    io::FrameStack frames;
};
Fixture load(const std::string &name) {
    Fixture f;
    f.set = patterns::load_manifest(kRoot + name);
    f.frames = io::load_frames(kRoot + name, patterns::expected_frames(f.set, name));
    return f;
}

ocl::Runtime *runtime() {
    std::string why;
    ocl::Runtime *rt = ocl::Runtime::get(&why);
    if (!rt)
        std::printf("no OpenCL device (%s): kernel comparisons skipped\n", why.c_str());
    return rt;
}

void compare(const cv::Mat &ref_coord, const cv::Mat &ref_reason, const cv::Mat &cl_coord,
             const cv::Mat &cl_reason, const char *what, const cv::Mat &ref_mod = {},
             const cv::Mat &cl_mod = {}) {
    const size_t n = ref_coord.total();
    size_t differ = 0, both = 0;
    double worst = 0, worst_mod = 0;
    for (int y = 0; y < ref_coord.rows; ++y)
        for (int x = 0; x < ref_coord.cols; ++x) {
            const bool a = ref_reason.at<unsigned char>(y, x) == decode::kValid;
            const bool b = cl_reason.at<unsigned char>(y, x) == decode::kValid;
            if (ref_reason.at<unsigned char>(y, x) != cl_reason.at<unsigned char>(y, x))
                ++differ;
            if (a && b) {
                ++both;
                worst = std::fmax(worst,
                                  std::fabs(ref_coord.at<float>(y, x) - cl_coord.at<float>(y, x)));
            }
            if (!ref_mod.empty())
                worst_mod = std::fmax(worst_mod,
                                      std::fabs(ref_mod.at<float>(y, x) - cl_mod.at<float>(y, x)));
        }
    std::printf("%s: %zu pixels valid in both, worst coordinate difference %.2e px, worst "
                "modulation difference %.2e, %zu reasons differ\n",
                what, both, worst, worst_mod, differ);
    if (both < n / 4)
        fail_msg("%s: only %zu of %zu pixels decoded", what, both, n);
    if (worst > 2e-3 || differ > n / 500 || worst_mod > 1e-2)
        fail_msg("%s: coordinate difference %g, modulation difference %g, %zu reasons differ", what,
                 worst, worst_mod, differ);
}

// The phase within 1e-4 rad of the reference (modulo 2 pi) and the mean within `mean_tol`.
void compare_phase_mean(const cv::Mat &ref_phase, const cv::Mat &ref_mean, const cv::Mat &cl_phase,
                        const cv::Mat &cl_mean, const char *what, double mean_tol) {
    double worst_ph = 0, worst_mean = 0;
    for (int y = 0; y < ref_phase.rows; ++y)
        for (int x = 0; x < ref_phase.cols; ++x) {
            double d = std::fabs(ref_phase.at<float>(y, x) - cl_phase.at<float>(y, x));
            d = std::fmin(d, 2 * M_PI - d);
            worst_ph = std::fmax(worst_ph, d);
            worst_mean = std::fmax(worst_mean,
                                   std::fabs(ref_mean.at<float>(y, x) - cl_mean.at<float>(y, x)));
        }
    std::printf("%s: worst phase difference %.2e rad, worst mean difference %.2e\n", what, worst_ph,
                worst_mean);
    assert_true(worst_ph < 1e-4);
    assert_true(worst_mean < mean_tol);
}

void psp_kernel_matches_reference(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    for (const char *name : {"psp", "psp16"}) {
        const Fixture f = load(name);
        const decode::DecodeParams p;
        auto ratio = decode::typical_level_ratios(f.set, Axis::X, f.frames, p);
        for (auto &v : ratio)
            v *= static_cast<float>(p.min_modulation_ratio);
        cv::Mat c1, m1, ph1, a1, r1, c2, m2, ph2, a2, r2;
        decode::psp_reference(f.set, Axis::X, f.frames, p, ratio, c1, m1, ph1, a1, r1);
        ocl::psp(*rt, f.set, Axis::X, f.frames, p, ratio, c2, m2, ph2, a2, r2, true, false);
        compare(c1, r1, c2, r2, (std::string(name) + " (generic kernel)").c_str(), m1, m2);
        // The kernel specialised for the layout, without the auxiliary outputs.
        cv::Mat c3, m3, ph3, a3, r3;
        ocl::psp(*rt, f.set, Axis::X, f.frames, p, ratio, c3, m3, ph3, a3, r3, false);
        assert_true(ph3.empty() && a3.empty());
        compare(c1, r1, c3, r3, (std::string(name) + " (specialised kernel)").c_str(), m1, m3);
        // The specialised kernel with the phase and mean (what decode() asks for): the phase
        // within 1e-4 rad of the reference (modulo 2 pi) and the mean within 1e-2.
        cv::Mat c4, m4, ph4, a4, r4;
        ocl::psp(*rt, f.set, Axis::X, f.frames, p, ratio, c4, m4, ph4, a4, r4, true);
        compare(c1, r1, c4, r4, (std::string(name) + " (specialised, with phase)").c_str(), m1, m4);
        compare_phase_mean(ph1, a1, ph4, a4, name, 1e-2 * (f.frames.bits == 16 ? 257 : 1));
        // An odd size: the last work-item holds fewer than 16 pixels.
        io::FrameStack odd;
        odd.bits = f.frames.bits;
        for (const auto &m : f.frames.frames)
            odd.frames.push_back(m(cv::Rect(0, 0, 127, 95)).clone());
        odd.pack();
        decode::psp_reference(f.set, Axis::X, odd, p, ratio, c1, m1, ph1, a1, r1);
        ocl::psp(*rt, f.set, Axis::X, odd, p, ratio, c3, m3, ph3, a3, r3, false);
        compare(c1, r1, c3, r3, (std::string(name) + " (specialised, 127x95)").c_str(), m1, m3);
    }
}

// Every linear algorithm through the specialised kernel: integer sums (4-step), float sums
// (3-step-120, 7-, 8-, 12-step, 6-frame N-step) and mixed ones (Schwider-Hariharan: integer
// sine, weighted cosine; 3-step-90: the other way round). Frames: the patterns themselves, dimmed,
// offset and noisy.
void psp_kernel_every_algorithm(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    const struct {
        const char *name;
        int steps;
        std::vector<double> periods; // empty: the default set
    } algs[] = {{"3step-90", 3, {}},
                {"3step-120", 3, {}},
                {"4step", 4, {}},
                {"hariharan5", 5, {}},
                {"7step", 7, {}},
                {"8step", 8, {}},
                {"12step", 12, {}},
                {"nstep", 6, {}},
                // A coarsest period far wider than the projector: the kernel's general wrap.
                {"4step", 4, {1000, 90, 16}}};
    for (const auto &a : algs) {
        patterns::PspOptions o;
        o.algorithms = {a.name};
        o.steps = {a.steps};
        o.periods = a.periods;
        const patterns::PatternSet set = patterns::make_psp(320, 200, o, {});
        const auto pats = patterns::render_patterns(set);
        io::FrameStack st;
        st.bits = 8;
        cv::RNG rng(7);
        for (const auto &m : pats) {
            cv::Mat f, noise(m.size(), CV_32F);
            m.convertTo(f, CV_32F, 0.7, 30.0);
            rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
            f += noise;
            f.convertTo(f, CV_8U);
            st.frames.push_back(f);
        }
        st.pack();
        const decode::DecodeParams p;
        auto ratio = decode::typical_level_ratios(set, Axis::X, st, p);
        for (auto &v : ratio)
            v *= static_cast<float>(p.min_modulation_ratio);
        cv::Mat c1, m1, ph1, a1, r1, c2, m2, ph2, a2, r2;
        decode::psp_reference(set, Axis::X, st, p, ratio, c1, m1, ph1, a1, r1);
        ocl::psp(*rt, set, Axis::X, st, p, ratio, c2, m2, ph2, a2, r2, true);
        compare(c1, r1, c2, r2, (std::string(a.name) + " (specialised)").c_str(), m1, m2);
        compare_phase_mean(ph1, a1, ph2, a2, a.name, 1e-2);
    }
}

// The mixed-pixel pass (contrast B / A against the 3x3 neighbourhood, A floored): the kernel's
// reasons and coordinates equal the reference's exactly, on sizes whose rows are whole vectors,
// end in a partial one, or are a single (partial) vector, with one or two coordinate images,
// means below the floor, and with the test off.
void mixed_pixels_kernel_matches_reference(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    const cv::Size sizes[] = {{64, 48}, {100, 37}, {17, 5}, {16, 16}, {5, 1}, {1, 9}, {33, 2}};
    cv::RNG rng(3);
    size_t mixed_seen = 0;
    for (const cv::Size sz : sizes)
        for (const float ratio : {0.5f, 0.0f})
            for (const bool two_axes : {false, true}) {
                cv::Mat mod(sz, CV_32F), mean(sz, CV_32F), reason(sz, CV_8U), cx(sz, CV_32F), cy;
                rng.fill(mod, cv::RNG::UNIFORM, 0.0, 100.0);
                rng.fill(mean, cv::RNG::UNIFORM, 0.0, 120.0); // some below the floor
                const float a_floor = 3.8f;
                rng.fill(cx, cv::RNG::UNIFORM, 0.0, 1280.0);
                for (int y = 0; y < sz.height; ++y)
                    for (int x = 0; x < sz.width; ++x)
                        reason.at<unsigned char>(y, x) =
                            rng.uniform(0, 4) == 0 ? decode::kLowModulation : decode::kValid;
                if (two_axes) {
                    cy.create(sz, CV_32F);
                    rng.fill(cy, cv::RNG::UNIFORM, 0.0, 720.0);
                }
                cv::Mat r1 = reason.clone(), x1 = cx.clone(), y1 = cy.clone();
                cv::Mat r2 = reason.clone(), x2 = cx.clone(), y2 = cy.clone();
                decode::mixed_pixels_reference(mod, mean, ratio, a_floor, r1, x1, y1);
                ocl::mixed_pixels(*rt, mod, mean, ratio, a_floor, r2, x2, y2);
                assert_int_equal(cv::countNonZero(r1 != r2), 0);
                for (int y = 0; y < sz.height; ++y)
                    for (int x = 0; x < sz.width; ++x) {
                        const bool valid = r1.at<unsigned char>(y, x) == decode::kValid;
                        mixed_seen += r1.at<unsigned char>(y, x) == decode::kMixedPixel;
                        for (const auto &pr :
                             {std::make_pair(&x1, &x2), std::make_pair(&y1, &y2)}) {
                            if (pr.first->empty())
                                continue;
                            const float a = pr.first->at<float>(y, x),
                                        b = pr.second->at<float>(y, x);
                            assert_true(valid ? a == b : (std::isnan(a) && std::isnan(b)));
                        }
                    }
            }
    assert_true(mixed_seen > 100); // the test ran on pixels it changes
}

void heterodyne_kernel_matches_reference(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    const Fixture f = load("heterodyne");
    cv::Mat c1, m1, ph1, a1, r1, c2, m2, ph2, a2, r2;
    decode::heterodyne_reference(f.set, Axis::X, f.frames, {}, c1, m1, ph1, a1, r1);
    ocl::heterodyne(*rt, f.set, Axis::X, f.frames, {}, c2, m2, ph2, a2, r2);
    compare(c1, r1, c2, r2, "heterodyne", m1, m2);
}

void gray_kernels_match_reference(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    {
        const Fixture f = load("gray");
        cv::Mat code1, r1, code2, r2;
        decode::gray_reference(f.set, f.set.gray[0], f.frames, {}, code1, r1);
        ocl::gray(*rt, f.set, f.set.gray[0], f.frames, {}, code2, r2);
        cv::Mat c1, c2;
        code1.convertTo(c1, CV_32F);
        code2.convertTo(c2, CV_32F);
        compare(c1, r1, c2, r2, "gray");
    }
    {
        const Fixture f = load("gray-psp");
        cv::Mat c1, m1, ph1, a1, r1, c2, m2, ph2, a2, r2;
        decode::gray_psp_reference(f.set, Axis::X, f.frames, {}, c1, m1, ph1, a1, r1);
        ocl::gray_psp(*rt, f.set, Axis::X, f.frames, {}, c2, m2, ph2, a2, r2);
        compare(c1, r1, c2, r2, "gray-psp", m1, m2);
    }
}

// The same fixtures read as captures without inverse patterns (the inverse frames dropped):
// each bit against (white + black) / 2, or against the phase level's mean A for gray-psp, with
// and without the white and black frames.
void gray_without_inverse_kernels_match_reference(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    {
        const Fixture f = load("gray");
        const testing::DerivedSet d = testing::without_inverse(f.set);
        const io::FrameStack fr = testing::pick_frames(f.frames, d.source);
        cv::Mat code1, r1, code2, r2;
        decode::gray_reference(d.set, d.set.gray[0], fr, {}, code1, r1);
        ocl::gray(*rt, d.set, d.set.gray[0], fr, {}, code2, r2);
        cv::Mat c1, c2;
        code1.convertTo(c1, CV_32F);
        code2.convertTo(c2, CV_32F);
        compare(c1, r1, c2, r2, "gray without inverse");
    }
    for (bool wb : {true, false}) {
        const Fixture f = load("gray-psp");
        const testing::DerivedSet d = testing::without_inverse(f.set, wb);
        const io::FrameStack fr = testing::pick_frames(f.frames, d.source);
        cv::Mat c1, m1, ph1, a1, r1, c2, m2, ph2, a2, r2;
        decode::gray_psp_reference(d.set, Axis::X, fr, {}, c1, m1, ph1, a1, r1);
        ocl::gray_psp(*rt, d.set, Axis::X, fr, {}, c2, m2, ph2, a2, r2);
        compare(c1, r1, c2, r2,
                wb ? "gray-psp without inverse" : "gray-psp without inverse, white and black", m1,
                m2);
    }
}

// Carre on both paths: the modulation and background follow the pixel's own step (1.0, pi/2 and
// 2.0 rad) on the kernel as on the C++ reference: B within 1% and A within 1/255 of full scale
// wherever |sin(phi)| > 0.5, B within 5% on average over the phase (test_phase.cpp's bounds).
// 16-bit samples A + B cos(phi + delta_n), phi over the image.
void carre_modulation_follows_the_step(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    const double kPi = 3.14159265358979323846;
    const int w = 96, h = 8;
    patterns::PatternSet set;
    set.method = patterns::Method::Psp;
    set.width = 1024;
    set.height = 768;
    patterns::PhaseLevel l;
    l.algorithm = patterns::PhaseAlgorithm::Carre;
    l.steps = 4;
    l.period = 1024;
    l.shifts = patterns::algorithm_shifts(l.algorithm, 4);
    set.levels = {l};
    const double A = 30000, B = 25000;
    for (double step : {1.0, kPi / 2, 2.0}) {
        io::FrameStack st;
        st.bits = 16;
        for (int k = 0; k < 4; ++k) {
            cv::Mat f(h, w, CV_16U);
            for (int y = 0; y < h; ++y)
                for (int x = 0; x < w; ++x) {
                    const double phi = 2 * kPi * (y * w + x + 0.5) / (w * h);
                    f.at<unsigned short>(y, x) = static_cast<unsigned short>(
                        std::lround(A + B * std::cos(phi + (k - 1.5) * step)));
                }
            st.frames.push_back(f);
        }
        st.pack();
        const std::vector<float> ratio = {0.0f};
        cv::Mat c[2], m[2], ph[2], a[2], r[2];
        decode::psp_reference(set, Axis::X, st, {}, ratio, c[0], m[0], ph[0], a[0], r[0]);
        ocl::psp(*rt, set, Axis::X, st, {}, ratio, c[1], m[1], ph[1], a[1], r[1]);
        for (int d = 0; d < 2; ++d) {
            double worst_b = 0, worst_a = 0, mean_b = 0;
            for (int y = 0; y < h; ++y)
                for (int x = 0; x < w; ++x) {
                    const double phi = 2 * kPi * (y * w + x + 0.5) / (w * h);
                    mean_b += (m[d].at<float>(y, x) / B - 1) / (w * h);
                    if (std::fabs(std::sin(phi)) <= 0.5)
                        continue;
                    worst_b = std::fmax(worst_b, std::fabs(m[d].at<float>(y, x) / B - 1));
                    worst_a = std::fmax(worst_a, std::fabs(a[d].at<float>(y, x) - A) / 65535);
                }
            std::printf("carre, step %.2f rad, %s: B within %.2e, A within %.2e of full scale, "
                        "mean B error %.2e\n",
                        step, d ? "opencl" : "cpu-ref", worst_b, worst_a, mean_b);
            assert_true(worst_b < 0.01);
            assert_true(worst_a < 1.0 / 255);
            assert_true(std::fabs(mean_b) < 0.05);
        }
    }
}

// A level whose algorithm id no kernel evaluates is refused before a launch, with the id in the
// message, by every kernel that reads levels (never decoded with another algorithm's formula).
void unsupported_algorithm_is_refused(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    auto refused = [&](const char *what, auto &&call) {
        try {
            call();
        } catch (const Error &e) {
            std::printf("%s: %s\n", what, e.what());
            assert_non_null(std::strstr(e.what(), "phase algorithm id 9"));
            return;
        }
        fail_msg("%s: an unsupported phase algorithm was decoded", what);
    };
    const auto unknown = static_cast<patterns::PhaseAlgorithm>(DC_ALG_COUNT);
    Fixture f = load("psp");
    f.set.levels.back().algorithm = unknown;
    const std::vector<float> ratio(f.set.levels.size(), 0.0f);
    cv::Mat c, m, ph, a, r, code;
    refused("psp (generic)", [&] {
        ocl::psp(*rt, f.set, Axis::X, f.frames, {}, ratio, c, m, ph, a, r, true, false);
    });
    refused("psp (specialised)",
            [&] { ocl::psp(*rt, f.set, Axis::X, f.frames, {}, ratio, c, m, ph, a, r); });
    Fixture h = load("heterodyne");
    h.set.levels[1].algorithm = unknown;
    refused("heterodyne",
            [&] { ocl::heterodyne(*rt, h.set, Axis::X, h.frames, {}, c, m, ph, a, r); });
    Fixture g = load("gray-psp");
    for (auto &l : g.set.levels)
        l.algorithm = unknown;
    refused("gray-psp", [&] { ocl::gray_psp(*rt, g.set, Axis::X, g.frames, {}, c, m, ph, a, r); });
}

void program_binary_is_cached(void **) {
    ocl::Runtime *rt = runtime();
    if (!rt)
        skip();
    size_t bins = 0;
    std::error_code ec;
    for (const auto &e : std::filesystem::directory_iterator(g_cache + "/fringe/ocl", ec))
        bins += e.path().extension() == ".bin";
    std::printf("program origin: %s, %zu cached binaries\n", ocl::program_origin(*rt).c_str(),
                bins);
    assert_true(ocl::program_origin(*rt) == "built" || ocl::program_origin(*rt) == "cache");
    assert_true(bins >= 1);
}

} // namespace

int main() {
    // A private cache: the first Runtime::get builds and stores the program there.
    char tmpl[] = "/tmp/fringe-ocl-cache-XXXXXX";
    const char *dir = mkdtemp(tmpl);
    if (dir) {
        g_cache = dir;
        // PoCL keeps its own kernel cache under XDG_CACHE_HOME too: leave that one where it was.
        const char *home = std::getenv("HOME");
        if (home && !std::getenv("POCL_CACHE_DIR") && !std::getenv("XDG_CACHE_HOME"))
            setenv("POCL_CACHE_DIR", (std::string(home) + "/.cache/pocl").c_str(), 1);
        setenv("XDG_CACHE_HOME", dir, 1);
    }
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(psp_kernel_matches_reference),
        cmocka_unit_test(psp_kernel_every_algorithm),
        cmocka_unit_test(mixed_pixels_kernel_matches_reference),
        cmocka_unit_test(heterodyne_kernel_matches_reference),
        cmocka_unit_test(gray_kernels_match_reference),
        cmocka_unit_test(gray_without_inverse_kernels_match_reference),
        cmocka_unit_test(unsupported_algorithm_is_refused),
        cmocka_unit_test(carre_modulation_follows_the_step),
        cmocka_unit_test(program_binary_is_cached),
    };
    const int rc = cmocka_run_group_tests_name("ocl", tests, nullptr, nullptr);
    std::error_code ec;
    if (dir)
        std::filesystem::remove_all(dir, ec);
    return rc;
}
