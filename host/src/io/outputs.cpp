// PLY, pictures and text outputs.
#include "io/outputs.hpp"

#include "core/error.hpp"
#include "io/atomic.hpp"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

namespace fringe::io {

size_t write_ply(const std::string &path, const cv::Mat &points, const cv::Mat &intensity,
                 const cv::Mat &quality) {
    CV_Assert(points.type() == CV_32FC3);
    size_t n = 0;
    for (int y = 0; y < points.rows; ++y)
        for (int x = 0; x < points.cols; ++x) {
            const auto &p = points.at<cv::Vec3f>(y, x);
            n += std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
        }
    std::ostringstream out;
    out << "ply\nformat binary_little_endian 1.0\ncomment fringe structured-light scan, "
           "millimetres, camera frame\nelement vertex "
        << n
        << "\nproperty float x\nproperty float y\nproperty float z\nproperty float u\n"
           "property float v\nproperty uchar red\n"
           "property uchar green\nproperty uchar blue\nproperty float intensity\n"
           "property float quality\nend_header\n";
    std::string buf = out.str();
    buf.reserve(buf.size() + n * 31);
    auto put_f = [&](float v) {
        char b[4];
        std::memcpy(b, &v, 4); // little-endian hosts only (x86, ARM Linux)
        buf.insert(buf.end(), b, b + 4);
    };
    for (int y = 0; y < points.rows; ++y)
        for (int x = 0; x < points.cols; ++x) {
            const auto &p = points.at<cv::Vec3f>(y, x);
            if (!(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2])))
                continue;
            const float in = intensity.empty() ? 1.0f : intensity.at<float>(y, x);
            const float q = quality.empty() ? 1.0f : quality.at<float>(y, x);
            put_f(p[0]);
            put_f(p[1]);
            put_f(p[2]);
            put_f(static_cast<float>(x)); // the camera pixel of the point
            put_f(static_cast<float>(y));
            const auto g = static_cast<char>(
                static_cast<unsigned char>(std::lround(std::fmin(1.0, std::fmax(0.0, in)) * 255)));
            buf.push_back(g);
            buf.push_back(g);
            buf.push_back(g);
            put_f(in);
            put_f(q);
        }
    write_file(path, buf); // checked to the close, renamed into place
    return n;
}

void write_scaled_png(const std::string &path, const cv::Mat &value, double lo, double hi) {
    cv::Mat out(value.size(), CV_8U, cv::Scalar(0));
    const double span = hi > lo ? hi - lo : 1.0;
    for (int y = 0; y < value.rows; ++y)
        for (int x = 0; x < value.cols; ++x) {
            const float v = value.at<float>(y, x);
            if (std::isfinite(v))
                out.at<unsigned char>(y, x) = static_cast<unsigned char>(
                    std::lround(std::fmin(255.0, std::fmax(0.0, (v - lo) / span * 255.0))));
        }
    write_image(path, out);
}

cv::Vec2d write_depth_pictures(const std::string &dir, const cv::Mat &depth) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (int y = 0; y < depth.rows; ++y)
        for (int x = 0; x < depth.cols; ++x) {
            const float v = depth.at<float>(y, x);
            if (std::isfinite(v)) {
                lo = std::fmin(lo, v);
                hi = std::fmax(hi, v);
            }
        }
    if (!(lo <= hi))
        lo = hi = 0;
    const std::string base = (std::filesystem::path(dir) / "depth").string();
    cv::Mat gray(depth.size(), CV_8U, cv::Scalar(0)), mask(depth.size(), CV_8U, cv::Scalar(0));
    cv::Mat d16(depth.size(), CV_16U, cv::Scalar(0));
    const double span = hi > lo ? hi - lo : 1.0;
    for (int y = 0; y < depth.rows; ++y)
        for (int x = 0; x < depth.cols; ++x) {
            const float v = depth.at<float>(y, x);
            if (!std::isfinite(v))
                continue;
            // Near is warm: 255 at the nearest point.
            gray.at<unsigned char>(y, x) =
                static_cast<unsigned char>(std::lround(255.0 - (v - lo) / span * 254.0));
            mask.at<unsigned char>(y, x) = 255;
            d16.at<unsigned short>(y, x) = static_cast<unsigned short>(
                std::lround(std::fmin(65535.0, std::fmax(1.0, v * 10.0))));
        }
    cv::Mat colour;
    cv::applyColorMap(gray, colour, cv::COLORMAP_TURBO);
    colour.setTo(cv::Scalar(0, 0, 0), mask == 0);
    write_image(base + ".png", colour);
    write_image(base + "16.png", d16);
    write_image(base + ".tiff", depth);
    return {lo, hi};
}

void write_reason_png(const std::string &path, const cv::Mat &reason) {
    static const cv::Vec3b kColours[] = {
        {255, 255, 255}, // 0 valid: white
        {40, 40, 40},    // 1 shadow / no signal: dark gray
        {255, 0, 0},     // 2 low modulation: blue
        {0, 0, 255},     // 3 saturated: red
        {0, 255, 255},   // 4 unwrap inconsistent: yellow
        {255, 0, 255},   // 5 code ambiguous: magenta
        {0, 128, 255},   // 6 outside the projector: orange
        {128, 128, 0},   // 7 no phase anchor: teal
        {0, 255, 0},     // 8 triangulation failed: green
        {128, 0, 128},   // 9 depth outlier: purple
        {0, 0, 128},     // 10 mixed pixel: dark red
        {255, 255, 0},   // 11 ray gap: cyan
        {160, 160, 255}, // 12 isolated: pink
    };
    cv::Mat out(reason.size(), CV_8UC3);
    for (int y = 0; y < reason.rows; ++y)
        for (int x = 0; x < reason.cols; ++x) {
            const unsigned r = reason.at<unsigned char>(y, x);
            out.at<cv::Vec3b>(y, x) =
                r < sizeof kColours / sizeof kColours[0] ? kColours[r] : cv::Vec3b(128, 128, 128);
        }
    write_image(path, out);
}

void write_text(const std::string &path, const std::string &text) {
    write_file(path, text);
}

} // namespace fringe::io
