// Calibration file I/O and validation, and the pinhole + Brown-Conrady camera model.
#include "geometry/calibration.hpp"

#include "core/error.hpp"
#include "io/bounded_read.hpp"
#include "io/outputs.hpp"

#include <opencv2/core/persistence.hpp>

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

namespace fringe::geometry {

namespace {

std::string fmt_double(double v) {
    std::ostringstream s;
    s.precision(10);
    s << v;
    return s.str();
}

bool all_finite(const double *v, int n) {
    for (int i = 0; i < n; ++i)
        if (!std::isfinite(v[i]))
            return false;
    return true;
}

int read_int(const cv::FileStorage &fs, const std::string &file, const char *name) {
    cv::FileNode n = fs[name];
    if (n.empty() || n.isNone())
        throw Error(file + ": missing node '" + name + "'");
    if (n.isReal()) {
        double v = static_cast<double>(n);
        if (!std::isfinite(v) || v != std::floor(v) || std::fabs(v) > 1e9)
            throw Error(file + ": node '" + name + "' must be an integer, got " + fmt_double(v));
        return static_cast<int>(v);
    }
    if (!n.isInt())
        throw Error(file + ": node '" + name + "' must be an integer");
    return static_cast<int>(n);
}

// Reads a matrix node (an !!opencv-matrix, or a plain sequence of numbers) with `count` elements;
// `shapes` names the accepted shapes for the message.
std::vector<double> read_matrix(const cv::FileStorage &fs, const std::string &file,
                                const char *name, int rows, int cols, bool allow_transpose) {
    cv::FileNode n = fs[name];
    if (n.empty() || n.isNone())
        throw Error(file + ": missing node '" + name + "'");
    const std::string want = std::to_string(rows) + "x" + std::to_string(cols);
    std::vector<double> out;
    if (n.isSeq()) {
        for (auto it = n.begin(); it != n.end(); ++it) {
            cv::FileNode e = *it;
            if (!e.isReal() && !e.isInt())
                throw Error(file + ": node '" + name + "' must hold numbers only");
            out.push_back(static_cast<double>(e));
        }
        if (static_cast<int>(out.size()) != rows * cols)
            throw Error(file + ": node '" + name + "' must have " + std::to_string(rows * cols) +
                        " elements (" + want + "), got " + std::to_string(out.size()));
    } else if (n.isMap()) {
        cv::Mat m;
        try {
            n >> m;
        } catch (const cv::Exception &e) {
            throw Error(file + ": node '" + name + "' is not a valid matrix (" + e.msg + ")");
        }
        if (m.empty())
            throw Error(file + ": node '" + name + "' is not a valid matrix (expected " + want +
                        ")");
        if (m.channels() != 1)
            throw Error(file + ": node '" + name + "' must have one channel");
        bool shape_ok = (m.rows == rows && m.cols == cols) ||
                        (allow_transpose && m.rows == cols && m.cols == rows);
        if (!shape_ok)
            throw Error(file + ": node '" + name + "' must be " + want + ", got " +
                        std::to_string(m.rows) + "x" + std::to_string(m.cols));
        cv::Mat d;
        m.convertTo(d, CV_64F);
        out.assign(d.begin<double>(), d.end<double>());
    } else {
        throw Error(file + ": node '" + name + "' must be a " + want + " matrix");
    }
    if (!all_finite(out.data(), static_cast<int>(out.size())))
        throw Error(file + ": node '" + name + "' holds a non-finite value (NaN or Inf)");
    return out;
}

void validate_intrinsics(const Intrinsics &in, const std::string &where, const char *dev) {
    const std::string d(dev);
    if (in.width <= 0 || in.height <= 0)
        throw Error(where + d + "_width/" + d + "_height must be positive, got " +
                    std::to_string(in.width) + "x" + std::to_string(in.height));
    if (in.width > 100000 || in.height > 100000)
        throw Error(where + d + "_width/" + d + "_height are implausibly large (" +
                    std::to_string(in.width) + "x" + std::to_string(in.height) + ")");
    const cv::Matx33d &K = in.K;
    if (!all_finite(K.val, 9))
        throw Error(where + d + "_matrix holds a non-finite value");
    if (!(K(0, 0) > 0) || !(K(1, 1) > 0))
        throw Error(where + d + "_matrix focal lengths must be positive, got fx=" +
                    fmt_double(K(0, 0)) + " fy=" + fmt_double(K(1, 1)));
    if (K(1, 0) != 0 || K(2, 0) != 0 || K(2, 1) != 0 || K(2, 2) != 1)
        throw Error(where + d + "_matrix must have the form [fx 0 cx; 0 fy cy; 0 0 1]");
    if (K(0, 1) != 0)
        throw Error(where + d + "_matrix has a skew term (" + fmt_double(K(0, 1)) +
                    "): not supported by the model");
    if (!all_finite(in.dist.val, 5))
        throw Error(where + d + "_distortion holds a non-finite value");
    for (int i = 0; i < 5; ++i)
        if (std::fabs(in.dist[i]) > 1e3)
            throw Error(where + d + "_distortion coefficient " + std::to_string(i) +
                        " is implausibly large (" + fmt_double(in.dist[i]) + ")");
}

// Distortion of undistorted normalised coordinates (x, y), and its Jacobian.
void distort(const cv::Vec<double, 5> &k, double x, double y, double &xd, double &yd, double J[4]) {
    const double k1 = k[0], k2 = k[1], p1 = k[2], p2 = k[3], k3 = k[4];
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
    if (J) {
        const double drad = k1 + r2 * (2 * k2 + 3 * k3 * r2); // d radial / d r2
        // d r2/dx = 2x, d r2/dy = 2y
        J[0] = radial + x * drad * 2 * x + 2 * p1 * y + p2 * 6 * x; // dxd/dx
        J[1] = x * drad * 2 * y + 2 * p1 * x + p2 * 2 * y;          // dxd/dy
        J[2] = y * drad * 2 * x + p1 * 2 * x + 2 * p2 * y;          // dyd/dx
        J[3] = radial + y * drad * 2 * y + p1 * 6 * y + 2 * p2 * x; // dyd/dy
    }
}

} // namespace

void validate_calibration(const Calibration &c, const std::string &where) {
    const std::string w = where.empty() ? std::string() : where + ": ";
    validate_intrinsics(c.camera, w, "camera");
    validate_intrinsics(c.projector, w, "projector");
    if (!all_finite(c.R.val, 9))
        throw Error(w + "R holds a non-finite value");
    cv::Matx33d RtR = c.R.t() * c.R;
    double err = cv::norm(RtR - cv::Matx33d::eye(), cv::NORM_INF);
    if (err > 1e-6)
        throw Error(w + "R is not orthonormal (max |R^T R - I| = " + fmt_double(err) + ")");
    if (cv::determinant(c.R) < 0)
        throw Error(w + "R is a reflection (determinant -1), not a rotation");
    if (!all_finite(c.T.val, 3))
        throw Error(w + "T holds a non-finite value");
    if (cv::norm(c.T) < 1e-9)
        throw Error(w + "T is zero: camera and projector centres coincide (no baseline)");
}

Calibration load_calibration(const std::string &path) {
    // Bounded, regular files only (a FIFO or /dev/zero is refused before anything is read).
    const std::string text = io::read_bounded_text(path, "calibration file");
    cv::FileStorage fs;
    try {
        if (!fs.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY |
                               cv::FileStorage::FORMAT_AUTO))
            throw Error(path + ": cannot open calibration file");
    } catch (const cv::Exception &e) {
        throw Error(path + ": not a readable OpenCV FileStorage file (" + e.msg + ")");
    }
    Calibration c;
    auto mat33 = [&](const char *name) {
        auto v = read_matrix(fs, path, name, 3, 3, false);
        cv::Matx33d m;
        for (int i = 0; i < 9; ++i)
            m.val[i] = v[static_cast<size_t>(i)];
        return m;
    };
    auto dist5 = [&](const char *name) {
        auto v = read_matrix(fs, path, name, 1, 5, true);
        cv::Vec<double, 5> d;
        for (int i = 0; i < 5; ++i)
            d[i] = v[static_cast<size_t>(i)];
        return d;
    };
    c.camera.width = read_int(fs, path, "camera_width");
    c.camera.height = read_int(fs, path, "camera_height");
    c.camera.K = mat33("camera_matrix");
    c.camera.dist = dist5("camera_distortion");
    c.projector.width = read_int(fs, path, "projector_width");
    c.projector.height = read_int(fs, path, "projector_height");
    c.projector.K = mat33("projector_matrix");
    c.projector.dist = dist5("projector_distortion");
    c.R = mat33("R");
    auto t = read_matrix(fs, path, "T", 3, 1, true);
    c.T = cv::Vec3d(t[0], t[1], t[2]);
    validate_calibration(c, path);
    return c;
}

