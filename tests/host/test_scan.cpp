// Scan jobs: frame attribution (matcher) on constructed cases, and whole scans on the sim bench
// (sim firmware process + sim projector + sim camera, 160x120) with every injected fault:
// dropped strobes, dropped, duplicated and late frames, a controller reset mid-scan, and a fault
// that persists past the retry budget (the scan fails and leaves nothing that looks finished).
#include "scan/bench.hpp"
#include "scan/job.hpp"
#include "scan/matcher.hpp"
#include "scan/scanner.hpp"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <unistd.h>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using namespace fringe::scan;
namespace fs = std::filesystem;

namespace {

std::string g_dir;
const char *kSim = "build/bin/fringe-trigger-sim";

proto_event_t rec(int step, std::uint64_t ticks, bool ok = true) {
    proto_event_t e{};
    e.step = static_cast<std::uint16_t>(step);
    e.pattern = static_cast<std::uint16_t>(step);
    e.timestamp = ticks;
    e.flags = ok ? PROTO_EVT_STROBE_OK : PROTO_EVT_STROBE_MISSING;
    return e;
}

camera::Frame frame(std::uint64_t seq, std::int64_t ns) {
    camera::Frame f;
    f.sequence = seq;
    f.timestamp_ns = ns;
    return f;
}

// Steps 10 ms apart on a 1 MHz clock; frames on a host clock 5 s ahead with 100 us jitter.
void test_matcher(void **) {
    ClockMap clock{1000000, 5000000000LL};
    std::vector<proto_event_t> recs;
    for (int i = 0; i < 5; i++)
        recs.push_back(rec(i, 1000 + 10000u * static_cast<unsigned>(i), i != 3));
    std::vector<camera::Frame> frames;
    // Frame of step 1 dropped (sequence 11 missing), step 3 has no strobe, so no frame; a stray
    // duplicate of step 4's frame.
    frames.push_back(frame(10, clock.to_ns(1000) + 100000));
    frames.push_back(frame(12, clock.to_ns(21000) - 100000));
    frames.push_back(frame(14, clock.to_ns(41000)));
    frames.push_back(frame(15, clock.to_ns(41000) + 50000));
    MatchResult m = match_frames({0, 1, 2, 3, 4}, recs, frames, clock, 3333000);
    assert_int_equal(m.steps[0].frame, 0);
    assert_int_equal(m.steps[1].frame, -1);
    assert_true(m.steps[1].reason.find("no frame") != std::string::npos);
    assert_int_equal(m.steps[2].frame, 1);
    assert_int_equal(m.steps[3].frame, -1);
    assert_true(m.steps[3].reason.find("strobe") != std::string::npos);
    assert_int_equal(m.steps[4].frame, -1); // two frames at its time: refuse to guess
    assert_true(m.steps[4].reason.find("several") != std::string::npos);
    assert_int_equal(m.matched(), 2);
    // Without a record for a step (lost records) the step is unmatched even if a frame is there.
    recs.erase(recs.begin());
    m = match_frames({0, 1, 2}, recs, frames, clock, 3333000);
    assert_int_equal(m.steps[0].frame, -1);
    assert_true(m.steps[0].reason.find("no event record") != std::string::npos);
    // Sequence numbers running against the exposure order are refused.
    std::vector<proto_event_t> r2 = {rec(0, 1000), rec(1, 11000)};
    std::vector<camera::Frame> f2 = {frame(9, clock.to_ns(1000)), frame(8, clock.to_ns(11000))};
    m = match_frames({0, 1}, r2, f2, clock, 3333000);
    assert_int_equal(m.matched(), 0);
    assert_true(m.steps[1].reason.find("sequence") != std::string::npos);
    // A clock mapping 1 ms off (PING jitter) still pairs every frame with its own step.
    ClockMap off{1000000, 5000000000LL + 1000000};
    std::vector<camera::Frame> f3 = {frame(1, clock.to_ns(1000)), frame(2, clock.to_ns(11000))};
    m = match_frames({0, 1}, r2, f3, off, 3333000);
    assert_int_equal(m.steps[0].frame, 0);
    assert_int_equal(m.steps[1].frame, 1);
    // A frame between two steps (neither step's time) is left alone.
    std::vector<camera::Frame> f4 = {frame(1, clock.to_ns(6000))};
    m = match_frames({0, 1}, r2, f4, clock, 3333000);
    assert_int_equal(m.matched(), 0);
    assert_int_equal(m.unmatched_frames, 1);
}

bool have_sim() {
    if (access(kSim, X_OK) != 0) {
        std::fprintf(stderr, "skipping: %s not built\n", kSim);
        return false;
    }
    return true;
}

// Wall-clock budgets scale with FRINGE_TEST_TIME_SCALE (set under emulation, where the sim camera
// renders tens of times slower); the fault cases keep their order (late frame > timeout).
int time_scale() {
    const char *s = std::getenv("FRINGE_TEST_TIME_SCALE");
    const int v = s ? std::atoi(s) : 1;
    return v >= 1 && v <= 100 ? v : 1;
}

ScanRequest small_request(const std::string &name) {
    ScanRequest r;
    r.method = "psp";
    r.exposure_us = 2000;
    r.frame_timeout_ms = 700 * time_scale();
    r.out_dir = g_dir + "/" + name;
    return r;
}

ScanResult scan_with(const BenchFaults &faults, const ScanRequest &req, Scanner **keep = nullptr) {
    ScannerConfig cfg;
    cfg.sim_binary = kSim;
    cfg.faults = faults;
    static std::unique_ptr<Scanner> last;
    last = std::make_unique<Scanner>(cfg);
    ScanEnv env = last->env();
    env.reconnect_wait_ms = 3000 * time_scale();
    ScanResult r = run_scan(req, env, nullptr, nullptr);
    if (!r.ok)
        std::fprintf(stderr, "scan: %s\n%s\n", r.error.c_str(), r.report.dump(1).c_str());
    if (keep)
        *keep = last.get();
    return r;
}

int retries_in(const ScanResult &r) {
    return static_cast<int>(r.report["capture"]["attempts"].size()) - 1;
}

void check_finished(const ScanResult &r) {
    assert_true(r.ok);
    assert_true(fs::exists(r.out_dir + "/cloud.ply"));
    assert_true(fs::exists(r.out_dir + "/depth.png"));
    assert_true(fs::exists(r.out_dir + "/report.json"));
    assert_false(fs::exists(r.out_dir + ".partial"));
    assert_true(r.report["point_count"].get<int>() > 1000);
}

void test_full_scan(void **) {
    if (!have_sim())
        return skip();
    ScanRequest req = small_request("clean");
    req.keep_frames = true;
    ScanResult r = scan_with({}, req);
    check_finished(r);
    assert_int_equal(retries_in(r), 0);
    assert_true(fs::exists(r.out_dir + "/frames/frame_0000.png"));
    // The sphere is 300 mm away and the plane 330 mm: the depth range covers both.
    double lo = r.report["depth_range_mm"][0], hi = r.report["depth_range_mm"][1];
    assert_true(lo > 280 && lo < 295);
    assert_true(hi > 325 && hi < 335);
    // A second scan into the same folder is refused without overwrite.
    r = scan_with({}, req);
    assert_false(r.ok);
    assert_true(r.error.find("already exists") != std::string::npos);
}

void test_faults_recovered(void **) {
    if (!have_sim())
        return skip();
    struct Case {
        const char *name;
        BenchFaults f;
    };
    std::vector<Case> cases;
    BenchFaults f;
    f.drop_strobe_every = 5;
    cases.push_back({"strobe", f});
    f = {};
    f.drop_frame_every = 4;
    cases.push_back({"drop", f});
    f = {};
    f.duplicate_frame_every = 3;
    cases.push_back({"dup", f});
    f = {};
    f.late_frame_every = 4;
    f.late_ms = 1500 * time_scale(); // later than the frame timeout: captured again
    cases.push_back({"late", f});
    f = {};
    f.reset_at_frame = 6;
    cases.push_back({"reset", f});
    for (const auto &c : cases) {
        std::fprintf(stderr, "fault: %s\n", c.name);
        Scanner *s = nullptr;
        ScanResult r = scan_with(c.f, small_request(c.name), &s);
        check_finished(r);
        if (std::string(c.name) != "dup")
            assert_true(retries_in(r) >= 1);
        if (std::string(c.name) == "reset")
            assert_int_equal(s->bench()->controller_starts(), 2);
    }
}

void test_fault_beyond_budget(void **) {
    if (!have_sim())
        return skip();
    BenchFaults f;
    f.drop_strobe_every = 1; // the camera never confirms
    ScanRequest req = small_request("hopeless");
    req.max_retries = 1;
    ScanResult r = scan_with(f, req);
    assert_false(r.ok);
    assert_true(r.error.find("without a trustworthy frame") != std::string::npos);
    assert_true(r.error.find("strobe not confirmed") != std::string::npos);
    assert_false(fs::exists(req.out_dir));
    assert_false(fs::exists(req.out_dir + ".partial"));
    assert_true(r.report["failed_steps"].size() > 0);
}

void test_request_json(void **) {
    ScanRequest r = request_from_json({{"method", "gray"}, {"exposure_us", 500}, {"out", "/x"}});
    assert_string_equal(r.method.c_str(), "gray");
    assert_int_equal(r.exposure_us, 500);
    for (const auto &bad : {nlohmann::json{{"exposure_us", -1}}, nlohmann::json{{"method", 3}},
                            nlohmann::json{{"keep_frames", "yes"}}, nlohmann::json::array()}) {
        bool threw = false;
        try {
            request_from_json(bad);
        } catch (const Error &e) {
            threw = std::string(e.what()).find("scan request") != std::string::npos;
        }
        assert_true(threw);
    }
}

} // namespace

int main() {
    char tmpl[] = "/tmp/fringe-scan-XXXXXX";
    g_dir = mkdtemp(tmpl);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_matcher),
        cmocka_unit_test(test_request_json),
        cmocka_unit_test(test_full_scan),
        cmocka_unit_test(test_faults_recovered),
        cmocka_unit_test(test_fault_beyond_budget),
    };
    int rc = cmocka_run_group_tests_name("scan", tests, nullptr, nullptr);
    fs::remove_all(g_dir);
    return rc;
}
