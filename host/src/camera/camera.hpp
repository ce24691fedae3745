// Cameras: one interface, several backends (README.md in this folder has the per-driver notes).
//   v4l2:/dev/videoN     V4L2 mmap streaming (GREY, Y10, Y16, YUYV), fixed exposure and gain,
//                        external trigger through a driver control where there is one
//   libcamera[:ID|:N]    libcamera 0.0.3 (raw or mono stream, fixed exposure)
//   replay:DIR           frame_0000.png, frame_0001.png, ... delivered in order
//   sim                  the virtual scanner, triggered by the sim bench (scan/bench.hpp)
//
// Every backend delivers Frames with the camera's own sequence number (a gap is a drop, a
// repeat is a duplicate) and a timestamp; frames are CV_8U or CV_16U, one channel.
#pragma once

#include "core/error.hpp"

#include <opencv2/core.hpp>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace fringe::camera {

// A camera failure (device error, disconnect). Timeouts are not errors: grab() returns false.
struct CameraError : Error {
    explicit CameraError(const std::string &what) : Error(what) {}
};

struct CameraSettings {
    int width = 0, height = 0;   // 0: the driver's current size
    std::string format = "auto"; // auto, grey, y10, y16, yuyv (V4L2); raw, mono (libcamera)
    int exposure_us = 0;         // fixed exposure; 0: leave the driver's setting
    double gain = 0;             // fixed analogue gain (driver units); 0: leave it
    bool external_trigger = false;
    int buffers = 4; // streaming buffers / requests in flight (2..32)
};

// Which clock a Frame timestamp is on.
enum class Clock {
    HostMonotonic, // CLOCK_MONOTONIC nanoseconds (V4L2, libcamera, replay)
    DeviceTicks    // the controller's timebase in ns (sim bench in virtual time)
};

struct Frame {
    cv::Mat image;              // CV_8U or CV_16U
    std::uint64_t sequence = 0; // the camera's frame counter
    std::int64_t timestamp_ns = 0;
    Clock clock = Clock::HostMonotonic;
    int bits = 8; // 8 or 16 (Y10 is scaled to 16)
};

struct CameraStats {
    std::uint64_t frames = 0;     // delivered
    std::uint64_t drops = 0;      // frames missing by sequence gaps
    std::uint64_t duplicates = 0; // frames with a sequence already delivered (discarded)
    std::uint64_t errors = 0;     // buffers the driver flagged as corrupt (discarded)
};

class Camera {
  public:
    virtual ~Camera() = default;
    virtual std::string name() const = 0;
    virtual cv::Size size() const = 0;
    virtual void start() = 0;
    virtual void stop() = 0;
    // Next frame within timeout_ms; false on timeout. Throws CameraError on a device failure.
    virtual bool grab(Frame &frame, int timeout_ms) = 0;
    virtual CameraStats stats() const = 0;
};

// Opens `spec` (v4l2:..., libcamera..., replay:...). The sim camera is made by the sim bench.
// Throws fringe::Error naming the spec and the problem.
std::unique_ptr<Camera> open_camera(const std::string &spec, const CameraSettings &settings);

// Every camera this host can see, as specs with a description, for `fringe devices`.
struct CameraInfo {
    std::string spec, description;
};
std::vector<CameraInfo> list_cameras();

// Replay of a folder of frames (frame_NNNN.png), sequence = index, timestamps 1 ms apart.
std::unique_ptr<Camera> open_replay(const std::string &dir);

// Keeps sequence accounting for backends: returns false for a duplicate (drop it).
class SequenceTracker {
  public:
    bool accept(std::uint64_t sequence, CameraStats &stats);
    // A frame the backend discards (a buffer the driver flagged as corrupt, counted in
    // stats.errors by the caller): its number is used up, so it is not a drop, but a gap before
    // it still is.
    void discard(std::uint64_t sequence, CameraStats &stats);
    void reset() { have_ = false; }

  private:
    bool have_ = false;
    std::uint64_t last_ = 0;
};

} // namespace fringe::camera
