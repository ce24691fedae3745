// The sim bench: see bench.hpp.
#include "scan/bench.hpp"

#include "scan/matcher.hpp"

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <sstream>

#include <fcntl.h>
#include <poll.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

namespace fringe::scan {

using Clock = std::chrono::steady_clock;

geometry::Calibration bench_rig(int width, int height) {
    render::RigSpec spec;
    spec.camera = {width, height};
    spec.camera_f = 1800.0 * width / 640.0;
    spec.projector = {640, 360};
    spec.projector_f = 1000.0;
    return render::make_rig(spec);
}

BenchOptions default_bench(int width, int height) {
    BenchOptions o;
    o.scene = render::sphere_on_plane();
    o.calib = bench_rig(width, height);
    o.render = render::standard_options();
    o.render.supersample = 2;
    return o;
}

// ---- child process ----------------------------------------------------------------------------

ChildProcess::ChildProcess(const std::vector<std::string> &argv, const std::string &log_path) {
    std::vector<char *> args;
    for (const auto &a : argv)
        args.push_back(const_cast<char *>(a.c_str()));
    args.push_back(nullptr);
    const pid_t parent = ::getpid();
    pid_ = ::fork();
    if (pid_ < 0)
        throw Error("cannot start " + argv[0] + ": fork failed");
    if (pid_ == 0) {
        // The child must not outlive its owner, even one killed with SIGKILL.
        ::prctl(PR_SET_PDEATHSIG, SIGTERM);
        if (::getppid() != parent)
            ::_exit(1);
        int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
        if (fd >= 0) {
            ::dup2(fd, 1);
            ::dup2(fd, 2);
        }
        ::execv(args[0], args.data());
        ::_exit(127);
    }
}

ChildProcess::~ChildProcess() {
    terminate();
}

bool ChildProcess::running() {
    if (pid_ <= 0)
        return false;
    int st;
    if (::waitpid(pid_, &st, WNOHANG) == pid_) {
        pid_ = -1;
        return false;
    }
    return true;
}

void ChildProcess::kill_hard() {
    if (pid_ > 0) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, nullptr, 0);
        pid_ = -1;
    }
}

