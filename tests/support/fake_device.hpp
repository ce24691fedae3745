// An in-process fake trigger controller speaking the wire protocol over a socketpair, for tests
// of the client and of scan jobs without the sim firmware. It keeps the state a real controller
// keeps (config, uploaded steps, armed/running) and validates like one for the rules the host
// relies on (chunk order, commit CRC, exposure limits). Faults are injected with the setters.
// START runs the sequence at once: one EVENT record per step (STROBE_OK, timestamps
// step_index * period in ticks), then SEQ_DONE; an optional trigger hook sees every exposure.
#pragma once

#include "link/transport.hpp"

#include "fringe/proto.h"

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace fringe::link {

class FakeDevice {
  public:
    FakeDevice();
    ~FakeDevice();
    // The host end of the socketpair (call once).
    std::unique_ptr<Transport> host_transport();

    // ---- fault injection (thread-safe) ----
    // Ignores the next n requests (of `type`, or of any type when 0): no response at all.
    void silence_next(int n, std::uint8_t type = 0);
    void corrupt_next_responses(int n); // flip a bit in the next n response frames
    void unreadable_next(int n);        // treat the next n requests as CRC errors (ERROR 0xFFFF)
    void set_response_delay_ms(int ms);
    void skip_event_indices(std::uint32_t n); // the next run's records start n indices later
    void drop_strobe_at_step(int step);       // that step's record says STROBE_MISSING
    void send_log(int level, const std::string &text);
    void close_link(); // the device vanishes (socket closed)

    // Called for every camera exposure of a run (step, pattern, timestamp ticks).
    std::function<void(const proto_event_t &)> on_exposure;

    // ---- what the host did ----
    int requests_seen(std::uint8_t type) const;
    std::vector<proto_step_t> committed_steps() const;
    proto_config_t config() const;
    proto_info_t info;

  private:
    void run();
    void handle(const proto_header_t &h, const std::uint8_t *p);
    void unknown_type(const proto_header_t &h);
#define X_REQUEST(name, code, layout, size, elem, max_elems, response, retry)                      \
    void on_##name(const proto_header_t &h, const std::uint8_t *p);
    PROTO_REQUESTS(X_REQUEST)
#undef X_REQUEST
    void respond(const proto_header_t &req, const std::vector<std::uint8_t> &payload);
    void result(const proto_header_t &req, std::uint16_t status, std::uint16_t detail = 0);
    void send(std::uint8_t type, std::uint16_t seq, std::uint8_t flags,
              const std::vector<std::uint8_t> &payload, bool corrupt);
    void run_sequence();

    int dev_fd_ = -1, host_fd_ = -1;
    std::thread thread_;
    std::atomic<bool> stop_{false};
    mutable std::mutex mutex_;
    std::uint8_t silence_type_ = 0;
    int silence_ = 0, corrupt_ = 0, unreadable_ = 0, delay_ms_ = 0;
    std::uint32_t skip_ = 0;
    int drop_step_ = -1;
    std::vector<int> seen_;
    proto_config_t config_{};
    std::vector<proto_step_t> steps_, committed_;
    std::uint16_t step_count_ = 0;
    std::uint32_t loops_ = 1;
    std::uint8_t state_ = PROTO_STATE_IDLE;
    std::uint32_t event_index_ = 0;
    std::uint16_t unsolicited_seq_ = 0;
    std::uint64_t ticks_ = 0;
    std::vector<std::vector<std::uint8_t>> pending_logs_;
};

} // namespace fringe::link
