// Protocol client: see client.hpp.
#include "link/client.hpp"

#include "fringe/crc32c.h"

#include <chrono>
#include <cstring>

namespace fringe::link {

namespace {

// Requests the message list marks `retry`: they change nothing on the device.
bool idempotent(std::uint8_t type) {
    const proto_msg_info_t *m = proto_msg_info(type);
    return m && m->retry;
}

// The device could not read the frame, so it did nothing: re-sending is safe for any request.
bool unread_status(std::uint16_t s) {
    return s == PROTO_ERR_CRC || s == PROTO_ERR_FRAME || s == PROTO_ERR_TOO_BIG ||
           s == PROTO_ERR_TRUNCATED;
}

template <typename T, typename Enc> std::vector<std::uint8_t> encode(const T &m, Enc enc) {
    std::vector<std::uint8_t> buf(PROTO_MAX_PAYLOAD);
    size_t len = 0;
    proto_status_t st = enc(&m, buf.data(), buf.size(), &len);
    if (st != PROTO_OK)
        throw Error(std::string("cannot encode request: ") + proto_status_str(st));
    buf.resize(len);
    return buf;
}

} // namespace

std::vector<std::string> controller_warnings(const proto_info_t &info) {
    std::vector<std::string> w;
    if (info.capabilities & PROTO_CAP_CLOCK_FALLBACK)
        w.push_back("the controller's external clock failed at boot: it runs on its internal "
                    "oscillator (timing accuracy about 1 %, check the crystal)");
    if (info.reset_cause == PROTO_ERR_WATCHDOG)
        w.push_back("the controller's last reset was its watchdog");
    return w;
}

std::string describe_status(std::uint8_t type, std::uint16_t status, std::uint16_t detail) {
    std::string s = std::string(proto_type_str(type)) + ": " +
                    proto_status_str(static_cast<proto_status_t>(status)) + " (status " +
                    std::to_string(status);
    // What the detail holds is the status's (PROTOCOL.md §5, PROTO_STATUSES).
    const std::string d = std::to_string(detail);
    switch (proto_status_detail(status)) {
        case PROTO_DETAIL_OFFSET:
            s += ", field offset " + d;
            break;
        case PROTO_DETAIL_STEP:
            s += ", step " + d;
            break;
        case PROTO_DETAIL_NEXT_STEP:
            s += ", the device expects step " + d;
            break;
        case PROTO_DETAIL_LENGTH:
            s += ", the type needs " + d + " bytes";
            break;
        case PROTO_DETAIL_LIMIT:
            s += ", the device's limit is " + d;
            break;
        case PROTO_DETAIL_FAULT:
            if (detail)
                s += ", in fault: " +
                     std::string(proto_status_str(static_cast<proto_status_t>(detail)));
            break;
        default:
            if (detail)
                s += ", detail " + d;
            break;
    }
    return s + ")";
}

Client::Client(std::unique_ptr<Transport> transport, ClientOptions opt)
    : transport_(std::move(transport)), opt_(opt), name_(transport_->name()) {
    // A lone delimiter resynchronises the device's decoder on connect.
    std::uint8_t zero = 0;
    try {
        transport_->write_all(&zero, 1, opt_.timeout_ms);
    } catch (const LinkLost &e) {
        connected_ = false;
        lost_reason_ = e.what();
    }
    reader_thread_ = std::thread([this] { reader(); });
}

Client::~Client() {
    stop_ = true;
    if (reader_thread_.joinable())
        reader_thread_.join();
}

LinkStats Client::stats() const {
    std::lock_guard<std::mutex> lk(mutex_);
    return stats_;
}

void Client::reader() {
    std::vector<std::uint8_t> decbuf(PROTO_MAX_ENCODED_FRAME);
    proto_decoder_t dec;
    proto_decoder_init(&dec, decbuf.data(), decbuf.size());
    std::uint8_t buf[4096];
    while (!stop_ && connected_) {
        std::size_t n = 0;
        try {
            n = transport_->read_some(buf, sizeof buf, 50);
        } catch (const LinkLost &e) {
            std::lock_guard<std::mutex> lk(mutex_);
            lost_reason_ = e.what();
            connected_ = false;
            DeviceEvent ev;
            ev.kind = DeviceEvent::Kind::Disconnected;
            ev.text = e.what();
            events_.push_back(ev);
            cv_.notify_all();
            break;
        }
        for (std::size_t i = 0; i < n; i++) {
            proto_rx_t rx = proto_decoder_push(&dec, buf[i]);
            if (rx == PROTO_RX_NONE)
                continue;
            if (rx == PROTO_RX_FRAME) {
                handle_frame(*proto_decoder_header(&dec), proto_decoder_payload(&dec));
            } else {
                std::lock_guard<std::mutex> lk(mutex_);
                stats_.bad_frames_in++;
            }
        }
    }
}

void Client::push_event(DeviceEvent ev) {
    // Called with mutex_ held.
    if (events_.size() >= opt_.max_events) {
        DeviceEvent &old = events_.front();
        stats_.events_dropped++;
        if (old.kind == DeviceEvent::Kind::Records && !old.records.empty()) {
            DeviceEvent gap;
            gap.kind = DeviceEvent::Kind::Gap;
            gap.first_index = old.first_index;
            gap.lost = static_cast<std::uint32_t>(old.records.size());
            events_.pop_front();
            events_.push_front(gap);
        } else {
            events_.pop_front();
        }
    }
    events_.push_back(std::move(ev));
    cv_.notify_all();
}

void Client::handle_frame(const proto_header_t &h, const std::uint8_t *payload) {
    std::lock_guard<std::mutex> lk(mutex_);
    stats_.frames_in++;
    if (h.flags & PROTO_FLAG_RESPONSE) {
        if (waiting_ && h.seq == waiting_seq_ && h.type == waiting_type_ && !have_response_) {
            response_.header = h;
            response_.payload.assign(payload, payload + h.length);
            have_response_ = true;
            cv_.notify_all();
        } else {
            stats_.stale_responses++;
        }
        return;
    }
    DeviceEvent ev;
    bool push = false;
    switch (h.type) {
#define X_UNSOLICITED(name, code, layout, size, elem, max_elems, response, retry)                  \
    case PROTO_MSG_##name:                                                                         \
        push = on_##name(h, payload, ev);                                                          \
        break;
        PROTO_DEVICE_MESSAGES(X_UNSOLICITED)
#undef X_UNSOLICITED
        default:
            stats_.bad_frames_in++;
            return;
    }
    if (push)
        push_event(std::move(ev));
}

// One handler per device message of the list (PROTO_DEVICE_MESSAGES), called with mutex_ held:
// true when `ev` is to be queued; false when the frame was counted and dropped, or answered the
// pending request.
bool Client::on_EVENT(const proto_header_t &h, const std::uint8_t *payload, DeviceEvent &ev) {
    proto_event_batch_t b;
    if (proto_event_batch_decode(payload, h.length, &b) != PROTO_OK) {
        stats_.bad_frames_in++;
        return false;
    }
    if (have_expected_ && b.first_index != expected_index_) {
        DeviceEvent gap;
        if (b.first_index > expected_index_) {
            gap.kind = DeviceEvent::Kind::Gap;
            gap.first_index = expected_index_;
            gap.lost = b.first_index - expected_index_;
        } else {
            gap.kind = DeviceEvent::Kind::Restarted;
            gap.first_index = b.first_index;
            gap.text = "event index went back from " + std::to_string(expected_index_) + " to " +
                       std::to_string(b.first_index);
        }
        push_event(gap);
    }
    have_expected_ = true;
    expected_index_ = b.first_index + b.count;
    ev.kind = DeviceEvent::Kind::Records;
    ev.first_index = b.first_index;
    ev.records.resize(b.count);
    for (std::uint16_t i = 0; i < b.count; i++)
        proto_batch_event(&b, i, &ev.records[i]);
    return true;
}

bool Client::on_EVENT_LOSS(const proto_header_t &h, const std::uint8_t *payload, DeviceEvent &ev) {
    if (proto_event_loss_decode(payload, h.length, &ev.loss) != PROTO_OK) {
        stats_.bad_frames_in++;
        return false;
    }
    ev.kind = DeviceEvent::Kind::Loss;
    ev.first_index = ev.loss.first_lost_index;
    ev.lost = ev.loss.lost;
    return true;
}

bool Client::on_SEQ_DONE(const proto_header_t &h, const std::uint8_t *payload, DeviceEvent &ev) {
    if (proto_seq_done_decode(payload, h.length, &ev.done) != PROTO_OK) {
        stats_.bad_frames_in++;
        return false;
    }
    ev.kind = DeviceEvent::Kind::SeqDone;
    return true;
}

bool Client::on_LOG(const proto_header_t &h, const std::uint8_t *payload, DeviceEvent &ev) {
    proto_log_t lg;
    if (proto_log_decode(payload, h.length, &lg) != PROTO_OK) {
        stats_.bad_frames_in++;
        return false;
    }
    ev.kind = DeviceEvent::Kind::Log;
    ev.level = lg.level;
    ev.text.assign(lg.text, lg.text_len);
    return true;
}

bool Client::on_ERROR(const proto_header_t &h, const std::uint8_t *payload, DeviceEvent &ev) {
    proto_error_t er;
    if (proto_error_decode(payload, h.length, &er) != PROTO_OK) {
        stats_.bad_frames_in++;
        return false;
    }
    // About the pending request: the device could not read it (re-send) or refused it.
    if (waiting_ && !have_response_ &&
        (er.ref_seq == waiting_seq_ || (er.ref_seq == 0xFFFF && unread_status(er.status)))) {
        if (unread_status(er.status)) {
            unread_ = true;
        } else {
            // Answer the request with the error as its result.
            response_.header = h;
            response_.header.type = waiting_type_;
            std::uint8_t res[PROTO_RESULT_SIZE];
            proto_result_t r{er.status, er.detail};
            size_t len = 0;
            proto_result_encode(&r, res, sizeof res, &len);
            response_.payload.assign(res, res + len);
            have_response_ = true;
        }
        cv_.notify_all();
        return false;
    }
    if (er.ref_seq != 0xFFFF) {
        stats_.stale_responses++;
        return false;
    }
    ev.kind = DeviceEvent::Kind::DeviceFault;
    ev.error = er;
    ev.text = describe_status(er.ref_type, er.status, er.detail);
    return true;
}

void Client::send_frame(std::uint8_t type, std::uint16_t seq,
                        const std::vector<std::uint8_t> &payload) {
    proto_header_t h{};
    h.version = PROTO_VERSION;
    h.type = type;
    h.seq = seq;
    h.flags = 0;
    std::vector<std::uint8_t> out(PROTO_MAX_ENCODED_FRAME + 1);
    out[0] = 0;
    size_t len = 0;
    proto_status_t st = proto_frame_encode(&h, payload.data(), payload.size(), out.data() + 1,
                                           out.size() - 1, &len);
    if (st != PROTO_OK)
        throw Error(name_ + ": cannot frame " + proto_type_str(type) + ": " + proto_status_str(st));
    transport_->write_all(out.data(), len + 1, opt_.timeout_ms);
}

Message Client::request(std::uint8_t type, const std::vector<std::uint8_t> &payload,
                        bool check_result) {
    std::lock_guard<std::mutex> one(request_mutex_);
    const int attempts = 1 + opt_.retries;
    for (int attempt = 0; attempt < attempts; attempt++) {
        std::uint16_t seq;
        {
            std::lock_guard<std::mutex> lk(mutex_);
            if (!connected_)
                throw LinkLost(lost_reason_.empty() ? name_ + ": link down" : lost_reason_);
            seq = next_seq_++;
            if (next_seq_ == 0xFFFF)
                next_seq_ = 1;
            waiting_ = true;
            waiting_seq_ = seq;
            waiting_type_ = type;
            have_response_ = false;
            unread_ = false;
            if (attempt)
                stats_.retries++;
        }
        try {
            send_frame(type, seq, payload);
        } catch (const LinkLost &) {
            std::lock_guard<std::mutex> lk(mutex_);
            waiting_ = false;
            throw;
        } catch (const Error &) {
            // A write timeout counts like a lost response.
        }
        std::unique_lock<std::mutex> lk(mutex_);
        cv_.wait_for(lk, std::chrono::milliseconds(opt_.timeout_ms),
                     [&] { return have_response_ || unread_ || !connected_; });
        waiting_ = false;
        if (have_response_) {
            Message m = std::move(response_);
            lk.unlock();
            if (check_result) {
                proto_result_t r{};
                if (proto_result_decode(m.payload.data(), m.payload.size(), &r) != PROTO_OK)
                    throw Error(name_ + ": " + proto_type_str(type) +
                                " response too short for a result");
                if (r.status != PROTO_OK)
                    throw DeviceError(name_ + ": " + describe_status(type, r.status, r.detail),
                                      r.status, r.detail);
            }
            return m;
        }
        if (!connected_)
            throw LinkLost(lost_reason_.empty() ? name_ + ": link down" : lost_reason_);
        if (unread_)
            continue; // the device never executed it: safe to re-send
        stats_.timeouts++;
        if (!idempotent(type))
            throw Error(name_ + ": no response to " + proto_type_str(type) + " within " +
                        std::to_string(opt_.timeout_ms) + " ms");
    }
    throw Error(name_ + ": no response to " + proto_type_str(type) + " after " +
                std::to_string(attempts) + " attempts of " + std::to_string(opt_.timeout_ms) +
                " ms");
}

proto_info_t Client::hello() {
    proto_hello_t h{static_cast<std::uint16_t>(PROTO_MAX_PAYLOAD)};
    Message m = request(PROTO_MSG_HELLO, encode(h, proto_hello_encode));
    proto_info_t info{};
    if (proto_info_decode(m.payload.data(), m.payload.size(), &info) != PROTO_OK)
        throw Error(name_ + ": malformed INFO (" + std::to_string(m.payload.size()) + " bytes)");
    if (info.proto_version != PROTO_VERSION)
        throw Error(name_ + ": device speaks protocol version " +
                    std::to_string(info.proto_version) + ", this host knows " +
                    std::to_string(PROTO_VERSION));
    if (info.timer_hz == 0)
        throw Error(name_ + ": device reports a timer rate of 0 Hz");
    info_ = info;
    return info;
}

proto_pong_t Client::ping(std::uint32_t token) {
    proto_ping_t p{token};
    for (int i = 0; i <= opt_.retries; i++) {
        Message m = request(PROTO_MSG_PING, encode(p, proto_ping_encode));
        proto_pong_t pong{};
        if (proto_pong_decode(m.payload.data(), m.payload.size(), &pong) != PROTO_OK)
            throw Error(name_ + ": malformed PONG");
        if (pong.token == token)
            return pong;
    }
    throw Error(name_ + ": PONG tokens do not match the PING");
}

proto_status_report_t Client::status() {
    Message m = request(PROTO_MSG_STATUS, {});
    proto_status_report_t r{};
    if (proto_status_report_decode(m.payload.data(), m.payload.size(), &r) != PROTO_OK)
        throw Error(name_ + ": malformed STATUS report");
    return r;
}

proto_config_t Client::config_get() {
    Message m = request(PROTO_MSG_CONFIG_GET, {});
    proto_config_resp_t r{};
    if (proto_config_resp_decode(m.payload.data(), m.payload.size(), &r) != PROTO_OK)
        throw Error(name_ + ": malformed CONFIG response");
    return r.config;
}

void Client::config_set(const proto_config_t &config) {
    request(PROTO_MSG_CONFIG_SET, encode(config, proto_config_encode));
}

void Client::upload(const std::vector<proto_step_t> &steps, proto_mode_t mode, std::uint32_t loops,
                    std::uint32_t slave_delay_us, int chunk_steps) {
    if (steps.empty())
        throw Error(name_ + ": cannot upload an empty sequence");
    if (steps.size() > 0xFFFF)
        throw Error(name_ + ": sequence of " + std::to_string(steps.size()) +
                    " steps is longer than the protocol allows");
    if (chunk_steps < 1 || chunk_steps > static_cast<int>(PROTO_MAX_CHUNK_STEPS))
        chunk_steps = static_cast<int>(PROTO_MAX_CHUNK_STEPS);
    std::uint32_t crc = proto_crc32c_init();
    for (const auto &s : steps)
        crc = proto_steps_crc_update(crc, &s);
    crc = proto_crc32c_final(crc);
    for (int attempt = 0;; attempt++) {
        try {
            proto_seq_begin_t b{};
            b.step_count = static_cast<std::uint16_t>(steps.size());
            b.mode = static_cast<std::uint8_t>(mode);
            b.loop_count = loops;
            b.slave_delay_us = slave_delay_us;
            request(PROTO_MSG_SEQ_BEGIN, encode(b, proto_seq_begin_encode));
            for (std::size_t first = 0; first < steps.size();
                 first += static_cast<std::size_t>(chunk_steps)) {
                auto count = static_cast<std::uint16_t>(std::min<std::size_t>(
                    static_cast<std::size_t>(chunk_steps), steps.size() - first));
                std::vector<std::uint8_t> buf(PROTO_MAX_PAYLOAD);
                size_t len = 0;
                proto_status_t st =
                    proto_seq_chunk_encode(static_cast<std::uint16_t>(first), steps.data() + first,
                                           count, buf.data(), buf.size(), &len);
                if (st != PROTO_OK)
                    throw Error(name_ + ": cannot encode steps " + std::to_string(first) +
                                "+: " + proto_status_str(st));
                buf.resize(len);
                request(PROTO_MSG_SEQ_CHUNK, buf);
            }
            proto_seq_commit_t c{crc};
            request(PROTO_MSG_SEQ_COMMIT, encode(c, proto_seq_commit_encode));
            return;
        } catch (const DeviceError &e) {
            // A chunk answered "out of order" or a CRC mismatch: a lost response made us skip
            // or repeat; start over. Validation errors (period, exposure, ...) are final.
            bool transient = e.status == PROTO_ERR_SEQ_CHUNK || e.status == PROTO_ERR_SEQ_CRC ||
                             e.status == PROTO_ERR_SEQ_INCOMPLETE;
            if (!transient || attempt >= opt_.retries)
                throw;
        } catch (const LinkLost &) {
            throw;
        } catch (const Error &) {
            if (attempt >= opt_.retries)
                throw;
        }
        std::lock_guard<std::mutex> lk(mutex_);
        stats_.retries++;
    }
}

void Client::start() {
    request(PROTO_MSG_START, {});
}
void Client::stop() {
    request(PROTO_MSG_STOP, {});
}

bool Client::next_event(DeviceEvent &ev, int timeout_ms) {
    std::unique_lock<std::mutex> lk(mutex_);
    if (!cv_.wait_for(lk, std::chrono::milliseconds(timeout_ms), [&] { return !events_.empty(); }))
        return false;
    ev = std::move(events_.front());
    events_.pop_front();
    return true;
}

void Client::clear_events() {
    std::lock_guard<std::mutex> lk(mutex_);
    events_.clear();
}

} // namespace fringe::link
