// `fringe patterns`: writes a pattern set (manifest.json + 8-bit PNGs) for a projector.
#include "command.hpp"

#include "calib/cli.hpp"
#include "fsi/cli.hpp"

#include "core/error.hpp"
#include "io/atomic.hpp"
#include "patterns/pattern_set.hpp"

#include <cstdio>
#include <cstdlib>
#include <cmath>
#include <cstring>
#include <sstream>
#include <string>

namespace {

using fringe::Error;

const char *kUsage =
    "usage: fringe patterns --method M --projector WxH --out DIR [options]\n"
    "  --method psp|gray|gray-psp|heterodyne|ftp|fsi|fsi-local|calib|response\n"
    "           (fsi, fsi-local, calib, response: see fringe patterns --method M --help)\n"
    "  --axes x|y|xy            coded projector axes (psp, gray, gray-psp, heterodyne)\n"
    "  --periods P1,P2,...      psp: periods coarse to fine (px); heterodyne: three, increasing\n"
    "  --steps N[,N...]         phase steps (per period for psp)\n"
    "  --algorithm A[,A...]     3step-90 3step-120 4step carre hariharan5 7step 8step 12step "
    "nstep\n"
    "  --period P               gray-psp (even) and ftp carrier period (px)\n"
    "  --no-reference           ftp: no reference frame (the phase cannot be made absolute)\n"
    "  --gamma G                pre-compensate a projector gamma (emitted = value^G)\n"
    "  --response FILE          pre-compensate a measured response (256 numbers for 0..255)\n";

double parse_number(const std::string &s, const char *opt) {
    char *end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || *end || !std::isfinite(v))
        throw Error(std::string(opt) + ": '" + s + "' is not a number");
    return v;
}
int parse_int(const std::string &s, const char *opt) {
    const double v = parse_number(s, opt);
    if (v != static_cast<int>(v))
        throw Error(std::string(opt) + ": '" + s + "' is not an integer");
    return static_cast<int>(v);
}
std::vector<std::string> split(const std::string &s) {
    std::vector<std::string> out;
    std::stringstream ss(s);
    std::string t;
    while (std::getline(ss, t, ','))
        out.push_back(t);
    return out;
}

// Methods implemented by other modules take the whole command line.
int dispatch_other_methods(int argc, char **argv) {
    for (int i = 1; i + 1 < argc; ++i) {
        if (std::string(argv[i]) != "--method")
            continue;
        const std::string m = argv[i + 1];
        if (m == "fsi" || m == "fsi-local")
            return fringe::fsi::patterns_main(argc, argv);
        if (m == "calib" || m == "response")
            return fringe::calib::patterns_main(argc, argv);
    }
    return -1;
}

int run(int argc, char **argv) {
    if (const int rc = dispatch_other_methods(argc, argv); rc >= 0)
        return rc;
    std::string method, out, axes = "x", periods, steps, algorithm, response;
    double period = -1, gamma = 1.0;
    bool reference = true, have_gamma = false;
    int pw = 0, ph = 0;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc)
                throw Error(a + ": missing value");
            return argv[++i];
        };
        if (a == "--help" || a == "-h") {
            std::fputs(kUsage, stdout);
            return 0;
        } else if (a == "--method") {
            method = value();
        } else if (a == "--out") {
            out = value();
        } else if (a == "--projector") {
            const std::string v = value();
            const auto x = v.find('x');
            if (x == std::string::npos)
                throw Error("--projector: expected WxH, got '" + v + "'");
            pw = parse_int(v.substr(0, x), "--projector");
            ph = parse_int(v.substr(x + 1), "--projector");
        } else if (a == "--axes") {
            axes = value();
        } else if (a == "--periods") {
            periods = value();
        } else if (a == "--steps") {
            steps = value();
        } else if (a == "--algorithm") {
            algorithm = value();
        } else if (a == "--period") {
            period = parse_number(value(), "--period");
        } else if (a == "--no-reference") {
            reference = false;
        } else if (a == "--gamma") {
            gamma = parse_number(value(), "--gamma");
            have_gamma = true;
        } else if (a == "--response") {
            response = value();
        } else {
            throw Error("unknown option '" + a + "' (see fringe patterns --help)");
        }
    }
    if (method.empty() || out.empty() || pw == 0)
        throw Error("--method, --projector and --out are required (see fringe patterns --help)");
    if (have_gamma && !response.empty())
        throw Error("--gamma and --response exclude each other");
    using namespace fringe::patterns;
    const Compensation comp =
        response.empty() ? gamma_compensation(gamma) : load_response(response);
    PatternSet set;
    std::vector<double> pv;
    for (const auto &s : split(periods))
        pv.push_back(parse_number(s, "--periods"));
    std::vector<int> sv;
    for (const auto &s : split(steps))
        sv.push_back(parse_int(s, "--steps"));
    const auto av = split(algorithm);
    if (method == "psp") {
        PspOptions o;
        o.axes = axes;
        o.periods = pv;
        o.steps = sv;
        o.algorithms = av;
        set = make_psp(pw, ph, o, comp);
    } else if (method == "gray") {
        GrayOptions o;
        o.axes = axes;
        set = make_gray(pw, ph, o);
    } else if (method == "gray-psp") {
        GrayPspOptions o;
        o.axes = axes;
        if (period > 0)
            o.period = static_cast<int>(period);
        if (period > 0 && period != o.period)
            throw Error("--period: gray-psp needs an even integer period");
        if (sv.size() > 1 || av.size() > 1)
            throw Error("--steps/--algorithm: gray-psp takes one value");
        if (!sv.empty())
            o.steps = sv[0];
        if (!av.empty())
            o.algorithm = av[0];
        set = make_gray_psp(pw, ph, o, comp);
    } else if (method == "heterodyne") {
        HeterodyneOptions o;
        o.axes = axes;
        o.periods = pv;
        if (sv.size() > 1 || av.size() > 1)
            throw Error("--steps/--algorithm: heterodyne takes one value");
        if (!sv.empty())
            o.steps = sv[0];
        if (!av.empty())
            o.algorithm = av[0];
        set = make_heterodyne(pw, ph, o, comp);
    } else if (method == "ftp") {
        if (axes != "x")
            throw Error("--axes: ftp codes projector columns only");
        FtpOptions o;
        if (period > 0)
            o.period = period;
        o.reference = reference;
        set = make_ftp(pw, ph, o, comp);
    } else {
        throw Error("--method: unknown method '" + method +
                    "' (known: psp, gray, gray-psp, heterodyne, ftp)");
    }
    fringe::io::OutputDir dir(out); // whole or absent
    write_pattern_set(set, dir.path());
    dir.commit();
    std::printf("%s: %zu patterns (%s, %dx%d)\n", out.c_str(), set.files.size(), method.c_str(), pw,
                ph);
    return 0;
}

fringe::cli::Registration reg("patterns", "write a structured-light pattern set (manifest + PNGs)",
                              run);
} // namespace
