// `fringe calibrate` and `fringe patterns --method calib|response`.
#include "calib/cli.hpp"

#include "calib/calibrate.hpp"
#include "calib/capture_set.hpp"
#include "calib/response.hpp"
#include "core/error.hpp"
#include "geometry/calibration.hpp"
#include "io/atomic.hpp"

#include <opencv2/core.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <set>
#include <string>

namespace fringe::calib {

namespace {

// Options as --name value pairs (and the flags in `flags`); unknown options are errors.
struct Args {
    std::map<std::string, std::string> values;
    std::set<std::string> flags;
    bool has(const std::string &k) const { return values.count(k) || flags.count(k); }
    std::string get(const std::string &k) const {
        auto it = values.find(k);
        if (it == values.end())
            throw Error("missing option " + k);
        return it->second;
    }
};

Args parse_args(int argc, char **argv, const std::set<std::string> &valued,
                const std::set<std::string> &flags) {
    Args a;
    for (int i = 1; i < argc; ++i) {
        const std::string k = argv[i];
        if (flags.count(k)) {
            a.flags.insert(k);
        } else if (valued.count(k)) {
            if (i + 1 >= argc)
                throw Error("option " + k + " needs a value");
            if (a.values.count(k))
                throw Error("option " + k + " given twice");
            a.values[k] = argv[++i];
        } else {
            throw Error("unknown option '" + k + "' (see --help)");
        }
    }
    return a;
}

int parse_int(const std::string &s, const std::string &opt, int lo, int hi) {
    char *end = nullptr;
    const long v = std::strtol(s.c_str(), &end, 10);
    if (s.empty() || *end || v < lo || v > hi)
        throw Error(opt + " must be an integer " + std::to_string(lo) + ".." + std::to_string(hi) +
                    ", got '" + s + "'");
    return static_cast<int>(v);
}

void parse_size(const std::string &s, int &w, int &h) {
    const auto x = s.find('x');
    if (x == std::string::npos)
        throw Error("--projector must be WxH (e.g. 1280x720), got '" + s + "'");
    w = parse_int(s.substr(0, x), "--projector width", 8, 16384);
    h = parse_int(s.substr(x + 1), "--projector height", 8, 16384);
}

const char *kPatternsHelp =
    "usage: fringe patterns --method calib --projector WxH --out DIR [--period P] [--steps N]\n"
    "       fringe patterns --method response --projector WxH --out DIR [--levels N]\n"
    "  calib:    one board pose: white, black, Gray code + phase shifting along x and y\n"
    "            (period P even, default 16; N steps, default 4)\n"
    "  response: a ramp of N flat frames from 0 to 255 (default 33)\n";

const char *kCalibrateHelp =
    "usage: fringe calibrate --board SPEC --patterns PAT --views DIR --out calib.yml\n"
    "                        [--window PX] [--k3] [--fix-intrinsics] [--min-views N]\n"
    "       fringe calibrate --response --patterns PAT --frames DIR --out response.txt\n"
    "                        [--calib calib.yml]\n"
    "       fringe calibrate --guided --board SPEC --views DIR [--out calib.yml] ...\n"
    "                        (capture through fringed: fringe calibrate --guided --help)\n"
    "  SPEC: checker:COLSxROWS:SQUARE_MM or charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT]\n"
    "        (COLS x ROWS inner corners; DICT e.g. DICT_4X4_250)\n"
    "  DIR holds one folder per board pose with frame_NNNN.png captured under PAT (made by\n"
    "  `fringe patterns --method calib`). Writes calib.yml, calib_report.json and\n"
    "  calib_residuals.png beside it.\n"
    "  --response: PAT made by `fringe patterns --method response`; writes the 256-entry\n"
    "  response table, and the node projector_response into --calib when given.\n";

int response_main(const Args &a) {
    for (const char *k : {"--board", "--views", "--window", "--min-views"})
        if (a.has(k))
            throw Error(std::string("option ") + k + " does not apply to --response");
    const std::string pat = a.get("--patterns"), dir = a.get("--frames"), out = a.get("--out");
    const ResponseSet set = load_response_set(pat);
    const io::FrameStack frames = io::load_frames(dir, static_cast<int>(set.levels.size()));
    if (a.has("--calib")) // a bad calibration fails before anything is written
        geometry::load_calibration(a.get("--calib"));
    const ResponseResult r = measure_response(set, frames, dir);
    write_response(r.table, out);
    if (a.has("--calib"))
        add_response_to_calibration(r.table, a.get("--calib"));
    std::printf("response: %d pixels, %zu levels, power-law fit gamma %.3f -> %s%s\n", r.pixels,
                set.levels.size(), r.gamma_fit, out.c_str(),
                a.has("--calib") ? (" and " + a.get("--calib")).c_str() : "");
    return 0;
}

} // namespace

int patterns_main(int argc, char **argv) {
    for (int i = 1; i < argc; ++i)
        if (!std::strcmp(argv[i], "--help") || !std::strcmp(argv[i], "-h")) {
            std::fputs(kPatternsHelp, stdout);
            return 0;
        }
    const Args a = parse_args(
        argc, argv, {"--method", "--projector", "--out", "--period", "--steps", "--levels"}, {});
    const std::string method = a.get("--method");
    int w = 0, h = 0;
    parse_size(a.get("--projector"), w, h);
    const std::string out = a.get("--out");
    if (method == "calib") {
        if (a.has("--levels"))
            throw Error("--levels applies to --method response only");
        CalibSetOptions o;
        if (a.has("--period"))
            o.period = parse_int(a.get("--period"), "--period", 4, 4096);
        if (a.has("--steps"))
            o.steps = parse_int(a.get("--steps"), "--steps", 3, 64);
        const auto set = make_calib_set(w, h, o);
        io::OutputDir dir(out); // whole or absent
        write_calib_set(set, dir.path());
        dir.commit();
        std::printf("calib: %zu patterns -> %s\n", set.files.size(), out.c_str());
        return 0;
    }
    if (method == "response") {
        if (a.has("--period") || a.has("--steps"))
            throw Error("--period and --steps apply to --method calib only");
        const int n = a.has("--levels") ? parse_int(a.get("--levels"), "--levels", 2, 256) : 33;
        const auto set = make_response_set(w, h, n);
        io::OutputDir dir(out); // whole or absent
        write_response_set(set, dir.path());
        dir.commit();
        std::printf("response: %zu patterns -> %s\n", set.files.size(), out.c_str());
        return 0;
    }
    throw Error("--method '" + method + "' is not a calibration method (calib, response)");
}

int calibrate_main(int argc, char **argv) {
    for (int i = 1; i < argc; ++i)
        if (!std::strcmp(argv[i], "--help") || !std::strcmp(argv[i], "-h")) {
            std::fputs(kCalibrateHelp, stdout);
            return 0;
        }
    const Args a = parse_args(argc, argv,
                              {"--board", "--patterns", "--views", "--out", "--frames", "--calib",
                               "--window", "--min-views"},
                              {"--response", "--k3", "--fix-intrinsics"});
    if (a.has("--response"))
        return response_main(a);
    for (const char *k : {"--frames", "--calib"})
        if (a.has(k))
            throw Error(std::string("option ") + k + " applies to --response only");
    const BoardSpec board = parse_board(a.get("--board"));
    CalibParams p;
    if (a.has("--window"))
        p.window = parse_int(a.get("--window"), "--window", 3, 100);
    if (a.has("--min-views"))
        p.min_views = parse_int(a.get("--min-views"), "--min-views", 3, 1000);
    p.estimate_k3 = a.has("--k3");
    p.refine_intrinsics = !a.has("--fix-intrinsics");
    const std::string out = a.get("--out");
    const CalibResult r =
        run_calibration(board, a.get("--patterns"), a.get("--views"), out, p, stderr);
    int used = 0;
    for (const auto &v : r.views)
        used += v.used;
    std::printf("calibrated from %d of %zu views: camera rms %.3f px, projector rms %.3f px, "
                "baseline %.2f mm -> %s\n",
                used, r.views.size(), r.camera_rms, r.projector_rms, cv::norm(r.calib.T),
                out.c_str());
    return 0;
}

} // namespace fringe::calib
