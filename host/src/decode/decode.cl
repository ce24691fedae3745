// Per-pixel decoding kernels. Each mirrors a C++ reference in host/src/decode/decode_ref.cpp
// (same float arithmetic and order); tests/host/test_ocl.cpp bounds their difference. What the
// two share (reason codes, algorithm ids, the level table and parameter block, the per-pixel
// decisions) is decode_shared.h, inlined here by tools/embed-cl.sh.
//
// Frames: one contiguous stack, frame f of pixel i at f * npix + i, 8-bit (is16 = 0) or 16-bit.
// Levels: dc_level per level (first frame, steps, algorithm id, coefficient offset, period);
// coefficients s[], c[], a[] of each step of a linear level, packed as 3 floats.

#include "decode/decode_shared.h"

#define TWO_PI 6.28318530717958647692f
#define R_VALID DC_R_VALID
#define R_SHADOW DC_R_SHADOW
#define R_LOWMOD DC_R_LOWMOD
#define R_SATURATED DC_R_SATURATED
#define R_UNWRAP DC_R_UNWRAP
#define R_AMBIGUOUS DC_R_AMBIGUOUS
#define R_OUTSIDE DC_R_OUTSIDE
#define R_MIXED DC_R_MIXED

// atan2 to about 1e-5 rad (a minimax polynomial of atan on [0, 1]): the phase needs no more
// (1e-5 rad of a 16 px period is 3e-5 px) and the library atan2 dominates the kernel on CPUs.
inline float fast_atan2(float y, float x) {
    const float ax = fabs(x), ay = fabs(y);
    const float mx = fmax(ax, ay), mn = fmin(ax, ay);
    const float a = mx > 0.0f ? mn / mx : 0.0f;
    const float s = a * a;
    float r = ((((-0.0117212f * s + 0.05265332f) * s - 0.11643287f) * s + 0.19354346f) * s -
               0.33262347f) *
                  s +
              0.99997726f;
    r *= a;
    r = ay > ax ? 1.57079637f - r : r;
    r = x < 0.0f ? 3.14159274f - r : r;
    return y < 0.0f ? -r : r;
}

inline float sample(__global const uchar *fr, int is16, size_t idx) {
    return is16 ? (float)((__global const ushort *)fr)[idx] : (float)fr[idx];
}

typedef struct {
    float phase, mod, bg;
    int sat;
} level_eval;

// The level's phase, modulation and background by its algorithm (dc_level_eval; the host refuses
// an unsupported id before the launch, which would leave NaN here).
inline level_eval eval_level(__global const uchar *fr, int is16, size_t npix, size_t i,
                             __global const dc_level *lv, __global const float *coef, float full) {
    level_eval e;
    e.sat = 0;
    const int how = dc_level_eval(lv->algorithm);
    if (how == DC_EVAL_LINEAR) {
        float s = 0.0f, c = 0.0f, a = 0.0f;
        for (int k = 0; k < lv->steps; ++k) {
            const float v = sample(fr, is16, (size_t)(lv->first_frame + k) * npix + i);
            e.sat |= v >= full;
            const int o = 3 * (lv->coef_offset + k);
            s += coef[o] * v;
            c += coef[o + 1] * v;
            a += coef[o + 2] * v;
        }
        float ph = fast_atan2(s, c);
        if (ph < 0.0f)
            ph += TWO_PI;
        if (ph >= TWO_PI)
            ph = 0.0f;
        e.phase = ph;
        e.mod = sqrt(s * s + c * c);
        e.bg = a;
    } else if (how == DC_EVAL_CARRE) {
        // Carre: shifts -3a, -a, a, 3a; modulation and background at the pixel's own step
        // (c = cos^2(a), decode::carre_cos2; the pull w is four 8-bit steps, squared).
        float I[4];
        for (int k = 0; k < 4; ++k) {
            I[k] = sample(fr, is16, (size_t)(lv->first_frame + k) * npix + i);
            e.sat |= I[k] >= full;
        }
        const float d03 = I[0] - I[3], d12 = I[1] - I[2];
        const float den = (I[1] + I[2]) - (I[0] + I[3]);
        float num = sqrt(fabs((3.0f * d12 - d03) * (d12 + d03)));
        if (d12 < 0.0f)
            num = -num;
        float ph = atan2(num, den);
        if (ph < 0.0f)
            ph += TWO_PI;
        if (ph >= TWO_PI)
            ph = 0.0f;
        const float dn = full * (4.0f / 255.0f), w = dn * dn;
        const float c =
            clamp((d12 * (d12 + d03) + 2.0f * w) / (4.0f * d12 * d12 + 4.0f * w), 0.05f, 0.95f);
        const float ca = sqrt(c), sa2 = 1.0f - c;
        const float bs = d12 / (2.0f * sqrt(sa2)), bc = den / (8.0f * sa2 * ca);
        e.phase = ph;
        e.mod = sqrt(bs * bs + bc * bc);
        e.bg = (I[0] + I[1] + I[2] + I[3]) * 0.25f - bc * ca * (2.0f * c - 1.0f);
    } else {
        e.phase = e.mod = e.bg = NAN;
    }
    return e;
}

