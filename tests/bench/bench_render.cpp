// Benchmark of the virtual scanner: precomputation and per-frame time of the standard scene at
// 640x480 and 1920x1200 (same field of view), opaque and translucent. Numbers only.
#include "render/renderer.hpp"

#include <opencv2/core/utility.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>

using namespace fringe::render;

namespace {

double ms_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

void bench(const char *label, cv::Size camera, double f, bool translucent, int frames,
           double mfp = 0.5, double direct = 0.4) {
    RigSpec s;
    s.camera = camera;
    s.camera_f = f;
    Scene scene = sphere_on_plane();
    if (translucent) {
        Material &m = scene.objects[1].material;
        m.kind = MaterialKind::Translucent;
        m.mean_free_path_mm = mfp;
        m.direct_fraction = direct;
    }
    const auto calib = make_rig(s);
    auto t0 = std::chrono::steady_clock::now();
    Renderer r(scene, calib, standard_options());
    const double pre = ms_since(t0);
    cv::Mat p(calib.projector.height, calib.projector.width, CV_8U);
    for (int y = 0; y < p.rows; ++y)
        for (int x = 0; x < p.cols; ++x)
            p.at<uchar>(y, x) = uchar(127.5 + 127 * std::cos(2 * CV_PI * x / 24.0));
    r.render(p, 0); // warm-up
    t0 = std::chrono::steady_clock::now();
    const std::clock_t c0 = std::clock();
    for (int i = 0; i < frames; ++i)
        r.render(p, i);
    const double per = ms_since(t0) / frames;
    const double cpu = 1000.0 * double(std::clock() - c0) / CLOCKS_PER_SEC / frames;
    // CPU time (all threads) is less sensitive than wall time to other load on the machine.
    std::printf("render %-28s %4dx%-4d  precompute %8.1f ms   frame %7.2f ms wall, %7.2f ms CPU"
                "   (%d threads)\n",
                label, camera.width, camera.height, pre, per, cpu, cv::getNumThreads());
}

} // namespace

int main() {
    bench("sphere-on-plane", {640, 480}, 1800, false, 40);
    bench("sphere-on-plane", {1920, 1200}, 5400, false, 10);
    bench("sphere-on-plane translucent", {640, 480}, 1800, true, 20);
    bench("translucent mfp 1.2 direct 0.3", {640, 480}, 1800, true, 20, 1.2, 0.3);
    return 0;
}
