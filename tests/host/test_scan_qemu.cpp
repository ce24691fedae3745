// The same scan through the QEMU firmware build: build/firmware/qemu/fringe-trigger.elf under
// qemu-system-arm -M netduinoplus2 with USART1 on a UNIX-socket chardev. The emulated board has
// no camera strobe input, so the camera is the sim camera that follows the controller's trigger
// records, and the scan does not require strobe confirmation. Skipped, with a message, only
// when the image or QEMU is absent.
#include "scan/bench.hpp"
#include "scan/job.hpp"
#include "scan/scanner.hpp"

#include <chrono>
#include <filesystem>
#include <thread>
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
const char *kElf = "build/firmware/qemu/fringe-trigger.elf";

void test_scan_over_qemu(void **) {
    if (!fs::exists(kElf)) {
        std::fprintf(stderr, "skipping: %s absent (make firmware)\n", kElf);
        return skip();
    }
    if (std::system("command -v qemu-system-arm >/dev/null 2>&1") != 0) {
        std::fprintf(stderr, "skipping: qemu-system-arm not installed\n");
        return skip();
    }
    std::string sock = g_dir + "/usart1.sock";
    ChildProcess qemu({"/usr/bin/env", "qemu-system-arm", "-M", "netduinoplus2", "-display", "none",
                       "-monitor", "none", "-chardev",
                       "socket,id=c0,path=" + sock + ",server=on,wait=off", "-serial", "chardev:c0",
                       "-kernel", kElf},
                      g_dir + "/qemu.log");
    for (int i = 0; i < 200 && !fs::exists(sock); i++)
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
    assert_true(fs::exists(sock));
    ScannerConfig cfg;
    cfg.controller = "unix:" + sock;
    cfg.camera = "sim";
    cfg.link_timeout_ms = 1000;
    Scanner scanner(cfg);
    ScanEnv env = scanner.env();
    ScanRequest req;
    req.method = "psp";
    req.exposure_us = 2000;
    req.dead_time_us = 20000; // the emulated timers need more notice than the sim's
    req.require_strobe = false;
    req.frame_timeout_ms = 1000;
    req.out_dir = g_dir + "/qemu-scan";
    ScanResult r = run_scan(req, env, nullptr, nullptr);
    if (!r.ok)
        std::fprintf(stderr, "%s\n%s\n", r.error.c_str(), r.report.dump(1).c_str());
    assert_true(r.ok);
    assert_true(fs::exists(req.out_dir + "/cloud.ply"));
    assert_true(r.report["point_count"].get<int>() > 1000);
    nlohmann::json st = scanner.status();
    assert_string_equal(st["controller"]["board"].get<std::string>().c_str(), "qemu-netduino2");
    // With strobe confirmation required the same scan must fail: QEMU has no strobe.
    req.require_strobe = true;
    req.max_retries = 0;
    req.out_dir = g_dir + "/qemu-strict";
    r = run_scan(req, env, nullptr, nullptr);
    assert_false(r.ok);
    assert_true(r.error.find("strobe not confirmed") != std::string::npos);
    assert_false(fs::exists(req.out_dir));
}

} // namespace

int main() {
    char tmpl[] = "/tmp/fringe-qemu-scan-XXXXXX";
    g_dir = mkdtemp(tmpl);
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_scan_over_qemu)};
    int rc = cmocka_run_group_tests_name("scan-qemu", tests, nullptr, nullptr);
    fs::remove_all(g_dir);
    return rc;
}
