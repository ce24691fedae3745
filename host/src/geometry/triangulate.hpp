// Triangulation of camera pixels against decoded projector coordinates.
// Output points are in the camera frame, millimetres.
#pragma once

#include "geometry/calibration.hpp"

#include <opencv2/core.hpp>

namespace fringe::geometry {

class Triangulator {
  public:
    explicit Triangulator(const Calibration &calib);

    // Camera pixel + projector column (x, pixels): the point on the camera ray whose projection
    // (with projector distortion) has that column. Returns false when there is no such point in
    // front of both devices (ray parallel to the column surface, behind a device).
    bool from_column(cv::Point2d cam_px, double proj_x, cv::Point3d &out) const;
    bool from_row(cv::Point2d cam_px, double proj_y, cv::Point3d &out) const;
    // Both projector coordinates: midpoint of the closest approach of the two rays;
    // `gap` (optional) receives the ray-to-ray distance in mm.
    bool from_point(cv::Point2d cam_px, cv::Point2d proj_px, cv::Point3d &out,
                    double *gap = nullptr) const;

    // Whole images. proj_x / proj_y: CV_32F at camera resolution, NaN where invalid (either may be
    // empty; when both are given from_point is used). Result: CV_32FC3, NaN where no point.
    cv::Mat triangulate(const cv::Mat &proj_x, const cv::Mat &proj_y) const;

    const Calibration &calibration() const { return calib_; }

  private:
    Calibration calib_;
    cv::Mat rays_; // CV_64FC3 undistorted camera ray direction per pixel (z = 1)
};

} // namespace fringe::geometry
