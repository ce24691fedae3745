// Subcommand registry of the `fringe` CLI. Each subcommand lives in its own cmd_<name>.cpp and
// registers itself with a static Registration, so adding one never touches main.cpp.
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace fringe::cli {

// A subcommand receives its arguments after the subcommand name (argv[0] is the name itself)
// and returns the process exit status. Errors are printed as one line on stderr.
using CommandFn = std::function<int(int argc, char **argv)>;

struct Command {
    std::string name;
    std::string summary; // one line for `fringe --help`
    CommandFn run;
};

std::vector<Command> &registry();

struct Registration {
    Registration(std::string name, std::string summary, CommandFn fn) {
        registry().push_back({std::move(name), std::move(summary), std::move(fn)});
    }
};

} // namespace fringe::cli
