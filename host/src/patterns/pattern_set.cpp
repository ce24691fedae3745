// Pattern generation and the manifest (write, parse, validate).
#include "patterns/pattern_set.hpp"

#include "patterns/methods.hpp"

#include "core/error.hpp"
#include "io/atomic.hpp"
#include "io/bounded_read.hpp"
#include "io/outputs.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace fringe::patterns {

namespace {
constexpr double kPi = 3.14159265358979323846;
using nlohmann::json;

int extent_of(const PatternSet &s, Axis a) {
    return a == Axis::X ? s.width : s.height;
}

std::vector<Axis> parse_axes(const std::string &axes, const std::string &where) {
    if (axes == "x")
        return {Axis::X};
    if (axes == "y")
        return {Axis::Y};
    if (axes == "xy")
        return {Axis::X, Axis::Y};
    throw Error(where + ": axes must be x, y or xy, got '" + axes + "'");
}

int bits_for(int count) {
    int b = 0;
    while ((1 << b) < count)
        ++b;
    return std::max(b, 1);
}

void check_size(int width, int height) {
    if (width < 8 || height < 8 || width > 16384 || height > 16384)
        throw Error("projector size " + std::to_string(width) + "x" + std::to_string(height) +
                    " is out of range (8..16384 per side)");
}

void name_files(PatternSet &s, int n) {
    s.files.clear();
    char buf[32];
    for (int i = 0; i < n; ++i) {
        std::snprintf(buf, sizeof buf, "pattern_%03d.png", i);
        s.files.push_back(buf);
    }
}

PhaseLevel make_level(Axis axis, double period, int steps, const std::string &alg, int first) {
    PhaseLevel l;
    l.axis = axis;
    l.period = period;
    l.steps = steps;
    l.algorithm = parse_algorithm(alg, "--algorithm");
    check_algorithm_steps(l.algorithm, steps, "--steps");
    l.shifts = algorithm_shifts(l.algorithm, steps);
    l.first_frame = first;
    return l;
}
} // namespace

const char *method_name(Method m) {
    for (const auto &row : method_table())
        if (row.family == Family::Structured && row.method == m)
            return row.name;
    return "?";
}
const char *axis_name(Axis a) {
    return a == Axis::X ? "x" : "y";
}

// ---- compensation -----------------------------------------------------------------------------

Compensation gamma_compensation(double gamma) {
    if (!(gamma > 0.05 && gamma < 20))
        throw Error("--gamma must be between 0.05 and 20, got " + std::to_string(gamma));
    Compensation c;
    c.type = gamma == 1.0 ? "none" : "gamma";
    c.gamma = gamma;
    return c;
}

static void check_response(const std::vector<double> &r, const std::string &where) {
    if (r.size() != 256)
        throw Error(where + ": a response table needs 256 values (inputs 0..255), got " +
                    std::to_string(r.size()));
    for (size_t i = 0; i < r.size(); ++i) {
        if (!std::isfinite(r[i]))
            throw Error(where + ": response value " + std::to_string(i) + " is not finite");
        if (i && r[i] < r[i - 1])
            throw Error(where + ": response decreases at input " + std::to_string(i));
    }
    if (!(r[255] > r[0]))
        throw Error(where + ": response is flat (entry 255 must exceed entry 0)");
}

Compensation load_response(const std::string &path) {
    std::ifstream in(path);
    if (!in)
        throw Error(path + ": cannot open response file");
    std::vector<double> r;
    std::string tok;
    while (in >> tok) {
        char *end = nullptr;
        const double v = std::strtod(tok.c_str(), &end);
        if (end == tok.c_str() || *end)
            throw Error(path + ": '" + tok + "' is not a number");
        r.push_back(v);
    }
    check_response(r, path);
    Compensation c;
    c.type = "response";
    c.response = r;
    return c;
}

unsigned char encode_value(const Compensation &comp, double v) {
    v = std::clamp(v, 0.0, 1.0);
    double u = v;
    if (comp.type == "gamma") {
        u = std::pow(v, 1.0 / comp.gamma);
    } else if (comp.type == "response") {
        const auto &r = comp.response;
        const double target = r[0] + v * (r[255] - r[0]);
        // First input whose response reaches the target, interpolated between neighbours.
        auto it = std::lower_bound(r.begin(), r.end(), target);
        if (it == r.begin()) {
            u = 0;
        } else if (it == r.end()) {
            u = 1;
        } else {
            const size_t i = static_cast<size_t>(it - r.begin());
            const double lo = r[i - 1], hi = r[i];
            const double f = hi > lo ? (target - lo) / (hi - lo) : 0.0;
            u = (static_cast<double>(i) - 1 + f) / 255.0;
        }
    }
    return static_cast<unsigned char>(std::lround(std::clamp(u, 0.0, 1.0) * 255.0));
}

