// Process memory figures from /proc/self/status (Linux).
#include "core/timer.hpp"

#include <cstdio>
#include <cstring>

namespace fringe::core {

static long status_field_kib(const char *field) {
    FILE *f = std::fopen("/proc/self/status", "r");
    if (!f)
        return 0;
    char line[256];
    long value = 0;
    const size_t n = std::strlen(field);
    while (std::fgets(line, sizeof line, f)) {
        if (!std::strncmp(line, field, n) && line[n] == ':') {
            value = std::strtol(line + n + 1, nullptr, 10);
            break;
        }
    }
    std::fclose(f);
    return value;
}

long peak_rss_kib() {
    return status_field_kib("VmHWM");
}
long current_rss_kib() {
    return status_field_kib("VmRSS");
}

} // namespace fringe::core
