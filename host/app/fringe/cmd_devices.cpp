// `fringe devices`: the controllers and cameras this host can see (through fringed, or --local).
#include "command.hpp"

#include "core/error.hpp"
#include "daemon/server.hpp"
#include "scan/scanner.hpp"

#include <cstdio>

using nlohmann::json;

namespace {

int run(int argc, char **argv) {
    std::string socket = fringe::daemon::default_socket();
    bool local = false, as_json = false;
    for (int i = 1; i < argc; i++) {
        std::string a = argv[i];
        if (a == "--help" || a == "-h") {
            std::printf("usage: fringe devices [--socket PATH | --local] [--json]\n"
                        "Lists USB trigger controllers and cameras (V4L2, libcamera).\n");
            return 0;
        } else if (a == "--socket" && i + 1 < argc) {
            socket = argv[++i];
        } else if (a == "--local") {
            local = true;
        } else if (a == "--json") {
            as_json = true;
        } else {
            throw fringe::Error("unknown option '" + a + "' (try fringe devices --help)");
        }
    }
    json j = local ? fringe::scan::list_devices()
                   : fringe::daemon::call_daemon(socket, {{"cmd", "devices"}}, nullptr, 10000);
    if (as_json) {
        std::printf("%s\n", j.dump(2).c_str());
        return 0;
    }
    std::printf("controllers:\n");
    for (const auto &c : j.value("controllers", json::array()))
        std::printf("  %s  %s (bus %d address %d)\n", c.value("uri", "").c_str(),
                    c.value("product", "").c_str(), c.value("bus", 0), c.value("address", 0));
    if (j.value("controllers", json::array()).empty())
        std::printf("  (no USB controller found)\n");
    std::printf("cameras:\n");
    for (const auto &c : j.value("cameras", json::array()))
        std::printf("  %s  %s\n", c.value("spec", "").c_str(), c.value("description", "").c_str());
    if (j.value("cameras", json::array()).empty())
        std::printf("  (no camera found)\n");
    if (j.contains("configured"))
        std::printf("configured: controller %s, camera %s\n",
                    j["configured"].value("controller", "").c_str(),
                    j["configured"].value("camera", "").c_str());
    return 0;
}

fringe::cli::Registration reg("devices", "USB controllers and cameras this host can see", run);

} // namespace
