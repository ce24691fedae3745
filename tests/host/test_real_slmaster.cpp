// A real capture from another tool, end to end: SLMaster's monocular scan of a plaster relief
// (12-step phase, 32 periods of 60 px, 6 complementary Gray images without inverse, 1280x1024
// camera, 1920x1024 projector; ../shared/real/slmaster-mono/README.md). `fringe import` describes
// it in place and converts its calibration; the decode is checked for what can honestly be
// asserted without ground truth: the depth range, coverage of the lit relief (the lit region
// taken from the raw frames, not from the decoder), a smooth and monotone projector column, no
// isolated gross outliers, and the same cloud from the OpenCL and the C++ paths.
//
// The data is not in the repository: the test reads $FRINGE_REAL_DIR/slmaster-mono (default
// ../shared/real beside the repository) and FAILS when it is missing.
#include "core/error.hpp"
#include "decode/pipeline.hpp"
#include "geometry/calibration.hpp"
#include "host/programs.hpp"
#include "io/frames.hpp"
#include "patterns/pattern_set.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
namespace fs = std::filesystem;

namespace {
std::string g_bin, g_tmp, g_data, g_set;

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
Run run(const std::string &args) {
    const std::string o = g_tmp + "/stdout.txt", e = g_tmp + "/stderr.txt";
    const int st = std::system((g_bin + " " + args + " >" + o + " 2>" + e).c_str());
    return {WIFEXITED(st) ? WEXITSTATUS(st) : 128, slurp(o), slurp(e)};
}

std::string frames_dir() {
    return g_data + "/L";
}

// Imports once (the first test that needs the set).
const std::string &imported() {
    if (g_set.empty()) {
        const std::string out = g_tmp + "/set";
        const Run r = run("import slmaster --frames " + frames_dir() + " --calib " + g_data +
                          "/caliInfo.yml --config " + g_data + "/monocularCameraConfig.json" +
                          " --out " + out);
        if (r.rc != 0)
            fail_msg("import: rc %d: %s", r.rc, r.err.c_str());
        g_set = out;
    }
    return g_set;
}

double percentile(std::vector<double> v, double p) {
    if (v.empty())
        return NAN;
    const size_t k = std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5));
    std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
    return v[k];
}

void import_describes_the_capture_in_place(void **) {
    const std::string set = imported();
    const auto j = nlohmann::json::parse(slurp(set + "/manifest.json"));
    assert_string_equal(j["method"].get<std::string>().c_str(), "gray-psp");
    assert_int_equal(j["projector"]["width"].get<int>(), 1920);
    assert_int_equal(j["projector"]["height"].get<int>(), 1024);
    assert_int_equal(j["levels"][0]["steps"].get<int>(), 12);
    assert_true(j["levels"][0]["period"].get<double>() == 60.0);
    assert_int_equal(j["gray"][0]["bits"].get<int>(), 6);
    assert_int_equal(j["gray"][0]["unit"].get<int>(), 30);
    assert_false(j["gray"][0]["inverse"].get<bool>());
    // Their image i is shifted by 2 pi i / 12 from a phase offset of -pi: our step 0 (shift 0)
    // is their image 6; the Gray images keep their order.
    const auto &fr = j["frames"];
    assert_int_equal(fr.size(), 18);
    assert_string_equal(fr[0]["file"].get<std::string>().c_str(), "6.bmp");
    assert_string_equal(fr[0]["role"].get<std::string>().c_str(), "level 0 step 0");
    assert_string_equal(fr[6]["file"].get<std::string>().c_str(), "0.bmp");
    assert_string_equal(fr[12]["file"].get<std::string>().c_str(), "12.bmp");
    assert_string_equal(fr[17]["role"].get<std::string>().c_str(), "gray 0 bit 5");
    // Nothing of the capture is copied.
    for (const auto &e : fs::directory_iterator(set))
        assert_true(e.path().extension() != ".bmp");
    // The calibration, node by node (M1 -> camera_matrix, Tlp -> T, S -> camera size).
    const auto c = geometry::load_calibration(set + "/calib.yml");
    assert_int_equal(c.camera.width, 1280);
    assert_int_equal(c.camera.height, 1024);
    assert_int_equal(c.projector.width, 1920);
    assert_true(std::fabs(c.camera.K(0, 0) - 1754.1123627841946) < 1e-9);
    assert_true(std::fabs(c.projector.K(0, 2) - 990.32167330402626) < 1e-9);
    assert_true(std::fabs(c.T[0] - -108.18012009065924) < 1e-9);
    assert_true(std::fabs(c.R(0, 2) - 0.089680113989308669) < 1e-12);
    assert_true(std::fabs(c.projector.dist[4] - 3.4566274542907882) < 1e-12);
}

struct Decoded {
    decode::Reconstruction r;
    double ms = 0;
};

Decoded decode_with(decode::Device device, const patterns::PatternSet &set,
                    const io::FrameStack &frames, const geometry::Calibration &calib) {
    const auto t0 = std::chrono::steady_clock::now();
    Decoded d;
    d.r = decode::reconstruct(set, frames, calib, device);
    d.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return d;
}

