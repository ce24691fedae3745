// Fake controller for tests: see fake_device.hpp.
#include "support/fake_device.hpp"

#include "fringe/crc32c.h"
#include "fringe/frame.h"

#include <chrono>
#include <cstring>

#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

namespace fringe::link {

FakeDevice::FakeDevice() : seen_(PROTO_MSG_MAX + 1, 0) {
    int sv[2];
    if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0)
        throw Error("fake device: socketpair failed");
    dev_fd_ = sv[0];
    host_fd_ = sv[1];
    std::memset(&info, 0, sizeof info);
    info.proto_version = PROTO_VERSION;
    info.fw_major = 1;
    std::strcpy(info.board, "fake");
    info.capabilities = PROTO_CAP_MASTER | PROTO_CAP_SIM;
    info.max_steps = 4096;
    info.max_payload = PROTO_MAX_PAYLOAD;
    info.timer_hz = 1000000;
    info.event_capacity = 1024;
    info.min_exposure_us = 10;
    info.max_exposure_us = 1000000;
    config_.min_exposure_us = 10;
    config_.max_exposure_us = 1000000;
    config_.settle_us = 100;
    config_.dead_time_us = 100;
    config_.strobe_window_us = 200;
    config_.pattern_count = 256;
    config_.trig_pulse_us = 10;
    thread_ = std::thread([this] { run(); });
}

FakeDevice::~FakeDevice() {
    stop_ = true;
    if (thread_.joinable())
        thread_.join();
    if (dev_fd_ >= 0)
        ::close(dev_fd_);
    if (host_fd_ >= 0)
        ::close(host_fd_);
}

std::unique_ptr<Transport> FakeDevice::host_transport() {
    int fd = host_fd_;
    host_fd_ = -1;
    if (fd < 0)
        throw Error("fake device: host transport already taken");
    return fd_transport(fd, "fake:");
}

void FakeDevice::silence_next(int n, std::uint8_t type) {
    std::lock_guard<std::mutex> lk(mutex_);
    silence_ = n;
    silence_type_ = type;
}
void FakeDevice::corrupt_next_responses(int n) {
    std::lock_guard<std::mutex> lk(mutex_);
    corrupt_ = n;
}
void FakeDevice::unreadable_next(int n) {
    std::lock_guard<std::mutex> lk(mutex_);
    unreadable_ = n;
}
void FakeDevice::set_response_delay_ms(int ms) {
    std::lock_guard<std::mutex> lk(mutex_);
    delay_ms_ = ms;
}
void FakeDevice::skip_event_indices(std::uint32_t n) {
    std::lock_guard<std::mutex> lk(mutex_);
    skip_ = n;
}
void FakeDevice::drop_strobe_at_step(int step) {
    std::lock_guard<std::mutex> lk(mutex_);
    drop_step_ = step;
}
void FakeDevice::send_log(int level, const std::string &text) {
    proto_log_t lg{};
    lg.level = static_cast<std::uint8_t>(level);
    lg.text = text.c_str();
    lg.text_len =
        static_cast<std::uint16_t>(std::min<std::size_t>(text.size(), PROTO_LOG_MAX_TEXT));
    std::vector<std::uint8_t> buf(PROTO_MAX_PAYLOAD);
    size_t len = 0;
    proto_log_encode(&lg, buf.data(), buf.size(), &len);
    buf.resize(len);
    std::lock_guard<std::mutex> lk(mutex_);
    pending_logs_.push_back(buf);
}
void FakeDevice::close_link() {
    std::lock_guard<std::mutex> lk(mutex_);
    if (dev_fd_ >= 0) {
        ::shutdown(dev_fd_, SHUT_RDWR);
    }
}

int FakeDevice::requests_seen(std::uint8_t type) const {
    std::lock_guard<std::mutex> lk(mutex_);
    return type < seen_.size() ? seen_[type] : 0;
}
std::vector<proto_step_t> FakeDevice::committed_steps() const {
    std::lock_guard<std::mutex> lk(mutex_);
    return committed_;
}
proto_config_t FakeDevice::config() const {
    std::lock_guard<std::mutex> lk(mutex_);
    return config_;
}

