// libcamera backend (Debian 12's libcamera 0.0.3 API), built when pkg-config finds libcamera
// (FRINGE_HAVE_LIBCAMERA). Without it, or without a camera, open_libcamera() says so.
#pragma once

#include "camera/camera.hpp"

namespace fringe::camera {

// `id`: a camera id, an index ("0"), or empty for the first camera.
std::unique_ptr<Camera> open_libcamera(const std::string &id, const CameraSettings &settings);
std::vector<CameraInfo> list_libcamera();

} // namespace fringe::camera