inline uchar signal_reason(int sat, float a, float b, float full, float shadow, float minmod) {
    return (uchar)dc_signal_reason(sat, a, b, full, shadow, minmod);
}

// Temporal phase shifting with hierarchical unwrapping (levels coarse to fine).
// prm: full, extent, top_wrap, tol, shadow, minmod; ratio_min: per level, the smallest accepted
// B(l) / B(l - 1).
__kernel void psp_decode(__global const uchar *fr, int is16, int npix, int nlev,
                         __global const dc_level *levels, __global const float *coef,
                         __global const dc_params *prm, __global float *coord,
                         __global float *modulation, __global float *phase, __global float *mean,
                         __global uchar *reason, __global const float *ratio_min) {
    const int gi = get_global_id(0);
    if (gi >= npix)
        return;
    const size_t i = (size_t)gi;
    const float full = prm->full, extent = prm->extent, top_wrap = prm->top_wrap, tol = prm->tol;
    int sat = 0, inconsistent = 0;
    float x = 0.0f, prev_mod = 0.0f;
    level_eval e;
    for (int l = 0; l < nlev; ++l) {
        e = eval_level(fr, is16, (size_t)npix, i, levels + l, coef, full);
        sat |= e.sat;
        const float per = levels[l].period;
        const float frac = e.phase / TWO_PI;
        if (l == 0) {
            x = frac * per;
            if (x >= top_wrap)
                x -= per;
        } else {
            x = dc_unwrap_step(x, per, frac, tol, e.mod, ratio_min[l], prev_mod, &inconsistent);
        }
        prev_mod = e.mod;
    }
    uchar r = signal_reason(sat, e.bg, e.mod, full, prm->shadow, prm->minmod);
    if (r == R_VALID && inconsistent)
        r = R_UNWRAP;
    if (r == R_VALID && (x < -0.5f || x > extent - 0.5f))
        r = R_OUTSIDE;
    coord[i] = r == R_VALID ? x : NAN;
    if (modulation)
        modulation[i] = e.mod;
    if (phase)
        phase[i] = e.phase;
    if (mean)
        mean[i] = e.bg;
    reason[i] = r;
}

