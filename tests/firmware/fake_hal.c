/* Fake HAL for the core's unit tests (see fake_hal.h). */
#include "fake_hal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fringe/crc32c.h"

fake_hal_t fake;
static uint16_t next_seq = 1;
static uint8_t tx_store[1 << 22];

static void fake_clear(void) {
    hal_reset_cause_t cause = fake.reset_cause;
    uint8_t nv[HAL_NV_MAX_BYTES];
    memcpy(nv, fake.nv, sizeof nv);
    size_t nv_len = fake.nv_len;
    bool nv_valid = fake.nv_valid;
    uint64_t now = fake.now;
    memset(&fake, 0, sizeof fake);
    fake.now = now;
    fake.reset_cause = cause;
    memcpy(fake.nv, nv, sizeof nv);
    fake.nv_len = nv_len;
    fake.nv_valid = nv_valid;
    fake.hz = 1000000u;
    fake.lead = 5;
    fake.tx = tx_store;
    fake.tx_cap = sizeof tx_store;
    fake.tx_accept = -1;
}

void fake_boot(void) {
    memset(&fake, 0, sizeof fake);
    fake.now = 1000;
    fake_clear();
    core_init();
    fake_task();
}

void fake_reboot(void) {
    fake_clear();
    core_init();
    fake_task();
}

void fake_task(void) {
    for (int i = 0; i < 1000 && core_task(); i++) {
    }
}

void fake_run_until(uint64_t t) {
    fake_task();
    while (fake.alarm_armed && fake.alarm_at <= t) {
        if (fake.alarm_at > fake.now)
            fake.now = fake.alarm_at;
        fake.alarm_armed = false;
        core_isr_alarm(fake.now);
        fake_task();
    }
    if (t > fake.now)
        fake.now = t;
    fake_task();
}

/* ---- HAL ---- */

uint32_t hal_clock_hz(void) {
    return fake.hz;
}
uint64_t hal_clock_now(void) {
    return fake.now;
}
uint32_t hal_timer_min_lead(void) {
    return fake.lead;
}
void hal_alarm_set(uint64_t at) {
    fake.alarm_armed = true;
    fake.alarm_at = at;
}
void hal_alarm_cancel(void) {
    fake.alarm_armed = false;
}

hal_status_t hal_pulse_schedule(hal_line_t line, uint64_t start, uint32_t width) {
    if (line != HAL_LINE_PAT_LATCH && line != HAL_LINE_PROJ_TRIG && line != HAL_LINE_CAM_TRIG)
        return HAL_ERR_ARG;
    if (width == 0)
        return HAL_ERR_ARG;
    if (fake.slow_calls) {
        fake.slow_calls--;
        fake.now += fake.slow_cost;
    }
    if (fake.late_next && line == fake.late_line) {
        fake.late_next--;
        fake.now += 20;
        return HAL_ERR_LATE;
    }
    if (start < fake.now + fake.lead)
        return HAL_ERR_LATE;
    if (fake.busy_until[line] > fake.now)
        return HAL_ERR_BUSY;
    fake.busy_until[line] = start + width;
    if (fake.n_pulses < FAKE_MAX_PULSES)
        fake.pulses[fake.n_pulses++] =
            (fake_pulse_t){.line = line, .start = start, .width = width, .called_at = fake.now};
    return HAL_OK;
}

hal_status_t hal_capture_enable(hal_line_t line, bool enable) {
    if (line != HAL_LINE_PROJ_VSYNC && line != HAL_LINE_CAM_STROBE)
        return HAL_ERR_ARG;
    fake.capture[line] = enable;
    return HAL_OK;
}

void hal_gpio_set_polarity(uint32_t mask) {
    fake.polarity = mask;
}
void hal_gpio_write_pattern(uint8_t index) {
    fake.pattern = index;
    fake.pattern_writes++;
}
void hal_gpio_write(hal_line_t line, bool asserted) {
    (void)line;
    (void)asserted;
}
bool hal_gpio_read(hal_line_t line) {
    (void)line;
    return false;
}
void hal_gpio_all_idle(void) {
    fake.idle_calls++;
    fake.last_idle_at = fake.now;
    fake.pattern = 0;
    memset(fake.busy_until, 0, sizeof fake.busy_until);
    fake.capture[HAL_LINE_PROJ_VSYNC] = fake.capture[HAL_LINE_CAM_STROBE] = false;
}

size_t hal_transport_write(const uint8_t *data, size_t len) {
    size_t n = len;
    if (fake.tx_accept >= 0) {
        if ((size_t)fake.tx_accept < n)
            n = (size_t)fake.tx_accept;
        fake.tx_accept -= (long)n;
    }
    if (fake.tx_read == fake.tx_len)
        fake.tx_read = fake.tx_len = 0; /* everything was read: start over */
    if (fake.tx_len + n > fake.tx_cap) {
        fprintf(stderr, "fake transport store full\n");
        abort();
    }
    memcpy(fake.tx + fake.tx_len, data, n);
    fake.tx_len += n;
    return n;
}

