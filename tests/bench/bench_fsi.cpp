// fsi-local decode speed and memory: 640x480 and 1920x1200 cameras, p = 8, 16, 32, OpenCL and
// the C++ reference, and the end-to-end CLI decode (PNG frames read from disk) at 640x480, p=16.
// Frames are exact direct-only images of a plane at 300 mm (each camera pixel shows the pattern
// value at its true projector coordinate), so the decode finds a spot in every pixel. Each case
// runs in its own process so its peak memory is its own.
#include "core/timer.hpp"
#include "fsi/accumulator.hpp"
#include "fsi/cli.hpp"
#include "fsi/decode.hpp"
#include "fsi/fsi_set.hpp"
#include "io/frames.hpp"
#include "render/renderer.hpp"

#include <opencv2/core.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

using namespace fringe;

namespace {

// CPU time of the whole process (all threads, OpenCL's included), ms: on a loaded machine the
// wall time says little, CPU time / cores is what an idle machine would take.
double cpu_ms() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return (u.ru_utime.tv_sec + u.ru_stime.tv_sec) * 1e3 +
           (u.ru_utime.tv_usec + u.ru_stime.tv_usec) / 1e3;
}

double load() {
    double l[1] = {0};
    return getloadavg(l, 1) == 1 ? l[0] : -1;
}

geometry::Calibration rig(cv::Size cam) {
    render::RigSpec rs;
    rs.camera = cam;
    rs.camera_f = 1800.0 * cam.width / 640.0;
    return render::make_rig(rs);
}

// Projector coordinate of every camera pixel on the plane z = 300 (nearest pixel).
cv::Mat plane_map(const geometry::Calibration &c) {
    render::RenderOptions ro;
    ro.supersample = 1;
    const render::Renderer r(render::flat_plane(300.0), c, ro);
    return r.truth().projector.clone();
}

cv::Mat frame_of(const cv::Mat &pattern, const cv::Mat &map) {
    cv::Mat f(map.size(), CV_8U);
    for (int y = 0; y < map.rows; ++y)
        for (int x = 0; x < map.cols; ++x) {
            const cv::Vec2f p = map.at<cv::Vec2f>(y, x);
            const int px = int(std::lround(p[0])), py = int(std::lround(p[1]));
            const bool in =
                std::isfinite(p[0]) && px >= 0 && py >= 0 && px < pattern.cols && py < pattern.rows;
            f.at<uchar>(y, x) = uchar(10 + (in ? (200 * pattern.at<uchar>(py, px)) / 255 : 0));
        }
    return f;
}

