// V4L2 backend: mmap streaming capture of GREY / Y10 / Y16 / YUYV, fixed exposure and gain,
// external-trigger mode through a driver control where the driver has one, drops detected from
// gaps in the buffer `sequence`, buffer timestamps (CLOCK_MONOTONIC) kept.
//
// Every system call goes through V4l2Sys so tests can put a fake device behind it.
#pragma once

#include "camera/camera.hpp"

#include <poll.h>
#include <sys/types.h>

namespace fringe::camera {

struct V4l2Sys {
    virtual ~V4l2Sys() = default;
    virtual int open(const char *path, int flags);
    virtual int close(int fd);
    virtual int ioctl(int fd, unsigned long request, void *arg);
    virtual void *mmap(void *addr, size_t len, int prot, int flags, int fd, off_t offset);
    virtual int munmap(void *addr, size_t len);
    virtual int poll(struct pollfd *fds, nfds_t n, int timeout_ms);
};
// The real system calls.
V4l2Sys &real_v4l2_sys();

// Opens and configures the device (format, size, controls) without streaming yet.
std::unique_ptr<Camera> open_v4l2(const std::string &path, const CameraSettings &settings,
                                  V4l2Sys &sys = real_v4l2_sys());
std::vector<CameraInfo> list_v4l2();

// Pixel conversion of one V4L2 buffer to a one-channel image (tested on its own).
// fourcc: V4L2_PIX_FMT_GREY / Y10 / Y16 / YUYV; Y10 is scaled to 16 bits (value << 6).
cv::Mat convert_v4l2(const void *data, size_t bytes, std::uint32_t fourcc, int width, int height,
                     int bytesperline, int *bits);

} // namespace fringe::camera
