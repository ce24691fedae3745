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
    // `gap` (optional) receives the ray-to-ray distance in mm, `epipolar_px` (optional) the
    // distance of the undistorted projector point from the epipolar line of the camera pixel,
    // in projector pixels (see epipolar_distance()).
    bool from_point(cv::Point2d cam_px, cv::Point2d proj_px, cv::Point3d &out,
                    double *gap = nullptr, double *epipolar_px = nullptr) const;
    // Distance (projector pixels) of the projector point `proj_px` (distorted pixels, as
    // decoded), once undistorted, from the epipolar line of camera pixel `cam_px` in the
    // undistorted projector image: how far a decoded (column, row) pair is from any point of
    // the pixel's camera ray. NaN when either point cannot be undistorted.
    double epipolar_distance(cv::Point2d cam_px, cv::Point2d proj_px) const;

    // Whole images. proj_x / proj_y: CV_32F at camera resolution, NaN where invalid (either may be
    // empty; when both are given from_point is used). Result: CV_32FC3, NaN where no point.
    // `ray_gap_px` (optional, both coordinates only): CV_32F, epipolar_distance() of every pixel
    // with both coordinates (NaN elsewhere), also where no point could be triangulated.
    cv::Mat triangulate(const cv::Mat &proj_x, const cv::Mat &proj_y,
                        cv::Mat *ray_gap_px = nullptr) const;

    // Depth change (mm) per projector pixel of the decoded coordinate at each point of `points`
    // (CV_32FC3, camera frame, NaN where none): 1 / |dc/dz| along the pixel's camera ray, c the
    // projector column (`x` only), the row (`y` only), or, with both, the arc length along the
    // epipolar line. Pinhole part of the projector model (its distortion changes the figure by
    // its own few per cent). CV_32F, NaN where no point, +inf where the coordinate does not
    // change along the ray.
    cv::Mat depth_per_projector_pixel(const cv::Mat &points, bool x, bool y) const;

    const Calibration &calibration() const { return calib_; }

  private:
    cv::Vec3d epipolar_line(const cv::Vec3d &ray) const;
    Calibration calib_;
    cv::Mat rays_; // CV_64FC3 undistorted camera ray direction per pixel (z = 1)
};

// How much depth each projector axis carries at the camera's image centre: the rate (projector
// pixels per mm of depth) at which the column and the row of the point seen there change along
// the camera ray, at depth `depth_mm` (there the epipolar line runs along (rate_x, rate_y)).
struct AxisSensitivity {
    double depth_mm = 0;
    double rate_x = 0, rate_y = 0; // projector pixels per mm of depth (signed)
    // |rate| of the axis over the length of (rate_x, rate_y): cosine of the angle between the
    // coordinate's direction and the epipolar line; 0: the axis carries no disparity at all.
    double fraction(bool y) const;
    // Depth (mm) per projector pixel of the axis: 1 / |rate| (+inf for a zero rate).
    double mm_per_pixel(bool y) const;
};
// At the depth where the camera axis passes closest to the projector's optical axis (clamped to
// [3 |T|, 100 |T|] and at least 100 mm).
AxisSensitivity axis_sensitivity(const Calibration &calib);

} // namespace fringe::geometry
