// Per-pixel decoding kernels. Each mirrors a C++ reference in host/src/decode/decode_ref.cpp
// (same float arithmetic and order); tests/host/test_ocl.cpp bounds their difference.
//
// Frames: one contiguous stack, frame f of pixel i at f * npix + i, 8-bit (is16 = 0) or 16-bit.
// Level table (int4 per level): first frame, steps, linear (1) or Carre (0), coefficient offset;
// period per level in `periods`; coefficients s[], c[], a[] of each step, packed as 3 floats.

#define TWO_PI 6.28318530717958647692f

enum {
    R_VALID = 0,
    R_SHADOW = 1,
    R_LOWMOD = 2,
    R_SATURATED = 3,
    R_UNWRAP = 4,
    R_AMBIGUOUS = 5,
    R_OUTSIDE = 6
};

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

inline level_eval eval_level(__global const uchar *fr, int is16, size_t npix, size_t i, int4 lv,
                             __global const float *coef, float full) {
    level_eval e;
    e.sat = 0;
    if (lv.z) {
        float s = 0.0f, c = 0.0f, a = 0.0f;
        for (int k = 0; k < lv.y; ++k) {
            const float v = sample(fr, is16, (size_t)(lv.x + k) * npix + i);
            e.sat |= v >= full;
            const int o = 3 * (lv.w + k);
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
    } else {
        // Carre: shifts -3a, -a, a, 3a; modulation and background at the nominal a = pi/4.
        float I[4];
        for (int k = 0; k < 4; ++k) {
            I[k] = sample(fr, is16, (size_t)(lv.x + k) * npix + i);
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
        const float sa = 0.70710678f;
        const float bs = d12 / (2.0f * sa), bc = den / (8.0f * sa * sa * sa);
        e.phase = ph;
        e.mod = sqrt(bs * bs + bc * bc);
        e.bg = (I[0] + I[1] + I[2] + I[3]) * 0.25f - bc * (-sa + sa) * 0.5f;
    }
    return e;
}

inline uchar signal_reason(int sat, float a, float b, float full, float shadow, float minmod) {
    if (sat)
        return R_SATURATED;
    if (a + b < shadow * full)
        return R_SHADOW;
    if (b < minmod * full)
        return R_LOWMOD;
    return R_VALID;
}

// Temporal phase shifting with hierarchical unwrapping (levels coarse to fine).
// prm: full, extent, top_wrap, tol, (unused), shadow, minmod; ratio_min: per level, the
// smallest accepted B(l) / B(l - 1).
__kernel void psp_decode(__global const uchar *fr, int is16, int npix, int nlev,
                         __global const int4 *levels, __global const float *periods,
                         __global const float *coef, __global const float *prm,
                         __global float *coord, __global float *modulation, __global float *phase,
                         __global float *mean, __global uchar *reason,
                         __global const float *ratio_min) {
    const int gi = get_global_id(0);
    if (gi >= npix)
        return;
    const size_t i = (size_t)gi;
    const float full = prm[0], extent = prm[1], top_wrap = prm[2], tol = prm[3];
    int sat = 0, inconsistent = 0;
    float x = 0.0f, prev_mod = 0.0f;
    level_eval e;
    for (int l = 0; l < nlev; ++l) {
        e = eval_level(fr, is16, (size_t)npix, i, levels[l], coef, full);
        sat |= e.sat;
        const float per = periods[l];
        const float frac = e.phase / TWO_PI;
        if (l == 0) {
            x = frac * per;
            if (x >= top_wrap)
                x -= per;
        } else {
            const float t = x / per - frac;
            const float k = rint(t);
            if (fabs(t - k) > tol || e.mod < ratio_min[l] * prev_mod)
                inconsistent = 1;
            x = (k + frac) * per;
        }
        prev_mod = e.mod;
    }
    uchar r = signal_reason(sat, e.bg, e.mod, full, prm[5], prm[6]);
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
                                __global const int4 *levels, __global const float *periods,
                                __global const float *coef, __global const float *prm,
                                __global float *coord, __global float *modulation,
                                __global float *phase, __global float *mean,
                                __global uchar *reason) {
    const int gi = get_global_id(0);
    if (gi >= npix)
        return;
    const size_t i = (size_t)gi;
    const float full = prm[0], extent = prm[1], tol = prm[2];
    level_eval e[3];
    int sat = 0;
    float minmod = 0.0f, sumbg = 0.0f;
    for (int l = 0; l < 3; ++l) {
        e[l] = eval_level(fr, is16, (size_t)npix, i, levels[l], coef, full);
        sat |= e[l].sat;
        minmod = l == 0 ? e[l].mod : fmin(minmod, e[l].mod);
        sumbg += e[l].bg;
    }
    const float p0 = periods[0], p1 = periods[1], p2 = periods[2];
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
    uchar r = signal_reason(sat, bg, minmod, full, prm[3], prm[4]);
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

// Gray code with inverse patterns. prm: full, extent, shadow, minmod, ambiguity.
// ip: white frame, black frame, first frame, bits, unit. code: index or -1.
__kernel void gray_decode(__global const uchar *fr, int is16, int npix, __global const int *ip,
                          __global const float *prm, __global int *code, __global uchar *reason) {
    const int gi = get_global_id(0);
    if (gi >= npix)
        return;
    const size_t i = (size_t)gi, n = (size_t)npix;
    const float full = prm[0];
    const float white = sample(fr, is16, (size_t)ip[0] * n + i);
    const float black = sample(fr, is16, (size_t)ip[1] * n + i);
    const float contrast = white - black;
    uchar r = R_VALID;
    if (white >= full)
        r = R_SATURATED;
    else if (white < prm[2] * full)
        r = R_SHADOW;
    else if (contrast < prm[3] * full)
        r = R_LOWMOD;
    int bits = 0, ambiguous = 0;
    const float amb = prm[4] * contrast;
    for (int b = 0; b < ip[3]; ++b) {
        const float d = sample(fr, is16, (size_t)(ip[2] + 2 * b) * n + i) -
                        sample(fr, is16, (size_t)(ip[2] + 2 * b + 1) * n + i);
        bits = (bits << 1) | (d > 0.0f ? 1 : 0);
        ambiguous += fabs(d) < amb;
    }
    int m = bits;
    for (int s = 1; s < 32; s <<= 1)
        m ^= m >> s;
    if (r == R_VALID && ambiguous > 1)
        r = R_AMBIGUOUS;
    if (r == R_VALID && (float)(m * ip[4]) >= prm[1])
        r = R_OUTSIDE;
    code[i] = r == R_VALID ? m : -1;
    reason[i] = r;
}

// Gray-code-assisted phase shifting: the level's phase, orders k1 = m >> 1 and k2 = (m + 1) >> 1
// from the complementary code m. prm: full, extent, shadow, minmod, period.
__kernel void gray_psp_decode(__global const uchar *fr, int is16, int npix, int4 level,
                              __global const float *coef, __global const float *prm,
                              __global const int *code, __global const uchar *gray_reason,
                              __global float *coord, __global float *modulation,
                              __global float *phase, __global float *mean, __global uchar *reason) {
    const int gi = get_global_id(0);
    if (gi >= npix)
        return;
    const size_t i = (size_t)gi;
    const float full = prm[0], extent = prm[1], per = prm[4];
    const level_eval e = eval_level(fr, is16, (size_t)npix, i, level, coef, full);
    uchar r = signal_reason(e.sat, e.bg, e.mod, full, prm[2], prm[3]);
    if (r == R_VALID || r == R_LOWMOD)
        r = gray_reason[i] != R_VALID ? gray_reason[i] : r;
    const float q = TWO_PI / 4.0f;
    const float ph = e.phase;
    float c = NAN;
    if (r == R_VALID) {
        const int m = code[i];
        const int k1 = m >> 1, k2 = (m + 1) >> 1;
        const int k = ph < q ? k2 : (ph > 3.0f * q ? k2 - 1 : k1);
        const int even = (m & 1) == 0;
        if ((ph > 0.5f * q && ph < 1.5f * q && !even) || (ph > 2.5f * q && ph < 3.5f * q && even))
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

#ifdef PSP_NLEV
// psp_decode for one layout fixed at build time (all levels linear): frame type PSP_T, level
// count, first frames, steps, periods and coefficients are compile-time constants, so the loops
// unroll. Same arithmetic as psp_decode.
__constant int psp_first[PSP_NLEV] = {PSP_FIRST};
__constant int psp_steps[PSP_NLEV] = {PSP_STEPS};
__constant float psp_period[PSP_NLEV] = {PSP_PERIODS};
__constant float psp_coef[] = {PSP_COEFS};

// 16 consecutive pixels per work-item in explicit vectors (CPU devices vectorise these directly;
// GPUs split them); the last, partial group runs the same arithmetic per pixel.
inline float16 fast_atan2_16(float16 y, float16 x) {
    const float16 ax = fabs(x), ay = fabs(y);
    const float16 mx = fmax(ax, ay), mn = fmin(ax, ay);
    const float16 a = select((float16)(0.0f), mn / mx, mx > 0.0f);
    const float16 s = a * a;
    float16 r = ((((-0.0117212f * s + 0.05265332f) * s - 0.11643287f) * s + 0.19354346f) * s -
                 0.33262347f) *
                    s +
                0.99997726f;
    r *= a;
    r = select(r, 1.57079637f - r, ay > ax);
    r = select(r, 3.14159274f - r, x < 0.0f);
    return select(r, -r, y < 0.0f);
}

__kernel void psp_fixed16(__global const PSP_T *fr, int npix, __global const float *prm,
                          __global const float *ratio_min, __global float *coord,
                          __global float *modulation, __global uchar *reason, __global float *phase,
                          __global float *mean) {
    const size_t base = (size_t)get_global_id(0) * 16, n = (size_t)npix;
    if (base >= n)
        return;
    const float full = prm[0], extent = prm[1], top_wrap = prm[2], tol = prm[3];
    if (base + 16 > n) {
        for (size_t i = base; i < n; ++i) {
            int sat = 0, inconsistent = 0, o = 0;
            float x = 0.0f, prev_mod = 0.0f, mod = 0.0f, bg = 0.0f, last_ph = 0.0f;
            for (int l = 0; l < PSP_NLEV; ++l) {
                float s = 0.0f, c = 0.0f, a = 0.0f;
                for (int k = 0; k < psp_steps[l]; ++k) {
                    const float v = (float)fr[(size_t)(psp_first[l] + k) * n + i];
                    sat |= v >= full;
                    s += psp_coef[3 * o] * v;
                    c += psp_coef[3 * o + 1] * v;
                    a += psp_coef[3 * o + 2] * v;
                    ++o;
                }
                float ph = fast_atan2(s, c);
                if (ph < 0.0f)
                    ph += TWO_PI;
                if (ph >= TWO_PI)
                    ph = 0.0f;
                last_ph = ph;
                mod = sqrt(s * s + c * c);
                bg = a;
                const float per = psp_period[l];
                const float frac = ph / TWO_PI;
                if (l == 0) {
                    x = frac * per;
                    if (x >= top_wrap)
                        x -= per;
                } else {
                    const float t = x / per - frac;
                    const float kk = rint(t);
                    if (fabs(t - kk) > tol || mod < ratio_min[l] * prev_mod)
                        inconsistent = 1;
                    x = (kk + frac) * per;
                }
                prev_mod = mod;
            }
            uchar r = signal_reason(sat, bg, mod, full, prm[5], prm[6]);
            if (r == R_VALID && inconsistent)
                r = R_UNWRAP;
            if (r == R_VALID && (x < -0.5f || x > extent - 0.5f))
                r = R_OUTSIDE;
            coord[i] = r == R_VALID ? x : NAN;
            modulation[i] = mod;
            reason[i] = r;
            if (phase)
                phase[i] = last_ph;
            if (mean)
                mean[i] = bg;
        }
        return;
    }
    int16 sat = (int16)(0), inconsistent = (int16)(0);
    float16 x = (float16)(0.0f), prev_mod = (float16)(0.0f), mod = (float16)(0.0f),
            bg = (float16)(0.0f), last_ph = (float16)(0.0f);
    int o = 0;
#pragma unroll
    for (int l = 0; l < PSP_NLEV; ++l) {
        float16 s = (float16)(0.0f), c = (float16)(0.0f), a = (float16)(0.0f);
#pragma unroll
        for (int k = 0; k < psp_steps[l]; ++k) {
            const float16 v =
                convert_float16(vload16(0, fr + (size_t)(psp_first[l] + k) * n + base));
            sat |= v >= full;
            s += psp_coef[3 * o] * v;
            c += psp_coef[3 * o + 1] * v;
            a += psp_coef[3 * o + 2] * v;
            ++o;
        }
        float16 ph = fast_atan2_16(s, c);
        ph = select(ph, ph + TWO_PI, ph < 0.0f);
        ph = select(ph, (float16)(0.0f), ph >= TWO_PI);
        last_ph = ph;
        mod = sqrt(s * s + c * c);
        bg = a;
        const float per = psp_period[l];
        const float16 frac = ph / TWO_PI;
        if (l == 0) {
            x = frac * per;
            x = select(x, x - per, x >= top_wrap);
        } else {
            const float16 t = x / per - frac;
            const float16 kk = rint(t);
            inconsistent |= (fabs(t - kk) > tol) | (mod < ratio_min[l] * prev_mod);
            x = (kk + frac) * per;
        }
        prev_mod = mod;
    }
    int16 r = (int16)(R_VALID);
    r = select(r, (int16)(R_LOWMOD), mod < prm[6] * full);
    r = select(r, (int16)(R_SHADOW), bg + mod < prm[5] * full);
    r = select(r, (int16)(R_SATURATED), sat);
    r = select(r, (int16)(R_UNWRAP), (r == R_VALID) & inconsistent);
    r = select(r, (int16)(R_OUTSIDE), (r == R_VALID) & ((x < -0.5f) | (x > extent - 0.5f)));
    vstore16(select((float16)(NAN), x, r == R_VALID), 0, coord + base);
    vstore16(mod, 0, modulation + base);
    vstore16(convert_uchar16(r), 0, reason + base);
    if (phase)
        vstore16(last_ph, 0, phase + base);
    if (mean)
        vstore16(bg, 0, mean + base);
}
#endif
