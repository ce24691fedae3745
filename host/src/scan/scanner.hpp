// The scanner's devices as one object: the controller link (reconnected on demand), the camera,
// the calibration, and the sim bench when the controller is "sim". Used by the daemon and by
// `fringe scan --local`.
#pragma once

#include "scan/bench.hpp"
#include "scan/job.hpp"

#include <mutex>

namespace fringe::scan {

struct ScannerConfig {
    std::string controller = "sim"; // "sim" (the sim bench) or a link URI
    std::string camera = "sim";     // "sim" (the bench camera, or one following the trigger
                                    // records of another controller) or a camera spec
    camera::CameraSettings camera_settings;
    std::string calibration; // calibration file; empty with the sim bench: its own rig
    std::string sim_binary = "build/bin/fringe-trigger-sim";
    int sim_width = 160, sim_height = 120;
    std::string sim_scene; // scene JSON of the sim camera (render/README.md); empty: the standard
    BenchFaults faults;
    int link_timeout_ms = 500;
};

class Scanner {
  public:
    explicit Scanner(const ScannerConfig &cfg);
    ~Scanner();
    // The controller link, connecting when there is none. Throws fringe::Error.
    link::Client &client();
    // Drops the link and connects again, waiting up to wait_ms for the controller.
    link::Client &reconnect(int wait_ms);
    bool connected();
    ScanEnv env();
    SimBench *bench() { return bench_.get(); }
    camera::Camera &camera() { return *camera_; }
    const geometry::Calibration &calibration() const { return calib_; }
    const ScannerConfig &config() const { return cfg_; }
    // Sim only: the sim camera sees `scene` from the next frame on. Throws fringe::Error when the
    // camera is not the sim camera.
    void set_sim_scene(const render::Scene &scene);
    bool sim_camera() const { return cfg_.camera == "sim"; }
    std::string controller_uri() const;
    // Asks the controller for its state (connecting if needed): JSON for `fringe status`.
    nlohmann::json status();

  private:
    std::unique_ptr<link::Client> connect_once();
    ScannerConfig cfg_;
    std::unique_ptr<SimBench> bench_;
    std::unique_ptr<camera::Camera> own_camera_;
    std::unique_ptr<TriggeredSimCamera> triggered_;
    camera::Camera *camera_ = nullptr;
    geometry::Calibration calib_;
    std::recursive_mutex mutex_;
    std::unique_ptr<link::Client> client_;
};

// Every controller and camera this host can see (`fringe devices`).
nlohmann::json list_devices();

} // namespace fringe::scan
