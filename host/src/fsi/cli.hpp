// Command-line entry points of the FSI methods, wired into `fringe patterns` and `fringe decode`
// (argv as the subcommand receives it: argv[0] is "patterns" or "decode", then the options).
// Both print one line on stderr and return non-zero on bad input.
#pragma once

#include <string>

namespace fringe::fsi {

// `fringe patterns --method fsi|fsi-local --projector WxH --out DIR [options]` (see README.md).
int patterns_main(int argc, char **argv);
// `fringe decode --patterns DIR --frames DIR --calib FILE --out DIR [options]` for a manifest
// whose method is fsi or fsi-local.
int decode_main(int argc, char **argv);
// Whether DIR/manifest.json is an FSI manifest (how `fringe decode` picks this front end).
bool handles_patterns_dir(const std::string &dir);

} // namespace fringe::fsi
