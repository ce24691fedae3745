// What a command of the control socket works with: the settings, the scanner (opened on demand),
// the optional host GPIO lines, and the one job that runs at a time in a worker thread
// (a scan or a calibration step), with its progress and the last result.
#pragma once

#include "daemon/config.hpp"
#include "scan/job.hpp"
#include "scan/scanner.hpp"

#include <nlohmann/json.hpp>

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

namespace fringe::gpio {
class Lines;
}

namespace fringe::daemon {

class Transport;

class Daemon {
  public:
    Daemon(DaemonConfig cfg, Transport &transport);
    ~Daemon(); // cancels and joins a running job
    Daemon(const Daemon &) = delete;
    Daemon &operator=(const Daemon &) = delete;

    const DaemonConfig &config() const { return cfg_; }
    Transport &transport() { return transport_; }

    // The scanner, opened now if it is not yet; nullptr when the devices cannot be opened
    // (scanner_error() says why, logged once per distinct error).
    scan::Scanner *ensure_scanner();
    scan::Scanner *scanner() { return scanner_.get(); } // without opening
    const std::string &scanner_error() const { return scanner_error_; }
    void close_scanner() { scanner_.reset(); }

    // Host GPIO (BOOT0/NRST, trigger monitors): opened by open_gpio(), nullptr when not
    // configured or not available (gpio_error() says why).
    void open_gpio();
    gpio::Lines *lines() { return lines_.get(); }
    const std::string &gpio_error() const { return gpio_error_; }

    // The job.
    using ProgressFn = std::function<void(const scan::ScanProgress &)>;
    using JobFn = std::function<nlohmann::json(int id, const ProgressFn &)>;
    bool busy() const { return busy_; }
    std::string busy_error() const; // "busy: scan 3 is running"
    const std::string &job() const { return job_; }
    int last_id() const { return job_id_; }
    // The id a job started now would get.
    int next_id() const { return job_id_ + 1; }
    // Runs `work` in the worker thread as job `kind` writing `out`; returns the "accepted" line
    // for `client`. Its progress lines and the final line `work` returns (an exception becomes
    // ok false + error) go to `client` and the watchers.
    nlohmann::json start_job(int client, const std::string &kind, const std::string &out,
                             JobFn work);
    // Asks the running job to stop (polled by the scan and capture loops).
    void cancel() { cancel_ = true; }
    const std::atomic<bool> *cancel_flag() const { return &cancel_; }
    // Waits for the worker thread of the last job.
    void join();

    // The running job's last progress line, and the last finished result (null: none yet).
    nlohmann::json progress();
    nlohmann::json last_result();
    void set_last_result(nlohmann::json r);

  private:
    DaemonConfig cfg_;
    Transport &transport_;
    std::unique_ptr<scan::Scanner> scanner_;
    std::string scanner_error_;
    std::unique_ptr<gpio::Lines> lines_;
    std::string gpio_error_;
    std::thread worker_;
    std::atomic<bool> busy_{false}, cancel_{false};
    int job_id_ = 0;
    std::string job_ = "scan"; // the running (or last) job: scan, calib-pose, calib-finish
    std::mutex mutex_;         // progress_, last_result_
    nlohmann::json progress_, last_result_;
};

} // namespace fringe::daemon
