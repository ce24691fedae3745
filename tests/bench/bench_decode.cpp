// Decode benchmark: the psp default set (12 frames) on 640x480 and 1920x1200 captures of the
// standard scene. Milliseconds, best and median of several warm runs, for
//   - the memory-bandwidth bound: reading the 8-bit frame stack once with every core (threads
//     started before the clock and released together, so only the reading is timed), with the
//     stack left in the caches by the previous run (the bound the ratios use) and flushed from
//     them before each run (read from memory),
//   - the OpenCL psp kernel alone (enqueue and finish; buffers and outputs set up beforehand),
//     with coordinate, modulation and reason only and with the phase and mean too, its ratio to
//     the bound, the whole ocl::psp() call and the whole decode() on OpenCL,
//   - the C++ reference decode,
//   - OpenCV structured_light: SinusoidalPattern::computePhaseMap (PSP, 3 of the frames) and
//     unwrapPhaseMap, and GrayCodePattern::getProjPixel over every pixel of its own patterns,
//   - triangulation (geometry::Triangulator) of the decoded columns,
// and the peak resident memory. Numbers only: nothing here passes or fails on time.
// `bench_decode --opencl` prints the bound and the OpenCL lines only.
#include "core/timer.hpp"
#include "decode/decoder.hpp"
#include "geometry/triangulate.hpp"
#include "decode/ocl_decode.hpp"
#include "patterns/pattern_set.hpp"
#include "render/renderer.hpp"

#include <opencv2/imgproc.hpp>
#include <opencv2/structured_light.hpp>

#include <immintrin.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <sys/resource.h>
#include <functional>
#include <thread>
#include <vector>

using namespace fringe;

namespace {

// Wall time and the CPU time of the process (every thread), best and median of the runs.
struct Times {
    double best, median, cpu_best;
    long faults = 0; // minor page faults per run (fresh memory touched)
};
long minor_faults() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return u.ru_minflt;
}
double cpu_ms() {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}
Times times_ms(int runs, const std::function<void()> &f) {
    f(); // warm up
    std::vector<double> t, c;
    const long f0 = minor_faults();
    for (int i = 0; i < runs; ++i) {
        const double c0 = cpu_ms();
        core::Stopwatch sw;
        f();
        t.push_back(sw.elapsed_ms());
        c.push_back(cpu_ms() - c0);
    }
    std::sort(t.begin(), t.end());
    return {t.front(), t[t.size() / 2], *std::min_element(c.begin(), c.end()),
            (minor_faults() - f0) / runs};
}
double median_ms(int runs, const std::function<void()> &f) {
    return times_ms(runs, f).median;
}

// Sum of the 64-bit words [a, b) of p, 32-byte loads where the CPU has AVX2.
__attribute__((target("avx2"))) std::uint64_t sum_avx2(const std::uint64_t *p, size_t a, size_t b) {
    __m256i s0 = _mm256_setzero_si256(), s1 = s0, s2 = s0, s3 = s0;
    size_t i = a;
    for (; i + 16 <= b; i += 16) {
        s0 = _mm256_add_epi64(s0, _mm256_loadu_si256(reinterpret_cast<const __m256i *>(p + i)));
        s1 = _mm256_add_epi64(s1, _mm256_loadu_si256(reinterpret_cast<const __m256i *>(p + i + 4)));
        s2 = _mm256_add_epi64(s2, _mm256_loadu_si256(reinterpret_cast<const __m256i *>(p + i + 8)));
        s3 =
            _mm256_add_epi64(s3, _mm256_loadu_si256(reinterpret_cast<const __m256i *>(p + i + 12)));
    }
    std::uint64_t lanes[4];
    _mm256_storeu_si256(reinterpret_cast<__m256i *>(lanes),
                        _mm256_add_epi64(_mm256_add_epi64(s0, s1), _mm256_add_epi64(s2, s3)));
    std::uint64_t s = lanes[0] + lanes[1] + lanes[2] + lanes[3];
    for (; i < b; ++i)
        s += p[i];
    return s;
}
std::uint64_t sum_words(const std::uint64_t *p, size_t a, size_t b) {
    static const bool avx2 = __builtin_cpu_supports("avx2");
    if (avx2)
        return sum_avx2(p, a, b);
    std::uint64_t s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    size_t i = a;
    for (; i + 4 <= b; i += 4) {
        s0 += p[i];
        s1 += p[i + 1];
        s2 += p[i + 2];
        s3 += p[i + 3];
    }
    for (; i < b; ++i)
        s0 += p[i];
    return s0 + s1 + s2 + s3;
}

