// fringed configuration: see config.hpp.
#include "daemon/config.hpp"

#include <fstream>

namespace fringe::daemon {

namespace {

int to_int(const std::string &v, const std::string &key, const std::string &where, long lo,
           long hi) {
    char *end = nullptr;
    long x = std::strtol(v.c_str(), &end, 10);
    if (v.empty() || *end || x < lo || x > hi)
        throw Error(where + ": " + key + " = '" + v + "' is not an integer in " +
                    std::to_string(lo) + ".." + std::to_string(hi));
    return static_cast<int>(x);
}

bool to_bool(const std::string &v, const std::string &key, const std::string &where) {
    if (v == "true" || v == "yes" || v == "1" || v == "on")
        return true;
    if (v == "false" || v == "no" || v == "0" || v == "off")
        return false;
    throw Error(where + ": " + key + " = '" + v + "' is not true or false");
}

std::string trim(const std::string &s) {
    size_t a = s.find_first_not_of(" \t\r"), b = s.find_last_not_of(" \t\r");
    return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

} // namespace

void apply_setting(DaemonConfig &c, const std::string &key, const std::string &value,
                   const std::string &where) {
    auto &s = c.scanner;
    auto &cam = s.camera_settings;
    auto &f = s.faults;
    if (key == "socket")
        c.socket = value;
    else if (key == "output_dir")
        c.output_dir = value;
    else if (key == "method")
        c.method = value;
    else if (key == "exposure_us")
        c.exposure_us = to_int(value, key, where, 1, 10000000);
    else if (key == "max_retries")
        c.max_retries = to_int(value, key, where, 0, 20);
    else if (key == "log_level")
        c.log_level = to_int(value, key, where, 0, 7);
    else if (key == "gpio")
        c.gpio = value;
    else if (key == "controller")
        s.controller = value;
    else if (key == "camera")
        s.camera = value;
    else if (key == "calibration")
        s.calibration = value;
    else if (key == "link_timeout_ms")
        s.link_timeout_ms = to_int(value, key, where, 10, 60000);
    else if (key == "camera_width")
        cam.width = to_int(value, key, where, 0, 65535);
    else if (key == "camera_height")
        cam.height = to_int(value, key, where, 0, 65535);
    else if (key == "camera_format")
        cam.format = value;
    else if (key == "camera_exposure_us")
        cam.exposure_us = to_int(value, key, where, 0, 10000000);
    else if (key == "camera_gain")
        cam.gain = to_int(value, key, where, 0, 100000);
    else if (key == "camera_external_trigger")
        cam.external_trigger = to_bool(value, key, where);
    else if (key == "camera_buffers")
        cam.buffers = to_int(value, key, where, 2, 32);
    else if (key == "sim_binary")
        s.sim_binary = value;
    else if (key == "sim_width")
        s.sim_width = to_int(value, key, where, 16, 4096);
    else if (key == "sim_height")
        s.sim_height = to_int(value, key, where, 16, 4096);
    else if (key == "sim_scene") {
        try {
            if (!value.empty())
                render::load_scene(value); // a bad scene stops the daemon now, not at a scan
        } catch (const std::exception &e) {
            throw Error(where + ": sim_scene: " + e.what());
        }
        s.sim_scene = value;
    } else if (key == "sim_drop_strobe_every")
        f.drop_strobe_every = to_int(value, key, where, 0, 1000000);
    else if (key == "sim_drop_frame_every")
        f.drop_frame_every = to_int(value, key, where, 0, 1000000);
    else if (key == "sim_duplicate_frame_every")
        f.duplicate_frame_every = to_int(value, key, where, 0, 1000000);
    else if (key == "sim_late_frame_every")
        f.late_frame_every = to_int(value, key, where, 0, 1000000);
    else if (key == "sim_late_ms")
        f.late_ms = to_int(value, key, where, 0, 600000);
    else if (key == "sim_reset_at_frame")
        f.reset_at_frame = to_int(value, key, where, -1, 1000000);
    else
        throw Error(where + ": unknown setting '" + key + "' (see host/src/daemon/README.md)");
}

void load_config_file(DaemonConfig &c, const std::string &path) {
    std::ifstream in(path);
    if (!in)
        throw Error(path + ": cannot read the configuration file");
    std::string line;
    int n = 0;
    while (std::getline(in, line)) {
        n++;
        std::string where = path + ":" + std::to_string(n);
        auto hash = line.find('#');
        if (hash != std::string::npos)
            line = line.substr(0, hash);
        line = trim(line);
        if (line.empty())
            continue;
        auto eq = line.find('=');
        if (eq == std::string::npos)
            throw Error(where + ": expected 'key = value', got '" + line + "'");
        apply_setting(c, trim(line.substr(0, eq)), trim(line.substr(eq + 1)), where);
    }
}

std::map<std::string, std::string> describe(const DaemonConfig &c) {
    const auto &s = c.scanner;
    return {{"socket", c.socket},
            {"output_dir", c.output_dir},
            {"method", c.method},
            {"exposure_us", std::to_string(c.exposure_us)},
            {"max_retries", std::to_string(c.max_retries)},
            {"controller", s.controller},
            {"camera", s.camera},
            {"calibration", s.calibration},
            {"gpio", c.gpio}};
}

} // namespace fringe::daemon
