// The one shape of a daemon reply line: `reply` for success, `refusal` for an error. Every final
// line a command or the transport answers is built here.
#pragma once

#include <nlohmann/json.hpp>

#include <string>

namespace fringe::daemon {

// Error text on one line (OpenCV and multi-view messages may hold line breaks).
std::string one_line(std::string s);

// {"ok": true, "final": true} plus `fields`.
nlohmann::json reply(nlohmann::json fields = nlohmann::json::object());
// {"ok": false, "final": true, "error": one_line(error)}.
nlohmann::json refusal(const std::string &error);

} // namespace fringe::daemon
