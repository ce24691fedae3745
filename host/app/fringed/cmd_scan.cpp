// Control socket command `scan`: one scan job (daemon README). Its fields and their rules are
// the scan options of scan/job.hpp (request_from_json), with the settings' defaults.
#include "daemon/command.hpp"
#include "daemon/daemon.hpp"
#include "daemon/log.hpp"
#include "daemon/reply.hpp"
#include "scan/job.hpp"

#include <ctime>
#include <filesystem>

using nlohmann::json;
using namespace fringe;
using namespace fringe::daemon;
namespace fs = std::filesystem;

namespace {

std::string timestamp_name() {
    std::time_t t = std::time(nullptr);
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buf[64];
    std::strftime(buf, sizeof buf, "scan-%Y%m%d-%H%M%S", &tm);
    return buf;
}

// The request as a scan job's options; a relative (or missing) out is under output_dir.
scan::ScanRequest scan_request(const Daemon &d, const json &req) {
    json r = req;
    r.erase("cmd");
    apply_scan_defaults(r, d.config());
    scan::ScanRequest sr = scan::request_from_json(r);
    if (sr.out_dir.empty())
        sr.out_dir = timestamp_name() + "-" + std::to_string(d.next_id());
    fs::path out(sr.out_dir);
    if (out.is_relative())
        out = fs::path(d.config().output_dir) / out;
    sr.out_dir = out.lexically_normal().string();
    std::error_code ec;
    fs::create_directories(out.parent_path(), ec);
    if (ec)
        throw Error("cannot create " + out.parent_path().string() + ": " + ec.message());
    return sr;
}

json finished(Daemon &d, int id, const scan::ScanResult &res) {
    json fin = {{"event", "finished"},
                {"ok", res.ok},
                {"cancelled", res.cancelled},
                {"out", res.out_dir},
                {"report", res.report}};
    if (!res.ok)
        fin["error"] = res.error;
    if (res.ok)
        log(kInfo, "scan " + std::to_string(id) + " done: " + res.out_dir + " (" +
                       std::to_string(res.report.value("point_count", 0)) + " points)");
    else
        log(res.cancelled ? kWarning : kErr, "scan " + std::to_string(id) + " " + res.error);
    json last = fin;
    last["id"] = id;
    d.set_last_result(last);
    return fin;
}

json scan_cmd(Daemon &d, const Call &call) {
    scan::ScanRequest sr;
    try {
        sr = scan_request(d, call.req);
    } catch (const std::exception &e) {
        return refusal(e.what());
    }
    if (!d.ensure_scanner())
        return refusal("scanner unavailable: " + d.scanner_error());
    return d.start_job(
        call.client, "scan", sr.out_dir, [&d, sr](int id, const Daemon::ProgressFn &on_progress) {
            scan::ScanEnv env = d.scanner()->env();
            scan::ScanResult res = scan::run_scan(sr, env, on_progress, d.cancel_flag());
            return finished(d, id, res);
        });
}

Registration reg({"scan", true, std::nullopt, scan_cmd});

} // namespace
