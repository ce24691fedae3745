// Temporal unwrapping reliability. Synthetic captures (the patterns of an identical projector)
// with one level (or one Gray bit) taken from another column over a band. The property: an
// accepted coordinate is consistent with every level the pixel shows (within a quarter cycle of
// each), so a pixel that no single column explains is rejected; untouched pixels decode exactly;
// and the corruption is caught somewhere (the test is not vacuous).
#include "decode/decoder.hpp"
#include "patterns/pattern_set.hpp"

#include <cmath>
#include <cstdio>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using namespace fringe::patterns;

namespace {
const int W = 240, H = 8;

io::FrameStack frames_of(const PatternSet &s) {
    io::FrameStack st;
    st.bits = 16;
    for (const auto &m : render_patterns(s)) {
        cv::Mat f;
        m.convertTo(f, CV_16U, 200.0);
        st.frames.push_back(f);
    }
    return st;
}

// Columns [x0, x1) of frames [f0, f1) show what column x + shift would see.
void corrupt(io::FrameStack &st, int f0, int f1, int x0, int x1, int shift) {
    for (int f = f0; f < f1; ++f) {
        const cv::Mat src = st.frames[static_cast<size_t>(f)].clone();
        for (int y = 0; y < H; ++y)
            for (int x = x0; x < x1; ++x)
                st.frames[static_cast<size_t>(f)].at<unsigned short>(y, x) =
                    src.at<unsigned short>(y, (x + shift + W) % W);
    }
}

double cycle_distance(double v) {
    return std::fabs(v - std::nearbyint(v));
}

// Checks the property for a corruption of level `bad` by `shift` over [x0, x1); returns the
// number of corrupted pixels rejected.
int check_consistent(const PatternSet &s, const io::FrameStack &st, int bad, int shift, int x0,
                     int x1, const char *what) {
    decode::DecodeParams p;
    p.edge_contrast_ratio = 0; // the synthetic corruption is not an optical edge
    const auto r = decode::decode(s, st, p, decode::Device::CpuRef);
    int rejected = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const bool inside = x >= x0 && x < x1;
            if (r.reason.at<unsigned char>(y, x) != decode::kValid) {
                if (!inside)
                    fail_msg("%s: untouched column %d rejected", what, x);
                ++rejected;
                continue;
            }
            const double c = r.proj_x.at<float>(y, x);
            if (!inside && std::fabs(c - x) > 0.05)
                fail_msg("%s: untouched column %d decoded to %.3f", what, x, c);
            for (size_t l = 0; l < s.levels.size(); ++l) {
                const double shown =
                    (x + (static_cast<int>(l) == bad && inside ? shift : 0)) / s.levels[l].period;
                if (cycle_distance(c / s.levels[l].period - shown) > 0.25)
                    fail_msg("%s: column %d accepted as %.3f, which level %zu contradicts", what, x,
                             c, l);
            }
        }
    return rejected;
}

void hierarchical_rejects_disagreeing_levels(void **) {
    const PatternSet s = make_psp(W, H, PspOptions{}, Compensation{});
    assert_int_equal(s.levels.size(), 3);
    for (int level = 0; level < 3; ++level) {
        int total = 0;
        for (int shift : {2, 5, 8, 13, 16, 24, 32, 40, 57, 65, 100}) {
            io::FrameStack st = frames_of(s);
            const auto &l = s.levels[static_cast<size_t>(level)];
            corrupt(st, l.first_frame, l.first_frame + l.steps, 100, 140, shift);
            char what[64];
            std::snprintf(what, sizeof what, "psp level %d shifted %d", level, shift);
            total += check_consistent(s, st, level, shift, 100, 140, what);
        }
        if (level < 2 && total == 0)
            fail_msg("corrupting psp level %d was never detected", level);
    }
}

void heterodyne_rejects_disagreeing_levels(void **) {
    const PatternSet s = make_heterodyne(W, H, HeterodyneOptions{}, Compensation{});
    int total = 0;
    for (int level = 0; level < 3; ++level)
        for (int shift : {3, 7, 11, 20, 33}) {
            io::FrameStack st = frames_of(s);
            const auto &l = s.levels[static_cast<size_t>(level)];
            corrupt(st, l.first_frame, l.first_frame + l.steps, 60, 120, shift);
            char what[64];
            std::snprintf(what, sizeof what, "heterodyne level %d shifted %d", level, shift);
            total += check_consistent(s, st, level, shift, 60, 120, what);
        }
    assert_true(total > 100);
}

void gray_psp_rejects_disagreeing_codes(void **) {
    const PatternSet s = make_gray_psp(W, H, GrayPspOptions{}, Compensation{});
    const auto &g = s.gray[0];
    int total = 0;
    for (int bit = 0; bit < g.bits; ++bit) {
        io::FrameStack st = frames_of(s);
        // Swap a bit with its inverse over a band: the code there names another order.
        for (int y = 0; y < H; ++y)
            for (int x = 80; x < 160; ++x) {
                auto &a =
                    st.frames[static_cast<size_t>(g.first_frame + 2 * bit)].at<unsigned short>(y,
                                                                                               x);
                auto &b =
                    st.frames[static_cast<size_t>(g.first_frame + 2 * bit + 1)].at<unsigned short>(
                        y, x);
                std::swap(a, b);
            }
        char what[64];
        std::snprintf(what, sizeof what, "gray-psp bit %d flipped", bit);
        const auto r = decode::decode(s, st, decode::DecodeParams{}, decode::Device::CpuRef);
        int rejected = 0;
        for (int x = 80; x < 160; ++x) {
            if (r.reason.at<unsigned char>(0, x) != decode::kValid) {
                ++rejected;
                continue;
            }
            // Accepted: the coordinate has the phase shown and lies within one code unit of the
            // code shown.
            const double c = r.proj_x.at<float>(0, x);
            const int m = x / g.unit;
            const int gray_m = m ^ (m >> 1), gray_shown = gray_m ^ (1 << (g.bits - 1 - bit));
            int bin = gray_shown;
            for (int sh = 1; sh < 32; sh <<= 1)
                bin ^= bin >> sh;
            if (cycle_distance((c - x) / s.levels[0].period) > 1e-3 ||
                std::abs(static_cast<int>(std::floor(c / g.unit)) - bin) > 1)
                fail_msg("%s: column %d accepted as %.3f (code shown %d)", what, x, c, bin);
        }
        // The complementary bit is checked against the phase away from the half-period edges.
        if (bit == g.bits - 1 && rejected < 30)
            fail_msg("%s: only %d of 80 columns rejected", what, rejected);
        total += rejected;
    }
    assert_true(total > 0);
}

