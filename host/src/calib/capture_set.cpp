// Calibration and response capture sets and their manifests.
#include "calib/capture_set.hpp"

#include "core/error.hpp"
#include "io/atomic.hpp"
#include "io/bounded_read.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace fringe::calib {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

std::string read_text(const std::string &path, const std::string &what) {
    return io::read_bounded_text(path, what); // bounded, regular files only
}

void write_text(const std::string &path, const std::string &text) {
    std::ofstream out(path);
    out << text;
    out.close();
    if (!out)
        throw Error(path + ": cannot write the manifest");
}

void make_dir(const std::string &dir) {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec)
        throw Error(dir + ": cannot create the directory (" + ec.message() + ")");
}

json parse_json(const std::string &text, const std::string &where) {
    try {
        json j = json::parse(text);
        if (!j.is_object())
            throw Error(where + ": the manifest must be a JSON object");
        return j;
    } catch (const json::exception &e) {
        throw Error(where + ": not valid JSON (" + std::string(e.what()) + ")");
    }
}

} // namespace

patterns::PatternSet make_calib_set(int width, int height, const CalibSetOptions &opt) {
    patterns::GrayPspOptions g;
    g.axes = "xy";
    g.period = opt.period;
    g.steps = opt.steps;
    return patterns::make_gray_psp(width, height, g, patterns::Compensation{});
}

std::string calib_manifest_json(const patterns::PatternSet &set) {
    json j = json::parse(patterns::manifest_json(set));
    j["method"] = "calib";
    j["decode_method"] = "gray-psp";
    return j.dump(2) + "\n";
}

patterns::PatternSet parse_calib_manifest(const std::string &text, const std::string &where) {
    json j = parse_json(text, where);
    if (!j.contains("method") || !j["method"].is_string())
        throw Error(where + ": missing field \"method\"");
    if (j["method"] != "calib")
        throw Error(where + ": method is \"" + j["method"].get<std::string>() +
                    "\", a calibration capture needs a set made by `fringe patterns --method "
                    "calib`");
    if (!j.contains("decode_method") || j["decode_method"] != "gray-psp")
        throw Error(where + ": field \"decode_method\" must be \"gray-psp\"");
    j["method"] = "gray-psp";
    j.erase("decode_method");
    patterns::PatternSet s = patterns::parse_manifest(j.dump(), where);
    if (s.axes != "xy")
        throw Error(where + ": a calib set must code both projector axes (axes \"xy\"), got \"" +
                    s.axes + "\"");
    if (s.white_frame < 0)
        throw Error(where + ": a calib set needs a white frame");
    return s;
}

patterns::PatternSet load_calib_set(const std::string &dir) {
    const std::string path = (fs::path(dir) / "manifest.json").string();
    return parse_calib_manifest(read_text(path, "manifest"), path);
}

void write_calib_set(const patterns::PatternSet &set, const std::string &dir) {
    patterns::write_pattern_set(set, dir);
    write_text((fs::path(dir) / "manifest.json").string(), calib_manifest_json(set));
}

ResponseSet make_response_set(int width, int height, int count) {
    if (width < 8 || height < 8 || width > 16384 || height > 16384)
        throw Error("projector size " + std::to_string(width) + "x" + std::to_string(height) +
                    " is out of range (8..16384 per side)");
    if (count < 2 || count > 256)
        throw Error("--levels must be between 2 and 256, got " + std::to_string(count));
    ResponseSet s;
    s.width = width;
    s.height = height;
    char buf[32];
    for (int i = 0; i < count; ++i) {
        s.levels.push_back(static_cast<int>((255L * i + (count - 1) / 2) / (count - 1)));
        std::snprintf(buf, sizeof buf, "pattern_%03d.png", i);
        s.files.push_back(buf);
    }
    return s;
}

std::string response_manifest_json(const ResponseSet &s) {
    json j;
    j["method"] = "response";
    j["version"] = 1;
    j["projector"] = {{"width", s.width}, {"height", s.height}};
    j["levels"] = s.levels;
    j["patterns"] = s.files;
    return j.dump(2) + "\n";
}

ResponseSet parse_response_manifest(const std::string &text, const std::string &where) {
    json j = parse_json(text, where);
    if (!j.contains("method") || !j["method"].is_string())
        throw Error(where + ": missing field \"method\"");
    if (j["method"] != "response")
        throw Error(where + ": method is \"" + j["method"].get<std::string>() +
                    "\", a response measurement needs a set made by `fringe patterns --method "
                    "response`");
    if (!j.contains("version") || !j["version"].is_number_integer() || j["version"] != 1)
        throw Error(where + ": unsupported or missing \"version\" (this reader knows version 1)");
    ResponseSet s;
    const json &p = j.value("projector", json());
    if (!p.is_object() || !p.contains("width") || !p.contains("height") ||
        !p["width"].is_number_integer() || !p["height"].is_number_integer())
        throw Error(where + ": field \"projector\" must hold integer \"width\" and \"height\"");
    s.width = p["width"].get<int>();
    s.height = p["height"].get<int>();
    if (s.width < 8 || s.height < 8 || s.width > 16384 || s.height > 16384)
        throw Error(where + ": projector size is out of range (8..16384 per side)");
    if (!j.contains("levels") || !j["levels"].is_array())
        throw Error(where + ": missing field \"levels\" (array of pattern values)");
    for (const auto &v : j["levels"]) {
        if (!v.is_number_integer() || v.get<int>() < 0 || v.get<int>() > 255)
            throw Error(where + ": \"levels\" must hold integers 0..255");
        if (!s.levels.empty() && v.get<int>() <= s.levels.back())
            throw Error(where + ": \"levels\" must increase");
        s.levels.push_back(v.get<int>());
    }
    if (s.levels.size() < 2 || s.levels.front() != 0 || s.levels.back() != 255)
        throw Error(where + ": \"levels\" must run from 0 to 255 (at least two levels)");
    if (!j.contains("patterns") || !j["patterns"].is_array())
        throw Error(where + ": missing field \"patterns\"");
    for (const auto &f : j["patterns"]) {
        if (!f.is_string() || f.get<std::string>().find('/') != std::string::npos)
            throw Error(where + ": \"patterns\" must hold plain file names");
        s.files.push_back(f.get<std::string>());
    }
    if (s.files.size() != s.levels.size())
        throw Error(where + ": \"patterns\" lists " + std::to_string(s.files.size()) +
                    " files but \"levels\" has " + std::to_string(s.levels.size()));
    return s;
}

ResponseSet load_response_set(const std::string &dir) {
    const std::string path = (fs::path(dir) / "manifest.json").string();
    return parse_response_manifest(read_text(path, "manifest"), path);
}

void write_response_set(const ResponseSet &s, const std::string &dir) {
    make_dir(dir);
    for (size_t i = 0; i < s.levels.size(); ++i) {
        const cv::Mat m(s.height, s.width, CV_8U, cv::Scalar(s.levels[i]));
        const std::string p = (fs::path(dir) / s.files[i]).string();
        io::write_image(p, m); // checked to the close
    }
    write_text((fs::path(dir) / "manifest.json").string(), response_manifest_json(s));
}

std::string manifest_method(const std::string &dir) {
    const std::string path = (fs::path(dir) / "manifest.json").string();
    const json j = parse_json(read_text(path, "manifest"), path);
    if (!j.contains("method") || !j["method"].is_string())
        throw Error(path + ": missing field \"method\"");
    return j["method"].get<std::string>();
}

} // namespace fringe::calib
