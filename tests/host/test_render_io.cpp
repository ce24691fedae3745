// The virtual scanner's inputs and front end: scene JSON, PLY meshes, `fringe render`.
// Run from the repository root (as `make test` does): reads tests/scenes/.
#include "core/error.hpp"
#include "host/programs.hpp"
#include "geometry/calibration.hpp"
#include "render/renderer.hpp"
#include "render/scene.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using namespace fringe::render;

namespace {

std::string g_dir;  // scratch directory
std::string g_tool; // build/bin/fringe

std::string path_of(const std::string &name) {
    return g_dir + "/" + name;
}

void write_text(const std::string &path, const std::string &text) {
    std::ofstream f(path, std::ios::binary);
    f << text;
}

std::string read_text(const std::string &path) {
    std::ifstream f(path, std::ios::binary);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
}

geometry::Calibration small_rig() {
    RigSpec s;
    s.camera = {160, 120};
    s.camera_f = 450;
    s.projector = {320, 180};
    s.projector_f = 500;
    return make_rig(s);
}

bool error_contains(const std::function<void()> &f, const std::string &needle) {
    try {
        f();
    } catch (const Error &e) {
        if (std::string(e.what()).find(needle) != std::string::npos)
            return true;
        std::fprintf(stderr, "error '%s' lacks '%s'\n", e.what(), needle.c_str());
        return false;
    }
    std::fprintf(stderr, "no error (wanted '%s')\n", needle.c_str());
    return false;
}

// ---- Scene JSON -------------------------------------------------------------------------------

void test_scene_files_load(void **) {
    for (const char *f :
         {"sphere_on_plane.json", "board.json", "translucent_sphere.json", "mixed.json"}) {
        const std::string p = std::string("tests/scenes/") + f;
        Scene s = load_scene(p);
        assert_true(!s.objects.empty());
        validate_scene(s, p);
    }
    // The JSON standard scene is the built-in one.
    const geometry::Calibration c = small_rig();
    RenderOptions o;
    o.noise_sigma = 0;
    Renderer a(load_scene("tests/scenes/sphere_on_plane.json"), c, o);
    Renderer b(sphere_on_plane(), c, o);
    assert_true(cv::norm(a.truth().depth, b.truth().depth, cv::NORM_INF) == 0);
    assert_true(cv::norm(a.render_uniform(1), b.render_uniform(1), cv::NORM_INF) == 0);
    // The mixed scene: every object is seen.
    Renderer m(load_scene("tests/scenes/mixed.json"), c, o);
    for (int id = 1; id <= 4; ++id)
        assert_true(cv::countNonZero(m.truth().object_id == id) > 20);
}

void test_scene_json_round_trip(void **) {
    Scene s = sphere_on_plane();
    s.objects.push_back(
        make_checkerboard(5, 4, 3, 6, Pose{look_rotation({0.1, 0.2, 1}), {-10, -8, 290}}));
    Rectangle r;
    r.origin = {5, 5, 280};
    r.u_min = -3;
    r.u_max = 4;
    Object ro;
    ro.id = 9;
    ro.shape = r;
    ro.material.kind = MaterialKind::Translucent;
    ro.material.mean_free_path_mm = 0.7;
    ro.material.direct_fraction = 0.25;
    s.objects.push_back(ro);
    Object mo;
    mo.id = 11;
    Mesh mesh;
    mesh.vertices = {{-8, -8, 285.125}, {8, -8, 285}, {0, 8, 287.3}};
    mesh.faces = {{0, 1, 2}};
    mo.shape = mesh;
    s.objects.push_back(mo);
    const std::string text = scene_to_json(s);
    Scene t = parse_scene(text, "round-trip");
    assert_int_equal(t.objects.size(), s.objects.size());
    assert_true(scene_to_json(t) == text);
    const geometry::Calibration c = small_rig();
    RenderOptions o;
    o.noise_sigma = 0;
    Renderer a(s, c, o), b(t, c, o);
    assert_true(cv::norm(a.render_uniform(0.7), b.render_uniform(0.7), cv::NORM_INF) == 0);
}

void test_scene_json_errors(void **) {
    const std::string sphere = R"({"type": "sphere", "centre": [0, 0, 300], "radius": 5})";
    auto with = [](const std::string &obj) { return "{\"objects\": [" + obj + "]}"; };
    struct Case {
        std::string text, needle;
    } cases[] = {
        {"{not json", "invalid JSON"},
        {"[1, 2]", "JSON object"},
        {"{}", "missing array field 'objects'"},
        {"{\"objects\": []}", "empty"},
        {"{\"objects\": [], \"colour\": 1}", "unknown field 'colour'"},
        {with("5"), "objects[0]: must be an object"},
        {with(R"({"centre": [0, 0, 300]})"), "objects[0]: missing string field 'type'"},
        {with(R"({"type": "cube"})"), "objects[0].type: unknown shape 'cube'"},
        {with(R"({"type": "sphere", "centre": [0, 0, 300]})"), "missing field 'radius'"},
        {with(R"({"type": "sphere", "centre": [0, 0], "radius": 5})"),
         "centre: must be an array of 3"},
        {with(R"({"type": "sphere", "centre": [0, 0, 300], "radius": "5"})"),
         "radius: must be a number"},
        {with(R"({"type": "sphere", "centre": [0, 0, 300], "radius": -5})"),
         "radius: must be positive"},
        {with(R"({"type": "sphere", "centre": [0, 0, 300], "radius": 5, "radus": 1})"),
         "unknown field 'radus'"},
        {with(R"({"type": "sphere", "centre": [0, 0, 300], "radius": 5, "id": -2})"),
         "id: must not be negative"},
        {with(R"({"type": "sphere", "centre": [0, 0, 300], "radius": 5, "id": 1.5})"),
         "id: must be an integer"},
        {with(R"({"type": "plane", "point": [0, 0, 300], "normal": [0, 0, 0]})"),
         "normal: must be non-zero"},
        {with(
             R"({"type": "rectangle", "origin": [0, 0, 300], "u_axis": [1, 0, 0], "v_axis": [1, 1, 0], "u_range": [0, 1], "v_range": [0, 1]})"),
         "orthogonal"},
        {with(
             R"({"type": "rectangle", "origin": [0, 0, 300], "u_axis": [1, 0, 0], "v_axis": [0, 1, 0], "u_range": [1, 0], "v_range": [0, 1]})"),
         "min < max"},
        {with(R"({"type": "rectangle", "pose": {"t": [0, 0, 300]}, "size": [0, 1]})"),
         "size: must be positive"},
        {with(
             R"({"type": "rectangle", "pose": {"t": [0, 0, 300], "R": [[1, 0, 0], [0, 2, 0], [0, 0, 1]]}, "size": [1, 1]})"),
         "not a rotation"},
        {with(
             R"({"type": "rectangle", "pose": {"t": [0, 0, 300], "rvec": [0, 0, 0], "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "size": [1, 1]})"),
         "only one of"},
        {with(
             R"({"type": "checkerboard", "inner_corners": [1, 6], "square_mm": 7, "pose": {"t": [0, 0, 300]}})"),
         "inner_corners: must be two integers >= 2"},
        {with(R"({"type": "checkerboard", "inner_corners": [9, 6], "square_mm": 7})"),
         "missing field 'pose'"},
        {with(
             R"({"type": "checkerboard", "inner_corners": [9, 6], "square_mm": 7, "light_albedo": 3, "pose": {"t": [0, 0, 300]}})"),
         "dark_albedo and light_albedo must be in [0, 1]"},
        {with(R"({"type": "mesh"})"), "missing string field 'ply'"},
        {with(R"({"type": "mesh", "vertices": [[0, 0, 1]], "faces": [[0, 0, 1]]})"),
         "faces[0]: indices must be integers in [0, 1)"},
        {with(R"({"type": "mesh", "vertices": [[0, 0]], "faces": [[0, 0, 0]]})"),
         "vertices[0]: must be [x, y, z]"},
        {with(R"({"type": "mesh", "ply": "a.ply", "vertices": [[0, 0, 1]], "faces": [[0, 0, 0]]})"),
         "not both"},
        {with(R"({"type": "mesh", "ply": "nowhere.ply"})"), "nowhere.ply: cannot open PLY file"},
        {with(
             R"({"type": "sphere", "centre": [0, 0, 300], "radius": 5, "material": {"albedo": 2}})"),
         "albedo must be in [0, 1]"},
        {with(
             R"({"type": "sphere", "centre": [0, 0, 300], "radius": 5, "material": {"type": "glass"}})"),
         "unknown material 'glass'"},
        {with(
             R"({"type": "sphere", "centre": [0, 0, 300], "radius": 5, "material": {"type": "translucent"}})"),
         "missing field 'mean_free_path_mm'"},
        {with(
             R"({"type": "sphere", "centre": [0, 0, 300], "radius": 5, "material": {"type": "translucent", "mean_free_path_mm": 0, "direct_fraction": 0.5}})"),
         "mean_free_path_mm must be in (0, 1000]"},
        {with(
             R"({"type": "sphere", "centre": [0, 0, 300], "radius": 5, "material": {"mean_free_path_mm": 1}})"),
         "need \"type\": \"translucent\""},
        {with(
             R"({"type": "sphere", "centre": [0, 0, 300], "radius": 5, "material": {"checker": {"square_mm": -1}}})"),
         "square_mm must be positive"},
    };
    for (const Case &c : cases) {
        assert_true(error_contains([&] { parse_scene(c.text, "s.json", g_dir); }, c.needle));
        assert_true(error_contains([&] { parse_scene(c.text, "s.json", g_dir); }, "s.json"));
    }
    (void)sphere;
    assert_true(error_contains([&] { load_scene(path_of("missing.json")); },
                               "missing.json: cannot open scene file"));
}