void run_case(cv::Size cam, int p, bool reference) {
    const geometry::Calibration calib = rig(cam);
    const cv::Mat map = plane_map(calib);
    fsi::FsiOptions o;
    o.period = p;
    const fsi::FsiSet set = fsi::make_fsi_set(1280, 720, o, patterns::Compensation{});
    core::Stopwatch sw;
    fsi::Accumulator acc(set);
    const std::vector<cv::Mat> coarse = fsi::render_coarse(set);
    double synth = 0;
    for (int i = 0; i < set.total_frames(); ++i) {
        core::Stopwatch s2;
        const cv::Mat pat = i < set.fsi_frames ? fsi::render_frame(set, i)
                                               : coarse[static_cast<size_t>(i - set.fsi_frames)];
        const cv::Mat f = frame_of(pat, map);
        synth += s2.elapsed_ms();
        acc.push(i, f);
    }
    const double push_ms = sw.elapsed_ms() - synth;
    const fsi::Spectra sp = acc.finish();
    // The OpenCL start and kernel build, which the CLI overlaps with the frame reading.
    sw.reset();
    fsi::prepare_opencl(set, sp.bits);
    const double prep_ms = sw.elapsed_ms();
    sw.reset();
    const double c0 = cpu_ms();
    const fsi::FsiResult res = fsi::decode(set, sp, calib, {}, decode::Device::Auto);
    const double ocl_ms = sw.elapsed_ms(), ocl_cpu = cpu_ms() - c0;
    long valid = 0;
    for (int y = 0; y < res.reason.rows; ++y)
        for (int x = 0; x < res.reason.cols; ++x)
            valid += res.reason.at<uchar>(y, x) == decode::kValid;
    std::printf("fsi-local %dx%d p=%2d: %5d patterns (seed's full-resolution FSI: %ld), "
                "coefficients %.0f MB, accumulate %.0f ms, OpenCL start+build %.0f ms, decode %.0f "
                "ms wall / %.0f ms cpu [",
                cam.width, cam.height, p, set.total_frames(), 2L * 1280 * 720, sp.bytes() / 1e6,
                push_ms, prep_ms, ocl_ms, ocl_cpu);
    for (const auto &st : res.times.stages)
        std::printf(" %s %.0f", st.first.c_str(), st.second);
    std::printf(" ] %s, %.1f%% valid", res.device.c_str(), 100.0 * valid / cam.area());
    if (reference) {
        // The reference on a band of rows, scaled to the whole image.
        const int rows = std::max(1, cam.height / 16);
        fsi::Spectra part;
        part.size = cv::Size(cam.width, rows);
        part.bits = sp.bits;
        part.planes = sp.planes;
        part.c16.resize(static_cast<size_t>(part.planes) * part.pixels());
        for (int q = 0; q < part.planes; ++q)
            std::copy_n(sp.c16.begin() + static_cast<long>(q * sp.pixels()), part.pixels(),
                        part.c16.begin() + static_cast<long>(q * part.pixels()));
        const fsi::PixelGeometry geo = fsi::pixel_geometry(set, sp, calib, {});
        fsi::PixelGeometry g2;
        g2.line = geo.line.rowRange(0, rows).clone();
        g2.coarse = geo.coarse.rowRange(0, rows).clone();
        std::vector<fsi::Spot> spots;
        sw.reset();
        const double r0 = cpu_ms();
        fsi::transform_reference(set, part, g2, {}, spots);
        std::printf(", reference transform %.0f ms wall / %.0f ms cpu (extrapolated from %d rows)",
                    sw.elapsed_ms() * cam.height / rows, (cpu_ms() - r0) * cam.height / rows, rows);
    }
    std::printf(", peak RSS %ld MB\n", core::peak_rss_kib() / 1024);
    std::fflush(stdout);
}

void cli_case() {
    namespace fs = std::filesystem;
    const fs::path dir = fs::temp_directory_path() / ("bench_fsi_" + std::to_string(getpid()));
    const geometry::Calibration calib = rig({640, 480});
    fs::create_directories(dir);
    geometry::save_calibration(calib, (dir / "calib.yaml").string());
    const cv::Mat map = plane_map(calib);
    const fsi::FsiSet set = fsi::make_fsi_set(1280, 720, fsi::FsiOptions{}, {});
    fsi::write_fsi_set(set, (dir / "pat").string());
    const std::vector<cv::Mat> coarse = fsi::render_coarse(set);
    std::vector<cv::Mat> frames;
    for (int i = 0; i < set.total_frames(); ++i)
        frames.push_back(frame_of(i < set.fsi_frames ? fsi::render_frame(set, i)
                                                     : coarse[size_t(i - set.fsi_frames)],
                                  map));
    io::write_frames((dir / "frames").string(), frames);
    frames.clear();
    std::vector<std::string> a = {"decode",
                                  "--patterns",
                                  (dir / "pat").string(),
                                  "--frames",
                                  (dir / "frames").string(),
                                  "--calib",
                                  (dir / "calib.yaml").string(),
                                  "--out",
                                  (dir / "out").string()};
    std::vector<char *> av;
    for (auto &s : a)
        av.push_back(s.data());
    core::Stopwatch sw;
    const double c0 = cpu_ms();
    const int rc = fsi::decode_main(int(av.size()), av.data());
    std::printf("CLI decode 640x480 p=16 (PNG frames read from disk): rc %d, %.0f ms wall, %.0f "
                "ms cpu (all threads); machine load average %.1f\n",
                rc, sw.elapsed_ms(), cpu_ms() - c0, load());
    fs::remove_all(dir);
    std::fflush(stdout);
}

