// Control socket commands that only report: ping, status, devices (daemon README).
#include "daemon/command.hpp"
#include "daemon/daemon.hpp"
#include "daemon/reply.hpp"

using nlohmann::json;
using namespace fringe;
using namespace fringe::daemon;

namespace {

json status(Daemon &d, const Call &) {
    json j = reply();
    const bool busy = d.busy();
    j["state"] = busy ? "scanning" : "idle";
    if (busy) {
        j["job"] = d.job();
        j["scan"] = d.progress();
    }
    const json last = d.last_result();
    if (!last.is_null())
        j["last_result"] = last;
    j["config"] = describe(d.config());
    if (busy) {
        j["controller"] = {{"uri", d.scanner() ? d.scanner()->controller_uri() : ""},
                           {"in_use", true}};
    } else if (scan::Scanner *s = d.ensure_scanner()) {
        json st = s->status();
        j["controller"] = st["controller"];
        j["camera"] = st["camera"];
    } else {
        j["scanner_error"] = d.scanner_error();
    }
    return j;
}

json devices(Daemon &d, const Call &) {
    json j = scan::list_devices();
    j["ok"] = true;
    j["final"] = true;
    j["configured"] = {{"controller", d.config().scanner.controller},
                       {"camera", d.config().scanner.camera}};
    return j;
}

Registration ping_reg({"ping", false, std::nullopt,
                       [](Daemon &, const Call &) { return reply(); }});
Registration status_reg({"status", false, std::nullopt, status});
Registration devices_reg({"devices", false, std::nullopt, devices});

} // namespace
