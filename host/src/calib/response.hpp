// Projector intensity response: emitted light for every 8-bit input, measured from a ramp of flat
// frames (capture_set.hpp, method "response") seen by a linear camera. The table is what
// patterns::load_response() reads and what patterns' Compensation "response" pre-distorts with.
#pragma once

#include "calib/capture_set.hpp"
#include "io/frames.hpp"

#include <string>
#include <vector>

namespace fringe::calib {

struct ResponseParams {
    double min_span = 0.1; // white - black of a pixel, fraction of full scale, to be used
    int min_pixels = 100;  // pixels that must qualify
};

struct ResponseResult {
    std::vector<double> table;    // 256 entries, emitted light relative to input 255 (0..1)
    std::vector<double> measured; // relative light at each level of the set
    int pixels = 0;               // pixels used
    double gamma_fit = 0;         // best power law exponent over the measured levels
};

// `frames` are the captures of `set` in order. Camera pixels that see the projector with enough
// contrast and never saturate are pooled per level ((sum I_k - sum I_0) / (sum I_255 - sum I_0));
// the 256 entries are a monotone cubic (Fritsch-Carlson) through the measured levels. Throws
// fringe::Error (prefixed by `where`) when the frames do not show the ramp.
ResponseResult measure_response(const ResponseSet &set, const io::FrameStack &frames,
                                const std::string &where, const ResponseParams &p = {});

// The table as load_response() reads it: 256 numbers, one per line.
void write_response(const std::vector<double> &table, const std::string &path);
// Adds (or replaces) the node `projector_response` (1x256) of a calibration file, keeping the
// contract nodes (the file is validated by geometry::load_calibration first).
void add_response_to_calibration(const std::vector<double> &table, const std::string &calib_path);
// Reads `projector_response` back; empty when the file has none. Throws for a malformed node.
std::vector<double> load_calibration_response(const std::string &calib_path);

// Monotone piecewise-cubic interpolation (Fritsch-Carlson) of increasing xs at the integers
// 0..n-1; exposed for tests.
std::vector<double> monotone_interpolate(const std::vector<double> &xs,
                                         const std::vector<double> &ys, int n);

} // namespace fringe::calib
