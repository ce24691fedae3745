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
// psp_decode for one layout fixed at build time (all levels linear). The build defines the frame
// type PSP_T, the level count PSP_NLEV, the frames read PSP_NFRAMES, PSP_GROUPS (groups of 16
// pixels per work-item), the periods PSP_PERIODS, the weights PSP_COEFS (s, c, a per sample, in
// level order) and PSP_LEVELS: PSP_LEVEL(level, terms) per level, terms being one
// PSP_TERM(sample, frame) per step. The code is straight-line (no loop to unroll), so the
// weights fold in and zero weights drop out. Same decisions as psp_decode in cheaper
// arithmetic: phases in turns (fractions of a cycle), squared modulations for the
// level-to-level ratio test, one square root (the finest level's modulation, an output),
// reciprocals of the periods folded.
__constant float psp_period[PSP_NLEV] = {PSP_PERIODS};
__constant float psp_coef[3 * PSP_NFRAMES] = {PSP_COEFS};

#define INV_TWO_PI 0.15915494309189533577f

// The phase of (x, y) in turns, in [0, 1]: fast_atan2(y, x) / 2 pi wrapped, the same
// polynomial with its coefficients in turns. The max with FLT_MIN keeps 0 / 0 at 0. `coarse`
// (a compile-time constant): a 3-term polynomial, 6e-4 rad (1e-4 turns), for the levels whose
// phase only picks the next level's order, where 1e-4 of a coarse period moves t by 1e-3 of the
// tolerance's 0.2 at most.
__attribute__((always_inline)) inline float16 phase_turns16(float16 y, float16 x, int coarse) {
    const float16 ax = fabs(x), ay = fabs(y);
    const float16 a = fmin(ax, ay) / fmax(fmax(ax, ay), FLT_MIN);
    const float16 s = a * a;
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
    r *= a;
    r = select(r, 0.25f - r, ay > ax);
    r = select(r, 0.5f - r, x < 0.0f);
    // 1 - r rounds to 1 for r below 2^-25: a phase of exactly one turn, which unwraps like 0
    // (the order absorbs it; level 0 wraps it down by its period) and is made 0 where the
    // phase is an output.
    return select(r, 1.0f - r, y < 0.0f);
}

// The unwrapping state of 16 pixels after the levels so far.
typedef struct {
    float16 x, m2, frac, bg;
    int16 inconsistent;
} psp_state16;

