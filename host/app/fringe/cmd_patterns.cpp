// `fringe patterns`: writes a pattern set (manifest.json + 8-bit PNGs) for a projector.
#include "command.hpp"

#include "calib/cli.hpp"
#include "fsi/cli.hpp"

#include "core/error.hpp"
#include "io/atomic.hpp"
#include "core/options.hpp"
#include "patterns/methods.hpp"

#include <cstdio>
#include <cstring>
#include <string>

namespace {

using fringe::Error;

namespace pat = fringe::patterns;
namespace opt = fringe::options;

// The help text, its method lines from the method table.
std::string usage() {
    std::string u = "usage: fringe patterns --method M --projector WxH --out DIR [options]\n"
                    "  --method M               one of:\n";
    for (const auto &m : pat::method_table())
        u += "      " + std::string(m.name) + std::string(12 - std::strlen(m.name), ' ') +
             m.summary + "\n";
    u += "           (" +
         pat::method_names([](const pat::MethodInfo &m) { return !pat::is_structured(m); }) +
         ": see fringe patterns --method M --help)\n";
    u += "  --axes x|y|xy            coded projector axes (" +
         pat::method_names(
             [](const pat::MethodInfo &m) { return pat::is_structured(m) && m.two_axes; }) +
         ")\n";
    u += "  --periods P1,P2,...      psp: periods coarse to fine (px); heterodyne: three, "
         "increasing\n"
         "  --steps N[,N...]         phase steps (per period for psp)\n"
         "  --algorithm A[,A...]     3step-90 3step-120 4step carre hariharan5 7step 8step 12step "
         "nstep\n"
         "  --period P               gray-psp (even) and ftp carrier period (px)\n"
         "  --no-reference           ftp: no reference frame (the phase cannot be made absolute)\n"
         "  --gamma G                pre-compensate a projector gamma (emitted = value^G)\n"
         "  --response FILE          pre-compensate a measured response (256 numbers for "
         "0..255)\n";
    return u;
}

// Methods implemented by other modules take the whole command line.
int dispatch_other_methods(int argc, char **argv) {
    for (int i = 1; i + 1 < argc; ++i) {
        if (std::string(argv[i]) != "--method")
            continue;
        const pat::MethodInfo *m = pat::find_method(argv[i + 1]);
        if (m && m->family == pat::Family::Translucent)
            return fringe::fsi::patterns_main(argc, argv);
        if (m && m->family == pat::Family::Calibration)
            return fringe::calib::patterns_main(argc, argv);
    }
    return -1;
}

int run(int argc, char **argv) {
    if (const int rc = dispatch_other_methods(argc, argv); rc >= 0)
        return rc;
    std::string method, out, periods, steps, algorithm, response;
    pat::SetOptions so;
    double gamma = 1.0;
    bool have_gamma = false;
    int pw = 0, ph = 0;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc)
                throw Error(a + ": missing value");
            return argv[++i];
        };
        if (a == "--help" || a == "-h") {
            std::fputs(usage().c_str(), stdout);
            return 0;
        } else if (a == "--method") {
            method = value();
        } else if (a == "--out") {
            out = value();
        } else if (a == "--projector") {
            const opt::Size sz = opt::size("--projector", value());
            pw = sz.width;
            ph = sz.height;
        } else if (a == "--axes") {
            so.axes = value();
        } else if (a == "--periods") {
            periods = value();
        } else if (a == "--steps") {
            steps = value();
        } else if (a == "--algorithm") {
            algorithm = value();
        } else if (a == "--period") {
            so.period = opt::number("--period", value());
        } else if (a == "--no-reference") {
            so.reference = false;
        } else if (a == "--gamma") {
            gamma = opt::number("--gamma", value());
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
    const pat::Compensation comp =
        response.empty() ? pat::gamma_compensation(gamma) : pat::load_response(response);
    const pat::Method m = pat::parse_method(method, "--method");
    for (const auto &s : opt::split(periods))
        so.periods.push_back(opt::number("--periods", s));
    for (const auto &s : opt::split(steps))
        so.steps.push_back(static_cast<int>(opt::integer("--steps", s, -1000, 1000)));
    so.algorithms = opt::split(algorithm);
    const pat::PatternSet set = pat::make_set(m, pw, ph, so, comp);
    fringe::io::OutputDir dir(out); // whole or absent
    pat::write_pattern_set(set, dir.path());
    dir.commit();
    std::printf("%s: %zu patterns (%s, %dx%d)\n", out.c_str(), set.files.size(), method.c_str(), pw,
                ph);
    return 0;
}

fringe::cli::Registration reg("patterns", "write a structured-light pattern set (manifest + PNGs)",
                              run);
} // namespace
