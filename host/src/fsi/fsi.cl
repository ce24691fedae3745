// Per camera pixel: inverse DFT of the accumulated spectrum (Hermitian half; radix-2 FFTs for
// power-of-two grids, direct sums otherwise), search of the direct spot in the epipolar band and
// its subpixel location. fsi_transform: one pixel per work-item (any grid); fsi_transform_vec:
// VW pixels per work-item in vector lanes (power-of-two grids, used for them by the host). The C++
// reference is host/src/fsi/decode.cpp (locate, transform_reference); keep the two in step. Build
// options: -DGW=<grid width> -DGH=<grid height> -DCOEF_T=short|int -DLOCAL=0|1, -DVW=<lanes of
// fsi_transform_vec> (8 or 16), -DTWX_INIT=c0,s0,c1,s1,.. (cos and sin of 2 pi k / GW, k < GW) and
// -DTWY_INIT (likewise for GH): the twiddles are compile-time constants.

#define HALF (GH / 2 + 1)
#define EST_CENTROID 0
#define EST_FLOOR_CENTROID 1
#define EST_PARABOLIC 2

#define POW2 (((GW & (GW - 1)) == 0) && ((GH & (GH - 1)) == 0))

__constant float TWX[2 * GW] = {TWX_INIT};
__constant float TWY[2 * GH] = {TWY_INIT};

static float2 tw2(__constant const float *tw, const int k) {
    return (float2)(tw[2 * k], tw[2 * k + 1]);
}

static float2 cmul(const float2 a, const float2 b) {
    return (float2)(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x);
}

#if POW2
// In-place radix-2 transform a(x) = sum_k a(k) exp(+j 2 pi k x / n); tw[k] = exp(+j 2 pi k / n).
static int bit_reverse(int i, const int n) {
    int r = 0;
    for (int b = 1; b < n; b <<= 1, i >>= 1)
        r = (r << 1) | (i & 1);
    return r;
}

static void ifft(float2 *a, const int n, __constant const float *tw) {
    // The permutation depends on n only (a compile-time constant here): no data-dependent loop.
    for (int i = 1; i < n; ++i) {
        const int j = bit_reverse(i, n);
        if (i < j) {
            const float2 t = a[i];
            a[i] = a[j];
            a[j] = t;
        }
    }
    for (int len = 2; len <= n; len <<= 1) {
        const int hl = len >> 1, step = n / len;
        for (int b = 0; b < n; b += len)
            for (int k = 0; k < hl; ++k) {
                const float2 u = a[b + k], v = cmul(a[b + k + hl], tw2(tw, k * step));
                a[b + k] = u + v;
                a[b + k + hl] = u - v;
            }
    }
}
#endif

// h(x, y) is h[(y * GW + x) * stride]: stride 1 for one pixel, VW for one lane of a vector
// group (the lanes of a cell are consecutive).
static float cell_value(const float *h, const int stride, int bx, int by, int i, int j, int *ok) {
    int x = bx + i, y = by + j;
#if LOCAL && POW2
    x &= GW - 1; // two's complement: the same as the wrap below
    y &= GH - 1;
#elif LOCAL
    x = ((x % GW) + GW) % GW;
    y = ((y % GH) + GH) % GH;
#else
    if (x < 0 || y < 0 || x >= GW || y >= GH) {
        *ok = 0;
        return 0.0f;
    }
#endif
    *ok = 1;
    return h[(y * GW + x) * stride];
}