void FakeDevice::send(std::uint8_t type, std::uint16_t seq, std::uint8_t flags,
                      const std::vector<std::uint8_t> &payload, bool corrupt) {
    proto_header_t h{};
    h.version = PROTO_VERSION;
    h.type = type;
    h.seq = seq;
    h.flags = flags;
    std::vector<std::uint8_t> out(PROTO_MAX_ENCODED_FRAME);
    size_t len = 0;
    if (proto_frame_encode(&h, payload.data(), payload.size(), out.data(), out.size(), &len) !=
        PROTO_OK)
        return;
    if (corrupt && len > 4)
        out[len / 2] ^= 0x10; // a flipped bit: CRC error or bad COBS at the host
    std::size_t done = 0;
    while (done < len) {
        ssize_t w = ::send(dev_fd_, out.data() + done, len - done, MSG_NOSIGNAL);
        if (w <= 0)
            return;
        done += static_cast<std::size_t>(w);
    }
}

void FakeDevice::respond(const proto_header_t &req, const std::vector<std::uint8_t> &payload) {
    bool corrupt = false;
    int delay = 0;
    {
        std::lock_guard<std::mutex> lk(mutex_);
        if (corrupt_ > 0) {
            corrupt_--;
            corrupt = true;
        }
        delay = delay_ms_;
    }
    if (delay)
        std::this_thread::sleep_for(std::chrono::milliseconds(delay));
    send(req.type, req.seq, PROTO_FLAG_RESPONSE, payload, corrupt);
}

void FakeDevice::result(const proto_header_t &req, std::uint16_t status, std::uint16_t detail) {
    proto_result_t r{status, detail};
    std::vector<std::uint8_t> buf(PROTO_RESULT_SIZE);
    size_t len = 0;
    proto_result_encode(&r, buf.data(), buf.size(), &len);
    respond(req, buf);
}

template <typename T, typename Enc> static std::vector<std::uint8_t> enc(const T &m, Enc fn) {
    std::vector<std::uint8_t> buf(PROTO_MAX_PAYLOAD);
    size_t len = 0;
    fn(&m, buf.data(), buf.size(), &len);
    buf.resize(len);
    return buf;
}

void FakeDevice::run_sequence() {
    std::uint32_t skip;
    int drop;
    {
        std::lock_guard<std::mutex> lk(mutex_);
        skip = skip_;
        skip_ = 0;
        drop = drop_step_;
        drop_step_ = -1;
    }
    event_index_ += skip;
    std::uint32_t missing = 0;
    std::uint32_t produced = 0;
    for (std::uint32_t loop = 0; loop < loops_; loop++) {
        for (std::size_t i = 0; i < committed_.size(); i++) {
            const proto_step_t &s = committed_[i];
            proto_event_t e{};
            e.timestamp = ticks_;
            e.loop = loop;
            e.step = static_cast<std::uint16_t>(i);
            e.pattern = s.pattern;
            if (i == 0)
                e.flags |= PROTO_EVT_LOOP_START;
            if (s.flags & PROTO_STEP_CAMERA) {
                if (static_cast<int>(i) == drop) {
                    e.flags |= PROTO_EVT_STROBE_MISSING;
                    missing++;
                } else {
                    e.flags |= PROTO_EVT_STROBE_OK;
                    e.strobe_delay = 5;
                    if (on_exposure)
                        on_exposure(e);
                }
            }
            ticks_ += s.period_us;
            std::vector<std::uint8_t> buf(PROTO_MAX_PAYLOAD);
            size_t len = 0;
            proto_event_batch_encode(event_index_, &e, 1, buf.data(), buf.size(), &len);
            buf.resize(len);
            send(PROTO_MSG_EVENT, unsolicited_seq_++, PROTO_FLAG_UNSOLICITED, buf, false);
            event_index_++;
            produced++;
        }
    }
    proto_seq_done_t d{};
    d.reason = PROTO_OK;
    d.last_step = static_cast<std::uint16_t>(committed_.size() - 1);
    d.loops = loops_;
    d.events = produced;
    d.strobe_missing = missing;
    send(PROTO_MSG_SEQ_DONE, unsolicited_seq_++, PROTO_FLAG_UNSOLICITED,
         enc(d, proto_seq_done_encode), false);
    state_ = PROTO_STATE_ARMED;
}

