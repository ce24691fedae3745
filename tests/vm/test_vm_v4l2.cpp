// The V4L2 backend on a real driver: vivid (the kernel's virtual V4L2 capture driver), run by
// tests/vm/vm-run.sh inside Debian's own kernel under QEMU. Needs /dev/video0 to be vivid's video
// capture node (vivid loaded with n_devs=1 node_types=0x1); anywhere else it fails, it never
// passes by skipping.
//
// vivid's test pattern is a gray ramp moving right by a fixed step per frame period, and vivid
// moves it for frames it drops too. So the picture itself says which frame period it belongs to,
// independently of v4l2_buffer.sequence: every delivered frame is checked to show the shift its
// sequence number predicts (never a frame attributed to the wrong pattern), and the drop count
// against the number of frame periods the capture spanned.
#include "camera/v4l2_camera.hpp"

#include <linux/videodev2.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <fcntl.h>
#include <sys/ioctl.h>
#include <time.h>
#include <unistd.h>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using namespace fringe::camera;

namespace {

const char *kDev = "/dev/video0";
constexpr int kW = 640, kH = 480;

double now_s() {
    timespec t{};
    clock_gettime(CLOCK_MONOTONIC, &t);
    return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_nsec) * 1e-9;
}

// A second handle on the device for vivid's controls (they may be set while another handle
// streams, as v4l2-ctl would).
struct Ctl {
    int fd;
    Ctl() {
        fd = ::open(kDev, O_RDWR | O_CLOEXEC);
        if (fd < 0)
            fail_msg("%s: cannot open: %s (is vivid loaded?)", kDev, std::strerror(errno));
        v4l2_capability cap{};
        if (::ioctl(fd, VIDIOC_QUERYCAP, &cap) != 0 ||
            std::strcmp(reinterpret_cast<const char *>(cap.driver), "vivid") != 0)
            fail_msg("%s is not vivid's capture node (driver '%s')", kDev,
                     reinterpret_cast<const char *>(cap.driver));
    }
    ~Ctl() { ::close(fd); }
    std::uint32_t id(const char *name) {
        v4l2_queryctrl q{};
        q.id = V4L2_CTRL_FLAG_NEXT_CTRL;
        while (::ioctl(fd, VIDIOC_QUERYCTRL, &q) == 0) {
            if (std::strcmp(reinterpret_cast<const char *>(q.name), name) == 0)
                return q.id;
            q.id |= V4L2_CTRL_FLAG_NEXT_CTRL;
        }
        fail_msg("vivid has no control '%s'", name);
        return 0;
    }
    void set(const char *name, int value) {
        v4l2_control c{id(name), value};
        if (::ioctl(fd, VIDIOC_S_CTRL, &c) != 0)
            fail_msg("setting vivid control '%s' = %d: %s", name, value, std::strerror(errno));
    }
    std::uint32_t fourcc() {
        v4l2_format f{};
        f.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        assert_int_equal(::ioctl(fd, VIDIOC_G_FMT, &f), 0);
        return f.fmt.pix.pixelformat;
    }
    // Frame period in seconds after asking for 30 frames/s.
    double set_rate() {
        v4l2_streamparm p{};
        p.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        p.parm.capture.timeperframe = {1, 30};
        if (::ioctl(fd, VIDIOC_S_PARM, &p) != 0)
            fail_msg("VIDIOC_S_PARM: %s", std::strerror(errno));
        const auto &t = p.parm.capture.timeperframe;
        return static_cast<double>(t.numerator) / t.denominator;
    }
    // The standard scene of these tests: moving gray ramp, no text, every fault off.
    void defaults() {
        set("Test Pattern", 20);       // Gray Ramp
        set("OSD Text Mode", 2);       // None
        set("Horizontal Movement", 4); // Move Right Slow
        set("Percentage of Dropped Buffers", 0);
        set("Wrap Sequence Number", 0);
        set("Wrap Timestamp", 0);
    }
};

