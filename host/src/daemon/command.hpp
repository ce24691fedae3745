// The command table of the control socket. Each command lives in its own file under
// host/app/fringed/ (cmd_<name>.cpp, or one per small family) and registers itself with a static
// Registration, so adding one never touches the server: see "How to add a command" in README.md.
#pragma once

#include <nlohmann/json.hpp>

#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace fringe::daemon {

class Daemon;

// One request: its JSON object (with "cmd") and the client that sent it.
struct Call {
    const nlohmann::json &req;
    int client;
};

// Returns the reply line for the requester (daemon/reply.hpp): a final reply, or for a job the
// "accepted" line of Daemon::start_job. May throw: the transport answers "internal error".
using CommandFn = std::function<nlohmann::json(Daemon &, const Call &)>;

struct Command {
    std::string name;
    // Refused with "busy: ..." while a job runs, before anything else is checked.
    bool idle_only = false;
    // The fields the command takes besides "cmd": any other one is refused with
    // "<name>: unknown field 'x' (<name> takes a, b)". No value: the handler checks its fields.
    std::optional<std::set<std::string>> fields;
    CommandFn run;
};

// Every registered command, in registration order.
std::vector<Command> &commands();
const Command *find_command(const std::string &name);
// "ping, status, ...": the names, in the order of the table, for error messages.
std::string command_names();

struct Registration {
    explicit Registration(Command c) { commands().push_back(std::move(c)); }
};

// Runs one request through the table: unknown command, idle_only, fields, then the handler.
nlohmann::json dispatch(Daemon &d, const Call &call);

} // namespace fringe::daemon
