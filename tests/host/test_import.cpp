// Foreign captures and hostile files: the manifest's "frames" (each frame's file and role, files
// to ignore) with every way it can be wrong; BMP frames (an 8-bit palette BMP reads as its grey
// levels); `fringe import opencv-graycode` against OpenCV's own GrayCodePattern generator; files
// that are devices, FIFOs, huge or of the wrong size, bounded before they are read; and the one
// rule for the files a manifest names (plain names inside their folder), in decode and render.
#include "host/programs.hpp"
#include "io/frames.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/structured_light.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>

#include <sys/stat.h>
#include <unistd.h>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
std::string g_bin, g_tmp;
const std::string kFix = "tests/fixtures/decode/";
const std::string kCalib = kFix + "calib.yaml";

std::string slurp(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}
void spit(const std::string &path, const std::string &text) {
    std::ofstream(path, std::ios::binary) << text;
}

struct Run {
    int rc;
    std::string out, err;
};
// Every command runs under a time limit: a read that blocks (a FIFO) fails the test, not hangs it.
Run run(const std::string &args) {
    const std::string o = g_tmp + "/stdout.txt", e = g_tmp + "/stderr.txt";
    const int st = std::system(("timeout 60 " + g_bin + " " + args + " >" + o + " 2>" + e).c_str());
    return {WIFEXITED(st) ? WEXITSTATUS(st) : 128, slurp(o), slurp(e)};
}

void expect_one_line_error(const Run &r, const std::string &needle, const char *what) {
    size_t lines = 0;
    for (char c : r.err)
        lines += c == '\n';
    if (r.rc == 0 || r.rc == 124 || lines != 1 || r.err.find(needle) == std::string::npos)
        fail_msg("%s: rc %d, %zu lines, expected '%s' in: %s", what, r.rc, lines, needle.c_str(),
                 r.err.c_str());
}

std::string decode_args(const std::string &pat, const std::string &frames, const std::string &out,
                        const std::string &calib = kCalib) {
    return "decode --patterns " + pat + " --frames " + frames + " --calib " + calib + " --out " +
           out;
}

// The psp fixture with its frames as BMP under foreign names: frame i is "shot_<11 - i>.bmp"
// (reversed), listed in "frames" with roles (the decoder needs no pattern images).
struct Foreign {
    std::string pat, frames;
};
Foreign foreign_psp(const std::string &name) {
    Foreign f{g_tmp + "/" + name + "-pat", g_tmp + "/" + name + "-frames"};
    fs::remove_all(f.pat);
    fs::remove_all(f.frames);
    fs::create_directories(f.pat);
    fs::create_directories(f.frames);
    json j = json::parse(slurp(kFix + "psp/manifest.json"));
    json fr = json::array();
    for (int i = 0; i < 12; ++i) {
        const std::string file = "shot_" + std::to_string(11 - i) + ".bmp";
        const cv::Mat m = fringe::io::read_gray_png(kFix + "psp/" + fringe::io::frame_name(i));
        cv::imwrite(f.frames + "/" + file, m);
        fr.push_back(
            {{"file", file},
             {"role", "level " + std::to_string(i / 4) + " step " + std::to_string(i % 4)}});
    }
    j["frames"] = fr;
    spit(f.pat + "/manifest.json", j.dump(1));
    return f;
}

void edit_manifest(const std::string &dir, const std::function<void(json &)> &f) {
    json j = json::parse(slurp(dir + "/manifest.json"));
    f(j);
    spit(dir + "/manifest.json", j.dump(1));
}

size_t points(const std::string &out) {
    return json::parse(slurp(out + "/report.json"))["point_count"].get<size_t>();
}