CameraSettings settings(const char *format) {
    CameraSettings s;
    s.width = kW;
    s.height = kH;
    s.format = format;
    s.buffers = 6;
    return s;
}

template <typename F> std::string error_of(F f) {
    try {
        f();
    } catch (const std::exception &e) {
        return e.what();
    }
    return "";
}

struct Captured {
    std::uint64_t sequence;
    std::int64_t ts;
    std::vector<int> row; // the middle row, 8-bit scale
};

Captured keep(const Frame &f) {
    Captured c{f.sequence, f.timestamp_ns, {}};
    c.row.resize(kW);
    for (int x = 0; x < kW; x++)
        c.row[static_cast<size_t>(x)] = f.image.depth() == CV_8U
                                            ? f.image.at<std::uint8_t>(kH / 2, x)
                                            : f.image.at<std::uint16_t>(kH / 2, x) >> 8;
    return c;
}

// Shift s (0..W-1) with row(x) = ref(x - s), by the least sum of absolute differences.
int shift_of(const std::vector<int> &row, const std::vector<int> &ref) {
    long best = -1;
    int arg = 0;
    for (int s = 0; s < kW; s++) {
        long sad = 0;
        for (int x = 0; x < kW; x++)
            sad +=
                std::abs(row[static_cast<size_t>(x)] - ref[static_cast<size_t>((x - s + kW) % kW)]);
        if (best < 0 || sad < best) {
            best = sad;
            arg = s;
        }
    }
    return arg;
}

// Every frame shows the ramp where its sequence number says: shift = step * (seq - seq0) mod W.
// The step comes from the first pair of frames one period apart. Returns the step.
int check_attribution(const std::vector<Captured> &c, const char *what) {
    assert_true(c.size() >= 3);
    int step = -1;
    for (size_t i = 1; i < c.size() && step < 0; i++)
        if (c[i].sequence == c[i - 1].sequence + 1)
            step = (shift_of(c[i].row, c[0].row) - shift_of(c[i - 1].row, c[0].row) + kW) % kW;
    if (step <= 0)
        fail_msg("%s: no two consecutive frames, or the ramp does not move", what);
    int bad = 0;
    for (const auto &f : c) {
        const auto d = static_cast<long long>(f.sequence - c[0].sequence);
        const int want = static_cast<int>((d * step) % kW);
        const int got = shift_of(f.row, c[0].row);
        const int err = std::min((got - want + kW) % kW, (want - got + kW) % kW);
        if (err > 1) {
            std::printf("  %s: frame %llu shows shift %d, its sequence says %d\n", what,
                        static_cast<unsigned long long>(f.sequence), got, want);
            bad++;
        }
    }
    assert_int_equal(bad, 0);
    return step;
}

struct Run {
    std::vector<Captured> frames;
    CameraStats stats;
    std::uint64_t span = 0; // frame periods from the first frame to the last, inclusive
};

// Streams `n` frames; `at` is called before frame `trigger` is grabbed (a fault injected
// mid-stream).
template <typename F> Run capture(Camera &cam, int n, int trigger, F at) {
    Run r;
    cam.start();
    for (int i = 0; i < n; i++) {
        if (i == trigger)
            at();
        Frame f;
        if (!cam.grab(f, 3000))
            fail_msg("no frame within 3 s (frame %d)", i);
        assert_int_equal(f.image.cols, kW);
        assert_int_equal(f.image.rows, kH);
        r.frames.push_back(keep(f));
    }
    r.stats = cam.stats();
    cam.stop();
    r.span = r.frames.back().sequence - r.frames.front().sequence + 1;
    return r;
}

void report(const char *what, const Run &r, double wall) {
    std::printf(
        "vivid %-28s frames %3llu  dropped %3llu  errors %llu  duplicates %llu  periods %3llu"
        "  (%.1f s)\n",
        what, static_cast<unsigned long long>(r.stats.frames),
        static_cast<unsigned long long>(r.stats.drops),
        static_cast<unsigned long long>(r.stats.errors),
        static_cast<unsigned long long>(r.stats.duplicates),
        static_cast<unsigned long long>(r.span), wall);
    std::fflush(stdout);
}

