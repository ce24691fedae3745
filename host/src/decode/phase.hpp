// Phase-shifting algorithms: the wrapped phase, modulation B and background A of one pixel from
// its N phase-shifted samples.
//
// Convention (used by the patterns and every algorithm here): sample n is
//     I_n = A + B cos(phi + delta_n)
// with the algorithm's shifts delta_n (algorithm_shifts). A pattern column x of period P has
// phi = 2 pi x / P, so the decoded phase is the projector coordinate in radians of the period.
// Derivations and the corrected formula table: host/src/decode/README.md.
#pragma once

#include <string>
#include <vector>

namespace fringe::decode {

enum class PhaseAlgorithm {
    ThreeStep90,  // 3 frames, pi/2 apart
    ThreeStep120, // 3 frames, 2 pi / 3 apart
    FourStep,     // 4 frames, pi/2 apart
    Carre,        // 4 frames, equal but unknown step (nominal pi/2)
    Hariharan5,   // Schwider-Hariharan 5 frames, pi/2 apart
    SevenStep,    // 7 frames, pi/3 apart
    EightStep,    // 8 frames, pi/2 apart
    TwelveStep,   // 12 frames, pi/3 apart
    NStep         // N >= 3 frames, 2 pi / N apart: least squares (synchronous detection)
};

// Parses "3step-90", "3step-120", "4step", "carre", "hariharan5", "7step", "8step", "12step",
// "nstep". Throws fringe::Error naming `where` for an unknown name.
PhaseAlgorithm parse_algorithm(const std::string &name, const std::string &where);
const char *algorithm_name(PhaseAlgorithm a);
// Frames the algorithm needs (0: any N >= 3, the NStep case).
int algorithm_frames(PhaseAlgorithm a);
// Throws fringe::Error (prefixed with `where`) when `steps` does not suit the algorithm.
void check_algorithm_steps(PhaseAlgorithm a, int steps, const std::string &where);
// The nominal shifts delta_n of the algorithm for `steps` frames.
std::vector<double> algorithm_shifts(PhaseAlgorithm a, int steps);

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

// One pixel: `samples` holds `steps` values in projection order.
PhaseSample estimate_phase(PhaseAlgorithm a, const double *samples, int steps);

// Wraps an angle into [0, 2 pi).
double wrap_2pi(double phi);

} // namespace fringe::decode
