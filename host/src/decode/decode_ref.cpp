// C++ reference decoders: temporal phase shifting with hierarchical, heterodyne and
// Gray-code-assisted unwrapping, and the Gray code. Per-pixel arithmetic is in float, in the order
// the OpenCL kernels use, so the two agree to rounding.
#include "decode/decoder.hpp"

#include "core/error.hpp"
#include "decode/phase.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>

namespace fringe::decode {

using patterns::Axis;
using patterns::PatternSet;
using patterns::PhaseLevel;

namespace {
constexpr float kTwoPi = 6.28318530717958647692f;
const float kNaN = std::numeric_limits<float>::quiet_NaN();

// Row pointers of every frame for one image row.
struct RowSet {
    std::vector<const unsigned char *> p8;
    std::vector<const unsigned short *> p16;
    bool is16 = false;
    void load(const io::FrameStack &st, int y) {
        is16 = st.bits == 16;
        const size_t n = st.frames.size();
        p8.resize(n);
        p16.resize(n);
        for (size_t i = 0; i < n; ++i) {
            if (is16)
                p16[i] = st.frames[i].ptr<unsigned short>(y);
            else
                p8[i] = st.frames[i].ptr<unsigned char>(y);
        }
    }
    float at(int frame, int x) const {
        const size_t i = static_cast<size_t>(frame);
        return is16 ? static_cast<float>(p16[i][x]) : static_cast<float>(p8[i][x]);
    }
};

struct LevelEval {
    float phase, mod, bg;
    bool sat;
};

struct LevelCoeffs {
    const PhaseLevel *level;
    bool linear;
    LinearEstimator est;
};

LevelCoeffs coeffs_for(const PhaseLevel &l) {
    LevelCoeffs c{&l, algorithm_is_linear(l.algorithm), {}};
    if (c.linear)
        c.est = linear_estimator(l.algorithm, l.steps);
    return c;
}

// `with_phase` false: the phase is left at 0 (linear levels; the ratio survey needs only B).
LevelEval eval_level(const LevelCoeffs &c, const RowSet &rs, int x, float full,
                     bool with_phase = true) {
    LevelEval e{0, 0, 0, false};
    const int n = c.level->steps, f0 = c.level->first_frame;
    if (c.linear) {
        float s = 0, co = 0, a = 0;
        for (int k = 0; k < n; ++k) {
            const float v = rs.at(f0 + k, x);
            e.sat |= v >= full;
            s += c.est.s[static_cast<size_t>(k)] * v;
            co += c.est.c[static_cast<size_t>(k)] * v;
            a += c.est.a[static_cast<size_t>(k)] * v;
        }
        if (with_phase) {
            float ph = std::atan2(s, co);
            if (ph < 0)
                ph += kTwoPi;
            if (ph >= kTwoPi)
                ph = 0;
            e.phase = ph;
        }
        e.mod = std::sqrt(s * s + co * co);
        e.bg = a;
    } else {
        double v[64];
        for (int k = 0; k < n; ++k) {
            v[k] = rs.at(f0 + k, x);
            e.sat |= v[k] >= full;
        }
        const PhaseSample ps = estimate_phase(c.level->algorithm, v, n, full);
        e.phase = static_cast<float>(ps.phase);
        e.mod = static_cast<float>(ps.modulation);
        e.bg = static_cast<float>(ps.background);
    }
    return e;
}

std::vector<LevelCoeffs> axis_levels(const PatternSet &set, Axis axis) {
    std::vector<LevelCoeffs> out;
    for (const auto &l : set.levels)
        if (l.axis == axis)
            out.push_back(coeffs_for(l));
    return out;
}

int extent_of(const PatternSet &s, Axis a) {
    return a == Axis::X ? s.width : s.height;
}

void alloc(cv::Size sz, cv::Mat &coord, cv::Mat &mod, cv::Mat &phase, cv::Mat &mean,
           cv::Mat &reason) {
    coord.create(sz, CV_32F);
    mod.create(sz, CV_32F);
    phase.create(sz, CV_32F);
    mean.create(sz, CV_32F);
    reason.create(sz, CV_8U);
}

// Signal checks shared by the phase methods, on the finest level (decode_shared.h).
std::uint8_t signal_reason(bool sat, float a, float b, float full, const DecodeParams &p) {
    return static_cast<std::uint8_t>(dc_signal_reason(
        sat, a, b, full, static_cast<float>(p.shadow_level), static_cast<float>(p.min_modulation)));
}
} // namespace

const char *reason_name(std::uint8_t r) {
    static const char *names[] = {"valid",
                                  "shadow",
                                  "low_modulation",
                                  "saturated",
                                  "unwrap_inconsistent",
                                  "code_ambiguous",
                                  "outside_projector",
                                  "no_anchor",
                                  "triangulation",
                                  "depth_outlier",
                                  "mixed_pixel",
                                  "ray_gap",
                                  "isolated"};
    return r < kReasonCount ? names[r] : "unknown";
}

void wrapped_phase_reference(const PhaseLevel &level, const io::FrameStack &frames, cv::Mat &phase,
                             cv::Mat &modulation, cv::Mat &background, cv::Mat &saturated) {
    const cv::Size sz = frames.size();
    phase.create(sz, CV_32F);
    modulation.create(sz, CV_32F);
    background.create(sz, CV_32F);
    saturated.create(sz, CV_8U);
    const LevelCoeffs c = coeffs_for(level);
    const float full = static_cast<float>(frames.full_scale());
    RowSet rs;
    for (int y = 0; y < sz.height; ++y) {
        rs.load(frames, y);
        for (int x = 0; x < sz.width; ++x) {
            const LevelEval e = eval_level(c, rs, x, full);
            phase.at<float>(y, x) = e.phase;
            modulation.at<float>(y, x) = e.mod;
            background.at<float>(y, x) = e.bg;
            saturated.at<unsigned char>(y, x) = e.sat ? 1 : 0;
        }
    }
}

std::vector<float> typical_level_ratios(const PatternSet &set, Axis axis,
                                        const io::FrameStack &frames, const DecodeParams &p) {
    const auto lv = axis_levels(set, axis);
    std::vector<float> out(lv.size(), 0.0f);
    if (lv.size() < 2)
        return out;
    const cv::Size sz = frames.size();
    const float full = static_cast<float>(frames.full_scale());
    std::vector<std::vector<float>> ratios(lv.size());
    RowSet rs;
    std::vector<LevelEval> e;
    const int step = std::max(1, std::min(sz.width, sz.height) / 64);
    for (int y = step / 2; y < sz.height; y += step) {
        rs.load(frames, y);
        for (int x = step / 2; x < sz.width; x += step) {
            e.clear();
            bool ok = true;
            for (const auto &c : lv) {
                e.push_back(eval_level(c, rs, x, full, false));
                ok &=
                    !e.back().sat && e.back().mod > 4 * static_cast<float>(p.min_modulation) * full;
            }
            if (!ok)
                continue;
            for (size_t i = 1; i < lv.size(); ++i)
                ratios[i].push_back(e[i].mod / e[i - 1].mod);
        }
    }
    for (size_t i = 1; i < lv.size(); ++i) {
        auto &r = ratios[i];
        float med = 1.0f;
        if (r.size() >= 16) {
            std::nth_element(r.begin(), r.begin() + static_cast<long>(r.size() / 2), r.end());
            med = r[r.size() / 2];
        }
        out[i] = std::max(static_cast<float>(p.ratio_floor), std::min(med, 1.0f));
    }
    return out;
}

void psp_reference(const PatternSet &set, Axis axis, const io::FrameStack &frames,
                   const DecodeParams &p, const std::vector<float> &ratio_min, cv::Mat &coord,
                   cv::Mat &modulation, cv::Mat &phase, cv::Mat &mean, cv::Mat &reason) {
    const auto lv = axis_levels(set, axis);
    if (lv.empty())
        throw Error("psp: no levels for axis " + std::string(patterns::axis_name(axis)));
    const cv::Size sz = frames.size();
    alloc(sz, coord, modulation, phase, mean, reason);
    const float full = static_cast<float>(frames.full_scale());
    const float extent = static_cast<float>(extent_of(set, axis));
    const float p0 = static_cast<float>(lv[0].level->period);
    const float top_wrap = extent + 0.5f * (p0 - extent); // coarse coordinates above wrap down
    const float tol = static_cast<float>(p.unwrap_tolerance);
    RowSet rs;
    for (int y = 0; y < sz.height; ++y) {
        rs.load(frames, y);
        for (int x = 0; x < sz.width; ++x) {
            bool sat = false, inconsistent = false;
            float coarse = 0, prev_mod = 0;
            LevelEval e{};
            for (size_t i = 0; i < lv.size(); ++i) {
                e = eval_level(lv[i], rs, x, full);
                sat |= e.sat;
                const float per = static_cast<float>(lv[i].level->period);
                const float frac = e.phase / kTwoPi;
                if (i == 0) {
                    coarse = frac * per;
                    if (coarse >= top_wrap)
                        coarse -= per;
                } else {
                    int bad = 0;
                    coarse =
                        dc_unwrap_step(coarse, per, frac, tol, e.mod, ratio_min[i], prev_mod, &bad);
                    inconsistent |= bad != 0;
                }
                prev_mod = e.mod;
            }
            std::uint8_t r = signal_reason(sat, e.bg, e.mod, full, p);
            if (r == kValid && inconsistent)
                r = kUnwrapInconsistent;
            if (r == kValid && (coarse < -0.5f || coarse > extent - 0.5f))
                r = kOutsideProjector;
            coord.at<float>(y, x) = r == kValid ? coarse : kNaN;
            modulation.at<float>(y, x) = e.mod;
            phase.at<float>(y, x) = e.phase;
            mean.at<float>(y, x) = e.bg;
            reason.at<unsigned char>(y, x) = r;
        }
    }
}

void heterodyne_reference(const PatternSet &set, Axis axis, const io::FrameStack &frames,
                          const DecodeParams &p, cv::Mat &coord, cv::Mat &modulation,
                          cv::Mat &phase, cv::Mat &mean, cv::Mat &reason) {
    const auto lv = axis_levels(set, axis);
    if (lv.size() != 3)
        throw Error("heterodyne: three levels per axis expected");
    const cv::Size sz = frames.size();
    alloc(sz, coord, modulation, phase, mean, reason);
    const float full = static_cast<float>(frames.full_scale());
    const float extent = static_cast<float>(extent_of(set, axis));
    const float per[3] = {static_cast<float>(lv[0].level->period),
                          static_cast<float>(lv[1].level->period),
                          static_cast<float>(lv[2].level->period)};
    const float l01 = per[0] * per[1] / (per[1] - per[0]);
    const float l02 = per[0] * per[2] / (per[2] - per[0]);
    const float wrap01 = extent + 0.5f * (l01 - extent);
    const float tol = static_cast<float>(p.unwrap_tolerance);
    RowSet rs;
    for (int y = 0; y < sz.height; ++y) {
        rs.load(frames, y);
        for (int x = 0; x < sz.width; ++x) {
            LevelEval e[3];
            bool sat = false;
            float minmod = 0, sumbg = 0;
            for (int i = 0; i < 3; ++i) {
                e[i] = eval_level(lv[static_cast<size_t>(i)], rs, x, full);
                sat |= e[i].sat;
                minmod = i == 0 ? e[i].mod : std::fmin(minmod, e[i].mod);
                sumbg += e[i].bg;
            }
            const float f0 = e[0].phase / kTwoPi, f1 = e[1].phase / kTwoPi,
                        f2 = e[2].phase / kTwoPi;
            float b01 = f0 - f1;
            b01 -= std::floor(b01);
            float b02 = f0 - f2;
            b02 -= std::floor(b02);
            float x01 = b01 * l01;
            if (x01 >= wrap01)
                x01 -= l01;
            bool inconsistent = false;
            const float t02 = x01 / l02 - b02;
            const float k02 = std::nearbyint(t02);
            // The beats carry the noise of two phases: their tolerance is scaled accordingly.
            if (std::fabs(t02 - k02) > 2 * tol)
                inconsistent = true;
            const float x02 = (k02 + b02) * l02;
            float xs[3], sum = 0;
            const float fr[3] = {f0, f1, f2};
            for (int i = 0; i < 3; ++i) {
                const float t = x02 / per[i] - fr[i];
                const float k = std::nearbyint(t);
                if (std::fabs(t - k) > tol)
                    inconsistent = true;
                xs[i] = (k + fr[i]) * per[i];
                sum += xs[i];
            }
            const float xm = sum / 3.0f;
            for (int i = 0; i < 3; ++i)
                if (std::fabs(xs[i] - xm) > tol * per[0])
                    inconsistent = true;
            const float bg = sumbg / 3.0f;
            std::uint8_t r = signal_reason(sat, bg, minmod, full, p);
            if (r == kValid && inconsistent)
                r = kUnwrapInconsistent;
            if (r == kValid && (xm < -0.5f || xm > extent - 0.5f))
                r = kOutsideProjector;
            coord.at<float>(y, x) = r == kValid ? xm : kNaN;
            modulation.at<float>(y, x) = minmod;
            phase.at<float>(y, x) = e[0].phase;
            mean.at<float>(y, x) = bg;
            reason.at<unsigned char>(y, x) = r;
        }
    }
}

namespace {
// The phase level that gives a gray-psp block its signal checks and, without inverse patterns,
// its bit threshold (the level's mean A); null for the gray method.
const PhaseLevel *threshold_level(const PatternSet &set, const patterns::GrayBlock &g) {
    if (set.method != patterns::Method::GrayPsp)
        return nullptr;
    for (const auto &l : set.levels)
        if (l.axis == g.axis)
            return &l;
    return nullptr;
}

// Noise model of one sample I (DN): variance read^2 + I full / full_well (read noise and shot
// noise of the signal level; see README.md, "Gray code").
struct GrayNoise {
    float read2 = 0, shot = 0;
    float var(float i) const { return read2 + std::fmax(i, 0.0f) * shot; }
};
GrayNoise gray_noise(const DecodeParams &p, float full) {
    GrayNoise n;
    const float r = static_cast<float>(p.gray_read_noise) * full;
    n.read2 = r * r;
    n.shot = p.gray_full_well > 0 ? full / static_cast<float>(p.gray_full_well) : 0.0f;
    return n;
}

// Signal of Gray bit b (most significant first) at pixel x: d > 0 reads 1; var is its noise
// variance. With inverse patterns d = I - I_inv; without, d = 2 (I - T) for the threshold T
// (variance thr_var), on the same scale.
struct GraySignal {
    float d, var;
};
GraySignal gray_signal(const patterns::GrayBlock &g, const RowSet &rs, int x, int b, float thr,
                       float thr_var, const GrayNoise &nz) {
    if (g.inverse) {
        const float i1 = rs.at(g.first_frame + 2 * b, x), i2 = rs.at(g.first_frame + 2 * b + 1, x);
        return {i1 - i2, nz.var(i1) + nz.var(i2)};
    }
    const float i1 = rs.at(g.first_frame + b, x);
    return {2.0f * (i1 - thr), 4.0f * (nz.var(i1) + thr_var)};
}
} // namespace

int gray_to_index(int gray) {
    return dc_gray_to_index(gray);
}

bool code_is_ambiguous(int gray, int undecidable, int max_undecidable) {
    return dc_code_is_ambiguous(gray, undecidable, max_undecidable) != 0;
}

void gray_reference(const PatternSet &set, const patterns::GrayBlock &g,
                    const io::FrameStack &frames, const DecodeParams &p, cv::Mat &code,
                    cv::Mat &reason) {
    const cv::Size sz = frames.size();
    code.create(sz, CV_32S);
    reason.create(sz, CV_8U);
    const float full = static_cast<float>(frames.full_scale());
    const int extent = extent_of(set, g.axis);
    const bool has_wb = set.white_frame >= 0 && set.black_frame >= 0;
    const PhaseLevel *level = threshold_level(set, g);
    if (!has_wb && !level)
        throw Error("gray: no white and black frames and no phase level to threshold against");
    const LevelCoeffs lc = level ? coeffs_for(*level) : LevelCoeffs{nullptr, false, {}};
    const GrayNoise nz = gray_noise(p, full);
    const float z2 = static_cast<float>(p.gray_significance * p.gray_significance);
    const float inv_steps = level ? 1.0f / static_cast<float>(level->steps) : 0.0f;
    // gray-psp takes its precision from the phase and needs its code right to within one: two
    // undecidable bits (readings up to three codes apart) reject there.
    const int max_undecidable = set.method == patterns::Method::GrayPsp ? 1 : 2;
    RowSet rs;
    for (int y = 0; y < sz.height; ++y) {
        rs.load(frames, y);
        for (int x = 0; x < sz.width; ++x) {
            std::uint8_t r = kValid;
            float thr = 0, thr_var = 0;
            if (has_wb) {
                const float white = rs.at(set.white_frame, x), black = rs.at(set.black_frame, x);
                thr = 0.5f * (white + black);
                thr_var = 0.25f * (nz.var(white) + nz.var(black));
                if (white >= full)
                    r = kSaturated;
                else if (white < static_cast<float>(p.shadow_level) * full)
                    r = kShadow;
                else if (white - black < static_cast<float>(p.min_modulation) * full)
                    r = kLowModulation;
            }
            if (level && (!g.inverse || !has_wb)) {
                const LevelEval e = eval_level(lc, rs, x, full, false);
                thr = e.bg;
                thr_var = nz.var(e.bg) * inv_steps;
            }
            int bits = 0, undecidable = 0;
            for (int b = 0; b < g.bits; ++b) {
                const GraySignal sg = gray_signal(g, rs, x, b, thr, thr_var, nz);
                bits = (bits << 1) | (sg.d > 0 ? 1 : 0);
                undecidable = (undecidable << 1) | (sg.d * sg.d < z2 * sg.var ? 1 : 0);
            }
            const int m = gray_to_index(bits);
            if (r == kValid && code_is_ambiguous(bits, undecidable, max_undecidable))
                r = kCodeAmbiguous;
            if (r == kValid && m * g.unit >= extent)
                r = kOutsideProjector;
            code.at<int>(y, x) = r == kValid ? m : -1;
            reason.at<unsigned char>(y, x) = r;
        }
    }
}

namespace {
// One stripe edge crossed between two neighbouring pixels of a line: camera position along the
// line and the projector coordinate of the edge.
struct StripeEdge {
    float at;   // position along the line (pixel index + crossing fraction)
    float proj; // projector coordinate of the edge: k unit - 0.5
};
// Largest code difference between neighbouring pixels whose edges are located (stripes narrower
// than a camera pixel still have their crossings between the two pixels).
constexpr int kMaxEdgesBetween = 4;
} // namespace

void gray_subpixel_edges(const PatternSet &set, const patterns::GrayBlock &g,
                         const io::FrameStack &frames, const DecodeParams &p, const cv::Mat &code,
                         cv::Mat &coord) {
    const cv::Size sz = code.size();
    const bool has_wb = set.white_frame >= 0 && set.black_frame >= 0;
    if (!has_wb || sz.width < 2 || sz.height < 2)
        return;
    // The coded direction in the camera image: the one along which the code changes more often.
    long along_x = 0, along_y = 0;
    for (int y = 0; y + 1 < sz.height; ++y) {
        const int *c0 = code.ptr<int>(y), *c1 = code.ptr<int>(y + 1);
        for (int x = 0; x + 1 < sz.width; ++x) {
            along_x += c0[x] >= 0 && c0[x + 1] >= 0 && c0[x] != c0[x + 1];
            along_y += c0[x] >= 0 && c1[x] >= 0 && c0[x] != c1[x];
        }
    }
    const bool rows = along_x >= along_y;
    const int lines = rows ? sz.height : sz.width, len = rows ? sz.width : sz.height;
    const float full = static_cast<float>(frames.full_scale());
    const GrayNoise nz = gray_noise(p, full);
    const float z2 = static_cast<float>(p.gray_significance * p.gray_significance);
    const float unit = static_cast<float>(g.unit);
    const bool is16 = frames.bits == 16;
    auto at = [&](int f, cv::Point q) {
        const cv::Mat &m = frames.frames[static_cast<size_t>(f)];
        return is16 ? static_cast<float>(m.at<unsigned short>(q))
                    : static_cast<float>(m.at<unsigned char>(q));
    };
    // Signal d of Gray bit b (most significant first) at pixel q, and its noise variance.
    auto signal = [&](int b, cv::Point q, float &d, float &var) {
        if (g.inverse) {
            const float i1 = at(g.first_frame + 2 * b, q), i2 = at(g.first_frame + 2 * b + 1, q);
            d = i1 - i2;
            var = nz.var(i1) + nz.var(i2);
        } else {
            const float w = at(set.white_frame, q), k = at(set.black_frame, q);
            const float i1 = at(g.first_frame + b, q);
            d = 2.0f * (i1 - 0.5f * (w + k));
            var = 4.0f * (nz.var(i1) + 0.25f * (nz.var(w) + nz.var(k)));
        }
    };
    std::vector<StripeEdge> edges;
    for (int l = 0; l < lines; ++l) {
        auto pt = [&](int j) { return rows ? cv::Point(j, l) : cv::Point(l, j); };
        auto code_at = [&](int j) { return code.at<int>(pt(j)); };
        auto coord_at = [&](int j) -> float & { return coord.at<float>(pt(j)); };
        // 1. The edges of the line: between neighbouring pixels a few codes apart, each code
        //    edge k between them (k unit - 0.5 in projector pixels) where the bit that flips
        //    there changes sign significantly; the crossing d = 0 interpolated linearly.
        edges.clear();
        for (int j = 0; j + 1 < len; ++j) {
            const int m1 = code_at(j), m2 = code_at(j + 1);
            if (m1 < 0 || m2 < 0 || m1 == m2 || std::abs(m1 - m2) > kMaxEdgesBetween)
                continue;
            for (int k = std::min(m1, m2) + 1; k <= std::max(m1, m2); ++k) {
                const int flip = (k ^ (k >> 1)) ^ ((k - 1) ^ ((k - 1) >> 1));
                int pos = 0;
                while ((1 << pos) != flip)
                    ++pos;
                const int b = g.bits - 1 - pos;
                float d1, v1, d2, v2;
                signal(b, pt(j), d1, v1);
                signal(b, pt(j + 1), d2, v2);
                const float dd = d1 - d2;
                if ((d1 > 0) == (d2 > 0) || dd * dd < z2 * (v1 + v2))
                    continue;
                edges.push_back(
                    {static_cast<float>(j) + d1 / dd, static_cast<float>(k) * unit - 0.5f});
            }
        }
        std::sort(edges.begin(), edges.end(),
                  [](const StripeEdge &a, const StripeEdge &b) { return a.at < b.at; });
        // 2. Between two consecutive edges of one stripe, with every pixel between them showing
        //    that stripe's code, the projector coordinate runs linearly from edge to edge.
        for (size_t e = 1; e < edges.size(); ++e) {
            const StripeEdge &a = edges[e - 1], &c = edges[e];
            if (std::fabs(std::fabs(c.proj - a.proj) - unit) > 0.25f * unit || !(c.at > a.at))
                continue;
            const int stripe =
                static_cast<int>(std::lround((std::fmin(a.proj, c.proj) + 0.5f) / unit));
            const int j0 = static_cast<int>(std::floor(a.at)) + 1;
            const int j1 = std::min(static_cast<int>(std::ceil(c.at)) - 1, len - 1);
            bool same = true;
            for (int j = j0; j <= j1 && same; ++j)
                same = code_at(j) == stripe;
            if (!same)
                continue;
            const float slope = (c.proj - a.proj) / (c.at - a.at);
            for (int j = j0; j <= j1; ++j)
                coord_at(j) = a.proj + (static_cast<float>(j) - a.at) * slope;
        }
    }
}

void gray_psp_reference(const PatternSet &set, Axis axis, const io::FrameStack &frames,
                        const DecodeParams &p, cv::Mat &coord, cv::Mat &modulation, cv::Mat &phase,
                        cv::Mat &mean, cv::Mat &reason) {
    const patterns::GrayBlock *g = nullptr;
    for (const auto &b : set.gray)
        if (b.axis == axis)
            g = &b;
    const auto lv = axis_levels(set, axis);
    if (!g || lv.size() != 1)
        throw Error("gray-psp: one gray block and one level per axis expected");
    cv::Mat code, greason, sat;
    gray_reference(set, *g, frames, p, code, greason);
    wrapped_phase_reference(*lv[0].level, frames, phase, modulation, mean, sat);
    const cv::Size sz = frames.size();
    coord.create(sz, CV_32F);
    reason.create(sz, CV_8U);
    const float full = static_cast<float>(frames.full_scale());
    const float per = static_cast<float>(lv[0].level->period);
    const float extent = static_cast<float>(extent_of(set, axis));
    for (int y = 0; y < sz.height; ++y)
        for (int x = 0; x < sz.width; ++x) {
            const float ph = phase.at<float>(y, x);
            std::uint8_t r = signal_reason(sat.at<unsigned char>(y, x) != 0, mean.at<float>(y, x),
                                           modulation.at<float>(y, x), full, p);
            if (r == kValid || r == kLowModulation)
                r = greason.at<unsigned char>(y, x) != kValid ? greason.at<unsigned char>(y, x) : r;
            const int m = code.at<int>(y, x);
            float c = kNaN;
            if (r == kValid) {
                int unwrap = 0;
                const int k = dc_gray_psp_order(m, ph, &unwrap);
                if (unwrap)
                    r = kUnwrapInconsistent;
                c = (static_cast<float>(k) + ph / kTwoPi) * per;
                if (r == kValid && (c < -0.5f || c > extent - 0.5f))
                    r = kOutsideProjector;
            }
            coord.at<float>(y, x) = r == kValid ? c : kNaN;
            reason.at<unsigned char>(y, x) = r;
        }
}

double coordinate_unit(const PatternSet &set, const DecodeParams &p) {
    if (set.method == patterns::Method::Gray) {
        int unit = 1;
        for (const auto &g : set.gray)
            unit = std::max(unit, g.unit);
        return unit;
    }
    double finest = set.method == patterns::Method::Ftp ? set.carrier_period : 0.0;
    for (const auto &l : set.levels)
        finest = finest > 0 ? std::min(finest, l.period) : l.period;
    if (!(finest > 0))
        throw Error("coordinate_unit: the pattern set has no phase level");
    return p.phase_unit * finest;
}

double coordinate_noise(const cv::Mat &proj_x, const cv::Mat &proj_y, const cv::Mat &valid) {
    std::vector<float> d2;
    auto gather = [&](const cv::Mat &c, bool rows) {
        if (c.empty())
            return;
        CV_Assert(c.type() == CV_32F && (valid.empty() || valid.size() == c.size()));
        const int dx = rows ? 1 : 0, dy = rows ? 0 : 1;
        for (int y = dy; y + dy < c.rows; ++y)
            for (int x = dx; x + dx < c.cols; ++x) {
                if (!valid.empty() && !valid.at<unsigned char>(y, x))
                    continue;
                const float a = c.at<float>(y - dy, x - dx), b = c.at<float>(y, x),
                            e = c.at<float>(y + dy, x + dx);
                if (std::isfinite(a) && std::isfinite(b) && std::isfinite(e))
                    d2.push_back(std::fabs(a - 2 * b + e));
            }
    };
    gather(proj_x, true);
    gather(proj_y, false);
    if (d2.size() < 100)
        return kNaN;
    const auto mid = d2.begin() + static_cast<std::ptrdiff_t>(d2.size() / 2);
    std::nth_element(d2.begin(), mid, d2.end());
    return 1.4826 * static_cast<double>(*mid) / std::sqrt(6.0);
}

namespace {
// Gaussian elimination with partial pivoting of the n x n system in m (right-hand side in column
// 6); false when it is singular (relative pivot below 1e-12).
bool solve_small(double (&m)[6][7], int n, double *x) {
    double scale = 0;
    for (int r = 0; r < n; ++r)
        scale = std::fmax(scale, std::fabs(m[r][r]));
    if (!(scale > 0))
        return false;
    for (int col = 0; col < n; ++col) {
        int piv = col;
        for (int r = col + 1; r < n; ++r)
            if (std::fabs(m[r][col]) > std::fabs(m[piv][col]))
                piv = r;
        if (std::fabs(m[piv][col]) < 1e-12 * scale)
            return false;
        if (piv != col)
            for (int cc = 0; cc < 7; ++cc)
                std::swap(m[piv][cc], m[col][cc]);
        for (int r = col + 1; r < n; ++r) {
            const double f = m[r][col] / m[col][col];
            for (int cc = col; cc < n; ++cc)
                m[r][cc] -= f * m[col][cc];
            m[r][6] -= f * m[col][6];
        }
    }
    for (int r = n - 1; r >= 0; --r) {
        double acc = m[r][6];
        for (int cc = r + 1; cc < n; ++cc)
            acc -= m[r][cc] * x[cc];
        x[r] = acc / m[r][r];
    }
    return true;
}
} // namespace

size_t reject_depth_outliers(cv::Mat &points, cv::Mat &reason, const cv::Mat &limit_mm, int radius,
                             double support) {
    CV_Assert(points.type() == CV_32FC3 && limit_mm.type() == CV_32F &&
              limit_mm.size() == points.size() && reason.size() == points.size() && radius >= 1);
    const cv::Mat src = points.clone();
    const int side = 2 * radius + 1;
    std::vector<float> nx, ny, nz, nl, sorted;
    nx.reserve(static_cast<size_t>(side * side));
    ny.reserve(nx.capacity());
    nz.reserve(nx.capacity());
    size_t rejected = 0;
    for (int y = 0; y < src.rows; ++y)
        for (int x = 0; x < src.cols; ++x) {
            const float z0 = src.at<cv::Vec3f>(y, x)[2];
            if (!std::isfinite(z0))
                continue;
            nx.clear();
            ny.clear();
            nz.clear();
            nl.clear();
            for (int dy = -radius; dy <= radius; ++dy) {
                const int yy = y + dy;
                if (yy < 0 || yy >= src.rows)
                    continue;
                const cv::Vec3f *row = src.ptr<cv::Vec3f>(yy);
                for (int dx = -radius; dx <= radius; ++dx) {
                    const int xx = x + dx;
                    if ((!dx && !dy) || xx < 0 || xx >= src.cols || !std::isfinite(row[xx][2]))
                        continue;
                    nx.push_back(static_cast<float>(dx));
                    ny.push_back(static_cast<float>(dy));
                    nz.push_back(row[xx][2]);
                    nl.push_back(limit_mm.at<float>(yy, xx));
                }
            }
            if (nz.size() < 6)
                continue;
            // The limit where the surface is: a wrong point's own limit follows its wrong depth
            // (the depth of a unit grows with the distance), so the neighbours' median caps it.
            const float own = limit_mm.at<float>(y, x);
            float lim = own;
            if (!nl.empty()) { // the neighbours' median
                const auto lmid = nl.begin() + static_cast<std::ptrdiff_t>(nl.size() / 2);
                std::nth_element(nl.begin(), lmid, nl.end());
                lim = std::isfinite(own) ? std::fmin(own, *lmid) : *lmid;
            }
            // A robust start: the slopes are the medians of the differences between horizontal
            // (vertical) neighbours in the window, the offset the median of what is left (wrong
            // points, less than half, do not move a median). A point on that plane with half the
            // window on it stays; for the others least squares on the neighbours within the limit:
            // a plane, then twice a quadric.
            auto median = [&](std::vector<float> &v) {
                const auto m = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
                std::nth_element(v.begin(), m, v.end());
                return static_cast<double>(*m);
            };
            auto at = [&](int dx, int dy) {
                const int xx = x + dx, yy = y + dy;
                if ((!dx && !dy) || xx < 0 || yy < 0 || xx >= src.cols || yy >= src.rows)
                    return kNaN;
                return src.at<cv::Vec3f>(yy, xx)[2];
            };
            double a, b = 0, c = 0;
            for (int axis = 0; axis < 2; ++axis) {
                sorted.clear();
                for (int v = -radius; v <= radius; ++v)
                    for (int u = -radius; u < radius; ++u) {
                        const float z1 = axis ? at(v, u) : at(u, v);
                        const float z2 = axis ? at(v, u + 1) : at(u + 1, v);
                        if (std::isfinite(z1) && std::isfinite(z2))
                            sorted.push_back(z2 - z1);
                    }
                if (!sorted.empty())
                    (axis ? c : b) = median(sorted);
            }
            sorted.clear();
            for (size_t k = 0; k < nz.size(); ++k)
                sorted.push_back(static_cast<float>(nz[k] - b * nx[k] - c * ny[k]));
            a = median(sorted);
            // (A sphere's limb is not a plane over 7x7 pixels: the quadric follows it.)
            double q[6] = {a, b, c, 0, 0, 0};
            auto model = [&](double u, double v) {
                return q[0] + q[1] * u + q[2] * v + q[3] * u * u + q[4] * u * v + q[5] * v * v;
            };
            auto accepted = [&]() {
                size_t on = 0;
                for (size_t n = 0; n < nz.size(); ++n)
                    on += std::fabs(nz[n] - model(nx[n], ny[n])) <= lim;
                return std::fabs(z0 - q[0]) <= lim &&
                       static_cast<double>(on) >= support * static_cast<double>(nz.size());
            };
            // Most points lie on the robust plane already: the fits are for the others.
            if (accepted())
                continue;
            for (int pass = 0; pass < 3; ++pass) {
                const int np = pass == 0 ? 3 : 6;
                double m[6][7] = {}; // normal equations, right-hand side in column 6
                int used = 0;
                for (size_t n = 0; n < nz.size(); ++n) {
                    const double u = nx[n], v = ny[n], w = nz[n];
                    if (!(std::fabs(w - model(u, v)) <= lim))
                        continue;
                    const double f[6] = {1, u, v, u * u, u * v, v * v};
                    for (int r = 0; r < np; ++r) {
                        m[r][6] += f[r] * w;
                        for (int cc = r; cc < np; ++cc)
                            m[r][cc] += f[r] * f[cc];
                    }
                    ++used;
                }
                if (used < 2 * np)
                    break; // too few to fit: keep the last model
                for (int r = 0; r < np; ++r)
                    for (int cc = 0; cc < r; ++cc)
                        m[r][cc] = m[cc][r];
                double sol[6];
                if (!solve_small(m, np, sol))
                    break; // degenerate neighbours (a line): keep the last model
                for (int r = 0; r < 6; ++r)
                    q[r] = r < np ? sol[r] : 0.0;
            }
            if (!accepted()) {
                points.at<cv::Vec3f>(y, x) = cv::Vec3f(kNaN, kNaN, kNaN);
                reason.at<unsigned char>(y, x) = kDepthOutlier;
                ++rejected;
            }
        }
    return rejected;
}

void reject_depth_jumps(cv::Mat &points, cv::Mat &reason, const cv::Mat &limit_mm) {
    CV_Assert(points.type() == CV_32FC3 && limit_mm.type() == CV_32F &&
              limit_mm.size() == points.size() && reason.size() == points.size());
    const cv::Mat src = points.clone();
    for (int y = 0; y < src.rows; ++y)
        for (int x = 0; x < src.cols; ++x) {
            const cv::Vec3f c = src.at<cv::Vec3f>(y, x);
            if (!std::isfinite(c[2]))
                continue;
            const float lim = limit_mm.at<float>(y, x);
            int neighbours = 0, close = 0;
            for (int dy = -1; dy <= 1; ++dy)
                for (int dx = -1; dx <= 1; ++dx) {
                    const int yy = y + dy, xx = x + dx;
                    if ((!dx && !dy) || yy < 0 || xx < 0 || yy >= src.rows || xx >= src.cols)
                        continue;
                    const cv::Vec3f n = src.at<cv::Vec3f>(yy, xx);
                    if (!std::isfinite(n[2]))
                        continue;
                    ++neighbours;
                    close += std::fabs(n[2] - c[2]) <= lim;
                }
            // One of an isolated pair (two mixed pixels side by side at a depth edge agree with
            // each other and with nothing else): with three or more valid neighbours, a point
            // needs two within the limit. Lone points are reject_isolated()'s.
            if (neighbours > 0 && close < (neighbours >= 3 ? 2 : 1)) {
                points.at<cv::Vec3f>(y, x) = cv::Vec3f(kNaN, kNaN, kNaN);
                reason.at<unsigned char>(y, x) = kDepthOutlier;
            }
        }
}

size_t reject_mixed_depth_edges(cv::Mat &points, const cv::Mat &modulation, cv::Mat &reason,
                                const cv::Mat &limit_mm, float ratio) {
    CV_Assert(points.type() == CV_32FC3 && limit_mm.type() == CV_32F &&
              modulation.type() == CV_32F && limit_mm.size() == points.size() &&
              modulation.size() == points.size() && reason.size() == points.size());
    if (!(ratio > 0))
        return 0;
    const cv::Mat src = points.clone();
    size_t rejected = 0;
    for (int y = 0; y < src.rows; ++y)
        for (int x = 0; x < src.cols; ++x) {
            const float z = src.at<cv::Vec3f>(y, x)[2];
            if (!std::isfinite(z))
                continue;
            const float b = modulation.at<float>(y, x), lim = limit_mm.at<float>(y, x);
            bool edge = false;
            float peak = b;
            for (int dy = -1; dy <= 1; ++dy)
                for (int dx = -1; dx <= 1; ++dx) {
                    const int yy = y + dy, xx = x + dx;
                    if ((!dx && !dy) || yy < 0 || xx < 0 || yy >= src.rows || xx >= src.cols)
                        continue;
                    const float zn = src.at<cv::Vec3f>(yy, xx)[2];
                    edge = edge || (std::isfinite(zn) && std::fabs(zn - z) > lim);
                    peak = std::fmax(peak, modulation.at<float>(yy, xx));
                }
            if (edge && b < ratio * peak) {
                points.at<cv::Vec3f>(y, x) = cv::Vec3f(kNaN, kNaN, kNaN);
                reason.at<unsigned char>(y, x) = kMixedPixel;
                ++rejected;
            }
        }
    return rejected;
}

size_t reject_isolated(cv::Mat &points, cv::Mat &reason, const cv::Mat &limit_mm, int speckle_size,
                       int radius) {
    CV_Assert(points.type() == CV_32FC3 && limit_mm.type() == CV_32F &&
              limit_mm.size() == points.size() && reason.size() == points.size());
    const int w = points.cols, h = points.rows;
    const size_t n = static_cast<size_t>(w) * static_cast<size_t>(h);
    auto z = [&](size_t i) {
        return points.at<cv::Vec3f>(static_cast<int>(i / w), static_cast<int>(i % w))[2];
    };
    auto lim = [&](size_t i) {
        return limit_mm.at<float>(static_cast<int>(i / w), static_cast<int>(i % w));
    };
    // Regions grown breadth-first; label 0: not yet visited.
    std::vector<int> label(n, 0);
    std::vector<size_t> queue, sizes;
    std::vector<std::vector<size_t>> small;
    queue.reserve(1024);
    size_t rejected = 0;
    int next = 0;
    for (size_t seed = 0; seed < n; ++seed) {
        if (label[seed] || !std::isfinite(z(seed)))
            continue;
        label[seed] = ++next;
        queue.assign(1, seed);
        for (size_t q = 0; q < queue.size(); ++q) {
            const size_t i = queue[q];
            const int x = static_cast<int>(i % w), y = static_cast<int>(i / w);
            const float zi = z(i), li = lim(i);
            for (int dy = -1; dy <= 1; ++dy)
                for (int dx = -1; dx <= 1; ++dx) {
                    const int xx = x + dx, yy = y + dy;
                    if ((!dx && !dy) || xx < 0 || yy < 0 || xx >= w || yy >= h)
                        continue;
                    const size_t j = static_cast<size_t>(yy) * w + static_cast<size_t>(xx);
                    if (label[j])
                        continue;
                    const float zj = z(j);
                    if (!std::isfinite(zj) || !(std::fabs(zj - zi) <= std::max(li, lim(j))))
                        continue;
                    label[j] = next;
                    queue.push_back(j);
                }
        }
        sizes.push_back(queue.size());
        if (queue.size() < static_cast<size_t>(std::max(speckle_size, 2)))
            small.push_back(queue);
    }
    // A small region stays when one of its points joins a point of a large region within
    // `radius` pixels (the surface around it, across a gap of rejected pixels): depth within
    // its limit times the distance in pixels. A lone point never stays.
    auto large = [&](size_t i) {
        return label[i] && sizes[static_cast<size_t>(label[i] - 1)] >=
                               static_cast<size_t>(std::max(speckle_size, 2));
    };
    for (const auto &region : small) {
        bool joined = false;
        for (size_t k = 0; k < region.size() && !joined && region.size() > 1; ++k) {
            const size_t i = region[k];
            const int x = static_cast<int>(i % w), y = static_cast<int>(i / w);
            const float zi = z(i), li = lim(i);
            for (int dy = -radius; dy <= radius && !joined; ++dy)
                for (int dx = -radius; dx <= radius && !joined; ++dx) {
                    const int xx = x + dx, yy = y + dy;
                    if (xx < 0 || yy < 0 || xx >= w || yy >= h)
                        continue;
                    const size_t j = static_cast<size_t>(yy) * w + static_cast<size_t>(xx);
                    const float d = static_cast<float>(std::max(std::abs(dx), std::abs(dy)));
                    joined = large(j) && std::fabs(z(j) - zi) <= li * d;
                }
        }
        if (joined)
            continue;
        for (size_t i : region) {
            const int x = static_cast<int>(i % w), y = static_cast<int>(i / w);
            points.at<cv::Vec3f>(y, x) = cv::Vec3f(kNaN, kNaN, kNaN);
            reason.at<unsigned char>(y, x) = kIsolated;
        }
        rejected += region.size();
    }
    return rejected;
}

} // namespace fringe::decode
