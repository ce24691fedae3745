// A picture of a point cloud for people: the points seen from a virtual camera turned about the
// cloud's centre, splatted into a z-buffer and shaded from the z-buffer's own normals.
#pragma once

#include <opencv2/core.hpp>

#include <vector>

namespace fringe::eval {

struct ViewOptions {
    cv::Size size{800, 600};
    double yaw_deg = 30;   // turn about the vertical axis through the cloud's centre
    double pitch_deg = 20; // then about the horizontal axis
    int splat = 2;         // splat radius in output pixels
};

// CV_8UC3 picture (black background). An empty cloud gives a black picture.
cv::Mat render_cloud_view(const std::vector<cv::Point3f> &points, const ViewOptions &opt = {});

} // namespace fringe::eval
