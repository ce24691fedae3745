// `fringe render`: the virtual scanner. Renders the camera frames of a scene for a pattern set
// and a calibration, with the ground truth; or writes the standard rig's calibration.
#include "command.hpp"

#include "core/options.hpp"

#include "core/error.hpp"
#include "core/json_text.hpp"
#include "geometry/calibration.hpp"
#include "io/atomic.hpp"
#include "io/bounded_read.hpp"
#include "io/frames.hpp"
#include "io/outputs.hpp"
#include "patterns/pattern_set.hpp"
#include "render/renderer.hpp"
#include "render/scene.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <future>
#include <fstream>
#include <sstream>

namespace {

using fringe::Error;
namespace fs = std::filesystem;

const char *kUsage =
    "usage: fringe render --scene SCENE.json|sphere-on-plane|flat-plane --calib calib.yml\n"
    "                     --patterns DIR --out DIR [options]\n"
    "       fringe render --write-rig calib.yml\n"
    "\n"
    "Renders DIR/frame_0000.png ... (frame i = capture of pattern i of the manifest) and the\n"
    "ground truth: truth_depth.tiff (32-bit float z, mm, NaN where nothing), truth_proj_x.tiff,\n"
    "truth_proj_y.tiff (projector coordinate of each pixel centre), truth_lit.png, truth.json.\n"
    "\n"
    "options:\n"
    "  --calib FILE            rig calibration (default: the standard rig)\n"
    "  --noise S               read noise sigma, DN (default 1)\n"
    "  --shot-noise E          shot noise with E electrons per DN (default off)\n"
    "  --gamma G               projector gamma (default 1)\n"
    "  --ambient A             ambient light, fraction of full projector white (default 0.02)\n"
    "  --gain G                full scale fraction for albedo 1 under white (default 0.85)\n"
    "  --defocus-projector S   projector blur sigma, projector pixels (default 0)\n"
    "  --defocus-camera S      camera blur sigma, camera pixels (default 0)\n"
    "  --supersample N         N x N samples per pixel (default 3)\n"
    "  --bits 8|16             frame bit depth (default 8)\n"
    "  --seed N                noise seed (default 1)\n"
    "  --write-rig FILE        write the standard rig calibration and exit\n";

double parse_double(const char *opt, const char *s) {
    return fringe::options::number(opt, s);
}

long long parse_int(const char *opt, const char *s) {
    return fringe::options::integer(opt, s);
}

std::vector<std::string> read_manifest(const std::string &dir, cv::Size &projector) {
    const std::string path = dir + "/manifest.json";
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(fringe::patterns::read_manifest_text(path, "pattern manifest"));
    } catch (const nlohmann::json::exception &e) {
        throw Error(path + ": invalid JSON (" + std::string(e.what()) + ")");
    }
    if (!j.is_object())
        throw Error(path + ": manifest must be a JSON object");
    if (!j.contains("projector") || !j["projector"].is_object())
        throw Error(path + ": missing object 'projector' {\"width\", \"height\"}");
    const auto &p = j["projector"];
    for (const char *k : {"width", "height"})
        if (!p.contains(k) || !p[k].is_number_integer() || p[k].get<long long>() <= 0 ||
            p[k].get<long long>() > 100000)
            throw Error(path + ": projector." + k + " must be a positive integer");
    projector = {p["width"].get<int>(), p["height"].get<int>()};
    if (!j.contains("patterns") || !j["patterns"].is_array())
        throw Error(path + ": missing array 'patterns'");
    std::vector<std::string> files;
    for (size_t i = 0; i < j["patterns"].size(); ++i) {
        const auto &e = j["patterns"][i];
        if (!e.is_string() || e.get<std::string>().empty())
            throw Error(path + ": patterns[" + std::to_string(i) + "] must be a file name");
        // The one rule of every manifest reader: plain names inside the manifest's folder.
        fringe::io::check_plain_name(e.get<std::string>(), path + ": pattern file name");
        files.push_back(e.get<std::string>());
    }
    if (files.empty())
        throw Error(path + ": 'patterns' is empty");
    return files;
}

