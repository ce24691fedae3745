// V4L2 backend against a fake device behind the V4l2Sys seam: format negotiation, controls
// (fixed exposure, gain, trigger mode), mmap streaming, and injected drops, duplicated and late
// buffers, error-flagged buffers, EBUSY, and the faults as videobuf2 drivers show them (checked
// against vivid under QEMU, tests/vm/): a fatal stream error (POLLERR, then EIO from every DQBUF),
// an unplug (POLLERR | POLLHUP, ENODEV), the 32-bit sequence wrapping, and timestamps off
// CLOCK_MONOTONIC. Also the pixel conversions.
#include "camera/v4l2_camera.hpp"

#include <linux/videodev2.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <deque>
#include <map>
#include <set>

#include <sys/mman.h>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using namespace fringe::camera;

namespace {

constexpr std::uint32_t kTriggerCid = V4L2_CID_USER_BASE + 0x1000;

enum class Next { Frame, Drop, Duplicate, Late, Eio, ErrorFlag, Unplug, TimeWrap };

struct FakeV4l2 : V4l2Sys {
    std::set<std::uint32_t> formats{V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_Y10, V4L2_PIX_FMT_YUYV};
    int max_w = 640, max_h = 480;
    v4l2_pix_format pix{};
    std::vector<std::vector<std::uint8_t>> bufs;
    std::deque<unsigned> queued;
    bool streaming = false, busy_fmt = false, has_exposure = true, has_trigger = true;
    // videobuf2's states after vb2_queue_error() and after the device is unregistered.
    bool failed = false, unplugged = false;
    bool endless_duplicates = false; // a driver stuck on one frame number
    std::deque<Next> script;
    std::uint32_t seq = 0, delivered = 0;
    bool have_prev = false;
    std::map<std::uint32_t, std::int32_t> ctrl;
    int opened = 0, closed = 0, unmapped = 0;