std::string calibration_yaml(const Calibration &c,
                             const std::function<void(cv::FileStorage &)> &extra) {
    cv::FileStorage fs(".yml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
    fs << "camera_width" << c.camera.width << "camera_height" << c.camera.height;
    fs << "camera_matrix" << cv::Mat(c.camera.K);
    fs << "camera_distortion" << cv::Mat(c.camera.dist).reshape(1, 1);
    fs << "projector_width" << c.projector.width << "projector_height" << c.projector.height;
    fs << "projector_matrix" << cv::Mat(c.projector.K);
    fs << "projector_distortion" << cv::Mat(c.projector.dist).reshape(1, 1);
    fs << "R" << cv::Mat(c.R);
    fs << "T" << cv::Mat(c.T);
    if (extra)
        extra(fs);
    return fs.releaseAndGetString();
}

void save_calibration(const Calibration &c, const std::string &path) {
    std::string text;
    try {
        text = calibration_yaml(c);
    } catch (const cv::Exception &e) {
        throw Error(path + ": cannot write calibration file (" + e.msg + ")");
    }
    io::write_text(path, text);
}

cv::Point2d undistort_point(const Intrinsics &in, cv::Point2d pixel) {
    return undistort_point(in, pixel, {std::numeric_limits<double>::quiet_NaN(), 0.0});
}

cv::Point2d undistort_point(const Intrinsics &in, cv::Point2d pixel, cv::Point2d guess) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    if (!std::isfinite(pixel.x) || !std::isfinite(pixel.y))
        return {nan, nan};
    const double fx = in.K(0, 0), fy = in.K(1, 1), cx = in.K(0, 2), cy = in.K(1, 2);
    const double xd = (pixel.x - cx) / fx, yd = (pixel.y - cy) / fy;
    // Newton on distort(x, y) = (xd, yd). A root only counts where the model is
    // orientation-preserving (Jacobian determinant > 0): beyond the fold of a strong radial
    // term other, unphysical roots exist.
    auto newton = [&](double x, double y, cv::Point2d &out) {
        for (int i = 0; i < 50; ++i) {
            double ex, ey, J[4];
            distort(in.dist, x, y, ex, ey, J);
            const double rx = ex - xd, ry = ey - yd;
            const double det = J[0] * J[3] - J[1] * J[2];
            if (!(det > 1e-300))
                return false;
            if (std::fabs(rx * fx) < 1e-11 && std::fabs(ry * fy) < 1e-11) {
                out = {x, y};
                return true;
            }
            const double dx = (J[3] * rx - J[1] * ry) / det;
            const double dy = (-J[2] * rx + J[0] * ry) / det;
            x -= dx;
            y -= dy;
            if (!std::isfinite(x) || !std::isfinite(y))
                return false;
            if (std::fabs(dx) < 1e-16 * (1 + std::fabs(x)) &&
                std::fabs(dy) < 1e-16 * (1 + std::fabs(y))) {
                // Stalled at rounding level: accept when the residual is within 1e-9 px.
                distort(in.dist, x, y, ex, ey, J);
                if (std::fabs((ex - xd) * fx) < 1e-9 && std::fabs((ey - yd) * fy) < 1e-9 &&
                    J[0] * J[3] - J[1] * J[2] > 0) {
                    out = {x, y};
                    return true;
                }
                return false;
            }
        }
        return false;
    };
    cv::Point2d out;
    // A guess only speeds up the search near it: a root far from the guess may be another,
    // unphysical one of the polynomial, so that case takes the normal path.
    if (std::isfinite(guess.x) && std::isfinite(guess.y) && newton(guess.x, guess.y, out) &&
        std::fabs(out.x - guess.x) + std::fabs(out.y - guess.y) < 1e-2)
        return out;
    if (newton(xd, yd, out))
        return out;
    // Fallback: a few fixed-point steps (OpenCV's scheme) for a better start.
    double x = xd, y = yd;
    for (int i = 0; i < 20; ++i) {
        double ex, ey;
        distort(in.dist, x, y, ex, ey, nullptr);
        const double nx = x + (xd - ex), ny = y + (yd - ey);
        if (!std::isfinite(nx) || !std::isfinite(ny))
            break;
        x = nx;
        y = ny;
    }
    if (std::isfinite(x) && std::isfinite(y) && newton(x, y, out))
        return out;
    return {nan, nan}; // outside the invertible region of the distortion model
}

cv::Point2d project_point(const Intrinsics &in, const cv::Point3d &X) {
    if (!(X.z > 0)) {
        const double nan = std::numeric_limits<double>::quiet_NaN();
        return {nan, nan};
    }
    double xd, yd;
    distort(in.dist, X.x / X.z, X.y / X.z, xd, yd, nullptr);
    return {in.K(0, 0) * xd + in.K(0, 2), in.K(1, 1) * yd + in.K(1, 2)};
}

cv::Point2d distort_normalised(const Intrinsics &in, cv::Point2d xy, double *jacobian) {
    double xd, yd;
    distort(in.dist, xy.x, xy.y, xd, yd, jacobian);
    return {xd, yd};
}

cv::Point3d projector_centre(const Calibration &calib) {
    cv::Vec3d c = -(calib.R.t() * calib.T);
    return {c[0], c[1], c[2]};
}

} // namespace fringe::geometry
