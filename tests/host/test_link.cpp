// Link client against the in-process fake controller: request/response matching, retries of
// idempotent requests, re-sending of unreadable requests, timeouts, upload with CRC commit, the
// event stream with gaps, logs, and a vanishing device. Also link URI parsing.
#include "link/client.hpp"
#include "support/fake_device.hpp"
#include "link/transport.hpp"
#include "scan/bench.hpp"

#include <chrono>
#include <fstream>
#include <thread>
#include <unistd.h>

#include <cstring>
#include <string>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using namespace fringe::link;

namespace {

ClientOptions fast() {
    ClientOptions o;
    o.timeout_ms = 150;
    o.retries = 2;
    return o;
}

template <typename F> std::string error_of(F f) {
    try {
        f();
    } catch (const std::exception &e) {
        return e.what();
    }
    return "";
}

std::vector<proto_step_t> steps(int n) {
    std::vector<proto_step_t> v;
    for (int i = 0; i < n; i++)
        v.push_back({static_cast<std::uint16_t>(i % 7), PROTO_STEP_SET_INDEX | PROTO_STEP_CAMERA,
                     1000, 5000});
    return v;
}

void test_uri(void **) {
    LinkUri u = parse_uri("usb://1209:f51f/0123ABC");
    assert_true(u.kind == LinkUri::Kind::Usb);
    assert_int_equal(u.vid, 0x1209);
    assert_int_equal(u.pid, 0xF51F);
    assert_string_equal(u.serial_number.c_str(), "0123ABC");
    u = parse_uri("usb://");
    assert_true(u.serial_number.empty());
    u = parse_uri("serial:/dev/ttyUSB0@921600");
    assert_true(u.kind == LinkUri::Kind::Serial);
    assert_string_equal(u.path.c_str(), "/dev/ttyUSB0");
    assert_int_equal(u.baud, 921600);
    assert_int_equal(parse_uri("serial:/dev/ttyACM0").baud, 115200);
    u = parse_uri("unix:/tmp/x.sock");
    assert_string_equal(u.path.c_str(), "/tmp/x.sock");
    for (const char *bad : {"usb://12:", "usb://zz:10", "usb://1209:f51f/", "serial:ttyS0",
                            "serial:/dev/ttyS0@fast", "unix:", "tcp://1.2.3.4", ""}) {
        std::string e = error_of([&] { parse_uri(bad); });
        assert_true(e.find("link '") != std::string::npos);
    }
    std::string e = error_of([] { open_transport("unix:/nonexistent/dir/sock"); });
    assert_true(e.find("cannot connect") != std::string::npos);
    e = error_of([] { open_transport("serial:/nonexistent/tty"); });
    assert_true(e.find("cannot open") != std::string::npos);
}

void test_basic_requests(void **) {
    FakeDevice dev;
    Client c(dev.host_transport(), fast());
    proto_info_t info = c.hello();
    assert_string_equal(info.board, "fake");
    assert_int_equal(info.timer_hz, 1000000);
    assert_true(controller_warnings(info).empty());
    info.capabilities |= PROTO_CAP_CLOCK_FALLBACK;
    info.reset_cause = PROTO_ERR_WATCHDOG;
    std::vector<std::string> w = controller_warnings(info);
    assert_int_equal(w.size(), 2);
    assert_true(w[0].find("internal oscillator") != std::string::npos);
    assert_true(w[1].find("watchdog") != std::string::npos);
    proto_pong_t p = c.ping(0xABCD1234);
    assert_int_equal(p.token, 0xABCD1234);
    proto_status_report_t s = c.status();
    assert_int_equal(s.state, PROTO_STATE_IDLE);
    proto_config_t cfg = c.config_get();
    cfg.settle_us = 321;
    c.config_set(cfg);
    assert_int_equal(dev.config().settle_us, 321);
    cfg.min_exposure_us = 0; // inconsistent: the device refuses with the field offset
    std::string e = error_of([&] { c.config_set(cfg); });
    assert_true(e.find("CONFIG_SET") != std::string::npos);
    assert_true(e.find("field offset 4") != std::string::npos);
}

void test_idempotent_retry(void **) {
    FakeDevice dev;
    Client c(dev.host_transport(), fast());
    dev.silence_next(1);
    assert_int_equal(c.status().state, PROTO_STATE_IDLE);
    assert_int_equal(dev.requests_seen(PROTO_MSG_STATUS), 2);
    dev.corrupt_next_responses(2);
    c.hello();
    assert_int_equal(dev.requests_seen(PROTO_MSG_HELLO), 3);
    assert_true(c.stats().bad_frames_in >= 2);
    // More silence than retries: a clear timeout.
    dev.silence_next(5);
    std::string e = error_of([&] { c.ping(1); });
    assert_true(e.find("no response to PING after 3 attempts") != std::string::npos);
    dev.silence_next(0);
    c.ping(2);
}

void test_non_idempotent_not_retried(void **) {
    FakeDevice dev;
    Client c(dev.host_transport(), fast());
    dev.silence_next(1);
    std::string e = error_of([&] { c.start(); });
    assert_true(e.find("no response to START within 150 ms") != std::string::npos);
    assert_int_equal(dev.requests_seen(PROTO_MSG_START), 1);
    // A request the device could not read is re-sent whatever its type.
    c.upload(steps(3), PROTO_MODE_MASTER, 1);
    dev.unreadable_next(1);
    c.start();
    assert_int_equal(dev.requests_seen(PROTO_MSG_START), 3);
}

void test_late_response_is_stale(void **) {
    FakeDevice dev;
    Client c(dev.host_transport(), fast());
    dev.set_response_delay_ms(250);
    std::string e = error_of([&] { c.stop(); });
    assert_true(e.find("no response to STOP") != std::string::npos);
    dev.set_response_delay_ms(0);
    // The late STOP response must not be taken for the STATUS answer.
    proto_status_report_t s = c.status();
    assert_int_equal(s.state, PROTO_STATE_IDLE);
    assert_true(c.stats().stale_responses >= 1);
}

void test_upload(void **) {
    FakeDevice dev;
    Client c(dev.host_transport(), fast());
    auto seq = steps(200); // three chunks
    c.upload(seq, PROTO_MODE_MASTER, 1);
    auto got = dev.committed_steps();
    assert_int_equal(got.size(), 200);
    for (size_t i = 0; i < got.size(); i++) {
        assert_int_equal(got[i].pattern, seq[i].pattern);
        assert_int_equal(got[i].period_us, seq[i].period_us);
    }
    assert_int_equal(dev.requests_seen(PROTO_MSG_SEQ_CHUNK), 3);
    // A chunk response lost: the upload starts over and still commits.
    dev.silence_next(1, PROTO_MSG_SEQ_CHUNK);
    c.upload(seq, PROTO_MODE_MASTER, 1);
    assert_int_equal(dev.requests_seen(PROTO_MSG_SEQ_BEGIN), 3);
    assert_int_equal(dev.committed_steps().size(), 200);
    // A validation error is final and names the step.
    seq[17].exposure_us = 1;
    std::string e = error_of([&] { c.upload(seq, PROTO_MODE_MASTER, 1); });
    assert_true(e.find("step 17") != std::string::npos);
    e = error_of([&] { c.upload({}, PROTO_MODE_MASTER, 1); });
    assert_true(e.find("empty") != std::string::npos);
}

void test_events_and_gaps(void **) {
    FakeDevice dev;
    Client c(dev.host_transport(), fast());
    c.upload(steps(4), PROTO_MODE_MASTER, 1);
    c.start();
    std::vector<proto_event_t> recs;
    DeviceEvent ev;
    bool done = false;
    while (!done && c.next_event(ev, 1000)) {
        if (ev.kind == DeviceEvent::Kind::Records)
            recs.insert(recs.end(), ev.records.begin(), ev.records.end());
        done = ev.kind == DeviceEvent::Kind::SeqDone;
    }
    assert_true(done);
    assert_int_equal(recs.size(), 4);
    for (int i = 0; i < 4; i++) {
        assert_int_equal(recs[i].step, i);
        assert_true(recs[i].flags & PROTO_EVT_STROBE_OK);
    }
    // Second run with 3 records lost between the runs: a Gap of 3 before the records.
    dev.skip_event_indices(3);
    c.start();
    assert_true(c.next_event(ev, 1000));
    assert_true(ev.kind == DeviceEvent::Kind::Gap);
    assert_int_equal(ev.first_index, 4);
    assert_int_equal(ev.lost, 3);
    assert_true(c.next_event(ev, 1000));
    assert_true(ev.kind == DeviceEvent::Kind::Records);
    assert_int_equal(ev.first_index, 7);
    // The rest of the second run (more batches, SEQ_DONE) may still be on its way: drain it, so
    // the next event is the log line and nothing of the run.
    done = false;
    while (!done && c.next_event(ev, 1000))
        done = ev.kind == DeviceEvent::Kind::SeqDone;
    assert_true(done);
    c.clear_events();
    dev.send_log(2, "strobe late");
    assert_true(c.next_event(ev, 1000));
    assert_true(ev.kind == DeviceEvent::Kind::Log);
    assert_int_equal(ev.level, 2);
    assert_string_equal(ev.text.c_str(), "strobe late");
    assert_false(c.next_event(ev, 50));
}

void test_disconnect(void **) {
    FakeDevice dev;
    Client c(dev.host_transport(), fast());
    c.hello();
    dev.close_link();
    DeviceEvent ev;
    assert_true(c.next_event(ev, 1000));
    assert_true(ev.kind == DeviceEvent::Kind::Disconnected);
    assert_false(c.connected());
    bool lost = false;
    try {
        c.status();
    } catch (const LinkLost &) {
        lost = true;
    }
    assert_true(lost);
}

// The serial transport end to end: the sim firmware's pty is a real tty (termios raw 8N1).
void test_serial_to_sim_pty(void **) {
    const char *sim = "build/bin/fringe-trigger-sim";
    if (access(sim, X_OK) != 0) {
        std::fprintf(stderr, "skipping: %s not built\n", sim);
        skip();
        return;
    }
    char tmpl[] = "/tmp/fringe-pty-XXXXXX";
    std::string dir = mkdtemp(tmpl);
    std::string log = dir + "/sim.log";
    std::string pty;
    {
        scan::ChildProcess p({sim, "--socket", dir + "/s.sock", "--pty", "--virtual-time"}, log);
        for (int i = 0; i < 200 && pty.empty(); i++) {
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
            std::ifstream in(log);
            std::string line;
            while (std::getline(in, line))
                if (line.rfind("pty: ", 0) == 0)
                    pty = line.substr(5);
        }
        assert_false(pty.empty());
        Client c(open_transport("serial:" + pty + "@921600"), fast());
        proto_info_t info = c.hello();
        assert_string_equal(info.board, "sim");
        c.upload(steps(100), PROTO_MODE_MASTER, 1); // two chunks through the tty
        assert_int_equal(c.status().state, PROTO_STATE_ARMED);
        std::string e = error_of([&] { open_transport("serial:" + pty + "@12345"); });
        assert_true(e.find("baud rate 12345 is not supported") != std::string::npos);
    }
    std::string cmd = "rm -rf " + dir;
    assert_int_equal(std::system(cmd.c_str()), 0);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_uri),
        cmocka_unit_test(test_basic_requests),
        cmocka_unit_test(test_idempotent_retry),
        cmocka_unit_test(test_non_idempotent_not_retried),
        cmocka_unit_test(test_late_response_is_stale),
        cmocka_unit_test(test_upload),
        cmocka_unit_test(test_events_and_gaps),
        cmocka_unit_test(test_disconnect),
        cmocka_unit_test(test_serial_to_sim_pty),
    };
    return cmocka_run_group_tests_name("link", tests, nullptr, nullptr);
}