// ---- PLY --------------------------------------------------------------------------------------

std::string binary_quad_ply(bool with_extra, bool truncate, int bad_index = -1) {
    std::string h = "ply\nformat binary_little_endian 1.0\nelement vertex 4\n"
                    "property double x\nproperty double y\nproperty double z\n";
    if (with_extra)
        h += "property float nx\nproperty uchar red\n";
    h += "element face 1\nproperty list uchar uint vertex_indices\n";
    if (with_extra)
        h += "property int flags\n";
    h += "end_header\n";
    std::string b = h;
    const double v[4][3] = {{-20, -20, 0}, {20, -20, 0}, {20, 20, 0}, {-20, 20, 0}};
    for (const auto &p : v) {
        b.append(reinterpret_cast<const char *>(p), sizeof p);
        if (with_extra) {
            const float nx = 0;
            const unsigned char red = 7;
            b.append(reinterpret_cast<const char *>(&nx), 4);
            b.append(reinterpret_cast<const char *>(&red), 1);
        }
    }
    b.push_back(char(4)); // a quad: fanned into two triangles
    const unsigned idx[4] = {0, 1, 2, unsigned(bad_index >= 0 ? bad_index : 3)};
    b.append(reinterpret_cast<const char *>(idx), sizeof idx);
    if (with_extra) {
        const int flags = 1;
        b.append(reinterpret_cast<const char *>(&flags), 4);
    }
    if (truncate)
        b.resize(b.size() - 3);
    return b;
}