// Floor, direct sum and subpixel step around the maximum `best` at folded cell (bx, by), unfolded
// (bU, bV); fills o.s0-s4 and s6 (found).
static void spot_tail(const float *h, const int stride, const int bx, const int by,
                      const float best, const int bU, const int bV, const int win,
                      const int estimator, float8 *o) {
    int ok;
    float fsum = 0.0f;
    int fcount = 0;
    for (int j = -win - 1; j <= win + 1; ++j)
        for (int k = -win - 1; k <= win + 1; ++k) {
            if (max(abs(k), abs(j)) != win + 1)
                continue;
            const float v = cell_value(h, stride, bx, by, k, j, &ok);
            if (ok) {
                fsum += v;
                ++fcount;
            }
        }
    const float fl = fcount ? fsum / (float)fcount : 0.0f;
    float sw = 0.0f, sx = 0.0f, sy = 0.0f, direct = 0.0f;
    if (estimator == EST_PARABOLIC) {
        for (int j = -win; j <= win; ++j)
            for (int k = -win; k <= win; ++k) {
                const float v = cell_value(h, stride, bx, by, k, j, &ok);
                if (ok)
                    direct += v - fl;
            }
    } else {
        for (int j = -win; j <= win; ++j)
            for (int k = -win; k <= win; ++k) {
                const float v = cell_value(h, stride, bx, by, k, j, &ok);
                if (!ok)
                    continue;
                direct += v - fl;
                float w = estimator == EST_CENTROID ? v : v - fl;
                if (w < 0.0f)
                    w = 0.0f;
                sw += w;
                sx += w * (float)k;
                sy += w * (float)j;
            }
    }
    float dx = 0.0f, dy = 0.0f;
    if (estimator == EST_PARABOLIC) {
        int ok2;
        float a = cell_value(h, stride, bx, by, -1, 0, &ok),
              c = cell_value(h, stride, bx, by, 1, 0, &ok2);
        if (ok && ok2) {
            const float den = a - 2.0f * best + c;
            if (den < 0.0f)
                dx = clamp(0.5f * (a - c) / den, -0.5f, 0.5f);
        }
        a = cell_value(h, stride, bx, by, 0, -1, &ok);
        c = cell_value(h, stride, bx, by, 0, 1, &ok2);
        if (ok && ok2) {
            const float den = a - 2.0f * best + c;
            if (den < 0.0f)
                dy = clamp(0.5f * (a - c) / den, -0.5f, 0.5f);
        }
    } else if (sw > 0.0f) {
        dx = sx / sw;
        dy = sy / sw;
    }
    o->s0 = (float)bU + dx;
    o->s1 = (float)bV + dy;
    o->s2 = best - fl;
    o->s3 = fl;
    o->s4 = direct;
    o->s6 = 1.0f;
}

