// Command-line entry points of calibration: `fringe calibrate` and the calibration methods of
// `fringe patterns` (argv[0] is the subcommand name; errors are thrown as fringe::Error).
#pragma once

namespace fringe::calib {

// `fringe patterns --method calib --projector WxH --out PAT [--period P] [--steps N]`
// `fringe patterns --method response --projector WxH --out PAT [--levels N]`
int patterns_main(int argc, char **argv);

// `fringe calibrate --board SPEC --patterns PAT --views DIR --out calib.yml [options]`
// `fringe calibrate --response --patterns PAT --frames DIR --out response.txt [--calib FILE]`
int calibrate_main(int argc, char **argv);

} // namespace fringe::calib
