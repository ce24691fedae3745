// The host side of the wire protocol (common/PROTOCOL.md) over any Transport: one request at a
// time matched to its response by sequence number, timeouts, retries of the idempotent requests
// (HELLO, PING, STATUS, CONFIG_GET), re-sending of a request the device reports it could not
// read, and the unsolicited stream (EVENT, EVENT_LOSS, SEQ_DONE, LOG, ERROR) delivered in order
// with loss made explicit (gaps in EVENT first_index become a Gap event).
//
// A reader thread owns the receive side. When the link drops, every waiting request fails with
// LinkLost, a Disconnected event is queued, and the Client stays dead: make a new one on a new
// transport.
#pragma once

#include "link/transport.hpp"

#include "fringe/frame.h"
#include "fringe/proto.h"

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace fringe::link {

// The device answered a request with a non-OK status.
struct DeviceError : Error {
    DeviceError(const std::string &what, std::uint16_t status_, std::uint16_t detail_)
        : Error(what), status(status_), detail(detail_) {}
    std::uint16_t status, detail;
};

struct ClientOptions {
    int timeout_ms = 500;           // per attempt
    int retries = 3;                // extra attempts for idempotent requests (and unread frames)
    std::size_t max_events = 65536; // queued unsolicited messages before the oldest are dropped
                                    // (reported as a Gap)
};

struct Message {
    proto_header_t header{};
    std::vector<std::uint8_t> payload;
};

struct DeviceEvent {
    enum class Kind {
        Records,     // `records`, first running index `first_index`
        Gap,         // records [first_index, first_index + lost) never arrived (host-detected)
        Loss,        // the device reported dropped records (EVENT_LOSS)
        SeqDone,     // the run ended (`done`)
        Log,         // `level`, `text`
        DeviceFault, // an unsolicited ERROR (`error`)
        Restarted,   // EVENT indices went back: the device was reset
        Disconnected // the link dropped (`text` says why)
    } kind = Kind::Records;
    std::uint32_t first_index = 0;
    std::uint32_t lost = 0;
    std::vector<proto_event_t> records;
    proto_event_loss_t loss{};
    proto_seq_done_t done{};
    proto_error_t error{};
    int level = 0;
    std::string text;
};

struct LinkStats {
    std::uint64_t frames_in = 0, bad_frames_in = 0, stale_responses = 0, retries = 0, timeouts = 0,
                  events_dropped = 0;
};

class Client {
  public:
    explicit Client(std::unique_ptr<Transport> transport, ClientOptions opt = {});
    ~Client();
    Client(const Client &) = delete;
    Client &operator=(const Client &) = delete;

    // Sends a request and waits for its response. Idempotent types are retried after a
    // timeout; a request the device reports it could not read (ERROR CRC/FRAME/...) is
    // re-sent whatever its type. Throws Error (timeout), LinkLost, or DeviceError when the
    // response's result is not OK (unless check_result is false).
    Message request(std::uint8_t type, const std::vector<std::uint8_t> &payload,
                    bool check_result = true);

    proto_info_t hello(); // also refuses a device whose protocol version is unknown
    proto_pong_t ping(std::uint32_t token);
    proto_status_report_t status();
    proto_config_t config_get();
    void config_set(const proto_config_t &config);
    // SEQ_BEGIN, SEQ_CHUNKs of up to `chunk_steps` (<= 85), SEQ_COMMIT with the CRC of the steps.
    // A chunk that times out restarts the upload from SEQ_BEGIN (at most `retries` times).
    void upload(const std::vector<proto_step_t> &steps, proto_mode_t mode, std::uint32_t loops,
                std::uint32_t slave_delay_us = 0, int chunk_steps = 85);
    void start();
    void stop();

    // Next unsolicited message in arrival order; false after timeout_ms without one.
    bool next_event(DeviceEvent &ev, int timeout_ms);
    // Drops queued events (before a new run); gap detection continues across runs.
    void clear_events();

    bool connected() const { return connected_.load(); }
    std::string name() const { return name_; }
    LinkStats stats() const;
    const proto_info_t &info() const { return info_; } // valid after hello()

  private:
    void reader();
    void handle_frame(const proto_header_t &h, const std::uint8_t *payload);
#define X_UNSOLICITED(name, code, layout, size, elem, max_elems, response, retry)                  \
    bool on_##name(const proto_header_t &h, const std::uint8_t *payload, DeviceEvent &ev);
    PROTO_DEVICE_MESSAGES(X_UNSOLICITED)
#undef X_UNSOLICITED
    void push_event(DeviceEvent ev);
    void send_frame(std::uint8_t type, std::uint16_t seq, const std::vector<std::uint8_t> &payload);

    std::unique_ptr<Transport> transport_;
    ClientOptions opt_;
    std::string name_;
    std::thread reader_thread_;
    std::atomic<bool> stop_{false}, connected_{true};
    std::mutex request_mutex_; // one request at a time
    mutable std::mutex mutex_;
    std::condition_variable cv_;
    // Pending request.
    bool waiting_ = false;
    std::uint16_t waiting_seq_ = 0;
    std::uint8_t waiting_type_ = 0;
    bool have_response_ = false;
    bool unread_ = false; // the device could not read the pending request
    Message response_;
    std::string lost_reason_;
    std::uint16_t next_seq_ = 1;
    // Events.
    std::deque<DeviceEvent> events_;
    bool have_expected_ = false;
    std::uint32_t expected_index_ = 0;
    LinkStats stats_;
    proto_info_t info_{};
};

// Conditions of the controller a user should know about, from its INFO (one line each; empty
// when all is well): a clock fallback to the internal oscillator, a watchdog reset.
std::vector<std::string> controller_warnings(const proto_info_t &info);

// "ERR_PERIOD at step 17"-style text for a status and its detail.
std::string describe_status(std::uint8_t type, std::uint16_t status, std::uint16_t detail);

} // namespace fringe::link