__kernel void fsi_transform(__global const COEF_T *coef, const int npix,
                            __global const int4 *src, // HALF x GW: plane_re, plane_im, sign
                            __global const float4 *line, __global const float2 *coarse,
                            __global const float2 *cells, const float4 gp, const int rcw,
                            const int rch, const float band, const int win, const int estimator,
                            const int first, const int end, __global float8 *out) {
    const int i = first + (int)get_global_id(0);
    if (i >= end)
        return;
    float2 G[HALF * GW];
    float h[GW * GH];
    const float inv = 1.0f / (float)(GW * GH);
    float total = 0.0f;
    // First stage: G(ky, x) = sum_kx H(ky, kx) exp(+j 2 pi kx x / GW), for ky in the half
    // (rows ky and GH - ky are conjugate, h is real).
    for (int ky = 0; ky < HALF; ++ky) {
        float2 *Hr = G + ky * GW;
        for (int kx = 0; kx < GW; ++kx) {
            const int4 s = src[ky * GW + kx];
            const float re = (float)coef[(size_t)s.x * npix + i];
            const float im = s.y >= 0 ? (float)s.z * (float)coef[(size_t)s.y * npix + i] : 0.0f;
            Hr[kx] = (float2)(re, im);
        }
#if POW2
        ifft(Hr, GW, TWX);
#else
        float2 tmp[GW];
        for (int x = 0; x < GW; ++x) {
            float2 acc = (float2)(0.0f, 0.0f);
            for (int kx = 0; kx < GW; ++kx)
                acc += cmul(Hr[kx], tw2(TWX, (kx * x) % GW));
            tmp[x] = acc;
        }
        for (int x = 0; x < GW; ++x)
            Hr[x] = tmp[x];
#endif
    }
    // Second stage along y, real part only.
#if POW2
    for (int x = 0; x < GW; ++x) {
        float2 col[GH];
        for (int ky = 0; ky < HALF; ++ky)
            col[ky] = G[ky * GW + x];
        for (int ky = HALF; ky < GH; ++ky) {
            const float2 g = G[(GH - ky) * GW + x];
            col[ky] = (float2)(g.x, -g.y);
        }
        ifft(col, GH, TWY);
        for (int y = 0; y < GH; ++y) {
            h[y * GW + x] = col[y].x * inv;
            total += col[y].x * inv;
        }
    }
#else
    for (int y = 0; y < GH; ++y) {
        for (int x = 0; x < GW; ++x) {
            float acc = G[x].x;
            for (int ky = 1; ky < HALF; ++ky) {
                const float re = cmul(G[ky * GW + x], tw2(TWY, (ky * y) % GH)).x;
                acc += ((GH % 2 == 0) && ky == GH / 2) ? re : 2.0f * re;
            }
            h[y * GW + x] = acc * inv;
            total += acc * inv;
        }
    }
#endif
    float8 o = (float8)(0.0f, 0.0f, 0.0f, 0.0f, 0.0f, total, 0.0f, 0.0f);
    const float4 l = line[i];
    const float2 co = coarse[LOCAL ? i : 0];
#if LOCAL
    const int usable = l.w > 0.0f && isfinite(co.x) && isfinite(co.y);
#else
    const int usable = l.w > 0.0f;
#endif
    if (!usable) {
        out[i] = o;
        return;
    }
    int bx = -1, by = -1, bU = 0, bV = 0;
    float best = -INFINITY;
#if LOCAL
    // The unfolded copy of each folded column and row, once per pixel (separable).
    int Ux[GW], Vy[GH];
    float dxl[GW], dyl[GH];
    for (int x = 0; x < GW; ++x) {
        Ux[x] = x + GW * (int)floor((co.x - (float)x) / (float)GW + 0.5f);
        dxl[x] = l.x * (gp.x + gp.z * (float)Ux[x] + gp.w);
    }
    for (int y = 0; y < GH; ++y) {
        Vy[y] = y + GH * (int)floor((co.y - (float)y) / (float)GH + 0.5f);
        dyl[y] = l.y * (gp.y + gp.z * (float)Vy[y] + gp.w);
    }
#endif
    for (int y = 0; y < GH; ++y) {
        for (int x = 0; x < GW; ++x) {
#if LOCAL
            const int U = Ux[x], V = Vy[y];
            if (U < 0 || V < 0 || U >= rcw || V >= rch)
                continue;
            const float d = fabs(dxl[x] + dyl[y] + l.z);
#else
            const int U = x, V = y;
            const float d = fabs(l.x * cells[y * GW + x].x + l.y * cells[y * GW + x].y + l.z);
#endif
            if (!(d <= band))
                continue;
            const float v = h[y * GW + x];
            if (v > best) {
                best = v;
                bx = x;
                by = y;
                bU = U;
                bV = V;
            }
        }
    }
    if (bx < 0) {
        out[i] = o;
        return;
    }
    spot_tail(h, 1, bx, by, best, bU, bV, win, estimator, &o);
    out[i] = o;
}

#if POW2
// ---- VW consecutive pixels per work-item, one pixel per vector lane ---------------------------
// The same arithmetic as fsi_transform (float, radix 2), with split real and imaginary planes of
// VW lanes. Two real transforms share one complex FFT: rows ky = 0 and GH / 2 of the spectrum are
// Hermitian in kx (their row transforms are real), and every column of the second stage is
// Hermitian in ky (its transform is the real h), so rows 0 and GH / 2 go through one FFT as
// a + j b, and columns x and x + 1 likewise. 2D cost: GH / 2 row FFTs and GW / 2 column FFTs
// instead of GH / 2 + 1 and GW.
#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define VF CAT(float, VW)
#define VI CAT(int, VW)
#define VLOAD CAT(vload, VW)
#define VSTORE CAT(vstore, VW)
#define CVT_F CAT(convert_float, VW)
#define CVT_I CAT(convert_int, VW)
#define AS_I CAT(as_int, VW)

// In-place a(x) = sum_k a(k) exp(+j 2 pi k x / n) on VW lanes; n and the twiddles are
// compile-time constants, the loops unroll fully.
static void ifft_v(VF *re, VF *im, const int n, __constant const float *tw) {
#pragma unroll
    for (int i = 1; i < n; ++i) {
        const int j = bit_reverse(i, n);
        if (i < j) {
            const VF tr = re[i], ti = im[i];
            re[i] = re[j];
            im[i] = im[j];
            re[j] = tr;
            im[j] = ti;
        }
    }
#pragma unroll
    for (int len = 2; len <= n; len <<= 1) {
        const int hl = len >> 1, step = n / len;
#pragma unroll
        for (int b = 0; b < n; b += len) {
#pragma unroll
            for (int k = 0; k < hl; ++k) {
                const int t = k * step, p = b + k, q = p + hl;
                VF vr, vi;
                if (t == 0) {
                    vr = re[q];
                    vi = im[q];
                } else if (4 * t == n) { // times j
                    vr = -im[q];
                    vi = re[q];
                } else {
                    const float c = tw[2 * t], s = tw[2 * t + 1];
                    vr = re[q] * c - im[q] * s;
                    vi = re[q] * s + im[q] * c;
                }
                re[q] = re[p] - vr;
                im[q] = im[p] - vi;
                re[p] = re[p] + vr;
                im[p] = im[p] + vi;
            }
        }
    }
}

