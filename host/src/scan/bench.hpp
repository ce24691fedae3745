// The sim bench: the sim firmware (build/bin/fringe-trigger-sim, a child process in virtual
// time), a sim projector (the pattern images, indexed as on the DMD bus) and the sim camera
// (render::Renderer) wired as on a real bench. The camera takes a frame only when CAM_TRIG
// pulses: the firmware's bench stream reports each exposure ('<tick> FRAME <index> <ticks>'
// when CAM_TRIG falls, index = the pattern the DMD showed), the camera renders that pattern and
// delivers the frame through the ordinary camera::Camera interface, timestamped at the start of
// the exposure on the controller's clock. CAM_STROBE is answered by the firmware's camera model.
//
// Faults: dropped strobes (firmware option), dropped, duplicated or late frames (camera), and a
// controller reset mid-scan (the firmware process is killed and started again).
#pragma once

#include "camera/camera.hpp"
#include "geometry/calibration.hpp"
#include "render/renderer.hpp"

#include "fringe/proto.h"

#include <atomic>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace fringe::scan {

struct BenchFaults {
    int drop_strobe_every = 0;     // the camera misses every Nth strobe (firmware side)
    int drop_frame_every = 0;      // every Nth frame is lost (its sequence number is skipped)
    int duplicate_frame_every = 0; // every Nth frame is delivered twice
    int late_frame_every = 0;      // every Nth frame is delivered late ...
    int late_ms = 300;             // ... by this much wall time
    int reset_at_frame = -1;       // the controller resets when this frame (0-based) is taken
};

struct BenchOptions {
    std::string sim_binary = "build/bin/fringe-trigger-sim";
    std::string work_dir; // sockets live here; empty: a fresh /tmp/fringe-bench-XXXXXX
    render::Scene scene;
    geometry::Calibration calib;
    render::RenderOptions render;
    BenchFaults faults;
};

// The default bench scene and rig: the standard sphere on a plane seen by a camera of
// `width` x `height` (focal length scaled from the standard 640x480 rig) and a 640x360
// projector.
geometry::Calibration bench_rig(int width, int height);
BenchOptions default_bench(int width = 160, int height = 120);

// Runs a child process; kill_hard() sends SIGKILL, the destructor SIGTERM then SIGKILL. The child
// gets SIGTERM when the thread that started it exits (PR_SET_PDEATHSIG), so it never outlives
// its owner.
class ChildProcess {
  public:
    ChildProcess(const std::vector<std::string> &argv, const std::string &log_path);
    ~ChildProcess();
    bool running();
    void kill_hard();
    void terminate(int grace_ms = 2000);
    int pid() const { return pid_; }

  private:
    int pid_ = -1;
};

// The sim camera wired to the CAM_TRIG of a controller whose lines the host cannot observe (the
// QEMU build): it exposes when the controller's event record of a trigger arrives (the record is
// the controller's word that CAM_TRIG pulsed with that pattern latched), renders that pattern and
// stamps the frame with the record's time on the controller's clock. Such a camera has no
// strobe output, so scans with it set require_strobe to false.
class TriggeredSimCamera : public camera::Camera {
  public:
    TriggeredSimCamera(const render::Scene &scene, const geometry::Calibration &calib,
                       const render::RenderOptions &opt);
    void load_patterns(std::vector<cv::Mat> patterns);
    void set_scene(const render::Scene &scene); // sim only: see SimBench::set_scene
    void trigger(const proto_event_t &record, std::uint32_t timer_hz);
    std::string name() const override { return "sim-triggered"; }
    cv::Size size() const override;
    void start() override;
    void stop() override;
    bool grab(camera::Frame &frame, int timeout_ms) override;
    camera::CameraStats stats() const override;

  private:
    std::unique_ptr<render::Renderer> renderer_;
    mutable std::mutex mutex_;
    std::condition_variable cv_;
    std::vector<cv::Mat> patterns_;
    std::deque<camera::Frame> queue_;
    bool running_ = false;
    std::uint64_t sequence_ = 0;
    camera::CameraStats stats_;
};

class SimBench {
  public:
    explicit SimBench(BenchOptions opt);
    ~SimBench();
    std::string controller_uri() const { return "unix:" + dir_ + "/trigger.sock"; }
    // The DMD's images (index = pattern index on the bus). Set before a run.
    void load_patterns(std::vector<cv::Mat> patterns);
    // The sim camera (one per bench). It stays valid across controller resets.
    camera::Camera &camera();
    // Power-cycles the controller: kills the firmware process and starts a fresh one.
    void reset_controller();
    int controller_starts() const { return starts_; }
    const geometry::Calibration &calibration() const { return opt_.calib; }
    const render::Renderer &renderer() const { return *renderer_; }
    // Sim only: the camera sees `scene` from the next frame on (the board of a guided
    // calibration moved to its next pose). Throws fringe::Error for an invalid scene.
    void set_scene(const render::Scene &scene);

  private:
    friend class SimCamera;
    void start_firmware();
    void bench_reader();
    void on_frame(std::uint64_t tick, int pattern, std::uint64_t exposure_ticks);

    BenchOptions opt_;
    std::string dir_;
    bool own_dir_ = false;
    std::unique_ptr<ChildProcess> sim_;
    std::unique_ptr<render::Renderer> renderer_;
    std::unique_ptr<camera::Camera> camera_;
    std::thread reader_;
    std::atomic<bool> stop_{false};
    std::atomic<int> bench_fd_{-1};
    std::mutex mutex_;
    std::vector<cv::Mat> patterns_;
    int starts_ = 0;
    std::uint32_t timer_hz_ = 1000000;
    std::atomic<int> frames_taken_{0};
    std::atomic<bool> reset_requested_{false};
};

} // namespace fringe::scan
