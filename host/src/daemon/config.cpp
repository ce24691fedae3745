// fringed configuration: see config.hpp.
#include "daemon/config.hpp"

#include "gpio/gpio.hpp"
#include "link/transport.hpp"
#include "scan/job.hpp"

#include <sys/stat.h>
#include <sys/un.h>

#include <cerrno>
#include <cstring>
#include <fstream>

namespace fringe::daemon {

namespace {

constexpr size_t kMaxValue = 4096;          // longer than any path or URI a setting takes
constexpr long long kMaxFile = 1024 * 1024; // a configuration file is a page of text

// A value as quoted in a message: at most 60 bytes of it.
std::string shown(const std::string &v) {
    return v.size() <= 60 ? v : v.substr(0, 60) + "...";
}

int to_int(const std::string &v, const std::string &key, const std::string &where, long lo,
           long hi) {
    char *end = nullptr;
    errno = 0;
    long x = std::strtol(v.c_str(), &end, 10);
    if (v.empty() || *end || errno == ERANGE || x < lo || x > hi)
        throw Error(where + ": " + key + " = '" + shown(v) + "' is not an integer in " +
                    std::to_string(lo) + ".." + std::to_string(hi));
    return static_cast<int>(x);
}

bool to_bool(const std::string &v, const std::string &key, const std::string &where) {
    if (v == "true" || v == "yes" || v == "1" || v == "on")
        return true;
    if (v == "false" || v == "no" || v == "0" || v == "off")
        return false;
    throw Error(where + ": " + key + " = '" + shown(v) + "' is not true or false");
}

void one_of(const std::string &v, const std::string &key, const std::string &where,
            std::initializer_list<const char *> allowed) {
    std::string list;
    for (const char *a : allowed) {
        if (v == a)
            return;
        list += (list.empty() ? "" : ", ") + std::string(a);
    }
    throw Error(where + ": " + key + " = '" + shown(v) + "' is not one of " + list);
}

void not_empty(const std::string &v, const std::string &key, const std::string &where) {
    if (v.empty())
        throw Error(where + ": " + key + " is empty");
}

// camera: sim | v4l2:PATH | libcamera[:ID] | replay:DIR (camera/README.md).
void check_camera(const std::string &v, const std::string &where) {
    auto with_arg = [&](const char *prefix) {
        const size_t n = std::strlen(prefix);
        return v.size() > n && v.compare(0, n, prefix) == 0;
    };
    if (v == "sim" || v == "libcamera" || with_arg("v4l2:") || with_arg("libcamera:") ||
        with_arg("replay:"))
        return;
    throw Error(where + ": camera = '" + shown(v) +
                "' is not sim, v4l2:/dev/videoN, libcamera[:ID] or replay:DIR");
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
    if (value.size() > kMaxValue)
        throw Error(where + ": " + key + ": the value is " + std::to_string(value.size()) +
                    " bytes long (at most " + std::to_string(kMaxValue) + ")");
    for (unsigned char ch : value)
        if (ch < 0x20 || ch == 0x7f)
            throw Error(where + ": " + key + ": the value holds a control character");
    if (key == "socket") {
        not_empty(value, key, where);
        if (value.size() >= sizeof(sockaddr_un{}.sun_path))
            throw Error(where + ": socket = '" + shown(value) + "' is longer than a UNIX socket " +
                        "path may be (" + std::to_string(sizeof(sockaddr_un{}.sun_path) - 1) +
                        " bytes)");
        c.socket = value;
    } else if (key == "output_dir") {
        not_empty(value, key, where);
        c.output_dir = value;
    } else if (key == "method") {
        scan::check_method(value, where + ": method");
        c.method = value;
    } else if (key == "exposure_us")
        c.exposure_us = to_int(value, key, where, 1, 10000000);
    else if (key == "max_retries")
        c.max_retries = to_int(value, key, where, 0, 20);
    else if (key == "log_level")
        c.log_level = to_int(value, key, where, 0, 7);
    else if (key == "gpio") {
        try {
            if (!value.empty())
                gpio::parse_line_config(value);
        } catch (const std::exception &e) {
            throw Error(where + ": gpio: " + e.what());
        }
        c.gpio = value;
    } else if (key == "controller") {
        try {
            if (value != "sim")
                link::parse_uri(value);
        } catch (const std::exception &e) {
            throw Error(where + ": controller: " + e.what());
        }
        s.controller = value;
    } else if (key == "camera") {
        check_camera(value, where);
        s.camera = value;
    } else if (key == "calibration")
        s.calibration = value;
    else if (key == "link_timeout_ms")
        s.link_timeout_ms = to_int(value, key, where, 10, 60000);
    else if (key == "camera_width")
        cam.width = to_int(value, key, where, 0, 65535);
    else if (key == "camera_height")
        cam.height = to_int(value, key, where, 0, 65535);
    else if (key == "camera_format") {
        one_of(value, key, where, {"auto", "grey", "y10", "y16", "yuyv", "raw", "mono"});
        cam.format = value;
    } else if (key == "camera_exposure_us")
        cam.exposure_us = to_int(value, key, where, 0, 10000000);
    else if (key == "camera_gain")
        cam.gain = to_int(value, key, where, 0, 100000);
    else if (key == "camera_external_trigger")
        cam.external_trigger = to_bool(value, key, where);
    else if (key == "camera_buffers")
        cam.buffers = to_int(value, key, where, 2, 32);
    else if (key == "sim_binary") {
        not_empty(value, key, where);
        s.sim_binary = value;
    } else if (key == "sim_width")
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
        throw Error(where + ": unknown setting '" + shown(key) +
                    "' (see host/src/daemon/README.md)");
}

void load_config_file(DaemonConfig &c, const std::string &path) {
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0)
        throw Error(path + ": cannot read the configuration file (" + std::strerror(errno) + ")");
    if (!S_ISREG(st.st_mode))
        throw Error(path + ": the configuration file is not a regular file" +
                    (S_ISDIR(st.st_mode) ? std::string(" (a folder)") : std::string()));
    if (st.st_size > kMaxFile)
        throw Error(path + ": the configuration file is " + std::to_string(st.st_size) +
                    " bytes (at most " + std::to_string(kMaxFile) + ")");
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
            throw Error(where + ": expected 'key = value', got '" + shown(line) + "'");
        apply_setting(c, trim(line.substr(0, eq)), trim(line.substr(eq + 1)), where);
    }
    if (in.bad())
        throw Error(path + ": read error after line " + std::to_string(n));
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

void apply_scan_defaults(nlohmann::json &req, const DaemonConfig &c) {
    if (!req.contains("method"))
        req["method"] = c.method;
    if (!req.contains("exposure_us"))
        req["exposure_us"] = c.exposure_us;
    if (!req.contains("max_retries"))
        req["max_retries"] = c.max_retries;
}

bool settings_option(const std::string &opt, const std::function<std::string()> &value,
                     std::vector<std::pair<std::string, std::string>> &out) {
    if (opt == "--controller" || opt == "--camera" || opt == "--calibration") {
        out.emplace_back(opt.substr(2), value());
    } else if (opt == "--set") {
        const std::string kv = value();
        const auto eq = kv.find('=');
        if (eq == std::string::npos)
            throw Error("--set " + kv + ": expected KEY=VALUE");
        out.emplace_back(kv.substr(0, eq), kv.substr(eq + 1));
    } else {
        return false;
    }
    return true;
}

} // namespace fringe::daemon