// Three-frequency heterodyne. prm: full, extent, tol, shadow, minmod.
__kernel void heterodyne_decode(__global const uchar *fr, int is16, int npix,
                                __global const dc_level *levels, __global const float *coef,
                                __global const dc_params *prm, __global float *coord,
                                __global float *modulation, __global float *phase,
                                __global float *mean, __global uchar *reason) {
    const int gi = get_global_id(0);
    if (gi >= npix)
        return;
    const size_t i = (size_t)gi;
    const float full = prm->full, extent = prm->extent, tol = prm->tol;
    level_eval e[3];
    int sat = 0;
    float minmod = 0.0f, sumbg = 0.0f;
    for (int l = 0; l < 3; ++l) {
        e[l] = eval_level(fr, is16, (size_t)npix, i, levels + l, coef, full);
        sat |= e[l].sat;
        minmod = l == 0 ? e[l].mod : fmin(minmod, e[l].mod);
        sumbg += e[l].bg;
    }
    const float p0 = levels[0].period, p1 = levels[1].period, p2 = levels[2].period;
    const float l01 = p0 * p1 / (p1 - p0), l02 = p0 * p2 / (p2 - p0);
    const float wrap01 = extent + 0.5f * (l01 - extent);
    const float f0 = e[0].phase / TWO_PI, f1 = e[1].phase / TWO_PI, f2 = e[2].phase / TWO_PI;
    float b01 = f0 - f1;
    b01 -= floor(b01);
    float b02 = f0 - f2;
    b02 -= floor(b02);
    float x01 = b01 * l01;
    if (x01 >= wrap01)
        x01 -= l01;
    int inconsistent = 0;
    const float t02 = x01 / l02 - b02;
    const float k02 = rint(t02);
    if (fabs(t02 - k02) > 2.0f * tol)
        inconsistent = 1;
    const float x02 = (k02 + b02) * l02;
    const float per[3] = {p0, p1, p2};
    const float fr3[3] = {f0, f1, f2};
    float xs[3], sum = 0.0f;
    for (int l = 0; l < 3; ++l) {
        const float t = x02 / per[l] - fr3[l];
        const float k = rint(t);
        if (fabs(t - k) > tol)
            inconsistent = 1;
        xs[l] = (k + fr3[l]) * per[l];
        sum += xs[l];
    }
    const float xm = sum / 3.0f;
    for (int l = 0; l < 3; ++l)
        if (fabs(xs[l] - xm) > tol * p0)
            inconsistent = 1;
    const float bg = sumbg / 3.0f;
    uchar r = signal_reason(sat, bg, minmod, full, prm->shadow, prm->minmod);
    if (r == R_VALID && inconsistent)
        r = R_UNWRAP;
    if (r == R_VALID && (xm < -0.5f || xm > extent - 0.5f))
        r = R_OUTSIDE;
    coord[i] = r == R_VALID ? xm : NAN;
    if (modulation)
        modulation[i] = minmod;
    if (phase)
        phase[i] = e[0].phase;
    if (mean)
        mean[i] = bg;
    reason[i] = r;
}

// Gray code (decode::gray_reference). prm: full, extent, shadow, minmod, the noise model (read2,
// shot, z2), the block (white and black frames, -1: none; first frame, bits, unit, inverse),
// use_level (1: `level` gives the threshold A without inverse patterns or white and black
// frames), max_undecidable (dc_code_is_ambiguous). code: index or -1.
__kernel void gray_decode(__global const uchar *fr, int is16, int npix,
                          __global const dc_params *prm, __global const dc_level *level,
                          __global const float *coef, __global int *code, __global uchar *reason) {
    const int gi = get_global_id(0);
    if (gi >= npix)
        return;
    const size_t i = (size_t)gi, n = (size_t)npix;
    const float full = prm->full, read2 = prm->read2, shot = prm->shot, z2 = prm->z2;
    const int has_wb = prm->white_frame >= 0 && prm->black_frame >= 0, inverse = prm->gray_inverse;
    uchar r = R_VALID;
    float thr = 0.0f, thr_var = 0.0f;
    if (has_wb) {
        const float white = sample(fr, is16, (size_t)prm->white_frame * n + i);
        const float black = sample(fr, is16, (size_t)prm->black_frame * n + i);
        thr = 0.5f * (white + black);
        thr_var = 0.25f * ((read2 + fmax(white, 0.0f) * shot) + (read2 + fmax(black, 0.0f) * shot));
        if (white >= full)
            r = R_SATURATED;
        else if (white < prm->shadow * full)
            r = R_SHADOW;
        else if (white - black < prm->minmod * full)
            r = R_LOWMOD;
    }
    if (prm->use_level && (!inverse || !has_wb)) {
        const level_eval e = eval_level(fr, is16, n, i, level, coef, full);
        thr = e.bg;
        thr_var = (read2 + fmax(e.bg, 0.0f) * shot) * (1.0f / (float)level->steps);
    }
    const int first = prm->gray_first;
    int bits = 0, und = 0;
    for (int b = 0; b < prm->gray_bits; ++b) {
        float d, var;
        if (inverse) {
            const float i1 = sample(fr, is16, (size_t)(first + 2 * b) * n + i);
            const float i2 = sample(fr, is16, (size_t)(first + 2 * b + 1) * n + i);
            d = i1 - i2;
            var = (read2 + fmax(i1, 0.0f) * shot) + (read2 + fmax(i2, 0.0f) * shot);
        } else {
            const float i1 = sample(fr, is16, (size_t)(first + b) * n + i);
            d = 2.0f * (i1 - thr);
            var = 4.0f * ((read2 + fmax(i1, 0.0f) * shot) + thr_var);
        }
        bits = (bits << 1) | (d > 0.0f ? 1 : 0);
        und = (und << 1) | (d * d < z2 * var ? 1 : 0);
    }
    const int m = dc_gray_to_index(bits);
    if (r == R_VALID && dc_code_is_ambiguous(bits, und, prm->max_undecidable))
        r = R_AMBIGUOUS;
    if (r == R_VALID && (float)(m * prm->gray_unit) >= prm->extent)
        r = R_OUTSIDE;
    code[i] = r == R_VALID ? m : -1;
    reason[i] = r;
}

