// Accuracy of a point cloud against the truth of a virtual-scanner scene: per object, the signed
// distance of every point to the true surface (positive in front of it, toward the camera;
// negative inside / too deep), completeness against the pixels that see the object, and a
// least-squares sphere fit for spheres. Used by `fringe evaluate` and the demo.
#pragma once

#include "geometry/calibration.hpp"
#include "render/scene.hpp"

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace fringe::eval {

// Reads the x, y, z of every vertex of a PLY file (binary little endian or ASCII; the vertex
// element's first three properties must be x y z, float or double; other properties of any
// scalar type are skipped). Throws fringe::Error naming the file and the problem.
std::vector<cv::Point3f> read_ply_points(const std::string &path);

struct SphereFit {
    cv::Point3d centre;
    double radius = 0;
    double rms = 0; // RMS radial residual, mm
    bool ok = false;
};
// Geometric least-squares sphere (algebraic start, Gauss-Newton refinement). ok = false for
// fewer than 4 points or a degenerate set.
SphereFit fit_sphere(const std::vector<cv::Point3d> &points);

struct ObjectStats {
    int id = -1;
    std::string name;
    std::string shape; // "sphere", "plane", "rectangle", "mesh"
    size_t points = 0;
    double mean_signed_mm = 0, rms_mm = 0, max_abs_mm = 0;
    size_t pixels = 0;       // lit pixels fully covered by the object (renderer truth)
    size_t pixels_hit = 0;   // of those, how many got a point
    double completeness = 0; // pixels_hit / pixels
    double true_diameter_mm = 0, fitted_diameter_mm = 0; // spheres only
};

struct Report {
    size_t points = 0;
    size_t unmatched = 0; // points whose camera ray meets no object
    size_t outliers = 0;  // points further than `outlier_mm` from the surface they project on
    double outlier_mm = 0.5;
    std::vector<ObjectStats> objects;
};

// `calib`: the rig the scene was rendered with (the truth).
Report evaluate(const std::vector<cv::Point3f> &points, const render::Scene &scene,
                const geometry::Calibration &calib, double outlier_mm = 0.5);

std::string report_json(const Report &r);
std::string report_text(const Report &r);

} // namespace fringe::eval
