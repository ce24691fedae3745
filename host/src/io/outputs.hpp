// Decoder outputs on disk: the PLY cloud, pictures for people and for machines, JSON reports.
#pragma once

#include <opencv2/core.hpp>

#include <string>

namespace fringe::io {

// Binary little-endian PLY of the finite points of `points` (CV_32FC3, mm). Vertex properties:
// float x y z, float u v (the camera pixel: column and row of the point in `points`), uchar red
// green blue (the gray intensity, for viewers), float intensity
// (0..1), float quality (modulation over noise-free full scale, 0..1; MeshLab's "quality",
// a CloudCompare scalar field). Returns the number of points written.
size_t write_ply(const std::string &path, const cv::Mat &points, const cv::Mat &intensity,
                 const cv::Mat &quality);

// depth: CV_32F (mm, NaN invalid). Writes `stem`.png (colour-mapped over the valid range, black
// where invalid), `stem`16.png (uint16, 0.1 mm units, 0 invalid) and `stem`.tiff (float mm, NaN
// invalid). Returns the valid [min, max] mm.
cv::Vec2d write_depth_pictures(const std::string &dir, const cv::Mat &depth);
// An 8-bit picture of `value` (CV_32F) scaled from [lo, hi] to [0, 255], 0 where NaN.
void write_scaled_png(const std::string &path, const cv::Mat &value, double lo, double hi);
// Reason map: CV_8U codes as a colour picture (legend in host/src/decode/README.md).
void write_reason_png(const std::string &path, const cv::Mat &reason);

// Writes `text` whole or not at all; every failure (full disk, /dev/full, a file size limit)
// throws fringe::Error naming `path` (io/atomic.hpp write_file).
void write_text(const std::string &path, const std::string &text);

} // namespace fringe::io