// Gray-code-assisted phase shifting: the level's phase, orders k1 = m >> 1 and k2 = (m + 1) >> 1
// from the complementary code m (dc_gray_psp_order). prm: full, extent, shadow, minmod.
__kernel void gray_psp_decode(__global const uchar *fr, int is16, int npix,
                              __global const dc_level *level, __global const float *coef,
                              __global const dc_params *prm, __global const int *code,
                              __global const uchar *gray_reason, __global float *coord,
                              __global float *modulation, __global float *phase,
                              __global float *mean, __global uchar *reason) {
    const int gi = get_global_id(0);
    if (gi >= npix)
        return;
    const size_t i = (size_t)gi;
    const float full = prm->full, extent = prm->extent, per = level->period;
    const level_eval e = eval_level(fr, is16, (size_t)npix, i, level, coef, full);
    uchar r = signal_reason(e.sat, e.bg, e.mod, full, prm->shadow, prm->minmod);
    if (r == R_VALID || r == R_LOWMOD)
        r = gray_reason[i] != R_VALID ? gray_reason[i] : r;
    const float ph = e.phase;
    float c = NAN;
    if (r == R_VALID) {
        int unwrap = 0;
        const int k = dc_gray_psp_order(code[i], ph, &unwrap);
        if (unwrap)
            r = R_UNWRAP;
        c = ((float)k + ph / TWO_PI) * per;
        if (r == R_VALID && (c < -0.5f || c > extent - 0.5f))
            r = R_OUTSIDE;
    }
    coord[i] = r == R_VALID ? c : NAN;
    if (modulation)
        modulation[i] = e.mod;
    if (phase)
        phase[i] = ph;
    if (mean)
        mean[i] = e.bg;
    reason[i] = r;
}

// decode::mixed_pixels_reference: with c = B / A' (A' = max(A, afloor)), a valid pixel whose
// contrast is below ratio times a 3x3 neighbour's (B A'_n < (ratio A') B_n), or that has a
// neighbour whose contrast is below ratio times its own (B_n A' < (ratio B) A'_n) while its B is
// below ratio times the largest B of the 3x3, becomes R_MIXED; every pixel not valid gets NaN
// in the coordinate images there are (cx, cy may be null). One work-item: 16 pixels of a row
// from x0 = 16 x get_global_id(0); inside the row as whole vectors, the row's first and last
// vectors pixel by pixel (clamped indices repeat an inside pixel, as the reference does).
inline void mixed_pixel(__global const float *mod, __global const float *mean,
                        __global uchar *reason, __global float *cx, __global float *cy, int width,
                        size_t up, size_t row, size_t dn, int x, float ratio, float afloor) {
    const int xl = max(x - 1, 0), xr = min(x + 1, width - 1);
    const float m = mod[row + x], a = fmax(mean[row + x], afloor);
    const float ra = ratio * a, rm = ratio * m;
    int blended = 0, unlit = 0;
    float peak = m;
#define MIXED_AT(o)                                                                                \
    {                                                                                              \
        const float an = fmax(mean[o], afloor), bn = mod[o];                                       \
        blended |= m * an < ra * bn;                                                               \
        unlit |= bn * a < rm * an;                                                                 \
        peak = fmax(peak, bn);                                                                     \
    }
    MIXED_AT(up + xl)
    MIXED_AT(up + x)
    MIXED_AT(up + xr)
    MIXED_AT(row + xl)
    MIXED_AT(row + x)
    MIXED_AT(row + xr)
    MIXED_AT(dn + xl)
    MIXED_AT(dn + x)
    MIXED_AT(dn + xr)
#undef MIXED_AT
    uchar r = reason[row + x];
    r = (r == R_VALID && ratio > 0.0f && (blended || (unlit && m < ratio * peak))) ? (uchar)R_MIXED
                                                                                   : r;
    reason[row + x] = r;
    if (cx)
        cx[row + x] = r != R_VALID ? NAN : cx[row + x];
    if (cy)
        cy[row + x] = r != R_VALID ? NAN : cy[row + x];
}

