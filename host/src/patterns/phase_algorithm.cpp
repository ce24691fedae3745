// Names, frame counts and nominal shifts of the phase-shifting algorithms.
#include "patterns/phase_algorithm.hpp"

#include "core/error.hpp"

#include <cmath>

namespace fringe::patterns {

namespace {
constexpr double kPi = 3.14159265358979323846;

struct Named {
    PhaseAlgorithm id;
    const char *name;
    int frames;
};
const Named kAlgorithms[] = {
    {PhaseAlgorithm::ThreeStep90, "3step-90", 3},  {PhaseAlgorithm::ThreeStep120, "3step-120", 3},
    {PhaseAlgorithm::FourStep, "4step", 4},        {PhaseAlgorithm::Carre, "carre", 4},
    {PhaseAlgorithm::Hariharan5, "hariharan5", 5}, {PhaseAlgorithm::SevenStep, "7step", 7},
    {PhaseAlgorithm::EightStep, "8step", 8},       {PhaseAlgorithm::TwelveStep, "12step", 12},
    {PhaseAlgorithm::NStep, "nstep", 0},
};
} // namespace

PhaseAlgorithm parse_algorithm(const std::string &name, const std::string &where) {
    for (const auto &a : kAlgorithms)
        if (name == a.name)
            return a.id;
    throw Error(where + ": unknown phase algorithm '" + name +
                "' (known: 3step-90, 3step-120, 4step, carre, hariharan5, 7step, 8step, 12step, "
                "nstep)");
}

const char *algorithm_name(PhaseAlgorithm a) {
    for (const auto &n : kAlgorithms)
        if (n.id == a)
            return n.name;
    return "?";
}

int algorithm_frames(PhaseAlgorithm a) {
    for (const auto &n : kAlgorithms)
        if (n.id == a)
            return n.frames;
    return 0;
}

void check_algorithm_steps(PhaseAlgorithm a, int steps, const std::string &where) {
    const int need = algorithm_frames(a);
    if (need == 0) {
        if (steps < 3 || steps > 64)
            throw Error(where + ": nstep needs 3 to 64 steps, got " + std::to_string(steps));
    } else if (steps != need) {
        throw Error(where + ": algorithm " + algorithm_name(a) + " needs " + std::to_string(need) +
                    " steps, got " + std::to_string(steps));
    }
}

std::vector<double> algorithm_shifts(PhaseAlgorithm a, int steps) {
    std::vector<double> d(static_cast<size_t>(steps));
    for (int k = 0; k < steps; ++k) {
        double v = 0;
        switch (a) {
            case PhaseAlgorithm::ThreeStep90:
            case PhaseAlgorithm::FourStep:
                v = k * kPi / 2;
                break;
            case PhaseAlgorithm::ThreeStep120:
            case PhaseAlgorithm::NStep:
                v = 2 * kPi * k / steps;
                break;
            case PhaseAlgorithm::Carre:
                v = (k - 1.5) * kPi / 2;
                break; // -3a, -a, a, 3a; a = pi/4
            case PhaseAlgorithm::Hariharan5:
                v = (k - 2) * kPi / 2;
                break;
            case PhaseAlgorithm::SevenStep:
                v = (k - 3) * kPi / 3;
                break;
            case PhaseAlgorithm::EightStep:
                v = (k - 3.5) * kPi / 2;
                break;
            case PhaseAlgorithm::TwelveStep:
                v = (k - 5.5) * kPi / 3;
                break;
        }
        d[static_cast<size_t>(k)] = v;
    }
    return d;
}

} // namespace fringe::patterns