void foreign_names_decode_like_the_contract(void **) {
    const Run a = run(decode_args(kFix + "psp", kFix + "psp", g_tmp + "/out-contract"));
    assert_int_equal(a.rc, 0);
    const Foreign f = foreign_psp("named");
    // An unrelated image in the folder must be named: a role "ignore" says it is not a frame.
    cv::imwrite(f.frames + "/preview.png", cv::Mat(96, 128, CV_8U, cv::Scalar(7)));
    spit(f.frames + "/notes.txt", "not an image\n");
    expect_one_line_error(run(decode_args(f.pat, f.frames, g_tmp + "/out-named")),
                          "preview.png: image file not named in the manifest's \"frames\"",
                          "unnamed image");
    edit_manifest(f.pat, [](json &j) {
        j["frames"].push_back({{"file", "preview.png"}, {"role", "ignore"}});
    });
    const Run b = run(decode_args(f.pat, f.frames, g_tmp + "/out-named"));
    if (b.rc != 0)
        fail_msg("named frames: rc %d: %s", b.rc, b.err.c_str());
    // The same frames under other names and format: the same cloud.
    assert_int_equal(points(g_tmp + "/out-named"), points(g_tmp + "/out-contract"));
    assert_string_equal(slurp(g_tmp + "/out-named/cloud.ply").c_str(),
                        slurp(g_tmp + "/out-contract/cloud.ply").c_str());
    // The positional form: entry i is the capture of pattern i.
    edit_manifest(f.pat, [](json &j) {
        json fr = json::array();
        for (int i = 0; i < 12; ++i)
            fr.push_back("shot_" + std::to_string(11 - i) + ".bmp");
        j["frames"] = fr;
    });
    fs::remove(f.frames + "/preview.png");
    const Run c = run(decode_args(f.pat, f.frames, g_tmp + "/out-positional"));
    if (c.rc != 0)
        fail_msg("positional frames: rc %d: %s", c.rc, c.err.c_str());
    assert_int_equal(points(g_tmp + "/out-positional"), points(g_tmp + "/out-contract"));
    // The manifest beside the frames: its own pattern images are no stray frames.
    fs::copy(f.pat + "/manifest.json", f.frames + "/manifest.json");
    cv::imwrite(f.frames + "/pattern_000.png", cv::Mat(200, 320, CV_8U, cv::Scalar(0)));
    const Run d = run(decode_args(f.frames, f.frames, g_tmp + "/out-together"));
    if (d.rc != 0)
        fail_msg("manifest beside the frames: rc %d: %s", d.rc, d.err.c_str());
}

void frames_field_errors(void **) {
    struct Case {
        const char *what;
        std::function<void(json &)> edit;
        std::string needle;
    };
    const std::vector<Case> cases = {
        {"unknown role", [](json &j) { j["frames"][3]["role"] = "level 7 step 0"; },
         "manifest.json: frames[3]: unknown role \"level 7 step 0\" (this set's roles: level 0 "
         "step 0, "},
        {"duplicate role", [](json &j) { j["frames"][5]["role"] = "level 0 step 1"; },
         "manifest.json: frames[5]: role \"level 0 step 1\" is given twice (also frames[1])"},
        {"pattern without a frame", [](json &j) { j["frames"].erase(j["frames"].begin() + 11); },
         "manifest.json: frames: no frame for role \"level 2 step 3\" (pattern 11, "
         "pattern_011.png)"},
        {"file named twice", [](json &j) { j["frames"][2]["file"] = "shot_11.bmp"; },
         "manifest.json: frames[2]: file \"shot_11.bmp\" is named twice (also frames[0])"},
        {"path in a name", [](json &j) { j["frames"][4]["file"] = "../psp/frame_0004.png"; },
         "manifest.json: frames[4]: file: \"../psp/frame_0004.png\" is not a plain file name"},
        {"missing field", [](json &j) { j["frames"][0].erase("role"); },
         "manifest.json: frames[0]: missing field \"role\""},
        {"unknown field", [](json &j) { j["frames"][0]["roles"] = "x"; },
         "manifest.json: frames[0]: unknown field \"roles\" (known: file, role)"},
        {"mixed forms", [](json &j) { j["frames"][1] = "shot_10.bmp"; },
         "manifest.json: frames[1]: mixes file names and {\"file\", \"role\"} objects"},
        {"positional count",
         [](json &j) {
             j["frames"] = json::array({"a.bmp", "b.bmp"});
         },
         "manifest.json: frames: lists 2 files but the set has 12 patterns"},
        {"not an array", [](json &j) { j["frames"] = "shot_0.bmp"; },
         "manifest.json: frames: must be a non-empty array"},
    };
    for (const auto &c : cases) {
        const Foreign f = foreign_psp("bad");
        edit_manifest(f.pat, c.edit);
        expect_one_line_error(run(decode_args(f.pat, f.frames, g_tmp + "/out-bad")), c.needle,
                              c.what);
        assert_false(fs::exists(g_tmp + "/out-bad/cloud.ply"));
    }
    {
        const Foreign f = foreign_psp("gone");
        fs::remove(f.frames + "/shot_4.bmp");
        expect_one_line_error(run(decode_args(f.pat, f.frames, g_tmp + "/out-bad")),
                              "shot_4.bmp: missing frame (frame 7 of the manifest's \"frames\")",
                              "missing file");
    }
}

