// `fringe status`: the daemon's state, the controller and camera, the running or last scan.
#include "command.hpp"

#include "core/error.hpp"
#include "daemon/server.hpp"

#include <cstdio>

using nlohmann::json;

namespace {

int run(int argc, char **argv) {
    std::string socket = fringe::daemon::default_socket();
    bool as_json = false;
    for (int i = 1; i < argc; i++) {
        std::string a = argv[i];
        if (a == "--help" || a == "-h") {
            std::printf("usage: fringe status [--socket PATH] [--json]\n"
                        "Shows fringed's state, its controller and camera, and the running or\n"
                        "last scan. --json prints the daemon's reply as it is.\n");
            return 0;
        } else if (a == "--socket" && i + 1 < argc) {
            socket = argv[++i];
        } else if (a == "--json") {
            as_json = true;
        } else {
            throw fringe::Error("unknown option '" + a + "' (try fringe status --help)");
        }
    }
    json j = fringe::daemon::call_daemon(socket, {{"cmd", "status"}}, nullptr, 10000);
    if (as_json) {
        std::printf("%s\n", j.dump(2).c_str());
        return j.value("ok", false) ? 0 : 1;
    }
    std::printf("fringed: %s\n", j.value("state", "?").c_str());
    if (j.contains("controller")) {
        const json &c = j["controller"];
        std::printf("controller: %s", c.value("uri", "?").c_str());
        if (c.value("connected", false))
            std::printf(" (%s, firmware %s, %s)", c.value("board", "").c_str(),
                        c.value("firmware", "").c_str(), c.value("state", "").c_str());
        else if (c.contains("error"))
            std::printf(" (not connected: %s)", c.value("error", "").c_str());
        else if (c.value("in_use", false))
            std::printf(" (scanning)");
        std::printf("\n");
        if (c.contains("warnings"))
            for (const auto &w : c["warnings"])
                std::printf("warning: %s\n", w.get<std::string>().c_str());
    }
    if (j.contains("camera"))
        std::printf("camera: %s %dx%d\n", j["camera"].value("name", "?").c_str(),
                    j["camera"].value("width", 0), j["camera"].value("height", 0));
    if (j.contains("scanner_error"))
        std::printf("scanner unavailable: %s\n", j.value("scanner_error", "").c_str());
    if (j.contains("scan"))
        std::printf("scan %d: %s %d/%d -> %s\n", j["scan"].value("id", 0),
                    j["scan"].value("stage", "").c_str(), j["scan"].value("done", 0),
                    j["scan"].value("total", 0), j["scan"].value("out", "").c_str());
    if (j.contains("last_result")) {
        const json &r = j["last_result"];
        if (r.value("ok", false))
            std::printf("last scan %d: ok, %s\n", r.value("id", 0), r.value("out", "").c_str());
        else
            std::printf("last scan %d: %s\n", r.value("id", 0), r.value("error", "").c_str());
    }
    return 0;
}

fringe::cli::Registration reg("status", "state of fringed, its controller, camera and scans", run);

} // namespace
