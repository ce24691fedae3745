// Gray decoding: which bits are undecidable (a read + shot noise model) and when the code is
// ambiguous, on hand-made pixels (C++ reference and kernel); the textured board of the virtual
// scanner, whose dark squares must decode; and the sub-pixel stripe edges of a Gray-only set on
// a flat plane (below the one-code-step floor, the same on OpenCL and cpu-ref).
#include "core/error.hpp"
#include "decode/decoder.hpp"
#include "decode/pipeline.hpp"
#include "decode/ocl_decode.hpp"
#include "ocl/runtime.hpp"
#include "patterns/pattern_set.hpp"
#include "render/renderer.hpp"
#include "render/scene.hpp"

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using patterns::PatternSet;

namespace {

int gray_of(int m) {
    return m ^ (m >> 1);
}

// One hand-made pixel of an 8-bit Gray set of 5 bits (32 columns): white, black, and for bit
// b the pattern value. `d[b]` is I - I_inv, centred on the mid level.
struct Pixel {
    float white, black;
    std::vector<float> d; // per bit, most significant first
};

io::FrameStack frames_of(const PatternSet &set, const std::vector<Pixel> &px) {
    io::FrameStack st;
    st.bits = 8;
    const int n = patterns::expected_frames(set, "test");
    for (int f = 0; f < n; ++f)
        st.frames.push_back(cv::Mat(1, static_cast<int>(px.size()), CV_8U, cv::Scalar(0)));
    const auto &g = set.gray[0];
    for (size_t i = 0; i < px.size(); ++i) {
        const int x = static_cast<int>(i);
        const float mid = 0.5f * (px[i].white + px[i].black);
        st.frames[static_cast<size_t>(set.white_frame)].at<unsigned char>(0, x) =
            cv::saturate_cast<unsigned char>(px[i].white);
        st.frames[static_cast<size_t>(set.black_frame)].at<unsigned char>(0, x) =
            cv::saturate_cast<unsigned char>(px[i].black);
        for (int b = 0; b < g.bits; ++b) {
            const float d = px[i].d[static_cast<size_t>(b)];
            st.frames[static_cast<size_t>(g.first_frame + 2 * b)].at<unsigned char>(0, x) =
                cv::saturate_cast<unsigned char>(mid + d / 2);
            st.frames[static_cast<size_t>(g.first_frame + 2 * b + 1)].at<unsigned char>(0, x) =
                cv::saturate_cast<unsigned char>(mid - d / 2);
        }
    }
    st.pack();
    return st;
}

// The bit signals of code m with contrast c: +c for a 1, -c for a 0.
std::vector<float> clean(int m, float c, int bits = 5) {
    std::vector<float> d;
    for (int b = 0; b < bits; ++b)
        d.push_back(((gray_of(m) >> (bits - 1 - b)) & 1) ? c : -c);
    return d;
}

struct Case {
    const char *what;
    Pixel px;
    int reason; // expected
    int code;   // expected index where valid
};

std::vector<Case> cases() {
    std::vector<Case> c;
    // A clean bright pixel and a clean dark one (a low-albedo print: 12 DN of contrast).
    c.push_back({"bright", {200, 4, clean(13, 150)}, decode::kValid, 13});
    c.push_back({"dark square", {14, 2, clean(13, 10)}, decode::kValid, 13});
    // Blurred fine bits: 8% of the contrast, far above the noise: decidable.
    {
        auto d = clean(13, 150);
        d[4] = d[4] > 0 ? 12 : -12;
        d[3] = d[3] > 0 ? 12 : -12;
        c.push_back({"blurred fine bits", {200, 4, d}, decode::kValid, 13});
    }
    // On the edge between codes 13 and 14 (one bit at zero): either neighbour is right.
    {
        auto d = clean(13, 150);
        const int flip = gray_of(13) ^ gray_of(14);
        for (int b = 0; b < 5; ++b)
            if ((flip >> (4 - b)) & 1)
                d[static_cast<size_t>(b)] = 0;
        c.push_back({"one stripe edge", {200, 4, d}, decode::kValid, -1});
    }
    // Two bits in transition that are not neighbouring edges (a pixel mixing two far-apart
    // stripes): the readings span codes far apart.
    {
        auto d = clean(13, 150);
        d[0] = 0;
        d[4] = 0;
        c.push_back({"two far transitions", {200, 4, d}, decode::kCodeAmbiguous, 0});
    }
    // One coarse bit at zero away from its edge: its two readings are 18 codes apart.
    {
        auto d = clean(13, 150);
        d[0] = 1;
        c.push_back({"coarse bit undecided", {200, 4, d}, decode::kCodeAmbiguous, 0});
    }
    // Three bits within the noise.
    {
        auto d = clean(13, 150);
        d[2] = 2;
        d[3] = -2;
        d[4] = 1;
        c.push_back({"three bits in the noise", {200, 4, d}, decode::kCodeAmbiguous, 0});
    }
    // Noise-level contrast: refused as low modulation, not as an ambiguous code.
    c.push_back({"noise-level contrast", {10, 8, clean(13, 2)}, decode::kLowModulation, 0});
    return c;
}

void undecidable_bits_and_ambiguity(void **) {
    PatternSet set = patterns::make_gray(32, 8, {});
    assert_int_equal(set.gray[0].bits, 5);
    const auto cs = cases();
    std::vector<Pixel> px;
    for (const auto &c : cs)
        px.push_back(c.px);
    const io::FrameStack st = frames_of(set, px);
    cv::Mat code[2], reason[2];
    decode::gray_reference(set, set.gray[0], st, {}, code[0], reason[0]);
    int devices = 1;
    if (ocl::Runtime *rt = ocl::Runtime::get()) {
        ocl::gray(*rt, set, set.gray[0], st, {}, code[1], reason[1]);
        devices = 2;
    }
    for (int dev = 0; dev < devices; ++dev)
        for (size_t i = 0; i < cs.size(); ++i) {
            const int x = static_cast<int>(i);
            const int r = reason[dev].at<unsigned char>(0, x), m = code[dev].at<int>(0, x);
            const bool code_ok = cs[i].reason != decode::kValid ||
                                 (cs[i].code >= 0 ? m == cs[i].code : (m == 13 || m == 14));
            if (r != cs[i].reason || !code_ok)
                fail_msg("%s (%s): reason %s code %d, expected %s code %d", cs[i].what,
                         dev ? "opencl" : "cpu-ref",
                         decode::reason_name(static_cast<std::uint8_t>(r)), m,
                         decode::reason_name(static_cast<std::uint8_t>(cs[i].reason)), cs[i].code);
        }
    // The rule itself: neighbouring readings are a stripe edge, far ones are ambiguous.
    assert_false(decode::code_is_ambiguous(gray_of(13), gray_of(13) ^ gray_of(14)));
    assert_true(decode::code_is_ambiguous(gray_of(13), 0x10));
    assert_false(decode::code_is_ambiguous(gray_of(1), 0x3)); // codes 0..3: finest two bits
    assert_true(decode::code_is_ambiguous(gray_of(1), 0x7));
    assert_true(decode::code_is_ambiguous(gray_of(13), 0x11));
    // gray-psp needs its code right to within one: two undecidable bits reject there.
    assert_true(decode::code_is_ambiguous(gray_of(1), 0x3, 1));
    assert_false(decode::code_is_ambiguous(gray_of(13), gray_of(13) ^ gray_of(14), 1));
}

const render::Renderer &board_renderer() {
    static std::unique_ptr<render::Renderer> r;
    if (!r) {
        render::RenderOptions o = render::standard_options();
        // Slightly defocused optics: the finest stripes lose contrast, and on the dark
        // squares (albedo 0.05) what is left is a few DN, still well above the 1 DN noise.
        o.camera_defocus = 0.7;
        o.projector_defocus = 0.7;
        r.reset(new render::Renderer(render::load_scene("tests/scenes/board.json"),
                                     render::standard_rig(), o));
    }
    return *r;
}

io::FrameStack capture(const PatternSet &set, const render::Renderer &r) {
    io::FrameStack st;
    st.bits = static_cast<int>(r.options().bits);
    const auto pats = patterns::render_patterns(set);
    for (size_t i = 0; i < pats.size(); ++i)
        st.frames.push_back(r.render(pats[i], static_cast<int>(i)));
    st.pack();
    return st;
}

std::vector<decode::Device> devices() {
    std::vector<decode::Device> d = {decode::Device::CpuRef};
    if (ocl::Runtime::get())
        d.push_back(decode::Device::OpenCL);
    return d;
}

void dark_squares_decode(void **) {
    const render::Renderer &r = board_renderer();
    const PatternSet set = patterns::make_gray(1280, 720, {});
    const io::FrameStack st = capture(set, r);
    const render::GroundTruth &t = r.truth();
    const double full = r.full_scale(), gain = r.options().gain;
    for (auto dev : devices()) {
        const decode::DecodeResult res = decode::decode(set, st, {}, dev);
        size_t board = 0, dark = 0, amb_board = 0, amb_dark = 0;
        for (int y = 0; y < t.lit.rows; ++y)
            for (int x = 0; x < t.lit.cols; ++x) {
                if (t.object_id.at<int>(y, x) != 5 || !t.uniform.at<unsigned char>(y, x))
                    continue;
                const bool is_dark = st.frames[0].at<unsigned char>(y, x) < 0.3 * gain * full;
                const bool amb = res.reason.at<unsigned char>(y, x) == decode::kCodeAmbiguous;
                ++board;
                dark += is_dark;
                amb_board += amb;
                amb_dark += amb && is_dark;
            }
        std::printf("board (%s): %zu lit pixels, %zu on dark squares; code_ambiguous %.2f%% of "
                    "the board, %.2f%% of the dark squares\n",
                    dev == decode::Device::CpuRef ? "cpu-ref" : "opencl", board, dark,
                    100.0 * amb_board / board, 100.0 * amb_dark / dark);
        assert_true(board > 100000 && dark > 30000);
        if (!(amb_board < board / 100 && amb_dark < dark / 100))
            fail_msg("code_ambiguous takes %zu of %zu board pixels, %zu of %zu on dark squares",
                     amb_board, board, amb_dark, dark);
    }
}

// Flat plane z = 300 mm, Gray only: depth error against the truth per pixel (RMS, mm) and the
// projector column error (RMS, px), with and without the sub-pixel edges.
struct PlaneFigures {
    double depth_rms = 0, column_rms = 0, coverage = 0;
};
PlaneFigures plane_figures(const decode::Reconstruction &rec, const render::GroundTruth &t) {
    double sd = 0, sc = 0;
    size_t n = 0, eligible = 0;
    for (int y = 0; y < t.depth.rows; ++y)
        for (int x = 0; x < t.depth.cols; ++x) {
            if (!t.uniform.at<unsigned char>(y, x))
                continue;
            ++eligible;
            const cv::Vec3f p = rec.points.at<cv::Vec3f>(y, x);
            if (!std::isfinite(p[2]))
                continue;
            const double dz = p[2] - t.depth.at<float>(y, x);
            const double dc =
                rec.decoded.proj_x.at<float>(y, x) - t.projector.at<cv::Vec2f>(y, x)[0];
            sd += dz * dz;
            sc += dc * dc;
            ++n;
        }
    PlaneFigures f;
    f.depth_rms = n ? std::sqrt(sd / n) : 1e9;
    f.column_rms = n ? std::sqrt(sc / n) : 1e9;
    f.coverage = eligible ? static_cast<double>(n) / eligible : 0;
    return f;
}

void subpixel_edges_beat_the_code_step(void **) {
    const render::Renderer r(render::flat_plane(300.0), render::standard_rig(),
                             render::standard_options());
    const PatternSet set = patterns::make_gray(1280, 720, {});
    const io::FrameStack st = capture(set, r);
    decode::DecodeParams integer;
    integer.gray_subpixel = false;
    const auto before = plane_figures(
        decode::reconstruct(set, st, r.calibration(), decode::Device::CpuRef, integer), r.truth());
    std::printf("plane, integer codes: depth RMS %.4f mm, column RMS %.3f px, coverage %.2f%%\n",
                before.depth_rms, before.column_rms, 100 * before.coverage);
    decode::Reconstruction rec[2];
    const auto devs = devices();
    for (size_t i = 0; i < devs.size(); ++i) {
        rec[i] = decode::reconstruct(set, st, r.calibration(), devs[i]);
        const auto after = plane_figures(rec[i], r.truth());
        std::printf("plane, sub-pixel edges (%s): depth RMS %.4f mm, column RMS %.3f px, "
                    "coverage %.2f%%\n",
                    rec[i].device.c_str(), after.depth_rms, after.column_rms, 100 * after.coverage);
        // The integer code is uniform within a column: 1 / sqrt(12) = 0.29 px RMS at best.
        assert_true(before.column_rms > 0.25);
        if (!(after.column_rms < 0.15 && after.depth_rms < 0.5 * before.depth_rms &&
              after.coverage > 0.97))
            fail_msg("sub-pixel edges: column RMS %.3f px, depth RMS %.4f mm (integer %.4f), "
                     "coverage %.3f",
                     after.column_rms, after.depth_rms, before.depth_rms, after.coverage);
    }
    if (devs.size() == 2) {
        double worst = 0;
        size_t differ = 0;
        for (int y = 0; y < st.frames[0].rows; ++y)
            for (int x = 0; x < st.frames[0].cols; ++x) {
                const float a = rec[0].decoded.proj_x.at<float>(y, x),
                            b = rec[1].decoded.proj_x.at<float>(y, x);
                differ += std::isfinite(a) != std::isfinite(b);
                if (std::isfinite(a) && std::isfinite(b))
                    worst = std::fmax(worst, std::fabs(a - b));
            }
        std::printf("opencl vs cpu-ref: worst column difference %.2e px, %zu validity "
                    "differences\n",
                    worst, differ);
        assert_true(worst < 1e-4);
        assert_true(differ < st.frames[0].total() / 1000);
    }
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(undecidable_bits_and_ambiguity),
        cmocka_unit_test(dark_squares_decode),
        cmocka_unit_test(subpixel_edges_beat_the_code_step),
    };
    return cmocka_run_group_tests_name("gray", tests, nullptr, nullptr);
}
