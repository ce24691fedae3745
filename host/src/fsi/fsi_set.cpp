// Fourier single-pixel imaging pattern sets: frequencies, frames, images and the manifest.
#include "fsi/fsi_set.hpp"

#include "core/error.hpp"
#include "io/atomic.hpp"
#include "io/bounded_read.hpp"
#include "io/outputs.hpp"
#include "patterns/pattern_set.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace fringe::fsi {

using json = nlohmann::json;
namespace {
constexpr double kPi = 3.14159265358979323846;
bool power_of_two(int v) {
    return v > 0 && (v & (v - 1)) == 0;
}
} // namespace

const char *method_name(Method m) {
    return m == Method::Full ? "fsi" : "fsi-local";
}

bool find_method(const std::string &name, Method &m) {
    for (Method x : {Method::Full, Method::Local})
        if (name == method_name(x)) {
            m = x;
            return true;
        }
    return false;
}

Method parse_method(const std::string &name, const std::string &where) {
    Method m = Method::Local;
    if (!find_method(name, m))
        throw Error(where + ": \"" + name + "\" is not fsi or fsi-local");
    return m;
}

int make_frequencies(int gw, int gh, std::vector<Frequency> &out) {
    out.clear();
    int plane = 0, frame = 0;
    for (int ky = 0; ky < gh; ++ky) {
        for (int kx = 0; kx < gw; ++kx) {
            const int cx = (gw - kx) % gw, cy = (gh - ky) % gh;
            const int idx = ky * gw + kx, cidx = cy * gw + cx;
            if (idx > cidx)
                continue; // the conjugate partner was taken
            Frequency f;
            f.kx = kx;
            f.ky = ky;
            f.real_only = idx == cidx;
            f.plane_re = plane++;
            f.plane_im = f.real_only ? -1 : plane++;
            f.first_frame = frame;
            frame += f.real_only ? 2 : 4;
            out.push_back(f);
        }
    }
    return frame;
}

FsiSet make_fsi_set(int width, int height, const FsiOptions &opt,
                    const patterns::Compensation &comp) {
    if (width <= 0 || height <= 0 || width > 16384 || height > 16384)
        throw Error("--projector: size must be 1..16384 in each direction");
    FsiSet s;
    s.method = opt.method;
    s.width = width;
    s.height = height;
    s.compensation = comp;
    s.region = opt.region.area() > 0 ? opt.region : cv::Rect(0, 0, width, height);
    if (s.region.x < 0 || s.region.y < 0 || s.region.x + s.region.width > width ||
        s.region.y + s.region.height > height)
        throw Error("--region: " + std::to_string(s.region.width) + "x" +
                    std::to_string(s.region.height) + "+" + std::to_string(s.region.x) + "+" +
                    std::to_string(s.region.y) + " is not inside the " + std::to_string(width) +
                    "x" + std::to_string(height) + " projector");
    if (opt.block < 1 || opt.block > 256)
        throw Error("--block: must be 1..256 projector pixels");
    s.block = opt.block;
    if (s.method == Method::Local) {
        if (!power_of_two(opt.period) || opt.period < 4 || opt.period > 64)
            throw Error("--period: p must be a power of two in 4..64 (got " +
                        std::to_string(opt.period) + ")");
        s.grid_w = s.grid_h = opt.period;
        if (s.region.width < opt.period * s.block || s.region.height < opt.period * s.block)
            throw Error("--region: must hold at least one p x p tile of blocks (" +
                        std::to_string(opt.period * s.block) + " projector pixels)");
    } else {
        const int gw = opt.grid_w > 0 ? opt.grid_w : s.region.width / s.block;
        const int gh = opt.grid_h > 0 ? opt.grid_h : s.region.height / s.block;
        if (gw * s.block != s.region.width || gh * s.block != s.region.height)
            throw Error("--region/--block: the region (" + std::to_string(s.region.width) + "x" +
                        std::to_string(s.region.height) + ") must be a whole number of " +
                        std::to_string(s.block) + "-pixel blocks");
        if (gw < 2 || gh < 2 || static_cast<long long>(gw) * gh > 65536)
            throw Error("--region/--block: the grid " + std::to_string(gw) + "x" +
                        std::to_string(gh) +
                        " must be at least 2x2 and at most 65536 cells (use a coarser --block "
                        "or a smaller --region)");
        s.grid_w = gw;
        s.grid_h = gh;
    }
    s.fsi_frames = make_frequencies(s.grid_w, s.grid_h, s.freqs);
    char name[64];
    for (int i = 0; i < s.fsi_frames; ++i) {
        std::snprintf(name, sizeof name, "fsi_%05d.png", i);
        s.files.push_back(name);
    }
    if (s.method == Method::Local) {
        patterns::PspOptions po;
        po.axes = "xy";
        po.periods = opt.coarse_periods;
        s.coarse = patterns::make_psp(width, height, po, comp);
        for (size_t i = 0; i < s.coarse.files.size(); ++i) {
            std::snprintf(name, sizeof name, "coarse_%03zu.png", i);
            s.coarse.files[i] = name;
            s.files.push_back(name);
        }
        s.has_coarse = true;
    }
    return s;
}