hal_irq_state_t hal_critical_enter(void) {
    return 0;
}
void hal_critical_exit(hal_irq_state_t s) {
    (void)s;
}
void hal_watchdog_start(uint32_t ms) {
    fake.wd_started = true;
    fake.wd_ms = ms;
}
void hal_watchdog_kick(void) {
    fake.wd_kicks++;
}
void hal_system_info(hal_board_info_t *info) {
    memset(info, 0, sizeof *info);
    strcpy(info->board, "fake");
    info->capabilities = PROTO_CAP_SIM;
}
hal_reset_cause_t hal_system_reset_cause(void) {
    return fake.reset_cause;
}
void hal_system_reset(void) {
    fake.resets++;
}
void hal_system_enter_bootloader(void) {
    fake.bootloader_entries++;
}

hal_status_t hal_nv_read(uint8_t *buf, size_t cap, size_t *len) {
    if (!fake.nv_valid)
        return HAL_ERR_EMPTY;
    if (fake.nv_len > cap)
        return HAL_ERR_IO;
    memcpy(buf, fake.nv, fake.nv_len);
    *len = fake.nv_len;
    return HAL_OK;
}
hal_status_t hal_nv_write(const uint8_t *buf, size_t len) {
    if (fake.nv_fail_write)
        return HAL_ERR_IO;
    if (len > HAL_NV_MAX_BYTES)
        return HAL_ERR_ARG;
    memcpy(fake.nv, buf, len);
    fake.nv_len = len;
    fake.nv_valid = true;
    return HAL_OK;
}

/* ---- protocol helpers ---- */

uint16_t fake_request(uint8_t type, const void *payload, size_t len) {
    static uint8_t frame[PROTO_MAX_ENCODED_FRAME];
    proto_header_t h = {.version = PROTO_VERSION, .type = type, .seq = next_seq++, .flags = 0};
    size_t n = 0;
    if (proto_frame_encode(&h, payload, len, frame, sizeof frame, &n) != PROTO_OK) {
        fprintf(stderr, "fake_request: cannot encode\n");
        abort();
    }
    core_isr_rx(frame, n);
    fake_task();
    return h.seq;
}

bool fake_next_frame(fake_frame_t *f) {
    static uint8_t buf[PROTO_MAX_ENCODED_FRAME];
    static proto_decoder_t dec;
    static bool init;
    if (!init) {
        proto_decoder_init(&dec, buf, sizeof buf);
        init = true;
    }
    while (fake.tx_read < fake.tx_len) {
        proto_rx_t rx = proto_decoder_push(&dec, fake.tx[fake.tx_read++]);
        if (rx == PROTO_RX_FRAME) {
            f->h = *proto_decoder_header(&dec);
            f->len = f->h.length;
            memcpy(f->payload, proto_decoder_payload(&dec), f->len);
            return true;
        }
        if (rx != PROTO_RX_NONE) {
            fprintf(stderr, "fake_next_frame: core sent a bad frame (%d)\n", (int)rx);
            abort();
        }
    }
    return false;
}

bool fake_next_of(uint8_t type, fake_frame_t *f) {
    while (fake_next_frame(f))
        if (f->h.type == type)
            return true;
    return false;
}

void fake_drain(void) {
    fake.tx_read = fake.tx_len;
}

proto_result_t fake_call(uint8_t type, const void *payload, size_t len) {
    fake_drain();
    uint16_t seq = fake_request(type, payload, len);
    fake_frame_t f;
    while (fake_next_frame(&f)) {
        /* The answer: a response with the request's seq, or an (unsolicited) ERROR naming it. */
        proto_error_t e;
        if (f.h.type == PROTO_MSG_ERROR && proto_error_decode(f.payload, f.len, &e) == PROTO_OK &&
            e.ref_seq == seq) {
            proto_result_t r = {e.status, e.detail};
            return r;
        }
        if (f.h.seq == seq && (f.h.flags & PROTO_FLAG_RESPONSE) && f.h.type == type) {
            proto_result_t r = {0xFFFF, 0xFFFF};
            proto_result_decode(f.payload, f.len, &r);
            return r;
        }
    }
    fprintf(stderr, "fake_call: no response to type %u seq %u\n", type, seq);
    abort();
}

proto_config_t fake_default_config(void) {
    proto_config_t c = {.polarity = 0,
                        .min_exposure_us = 10,
                        .max_exposure_us = 100000,
                        .settle_us = 20,
                        .dead_time_us = 10,
                        .strobe_window_us = 50,
                        .link_timeout_ms = 0,
                        .pattern_count = 32,
                        .trig_pulse_us = 2};
    return c;
}

proto_result_t fake_config_set(const proto_config_t *c) {
    uint8_t buf[PROTO_CONFIG_SIZE];
    size_t n = 0;
    proto_config_encode(c, buf, sizeof buf, &n);
    return fake_call(PROTO_MSG_CONFIG_SET, buf, n);
}