// ---- defaults -----------------------------------------------------------------------------------

std::vector<double> default_psp_periods(int extent) {
    // Finest 16 px (accuracy), coarsest 1.1 x extent (one period covers the projector with a
    // margin for noise at both ends), intermediate levels in geometric steps of at most 12.
    const double fine = std::min(16.0, std::max(4.0, extent / 4.0));
    const double top = 1.1 * extent;
    const int gaps =
        std::max(1, static_cast<int>(std::ceil(std::log(top / fine) / std::log(12.0))));
    std::vector<double> p;
    for (int i = 0; i <= gaps; ++i)
        p.push_back(top * std::pow(fine / top, static_cast<double>(i) / gaps));
    p.back() = fine;
    return p;
}

std::vector<double> default_heterodyne_periods(int extent) {
    // Three frequencies f, f - 1, f - sqrt(f) fringes over 1.1 x extent (Towers' optimum):
    // beats of 1 fringe (absolute) and sqrt(f) fringes, each step a ratio of sqrt(f).
    const double span = 1.1 * extent;
    int f = 64;
    while (f > 4 && span / f < 8)
        f /= 4;
    const double rf = std::sqrt(static_cast<double>(f));
    return {span / f, span / (f - 1), span / (f - rf)};
}

// ---- makers -------------------------------------------------------------------------------------

PatternSet make_psp(int width, int height, const PspOptions &opt, const Compensation &comp) {
    check_size(width, height);
    PatternSet s;
    s.method = Method::Psp;
    s.width = width;
    s.height = height;
    s.axes = opt.axes;
    s.compensation = comp;
    int frame = 0;
    for (Axis axis : parse_axes(opt.axes, "--axes")) {
        const int extent = axis == Axis::X ? width : height;
        std::vector<double> periods =
            opt.periods.empty() ? default_psp_periods(extent) : opt.periods;
        const size_t n = periods.size();
        if (!opt.steps.empty() && opt.steps.size() != 1 && opt.steps.size() != n)
            throw Error("--steps: give one value or one per period (" + std::to_string(n) + ")");
        if (!opt.algorithms.empty() && opt.algorithms.size() != 1 && opt.algorithms.size() != n)
            throw Error("--algorithm: give one name or one per period (" + std::to_string(n) + ")");
        for (size_t i = 0; i < n; ++i) {
            if (!(periods[i] >= 2.0))
                throw Error("--periods: period " + std::to_string(periods[i]) +
                            " is below 2 projector pixels");
            if (i && !(periods[i] < periods[i - 1]))
                throw Error("--periods: periods must decrease from coarse to fine");
        }
        if (periods[0] < extent)
            throw Error("--periods: the coarsest period (" + std::to_string(periods[0]) +
                        ") must cover the projector " + (axis == Axis::X ? "width" : "height") +
                        " (" + std::to_string(extent) + ") for absolute phase");
        for (size_t i = 0; i < n; ++i) {
            const int st = opt.steps.empty() ? 4 : opt.steps[opt.steps.size() == 1 ? 0 : i];
            const std::string alg = opt.algorithms.empty()
                                        ? "nstep"
                                        : opt.algorithms[opt.algorithms.size() == 1 ? 0 : i];
            s.levels.push_back(make_level(axis, periods[i], st, alg, frame));
            frame += st;
        }
    }
    name_files(s, frame);
    return s;
}

PatternSet make_gray(int width, int height, const GrayOptions &opt) {
    check_size(width, height);
    PatternSet s;
    s.method = Method::Gray;
    s.width = width;
    s.height = height;
    s.axes = opt.axes;
    s.white_frame = 0;
    s.black_frame = 1;
    int frame = 2;
    for (Axis axis : parse_axes(opt.axes, "--axes")) {
        GrayBlock g;
        g.axis = axis;
        g.unit = 1;
        g.bits = bits_for(axis == Axis::X ? width : height);
        g.first_frame = frame;
        frame += 2 * g.bits;
        s.gray.push_back(g);
    }
    name_files(s, frame);
    return s;
}

