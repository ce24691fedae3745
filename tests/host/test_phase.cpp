// Phase-shifting algorithms against synthetic samples of known phase: every phase on a fine grid,
// modulation and background, Carre under unknown steps, Schwider-Hariharan under detuning, and
// the harmonic rejection of N-step least squares.
#include "core/error.hpp"
#include "decode/phase.hpp"

#include <cmath>
#include <cstdio>
#include <vector>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe::decode;

namespace {
constexpr double kPi = 3.14159265358979323846;

double phase_error(double a, double b) {
    double d = std::fmod(a - b, 2 * kPi);
    if (d > kPi)
        d -= 2 * kPi;
    if (d < -kPi)
        d += 2 * kPi;
    return std::fabs(d);
}

// Samples I_n = A + B f(phi + delta_n), f = cos plus optional harmonics h_k cos(k x).
std::vector<double> samples(const std::vector<double> &shifts, double A, double B, double phi,
                            const std::vector<double> &harm = {}) {
    std::vector<double> v;
    for (double d : shifts) {
        double f = std::cos(phi + d);
        for (size_t k = 0; k < harm.size(); ++k)
            f += harm[k] * std::cos(static_cast<double>(k + 2) * (phi + d));
        v.push_back(A + B * f);
    }
    return v;
}

struct Case {
    PhaseAlgorithm a;
    int steps;
};
const Case kCases[] = {{PhaseAlgorithm::ThreeStep90, 3}, {PhaseAlgorithm::ThreeStep120, 3},
                       {PhaseAlgorithm::FourStep, 4},    {PhaseAlgorithm::Carre, 4},
                       {PhaseAlgorithm::Hariharan5, 5},  {PhaseAlgorithm::SevenStep, 7},
                       {PhaseAlgorithm::EightStep, 8},   {PhaseAlgorithm::TwelveStep, 12},
                       {PhaseAlgorithm::NStep, 3},       {PhaseAlgorithm::NStep, 5},
                       {PhaseAlgorithm::NStep, 6},       {PhaseAlgorithm::NStep, 9}};

void every_algorithm_recovers_every_phase(void **) {
    for (const auto &c : kCases) {
        const auto shifts = algorithm_shifts(c.a, c.steps);
        double worst = 0, worst_b = 0, worst_a = 0;
        for (int i = 0; i < 3600; ++i) {
            const double phi = 2 * kPi * i / 3600.0;
            const double A = 100 + 7 * std::sin(i * 0.37), B = 60 + 5 * std::cos(i * 0.11);
            const auto v = samples(shifts, A, B, phi);
            const PhaseSample s = estimate_phase(c.a, v.data(), c.steps);
            worst = std::fmax(worst, phase_error(s.phase, phi));
            worst_b = std::fmax(worst_b, std::fabs(s.modulation - B));
            worst_a = std::fmax(worst_a, std::fabs(s.background - A));
            if (!(s.phase >= 0 && s.phase < 2 * kPi))
                fail_msg("%s: phase %g outside [0, 2pi)", algorithm_name(c.a), s.phase);
        }
        if (worst > 1e-5 || worst_b > 1e-4 || worst_a > 1e-4)
            fail_msg("%s (%d steps): phase error %g, B error %g, A error %g", algorithm_name(c.a),
                     c.steps, worst, worst_b, worst_a);
    }
}

// Carre's modulation B and background A follow the pixel's own step: at steps 2a of 1.0, pi/2 and
// 2.0 rad, B within 1% and A within 1 DN wherever |sin(phi)| > 0.5, and B within 5% on average
// over the phase (where sin(phi) vanishes the samples do not determine the step and the nominal
// one decides; at the nominal step B was 38% low at 1.0 rad). 8-bit scale: A 120, B 100.
void carre_modulation_follows_the_step(void **) {
    for (double step : {1.0, kPi / 2, 2.0}) {
        const double a = step / 2;
        const std::vector<double> shifts = {-3 * a, -a, a, 3 * a};
        double worst_b = 0, worst_a = 0, mean_b = 0;
        for (int i = 0; i < 720; ++i) {
            const double phi = 2 * kPi * (i + 0.5) / 720.0;
            const auto v = samples(shifts, 120, 100, phi);
            const PhaseSample s = estimate_phase(PhaseAlgorithm::Carre, v.data(), 4);
            mean_b += (s.modulation / 100 - 1) / 720;
            if (std::fabs(std::sin(phi)) <= 0.5)
                continue;
            worst_b = std::fmax(worst_b, std::fabs(s.modulation / 100 - 1));
            worst_a = std::fmax(worst_a, std::fabs(s.background - 120));
        }
        std::printf("carre, step %.2f rad: B within %.2e, A within %.2e DN (|sin phi| > 0.5); "
                    "mean B error %.2e\n",
                    step, worst_b, worst_a, mean_b);
        if (worst_b > 0.01 || worst_a > 1 || std::fabs(mean_b) > 0.05)
            fail_msg("carre, step %g rad: B error %g, A error %g DN, mean B error %g", step,
                     worst_b, worst_a, mean_b);
    }
}

void carre_is_exact_for_any_step(void **) {
    // Carre's shifts are -3a, -a, a, 3a for an unknown a: the phase is exact for every a.
    for (double a : {0.25, 0.5, kPi / 4, 1.0, 1.3}) {
        const std::vector<double> shifts = {-3 * a, -a, a, 3 * a};
        double worst = 0;
        for (int i = 0; i < 720; ++i) {
            const double phi = 2 * kPi * (i + 0.5) / 720.0;
            const auto v = samples(shifts, 120, 50, phi);
            worst = std::fmax(
                worst, phase_error(estimate_phase(PhaseAlgorithm::Carre, v.data(), 4).phase, phi));
        }
        if (worst > 1e-6)
            fail_msg("carre with a = %g: phase error %g", a, worst);
    }
    // The 4-step algorithm is not: the same miscalibrated step costs it a visible error.
    const double a = 0.9; // step 1.8 rad instead of pi/2
    double worst4 = 0;
    for (int i = 0; i < 720; ++i) {
        const double phi = 2 * kPi * i / 720.0;
        const std::vector<double> shifts = {0, 2 * a, 4 * a, 6 * a};
        const auto v = samples(shifts, 120, 50, phi);
        worst4 = std::fmax(
            worst4, phase_error(estimate_phase(PhaseAlgorithm::FourStep, v.data(), 4).phase, phi));
    }
    assert_true(worst4 > 0.05);
}

void hariharan_tolerates_detuning(void **) {
    // A step of pi/2 (1 + e): the 4-step error grows like e, Schwider-Hariharan's like e^2.
    const double e = 0.05;
    double w4 = 0, w5 = 0;
    for (int i = 0; i < 720; ++i) {
        const double phi = 2 * kPi * i / 720.0;
        std::vector<double> s4, s5;
        for (int k = 0; k < 4; ++k)
            s4.push_back(k * kPi / 2 * (1 + e));
        for (int k = 0; k < 5; ++k)
            s5.push_back((k - 2) * kPi / 2 * (1 + e));
        const auto v4 = samples(s4, 100, 50, phi), v5 = samples(s5, 100, 50, phi);
        w4 = std::fmax(
            w4, phase_error(estimate_phase(PhaseAlgorithm::FourStep, v4.data(), 4).phase, phi));
        w5 = std::fmax(
            w5, phase_error(estimate_phase(PhaseAlgorithm::Hariharan5, v5.data(), 5).phase, phi));
    }
    // First order: 4-step peak error ~ e pi / 4 ~ 0.039; 5-step ~ (e pi / 2)^2 / 4 ~ 0.0015.
    if (!(w4 > 0.02 && w5 < 0.004 && w5 < w4 / 8))
        fail_msg("detuning 5%%: 4-step error %g, 5-step error %g", w4, w5);
}

void nstep_rejects_harmonics_below_n_minus_1(void **) {
    // Harmonic k aliases onto the fundamental when k = +-1 mod N: N-step least squares is immune
    // to harmonics 2 .. N-2, and the 3-step is not immune to the second.
    const std::vector<double> harm = {0.2, 0.1, 0.05}; // 2nd, 3rd, 4th
    for (int n : {3, 4, 5, 6}) {
        const auto shifts = algorithm_shifts(PhaseAlgorithm::NStep, n);
        double worst = 0;
        for (int i = 0; i < 720; ++i) {
            const double phi = 2 * kPi * i / 720.0;
            const auto v = samples(shifts, 100, 50, phi, harm);
            worst = std::fmax(
                worst, phase_error(estimate_phase(PhaseAlgorithm::NStep, v.data(), n).phase, phi));
        }
        // With harmonics up to the 4th, N = 6 is exact; smaller N show an error.
        if (n == 6 && worst > 1e-6)
            fail_msg("6-step with harmonics 2..4: error %g", worst);
        if (n < 6 && worst < 0.01)
            fail_msg("%d-step with harmonics 2..4 should show an error, got %g", n, worst);
    }
}

void bad_names_and_steps_are_rejected(void **) {
    bool threw = false;
    try {
        parse_algorithm("5step", "manifest levels[0]");
    } catch (const fringe::Error &e) {
        threw = std::string(e.what()).find("manifest levels[0]") != std::string::npos;
    }
    assert_true(threw);
    threw = false;
    try {
        check_algorithm_steps(PhaseAlgorithm::EightStep, 7, "levels[1]");
    } catch (const fringe::Error &e) {
        threw = std::string(e.what()).find("needs 8") != std::string::npos;
    }
    assert_true(threw);
    threw = false;
    try {
        check_algorithm_steps(PhaseAlgorithm::NStep, 2, "levels[1]");
    } catch (const fringe::Error &) {
        threw = true;
    }
    assert_true(threw);
    assert_int_equal(parse_algorithm("hariharan5", "x") == PhaseAlgorithm::Hariharan5, 1);
}

void noise_follows_the_least_squares_bound(void **) {
    // Phase noise of N-step least squares: sigma_phi = sigma / B * sqrt(2 / N).
    const int n = 8;
    const auto shifts = algorithm_shifts(PhaseAlgorithm::NStep, n);
    const double sigma = 1.0, B = 50;
    unsigned state = 12345;
    auto gauss = [&]() {
        double s = 0;
        for (int i = 0; i < 12; ++i) {
            state = state * 1664525u + 1013904223u;
            s += (state >> 8) / 16777216.0;
        }
        return s - 6;
    };
    double sq = 0;
    const int trials = 20000;
    for (int t = 0; t < trials; ++t) {
        const double phi = 2 * kPi * t / trials;
        auto v = samples(shifts, 100, B, phi);
        for (auto &x : v)
            x += sigma * gauss();
        const double d = phase_error(estimate_phase(PhaseAlgorithm::NStep, v.data(), n).phase, phi);
        sq += d * d;
    }
    const double rms = std::sqrt(sq / trials), expect = sigma / B * std::sqrt(2.0 / n);
    if (std::fabs(rms / expect - 1) > 0.05)
        fail_msg("8-step phase noise %g, expected %g", rms, expect);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(every_algorithm_recovers_every_phase),
        cmocka_unit_test(carre_is_exact_for_any_step),
        cmocka_unit_test(carre_modulation_follows_the_step),
        cmocka_unit_test(hariharan_tolerates_detuning),
        cmocka_unit_test(nstep_rejects_harmonics_below_n_minus_1),
        cmocka_unit_test(bad_names_and_steps_are_rejected),
        cmocka_unit_test(noise_follows_the_least_squares_bound),
    };
    return cmocka_run_group_tests_name("phase", tests, nullptr, nullptr);
}
