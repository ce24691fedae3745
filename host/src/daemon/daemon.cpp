// The state commands work with, and the worker thread of the one job: see daemon.hpp.
#include "daemon/daemon.hpp"

#include "daemon/log.hpp"
#include "daemon/reply.hpp"
#include "daemon/transport.hpp"
#include "gpio/gpio.hpp"

namespace fringe::daemon {

using nlohmann::json;

Daemon::Daemon(DaemonConfig cfg, Transport &transport)
    : cfg_(std::move(cfg)), transport_(transport) {}

Daemon::~Daemon() {
    if (worker_.joinable()) {
        cancel_ = true;
        worker_.join();
    }
}

scan::Scanner *Daemon::ensure_scanner() {
    if (!scanner_) {
        try {
            scanner_ = std::make_unique<scan::Scanner>(cfg_.scanner);
            scanner_error_.clear();
            log(kInfo, "scanner ready: controller " + scanner_->controller_uri() + ", camera " +
                           scanner_->camera().name());
            json st = scanner_->status();
            for (const auto &w : st["controller"].value("warnings", json::array()))
                log(kWarning, w.get<std::string>());
        } catch (const std::exception &e) {
            if (scanner_error_ != e.what())
                log(kErr, std::string("scanner unavailable: ") + e.what());
            scanner_error_ = e.what();
            return nullptr;
        }
    }
    return scanner_.get();
}

void Daemon::open_gpio() {
    if (cfg_.gpio.empty())
        return;
    try {
        lines_ = gpio::open_gpiod(gpio::parse_line_config(cfg_.gpio));
    } catch (const std::exception &e) {
        gpio_error_ = e.what();
        log(kErr, std::string("gpio unavailable: ") + e.what());
    }
}

std::string Daemon::busy_error() const {
    return "busy: " + job_ + " " + std::to_string(job_id_) + " is running";
}

json Daemon::progress() {
    std::lock_guard<std::mutex> lk(mutex_);
    return progress_;
}

json Daemon::last_result() {
    std::lock_guard<std::mutex> lk(mutex_);
    return last_result_;
}

void Daemon::set_last_result(json r) {
    std::lock_guard<std::mutex> lk(mutex_);
    last_result_ = std::move(r);
}

void Daemon::join() {
    if (worker_.joinable())
        worker_.join();
}

json Daemon::start_job(int client, const std::string &kind, const std::string &out, JobFn work) {
    join();
    const int id = ++job_id_;
    busy_ = true;
    cancel_ = false;
    job_ = kind;
    {
        std::lock_guard<std::mutex> lk(mutex_);
        progress_ = {{"id", id}, {"job", kind}, {"stage", "prepare"}, {"out", out}};
    }
    log(kInfo, kind + " " + std::to_string(id) + " -> " + out);
    worker_ = std::thread([this, id, kind, out, client, work] {
        auto on_progress = [&](const scan::ScanProgress &p) {
            json ev = {{"event", "progress"}, {"id", id},         {"stage", p.stage},
                       {"done", p.done},      {"total", p.total}, {"detail", p.detail}};
            if (kind != "scan")
                ev["job"] = kind;
            {
                std::lock_guard<std::mutex> lk(mutex_);
                progress_ = ev;
                progress_["out"] = out;
                progress_["job"] = kind;
            }
            transport_.post(ev, client);
        };
        json fin;
        try {
            fin = work(id, on_progress);
        } catch (const std::exception &e) {
            fin = {{"ok", false}, {"error", one_line(e.what())}};
            log(kErr, kind + " " + std::to_string(id) + ": " + fin["error"].get<std::string>());
        } catch (...) {
            fin = {{"ok", false}, {"error", "internal error: unknown exception"}};
            log(kErr, kind + " " + std::to_string(id) + ": unknown exception");
        }
        if (!fin.contains("event"))
            fin["event"] = "finished";
        fin["final"] = true;
        fin["id"] = id;
        transport_.post(fin, client);
        busy_ = false;
        transport_.wake();
    });
    return {{"ok", true}, {"event", "accepted"}, {"id", id}, {"job", kind}, {"out", out}};
}

} // namespace fringe::daemon