PatternSet make_gray_psp(int width, int height, const GrayPspOptions &opt,
                         const Compensation &comp) {
    check_size(width, height);
    if (opt.period < 4 || opt.period % 2)
        throw Error("--period must be an even number of projector pixels >= 4, got " +
                    std::to_string(opt.period));
    PatternSet s;
    s.method = Method::GrayPsp;
    s.width = width;
    s.height = height;
    s.axes = opt.axes;
    s.compensation = comp;
    s.white_frame = 0;
    s.black_frame = 1;
    int frame = 2;
    for (Axis axis : parse_axes(opt.axes, "--axes")) {
        const int extent = axis == Axis::X ? width : height;
        GrayBlock g;
        g.axis = axis;
        g.unit = opt.period / 2; // one bit finer than the period: the complementary code
        g.bits = bits_for((extent + g.unit - 1) / g.unit);
        g.first_frame = frame;
        frame += 2 * g.bits;
        s.gray.push_back(g);
        s.levels.push_back(make_level(axis, opt.period, opt.steps, opt.algorithm, frame));
        frame += opt.steps;
    }
    name_files(s, frame);
    return s;
}

PatternSet make_heterodyne(int width, int height, const HeterodyneOptions &opt,
                           const Compensation &comp) {
    check_size(width, height);
    PatternSet s;
    s.method = Method::Heterodyne;
    s.width = width;
    s.height = height;
    s.axes = opt.axes;
    s.compensation = comp;
    int frame = 0;
    for (Axis axis : parse_axes(opt.axes, "--axes")) {
        const int extent = axis == Axis::X ? width : height;
        auto p = opt.periods.empty() ? default_heterodyne_periods(extent) : opt.periods;
        if (p.size() != 3)
            throw Error("--periods: heterodyne needs three periods, got " +
                        std::to_string(p.size()));
        if (!(p[0] >= 3 && p[0] < p[1] && p[1] < p[2]))
            throw Error("--periods: heterodyne periods must increase and be >= 3 px");
        const double l12 = p[0] * p[1] / (p[1] - p[0]);
        if (l12 < extent)
            throw Error("--periods: the beat of the first two periods (" + std::to_string(l12) +
                        " px) must cover the projector extent (" + std::to_string(extent) + ")");
        for (double per : p) {
            s.levels.push_back(make_level(axis, per, opt.steps, opt.algorithm, frame));
            frame += opt.steps;
        }
    }
    name_files(s, frame);
    return s;
}

PatternSet make_ftp(int width, int height, const FtpOptions &opt, const Compensation &comp) {
    check_size(width, height);
    if (!(opt.period >= 3 && opt.period <= width / 4.0))
        throw Error("--period: the FTP carrier period must be between 3 and width/4 pixels");
    PatternSet s;
    s.method = Method::Ftp;
    s.width = width;
    s.height = height;
    s.axes = "x";
    s.compensation = comp;
    s.carrier_period = opt.period;
    s.carrier_frame = 0;
    int frame = 1;
    if (opt.reference) {
        s.reference_frame = frame++;
        s.marker_center = opt.period * std::round(width / 2.0 / opt.period);
        s.marker_width = opt.period / 2;
    }
    name_files(s, frame);
    return s;
}

// ---- rendering ----------------------------------------------------------------------------------

