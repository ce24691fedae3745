// Phase-shifting algorithms: the wrapped phase, modulation B and background A of one pixel from
// its N phase-shifted samples.
//
// Convention (used by the patterns and every algorithm here): sample n is
//     I_n = A + B cos(phi + delta_n)
// with the algorithm's shifts delta_n (algorithm_shifts). A pattern column x of period P has
// phi = 2 pi x / P, so the decoded phase is the projector coordinate in radians of the period.
// Derivations and the corrected formula table: host/src/decode/README.md.
#pragma once

#include "patterns/phase_algorithm.hpp"

#include <string>
#include <vector>

namespace fringe::decode {

// The algorithms themselves (names, frame counts, shifts) belong to the pattern set.
using patterns::algorithm_frames;
using patterns::algorithm_name;
using patterns::algorithm_shifts;
using patterns::check_algorithm_steps;
using patterns::parse_algorithm;
using patterns::PhaseAlgorithm;

// A linear estimator: B sin(phi) = sum s_n I_n, B cos(phi) = sum c_n I_n, A = sum a_n I_n.
// Every algorithm but Carre is linear.
struct LinearEstimator {
    std::vector<float> s, c, a;
};
bool algorithm_is_linear(PhaseAlgorithm a);
LinearEstimator linear_estimator(PhaseAlgorithm a, int steps);

struct PhaseSample {
    double phase = 0;      // wrapped, in [0, 2 pi)
    double modulation = 0; // B
    double background = 0; // A
};

// One pixel: `samples` holds `steps` values in projection order, `full` the full scale of the
// samples (255 for 8-bit frames; Carre's step estimate takes its noise scale from it).
PhaseSample estimate_phase(PhaseAlgorithm a, const double *samples, int steps, double full = 255.0);
// Carre: cos^2 of the pixel's half step a from d12 = I1 - I2 and d03 = I0 - I3, pulled towards
// the nominal 1/2 by w (DN^2) where d12 is small (README.md, "Carre").
double carre_cos2(double d12, double d03, double w);

// Wraps an angle into [0, 2 pi).
double wrap_2pi(double phi);

} // namespace fringe::decode
