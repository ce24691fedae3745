// Projector response: measured from a ramp on the virtual scanner with projector gamma 2.2,
// stored (response file and calibration node), and used to pre-distort phase-shifting patterns,
// end to end.
#include "calib/capture_set.hpp"
#include "calib/cli.hpp"
#include "calib/response.hpp"
#include "core/error.hpp"
#include "decode/decoder.hpp"
#include "geometry/calibration.hpp"
#include "io/frames.hpp"
#include "patterns/pattern_set.hpp"
#include "render/renderer.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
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

std::string g_dir;
constexpr double kGamma = 2.2;

render::RenderOptions options(double gamma) {
    render::RenderOptions o = render::standard_options();
    o.supersample = 2;
    o.projector_gamma = gamma;
    return o;
}

io::FrameStack render_ramp(const calib::ResponseSet &set, double gamma) {
    render::Renderer r(render::flat_plane(300, 0.7), render::standard_rig(), options(gamma));
    io::FrameStack st;
    for (size_t i = 0; i < set.levels.size(); ++i)
        st.frames.push_back(r.render(
            cv::Mat(set.height, set.width, CV_8U, cv::Scalar(set.levels[i])), static_cast<int>(i)));
    return st;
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

void test_monotone_interpolation(void **) {
    const std::vector<double> xs = {0, 64, 128, 192, 255};
    std::vector<double> ys;
    for (double x : xs)
        ys.push_back(std::pow(x / 255, kGamma));
    const auto t = calib::monotone_interpolate(xs, ys, 256);
    assert_int_equal(t.size(), 256);
    for (size_t i = 0; i < xs.size(); ++i)
        assert_true(std::fabs(t[static_cast<size_t>(xs[i])] - ys[i]) < 1e-12);
    for (size_t i = 1; i < t.size(); ++i)
        assert_true(t[i] >= t[i - 1]);
    // A step stays a step: no overshoot.
    const auto s = calib::monotone_interpolate({0, 100, 101, 255}, {0, 0, 1, 1}, 256);
    for (double v : s)
        assert_true(v >= -1e-12 && v <= 1 + 1e-12);
}

void test_measure_gamma(void **) {
    const auto set = calib::make_response_set(1280, 720, 33);
    const auto r = calib::measure_response(set, render_ramp(set, kGamma), "ramp");
    double worst = 0;
    for (int v = 0; v < 256; ++v)
        worst = std::max(worst,
                         std::fabs(r.table[static_cast<size_t>(v)] - std::pow(v / 255.0, kGamma)));
    std::fprintf(stderr, "response: %d pixels, fitted gamma %.4f, worst table error %.5f\n",
                 r.pixels, r.gamma_fit, worst);
    assert_true(r.pixels > 10000);
    assert_true(std::fabs(r.gamma_fit - kGamma) < 0.03);
    assert_true(worst < 0.01);
}

void test_bad_ramps(void **) {
    const auto set = calib::make_response_set(1280, 720, 9);
    io::FrameStack dark;
    for (size_t i = 0; i < set.levels.size(); ++i)
        dark.frames.push_back(cv::Mat(480, 640, CV_8U, cv::Scalar(12)));
    expect_error([&] { calib::measure_response(set, dark, "dir"); },
                 {"dir", "pixels see the projector"});
    io::FrameStack few = dark;
    few.frames.pop_back();
    expect_error([&] { calib::measure_response(set, few, "dir"); }, {"dir", "8 frames"});
    expect_error([] { calib::make_response_set(1280, 720, 1); }, {"--levels"});
    auto j = nlohmann::json::parse(calib::response_manifest_json(set));
    j["levels"][3] = 2;
    expect_error([&] { calib::parse_response_manifest(j.dump(), "m.json"); },
                 {"m.json", "increase"});
    j = nlohmann::json::parse(calib::response_manifest_json(set));
    j["method"] = "psp";
    expect_error([&] { calib::parse_response_manifest(j.dump(), "m.json"); },
                 {"m.json", "method is \"psp\""});
}

void test_cli_and_storage(void **) {
    const std::string pat = g_dir + "/ramp", frames = g_dir + "/frames";
    assert_int_equal(
        run_cli(calib::patterns_main, {"patterns", "--method", "response", "--projector",
                                       "1280x720", "--levels", "17", "--out", pat}),
        0);
    const auto set = calib::load_response_set(pat);
    assert_int_equal(static_cast<int>(set.levels.size()), 17);
    io::write_frames(frames, render_ramp(set, kGamma).frames);
    const std::string cal = g_dir + "/calib.yml";
    geometry::save_calibration(render::standard_rig(), cal);
    const std::string out = g_dir + "/response.txt";
    assert_int_equal(
        run_cli(calib::calibrate_main, {"calibrate", "--response", "--patterns", pat, "--frames",
                                        frames, "--out", out, "--calib", cal}),
        0);
    const auto comp = patterns::load_response(out);
    assert_string_equal(comp.type.c_str(), "response");
    assert_int_equal(comp.response.size(), 256);
    assert_true(std::fabs(comp.response[128] - std::pow(128 / 255.0, kGamma)) < 0.01);
    // The calibration file keeps its contract nodes and gains projector_response.
    const auto c = geometry::load_calibration(cal);
    assert_true(std::fabs(c.camera.K(0, 0) - render::standard_rig().camera.K(0, 0)) < 1e-9);
    const auto stored = calib::load_calibration_response(cal);
    assert_int_equal(stored.size(), 256);
    for (size_t i = 0; i < 256; ++i)
        assert_true(std::fabs(stored[i] - comp.response[i]) < 1e-6);
    // Measuring again replaces the node rather than adding a second one.
    assert_int_equal(
        run_cli(calib::calibrate_main, {"calibrate", "--response", "--patterns", pat, "--frames",
                                        frames, "--out", out, "--calib", cal}),
        0);
    assert_int_equal(calib::load_calibration_response(cal).size(), 256);
    // Bad input: the wrong pattern set, missing frames, options of the other mode.
    assert_int_equal(run_cli(calib::calibrate_main, {"calibrate", "--response", "--patterns",
                                                     frames, "--frames", frames, "--out", out}),
                     1);
    assert_int_equal(run_cli(calib::calibrate_main, {"calibrate", "--response", "--patterns", pat,
                                                     "--frames", g_dir, "--out", out}),
                     1);
    assert_int_equal(
        run_cli(calib::calibrate_main, {"calibrate", "--response", "--patterns", pat, "--frames",
                                        frames, "--out", out, "--board", "checker:9x6:5"}),
        1);
    assert_int_equal(
        run_cli(calib::calibrate_main, {"calibrate", "--response", "--patterns", pat, "--frames",
                                        frames, "--out", out, "--calib", g_dir + "/missing.yml"}),
        1);
}

// RMS error of the decoded projector column against the truth, on clean lit pixels.
struct PspAccuracy {
    double rms = 0;     // px
    double decoded = 0; // fraction of the clean pixels with a coordinate
};

PspAccuracy psp_error(double gamma, const patterns::Compensation &comp) {
    // Three steps: the N-step estimate is blind to harmonics below N - 1, and a gamma of 2.2
    // mostly adds the second one, which three steps see.
    patterns::PspOptions po;
    po.axes = "x";
    po.steps = {3};
    const auto set = patterns::make_psp(1280, 720, po, comp);
    const auto pats = patterns::render_patterns(set);
    render::Renderer r(render::sphere_on_plane(), render::standard_rig(), options(gamma));
    io::FrameStack st;
    for (size_t i = 0; i < pats.size(); ++i)
        st.frames.push_back(r.render(pats[i], static_cast<int>(i)));
    const auto d = decode::decode(set, st, decode::DecodeParams{}, decode::Device::CpuRef);
    const auto &gt = r.truth();
    double s = 0;
    size_t n = 0;
    for (int y = 0; y < gt.projector.rows; ++y)
        for (int x = 0; x < gt.projector.cols; ++x) {
            const float c = d.proj_x.at<float>(y, x);
            if (!gt.uniform.at<unsigned char>(y, x) || !std::isfinite(c))
                continue;
            const double e = c - gt.projector.at<cv::Vec2f>(y, x)[0];
            s += e * e;
            ++n;
        }
    const int lit = cv::countNonZero(gt.uniform);
    std::fprintf(stderr, "gamma %.1f, compensation %s: %zu of %d clean pixels decoded\n", gamma,
                 comp.type.c_str(), n, lit);
    PspAccuracy a;
    a.decoded = static_cast<double>(n) / std::max(1, lit);
    a.rms = n ? std::sqrt(s / static_cast<double>(n)) : 1e9;
    return a;
}

void test_compensated_psp(void **) {
    const auto set = calib::make_response_set(1280, 720, 33);
    const auto r = calib::measure_response(set, render_ramp(set, kGamma), "ramp");
    patterns::Compensation comp;
    comp.type = "response";
    comp.response = r.table;
    const PspAccuracy linear = psp_error(1.0, patterns::Compensation{});
    const PspAccuracy raw = psp_error(kGamma, patterns::Compensation{});
    const PspAccuracy comp_acc = psp_error(kGamma, comp);
    std::fprintf(stderr,
                 "psp column error (rms px, decoded fraction): gamma-free %.4f (%.3f), gamma %.1f "
                 "uncompensated %.4f (%.3f), compensated by the measured response %.4f (%.3f)\n",
                 linear.rms, linear.decoded, kGamma, raw.rms, raw.decoded, comp_acc.rms,
                 comp_acc.decoded);
    assert_true(linear.decoded > 0.9);
    // The projector's gamma matters here: uncompensated, most pixels fail or err twice as much.
    assert_true(raw.decoded < 0.5 || raw.rms > 2 * linear.rms);
    assert_true(comp_acc.decoded > 0.9);
    assert_true(comp_acc.rms < 2 * linear.rms);
}

int setup(void **) {
    char tmpl[] = "/tmp/fringe-test-response-XXXXXX";
    if (!mkdtemp(tmpl))
        return -1;
    g_dir = tmpl;
    return 0;
}

int teardown(void **) {
    std::error_code ec;
    fs::remove_all(g_dir, ec);
    return 0;
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_monotone_interpolation),
        cmocka_unit_test(test_measure_gamma),
        cmocka_unit_test(test_bad_ramps),
        cmocka_unit_test(test_cli_and_storage),
        cmocka_unit_test(test_compensated_psp),
    };
    return cmocka_run_group_tests_name("calib-response", tests, setup, teardown);
}