void FakeDevice::handle(const proto_header_t &h, const std::uint8_t *p) {
    {
        std::lock_guard<std::mutex> lk(mutex_);
        if (h.type < seen_.size())
            seen_[h.type]++;
        if (silence_ > 0 && (silence_type_ == 0 || silence_type_ == h.type)) {
            silence_--;
            return;
        }
        if (unreadable_ > 0) {
            unreadable_--;
            proto_error_t er{PROTO_ERR_CRC, 0, 0xFFFF, 0};
            send(PROTO_MSG_ERROR, unsolicited_seq_++, PROTO_FLAG_UNSOLICITED,
                 enc(er, proto_error_encode), false);
            return;
        }
    }
    switch (h.type) {
#define X_REQUEST(name, code, layout, size, elem, max_elems, response, retry)                      \
    case PROTO_MSG_##name:                                                                         \
        return on_##name(h, p);
        PROTO_REQUESTS(X_REQUEST)
#undef X_REQUEST
        default:
            return unknown_type(h);
    }
}

void FakeDevice::unknown_type(const proto_header_t &h) {
    proto_error_t er{PROTO_ERR_UNKNOWN_TYPE, 0, h.seq, h.type};
    send(PROTO_MSG_ERROR, unsolicited_seq_++, PROTO_FLAG_UNSOLICITED, enc(er, proto_error_encode),
         false);
}

// One handler per request of the list (PROTO_REQUESTS).
void FakeDevice::on_HELLO(const proto_header_t &h, const std::uint8_t *) {
    proto_info_t i = info;
    i.result = {PROTO_OK, 0};
    respond(h, enc(i, proto_info_encode));
}

void FakeDevice::on_PING(const proto_header_t &h, const std::uint8_t *p) {
    proto_ping_t pi{};
    if (proto_ping_decode(p, h.length, &pi) != PROTO_OK)
        return result(h, PROTO_ERR_LENGTH);
    proto_pong_t po{};
    po.token = pi.token;
    po.device_ticks = ticks_;
    respond(h, enc(po, proto_pong_encode));
}

void FakeDevice::on_STATUS(const proto_header_t &h, const std::uint8_t *) {
    proto_status_report_t r{};
    r.state = state_;
    r.step_count = step_count_;
    r.events_produced = event_index_;
    r.uptime_ticks = ticks_;
    respond(h, enc(r, proto_status_report_encode));
}

void FakeDevice::on_CONFIG_GET(const proto_header_t &h, const std::uint8_t *) {
    proto_config_resp_t r{};
    {
        std::lock_guard<std::mutex> lk(mutex_);
        r.config = config_;
    }
    respond(h, enc(r, proto_config_resp_encode));
}

void FakeDevice::on_CONFIG_SET(const proto_header_t &h, const std::uint8_t *p) {
    proto_config_t c{};
    if (proto_config_decode(p, h.length, &c) != PROTO_OK)
        return result(h, PROTO_ERR_LENGTH);
    std::uint16_t off = 0;
    if (proto_config_check(&c, &off) != PROTO_OK)
        return result(h, PROTO_ERR_CONFIG, off);
    {
        std::lock_guard<std::mutex> lk(mutex_);
        config_ = c;
    }
    return result(h, PROTO_OK);
}

void FakeDevice::on_SEQ_BEGIN(const proto_header_t &h, const std::uint8_t *p) {
    proto_seq_begin_t b{};
    if (proto_seq_begin_decode(p, h.length, &b) != PROTO_OK)
        return result(h, PROTO_ERR_LENGTH);
    if (b.step_count == 0)
        return result(h, PROTO_ERR_SEQ_EMPTY);
    if (b.mode != PROTO_MODE_MASTER)
        return result(h, PROTO_ERR_MODE);
    step_count_ = b.step_count;
    loops_ = b.loop_count ? b.loop_count : 1;
    steps_.clear();
    state_ = PROTO_STATE_IDLE;
    return result(h, PROTO_OK);
}