void noise_does_not_break_correct_orders(void **) {
    // With noise of 1% of full scale, the default tolerance keeps every pixel and decodes it.
    const PatternSet s = make_psp(W, H, PspOptions{}, Compensation{});
    io::FrameStack st = frames_of(s);
    cv::RNG rng(7);
    for (auto &f : st.frames) {
        cv::Mat n(f.size(), CV_32F);
        rng.fill(n, cv::RNG::NORMAL, 0, 600);
        cv::Mat g;
        f.convertTo(g, CV_32F);
        g += n;
        g.convertTo(f, CV_16U);
    }
    decode::DecodeParams p;
    p.edge_contrast_ratio = 0;
    const auto r = decode::decode(s, st, p, decode::Device::CpuRef);
    int valid = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            if (r.reason.at<unsigned char>(y, x) == decode::kValid) {
                ++valid;
                if (std::fabs(r.proj_x.at<float>(y, x) - x) > 0.2)
                    fail_msg("column %d decoded to %.3f", x, r.proj_x.at<float>(y, x));
            }
    assert_true(valid >= W * H * 99 / 100);
}

// The depth filter: a lone point and an isolated pair of points 10 mm off a plane go; the plane,
// its edge, and a one-pixel-wide ridge that rises slowly stay; points with fewer than 6 valid
// neighbours are left to the support filter.
void depth_filter_rejects_lone_points_and_pairs(void **) {
    cv::Mat pts(20, 20, CV_32FC3), reason(20, 20, CV_8U, cv::Scalar(decode::kValid));
    for (int y = 0; y < 20; ++y)
        for (int x = 0; x < 20; ++x)
            pts.at<cv::Vec3f>(y, x) = cv::Vec3f(float(x), float(y), x < 15 ? 300.f : NAN);
    for (int y = 0; y < 20; ++y) // a ridge along x = 10, 0.05 mm per row above the plane
        pts.at<cv::Vec3f>(y, 10)[2] = 300.f + 0.05f * float(y);
    pts.at<cv::Vec3f>(3, 3)[2] = 310.f;   // lone
    pts.at<cv::Vec3f>(12, 14)[2] = 319.f; // a pair on the edge
    pts.at<cv::Vec3f>(13, 14)[2] = 319.2f;
    const cv::Mat limit(20, 20, CV_32F, cv::Scalar(1.0f)); // mm, every pixel
    decode::reject_depth_outliers(pts, reason, limit);
    assert_int_equal(reason.at<uchar>(3, 3), decode::kDepthOutlier);
    assert_int_equal(reason.at<uchar>(12, 14), decode::kDepthOutlier);
    assert_int_equal(reason.at<uchar>(13, 14), decode::kDepthOutlier);
    assert_true(std::isnan(pts.at<cv::Vec3f>(12, 14)[2]));
    int rejected = 0;
    for (int y = 0; y < 20; ++y)
        for (int x = 0; x < 15; ++x)
            rejected += reason.at<uchar>(y, x) == decode::kDepthOutlier;
    assert_int_equal(rejected, 3);
    cv::Mat few(3, 3, CV_32FC3, cv::Scalar(NAN, NAN, NAN)), r2(3, 3, CV_8U, cv::Scalar(0));
    few.at<cv::Vec3f>(0, 0) = cv::Vec3f(0, 0, 300);
    few.at<cv::Vec3f>(0, 1) = cv::Vec3f(1, 0, 300.5f);
    few.at<cv::Vec3f>(1, 1) = cv::Vec3f(1, 1, 305);
    // Fewer than 6 valid neighbours: no surface to compare with; the support filter
    // (reject_isolated) decides about such points.
    assert_int_equal(
        decode::reject_depth_outliers(few, r2, cv::Mat(3, 3, CV_32F, cv::Scalar(1.0f))), 0);
    assert_int_equal(r2.at<uchar>(0, 0), decode::kValid);
    assert_int_equal(r2.at<uchar>(0, 1), decode::kValid);
    assert_int_equal(r2.at<uchar>(1, 1), decode::kValid);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(hierarchical_rejects_disagreeing_levels),
        cmocka_unit_test(heterodyne_rejects_disagreeing_levels),
        cmocka_unit_test(gray_psp_rejects_disagreeing_codes),
        cmocka_unit_test(noise_does_not_break_correct_orders),
        cmocka_unit_test(depth_filter_rejects_lone_points_and_pairs),
    };
    return cmocka_run_group_tests_name("unwrap", tests, nullptr, nullptr);
}