// The three horizontal neighbours of 16 pixels (B at p, A at q): `blended` and `unlit` as in
// mixed_pixel, and the largest B into `peak`.
__attribute__((always_inline)) inline void mixed3_16(__global const float *p,
                                                     __global const float *q, float16 m, float16 a,
                                                     float16 ra, float16 rm, float afloor,
                                                     int16 *blended, int16 *unlit, float16 *peak) {
    for (int d = -1; d <= 1; ++d) {
        const float16 an = fmax(vload16(0, q + d), afloor), bn = vload16(0, p + d);
        *blended |= isless(m * an, ra * bn);
        *unlit |= isless(bn * a, rm * an);
        *peak = fmax(*peak, bn);
    }
}

__kernel void mixed_pixels(__global const float *mod, __global const float *mean,
                           __global uchar *reason, __global float *cx, __global float *cy,
                           int width, int height, float ratio, float afloor) {
    const int x0 = (int)get_global_id(0) * 16, y = (int)get_global_id(1);
    if (x0 >= width || y >= height)
        return;
    const size_t row = (size_t)y * width, up = (size_t)max(y - 1, 0) * width,
                 dn = (size_t)min(y + 1, height - 1) * width;
    if (x0 == 0 || x0 + 16 >= width) {
        for (int x = x0; x < min(x0 + 16, width); ++x)
            mixed_pixel(mod, mean, reason, cx, cy, width, up, row, dn, x, ratio, afloor);
        return;
    }
    const size_t i = row + (size_t)x0;
    const float16 m = vload16(0, mod + i), a = fmax(vload16(0, mean + i), afloor);
    const float16 ra = ratio * a, rm = ratio * m;
    int16 blended = (int16)(0), unlit = (int16)(0);
    float16 peak = m;
    mixed3_16(mod + up + x0, mean + up + x0, m, a, ra, rm, afloor, &blended, &unlit, &peak);
    mixed3_16(mod + i, mean + i, m, a, ra, rm, afloor, &blended, &unlit, &peak);
    mixed3_16(mod + dn + x0, mean + dn + x0, m, a, ra, rm, afloor, &blended, &unlit, &peak);
    const int16 mixed = blended | (unlit & isless(m, ratio * peak));
    int16 r = convert_int16(vload16(0, reason + i));
    r = select(r, (int16)(R_MIXED), (r == R_VALID) & mixed & (int16)(-(ratio > 0.0f)));
    vstore16(convert_uchar16(r), 0, reason + i);
    if (cx)
        vstore16(select(vload16(0, cx + i), (float16)(NAN), r != R_VALID), 0, cx + i);
    if (cy)
        vstore16(select(vload16(0, cy + i), (float16)(NAN), r != R_VALID), 0, cy + i);
}