void FakeDevice::on_SEQ_CHUNK(const proto_header_t &h, const std::uint8_t *p) {
    proto_seq_chunk_t c{};
    if (proto_seq_chunk_decode(p, h.length, &c) != PROTO_OK)
        return result(h, PROTO_ERR_LENGTH);
    if (c.first_step != steps_.size() || steps_.size() + c.count > step_count_)
        return result(h, PROTO_ERR_SEQ_CHUNK, static_cast<std::uint16_t>(steps_.size()));
    for (std::uint16_t i = 0; i < c.count; i++) {
        proto_step_t s;
        proto_chunk_step(&c, i, &s);
        steps_.push_back(s);
    }
    return result(h, PROTO_OK);
}

void FakeDevice::on_SEQ_COMMIT(const proto_header_t &h, const std::uint8_t *p) {
    proto_seq_commit_t c{};
    if (proto_seq_commit_decode(p, h.length, &c) != PROTO_OK)
        return result(h, PROTO_ERR_LENGTH);
    if (steps_.size() != step_count_)
        return result(h, PROTO_ERR_SEQ_INCOMPLETE, static_cast<std::uint16_t>(steps_.size()));
    std::uint32_t crc = proto_crc32c_init();
    for (const auto &s : steps_)
        crc = proto_steps_crc_update(crc, &s);
    if (proto_crc32c_final(crc) != c.steps_crc)
        return result(h, PROTO_ERR_SEQ_CRC);
    for (std::size_t i = 0; i < steps_.size(); i++) {
        const auto &s = steps_[i];
        if ((s.flags & PROTO_STEP_CAMERA) &&
            (s.exposure_us < config_.min_exposure_us || s.exposure_us > config_.max_exposure_us))
            return result(h, PROTO_ERR_EXPOSURE, static_cast<std::uint16_t>(i));
        if (s.pattern >= config_.pattern_count)
            return result(h, PROTO_ERR_PATTERN, static_cast<std::uint16_t>(i));
    }
    {
        std::lock_guard<std::mutex> lk(mutex_);
        committed_ = steps_;
    }
    state_ = PROTO_STATE_ARMED;
    return result(h, PROTO_OK);
}

void FakeDevice::on_START(const proto_header_t &h, const std::uint8_t *) {
    if (state_ != PROTO_STATE_ARMED)
        return result(h, PROTO_ERR_NOT_READY);
    state_ = PROTO_STATE_RUNNING;
    result(h, PROTO_OK);
    run_sequence();
}

void FakeDevice::on_STOP(const proto_header_t &h, const std::uint8_t *) {
    if (state_ == PROTO_STATE_RUNNING)
        state_ = PROTO_STATE_ARMED;
    return result(h, PROTO_OK);
}

// The fake device has no boot loader: it answers as to a type it does not know.
void FakeDevice::on_REBOOT_BOOT(const proto_header_t &h, const std::uint8_t *) {
    unknown_type(h);
}

void FakeDevice::run() {
    std::vector<std::uint8_t> decbuf(PROTO_MAX_ENCODED_FRAME);
    proto_decoder_t dec;
    proto_decoder_init(&dec, decbuf.data(), decbuf.size());
    std::uint8_t buf[2048];
    while (!stop_) {
        std::vector<std::vector<std::uint8_t>> logs;
        {
            std::lock_guard<std::mutex> lk(mutex_);
            logs.swap(pending_logs_);
        }
        for (auto &l : logs)
            send(PROTO_MSG_LOG, unsolicited_seq_++, PROTO_FLAG_UNSOLICITED, l, false);
        pollfd pf{dev_fd_, POLLIN, 0};
        if (::poll(&pf, 1, 20) <= 0)
            continue;
        ssize_t n = ::recv(dev_fd_, buf, sizeof buf, 0);
        if (n <= 0)
            break;
        for (ssize_t i = 0; i < n; i++) {
            proto_rx_t rx = proto_decoder_push(&dec, buf[i]);
            if (rx == PROTO_RX_FRAME) {
                handle(*proto_decoder_header(&dec), proto_decoder_payload(&dec));
            } else if (rx != PROTO_RX_NONE) {
                proto_error_t er{static_cast<std::uint16_t>(proto_rx_status(rx)), 0, 0xFFFF, 0};
                send(PROTO_MSG_ERROR, unsolicited_seq_++, PROTO_FLAG_UNSOLICITED,
                     enc(er, proto_error_encode), false);
            }
        }
    }
}

} // namespace fringe::link