std::vector<cv::Mat> render_patterns(const PatternSet &s) {
    const int n = expected_frames(s, "pattern set");
    std::vector<cv::Mat> out(static_cast<size_t>(n));
    auto sinus = [&](const PhaseLevel &l, int step) {
        cv::Mat m(s.height, s.width, CV_8U);
        const double d = l.shifts[static_cast<size_t>(step)];
        std::vector<unsigned char> line(
            static_cast<size_t>(l.axis == Axis::X ? s.width : s.height));
        for (size_t c = 0; c < line.size(); ++c)
            line[c] =
                encode_value(s.compensation,
                             0.5 + 0.5 * std::cos(2 * kPi * static_cast<double>(c) / l.period + d));
        for (int y = 0; y < s.height; ++y) {
            auto *row = m.ptr<unsigned char>(y);
            for (int x = 0; x < s.width; ++x)
                row[x] =
                    l.axis == Axis::X ? line[static_cast<size_t>(x)] : line[static_cast<size_t>(y)];
        }
        return m;
    };
    for (const auto &l : s.levels)
        for (int k = 0; k < l.steps; ++k)
            out[static_cast<size_t>(l.first_frame + k)] = sinus(l, k);
    for (const auto &g : s.gray) {
        for (int b = 0; b < g.bits; ++b) {
            cv::Mat m(s.height, s.width, CV_8U);
            for (int y = 0; y < s.height; ++y) {
                auto *row = m.ptr<unsigned char>(y);
                for (int x = 0; x < s.width; ++x) {
                    const int c = g.axis == Axis::X ? x : y;
                    const int idx = c / g.unit;
                    const int code = idx ^ (idx >> 1);
                    row[x] = ((code >> (g.bits - 1 - b)) & 1) ? 255 : 0;
                }
            }
            if (g.inverse) {
                out[static_cast<size_t>(g.first_frame + 2 * b)] = m;
                out[static_cast<size_t>(g.first_frame + 2 * b + 1)] = 255 - m;
            } else {
                out[static_cast<size_t>(g.first_frame + b)] = m;
            }
        }
    }
    if (s.white_frame >= 0)
        out[static_cast<size_t>(s.white_frame)] =
            cv::Mat(s.height, s.width, CV_8U, cv::Scalar(255));
    if (s.black_frame >= 0)
        out[static_cast<size_t>(s.black_frame)] = cv::Mat(s.height, s.width, CV_8U, cv::Scalar(0));
    if (s.carrier_frame >= 0) {
        PhaseLevel l;
        l.period = s.carrier_period;
        l.steps = 1;
        l.shifts = {0.0};
        out[static_cast<size_t>(s.carrier_frame)] = sinus(l, 0);
    }
    if (s.reference_frame >= 0) {
        cv::Mat m(s.height, s.width, CV_8U, cv::Scalar(encode_value(s.compensation, 0.5)));
        const int x0 = static_cast<int>(std::ceil(s.marker_center - s.marker_width / 2));
        const int x1 = static_cast<int>(std::floor(s.marker_center + s.marker_width / 2));
        for (int x = std::max(0, x0); x <= std::min(s.width - 1, x1); ++x)
            m.col(x).setTo(255);
        out[static_cast<size_t>(s.reference_frame)] = m;
    }
    return out;
}

// ---- manifest -----------------------------------------------------------------------------------

std::string manifest_json(const PatternSet &s) {
    json j;
    j["method"] = method_name(s.method);
    j["version"] = s.version;
    j["projector"] = {{"width", s.width}, {"height", s.height}};
    j["axes"] = s.axes;
    if (!s.levels.empty()) {
        json lv = json::array();
        for (const auto &l : s.levels)
            lv.push_back({{"axis", axis_name(l.axis)},
                          {"period", l.period},
                          {"steps", l.steps},
                          {"algorithm", algorithm_name(l.algorithm)},
                          {"shifts", l.shifts},
                          {"first_frame", l.first_frame}});
        j["levels"] = lv;
    }
    if (!s.gray.empty()) {
        json gv = json::array();
        for (const auto &g : s.gray) {
            json b = {{"axis", axis_name(g.axis)},
                      {"bits", g.bits},
                      {"unit", g.unit},
                      {"first_frame", g.first_frame}};
            if (!g.inverse)
                b["inverse"] = false;
            gv.push_back(b);
        }
        j["gray"] = gv;
    }
    if (s.white_frame >= 0)
        j["white_frame"] = s.white_frame;
    if (s.black_frame >= 0)
        j["black_frame"] = s.black_frame;
    if (s.method == Method::Ftp) {
        json f = {{"carrier_period", s.carrier_period}, {"carrier_frame", s.carrier_frame}};
        if (s.reference_frame >= 0) {
            f["reference_frame"] = s.reference_frame;
            f["marker_center"] = s.marker_center;
            f["marker_width"] = s.marker_width;
        }
        j["ftp"] = f;
    }
    json c = {{"type", s.compensation.type}};
    if (s.compensation.type == "gamma")
        c["gamma"] = s.compensation.gamma;
    if (s.compensation.type == "response")
        c["response"] = s.compensation.response;
    j["compensation"] = c;
    j["patterns"] = s.files;
    if (!s.frame_files.empty()) {
        const auto roles = frame_roles(s);
        json fr = json::array();
        for (size_t i = 0; i < s.frame_files.size() && i < roles.size(); ++i)
            fr.push_back({{"file", s.frame_files[i]}, {"role", roles[i]}});
        for (const auto &f : s.ignored_files)
            fr.push_back({{"file", f}, {"role", "ignore"}});
        j["frames"] = fr;
    }
    return j.dump(2) + "\n";
}