#ifdef PSP_NLEV
// psp_decode for one layout fixed at build time (all levels linear). The build defines the frame
// type PSP_T, the level count PSP_NLEV, the frames read PSP_NFRAMES, PSP_GROUPS (groups of 16
// pixels per work-item), the periods PSP_PERIODS, the modulation scales PSP_SCALES, PSP_READS
// (one PSP_READ(sample, frame) per frame read, samples numbered in level order) and PSP_LEVELS:
// PSP_LEVEL(level, S, C, A) per level, S, C and A being expressions of the samples (PSP_I(o) the
// integer sample o, PSP_F(o) the same as a float) for the level's sine and cosine sums and its
// background, the sums in units of the level's scale (the true sums are scale x S and
// scale x C). Where every weight of the cosine sum has the same magnitude (4-step, the 3-step-90
// cosine) the host writes it, and the sine sum where its weights share that magnitude (4-step),
// as integer additions of the samples, converted once; otherwise as weighted float sums (the
// Schwider-Hariharan level: both). The code is straight-line (no loop to unroll), so zero weights
// drop out. Same decisions as psp_decode in cheaper arithmetic: phases in turns (fractions of a
// cycle), squared modulations for the level-to-level ratio test, one square root (the finest
// level's modulation, an output).
__constant float psp_period[PSP_NLEV] = {PSP_PERIODS};
__constant float psp_scale[PSP_NLEV] = {PSP_SCALES};

#define INV_TWO_PI 0.15915494309189533577f
#define PSP_I(o) vi[o]
#define PSP_F(o) convert_float16(vi[o])

// 1 / x to 2^-14 where the hardware has a reciprocal estimate (AVX-512's vrcp14ps, one
// instruction instead of an estimate and a Newton step); an ordinary division elsewhere.
// 2^-14 in the ratio below is at most 3e-5 rad of phase (1e-4 px at a 16 px period).
__attribute__((always_inline)) inline float16 recip16(float16 x) {
#if defined(__AVX512F__) && defined(__clang__)
    return __builtin_ia32_rcp14ps512_mask(x, x, (ushort)0xFFFF);
#else
    return 1.0f / x;
#endif
}

// Round to nearest, ties to even: one instruction where the compiler has the element-wise
// builtin (PoCL's rint is an emulation of several).
__attribute__((always_inline)) inline float16 round16(float16 t) {
#if defined(__has_builtin)
#if __has_builtin(__builtin_elementwise_roundeven)
    return __builtin_elementwise_roundeven(t);
#else
    return rint(t);
#endif
#else
    return rint(t);
#endif
}

// The phase of (x, y) in turns, modulo 1: a value in [-0.25, 0.75] that differs from
// fast_atan2(y, x) / 2 pi (wrapped to [0, 1)) by a whole turn at most. The first-quadrant
// angle of (|x|, |y|) is 1/8 + atan(q) / 2 pi with q = (|y| - |x|) / (|y| + |x|) in [-1, 1]
// (tan(a - pi/4) = (tan a - 1) / (tan a + 1)), the same odd polynomial as fast_atan2 over the
// same range, without the octant swap. The quadrant then needs no comparison of magnitudes:
// the angle is negated where x and y differ in sign and half a turn added where x is negative
// (by their sign bits, so -0 counts as negative in both). max(|x|, FLT_MIN) keeps 0 / 0 at
// q = -1, the angle 0. `coarse` (a compile-time constant): a 3-term polynomial, 6e-4 rad (1e-4
// turns), for the levels whose phase only picks the next level's order, where 1e-4 of a
// coarse period moves t by 1e-3 of the tolerance's 0.2 at most.
__attribute__((always_inline)) inline float16 phase_turns16(float16 y, float16 x, int coarse) {
    const float16 ax = fmax(fabs(x), FLT_MIN), ay = fabs(y);
    const float16 q = (ay - ax) * recip16(ay + ax);
    const float16 s = q * q;
    float16 r;
    if (coarse)
        r = ((0.07937949f * INV_TWO_PI) * s - (0.28873077f * INV_TWO_PI)) * s +
            (0.99536535f * INV_TWO_PI);
    else
        r = (((((-0.0117212f * INV_TWO_PI) * s + (0.05265332f * INV_TWO_PI)) * s -
               (0.11643287f * INV_TWO_PI)) *
                  s +
              (0.19354346f * INV_TWO_PI)) *
                 s -
             (0.33262347f * INV_TWO_PI)) *
                s +
            (0.99997726f * INV_TWO_PI);
    r = r * q + 0.125f;
    const int16 sx = as_int16(x), sy = as_int16(y);
    r = as_float16(as_int16(r) ^ ((sx ^ sy) & (int16)(0x80000000)));
    return r + as_float16(as_int16((float16)(0.5f)) & (sx >> 31));
}

