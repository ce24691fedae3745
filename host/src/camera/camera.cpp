// Camera factory, listing, sequence accounting and the replay backend.
#include "camera/camera.hpp"

#include "camera/libcamera_camera.hpp"
#include "camera/v4l2_camera.hpp"
#include "io/frames.hpp"

#include <algorithm>
#include <filesystem>

namespace fringe::camera {

bool SequenceTracker::accept(std::uint64_t sequence, CameraStats &stats) {
    if (have_ && sequence <= last_) {
        stats.duplicates++;
        return false;
    }
    if (have_ && sequence > last_ + 1)
        stats.drops += sequence - last_ - 1;
    have_ = true;
    last_ = sequence;
    stats.frames++;
    return true;
}

void SequenceTracker::discard(std::uint64_t sequence, CameraStats &stats) {
    if (have_ && sequence <= last_)
        return;
    if (have_ && sequence > last_ + 1)
        stats.drops += sequence - last_ - 1;
    have_ = true;
    last_ = sequence;
}

namespace {

class ReplayCamera : public Camera {
  public:
    explicit ReplayCamera(const std::string &dir) : dir_(dir) {
        namespace fs = std::filesystem;
        if (!fs::is_directory(dir))
            throw Error("replay:" + dir + ": not a directory");
        while (fs::exists(fs::path(dir) / io::frame_name(count_)))
            count_++;
        if (count_ == 0)
            throw Error("replay:" + dir + ": no " + io::frame_name(0));
        size_ = io::read_gray_png((fs::path(dir) / io::frame_name(0)).string()).size();
    }
    std::string name() const override { return "replay:" + dir_; }
    cv::Size size() const override { return size_; }
    void start() override { running_ = true; }
    void stop() override { running_ = false; }
    bool grab(Frame &f, int) override {
        if (!running_ || next_ >= count_)
            return false;
        std::string path = (std::filesystem::path(dir_) / io::frame_name(next_)).string();
        f.image = io::read_gray_png(path);
        if (f.image.size() != size_)
            throw CameraError(path + ": " + std::to_string(f.image.cols) + "x" +
                              std::to_string(f.image.rows) + " differs from frame 0");
        f.bits = f.image.depth() == CV_16U ? 16 : 8;
        f.sequence = static_cast<std::uint64_t>(next_);
        f.timestamp_ns = static_cast<std::int64_t>(next_) * 1000000;
        f.clock = Clock::HostMonotonic;
        next_++;
        stats_.frames++;
        return true;
    }
    CameraStats stats() const override { return stats_; }

  private:
    std::string dir_;
    int count_ = 0, next_ = 0;
    bool running_ = false;
    cv::Size size_;
    CameraStats stats_;
};

} // namespace

std::unique_ptr<Camera> open_replay(const std::string &dir) {
    return std::make_unique<ReplayCamera>(dir);
}

std::unique_ptr<Camera> open_camera(const std::string &spec, const CameraSettings &settings) {
    if (settings.buffers < 2 || settings.buffers > 32)
        throw Error("camera " + spec + ": buffers must be 2..32, not " +
                    std::to_string(settings.buffers));
    if (settings.exposure_us < 0)
        throw Error("camera " + spec + ": negative exposure");
    if (spec.rfind("v4l2:", 0) == 0)
        return open_v4l2(spec.substr(5), settings);
    if (spec == "libcamera" || spec.rfind("libcamera:", 0) == 0)
        return open_libcamera(spec == "libcamera" ? "" : spec.substr(10), settings);
    if (spec.rfind("replay:", 0) == 0)
        return open_replay(spec.substr(7));
    if (spec == "sim")
        throw Error("camera sim: the sim camera is part of the sim bench (controller sim)");
    throw Error("camera '" + spec +
                "': unknown kind (expected v4l2:/dev/videoN, libcamera[:ID], replay:DIR or sim)");
}

std::vector<CameraInfo> list_cameras() {
    std::vector<CameraInfo> out = list_v4l2();
    for (auto &c : list_libcamera())
        out.push_back(c);
    return out;
}

} // namespace fringe::camera
