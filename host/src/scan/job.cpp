// Scan jobs: see job.hpp.
#include "scan/job.hpp"

#include "core/json_text.hpp"
#include "core/timer.hpp"
#include "decode/device.hpp"
#include "decode/pipeline.hpp"
#include "decode/report.hpp"
#include "io/frames.hpp"
#include "io/outputs.hpp"
#include "patterns/methods.hpp"
#include "scan/matcher.hpp"

#include <chrono>
#include <filesystem>
#include <map>
#include <thread>

namespace fringe::scan {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct Cancelled {};

patterns::PatternSet make_set(const ScanRequest &r, int w, int h) {
    patterns::SetOptions o;
    o.axes = r.axes;
    return patterns::make_set(patterns::parse_method(r.method, "scan"), w, h, o,
                              patterns::Compensation{});
}

void check_cancel(const std::atomic<bool> *c) {
    if (c && c->load())
        throw Cancelled{};
}

// Device ticks -> host monotonic: the PING with the shortest round trip brackets the device
// time best; its midpoint is taken as the moment the device read its clock.
ClockMap host_clock(link::Client &client, std::uint32_t hz) {
    ClockMap best;
    best.timer_hz = hz;
    std::int64_t best_rtt = -1;
    for (std::uint32_t i = 0; i < 5; i++) {
        timespec a{}, b{};
        clock_gettime(CLOCK_MONOTONIC, &a);
        proto_pong_t p = client.ping(0x5CA40000u + i);
        clock_gettime(CLOCK_MONOTONIC, &b);
        std::int64_t ta = a.tv_sec * 1000000000LL + a.tv_nsec,
                     tb = b.tv_sec * 1000000000LL + b.tv_nsec;
        if (best_rtt < 0 || tb - ta < best_rtt) {
            best_rtt = tb - ta;
            ClockMap zero;
            zero.timer_hz = hz;
            best.offset_ns = (ta + tb) / 2 - zero.to_ns(p.device_ticks);
        }
    }
    return best;
}

} // namespace

ScanRequest request_from_json(const json &j) {
    ScanRequest r;
    if (!j.is_object())
        throw Error("scan request: expected a JSON object");
    auto str = [&](const char *k, std::string &v) {
        if (j.contains(k)) {
            if (!j[k].is_string())
                throw Error(std::string("scan request: '") + k + "' must be a string");
            v = j[k].get<std::string>();
        }
    };
    auto num = [&](const char *k, int &v, int lo, int hi) {
        if (j.contains(k)) {
            if (!j[k].is_number_integer() || j[k].get<long long>() < lo ||
                j[k].get<long long>() > hi)
                throw Error(std::string("scan request: '") + k + "' must be an integer in " +
                            std::to_string(lo) + ".." + std::to_string(hi));
            v = j[k].get<int>();
        }
    };
    auto flag = [&](const char *k, bool &v) {
        if (j.contains(k)) {
            if (!j[k].is_boolean())
                throw Error(std::string("scan request: '") + k + "' must be true or false");
            v = j[k].get<bool>();
        }
    };
    str("method", r.method);
    str("axes", r.axes);
    str("device", r.device);
    str("out", r.out_dir);
    num("exposure_us", r.exposure_us, 1, 10000000);
    num("period_us", r.period_us, 0, 100000000);
    num("dead_time_us", r.dead_time_us, 0, 10000000);
    num("max_retries", r.max_retries, 0, 20);
    num("frame_timeout_ms", r.frame_timeout_ms, 1, 600000);
    flag("keep_frames", r.keep_frames);
    flag("require_strobe", r.require_strobe);
    flag("overwrite", r.overwrite);
    for (auto it = j.begin(); it != j.end(); ++it)
        if (!request_to_json(ScanRequest{}).contains(it.key()))
            throw Error("scan request: unknown field '" + it.key() +
                        "' (method, axes, device, out, exposure_us, period_us, dead_time_us, "
                        "max_retries, frame_timeout_ms, keep_frames, require_strobe, overwrite)");
    check_scan_request(r);
    return r;
}