double pattern_value(const FsiSet &s, const Frequency &f, int shift, int x, int y) {
    if (!s.region.contains(cv::Point(x, y)))
        return 0.0;
    int cx = (x - s.region.x) / s.block, cy = (y - s.region.y) / s.block;
    cx %= s.grid_w;
    cy %= s.grid_h;
    // Integer phase numerators keep the pattern exactly periodic.
    const double t = static_cast<double>((f.kx * cx) % s.grid_w) / s.grid_w +
                     static_cast<double>((f.ky * cy) % s.grid_h) / s.grid_h;
    return 0.5 + 0.5 * std::cos(2 * kPi * t + shift * kPi / 2);
}

std::vector<FrameRole> frame_roles(const FsiSet &s) {
    std::vector<FrameRole> r(static_cast<size_t>(s.total_frames()));
    for (size_t fi = 0; fi < s.freqs.size(); ++fi) {
        const Frequency &f = s.freqs[fi];
        if (f.real_only) {
            r[static_cast<size_t>(f.first_frame)] = {int(fi), 0};
            r[static_cast<size_t>(f.first_frame + 1)] = {int(fi), 2};
        } else {
            for (int k = 0; k < 4; ++k)
                r[static_cast<size_t>(f.first_frame + k)] = {int(fi), k};
        }
    }
    return r;
}

std::vector<cv::Mat> render_coarse(const FsiSet &s) {
    if (!s.has_coarse)
        return {};
    return patterns::render_patterns(s.coarse);
}

cv::Mat render_frame(const FsiSet &s, int frame) {
    if (frame < 0 || frame >= s.total_frames())
        throw Error("fsi: frame " + std::to_string(frame) + " is outside the set");
    if (frame >= s.fsi_frames)
        return render_coarse(s)[static_cast<size_t>(frame - s.fsi_frames)];
    const FrameRole role = frame_roles(s)[static_cast<size_t>(frame)];
    const Frequency &f = s.freqs[static_cast<size_t>(role.freq)];
    // One table entry per cell of the grid, then tiled over the region.
    cv::Mat cell(s.grid_h, s.grid_w, CV_8U);
    for (int cy = 0; cy < s.grid_h; ++cy)
        for (int cx = 0; cx < s.grid_w; ++cx)
            cell.at<unsigned char>(cy, cx) = patterns::encode_value(
                s.compensation, pattern_value(s, f, role.shift, s.region.x + cx * s.block,
                                              s.region.y + cy * s.block));
    cv::Mat m(s.height, s.width, CV_8U, cv::Scalar(patterns::encode_value(s.compensation, 0.0)));
    for (int y = s.region.y; y < s.region.y + s.region.height; ++y) {
        unsigned char *row = m.ptr<unsigned char>(y);
        const unsigned char *c = cell.ptr<unsigned char>(((y - s.region.y) / s.block) % s.grid_h);
        for (int x = s.region.x; x < s.region.x + s.region.width; ++x)
            row[x] = c[((x - s.region.x) / s.block) % s.grid_w];
    }
    return m;
}

// ---- manifest --------------------------------------------------------------------------------

