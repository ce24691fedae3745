// Calibration of the camera-projector rig: the contract file of DESIGN.md (OpenCV FileStorage
// YAML). Pixel centres are at integer coordinates in the camera and the projector alike (OpenCV
// convention); lengths are millimetres; X_projector = R * X_camera + T.
#pragma once

#include <opencv2/core.hpp>
#include <functional>
#include <string>

namespace fringe::geometry {

struct Intrinsics {
    int width = 0;
    int height = 0;
    cv::Matx33d K = cv::Matx33d::eye();
    cv::Vec<double, 5> dist{0, 0, 0, 0, 0}; // k1 k2 p1 p2 k3
};

struct Calibration {
    Intrinsics camera;
    Intrinsics projector;
    cv::Matx33d R = cv::Matx33d::eye();
    cv::Vec3d T{0, 0, 0}; // millimetres
};

// Reads the contract nodes; throws fringe::Error naming the file and the node that is missing,
// of the wrong shape, non-finite, or physically impossible (non-positive size or focal length,
// R not a rotation).
Calibration load_calibration(const std::string &path);
// The calibration as one FileStorage YAML document; `extra` (optional) adds nodes after the
// standard ones (e.g. projector_response).
std::string calibration_yaml(const Calibration &calib,
                             const std::function<void(cv::FileStorage &)> &extra = {});
// Writes calibration_yaml whole or not at all (io::write_file): a failed write throws.
void save_calibration(const Calibration &calib, const std::string &path);
// Throws fringe::Error (prefixed with `where`) when the calibration is not usable.
void validate_calibration(const Calibration &calib, const std::string &where);

// Pinhole + Brown-Conrady distortion (OpenCV's 5-coefficient model).
// Pixel -> undistorted normalised coordinates (x/z, y/z); iterative (Newton), the round trip is
// exact to 1e-9 px; NaN where the distortion model cannot be inverted.
cv::Point2d undistort_point(const Intrinsics &in, cv::Point2d pixel);
// The same, with Newton started at `guess` (undistorted normalised coordinates, e.g. those of a
// neighbouring pixel): the same result, in fewer iterations when the guess is close (a guess
// that does not lead to a root within 0.01 of itself is ignored).
cv::Point2d undistort_point(const Intrinsics &in, cv::Point2d pixel, cv::Point2d guess);
// Point in the device's own frame (z > 0) -> distorted pixel; NaN when z <= 0.
cv::Point2d project_point(const Intrinsics &in, const cv::Point3d &X);
// Undistorted normalised coordinates -> distorted normalised coordinates; `jacobian` (optional,
// row-major 2x2) receives d(distorted) / d(undistorted).
cv::Point2d distort_normalised(const Intrinsics &in, cv::Point2d xy, double *jacobian = nullptr);

// Projector centre in the camera frame: -R^T T.
cv::Point3d projector_centre(const Calibration &calib);

} // namespace fringe::geometry