// Reads every byte of the stack once with all cores. The helper threads start once and wait
// (yielding) until released; the calling thread reads its share too. A run's time is from the
// first share's start to the last share's end: thread start-up and wake-up are not in it.
// `from_dram`: each share is flushed from every cache level (clflush, untimed) before it is
// read, so the stack comes from memory as a fresh capture would; otherwise the stack stays in
// the last-level cache between runs where it fits.
Times bandwidth_ms(const io::FrameStack &st, int runs, bool from_dram) {
    using clock = std::chrono::steady_clock;
    const auto *base = reinterpret_cast<const std::uint64_t *>(st.data());
    const size_t words = st.frame_bytes() * st.frames.size() / 8;
    const unsigned nt = std::max(1u, std::thread::hardware_concurrency());
    std::atomic<int> go{0};
    std::atomic<unsigned> done{0};
    std::atomic<std::uint64_t> sink{0};
    std::vector<clock::time_point> t0(nt), t1(nt);
    auto share = [&](unsigned t) {
        if (from_dram) {
            const auto *b = reinterpret_cast<const char *>(base + words * t / nt);
            const auto *e = reinterpret_cast<const char *>(base + words * (t + 1) / nt);
            for (const char *q = b; q < e; q += 64)
                _mm_clflush(q);
            _mm_mfence();
        }
        t0[t] = clock::now();
        sink += sum_words(base, words * t / nt, words * (t + 1) / nt);
        t1[t] = clock::now();
    };
    const int total = runs + 1; // the first one warms up
    std::vector<std::thread> th;
    for (unsigned t = 1; t < nt; ++t)
        th.emplace_back([&, t] {
            for (int r = 1; r <= total; ++r) {
                while (go.load(std::memory_order_acquire) < r)
                    std::this_thread::yield();
                share(t);
                done.fetch_add(1, std::memory_order_release);
            }
        });
    std::vector<double> wall, cpu;
    for (int r = 1; r <= total; ++r) {
        const double c0 = cpu_ms();
        go.store(r, std::memory_order_release);
        share(0);
        while (done.load(std::memory_order_acquire) < static_cast<unsigned>(r) * (nt - 1))
            std::this_thread::yield();
        const double c1 = cpu_ms();
        if (r == 1)
            continue;
        const auto first = *std::min_element(t0.begin(), t0.end());
        const auto last = *std::max_element(t1.begin(), t1.end());
        wall.push_back(std::chrono::duration<double, std::milli>(last - first).count());
        cpu.push_back(c1 - c0);
    }
    for (auto &x : th)
        x.join();
    std::sort(wall.begin(), wall.end());
    return {wall.front(), wall[wall.size() / 2], *std::min_element(cpu.begin(), cpu.end())};
}

