// One word, one parser: the method table (patterns/methods.hpp) against every reader of a method
// name (the manifest, the scan rules, the FSI front end, the help texts, the README), the words of
// --device in every front end (decode/device.hpp), and the command-line value parser
// (core/options.hpp).
#include "core/error.hpp"
#include "core/options.hpp"
#include "decode/device.hpp"
#include "fsi/fsi_set.hpp"
#include "host/programs.hpp"
#include "patterns/methods.hpp"
#include "scan/job.hpp"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

namespace fs = std::filesystem;
namespace pat = fringe::patterns;

namespace {
std::string g_bin, g_tmp;
const fs::path kRoot = fs::path(__FILE__).parent_path() / ".." / "..";

std::string slurp(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

struct Run {
    int rc;
    std::string out, err;
};
Run run(const std::string &args) {
    const std::string o = g_tmp + "/stdout.txt", e = g_tmp + "/stderr.txt";
    const std::string cmd = g_bin + " " + args + " >" + o + " 2>" + e;
    const int st = std::system(cmd.c_str());
    return {WIFEXITED(st) ? WEXITSTATUS(st) : 128, slurp(o), slurp(e)};
}

std::string error_of(const std::function<void()> &f) {
    try {
        f();
    } catch (const fringe::Error &e) {
        return e.what();
    }
    return "(no error)";
}

void expect_error(const std::function<void()> &f, const std::string &want) {
    const std::string got = error_of(f);
    if (got != want)
        fail_msg("error '%s', expected '%s'", got.c_str(), want.c_str());
}

// Every row is read back by the module its family names, under its own name.
void every_row_has_a_reader(void **) {
    int structured = 0;
    for (const auto &m : pat::method_table()) {
        assert_non_null(pat::find_method(m.name));
        assert_ptr_equal(pat::find_method(m.name), &m);
        if (m.family == pat::Family::Structured) {
            ++structured;
            assert_string_equal(pat::method_name(m.method), m.name);
            assert_true(pat::parse_method(m.name, "t") == m.method);
            // Generated with defaults, written and parsed back: the manifest says this method.
            pat::SetOptions o;
            const pat::PatternSet s = pat::make_set(m.method, 320, 200, o, {});
            const auto j = nlohmann::json::parse(pat::manifest_json(s));
            assert_string_equal(j["method"].get<std::string>().c_str(), m.name);
            assert_true(pat::parse_manifest(j.dump(), "m.json").method == m.method);
            if (!m.two_axes) {
                o.axes = "xy";
                expect_error([&] { pat::make_set(m.method, 320, 200, o, {}); },
                             "--axes: " + std::string(m.name) + " codes projector columns only");
            }
        } else if (m.family == pat::Family::Translucent) {
            fringe::fsi::Method fm;
            assert_true(fringe::fsi::find_method(m.name, fm));
            assert_string_equal(fringe::fsi::method_name(fm), m.name);
        }
        // The scan rules accept exactly the scannable rows.
        const std::string err = error_of([&] { fringe::scan::check_method(m.name, "scan"); });
        if (m.scannable != (err == "(no error)"))
            fail_msg("%s: scannable %d but check_method says '%s'", m.name, m.scannable,
                     err.c_str());
        if (m.scannable && m.family != pat::Family::Structured)
            fail_msg("%s: a scan job decodes Structured methods only", m.name);
    }
    assert_int_equal(structured, 5);
    expect_error([] { pat::parse_method("fsi", "m.json"); },
                 "m.json: unknown method \"fsi\" (known: psp, gray, gray-psp, heterodyne, ftp)");
    expect_error([] { fringe::scan::check_method("moire", "scan"); },
                 "scan: method 'moire' is not one of psp, gray, gray-psp, heterodyne, ftp");
}

// The docs test: the README's method paragraph, `fringe patterns --help` and `fringe scan --help`
// name the methods of the table, and no other word in the README's list.
void docs_name_every_method(void **) {
    const std::string readme = slurp((kRoot / "README.md").string());
    const size_t at = readme.find("\nMethods: ");
    assert_true(at != std::string::npos);
    const std::string para = readme.substr(at, readme.find("\n\n", at + 1) - at);
    const Run help = run("patterns --help");
    assert_int_equal(help.rc, 0);
    const Run scan_help = run("scan --help");
    assert_int_equal(scan_help.rc, 0);
    for (const auto &m : pat::method_table()) {
        const std::string word = std::string("`") + m.name + "`";
        if (para.find(word) == std::string::npos)
            fail_msg("README.md, Methods: %s is not named", word.c_str());
        if (help.out.find(std::string("      ") + m.name + " ") == std::string::npos)
            fail_msg("fringe patterns --help does not list %s", m.name);
        if (m.scannable !=
            (scan_help.out.find(std::string(" ") + m.name + ",") != std::string::npos ||
             scan_help.out.find(std::string(" ") + m.name + " (") != std::string::npos))
            fail_msg("fringe scan --help and the table disagree on %s", m.name);
    }
    // Every `word` of the paragraph that looks like a method is a row (phase algorithms aside).
    for (size_t p = para.find('`'); p != std::string::npos; p = para.find('`', p)) {
        const size_t e = para.find('`', p + 1);
        const std::string w = para.substr(p + 1, e - p - 1);
        p = e + 1;
        if (w.find('/') != std::string::npos || w.find(' ') != std::string::npos)
            continue;
        if (!pat::find_method(w))
            fail_msg("README.md, Methods: `%s` is no row of the method table", w.c_str());
    }
}

// One set of --device words: auto, opencl, cpu-ref and its alias cpu, everywhere.
void device_words_are_the_same_everywhere(void **) {
    using fringe::decode::Device;
    assert_true(fringe::decode::parse_device("auto", "t") == Device::Auto);
    assert_true(fringe::decode::parse_device("opencl", "t") == Device::OpenCL);
    assert_true(fringe::decode::parse_device("cpu-ref", "t") == Device::CpuRef);
    assert_true(fringe::decode::parse_device("cpu", "t") == Device::CpuRef);
    expect_error([] { fringe::decode::parse_device("gpu", "--device"); },
                 "--device: device 'gpu' is not one of auto, opencl, cpu-ref (or cpu)");
    // Scan requests (control socket, `fringe scan`): every word.
    for (const char *d : {"auto", "opencl", "cpu-ref", "cpu"}) {
        const std::string err = error_of([&] {
            fringe::scan::request_from_json({{"device", d}, {"out", "x"}});
        });
        if (err != "(no error)")
            fail_msg("scan request, device %s: %s", d, err.c_str());
    }
    expect_error(
        [] {
            fringe::scan::request_from_json({{"device", "gpu"}, {"out", "x"}});
        },
        "scan request: device 'gpu' is not one of auto, opencl, cpu-ref (or cpu)");
    // `fringe decode` on a fixture: cpu and cpu-ref are the same decoder.
    const std::string fix = (kRoot / "tests/fixtures/decode").string();
    std::string reports[2];
    const char *words[2] = {"cpu", "cpu-ref"};
    for (int i = 0; i < 2; ++i) {
        const std::string out = g_tmp + "/dec-" + words[i];
        const Run r = run("decode --patterns " + fix + "/psp --frames " + fix + "/psp --calib " +
                          fix + "/calib.yaml --out " + out + " --device " + words[i]);
        if (r.rc != 0)
            fail_msg("fringe decode --device %s: rc %d: %s", words[i], r.rc, r.err.c_str());
        auto j = nlohmann::json::parse(slurp(out + "/report.json"));
        assert_string_equal(j["device"].get<std::string>().c_str(), "cpu-ref");
        reports[i] = std::to_string(j["point_count"].get<long>());
    }
    assert_string_equal(reports[0].c_str(), reports[1].c_str());
    const Run bad = run("decode --patterns " + fix + "/psp --frames " + fix + "/psp --calib " +
                        fix + "/calib.yaml --out " + g_tmp + "/dec-bad --device gpu");
    assert_int_not_equal(bad.rc, 0);
    assert_string_equal(
        bad.err.c_str(),
        "fringe decode: --device: device 'gpu' is not one of auto, opencl, cpu-ref (or cpu)\n");
}

// The value parser: whole texts only, one line naming the option.
void option_values_name_the_option(void **) {
    namespace o = fringe::options;
    assert_true(o::number("--gamma", "2.2") == 2.2);
    assert_true(o::integer("--steps", "-4") == -4);
    assert_int_equal(o::size("--projector", "1280x720").width, 1280);
    assert_int_equal(o::size("--projector", "1280x720").height, 720);
    assert_int_equal(o::split("").size(), 0);
    assert_int_equal(o::split("1,2,3").size(), 3);
    expect_error([] { o::number("--gamma", "2.2x"); }, "--gamma: '2.2x' is not a number");
    expect_error([] { o::number("--gamma", "inf"); }, "--gamma: 'inf' is not a number");
    expect_error([] { o::number("--gamma", ""); }, "--gamma: '' is not a number");
    expect_error([] { o::number("--band", "0", 0.1, 1000); },
                 "--band: '0' must be a number in [0.1, 1000]");
    expect_error([] { o::integer("--steps", "4.0"); }, "--steps: '4.0' is not an integer");
    expect_error([] { o::integer("--steps", "99999999999999999999"); },
                 "--steps: '99999999999999999999' is not an integer");
    expect_error([] { o::integer("--window", "9", 1, 8); },
                 "--window: '9' must be an integer in 1..8");
    for (const char *bad : {"320", "x200", "320x", "0x200", "320x-2", "320x200x1", "axb"})
        expect_error([&] { o::size("--projector", bad); },
                     std::string("--projector: '") + bad +
                         "' must be WIDTHxHEIGHT (e.g. 1280x720)");
    // The same parser behind the subcommands (one line naming the option).
    const Run r = run("patterns --method psp --projector 320xy --out " + g_tmp + "/p");
    assert_int_not_equal(r.rc, 0);
    assert_string_equal(r.err.c_str(),
                        "fringe patterns: --projector: '320xy' must be WIDTHxHEIGHT (e.g. "
                        "1280x720)\n");
    const Run f =
        run("patterns --method fsi-local --projector 128x96 --period 7.5 --out " + g_tmp + "/p");
    assert_int_not_equal(f.rc, 0);
    assert_string_equal(f.err.c_str(),
                        "fringe patterns: --period: '7.5' must be an integer in 1..1024\n");
}
} // namespace

int main(int, char **argv) {
    g_bin = fringe::test::cli_path(
        (fs::path(argv[0]).parent_path() / ".." / ".." / "bin" / "fringe").string());
    char tmpl[] = "/tmp/fringe-methods-test-XXXXXX";
    const char *dir = mkdtemp(tmpl);
    if (!dir || !fs::exists(g_bin)) {
        std::fprintf(stderr, "test_methods: cannot find %s or make a scratch directory\n",
                     g_bin.c_str());
        return 1;
    }
    g_tmp = dir;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(every_row_has_a_reader),
        cmocka_unit_test(docs_name_every_method),
        cmocka_unit_test(device_words_are_the_same_everywhere),
        cmocka_unit_test(option_values_name_the_option),
    };
    const int rc = cmocka_run_group_tests_name("methods", tests, nullptr, nullptr);
    std::error_code ec;
    fs::remove_all(g_tmp, ec);
    return rc;
}