void check_method(const std::string &method, const std::string &where) {
    const patterns::MethodInfo *m = patterns::find_method(method);
    if (!m || !m->scannable)
        throw Error(where + ": method '" + method + "' is not one of " +
                    patterns::method_names(patterns::is_scannable));
}

void check_scan_request(const ScanRequest &r, const std::string &where) {
    check_method(r.method, where);
    if (r.axes != "x" && r.axes != "y" && r.axes != "xy")
        throw Error(where + ": axes '" + r.axes + "' is not one of x, y, xy");
    if (!patterns::find_method(r.method)->two_axes && r.axes != "x")
        throw Error(where + ": axes '" + r.axes + "': " + r.method +
                    " codes projector columns only (x)");
    decode::parse_device(r.device, where);
    if (r.out_dir.find('\0') != std::string::npos)
        throw Error(where + ": 'out' holds a NUL byte");
}

json request_to_json(const ScanRequest &r) {
    return {{"method", r.method},
            {"axes", r.axes},
            {"device", r.device},
            {"out", r.out_dir},
            {"exposure_us", r.exposure_us},
            {"period_us", r.period_us},
            {"dead_time_us", r.dead_time_us},
            {"max_retries", r.max_retries},
            {"frame_timeout_ms", r.frame_timeout_ms},
            {"keep_frames", r.keep_frames},
            {"require_strobe", r.require_strobe},
            {"overwrite", r.overwrite}};
}

