// The command table and the one dispatch through it: see command.hpp.
#include "daemon/command.hpp"

#include "daemon/daemon.hpp"
#include "daemon/log.hpp"
#include "daemon/reply.hpp"

#include <algorithm>

namespace fringe::daemon {

using nlohmann::json;

std::vector<Command> &commands() {
    static std::vector<Command> table;
    return table;
}

const Command *find_command(const std::string &name) {
    for (const auto &c : commands())
        if (c.name == name)
            return &c;
    return nullptr;
}

std::string command_names() {
    std::vector<std::string> names;
    for (const auto &c : commands())
        names.push_back(c.name);
    std::sort(names.begin(), names.end()); // registration order follows the link order
    std::string list;
    for (const auto &n : names)
        list += (list.empty() ? "" : ", ") + n;
    return list;
}

namespace {

// "unknown field 'x' (calib-finish takes board, k3, ...)", or "" when every field is known.
std::string unknown_field(const json &req, const std::set<std::string> &known,
                          const std::string &cmd) {
    for (auto it = req.begin(); it != req.end(); ++it)
        if (it.key() != "cmd" && !known.count(it.key())) {
            std::string list;
            for (const auto &k : known)
                list += (list.empty() ? "" : ", ") + k;
            return "unknown field '" + it.key() + "' (" + cmd + " takes " + list + ")";
        }
    return "";
}

} // namespace

json dispatch(Daemon &d, const Call &call) {
    const std::string name = call.req["cmd"];
    log(kDebug, "request: " + name);
    const Command *cmd = find_command(name);
    if (!cmd)
        return refusal("unknown command '" + name + "' (" + command_names() + ")");
    if (cmd->idle_only && d.busy())
        return refusal(d.busy_error());
    if (cmd->fields) {
        const std::string bad = unknown_field(call.req, *cmd->fields, name);
        if (!bad.empty())
            return refusal(name + ": " + bad);
    }
    return cmd->run(d, call);
}

} // namespace fringe::daemon
