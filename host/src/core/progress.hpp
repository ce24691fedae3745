// The progress bar of the command line (`fringe scan`, `fringe flash`, the FSI decode): one line
// on stderr, redrawn in place, only when stderr is a terminal (or when asked).
#pragma once

#include <string>

namespace fringe {

class ProgressBar {
  public:
    // on: draw at all (callers pass isatty(2) && !quiet); the default asks isatty(2).
    ProgressBar();
    explicit ProgressBar(bool on);
    ~ProgressBar();
    ProgressBar(const ProgressBar &) = delete;
    ProgressBar &operator=(const ProgressBar &) = delete;

    // "\r<label> [#####.....] done/total"; the line ends once done reaches total.
    void show(const std::string &label, long done, long total);
    // Ends a line left open (an interrupted run).
    void end();

  private:
    bool on_;
    bool open_ = false;
};

} // namespace fringe
