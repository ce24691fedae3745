// V4L2 backend: see v4l2_camera.hpp and README.md.
#include "camera/v4l2_camera.hpp"

#include <linux/videodev2.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cerrno>
#include <cstring>
#include <filesystem>

#include <fcntl.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <time.h>
#include <unistd.h>

namespace fringe::camera {

int V4l2Sys::open(const char *path, int flags) {
    return ::open(path, flags);
}
int V4l2Sys::close(int fd) {
    return ::close(fd);
}
int V4l2Sys::ioctl(int fd, unsigned long request, void *arg) {
    return ::ioctl(fd, request, arg);
}
void *V4l2Sys::mmap(void *addr, size_t len, int prot, int flags, int fd, off_t offset) {
    return ::mmap(addr, len, prot, flags, fd, offset);
}
int V4l2Sys::munmap(void *addr, size_t len) {
    return ::munmap(addr, len);
}
int V4l2Sys::poll(struct pollfd *fds, nfds_t n, int timeout_ms) {
    return ::poll(fds, n, timeout_ms);
}
V4l2Sys &real_v4l2_sys() {
    static V4l2Sys sys;
    return sys;
}

cv::Mat convert_v4l2(const void *data, size_t bytes, std::uint32_t fourcc, int width, int height,
                     int bytesperline, int *bits) {
    const auto *p = static_cast<const std::uint8_t *>(data);
    int bpp = fourcc == V4L2_PIX_FMT_GREY ? 1 : 2;
    if (bytesperline < width * bpp)
        bytesperline = width * bpp;
    if (bytes < static_cast<size_t>(bytesperline) * static_cast<size_t>(height - 1) +
                    static_cast<size_t>(width * bpp))
        throw CameraError("v4l2: buffer of " + std::to_string(bytes) + " bytes is too small for " +
                          std::to_string(width) + "x" + std::to_string(height));
    if (fourcc == V4L2_PIX_FMT_GREY) {
        cv::Mat img(height, width, CV_8U);
        for (int y = 0; y < height; y++)
            std::memcpy(img.ptr(y), p + static_cast<size_t>(y) * bytesperline,
                        static_cast<size_t>(width));
        *bits = 8;
        return img;
    }
    if (fourcc == V4L2_PIX_FMT_YUYV) {
        cv::Mat img(height, width, CV_8U);
        for (int y = 0; y < height; y++) {
            const std::uint8_t *row = p + static_cast<size_t>(y) * bytesperline;
            std::uint8_t *out = img.ptr(y);
            for (int x = 0; x < width; x++)
                out[x] = row[2 * x];
        }
        *bits = 8;
        return img;
    }
    if (fourcc == V4L2_PIX_FMT_Y16 || fourcc == V4L2_PIX_FMT_Y10) {
        cv::Mat img(height, width, CV_16U);
        int shift = fourcc == V4L2_PIX_FMT_Y10 ? 6 : 0;
        for (int y = 0; y < height; y++) {
            const std::uint8_t *row = p + static_cast<size_t>(y) * bytesperline;
            auto *out = img.ptr<std::uint16_t>(y);
            for (int x = 0; x < width; x++) {
                unsigned v = static_cast<unsigned>(row[2 * x]) |
                             (static_cast<unsigned>(row[2 * x + 1]) << 8);
                if (shift)
                    v = (v & 0x3FFu) << shift;
                out[x] = static_cast<std::uint16_t>(v);
            }
        }
        *bits = 16;
        return img;
    }
    throw CameraError("v4l2: unsupported pixel format");
}

namespace {

std::string fourcc_str(std::uint32_t f) {
    std::string s;
    for (int i = 0; i < 4; i++)
        s += static_cast<char>((f >> (8 * i)) & 0xFF);
    return s;
}

std::uint32_t format_fourcc(const std::string &f, const std::string &where) {
    if (f == "grey")
        return V4L2_PIX_FMT_GREY;
    if (f == "y10")
        return V4L2_PIX_FMT_Y10;
    if (f == "y16")
        return V4L2_PIX_FMT_Y16;
    if (f == "yuyv")
        return V4L2_PIX_FMT_YUYV;
    throw Error(where + ": format '" + f + "' is not one of auto, grey, y10, y16, yuyv");
}

class V4l2Camera : public Camera {
  public:
    V4l2Camera(const std::string &path, const CameraSettings &s, V4l2Sys &sys)
        : path_(path), name_("v4l2:" + path), settings_(s), sys_(sys) {
        fd_ = sys_.open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
        if (fd_ < 0)
            throw Error(name_ + ": cannot open: " + std::strerror(errno));
        try {
            setup();
        } catch (...) {
            release();
            throw;
        }
    }
    ~V4l2Camera() override { release(); }

