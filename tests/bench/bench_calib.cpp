// Calibration timings on the virtual scanner: per-view processing (board detection, decoding of
// both axes, local homographies at every corner) and the calibration itself.
#include "calib/board.hpp"
#include "calib/calibrate.hpp"
#include "calib/capture_set.hpp"
#include "patterns/pattern_set.hpp"
#include "render/renderer.hpp"

#include <opencv2/calib3d.hpp>

#include <chrono>
#include <cstdio>
#include <exception>
#include <vector>

using namespace fringe;

namespace {

double now_s() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
        .count();
}

cv::Matx33d rot(double ax, double ay, double az) {
    const double k = CV_PI / 180;
    cv::Matx33d Rx, Ry, Rz;
    cv::Rodrigues(cv::Vec3d(ax * k, 0, 0), Rx);
    cv::Rodrigues(cv::Vec3d(0, ay * k, 0), Ry);
    cv::Rodrigues(cv::Vec3d(0, 0, az * k), Rz);
    return Rz * Ry * Rx;
}

} // namespace

int main() {
    try {
        const auto rig = render::standard_rig();
        const auto board = calib::parse_board("checker:11x8:6");
        const auto set = calib::make_calib_set(rig.projector.width, rig.projector.height);
        const auto pats = patterns::render_patterns(set);
        const double tilts[][3] = {{0, 0, 0},   {30, 0, 0},   {-30, 0, 0},    {0, 30, 0},
                                   {0, -30, 0}, {20, 20, 10}, {-20, 20, -10}, {20, -20, 5}};
        std::vector<calib::ViewData> views;
        double t_render = 0, t_process = 0;
        for (const auto &t : tilts) {
            render::Pose pose;
            pose.R = rot(t[0], t[1], t[2]);
            pose.t = cv::Vec3d(0, 0, 300) - pose.R * cv::Vec3d(30, 21, 0);
            render::Scene sc;
            sc.objects.push_back(render::make_checkerboard(3, 11, 8, 6, pose, 6));
            double t0 = now_s();
            render::RenderOptions o = render::standard_options();
            o.supersample = 2;
            render::Renderer r(sc, rig, o);
            io::FrameStack st;
            for (size_t i = 0; i < pats.size(); ++i)
                st.frames.push_back(r.render(pats[i], static_cast<int>(i)));
            t_render += now_s() - t0;
            t0 = now_s();
            views.push_back(calib::process_view("v", st, set, board, {}));
            t_process += now_s() - t0;
        }
        const double t0 = now_s();
        const auto res = calib::calibrate_views(views, board, cv::Size(1280, 720));
        const double t_cal = now_s() - t0;
        const size_t n = views.size();
        std::printf("calib: %zu views of %zu frames (640x480), 88 corners each\n", n, pats.size());
        std::printf("  render (virtual scanner)   %8.1f ms/view\n", 1e3 * t_render / n);
        std::printf("  process_view (detect, decode x+y, homographies) %8.1f ms/view\n",
                    1e3 * t_process / n);
        std::printf("  calibrate_views            %8.1f ms total\n", 1e3 * t_cal);
        std::printf("  rms camera %.3f px, projector %.3f px\n", res.camera_rms, res.projector_rms);
    } catch (const std::exception &e) {
        std::fprintf(stderr, "bench_calib: %s\n", e.what());
        return 1;
    }
    return 0;
}
