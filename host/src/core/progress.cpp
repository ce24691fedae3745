// The command-line progress bar (progress.hpp).
#include "core/progress.hpp"

#include <algorithm>
#include <cstdio>
#include <unistd.h>

namespace fringe {

ProgressBar::ProgressBar() : on_(isatty(2) != 0) {}
ProgressBar::ProgressBar(bool on) : on_(on) {}
ProgressBar::~ProgressBar() {
    end();
}

void ProgressBar::show(const std::string &label, long done, long total) {
    if (!on_ || total <= 0)
        return;
    const long width = 30;
    const long fill = width * std::clamp(done, 0L, total) / total;
    std::string bar(static_cast<size_t>(fill), '#');
    bar.resize(static_cast<size_t>(width), '.');
    std::fprintf(stderr, "\r%-18s [%s] %ld/%ld ", label.c_str(), bar.c_str(), done, total);
    open_ = true;
    if (done >= total)
        end();
    std::fflush(stderr);
}

void ProgressBar::end() {
    if (open_)
        std::fprintf(stderr, "\n");
    open_ = false;
}

} // namespace fringe
