// fringed configuration: a `key = value` file (comments start with #), then command-line
// overrides. Every key, its default and its meaning are in host/src/daemon/README.md and in
// tools/fringed.conf.
#pragma once

#include "scan/scanner.hpp"

#include <nlohmann/json.hpp>

#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace fringe::daemon {

struct DaemonConfig {
    std::string socket = "/run/fringe/fringed.sock";
    std::string output_dir = "/var/lib/fringe/scans";
    std::string method = "psp";
    int exposure_us = 4000;
    int max_retries = 3;
    int log_level = 6; // syslog levels: 3 error, 4 warning, 6 info, 7 debug
    std::string gpio;  // optional host lines, e.g. "nrst=!gpiochip0:17,boot0=gpiochip0:16"
    scan::ScannerConfig scanner;
};

// Applies one key (file or --set); throws fringe::Error naming the key and `where`.
void apply_setting(DaemonConfig &c, const std::string &key, const std::string &value,
                   const std::string &where);
// The device options fringed and `fringe scan --local` share: --controller, --camera,
// --calibration and --set KEY=VALUE become (key, value) in `out`. Returns false for any other
// option; throws fringe::Error for --set without '='. `value` reads the option's argument.
bool settings_option(const std::string &opt, const std::function<std::string()> &value,
                     std::vector<std::pair<std::string, std::string>> &out);
// Reads a config file; throws fringe::Error naming the file and line.
void load_config_file(DaemonConfig &c, const std::string &path);
// The one place of the scan defaults a request leaves out (the daemon's scan and calib-pose,
// `fringe scan --local`): method, exposure_us and max_retries from the settings. Fields the
// request has are kept.
void apply_scan_defaults(nlohmann::json &req, const DaemonConfig &c);
// The settings as key = value text (the effective configuration, for logs and `status`).
std::map<std::string, std::string> describe(const DaemonConfig &c);

} // namespace fringe::daemon
