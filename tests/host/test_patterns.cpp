// Pattern sets: pixel-exact content, the manifest written and read back, every manifest error,
// projector response compensation, and the round trip (patterns fed back as if captured by an
// identical projector decode every pixel to itself, on the C++ reference and on OpenCL).
#include "core/error.hpp"
#include "decode/decoder.hpp"
#include "host/gray_sets.hpp"
#include "decode/phase.hpp"
#include "ocl/runtime.hpp"
#include "patterns/pattern_set.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <string>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using namespace fringe::patterns;

namespace {
constexpr double kPi = 3.14159265358979323846;

HeterodyneOptions hetero_xy() {
    HeterodyneOptions o;
    o.axes = "xy";
    return o;
}
GrayPspOptions gray_psp_xy() {
    GrayPspOptions o;
    o.axes = "xy";
    return o;
}
GrayPspOptions gray_psp_period(int p) {
    GrayPspOptions o;
    o.period = p;
    return o;
}
GrayOptions gray_xy() {
    GrayOptions o;
    o.axes = "xy";
    return o;
}

std::string error_of(const std::string &text) {
    try {
        parse_manifest(text, "m.json");
    } catch (const Error &e) {
        return e.what();
    }
    return "";
}

void phase_patterns_follow_the_convention(void **) {
    PspOptions o;
    o.periods = {300, 37.5, 12};
    o.steps = {4, 4, 6};
    const PatternSet s = make_psp(256, 16, o, Compensation{});
    const auto img = render_patterns(s);
    assert_int_equal(img.size(), 14);
    // Column x of level l, step n: round(255 (0.5 + 0.5 cos(2 pi x / P + delta_n))).
    for (const auto &l : s.levels)
        for (int n = 0; n < l.steps; ++n)
            for (int x = 0; x < 256; ++x) {
                const double v = 0.5 + 0.5 * std::cos(2 * kPi * x / l.period + l.shifts[n]);
                const int expect = static_cast<int>(std::lround(255 * v));
                const int got = img[l.first_frame + n].at<unsigned char>(7, x);
                if (got != expect)
                    fail_msg("level %g step %d column %d: %d, expected %d", l.period, n, x, got,
                             expect);
            }
}

void gray_patterns_are_gray_codes(void **) {
    const PatternSet s = make_gray(300, 20, gray_xy());
    const auto img = render_patterns(s);
    assert_int_equal(s.gray[0].bits, 9);
    assert_int_equal(s.gray[1].bits, 5);
    for (int x = 0; x < 300; ++x) {
        int code = 0;
        for (int b = 0; b < 9; ++b) {
            const int v = img[s.gray[0].first_frame + 2 * b].at<unsigned char>(3, x);
            const int inv = img[s.gray[0].first_frame + 2 * b + 1].at<unsigned char>(3, x);
            assert_int_equal(v + inv, 255);
            code = (code << 1) | (v ? 1 : 0);
        }
        assert_int_equal(code, x ^ (x >> 1));
    }
    assert_int_equal(img[s.white_frame].at<unsigned char>(5, 5), 255);
    assert_int_equal(img[s.black_frame].at<unsigned char>(5, 5), 0);
}

void manifest_round_trip(void **) {
    PspOptions o;
    o.axes = "xy";
    o.algorithms = {"nstep"};
    const PatternSet a = make_psp(1280, 720, o, gamma_compensation(2.2));
    const PatternSet b = parse_manifest(manifest_json(a), "m.json");
    assert_int_equal(b.levels.size(), a.levels.size());
    for (size_t i = 0; i < a.levels.size(); ++i) {
        assert_true(b.levels[i].period == a.levels[i].period);
        assert_int_equal(b.levels[i].steps, a.levels[i].steps);
        assert_int_equal(b.levels[i].first_frame, a.levels[i].first_frame);
    }
    assert_string_equal(b.compensation.type.c_str(), "gamma");
    assert_true(b.compensation.gamma == 2.2);
    assert_int_equal(b.files.size(), a.files.size());
    // The default set: 3 levels per axis, 4 steps each, coarsest covering the projector.
    assert_int_equal(a.files.size(), 24);
    assert_true(a.levels[0].period >= 1280);
    assert_true(a.levels[2].period == 16);
    for (Method m : {Method::Gray, Method::GrayPsp, Method::Heterodyne, Method::Ftp}) {
        PatternSet s;
        if (m == Method::Gray)
            s = make_gray(640, 480, gray_xy());
        if (m == Method::GrayPsp)
            s = make_gray_psp(640, 480, GrayPspOptions{}, Compensation{});
        if (m == Method::Heterodyne)
            s = make_heterodyne(640, 480, HeterodyneOptions{}, Compensation{});
        if (m == Method::Ftp)
            s = make_ftp(640, 480, FtpOptions{}, Compensation{});
        const PatternSet r = parse_manifest(manifest_json(s), "m.json");
        assert_int_equal(static_cast<int>(r.method), static_cast<int>(m));
        assert_int_equal(expected_frames(r, "x"), static_cast<int>(s.files.size()));
    }
}

void manifest_errors_name_the_field(void **) {
    const std::string good = manifest_json(make_psp(640, 480, PspOptions{}, Compensation{}));
    assert_string_equal(error_of(good).c_str(), "");
    auto edit = [&](const std::function<void(nlohmann::json &)> &f) {
        nlohmann::json j = nlohmann::json::parse(good);
        f(j);
        return error_of(j.dump());
    };
    struct Expect {
        std::string err, needle;
    };
    const Expect cases[] = {
        {edit([](auto &j) { j["method"] = "moire"; }), "unknown method \"moire\""},
        {edit([](auto &j) { j["version"] = 2; }), "unsupported manifest version 2"},
        {edit([](auto &j) { j.erase("version"); }), "missing field \"version\""},
        {edit([](auto &j) { j["projector"].erase("width"); }), "missing field \"width\""},
        {edit([](auto &j) { j["projector"]["height"] = -3; }), "\"height\" = -3"},
        {edit([](auto &j) { j["levels"][1]["algorithm"] = "6step"; }), "levels[1]"},
        {edit([](auto &j) { j["levels"][2]["steps"] = 5; }), "levels[2]"},
        {edit([](auto &j) { j["levels"][0]["shifts"][1] = 0.3; }), "shift 1 does not match"},
        {edit([](auto &j) { j["levels"][0]["period"] = 300; }), "coarsest period"},
        {edit([](auto &j) { j["patterns"].push_back("extra.png"); }), "lists 13 files"},
        {edit([](auto &j) { j["patterns"][0] = "../x.png"; }), "is not a plain file name"},
        {edit([](auto &j) { j["levels"][1]["first_frame"] = 0; }), "has two roles"},
        {edit([](auto &j) { j["axes"] = "z"; }), "axes"},
        {edit([](auto &j) { j["compensation"]["type"] = "magic"; }), "compensation"},
        {error_of("{\"method\": \"psp\""), "not valid JSON"},
        {error_of("[1, 2]"), "must be a JSON object"},
    };
    for (const auto &c : cases) {
        if (c.err.find("m.json") == std::string::npos || c.err.find(c.needle) == std::string::npos)
            fail_msg("expected an error with '%s', got '%s'", c.needle.c_str(), c.err.c_str());
    }
}

void compensation_inverts_the_response(void **) {
    const Compensation g = gamma_compensation(2.2);
    for (int i = 0; i <= 100; ++i) {
        const double v = i / 100.0;
        const double emitted = std::pow(encode_value(g, v) / 255.0, 2.2);
        // One 8-bit step of the pattern changes the emitted value by at most 2.2/255.
        if (std::fabs(emitted - v) > 2.2 / 255 * 0.6 + 1e-9)
            fail_msg("gamma 2.2: v %g emitted %g", v, emitted);
    }
    // A measured table of the same gamma gives the same patterns (within one level).
    const char *path = "/tmp/fringe_test_response.txt";
    FILE *f = std::fopen(path, "w");
    for (int i = 0; i < 256; ++i)
        std::fprintf(f, "%.9f\n", 3.0 + 500.0 * std::pow(i / 255.0, 2.2));
    std::fclose(f);
    const Compensation r = load_response(path);
    for (int i = 0; i <= 100; ++i)
        assert_true(std::abs(encode_value(r, i / 100.0) - encode_value(g, i / 100.0)) <= 1);
    f = std::fopen(path, "w");
    std::fprintf(f, "1 2 3\n");
    std::fclose(f);
    try {
        load_response(path);
        fail_msg("a 3-entry table was accepted");
    } catch (const Error &e) {
        assert_non_null(std::strstr(e.what(), "256 values"));
    }
    std::remove(path);
}

// Patterns as 16-bit frames of an identical camera (x 256: white is 65280, below full scale).
io::FrameStack as_frames(const PatternSet &s) {
    io::FrameStack st;
    st.bits = 16;
    for (const auto &m : render_patterns(s)) {
        cv::Mat f;
        m.convertTo(f, CV_16U, 256.0);
        st.frames.push_back(f);
    }
    st.pack();
    return st;
}

void check_round_trip(const PatternSet &s, decode::Device dev, double tol, const char *what) {
    const io::FrameStack st = as_frames(s);
    const decode::DecodeResult r = decode::decode(s, st, decode::DecodeParams{}, dev);
    double worst = 0;
    for (int y = 0; y < s.height; ++y)
        for (int x = 0; x < s.width; ++x) {
            const int reason = r.reason.at<unsigned char>(y, x);
            if (reason != decode::kValid)
                fail_msg("%s: pixel (%d, %d) rejected: %s", what, x, y,
                         decode::reason_name(static_cast<std::uint8_t>(reason)));
            if (!r.proj_x.empty())
                worst = std::fmax(worst, std::fabs(r.proj_x.at<float>(y, x) - x));
            if (!r.proj_y.empty())
                worst = std::fmax(worst, std::fabs(r.proj_y.at<float>(y, x) - y));
        }
    if (worst > tol)
        fail_msg("%s: worst coordinate error %g px (bound %g)", what, worst, tol);
}

void round_trip_every_method(void **) {
    const int w = 200, h = 40;
    std::vector<decode::Device> devs = {decode::Device::CpuRef};
    if (ocl::Runtime::get())
        devs.push_back(decode::Device::OpenCL);
    for (auto dev : devs) {
        const char *dn = dev == decode::Device::CpuRef ? "cpu-ref" : "opencl";
        PspOptions po;
        po.axes = "xy";
        check_round_trip(make_psp(w, h, po, Compensation{}), dev, 0.02, dn);
        for (const char *alg : {"3step-90", "3step-120", "4step", "carre", "hariharan5", "7step",
                                "8step", "12step"}) {
            PspOptions o;
            o.algorithms = {alg};
            o.steps = {decode::algorithm_frames(decode::parse_algorithm(alg, "test"))};
            check_round_trip(make_psp(w, h, o, Compensation{}), dev, 0.05, alg);
        }
        check_round_trip(make_gray(w, h, gray_xy()), dev, 0.0, "gray");
        check_round_trip(make_gray_psp(w, h, gray_psp_xy(), Compensation{}), dev, 0.02, "gray-psp");
        check_round_trip(make_heterodyne(w, h, hetero_xy(), Compensation{}), dev, 0.02,
                         "heterodyne");
    }
}

// Gray blocks without inverse patterns: the manifest key, the frame count, the images, and
// the round trip (each bit decided against (white + black) / 2, or against the mean A of the
// phase level for gray-psp, with or without white and black frames).
void gray_without_inverse(void **) {
    const PatternSet full = make_gray(300, 20, gray_xy());
    const testing::DerivedSet d = testing::without_inverse(full);
    const std::string text = manifest_json(d.set);
    assert_non_null(std::strstr(text.c_str(), "\"inverse\": false"));
    assert_null(std::strstr(manifest_json(full).c_str(), "\"inverse\""));
    const PatternSet back = parse_manifest(text, "m.json");
    assert_false(back.gray[0].inverse);
    assert_false(back.gray[1].inverse);
    assert_int_equal(expected_frames(back, "m.json"), 2 + 9 + 5);
    // Frame first_frame + j shows bit j: the pattern of the full set's frame first + 2 j.
    const auto a = render_patterns(full), b = render_patterns(back);
    assert_int_equal(b.size(), d.source.size());
    for (size_t i = 0; i < b.size(); ++i)
        assert_int_equal(cv::norm(a[static_cast<size_t>(d.source[i])], b[i], cv::NORM_INF), 0);
    // The key is a boolean; a block without inverse counts its bits once.
    nlohmann::json j = nlohmann::json::parse(text);
    j["gray"][0]["inverse"] = "no";
    assert_non_null(std::strstr(error_of(j.dump()).c_str(), "gray[0]: field \"inverse\""));
    j["gray"][0]["inverse"] = true;
    assert_non_null(std::strstr(error_of(j.dump()).c_str(), "has two roles"));
    // gray needs white and black; gray-psp without inverse thresholds against its phase level.
    const testing::DerivedSet nowb = testing::without_inverse(full, false);
    assert_non_null(
        std::strstr(error_of(manifest_json(nowb.set)).c_str(), "needs \"white_frame\""));
    const testing::DerivedSet gp =
        testing::without_inverse(make_gray_psp(300, 20, gray_psp_xy(), {}), false);
    assert_int_equal(parse_manifest(manifest_json(gp.set), "m.json").white_frame, -1);

    std::vector<decode::Device> devs = {decode::Device::CpuRef};
    if (ocl::Runtime::get())
        devs.push_back(decode::Device::OpenCL);
    for (auto dev : devs) {
        check_round_trip(d.set, dev, 0.0, "gray without inverse");
        check_round_trip(testing::without_inverse(make_gray_psp(200, 40, gray_psp_xy(), {})).set,
                         dev, 0.02, "gray-psp without inverse");
        check_round_trip(
            testing::without_inverse(make_gray_psp(200, 40, gray_psp_xy(), {}), false).set, dev,
            0.02, "gray-psp without inverse, white and black");
    }
}

void bad_generation_options_are_rejected(void **) {
    int errors = 0;
    auto expect_error = [&](const std::function<void()> &f) {
        try {
            f();
        } catch (const Error &) {
            ++errors;
        }
    };
    PspOptions bad;
    bad.periods = {100, 20};
    expect_error([&] { make_psp(640, 480, bad, Compensation{}); }); // coarsest < width
    bad.periods = {700, 800};
    expect_error([&] { make_psp(640, 480, bad, Compensation{}); }); // not decreasing
    PspOptions st;
    st.steps = {4, 4};
    expect_error([&] { make_psp(640, 480, st, Compensation{}); }); // 2 steps for 3 periods
    st.steps = {5};
    st.algorithms = {"4step"};
    expect_error([&] { make_psp(640, 480, st, Compensation{}); });
    expect_error([&] { make_gray(4, 480, GrayOptions{}); });
    expect_error([&] { make_gray_psp(640, 480, gray_psp_period(15), Compensation{}); });
    HeterodyneOptions ho;
    ho.periods = {20, 21};
    expect_error([&] { make_heterodyne(640, 480, ho, Compensation{}); });
    ho.periods = {20, 30, 40};
    expect_error([&] { make_heterodyne(640, 480, ho, Compensation{}); }); // beat 60 < 640
    expect_error([&] { gamma_compensation(-1); });
    assert_int_equal(errors, 9);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(phase_patterns_follow_the_convention),
        cmocka_unit_test(gray_patterns_are_gray_codes),
        cmocka_unit_test(manifest_round_trip),
        cmocka_unit_test(manifest_errors_name_the_field),
        cmocka_unit_test(compensation_inverts_the_response),
        cmocka_unit_test(round_trip_every_method),
        cmocka_unit_test(gray_without_inverse),
        cmocka_unit_test(bad_generation_options_are_rejected),
    };
    return cmocka_run_group_tests_name("patterns", tests, nullptr, nullptr);
}
