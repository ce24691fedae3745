/* What the C++ reference decoders and the OpenCL kernels share, written once in C99 that both
 * compile: the reason codes, the ids of the phase algorithms and which of them the kernels
 * evaluate (and how), the level table and parameter block the host passes to the kernels, and
 * the per-pixel decisions that are the same arithmetic on both sides (signal checks, the
 * hierarchical unwrapping step, the Gray code rules, the gray-psp order).
 *
 * The C++ includes this header (decode/decoder.hpp, decode/ocl_decode.cpp); decode.cl names it
 * with #include and tools/embed-cl.sh inlines it into the embedded source, so the program the
 * runtime builds is self-contained. Struct layouts: 4-byte fields only (int, float), no vector
 * types, so that both compilers lay them out alike; the sizes are checked below on both sides.
 */
#ifndef FRINGE_DECODE_SHARED_H
#define FRINGE_DECODE_SHARED_H

#ifdef __OPENCL_VERSION__
#define DC_INLINE inline
#define DC_FABS(x) fabs(x)
#define DC_RINT(x) rint(x)
#else
#include <math.h>
#define DC_INLINE static inline
#define DC_FABS(x) fabsf(x)
#define DC_RINT(x) nearbyintf(x)
#endif

/* Compile-time check usable in C99, C++ and OpenCL C: a negative array size fails the build. */
#define DC_CHECK(name, cond) typedef char dc_check_##name[(cond) ? 1 : -1]

/* Why a pixel has no point (decode::Reason takes its values from here). */
enum {
    DC_R_VALID = 0,
    DC_R_SHADOW = 1,
    DC_R_LOWMOD = 2,
    DC_R_SATURATED = 3,
    DC_R_UNWRAP = 4,
    DC_R_AMBIGUOUS = 5,
    DC_R_OUTSIDE = 6,
    DC_R_NO_ANCHOR = 7,
    DC_R_TRIANGULATION = 8,
    DC_R_DEPTH_OUTLIER = 9,
    DC_R_MIXED = 10,
    DC_R_RAYGAP = 11,
    DC_R_ISOLATED = 12,
    DC_R_COUNT = 13
};

/* Phase algorithm ids: the values of patterns::PhaseAlgorithm (checked there). */
enum {
    DC_ALG_3STEP_90 = 0,
    DC_ALG_3STEP_120 = 1,
    DC_ALG_4STEP = 2,
    DC_ALG_CARRE = 3,
    DC_ALG_HARIHARAN5 = 4,
    DC_ALG_7STEP = 5,
    DC_ALG_8STEP = 6,
    DC_ALG_12STEP = 7,
    DC_ALG_NSTEP = 8,
    DC_ALG_COUNT = 9
};

/* How a level of algorithm `alg` is evaluated: a linear estimator (the coefficient table), the
 * Carre formula, or not at all (an id no kernel knows: the host refuses it before a launch). */
enum { DC_EVAL_UNSUPPORTED = 0, DC_EVAL_LINEAR = 1, DC_EVAL_CARRE = 2 };
DC_INLINE int dc_level_eval(int alg) {
    if (alg == DC_ALG_CARRE)
        return DC_EVAL_CARRE;
    return alg >= 0 && alg < DC_ALG_COUNT ? DC_EVAL_LINEAR : DC_EVAL_UNSUPPORTED;
}

/* One phase level as the kernels read it. Its coefficients (linear levels) are 3 floats per
 * step, s, c and a, from coef[3 coef_offset]. */
typedef struct {
    int first_frame; /* frame of the level's first step */
    int steps;
    int algorithm;   /* DC_ALG_* */
    int coef_offset; /* in steps */
    float period;    /* projector pixels */
} dc_level;
#define DC_LEVEL_SIZE 20
DC_CHECK(level_size, sizeof(dc_level) == DC_LEVEL_SIZE);