// The unwrapping state of 16 pixels after the levels so far.
typedef struct {
    float16 x, m2, frac, bg;
    int16 inconsistent;
} psp_state16;

// Level l, whose sums are s, c (in units of the level's scale) and a, folded into the state.
// ratio2[l]: the squared modulation ratio to the previous level, in those units.
__attribute__((always_inline)) inline void psp_level16(psp_state16 *st, int l, float16 s, float16 c,
                                                       float16 a, float top_wrap, float tol,
                                                       const float *ratio2) {
    const float16 f = phase_turns16(s, c, l < PSP_NLEV - 1);
    const float16 m2 = s * s + c * c;
    const float per = psp_period[l];
    if (l == 0) {
        // The one level whose phase is a coordinate by itself: the phase in [0, 1) times the
        // period, wrapped down by a period at top_wrap and above.
#if PSP_WRAP_ONCE
        // 0.75 period <= top_wrap < 1 period (the build checked): f in [0, 0.75] never
        // wraps, and f in [-0.25, 0) is the phase less one turn, which is already the wrapped
        // coordinate unless it lies below top_wrap less a period.
        const float16 x = f * per;
        st->x = select(x, x + per, x < top_wrap - per);
#else
        const float16 x = select(f, f + 1.0f, f < 0.0f) * per;
        st->x = select(x, x - per, x >= top_wrap);
#endif
        st->inconsistent = (int16)(0);
    } else {
        // f's whole turns (f is the phase modulo 1) go into the order k.
        const float16 t = st->x * (1.0f / per) - f;
        const float16 k = round16(t);
        st->inconsistent |= (fabs(t - k) > tol) | (m2 < ratio2[l] * st->m2);
        st->x = (k + f) * per;
    }
    st->m2 = m2;
    st->frac = f;
    st->bg = a;
}

typedef struct {
    float16 coord, mod;
    int16 reason;
} psp_out16;

// The outputs of 16 pixels from their state after the last level; sat where a sample is at full
// scale.
__attribute__((always_inline)) inline psp_out16 psp_finish16(const psp_state16 *st, int16 sat,
                                                             float full, float extent, float shadow,
                                                             float minmod) {
    psp_out16 out;
    out.mod = sqrt(st->m2) * psp_scale[PSP_NLEV - 1];
    // Reasons in increasing priority, each overriding the ones before.
    int16 r =
        select((int16)(R_VALID), (int16)(R_OUTSIDE), (st->x < -0.5f) | (st->x > extent - 0.5f));
    r = select(r, (int16)(R_UNWRAP), st->inconsistent);
    r = select(r, (int16)(R_LOWMOD), out.mod < minmod * full);
    r = select(r, (int16)(R_SHADOW), st->bg + out.mod < shadow * full);
    r = select(r, (int16)(R_SATURATED), sat);
    out.coord = select((float16)(NAN), st->x, r == R_VALID);
    out.reason = r;
    return out;
}

// One group of 16 pixels: vi the samples of the PSP_NFRAMES frames the levels read, sat where
// one of them is at full scale.
__attribute__((always_inline)) inline psp_out16
psp_eval16(const int16 *vi, int16 sat, psp_state16 *st, float full, float extent, float top_wrap,
           float tol, float shadow, float minmod, const float *ratio2) {
#define PSP_LEVEL(l, S, C, A) psp_level16(st, l, S, C, A, top_wrap, tol, ratio2);
    PSP_LEVELS
#undef PSP_LEVEL
    return psp_finish16(st, sat, full, extent, shadow, minmod);
}

// The phase output in [0, 2 pi) from a phase in turns modulo 1.
__attribute__((always_inline)) inline float16 phase_out16(float16 f) {
    f = select(f, f + 1.0f, f < 0.0f);
    return select(f, (float16)(0.0f), f >= 1.0f) * TWO_PI;
}