void test_ply(void **) {
    write_text(path_of("quad.ply"), binary_quad_ply(true, false));
    Mesh m = load_ply(path_of("quad.ply"));
    assert_int_equal(m.vertices.size(), 4);
    assert_int_equal(m.faces.size(), 2);
    assert_true(m.vertices[2] == cv::Vec3d(20, 20, 0));
    write_text(path_of("quad_plain.ply"), binary_quad_ply(false, false));
    assert_int_equal(load_ply(path_of("quad_plain.ply")).faces.size(), 2);
    const std::string ascii = "ply\r\nformat ascii 1.0\r\nelement vertex 3\r\nproperty float x\r\n"
                              "property float y\r\nproperty float z\r\nelement face 1\r\n"
                              "property list uchar int vertex_index\r\nend_header\r\n"
                              "0 0 0\r\n1 0 0\r\n0 1 0\r\n3 0 1 2\r\n";
    write_text(path_of("tri.ply"), ascii);
    assert_int_equal(load_ply(path_of("tri.ply")).faces.size(), 1);

    // A mesh in a scene renders where it should: the quad at z = 290, 40 mm wide.
    const std::string scene = R"({"objects": [{"type": "mesh", "id": 3, "ply": "quad.ply",
        "pose": {"t": [0, 0, 290]}}]})";
    write_text(path_of("quad_scene.json"), scene);
    Renderer r(load_scene(path_of("quad_scene.json")), small_rig());
    assert_int_equal(r.truth().object_id.at<int>(60, 80), 3);
    assert_true(std::fabs(r.truth().depth.at<float>(60, 80) - 290) < 1e-3);
    assert_int_equal(r.truth().object_id.at<int>(2, 2), -1); // the quad is 62 px wide at f 450

    struct Case {
        std::string name, text, needle;
    } cases[] = {
        {"notply.ply", "hello\n", "not a PLY file"},
        {"noend.ply", "ply\nformat ascii 1.0\nelement vertex 1\n", "no end_header"},
        {"noformat.ply", "ply\nelement vertex 0\nend_header\n", "no format line"},
        {"be.ply", "ply\nformat binary_big_endian 1.0\nend_header\n", "big_endian"},
        {"badtype.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n",
         "bad property"},
        {"noxyz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
         "lacks x, y or z"},
        {"short.ply", binary_quad_ply(false, true), "unexpected end of file"},
        {"badidx.ply", binary_quad_ply(false, false, 9), "index 9 out of range"},
        {"nofaces.ply",
         "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
         "property float z\nend_header\n1 2 3\n",
         "no faces"},
        {"badnum.ply",
         "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
         "property float z\nend_header\n1 zz 3\n",
         "bad number 'zz'"},
        {"nan.ply",
         "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
         "property float z\nend_header\n1 nan 3\n",
         "not finite"},
    };
    for (const Case &c : cases) {
        write_text(path_of(c.name), c.text);
        assert_true(error_contains([&] { load_ply(path_of(c.name)); }, c.needle));
        assert_true(error_contains([&] { load_ply(path_of(c.name)); }, c.name));
    }
    assert_true(error_contains([&] { load_ply(path_of("absent.ply")); }, "cannot open"));
}