namespace {
json compensation_json(const patterns::Compensation &c) {
    json j = {{"type", c.type}};
    if (c.type == "gamma")
        j["gamma"] = c.gamma;
    if (c.type == "response")
        j["response"] = c.response;
    return j;
}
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
} // namespace

std::string manifest_json(const FsiSet &s) {
    json j;
    j["method"] = method_name(s.method);
    j["version"] = s.version;
    j["projector"] = {{"width", s.width}, {"height", s.height}};
    j["region"] = {{"x", s.region.x},
                   {"y", s.region.y},
                   {"width", s.region.width},
                   {"height", s.region.height}};
    j["block"] = s.block;
    j["grid"] = {{"width", s.grid_w}, {"height", s.grid_h}};
    if (s.method == Method::Local)
        j["period"] = s.grid_w;
    j["offset"] = 0.5;
    j["amplitude"] = 0.5;
    j["frequencies"] = s.freqs.size();
    j["fsi_frames"] = s.fsi_frames;
    j["frame_order"] = "canonical-half-plane-v1";
    if (s.has_coarse) {
        j["coarse_first_frame"] = s.fsi_frames;
        j["coarse"] = json::parse(patterns::manifest_json(s.coarse));
    }
    j["compensation"] = compensation_json(s.compensation);
    j["patterns"] = s.files;
    return j.dump(2) + "\n";
}

FsiSet parse_manifest(const std::string &text, const std::string &where) {
    json j;
    try {
        j = json::parse(text);
    } catch (const std::exception &e) {
        throw Error(where + ": not valid JSON (" + std::string(e.what()) + ")");
    }
    if (!j.is_object())
        throw Error(where + ": the manifest must be a JSON object");
    const json &m = field(j, "method", where);
    FsiOptions opt;
    if (!m.is_string() || !find_method(m.get<std::string>(), opt.method))
        throw Error(where + ": field \"method\" must be \"fsi\" or \"fsi-local\"");
    if (get_int(j, "version", where, 1, 1000) != 1)
        throw Error(where + ": unsupported manifest version (this decoder reads version 1)");
    const json &pj = field(j, "projector", where);
    const int W = get_int(pj, "width", where + " projector", 1, 16384);
    const int H = get_int(pj, "height", where + " projector", 1, 16384);
    const json &rj = field(j, "region", where);
    opt.region = cv::Rect(get_int(rj, "x", where + " region", 0, W - 1),
                          get_int(rj, "y", where + " region", 0, H - 1),
                          get_int(rj, "width", where + " region", 1, W),
                          get_int(rj, "height", where + " region", 1, H));
    opt.block = get_int(j, "block", where, 1, 256);
    const json &gj = field(j, "grid", where);
    const int gw = get_int(gj, "width", where + " grid", 2, 65536);
    const int gh = get_int(gj, "height", where + " grid", 2, 65536);
    if (opt.method == Method::Local) {
        opt.period = get_int(j, "period", where, 4, 64);
        if (gw != opt.period || gh != opt.period)
            throw Error(where + ": grid must be period x period for fsi-local");
    } else {
        opt.grid_w = gw;
        opt.grid_h = gh;
    }
    const json &cj = field(j, "compensation", where);
    patterns::Compensation comp;
    {
        const json &t = field(cj, "type", where + " compensation");
        if (!t.is_string())
            throw Error(where + ": compensation type must be a string");
        comp.type = t.get<std::string>();
        if (comp.type == "gamma") {
            const json &g = field(cj, "gamma", where + " compensation");
            if (!g.is_number() || !(g.get<double>() > 0) || !std::isfinite(g.get<double>()))
                throw Error(where + ": compensation gamma must be a positive number");
            comp.gamma = g.get<double>();
        } else if (comp.type == "response") {
            const json &r = field(cj, "response", where + " compensation");
            if (!r.is_array() || r.size() != 256)
                throw Error(where + ": compensation response must be 256 numbers");
            for (const auto &v : r) {
                if (!v.is_number())
                    throw Error(where + ": compensation response must be 256 numbers");
                comp.response.push_back(v.get<double>());
            }
        } else if (comp.type != "none") {
            throw Error(where + ": unknown compensation type \"" + comp.type + "\"");
        }
    }
    if (opt.method == Method::Local) {
        const json &co = field(j, "coarse", where);
        const patterns::PatternSet coarse = patterns::parse_manifest(co.dump(), where + " coarse");
        if (coarse.method != patterns::Method::Psp || coarse.axes != "xy")
            throw Error(where + ": the coarse set must be a psp set of both axes");
        if (coarse.width != W || coarse.height != H)
            throw Error(where + ": the coarse set is for another projector size");
        opt.coarse_periods.clear();
        FsiSet s;
        try {
            s = make_fsi_set(W, H, opt, comp);
        } catch (const Error &e) {
            throw Error(where + ": " + e.what());
        }
        s.coarse = coarse;
        s.files.resize(static_cast<size_t>(s.fsi_frames));
        for (const auto &f : coarse.files)
            s.files.push_back(f);
        if (get_int(j, "coarse_first_frame", where, 0, 1 << 30) != s.fsi_frames)
            throw Error(where + ": coarse_first_frame does not follow the sinusoid frames");
        if (get_int(j, "fsi_frames", where, 1, 1 << 30) != s.fsi_frames)
            throw Error(where + ": fsi_frames does not match the grid (" +
                        std::to_string(s.fsi_frames) + " expected)");
        const json &pl = field(j, "patterns", where);
        if (!pl.is_array() || pl.size() != s.files.size())
            throw Error(where + ": \"patterns\" must list " + std::to_string(s.files.size()) +
                        " files");
        for (size_t i = 0; i < static_cast<size_t>(s.fsi_frames); ++i) {
            if (!pl[i].is_string())
                throw Error(where + ": \"patterns\" must be file names");
            io::check_plain_name(pl[i].get<std::string>(), where + ": pattern file name");
            s.files[i] = pl[i].get<std::string>();
        }
        return s;
    }
    FsiSet s;
    try {
        s = make_fsi_set(W, H, opt, comp);
    } catch (const Error &e) {
        throw Error(where + ": " + e.what());
    }
    if (get_int(j, "fsi_frames", where, 1, 1 << 30) != s.fsi_frames)
        throw Error(where + ": fsi_frames does not match the grid (" +
                    std::to_string(s.fsi_frames) + " expected)");
    const json &pl = field(j, "patterns", where);
    if (!pl.is_array() || pl.size() != s.files.size())
        throw Error(where + ": \"patterns\" must list " + std::to_string(s.files.size()) +
                    " files");
    for (size_t i = 0; i < s.files.size(); ++i) {
        if (!pl[i].is_string())
            throw Error(where + ": \"patterns\" must be file names");
        s.files[i] = pl[i].get<std::string>();
    }
    return s;
}