namespace {

using Say =
    std::function<void(const std::string &stage, int done, int total, const std::string &detail)>;

// What one run of the controller produced.
struct RunData {
    std::vector<proto_event_t> records;
    std::vector<camera::Frame> frames;
    bool lost = false; // the link went away (reconnect before the next round)
    ClockMap clock;    // device ticks -> the camera's clock
};

// HELLO, CONFIG (pattern count, dead time, exposure range) and the step period: after a
// (re)connect. Returns the controller's info and sets `period` (us).
proto_info_t setup_controller(link::Client &client, const ScanRequest &req, int n, int round,
                              json &incidents, std::uint32_t &period) {
    const proto_info_t info = client.hello();
    if (info.reset_cause && round > 0)
        incidents.push_back(
            {{"round", round},
             {"what", std::string("controller reset cause: ") +
                          proto_status_str(static_cast<proto_status_t>(info.reset_cause))}});
    proto_config_t cfg = client.config_get();
    cfg.pattern_count = static_cast<std::uint16_t>(std::max<int>(cfg.pattern_count, n));
    cfg.dead_time_us =
        std::max<std::uint32_t>(cfg.dead_time_us, static_cast<std::uint32_t>(req.dead_time_us));
    if (static_cast<std::uint32_t>(req.exposure_us) < cfg.min_exposure_us ||
        static_cast<std::uint32_t>(req.exposure_us) > cfg.max_exposure_us)
        throw Error("scan: exposure " + std::to_string(req.exposure_us) +
                    " us outside the controller's " + std::to_string(cfg.min_exposure_us) + ".." +
                    std::to_string(cfg.max_exposure_us) + " us");
    client.config_set(cfg);
    std::uint32_t min_period = cfg.settle_us + static_cast<std::uint32_t>(req.exposure_us) +
                               cfg.dead_time_us + cfg.trig_pulse_us;
    period = req.period_us > 0 ? static_cast<std::uint32_t>(req.period_us)
                               : min_period + min_period / 10;
    if (period < min_period)
        throw Error("scan: period " + std::to_string(period) +
                    " us is shorter than settle + exposure + dead time (" +
                    std::to_string(min_period) + " us)");
    return info;
}

// One controller event of a run: records counted as confirmed captures, the end of the run,
// losses and faults as incidents. `done` is set when the run is over; `frames_deadline` shrinks
// to the frame timeout once it is.
void take_event(const link::DeviceEvent &ev, const ScanRequest &req, const ScanEnv &env,
                const proto_info_t &info, int round, RunData &run, json &incidents, bool &done,
                int &confirmed, std::chrono::steady_clock::time_point &frames_deadline) {
    using K = link::DeviceEvent::Kind;
    if (ev.kind == K::Records) {
        for (auto &r : ev.records) {
            run.records.push_back(r);
            if (env.on_record)
                env.on_record(r, info.timer_hz);
            if ((r.flags & PROTO_EVT_STROBE_OK) ||
                (!req.require_strobe && (r.flags & PROTO_EVT_STROBE_MISSING)))
                confirmed++;
        }
    } else if (ev.kind == K::SeqDone) {
        done = true;
        if (ev.done.reason != PROTO_OK)
            incidents.push_back(
                {{"round", round},
                 {"what", std::string("run ended early: ") +
                              proto_status_str(static_cast<proto_status_t>(ev.done.reason))}});
        frames_deadline =
            std::min(frames_deadline, std::chrono::steady_clock::now() +
                                          std::chrono::milliseconds(req.frame_timeout_ms));
    } else if (ev.kind == K::Gap || ev.kind == K::Loss) {
        incidents.push_back(
            {{"round", round},
             {"what", std::to_string(ev.lost) + " event record(s) lost from index " +
                          std::to_string(ev.first_index)}});
    } else if (ev.kind == K::Disconnected || ev.kind == K::Restarted) {
        incidents.push_back({{"round", round}, {"what", ev.text}});
        run.lost = true;
        done = true;
    } else if (ev.kind == K::DeviceFault) {
        incidents.push_back({{"round", round}, {"what", "controller: " + ev.text}});
    } else if (ev.kind == K::Log && ev.level >= PROTO_LOG_WARN) {
        incidents.push_back({{"round", round}, {"what", "controller log: " + ev.text}});
    }
}

// Uploads the pending steps (SET_INDEX + CAMERA), starts the run and collects records and
// frames until the run is over and the frames are in (or the frame timeout). `on_frame` sees
// the number of frames so far.
void run_steps(link::Client &client, ScanEnv &env, const ScanRequest &req,
               const std::vector<int> &pending, const proto_info_t &info, std::uint32_t period,
               int round, const std::atomic<bool> *cancel,
               const std::function<void(size_t)> &on_frame, RunData &run, json &incidents) {
    std::vector<proto_step_t> steps;
    for (int s : pending)
        steps.push_back({static_cast<std::uint16_t>(s), PROTO_STEP_SET_INDEX | PROTO_STEP_CAMERA,
                         static_cast<std::uint32_t>(req.exposure_us), period});
    client.upload(steps, PROTO_MODE_MASTER, 1);
    client.clear_events();
    env.camera->stop();
    env.camera->start();
    // The sim camera stamps frames on the controller's clock; real cameras on the host's
    // CLOCK_MONOTONIC, mapped from device ticks by PING round trips.
    run.clock.timer_hz = info.timer_hz;
    if (env.camera->name().rfind("sim", 0) != 0)
        run.clock = host_clock(client, info.timer_hz);
    client.start();
    bool done = false;
    int confirmed = 0;
    auto frames_deadline = std::chrono::steady_clock::now() +
                           std::chrono::milliseconds(req.frame_timeout_ms) +
                           std::chrono::microseconds(static_cast<long long>(period) *
                                                     static_cast<long long>(steps.size()) * 2);
    bool stop_waiting = false;
    while (!stop_waiting) {
        check_cancel(cancel);
        link::DeviceEvent ev;
        while (client.next_event(ev, done ? 0 : 5)) {
            take_event(ev, req, env, info, round, run, incidents, done, confirmed, frames_deadline);
            if (run.lost)
                break;
        }
        camera::Frame f;
        while (env.camera->grab(f, done ? 10 : 0)) {
            run.frames.push_back(f);
            on_frame(run.frames.size());
        }
        auto now = std::chrono::steady_clock::now();
        if (run.lost || (done && static_cast<int>(run.frames.size()) >= confirmed) ||
            now > frames_deadline)
            stop_waiting = true;
    }
}

// Pairs what a run produced with its steps (run-local step k is the pattern step pending[k]):
// matched frames go to `got`, the others stay pending with their reason. Returns the attempt's
// "failures" and fills its counts.
std::vector<int> attribute_frames(const RunData &run, const std::vector<int> &pending,
                                  const ScanRequest &req, const proto_info_t &info,
                                  std::uint32_t period, cv::Size cam_size,
                                  std::map<int, camera::Frame> &got,
                                  std::map<int, std::string> &last_reason, json &att) {
    std::vector<int> local(pending.size());
    for (size_t k = 0; k < pending.size(); k++)
        local[k] = static_cast<int>(k);
    std::int64_t tol = static_cast<std::int64_t>(period) * 1000 / 3;
    ClockMap clock = run.clock;
    if (!run.frames.empty() && run.frames[0].clock == camera::Clock::DeviceTicks)
        clock = ClockMap{info.timer_hz, 0};
    MatchResult m = match_frames(local, run.records, run.frames, clock, tol, req.require_strobe);
    std::vector<int> still;
    json fails = json::array();
    for (const auto &o : m.steps) {
        int step = pending[static_cast<size_t>(o.step)];
        if (o.frame >= 0) {
            const camera::Frame &f = run.frames[static_cast<size_t>(o.frame)];
            if (f.image.size() != cam_size)
                throw Error("scan: camera frame of " + std::to_string(f.image.cols) + "x" +
                            std::to_string(f.image.rows) + " does not match the calibration");
            got[step] = f;
        } else {
            still.push_back(step);
            last_reason[step] = o.reason;
            fails.push_back({{"step", step}, {"reason", o.reason}});
        }
    }
    att["matched"] = m.matched();
    att["unmatched_frames"] = m.unmatched_frames;
    att["records"] = run.records.size();
    att["frames"] = run.frames.size();
    att["failures"] = fails;
    return still;
}

// The frames of every step, in step order, one bit depth.
io::FrameStack stack_in_order(std::map<int, camera::Frame> &got, int n) {
    io::FrameStack stack;
    stack.bits = got.begin()->second.bits;
    for (int i = 0; i < n; i++) {
        const camera::Frame &f = got[i];
        if (f.bits != stack.bits)
            throw Error("scan: frames of different bit depths (" + std::to_string(stack.bits) +
                        " and " + std::to_string(f.bits) + ")");
        stack.frames.push_back(f.image);
    }
    return stack;
}

// Captures one trustworthy frame per image (step i shows image i); throws Cancelled or
// fringe::Error. `client` is the link in use (for the caller's cleanup); `rep` gets "capture"
// (and "failed_steps" when steps are left without a frame). Each round runs the steps still
// pending; a lost link reconnects before the next.
io::FrameStack capture_frames(const std::vector<cv::Mat> &images, const ScanRequest &req,
                              ScanEnv &env,
                              const std::function<void(const ScanProgress &)> &progress,
                              const std::atomic<bool> *cancel, link::Client *&client, json &rep) {
    const Say say = [&](const std::string &stage, int done, int total, const std::string &detail) {
        if (progress)
            progress({stage, done, total, detail});
    };
    json attempts = json::array();
    json incidents = json::array();
    rep["capture"] = {{"attempts", attempts}, {"incidents", incidents}};
    const int n = static_cast<int>(images.size());
    if (n < 1 || n > 256)
        throw Error("scan: " + std::to_string(n) + " patterns; the DMD bus addresses 1..256");
    if (!env.camera)
        throw Error("scan: no camera");
    if (env.load_patterns)
        env.load_patterns(images);
    const cv::Size cam_size(env.calib.camera.width, env.calib.camera.height);
    if (env.camera->size() != cam_size)
        throw Error("scan: camera " + env.camera->name() + " delivers " +
                    std::to_string(env.camera->size().width) + "x" +
                    std::to_string(env.camera->size().height) + " but the calibration is for " +
                    std::to_string(cam_size.width) + "x" + std::to_string(cam_size.height));
    try {
        std::map<int, camera::Frame> got; // step -> frame
        std::map<int, std::string> last_reason;
        std::vector<int> pending(static_cast<size_t>(n));
        for (int i = 0; i < n; i++)
            pending[static_cast<size_t>(i)] = i;
        client = &env.client();
        bool need_setup = true;
        proto_info_t info{};
        std::uint32_t period = 0;
        for (int round = 0; round <= req.max_retries && !pending.empty(); round++) {
            check_cancel(cancel);
            const char *stage = round ? "retry" : "capture";
            say(stage, static_cast<int>(got.size()), n,
                round ? std::to_string(pending.size()) + " step(s) again" : "");
            json att;
            att["round"] = round;
            att["steps"] = pending;
            RunData run;
            try {
                if (need_setup) {
                    info = setup_controller(*client, req, n, round, incidents, period);
                    need_setup = false;
                }
                run_steps(
                    *client, env, req, pending, info, period, round, cancel,
                    [&](size_t frames) {
                        say(stage, static_cast<int>(got.size() + std::min(frames, pending.size())),
                            n, "");
                    },
                    run, incidents);
            } catch (const link::LinkLost &e) {
                incidents.push_back({{"round", round}, {"what", e.what()}});
                run.lost = true;
            } catch (const link::DeviceError &e) {
                if (e.status == PROTO_ERR_BUSY || e.status == PROTO_ERR_STATE) {
                    incidents.push_back({{"round", round}, {"what", e.what()}});
                    try {
                        client->stop();
                    } catch (const Error &) {
                    }
                } else {
                    throw;
                }
            }
            env.camera->stop();
            pending =
                attribute_frames(run, pending, req, info, period, cam_size, got, last_reason, att);
            attempts.push_back(att);
            if (run.lost) {
                check_cancel(cancel);
                say("retry", static_cast<int>(got.size()), n, "reconnecting to the controller");
                client = &env.reconnect(env.reconnect_wait_ms);
                need_setup = true;
            }
        }
        rep["capture"] = {
            {"patterns", n},        {"period_us", period},    {"exposure_us", req.exposure_us},
            {"attempts", attempts}, {"incidents", incidents}, {"camera", env.camera->name()}};
        if (!pending.empty()) {
            std::string what = std::to_string(pending.size()) + " of " + std::to_string(n) +
                               " pattern(s) without a trustworthy frame after " +
                               std::to_string(req.max_retries) + " retry round(s); step " +
                               std::to_string(pending[0]) + ": " + last_reason[pending[0]];
            json fl = json::array();
            for (int s : pending)
                fl.push_back({{"step", s}, {"reason", last_reason[s]}});
            rep["failed_steps"] = fl;
            throw Error("scan failed: " + what);
        }
        return stack_in_order(got, n);
    } catch (...) {
        if (!rep["capture"].contains("patterns"))
            rep["capture"] = {{"attempts", attempts}, {"incidents", incidents}};
        throw;
    }
}

// Outputs idle and the camera stopped after a failed or cancelled capture.
void idle_devices(link::Client *client, ScanEnv &env) {
    if (client) {
        try {
            client->stop();
        } catch (const std::exception &) {
        }
    }
    if (env.camera) {
        try {
            env.camera->stop();
        } catch (const std::exception &) {
        }
    }
}

} // namespace

