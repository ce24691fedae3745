// fringed: the scanner daemon. Reads its configuration (file, then command-line overrides),
// opens the devices (or starts the sim bench), and serves the control socket until SIGTERM.
#include "daemon/config.hpp"
#include "daemon/log.hpp"
#include "daemon/server.hpp"

#include <cstdio>
#include <cstring>
#include <string>

using namespace fringe;
using namespace fringe::daemon;

static void usage(FILE *out) {
    std::fprintf(
        out,
        "usage: fringed [--config FILE] [--socket PATH] [--controller URI] [--camera SPEC]\n"
        "               [--calibration FILE] [--output-dir DIR] [--set KEY=VALUE]...\n"
        "The fringe scanner daemon: controls the trigger controller and the camera, runs\n"
        "scans requested over a UNIX socket (JSON lines), writes scan folders.\n"
        "  --config FILE       settings file (key = value; default: none, built-in defaults)\n"
        "  --socket PATH       control socket (default /run/fringe/fringed.sock)\n"
        "  --controller URI    sim | usb://[VID:PID][/SERIAL] | serial:/dev/tty...[@BAUD] |\n"
        "                      unix:/path (default sim: the sim bench)\n"
        "  --camera SPEC       sim | v4l2:/dev/videoN | libcamera[:ID] | replay:DIR\n"
        "  --calibration FILE  calibration (required unless the controller is sim)\n"
        "  --output-dir DIR    where relative scan folders go (default /var/lib/fringe/scans)\n"
        "  --set KEY=VALUE     any setting of the file (see host/src/daemon/README.md)\n"
        "Logs go to stderr with <N> syslog priorities (journald). SIGTERM stops cleanly.\n");
}

int main(int argc, char **argv) {
    DaemonConfig cfg;
    std::vector<std::pair<std::string, std::string>> overrides;
    std::string config_path;
    try {
        for (int i = 1; i < argc; i++) {
            std::string a = argv[i];
            auto value = [&]() -> std::string {
                if (i + 1 >= argc)
                    throw Error(a + ": needs a value");
                return argv[++i];
            };
            if (a == "--help" || a == "-h") {
                usage(stdout);
                return 0;
            } else if (a == "--config") {
                config_path = value();
            } else if (a == "--socket") {
                overrides.emplace_back("socket", value());
            } else if (a == "--output-dir") {
                overrides.emplace_back("output_dir", value());
            } else if (daemon::settings_option(a, value, overrides)) {
            } else {
                throw Error("unknown option '" + a + "' (try --help)");
            }
        }
        if (!config_path.empty())
            load_config_file(cfg, config_path);
        for (const auto &[k, v] : overrides)
            apply_setting(cfg, k, v, "command line");
        Server server(cfg);
        Server::install_signals();
        return server.run();
    } catch (const std::exception &e) {
        log(kErr, std::string("fringed: ") + e.what());
        sd_notify(std::string("STATUS=failed: ") + e.what());
        return 1;
    }
}
