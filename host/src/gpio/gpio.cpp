// GPIO lines: configuration parsing, the libgpiod 1.6 backend, the fake, reset sequences.
#include "gpio/gpio.hpp"

#include <gpiod.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <sstream>
#include <thread>

namespace fringe::gpio {

const char *line_name(Line l) {
    switch (l) {
        case Line::TriggerIn:
            return "trigger_in";
        case Line::ExposureActive:
            return "exposure";
        case Line::Boot0:
            return "boot0";
        case Line::Nrst:
            return "nrst";
    }
    return "?";
}

namespace {
bool is_output(Line l) {
    return l == Line::Boot0 || l == Line::Nrst;
}
void sleep_ms(int ms) {
    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
}
} // namespace

LineConfig parse_line_config(const std::string &text) {
    LineConfig c;
    std::stringstream ss(text);
    std::string item;
    while (std::getline(ss, item, ',')) {
        if (item.empty())
            continue;
        auto eq = item.find('=');
        if (eq == std::string::npos)
            throw Error("gpio '" + item + "': expected NAME=CHIP:OFFSET");
        std::string name = item.substr(0, eq), where = item.substr(eq + 1);
        Line l;
        if (name == "trigger_in")
            l = Line::TriggerIn;
        else if (name == "exposure")
            l = Line::ExposureActive;
        else if (name == "boot0")
            l = Line::Boot0;
        else if (name == "nrst")
            l = Line::Nrst;
        else
            throw Error("gpio '" + name + "': unknown line (trigger_in, exposure, boot0, nrst)");
        std::string w = where[0] == '!' ? where.substr(1) : where;
        auto colon = w.rfind(':');
        if (colon == std::string::npos || colon == 0 || colon + 1 >= w.size() ||
            w.find_first_not_of("0123456789", colon + 1) != std::string::npos)
            throw Error("gpio " + name + "='" + where + "': expected [!]CHIP:OFFSET");
        if (c.lines.count(l))
            throw Error("gpio " + name + ": given twice");
        c.lines[l] = where;
    }
    return c;
}

namespace {

class GpiodLines : public Lines {
  public:
    explicit GpiodLines(const LineConfig &cfg) {
        for (const auto &[line, where] : cfg.lines) {
            bool active_low = where[0] == '!';
            std::string w = active_low ? where.substr(1) : where;
            auto colon = w.rfind(':');
            std::string chip_name = w.substr(0, colon);
            unsigned offset = static_cast<unsigned>(std::stoul(w.substr(colon + 1)));
            gpiod_chip *chip = gpiod_chip_open_lookup(chip_name.c_str());
            if (!chip)
                throw Error(std::string("gpio ") + line_name(line) + ": cannot open chip '" +
                            chip_name + "': " + std::strerror(errno));
            chips_.push_back(chip);
            gpiod_line *gl = gpiod_chip_get_line(chip, offset);
            if (!gl)
                throw Error(std::string("gpio ") + line_name(line) + ": " + chip_name +
                            " has no line " + std::to_string(offset));
            int flags = active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0;
            int rc =
                is_output(line)
                    ? gpiod_line_request_output_flags(gl, cfg.consumer.c_str(), flags, 0)
                    : gpiod_line_request_both_edges_events_flags(gl, cfg.consumer.c_str(), flags);
            if (rc != 0)
                throw Error(std::string("gpio ") + line_name(line) + ": cannot request " + w +
                            ": " + std::strerror(errno) +
                            (errno == EBUSY ? " (used by another consumer)" : ""));
            lines_[line] = gl;
        }
    }
    ~GpiodLines() override {
        for (auto &[l, gl] : lines_)
            gpiod_line_release(gl);
        for (auto *c : chips_)
            gpiod_chip_close(c);
    }
    bool has(Line l) const override { return lines_.count(l) != 0; }
    bool read(Line l) override {
        int v = gpiod_line_get_value(get(l));
        if (v < 0)
            throw Error(std::string("gpio ") + line_name(l) +
                        ": read failed: " + std::strerror(errno));
        return v != 0;
    }
    void write(Line l, bool asserted) override {
        if (!is_output(l))
            throw Error(std::string("gpio ") + line_name(l) + ": is an input");
        if (gpiod_line_set_value(get(l), asserted ? 1 : 0) != 0)
            throw Error(std::string("gpio ") + line_name(l) +
                        ": write failed: " + std::strerror(errno));
    }
    bool wait_edge(Line l, int timeout_ms, Edge &edge) override {
        if (is_output(l))
            throw Error(std::string("gpio ") + line_name(l) + ": is an output");
        timespec ts{timeout_ms / 1000, (timeout_ms % 1000) * 1000000L};
        int r = gpiod_line_event_wait(get(l), &ts);
        if (r < 0)
            throw Error(std::string("gpio ") + line_name(l) +
                        ": event wait failed: " + std::strerror(errno));
        if (r == 0)
            return false;
        gpiod_line_event ev{};
        if (gpiod_line_event_read(get(l), &ev) != 0)
            throw Error(std::string("gpio ") + line_name(l) + ": event read failed");
        edge.line = l;
        edge.rising = ev.event_type == GPIOD_LINE_EVENT_RISING_EDGE;
        edge.timestamp_ns = static_cast<std::int64_t>(ev.ts.tv_sec) * 1000000000 + ev.ts.tv_nsec;
        return true;
    }

