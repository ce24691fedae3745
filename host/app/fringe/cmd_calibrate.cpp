// `fringe calibrate`: geometric calibration of the rig, or the projector response.
#include "command.hpp"

#include "calib/cli.hpp"

static fringe::cli::Registration reg("calibrate",
                                     "calibrate camera, projector and pose (or --response)",
                                     fringe::calib::calibrate_main);
