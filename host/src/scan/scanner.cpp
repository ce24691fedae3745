// The scanner's devices: see scanner.hpp.
#include "scan/scanner.hpp"

#include "link/transport.hpp"

#include <chrono>
#include <thread>

namespace fringe::scan {

Scanner::Scanner(const ScannerConfig &cfg) : cfg_(cfg) {
    if (cfg_.controller == "sim") {
        BenchOptions b = default_bench(cfg_.sim_width, cfg_.sim_height);
        if (!cfg_.sim_scene.empty())
            b.scene = render::load_scene(cfg_.sim_scene);
        b.sim_binary = cfg_.sim_binary;
        b.faults = cfg_.faults;
        if (!cfg_.calibration.empty())
            b.calib = geometry::load_calibration(cfg_.calibration);
        bench_ = std::make_unique<SimBench>(b);
        calib_ = bench_->calibration();
    } else {
        link::parse_uri(cfg_.controller); // a clear error for a bad URI now
        if (!cfg_.calibration.empty())
            calib_ = geometry::load_calibration(cfg_.calibration);
        else if (cfg_.camera == "sim")
            calib_ = bench_rig(cfg_.sim_width, cfg_.sim_height);
        else
            throw Error("scanner: a calibration file is needed with controller " + cfg_.controller);
    }
    if (cfg_.camera == "sim" && !bench_) {
        // A controller the host cannot watch (QEMU): the camera follows its trigger records.
        BenchOptions b = default_bench(cfg_.sim_width, cfg_.sim_height);
        if (!cfg_.sim_scene.empty())
            b.scene = render::load_scene(cfg_.sim_scene);
        triggered_ = std::make_unique<TriggeredSimCamera>(b.scene, calib_, b.render);
        camera_ = triggered_.get();
    } else if (cfg_.camera == "sim") {
        camera_ = &bench_->camera();
    } else {
        own_camera_ = camera::open_camera(cfg_.camera, cfg_.camera_settings);
        camera_ = own_camera_.get();
    }
}

Scanner::~Scanner() {
    client_.reset();
    own_camera_.reset();
    triggered_.reset();
    bench_.reset();
}

void Scanner::set_sim_scene(const render::Scene &scene) {
    if (triggered_)
        triggered_->set_scene(scene);
    else if (bench_ && cfg_.camera == "sim")
        bench_->set_scene(scene);
    else
        throw Error("sim_scene: the camera is " + cfg_.camera +
                    ", not the sim camera (camera = sim)");
}

std::string Scanner::controller_uri() const {
    return bench_ ? bench_->controller_uri() : cfg_.controller;
}

std::unique_ptr<link::Client> Scanner::connect_once() {
    link::ClientOptions o;
    o.timeout_ms = cfg_.link_timeout_ms;
    auto c = std::make_unique<link::Client>(link::open_transport(controller_uri()), o);
    c->hello();
    return c;
}

link::Client &Scanner::client() {
    std::lock_guard<std::recursive_mutex> lk(mutex_);
    if (!client_ || !client_->connected()) {
        client_.reset();
        client_ = connect_once();
    }
    return *client_;
}

link::Client &Scanner::reconnect(int wait_ms) {
    std::lock_guard<std::recursive_mutex> lk(mutex_);
    client_.reset();
    auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(wait_ms);
    std::string last;
    link::LinkUri u = link::parse_uri(controller_uri());
    for (;;) {
        try {
            if (u.kind == link::LinkUri::Kind::Usb) {
                auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                                end - std::chrono::steady_clock::now())
                                .count();
                link::wait_for_usb(u, static_cast<int>(std::max<long long>(left, 1)));
            }
            client_ = connect_once();
            return *client_;
        } catch (const Error &e) {
            last = e.what();
        }
        if (std::chrono::steady_clock::now() >= end)
            throw Error("controller " + controller_uri() + " did not come back within " +
                        std::to_string(wait_ms) + " ms: " + last);
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
}

bool Scanner::connected() {
    std::lock_guard<std::recursive_mutex> lk(mutex_);
    return client_ && client_->connected();
}

ScanEnv Scanner::env() {
    ScanEnv e;
    e.client = [this]() -> link::Client & { return client(); };
    e.reconnect = [this](int ms) -> link::Client & { return reconnect(ms); };
    e.camera = camera_;
    e.calib = calib_;
    if (bench_)
        e.load_patterns = [this](const std::vector<cv::Mat> &p) { bench_->load_patterns(p); };
    if (triggered_) {
        e.load_patterns = [this](const std::vector<cv::Mat> &p) { triggered_->load_patterns(p); };
        e.on_record = [this](const proto_event_t &r, std::uint32_t hz) {
            triggered_->trigger(r, hz);
        };
    }
    return e;
}

nlohmann::json Scanner::status() {
    nlohmann::json j;
    j["controller"] = {{"uri", controller_uri()}};
    j["camera"] = {{"name", camera_->name()},
                   {"width", camera_->size().width},
                   {"height", camera_->size().height}};
    try {
        link::Client &c = client();
        const proto_info_t &i = c.info();
        proto_status_report_t s = c.status();
        static const char *states[] = {"idle", "armed", "running", "stopping", "fault"};
        j["controller"]["connected"] = true;
        j["controller"]["board"] = i.board;
        j["controller"]["firmware"] = std::to_string(i.fw_major) + "." +
                                      std::to_string(i.fw_minor) + "." + std::to_string(i.fw_patch);
        j["controller"]["timer_hz"] = i.timer_hz;
        j["controller"]["state"] = s.state < 5 ? states[s.state] : "?";
        j["controller"]["fault"] = proto_status_str(static_cast<proto_status_t>(s.fault));
        j["controller"]["events_lost"] = s.events_lost;
        j["controller"]["strobe_missing"] = s.strobe_missing;
        j["controller"]["warnings"] = link::controller_warnings(i);
    } catch (const std::exception &e) {
        j["controller"]["connected"] = false;
        j["controller"]["error"] = e.what();
    }
    return j;
}

nlohmann::json list_devices() {
    nlohmann::json j;
    j["controllers"] = nlohmann::json::array();
    try {
        for (const auto &d : link::list_usb_controllers())
            j["controllers"].push_back(
                {{"uri", d.uri}, {"product", d.product}, {"bus", d.bus}, {"address", d.address}});
    } catch (const std::exception &e) {
        j["usb_error"] = e.what();
    }
    j["cameras"] = nlohmann::json::array();
    for (const auto &c : camera::list_cameras())
        j["cameras"].push_back({{"spec", c.spec}, {"description", c.description}});
    return j;
}

} // namespace fringe::scan