namespace {
const json &field(const json &j, const char *key, const std::string &where) {
    if (!j.is_object() || !j.contains(key))
        throw Error(where + ": missing field \"" + key + "\"");
    return j.at(key);
}
int get_int(const json &j, const char *key, const std::string &where, int lo, int hi) {
    const json &v = field(j, key, where);
    if (!v.is_number_integer())
        throw Error(where + ": field \"" + key + "\" must be an integer");
    const long long x = v.get<long long>();
    if (x < lo || x > hi)
        throw Error(where + ": field \"" + key + "\" = " + std::to_string(x) + " is out of range " +
                    std::to_string(lo) + ".." + std::to_string(hi));
    return static_cast<int>(x);
}
double get_num(const json &j, const char *key, const std::string &where, double lo, double hi) {
    const json &v = field(j, key, where);
    if (!v.is_number())
        throw Error(where + ": field \"" + key + "\" must be a number");
    const double x = v.get<double>();
    if (!std::isfinite(x) || x < lo || x > hi)
        throw Error(where + ": field \"" + key + "\" = " + v.dump() + " is out of range");
    return x;
}
std::string get_str(const json &j, const char *key, const std::string &where) {
    const json &v = field(j, key, where);
    if (!v.is_string())
        throw Error(where + ": field \"" + key + "\" must be a string");
    return v.get<std::string>();
}
Axis get_axis(const json &j, const std::string &where) {
    const std::string a = get_str(j, "axis", where);
    if (a == "x")
        return Axis::X;
    if (a == "y")
        return Axis::Y;
    throw Error(where + ": field \"axis\" must be \"x\" or \"y\", got \"" + a + "\"");
}
// "frames": either N file names (entry i: the capture of pattern i) or a list of
// {"file": NAME, "role": ROLE} with each role of the set exactly once, plus any number of
// {"file": NAME, "role": "ignore"}.
void parse_frames(const json &fr, PatternSet &s, int nframes, const std::string &where) {
    const std::string w = where + ": frames";
    if (!fr.is_array() || fr.empty())
        throw Error(w + ": must be a non-empty array of file names or {\"file\", \"role\"} "
                        "objects");
    const auto roles = frame_roles(s);
    std::vector<std::string> files(static_cast<size_t>(nframes));
    std::vector<int> given(static_cast<size_t>(nframes), -1); // entry that names frame i
    std::vector<std::pair<std::string, size_t>> seen;         // file name, entry
    const bool positional = fr[0].is_string();
    for (size_t i = 0; i < fr.size(); ++i) {
        const std::string wi = w + "[" + std::to_string(i) + "]";
        std::string file, role;
        if (positional) {
            if (!fr[i].is_string())
                throw Error(wi + ": mixes file names and {\"file\", \"role\"} objects");
            file = fr[i].get<std::string>();
        } else {
            if (!fr[i].is_object())
                throw Error(wi + ": mixes file names and {\"file\", \"role\"} objects");
            file = get_str(fr[i], "file", wi);
            role = get_str(fr[i], "role", wi);
            for (auto it = fr[i].begin(); it != fr[i].end(); ++it)
                if (it.key() != "file" && it.key() != "role")
                    throw Error(wi + ": unknown field \"" + it.key() + "\" (known: file, role)");
        }
        io::check_plain_name(file, wi + ": file");
        for (const auto &f : seen)
            if (f.first == file)
                throw Error(wi + ": file \"" + file + "\" is named twice (also frames[" +
                            std::to_string(f.second) + "])");
        seen.emplace_back(file, i);
        if (positional) {
            if (fr.size() != static_cast<size_t>(nframes))
                throw Error(w + ": lists " + std::to_string(fr.size()) + " files but the set has " +
                            std::to_string(nframes) +
                            " patterns (or use {\"file\", \"role\"} objects)");
            files[i] = file;
            given[i] = static_cast<int>(i);
            continue;
        }
        if (role == "ignore") {
            s.ignored_files.push_back(file);
            continue;
        }
        const auto r = std::find(roles.begin(), roles.end(), role);
        if (r == roles.end()) {
            std::string all;
            for (const auto &x : roles)
                all += (all.empty() ? "" : ", ") + x;
            throw Error(wi + ": unknown role \"" + role + "\" (this set's roles: " + all +
                        "; or \"ignore\")");
        }
        const size_t k = static_cast<size_t>(r - roles.begin());
        if (given[k] >= 0)
            throw Error(wi + ": role \"" + role + "\" is given twice (also frames[" +
                        std::to_string(given[k]) + "])");
        given[k] = static_cast<int>(i);
        files[k] = file;
    }
    for (size_t k = 0; k < given.size(); ++k)
        if (given[k] < 0)
            throw Error(w + ": no frame for role \"" + roles[k] + "\" (pattern " +
                        std::to_string(k) + ", " + s.files[k] + ")");
    s.frame_files = files;
}
} // namespace

