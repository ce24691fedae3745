// JSON text of values that may hold strings from outside (request fields, file and folder names):
// bytes that are not UTF-8 become U+FFFD instead of a nlohmann type_error, so writing a reply, a
// report or a log line can never throw over a name the filesystem allowed.
#pragma once

#include <nlohmann/json.hpp>

#include <string>

namespace fringe {

inline std::string json_text(const nlohmann::json &j, int indent = -1) {
    return j.dump(indent, ' ', false, nlohmann::json::error_handler_t::replace);
}

} // namespace fringe
