// `fringe import`: describes a capture made by another tool in our terms, in place. It writes a
// pattern set (manifest.json whose "frames" names the foreign files, and our rendering of the
// same patterns) and, where the tool has one, our calibration file; the frames are not copied
// or renamed. Decode afterwards with --frames pointing at the foreign folder.
#include "command.hpp"

#include "core/options.hpp"

#include "core/error.hpp"
#include "geometry/foreign_calibration.hpp"
#include "io/bounded_read.hpp"
#include "patterns/pattern_set.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>

#include <unistd.h>

namespace {

using fringe::Error;
namespace fs = std::filesystem;
namespace pat = fringe::patterns;

const char *kUsage =
    "usage: fringe import slmaster --frames DIR --calib caliInfo.yml --out DIR\n"
    "                     [--config monocularCameraConfig.json] [--projector WxH]\n"
    "                     [--steps N] [--cycles N] [--horizontal]\n"
    "       fringe import opencv-graycode --frames DIR --projector WxH --out DIR\n"
    "                     [--prefix pattern_cam1_im] [--first 1] [--ext .png]\n"
    "\n"
    "Writes OUT/manifest.json (our method and parameters; its \"frames\" names each foreign\n"
    "file and its role), our rendering of the same patterns, and OUT/calib.yml where the\n"
    "tool has a calibration. The frames stay where they are: decode with\n"
    "  fringe decode --patterns OUT --frames DIR --calib CALIB --out RESULT\n"
    "\n"
    "slmaster: SLMaster's \"SinusCompleGrayCode\" capture: files 0.bmp ... N-1.bmp, N = steps +\n"
    "  log2(cycles) + 1; images 0..steps-1 phase-shifted by +2 pi i / steps with the phase\n"
    "  offset -pi, then a complementary Gray code without inverse patterns (the last one of\n"
    "  half a period). Imported as gray-psp: one level (period = extent / cycles, steps), one\n"
    "  Gray block (bits log2(cycles) + 1, unit period / 2, inverse false); the phase image of our\n"
    "  step k is the file (k + steps / 2) mod steps. The calibration caliInfo.yml (M1 D1 S M4\n"
    "  D4 Rlp Tlp, lengths in mm) becomes OUT/calib.yml. --config reads Phase Shift Times,\n"
    "  Cycles, Is Vertical, DLP Width and DLP Height from the tool's JSON configuration;\n"
    "  options given on the command line win.\n"
    "opencv-graycode: OpenCV structured_light GrayCodePattern captures of one camera: files\n"
    "  PREFIX<FIRST + i>EXT (the sample capture program's pattern_cam1_im1.png, ...) for its\n"
    "  pattern images i (column bits, then row bits, most significant first, each pattern\n"
    "  followed by its inverse; ceil(log2 W) column and ceil(log2 H) row bits), then the white\n"
    "  and the black image. Imported as gray with axes xy. OpenCV has no projector calibration:\n"
    "  decode with one of ours (fringe calibrate).\n";

int parse_int(const std::string &opt, const std::string &v, int lo, int hi) {
    return static_cast<int>(fringe::options::integer(opt, v, lo, hi));
}

void parse_size(const std::string &v, int &w, int &h) {
    const size_t x = v.find('x');
    if (x == std::string::npos)
        throw Error("--projector: '" + v + "' must be WxH, e.g. 1920x1080");
    w = parse_int("--projector", v.substr(0, x), 8, 16384);
    h = parse_int("--projector", v.substr(x + 1), 8, 16384);
}

// The "data" of the entry whose "title" is `title`, anywhere in the tool's configuration.
const nlohmann::json *find_titled(const nlohmann::json &j, const std::string &title) {
    if (j.is_object()) {
        if (j.contains("title") && j["title"] == title && j.contains("data"))
            return &j["data"];
        for (auto it = j.begin(); it != j.end(); ++it)
            if (const auto *r = find_titled(*it, title))
                return r;
    } else if (j.is_array()) {
        for (const auto &e : j)
            if (const auto *r = find_titled(e, title))
                return r;
    }
    return nullptr;
}

int config_int(const nlohmann::json &j, const std::string &title, const std::string &path) {
    const auto *v = find_titled(j, title);
    if (!v)
        throw Error(path + ": no entry \"" + title + "\"");
    // The tool writes some numbers as strings ("1920").
    double x = NAN;
    if (v->is_number()) {
        x = v->get<double>();
    } else if (v->is_string()) {
        const std::string t = v->get<std::string>();
        char *end = nullptr;
        x = std::strtod(t.c_str(), &end);
        if (t.empty() || *end)
            x = NAN;
    }
    if (!std::isfinite(x) || x != std::floor(x) || std::fabs(x) > 1e6)
        throw Error(path + ": \"" + title + "\" must be an integer, got " + v->dump());
    return static_cast<int>(x);
}

// Every named file must be there (a regular file) before anything is written.
void check_frames_exist(const std::string &dir, const std::vector<std::string> &files) {
    std::error_code ec;
    if (!fs::is_directory(dir, ec))
        throw Error(dir + ": frames directory does not exist");
    for (const auto &f : files) {
        fringe::io::check_plain_name(f, dir + ": frame file");
        const fs::path p = fs::path(dir) / f;
        if (!fs::exists(p, ec))
            throw Error(p.string() + ": missing frame (the imported set needs " +
                        std::to_string(files.size()) + " files in " + dir + ")");
        if (!fs::is_regular_file(p, ec))
            throw Error(p.string() + ": not a regular file");
    }
}

// Writes the set (and the calibration) into a fresh folder beside OUT and renames it to OUT,
// so a failure leaves nothing behind.
void check_out_free(const std::string &out) {
    std::error_code ec;
    if (fs::exists(out, ec) && !(fs::is_directory(out, ec) && fs::is_empty(out, ec)))
        throw Error(out + ": exists and is not an empty folder (import writes a new one)");
}

void write_out(const pat::PatternSet &set, const fringe::geometry::Calibration *calib,
               const std::string &out) {
    std::error_code ec;
    check_out_free(out);
    const fs::path outp = fs::path(out).lexically_normal();
    const fs::path tmp = outp.parent_path() /
                         (".import-" + outp.filename().string() + "-" + std::to_string(::getpid()));
    fs::remove_all(tmp, ec);
    try {
        pat::write_pattern_set(set, tmp.string());
        if (calib)
            fringe::geometry::save_calibration(*calib, (tmp / "calib.yml").string());
        fs::remove(out, ec); // the empty folder, if any
        fs::rename(tmp, out, ec);
        if (ec)
            throw Error(out + ": cannot create (" + ec.message() + ")");
    } catch (...) {
        fs::remove_all(tmp, ec);
        throw;
    }
}

struct Args {
    std::map<std::string, std::string> v;
    bool horizontal = false;
    bool has(const char *k) const { return v.count(k) != 0; }
    const std::string &at(const char *k) const { return v.at(k); }
};

Args parse_args(int argc, char **argv, const std::vector<std::string> &known) {
    Args a;
    for (int i = 2; i < argc; ++i) {
        const std::string k = argv[i];
        if (k == "--horizontal") {
            a.horizontal = true;
            continue;
        }
        if (std::find(known.begin(), known.end(), k) == known.end())
            throw Error("unknown option '" + k + "' (see fringe import --help)");
        if (i + 1 >= argc)
            throw Error(k + ": missing value");
        a.v[k] = argv[++i];
    }
    return a;
}

void require(const Args &a, std::initializer_list<const char *> keys) {
    for (const char *k : keys)
        if (!a.has(k))
            throw Error(std::string(k) + " is required (see fringe import --help)");
}

int import_slmaster(int argc, char **argv) {
    const Args a = parse_args(
        argc, argv,
        {"--frames", "--calib", "--out", "--config", "--projector", "--steps", "--cycles"});
    require(a, {"--frames", "--calib", "--out"});
    check_out_free(a.at("--out"));
    int steps = 0, cycles = 0, width = 0, height = 0;
    bool vertical = !a.horizontal;
    if (a.has("--config")) {
        const std::string p = a.at("--config");
        nlohmann::json j;
        try {
            j = nlohmann::json::parse(fringe::io::read_bounded_text(p, "configuration"));
        } catch (const nlohmann::json::exception &e) {
            throw Error(p + ": not valid JSON (" + std::string(e.what()) + ")");
        }
        steps = config_int(j, "Phase Shift Times", p);
        cycles = config_int(j, "Cycles", p);
        width = config_int(j, "DLP Width", p);
        height = config_int(j, "DLP Height", p);
        if (!a.horizontal)
            vertical = config_int(j, "Is Vertical", p) != 0;
    }
    if (a.has("--steps"))
        steps = parse_int("--steps", a.at("--steps"), 3, 64);
    if (a.has("--cycles"))
        cycles = parse_int("--cycles", a.at("--cycles"), 1, 8192);
    if (a.has("--projector"))
        parse_size(a.at("--projector"), width, height);
    if (!steps || !cycles || !width || !height)
        throw Error("--steps, --cycles and --projector (or --config) are required");
    if (steps < 3 || steps > 64 || steps % 2)
        throw Error("--steps: " + std::to_string(steps) +
                    " phase steps: the import needs an even count of 4..64 (the -pi phase "
                    "offset is then a reordering of the frames)");
    if (cycles < 2 || (cycles & (cycles - 1)))
        throw Error("--cycles: " + std::to_string(cycles) +
                    " periods: the Gray code indexes a power of two of periods");
    const int extent = vertical ? width : height;
    if (extent % cycles || (extent / cycles) % 2)
        throw Error("--cycles: the projector " + std::string(vertical ? "width " : "height ") +
                    std::to_string(extent) + " over " + std::to_string(cycles) +
                    " periods is not an even number of pixels");
    const int period = extent / cycles;
    int bits = 1;
    while ((1 << (bits - 1)) < cycles)
        ++bits;

    pat::PatternSet s;
    s.method = pat::Method::GrayPsp;
    s.width = width;
    s.height = height;
    s.axes = vertical ? "x" : "y";
    pat::PhaseLevel l;
    l.axis = vertical ? pat::Axis::X : pat::Axis::Y;
    l.period = period;
    l.steps = steps;
    l.algorithm = fringe::patterns::PhaseAlgorithm::NStep;
    l.shifts = fringe::patterns::algorithm_shifts(l.algorithm, steps);
    l.first_frame = 0;
    s.levels.push_back(l);
    pat::GrayBlock g;
    g.axis = l.axis;
    g.bits = bits;
    g.unit = period / 2;
    g.first_frame = steps;
    g.inverse = false;
    s.gray.push_back(g);
    const int n = steps + bits;
    char name[32];
    for (int i = 0; i < n; ++i) {
        std::snprintf(name, sizeof name, "pattern_%03d.png", i);
        s.files.push_back(name);
    }
    // Their image i shows cos(2 pi c / P - pi + 2 pi i / N): our shift 2 pi k / N is their
    // image k + N / 2 (mod N). The Gray images are in our order already.
    for (int k = 0; k < steps; ++k)
        s.frame_files.push_back(std::to_string((k + steps / 2) % steps) + ".bmp");
    for (int b = 0; b < bits; ++b)
        s.frame_files.push_back(std::to_string(steps + b) + ".bmp");
    // Round trip through our parser: the written manifest is one decode accepts.
    s = pat::parse_manifest(pat::manifest_json(s), "imported set");
    check_frames_exist(a.at("--frames"), s.frame_files);
    const auto calib = fringe::geometry::read_slmaster_calibration(a.at("--calib"), width, height);
    write_out(s, &calib, a.at("--out"));
    std::printf("imported %d SLMaster frames of %s as gray-psp (period %d, %d steps, %d Gray bits "
                "without inverse) into %s; decode with: fringe decode --patterns %s --frames %s "
                "--calib %s/calib.yml --out RESULT\n",
                n, a.at("--frames").c_str(), period, steps, bits, a.at("--out").c_str(),
                a.at("--out").c_str(), a.at("--frames").c_str(), a.at("--out").c_str());
    return 0;
}

int import_opencv_graycode(int argc, char **argv) {
    const Args a = parse_args(argc, argv,
                              {"--frames", "--projector", "--out", "--prefix", "--first", "--ext"});
    if (a.horizontal)
        throw Error("--horizontal: not an option of opencv-graycode (it codes both axes)");
    require(a, {"--frames", "--projector", "--out"});
    check_out_free(a.at("--out"));
    int width = 0, height = 0;
    parse_size(a.at("--projector"), width, height);
    const std::string prefix = a.has("--prefix") ? a.at("--prefix") : "pattern_cam1_im";
    const int first = a.has("--first") ? parse_int("--first", a.at("--first"), 0, 1000000) : 1;
    const std::string ext = a.has("--ext") ? a.at("--ext") : ".png";
    pat::GrayOptions go;
    go.axes = "xy";
    pat::PatternSet s = pat::make_gray(width, height, go);
    // OpenCV's order: for the columns then the rows, bit j (most significant first) at image
    // 2 j, its inverse at 2 j + 1; then white, then black.
    const int nx = s.gray[0].bits, ny = s.gray[1].bits;
    std::vector<int> theirs(pat::expected_frames(s, "opencv set"), -1);
    for (int j = 0; j < nx; ++j) {
        theirs[static_cast<size_t>(s.gray[0].first_frame + 2 * j)] = 2 * j;
        theirs[static_cast<size_t>(s.gray[0].first_frame + 2 * j + 1)] = 2 * j + 1;
    }
    for (int j = 0; j < ny; ++j) {
        theirs[static_cast<size_t>(s.gray[1].first_frame + 2 * j)] = 2 * nx + 2 * j;
        theirs[static_cast<size_t>(s.gray[1].first_frame + 2 * j + 1)] = 2 * nx + 2 * j + 1;
    }
    theirs[static_cast<size_t>(s.white_frame)] = 2 * (nx + ny);
    theirs[static_cast<size_t>(s.black_frame)] = 2 * (nx + ny) + 1;
    for (int t : theirs)
        s.frame_files.push_back(prefix + std::to_string(first + t) + ext);
    s = pat::parse_manifest(pat::manifest_json(s), "imported set");
    check_frames_exist(a.at("--frames"), s.frame_files);
    write_out(s, nullptr, a.at("--out"));
    std::printf("imported %zu OpenCV GrayCodePattern frames of %s as gray (axes xy, %d column and "
                "%d row bits) into %s; decode with: fringe decode --patterns %s --frames %s "
                "--calib CALIB --out RESULT\n",
                s.frame_files.size(), a.at("--frames").c_str(), nx, ny, a.at("--out").c_str(),
                a.at("--out").c_str(), a.at("--frames").c_str());
    return 0;
}

int run(int argc, char **argv) {
    if (argc < 2)
        throw Error("missing format: fringe import slmaster|opencv-graycode ... (see fringe "
                    "import --help)");
    const std::string what = argv[1];
    if (what == "--help" || what == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
    }
    for (int i = 2; i < argc; ++i)
        if (!std::strcmp(argv[i], "--help") || !std::strcmp(argv[i], "-h")) {
            std::fputs(kUsage, stdout);
            return 0;
        }
    if (what == "slmaster")
        return import_slmaster(argc, argv);
    if (what == "opencv-graycode")
        return import_opencv_graycode(argc, argv);
    throw Error("unknown format '" + what + "' (known: slmaster, opencv-graycode)");
}

fringe::cli::Registration reg("import",
                              "describe a capture made by another tool (SLMaster, OpenCV "
                              "GrayCodePattern) as a pattern set, in place",
                              run);
} // namespace
