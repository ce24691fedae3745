// Triangulation: camera ray against a projector column/row surface (Newton-refined for projector
// distortion) or against a projector ray (closest approach).
#include "geometry/triangulate.hpp"

#include "core/error.hpp"

#include <opencv2/core/utility.hpp>

#include <algorithm>

#include <cmath>
#include <limits>

namespace fringe::geometry {

Triangulator::Triangulator(const Calibration &calib) : calib_(calib) {
    validate_calibration(calib_, "triangulator");
    const int w = calib_.camera.width, h = calib_.camera.height;
    rays_.create(h, w, CV_64FC3);
    cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &r) {
        for (int y = r.start; y < r.end; ++y) {
            auto *row = rays_.ptr<cv::Vec3d>(y);
            for (int x = 0; x < w; ++x) {
                cv::Point2d n = undistort_point(calib_.camera, {double(x), double(y)});
                row[x] = cv::Vec3d(n.x, n.y, 1.0);
            }
        }
    });
}

// Undistorted camera ray (z = 1) of a camera pixel; precomputed for integer pixels.
static cv::Vec3d camera_ray(const Calibration &calib, const cv::Mat &rays, cv::Point2d px) {
    const int ix = static_cast<int>(px.x), iy = static_cast<int>(px.y);
    if (px.x == ix && px.y == iy && ix >= 0 && iy >= 0 && ix < rays.cols && iy < rays.rows)
        return rays.at<cv::Vec3d>(iy, ix);
    cv::Point2d n = undistort_point(calib.camera, px);
    return {n.x, n.y, 1.0};
}

// Solves for depth s along the camera ray X = s d such that the distorted projector pixel
// coordinate `axis` (0: x, 1: y) of X equals `value`.
static bool solve_coordinate(const Calibration &c, const cv::Vec3d &d, double value, int axis,
                             cv::Point3d &out) {
    if (!std::isfinite(value) || !std::isfinite(d[0]) || !std::isfinite(d[1]))
        return false;
    const Intrinsics &P = c.projector;
    const cv::Vec3d a = c.R * d; // X_p(s) = s a + T
    const cv::Vec3d &T = c.T;
    const double f = P.K(axis, axis), cc = P.K(axis, 2);
    // Plane solution of the undistorted model: (s a_i + T_i) = n (s a_z + T_z).
    const double n0 = (value - cc) / f;
    double den = a[axis] - n0 * a[2];
    if (std::fabs(den) < 1e-12 * cv::norm(a))
        return false;
    double s = (n0 * T[2] - T[axis]) / den;
    if (!std::isfinite(s) || s <= 0)
        s = 1.0; // a ray that misses the undistorted plane may still meet the true surface
    bool converged = false;
    for (int it = 0; it < 30; ++it) {
        const double zp = s * a[2] + T[2];
        if (!(zp > 0))
            return false;
        const double xn = (s * a[0] + T[0]) / zp, yn = (s * a[1] + T[1]) / zp;
        double J[4];
        cv::Point2d dn = distort_normalised(P, {xn, yn}, J);
        const double r = f * (axis == 0 ? dn.x : dn.y) + cc - value;
        // d(xn)/ds and d(yn)/ds
        const double dxn = (a[0] * T[2] - a[2] * T[0]) / (zp * zp);
        const double dyn = (a[1] * T[2] - a[2] * T[1]) / (zp * zp);
        const double g = f * (axis == 0 ? J[0] * dxn + J[1] * dyn : J[2] * dxn + J[3] * dyn);
        if (!std::isfinite(g) || std::fabs(g) < 1e-300)
            return false;
        double step = r / g;
        // Keep the camera depth positive while iterating.
        double ns = s - step;
        if (ns <= 0)
            ns = 0.5 * s;
        s = ns;
        if (!std::isfinite(s) || s > 1e7)
            return false; // beyond 10 km: the ray runs parallel to the surface
        if (std::fabs(r) < 1e-10 || std::fabs(step) < 1e-13 * s) {
            converged = true;
            break;
        }
    }
    if (!converged)
        return false;
    const double zp = s * a[2] + T[2];
    if (!(s > 0) || !(zp > 0))
        return false;
    // Final check in pixels.
    cv::Point2d chk = project_point(P, {s * a[0] + T[0], s * a[1] + T[1], zp});
    if (std::fabs((axis == 0 ? chk.x : chk.y) - value) > 1e-6)
        return false;
    out = {s * d[0], s * d[1], s * d[2]};
    return true;
}

bool Triangulator::from_column(cv::Point2d cam_px, double proj_x, cv::Point3d &out) const {
    return solve_coordinate(calib_, camera_ray(calib_, rays_, cam_px), proj_x, 0, out);
}

bool Triangulator::from_row(cv::Point2d cam_px, double proj_y, cv::Point3d &out) const {
    return solve_coordinate(calib_, camera_ray(calib_, rays_, cam_px), proj_y, 1, out);
}

