// The method table (methods.hpp) and the generator of a Structured method's set.
#include "patterns/methods.hpp"

#include "core/error.hpp"

namespace fringe::patterns {

const std::vector<MethodInfo> &method_table() {
    static const std::vector<MethodInfo> table = {
        {"psp", "multi-frequency phase shifting (any phase algorithm)", Family::Structured,
         Method::Psp, true, true},
        {"gray", "Gray code (with inverse patterns), sub-pixel stripe edges", Family::Structured,
         Method::Gray, true, true},
        {"gray-psp", "Gray code orders one phase-shifted period", Family::Structured,
         Method::GrayPsp, true, true},
        {"heterodyne", "three periods, unwrapped by their beats", Family::Structured,
         Method::Heterodyne, true, true},
        {"ftp", "Fourier transform profilometry (Takeda), one carrier frame", Family::Structured,
         Method::Ftp, false, true},
        {"fsi", "Fourier single-pixel imaging over a region (translucent objects)",
         Family::Translucent, Method::Psp, true, false},
        {"fsi-local", "Fourier single-pixel imaging on a repeated local grid", Family::Translucent,
         Method::Psp, true, false},
        {"calib", "calibration captures: gray-psp along both axes with a white frame",
         Family::Calibration, Method::Psp, true, false},
        {"response", "a ramp of flat frames that measures the projector response",
         Family::Calibration, Method::Psp, false, false},
    };
    return table;
}

const MethodInfo *find_method(const std::string &name) {
    for (const auto &m : method_table())
        if (name == m.name)
            return &m;
    return nullptr;
}

std::string method_names(bool (*pick)(const MethodInfo &), const char *sep) {
    std::string out;
    for (const auto &m : method_table())
        if (!pick || pick(m))
            out += (out.empty() ? "" : sep) + std::string(m.name);
    return out;
}

bool is_structured(const MethodInfo &m) {
    return m.family == Family::Structured;
}
bool is_scannable(const MethodInfo &m) {
    return m.scannable;
}

Method parse_method(const std::string &name, const std::string &where) {
    const MethodInfo *m = find_method(name);
    if (!m || !is_structured(*m))
        throw Error(where + ": unknown method \"" + name +
                    "\" (known: " + method_names(is_structured) + ")");
    return m->method;
}

PatternSet make_set(Method method, int width, int height, const SetOptions &opt,
                    const Compensation &comp) {
    const auto &sv = opt.steps;
    const auto &av = opt.algorithms;
    switch (method) {
        case Method::Psp: {
            PspOptions o;
            o.axes = opt.axes;
            o.periods = opt.periods;
            o.steps = sv;
            o.algorithms = av;
            return make_psp(width, height, o, comp);
        }
        case Method::Gray: {
            GrayOptions o;
            o.axes = opt.axes;
            return make_gray(width, height, o);
        }
        case Method::GrayPsp: {
            GrayPspOptions o;
            o.axes = opt.axes;
            if (opt.period > 0)
                o.period = static_cast<int>(opt.period);
            if (opt.period > 0 && opt.period != o.period)
                throw Error("--period: gray-psp needs an even integer period");
            if (sv.size() > 1 || av.size() > 1)
                throw Error("--steps/--algorithm: gray-psp takes one value");
            if (!sv.empty())
                o.steps = sv[0];
            if (!av.empty())
                o.algorithm = av[0];
            return make_gray_psp(width, height, o, comp);
        }
        case Method::Heterodyne: {
            HeterodyneOptions o;
            o.axes = opt.axes;
            o.periods = opt.periods;
            if (sv.size() > 1 || av.size() > 1)
                throw Error("--steps/--algorithm: heterodyne takes one value");
            if (!sv.empty())
                o.steps = sv[0];
            if (!av.empty())
                o.algorithm = av[0];
            return make_heterodyne(width, height, o, comp);
        }
        case Method::Ftp: {
            if (opt.axes != "x")
                throw Error("--axes: ftp codes projector columns only");
            FtpOptions o;
            if (opt.period > 0)
                o.period = opt.period;
            o.reference = opt.reference;
            return make_ftp(width, height, o, comp);
        }
    }
    throw Error("pattern set: method " + std::to_string(static_cast<int>(method)) +
                " has no generator");
}

} // namespace fringe::patterns
