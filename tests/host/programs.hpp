// Paths of the programs the host tests start. Under emulation (tests/arm64/qemu-run.sh) the
// environment names native builds instead: FRINGE_BIN (the CLI), FRINGE_DAEMON (fringed).
#pragma once

#include <cstdlib>
#include <string>

namespace fringe::test {

inline std::string program_path(const char *env, const std::string &fallback) {
    const char *v = std::getenv(env);
    return v && *v ? std::string(v) : fallback;
}

inline std::string cli_path(const std::string &fallback = "build/bin/fringe") {
    return program_path("FRINGE_BIN", fallback);
}

inline std::string daemon_path() {
    return program_path("FRINGE_DAEMON", "build/bin/fringed");
}

} // namespace fringe::test