/* The parameters of one decode call, as the kernels read them (each kernel uses its part). */
typedef struct {
    float full;     /* full scale (DN) */
    float extent;   /* projector pixels along the axis */
    float top_wrap; /* psp: coarse coordinates at or above this wrap down by a period */
    float tol;      /* unwrap tolerance, cycles */
    float shadow;   /* fractions of full scale */
    float minmod;
    float read2;     /* gray: read noise^2 (DN^2) */
    float shot;      /* gray: shot noise, DN^2 per DN */
    float z2;        /* gray: significance^2 */
    int white_frame; /* gray: -1 none */
    int black_frame;
    int gray_first; /* gray: first frame, bits, unit, inverse (0/1) */
    int gray_bits;
    int gray_unit;
    int gray_inverse;
    int use_level;       /* gray: the level gives the threshold */
    int max_undecidable; /* gray: undecidable bits allowed (dc_code_is_ambiguous) */
} dc_params;
#define DC_PARAMS_SIZE 68
DC_CHECK(params_size, sizeof(dc_params) == DC_PARAMS_SIZE);

/* Signal checks shared by the phase methods (finest level): saturation, shadow, low modulation. */
DC_INLINE int dc_signal_reason(int sat, float a, float b, float full, float shadow, float minmod) {
    if (sat)
        return DC_R_SATURATED;
    if (a + b < shadow * full)
        return DC_R_SHADOW;
    if (b < minmod * full)
        return DC_R_LOWMOD;
    return DC_R_VALID;
}

/* One step of hierarchical unwrapping: the coordinate x of the coarser levels and this level's
 * phase fraction `frac` (of its period `per`) give the new coordinate; *inconsistent is set when
 * the orders disagree by more than `tol` or the modulation `mod` fell below `ratio` x `prev_mod`.
 */
DC_INLINE float dc_unwrap_step(float x, float per, float frac, float tol, float mod, float ratio,
                               float prev_mod, int *inconsistent) {
    const float t = x / per - frac;
    const float k = DC_RINT(t);
    if (DC_FABS(t - k) > tol || mod < ratio * prev_mod)
        *inconsistent = 1;
    return (k + frac) * per;
}

/* Gray word (most significant bit first) to code index. */
DC_INLINE int dc_gray_to_index(int g) {
    int m = g;
    for (int s = 1; s < 32; s <<= 1)
        m ^= m >> s;
    return m;
}

/* Whether the undecidable bits `und` leave Gray word g ambiguous (decode::code_is_ambiguous). */
DC_INLINE int dc_code_is_ambiguous(int g, int und, int max_und) {
    if (!und)
        return 0;
    const int low = und & -und, high = und ^ low;
    if ((high & (high - 1)) || (high && max_und < 2))
        return 1; /* more undecidable bits than allowed */
    /* Every reading the undecidable bits allow must be one run of neighbouring codes: a pixel on
     * a stripe edge (one bit), or across two neighbouring edges or with the finest bit blurred
     * below the noise (two bits). Otherwise some reading is far from the others: ambiguous. */
    const int m = dc_gray_to_index(g), a = dc_gray_to_index(g ^ low);
    if (!high)
        return m - a != 1 && a - m != 1;
    const int b = dc_gray_to_index(g ^ high), c = dc_gray_to_index(g ^ und);
    const int lo1 = m < a ? m : a, lo2 = b < c ? b : c, hi1 = m > a ? m : a, hi2 = b > c ? b : c;
    const int lo = lo1 < lo2 ? lo1 : lo2, hi = hi1 > hi2 ? hi1 : hi2;
    return hi - lo != 3;
}

/* gray-psp: the fringe order of phase `ph` (radians, [0, 2 pi)) from the complementary code m
 * (orders k1 = m >> 1 and k2 = (m + 1) >> 1); *unwrap set where the finest code bit, which says
 * which half period the pixel is in, disagrees with the phase away from the half-period edges. */
DC_INLINE int dc_gray_psp_order(int m, float ph, int *unwrap) {
    const float q = 6.28318530717958647692f / 4.0f;
    const int k1 = m >> 1, k2 = (m + 1) >> 1;
    const int k = ph < q ? k2 : (ph > 3.0f * q ? k2 - 1 : k1);
    const int even = (m & 1) == 0;
    if ((ph > 0.5f * q && ph < 1.5f * q && !even) || (ph > 2.5f * q && ph < 3.5f * q && even))
        *unwrap = 1;
    return k;
}

#endif /* FRINGE_DECODE_SHARED_H */
