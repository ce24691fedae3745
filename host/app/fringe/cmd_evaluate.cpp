// `fringe evaluate`: accuracy of a point cloud against the truth of a rendered scene.
#include "command.hpp"

#include "core/options.hpp"

#include "core/error.hpp"
#include "eval/evaluate.hpp"
#include "io/outputs.hpp"
#include "geometry/calibration.hpp"
#include "render/renderer.hpp"
#include "render/scene.hpp"
#include "scan/bench.hpp"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

namespace {

using fringe::Error;

const char *kUsage =
    "usage: fringe evaluate --cloud cloud.ply (--truth RENDER_DIR/truth.json | --scene S)\n"
    "                       [--calib calib.yml] [--outlier MM] [--json FILE]\n"
    "\n"
    "Compares a cloud (camera frame, mm) with the scene it was rendered from: per object the\n"
    "signed distance to the true surface (positive toward the camera, negative = too deep),\n"
    "RMS, worst point, completeness over the lit pixels that see the object, and the fitted\n"
    "diameter of spheres.\n"
    "  --truth FILE   truth.json written by `fringe render` (holds the scene)\n"
    "  --scene S      a scene JSON file, sphere-on-plane or flat-plane\n"
    "  --calib FILE   the rig the frames were rendered with (default: the standard rig)\n"
    "  --bench-rig WxH  the sim bench's rig for a WxH camera (clouds scanned through fringed)\n"
    "  --outlier MM   distance counted as an outlier (default 0.5)\n"
    "  --json FILE    also write the report as JSON\n";

fringe::render::Scene scene_from_truth(const std::string &path) {
    std::ifstream in(path);
    if (!in)
        throw Error(path + ": cannot open");
    std::stringstream ss;
    ss << in.rdbuf();
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(ss.str());
    } catch (const std::exception &e) {
        throw Error(path + ": not JSON (" + e.what() + ")");
    }
    if (!j.contains("scene"))
        throw Error(path + ": no \"scene\" node");
    return fringe::render::parse_scene(j["scene"].dump(), path + ": scene");
}

int run(int argc, char **argv) {
    std::string cloud, truth, scene_arg, calib_path, json_out, bench;
    double outlier = 0.5;
    for (int i = 1; i < argc; i++) {
        std::string a = argv[i];
        auto value = [&](const char *name) -> std::string {
            if (i + 1 >= argc)
                throw Error(std::string(name) + " needs a value");
            return argv[++i];
        };
        if (a == "--help" || a == "-h") {
            std::fputs(kUsage, stdout);
            return 0;
        } else if (a == "--cloud") {
            cloud = value("--cloud");
        } else if (a == "--truth") {
            truth = value("--truth");
        } else if (a == "--scene") {
            scene_arg = value("--scene");
        } else if (a == "--calib") {
            calib_path = value("--calib");
        } else if (a == "--bench-rig") {
            bench = value("--bench-rig");
        } else if (a == "--json") {
            json_out = value("--json");
        } else if (a == "--outlier") {
            const std::string v = value("--outlier");
            outlier = fringe::options::number("--outlier", v);
            if (!(outlier > 0))
                throw Error("--outlier: '" + v + "' is not a positive number");
        } else {
            throw Error("unknown option '" + a + "' (see fringe evaluate --help)");
        }
    }
    if (cloud.empty())
        throw Error("missing --cloud FILE");
    if (truth.empty() == scene_arg.empty())
        throw Error("give exactly one of --truth FILE and --scene S");
    fringe::render::Scene scene;
    if (!truth.empty())
        scene = scene_from_truth(truth);
    else if (scene_arg == "sphere-on-plane")
        scene = fringe::render::sphere_on_plane();
    else if (scene_arg == "flat-plane")
        scene = fringe::render::flat_plane(fringe::render::kStandardSphereZ);
    else
        scene = fringe::render::load_scene(scene_arg);
    if (!calib_path.empty() && !bench.empty())
        throw Error("give at most one of --calib and --bench-rig");
    fringe::geometry::Calibration calib = fringe::render::standard_rig();
    if (!calib_path.empty()) {
        calib = fringe::geometry::load_calibration(calib_path);
    } else if (!bench.empty()) {
        int w = 0, h = 0;
        char x = 0;
        if (std::sscanf(bench.c_str(), "%d%c%d", &w, &x, &h) != 3 || x != 'x' || w < 16 || h < 16 ||
            w > 8192 || h > 8192)
            throw Error("--bench-rig: '" + bench + "' is not WxH (16..8192)");
        calib = fringe::scan::bench_rig(w, h);
    }
    const auto points = fringe::eval::read_ply_points(cloud);
    const auto report = fringe::eval::evaluate(points, scene, calib, outlier);
    std::fputs(fringe::eval::report_text(report).c_str(), stdout);
    if (!json_out.empty()) {
        fringe::io::write_text(json_out, fringe::eval::report_json(report)); // checked to the close
    }
    return 0;
}

fringe::cli::Registration reg("evaluate", "accuracy of a cloud against a rendered scene's truth",
                              run);

} // namespace