// An 8-bit BMP whose palette maps index i to grey 255 - i: the frame is the grey levels.
void palette_bmp_reads_as_grey_levels(void **) {
    const int w = 6, h = 3, row = 8; // rows padded to 4 bytes
    std::string b(54 + 1024 + row * h, '\0');
    auto u32 = [&](size_t at, std::uint32_t v) {
        for (int k = 0; k < 4; ++k)
            b[at + k] = static_cast<char>((v >> (8 * k)) & 0xff);
    };
    b[0] = 'B';
    b[1] = 'M';
    u32(2, static_cast<std::uint32_t>(b.size()));
    u32(10, 54 + 1024);
    u32(14, 40);
    u32(18, w);
    u32(22, h);
    b[26] = 1;
    b[28] = 8;
    u32(46, 256);
    for (int i = 0; i < 256; ++i)
        for (int c = 0; c < 3; ++c)
            b[54 + 4 * i + c] = static_cast<char>(255 - i);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
            b[54 + 1024 + y * row + x] = static_cast<char>(10 * x + 100 * y); // bottom-up rows
    const std::string p = g_tmp + "/palette.bmp";
    spit(p, b);
    const cv::Mat m = fringe::io::read_gray_frame(p);
    assert_int_equal(m.type(), CV_8U);
    assert_int_equal(m.cols, w);
    assert_int_equal(m.rows, h);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
            assert_int_equal(m.at<unsigned char>(h - 1 - y, x), 255 - (10 * x + 100 * y));
}

// OpenCV's own generator gives the patterns; our renderer captures them; the import must name
// every file by its role so that the decode finds the rendered scene's projector coordinates.
void opencv_graycode_round_trip(void **) {
    const std::string pat = g_tmp + "/cv-pat", cap = g_tmp + "/cv-cap", set = g_tmp + "/cv-set";
    fs::create_directories(pat);
    cv::structured_light::GrayCodePattern::Params params;
    params.width = 320;
    params.height = 200;
    auto gc = cv::structured_light::GrayCodePattern::create(params);
    std::vector<cv::Mat> images;
    assert_true(gc->generate(images));
    cv::Mat black, white;
    gc->getImagesForShadowMasks(black, white);
    images.push_back(white);
    images.push_back(black);
    json files = json::array();
    for (size_t i = 0; i < images.size(); ++i) {
        cv::Mat g = images[i];
        if (g.channels() == 3)
            cv::cvtColor(g, g, cv::COLOR_BGR2GRAY);
        const std::string name = "cv_" + std::to_string(i) + ".png";
        cv::imwrite(pat + "/" + name, g);
        files.push_back(name);
    }
    spit(pat + "/manifest.json", json{{"method", "foreign"},
                                      {"projector", {{"width", 320}, {"height", 200}}},
                                      {"patterns", files}}
                                     .dump());
    Run r = run("render --scene sphere-on-plane --calib " + kCalib + " --patterns " + pat +
                " --out " + cap + " --noise 0.5");
    if (r.rc != 0)
        fail_msg("render: rc %d: %s", r.rc, r.err.c_str());
    // The capture program's names: pattern_cam1_im1.png, ... in projection order.
    for (size_t i = 0; i < images.size(); ++i)
        fs::rename(cap + "/" + fringe::io::frame_name(static_cast<int>(i)),
                   cap + "/pattern_cam1_im" + std::to_string(i + 1) + ".png");
    r = run("import opencv-graycode --frames " + cap + " --projector 320x200 --out " + set);
    if (r.rc != 0)
        fail_msg("import: rc %d: %s", r.rc, r.err.c_str());
    // The truth files of the render are no frames.
    edit_manifest(set, [&](json &j) {
        for (const auto &e : fs::directory_iterator(cap))
            if (e.path().filename().string().rfind("truth", 0) == 0)
                j["frames"].push_back({{"file", e.path().filename().string()}, {"role", "ignore"}});
    });
    r = run(decode_args(set, cap, g_tmp + "/cv-out"));
    if (r.rc != 0)
        fail_msg("decode: rc %d: %s", r.rc, r.err.c_str());
    const cv::Mat truth = cv::imread(cap + "/truth_depth.tiff", cv::IMREAD_UNCHANGED);
    const cv::Mat depth = cv::imread(g_tmp + "/cv-out/depth.tiff", cv::IMREAD_UNCHANGED);
    assert_int_equal(truth.size().area(), depth.size().area());
    size_t lit = 0, good = 0;
    for (int y = 0; y < truth.rows; ++y)
        for (int x = 0; x < truth.cols; ++x) {
            const float t = truth.at<float>(y, x), d = depth.at<float>(y, x);
            if (!std::isfinite(t))
                continue;
            ++lit;
            good += std::isfinite(d) && std::fabs(d - t) < 5.0f; // a few code steps
        }
    std::printf("opencv-graycode: %zu of %zu pixels with truth decoded within 5 mm\n", good, lit);
    assert_true(good > lit * 7 / 10);
    // The import names OpenCV's order: column bit 0 is their image 1, its inverse image 2, the
    // white image the one after the row bits (2 x (9 + 8) + 1 = 35).
    const json j = json::parse(slurp(set + "/manifest.json"));
    std::map<std::string, std::string> by_role;
    for (const auto &e : j["frames"])
        by_role[e["role"].get<std::string>()] = e["file"].get<std::string>();
    assert_string_equal(by_role["gray 0 bit 0"].c_str(), "pattern_cam1_im1.png");
    assert_string_equal(by_role["gray 0 bit 0 inverse"].c_str(), "pattern_cam1_im2.png");
    assert_string_equal(by_role["gray 1 bit 0"].c_str(), "pattern_cam1_im19.png");
    assert_string_equal(by_role["white"].c_str(), "pattern_cam1_im35.png");
    assert_string_equal(by_role["black"].c_str(), "pattern_cam1_im36.png");
    // Import errors.
    fs::remove(cap + "/pattern_cam1_im7.png");
    expect_one_line_error(
        run("import opencv-graycode --frames " + cap + " --projector 320x200 --out " + set + "2"),
        "pattern_cam1_im7.png: missing frame (the imported set needs 36 files",
        "import: missing file");
    assert_false(fs::exists(set + "2"));
    expect_one_line_error(run("import opencv-graycode --frames " + cap + " --out " + set + "2"),
                          "--projector is required", "import: no projector");
    expect_one_line_error(run("import zebra --frames " + cap), "unknown format 'zebra'",
                          "import: format");
    expect_one_line_error(
        run("import opencv-graycode --frames " + cap + " --projector 320x200 --out " + set),
        set + ": exists and is not an empty folder", "import: existing output");
}