void ChildProcess::terminate(int grace_ms) {
    if (pid_ <= 0)
        return;
    ::kill(pid_, SIGTERM);
    auto end = Clock::now() + std::chrono::milliseconds(grace_ms);
    while (Clock::now() < end) {
        if (::waitpid(pid_, nullptr, WNOHANG) == pid_) {
            pid_ = -1;
            return;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    kill_hard();
}

// ---- the sim camera ---------------------------------------------------------------------------

class SimCamera : public camera::Camera {
  public:
    explicit SimCamera(cv::Size size) : size_(size) {}
    std::string name() const override { return "sim"; }
    cv::Size size() const override { return size_; }
    void start() override {
        std::lock_guard<std::mutex> lk(m_);
        running_ = true;
        queue_.clear();
    }
    void stop() override {
        std::lock_guard<std::mutex> lk(m_);
        running_ = false;
        queue_.clear();
    }
    bool grab(camera::Frame &f, int timeout_ms) override {
        std::unique_lock<std::mutex> lk(m_);
        auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
        for (;;) {
            auto now = Clock::now();
            auto best = queue_.end();
            for (auto it = queue_.begin(); it != queue_.end(); ++it)
                if (it->ready <= now && (best == queue_.end() || it->ready < best->ready))
                    best = it;
            if (best != queue_.end()) {
                f = best->frame;
                queue_.erase(best);
                if (tracker_.accept(f.sequence, stats_))
                    return true;
                continue; // a duplicate: counted and discarded like a driver would
            }
            auto wake = deadline;
            for (const auto &q : queue_)
                wake = std::min(wake, q.ready);
            if (now >= deadline)
                return false;
            cv_.wait_until(lk, wake);
        }
    }
    camera::CameraStats stats() const override {
        std::lock_guard<std::mutex> lk(m_);
        return stats_;
    }
    bool running() {
        std::lock_guard<std::mutex> lk(m_);
        return running_;
    }
    // The sensor's frame counter advances for every exposure, delivered or not.
    std::uint64_t next_sequence() { return sequence_++; }
    void deliver(camera::Frame f, int delay_ms, int copies) {
        std::lock_guard<std::mutex> lk(m_);
        if (!running_)
            return;
        for (int i = 0; i < copies; i++)
            queue_.push_back({Clock::now() + std::chrono::milliseconds(delay_ms), f});
        cv_.notify_all();
    }

  private:
    struct Pending {
        Clock::time_point ready;
        camera::Frame frame;
    };
    cv::Size size_;
    mutable std::mutex m_;
    std::condition_variable cv_;
    std::deque<Pending> queue_;
    bool running_ = false;
    std::uint64_t sequence_ = 0;
    camera::SequenceTracker tracker_;
    camera::CameraStats stats_;
};

// ---- the bench --------------------------------------------------------------------------------

SimBench::SimBench(BenchOptions opt) : opt_(std::move(opt)) {
    if (::access(opt_.sim_binary.c_str(), X_OK) != 0)
        throw Error("sim bench: firmware sim '" + opt_.sim_binary +
                    "' is not an executable (build it with make)");
    if (opt_.work_dir.empty()) {
        char tmpl[] = "/tmp/fringe-bench-XXXXXX";
        if (!::mkdtemp(tmpl))
            throw Error("sim bench: cannot create a work directory in /tmp");
        dir_ = tmpl;
        own_dir_ = true;
    } else {
        dir_ = opt_.work_dir;
        std::filesystem::create_directories(dir_);
    }
    if (dir_.size() > 80)
        throw Error("sim bench: work directory path too long for a socket: " + dir_);
    renderer_ = std::make_unique<render::Renderer>(opt_.scene, opt_.calib, opt_.render);
    camera_ =
        std::make_unique<SimCamera>(cv::Size(opt_.calib.camera.width, opt_.calib.camera.height));
    start_firmware();
    reader_ = std::thread([this] { bench_reader(); });
}

SimBench::~SimBench() {
    stop_ = true;
    if (reader_.joinable())
        reader_.join();
    sim_.reset();
    if (own_dir_) {
        std::error_code ec;
        std::filesystem::remove_all(dir_, ec);
    }
}

void SimBench::start_firmware() {
    std::vector<std::string> argv = {opt_.sim_binary,  "--socket",           dir_ + "/trigger.sock",
                                     "--bench-socket", dir_ + "/bench.sock", "--virtual-time"};
    if (opt_.faults.drop_strobe_every > 0) {
        argv.push_back("--drop-strobe-every");
        argv.push_back(std::to_string(opt_.faults.drop_strobe_every));
    }
    std::error_code ec;
    std::filesystem::remove(dir_ + "/trigger.sock", ec);
    std::filesystem::remove(dir_ + "/bench.sock", ec);
    sim_ = std::make_unique<ChildProcess>(argv, dir_ + "/sim.log");
    starts_++;
    auto end = Clock::now() + std::chrono::seconds(5);
    while (Clock::now() < end) {
        if (std::filesystem::exists(dir_ + "/trigger.sock") &&
            std::filesystem::exists(dir_ + "/bench.sock"))
            return;
        if (!sim_->running())
            throw Error("sim bench: " + opt_.sim_binary + " exited at start (see " + dir_ +
                        "/sim.log)");
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    throw Error("sim bench: " + opt_.sim_binary + " did not open its sockets within 5 s");
}

void SimBench::load_patterns(std::vector<cv::Mat> patterns) {
    std::lock_guard<std::mutex> lk(mutex_);
    patterns_ = std::move(patterns);
}

void SimBench::set_scene(const render::Scene &scene) {
    render::validate_scene(scene, "sim scene");
    auto r = std::make_unique<render::Renderer>(scene, opt_.calib, opt_.render);
    std::lock_guard<std::mutex> lk(mutex_);
    renderer_ = std::move(r);
    opt_.scene = scene;
}

camera::Camera &SimBench::camera() {
    return *camera_;
}

void SimBench::reset_controller() {
    int fd = bench_fd_.exchange(-1);
    if (fd >= 0)
        ::close(fd);
    sim_->kill_hard();
    start_firmware();
}

void SimBench::on_frame(std::uint64_t tick, int pattern, std::uint64_t exposure_ticks) {
    auto *cam = static_cast<SimCamera *>(camera_.get());
    if (!cam->running())
        return; // the camera is not armed: a trigger without a capture
    const int n = frames_taken_++;
    const std::uint64_t seq = cam->next_sequence();
    const BenchFaults &f = opt_.faults;
    if (f.reset_at_frame >= 0 && n == f.reset_at_frame) {
        opt_.faults.reset_at_frame = -1; // once
        reset_controller();
        return;
    }
    if (f.drop_frame_every > 0 && (n + 1) % f.drop_frame_every == 0)
        return;
    camera::Frame fr;
    {
        std::lock_guard<std::mutex> lk(mutex_);
        if (pattern >= 0 && pattern < static_cast<int>(patterns_.size()))
            fr.image = renderer_->render(patterns_[static_cast<size_t>(pattern)], n);
        else // the pattern changed during the exposure (or none is loaded): a dark, useless frame
            fr.image = renderer_->render_uniform(0.0, n);
    }
    fr.bits = fr.image.depth() == CV_16U ? 16 : 8;
    fr.sequence = seq;
    ClockMap clock;
    clock.timer_hz = timer_hz_;
    fr.timestamp_ns = clock.to_ns(tick >= exposure_ticks ? tick - exposure_ticks : 0);
    fr.clock = camera::Clock::DeviceTicks;
    int delay = (f.late_frame_every > 0 && (n + 1) % f.late_frame_every == 0) ? f.late_ms : 0;
    int copies = (f.duplicate_frame_every > 0 && (n + 1) % f.duplicate_frame_every == 0) ? 2 : 1;
    cam->deliver(fr, delay, copies);
}

void SimBench::bench_reader() {
    std::string line;
    while (!stop_) {
        int fd = bench_fd_.load();
        if (fd < 0) {
            int s = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
            sockaddr_un sa{};
            sa.sun_family = AF_UNIX;
            std::string path = dir_ + "/bench.sock";
            std::memcpy(sa.sun_path, path.c_str(), path.size() + 1);
            if (::connect(s, reinterpret_cast<sockaddr *>(&sa), sizeof sa) != 0) {
                ::close(s);
                std::this_thread::sleep_for(std::chrono::milliseconds(10));
                continue;
            }
            bench_fd_ = s;
            line.clear();
            continue;
        }
        pollfd p{fd, POLLIN, 0};
        if (::poll(&p, 1, 50) <= 0)
            continue;
        char buf[4096];
        ssize_t n = ::recv(fd, buf, sizeof buf, 0);
        if (n <= 0) {
            int expected = fd;
            if (bench_fd_.compare_exchange_strong(expected, -1))
                ::close(fd);
            continue;
        }
        for (ssize_t i = 0; i < n; i++) {
            if (buf[i] != '\n') {
                line += buf[i];
                continue;
            }
            std::istringstream ss(line);
            unsigned long long tick = 0, exp = 0;
            std::string what;
            long long index = 0;
            if ((ss >> tick >> what) && what == "FRAME" && (ss >> index >> exp))
                on_frame(tick, static_cast<int>(index), exp);
            line.clear();
            if (bench_fd_.load() != fd)
                break; // the controller was reset: the rest came from the old process
        }
    }
    int fd = bench_fd_.exchange(-1);
    if (fd >= 0)
        ::close(fd);
}

// ---- the triggered sim camera ----------------------------------------------------------------

TriggeredSimCamera::TriggeredSimCamera(const render::Scene &scene,
                                       const geometry::Calibration &calib,
                                       const render::RenderOptions &opt)
    : renderer_(std::make_unique<render::Renderer>(scene, calib, opt)) {}

void TriggeredSimCamera::set_scene(const render::Scene &scene) {
    render::validate_scene(scene, "sim scene");
    auto r =
        std::make_unique<render::Renderer>(scene, renderer_->calibration(), renderer_->options());
    std::lock_guard<std::mutex> lk(mutex_);
    renderer_ = std::move(r);
}

void TriggeredSimCamera::load_patterns(std::vector<cv::Mat> patterns) {
    std::lock_guard<std::mutex> lk(mutex_);
    patterns_ = std::move(patterns);
}

cv::Size TriggeredSimCamera::size() const {
    return {renderer_->calibration().camera.width, renderer_->calibration().camera.height};
}

void TriggeredSimCamera::start() {
    std::lock_guard<std::mutex> lk(mutex_);
    running_ = true;
    queue_.clear();
}

void TriggeredSimCamera::stop() {
    std::lock_guard<std::mutex> lk(mutex_);
    running_ = false;
    queue_.clear();
}

void TriggeredSimCamera::trigger(const proto_event_t &record, std::uint32_t timer_hz) {
    std::lock_guard<std::mutex> lk(mutex_);
    if (!running_)
        return;
    camera::Frame f;
    const int n = static_cast<int>(sequence_);
    if (record.pattern < patterns_.size())
        f.image = renderer_->render(patterns_[record.pattern], n);
    else
        f.image = renderer_->render_uniform(0.0, n);
    f.bits = f.image.depth() == CV_16U ? 16 : 8;
    f.sequence = sequence_++;
    ClockMap clock;
    clock.timer_hz = timer_hz;
    f.timestamp_ns = clock.to_ns(record.timestamp);
    f.clock = camera::Clock::DeviceTicks;
    queue_.push_back(f);
    stats_.frames++;
    cv_.notify_all();
}

bool TriggeredSimCamera::grab(camera::Frame &frame, int timeout_ms) {
    std::unique_lock<std::mutex> lk(mutex_);
    if (!cv_.wait_for(lk, std::chrono::milliseconds(timeout_ms), [&] { return !queue_.empty(); }))
        return false;
    frame = queue_.front();
    queue_.pop_front();
    return true;
}

camera::CameraStats TriggeredSimCamera::stats() const {
    std::lock_guard<std::mutex> lk(mutex_);
    return stats_;
}

} // namespace fringe::scan
