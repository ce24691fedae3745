// Rigs and the standard scene shared by the accuracy tests.
#include "render/renderer.hpp"

#include "core/error.hpp"

#include <cmath>

namespace fringe::render {

geometry::Calibration make_rig(const RigSpec &spec) {
    if (spec.camera.width <= 0 || spec.camera.height <= 0 || spec.projector.width <= 0 ||
        spec.projector.height <= 0)
        throw Error("make_rig: camera and projector sizes must be positive");
    if (!(spec.camera_f > 0) || !(spec.projector_f > 0))
        throw Error("make_rig: focal lengths must be positive");
    if (!(std::fabs(spec.baseline_mm) > 0) || !(spec.converge_mm > 0))
        throw Error("make_rig: baseline must be non-zero and converge_mm positive");
    geometry::Calibration c;
    auto intr = [](cv::Size sz, double f, const cv::Vec<double, 5> &d) {
        geometry::Intrinsics in;
        in.width = sz.width;
        in.height = sz.height;
        in.K = cv::Matx33d(f, 0, (sz.width - 1) / 2.0, 0, f, (sz.height - 1) / 2.0, 0, 0, 1);
        in.dist = d;
        return in;
    };
    c.camera = intr(spec.camera, spec.camera_f, spec.camera_dist);
    c.projector = intr(spec.projector, spec.projector_f, spec.projector_dist);
    // Projector centre and axes in the camera frame; R's rows are the projector axes.
    const cv::Vec3d centre(spec.baseline_mm, 0, 0);
    const cv::Matx33d axes = look_rotation(cv::Vec3d(0, 0, spec.converge_mm) - centre);
    c.R = axes.t();
    c.T = -(c.R * centre);
    geometry::validate_calibration(c, "make_rig");
    return c;
}

geometry::Calibration standard_rig() {
    return make_rig(RigSpec{});
}

Scene sphere_on_plane() {
    Scene s;
    s.name = "sphere-on-plane";
    Object plane;
    plane.id = kStandardPlaneId;
    plane.name = "plane";
    plane.shape = Plane{{0, 0, kStandardPlaneZ}, {0, 0, -1}};
    plane.material.albedo = 0.6;
    Object sphere;
    sphere.id = kStandardSphereId;
    sphere.name = "sphere";
    sphere.shape = Sphere{{0, 0, kStandardSphereZ}, kStandardSphereRadius};
    sphere.material.albedo = 0.8;
    s.objects.push_back(plane);
    s.objects.push_back(sphere);
    return s;
}

RenderOptions standard_options() {
    return RenderOptions{};
}

} // namespace fringe::render
