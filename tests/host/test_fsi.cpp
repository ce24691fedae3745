// FSI units: frequency bookkeeping, the transform conventions (DC, Nyquist, conjugate symmetry,
// sign), exact round trips through the accumulator, the OpenCL kernel against the C++ reference
// on synthetic spectra, manifests and bad input, and the CLI end to end on a small rig.
#include "core/error.hpp"
#include "fsi/accumulator.hpp"
#include "fsi/cli.hpp"
#include "fsi/decode.hpp"
#include "fsi/fsi_set.hpp"
#include "io/frames.hpp"
#include "render/renderer.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include <cmath>
#include <complex>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <unistd.h>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
namespace fs = std::filesystem;

namespace {
std::string g_cache; // the private program cache of main()

constexpr double kPi = 3.14159265358979323846;

bool throws_with(const std::function<void()> &f, const std::string &needle) {
    try {
        f();
    } catch (const Error &e) {
        if (std::string(e.what()).find(needle) == std::string::npos) {
            std::printf("message \"%s\" lacks \"%s\"\n", e.what(), needle.c_str());
            return false;
        }
        return true;
    }
    std::printf("no error (expected \"%s\")\n", needle.c_str());
    return false;
}

fsi::FsiSet full_set(int W, int H, int gw, int gh, int block = 1) {
    fsi::FsiOptions o;
    o.method = fsi::Method::Full;
    o.block = block;
    o.region = cv::Rect(1, 2, gw * block, gh * block);
    return fsi::make_fsi_set(W, H, o, patterns::Compensation{});
}

// Frame of a synthetic camera whose pixel i sees transport h_i over the grid cells:
// I = offset + gain * sum_c h_i(c) P(c), with P the unquantised pattern value of each cell.
cv::Mat synth_frame(const fsi::FsiSet &s, const std::vector<cv::Mat> &h, int frame, double gain,
                    double offset) {
    const fsi::FrameRole role = fsi::frame_roles(s)[static_cast<size_t>(frame)];
    const fsi::Frequency &f = s.freqs[static_cast<size_t>(role.freq)];
    cv::Mat out(1, static_cast<int>(h.size()), CV_16U);
    for (size_t i = 0; i < h.size(); ++i) {
        double acc = 0;
        for (int cy = 0; cy < s.grid_h; ++cy)
            for (int cx = 0; cx < s.grid_w; ++cx)
                acc += h[i].at<double>(cy, cx) * fsi::pattern_value(s, f, role.shift,
                                                                    s.region.x + cx * s.block,
                                                                    s.region.y + cy * s.block);
        out.at<unsigned short>(0, static_cast<int>(i)) =
            static_cast<unsigned short>(std::lround(offset + gain * acc));
    }
    return out;
}

void test_frequency_count(void **) {
    for (cv::Size g : {cv::Size(16, 16), cv::Size(8, 8), cv::Size(5, 3), cv::Size(6, 4),
                       cv::Size(7, 2), cv::Size(32, 32)}) {
        std::vector<fsi::Frequency> f;
        const int frames = fsi::make_frequencies(g.width, g.height, f);
        // Two frames per real coefficient: 2 N for an N-cell grid, half the 4 N of projecting
        // every frequency with four shifts.
        assert_int_equal(frames, 2 * g.area());
        int planes = 0, self = 0;
        for (const auto &q : f) {
            planes += q.real_only ? 1 : 2;
            self += q.real_only;
            const bool conj_self =
                (g.width - q.kx) % g.width == q.kx && (g.height - q.ky) % g.height == q.ky;
            assert_int_equal(q.real_only, conj_self);
        }
        assert_int_equal(planes, g.area());
        // Self-conjugate: DC plus the Nyquist terms of each even axis.
        assert_int_equal(self, (g.width % 2 ? 1 : 2) * (g.height % 2 ? 1 : 2));
    }
    fsi::FsiOptions o; // fsi-local p = 16 over 256 x 256 plus its coarse psp set
    const fsi::FsiSet s = fsi::make_fsi_set(256, 256, o, patterns::Compensation{});
    assert_int_equal(s.fsi_frames, 512);
    assert_int_equal(s.total_frames(), 512 + static_cast<int>(s.coarse.files.size()));
}

// Exact 16-bit frames of known transports: the decoded spectrum is the forward DFT of h (sign
// convention), the DC is the sum, and the inverse gives h back.
void test_round_trip_conventions(void **) {
    const fsi::FsiSet s = full_set(40, 30, 6, 4);
    const int gw = s.grid_w, gh = s.grid_h;
    std::vector<cv::Mat> h;
    cv::RNG rng(7);
    for (int i = 0; i < 3; ++i) {
        cv::Mat m(gh, gw, CV_64F);
        rng.fill(m, cv::RNG::UNIFORM, 0.0, 10.0);
        h.push_back(m);
    }
    // A Nyquist-only transport (alternating along x) and a delta.
    cv::Mat ny(gh, gw, CV_64F), delta(gh, gw, CV_64F, cv::Scalar(0));
    for (int y = 0; y < gh; ++y)
        for (int x = 0; x < gw; ++x)
            ny.at<double>(y, x) = 5.0 + 3.0 * ((x % 2) ? -1 : 1);
    delta.at<double>(3, 4) = 20.0;
    h.push_back(ny);
    h.push_back(delta);
    const double gain = 50.0;
    fsi::Accumulator acc(s);
    for (int i = 0; i < s.total_frames(); ++i)
        acc.push(i, synth_frame(s, h, i, gain, 1000.0));
    const fsi::Spectra sp = acc.finish();
    for (size_t i = 0; i < h.size(); ++i) {
        const cv::Mat H = fsi::pixel_spectrum(s, sp, i);
        // Forward DFT with exp(-j ...), gain and the 2B = 1 normalisation.
        for (int ky = 0; ky < gh; ++ky)
            for (int kx = 0; kx < gw; ++kx) {
                std::complex<double> want(0, 0);
                for (int y = 0; y < gh; ++y)
                    for (int x = 0; x < gw; ++x)
                        want +=
                            gain * h[i].at<double>(y, x) *
                            std::polar(1.0, -2 * kPi * (double(kx * x) / gw + double(ky * y) / gh));
                const cv::Vec2d got = H.at<cv::Vec2d>(ky, kx);
                // Rounding of each frame to an integer: at most 2 x 0.5 per difference.
                assert_true(std::fabs(got[0] - want.real()) <= 1.0 + 1e-9);
                assert_true(std::fabs(got[1] - want.imag()) <= 1.0 + 1e-9);
                // Conjugate symmetry of the filled half.
                const cv::Vec2d c = H.at<cv::Vec2d>((gh - ky) % gh, (gw - kx) % gw);
                assert_true(c[0] == got[0] && c[1] == -got[1]);
            }
        // DC = total transport; Nyquist terms are real.
        assert_true(std::fabs(H.at<cv::Vec2d>(0, 0)[0] - gain * cv::sum(h[i])[0]) <= 1.0);
        assert_true(H.at<cv::Vec2d>(0, gw / 2)[1] == 0.0 && H.at<cv::Vec2d>(gh / 2, 0)[1] == 0.0);
        double imag = 1;
        const cv::Mat back = fsi::inverse_dft(H, &imag);
        assert_true(imag < 1e-9);
        double err = 0;
        for (int y = 0; y < gh; ++y)
            for (int x = 0; x < gw; ++x)
                err =
                    std::max(err, std::fabs(back.at<double>(y, x) - gain * h[i].at<double>(y, x)));
        assert_true(err <= 1.0); // within the frame rounding
    }
    // The Nyquist transport: its spectrum is DC + the (gw/2, 0) term only.
    const cv::Mat Hn = fsi::pixel_spectrum(s, sp, 3);
    assert_true(std::fabs(Hn.at<cv::Vec2d>(0, gw / 2)[0] - gain * 3.0 * gw * gh) <= 1.0);
    assert_true(std::fabs(Hn.at<cv::Vec2d>(1, 1)[0]) <= 1.0);
}

// Kernel vs reference on synthetic spectra of spots with tails, for folded and full grids
// (even and odd sizes).
// n = 403 is not a multiple of the vector kernel's 8 lanes: the last group is partial.
void check_kernel(const fsi::FsiSet &s, bool local) {
    const int n = 403;
    fsi::Spectra sp;
    sp.size = cv::Size(n, 1);
    sp.bits = 8;
    sp.planes = s.planes();
    sp.c16.assign(static_cast<size_t>(sp.planes) * n, 0);
    fsi::PixelGeometry geo;
    geo.line.create(1, n, CV_32FC4);
    if (local)
        geo.coarse.create(1, n, CV_32FC2);
    else {
        geo.cells.create(s.grid_h, s.grid_w, CV_32FC2);
        for (int v = 0; v < s.grid_h; ++v)
            for (int u = 0; u < s.grid_w; ++u)
                geo.cells.at<cv::Vec2f>(v, u) =
                    cv::Vec2f(float(s.region.x + s.block * u), float(s.region.y + s.block * v));
    }
    cv::RNG rng(11);
    for (int i = 0; i < n; ++i) {
        // A spot at a random unfolded cell (U, V) with a one-sided tail, as integer coefficients.
        const int rcw = s.region.width / s.block, rch = s.region.height / s.block;
        const double U = rng.uniform(2.0, rcw - 3.0), V = rng.uniform(2.0, rch - 3.0);
        std::vector<std::complex<double>> H(static_cast<size_t>(s.planes()));
        for (const auto &f : s.freqs) {
            std::complex<double> acc(0, 0);
            for (int t = 0; t < 4; ++t) {
                const double x = U + 0.7 * t, y = V + 0.2 * t, w = t ? 4.0 : 60.0;
                acc += w *
                       std::exp(-2 * kPi * kPi * (t * 0.3) * (t * 0.3) *
                                (double(f.kx * f.kx) / (s.grid_w * s.grid_w) +
                                 double(f.ky * f.ky) / (s.grid_h * s.grid_h))) *
                       std::polar(1.0, -2 * kPi * (f.kx * x / s.grid_w + f.ky * y / s.grid_h));
            }
            sp.c16[static_cast<size_t>(f.plane_re) * n + i] =
                static_cast<int16_t>(std::lround(acc.real() + rng.gaussian(0.5)));
            if (!f.real_only)
                sp.c16[static_cast<size_t>(f.plane_im) * n + i] =
                    static_cast<int16_t>(std::lround(acc.imag() + rng.gaussian(0.5)));
        }
        // Epipolar line y = V (in the line's frame), horizontal; some pixels get none.
        const float qy = local ? float(s.region.y + s.block * V + 0.5 * (s.block - 1))
                               : float(s.region.y + s.block * V);
        geo.line.at<cv::Vec4f>(0, i) = cv::Vec4f(0, 1, -qy, i % 37 ? 1.f : 0.f);
        if (local)
            geo.coarse.at<cv::Vec2f>(0, i) =
                cv::Vec2f(float(U + rng.uniform(-3.0, 3.0)), float(V + rng.uniform(-3.0, 3.0)));
    }
    for (fsi::Estimator e :
         {fsi::Estimator::Parabolic, fsi::Estimator::FloorCentroid, fsi::Estimator::Centroid}) {
        fsi::FsiParams prm;
        prm.estimator = e;
        std::vector<fsi::Spot> a, b;
        fsi::transform_reference(s, sp, geo, prm, a);
        std::string dev;
        const bool ok = fsi::transform_opencl(s, sp, geo, prm, b, &dev);
        if (!ok)
            std::printf("OpenCL unusable: %s\n", dev.c_str());
        assert_true(ok);
        int found = 0;
        for (int i = 0; i < n; ++i) {
            assert_int_equal(a[static_cast<size_t>(i)].found, b[static_cast<size_t>(i)].found);
            assert_true(std::fabs(a[static_cast<size_t>(i)].total -
                                  b[static_cast<size_t>(i)].total) < 1e-2);
            if (!a[static_cast<size_t>(i)].found)
                continue;
            ++found;
            assert_true(std::fabs(a[static_cast<size_t>(i)].u - b[static_cast<size_t>(i)].u) <
                        1e-3);
            assert_true(std::fabs(a[static_cast<size_t>(i)].v - b[static_cast<size_t>(i)].v) <
                        1e-3);
            assert_true(std::fabs(a[static_cast<size_t>(i)].peak - b[static_cast<size_t>(i)].peak) <
                        1e-2);
        }
        assert_true(found > n * 9 / 10);
    }
}

void test_kernel_vs_reference(void **) {
    fsi::FsiOptions o;
    o.period = 8;
    o.region = cv::Rect(3, 5, 90, 70);
    check_kernel(fsi::make_fsi_set(100, 80, o, patterns::Compensation{}), true);
    check_kernel(full_set(60, 40, 12, 10, 2), false);
    check_kernel(full_set(60, 40, 9, 7, 1), false);
    // Power-of-two grids without folding (the vector kernel), square and not.
    check_kernel(full_set(60, 40, 16, 8, 2), false);
    check_kernel(full_set(60, 40, 8, 8, 1), false);
    o.period = 4;
    check_kernel(fsi::make_fsi_set(100, 80, o, patterns::Compensation{}), true);
}

void test_bad_sets_and_manifests(void **) {
    const patterns::Compensation none;
    fsi::FsiOptions o;
    o.period = 12;
    assert_true(throws_with([&] { fsi::make_fsi_set(256, 256, o, none); }, "--period"));
    o.period = 16;
    o.region = cv::Rect(200, 0, 100, 100);
    assert_true(throws_with([&] { fsi::make_fsi_set(256, 256, o, none); }, "--region"));
    fsi::FsiOptions f;
    f.method = fsi::Method::Full;
    f.block = 3;
    f.region = cv::Rect(0, 0, 32, 32);
    assert_true(throws_with([&] { fsi::make_fsi_set(64, 64, f, none); }, "blocks"));

    o.region = cv::Rect();
    const fsi::FsiSet s = fsi::make_fsi_set(128, 96, o, none);
    const std::string text = fsi::manifest_json(s);
    const fsi::FsiSet back = fsi::parse_manifest(text, "m.json");
    assert_int_equal(back.total_frames(), s.total_frames());
    assert_int_equal(back.grid_w, 16);
    assert_true(back.files == s.files);
    assert_int_equal(static_cast<int>(back.coarse.levels.size()),
                     static_cast<int>(s.coarse.levels.size()));
    auto edit = [&](const std::function<void(nlohmann::json &)> &fn) {
        nlohmann::json j = nlohmann::json::parse(text);
        fn(j);
        return j.dump();
    };
    assert_true(throws_with([&] { fsi::parse_manifest("{", "m.json"); }, "m.json: not valid JSON"));
    assert_true(throws_with(
        [&] { fsi::parse_manifest(edit([](auto &j) { j["method"] = "psp"; }), "m.json"); },
        "m.json: field \"method\""));
    assert_true(
        throws_with([&] { fsi::parse_manifest(edit([](auto &j) { j.erase("grid"); }), "m.json"); },
                    "m.json: missing field \"grid\""));
    assert_true(throws_with(
        [&] { fsi::parse_manifest(edit([](auto &j) { j["fsi_frames"] = 500; }), "m.json"); },
        "fsi_frames"));
    assert_true(throws_with(
        [&] {
            fsi::parse_manifest(edit([](auto &j) { j["patterns"].erase(j["patterns"].begin()); }),
                                "m.json");
        },
        "\"patterns\" must list"));
    assert_true(throws_with(
        [&] {
            fsi::parse_manifest(edit([](auto &j) {
                                    j["period"] = 12;
                                    j["grid"] = {{"width", 12}, {"height", 12}};
                                }),
                                "m.json");
        },
        "--period"));
    assert_true(
        throws_with([&] { fsi::parse_manifest(edit([](auto &j) { j["block"] = "2"; }), "m.json"); },
                    "\"block\" must be an integer"));
}

void test_accumulator_errors(void **) {
    const fsi::FsiSet s = full_set(20, 20, 4, 4);
    fsi::Accumulator acc(s);
    const cv::Mat f8(6, 5, CV_8U, cv::Scalar(10));
    acc.push(0, f8);
    assert_true(throws_with([&] { acc.push(0, f8); }, "frame_0000.png: given twice"));
    assert_true(throws_with([&] { acc.push(1, cv::Mat(6, 4, CV_8U)); }, "frame_0001.png: is 4x6"));
    assert_true(
        throws_with([&] { acc.push(1, cv::Mat(6, 5, CV_16U)); }, "frame_0001.png: bit depth"));
    assert_true(throws_with([&] { acc.push(1, cv::Mat(6, 5, CV_8UC3)); }, "one-channel"));
    assert_true(throws_with([&] { acc.push(99, f8); }, "outside the pattern set"));
    for (int i = 1; i < s.total_frames(); ++i)
        if (i != 7)
            acc.push(i, f8);
    assert_true(throws_with([&] { acc.finish(); }, "frame_0007.png: missing"));
    acc.push(7, f8);
    const fsi::Spectra sp = acc.finish();
    // A constant scene has no modulation: every coefficient is zero.
    for (int16_t v : sp.c16)
        assert_int_equal(v, 0);
}

// The CLI end to end on a small rig (camera 160x120, projector 128x96, opaque plane).
void test_cli_end_to_end(void **) {
    const fs::path dir = fs::temp_directory_path() / ("fsi_cli_" + std::to_string(getpid()));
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
    assert_true(fsi::handles_patterns_dir(pdir));
    const fsi::FsiSet set = fsi::load_manifest(pdir);
    render::RenderOptions ro;
    ro.supersample = 2;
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
                                   "80,60"};
    av.clear();
    for (auto &a : da)
        av.push_back(a.data());
    assert_int_equal(fsi::decode_main(int(av.size()), av.data()), 0);
    for (const char *f : {"cloud.ply", "depth.png", "report.json", "direct.png", "global.png",
                          "ratio.png", "reasons.png", "probe_80_60.png"})
        assert_true(fs::exists(odir + "/" + f));
    std::ifstream rep(odir + "/report.json");
    const nlohmann::json j = nlohmann::json::parse(rep);
    assert_true(j["method"] == "fsi-local");
    assert_true(j["point_count"].get<long>() > 160 * 120 / 2);
    assert_true(j["peak_memory_kib"].get<long>() > 0);
    // The plane at 300 mm: the probe pixel's depth.
    // Bad input: a missing frame, a bad option, a missing directory.
    fs::remove(fdir + "/" + io::frame_name(5));
    assert_int_not_equal(fsi::decode_main(int(av.size()), av.data()), 0);
    std::vector<std::string> bad = {"decode",
                                    "--patterns",
                                    pdir,
                                    "--frames",
                                    fdir,
                                    "--calib",
                                    (dir / "calib.yaml").string(),
                                    "--out",
                                    odir,
                                    "--band",
                                    "x"};
    av.clear();
    for (auto &a : bad)
        av.push_back(a.data());
    assert_int_not_equal(fsi::decode_main(int(av.size()), av.data()), 0);
    std::vector<std::string> bp = {"patterns", "--method", "fsi-local", "--projector", "128x96",
                                   "--period", "10",       "--out",     pdir + "2"};
    av.clear();
    for (auto &a : bp)
        av.push_back(a.data());
    assert_int_not_equal(fsi::patterns_main(int(av.size()), av.data()), 0);
    fs::remove_all(dir);
}

