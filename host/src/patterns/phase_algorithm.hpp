// The phase-shifting algorithms a pattern set can name: their names, frame counts and nominal
// shifts. Sample n of a level is I_n = A + B cos(phi + delta_n), delta_n = algorithm_shifts(); the
// estimators of phi, B and A are decode/phase.hpp's.
#pragma once

#include <string>
#include <vector>

namespace fringe::patterns {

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

} // namespace fringe::patterns
