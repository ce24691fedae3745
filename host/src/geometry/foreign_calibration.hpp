// Calibrations written by other tools, converted to ours (geometry/calibration.hpp: OpenCV
// FileStorage nodes of DESIGN.md, millimetres, X_projector = R * X_camera + T).
#pragma once

#include "geometry/calibration.hpp"

#include <string>

namespace fringe::geometry {

// SLMaster's monocular calibration (caliInfo.yml, OpenCV FileStorage): M1 (camera matrix), D1
// (camera distortion k1 k2 p1 p2 k3), S (camera width, height), M4 (projector matrix), D4
// (projector distortion), Rlp and Tlp (camera to projector: X_projector = Rlp X_camera + Tlp).
// The file does not hold the projector size, so it is given; lengths are taken as millimetres
// (the unit of the board squares the rig was calibrated with). Throws fringe::Error naming the
// file and the node that is missing or wrong; the result passes validate_calibration.
Calibration read_slmaster_calibration(const std::string &path, int projector_width,
                                      int projector_height);

} // namespace fringe::geometry
