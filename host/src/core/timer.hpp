// Wall-clock stage timing and process memory figures for reports and benchmarks.
#pragma once

#include <chrono>
#include <string>
#include <utility>
#include <vector>

namespace fringe::core {

class Stopwatch {
  public:
    Stopwatch() : start_(std::chrono::steady_clock::now()) {}
    void reset() { start_ = std::chrono::steady_clock::now(); }
    double elapsed_ms() const {
        return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_)
            .count();
    }

  private:
    std::chrono::steady_clock::time_point start_;
};

// Named stage durations in the order they ran.
struct StageTimes {
    std::vector<std::pair<std::string, double>> stages; // name, milliseconds
    void add(const std::string &name, double ms) { stages.emplace_back(name, ms); }
    double total_ms() const {
        double t = 0;
        for (const auto &s : stages)
            t += s.second;
        return t;
    }
};

// Peak resident set size of this process (VmHWM of /proc/self/status) in KiB; 0 if unknown.
long peak_rss_kib();
// Current resident set size (VmRSS) in KiB; 0 if unknown.
long current_rss_kib();

} // namespace fringe::core