// ---- fringe render ------------------------------------------------------------------------------

// Runs the CLI; returns the exit status, stderr in `err`.
int run_tool(const std::string &args, std::string &err) {
    const std::string errf = path_of("stderr.txt");
    const std::string cmd = g_tool + " render " + args + " >/dev/null 2>" + errf;
    const int rc = std::system(cmd.c_str());
    err = read_text(errf);
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
}

void write_patterns(const std::string &dir, cv::Size proj, int count) {
    std::string cmd = "mkdir -p '" + dir + "'";
    assert_int_equal(std::system(cmd.c_str()), 0);
    nlohmann::json j;
    j["method"] = "test";
    j["projector"] = {{"width", proj.width}, {"height", proj.height}};
    j["patterns"] = nlohmann::json::array();
    for (int i = 0; i < count; ++i) {
        cv::Mat p(proj, CV_8U);
        for (int y = 0; y < proj.height; ++y)
            for (int x = 0; x < proj.width; ++x)
                p.at<uchar>(y, x) = uchar(127.5 + 127 * std::cos(2 * CV_PI * (x / 16.0 + i / 3.0)));
        char name[32];
        std::snprintf(name, sizeof name, "pat_%02d.png", i);
        cv::imwrite(dir + "/" + name, p);
        j["patterns"].push_back(name);
    }
    write_text(dir + "/manifest.json", j.dump());
}

