// Link URI parsing (grammar in transport.hpp).
#include "link/transport.hpp"

#include <cctype>
#include <cstdlib>

namespace fringe::link {

namespace {

bool parse_hex16(const std::string &s, std::uint16_t &out) {
    if (s.empty() || s.size() > 4)
        return false;
    unsigned v = 0;
    for (char c : s) {
        if (!std::isxdigit(static_cast<unsigned char>(c)))
            return false;
        v = v * 16 +
            static_cast<unsigned>(std::isdigit(static_cast<unsigned char>(c))
                                      ? c - '0'
                                      : std::tolower(static_cast<unsigned char>(c)) - 'a' + 10);
    }
    out = static_cast<std::uint16_t>(v);
    return true;
}

} // namespace

LinkUri parse_uri(const std::string &uri) {
    LinkUri u;
    u.text = uri;
    auto bad = [&](const std::string &why) {
        return Error("link '" + uri + "': " + why +
                     " (expected usb://[VID:PID][/SERIAL], serial:/dev/tty...[@BAUD] or "
                     "unix:/path)");
    };
    if (uri.rfind("usb://", 0) == 0) {
        u.kind = LinkUri::Kind::Usb;
        std::string rest = uri.substr(6);
        std::string ids = rest, serial;
        auto slash = rest.find('/');
        if (slash != std::string::npos) {
            ids = rest.substr(0, slash);
            serial = rest.substr(slash + 1);
            if (serial.empty())
                throw bad("empty serial number after '/'");
        }
        if (!ids.empty()) {
            auto colon = ids.find(':');
            if (colon == std::string::npos || !parse_hex16(ids.substr(0, colon), u.vid) ||
                !parse_hex16(ids.substr(colon + 1), u.pid))
                throw bad("'" + ids + "' is not VID:PID in hex");
        }
        u.serial_number = serial;
        return u;
    }
    if (uri.rfind("serial:", 0) == 0) {
        u.kind = LinkUri::Kind::Serial;
        std::string rest = uri.substr(7);
        auto at = rest.rfind('@');
        if (at != std::string::npos) {
            std::string b = rest.substr(at + 1);
            char *end = nullptr;
            long v = std::strtol(b.c_str(), &end, 10);
            if (b.empty() || *end || v <= 0 || v > 4000000)
                throw bad("baud rate '" + b + "' is not a number in 1..4000000");
            u.baud = static_cast<int>(v);
            rest = rest.substr(0, at);
        }
        if (rest.empty() || rest[0] != '/')
            throw bad("serial device must be an absolute path");
        u.path = rest;
        return u;
    }
    if (uri.rfind("unix:", 0) == 0) {
        u.kind = LinkUri::Kind::Unix;
        u.path = uri.substr(5);
        if (u.path.empty())
            throw bad("empty socket path");
        if (u.path.size() >= 108)
            throw bad("socket path longer than 107 bytes");
        return u;
    }
    throw bad("unknown scheme");
}

} // namespace fringe::link