// transform_opencl alone on synthetic spectra (uniform noise) with an epipolar line through the
// coarse point of every pixel, so every pixel finds a spot: min of 5 runs after a warm-up call.
void kernel_case(cv::Size cam, int p) {
    fsi::FsiOptions o;
    o.period = p;
    const fsi::FsiSet set = fsi::make_fsi_set(1280, 720, o, patterns::Compensation{});
    fsi::Spectra sp;
    sp.size = cam;
    sp.bits = 8;
    sp.planes = set.planes();
    sp.c16.resize(static_cast<size_t>(sp.planes) * sp.pixels());
    cv::RNG rng(1);
    for (auto &v : sp.c16)
        v = static_cast<int16_t>(rng.uniform(-200, 200));
    fsi::PixelGeometry geo;
    geo.line.create(cam, CV_32FC4);
    geo.coarse.create(cam, CV_32FC2);
    for (int y = 0; y < cam.height; ++y)
        for (int x = 0; x < cam.width; ++x) {
            const float cx = 300.f + 0.5f * float(x % 640), cy = 300.f + 0.2f * float(y % 480);
            geo.coarse.at<cv::Vec2f>(y, x) = cv::Vec2f(cx, cy);
            geo.line.at<cv::Vec4f>(y, x) = cv::Vec4f(0.05f, 1.f, -(cy + 0.05f * cx), 1.f);
        }
    std::vector<fsi::Spot> spots;
    std::string dev;
    fsi::transform_opencl(set, sp, geo, {}, spots, &dev);
    double wall = 1e30, cpu = 1e30;
    for (int r = 0; r < 5; ++r) {
        core::Stopwatch sw;
        const double c0 = cpu_ms();
        fsi::transform_opencl(set, sp, geo, {}, spots, &dev);
        wall = std::min(wall, sw.elapsed_ms());
        cpu = std::min(cpu, cpu_ms() - c0);
    }
    long found = 0;
    for (const fsi::Spot &q : spots)
        found += q.found;
    std::printf("kernel %dx%d p=%2d: transform_opencl min %.0f ms wall / %.0f ms cpu of 5, %.1f%% "
                "found (%s)\n",
                cam.width, cam.height, p, wall, cpu, 100.0 * found / cam.area(), dev.c_str());
    std::fflush(stdout);
}

template <typename F> void in_child(F f) {
    std::fflush(stdout);
    const pid_t pid = fork();
    if (pid == 0) {
        f();
        std::fflush(stdout);
        _exit(0);
    }
    int st = 0;
    waitpid(pid, &st, 0);
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0)
        std::printf("(case failed: status %d)\n", st);
}

} // namespace

int main(int argc, char **argv) {
    // Default: every case; FSI_BENCH_QUICK=1: 640x480 only. Arguments filter the cases:
    // `bench_fsi 640x480 16` runs that decode case only, `bench_fsi cli` the CLI case only,
    // `bench_fsi 1920x1200` both p of that camera, `bench_fsi kernel` transform_opencl alone on
    // synthetic spectra (640x480 p = 8, 16, 32 and 1920x1200 p = 16; not in the default run).
    const bool quick = std::getenv("FSI_BENCH_QUICK") != nullptr;
    const std::string want_cam = argc > 1 ? argv[1] : "";
    const int want_p = argc > 2 ? std::atoi(argv[2]) : 0;
    auto wanted = [&](cv::Size cam, int p) {
        if (want_cam.empty())
            return true;
        return want_cam == std::to_string(cam.width) + "x" + std::to_string(cam.height) &&
               (want_p == 0 || want_p == p);
    };
    if (want_cam == "kernel") {
        for (int p : {8, 16, 32})
            in_child([p] { kernel_case({640, 480}, p); });
        in_child([] { kernel_case({1920, 1200}, 16); });
        return 0;
    }
    if (want_cam.empty() || want_cam == "cli")
        in_child([] { cli_case(); });
    for (int p : {8, 16, 32})
        if (wanted({640, 480}, p))
            in_child([p] { run_case({640, 480}, p, true); });
    if (!quick)
        for (int p : {8, 16, 32})
            if (wanted({1920, 1200}, p))
                in_child([p] { run_case({1920, 1200}, p, p <= 16); });
    return 0;
}
