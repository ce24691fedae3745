// Fourier-transform profilometry (Takeda, Ina & Kobayashi 1982) for one carrier frame, one
// function per step (the split of OpenCV's sinusoidalpattern.cpp):
//   1. compute_spectrum: 2-D DFT of the frame;
//   2. find_carrier: the carrier lobe is the strongest peak with a positive x frequency away
//      from DC;
//   3. band_pass: a 2-D Hann window of radius ftp_band x |carrier| centred on the lobe (it keeps
//      the lobe, rejects DC and the second harmonic which lie one carrier away);
//   4. phase_map: inverse DFT, c = (B/2) exp(i phi) per pixel, phi wrapped, B = 2|c|, and the
//      signal checks; reject_near_edges and reject_curved_phase mask what the band-pass smeared;
//   5. unwrap_regions: quality-guided spatial unwrapping (highest modulation first, never across
//      a wrapped step larger than ftp_max_step);
//   6. anchor_regions, absolute_columns: absolute order per unwrapped region from the marker
//      stripe of the reference frame (the stripe is centred on a column of phase 0 and half a
//      period wide, so the rounding margin is a quarter period); regions without a consistent
//      marker are rejected (kNoAnchor).
#include "decode/decoder.hpp"

#include "core/error.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <queue>

namespace fringe::decode {

namespace {
constexpr double kPi = 3.14159265358979323846;
double wrap_pm_pi(double a) {
    a = std::fmod(a + kPi, 2 * kPi);
    if (a < 0)
        a += 2 * kPi;
    return a - kPi;
}

// The DFT of a frame (mean removed), zero-padded to the optimal DFT size.
struct Spectrum {
    cv::Mat spec; // CV_32FC2, H x W
    int W = 0, H = 0;
};
// The carrier lobe: its frequency (cycles per pixel) and its distance from DC.
struct Carrier {
    double fx = 0, fy = 0, f = 0;
};
// Regions of the quality-guided unwrapping: the unwrapped phase and the region of each pixel
// (-1: none), row-major.
struct Regions {
    std::vector<double> unwrapped;
    std::vector<int> region;
    int count = 0;
};
// Per region: the fringe order that makes the phase absolute, when the marker gave one.
struct Anchors {
    std::vector<long> offset;
    std::vector<bool> anchored;
};

// 1. spectrum
Spectrum compute_spectrum(const cv::Mat &img, cv::Size sz) {
    Spectrum s;
    s.W = cv::getOptimalDFTSize(sz.width);
    s.H = cv::getOptimalDFTSize(sz.height);
    cv::Mat padded;
    const cv::Scalar m0 = cv::mean(img);
    cv::copyMakeBorder(img - m0, padded, 0, s.H - sz.height, 0, s.W - sz.width, cv::BORDER_CONSTANT,
                       0);
    cv::dft(padded, s.spec, cv::DFT_COMPLEX_OUTPUT);
    return s;
}

// 2. carrier peak: positive fx beyond the DC neighbourhood, |fy| < fx
Carrier find_carrier(const Spectrum &s) {
    const int W = s.W, H = s.H;
    double best = -1;
    int bu = 0, bv = 0;
    for (int v = -H / 2 + 1; v < H / 2; ++v) {
        const int row = (v + H) % H;
        const auto *sp = s.spec.ptr<cv::Vec2f>(row);
        for (int u = 3; u < W / 2; ++u) {
            if (std::abs(v) >= u)
                continue;
            const double mag = std::hypot(sp[u][0], sp[u][1]);
            if (mag > best) {
                best = mag;
                bu = u;
                bv = v;
            }
        }
    }
    Carrier c;
    c.fx = static_cast<double>(bu) / W;
    c.fy = static_cast<double>(bv) / H;
    c.f = std::hypot(c.fx, c.fy);
    return c;
}

// 3. band-pass: Hann window of `radius` (cycles per pixel) around the lobe
void band_pass(Spectrum &s, const Carrier &c, double radius) {
    const int W = s.W, H = s.H;
    for (int row = 0; row < H; ++row) {
        const int v = row <= H / 2 ? row : row - H;
        auto *sp = s.spec.ptr<cv::Vec2f>(row);
        for (int col = 0; col < W; ++col) {
            const int u = col <= W / 2 ? col : col - W;
            const double d =
                std::hypot(static_cast<double>(u) / W - c.fx, static_cast<double>(v) / H - c.fy) /
                radius;
            const float w = d < 1 ? static_cast<float>(0.5 * (1 + std::cos(kPi * d))) : 0.0f;
            sp[col] *= w;
        }
    }
}

// 4. analytic signal -> wrapped phase, modulation B = 2|c|, background A = I - 2 Re(c) (no blur,
// so it stays sharp at edges, where the marker test compares the reference frame with it), and
// the signal checks. Returns the mask of pixels that passed (255).
cv::Mat phase_map(const Spectrum &s, const cv::Mat &img, const cv::Mat &ref,
                  const cv::Mat &carrier_frame, const io::FrameStack &frames, const DecodeParams &p,
                  cv::Mat &modulation, cv::Mat &phase, cv::Mat &mean, cv::Mat &reason) {
    const cv::Size sz = img.size();
    const double full = frames.full_scale();
    cv::Mat analytic;
    cv::idft(s.spec, analytic, cv::DFT_SCALE | cv::DFT_COMPLEX_OUTPUT);
    phase.create(sz, CV_32F);
    modulation.create(sz, CV_32F);
    reason.create(sz, CV_8U);
    mean.create(sz, CV_32F);
    for (int y = 0; y < sz.height; ++y)
        for (int x = 0; x < sz.width; ++x)
            mean.at<float>(y, x) = img.at<float>(y, x) - 2 * analytic.at<cv::Vec2f>(y, x)[0];
    const int dir = p.ftp_direction >= 0 ? 1 : -1;
    cv::Mat valid(sz, CV_8U, cv::Scalar(0));
    for (int y = 0; y < sz.height; ++y)
        for (int x = 0; x < sz.width; ++x) {
            const cv::Vec2f c = analytic.at<cv::Vec2f>(y, x);
            double ph = dir * std::atan2(c[1], c[0]);
            if (ph < 0)
                ph += 2 * kPi;
            const float b = 2 * std::hypot(c[0], c[1]);
            phase.at<float>(y, x) = static_cast<float>(ph);
            modulation.at<float>(y, x) = b;
            const float a = mean.at<float>(y, x);
            const float vmax = frames.bits == 16 ? carrier_frame.at<unsigned short>(y, x)
                                                 : carrier_frame.at<unsigned char>(y, x);
            std::uint8_t r = kValid;
            if (vmax >= full || ref.at<float>(y, x) >= full)
                r = kSaturated;
            else if (a + b < p.shadow_level * full)
                r = kShadow;
            else if (b < p.min_modulation * full || b < 0.25 * a)
                r = kLowModulation;
            reason.at<unsigned char>(y, x) = r;
            valid.at<unsigned char>(y, x) = r == kValid ? 255 : 0;
        }
    return valid;
}

// The band-pass smears edges over about a carrier period: keep away from them. The image border
// counts as an edge too (the DFT wraps around there).
void reject_near_edges(const cv::Mat &valid, double period_cam, cv::Mat &reason) {
    const int erode = std::max(1, static_cast<int>(std::ceil(period_cam)));
    cv::Mat eroded;
    cv::erode(valid, eroded,
              cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * erode + 1, 2 * erode + 1)),
              cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
    for (int y = 0; y < valid.rows; ++y)
        for (int x = 0; x < valid.cols; ++x)
            if (valid.at<unsigned char>(y, x) && !eroded.at<unsigned char>(y, x))
                reason.at<unsigned char>(y, x) = kLowModulation;
}

// Phase curvature: the wrapped second difference along x and y. The carrier phase is smooth on
// a surface; near edges, shadows and spectral leakage it is not, and such pixels would mislead
// the unwrapping.
void reject_curved_phase(const cv::Mat &phase, double max_curvature, cv::Mat &reason) {
    for (int y = 1; y + 1 < phase.rows; ++y)
        for (int x = 1; x + 1 < phase.cols; ++x) {
            auto &r = reason.at<unsigned char>(y, x);
            if (r != kValid)
                continue;
            const float *row = phase.ptr<float>(y);
            const double cx =
                wrap_pm_pi(wrap_pm_pi(row[x + 1] - row[x]) - wrap_pm_pi(row[x] - row[x - 1]));
            const double cy = wrap_pm_pi(wrap_pm_pi(phase.at<float>(y + 1, x) - row[x]) -
                                         wrap_pm_pi(row[x] - phase.at<float>(y - 1, x)));
            if (std::fabs(cx) + std::fabs(cy) > max_curvature)
                r = kUnwrapInconsistent;
        }
}

// 5. quality-guided unwrapping into regions (highest modulation first, never across a wrapped
// step larger than max_step)
Regions unwrap_regions(const cv::Mat &phase, const cv::Mat &modulation, const cv::Mat &reason,
                       double max_step) {
    const cv::Size sz = phase.size();
    const int n = sz.width * sz.height;
    Regions g;
    g.unwrapped.assign(static_cast<size_t>(n), 0.0);
    g.region.assign(static_cast<size_t>(n), -1);
    auto &un = g.unwrapped;
    auto &region = g.region;
    std::vector<int> order;
    order.reserve(static_cast<size_t>(n));
    const auto *mod = modulation.ptr<float>(0);
    const auto *ph = phase.ptr<float>(0);
    const auto *rs = reason.ptr<unsigned char>(0);
    for (int i = 0; i < n; ++i)
        if (rs[i] == kValid)
            order.push_back(i);
    std::sort(order.begin(), order.end(), [&](int a, int b) { return mod[a] > mod[b]; });
    using Item = std::pair<float, int>;
    for (int seed : order) {
        if (region[static_cast<size_t>(seed)] >= 0)
            continue;
        const int id = g.count++;
        region[static_cast<size_t>(seed)] = id;
        un[static_cast<size_t>(seed)] = ph[seed];
        std::priority_queue<Item> pq;
        pq.push({mod[seed], seed});
        while (!pq.empty()) {
            const int i = pq.top().second;
            pq.pop();
            const int y = i / sz.width, x = i % sz.width;
            const int nb[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
            for (const auto &q : nb) {
                if (q[0] < 0 || q[1] < 0 || q[0] >= sz.width || q[1] >= sz.height)
                    continue;
                const int j = q[1] * sz.width + q[0];
                if (rs[j] != kValid || region[static_cast<size_t>(j)] >= 0)
                    continue;
                const double step = wrap_pm_pi(ph[j] - ph[i]);
                if (std::fabs(step) > max_step)
                    continue;
                region[static_cast<size_t>(j)] = id;
                un[static_cast<size_t>(j)] = un[static_cast<size_t>(i)] + step;
                pq.push({mod[j], j});
            }
        }
    }
    return g;
}

// 6. anchors from the marker stripe: reference brighter than 1.5 x the fringe background (the
// marker is full white, the reference elsewhere the mean level: a ratio of 2). A region needs 20
// votes and a 60 % majority.
Anchors anchor_regions(const Regions &g, const cv::Mat &phase, const cv::Mat &ref,
                       const cv::Mat &mean, const patterns::PatternSet &set) {
    const int width = phase.cols, n = phase.rows * phase.cols;
    const auto *ph = phase.ptr<float>(0);
    std::vector<std::map<long, int>> votes(static_cast<size_t>(g.count));
    const double per = set.carrier_period;
    for (int i = 0; i < n; ++i) {
        const int id = g.region[static_cast<size_t>(i)];
        if (id < 0)
            continue;
        const int y = i / width, x = i % width;
        // The stripe spans phases -pi/2..pi/2 around a column of phase 0: a bright pixel with
        // another phase is a false detection (a background error near an edge).
        const float w =
            ph[i] > static_cast<float>(kPi) ? ph[i] - static_cast<float>(2 * kPi) : ph[i];
        if (ref.at<float>(y, x) > 1.5f * mean.at<float>(y, x) && std::fabs(w) < 0.6 * kPi) {
            const long k = std::lround(set.marker_center / per -
                                       g.unwrapped[static_cast<size_t>(i)] / (2 * kPi));
            votes[static_cast<size_t>(id)][k]++;
        }
    }
    Anchors a;
    a.offset.assign(static_cast<size_t>(g.count), 0);
    a.anchored.assign(static_cast<size_t>(g.count), false);
    for (int id = 0; id < g.count; ++id) {
        int total = 0, top = 0;
        long best_k = 0;
        for (const auto &kv : votes[static_cast<size_t>(id)]) {
            total += kv.second;
            if (kv.second > top) {
                top = kv.second;
                best_k = kv.first;
            }
        }
        if (top >= 20 && top >= 0.6 * total) {
            a.anchored[static_cast<size_t>(id)] = true;
            a.offset[static_cast<size_t>(id)] = best_k;
        }
    }
    return a;
}

// The absolute projector column of every anchored pixel; kNoAnchor and kOutsideProjector
// otherwise.
void absolute_columns(const Regions &g, const Anchors &a, const patterns::PatternSet &set,
                      cv::Mat &coord, cv::Mat &reason) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const double per = set.carrier_period;
    const int width = reason.cols, n = reason.rows * reason.cols;
    for (int i = 0; i < n; ++i) {
        const int y = i / width, x = i % width;
        float c = nan;
        auto &r = reason.at<unsigned char>(y, x);
        const int id = g.region[static_cast<size_t>(i)];
        if (r == kValid) {
            if (id < 0 || !a.anchored[static_cast<size_t>(id)]) {
                r = kNoAnchor;
            } else {
                c = static_cast<float>((g.unwrapped[static_cast<size_t>(i)] / (2 * kPi) +
                                        static_cast<double>(a.offset[static_cast<size_t>(id)])) *
                                       per);
                if (c < -0.5f || c > set.width - 0.5f) {
                    r = kOutsideProjector;
                    c = nan;
                }
            }
        }
        coord.at<float>(y, x) = c;
    }
}
} // namespace

