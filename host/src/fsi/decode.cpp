// FSI decoding: coarse psp, epipolar lines, the per-pixel transform and spot search (C++
// reference), triangulation.
#include "fsi/decode.hpp"

#include "core/error.hpp"
#include "geometry/triangulate.hpp"

#include <opencv2/core/utility.hpp>

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>

namespace fringe::fsi {

namespace {
constexpr double kPi = 3.14159265358979323846;
const float kNaN = std::numeric_limits<float>::quiet_NaN();
using cd = std::complex<double>;
} // namespace

const char *estimator_name(Estimator e) {
    switch (e) {
        case Estimator::Centroid:
            return "centroid";
        case Estimator::FloorCentroid:
            return "floor-centroid";
        case Estimator::Parabolic:
            return "parabolic";
    }
    return "?";
}

Estimator parse_estimator(const std::string &n) {
    if (n == "centroid")
        return Estimator::Centroid;
    if (n == "floor-centroid")
        return Estimator::FloorCentroid;
    if (n == "parabolic")
        return Estimator::Parabolic;
    throw Error("--estimator: unknown estimator \"" + n +
                "\" (centroid, floor-centroid, parabolic)");
}

// ---- spectrum and inverse transform
// --------------------------------------------------------------

namespace {
// Fills H (grid_h * grid_w complex, row-major) of pixel i.
void fill_spectrum(const FsiSet &s, const Spectra &sp, size_t i, cd *H) {
    const int W = s.grid_w, Hh = s.grid_h;
    for (const Frequency &f : s.freqs) {
        const double re = sp.at(f.plane_re, i);
        const double im = f.real_only ? 0.0 : sp.at(f.plane_im, i);
        // D = 2 B H with B = 0.5 (emitted-light units): H = D.
        H[static_cast<size_t>(f.ky) * W + f.kx] = cd(re, im);
        const int cx = (W - f.kx) % W, cy = (Hh - f.ky) % Hh;
        H[static_cast<size_t>(cy) * W + cx] = cd(re, -im);
    }
}

struct Twiddles {
    std::vector<cd> x, y;
    Twiddles(int W, int H) : x(static_cast<size_t>(W)), y(static_cast<size_t>(H)) {
        for (int k = 0; k < W; ++k)
            x[static_cast<size_t>(k)] = std::polar(1.0, 2 * kPi * k / W);
        for (int k = 0; k < H; ++k)
            y[static_cast<size_t>(k)] = std::polar(1.0, 2 * kPi * k / H);
    }
};

// Row-column inverse DFT in double; out = real part, returns max |imag|.
double idft(const cd *H, int W, int Hh, const Twiddles &tw, std::vector<cd> &G, double *out) {
    G.assign(static_cast<size_t>(W) * Hh, cd(0, 0));
    for (int ky = 0; ky < Hh; ++ky)
        for (int x = 0; x < W; ++x) {
            cd acc(0, 0);
            for (int kx = 0; kx < W; ++kx)
                acc +=
                    H[static_cast<size_t>(ky) * W + kx] * tw.x[static_cast<size_t>((kx * x) % W)];
            G[static_cast<size_t>(ky) * W + x] = acc;
        }
    double imax = 0;
    const double inv = 1.0 / (static_cast<double>(W) * Hh);
    for (int y = 0; y < Hh; ++y)
        for (int x = 0; x < W; ++x) {
            cd acc(0, 0);
            for (int ky = 0; ky < Hh; ++ky)
                acc +=
                    G[static_cast<size_t>(ky) * W + x] * tw.y[static_cast<size_t>((ky * y) % Hh)];
            out[static_cast<size_t>(y) * W + x] = acc.real() * inv;
            imax = std::max(imax, std::fabs(acc.imag() * inv));
        }
    return imax;
}
} // namespace

cv::Mat pixel_spectrum(const FsiSet &s, const Spectra &sp, size_t pixel) {
    if (pixel >= sp.pixels())
        throw Error("fsi: pixel index outside the image");
    cv::Mat H(s.grid_h, s.grid_w, CV_64FC2);
    fill_spectrum(s, sp, pixel, reinterpret_cast<cd *>(H.data));
    return H;
}

cv::Mat inverse_dft(const cv::Mat &spectrum, double *imag_max) {
    if (spectrum.type() != CV_64FC2 || !spectrum.isContinuous())
        throw Error("fsi: inverse_dft expects a continuous CV_64FC2 spectrum");
    const Twiddles tw(spectrum.cols, spectrum.rows);
    std::vector<cd> G;
    cv::Mat h(spectrum.rows, spectrum.cols, CV_64F);
    const double im = idft(reinterpret_cast<const cd *>(spectrum.data), spectrum.cols,
                           spectrum.rows, tw, G, h.ptr<double>());
    if (imag_max)
        *imag_max = im;
    return h;
}

cv::Mat transport_reference(const FsiSet &s, const Spectra &sp, cv::Point p) {
    if (p.x < 0 || p.y < 0 || p.x >= sp.size.width || p.y >= sp.size.height)
        throw Error("--probe: pixel " + std::to_string(p.x) + "," + std::to_string(p.y) +
                    " is outside the " + std::to_string(sp.size.width) + "x" +
                    std::to_string(sp.size.height) + " camera image");
    return inverse_dft(pixel_spectrum(s, sp, static_cast<size_t>(p.y) * sp.size.width + p.x));
}

// ---- spot search
// ---------------------------------------------------------------------------------

namespace {
struct Grid {
    int W, H;           // grid_w, grid_h
    int rcw, rch;       // region cells (unfolded extent)
    bool local;         // folded p x p (wraps) or the whole region
    float rx, ry, b, c; // projector px of cell U: rx + b U + c
};
Grid grid_of(const FsiSet &s) {
    Grid g;
    g.W = s.grid_w;
    g.H = s.grid_h;
    g.rcw = s.region.width / s.block;
    g.rch = s.region.height / s.block;
    g.local = s.method == Method::Local;
    g.rx = float(s.region.x);
    g.ry = float(s.region.y);
    g.b = float(s.block);
    g.c = 0.5f * float(s.block - 1);
    return g;
}

// The C++ reference of the kernel's search and subpixel step. h: H x W floats.
Spot locate(const Grid &g, const float *h, const cv::Vec4f &line, cv::Vec2f coarse,
            const cv::Vec2f *cells, const FsiParams &prm) {
    Spot s;
    float total = 0;
    for (int i = 0; i < g.W * g.H; ++i)
        total += h[i];
    s.total = total;
    if (!(line[3] > 0))
        return s;
    if (g.local && !(std::isfinite(coarse[0]) && std::isfinite(coarse[1])))
        return s;
    const float band = float(prm.epipolar_band);
    int bx = -1, by = -1, bU = 0, bV = 0;
    float best = -std::numeric_limits<float>::infinity();
    for (int y = 0; y < g.H; ++y) {
        for (int x = 0; x < g.W; ++x) {
            int U = x, V = y;
            float qx, qy;
            if (g.local) {
                U = x + g.W * int(std::floor((coarse[0] - float(x)) / float(g.W) + 0.5f));
                V = y + g.H * int(std::floor((coarse[1] - float(y)) / float(g.H) + 0.5f));
                if (U < 0 || V < 0 || U >= g.rcw || V >= g.rch)
                    continue;
                qx = g.rx + g.b * float(U) + g.c;
                qy = g.ry + g.b * float(V) + g.c;
            } else {
                qx = cells[y * g.W + x][0];
                qy = cells[y * g.W + x][1];
            }
            const float d = std::fabs(line[0] * qx + line[1] * qy + line[2]);
            if (!(d <= band))
                continue;
            const float v = h[y * g.W + x];
            if (v > best) {
                best = v;
                bx = x;
                by = y;
                bU = U;
                bV = V;
            }
        }
    }
    if (bx < 0)
        return s;
    const int r = prm.window;
    // Neighbour value at offset (i, j) from the peak: wraps in a folded grid, absent outside a
    // full one.
    auto at = [&](int i, int j, float &v) {
        int x = bx + i, y = by + j;
        if (g.local) {
            x = ((x % g.W) + g.W) % g.W;
            y = ((y % g.H) + g.H) % g.H;
        } else if (x < 0 || y < 0 || x >= g.W || y >= g.H) {
            return false;
        }
        v = h[y * g.W + x];
        return true;
    };
    float fsum = 0;
    int fcount = 0;
    for (int j = -r - 1; j <= r + 1; ++j)
        for (int i = -r - 1; i <= r + 1; ++i) {
            if (std::max(std::abs(i), std::abs(j)) != r + 1)
                continue;
            float v;
            if (at(i, j, v)) {
                fsum += v;
                ++fcount;
            }
        }
    const float floor = fcount ? fsum / float(fcount) : 0.f;
    float sw = 0, sx = 0, sy = 0, direct = 0;
    for (int j = -r; j <= r; ++j)
        for (int i = -r; i <= r; ++i) {
            float v;
            if (!at(i, j, v))
                continue;
            direct += v - floor;
            float w = prm.estimator == Estimator::Centroid ? v : v - floor;
            if (w < 0)
                w = 0;
            sw += w;
            sx += w * float(i);
            sy += w * float(j);
        }
    float dx = 0, dy = 0;
    if (prm.estimator == Estimator::Parabolic) {
        float l, c0 = best, rr;
        if (at(-1, 0, l) && at(1, 0, rr)) {
            const float den = l - 2 * c0 + rr;
            if (den < 0)
                dx = std::clamp(0.5f * (l - rr) / den, -0.5f, 0.5f);
        }
        if (at(0, -1, l) && at(0, 1, rr)) {
            const float den = l - 2 * c0 + rr;
            if (den < 0)
                dy = std::clamp(0.5f * (l - rr) / den, -0.5f, 0.5f);
        }
    } else if (sw > 0) {
        dx = sx / sw;
        dy = sy / sw;
    }
    s.found = true;
    s.u = float(bU) + dx;
    s.v = float(bV) + dy;
    s.peak = best - floor;
    s.floor = floor;
    s.direct = direct;
    return s;
}
} // namespace

Spot locate_spot(const FsiSet &set, const cv::Mat &h, const cv::Vec4f &line, cv::Vec2f coarse_cell,
                 const cv::Mat &cells, const FsiParams &params) {
    if (h.rows != set.grid_h || h.cols != set.grid_w || h.channels() != 1)
        throw Error("fsi: transport is not grid_h x grid_w");
    cv::Mat hf;
    h.convertTo(hf, CV_32F);
    hf = hf.clone();
    if (set.method == Method::Full &&
        (cells.rows != set.grid_h || cells.cols != set.grid_w || cells.type() != CV_32FC2))
        throw Error("fsi: cell table is not grid_h x grid_w CV_32FC2");
    return locate(grid_of(set), hf.ptr<float>(), line, coarse_cell,
                  cells.empty() ? nullptr : cells.ptr<cv::Vec2f>(), params);
}

void transform_reference(const FsiSet &s, const Spectra &sp, const PixelGeometry &geo,
                         const FsiParams &prm, std::vector<Spot> &spots, const Progress &progress) {
    const int Wc = sp.size.width, Hc = sp.size.height;
    spots.assign(sp.pixels(), Spot{});
    const Grid g = grid_of(s);
    const Twiddles tw(s.grid_w, s.grid_h);
    const cv::Vec2f *cells = geo.cells.empty() ? nullptr : geo.cells.ptr<cv::Vec2f>();
    const int chunk = std::max(1, Hc / 32);
    for (int y0 = 0; y0 < Hc; y0 += chunk) {
        const int y1 = std::min(Hc, y0 + chunk);
        cv::parallel_for_(cv::Range(y0, y1), [&](const cv::Range &r) {
            std::vector<cd> H(static_cast<size_t>(s.planes())), G;
            std::vector<double> hd(static_cast<size_t>(s.planes()));
            std::vector<float> hf(static_cast<size_t>(s.planes()));
            for (int y = r.start; y < r.end; ++y)
                for (int x = 0; x < Wc; ++x) {
                    const size_t i = static_cast<size_t>(y) * Wc + x;
                    const cv::Vec4f line = geo.line.at<cv::Vec4f>(y, x);
                    const cv::Vec2f co =
                        geo.coarse.empty() ? cv::Vec2f(kNaN, kNaN) : geo.coarse.at<cv::Vec2f>(y, x);
                    fill_spectrum(s, sp, i, H.data());
                    idft(H.data(), s.grid_w, s.grid_h, tw, G, hd.data());
                    for (size_t k = 0; k < hd.size(); ++k)
                        hf[k] = float(hd[k]);
                    spots[i] = locate(g, hf.data(), line, co, cells, prm);
                }
        });
        if (progress)
            progress("transform", y1, Hc);
    }
}

// ---- geometry
// ------------------------------------------------------------------------------------

PixelGeometry pixel_geometry(const FsiSet &s, const Spectra &sp, const geometry::Calibration &calib,
                             const FsiParams &prm, cv::Mat *coarse_x, cv::Mat *coarse_y,
                             cv::Mat *coarse_reason) {
    const int Wc = sp.size.width, Hc = sp.size.height;
    PixelGeometry geo;
    geo.line.create(Hc, Wc, CV_32FC4);
    const geometry::Intrinsics &C = calib.camera, &P = calib.projector;
    if (s.method == Method::Full) {
        // Epipolar lines from the essential matrix, in undistorted projector pixels:
        // x_p^T [T]x R x_c = 0 for normalised coordinates, then K_p^-T for pixels.
        const cv::Vec3d T = calib.T;
        const cv::Matx33d Tx(0, -T[2], T[1], T[2], 0, -T[0], -T[1], T[0], 0);
        const cv::Matx33d Fm = P.K.inv().t() * Tx * calib.R;
        cv::parallel_for_(cv::Range(0, Hc), [&](const cv::Range &r) {
            for (int y = r.start; y < r.end; ++y)
                for (int x = 0; x < Wc; ++x) {
                    const cv::Point2d n = geometry::undistort_point(C, cv::Point2d(x, y));
                    cv::Vec4f out(0, 0, 0, 0);
                    if (std::isfinite(n.x) && std::isfinite(n.y)) {
                        const cv::Vec3d l = Fm * cv::Vec3d(n.x, n.y, 1.0);
                        const double m = std::hypot(l[0], l[1]);
                        if (m > 0)
                            out = cv::Vec4f(float(l[0] / m), float(l[1] / m), float(l[2] / m), 1);
                    }
                    geo.line.at<cv::Vec4f>(y, x) = out;
                }
        });
        geo.cells.create(s.grid_h, s.grid_w, CV_32FC2);
        for (int v = 0; v < s.grid_h; ++v)
            for (int u = 0; u < s.grid_w; ++u) {
                const cv::Point2d q(s.region.x + s.block * u + 0.5 * (s.block - 1),
                                    s.region.y + s.block * v + 0.5 * (s.block - 1));
                const cv::Point2d n = geometry::undistort_point(P, q);
                const cv::Vec3d k = P.K * cv::Vec3d(n.x, n.y, 1.0);
                geo.cells.at<cv::Vec2f>(v, u) = cv::Vec2f(float(k[0]), float(k[1]));
            }
        return geo;
    }
    // fsi-local: coarse psp coordinates of both axes.
    if (sp.coarse.frames.size() != s.coarse.files.size())
        throw Error("fsi: the coarse frames are missing");
    const decode::DecodeResult cr =
        decode::decode(s.coarse, sp.coarse, prm.coarse, decode::Device::CpuRef);
    const cv::Mat cx = cr.proj_x, cy = cr.proj_y, reason = cr.reason;
    if (cx.size() != sp.size || cy.size() != sp.size)
        throw Error("fsi: the coarse decode gave no coordinates of both axes");
    geo.coarse.create(Hc, Wc, CV_32FC2);
    const geometry::Triangulator tri(calib);
    const float b = float(s.block), c = 0.5f * float(s.block - 1);
    cv::parallel_for_(cv::Range(0, Hc), [&](const cv::Range &r) {
        for (int y = r.start; y < r.end; ++y)
            for (int x = 0; x < Wc; ++x) {
                const float px = cx.at<float>(y, x), py = cy.at<float>(y, x);
                cv::Vec4f out(0, 0, 0, 0);
                cv::Vec2f co(kNaN, kNaN);
                cv::Point3d X;
                if (std::isfinite(px) && std::isfinite(py) &&
                    tri.from_point(cv::Point2d(x, y), cv::Point2d(px, py), X)) {
                    co = cv::Vec2f((px - float(s.region.x) - c) / b,
                                   (py - float(s.region.y) - c) / b);
                    // The epipolar curve near the coarse point, as the line through the
                    // projections of two points of the camera ray 2 mm either side of X.
                    const cv::Vec3d d = cv::normalize(cv::Vec3d(X.x, X.y, X.z));
                    cv::Point2d q[2];
                    bool ok = true;
                    for (int k = 0; k < 2; ++k) {
                        const cv::Vec3d Xk = cv::Vec3d(X.x, X.y, X.z) + (k ? 2.0 : -2.0) * d;
                        const cv::Vec3d Xp = calib.R * Xk + calib.T;
                        q[k] = geometry::project_point(P, cv::Point3d(Xp[0], Xp[1], Xp[2]));
                        ok = ok && std::isfinite(q[k].x) && std::isfinite(q[k].y);
                    }
                    const double ex = q[1].x - q[0].x, ey = q[1].y - q[0].y;
                    const double m = std::hypot(ex, ey);
                    if (ok && m > 1e-9) {
                        const double a = -ey / m, bb = ex / m;
                        out = cv::Vec4f(float(a), float(bb), float(-(a * q[0].x + bb * q[0].y)), 1);
                    }
                }
                geo.line.at<cv::Vec4f>(y, x) = out;
                geo.coarse.at<cv::Vec2f>(y, x) = co;
            }
    });
    if (coarse_x)
        *coarse_x = cx;
    if (coarse_y)
        *coarse_y = cy;
    if (coarse_reason)
        *coarse_reason = reason;
    return geo;
}

// ---- decode
// --------------------------------------------------------------------------------------

FsiResult decode(const FsiSet &s, const Spectra &sp, const geometry::Calibration &calib,
                 const FsiParams &prm, decode::Device device, const Progress &progress) {
    if (sp.planes != s.planes() || sp.pixels() == 0)
        throw Error("fsi: the coefficients do not belong to this pattern set");
    if (calib.camera.width != sp.size.width || calib.camera.height != sp.size.height)
        throw Error("calibration: camera is " + std::to_string(calib.camera.width) + "x" +
                    std::to_string(calib.camera.height) + " but the frames are " +
                    std::to_string(sp.size.width) + "x" + std::to_string(sp.size.height));
    if (calib.projector.width != s.width || calib.projector.height != s.height)
        throw Error("calibration: projector is " + std::to_string(calib.projector.width) + "x" +
                    std::to_string(calib.projector.height) + " but the patterns are " +
                    std::to_string(s.width) + "x" + std::to_string(s.height));
    if (!(prm.epipolar_band > 0) || prm.window < 1 || prm.window > 8)
        throw Error("fsi: epipolar band must be > 0 and window 1..8");
    FsiResult res;
    const int Wc = sp.size.width, Hc = sp.size.height;
    core::Stopwatch sw;
    cv::Mat coarse_reason;
    const PixelGeometry geo =
        pixel_geometry(s, sp, calib, prm, &res.coarse_x, &res.coarse_y, &coarse_reason);
    res.times.add(s.method == Method::Local ? "coarse+epipolar" : "epipolar", sw.elapsed_ms());

    sw.reset();
    std::vector<Spot> spots;
    bool done = false;
    if (device != decode::Device::CpuRef) {
        std::string why;
        done = transform_opencl(s, sp, geo, prm, spots, &why, progress);
        res.device = done ? why : "cpu-ref (" + why + ")";
        if (!done && device == decode::Device::OpenCL)
            throw Error("fsi: OpenCL requested but unusable: " + why);
    }
    if (!done) {
        transform_reference(s, sp, geo, prm, spots, progress);
        if (res.device.empty())
            res.device = "cpu-ref";
    }
    res.times.add("transform+search", sw.elapsed_ms());

    sw.reset();
    const double fs = sp.bits == 16 ? 65535.0 : 255.0;
    res.proj_x.create(Hc, Wc, CV_32F);
    res.proj_y.create(Hc, Wc, CV_32F);
    res.direct.create(Hc, Wc, CV_32F);
    res.global.create(Hc, Wc, CV_32F);
    res.peak.create(Hc, Wc, CV_32F);
    res.ratio.create(Hc, Wc, CV_32F);
    res.reason.create(Hc, Wc, CV_8U);
    const float b = float(s.block), c = 0.5f * float(s.block - 1);
    for (int y = 0; y < Hc; ++y)
        for (int x = 0; x < Wc; ++x) {
            const Spot &sp_ = spots[static_cast<size_t>(y) * Wc + x];
            uchar why = decode::kValid;
            if (!(sp_.total >= prm.shadow_level * fs))
                why = decode::kShadow;
            else if (!coarse_reason.empty() && coarse_reason.at<uchar>(y, x) != decode::kValid)
                why = coarse_reason.at<uchar>(y, x);
            else if (!sp_.found)
                why = decode::kOutsideProjector;
            else if (!(sp_.peak >= prm.min_peak * fs))
                why = decode::kLowModulation;
            const float global = sp_.total - sp_.direct;
            res.direct.at<float>(y, x) = sp_.found ? sp_.direct : 0.f;
            res.global.at<float>(y, x) = sp_.found ? global : sp_.total;
            res.peak.at<float>(y, x) = sp_.found ? sp_.peak : 0.f;
            res.ratio.at<float>(y, x) =
                sp_.found && global > 0 ? sp_.peak / global : (sp_.found ? kNaN : 0.f);
            res.reason.at<uchar>(y, x) = why;
            if (why == decode::kValid) {
                res.proj_x.at<float>(y, x) = float(s.region.x) + b * sp_.u + c;
                res.proj_y.at<float>(y, x) = float(s.region.y) + b * sp_.v + c;
            } else {
                res.proj_x.at<float>(y, x) = res.proj_y.at<float>(y, x) = kNaN;
            }
        }
    const geometry::Triangulator tri(calib);
    res.points = tri.triangulate(res.proj_x, res.proj_y);
    for (int y = 0; y < Hc; ++y)
        for (int x = 0; x < Wc; ++x)
            if (res.reason.at<uchar>(y, x) == decode::kValid &&
                !std::isfinite(res.points.at<cv::Vec3f>(y, x)[2]))
                res.reason.at<uchar>(y, x) = decode::kTriangulation;
    if (prm.outlier_mm > 0) {
        const cv::Mat limit(res.points.size(), CV_32F,
                            cv::Scalar(static_cast<float>(prm.outlier_mm)));
        decode::reject_depth_jumps(res.points, res.reason, limit);
        decode::reject_isolated(res.points, res.reason, limit, prm.coarse.speckle_size,
                                prm.coarse.speckle_radius);
    }
    for (int y = 0; y < Hc; ++y)
        for (int x = 0; x < Wc; ++x)
            if (res.reason.at<uchar>(y, x) != decode::kValid)
                res.proj_x.at<float>(y, x) = res.proj_y.at<float>(y, x) = kNaN;
    res.times.add("triangulate", sw.elapsed_ms());
    return res;
}

} // namespace fringe::fsi