// Files that are no regular files, or larger than their header allows, are refused before they
// are read; a frame of the wrong size is named with both sizes.
void hostile_files_are_bounded(void **) {
    const std::string out = g_tmp + "/out-hostile";
    auto copy_set = [&](const std::string &as) {
        const std::string d = g_tmp + "/" + as;
        fs::remove_all(d);
        fs::copy(kFix + "psp", d, fs::copy_options::recursive);
        return d;
    };
    {
        const std::string s = copy_set("zero-manifest");
        fs::remove(s + "/manifest.json");
        fs::create_symlink("/dev/zero", s + "/manifest.json");
        expect_one_line_error(run(decode_args(s, s, out)),
                              "manifest.json: the manifest is not a regular file",
                              "manifest -> /dev/zero");
        expect_one_line_error(run("render --scene flat-plane --calib " + kCalib + " --patterns " +
                                  s + " --out " + out),
                              "manifest.json: the pattern manifest is not a regular file",
                              "render: manifest -> /dev/zero");
    }
    {
        const std::string s = copy_set("zero-frame");
        fs::remove(s + "/frame_0002.png");
        fs::create_symlink("/dev/zero", s + "/frame_0002.png");
        expect_one_line_error(run(decode_args(s, s, out)),
                              "frame_0002.png: the PNG is not a regular file",
                              "frame -> /dev/zero");
    }
    {
        const std::string s = copy_set("fifo-frame");
        fs::remove(s + "/frame_0005.png");
        assert_int_equal(::mkfifo((s + "/frame_0005.png").c_str(), 0600), 0);
        expect_one_line_error(run(decode_args(s, s, out)),
                              "frame_0005.png: the PNG is not a regular file", "frame is a FIFO");
    }
    {
        const std::string s = copy_set("dir-frame");
        fs::remove(s + "/frame_0001.png");
        fs::create_directory(s + "/frame_0001.png");
        expect_one_line_error(run(decode_args(s, s, out)), "frame_0001.png: the PNG is a directory",
                              "frame is a directory");
    }
    {
        // A valid 128x96 header followed by 64 MiB (sparse): far more than 128x96 pixels need.
        const std::string s = copy_set("huge-frame");
        const std::string p = s + "/frame_0003.png";
        const std::string png = slurp(p);
        spit(p, png);
        assert_int_equal(::truncate(p.c_str(), 64 << 20), 0);
        expect_one_line_error(run(decode_args(s, s, out)),
                              "frame_0003.png: the PNG is 64 MiB, more than its header allows",
                              "huge frame");
    }
    {
        const std::string s = copy_set("huge-manifest");
        assert_int_equal(::truncate((s + "/manifest.json").c_str(), 17 << 20), 0);
        expect_one_line_error(run(decode_args(s, s, out)),
                              "manifest.json: the manifest is 17 MiB, more than the 16 MiB allowed",
                              "huge manifest");
    }
    {
        const std::string c = g_tmp + "/zero-calib.yaml";
        fs::remove(c);
        fs::create_symlink("/dev/zero", c);
        expect_one_line_error(run(decode_args(kFix + "psp", kFix + "psp", out, c)),
                              "zero-calib.yaml: the calibration file is not a regular file",
                              "calibration -> /dev/zero");
    }
    {
        // Wrong size against the calibration: the file and both sizes, before decoding.
        const Foreign f = foreign_psp("small");
        cv::imwrite(f.frames + "/shot_0.bmp", cv::Mat(48, 64, CV_8U, cv::Scalar(9)));
        expect_one_line_error(run(decode_args(f.pat, f.frames, out)),
                              "shot_0.bmp: frame is 64x48 but the calibrated camera (" + kCalib +
                                  ") is 128x96",
                              "wrong size BMP");
        const std::string s = copy_set("small-png");
        for (int i = 0; i < 12; ++i)
            cv::imwrite(s + "/" + fringe::io::frame_name(i), cv::Mat(48, 64, CV_8U, cv::Scalar(9)));
        expect_one_line_error(run(decode_args(s, s, out)),
                              "frame_0000.png: frame is 64x48 but the calibrated camera (" +
                                  kCalib + ") is 128x96",
                              "wrong size PNG");
    }
}

