// Camera factory and the backends that need no hardware: replay, sequence accounting, clear
// errors for bad specs and for libcamera without a camera.
#include "camera/camera.hpp"
#include "camera/libcamera_camera.hpp"
#include "io/frames.hpp"

#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <fstream>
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

std::string g_dir;

template <typename F> std::string error_of(F f) {
    try {
        f();
    } catch (const std::exception &e) {
        return e.what();
    }
    return "";
}

void test_sequence_tracker(void **) {
    SequenceTracker t;
    CameraStats s;
    assert_true(t.accept(5, s));
    assert_true(t.accept(6, s));
    assert_false(t.accept(6, s)); // duplicate
    assert_true(t.accept(9, s));  // 7 and 8 lost
    assert_false(t.accept(8, s)); // late, older than the last: discarded as a duplicate
    assert_int_equal(s.frames, 3);
    assert_int_equal(s.drops, 2);
    assert_int_equal(s.duplicates, 2);
}

void test_replay(void **) {
    std::string dir = g_dir + "/frames";
    std::vector<cv::Mat> frames;
    for (int i = 0; i < 3; i++)
        frames.push_back(cv::Mat(12, 16, CV_16U, cv::Scalar(1000 * (i + 1))));
    io::write_frames(dir, frames);
    auto cam = open_camera("replay:" + dir, CameraSettings{});
    assert_int_equal(cam->size().width, 16);
    cam->start();
    Frame f;
    for (int i = 0; i < 3; i++) {
        assert_true(cam->grab(f, 10));
        assert_int_equal(f.sequence, i);
        assert_int_equal(f.bits, 16);
        assert_int_equal(f.image.at<std::uint16_t>(3, 3), 1000 * (i + 1));
    }
    assert_false(cam->grab(f, 10));
    assert_int_equal(cam->stats().frames, 3);
    // A frame of another size in the middle is an error naming it.
    cv::imwrite(dir + "/frame_0001.png", cv::Mat(5, 5, CV_16U, cv::Scalar(1)));
    auto cam2 = open_replay(dir);
    cam2->start();
    assert_true(cam2->grab(f, 10));
    std::string e = error_of([&] { cam2->grab(f, 10); });
    assert_true(e.find("frame_0001.png") != std::string::npos);
}

void test_bad_specs(void **) {
    std::string e = error_of([] { open_camera("webcam0", CameraSettings{}); });
    assert_true(e.find("unknown kind") != std::string::npos);
    e = error_of([&] { open_camera("replay:" + g_dir + "/none", CameraSettings{}); });
    assert_true(e.find("not a directory") != std::string::npos);
    std::filesystem::create_directories(g_dir + "/empty");
    e = error_of([&] { open_camera("replay:" + g_dir + "/empty", CameraSettings{}); });
    assert_true(e.find("no frame_0000.png") != std::string::npos);
    CameraSettings s;
    s.buffers = 1;
    e = error_of([&] { open_camera("replay:" + g_dir, s); });
    assert_true(e.find("buffers must be 2..32") != std::string::npos);
    e = error_of([] { open_camera("sim", CameraSettings{}); });
    assert_true(e.find("sim bench") != std::string::npos);
}

void test_libcamera_without_camera(void **) {
    // This machine has no camera: the backend must say so, not crash or hang.
    if (!list_libcamera().empty()) {
        skip();
        return;
    }
    std::string e = error_of([] { open_camera("libcamera", CameraSettings{}); });
    assert_true(e.find("libcamera") != std::string::npos);
    assert_true(e.find("no cameras") != std::string::npos ||
                e.find("no libcamera") != std::string::npos);
    e = error_of([] { open_camera("libcamera:3", CameraSettings{}); });
    assert_true(e.find("libcamera") != std::string::npos);
}

} // namespace

int main() {
    char tmpl[] = "/tmp/fringe-camera-XXXXXX";
    g_dir = mkdtemp(tmpl);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sequence_tracker),
        cmocka_unit_test(test_replay),
        cmocka_unit_test(test_bad_specs),
        cmocka_unit_test(test_libcamera_without_camera),
    };
    int rc = cmocka_run_group_tests_name("camera", tests, nullptr, nullptr);
    std::filesystem::remove_all(g_dir);
    return rc;
}
