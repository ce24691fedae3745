// Phase-shifting algorithms. Every formula below is derived for I_n = A + B cos(phi + delta_n);
// the tests check each against synthetic samples of known phase.
#include "decode/phase.hpp"

#include "core/error.hpp"

#include <cmath>

namespace fringe::decode {

namespace {
constexpr double kPi = 3.14159265358979323846;
} // namespace

double wrap_2pi(double phi) {
    double w = std::fmod(phi, 2 * kPi);
    if (w < 0)
        w += 2 * kPi;
    if (w >= 2 * kPi)
        w = 0;
    return w;
}

bool algorithm_is_linear(PhaseAlgorithm a) {
    return a != PhaseAlgorithm::Carre;
}

LinearEstimator linear_estimator(PhaseAlgorithm a, int steps) {
    check_algorithm_steps(a, steps, "phase algorithm");
    if (!algorithm_is_linear(a))
        throw Error(std::string("phase algorithm ") + algorithm_name(a) + " is not linear");
    const double r3 = std::sqrt(3.0);
    std::vector<double> s, c; // B sin(phi) and B cos(phi) weights
    switch (a) {
        case PhaseAlgorithm::ThreeStep90: // I0 = A + B cos, I1 = A - B sin, I2 = A - B cos
            s = {0.5, -1.0, 0.5};
            c = {0.5, 0.0, -0.5};
            break;
        case PhaseAlgorithm::FourStep:
            s = {0, -0.5, 0, 0.5};
            c = {0.5, 0, -0.5, 0};
            break;
        case PhaseAlgorithm::Hariharan5: // 2(I1 - I3) = 4 B sin, 2 I2 - I0 - I4 = 4 B cos
            s = {0, 0.5, 0, -0.5, 0};
            c = {-0.25, 0, 0.5, 0, -0.25};
            break;
        case PhaseAlgorithm::SevenStep: // sqrt3 (I1 + I2 - I4 - I5) = 6 B sin
            s = {0, r3 / 6, r3 / 6, 0, -r3 / 6, -r3 / 6, 0};
            c = {-1.0 / 6, -1.0 / 6, 1.0 / 6, 2.0 / 6, 1.0 / 6, -1.0 / 6, -1.0 / 6};
            break;
        case PhaseAlgorithm::EightStep: { // weights / (32 sqrt 2)
            const double k = 32 * std::sqrt(2.0);
            s = {-1, -5, 11, 15, -15, -11, 5, 1};
            c = {1, -5, -11, 15, 15, -11, -5, 1};
            for (auto &v : s)
                v /= k;
            for (auto &v : c)
                v /= k;
            break;
        }
        case PhaseAlgorithm::TwelveStep: { // weights / (36 sqrt 3)
            const double k = 36 * r3;
            s = {0, -3, -3, 3, 9, 6, -6, -9, -3, 3, 3, 0};
            c = {2, 1, -7, -11, -1, 16, 16, -1, -11, -7, 1, 2};
            for (auto &v : s)
                v *= r3 / k;
            for (auto &v : c)
                v /= k;
            break;
        }
        case PhaseAlgorithm::ThreeStep120:
        case PhaseAlgorithm::NStep:
        default: {
            const auto d = algorithm_shifts(a, steps);
            for (int n = 0; n < steps; ++n) {
                s.push_back(-2.0 / steps * std::sin(d[static_cast<size_t>(n)]));
                c.push_back(2.0 / steps * std::cos(d[static_cast<size_t>(n)]));
            }
            break;
        }
    }
    // sin and cos of multiples of pi/2 in double leave ~1e-16 where the weight is zero: make
    // those exact zeros (the decoders then skip them).
    for (auto *w : {&s, &c})
        for (auto &v : *w)
            if (std::fabs(v) < 1e-12)
                v = 0.0;
    // Background: A = mean(I_n - B cos(phi + delta_n)), linear in the samples.
    const auto d = algorithm_shifts(a, steps);
    double mc = 0, ms = 0;
    for (double v : d) {
        mc += std::cos(v) / steps;
        ms += std::sin(v) / steps;
    }
    LinearEstimator e;
    for (int n = 0; n < steps; ++n) {
        const size_t i = static_cast<size_t>(n);
        e.s.push_back(static_cast<float>(s[i]));
        e.c.push_back(static_cast<float>(c[i]));
        e.a.push_back(static_cast<float>(1.0 / steps - mc * c[i] + ms * s[i]));
    }
    return e;
}

// Carre's step: cos^2(a) of the half step a from the sine differences,
//   (I0 - I3) / (I1 - I2) = sin(3a) / sin(a) = 4 cos^2(a) - 1,
// as the least-squares solution of 4 c d12 = d12 + d03 with a pull `w` (DN^2) towards the
// nominal c0 = cos^2(pi/4) = 1/2, which decides where d12 (prop. to sin(phi)) vanishes and the
// samples do not determine the step; clamped to steps 2a in [0.45, 2.69] rad. See README.md,
// "Carre".
double carre_cos2(double d12, double d03, double w) {
    const double c = (d12 * (d12 + d03) + 2 * w) / (4 * d12 * d12 + 4 * w);
    return std::fmin(std::fmax(c, 0.05), 0.95);
}

static PhaseSample carre(const double *I, double w) {
    // Shifts -3a, -a, a, 3a (a unknown, 0 < a < pi/2):
    //   I0 - I3 = 2B sin(phi) sin(3a), I1 - I2 = 2B sin(phi) sin(a),
    //   (I1 + I2) - (I0 + I3) = 8 B cos(phi) sin^2(a) cos(a)
    //   [3(I1 - I2) - (I0 - I3)] [(I1 - I2) + (I0 - I3)] = 64 B^2 sin^2(phi) sin^4(a) cos^2(a)
    // so tan(phi) = sqrt(|product|) / ((I1 + I2) - (I0 + I3)), sin(phi) of the sign of I1 - I2.
    const double d03 = I[0] - I[3], d12 = I[1] - I[2];
    const double den = (I[1] + I[2]) - (I[0] + I[3]);
    const double prod = (3 * d12 - d03) * (d12 + d03);
    double num = std::sqrt(std::fabs(prod));
    if (d12 < 0)
        num = -num;
    PhaseSample out;
    out.phase = wrap_2pi(std::atan2(num, den));
    // Modulation and background at the pixel's own step: c = cos^2(a).
    const double c = carre_cos2(d12, d03, w);
    const double ca = std::sqrt(c), sa2 = 1 - c;
    const double bs = d12 / (2 * std::sqrt(sa2)), bc = den / (8 * sa2 * ca);
    out.modulation = std::hypot(bs, bc);
    // mean of cos(phi + delta) over the four shifts: cos(phi) (cos 3a + cos a) / 2, and
    // cos 3a + cos a = 2 cos(a) (2 cos^2(a) - 1).
    out.background = (I[0] + I[1] + I[2] + I[3]) / 4 - bc * ca * (2 * c - 1);
    return out;
}

PhaseSample estimate_phase(PhaseAlgorithm a, const double *samples, int steps, double full) {
    if (a == PhaseAlgorithm::Carre) {
        check_algorithm_steps(a, steps, "phase algorithm");
        const double dn = 4 * full / 255; // four 8-bit steps, in the samples' units
        return carre(samples, dn * dn);
    }
    const LinearEstimator e = linear_estimator(a, steps);
    double s = 0, c = 0, bg = 0;
    for (int n = 0; n < steps; ++n) {
        const size_t i = static_cast<size_t>(n);
        s += e.s[i] * samples[n];
        c += e.c[i] * samples[n];
        bg += e.a[i] * samples[n];
    }
    PhaseSample out;
    out.phase = wrap_2pi(std::atan2(s, c));
    out.modulation = std::hypot(s, c);
    out.background = bg;
    return out;
}

} // namespace fringe::decode
