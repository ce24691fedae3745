// Projector response measurement and storage.
#include "calib/response.hpp"

#include "core/error.hpp"
#include "geometry/calibration.hpp"
#include "io/outputs.hpp"

#include <opencv2/core.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

namespace fringe::calib {

std::vector<double> monotone_interpolate(const std::vector<double> &xs,
                                         const std::vector<double> &ys, int n) {
    const size_t m = xs.size();
    if (m < 2 || ys.size() != m)
        throw Error("monotone_interpolate: need two or more points");
    std::vector<double> d(m - 1), t(m);
    for (size_t i = 0; i + 1 < m; ++i)
        d[i] = (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i]);
    t[0] = d[0];
    t[m - 1] = d[m - 2];
    for (size_t i = 1; i + 1 < m; ++i)
        t[i] = d[i - 1] * d[i] <= 0 ? 0.0 : (d[i - 1] + d[i]) / 2;
    for (size_t i = 0; i + 1 < m; ++i) {
        if (d[i] == 0) {
            t[i] = t[i + 1] = 0;
            continue;
        }
        const double a = t[i] / d[i], b = t[i + 1] / d[i], s = a * a + b * b;
        if (s > 9) {
            const double k = 3 / std::sqrt(s);
            t[i] = k * a * d[i];
            t[i + 1] = k * b * d[i];
        }
    }
    std::vector<double> out(static_cast<size_t>(n));
    size_t seg = 0;
    for (int v = 0; v < n; ++v) {
        const double x = v;
        while (seg + 2 < m && x > xs[seg + 1])
            ++seg;
        const double h = xs[seg + 1] - xs[seg];
        const double u = std::clamp((x - xs[seg]) / h, 0.0, 1.0);
        const double h00 = (1 + 2 * u) * (1 - u) * (1 - u), h10 = u * (1 - u) * (1 - u);
        const double h01 = u * u * (3 - 2 * u), h11 = u * u * (u - 1);
        out[static_cast<size_t>(v)] =
            h00 * ys[seg] + h10 * h * t[seg] + h01 * ys[seg + 1] + h11 * h * t[seg + 1];
    }
    return out;
}

ResponseResult measure_response(const ResponseSet &set, const io::FrameStack &frames,
                                const std::string &where, const ResponseParams &p) {
    const size_t n = set.levels.size();
    if (frames.frames.size() != n)
        throw Error(where + ": " + std::to_string(frames.frames.size()) + " frames for a ramp of " +
                    std::to_string(n) + " levels");
    if (n < 2 || set.levels.front() != 0 || set.levels.back() != 255)
        throw Error(where + ": the ramp must run from 0 to 255");
    const double full = frames.full_scale();
    std::vector<cv::Mat> f(n);
    for (size_t i = 0; i < n; ++i)
        frames.frames[i].convertTo(f[i], CV_64F);
    const cv::Mat &black = f.front(), &white = f.back();
    cv::Mat peak = f[0].clone();
    for (size_t i = 1; i < n; ++i)
        peak = cv::max(peak, f[i]);
    const cv::Mat mask = (white - black > p.min_span * full) & (peak < full - 0.5);
    ResponseResult r;
    r.pixels = cv::countNonZero(mask);
    if (r.pixels < p.min_pixels)
        throw Error(where + ": only " + std::to_string(r.pixels) +
                    " pixels see the projector with contrast (white - black above " +
                    cv::format("%.0f", p.min_span * full) + " DN, never saturated); need " +
                    std::to_string(p.min_pixels) +
                    ": check exposure and that the projector lights the target");
    cv::Mat m;
    mask.convertTo(m, CV_64F, 1.0 / 255);
    const double s0 = cv::sum(black.mul(m))[0];
    const double span = cv::sum(white.mul(m))[0] - s0;
    std::vector<double> xs, ys;
    for (size_t i = 0; i < n; ++i) {
        const double e = (cv::sum(f[i].mul(m))[0] - s0) / span;
        xs.push_back(set.levels[i]);
        ys.push_back(e);
    }
    // Noise can make neighbouring levels cross; the response of a projector does not decrease.
    for (size_t i = 1; i < n; ++i)
        ys[i] = std::max(ys[i], ys[i - 1]);
    if (!(ys.back() > ys.front()))
        throw Error(where + ": the frames do not get brighter along the ramp");
    r.measured = ys;
    r.table = monotone_interpolate(xs, ys, 256);
    for (size_t i = 1; i < r.table.size(); ++i)
        r.table[i] = std::max(r.table[i], r.table[i - 1]);
    // Power-law fit e = (v/255)^g over the levels with 5..95 % light (log-log least squares
    // through the origin).
    double sxy = 0, sxx = 0;
    for (size_t i = 0; i < n; ++i)
        if (ys[i] > 0.05 && ys[i] < 0.95 && xs[i] > 0) {
            const double lx = std::log(xs[i] / 255.0), ly = std::log(ys[i]);
            sxy += lx * ly;
            sxx += lx * lx;
        }
    r.gamma_fit = sxx > 0 ? sxy / sxx : 0;
    return r;
}

void write_response(const std::vector<double> &table, const std::string &path) {
    if (table.size() != 256)
        throw Error(path + ": a response table has 256 entries");
    std::string text;
    char line[64];
    for (double v : table) {
        std::snprintf(line, sizeof line, "%.9g\n", v);
        text += line;
    }
    io::write_text(path, text);
}

// One YAML document: the calibration's nodes and projector_response, written whole (a second
// document appended to the file would be invisible to FileStorage's root().keys()).
void add_response_to_calibration(const std::vector<double> &table, const std::string &calib_path) {
    if (table.size() != 256)
        throw Error(calib_path + ": a response table has 256 entries");
    const geometry::Calibration c = geometry::load_calibration(calib_path);
    std::string text;
    try {
        text = geometry::calibration_yaml(c, [&](cv::FileStorage &fs) {
            fs << "projector_response" << cv::Mat(table).reshape(1, 1);
        });
    } catch (const cv::Exception &e) {
        throw Error(calib_path + ": cannot add projector_response (" + e.msg + ")");
    }
    io::write_text(calib_path, text);
}

std::vector<double> load_calibration_response(const std::string &calib_path) {
    cv::FileStorage fs;
    try {
        if (!fs.open(calib_path, cv::FileStorage::READ))
            throw Error(calib_path + ": cannot open the calibration file");
        const cv::FileNode n = fs["projector_response"];
        if (n.empty())
            return {};
        cv::Mat m;
        n >> m;
        if (m.total() != 256 || m.channels() != 1)
            throw Error(calib_path + ": node projector_response must hold 256 numbers");
        m.convertTo(m, CV_64F);
        std::vector<double> v(m.begin<double>(), m.end<double>());
        for (size_t i = 0; i < v.size(); ++i)
            if (!std::isfinite(v[i]) || (i && v[i] < v[i - 1]))
                throw Error(calib_path +
                            ": node projector_response is not finite and "
                            "non-decreasing at entry " +
                            std::to_string(i));
        return v;
    } catch (const cv::Exception &e) {
        throw Error(calib_path + ": unreadable projector_response (" + e.msg + ")");
    }
}

} // namespace fringe::calib
