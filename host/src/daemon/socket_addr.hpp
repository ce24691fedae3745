// The sockaddr of a UNIX socket path, for the server and its clients.
#pragma once

#include "core/error.hpp"

#include <cstring>
#include <string>

#include <sys/socket.h>
#include <sys/un.h>

namespace fringe::daemon {

inline sockaddr_un unix_addr(const std::string &path) {
    sockaddr_un sa{};
    sa.sun_family = AF_UNIX;
    if (path.size() >= sizeof sa.sun_path)
        throw Error("socket path too long (" + std::to_string(path.size()) + " bytes): " + path);
    std::memcpy(sa.sun_path, path.c_str(), path.size() + 1);
    return sa;
}

} // namespace fringe::daemon