namespace {
// "levels": the phase levels, each checked against its algorithm.
void parse_levels(const json &j, const std::string &where, PatternSet &s) {
    const json &lv = j["levels"];
    if (!lv.is_array())
        throw Error(where + ": field \"levels\" must be an array");
    for (size_t i = 0; i < lv.size(); ++i) {
        const std::string w = where + ": levels[" + std::to_string(i) + "]";
        PhaseLevel l;
        l.axis = get_axis(lv[i], w);
        l.period = get_num(lv[i], "period", w, 2.0, 1e6);
        l.steps = get_int(lv[i], "steps", w, 3, 64);
        l.algorithm = parse_algorithm(get_str(lv[i], "algorithm", w), w);
        check_algorithm_steps(l.algorithm, l.steps, w);
        const json &sh = field(lv[i], "shifts", w);
        if (!sh.is_array() || static_cast<int>(sh.size()) != l.steps)
            throw Error(w + ": field \"shifts\" must list " + std::to_string(l.steps) + " numbers");
        const auto nominal = algorithm_shifts(l.algorithm, l.steps);
        for (size_t k = 0; k < sh.size(); ++k) {
            if (!sh[k].is_number() || std::fabs(sh[k].get<double>() - nominal[k]) > 1e-6)
                throw Error(w + ": shift " + std::to_string(k) + " does not match algorithm " +
                            algorithm_name(l.algorithm));
            l.shifts.push_back(sh[k].get<double>());
        }
        l.first_frame = get_int(lv[i], "first_frame", w, 0, 100000);
        s.levels.push_back(l);
    }
}

// "gray": the Gray code blocks.
void parse_gray_blocks(const json &j, const std::string &where, PatternSet &s) {
    const json &gv = j["gray"];
    if (!gv.is_array())
        throw Error(where + ": field \"gray\" must be an array");
    for (size_t i = 0; i < gv.size(); ++i) {
        const std::string w = where + ": gray[" + std::to_string(i) + "]";
        GrayBlock g;
        g.axis = get_axis(gv[i], w);
        g.bits = get_int(gv[i], "bits", w, 1, 16);
        g.unit = get_int(gv[i], "unit", w, 1, 16384);
        g.first_frame = get_int(gv[i], "first_frame", w, 0, 100000);
        if (gv[i].contains("inverse")) {
            if (!gv[i]["inverse"].is_boolean())
                throw Error(w + ": field \"inverse\" must be true or false");
            g.inverse = gv[i]["inverse"].get<bool>();
        }
        s.gray.push_back(g);
    }
}

// "ftp": the carrier and the optional reference frame with its marker stripe.
void parse_ftp_fields(const json &j, const std::string &where, PatternSet &s) {
    const json &f = field(j, "ftp", where);
    const std::string w = where + ": ftp";
    s.carrier_period = get_num(f, "carrier_period", w, 3.0, s.width / 4.0);
    s.carrier_frame = get_int(f, "carrier_frame", w, 0, 100000);
    if (f.contains("reference_frame")) {
        s.reference_frame = get_int(f, "reference_frame", w, 0, 100000);
        s.marker_center = get_num(f, "marker_center", w, 0, s.width - 1);
        s.marker_width = get_num(f, "marker_width", w, 1, s.width);
    }
}

// "compensation": none, a gamma or a response table.
void parse_compensation(const json &j, const std::string &where, PatternSet &s) {
    const json &c = j["compensation"];
    const std::string w = where + ": compensation";
    s.compensation.type = get_str(c, "type", w);
    if (s.compensation.type == "gamma") {
        s.compensation.gamma = get_num(c, "gamma", w, 0.05, 20);
    } else if (s.compensation.type == "response") {
        const json &r = field(c, "response", w);
        if (!r.is_array())
            throw Error(w + ": field \"response\" must be an array");
        for (const auto &v : r) {
            if (!v.is_number())
                throw Error(w + ": field \"response\" must hold numbers");
            s.compensation.response.push_back(v.get<double>());
        }
        check_response(s.compensation.response, w);
    } else if (s.compensation.type != "none") {
        throw Error(w + ": unknown type \"" + s.compensation.type + "\"");
    }
}

// "patterns": plain .png file names in projection order.
void parse_pattern_files(const json &j, const std::string &where, PatternSet &s) {
    const json &pats = field(j, "patterns", where);
    if (!pats.is_array() || pats.empty())
        throw Error(where + ": field \"patterns\" must be a non-empty array of file names");
    for (const auto &p : pats) {
        if (!p.is_string())
            throw Error(where + ": field \"patterns\" must hold file names");
        const std::string name = p.get<std::string>();
        io::check_plain_name(name, where + ": pattern file name");
        if (name.size() < 5 || name.substr(name.size() - 4) != ".png")
            throw Error(where + ": pattern file name \"" + name + "\" is not a plain .png name");
        s.files.push_back(name);
    }
}

// The structure each method needs, per coded axis: levels, gray blocks and their extents.
void check_structure(const std::vector<Axis> &axes, const std::string &method,
                     const std::string &where, const PatternSet &s) {
    // Structure per method.
    for (Axis a : axes) {
        std::vector<const PhaseLevel *> lv;
        for (const auto &l : s.levels)
            if (l.axis == a)
                lv.push_back(&l);
        int ng = 0;
        for (const auto &g : s.gray)
            ng += g.axis == a;
        const int extent = extent_of(s, a);
        const std::string w = where + ": axis " + axis_name(a);
        switch (s.method) {
            case Method::Psp:
                if (lv.empty())
                    throw Error(w + ": psp needs at least one level");
                if (lv[0]->period < extent)
                    throw Error(w + ": the coarsest period (" + std::to_string(lv[0]->period) +
                                ") is shorter than the projector extent " + std::to_string(extent));
                for (size_t i = 1; i < lv.size(); ++i)
                    if (!(lv[i]->period < lv[i - 1]->period))
                        throw Error(w + ": psp levels must go from coarse to fine");
                break;
            case Method::Heterodyne: {
                if (lv.size() != 3)
                    throw Error(w + ": heterodyne needs exactly three levels");
                const double p0 = lv[0]->period, p1 = lv[1]->period, p2 = lv[2]->period;
                if (!(p0 < p1 && p1 < p2))
                    throw Error(w + ": heterodyne periods must increase");
                if (p0 * p1 / (p1 - p0) < extent)
                    throw Error(w + ": the beat of the first two periods does not cover the "
                                    "projector extent");
                break;
            }
            case Method::Gray:
                if (ng != 1 || !lv.empty())
                    throw Error(w + ": gray needs one gray block and no levels");
                break;
            case Method::GrayPsp:
                if (ng != 1 || lv.size() != 1)
                    throw Error(w + ": gray-psp needs one gray block and one level");
                break;
            case Method::Ftp:
                break;
        }
        for (const auto &g : s.gray) {
            if (g.axis != a)
                continue;
            if ((1LL << g.bits) * g.unit < extent)
                throw Error(w + ": " + std::to_string(g.bits) + " gray bits of unit " +
                            std::to_string(g.unit) + " do not cover the projector extent");
            if (s.method == Method::GrayPsp && 2 * g.unit != static_cast<int>(lv[0]->period))
                throw Error(w + ": gray-psp needs a gray unit of half the period");
        }
    }
    for (const auto &l : s.levels)
        if (std::find(axes.begin(), axes.end(), l.axis) == axes.end())
            throw Error(where + ": a level codes axis " + axis_name(l.axis) + " not in \"axes\"");
    // gray-psp takes its signal checks (and, without inverse patterns, the bit threshold) from
    // the phase level, so white and black frames are optional there, but come as a pair.
    if (s.method == Method::Gray && (s.white_frame < 0 || s.black_frame < 0))
        throw Error(where + ": " + method + " needs \"white_frame\" and \"black_frame\"");
    if (s.method == Method::GrayPsp && (s.white_frame < 0) != (s.black_frame < 0))
        throw Error(where + ": \"white_frame\" and \"black_frame\" go together");
}

} // namespace