namespace {
std::string read_text(const std::string &path) {
    return patterns::read_manifest_text(path); // bounded, regular files only
}
} // namespace

FsiSet load_manifest(const std::string &dir) {
    const std::string p = dir + "/manifest.json";
    return parse_manifest(read_text(p), p);
}

bool is_fsi_manifest(const std::string &dir) {
    try {
        const json j = json::parse(read_text(dir + "/manifest.json"));
        Method m;
        return j.is_object() && j.contains("method") && j["method"].is_string() &&
               find_method(j["method"].get<std::string>(), m);
    } catch (const std::exception &) {
        return false;
    }
}

void write_fsi_set(const FsiSet &s, const std::string &dir, void (*progress)(int, int)) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec)
        throw Error(dir + ": cannot create the directory (" + ec.message() + ")");
    const int n = s.total_frames();
    std::vector<cv::Mat> coarse;
    if (s.has_coarse)
        coarse = render_coarse(s);
    for (int i = 0; i < n; ++i) {
        const cv::Mat img =
            i < s.fsi_frames ? render_frame(s, i) : coarse[static_cast<size_t>(i - s.fsi_frames)];
        const std::string p = dir + "/" + s.files[static_cast<size_t>(i)];
        io::write_image(p, img); // checked to the close
        if (progress)
            progress(i + 1, n);
    }
    const std::string mp = dir + "/manifest.json";
    io::write_text(mp, manifest_json(s)); // checked through the close
}

} // namespace fringe::fsi