    std::string name() const override { return name_; }
    cv::Size size() const override { return {width_, height_}; }
    CameraStats stats() const override { return stats_; }

    void start() override {
        if (streaming_)
            return;
        v4l2_requestbuffers req{};
        req.count = static_cast<unsigned>(settings_.buffers);
        req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        req.memory = V4L2_MEMORY_MMAP;
        xioctl(VIDIOC_REQBUFS, &req, "VIDIOC_REQBUFS");
        if (req.count < 2)
            throw CameraError(name_ + ": driver granted only " + std::to_string(req.count) +
                              " buffers");
        for (unsigned i = 0; i < req.count; i++) {
            v4l2_buffer b{};
            b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
            b.memory = V4L2_MEMORY_MMAP;
            b.index = i;
            xioctl(VIDIOC_QUERYBUF, &b, "VIDIOC_QUERYBUF");
            void *m = sys_.mmap(nullptr, b.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_,
                                static_cast<off_t>(b.m.offset));
            if (m == MAP_FAILED)
                throw CameraError(name_ + ": mmap of buffer " + std::to_string(i) +
                                  " failed: " + std::strerror(errno));
            buffers_.push_back({m, b.length});
        }
        for (unsigned i = 0; i < req.count; i++)
            queue(i);
        int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        xioctl(VIDIOC_STREAMON, &type, "VIDIOC_STREAMON");
        streaming_ = true;
        tracker_.reset();
        have_seq_ = false;
    }

    void stop() override {
        if (streaming_) {
            int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
            sys_.ioctl(fd_, VIDIOC_STREAMOFF, &type);
            streaming_ = false;
        }
        unmap();
    }

    bool grab(Frame &f, int timeout_ms) override {
        if (!streaming_)
            throw CameraError(name_ + ": grab before start");
        // The timeout bounds the whole call: a driver that keeps handing out buffers this
        // discards (duplicates, error-flagged) does not hold it forever.
        const auto deadline =
            std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
        for (bool first = true;; first = false) {
            int wait_ms = timeout_ms;
            if (timeout_ms >= 0 && !first) {
                auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                                deadline - std::chrono::steady_clock::now())
                                .count();
                if (left <= 0)
                    return false;
                wait_ms = static_cast<int>(left);
            }
            pollfd p{fd_, POLLIN, 0};
            int r = sys_.poll(&p, 1, wait_ms);
            if (r < 0 && errno == EINTR)
                continue;
            if (r < 0)
                throw CameraError(name_ + ": poll failed: " + std::strerror(errno));
            if (r == 0)
                return false;
            v4l2_buffer b{};
            b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
            b.memory = V4L2_MEMORY_MMAP;
            // On POLLERR the DQBUF below says why (ENODEV: unplugged, EIO: the stream failed).
            if (sys_.ioctl(fd_, VIDIOC_DQBUF, &b) != 0) {
                int e = errno;
                if (e == EAGAIN && !(p.revents & POLLERR))
                    continue;
                if (e == ENODEV || (p.revents & POLLHUP))
                    throw CameraError(name_ + ": the device was unplugged (VIDIOC_DQBUF: " +
                                      std::strerror(e) + ")");
                if (e == EIO)
                    // videobuf2 returns EIO only once the driver has marked the queue failed
                    // (vb2_queue_error); every later DQBUF and QBUF fails the same way until
                    // the stream is stopped, so this is the end of the stream, not one frame.
                    throw CameraError(name_ + ": the driver stopped the stream with a fatal "
                                              "error (VIDIOC_DQBUF: EIO)");
                if (p.revents & POLLERR)
                    throw CameraError(
                        name_ + ": device error (POLLERR; VIDIOC_DQBUF: " + std::strerror(e) + ")");
                throw CameraError(name_ + ": VIDIOC_DQBUF: " + std::strerror(e));
            }
            if (b.index >= buffers_.size())
                throw CameraError(name_ + ": driver returned buffer index " +
                                  std::to_string(b.index));
            const std::uint64_t seq = unwrap_sequence(b.sequence);
            if (b.flags & V4L2_BUF_FLAG_ERROR) {
                stats_.errors++;
                tracker_.discard(seq, stats_);
            } else if (tracker_.accept(seq, stats_)) {
                size_t used = b.bytesused ? b.bytesused : buffers_[b.index].len;
                f.image = convert_v4l2(buffers_[b.index].ptr, std::min(used, buffers_[b.index].len),
                                       fourcc_, width_, height_, stride_, &f.bits);
                f.sequence = seq;
                f.timestamp_ns = checked_timestamp(b.timestamp);
                f.clock = Clock::HostMonotonic;
                queue(b.index);
                return true;
            }
            queue(b.index);
        }
    }