PatternSet parse_manifest(const std::string &text, const std::string &where) {
    json j;
    try {
        j = json::parse(text);
    } catch (const std::exception &e) {
        throw Error(where + ": not valid JSON (" + std::string(e.what()) + ")");
    }
    if (!j.is_object())
        throw Error(where + ": the manifest must be a JSON object");
    PatternSet s;
    const std::string method = get_str(j, "method", where);
    s.method = parse_method(method, where);
    {
        const json &v = field(j, "version", where);
        if (!v.is_number_integer() || v.get<long long>() != 1)
            throw Error(where + ": unsupported manifest version " + v.dump() +
                        " (this decoder reads version 1)");
    }
    const json &proj = field(j, "projector", where);
    s.width = get_int(proj, "width", where + ": projector", 8, 16384);
    s.height = get_int(proj, "height", where + ": projector", 8, 16384);
    s.axes = get_str(j, "axes", where);
    const auto axes = parse_axes(s.axes, where + ": field \"axes\"");
    if (s.method == Method::Ftp && s.axes != "x")
        throw Error(where + ": ftp codes projector columns only (axes must be \"x\")");

    if (j.contains("levels"))
        parse_levels(j, where, s);
    if (j.contains("gray"))
        parse_gray_blocks(j, where, s);
    if (j.contains("white_frame"))
        s.white_frame = get_int(j, "white_frame", where, 0, 100000);
    if (j.contains("black_frame"))
        s.black_frame = get_int(j, "black_frame", where, 0, 100000);
    if (s.method == Method::Ftp)
        parse_ftp_fields(j, where, s);
    if (j.contains("compensation"))
        parse_compensation(j, where, s);
    parse_pattern_files(j, where, s);
    check_structure(axes, method, where, s);
    const int nframes = expected_frames(s, where);
    if (j.contains("frames"))
        parse_frames(j["frames"], s, nframes, where);
    return s;
}