void decode_gives_the_relief(void **) {
    const std::string set_dir = imported();
    const auto set = patterns::load_manifest(set_dir);
    const auto calib = geometry::load_calibration(set_dir + "/calib.yml");
    io::FrameCheck check;
    check.camera = cv::Size(calib.camera.width, calib.camera.height);
    const int count = patterns::expected_frames(set, "slmaster");
    const io::FrameStack frames =
        io::load_frames(frames_dir(), count, {set.frame_files, set.ignored_files}, check);
    assert_int_equal(frames.bits, 8);

    // The lit region from the raw phase images alone: a fringe swing (peak-to-peak over the 12
    // shifts) above 30 DN, an eighth of the 8-bit range, opened by a 5x5 window so that isolated
    // bright specks do not count.
    const int W = frames.size().width, H = frames.size().height;
    cv::Mat lo(H, W, CV_8U, cv::Scalar(255)), hi(H, W, CV_8U, cv::Scalar(0));
    for (int k = 0; k < 12; ++k) {
        cv::min(lo, frames.frames[static_cast<size_t>(k)], lo);
        cv::max(hi, frames.frames[static_cast<size_t>(k)], hi);
    }
    cv::Mat lit = (hi - lo) > 30;
    cv::morphologyEx(lit, lit, cv::MORPH_OPEN, cv::Mat::ones(5, 5, CV_8U));

    const Decoded ref = decode_with(decode::Device::CpuRef, set, frames, calib);
    const Decoded cl = decode_with(decode::Device::OpenCL, set, frames, calib);
    const cv::Mat &px = ref.r.decoded.proj_x;
    auto valid = [&](const decode::Reconstruction &r, int y, int x) {
        return std::isfinite(r.points.at<cv::Vec3f>(y, x)[2]);
    };

    size_t n_lit = 0, lit_valid = 0, n_valid = 0;
    std::vector<double> z;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const bool v = valid(ref.r, y, x);
            n_valid += v;
            if (lit.at<unsigned char>(y, x)) {
                ++n_lit;
                lit_valid += v;
            }
            if (v)
                z.push_back(ref.r.points.at<cv::Vec3f>(y, x)[2]);
        }
    const double coverage = static_cast<double>(lit_valid) / std::max<size_t>(n_lit, 1);
    const double p1 = percentile(z, 0.01), p50 = percentile(z, 0.5), p99 = percentile(z, 0.99);

    // The smoothness figures are taken on the lit relief: beyond it the frame shows a dim
    // background surface at about 1.3 m seen at grazing incidence (the frame's left border),
    // whose depth changes by ~15 mm per pixel and whose projector column runs backwards; it is
    // a consistent surface, not noise, and the filters keep it (bounded by lit_valid below).
    auto relief = [&](int y, int x) { return lit.at<unsigned char>(y, x) && valid(ref.r, y, x); };
    // Projector column along rows: the relief never folds, so it increases with the camera
    // column; neighbour jumps of more than 3 projector pixels (about 2 camera pixels of this rig)
    // are unwrapping errors, or the relief's deep cuts (the pupil's rim, the eye's corner: about
    // 200 pairs, all on those walls, where both sides are decoded).
    size_t pairs = 0, decreasing = 0, jumps = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x + 1 < W; ++x) {
            const float a = px.at<float>(y, x), b = px.at<float>(y, x + 1);
            if (!relief(y, x) || !relief(y, x + 1))
                continue;
            ++pairs;
            decreasing += b < a - 0.5f;
            jumps += std::fabs(b - a) > 3.0f;
        }
    size_t vpairs = 0, vjumps = 0;
    for (int y = 0; y + 1 < H; ++y)
        for (int x = 0; x < W; ++x) {
            if (!relief(y, x) || !relief(y + 1, x))
                continue;
            ++vpairs;
            vjumps += std::fabs(px.at<float>(y + 1, x) - px.at<float>(y, x)) > 3.0f;
        }

    // Gross outliers (on the relief): a point more than 10 mm from the median of the valid points
    // of its 7x7 neighbourhood (the relief's steepest slopes change depth by well under 10 mm over
    // 3 pixels, about 1.2 mm at 0.73 m); isolated: fewer than 3 valid neighbours in that window.
    size_t gross = 0, isolated = 0;
    std::vector<double> nb;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            if (!relief(y, x))
                continue;
            nb.clear();
            for (int dy = -3; dy <= 3; ++dy)
                for (int dx = -3; dx <= 3; ++dx) {
                    const int yy = y + dy, xx = x + dx;
                    if ((dy || dx) && yy >= 0 && yy < H && xx >= 0 && xx < W &&
                        valid(ref.r, yy, xx))
                        nb.push_back(ref.r.points.at<cv::Vec3f>(yy, xx)[2]);
                }
            if (nb.size() < 3) {
                ++isolated;
                continue;
            }
            std::nth_element(nb.begin(), nb.begin() + static_cast<long>(nb.size() / 2), nb.end());
            gross += std::fabs(ref.r.points.at<cv::Vec3f>(y, x)[2] - nb[nb.size() / 2]) > 10.0;
        }

    // OpenCL against the C++ reference.
    size_t differ = 0, both = 0;
    double worst = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const bool a = valid(ref.r, y, x), b = valid(cl.r, y, x);
            differ += a != b;
            if (a && b) {
                ++both;
                const cv::Vec3f d =
                    ref.r.points.at<cv::Vec3f>(y, x) - cl.r.points.at<cv::Vec3f>(y, x);
                worst = std::max(worst, static_cast<double>(cv::norm(d)));
            }
        }

    std::printf("slmaster: %zu valid points; lit relief %zu px, %.2f %% of it decoded; z p1 %.1f "
                "p50 %.1f p99 %.1f mm\n",
                n_valid, n_lit, 100 * coverage, p1, p50, p99);
    std::printf("slmaster: projector column along rows: %zu of %zu pairs decrease by > 0.5 px, "
                "%zu jump > 3 px; down columns %zu of %zu jump\n",
                decreasing, pairs, jumps, vjumps, vpairs);
    std::printf("slmaster: on the relief %zu points > 10 mm off their 7x7 median, %zu isolated; "
                "%zu valid points off the relief\n",
                gross, isolated, n_valid - lit_valid);
    std::printf("slmaster: OpenCL (%s) vs C++: %zu pixels decided differently, max |dp| %.2e mm "
                "over %zu; decode+triangulate %.0f ms (C++), %.0f ms (OpenCL)\n",
                cl.r.device.c_str(), differ, worst, both, ref.ms, cl.ms);

    assert_true(n_lit > 150000); // the relief fills about a fifth of the frame
    assert_true(coverage > 0.97);
    // Most valid points are on the lit relief: the decode does not invent surface in the dark.
    assert_true(lit_valid > 0.97 * n_valid);
    // The capture tool's own check: z 695..774 mm at p1..p99 (without lens distortion).
    assert_true(p1 > 680 && p1 < 710);
    assert_true(p99 > 760 && p99 < 790);
    assert_true(p50 > p1 && p50 < p99);
    assert_true(decreasing < pairs / 2000);
    assert_true(jumps < pairs / 500);
    assert_true(vjumps < vpairs / 1000);
    assert_true(gross < n_valid / 2000);
    assert_true(isolated < n_valid / 2000);
    assert_true(differ < n_valid / 1000);
    assert_true(worst < 0.05);
}