proto_result_t fake_seq_begin(uint16_t count, uint8_t mode, uint32_t loops, uint32_t delay_us) {
    uint8_t buf[PROTO_SEQ_BEGIN_SIZE];
    size_t n = 0;
    proto_seq_begin_t m = {
        .step_count = count, .mode = mode, .loop_count = loops, .slave_delay_us = delay_us};
    proto_seq_begin_encode(&m, buf, sizeof buf, &n);
    return fake_call(PROTO_MSG_SEQ_BEGIN, buf, n);
}

proto_result_t fake_seq_chunk(uint16_t first, const proto_step_t *steps, uint16_t count) {
    uint8_t buf[PROTO_MAX_PAYLOAD];
    size_t n = 0;
    proto_seq_chunk_encode(first, steps, count, buf, sizeof buf, &n);
    return fake_call(PROTO_MSG_SEQ_CHUNK, buf, n);
}

proto_result_t fake_seq_commit(const proto_step_t *steps, uint16_t count) {
    uint32_t crc = proto_crc32c_init();
    for (uint16_t i = 0; i < count; i++)
        crc = proto_steps_crc_update(crc, &steps[i]);
    proto_seq_commit_t m = {.steps_crc = proto_crc32c_final(crc)};
    uint8_t buf[PROTO_SEQ_COMMIT_SIZE];
    size_t n = 0;
    proto_seq_commit_encode(&m, buf, sizeof buf, &n);
    return fake_call(PROTO_MSG_SEQ_COMMIT, buf, n);
}

proto_result_t fake_upload(const proto_step_t *steps, uint16_t count, uint8_t mode, uint32_t loops,
                           uint32_t delay_us) {
    proto_result_t r = fake_seq_begin(count, mode, loops, delay_us);
    if (r.status != PROTO_OK)
        return r;
    for (uint16_t i = 0; i < count; i = (uint16_t)(i + PROTO_MAX_CHUNK_STEPS)) {
        uint16_t k =
            (uint16_t)((unsigned)(count - i) < PROTO_MAX_CHUNK_STEPS ? (unsigned)(count - i)
                                                                     : PROTO_MAX_CHUNK_STEPS);
        r = fake_seq_chunk(i, steps + i, k);
        if (r.status != PROTO_OK)
            return r;
    }
    return fake_seq_commit(steps, count);
}

proto_status_report_t fake_status(void) {
    proto_status_report_t r;
    memset(&r, 0xEE, sizeof r);
    fake_drain();
    uint16_t seq = fake_request(PROTO_MSG_STATUS, NULL, 0);
    fake_frame_t f;
    while (fake_next_frame(&f))
        if (f.h.seq == seq && f.h.type == PROTO_MSG_STATUS && (f.h.flags & PROTO_FLAG_RESPONSE)) {
            proto_status_report_decode(f.payload, f.len, &r);
            return r;
        }
    fprintf(stderr, "fake_status: no STATUS response\n");
    abort();
}

size_t fake_pulses_on(hal_line_t line, fake_pulse_t *out, size_t cap) {
    size_t n = 0;
    for (size_t i = 0; i < fake.n_pulses; i++)
        if (fake.pulses[i].line == line && n < cap)
            out[n++] = fake.pulses[i];
    return n;
}

void fake_collect(fake_rx_t *rx) {
    fake_frame_t f;
    while (fake_next_frame(&f)) {
        if (f.h.flags & PROTO_FLAG_RESPONSE) {
            rx->responses++;
            continue;
        }
        switch (f.h.type) {
            case PROTO_MSG_EVENT: {
                proto_event_batch_t b;
                if (proto_event_batch_decode(f.payload, f.len, &b) != PROTO_OK) {
                    fprintf(stderr, "fake_collect: bad EVENT batch\n");
                    abort();
                }
                rx->batches++;
                if (b.count > rx->max_batch)
                    rx->max_batch = b.count;
                for (uint16_t i = 0; i < b.count && rx->n < FAKE_MAX_EVENTS; i++) {
                    proto_batch_event(&b, i, &rx->rec[rx->n]);
                    rx->index[rx->n] = b.first_index + i;
                    rx->n++;
                }
                break;
            }
            case PROTO_MSG_EVENT_LOSS: {
                proto_event_loss_t l;
                if (proto_event_loss_decode(f.payload, f.len, &l) == PROTO_OK) {
                    if (rx->loss_msgs == 0)
                        rx->first_lost = l.first_lost_index;
                    rx->loss_msgs++;
                    rx->lost += l.lost;
                }
                break;
            }
            case PROTO_MSG_SEQ_DONE:
                rx->done = proto_seq_done_decode(f.payload, f.len, &rx->done_msg) == PROTO_OK;
                break;
            case PROTO_MSG_ERROR:
                if (proto_error_decode(f.payload, f.len, &rx->last_error) == PROTO_OK)
                    rx->errors++;
                break;
            case PROTO_MSG_LOG: {
                proto_log_t l;
                if (proto_log_decode(f.payload, f.len, &l) == PROTO_OK) {
                    rx->logs++;
                    rx->last_log_code = l.code;
                }
                break;
            }
            default:
                break;
        }
    }
}
