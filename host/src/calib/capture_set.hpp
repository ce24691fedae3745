// The capture sets of calibration: `fringe patterns --method calib` (one board pose: Gray code +
// phase shifting along both projector axes, with the white and black frames of gray-psp) and
// `fringe patterns --method response` (a ramp of flat frames for the projector response).
#pragma once

#include "patterns/pattern_set.hpp"

#include <string>
#include <vector>

namespace fringe::calib {

// ---- calib: the set of one board pose
// ------------------------------------------------------------

struct CalibSetOptions {
    int period = 16; // finest fringe period (projector pixels, even)
    int steps = 4;
};

// A gray-psp set with axes "xy" (its white frame is the board image of the camera calibration).
patterns::PatternSet make_calib_set(int width, int height, const CalibSetOptions &opt = {});
// The manifest: the gray-psp manifest with "method": "calib" and "decode_method": "gray-psp"
// (every gray-psp field stays, so the decoder needs nothing else).
std::string calib_manifest_json(const patterns::PatternSet &set);
// Parses and checks a calib manifest (method "calib", axes "xy", white frame present); `where`
// names the file in errors. Returns the set as a gray-psp PatternSet the decoder reads.
patterns::PatternSet parse_calib_manifest(const std::string &text, const std::string &where);
patterns::PatternSet load_calib_set(const std::string &dir); // DIR/manifest.json
void write_calib_set(const patterns::PatternSet &set, const std::string &dir);

// ---- response: a ramp of flat frames
// -------------------------------------------------------------

struct ResponseSet {
    int width = 0, height = 0;
    std::vector<int> levels; // pattern value of each frame (increasing, first 0, last 255)
    std::vector<std::string> files;
};

// `count` evenly spaced levels from 0 to 255 (2..256).
ResponseSet make_response_set(int width, int height, int count = 33);
std::string response_manifest_json(const ResponseSet &set);
ResponseSet parse_response_manifest(const std::string &text, const std::string &where);
ResponseSet load_response_set(const std::string &dir);
void write_response_set(const ResponseSet &set, const std::string &dir);

// Reads DIR/manifest.json and tells which of the two it is ("calib", "response", or the method
// name found); throws fringe::Error when the file is missing or not JSON.
std::string manifest_method(const std::string &dir);

} // namespace fringe::calib
