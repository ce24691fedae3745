// `fringe patterns` / `fringe decode` for the FSI methods: options, streaming frame reading with a
// progress bar, outputs (cloud, depth, component pictures, probes) and the report.
#include "fsi/cli.hpp"

#include "core/error.hpp"
#include "core/options.hpp"
#include "core/progress.hpp"
#include "core/timer.hpp"
#include "fsi/accumulator.hpp"
#include "fsi/decode.hpp"
#include "fsi/fsi_set.hpp"
#include "decode/device.hpp"
#include "decode/report.hpp"
#include "geometry/calibration.hpp"
#include "io/atomic.hpp"
#include "io/frames.hpp"
#include "io/outputs.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <thread>

namespace fringe::fsi {

namespace {
namespace fs = std::filesystem;
using json = nlohmann::json;

// --key value options; every key must be known.
std::map<std::string, std::string> parse_options(int argc, char **argv,
                                                 const std::vector<std::string> &known) {
    std::map<std::string, std::string> o;
    for (int i = 1; i < argc; ++i) {
        const std::string k = argv[i];
        if (k.rfind("--", 0) != 0)
            throw Error(std::string(argv[0]) + ": unexpected argument \"" + k + "\"");
        bool ok = false;
        for (const auto &n : known)
            ok = ok || n == k;
        if (!ok)
            throw Error(std::string(argv[0]) + ": unknown option " + k);
        if (i + 1 >= argc)
            throw Error(k + ": missing value");
        if (k == "--probe" && o.count(k))
            o[k] += ";" + std::string(argv[++i]);
        else
            o[k] = argv[++i];
    }
    return o;
}

int to_int(const std::string &key, const std::string &v, int lo, int hi) {
    return static_cast<int>(options::integer(key, v, lo, hi));
}
double to_num(const std::string &key, const std::string &v, double lo, double hi) {
    return options::number(key, v, lo, hi);
}
cv::Rect to_region(const std::string &key, const std::string &v) {
    int w = 0, h = 0, x = 0, y = 0;
    char tail = 0;
    if (std::sscanf(v.c_str(), "%dx%d+%d+%d%c", &w, &h, &x, &y, &tail) != 4 || w <= 0 || h <= 0 ||
        x < 0 || y < 0)
        throw Error(key + ": '" + v + "' must be WIDTHxHEIGHT+X+Y");
    return {x, y, w, h};
}
std::vector<cv::Point> to_probes(const std::string &v) {
    std::vector<cv::Point> out;
    size_t at = 0;
    while (at <= v.size()) {
        const size_t e = v.find(';', at);
        const std::string one = v.substr(at, e == std::string::npos ? std::string::npos : e - at);
        int u = 0, w = 0;
        char tail = 0;
        if (std::sscanf(one.c_str(), "%d,%d%c", &u, &w, &tail) != 2 || u < 0 || w < 0)
            throw Error("--probe: \"" + one + "\" must be U,V (camera pixel)");
        out.emplace_back(u, w);
        if (e == std::string::npos)
            break;
        at = e + 1;
    }
    return out;
}

ProgressBar *g_bar = nullptr; // the command's bar while it runs
void bar(const char *what, long done, long total) {
    if (g_bar)
        g_bar->show(what, done, total);
}
void pattern_bar(int done, int total) {
    bar("fsi patterns", done, total);
}

const char *usage_patterns =
    "usage: fringe patterns --method fsi|fsi-local --projector WxH --out DIR [--period P] "
    "[--block B] [--region WxH+X+Y] [--coarse-periods P1,P2,..] [--gamma G | --response FILE]";
const char *usage_decode =
    "usage: fringe decode --patterns DIR --frames DIR --calib FILE --out DIR [--device "
    "auto|opencl|cpu-ref] [--estimator parabolic|floor-centroid|centroid] [--band PX] [--window R] "
    "[--probe U,V]...";
} // namespace

bool handles_patterns_dir(const std::string &dir) {
    return is_fsi_manifest(dir);
}

int patterns_main(int argc, char **argv) {
    try {
        ProgressBar progress;
        g_bar = &progress;
        const auto o = parse_options(argc, argv,
                                     {"--method", "--projector", "--out", "--period", "--block",
                                      "--region", "--coarse-periods", "--gamma", "--response"});
        if (!o.count("--method") || !o.count("--projector") || !o.count("--out"))
            throw Error(usage_patterns);
        FsiOptions opt;
        opt.method = parse_method(o.at("--method"), "--method");
        const options::Size ps = options::size("--projector", o.at("--projector"));
        const cv::Size proj(ps.width, ps.height);
        if (o.count("--period"))
            opt.period = to_int("--period", o.at("--period"), 1, 1024);
        if (o.count("--block"))
            opt.block = to_int("--block", o.at("--block"), 1, 256);
        if (o.count("--region"))
            opt.region = to_region("--region", o.at("--region"));
        if (opt.method == Method::Full && !o.count("--region") && !o.count("--block"))
            throw Error("--method fsi: give --region and/or --block (the whole projector at full "
                        "resolution would take 2 x " +
                        std::to_string(static_cast<long long>(proj.area())) + " patterns)");
        if (o.count("--coarse-periods")) {
            if (opt.method != Method::Local)
                throw Error("--coarse-periods: only for fsi-local");
            for (const std::string &v : options::split(o.at("--coarse-periods")))
                opt.coarse_periods.push_back(to_num("--coarse-periods", v, 2, 1e6));
        }
        patterns::Compensation comp;
        if (o.count("--gamma") && o.count("--response"))
            throw Error("--gamma and --response: give one of them");
        if (o.count("--gamma"))
            comp = patterns::gamma_compensation(to_num("--gamma", o.at("--gamma"), 0.05, 20));
        if (o.count("--response"))
            comp = patterns::load_response(o.at("--response"));
        const FsiSet set = make_fsi_set(proj.width, proj.height, opt, comp);
        io::OutputDir out_dir(o.at("--out"));
        write_fsi_set(set, out_dir.path(), pattern_bar);
        out_dir.commit();
        std::printf("%s: %d patterns (%d sinusoids over a %dx%d grid of %d-px cells, %d coarse) in "
                    "%s\n",
                    method_name(set.method), set.total_frames(), set.fsi_frames, set.grid_w,
                    set.grid_h, set.block, set.total_frames() - set.fsi_frames,
                    o.at("--out").c_str());
        return 0;
    } catch (const std::exception &e) {
        std::fprintf(stderr, "fringe patterns: %s\n", e.what());
        return 2;
    }
}

namespace {
// Transport picture of one probe pixel: the grid scaled to >= 256 px with nearest cells, the
// found peak circled; values mapped from min to max.
void write_probe(const std::string &dir, const FsiSet &set, const Spectra &sp, const FsiResult &res,
                 cv::Point p, json &probes) {
    const cv::Mat h = transport_reference(set, sp, p);
    double lo, hi;
    cv::minMaxLoc(h, &lo, &hi);
    cv::Mat g;
    h.convertTo(g, CV_8U, hi > lo ? 255.0 / (hi - lo) : 0, hi > lo ? -lo * 255.0 / (hi - lo) : 0);
    const int scale = std::max(1, 256 / std::max(set.grid_w, set.grid_h));
    cv::Mat big;
    cv::resize(g, big, cv::Size(), scale, scale, cv::INTER_NEAREST);
    cv::cvtColor(big, big, cv::COLOR_GRAY2BGR);
    const float px = res.proj_x.at<float>(p), py = res.proj_y.at<float>(p);
    json j = {{"pixel", {p.x, p.y}},
              {"grid", {set.grid_w, set.grid_h}},
              {"min", lo},
              {"max", hi},
              {"reason", decode::reason_name(res.reason.at<uchar>(p))}};
    if (std::isfinite(px) && std::isfinite(py)) {
        // Cell of the spot, folded into the grid for fsi-local.
        double cu = (px - set.region.x - 0.5 * (set.block - 1)) / set.block;
        double cv_ = (py - set.region.y - 0.5 * (set.block - 1)) / set.block;
        if (set.method == Method::Local) {
            cu -= set.grid_w * std::floor(cu / set.grid_w);
            cv_ -= set.grid_h * std::floor(cv_ / set.grid_h);
        }
        cv::circle(big, cv::Point(int((cu + 0.5) * scale), int((cv_ + 0.5) * scale)),
                   std::max(3, scale), cv::Scalar(0, 0, 255), 1, cv::LINE_AA);
        j["projector"] = {px, py};
    }
    const std::string path =
        dir + "/probe_" + std::to_string(p.x) + "_" + std::to_string(p.y) + ".png";
    io::write_image(path, big); // checked to the close
    j["picture"] = fs::path(path).filename().string();
    probes.push_back(j);
}
} // namespace

int decode_main(int argc, char **argv) {
    try {
        ProgressBar progress;
        g_bar = &progress;
        const auto o = parse_options(argc, argv,
                                     {"--patterns", "--frames", "--calib", "--out", "--device",
                                      "--estimator", "--band", "--window", "--probe"});
        for (const char *k : {"--patterns", "--frames", "--calib", "--out"})
            if (!o.count(k))
                throw Error(std::string(usage_decode) + " (" + k + " missing)");
        core::StageTimes times;
        core::Stopwatch sw;
        const FsiSet set = load_manifest(o.at("--patterns"));
        const geometry::Calibration calib = geometry::load_calibration(o.at("--calib"));
        FsiParams prm;
        decode::Device device = decode::Device::Auto;
        if (o.count("--device"))
            device = decode::parse_device(o.at("--device"), "--device");
        if (o.count("--estimator"))
            prm.estimator = parse_estimator(o.at("--estimator"));
        if (o.count("--band"))
            prm.epipolar_band = to_num("--band", o.at("--band"), 0.1, 1000);
        if (o.count("--window"))
            prm.window = to_int("--window", o.at("--window"), 1, 8);
        std::vector<cv::Point> probes;
        if (o.count("--probe"))
            probes = to_probes(o.at("--probe"));
        times.add("load", sw.elapsed_ms());

        // Stream the frames: read a batch in parallel, push in order, drop.
        sw.reset();
        const std::string fdir = o.at("--frames");
        if (!fs::is_directory(fdir))
            throw Error(fdir + ": frames directory does not exist");
        const int n = set.total_frames();
        {
            const std::string extra = fdir + "/" + io::frame_name(n);
            if (fs::exists(extra))
                throw Error(extra + ": extra frame (the pattern set has only " + std::to_string(n) +
                            " frames)");
        }
        Accumulator acc(set);
        // The OpenCL runtime and the kernel build (a few hundred ms) overlap the reading; started
        // once the first frame gives the bit depth. Joined before the decode and on every exit.
        struct Joiner {
            std::thread t;
            ~Joiner() {
                if (t.joinable())
                    t.join();
            }
        } prepare;
        const int batch = 16;
        std::vector<cv::Mat> frames(batch);
        for (int first = 0; first < n; first += batch) {
            const int m = std::min(batch, n - first);
            std::vector<std::string> errors(static_cast<size_t>(m));
            cv::parallel_for_(cv::Range(0, m), [&](const cv::Range &r) {
                for (int k = r.start; k < r.end; ++k) {
                    const std::string p = fdir + "/" + io::frame_name(first + k);
                    try {
                        if (!fs::exists(p))
                            throw Error(p + ": missing frame (the pattern set needs " +
                                        std::to_string(n) + ")");
                        frames[static_cast<size_t>(k)] = io::read_gray_png(p);
                    } catch (const std::exception &e) {
                        errors[static_cast<size_t>(k)] = e.what();
                    }
                }
            });
            if (first == 0 && device != decode::Device::CpuRef && errors[0].empty()) {
                const int bits = frames[0].depth() == CV_16U ? 16 : 8;
                prepare.t = std::thread([&set, bits] {
                    try {
                        prepare_opencl(set, bits);
                    } catch (const std::exception &) {
                        // transform_opencl meets the same failure and reports it.
                    }
                });
            }
            for (int k = 0; k < m; ++k) {
                if (!errors[static_cast<size_t>(k)].empty())
                    throw Error(errors[static_cast<size_t>(k)]);
                try {
                    acc.push(first + k, frames[static_cast<size_t>(k)]);
                } catch (const Error &e) {
                    throw Error(fdir + "/" + e.what());
                }
                frames[static_cast<size_t>(k)].release();
            }
            bar("reading frames", first + m, n);
        }
        const Spectra sp = acc.finish();
        if (prepare.t.joinable())
            prepare.t.join();
        times.add("read+accumulate", sw.elapsed_ms());

        FsiResult res = decode(set, sp, calib, prm, device, bar);
        for (const auto &s : res.times.stages)
            times.add(s.first, s.second);

        sw.reset();
        // Written aside and moved into place whole: a failure leaves no partial folder.
        io::OutputDir out_dir(o.at("--out"));
        const std::string out = out_dir.path();
        cv::Mat quality(res.points.size(), CV_32F), intensity(res.points.size(), CV_32F);
        const double full = sp.bits == 16 ? 65535.0 : 255.0;
        for (int y = 0; y < quality.rows; ++y)
            for (int x = 0; x < quality.cols; ++x) {
                intensity.at<float>(y, x) =
                    float(std::clamp(res.direct.at<float>(y, x) / full, 0.0, 1.0));
                const float r = res.ratio.at<float>(y, x);
                quality.at<float>(y, x) = std::isfinite(r) ? std::clamp(r, 0.f, 1.f) : 0.f;
            }
        decode::Report rep;
        rep.geometry = decode::write_geometry(out, res.points, intensity, quality, res.reason);
        double dmax = 0, gmax = 0;
        cv::minMaxLoc(res.direct, nullptr, &dmax);
        cv::minMaxLoc(res.global, nullptr, &gmax);
        io::write_scaled_png(out + "/direct.png", res.direct, 0, std::max(dmax, 1.0));
        io::write_scaled_png(out + "/global.png", res.global, 0, std::max(gmax, 1.0));
        io::write_scaled_png(out + "/ratio.png", res.ratio, 0, 1.0);
        json pj = json::array();
        for (const cv::Point &p : probes)
            write_probe(out, set, sp, res, p, pj);
        times.add("write", sw.elapsed_ms());

        rep.method = method_name(set.method);
        rep.version = set.version;
        rep.device = res.device;
        rep.frames = n;
        rep.camera_width = res.reason.cols;
        rep.camera_height = res.reason.rows;
        rep.camera_bits = sp.bits;
        rep.reason = res.reason;
        rep.times = times;
        rep.outputs = rep.geometry.files;
        for (const char *f : {"direct.png", "global.png", "ratio.png"})
            rep.outputs.push_back(f);
        for (const auto &p : pj)
            rep.outputs.push_back(p["picture"].get<std::string>());
        rep.extra["estimator"] = estimator_name(prm.estimator);
        rep.extra["grid"] = {set.grid_w, set.grid_h};
        rep.extra["block"] = set.block;
        rep.extra["coefficient_bytes"] = sp.bytes();
        if (!pj.empty())
            rep.extra["probes"] = pj;
        decode::write_report(out, rep);
        out_dir.commit();
        std::printf("%s: %zu points, %.0f ms, peak memory %ld MiB (%s)\n", method_name(set.method),
                    rep.geometry.point_count, times.total_ms(), core::peak_rss_kib() / 1024,
                    res.device.c_str());
        return 0;
    } catch (const std::exception &e) {
        std::fprintf(stderr, "fringe decode: %s\n", e.what());
        return 2;
    }
}

} // namespace fringe::fsi
