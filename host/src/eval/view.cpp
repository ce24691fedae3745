// Point-cloud picture: orthographic-free pinhole view, z-buffer splats, Lambert shading.
#include "eval/view.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

namespace fringe::eval {

cv::Mat render_cloud_view(const std::vector<cv::Point3f> &points, const ViewOptions &opt) {
    cv::Mat out(opt.size, CV_8UC3, cv::Scalar(0, 0, 0));
    std::vector<cv::Point3d> pts;
    pts.reserve(points.size());
    for (const auto &p : points)
        if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z))
            pts.emplace_back(p.x, p.y, p.z);
    if (pts.size() < 3)
        return out;
    // Robust centre and extent: medians and the 2..98 % range.
    auto quantile = [&](int axis, double q) {
        std::vector<double> v(pts.size());
        for (size_t i = 0; i < pts.size(); i++)
            v[i] = axis == 0 ? pts[i].x : axis == 1 ? pts[i].y : pts[i].z;
        size_t k = std::min(v.size() - 1, size_t(q * double(v.size() - 1)));
        std::nth_element(v.begin(), v.begin() + long(k), v.end());
        return v[k];
    };
    cv::Point3d c(quantile(0, 0.5), quantile(1, 0.5), quantile(2, 0.5));
    double ext = 0;
    for (int a = 0; a < 3; a++)
        ext = std::max(ext, quantile(a, 0.98) - quantile(a, 0.02));
    if (!(ext > 0))
        ext = 1;
    const double yaw = opt.yaw_deg * CV_PI / 180, pitch = opt.pitch_deg * CV_PI / 180;
    cv::Matx33d Ry(std::cos(yaw), 0, std::sin(yaw), 0, 1, 0, -std::sin(yaw), 0, std::cos(yaw));
    cv::Matx33d Rx(1, 0, 0, 0, std::cos(pitch), -std::sin(pitch), 0, std::sin(pitch),
                   std::cos(pitch));
    cv::Matx33d R = Rx * Ry;
    const double dist = 2.5 * ext; // virtual camera distance from the centre
    const double f = 0.9 * std::min(opt.size.width, opt.size.height) * dist / ext;
    const double cx = 0.5 * (opt.size.width - 1), cy = 0.5 * (opt.size.height - 1);
    cv::Mat zbuf(opt.size, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));
    for (const auto &p : pts) {
        cv::Vec3d q = R * cv::Vec3d(p.x - c.x, p.y - c.y, p.z - c.z);
        double z = q[2] + dist;
        if (z <= 1e-6)
            continue;
        int u = int(std::lround(cx + f * q[0] / z)), v = int(std::lround(cy + f * q[1] / z));
        for (int dv = -opt.splat; dv <= opt.splat; dv++)
            for (int du = -opt.splat; du <= opt.splat; du++) {
                int uu = u + du, vv = v + dv;
                if (uu < 0 || vv < 0 || uu >= opt.size.width || vv >= opt.size.height)
                    continue;
                float &zb = zbuf.at<float>(vv, uu);
                if (z < zb)
                    zb = float(z);
            }
    }
    // Shade from z-buffer normals; colour by depth.
    float zmin = std::numeric_limits<float>::infinity(), zmax = -zmin;
    for (int v = 0; v < zbuf.rows; v++)
        for (int u = 0; u < zbuf.cols; u++) {
            float z = zbuf.at<float>(v, u);
            if (std::isfinite(z)) {
                zmin = std::min(zmin, z);
                zmax = std::max(zmax, z);
            }
        }
    const cv::Vec3d light = cv::normalize(cv::Vec3d(-0.4, -0.5, -1.0));
    for (int v = 1; v + 1 < zbuf.rows; v++)
        for (int u = 1; u + 1 < zbuf.cols; u++) {
            float z = zbuf.at<float>(v, u);
            if (!std::isfinite(z))
                continue;
            auto at = [&](int uu, int vv) {
                float w = zbuf.at<float>(vv, uu);
                return std::isfinite(w) ? double(w) : double(z);
            };
            double px = z / f; // mm per output pixel at this depth
            cv::Vec3d n((at(u + 1, v) - at(u - 1, v)) / (2 * px),
                        (at(u, v + 1) - at(u, v - 1)) / (2 * px), -1.0);
            n = cv::normalize(n);
            double shade = 0.25 + 0.75 * std::max(0.0, n.dot(light));
            double t = zmax > zmin ? (z - zmin) / (zmax - zmin) : 0.5;
            // near: warm, far: cool
            cv::Vec3d col(255 * (0.35 + 0.65 * t), 255 * (0.75 - 0.2 * t), 255 * (1.0 - 0.6 * t));
            out.at<cv::Vec3b>(v, u) = cv::Vec3b(cv::saturate_cast<uchar>(col[0] * shade),
                                                cv::saturate_cast<uchar>(col[1] * shade),
                                                cv::saturate_cast<uchar>(col[2] * shade));
        }
    return out;
}

} // namespace fringe::eval