void test_formats(void **) {
    Ctl ctl;
    ctl.defaults();
    struct Case {
        const char *format;
        std::uint32_t fourcc;
        int bits;
    } cases[] = {{"grey", V4L2_PIX_FMT_GREY, 8},
                 {"y10", V4L2_PIX_FMT_Y10, 16},
                 {"y16", V4L2_PIX_FMT_Y16, 16},
                 {"auto", V4L2_PIX_FMT_Y16, 16}};
    for (const auto &k : cases) {
        auto cam = open_v4l2(kDev, settings(k.format));
        assert_int_equal(ctl.fourcc(), k.fourcc);
        assert_int_equal(cam->size().width, kW);
        assert_int_equal(cam->size().height, kH);
        cam->start();
        Frame f;
        assert_true(cam->grab(f, 3000));
        assert_int_equal(f.bits, k.bits);
        double lo, hi;
        cv::minMaxLoc(f.image, &lo, &hi);
        assert_true(hi > lo); // the ramp, not a constant picture
        if (k.fourcc == V4L2_PIX_FMT_Y10) {
            for (int x = 0; x < kW; x++)
                assert_int_equal(f.image.at<std::uint16_t>(kH / 2, x) % 64, 0); // 10 bits << 6
        }
        cam->stop();
    }
    // A size the driver does not offer: one clear error.
    CameraSettings s = settings("grey");
    s.width = 641;
    s.height = 479;
    std::string e = error_of([&] { open_v4l2(kDev, s); });
    assert_true(e.find("cannot capture 641x479") != std::string::npos);
}

void test_clean_stream(void **) {
    Ctl ctl;
    ctl.defaults();
    ctl.set_rate();
    auto cam = open_v4l2(kDev, settings("grey"));
    double t0 = now_s();
    Run r = capture(*cam, 40, -1, [] {});
    report("clean stream", r, now_s() - t0);
    check_attribution(r.frames, "clean stream");
    assert_int_equal(r.stats.frames, 40);
    assert_int_equal(r.stats.frames + r.stats.drops, r.span);
    assert_int_equal(r.stats.errors, 0);
    assert_int_equal(r.stats.duplicates, 0);
}

void test_dropped_percentage(void **) {
    Ctl ctl;
    ctl.defaults();
    ctl.set_rate();
    auto cam = open_v4l2(kDev, settings("grey"));
    ctl.set("Percentage of Dropped Buffers", 50);
    double t0 = now_s();
    Run r = capture(*cam, 60, -1, [] {});
    ctl.set("Percentage of Dropped Buffers", 0);
    report("50 % dropped buffers", r, now_s() - t0);
    check_attribution(r.frames, "50 % dropped");
    // Every period is accounted for: delivered or counted as dropped.
    assert_int_equal(r.stats.frames + r.stats.drops, r.span);
    // vivid drops each buffer with probability 1/2: over 60+ delivered frames fewer than a
    // quarter or more than three quarters of the periods is far outside chance (the upper bound
    // is loose: a stalled guest loses periods too).
    assert_true(r.stats.drops * 4 >= r.span);
    assert_true(r.stats.drops * 4 <= r.span * 3 + 40);
}

void test_error_flag(void **) {
    Ctl ctl;
    ctl.defaults();
    ctl.set_rate();
    auto cam = open_v4l2(kDev, settings("grey"));
    double t0 = now_s();
    Run r = capture(*cam, 20, 5, [&] { ctl.set("Inject V4L2_BUF_FLAG_ERROR", 1); });
    report("one V4L2_BUF_FLAG_ERROR", r, now_s() - t0);
    check_attribution(r.frames, "error flag");
    assert_int_equal(r.stats.errors, 1);
    assert_int_equal(r.stats.frames + r.stats.drops + r.stats.errors, r.span);
}