int expected_frames(const PatternSet &s, const std::string &where) {
    std::vector<int> use;
    auto mark = [&](int first, int count, const std::string &what) {
        if (first < 0)
            return;
        if (static_cast<size_t>(first + count) > use.size())
            use.resize(static_cast<size_t>(first + count), 0);
        for (int i = first; i < first + count; ++i)
            if (use[static_cast<size_t>(i)]++)
                throw Error(where + ": frame " + std::to_string(i) + " has two roles (" + what +
                            ")");
    };
    for (const auto &l : s.levels)
        mark(l.first_frame, l.steps, "phase level");
    for (const auto &g : s.gray)
        mark(g.first_frame, g.inverse ? 2 * g.bits : g.bits, "gray block");
    mark(s.white_frame, 1, "white");
    mark(s.black_frame, 1, "black");
    mark(s.carrier_frame, 1, "carrier");
    mark(s.reference_frame, 1, "reference");
    for (size_t i = 0; i < use.size(); ++i)
        if (!use[i])
            throw Error(where + ": frame " + std::to_string(i) + " has no role");
    if (use.size() != s.files.size())
        throw Error(where + ": \"patterns\" lists " + std::to_string(s.files.size()) +
                    " files but the parameters describe " + std::to_string(use.size()) + " frames");
    return static_cast<int>(use.size());
}

std::vector<std::string> frame_roles(const PatternSet &s) {
    std::vector<std::string> roles;
    auto put = [&](int frame, const std::string &role) {
        if (frame < 0)
            return;
        if (roles.size() <= static_cast<size_t>(frame))
            roles.resize(static_cast<size_t>(frame) + 1);
        roles[static_cast<size_t>(frame)] = role;
    };
    for (size_t i = 0; i < s.levels.size(); ++i)
        for (int k = 0; k < s.levels[i].steps; ++k)
            put(s.levels[i].first_frame + k,
                "level " + std::to_string(i) + " step " + std::to_string(k));
    for (size_t i = 0; i < s.gray.size(); ++i)
        for (int b = 0; b < s.gray[i].bits; ++b) {
            const std::string r = "gray " + std::to_string(i) + " bit " + std::to_string(b);
            if (s.gray[i].inverse) {
                put(s.gray[i].first_frame + 2 * b, r);
                put(s.gray[i].first_frame + 2 * b + 1, r + " inverse");
            } else {
                put(s.gray[i].first_frame + b, r);
            }
        }
    put(s.white_frame, "white");
    put(s.black_frame, "black");
    put(s.carrier_frame, "carrier");
    put(s.reference_frame, "reference");
    return roles;
}

std::string read_manifest_text(const std::string &path, const std::string &what) {
    return io::read_bounded_text(path, what);
}

PatternSet load_manifest(const std::string &dir) {
    const std::string path = (std::filesystem::path(dir) / "manifest.json").string();
    return parse_manifest(read_manifest_text(path), path);
}

void write_pattern_set(const PatternSet &set, const std::string &dir) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec)
        throw Error(dir + ": cannot create the directory (" + ec.message() + ")");
    const auto images = render_patterns(set);
    for (size_t i = 0; i < images.size(); ++i) {
        const std::string p = (std::filesystem::path(dir) / set.files[i]).string();
        io::write_image(p, images[i]); // checked to the close
    }
    const std::string mp = (std::filesystem::path(dir) / "manifest.json").string();
    io::write_text(mp, manifest_json(set)); // checked through the close
}

} // namespace fringe::patterns
