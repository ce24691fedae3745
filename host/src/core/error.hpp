// The host's one error type: a message a user can act on (it names the file or field and what is
// wrong). Thrown by loaders and decoders, caught at the CLI/daemon boundary and printed as one
// line.
#pragma once

#include <stdexcept>
#include <string>

namespace fringe {

struct Error : std::runtime_error {
    explicit Error(const std::string &what) : std::runtime_error(what) {}
};

} // namespace fringe
