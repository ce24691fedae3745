// Reply lines: see reply.hpp.
#include "daemon/reply.hpp"

namespace fringe::daemon {

std::string one_line(std::string s) {
    for (auto &ch : s)
        if (ch == '\n' || ch == '\r')
            ch = ' ';
    return s;
}

nlohmann::json reply(nlohmann::json fields) {
    nlohmann::json j = {{"ok", true}, {"final", true}};
    for (auto it = fields.begin(); it != fields.end(); ++it)
        j[it.key()] = it.value();
    return j;
}

nlohmann::json refusal(const std::string &error) {
    return {{"ok", false}, {"final", true}, {"error", one_line(error)}};
}

} // namespace fringe::daemon
