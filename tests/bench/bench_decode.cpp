// Decode benchmark: the psp default set (12 frames) on 640x480 and 1920x1200 captures of the
// standard scene. Milliseconds (median of several runs) for
//   - the memory-bandwidth bound: reading the 8-bit frame stack once (all cores),
//   - the OpenCL psp kernel (coordinate, modulation, reason) and the whole decode() on OpenCL,
//   - the C++ reference decode,
//   - OpenCV structured_light: SinusoidalPattern::computePhaseMap (PSP, 3 of the frames) and
//     unwrapPhaseMap, and GrayCodePattern::getProjPixel over every pixel of its own patterns,
//   - triangulation (geometry::Triangulator) of the decoded columns,
// and the peak resident memory. Numbers only: nothing here passes or fails on time.
#include "core/timer.hpp"
#include "decode/decoder.hpp"
#include "geometry/triangulate.hpp"
#include "ocl/ocl_decode.hpp"
#include "patterns/pattern_set.hpp"
#include "render/renderer.hpp"

#include <opencv2/imgproc.hpp>
#include <opencv2/structured_light.hpp>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <thread>
#include <vector>

using namespace fringe;

namespace {

double median_ms(int runs, const std::function<void()> &f) {
    f(); // warm up
    std::vector<double> t;
    for (int i = 0; i < runs; ++i) {
        core::Stopwatch sw;
        f();
        t.push_back(sw.elapsed_ms());
    }
    std::sort(t.begin(), t.end());
    return t[t.size() / 2];
}

// Reads every byte of the stack once with all cores (64-bit loads, summed so nothing is elided).
double bandwidth_ms(const io::FrameStack &st, int runs) {
    const auto *base = reinterpret_cast<const std::uint64_t *>(st.data());
    const size_t words = st.frame_bytes() * st.frames.size() / 8;
    const unsigned nt = std::max(1u, std::thread::hardware_concurrency());
    std::atomic<std::uint64_t> sink{0};
    return median_ms(runs, [&] {
        std::vector<std::thread> th;
        for (unsigned t = 0; t < nt; ++t)
            th.emplace_back([&, t] {
                const size_t a = words * t / nt, b = words * (t + 1) / nt;
                std::uint64_t s0 = 0, s1 = 0, s2 = 0, s3 = 0;
                size_t i = a;
                for (; i + 4 <= b; i += 4) {
                    s0 += base[i];
                    s1 += base[i + 1];
                    s2 += base[i + 2];
                    s3 += base[i + 3];
                }
                for (; i < b; ++i)
                    s0 += base[i];
                sink += s0 + s1 + s2 + s3;
            });
        for (auto &x : th)
            x.join();
    });
}

void bench(cv::Size cam, int runs) {
    render::RigSpec spec;
    spec.camera = cam;
    spec.camera_f = 1800.0 * cam.width / 640.0; // the standard field of view
    const auto calib = render::make_rig(spec);
    render::RenderOptions ro = render::standard_options();
    ro.supersample = 1; // speed of rendering only; the decoder sees the same kind of frames
    core::Stopwatch sw;
    render::Renderer r(render::sphere_on_plane(), calib, ro);
    const patterns::PatternSet set = patterns::make_psp(1280, 720, {}, {});
    io::FrameStack st;
    st.bits = 8;
    const auto pats = patterns::render_patterns(set);
    for (size_t i = 0; i < pats.size(); ++i)
        st.frames.push_back(r.render(pats[i], static_cast<int>(i)));
    st.pack();
    std::printf("\n%dx%d camera, %zu frames (%.1f MB), rendered in %.0f ms\n", cam.width,
                cam.height, st.frames.size(), st.frame_bytes() * st.frames.size() / 1e6,
                sw.elapsed_ms());

    const decode::DecodeParams p;
    const double bw = bandwidth_ms(st, runs);
    std::printf("  %-46s %9.2f ms  (%.1f GB/s)\n", "bandwidth bound (read the stack once)", bw,
                st.frame_bytes() * st.frames.size() / bw / 1e6);

    auto ratio = decode::typical_level_ratios(set, patterns::Axis::X, st, p);
    for (auto &v : ratio)
        v *= static_cast<float>(p.min_modulation_ratio);
    cv::Mat coord, mod, ph, mean, reason;
    std::string why;
    ocl::Runtime *rt = ocl::Runtime::get(&why);
    if (rt) {
        const double k = median_ms(runs, [&] {
            ocl::psp(*rt, set, patterns::Axis::X, st, p, ratio, coord, mod, ph, mean, reason,
                     false);
        });
        std::printf("  %-46s %9.2f ms  (%.1fx the bound)  [%s]\n", "OpenCL psp kernel", k, k / bw,
                    rt->device_name().c_str());
        const double d =
            median_ms(runs, [&] { decode::decode(set, st, p, decode::Device::OpenCL); });
        std::printf("  %-46s %9.2f ms\n", "decode() on OpenCL (+ ratios, mixed-pixel test)", d);
    } else {
        std::printf("  OpenCL: unavailable (%s)\n", why.c_str());
    }
    const double ref = median_ms(std::max(1, runs / 3), [&] {
        decode::psp_reference(set, patterns::Axis::X, st, p, ratio, coord, mod, ph, mean, reason);
    });
    std::printf("  %-46s %9.2f ms\n", "C++ reference psp decode", ref);

    // OpenCV structured_light on the same frames: its PSP takes three frames.
    {
        cv::structured_light::SinusoidalPattern::Params sp;
        sp.width = 1280;
        sp.height = 720;
        sp.nbrOfPeriods = 80;
        sp.methodId = cv::structured_light::PSP;
        auto sin = cv::structured_light::SinusoidalPattern::create(
            cv::makePtr<cv::structured_light::SinusoidalPattern::Params>(sp));
        std::vector<cv::Mat> three = {st.frames[8], st.frames[9], st.frames[10]};
        cv::Mat wrapped, shadow, unwrapped;
        const double t1 =
            median_ms(std::max(1, runs / 3), [&] { sin->computePhaseMap(three, wrapped, shadow); });
        std::printf("  %-46s %9.2f ms\n", "OpenCV SinusoidalPattern computePhaseMap (PSP)", t1);
        const double t2 =
            median_ms(1, [&] { sin->unwrapPhaseMap(wrapped, unwrapped, cam, shadow); });
        std::printf("  %-46s %9.2f ms\n", "OpenCV SinusoidalPattern unwrapPhaseMap", t2);
    }
    {
        cv::structured_light::GrayCodePattern::Params gp;
        gp.width = 1280;
        gp.height = 720;
        auto gray = cv::structured_light::GrayCodePattern::create(gp);
        std::vector<cv::Mat> pat;
        gray->generate(pat);
        std::vector<cv::Mat> frames;
        for (const auto &m : pat) {
            cv::Mat f;
            cv::resize(m, f, cam, 0, 0, cv::INTER_NEAREST);
            frames.push_back(f);
        }
        const double t = median_ms(1, [&] {
            cv::Point px;
            long sum = 0;
            for (int y = 0; y < cam.height; ++y)
                for (int x = 0; x < cam.width; ++x)
                    if (!gray->getProjPixel(frames, x, y, px))
                        sum += px.x;
            if (sum == 42)
                std::printf(" ");
        });
        std::printf("  %-46s %9.2f ms  (%zu frames)\n",
                    "OpenCV GrayCodePattern getProjPixel, all px", t, frames.size());
    }
    {
        core::Stopwatch s2;
        geometry::Triangulator tri(calib);
        const double setup = s2.elapsed_ms();
        cv::Mat pts;
        const double t =
            median_ms(std::max(1, runs / 3), [&] { pts = tri.triangulate(coord, cv::Mat()); });
        std::printf("  %-46s %9.2f ms  (setup %.0f ms)\n", "triangulation (ray-plane, all pixels)",
                    t, setup);
    }
    std::printf("  peak resident memory so far: %.1f MB\n", core::peak_rss_kib() / 1024.0);
}

} // namespace

int main() {
    bench({640, 480}, 15);
    bench({1920, 1200}, 9);
    return 0;
}
