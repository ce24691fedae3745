// libcamera backend: see libcamera_camera.hpp and README.md (caveats).
#include "camera/libcamera_camera.hpp"

#ifdef FRINGE_HAVE_LIBCAMERA

#include <libcamera/libcamera.h>

#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <mutex>

#include <sys/mman.h>

namespace fringe::camera {

namespace {

// libcamera allows one CameraManager per process.
libcamera::CameraManager &manager() {
    static std::unique_ptr<libcamera::CameraManager> cm;
    static std::mutex m;
    std::lock_guard<std::mutex> lk(m);
    if (!cm) {
        // libcamera logs INFO/WARN lines to stderr by default; keep its errors only unless
        // the user asked for more.
        ::setenv("LIBCAMERA_LOG_LEVELS", "*:ERROR", 0);
        auto c = std::make_unique<libcamera::CameraManager>();
        if (c->start() != 0)
            throw Error("libcamera: the camera manager failed to start");
        cm = std::move(c);
    }
    return *cm;
}

// Bit depth and CSI-2 packing from a format name: R8, R10, R12_CSI2P, SRGGB10_CSI2P, ...
bool parse_format(const std::string &name, int &depth, bool &packed) {
    packed = name.find("_CSI2P") != std::string::npos;
    std::string base = packed ? name.substr(0, name.find("_CSI2P")) : name;
    size_t i = base.size();
    while (i > 0 && std::isdigit(static_cast<unsigned char>(base[i - 1])))
        i--;
    if (i == base.size())
        return false;
    std::string prefix = base.substr(0, i);
    if (prefix != "R" && prefix.rfind("S", 0) != 0)
        return false;
    depth = std::stoi(base.substr(i));
    return depth == 8 || depth == 10 || depth == 12 || depth == 14 || depth == 16;
}

class LibcameraCamera : public Camera {
  public:
    LibcameraCamera(const std::string &id, const CameraSettings &s) : settings_(s) {
        auto &cm = manager();
        auto cams = cm.cameras();
        if (cams.empty())
            throw Error("libcamera: no cameras found (is a camera connected and its driver "
                        "loaded?)");
        if (id.empty()) {
            cam_ = cams[0];
        } else if (std::all_of(id.begin(), id.end(), ::isdigit)) {
            size_t idx = std::stoul(id);
            if (idx >= cams.size())
                throw Error("libcamera: camera index " + id + " but only " +
                            std::to_string(cams.size()) + " camera(s)");
            cam_ = cams[idx];
        } else {
            cam_ = cm.get(id);
            if (!cam_)
                throw Error("libcamera: no camera with id '" + id + "'");
        }
        name_ = "libcamera:" + cam_->id();
        if (cam_->acquire() != 0)
            throw Error(name_ + ": cannot acquire the camera (in use by another program?)");
        acquired_ = true;
        try {
            configure();
        } catch (...) {
            cleanup();
            throw;
        }
    }
    ~LibcameraCamera() override { cleanup(); }

    std::string name() const override { return name_; }
    cv::Size size() const override { return {width_, height_}; }
    CameraStats stats() const override { return stats_; }

    void start() override {
        if (running_)
            return;
        libcamera::ControlList ctl(cam_->controls());
        apply_controls(ctl);
        if (cam_->start(&ctl) != 0)
            throw CameraError(name_ + ": start failed");
        running_ = true;
        tracker_.reset();
        for (auto &r : requests_) {
            apply_controls(r->controls());
            if (cam_->queueRequest(r.get()) != 0)
                throw CameraError(name_ + ": queueing a request failed");
        }
    }
    void stop() override {
        if (!running_)
            return;
        cam_->stop();
        running_ = false;
        std::lock_guard<std::mutex> lk(mutex_);
        done_.clear();
    }