// The CLI on the imported set: exit 0, the report's figures, the pictures.
void cli_decode_of_the_imported_set(void **) {
    const std::string set = imported();
    const std::string out = g_tmp + "/decoded";
    const Run r = run("decode --patterns " + set + " --frames " + frames_dir() + " --calib " + set +
                      "/calib.yml --out " + out);
    if (r.rc != 0)
        fail_msg("decode: rc %d: %s", r.rc, r.err.c_str());
    const auto rep = nlohmann::json::parse(slurp(out + "/report.json"));
    assert_string_equal(rep["method"].get<std::string>().c_str(), "gray-psp");
    assert_int_equal(rep["frames"].get<int>(), 18);
    assert_true(rep["point_count"].get<size_t>() > 180000);
    std::printf("slmaster: fringe decode: %zu points, total %.0f ms (decode %.0f ms) on %s\n",
                rep["point_count"].get<size_t>(), rep["total_ms"].get<double>(),
                rep["timings_ms"]["decode"].get<double>(),
                rep["device"].get<std::string>().c_str());
    for (const char *f : {"cloud.ply", "depth.png", "depth.tiff", "reasons.png"})
        assert_true(fs::exists(out + "/" + f));
}

} // namespace

int main(int, char **argv) {
    g_bin =
        test::cli_path((fs::path(argv[0]).parent_path() / ".." / ".." / "bin" / "fringe").string());
    const char *env = std::getenv("FRINGE_REAL_DIR");
    const fs::path root =
        fs::absolute(fs::path(__FILE__)).parent_path().parent_path().parent_path();
    g_data =
        (env && *env ? fs::path(env) : root / ".." / "shared" / "real").string() + "/slmaster-mono";
    if (!fs::exists(g_data + "/L/0.bmp") || !fs::exists(g_data + "/caliInfo.yml")) {
        std::fprintf(stderr,
                     "test_real_slmaster: the real capture is missing: %s (L/0.bmp ... 17.bmp, "
                     "caliInfo.yml); set FRINGE_REAL_DIR to the folder that holds slmaster-mono\n",
                     g_data.c_str());
        return 1;
    }
    char tmpl[] = "/tmp/fringe-slmaster-XXXXXX";
    const char *dir = mkdtemp(tmpl);
    if (!dir || !fs::exists(g_bin)) {
        std::fprintf(stderr, "test_real_slmaster: cannot find %s or make a scratch directory\n",
                     g_bin.c_str());
        return 1;
    }
    g_tmp = dir;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(import_describes_the_capture_in_place),
        cmocka_unit_test(decode_gives_the_relief),
        cmocka_unit_test(cli_decode_of_the_imported_set),
    };
    const int rc = cmocka_run_group_tests_name("real_slmaster", tests, nullptr, nullptr);
    std::error_code ec;
    fs::remove_all(g_tmp, ec);
    return rc;
}