void test_cli(void **) {
    if (access(g_tool.c_str(), X_OK) != 0) {
        std::fprintf(stderr, "%s not built\n", g_tool.c_str());
        fail();
    }
    std::string err;
    // The standard rig, written and read back.
    const std::string rig = path_of("rig.yml");
    assert_int_equal(run_tool("--write-rig " + rig, err), 0);
    geometry::Calibration c = geometry::load_calibration(rig);
    assert_true(cv::norm(cv::Mat(c.T), cv::Mat(standard_rig().T)) < 1e-12);

    // A small rig keeps this fast.
    const geometry::Calibration small = small_rig();
    const std::string small_path = path_of("small.yml");
    geometry::save_calibration(small, small_path);
    const std::string pats = path_of("pats");
    write_patterns(pats, {small.projector.width, small.projector.height}, 3);
    const std::string out = path_of("out");
    assert_int_equal(run_tool("--scene sphere-on-plane --calib " + small_path + " --patterns " +
                                  pats + " --out " + out + " --noise 0.5 --seed 3 --bits 16",
                              err),
                     0);
    for (const char *f : {"frame_0000.png", "frame_0001.png", "frame_0002.png", "truth_depth.tiff",
                          "truth_proj_x.tiff", "truth_proj_y.tiff", "truth_lit.png", "truth.json"})
        assert_int_equal(access((out + "/" + f).c_str(), R_OK), 0);
    assert_true(access((out + "/frame_0003.png").c_str(), F_OK) != 0);
    cv::Mat f0 = cv::imread(out + "/frame_0000.png", cv::IMREAD_UNCHANGED);
    assert_int_equal(f0.type(), CV_16U);
    assert_int_equal(f0.cols, 160);
    cv::Mat depth = cv::imread(out + "/truth_depth.tiff", cv::IMREAD_UNCHANGED);
    assert_int_equal(depth.type(), CV_32F);
    // The same render in process gives the same frames and truth: exactly with this build's CLI,
    // within rounding when FRINGE_BIN names another build (the native CLI of an emulated test).
    const bool same_build = std::getenv("FRINGE_BIN") == nullptr;
    RenderOptions o;
    o.noise_sigma = 0.5;
    o.seed = 3;
    o.bits = 16;
    Renderer r(sphere_on_plane(), small, o);
    cv::Mat p1 = cv::imread(pats + "/pat_01.png", cv::IMREAD_UNCHANGED);
    assert_true(cv::norm(r.render(p1, 1), cv::imread(out + "/frame_0001.png", cv::IMREAD_UNCHANGED),
                         cv::NORM_INF) <= (same_build ? 0 : 2));
    cv::Mat diff = cv::abs(depth - r.truth().depth); // NaN nowhere: the plane fills the view
    double mx;
    cv::minMaxLoc(diff, nullptr, &mx);
    assert_true(mx <= (same_build ? 0 : 1e-3));
    nlohmann::json tj = nlohmann::json::parse(read_text(out + "/truth.json"));
    assert_true(tj["frames"] == 3);
    assert_true(tj["scene"]["objects"].size() == 2);

    // A JSON scene with the standard rig's patterns of the wrong size: a clear error.
    struct Case {
        std::string args, needle;
    } cases[] = {
        {"", "missing --scene"},
        {"--scene sphere-on-plane --out " + out, "missing --patterns"},
        {"--scene sphere-on-plane --patterns " + pats, "missing --out"},
        {"--scene sphere-on-plane --patterns " + pats + " --out " + out + " --bogus 1",
         "unknown option '--bogus'"},
        {"--scene sphere-on-plane --patterns " + pats + " --out " + out + " --noise",
         "--noise: missing value"},
        {"--scene sphere-on-plane --patterns " + pats + " --out " + out + " --noise abc",
         "--noise: 'abc' is not a number"},
        {"--scene sphere-on-plane --patterns " + pats + " --out " + out + " --bits 12",
         "--bits: must be 8 or 16"},
        {"--scene sphere-on-plane --patterns " + pats + " --out " + out + " --gamma -1",
         "projector_gamma"},
        {"--scene sphere-on-plane --calib " + small_path + " --patterns " + pats + " --out " + out +
             " --noise -1",
         "noise_sigma"},
        {"--scene " + path_of("nope.json") + " --calib " + small_path + " --patterns " + pats +
             " --out " + out,
         "nope.json: cannot open scene file"},
        {"--scene sphere-on-plane --calib " + path_of("nope.yml") + " --patterns " + pats +
             " --out " + out,
         "nope.yml: cannot open calibration file"},
        {"--scene sphere-on-plane --calib " + small_path + " --patterns " + path_of("nodir") +
             " --out " + out,
         "manifest.json: cannot open pattern manifest"},
        // The standard rig's projector is 1280x720, the patterns are 320x180.
        {"--scene sphere-on-plane --patterns " + pats + " --out " + out,
         "projector is 320x180 but the calibration's projector is 1280x720"},
    };
    for (const Case &k : cases) {
        const int rc = run_tool(k.args, err);
        if (rc == 0 || err.find(k.needle) == std::string::npos) {
            std::fprintf(stderr, "args '%s': rc %d, stderr '%s' (wanted '%s')\n", k.args.c_str(),
                         rc, err.c_str(), k.needle.c_str());
            fail();
        }
        // One line.
        assert_true(err.find('\n') == err.size() - 1);
    }

    // Broken manifests and patterns.
    const std::string bad = path_of("badpats");
    write_patterns(bad, {small.projector.width, small.projector.height}, 2);
    const std::string common = "--scene sphere-on-plane --calib " + small_path + " --patterns " +
                               bad + " --out " + path_of("out2");
    write_text(bad + "/manifest.json", "{\"projector\": {\"width\": 320, \"height\": 180}}");
    assert_true(run_tool(common, err) != 0 &&
                err.find("missing array 'patterns'") != std::string::npos);
    write_text(bad + "/manifest.json", "{\"patterns\": [\"pat_00.png\"]}");
    assert_true(run_tool(common, err) != 0 && err.find("'projector'") != std::string::npos);
    write_text(bad + "/manifest.json", "{\"projector\": {\"width\": 320, \"height\": 180}, "
                                       "\"patterns\": [\"gone.png\"]}");
    assert_true(run_tool(common, err) != 0 &&
                err.find("gone.png: pattern file not found") != std::string::npos);
    write_text(bad + "/manifest.json", "{\"projector\": {\"width\": 320, \"height\": 180}, "
                                       "\"patterns\": [\"junk.png\"]}");
    write_text(bad + "/junk.png", "not a png");
    assert_true(run_tool(common, err) != 0 &&
                err.find("junk.png: not a PNG file") != std::string::npos);
    cv::imwrite(bad + "/small.png", cv::Mat(10, 10, CV_8U, cv::Scalar(1)));
    write_text(bad + "/manifest.json", "{\"projector\": {\"width\": 320, \"height\": 180}, "
                                       "\"patterns\": [\"small.png\"]}");
    assert_true(run_tool(common, err) != 0 &&
                err.find("small.png: pattern is 10x10") != std::string::npos);
    cv::imwrite(bad + "/rgb.png", cv::Mat(180, 320, CV_8UC3, cv::Scalar(1, 2, 3)));
    write_text(bad + "/manifest.json", "{\"projector\": {\"width\": 320, \"height\": 180}, "
                                       "\"patterns\": [\"rgb.png\"]}");
    assert_true(run_tool(common, err) != 0 && err.find("grayscale") != std::string::npos);
    write_text(bad + "/manifest.json", "{\"projector\": {\"width\": 320, \"height\": 180}, ");
    assert_true(run_tool(common, err) != 0 && err.find("invalid JSON") != std::string::npos);
    assert_true(access(path_of("out2").c_str(), F_OK) != 0); // nothing written on bad input
    // Help works.
    assert_int_equal(run_tool("--help", err), 0);
}

} // namespace

int main(int argc, char **argv) {
    (void)argc;
    char tmpl[] = "/tmp/fringe-test-render-io-XXXXXX";
    if (!mkdtemp(tmpl))
        return 1;
    g_dir = tmpl;
    std::string self = argv[0];
    const size_t slash = self.find_last_of('/');
    const std::string dir = slash == std::string::npos ? "." : self.substr(0, slash);
    g_tool = fringe::test::cli_path(dir + "/../../bin/fringe"); // build/tests/host -> build/bin
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_scene_files_load),
        cmocka_unit_test(test_scene_json_round_trip),
        cmocka_unit_test(test_scene_json_errors),
        cmocka_unit_test(test_ply),
        cmocka_unit_test(test_cli),
    };
    const int rc = cmocka_run_group_tests_name("render-io", tests, nullptr, nullptr);
    const std::string cmd = "rm -rf '" + g_dir + "'";
    if (std::system(cmd.c_str()) != 0)
        std::fprintf(stderr, "could not remove %s\n", g_dir.c_str());
    return rc;
}