    FakeV4l2() {
        pix.width = 320;
        pix.height = 240;
        pix.pixelformat = V4L2_PIX_FMT_YUYV;
    }
    int open(const char *path, int) override {
        if (std::strcmp(path, "/fake/video0") != 0) {
            errno = ENOENT;
            return -1;
        }
        opened++;
        return 42;
    }
    int close(int) override {
        closed++;
        return 0;
    }
    std::vector<v4l2_queryctrl> controls() const {
        std::vector<v4l2_queryctrl> v;
        auto add = [&](std::uint32_t id, const char *name, int type, int lo, int hi) {
            v4l2_queryctrl q{};
            q.id = id;
            std::strcpy(reinterpret_cast<char *>(q.name), name);
            q.type = static_cast<std::uint32_t>(type);
            q.minimum = lo;
            q.maximum = hi;
            v.push_back(q);
        };
        add(V4L2_CID_GAIN, "Gain", V4L2_CTRL_TYPE_INTEGER, 0, 100);
        add(V4L2_CID_AUTOGAIN, "Gain, Automatic", V4L2_CTRL_TYPE_BOOLEAN, 0, 1);
        if (has_exposure) {
            add(V4L2_CID_EXPOSURE_AUTO, "Auto Exposure", V4L2_CTRL_TYPE_MENU, 0, 3);
            add(V4L2_CID_EXPOSURE_ABSOLUTE, "Exposure Time, Absolute", V4L2_CTRL_TYPE_INTEGER, 1,
                10000);
        }
        if (has_trigger)
            add(kTriggerCid, "Trigger Mode", V4L2_CTRL_TYPE_BOOLEAN, 0, 1);
        std::sort(v.begin(), v.end(), [](const auto &a, const auto &b) { return a.id < b.id; });
        return v;
    }
    int bpp() const { return pix.pixelformat == V4L2_PIX_FMT_GREY ? 1 : 2; }
    void fill(unsigned index, std::uint32_t s) {
        auto &b = bufs[index];
        for (unsigned y = 0; y < pix.height; y++)
            for (unsigned x = 0; x < pix.width; x++) {
                unsigned v = (s * 7 + x + y) & (pix.pixelformat == V4L2_PIX_FMT_Y10 ? 0x3FF : 0xFF);
                std::uint8_t *p = b.data() + y * pix.bytesperline + x * bpp();
                if (bpp() == 1) {
                    p[0] = static_cast<std::uint8_t>(v);
                } else if (pix.pixelformat == V4L2_PIX_FMT_YUYV) {
                    p[0] = static_cast<std::uint8_t>(v);
                    p[1] = 128;
                } else {
                    p[0] = static_cast<std::uint8_t>(v & 0xFF);
                    p[1] = static_cast<std::uint8_t>(v >> 8);
                }
            }
    }
    int ioctl(int, unsigned long req, void *arg) override {
        if (unplugged) {
            errno = ENODEV;
            return -1;
        }
        if (failed && (req == VIDIOC_DQBUF || req == VIDIOC_QBUF)) {
            errno = EIO;
            return -1;
        }
        switch (req) {
            case VIDIOC_QUERYCAP: {
                auto *c = static_cast<v4l2_capability *>(arg);
                std::memset(c, 0, sizeof *c);
                std::strcpy(reinterpret_cast<char *>(c->card), "fake sensor");
                std::strcpy(reinterpret_cast<char *>(c->driver), "fake");
                c->capabilities = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
                return 0;
            }
            case VIDIOC_G_FMT:
                static_cast<v4l2_format *>(arg)->fmt.pix = pix;
                return 0;
            case VIDIOC_S_FMT: {
                if (busy_fmt || streaming) {
                    errno = EBUSY;
                    return -1;
                }
                auto &p = static_cast<v4l2_format *>(arg)->fmt.pix;
                if (!formats.count(p.pixelformat))
                    p.pixelformat = V4L2_PIX_FMT_YUYV; // drivers substitute, never fail
                p.width = std::min<unsigned>(p.width, static_cast<unsigned>(max_w));
                p.height = std::min<unsigned>(p.height, static_cast<unsigned>(max_h));
                pix = p;
                pix.bytesperline = pix.width * static_cast<unsigned>(bpp()) + 16; // padded rows
                pix.sizeimage = pix.bytesperline * pix.height;
                p = pix;
                return 0;
            }
            case VIDIOC_REQBUFS: {
                auto *r = static_cast<v4l2_requestbuffers *>(arg);
                bufs.assign(r->count, std::vector<std::uint8_t>(pix.sizeimage));
                queued.clear();
                return 0;
            }
            case VIDIOC_QUERYBUF: {
                auto *b = static_cast<v4l2_buffer *>(arg);
                if (b->index >= bufs.size()) {
                    errno = EINVAL;
                    return -1;
                }
                b->length = pix.sizeimage;
                b->m.offset = b->index * 0x100000u;
                return 0;
            }
            case VIDIOC_QBUF: {
                auto *b = static_cast<v4l2_buffer *>(arg);
                for (unsigned q : queued)
                    if (q == b->index) {
                        errno = EINVAL;
                        return -1;
                    }
                queued.push_back(b->index);
                return 0;
            }
            case VIDIOC_DQBUF: {
                auto *b = static_cast<v4l2_buffer *>(arg);
                if (!streaming || queued.empty()) {
                    errno = EAGAIN;
                    return -1;
                }
                Next n = script.empty() ? Next::Frame : script.front();
                if (!script.empty())
                    script.pop_front();
                if (n == Next::Eio) { // vb2_queue_error(): the queue stays failed until STREAMOFF
                    failed = true;
                    errno = EIO;
                    return -1;
                }
                if (n == Next::Unplug) {
                    unplugged = true;
                    errno = ENODEV;
                    return -1;
                }
                unsigned idx = queued.front();
                queued.pop_front();
                if (n == Next::Drop)
                    seq++; // the driver lost a frame: the next one's sequence jumps
                std::uint32_t s =
                    ((n == Next::Duplicate || endless_duplicates) && have_prev) ? seq - 1 : seq++;
                have_prev = true;
                fill(idx, s);
                std::memset(b, 0, sizeof *b);
                b->index = idx;
                b->sequence = s;
                b->bytesused = pix.sizeimage;
                b->timestamp.tv_sec = 10; // 1 ms per buffer handed out, from 10 s
                b->timestamp.tv_usec = static_cast<long>(delivered++) * 1000;
                if (n == Next::ErrorFlag)
                    b->flags |= V4L2_BUF_FLAG_ERROR;
                if (n == Next::TimeWrap) { // vivid's "Wrap Timestamp: 64 Bit": 16 s before 2^63 ns
                    b->timestamp.tv_sec = 9223372036 - 16;
                    b->timestamp.tv_usec = 854775;
                }
                return 0;
            }
            case VIDIOC_STREAMON:
                streaming = true;
                return 0;
            case VIDIOC_STREAMOFF:
                streaming = false;
                failed = false;
                return 0;
            case VIDIOC_QUERYCTRL: {
                auto *q = static_cast<v4l2_queryctrl *>(arg);
                auto list = controls();
                if (q->id & V4L2_CTRL_FLAG_NEXT_CTRL) {
                    std::uint32_t after = q->id & ~V4L2_CTRL_FLAG_NEXT_CTRL;
                    for (const auto &c : list)
                        if (c.id > after || (after == 0)) {
                            *q = c;
                            return 0;
                        }
                    errno = EINVAL;
                    return -1;
                }
                for (const auto &c : list)
                    if (c.id == q->id) {
                        *q = c;
                        return 0;
                    }
                errno = EINVAL;
                return -1;
            }
            case VIDIOC_S_CTRL: {
                auto *c = static_cast<v4l2_control *>(arg);
                ctrl[c->id] = c->value;
                return 0;
            }
        }
        errno = ENOTTY;
        return -1;
    }
    void *mmap(void *, size_t len, int, int, int, off_t off) override {
        size_t i = static_cast<size_t>(off) / 0x100000u;
        if (i >= bufs.size() || len > bufs[i].size())
            return MAP_FAILED;
        return bufs[i].data();
    }
    int munmap(void *, size_t) override {
        unmapped++;
        return 0;
    }
    int poll(struct pollfd *fds, nfds_t, int) override {
        if (!script.empty() && script.front() == Next::Late) {
            script.pop_front();
            return 0; // nothing within the timeout: the buffer comes late
        }
        if (!script.empty() && script.front() == Next::Unplug) {
            fds[0].revents = POLLERR | POLLHUP | POLLPRI; // v4l2_poll() of an unregistered node
            return 1;
        }
        if (failed || (!script.empty() && script.front() == Next::Eio)) {
            fds[0].revents = POLLERR; // vb2_core_poll() once q->error is set
            return 1;
        }
        fds[0].revents = streaming && !queued.empty() ? POLLIN : 0;
        return fds[0].revents ? 1 : 0;
    }
};

template <typename F> std::string error_of(F f) {
    try {
        f();
    } catch (const std::exception &e) {
        return e.what();
    }
    return "";
}

CameraSettings grey160() {
    CameraSettings s;
    s.width = 160;
    s.height = 120;
    s.format = "grey";
    return s;
}

void test_convert(void **) {
    // 3x2 Y10 with 8 bytes per row (2 bytes of padding): values scaled to 16 bits.
    std::uint8_t y10[16] = {0xFF, 0x03, 0x01, 0x00, 0x00, 0x02, 0xEE, 0xEE,
                            0x10, 0x00, 0x20, 0x00, 0x30, 0x00, 0xEE, 0xEE};
    int bits = 0;
    cv::Mat m = convert_v4l2(y10, sizeof y10, V4L2_PIX_FMT_Y10, 3, 2, 8, &bits);
    assert_int_equal(bits, 16);
    assert_int_equal(m.type(), CV_16U);
    assert_int_equal(m.at<std::uint16_t>(0, 0), 0x3FF << 6);
    assert_int_equal(m.at<std::uint16_t>(0, 1), 1 << 6);
    assert_int_equal(m.at<std::uint16_t>(0, 2), 0x200 << 6);
    assert_int_equal(m.at<std::uint16_t>(1, 2), 0x30 << 6);
    std::uint8_t y16[4] = {0x34, 0x12, 0xFF, 0xFF};
    m = convert_v4l2(y16, sizeof y16, V4L2_PIX_FMT_Y16, 2, 1, 4, &bits);
    assert_int_equal(m.at<std::uint16_t>(0, 0), 0x1234);
    assert_int_equal(m.at<std::uint16_t>(0, 1), 0xFFFF);
    std::uint8_t yuyv[8] = {10, 128, 20, 129, 30, 128, 40, 129};
    m = convert_v4l2(yuyv, sizeof yuyv, V4L2_PIX_FMT_YUYV, 4, 1, 8, &bits);
    assert_int_equal(bits, 8);
    assert_int_equal(m.at<std::uint8_t>(0, 3), 40);
    std::uint8_t grey[6] = {1, 2, 9, 3, 4, 9};
    m = convert_v4l2(grey, sizeof grey, V4L2_PIX_FMT_GREY, 2, 2, 3, &bits);
    assert_int_equal(m.at<std::uint8_t>(1, 1), 4);
    std::string e = error_of([&] { convert_v4l2(grey, 3, V4L2_PIX_FMT_GREY, 2, 2, 3, &bits); });
    assert_true(e.find("too small") != std::string::npos);
}

void test_configure_and_controls(void **) {
    FakeV4l2 fake;
    CameraSettings s = grey160();
    s.exposure_us = 5000;
    s.gain = 12;
    s.external_trigger = true;
    {
        auto cam = open_v4l2("/fake/video0", s, fake);
        assert_int_equal(cam->size().width, 160);
        assert_int_equal(fake.pix.pixelformat, V4L2_PIX_FMT_GREY);
        assert_int_equal(fake.ctrl[V4L2_CID_EXPOSURE_AUTO], V4L2_EXPOSURE_MANUAL);
        assert_int_equal(fake.ctrl[V4L2_CID_EXPOSURE_ABSOLUTE], 50); // 100 us units
        assert_int_equal(fake.ctrl[V4L2_CID_AUTOGAIN], 0);
        assert_int_equal(fake.ctrl[V4L2_CID_GAIN], 12);
        assert_int_equal(fake.ctrl[kTriggerCid], 1);
    }
    assert_int_equal(fake.closed, 1);
    // auto picks the deepest format the driver has (Y10 here, no Y16).
    CameraSettings a;
    a.width = 160;
    a.height = 120;
    auto cam = open_v4l2("/fake/video0", a, fake);
    assert_int_equal(fake.pix.pixelformat, V4L2_PIX_FMT_Y10);
}

void test_config_errors(void **) {
    FakeV4l2 fake;
    CameraSettings s = grey160();
    s.format = "y16";
    std::string e = error_of([&] { open_v4l2("/fake/video0", s, fake); });
    assert_true(e.find("none of the formats y16") != std::string::npos);
    s = grey160();
    s.width = 1920;
    s.height = 1080;
    e = error_of([&] { open_v4l2("/fake/video0", s, fake); });
    assert_true(e.find("cannot capture 1920x1080") != std::string::npos);
    s = grey160();
    s.format = "rgb";
    e = error_of([&] { open_v4l2("/fake/video0", s, fake); });
    assert_true(e.find("format 'rgb'") != std::string::npos);
    s = grey160();
    s.exposure_us = 20000000; // 200000 x 100 us: outside the control's range
    e = error_of([&] { open_v4l2("/fake/video0", s, fake); });
    assert_true(e.find("outside the driver's 1..10000") != std::string::npos);
    fake.has_exposure = false;
    s.exposure_us = 1000;
    e = error_of([&] { open_v4l2("/fake/video0", s, fake); });
    assert_true(e.find("no absolute exposure control") != std::string::npos);
    fake.has_trigger = false;
    s = grey160();
    s.external_trigger = true;
    e = error_of([&] { open_v4l2("/fake/video0", s, fake); });
    assert_true(e.find("no trigger control") != std::string::npos);
    fake.busy_fmt = true;
    e = error_of([&] { open_v4l2("/fake/video0", grey160(), fake); });
    assert_true(e.find("in use by another program") != std::string::npos);
    e = error_of([&] { open_v4l2("/fake/video9", grey160(), fake); });
    assert_true(e.find("v4l2:/fake/video9: cannot open") != std::string::npos);
    e = error_of([] { open_camera("v4l2:/nonexistent/video0", CameraSettings{}); });
    assert_true(e.find("cannot open") != std::string::npos);
    assert_int_equal(fake.opened, fake.closed);
}

void test_streaming_faults(void **) {
    FakeV4l2 fake;
    auto cam = open_v4l2("/fake/video0", grey160(), fake);
    cam->start();
    assert_true(fake.streaming);
    fake.script = {Next::Frame, Next::Drop,      Next::Duplicate,
                   Next::Late,  Next::ErrorFlag, Next::Frame};
    Frame f;
    assert_true(cam->grab(f, 100));
    assert_int_equal(f.sequence, 0);
    assert_int_equal(f.image.at<std::uint8_t>(0, 5), 5);
    assert_int_equal(f.timestamp_ns, 10000000000LL);
    assert_true(cam->grab(f, 100)); // sequence 2: frame 1 dropped by the driver
    assert_int_equal(f.sequence, 2);
    assert_int_equal(f.image.at<std::uint8_t>(0, 0), 14);
    assert_int_equal(cam->stats().drops, 1);
    // The duplicate of 2 is discarded; then the late buffer: grab times out first.
    assert_false(cam->grab(f, 10));
    assert_int_equal(cam->stats().duplicates, 1);
    // The error-flagged buffer (sequence 3) is discarded and counted as an error, not also as
    // a drop: its number was used; the next good frame (4) arrives.
    assert_true(cam->grab(f, 100));
    assert_int_equal(cam->stats().errors, 1);
    assert_int_equal(f.sequence, 4);
    assert_int_equal(cam->stats().drops, 1);
    assert_int_equal(cam->stats().frames, 3);
    cam->stop();
    assert_false(fake.streaming);
    assert_true(fake.unmapped >= 4);
    std::string e = error_of([&] { cam->grab(f, 10); });
    assert_true(e.find("grab before start") != std::string::npos);
}

void test_fatal_eio(void **) {
    // vb2: once the driver fails the queue, poll says POLLERR and DQBUF (and QBUF) EIO until
    // STREAMOFF. That ends the stream with a clear error, the first time and every time after.
    FakeV4l2 fake;
    auto cam = open_v4l2("/fake/video0", grey160(), fake);
    cam->start();
    fake.script = {Next::Frame, Next::Eio};
    Frame f;
    assert_true(cam->grab(f, 100));
    std::string e = error_of([&] { cam->grab(f, 100); });
    assert_true(e.find("v4l2:/fake/video0: the driver stopped the stream with a fatal error "
                       "(VIDIOC_DQBUF: EIO)") != std::string::npos);
    e = error_of([&] { cam->grab(f, 100); });
    assert_true(e.find("fatal error") != std::string::npos);
    cam->stop();
    cam->start(); // a new stream works again
    assert_true(cam->grab(f, 100));
}

void test_unplug(void **) {
    FakeV4l2 fake;
    auto cam = open_v4l2("/fake/video0", grey160(), fake);
    cam->start();
    fake.script = {Next::Frame, Next::Unplug};
    Frame f;
    assert_true(cam->grab(f, 100));
    std::string e = error_of([&] { cam->grab(f, 100); });
    assert_true(e.find("v4l2:/fake/video0: the device was unplugged") != std::string::npos);
    cam.reset(); // stop and close on a vanished device: no crash, fd closed
    assert_int_equal(fake.opened, fake.closed);
}

void test_sequence_wrap(void **) {
    // v4l2_buffer.sequence is 32 bits: across the wrap the frames continue (64-bit numbers),
    // no duplicates, no drops.
    FakeV4l2 fake;
    auto cam = open_v4l2("/fake/video0", grey160(), fake);
    cam->start();
    fake.seq = 0xFFFFFFFEu;
    fake.script = {Next::Frame, Next::Frame, Next::Frame, Next::Drop, Next::Frame};
    Frame f;
    const std::uint64_t want[] = {0xFFFFFFFEull, 0xFFFFFFFFull, 0x100000000ull, 0x100000002ull};
    for (std::uint64_t w : want) {
        assert_true(cam->grab(f, 100));
        assert_int_equal(f.sequence, w);
    }
    assert_int_equal(cam->stats().frames, 4);
    assert_int_equal(cam->stats().duplicates, 0);
    assert_int_equal(cam->stats().drops, 1);
}

void test_endless_duplicates(void **) {
    // Buffers keep coming but each repeats the last number: the grab's timeout still holds.
    FakeV4l2 fake;
    auto cam = open_v4l2("/fake/video0", grey160(), fake);
    cam->start();
    Frame f;
    assert_true(cam->grab(f, 100));
    fake.endless_duplicates = true;
    assert_false(cam->grab(f, 20));
    assert_true(cam->stats().duplicates > 0);
    assert_int_equal(cam->stats().frames, 1);
}

void test_timestamp_off_clock(void **) {
    FakeV4l2 fake;
    auto cam = open_v4l2("/fake/video0", grey160(), fake);
    cam->start();
    fake.script = {Next::Frame, Next::TimeWrap};
    Frame f;
    assert_true(cam->grab(f, 100));
    std::string e = error_of([&] { cam->grab(f, 100); });
    assert_true(e.find("is ahead of CLOCK_MONOTONIC") != std::string::npos);
    assert_true(e.find("wrapped or is not monotonic") != std::string::npos);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_convert),
        cmocka_unit_test(test_configure_and_controls),
        cmocka_unit_test(test_config_errors),
        cmocka_unit_test(test_streaming_faults),
        cmocka_unit_test(test_fatal_eio),
        cmocka_unit_test(test_unplug),
        cmocka_unit_test(test_sequence_wrap),
        cmocka_unit_test(test_timestamp_off_clock),
        cmocka_unit_test(test_endless_duplicates),
    };
    return cmocka_run_group_tests_name("v4l2", tests, nullptr, nullptr);
}