// One rule for the files a manifest names, whichever command reads it: a plain name inside the
// manifest's folder (frames: inside the frames folder). decode used to refuse "../x.png" while
// render followed it.
void manifest_names_stay_in_their_folder(void **) {
    const std::string s = g_tmp + "/escape";
    fs::remove_all(s);
    fs::copy(kFix + "psp", s, fs::copy_options::recursive);
    fs::copy(s + "/frame_0000.png", g_tmp + "/outside.png", fs::copy_options::overwrite_existing);
    edit_manifest(s, [](json &j) { j["patterns"][0] = "../outside.png"; });
    const std::string needle =
        "manifest.json: pattern file name: \"../outside.png\" is not a plain file name";
    expect_one_line_error(run(decode_args(s, s, g_tmp + "/out-escape")), needle, "decode: ../");
    expect_one_line_error(run("render --scene flat-plane --calib " + kCalib + " --patterns " + s +
                              " --out " + g_tmp + "/out-escape"),
                          needle, "render: ../");
    edit_manifest(s, [&](json &j) { j["patterns"][0] = g_tmp + "/outside.png"; });
    expect_one_line_error(run("render --scene flat-plane --calib " + kCalib + " --patterns " + s +
                              " --out " + g_tmp + "/out-escape"),
                          "is not a plain file name", "render: absolute path");
    assert_false(fs::exists(g_tmp + "/out-escape/frame_0000.png"));
}

} // namespace

int main(int, char **argv) {
    g_bin = fringe::test::cli_path(
        (fs::path(argv[0]).parent_path() / ".." / ".." / "bin" / "fringe").string());
    char tmpl[] = "/tmp/fringe-import-test-XXXXXX";
    const char *dir = mkdtemp(tmpl);
    if (!dir || !fs::exists(g_bin)) {
        std::fprintf(stderr, "test_import: cannot find %s or make a scratch directory\n",
                     g_bin.c_str());
        return 1;
    }
    g_tmp = dir;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(foreign_names_decode_like_the_contract),
        cmocka_unit_test(frames_field_errors),
        cmocka_unit_test(palette_bmp_reads_as_grey_levels),
        cmocka_unit_test(opencv_graycode_round_trip),
        cmocka_unit_test(hostile_files_are_bounded),
        cmocka_unit_test(manifest_names_stay_in_their_folder),
    };
    const int rc = cmocka_run_group_tests_name("import", tests, nullptr, nullptr);
    std::error_code ec;
    fs::remove_all(g_tmp, ec);
    return rc;
}