// Stores the outputs of the whole group at base. PSP_AUX (0 or 1, fixed at build time like the
// layout): whether the phase and mean are written too. Whole aligned vectors: the outputs start
// on 64-byte boundaries (page-aligned images) and base is a multiple of 16.
__attribute__((always_inline)) inline void
psp_store16(size_t base, const psp_out16 *out, const psp_state16 *st, __global float *coord,
            __global float *modulation, __global uchar *reason, __global float *phase,
            __global float *mean) {
    *(__global float16 *)(coord + base) = out->coord;
    *(__global float16 *)(modulation + base) = out->mod;
    *(__global uchar16 *)(reason + base) = convert_uchar16(out->reason);
#if PSP_AUX
    *(__global float16 *)(phase + base) = phase_out16(st->frac);
    *(__global float16 *)(mean + base) = st->bg;
#else
    (void)st;
    (void)phase;
    (void)mean;
#endif
}

// ratio2: per level, the least squared modulation ratio to the previous level in the units of
// the two levels' scales (negative: any). npix must equal PSP_NPIX, the frame stride.
__kernel void psp_fixed16(__global const PSP_T *fr, int npix, __global const dc_params *prm,
                          __global const float *ratio2_in, __global float *coord,
                          __global float *modulation, __global uchar *reason, __global float *phase,
                          __global float *mean) {
    (void)npix;
    const size_t n = PSP_NPIX;
    const float full = prm->full, extent = prm->extent, top_wrap = prm->top_wrap, tol = prm->tol;
    const float shadow = prm->shadow, minmod = prm->minmod;
    float ratio2[PSP_NLEV];
    for (int l = 0; l < PSP_NLEV; ++l)
        ratio2[l] = ratio2_in[l];
    const int full_i = (int)full;
    const size_t item = (size_t)get_global_id(0) * PSP_GROUPS * 16;
    for (int g = 0; g < PSP_GROUPS; ++g) {
        const size_t base = item + 16 * g;
        if (base >= n)
            return;
        psp_state16 st;
        int16 vi[PSP_NFRAMES];
        if (base + 16 <= n) {
            int16 hi = (int16)(0);
#define PSP_READ(o, frame)                                                                         \
    vi[o] = convert_int16(vload16(0, fr + (size_t)(frame)*n + base));                              \
    hi = max(hi, vi[o]);
            PSP_READS
#undef PSP_READ
            const psp_out16 out = psp_eval16(vi, hi >= full_i, &st, full, extent, top_wrap, tol,
                                             shadow, minmod, ratio2);
            psp_store16(base, &out, &st, coord, modulation, reason, phase, mean);
        } else {
            // The last, partial group: the same arithmetic on the pixels that exist.
            const int m = (int)(n - base);
            int16 sat = (int16)(0);
            int lane[16];
#define PSP_READ(o, frame)                                                                         \
    for (int j = 0; j < 16; ++j)                                                                   \
        lane[j] = j < m ? (int)fr[(size_t)(frame)*n + base + j] : 0;                               \
    vi[o] = vload16(0, lane);                                                                      \
    sat |= vi[o] >= full_i;
            PSP_READS
#undef PSP_READ
            const psp_out16 out =
                psp_eval16(vi, sat, &st, full, extent, top_wrap, tol, shadow, minmod, ratio2);
            float c16[16], m16[16], f16[16], b16[16];
            int r16[16];
            vstore16(out.coord, 0, c16);
            vstore16(out.mod, 0, m16);
            vstore16(phase_out16(st.frac), 0, f16);
            vstore16(st.bg, 0, b16);
            vstore16(out.reason, 0, r16);
            for (int j = 0; j < m; ++j) {
                coord[base + j] = c16[j];
                modulation[base + j] = m16[j];
                reason[base + j] = (uchar)r16[j];
                if (phase)
                    phase[base + j] = f16[j];
                if (mean)
                    mean[base + j] = b16[j];
            }
        }
    }
}
#undef PSP_I
#undef PSP_F
#endif
