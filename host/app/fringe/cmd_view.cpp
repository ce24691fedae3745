// `fringe view`: a shaded picture of a point cloud (PLY) from an oblique virtual camera.
#include "command.hpp"

#include "core/options.hpp"

#include "core/error.hpp"
#include "eval/evaluate.hpp"
#include "eval/view.hpp"
#include "io/atomic.hpp"

#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <cstdlib>
#include <string>

namespace {

using fringe::Error;

const char *kUsage = "usage: fringe view --cloud cloud.ply --out view.png [--size WxH]\n"
                     "                   [--yaw DEG] [--pitch DEG]\n"
                     "Writes a shaded picture of the cloud seen from a virtual camera turned\n"
                     "about the cloud's centre (defaults: 800x600, yaw 30, pitch 20).\n";

double number(const std::string &opt, const std::string &v) {
    return fringe::options::number(opt, v);
}

int run(int argc, char **argv) {
    std::string cloud, out;
    fringe::eval::ViewOptions opt;
    for (int i = 1; i < argc; i++) {
        std::string a = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc)
                throw Error(a + " needs a value");
            return argv[++i];
        };
        if (a == "--help" || a == "-h") {
            std::fputs(kUsage, stdout);
            return 0;
        } else if (a == "--cloud") {
            cloud = value();
        } else if (a == "--out") {
            out = value();
        } else if (a == "--yaw") {
            opt.yaw_deg = number(a, value());
        } else if (a == "--pitch") {
            opt.pitch_deg = number(a, value());
        } else if (a == "--size") {
            std::string v = value();
            int w = 0, h = 0;
            char x = 0;
            if (std::sscanf(v.c_str(), "%d%c%d", &w, &x, &h) != 3 || x != 'x' || w < 16 || h < 16 ||
                w > 8192 || h > 8192)
                throw Error("--size: '" + v + "' is not WxH (16..8192)");
            opt.size = cv::Size(w, h);
        } else {
            throw Error("unknown option '" + a + "' (see fringe view --help)");
        }
    }
    if (cloud.empty() || out.empty())
        throw Error("need --cloud FILE and --out FILE.png");
    const auto pts = fringe::eval::read_ply_points(cloud);
    if (pts.empty())
        throw Error(cloud + ": no points");
    // Encoded by the extension and written with every error checked (no OpenCV message).
    fringe::io::write_image(out, fringe::eval::render_cloud_view(pts, opt));
    return 0;
}

fringe::cli::Registration reg("view", "shaded picture of a point cloud", run);

} // namespace