int run_render(int argc, char **argv) {
    std::string scene_arg, calib_path, patterns_dir, out_dir, write_rig;
    fringe::render::RenderOptions opt = fringe::render::standard_options();
    for (int i = 1; i < argc; ++i) {
        const char *a = argv[i];
        if (!std::strcmp(a, "--help") || !std::strcmp(a, "-h")) {
            std::fputs(kUsage, stdout);
            return 0;
        }
        if (std::strncmp(a, "--", 2) != 0)
            throw Error(std::string("unexpected argument '") + a + "' (see fringe render --help)");
        if (i + 1 >= argc)
            throw Error(std::string(a) + ": missing value (see fringe render --help)");
        const char *v = argv[++i];
        if (!std::strcmp(a, "--scene"))
            scene_arg = v;
        else if (!std::strcmp(a, "--calib"))
            calib_path = v;
        else if (!std::strcmp(a, "--patterns"))
            patterns_dir = v;
        else if (!std::strcmp(a, "--out"))
            out_dir = v;
        else if (!std::strcmp(a, "--write-rig"))
            write_rig = v;
        else if (!std::strcmp(a, "--noise"))
            opt.noise_sigma = parse_double(a, v);
        else if (!std::strcmp(a, "--shot-noise"))
            opt.electrons_per_dn = parse_double(a, v);
        else if (!std::strcmp(a, "--gamma"))
            opt.projector_gamma = parse_double(a, v);
        else if (!std::strcmp(a, "--ambient"))
            opt.ambient = parse_double(a, v);
        else if (!std::strcmp(a, "--gain"))
            opt.gain = parse_double(a, v);
        else if (!std::strcmp(a, "--defocus-projector"))
            opt.projector_defocus = parse_double(a, v);
        else if (!std::strcmp(a, "--defocus-camera"))
            opt.camera_defocus = parse_double(a, v);
        else if (!std::strcmp(a, "--supersample")) {
            long long n = parse_int(a, v);
            if (n < 1 || n > 16)
                throw Error("--supersample: must be in 1..16");
            opt.supersample = int(n);
        } else if (!std::strcmp(a, "--bits")) {
            long long b = parse_int(a, v);
            if (b != 8 && b != 16)
                throw Error(std::string("--bits: must be 8 or 16, got '") + v + "'");
            opt.bits = int(b);
        } else if (!std::strcmp(a, "--seed")) {
            long long s = parse_int(a, v);
            if (s < 0)
                throw Error("--seed: must not be negative");
            opt.seed = static_cast<std::uint64_t>(s);
        } else
            throw Error(std::string("unknown option '") + a + "' (see fringe render --help)");
    }

    if (!write_rig.empty()) {
        if (!scene_arg.empty() || !patterns_dir.empty() || !out_dir.empty())
            throw Error("--write-rig takes no --scene, --patterns or --out");
        fringe::geometry::save_calibration(fringe::render::standard_rig(), write_rig);
        return 0;
    }
    if (scene_arg.empty())
        throw Error("missing --scene (a JSON file, sphere-on-plane or flat-plane)");
    if (patterns_dir.empty())
        throw Error("missing --patterns DIR");
    if (out_dir.empty())
        throw Error("missing --out DIR");
    fringe::render::validate_options(opt);

    const fringe::geometry::Calibration calib =
        calib_path.empty() ? fringe::render::standard_rig()
                           : fringe::geometry::load_calibration(calib_path);
    fringe::render::Scene scene;
    if (scene_arg == "sphere-on-plane")
        scene = fringe::render::sphere_on_plane();
    else if (scene_arg == "flat-plane")
        scene = fringe::render::flat_plane(fringe::render::kStandardSphereZ);
    else
        scene = fringe::render::load_scene(scene_arg);

    cv::Size proj;
    const std::vector<std::string> files = read_manifest(patterns_dir, proj);
    if (proj.width != calib.projector.width || proj.height != calib.projector.height)
        throw Error(patterns_dir + "/manifest.json: projector is " + std::to_string(proj.width) +
                    "x" + std::to_string(proj.height) + " but the calibration's projector is " +
                    std::to_string(calib.projector.width) + "x" +
                    std::to_string(calib.projector.height));
    // Read every pattern first so a bad file fails before anything is written.
    std::vector<cv::Mat> patterns;
    for (const std::string &f : files) {
        const std::string path = patterns_dir + "/" + f;
        if (!fs::exists(path))
            throw Error(path + ": pattern file not found");
        // Bounded, regular files only; one channel, 8 or 16 bits (io/frames.hpp).
        cv::Mat p = fringe::io::read_gray_png(path);
        if (p.cols != proj.width || p.rows != proj.height)
            throw Error(path + ": pattern is " + std::to_string(p.cols) + "x" +
                        std::to_string(p.rows) + ", the manifest says " +
                        std::to_string(proj.width) + "x" + std::to_string(proj.height));
        patterns.push_back(p);
    }

    // Written aside and moved into place whole: a failure leaves no partial folder.
    fringe::io::OutputDir out(out_dir);
    const std::string dir = out.path();

    fringe::render::Renderer renderer(scene, calib, opt);
    // Frame i is encoded and written while frame i + 1 renders.
    std::future<void> writing;
    const auto finish_write = [&] {
        if (writing.valid())
            writing.get(); // rethrows the writer's fringe::Error
    };
    for (size_t i = 0; i < patterns.size(); ++i) {
        char name[32];
        std::snprintf(name, sizeof name, "frame_%04zu.png", i);
        cv::Mat frame = renderer.render(patterns[i], int(i));
        patterns[i].release();
        finish_write();
        writing = std::async(std::launch::async, [path = dir + "/" + name, frame] {
            fringe::io::write_image(path, frame);
        });
    }
    finish_write();
    const fringe::render::GroundTruth &t = renderer.truth();
    fringe::io::write_image(dir + "/truth_depth.tiff", t.depth);
    std::vector<cv::Mat> pxy;
    cv::split(t.projector, pxy);
    fringe::io::write_image(dir + "/truth_proj_x.tiff", pxy[0]);
    fringe::io::write_image(dir + "/truth_proj_y.tiff", pxy[1]);
    fringe::io::write_image(dir + "/truth_lit.png", t.lit);

    nlohmann::json j;
    j["scene"] = nlohmann::json::parse(fringe::render::scene_to_json(scene));
    j["scene_source"] = scene_arg;
    j["calibration"] = calib_path.empty() ? "standard rig" : calib_path;
    j["frames"] = patterns.size();
    j["camera"] = {{"width", calib.camera.width}, {"height", calib.camera.height}};
    j["options"] = {{"supersample", opt.supersample},
                    {"projector_gamma", opt.projector_gamma},
                    {"ambient", opt.ambient},
                    {"gain", opt.gain},
                    {"exposure", opt.exposure},
                    {"inverse_square", opt.inverse_square},
                    {"projector_defocus", opt.projector_defocus},
                    {"camera_defocus", opt.camera_defocus},
                    {"noise_sigma", opt.noise_sigma},
                    {"electrons_per_dn", opt.electrons_per_dn},
                    {"bits", opt.bits},
                    {"seed", opt.seed}};
    j["truth"] = {{"depth", "truth_depth.tiff"},
                  {"projector_x", "truth_proj_x.tiff"},
                  {"projector_y", "truth_proj_y.tiff"},
                  {"lit", "truth_lit.png"},
                  {"hit_pixels", cv::countNonZero(t.object_id >= 0)},
                  {"lit_pixels", cv::countNonZero(t.lit)}};
    fringe::io::write_text(dir + "/truth.json", fringe::json_text(j, 2) + "\n");
    out.commit();
    return 0;
}

fringe::cli::Registration
    reg("render", "virtual scanner: render frames of a scene for a pattern set", run_render);

} // namespace