    bool grab(Frame &f, int timeout_ms) override {
        if (!running_)
            throw CameraError(name_ + ": grab before start");
        auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
        for (;;) {
            libcamera::Request *r = nullptr;
            {
                std::unique_lock<std::mutex> lk(mutex_);
                if (!cv_.wait_until(lk, deadline, [&] { return !done_.empty(); }))
                    return false;
                r = done_.front();
                done_.pop_front();
            }
            bool ok = r->status() == libcamera::Request::RequestComplete;
            libcamera::FrameBuffer *fb = r->findBuffer(stream_);
            bool delivered = false;
            if (!ok || !fb || fb->metadata().status != libcamera::FrameMetadata::FrameSuccess) {
                stats_.errors++;
            } else if (tracker_.accept(fb->metadata().sequence, stats_)) {
                const auto &plane = planes_.at(fb);
                f.image = unpack(plane.first, plane.second);
                f.bits = depth_ == 8 ? 8 : 16;
                f.sequence = fb->metadata().sequence;
                auto ts = r->metadata().get(libcamera::controls::SensorTimestamp);
                f.timestamp_ns = ts ? *ts : static_cast<std::int64_t>(fb->metadata().timestamp);
                f.clock = Clock::HostMonotonic;
                delivered = true;
            }
            r->reuse(libcamera::Request::ReuseBuffers);
            apply_controls(r->controls());
            if (running_ && cam_->queueRequest(r) != 0)
                throw CameraError(name_ + ": re-queueing a request failed");
            if (delivered)
                return true;
        }
    }

  private:
    void configure() {
        if (settings_.format != "auto" && settings_.format != "raw" && settings_.format != "mono")
            throw Error(name_ + ": format '" + settings_.format +
                        "' is not one of auto, raw, mono");
        config_ = cam_->generateConfiguration({libcamera::StreamRole::Raw});
        if (!config_ || config_->empty())
            throw Error(name_ + ": the camera offers no raw stream");
        libcamera::StreamConfiguration &sc = config_->at(0);
        if (settings_.width > 0)
            sc.size.width = static_cast<unsigned>(settings_.width);
        if (settings_.height > 0)
            sc.size.height = static_cast<unsigned>(settings_.height);
        sc.bufferCount = static_cast<unsigned>(settings_.buffers);
        if (config_->validate() == libcamera::CameraConfiguration::Invalid)
            throw Error(name_ + ": configuration " + sc.toString() + " is invalid");
        bool packed = false;
        if (!parse_format(sc.pixelFormat.toString(), depth_, packed))
            throw Error(name_ + ": stream format " + sc.pixelFormat.toString() +
                        " is not a mono or raw format this backend reads");
        if (settings_.format == "mono" && sc.pixelFormat.toString()[0] != 'R')
            throw Error(name_ + ": no mono stream (the sensor offers " + sc.pixelFormat.toString() +
                        "; use format raw)");
        packed_ = packed;
        if (cam_->configure(config_.get()) != 0)
            throw Error(name_ + ": configure failed for " + sc.toString());
        stream_ = sc.stream();
        width_ = static_cast<int>(sc.size.width);
        height_ = static_cast<int>(sc.size.height);
        stride_ = static_cast<int>(sc.stride);
        if ((settings_.width > 0 && width_ != settings_.width) ||
            (settings_.height > 0 && height_ != settings_.height))
            throw Error(name_ + ": the camera cannot capture " + std::to_string(settings_.width) +
                        "x" + std::to_string(settings_.height) + " (it offers " +
                        std::to_string(width_) + "x" + std::to_string(height_) + ")");
        alloc_ = std::make_unique<libcamera::FrameBufferAllocator>(cam_);
        if (alloc_->allocate(stream_) < 0)
            throw Error(name_ + ": buffer allocation failed");
        for (const auto &buf : alloc_->buffers(stream_)) {
            const auto &pl = buf->planes()[0];
            void *m = ::mmap(nullptr, pl.length, PROT_READ, MAP_SHARED, pl.fd.get(), pl.offset);
            if (m == MAP_FAILED)
                throw Error(name_ + ": mmap of a frame buffer failed");
            planes_[buf.get()] = {static_cast<const std::uint8_t *>(m), pl.length};
            maps_.push_back({m, pl.length});
            auto req = cam_->createRequest();
            if (!req || req->addBuffer(stream_, buf.get()) != 0)
                throw Error(name_ + ": cannot create a request");
            requests_.push_back(std::move(req));
        }
        cam_->requestCompleted.connect(this, &LibcameraCamera::completed);
        connected_ = true;
    }

    void apply_controls(libcamera::ControlList &ctl) {
        if (settings_.exposure_us > 0) {
            ctl.set(libcamera::controls::AeEnable, false);
            ctl.set(libcamera::controls::ExposureTime, settings_.exposure_us);
        }
        if (settings_.gain > 0)
            ctl.set(libcamera::controls::AnalogueGain, static_cast<float>(settings_.gain));
    }