// Plane `plane` of pixels i0 .. i0 + VW - 1 (lanes past `nl` repeat the last pixel).
static VF load_plane(__global const COEF_T *coef, const int plane, const int npix, const int i0,
                     const int nl) {
    __global const COEF_T *p = coef + (size_t)plane * npix + i0;
    if (nl == VW)
        return CVT_F(VLOAD(0, p));
    float a[VW];
    for (int l = 0; l < VW; ++l)
        a[l] = (float)p[min(l, nl - 1)];
    return VLOAD(0, a);
}

__kernel void fsi_transform_vec(__global const COEF_T *coef, const int npix,
                                __global const int4 *src, // HALF x GW: plane_re, plane_im, sign
                                __global const float4 *line, __global const float2 *coarse,
                                __global const float2 *cells, const float4 gp, const int rcw,
                                const int rch, const float band, const int win, const int estimator,
                                const int first, const int end, __global float8 *out) {
    const int i0 = first + (int)get_global_id(0) * VW;
    if (i0 >= end)
        return;
    const int nl = min(VW, end - i0);
    VF Gr[HALF * GW], Gi[HALF * GW];
    // Spectrum of the Hermitian half; rows 0 and GH / 2 packed as row 0 + j row GH / 2.
    for (int ky = 0; ky < HALF - 1; ++ky) {
        const int ky2 = ky == 0 ? GH / 2 : -1;
        for (int kx = 0; kx < GW; ++kx) {
            const int4 s = src[ky * GW + kx];
            VF re = load_plane(coef, s.x, npix, i0, nl);
            VF im = s.y >= 0 ? (float)s.z * load_plane(coef, s.y, npix, i0, nl) : (VF)(0.0f);
            if (ky2 >= 0) {
                const int4 t = src[ky2 * GW + kx];
                const VF re2 = load_plane(coef, t.x, npix, i0, nl);
                const VF im2 =
                    t.y >= 0 ? (float)t.z * load_plane(coef, t.y, npix, i0, nl) : (VF)(0.0f);
                re -= im2;
                im += re2;
            }
            Gr[ky * GW + kx] = re;
            Gi[ky * GW + kx] = im;
        }
        ifft_v(Gr + ky * GW, Gi + ky * GW, GW, TWX);
    }
    for (int x = 0; x < GW; ++x) {
        Gr[(GH / 2) * GW + x] = Gi[x];
        Gi[(GH / 2) * GW + x] = (VF)(0.0f);
        Gi[x] = (VF)(0.0f);
    }
    // Columns x and x + 1 as col(x) + j col(x + 1), col(ky) = conj(col(GH - ky)) for ky > GH / 2.
    VF h[GW * GH];
    VF total = (VF)(0.0f);
    const float inv = 1.0f / (float)(GW * GH);
    for (int x = 0; x < GW; x += 2) {
        VF zr[GH], zi[GH];
#pragma unroll
        for (int ky = 0; ky < HALF; ++ky) {
            const int a = ky * GW + x;
            zr[ky] = Gr[a] - Gi[a + 1];
            zi[ky] = Gi[a] + Gr[a + 1];
        }
#pragma unroll
        for (int ky = HALF; ky < GH; ++ky) {
            const int a = (GH - ky) * GW + x;
            zr[ky] = Gr[a] + Gi[a + 1];
            zi[ky] = Gr[a + 1] - Gi[a];
        }
        ifft_v(zr, zi, GH, TWY);
#pragma unroll
        for (int y = 0; y < GH; ++y) {
            const VF a = zr[y] * inv, b = zi[y] * inv;
            h[y * GW + x] = a;
            h[y * GW + x + 1] = b;
            total += a + b;
        }
    }
    // Per-lane geometry.
    float lxa[VW], lya[VW], lza[VW], lwa[VW], cxa[VW], cya[VW];
    for (int l = 0; l < VW; ++l) {
        const int i = i0 + min(l, nl - 1);
        const float4 q = line[i];
        const float2 c = coarse[LOCAL ? i : 0];
        lxa[l] = q.x;
        lya[l] = q.y;
        lza[l] = q.z;
        lwa[l] = q.w;
        cxa[l] = c.x;
        cya[l] = c.y;
    }
    const VF Lx = VLOAD(0, lxa), Ly = VLOAD(0, lya), Lz = VLOAD(0, lza);
    VI usable = VLOAD(0, lwa) > 0.0f;
#if LOCAL
    const VF Cx = VLOAD(0, cxa), Cy = VLOAD(0, cya);
    // Finite test on the bits: the relaxed-math build may assume finite floats.
    const VI inf = (VI)(0x7f800000);
    usable &= ((AS_I(Cx) & inf) != inf) & ((AS_I(Cy) & inf) != inf);
    // The unfolded copy of each folded column and row (separable).
    VF dxl[GW], dyl[GH];
    VI uok[GW], vok[GH];
    // Range of the column terms over the usable columns, for skipping rows no lane can reach.
    VF dmin = (VF)(INFINITY), dmax = (VF)(-INFINITY);
    for (int x = 0; x < GW; ++x) {
        const VI U = x + GW * CVT_I(floor((Cx - (float)x) / (float)GW + 0.5f));
        dxl[x] = Lx * (gp.x + gp.z * CVT_F(U) + gp.w);
        uok[x] = (U >= 0) & (U < rcw);
        dmin = select(dmin, fmin(dmin, dxl[x]), uok[x]);
        dmax = select(dmax, fmax(dmax, dxl[x]), uok[x]);
    }
    for (int y = 0; y < GH; ++y) {
        const VI V = y + GH * CVT_I(floor((Cy - (float)y) / (float)GH + 0.5f));
        dyl[y] = Ly * (gp.y + gp.z * CVT_F(V) + gp.w);
        vok[y] = (V >= 0) & (V < rch) & usable;
    }
#endif
    VF best = (VF)(-INFINITY);
    VI bidx = (VI)(-1);
    for (int y = 0; y < GH; ++y) {
#if LOCAL
        // Conservative (margin for rounding): a row is searched when some lane may have a cell
        // of it in the band; the cell test below is exact.
        const VF lo = dmin + dyl[y] + Lz, hi = dmax + dyl[y] + Lz;
        const float m = band + 0.01f * (1.0f + band);
        if (!any(vok[y] & (lo <= m) & (hi >= -m)))
            continue;
#endif
#pragma unroll 4
        for (int x = 0; x < GW; ++x) {
            const int c = y * GW + x;
#if LOCAL
            const VI ok = vok[y] & uok[x] & (fabs(dxl[x] + dyl[y] + Lz) <= band);
#else
            const float2 q = cells[c];
            const VI ok = usable & (fabs(Lx * q.x + Ly * q.y + Lz) <= band);
#endif
            const VF v = h[c];
            const VI upd = ok & (v > best);
            best = select(best, v, upd);
            bidx = select(bidx, (VI)(c), upd);
        }
    }
    float besta[VW], tota[VW];
    int bia[VW];
    VSTORE(best, 0, besta);
    VSTORE(total, 0, tota);
    VSTORE(bidx, 0, bia);
    const float *hs = (const float *)h;
    for (int l = 0; l < nl; ++l) {
        float8 o = (float8)(0.0f, 0.0f, 0.0f, 0.0f, 0.0f, tota[l], 0.0f, 0.0f);
        const int b = bia[l];
        if (b >= 0) {
            const int bx = b % GW, by = b / GW;
#if LOCAL
            const int bU = bx + GW * (int)floor((cxa[l] - (float)bx) / (float)GW + 0.5f);
            const int bV = by + GH * (int)floor((cya[l] - (float)by) / (float)GH + 0.5f);
#else
            const int bU = bx, bV = by;
#endif
            spot_tail(hs + l, VW, bx, by, besta[l], bU, bV, win, estimator, &o);
        }
        out[i0 + l] = o;
    }
}
#endif