void bench(cv::Size cam, int runs, bool opencl_only) {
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
    const double mb = st.frame_bytes() * st.frames.size() / 1e6;
    const Times bw = bandwidth_ms(st, 4 * runs, false);
    const Times bw_dram = bandwidth_ms(st, 4 * runs, true);
    // Columns: best wall time, median wall time, least CPU time of the process (all threads).
    auto line = [](const char *what, const Times &t) {
        std::printf("  %-48s best %8.2f ms  median %8.2f ms  cpu %8.2f ms  faults %ld\n", what,
                    t.best, t.median, t.cpu_best, t.faults);
    };
    line("bandwidth bound (read the stack once)", bw);
    std::printf("  %-48s      %8.1f GB/s\n", "  best read rate", mb / bw.best);
    line("  the same, the stack flushed from the caches", bw_dram);
    std::printf("  %-48s      %8.1f GB/s\n", "  best read rate", mb / bw_dram.best);

    auto ratio = decode::typical_level_ratios(set, patterns::Axis::X, st, p);
    for (auto &v : ratio)
        v *= static_cast<float>(p.min_modulation_ratio);
    cv::Mat coord, mod, ph, mean, reason;
    std::string why;
    ocl::Runtime *rt = ocl::Runtime::get(&why);
    if (rt) {
        std::printf("  OpenCL device: %s\n", rt->device_name().c_str());
        for (const bool aux : {false, true}) {
            ocl::PspJob job(*rt, set, patterns::Axis::X, st, p, ratio, coord, mod, ph, mean, reason,
                            aux);
            const Times k = times_ms(4 * runs, [&] { job.run(); });
            line(aux ? "OpenCL psp kernel + phase, mean (enqueue+finish)"
                     : "OpenCL psp kernel: coord, mod, reason",
                 k);
            std::printf("  %-48s      %8.1fx (best / best; cpu / cpu %.1fx; to the flushed "
                        "stack's %.1fx)\n",
                        "  ratio to the bound", k.best / bw.best, k.cpu_best / bw.cpu_best,
                        k.best / bw_dram.best);
        }
        line("ocl::psp() call (set-up, kernel)", times_ms(runs, [&] {
                 ocl::psp(*rt, set, patterns::Axis::X, st, p, ratio, coord, mod, ph, mean, reason,
                          false);
             }));
        line("decode() on OpenCL (+ ratios, mixed-pixel test)",
             times_ms(runs, [&] { decode::decode(set, st, p, decode::Device::OpenCL); }));
        // The ratios again with every measurement interleaved: this VM's memory bandwidth, its
        // share of the last-level cache and its clock drift by tens of percent within a
        // minute, so each round measures the bound (in the caches: the best of 12 reads after
        // a warm-up; flushed: the median of 5), the kernel (median of 5) and decode() (median
        // of 3) back to back, and the ratios are taken within the round.
        {
            ocl::PspJob job(*rt, set, patterns::Axis::X, st, p, ratio, coord, mod, ph, mean, reason,
                            false);
            std::vector<double> rk, rkd, rd, rdd, tb, tbd, tk, td;
            const int rounds = 3 * runs;
            for (int i = 0; i < rounds; ++i) {
                const double b = bandwidth_ms(st, 12, false).best;
                const double bd = bandwidth_ms(st, 5, true).median;
                const double k = times_ms(5, [&] { job.run(); }).median;
                const double d =
                    times_ms(3, [&] { decode::decode(set, st, p, decode::Device::OpenCL); }).median;
                tb.push_back(b);
                tbd.push_back(bd);
                tk.push_back(k);
                td.push_back(d);
                rk.push_back(k / b);
                rkd.push_back(k / bd);
                rd.push_back(d / b);
                rdd.push_back(d / bd);
            }
            auto show = [](const char *what, std::vector<double> v) {
                std::sort(v.begin(), v.end());
                std::printf("  %-48s median %6.1fx  (%.1fx to %.1fx)\n", what, v[v.size() / 2],
                            v.front(), v.back());
            };
            auto med = [](std::vector<double> v) {
                std::sort(v.begin(), v.end());
                return v[v.size() / 2];
            };
            std::printf("  interleaved, %d rounds: medians bound %.2f ms, flushed %.2f ms, kernel "
                        "%.2f ms, decode() %.2f ms; ratios within each round:\n",
                        rounds, med(tb), med(tbd), med(tk), med(td));
            show("  psp kernel / bound (stack in cache)", rk);
            show("  psp kernel / bound (stack flushed)", rkd);
            show("  decode() / bound (stack in cache)", rd);
            show("  decode() / bound (stack flushed)", rdd);
        }
    } else {
        std::printf("  OpenCL: unavailable (%s)\n", why.c_str());
    }
    if (opencl_only)
        return;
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

int main(int argc, char **argv) {
    const bool opencl_only = argc > 1 && std::strcmp(argv[1], "--opencl") == 0;
    bench({640, 480}, 15, opencl_only);
    bench({1920, 1200}, 9, opencl_only);
    return 0;
}