CaptureResult capture_patterns(const std::vector<cv::Mat> &images, const ScanRequest &req,
                               ScanEnv &env,
                               const std::function<void(const ScanProgress &)> &progress,
                               const std::atomic<bool> *cancel) {
    CaptureResult res;
    json rep;
    link::Client *client = nullptr;
    try {
        res.frames = capture_frames(images, req, env, progress, cancel, client, rep);
        res.ok = true;
    } catch (const Cancelled &) {
        res.cancelled = true;
        res.error = "capture cancelled";
    } catch (const std::exception &e) {
        res.error = e.what();
    }
    if (!res.ok)
        idle_devices(client, env);
    res.capture = rep["capture"];
    if (rep.contains("failed_steps"))
        res.capture["failed_steps"] = rep["failed_steps"];
    return res;
}

ScanResult run_scan(const ScanRequest &req, ScanEnv &env,
                    const std::function<void(const ScanProgress &)> &progress,
                    const std::atomic<bool> *cancel) {
    ScanResult res;
    json rep;
    rep["request"] = request_to_json(req);
    std::string partial;
    core::StageTimes times;
    auto say = [&](const std::string &stage, int done, int total, const std::string &detail) {
        if (progress)
            progress({stage, done, total, detail});
    };
    link::Client *client = nullptr;
    try {
        core::Stopwatch sw;
        if (req.out_dir.empty())
            throw Error("scan: no output folder given");
        if (!env.camera)
            throw Error("scan: no camera");
        const fs::path out = fs::absolute(req.out_dir);
        partial = out.string() + ".partial";
        if (fs::exists(out) && !req.overwrite)
            throw Error("scan: " + out.string() +
                        " already exists (remove it or ask to overwrite)");
        const decode::Device device = decode::parse_device(req.device, "scan");
        say("prepare", 0, 0, "patterns");
        const patterns::PatternSet set =
            make_set(req, env.calib.projector.width, env.calib.projector.height);
        const std::vector<cv::Mat> images = patterns::render_patterns(set);
        const int n = static_cast<int>(images.size());
        times.add("prepare", sw.elapsed_ms());
        sw.reset();
        io::FrameStack stack = capture_frames(images, req, env, progress, cancel, client, rep);
        times.add("capture", sw.elapsed_ms());
        sw.reset();
        // Decode the frames in memory.
        check_cancel(cancel);
        say("decode", n, n, "");
        decode::Reconstruction r = decode::reconstruct(set, stack, env.calib, device);
        for (const auto &s : r.times.stages)
            times.add(s.first, s.second);
        sw.reset();
        check_cancel(cancel);
        say("write", n, n, "");
        std::error_code ec;
        fs::remove_all(partial, ec);
        fs::create_directories(partial, ec);
        if (ec)
            throw Error("scan: cannot create " + partial + ": " + ec.message());
        const double full = stack.full_scale();
        cv::Mat intensity, quality;
        r.decoded.intensity.convertTo(intensity, CV_32F, 1.0 / full);
        r.decoded.modulation.convertTo(quality, CV_32F, 1.0 / full);
        decode::Report dr;
        dr.geometry =
            decode::write_geometry(partial, r.points, intensity, quality, r.decoded.reason);
        io::write_text(partial + "/manifest.json", patterns::manifest_json(set));
        if (req.keep_frames)
            io::write_frames(partial + "/frames", stack.frames);
        times.add("write_outputs", sw.elapsed_ms());
        const size_t points = dr.geometry.point_count;
        dr.method = patterns::method_name(set.method);
        dr.version = set.version;
        dr.device = r.device;
        dr.frames = n;
        dr.camera_width = env.calib.camera.width;
        dr.camera_height = env.calib.camera.height;
        dr.camera_bits = stack.bits;
        dr.reason = r.decoded.reason;
        dr.times = times;
        dr.outputs = dr.geometry.files;
        dr.outputs.push_back("manifest.json");
        if (req.keep_frames)
            dr.outputs.push_back("frames/");
        // The decode report with the scan's own keys (request, capture, status).
        dr.extra = rep;
        dr.extra["status"] = "ok";
        rep = decode::report_json(dr);
        io::write_text(partial + "/report.json", json_text(rep, 2) + "\n");
        if (fs::exists(out)) // overwrite was asked for (checked above)
            fs::remove_all(out);
        fs::rename(partial, out);
        res.ok = true;
        res.out_dir = out.string();
        say("done", n, n, std::to_string(points) + " points");
    } catch (const Cancelled &) {
        res.cancelled = true;
        res.error = "scan cancelled";
    } catch (const std::exception &e) {
        res.error = e.what();
    }
    if (!res.ok) {
        idle_devices(client, env); // outputs idle
        if (!partial.empty()) {
            std::error_code ec;
            fs::remove_all(partial, ec);
        }
        rep["status"] = res.cancelled ? "cancelled" : "failed";
        rep["error"] = res.error;
        if (!rep.contains("capture"))
            rep["capture"] = {{"attempts", json::array()}, {"incidents", json::array()}};
    }
    res.report = rep;
    return res;
}

} // namespace fringe::scan
