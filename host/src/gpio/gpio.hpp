// Optional host-side GPIO lines (libgpiod 1.6): a trigger input (the camera trigger, for
// monitoring), an exposure-active input (the camera's strobe), and the controller's BOOT0 and
// NRST (to reset it or enter its ROM bootloader without a USB request). Behind an interface so
// the daemon and tests use a fake.
#pragma once

#include "core/error.hpp"

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace fringe::gpio {

enum class Line { TriggerIn, ExposureActive, Boot0, Nrst };
const char *line_name(Line l);

struct Edge {
    Line line;
    bool rising;
    std::int64_t timestamp_ns; // CLOCK_MONOTONIC (libgpiod event time)
};

class Lines {
  public:
    virtual ~Lines() = default;
    virtual bool has(Line l) const = 0;
    // Logical level (true = asserted). Throws fringe::Error for a line not configured.
    virtual bool read(Line l) = 0;
    virtual void write(Line l, bool asserted) = 0; // outputs: Boot0, Nrst
    // Next edge on an input line within timeout_ms; false on timeout.
    virtual bool wait_edge(Line l, int timeout_ms, Edge &edge) = 0;
};

// Line configuration: "CHIP:OFFSET" per line, optionally prefixed with '!' for active low
// (NRST is active low on every STM32: write it as "!gpiochip0:17").
struct LineConfig {
    std::map<Line, std::string> lines;
    std::string consumer = "fringed";
};
// Parses "trigger_in=gpiochip0:5,exposure=gpiochip0:6,boot0=gpiochip0:16,nrst=!gpiochip0:17".
LineConfig parse_line_config(const std::string &text);

// libgpiod-backed lines. Throws fringe::Error naming the chip/offset that cannot be requested.
std::unique_ptr<Lines> open_gpiod(const LineConfig &config);

// A fake with state for tests: outputs record their writes, inputs are set by the test.
class FakeLines : public Lines {
  public:
    explicit FakeLines(std::vector<Line> lines);
    bool has(Line l) const override;
    bool read(Line l) override;
    void write(Line l, bool asserted) override;
    bool wait_edge(Line l, int timeout_ms, Edge &edge) override;
    void set_input(Line l, bool level, std::int64_t t_ns = 0); // queues an edge on change
    std::vector<std::pair<Line, bool>> writes;                 // every write, in order

  private:
    std::map<Line, bool> level_;
    std::vector<Edge> pending_;
};

// The controller's reset sequences through BOOT0/NRST (both lines needed):
// reset: NRST asserted for hold_ms, released, BOOT0 deasserted throughout.
// bootloader: BOOT0 asserted, NRST pulsed, BOOT0 kept asserted for hold_ms after release.
void reset_controller(Lines &lines, int hold_ms = 20);
void enter_bootloader(Lines &lines, int hold_ms = 100);

} // namespace fringe::gpio