// The epipolar line of camera ray `ray` in the undistorted projector image, as homogeneous line
// coefficients in projector pixels: l = K_p^-T [T]x R d, a pixel q on it has l . (q, 1) = 0.
cv::Vec3d Triangulator::epipolar_line(const cv::Vec3d &ray) const {
    const cv::Vec3d &T = calib_.T;
    const cv::Vec3d a = calib_.R * ray;
    const cv::Vec3d n = T.cross(a); // normal of the plane through both centres and the ray
    return calib_.projector.K.inv().t() * n;
}

// Distance of undistorted projector pixel (normalised coordinates `pn`) from line `l`.
static double line_distance(const Intrinsics &P, const cv::Vec3d &l, cv::Point2d pn) {
    const cv::Vec3d q = P.K * cv::Vec3d(pn.x, pn.y, 1.0);
    const double h = std::hypot(l[0], l[1]);
    if (!(h > 0))
        return std::numeric_limits<double>::quiet_NaN();
    return std::fabs(l.dot(q / q[2])) / h;
}

double Triangulator::epipolar_distance(cv::Point2d cam_px, cv::Point2d proj_px) const {
    const cv::Vec3d d = camera_ray(calib_, rays_, cam_px);
    const cv::Point2d pn = undistort_point(calib_.projector, proj_px);
    if (!std::isfinite(d[0]) || !std::isfinite(d[1]) || !std::isfinite(pn.x) ||
        !std::isfinite(pn.y))
        return std::numeric_limits<double>::quiet_NaN();
    return line_distance(calib_.projector, epipolar_line(d), pn);
}

bool Triangulator::from_point(cv::Point2d cam_px, cv::Point2d proj_px, cv::Point3d &out,
                              double *gap, double *epipolar_px) const {
    const cv::Vec3d d = camera_ray(calib_, rays_, cam_px);
    const cv::Point2d pn = undistort_point(calib_.projector, proj_px);
    if (epipolar_px)
        *epipolar_px = std::numeric_limits<double>::quiet_NaN();
    if (!std::isfinite(d[0]) || !std::isfinite(d[1]) || !std::isfinite(pn.x) ||
        !std::isfinite(pn.y))
        return false;
    if (epipolar_px)
        *epipolar_px = line_distance(calib_.projector, epipolar_line(d), pn);
    // Projector ray in the camera frame: C + t e.
    const cv::Vec3d e = calib_.R.t() * cv::Vec3d(pn.x, pn.y, 1.0);
    const cv::Vec3d C = -(calib_.R.t() * calib_.T);
    // Minimise |s d - (C + t e)|^2.
    const double dd = d.dot(d), ee = e.dot(e), de = d.dot(e);
    const double dc = d.dot(C), ec = e.dot(C);
    const double den = dd * ee - de * de;
    if (!(den > 1e-12 * dd * ee))
        return false; // parallel rays
    const double s = (dc * ee - de * ec) / den;
    const double t = (dc * de - dd * ec) / den;
    if (!(s > 0) || !(t > 0))
        return false; // behind the camera or the projector
    const cv::Vec3d p1 = s * d, p2 = C + t * e;
    const cv::Vec3d m = 0.5 * (p1 + p2);
    out = {m[0], m[1], m[2]};
    if (gap)
        *gap = cv::norm(p1 - p2);
    return true;
}

cv::Mat Triangulator::triangulate(const cv::Mat &proj_x, const cv::Mat &proj_y,
                                  cv::Mat *ray_gap_px) const {
    const cv::Size cam(calib_.camera.width, calib_.camera.height);
    auto check = [&](const cv::Mat &m, const char *name) {
        if (m.empty())
            return;
        if (m.type() != CV_32FC1)
            throw Error(std::string("triangulate: ") + name + " must be CV_32F, one channel");
        if (m.size() != cam)
            throw Error(std::string("triangulate: ") + name + " is " + std::to_string(m.cols) +
                        "x" + std::to_string(m.rows) + ", the camera is " +
                        std::to_string(cam.width) + "x" + std::to_string(cam.height));
    };
    check(proj_x, "proj_x");
    check(proj_y, "proj_y");
    if (proj_x.empty() && proj_y.empty())
        throw Error("triangulate: neither proj_x nor proj_y given");
    cv::Mat out(cam, CV_32FC3);
    const float fnan = std::numeric_limits<float>::quiet_NaN();
    const bool want_gap = ray_gap_px && !proj_x.empty() && !proj_y.empty();
    if (ray_gap_px)
        ray_gap_px->release();
    if (want_gap)
        ray_gap_px->create(cam, CV_32F);
    cv::parallel_for_(cv::Range(0, cam.height), [&](const cv::Range &r) {
        for (int y = r.start; y < r.end; ++y) {
            const float *px = proj_x.empty() ? nullptr : proj_x.ptr<float>(y);
            const float *py = proj_y.empty() ? nullptr : proj_y.ptr<float>(y);
            auto *o = out.ptr<cv::Vec3f>(y);
            float *g = want_gap ? ray_gap_px->ptr<float>(y) : nullptr;
            for (int x = 0; x < cam.width; ++x) {
                cv::Point3d X;
                bool ok = false;
                const cv::Point2d c(x, y);
                if (px && py) {
                    double e = std::numeric_limits<double>::quiet_NaN();
                    if (std::isfinite(px[x]) && std::isfinite(py[x]))
                        ok = from_point(c, {px[x], py[x]}, X, nullptr, &e);
                    if (g)
                        g[x] = static_cast<float>(e);
                } else if (px) {
                    if (std::isfinite(px[x]))
                        ok = from_column(c, px[x], X);
                } else if (std::isfinite(py[x])) {
                    ok = from_row(c, py[x], X);
                }
                o[x] = ok ? cv::Vec3f(float(X.x), float(X.y), float(X.z))
                          : cv::Vec3f(fnan, fnan, fnan);
            }
        }
    });
    return out;
}