  private:
    struct Buffer {
        void *ptr;
        size_t len;
    };

    void xioctl(unsigned long req, void *arg, const char *what) {
        int r;
        do {
            r = sys_.ioctl(fd_, req, arg);
        } while (r != 0 && errno == EINTR);
        if (r != 0) {
            int e = errno;
            std::string msg = name_ + ": " + what + ": " + std::strerror(e);
            if (e == EBUSY)
                msg += " (the device is in use by another program)";
            if (e == ENODEV)
                msg += " (the device was unplugged)";
            throw CameraError(msg);
        }
    }

    // v4l2_buffer.sequence is 32 bits and wraps (after 2^32 frames, or sooner where a driver
    // starts it high); the frame number handed on is the 64-bit continuation, so a wrap is
    // neither a run of duplicates nor a drop.
    std::uint64_t unwrap_sequence(std::uint32_t s) {
        if (!have_seq_) {
            have_seq_ = true;
            seq_ = s;
            return seq_;
        }
        auto d = static_cast<std::int32_t>(s - static_cast<std::uint32_t>(seq_));
        if (d > 0) {
            seq_ += static_cast<std::uint64_t>(d);
            return seq_;
        }
        const auto back = static_cast<std::uint64_t>(-static_cast<std::int64_t>(d));
        return back <= seq_ ? seq_ - back : 0; // an older or repeated frame: a duplicate
    }

    // Buffer timestamps must be CLOCK_MONOTONIC (the scan pairs them with the controller's
    // records on that clock). A driver whose clock wrapped, or stamps another clock, gives
    // times far from now; that is refused by name rather than handed on as a wrong time.
    std::int64_t checked_timestamp(const timeval &tv) {
        const std::uint64_t ns = static_cast<std::uint64_t>(tv.tv_sec) * 1000000000ull +
                                 static_cast<std::uint64_t>(tv.tv_usec) * 1000ull;
        timespec now{};
        clock_gettime(CLOCK_MONOTONIC, &now);
        const std::int64_t now_ns =
            static_cast<std::int64_t>(now.tv_sec) * 1000000000 + now.tv_nsec;
        // Drivers may stamp the end of a frame still being read out: a little ahead is normal.
        constexpr std::int64_t kAhead = 1000000000;
        if (ns > static_cast<std::uint64_t>(now_ns + kAhead))
            throw CameraError(name_ + ": buffer timestamp " + std::to_string(ns / 1000000000ull) +
                              " s is ahead of CLOCK_MONOTONIC (" +
                              std::to_string(now_ns / 1000000000) +
                              " s): the driver's clock wrapped or is not monotonic");
        return static_cast<std::int64_t>(ns);
    }