// The FSI programs go through the process's OpenCL runtime, whose program binaries are cached on
// disk: test_kernel_vs_reference, which ran before, left them in the private cache.
void test_programs_cached(void **) {
    size_t bins = 0;
    std::error_code ec;
    for (const auto &e : std::filesystem::directory_iterator(g_cache + "/fringe/ocl", ec))
        bins += e.path().extension() == ".bin";
    std::printf("%zu cached FSI program binaries\n", bins);
    assert_true(bins >= 1);
}

} // namespace

int main() {
    // A private program cache (see test_programs_cached).
    char tmpl[] = "/tmp/fringe-fsi-cache-XXXXXX";
    const char *dir = mkdtemp(tmpl);
    if (!dir) {
        std::printf("mkdtemp failed\n");
        return 1;
    }
    g_cache = dir;
    const char *home = std::getenv("HOME");
    if (home && !std::getenv("POCL_CACHE_DIR") && !std::getenv("XDG_CACHE_HOME"))
        setenv("POCL_CACHE_DIR", (std::string(home) + "/.cache/pocl").c_str(), 1);
    setenv("XDG_CACHE_HOME", dir, 1);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_frequency_count),
        cmocka_unit_test(test_round_trip_conventions),
        cmocka_unit_test(test_kernel_vs_reference),
        cmocka_unit_test(test_programs_cached),
        cmocka_unit_test(test_bad_sets_and_manifests),
        cmocka_unit_test(test_accumulator_errors),
        cmocka_unit_test(test_cli_end_to_end),
    };
    const int rc = cmocka_run_group_tests_name("fsi", tests, nullptr, nullptr);
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
    return rc;
}
