// `fringe scan`: runs a scan through fringed (default) or in-process (--local), with a progress
// bar on a terminal and a one-line summary at the end.
#include "command.hpp"

#include "core/error.hpp"
#include "core/options.hpp"
#include "core/progress.hpp"
#include "decode/device.hpp"
#include "patterns/methods.hpp"
#include "daemon/config.hpp"
#include "daemon/server.hpp"
#include "scan/job.hpp"
#include "scan/scanner.hpp"

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <unistd.h>

using nlohmann::json;
using namespace fringe;

namespace {

std::atomic<bool> g_cancel{false};
void on_sigint(int) {
    g_cancel = true;
}

void usage(FILE *out) {
    std::fprintf(
        out,
        "usage: fringe scan --method M --out DIR [options]\n"
        "  --method M          %s (default: the daemon's)\n"
        "  --out DIR           scan folder to create (cloud.ply, depth.png, report.json)\n"
        "  --axes A            x, y or xy (default x)\n"
        "  --exposure-us N     camera exposure (CAM_TRIG width)\n"
        "  --period-us N       step period (default: the shortest the controller accepts + 10%%)\n"
        "  --max-retries N     retry rounds for steps without a trustworthy frame (default 3)\n"
        "  --device D          decoder: %s (default auto)\n"
        "  --keep-frames       also write DIR/frames/frame_NNNN.png\n"
        "  --overwrite         replace DIR if it exists\n"
        "  --quiet             no progress bar\n"
        "  --socket PATH       the daemon's socket (default $FRINGE_SOCKET or "
        "/run/fringe/fringed.sock)\n"
        "  --local             run in this process instead of through fringed; then also:\n"
        "    --config FILE       fringed settings file    --controller URI  (default sim)\n"
        "    --camera SPEC       (default sim)            --calibration FILE\n"
        "    --set KEY=VALUE     any fringed setting\n",
        patterns::method_names(patterns::is_scannable).c_str(), decode::device_words());
}

int summary(bool ok, const json &report, const std::string &out, const std::string &error,
            double seconds) {
    if (!ok) {
        std::fprintf(stderr, "fringe scan: %s\n", error.c_str());
        return 1;
    }
    int retries = 0;
    if (report.contains("capture") && report["capture"].contains("attempts"))
        retries = static_cast<int>(report["capture"]["attempts"].size()) - 1;
    std::printf("scan ok: %d points, %d patterns, %d retry round(s), %.1f s -> %s\n",
                report.value("point_count", 0), report["capture"].value("patterns", 0), retries,
                seconds, out.c_str());
    return 0;
}

int run(int argc, char **argv) {
    json req;
    bool local = false, quiet = false;
    std::string socket = daemon::default_socket(), config_path;
    std::vector<std::pair<std::string, std::string>> settings;
    for (int i = 1; i < argc; i++) {
        std::string a = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc)
                throw Error(a + ": needs a value");
            return argv[++i];
        };
        auto integer = [&]() { return options::integer(a, value()); };
        if (a == "--help" || a == "-h") {
            usage(stdout);
            return 0;
        } else if (a == "--method") {
            req["method"] = value();
        } else if (a == "--out") {
            req["out"] = std::filesystem::absolute(value()).lexically_normal().string();
        } else if (a == "--axes") {
            req["axes"] = value();
        } else if (a == "--exposure-us") {
            req["exposure_us"] = integer();
        } else if (a == "--period-us") {
            req["period_us"] = integer();
        } else if (a == "--max-retries") {
            req["max_retries"] = integer();
        } else if (a == "--device") {
            req["device"] = value();
        } else if (a == "--keep-frames") {
            req["keep_frames"] = true;
        } else if (a == "--overwrite") {
            req["overwrite"] = true;
        } else if (a == "--quiet") {
            quiet = true;
        } else if (a == "--socket") {
            socket = value();
        } else if (a == "--local") {
            local = true;
        } else if (a == "--config") {
            config_path = value();
        } else if (daemon::settings_option(a, value, settings)) {
        } else {
            throw Error("unknown option '" + a + "' (try fringe scan --help)");
        }
    }
    if (!req.contains("out"))
        throw Error("--out DIR is required");
    if (!local && (!config_path.empty() || !settings.empty()))
        throw Error("--config, --controller, --camera, --calibration and --set need --local");
    ProgressBar bar(!quiet && ::isatty(2));
    auto t0 = std::chrono::steady_clock::now();
    auto secs = [&] {
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    };
    if (!local) {
        scan::request_from_json(req); // the daemon's option rules, before connecting
        try {
            (void)req.dump(); // strict: a name that is not UTF-8 cannot travel as JSON
        } catch (const json::exception &) {
            throw Error("--out: the folder name is not valid UTF-8, which the daemon's JSON "
                        "protocol cannot carry (use --local)");
        }
        req["cmd"] = "scan";
        json fin = daemon::call_daemon(socket, req, [&](const json &j) {
            if (j.value("event", "") == "progress")
                bar.show(j.value("stage", ""), j.value("done", 0), j.value("total", 0));
        });
        bar.end();
        if (!fin.contains("event")) // refused (busy, bad request)
            return summary(false, {}, "", fin.value("error", "refused"), secs());
        return summary(fin.value("ok", false), fin.value("report", json::object()),
                       fin.value("out", ""), fin.value("error", ""), secs());
    }
    daemon::DaemonConfig cfg;
    if (!config_path.empty())
        daemon::load_config_file(cfg, config_path);
    for (const auto &[k, v] : settings)
        daemon::apply_setting(cfg, k, v, "command line");
    daemon::apply_scan_defaults(req, cfg);
    scan::ScanRequest sr = scan::request_from_json(req);
    scan::Scanner scanner(cfg.scanner);
    scan::ScanEnv env = scanner.env();
    std::signal(SIGINT, on_sigint);
    std::signal(SIGTERM, on_sigint);
    scan::ScanResult res = scan::run_scan(
        sr, env, [&](const scan::ScanProgress &p) { bar.show(p.stage, p.done, p.total); },
        &g_cancel);
    bar.end();
    return summary(res.ok, res.report, res.out_dir, res.error, secs());
}

fringe::cli::Registration reg("scan", "capture and decode a scan (through fringed, or --local)",
                              run);

} // namespace
