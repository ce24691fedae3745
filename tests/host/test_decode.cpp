// `fringe decode` end to end on the fixtures: the outputs (PLY readable, pictures, report), the
// OpenCL/C++ agreement of whole scans, the fallback without OpenCL, and every kind of bad input
// (non-zero status and one line on stderr that names the file).
#include "core/error.hpp"
#include "host/programs.hpp"
#include "io/frames.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

namespace fs = std::filesystem;

namespace {
std::string g_bin; // the fringe binary
std::string g_tmp; // scratch directory
const std::string kFix = "tests/fixtures/decode/";

std::string slurp(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

struct Run {
    int rc;
    std::string out, err;
};
Run run(const std::string &args, const std::string &env = "") {
    const std::string o = g_tmp + "/stdout.txt", e = g_tmp + "/stderr.txt";
    const std::string cmd = env + " " + g_bin + " " + args + " >" + o + " 2>" + e;
    const int st = std::system(cmd.c_str());
    return {WIFEXITED(st) ? WEXITSTATUS(st) : 128, slurp(o), slurp(e)};
}

std::string decode_args(const std::string &pat, const std::string &frames, const std::string &calib,
                        const std::string &out) {
    return "decode --patterns " + pat + " --frames " + frames + " --calib " + calib + " --out " +
           out;
}

void decode_writes_every_output(void **) {
    for (const char *dev : {"cpu-ref", "opencl"}) {
        const std::string out = g_tmp + "/out-" + dev;
        const Run r = run(decode_args(kFix + "psp", kFix + "psp", kFix + "calib.yaml", out) +
                          " --device " + dev);
        if (r.rc != 0)
            fail_msg("%s: rc %d: %s", dev, r.rc, r.err.c_str());
        for (const char *f : {"cloud.ply", "depth.png", "depth16.png", "depth.tiff", "phase.png",
                              "quality.png", "reasons.png", "report.json"})
            if (!fs::exists(out + "/" + f))
                fail_msg("%s: %s missing", dev, f);
        const auto rep = nlohmann::json::parse(slurp(out + "/report.json"));
        assert_string_equal(rep["method"].get<std::string>().c_str(), "psp");
        const size_t n = rep["point_count"].get<size_t>();
        assert_true(n > 8000);
        assert_true(rep["peak_memory_kib"].get<long>() > 0);
        assert_true(rep["timings_ms"].contains("decode"));
        assert_true(rep["timings_ms"].contains("triangulate"));
        const std::string device = rep["device"].get<std::string>();
        assert_true(device.rfind(dev == std::string("opencl") ? "opencl" : "cpu-ref", 0) == 0);
        // One coded axis: the ray gap key is there, null.
        assert_true(rep.contains("ray_gap_px") && rep["ray_gap_px"].is_null());
        // PLY: the header announces n vertices of 31 bytes (x y z u v, rgb, intensity,
        // quality) and the body holds exactly that.
        const std::string ply = slurp(out + "/cloud.ply");
        const size_t end = ply.find("end_header\n");
        assert_true(end != std::string::npos);
        const std::string header = ply.substr(0, end);
        assert_non_null(std::strstr(header.c_str(), "format binary_little_endian 1.0"));
        assert_non_null(
            std::strstr(header.c_str(), ("element vertex " + std::to_string(n)).c_str()));
        assert_non_null(std::strstr(header.c_str(),
                                    "property float x\nproperty float y\nproperty float z\n"
                                    "property float u\nproperty float v\n"));
        assert_non_null(std::strstr(header.c_str(), "property float quality"));
        assert_int_equal(ply.size() - end - 11, n * 31);
        float z = 0;
        std::memcpy(&z, ply.data() + end + 11 + 8, 4);
        assert_true(z > 250 && z < 350); // mm: the fixture scene sits at 300 to 330 mm
        const cv::Mat d16 = cv::imread(out + "/depth16.png", cv::IMREAD_UNCHANGED);
        assert_int_equal(d16.type(), CV_16U);
        const cv::Mat dpic = cv::imread(out + "/depth.png", cv::IMREAD_UNCHANGED);
        assert_int_equal(dpic.type(), CV_8UC3);
    }
    // OpenCL and the C++ reference give the same cloud (within rounding).
    const auto a = nlohmann::json::parse(slurp(g_tmp + "/out-cpu-ref/report.json"));
    const auto b = nlohmann::json::parse(slurp(g_tmp + "/out-opencl/report.json"));
    const long na = a["point_count"].get<long>(), nb = b["point_count"].get<long>();
    assert_true(std::labs(na - nb) <= na / 500);
}

void auto_falls_back_without_opencl(void **) {
    const std::string out = g_tmp + "/out-noicd";
    const Run r = run(decode_args(kFix + "gray", kFix + "gray", kFix + "calib.yaml", out),
                      "OCL_ICD_VENDORS=/nonexistent OCL_ICD_FILENAMES=");
    if (r.rc != 0)
        fail_msg("rc %d: %s", r.rc, r.err.c_str());
    const auto rep = nlohmann::json::parse(slurp(out + "/report.json"));
    const std::string dev = rep["device"].get<std::string>();
    if (dev.find("cpu-ref (OpenCL unavailable") != 0)
        fail_msg("device '%s'", dev.c_str());
    const Run forced = run(decode_args(kFix + "gray", kFix + "gray", kFix + "calib.yaml", out) +
                               " --device opencl",
                           "OCL_ICD_VENDORS=/nonexistent OCL_ICD_FILENAMES=");
    assert_int_not_equal(forced.rc, 0);
    assert_non_null(std::strstr(forced.err.c_str(), "--device opencl"));
}

// A copy of a fixture set the test can break.
std::string copy_set(const std::string &name, const std::string &as) {
    const std::string dst = g_tmp + "/" + as;
    fs::remove_all(dst);
    fs::copy(kFix + name, dst, fs::copy_options::recursive);
    return dst;
}

void expect_one_line_error(const Run &r, const std::string &needle, const char *what) {
    size_t lines = 0;
    for (char c : r.err)
        lines += c == '\n';
    if (r.rc == 0 || lines != 1 || r.err.find(needle) == std::string::npos)
        fail_msg("%s: rc %d, %zu lines, expected '%s' in: %s", what, r.rc, lines, needle.c_str(),
                 r.err.c_str());
}

void bad_input_gives_one_clear_line(void **) {
    const std::string calib = kFix + "calib.yaml";
    const std::string out = g_tmp + "/out-bad";
    auto dec = [&](const std::string &set) { return run(decode_args(set, set, calib, out)); };
    {
        const std::string s = copy_set("psp", "missing");
        fs::remove(s + "/frame_0007.png");
        expect_one_line_error(dec(s), "frame_0007.png: missing frame", "missing frame");
    }
    {
        const std::string s = copy_set("psp", "extra");
        fs::copy(s + "/frame_0000.png", s + "/frame_0012.png");
        expect_one_line_error(dec(s), "frame_0012.png: extra frame", "extra frame");
    }
    {
        const std::string s = copy_set("psp", "size");
        cv::imwrite(s + "/frame_0003.png", cv::Mat(50, 60, CV_8U, cv::Scalar(9)));
        // Checked against the calibration from the header, before decoding: file and both sizes.
        expect_one_line_error(dec(s),
                              "frame_0003.png: frame is 60x50 but the calibrated camera (" + calib +
                                  ") is 128x96",
                              "wrong size");
    }
    {
        const std::string s = copy_set("psp", "depth");
        cv::imwrite(s + "/frame_0004.png", cv::Mat(96, 128, CV_16U, cv::Scalar(9)));
        expect_one_line_error(dec(s), "frame_0004.png: bit depth 16", "wrong bit depth");
    }
    {
        const std::string s = copy_set("psp", "colour");
        cv::imwrite(s + "/frame_0002.png", cv::Mat(96, 128, CV_8UC3, cv::Scalar(9, 9, 9)));
        expect_one_line_error(dec(s), "frame_0002.png: has 3 channels", "colour frame");
    }
    {
        const std::string s = copy_set("psp", "notpng");
        std::ofstream(s + "/frame_0001.png") << "hello";
        expect_one_line_error(dec(s), "frame_0001.png: not a PNG", "not a PNG");
    }
    {
        const std::string s = copy_set("psp", "truncated");
        const std::string png = slurp(s + "/frame_0005.png");
        std::ofstream(s + "/frame_0005.png", std::ios::binary) << png.substr(0, png.size() / 3);
        expect_one_line_error(dec(s), "frame_0005.png: unreadable PNG", "truncated PNG");
    }
    {
        // Whole, but one byte of the image data flipped: the chunk CRC catches it.
        const std::string s = copy_set("psp", "flipped");
        std::string png = slurp(s + "/frame_0003.png");
        const size_t idat = png.find("IDAT");
        assert_true(idat != std::string::npos);
        png[idat + 20] = char(png[idat + 20] ^ 0x10);
        std::ofstream(s + "/frame_0003.png", std::ios::binary) << png;
        expect_one_line_error(dec(s), "frame_0003.png: unreadable PNG (chunk CRC mismatch",
                              "corrupt PNG");
    }
    {
        const std::string s = copy_set("psp", "method");
        auto j = nlohmann::json::parse(slurp(s + "/manifest.json"));
        j["method"] = "spiral";
        std::ofstream(s + "/manifest.json") << j.dump();
        expect_one_line_error(dec(s), "manifest.json: unknown method \"spiral\"", "method");
    }
    {
        const std::string s = copy_set("psp", "version");
        auto j = nlohmann::json::parse(slurp(s + "/manifest.json"));
        j["version"] = 7;
        std::ofstream(s + "/manifest.json") << j.dump();
        expect_one_line_error(dec(s), "manifest.json: unsupported manifest version 7", "version");
    }
    {
        const std::string s = copy_set("psp", "nomanifest");
        fs::remove(s + "/manifest.json");
        expect_one_line_error(dec(s), "manifest.json: cannot open", "no manifest");
    }
    // Calibration: a missing node, a NaN, another projector.
    const std::string yaml = slurp(calib);
    auto bad_calib = [&](const std::string &name,
                         const std::function<std::string(std::string)> &f) {
        const std::string p = g_tmp + "/" + name + ".yaml";
        std::ofstream(p) << f(yaml);
        return run(decode_args(kFix + "psp", kFix + "psp", p, out));
    };
    {
        const Run r = bad_calib("nonode", [](std::string y) {
            const size_t a = y.find("projector_matrix");
            const size_t b = y.find("projector_distortion");
            return y.erase(a, b - a);
        });
        expect_one_line_error(r, "projector_matrix", "missing node");
        assert_non_null(std::strstr(r.err.c_str(), "nonode.yaml"));
    }
    {
        const Run r = bad_calib("nan", [](std::string y) {
            const size_t a = y.find("[", y.find("data:", y.find("camera_matrix")));
            const size_t b = y.find(",", a);
            return y.replace(a + 1, b - a - 1, " .nan");
        });
        expect_one_line_error(r, "nan.yaml", "NaN in a matrix");
    }
    {
        const Run r = run(decode_args(kFix + "psp", kFix + "psp", g_tmp + "/none.yaml", out));
        expect_one_line_error(r, "none.yaml", "missing calibration");
    }
    // Command line.
    expect_one_line_error(run("decode --patterns x"), "required", "missing options");
    expect_one_line_error(
        run(decode_args(kFix + "psp", kFix + "psp", calib, out) + " --device gpu"), "--device",
        "bad device");
}

void patterns_command_writes_a_set(void **) {
    const std::string dir = g_tmp + "/pat";
    Run r = run("patterns --method psp --projector 320x200 --out " + dir);
    if (r.rc != 0)
        fail_msg("rc %d: %s", r.rc, r.err.c_str());
    const auto j = nlohmann::json::parse(slurp(dir + "/manifest.json"));
    assert_int_equal(j["patterns"].size(), 12);
    const cv::Mat p =
        cv::imread(dir + "/" + j["patterns"][0].get<std::string>(), cv::IMREAD_UNCHANGED);
    assert_int_equal(p.cols, 320);
    assert_int_equal(p.type(), CV_8U);
    r = run("patterns --method ftp --period 10 --gamma 2.2 --projector 320x200 --out " + dir + "2");
    assert_int_equal(r.rc, 0);
    expect_one_line_error(run("patterns --method zigzag --projector 320x200 --out " + dir),
                          "unknown method \"zigzag\"", "bad method");
    expect_one_line_error(run("patterns --method psp --projector 320 --out " + dir), "WIDTHxHEIGHT",
                          "bad size");
    expect_one_line_error(
        run("patterns --method psp --periods 100,20 --projector 320x200 --out " + dir),
        "coarsest period", "bad periods");
    expect_one_line_error(
        run("patterns --method psp --algorithm 8step --steps 4 --projector 320x200 --out " + dir),
        "needs 8 steps", "bad steps");
}

} // namespace

int main(int, char **argv) {
    g_bin = fringe::test::cli_path(
        (fs::path(argv[0]).parent_path() / ".." / ".." / "bin" / "fringe").string());
    char tmpl[] = "/tmp/fringe-decode-test-XXXXXX";
    const char *dir = mkdtemp(tmpl);
    if (!dir || !fs::exists(g_bin)) {
        std::fprintf(stderr, "test_decode: cannot find %s or make a scratch directory\n",
                     g_bin.c_str());
        return 1;
    }
    g_tmp = dir;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(decode_writes_every_output),
        cmocka_unit_test(auto_falls_back_without_opencl),
        cmocka_unit_test(bad_input_gives_one_clear_line),
        cmocka_unit_test(patterns_command_writes_a_set),
    };
    const int rc = cmocka_run_group_tests_name("decode", tests, nullptr, nullptr);
    std::error_code ec;
    fs::remove_all(g_tmp, ec);
    return rc;
}
