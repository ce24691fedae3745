// `fringe`: the command-line front end. Dispatches to the registered subcommands.
#include "command.hpp"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <string>

namespace fringe::cli {
std::vector<Command> &registry() {
    static std::vector<Command> commands;
    return commands;
}
} // namespace fringe::cli

static void usage(FILE *out) {
    auto cmds = fringe::cli::registry();
    std::sort(cmds.begin(), cmds.end(),
              [](const auto &a, const auto &b) { return a.name < b.name; });
    std::fprintf(out,
                 "usage: fringe <command> [options]   (fringe <command> --help for details)\n\n"
                 "commands:\n");
    for (const auto &c : cmds)
        std::fprintf(out, "  %-12s %s\n", c.name.c_str(), c.summary.c_str());
}

int main(int argc, char **argv) {
    if (argc < 2) {
        usage(stderr);
        return 2;
    }
    if (!std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") ||
        !std::strcmp(argv[1], "help")) {
        usage(stdout);
        return 0;
    }
    for (const auto &c : fringe::cli::registry()) {
        if (c.name == argv[1]) {
            try {
                return c.run(argc - 1, argv + 1);
            } catch (const std::exception &e) {
                // One line on stderr, whatever the message (library texts may hold newlines).
                std::string msg = e.what();
                for (char &ch : msg)
                    if (ch == '\n' || ch == '\r')
                        ch = ' ';
                std::fprintf(stderr, "fringe %s: %s\n", argv[1], msg.c_str());
                return 1;
            }
        }
    }
    std::fprintf(stderr, "fringe: unknown command '%s' (try fringe --help)\n", argv[1]);
    return 2;
}
