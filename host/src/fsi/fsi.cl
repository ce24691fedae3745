// Per camera pixel: inverse DFT of the accumulated spectrum (Hermitian half; radix-2 FFTs for
// power-of-two grids, direct sums otherwise), search of the
// direct spot in the epipolar band and its subpixel location. The C++ reference is
// host/src/fsi/decode.cpp (locate, transform_reference); keep the two in step.
// Build options: -DGW=<grid width> -DGH=<grid height> -DCOEF_T=short|int -DLOCAL=0|1.

#define HALF (GH / 2 + 1)
#define EST_CENTROID 0
#define EST_FLOOR_CENTROID 1
#define EST_PARABOLIC 2

#define POW2 (((GW & (GW - 1)) == 0) && ((GH & (GH - 1)) == 0))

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

static void ifft(float2 *a, const int n, __global const float2 *tw) {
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
                const float2 u = a[b + k], v = cmul(a[b + k + hl], tw[k * step]);
                a[b + k] = u + v;
                a[b + k + hl] = u - v;
            }
    }
}
#endif

static float cell_value(const float *h, int bx, int by, int i, int j, int *ok) {
    int x = bx + i, y = by + j;
#if LOCAL
    x = ((x % GW) + GW) % GW;
    y = ((y % GH) + GH) % GH;
#else
    if (x < 0 || y < 0 || x >= GW || y >= GH) {
        *ok = 0;
        return 0.0f;
    }
#endif
    *ok = 1;
    return h[y * GW + x];
}

__kernel void fsi_transform(__global const COEF_T *coef, const int npix,
                            __global const int4 *src,   // HALF x GW: plane_re, plane_im, sign
                            __global const float2 *twx, // GW: cos, sin of 2 pi k / GW
                            __global const float2 *twy, // GH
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
        ifft(Hr, GW, twx);
#else
        float2 tmp[GW];
        for (int x = 0; x < GW; ++x) {
            float2 acc = (float2)(0.0f, 0.0f);
            for (int kx = 0; kx < GW; ++kx)
                acc += cmul(Hr[kx], twx[(kx * x) % GW]);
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
        ifft(col, GH, twy);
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
                const float re = cmul(G[ky * GW + x], twy[(ky * y) % GH]).x;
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
    int ok;
    float fsum = 0.0f;
    int fcount = 0;
    for (int j = -win - 1; j <= win + 1; ++j)
        for (int k = -win - 1; k <= win + 1; ++k) {
            if (max(abs(k), abs(j)) != win + 1)
                continue;
            const float v = cell_value(h, bx, by, k, j, &ok);
            if (ok) {
                fsum += v;
                ++fcount;
            }
        }
    const float fl = fcount ? fsum / (float)fcount : 0.0f;
    float sw = 0.0f, sx = 0.0f, sy = 0.0f, direct = 0.0f;
    for (int j = -win; j <= win; ++j)
        for (int k = -win; k <= win; ++k) {
            const float v = cell_value(h, bx, by, k, j, &ok);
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
    float dx = 0.0f, dy = 0.0f;
    if (estimator == EST_PARABOLIC) {
        int ok2;
        float a = cell_value(h, bx, by, -1, 0, &ok), c = cell_value(h, bx, by, 1, 0, &ok2);
        if (ok && ok2) {
            const float den = a - 2.0f * best + c;
            if (den < 0.0f)
                dx = clamp(0.5f * (a - c) / den, -0.5f, 0.5f);
        }
        a = cell_value(h, bx, by, 0, -1, &ok);
        c = cell_value(h, bx, by, 0, 1, &ok2);
        if (ok && ok2) {
            const float den = a - 2.0f * best + c;
            if (den < 0.0f)
                dy = clamp(0.5f * (a - c) / den, -0.5f, 0.5f);
        }
    } else if (sw > 0.0f) {
        dx = sx / sw;
        dy = sy / sw;
    }
    o.s0 = (float)bU + dx;
    o.s1 = (float)bV + dy;
    o.s2 = best - fl;
    o.s3 = fl;
    o.s4 = direct;
    o.s6 = 1.0f;
    out[i] = o;
}