void test_sequence_wrap(void **) {
    Ctl ctl;
    ctl.defaults();
    ctl.set_rate();
    ctl.set("Wrap Sequence Number", 1); // the sequence starts 128 frames before 2^32
    auto cam = open_v4l2(kDev, settings("grey"));
    double t0 = now_s();
    Run r = capture(*cam, 160, -1, [] {});
    ctl.set("Wrap Sequence Number", 0);
    report("sequence wrap", r, now_s() - t0);
    assert_true(r.frames.front().sequence < 0x100000000ull);
    assert_true(r.frames.back().sequence > 0x100000000ull); // continued past the wrap
    check_attribution(r.frames, "sequence wrap");
    assert_int_equal(r.stats.duplicates, 0);
    assert_int_equal(r.stats.frames, 160);
    assert_int_equal(r.stats.frames + r.stats.drops, r.span);
}

void test_timestamp_wrap(void **) {
    Ctl ctl;
    ctl.defaults();
    for (int mode : {1, 2}) { // 64 bit (16 s before 2^63 ns), 32 bit (16 s before 2^31 s)
        ctl.set("Wrap Timestamp", mode);
        auto cam = open_v4l2(kDev, settings("grey"));
        cam->start();
        Frame f;
        std::string e = error_of([&] { cam->grab(f, 3000); });
        std::printf("vivid wrap timestamp %d: %s\n", mode, e.c_str());
        assert_true(e.find("v4l2:/dev/video0: buffer timestamp") != std::string::npos);
        assert_true(e.find("ahead of CLOCK_MONOTONIC") != std::string::npos);
        cam->stop();
    }
    ctl.set("Wrap Timestamp", 0);
    auto cam = open_v4l2(kDev, settings("grey")); // and back to normal
    cam->start();
    Frame f;
    assert_true(cam->grab(f, 3000));
}

void test_fatal_streaming_error(void **) {
    Ctl ctl;
    ctl.defaults();
    auto cam = open_v4l2(kDev, settings("grey"));
    cam->start();
    Frame f;
    assert_true(cam->grab(f, 3000));
    ctl.set("Inject Fatal Streaming Error", 1);
    std::string e;
    for (int i = 0; i < 10 && e.empty(); i++) // frames already done may come first
        e = error_of([&] { cam->grab(f, 3000); });
    std::printf("vivid fatal streaming error: %s\n", e.c_str());
    assert_true(e.find("the driver stopped the stream with a fatal error (VIDIOC_DQBUF: EIO)") !=
                std::string::npos);
    // Stopping clears the queue's error: a new stream delivers again.
    cam->stop();
    cam->start();
    assert_true(cam->grab(f, 3000));
}

void test_disconnect(void **) { // last: vivid's node is gone afterwards
    Ctl ctl;
    ctl.defaults();
    auto cam = open_v4l2(kDev, settings("grey"));
    cam->start();
    Frame f;
    assert_true(cam->grab(f, 3000));
    ctl.set("Disconnect", 1);
    std::string e;
    for (int i = 0; i < 10 && e.empty(); i++)
        e = error_of([&] { cam->grab(f, 3000); });
    std::printf("vivid disconnect: %s\n", e.c_str());
    assert_true(e.find("v4l2:/dev/video0: the device was unplugged") != std::string::npos);
    cam.reset(); // stop and close on the vanished node: no crash, no hang
    e = error_of([&] { open_v4l2(kDev, settings("grey")); });
    assert_true(e.find("v4l2:/dev/video0: cannot open") != std::string::npos);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_formats),
        cmocka_unit_test(test_clean_stream),
        cmocka_unit_test(test_dropped_percentage),
        cmocka_unit_test(test_error_flag),
        cmocka_unit_test(test_sequence_wrap),
        cmocka_unit_test(test_timestamp_wrap),
        cmocka_unit_test(test_fatal_streaming_error),
        cmocka_unit_test(test_disconnect),
    };
    return cmocka_run_group_tests_name("vm_v4l2", tests, nullptr, nullptr);
}
