// report.json: the key table of host/src/decode/README.md ("report.json") against the keys that
// a psp decode (`fringe decode`), an fsi-local decode (the FSI front end, with a probe) and a scan
// on the sim bench actually write, and the "outputs" list against the files of each folder.
#include "fsi/cli.hpp"
#include "fsi/fsi_set.hpp"
#include "geometry/calibration.hpp"
#include "host/programs.hpp"
#include "io/frames.hpp"
#include "render/renderer.hpp"
#include "scan/job.hpp"
#include "scan/scanner.hpp"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <unistd.h>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

namespace fs = std::filesystem;
using namespace fringe;
using nlohmann::json;

namespace {
std::string g_bin, g_tmp;
const fs::path kRoot = fs::path(__FILE__).parent_path() / ".." / "..";

std::string slurp(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

// key -> "written by" of the README table.
std::map<std::string, std::string> documented_keys() {
    const std::string readme = slurp((kRoot / "host/src/decode/README.md").string());
    const size_t at = readme.find("\n### report.json\n");
    if (at == std::string::npos)
        fail_msg("host/src/decode/README.md has no \"### report.json\" section");
    const size_t end = readme.find("\n#", at + 2);
    std::istringstream in(readme.substr(at, end - at));
    std::map<std::string, std::string> keys;
    std::string line;
    while (std::getline(in, line)) {
        if (line.rfind("| `", 0) != 0)
            continue;
        const size_t k1 = line.find('`', 3);
        const size_t c2 = line.find('|', k1);
        const size_t c3 = line.find('|', c2 + 1);
        std::string who = line.substr(c2 + 1, c3 - c2 - 1);
        who = who.substr(who.find_first_not_of(' '));
        who = who.substr(0, who.find_last_not_of(' ') + 1);
        keys[line.substr(3, k1 - 3)] = who;
    }
    if (keys.size() < 10)
        fail_msg("README report.json table: only %zu keys read", keys.size());
    return keys;
}

// The keys a front end must write: the rows "every decode" and those `who` accepts.
std::set<std::string> expected(const std::map<std::string, std::string> &doc,
                               const std::set<std::string> &who) {
    std::set<std::string> out;
    for (const auto &[k, w] : doc)
        if (w == "every decode" || who.count(w))
            out.insert(k);
    return out;
}

void compare(const std::string &what, const std::string &dir, const std::set<std::string> &want) {
    const json rep = json::parse(slurp(dir + "/report.json"));
    std::set<std::string> got;
    for (auto it = rep.begin(); it != rep.end(); ++it)
        got.insert(it.key());
    for (const auto &k : want)
        if (!got.count(k))
            fail_msg("%s: report.json lacks the documented key \"%s\"", what.c_str(), k.c_str());
    for (const auto &k : got)
        if (!want.count(k))
            fail_msg("%s: report.json key \"%s\" is not in the README table", what.c_str(),
                     k.c_str());
    // "outputs": every listed file is there, and every file but report.json is listed.
    std::set<std::string> listed;
    for (const auto &f : rep["outputs"])
        listed.insert(f.get<std::string>());
    for (const auto &f : listed)
        if (!fs::exists(dir + "/" + f))
            fail_msg("%s: outputs names %s, which is not in the folder", what.c_str(), f.c_str());
    for (const auto &e : fs::directory_iterator(dir)) {
        std::string name = e.path().filename().string() + (e.is_directory() ? "/" : "");
        if (name != "report.json" && name != "phase_wrapped.png" && !listed.count(name))
            fail_msg("%s: %s is in the folder but not in outputs", what.c_str(), name.c_str());
    }
    assert_true(rep["point_count"].get<long>() > 0);
    assert_true(rep["pixels_by_reason"].contains("valid"));
    assert_true(rep["timings_ms"].is_object());
}

void psp_decode_writes_the_documented_keys(void **) {
    const auto doc = documented_keys();
    const std::string fix = (kRoot / "tests/fixtures/decode").string(), out = g_tmp + "/psp";
    const std::string cmd = g_bin + " decode --patterns " + fix + "/psp --frames " + fix +
                            "/psp --calib " + fix + "/calib.yaml --out " + out +
                            " --device cpu-ref >/dev/null";
    assert_int_equal(std::system(cmd.c_str()), 0);
    compare("psp decode", out, expected(doc, {"structured light"}));
}

void fsi_decode_writes_the_documented_keys(void **) {
    const auto doc = documented_keys();
    const fs::path dir = g_tmp + "/fsi";
    fs::create_directories(dir);
    render::RigSpec rs;
    rs.camera = {160, 120};
    rs.camera_f = 450;
    rs.projector = {128, 96};
    rs.projector_f = 400;
    const geometry::Calibration calib = render::make_rig(rs);
    geometry::save_calibration(calib, (dir / "calib.yaml").string());
    const std::string pdir = (dir / "pat").string(), fdir = (dir / "frames").string(),
                      odir = (dir / "out").string();
    std::vector<std::string> pa = {"patterns", "--method", "fsi-local", "--projector", "128x96",
                                   "--period", "8",        "--out",     pdir};
    std::vector<char *> av;
    for (auto &a : pa)
        av.push_back(a.data());
    assert_int_equal(fsi::patterns_main(int(av.size()), av.data()), 0);
    const fsi::FsiSet set = fsi::load_manifest(pdir);
    render::RenderOptions ro;
    const render::Renderer r(render::flat_plane(300.0), calib, ro);
    std::vector<cv::Mat> frames;
    for (int i = 0; i < set.total_frames(); ++i)
        frames.push_back(r.render(io::read_gray_png(pdir + "/" + set.files[size_t(i)]), i));
    io::write_frames(fdir, frames);
    std::vector<std::string> da = {"decode",
                                   "--patterns",
                                   pdir,
                                   "--frames",
                                   fdir,
                                   "--calib",
                                   (dir / "calib.yaml").string(),
                                   "--out",
                                   odir,
                                   "--probe",
                                   "80,60",
                                   "--device",
                                   "cpu-ref"};
    av.clear();
    for (auto &a : da)
        av.push_back(a.data());
    assert_int_equal(fsi::decode_main(int(av.size()), av.data()), 0);
    compare("fsi-local decode", odir,
            expected(doc, {"fsi, fsi-local", "fsi, fsi-local with `--probe`"}));
}

void scan_writes_the_documented_keys(void **) {
    const char *sim = "build/bin/fringe-trigger-sim";
    if (access(sim, X_OK) != 0)
        fail_msg("%s is not built (make build/bin/fringe-trigger-sim)", sim);
    const auto doc = documented_keys();
    scan::ScannerConfig cfg;
    cfg.sim_binary = sim;
    scan::Scanner scanner(cfg);
    scan::ScanEnv env = scanner.env();
    scan::ScanRequest req;
    req.exposure_us = 2000;
    req.device = "cpu-ref";
    req.out_dir = g_tmp + "/scan";
    const scan::ScanResult res = scan::run_scan(req, env, nullptr, nullptr);
    if (!res.ok)
        fail_msg("scan: %s", res.error.c_str());
    compare("scan", res.out_dir, expected(doc, {"scan"}));
}
} // namespace

int main(int, char **argv) {
    g_bin = fringe::test::cli_path(
        (fs::path(argv[0]).parent_path() / ".." / ".." / "bin" / "fringe").string());
    char tmpl[] = "/tmp/fringe-report-test-XXXXXX";
    const char *dir = mkdtemp(tmpl);
    if (!dir || !fs::exists(g_bin)) {
        std::fprintf(stderr, "test_report: cannot find %s or make a scratch directory\n",
                     g_bin.c_str());
        return 1;
    }
    g_tmp = dir;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(psp_decode_writes_the_documented_keys),
        cmocka_unit_test(fsi_decode_writes_the_documented_keys),
        cmocka_unit_test(scan_writes_the_documented_keys),
    };
    const int rc = cmocka_run_group_tests_name("report", tests, nullptr, nullptr);
    std::error_code ec;
    fs::remove_all(g_tmp, ec);
    return rc;
}
