// decode(): dispatch of a pattern set to its method, on OpenCL or the C++ reference.
#include "decode/decoder.hpp"

#include "core/aligned.hpp"
#include "core/error.hpp"
#include "decode/ocl_decode.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>

#include <cmath>
#include <limits>

namespace fringe::decode {

using patterns::Axis;
using patterns::Method;

namespace {
std::vector<Axis> axes_of(const patterns::PatternSet &s) {
    if (s.axes == "xy")
        return {Axis::X, Axis::Y};
    return {s.axes == "y" ? Axis::Y : Axis::X};
}
} // namespace

DecodeResult decode(const patterns::PatternSet &set, const io::FrameStack &frames,
                    const DecodeParams &p, Device device, std::string *device_used) {
    if (frames.frames.empty())
        throw Error("decode: no frames");
    ocl::Runtime *rt = nullptr;
    std::string used = "cpu-ref";
    if (device != Device::CpuRef && set.method != Method::Ftp) {
        std::string why;
        rt = ocl::decode_runtime(&why);
        if (!rt && device == Device::OpenCL)
            throw Error("--device opencl: " + why);
        if (rt)
            used = "opencl: " + rt->device_name();
        else
            used = "cpu-ref (OpenCL unavailable: " + why + ")";
    }
    if (set.method == Method::Ftp && device == Device::OpenCL)
        used = "cpu-ref (ftp runs its FFT on the CPU)";
    if (device_used)
        *device_used = used;

    DecodeResult res;
    const cv::Size sz = frames.size();
    bool first = true;
    for (Axis axis : axes_of(set)) {
        cv::Mat coord, mod, phase, mean, reason;
        switch (set.method) {
            case Method::Psp: {
                auto ratio_min = typical_level_ratios(set, axis, frames, p);
                for (auto &v : ratio_min)
                    v *= static_cast<float>(p.min_modulation_ratio);
                if (rt)
                    ocl::psp(*rt, set, axis, frames, p, ratio_min, coord, mod, phase, mean, reason);
                else
                    psp_reference(set, axis, frames, p, ratio_min, coord, mod, phase, mean, reason);
                break;
            }
            case Method::Heterodyne:
                if (rt)
                    ocl::heterodyne(*rt, set, axis, frames, p, coord, mod, phase, mean, reason);
                else
                    heterodyne_reference(set, axis, frames, p, coord, mod, phase, mean, reason);
                break;
            case Method::GrayPsp:
                if (rt)
                    ocl::gray_psp(*rt, set, axis, frames, p, coord, mod, phase, mean, reason);
                else
                    gray_psp_reference(set, axis, frames, p, coord, mod, phase, mean, reason);
                break;
            case Method::Gray: {
                const patterns::GrayBlock *g = nullptr;
                for (const auto &b : set.gray)
                    if (b.axis == axis)
                        g = &b;
                if (!g)
                    throw Error("gray: no gray block for an axis of the set");
                cv::Mat code;
                if (rt)
                    ocl::gray(*rt, set, *g, frames, p, code, reason);
                else
                    gray_reference(set, *g, frames, p, code, reason);
                coord.create(sz, CV_32F);
                const float nan = std::numeric_limits<float>::quiet_NaN();
                for (int y = 0; y < sz.height; ++y)
                    for (int x = 0; x < sz.width; ++x) {
                        const int m = code.at<int>(y, x);
                        coord.at<float>(y, x) =
                            m < 0 ? nan : static_cast<float>(m * g->unit + (g->unit - 1) / 2.0);
                    }
                if (p.gray_subpixel)
                    gray_subpixel_edges(set, *g, frames, p, code, coord);
                cv::Mat w, b;
                frames.frames[static_cast<size_t>(set.white_frame)].convertTo(w, CV_32F);
                frames.frames[static_cast<size_t>(set.black_frame)].convertTo(b, CV_32F);
                mod = w - b;
                mean = (w + b) * 0.5;
                break;
            }
            case Method::Ftp:
                ftp_decode(set, frames, p, coord, mod, phase, mean, reason);
                break;
        }
        // A pixel is valid only when every coded axis is (the first reason found is kept).
        if (first) {
            res.reason = reason;
        } else {
            for (int y = 0; y < sz.height; ++y) {
                auto *dst = res.reason.ptr<unsigned char>(y);
                const auto *src = reason.ptr<unsigned char>(y);
                for (int x = 0; x < sz.width; ++x)
                    dst[x] = dst[x] == kValid ? src[x] : dst[x];
            }
        }
        if (axis == Axis::X)
            res.proj_x = coord;
        else
            res.proj_y = coord;
        if (first) {
            res.modulation = mod;
            res.phase = phase;
            res.intensity = mean;
            first = false;
        }
    }
    // Mixed pixels: a pixel across a depth edge blends the phases of two surfaces, which lowers
    // its fringe contrast B / A against its neighbours (an albedo edge scales B and A alike).
    // Then the coordinates of pixels another axis (or this test) rejected are dropped.
    const float ratio = res.modulation.empty() || res.intensity.empty()
                            ? 0.0f
                            : static_cast<float>(p.edge_contrast_ratio);
    cv::Mat mod = res.modulation, mean = res.intensity;
    if (ratio <= 0) {
        mod = cv::Mat::zeros(sz, CV_32F);
        mean = mod;
    }
    // A' floor: half the shadow level (a lit pixel has A + B above the shadow level).
    const float a_floor =
        std::max(0.5f * static_cast<float>(p.shadow_level * frames.full_scale()), 1e-3f);
    if (rt)
        ocl::mixed_pixels(*rt, mod, mean, ratio, a_floor, res.reason, res.proj_x, res.proj_y);
    else
        mixed_pixels_reference(mod, mean, ratio, a_floor, res.reason, res.proj_x, res.proj_y);
    return res;
}

void mixed_pixels_reference(const cv::Mat &modulation, const cv::Mat &mean, float ratio,
                            float a_floor, cv::Mat &reason, cv::Mat &proj_x, cv::Mat &proj_y) {
    const cv::Size sz = reason.size();
    if (ratio > 0) {
        CV_Assert(modulation.type() == CV_32F && mean.type() == CV_32F && modulation.size() == sz &&
                  mean.size() == sz);
        const int w = sz.width, h = sz.height;
        for (int y = 0; y < h; ++y) {
            auto *r = reason.ptr<unsigned char>(y);
            const float *mrow[3], *arow[3];
            for (int k = 0; k < 3; ++k) {
                const int yy = std::min(std::max(y + k - 1, 0), h - 1);
                mrow[k] = modulation.ptr<float>(yy);
                arow[k] = mean.ptr<float>(yy);
            }
            for (int x = 0; x < w; ++x) {
                if (r[x] != kValid)
                    continue;
                const float m = mrow[1][x], a = std::fmax(arow[1][x], a_floor);
                const float ra = ratio * a, rm = ratio * m;
                bool blended = false, unlit = false;
                float peak = m;
                for (int k = 0; k < 3; ++k)
                    for (int dx = -1; dx <= 1; ++dx) {
                        const int xx = std::min(std::max(x + dx, 0), w - 1);
                        const float an = std::fmax(arow[k][xx], a_floor), bn = mrow[k][xx];
                        blended = blended || m * an < ra * bn; // contrast below a neighbour's
                        unlit = unlit || bn * a < rm * an;     // a neighbour's below this one's
                        peak = std::fmax(peak, bn);
                    }
                if (blended || (unlit && m < ratio * peak))
                    r[x] = kMixedPixel;
            }
        }
    }
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (cv::Mat *m : {&proj_x, &proj_y}) {
        if (m->empty())
            continue;
        for (int y = 0; y < sz.height; ++y) {
            const auto *r = reason.ptr<unsigned char>(y);
            auto *c = m->ptr<float>(y);
            for (int x = 0; x < sz.width; ++x)
                c[x] = r[x] != kValid ? nan : c[x];
        }
    }
}

} // namespace fringe::decode