  private:
    gpiod_line *get(Line l) {
        auto it = lines_.find(l);
        if (it == lines_.end())
            throw Error(std::string("gpio ") + line_name(l) + ": not configured");
        return it->second;
    }
    std::vector<gpiod_chip *> chips_;
    std::map<Line, gpiod_line *> lines_;
};

} // namespace

std::unique_ptr<Lines> open_gpiod(const LineConfig &config) {
    return std::make_unique<GpiodLines>(config);
}

FakeLines::FakeLines(std::vector<Line> lines) {
    for (Line l : lines)
        level_[l] = false;
}
bool FakeLines::has(Line l) const {
    return level_.count(l) != 0;
}
bool FakeLines::read(Line l) {
    if (!has(l))
        throw Error(std::string("gpio ") + line_name(l) + ": not configured");
    return level_[l];
}
void FakeLines::write(Line l, bool asserted) {
    if (!has(l))
        throw Error(std::string("gpio ") + line_name(l) + ": not configured");
    if (!is_output(l))
        throw Error(std::string("gpio ") + line_name(l) + ": is an input");
    level_[l] = asserted;
    writes.emplace_back(l, asserted);
}
bool FakeLines::wait_edge(Line l, int, Edge &edge) {
    if (!has(l))
        throw Error(std::string("gpio ") + line_name(l) + ": not configured");
    for (auto it = pending_.begin(); it != pending_.end(); ++it)
        if (it->line == l) {
            edge = *it;
            pending_.erase(it);
            return true;
        }
    return false;
}
void FakeLines::set_input(Line l, bool level, std::int64_t t_ns) {
    if (level_[l] != level)
        pending_.push_back({l, level, t_ns});
    level_[l] = level;
}

void reset_controller(Lines &lines, int hold_ms) {
    if (!lines.has(Line::Nrst))
        throw Error("gpio: resetting the controller needs the nrst line");
    if (lines.has(Line::Boot0))
        lines.write(Line::Boot0, false);
    lines.write(Line::Nrst, true);
    sleep_ms(hold_ms);
    lines.write(Line::Nrst, false);
}

void enter_bootloader(Lines &lines, int hold_ms) {
    if (!lines.has(Line::Nrst) || !lines.has(Line::Boot0))
        throw Error("gpio: entering the bootloader needs the boot0 and nrst lines");
    lines.write(Line::Boot0, true);
    lines.write(Line::Nrst, true);
    sleep_ms(20);
    lines.write(Line::Nrst, false);
    sleep_ms(hold_ms); // BOOT0 is sampled on the 4th SYSCLK rising edge after reset
    lines.write(Line::Boot0, false);
}

} // namespace fringe::gpio
