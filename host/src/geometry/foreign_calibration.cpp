// Foreign calibration files: node by node into our Calibration, with the same checks as ours.
#include "geometry/foreign_calibration.hpp"

#include "core/error.hpp"
#include "io/bounded_read.hpp"

#include <opencv2/core/persistence.hpp>

#include <cmath>

namespace fringe::geometry {

namespace {

std::vector<double> read_numbers(const cv::FileStorage &fs, const std::string &file,
                                 const char *name, size_t count) {
    const cv::FileNode n = fs[name];
    if (n.empty() || n.isNone())
        throw Error(file + ": missing node '" + name + "'");
    std::vector<double> out;
    if (n.isSeq()) {
        for (auto it = n.begin(); it != n.end(); ++it) {
            if (!(*it).isReal() && !(*it).isInt())
                throw Error(file + ": node '" + name + "' must hold numbers only");
            out.push_back(static_cast<double>(*it));
        }
    } else if (n.isMap()) {
        cv::Mat m;
        try {
            n >> m;
        } catch (const cv::Exception &e) {
            throw Error(file + ": node '" + name + "' is not a valid matrix (" + e.msg + ")");
        }
        if (m.channels() != 1)
            throw Error(file + ": node '" + name + "' must have one channel");
        cv::Mat d;
        m.convertTo(d, CV_64F);
        out.assign(d.begin<double>(), d.end<double>());
    } else {
        throw Error(file + ": node '" + name + "' must be a matrix");
    }
    if (out.size() != count)
        throw Error(file + ": node '" + name + "' must have " + std::to_string(count) +
                    " elements, got " + std::to_string(out.size()));
    for (double v : out)
        if (!std::isfinite(v))
            throw Error(file + ": node '" + name + "' holds a non-finite value (NaN or Inf)");
    return out;
}

cv::Matx33d mat33(const std::vector<double> &v) {
    cv::Matx33d m;
    for (int i = 0; i < 9; ++i)
        m.val[i] = v[static_cast<size_t>(i)];
    return m;
}

cv::Vec<double, 5> dist5(const std::vector<double> &v) {
    cv::Vec<double, 5> d;
    for (int i = 0; i < 5; ++i)
        d[i] = v[static_cast<size_t>(i)];
    return d;
}

} // namespace

Calibration read_slmaster_calibration(const std::string &path, int projector_width,
                                      int projector_height) {
    const std::string text = io::read_bounded_text(path, "calibration file");
    cv::FileStorage fs;
    try {
        if (!fs.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY |
                               cv::FileStorage::FORMAT_AUTO))
            throw Error(path + ": not a readable OpenCV FileStorage file");
    } catch (const cv::Exception &e) {
        throw Error(path + ": not a readable OpenCV FileStorage file (" + e.msg + ")");
    }
    Calibration c;
    const auto size = read_numbers(fs, path, "S", 2);
    for (double v : size)
        if (v != std::floor(v) || v < 1 || v > 100000)
            throw Error(path + ": node 'S' must hold the camera width and height in pixels");
    c.camera.width = static_cast<int>(size[0]);
    c.camera.height = static_cast<int>(size[1]);
    c.camera.K = mat33(read_numbers(fs, path, "M1", 9));
    c.camera.dist = dist5(read_numbers(fs, path, "D1", 5));
    c.projector.width = projector_width;
    c.projector.height = projector_height;
    c.projector.K = mat33(read_numbers(fs, path, "M4", 9));
    c.projector.dist = dist5(read_numbers(fs, path, "D4", 5));
    c.R = mat33(read_numbers(fs, path, "Rlp", 9));
    const auto t = read_numbers(fs, path, "Tlp", 3);
    c.T = cv::Vec3d(t[0], t[1], t[2]);
    validate_calibration(c, path);
    return c;
}

} // namespace fringe::geometry