// Level l, whose weighted sums are s, c and a, folded into the state.
__attribute__((always_inline)) inline void psp_level16(psp_state16 *st, int l, float16 s, float16 c,
                                                       float16 a, float top_wrap, float tol,
                                                       const float *ratio2) {
    const float16 f = phase_turns16(s, c, l < PSP_NLEV - 1);
    const float16 m2 = s * s + c * c;
    const float per = psp_period[l];
    if (l == 0) {
        const float16 x = f * per;
        st->x = select(x, x - per, x >= top_wrap);
        st->inconsistent = (int16)(0);
    } else {
        const float16 t = st->x * (1.0f / per) - f;
        // Round to nearest, ties to even, for |t| < 2^22: adding 1.5 * 2^23 leaves the
        // integer in the low mantissa bits, taken off by an integer subtraction, which
        // fast-math cannot fold away as it could (t + c) - c. (PoCL's rint is an emulation of
        // several instructions. A compiler that moved t's own terms into this addition would
        // show in tests/host/test_ocl.cpp as whole-period errors.)
        const float16 k = convert_float16(as_int16(t + 12582912.0f) - 0x4B400000);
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

// One group of 16 pixels: v the samples of the PSP_NFRAMES frames the levels read, sat where
// one of them is at full scale.
__attribute__((always_inline)) inline psp_out16
psp_eval16(const float16 *v, int16 sat, psp_state16 *st, float full, float extent, float top_wrap,
           float tol, float shadow, float minmod, const float *ratio2) {
#define PSP_TERM(o, frame)                                                                         \
    s += psp_coef[3 * (o)] * v[o];                                                                 \
    c += psp_coef[3 * (o) + 1] * v[o];                                                             \
    a += psp_coef[3 * (o) + 2] * v[o];
#define PSP_LEVEL(l, terms)                                                                        \
    {                                                                                              \
        float16 s = (float16)(0.0f), c = (float16)(0.0f), a = (float16)(0.0f);                     \
        terms psp_level16(st, l, s, c, a, top_wrap, tol, ratio2);                                  \
    }
    PSP_LEVELS
#undef PSP_LEVEL
#undef PSP_TERM
    psp_out16 out;
    out.mod = sqrt(st->m2);
    int16 r = (int16)(R_VALID);
    r = select(r, (int16)(R_LOWMOD), out.mod < minmod * full);
    r = select(r, (int16)(R_SHADOW), st->bg + out.mod < shadow * full);
    r = select(r, (int16)(R_SATURATED), sat);
    r = select(r, (int16)(R_UNWRAP), (r == R_VALID) & st->inconsistent);
    r = select(r, (int16)(R_OUTSIDE), (r == R_VALID) & ((st->x < -0.5f) | (st->x > extent - 0.5f)));
    out.coord = select((float16)(NAN), st->x, r == R_VALID);
    out.reason = r;
    return out;
}

__kernel void psp_fixed16(__global const PSP_T *fr, int npix, __global const float *prm,
                          __global const float *ratio_min, __global float *coord,
                          __global float *modulation, __global uchar *reason, __global float *phase,
                          __global float *mean) {
    const size_t n = (size_t)npix;
    const float full = prm[0], extent = prm[1], top_wrap = prm[2], tol = prm[3];
    const float shadow = prm[5], minmod = prm[6];
    // mod < ratio * prev_mod as mod^2 < ratio^2 prev_mod^2 (a ratio <= 0 accepts every pixel).
    float ratio2[PSP_NLEV];
    for (int l = 0; l < PSP_NLEV; ++l)
        ratio2[l] = ratio_min[l] > 0.0f ? ratio_min[l] * ratio_min[l] : -1.0f;
    for (int g = 0; g < PSP_GROUPS; ++g) {
        const size_t base = ((size_t)get_global_id(0) * PSP_GROUPS + g) * 16;
        if (base >= n)
            return;
        psp_state16 st;
        if (base + 16 <= n) {
            float16 v[PSP_NFRAMES];
            float16 hi = (float16)(0.0f);
#define PSP_LEVEL(l, terms) terms
#define PSP_TERM(o, frame)                                                                         \
    v[o] = convert_float16(vload16(0, fr + (size_t)(frame)*n + base));                             \
    hi = fmax(hi, v[o]);
            PSP_LEVELS
#undef PSP_TERM
            const psp_out16 out =
                psp_eval16(v, hi >= full, &st, full, extent, top_wrap, tol, shadow, minmod, ratio2);
            // Whole aligned vectors: the outputs start on 64-byte boundaries (page-aligned
            // images) and base is a multiple of 16.
            *(__global float16 *)(coord + base) = out.coord;
            *(__global float16 *)(modulation + base) = out.mod;
            *(__global uchar16 *)(reason + base) = convert_uchar16(out.reason);
            if (phase)
                *(__global float16 *)(phase + base) =
                    select(st.frac, (float16)(0.0f), st.frac >= 1.0f) * TWO_PI;
            if (mean)
                *(__global float16 *)(mean + base) = st.bg;
        } else {
            // The last, partial group: the same arithmetic on the pixels that exist.
            const int m = (int)(n - base);
            float16 v[PSP_NFRAMES];
            int16 sat = (int16)(0);
            float lane[16];
#define PSP_TERM(o, frame)                                                                         \
    for (int j = 0; j < 16; ++j)                                                                   \
        lane[j] = j < m ? (float)fr[(size_t)(frame)*n + base + j] : 0.0f;                          \
    v[o] = vload16(0, lane);                                                                       \
    sat |= v[o] >= full;
            PSP_LEVELS
#undef PSP_TERM
#undef PSP_LEVEL
            const psp_out16 out =
                psp_eval16(v, sat, &st, full, extent, top_wrap, tol, shadow, minmod, ratio2);
            float c16[16], m16[16], f16[16], b16[16];
            int r16[16];
            vstore16(out.coord, 0, c16);
            vstore16(out.mod, 0, m16);
            vstore16(st.frac, 0, f16);
            vstore16(st.bg, 0, b16);
            vstore16(out.reason, 0, r16);
            for (int j = 0; j < m; ++j) {
                coord[base + j] = c16[j];
                modulation[base + j] = m16[j];
                reason[base + j] = (uchar)r16[j];
                if (phase)
                    phase[base + j] = f16[j] >= 1.0f ? 0.0f : f16[j] * TWO_PI;
                if (mean)
                    mean[base + j] = b16[j];
            }
        }
    }
}
#endif