// d(projector coordinate)/d(depth) along camera ray `d` (z = 1) at depth s, pinhole model:
// X_p = s R d + T, n_i = X_p,i / X_p,z, c_i = f_i n_i + c0_i.
static void coordinate_rates(const Calibration &c, const cv::Vec3d &d, double s, double &rx,
                             double &ry) {
    const cv::Vec3d a = c.R * d;
    const cv::Vec3d &T = c.T;
    const double zp = s * a[2] + T[2];
    const double z2 = zp * zp;
    rx = c.projector.K(0, 0) * (a[0] * T[2] - a[2] * T[0]) / z2;
    ry = c.projector.K(1, 1) * (a[1] * T[2] - a[2] * T[1]) / z2;
}

cv::Mat Triangulator::depth_per_projector_pixel(const cv::Mat &points, bool x, bool y) const {
    CV_Assert(points.type() == CV_32FC3 && points.size() == rays_.size() && (x || y));
    cv::Mat out(points.size(), CV_32F);
    const float inf = std::numeric_limits<float>::infinity();
    const float fnan = std::numeric_limits<float>::quiet_NaN();
    cv::parallel_for_(cv::Range(0, points.rows), [&](const cv::Range &r) {
        for (int v = r.start; v < r.end; ++v) {
            const auto *p = points.ptr<cv::Vec3f>(v);
            const auto *ray = rays_.ptr<cv::Vec3d>(v);
            auto *o = out.ptr<float>(v);
            for (int u = 0; u < points.cols; ++u) {
                if (!std::isfinite(p[u][2])) {
                    o[u] = fnan;
                    continue;
                }
                double rx, ry;
                coordinate_rates(calib_, ray[u], p[u][2], rx, ry); // depth = s (ray z = 1)
                const double rate = x && y ? std::hypot(rx, ry) : std::fabs(x ? rx : ry);
                o[u] = rate > 0 ? static_cast<float>(1.0 / rate) : inf;
            }
        }
    });
    return out;
}

double AxisSensitivity::fraction(bool y) const {
    const double h = std::hypot(rate_x, rate_y);
    return h > 0 ? std::fabs(y ? rate_y : rate_x) / h : 0.0;
}

double AxisSensitivity::mm_per_pixel(bool y) const {
    const double r = std::fabs(y ? rate_y : rate_x);
    return r > 0 ? 1.0 / r : std::numeric_limits<double>::infinity();
}

AxisSensitivity axis_sensitivity(const Calibration &c) {
    const Intrinsics &C = c.camera;
    const cv::Point2d n = undistort_point(C, {C.K(0, 2), C.K(1, 2)});
    const cv::Vec3d d(n.x, n.y, 1.0);
    // Closest approach of the camera axis s d and the projector axis O + t e (camera frame).
    const cv::Vec3d e = c.R.t() * cv::Vec3d(0, 0, 1);
    const cv::Vec3d O = -(c.R.t() * c.T);
    const double b = cv::norm(c.T);
    const double dd = d.dot(d), ee = e.dot(e), de = d.dot(e), dO = d.dot(O), eO = e.dot(O);
    const double den = dd * ee - de * de;
    double s = den > 1e-12 * dd * ee ? (dO * ee - de * eO) / den : 0.0;
    if (!std::isfinite(s))
        s = 0.0;
    AxisSensitivity a;
    a.depth_mm = std::max(100.0, std::min(std::max(s, 3.0 * b), 100.0 * b));
    coordinate_rates(c, d, a.depth_mm, a.rate_x, a.rate_y);
    return a;
}

} // namespace fringe::geometry