    void queue(unsigned index) {
        v4l2_buffer b{};
        b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        b.memory = V4L2_MEMORY_MMAP;
        b.index = index;
        xioctl(VIDIOC_QBUF, &b, "VIDIOC_QBUF");
    }

    // Control by id when the driver has it; returns false when it does not.
    bool set_control(std::uint32_t id, std::int32_t value, const char *what) {
        v4l2_queryctrl q{};
        q.id = id;
        if (sys_.ioctl(fd_, VIDIOC_QUERYCTRL, &q) != 0 || (q.flags & V4L2_CTRL_FLAG_DISABLED))
            return false;
        if (value < q.minimum || value > q.maximum)
            throw Error(name_ + ": " + what + " " + std::to_string(value) +
                        " outside the driver's " + std::to_string(q.minimum) + ".." +
                        std::to_string(q.maximum));
        v4l2_control c{id, value};
        xioctl(VIDIOC_S_CTRL, &c, what);
        return true;
    }

    // The first control whose name contains one of the words (case-insensitive).
    bool find_control(const std::vector<std::string> &words, v4l2_queryctrl &out) {
        v4l2_queryctrl q{};
        q.id = V4L2_CTRL_FLAG_NEXT_CTRL;
        while (sys_.ioctl(fd_, VIDIOC_QUERYCTRL, &q) == 0) {
            std::string n(reinterpret_cast<const char *>(q.name));
            std::transform(n.begin(), n.end(), n.begin(),
                           [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
            for (const auto &w : words)
                if (n.find(w) != std::string::npos && !(q.flags & V4L2_CTRL_FLAG_DISABLED)) {
                    out = q;
                    return true;
                }
            q.id |= V4L2_CTRL_FLAG_NEXT_CTRL;
        }
        return false;
    }

    void setup() {
        v4l2_capability cap{};
        xioctl(VIDIOC_QUERYCAP, &cap, "VIDIOC_QUERYCAP");
        std::uint32_t caps =
            (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
        if (!(caps & V4L2_CAP_VIDEO_CAPTURE))
            throw Error(name_ + ": not a video capture device");
        if (!(caps & V4L2_CAP_STREAMING))
            throw Error(name_ + ": the driver does not support streaming I/O");
        card_ = reinterpret_cast<const char *>(cap.card);

        v4l2_format fmt{};
        fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        xioctl(VIDIOC_G_FMT, &fmt, "VIDIOC_G_FMT");
        if (settings_.width > 0)
            fmt.fmt.pix.width = static_cast<unsigned>(settings_.width);
        if (settings_.height > 0)
            fmt.fmt.pix.height = static_cast<unsigned>(settings_.height);
        std::vector<std::uint32_t> wanted;
        if (settings_.format == "auto")
            wanted = {V4L2_PIX_FMT_Y16, V4L2_PIX_FMT_Y10, V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_YUYV};
        else
            wanted = {format_fourcc(settings_.format, name_)};
        bool ok = false;
        for (std::uint32_t w : wanted) {
            v4l2_format f = fmt;
            f.fmt.pix.pixelformat = w;
            f.fmt.pix.field = V4L2_FIELD_NONE;
            xioctl(VIDIOC_S_FMT, &f, "VIDIOC_S_FMT");
            if (f.fmt.pix.pixelformat == w) {
                fmt = f;
                ok = true;
                break;
            }
        }
        if (!ok)
            throw Error(name_ + ": the driver offers none of the formats " +
                        (settings_.format == "auto" ? std::string("Y16, Y10, GREY, YUYV")
                                                    : settings_.format));
        fourcc_ = fmt.fmt.pix.pixelformat;
        width_ = static_cast<int>(fmt.fmt.pix.width);
        height_ = static_cast<int>(fmt.fmt.pix.height);
        stride_ = static_cast<int>(fmt.fmt.pix.bytesperline);
        if ((settings_.width > 0 && width_ != settings_.width) ||
            (settings_.height > 0 && height_ != settings_.height))
            throw Error(name_ + ": the driver cannot capture " + std::to_string(settings_.width) +
                        "x" + std::to_string(settings_.height) + " in " + fourcc_str(fourcc_) +
                        " (it offers " + std::to_string(width_) + "x" + std::to_string(height_) +
                        ")");

        if (settings_.exposure_us > 0) {
            set_control(V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL, "manual exposure");
            // V4L2_CID_EXPOSURE_ABSOLUTE is in units of 100 us; many sensor drivers expose
            // V4L2_CID_EXPOSURE in lines instead, which needs the line time: not guessed here.
            if (!set_control(V4L2_CID_EXPOSURE_ABSOLUTE, std::max(1, settings_.exposure_us / 100),
                             "exposure"))
                throw Error(name_ + ": the driver has no absolute exposure control (set the "
                                    "exposure with the driver's own control, or use libcamera)");
        }
        if (settings_.gain > 0) {
            auto g = static_cast<std::int32_t>(settings_.gain);
            set_control(V4L2_CID_AUTOGAIN, 0, "automatic gain off");
            if (!set_control(V4L2_CID_ANALOGUE_GAIN, g, "analogue gain") &&
                !set_control(V4L2_CID_GAIN, g, "gain"))
                throw Error(name_ + ": the driver has no gain control");
        }
        if (settings_.external_trigger) {
            v4l2_queryctrl q{};
            if (!find_control({"trigger"}, q))
                throw Error(name_ + " (" + card_ +
                            "): no trigger control; enable the external trigger the driver's "
                            "way (see host/src/camera/README.md) and set external_trigger off");
            std::int32_t v = q.type == V4L2_CTRL_TYPE_BOOLEAN ? 1 : std::min(q.maximum, 1);
            v4l2_control c{q.id, v};
            xioctl(VIDIOC_S_CTRL, &c, "trigger mode");
        }
    }

    void unmap() {
        for (auto &b : buffers_)
            sys_.munmap(b.ptr, b.len);
        buffers_.clear();
        if (fd_ >= 0) {
            v4l2_requestbuffers req{};
            req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
            req.memory = V4L2_MEMORY_MMAP;
            sys_.ioctl(fd_, VIDIOC_REQBUFS, &req); // count 0 frees them
        }
    }

    void release() {
        if (fd_ < 0)
            return;
        stop();
        sys_.close(fd_);
        fd_ = -1;
    }

    std::string path_, name_, card_;
    CameraSettings settings_;
    V4l2Sys &sys_;
    int fd_ = -1;
    std::uint32_t fourcc_ = 0;
    int width_ = 0, height_ = 0, stride_ = 0;
    std::vector<Buffer> buffers_;
    bool streaming_ = false;
    bool have_seq_ = false;
    std::uint64_t seq_ = 0;
    SequenceTracker tracker_;
    CameraStats stats_;
};

} // namespace

std::unique_ptr<Camera> open_v4l2(const std::string &path, const CameraSettings &settings,
                                  V4l2Sys &sys) {
    return std::make_unique<V4l2Camera>(path, settings, sys);
}

std::vector<CameraInfo> list_v4l2() {
    std::vector<CameraInfo> out;
    std::error_code ec;
    for (const auto &e : std::filesystem::directory_iterator("/dev", ec)) {
        std::string n = e.path().filename().string();
        if (n.rfind("video", 0) != 0)
            continue;
        int fd = ::open(e.path().c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
        if (fd < 0)
            continue;
        v4l2_capability cap{};
        if (::ioctl(fd, VIDIOC_QUERYCAP, &cap) == 0) {
            std::uint32_t caps =
                (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
            if ((caps & V4L2_CAP_VIDEO_CAPTURE) && (caps & V4L2_CAP_STREAMING))
                out.push_back({"v4l2:" + e.path().string(),
                               std::string(reinterpret_cast<const char *>(cap.card)) + " (" +
                                   reinterpret_cast<const char *>(cap.driver) + ")"});
        }
        ::close(fd);
    }
    std::sort(out.begin(), out.end(),
              [](const CameraInfo &a, const CameraInfo &b) { return a.spec < b.spec; });
    return out;
}

} // namespace fringe::camera