void ftp_decode(const patterns::PatternSet &set, const io::FrameStack &frames,
                const DecodeParams &p, cv::Mat &coord, cv::Mat &modulation, cv::Mat &phase,
                cv::Mat &mean, cv::Mat &reason) {
    if (set.reference_frame < 0)
        throw Error("ftp: the pattern set has no reference frame, so the phase cannot be made "
                    "absolute (make the set without --no-reference)");
    const cv::Size sz = frames.size();
    const cv::Mat &carrier_frame = frames.frames[static_cast<size_t>(set.carrier_frame)];
    cv::Mat img, ref;
    carrier_frame.convertTo(img, CV_32F);
    frames.frames[static_cast<size_t>(set.reference_frame)].convertTo(ref, CV_32F);

    Spectrum spectrum = compute_spectrum(img, sz);
    const Carrier carrier = find_carrier(spectrum);
    band_pass(spectrum, carrier, p.ftp_band * carrier.f);
    const double period_cam = 1.0 / std::max(carrier.f, 1e-9);
    const cv::Mat valid =
        phase_map(spectrum, img, ref, carrier_frame, frames, p, modulation, phase, mean, reason);
    reject_near_edges(valid, period_cam, reason);
    reject_curved_phase(phase, p.ftp_max_curvature, reason);
    const Regions regions = unwrap_regions(phase, modulation, reason, p.ftp_max_step);
    const Anchors anchors = anchor_regions(regions, phase, ref, mean, set);
    coord.create(sz, CV_32F);
    absolute_columns(regions, anchors, set, coord, reason);
}

} // namespace fringe::decode