    void completed(libcamera::Request *r) {
        if (r->status() == libcamera::Request::RequestCancelled && !running_)
            return;
        std::lock_guard<std::mutex> lk(mutex_);
        done_.push_back(r);
        cv_.notify_all();
    }

    cv::Mat unpack(const std::uint8_t *p, size_t len) const {
        size_t need = static_cast<size_t>(stride_) * static_cast<size_t>(height_);
        if (len < need)
            throw CameraError(name_ + ": frame buffer smaller than stride x height");
        if (depth_ == 8) {
            cv::Mat img(height_, width_, CV_8U);
            for (int y = 0; y < height_; y++)
                std::memcpy(img.ptr(y), p + static_cast<size_t>(y) * stride_,
                            static_cast<size_t>(width_));
            return img;
        }
        cv::Mat img(height_, width_, CV_16U);
        int shift = 16 - depth_;
        for (int y = 0; y < height_; y++) {
            const std::uint8_t *row = p + static_cast<size_t>(y) * stride_;
            auto *out = img.ptr<std::uint16_t>(y);
            for (int x = 0; x < width_; x++) {
                unsigned v;
                if (!packed_) {
                    v = row[2 * x] | (static_cast<unsigned>(row[2 * x + 1]) << 8);
                } else if (depth_ == 10) { // 4 pixels in 5 bytes: 4 MSBs, then the 2-bit LSBs
                    const std::uint8_t *g = row + (x / 4) * 5;
                    v = (static_cast<unsigned>(g[x % 4]) << 2) | ((g[4] >> (2 * (x % 4))) & 3u);
                } else if (depth_ == 12) { // 2 pixels in 3 bytes
                    const std::uint8_t *g = row + (x / 2) * 3;
                    v = (static_cast<unsigned>(g[x % 2]) << 4) | ((g[2] >> (4 * (x % 2))) & 15u);
                } else {
                    v = 0;
                }
                out[x] = static_cast<std::uint16_t>(v << shift);
            }
        }
        return img;
    }

    void cleanup() {
        if (running_)
            stop();
        if (connected_)
            cam_->requestCompleted.disconnect(this, &LibcameraCamera::completed);
        requests_.clear();
        for (auto &m : maps_)
            ::munmap(m.first, m.second);
        maps_.clear();
        if (alloc_ && stream_)
            alloc_->free(stream_);
        alloc_.reset();
        if (acquired_)
            cam_->release();
        acquired_ = false;
    }

    CameraSettings settings_;
    std::shared_ptr<libcamera::Camera> cam_;
    std::string name_;
    std::unique_ptr<libcamera::CameraConfiguration> config_;
    std::unique_ptr<libcamera::FrameBufferAllocator> alloc_;
    libcamera::Stream *stream_ = nullptr;
    std::vector<std::unique_ptr<libcamera::Request>> requests_;
    std::map<const libcamera::FrameBuffer *, std::pair<const std::uint8_t *, size_t>> planes_;
    std::vector<std::pair<void *, size_t>> maps_;
    int width_ = 0, height_ = 0, stride_ = 0, depth_ = 8;
    bool packed_ = false, acquired_ = false, connected_ = false, running_ = false;
    std::mutex mutex_;
    std::condition_variable cv_;
    std::deque<libcamera::Request *> done_;
    SequenceTracker tracker_;
    CameraStats stats_;
};

} // namespace

std::unique_ptr<Camera> open_libcamera(const std::string &id, const CameraSettings &settings) {
    return std::make_unique<LibcameraCamera>(id, settings);
}

std::vector<CameraInfo> list_libcamera() {
    std::vector<CameraInfo> out;
    try {
        auto cams = manager().cameras();
        for (size_t i = 0; i < cams.size(); i++) {
            std::string model;
            auto m = cams[i]->properties().get(libcamera::properties::Model);
            if (m)
                model = *m;
            out.push_back(
                {"libcamera:" + cams[i]->id(), (model.empty() ? std::string("camera") : model) +
                                                   " (index " + std::to_string(i) + ")"});
        }
    } catch (const Error &) {
    }
    return out;
}

} // namespace fringe::camera

#else

namespace fringe::camera {

std::unique_ptr<Camera> open_libcamera(const std::string &, const CameraSettings &) {
    throw Error("libcamera: this build has no libcamera support (pkg-config did not find "
                "libcamera when it was built)");
}
std::vector<CameraInfo> list_libcamera() {
    return {};
}

} // namespace fringe::camera

#endif
