/*
 * A fake HAL with state for the core's unit tests: a settable clock, recorded pulses, line
 * writes, idle calls, alarm, captures, a transport that captures bytes (and can refuse them),
 * non-volatile storage and the reset cause. Helpers send requests and parse the answers.
 */
#ifndef FRINGE_TEST_FAKE_HAL_H
#define FRINGE_TEST_FAKE_HAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fringe/proto.h"
#include "hal/hal.h"

#define FAKE_MAX_PULSES 4096
typedef struct {
    hal_line_t line;
    uint64_t start;
    uint32_t width;
    uint64_t called_at;
} fake_pulse_t;

typedef struct {
    uint64_t now;
    uint32_t hz;
    uint32_t lead;
    bool alarm_armed;
    uint64_t alarm_at;
    fake_pulse_t pulses[FAKE_MAX_PULSES];
    size_t n_pulses;
    uint8_t pattern;
    unsigned pattern_writes;
    unsigned idle_calls;
    uint64_t busy_until[HAL_LINE_COUNT];
    /* preemption: the next `late_next` pulse requests on `late_line` find the clock 20 ticks
     * further on and are refused as late */
    unsigned late_next;
    hal_line_t late_line;
    /* a slow core (an emulator running code for the first time): each of the next `slow_calls`
     * pulse requests finds the clock `slow_cost` ticks further on */
    unsigned slow_calls;
    uint32_t slow_cost;
    uint64_t last_idle_at;
    bool capture[HAL_LINE_COUNT];
    uint32_t polarity;
    /* transport */
    uint8_t *tx;
    size_t tx_len, tx_cap;
    size_t tx_read; /* parse position of fake_next_frame() */
    long tx_accept; /* bytes the transport takes before refusing (-1: unlimited) */
    /* watchdog / system */
    bool wd_started;
    uint32_t wd_ms;
    unsigned wd_kicks;
    hal_reset_cause_t reset_cause;
    unsigned resets, bootloader_entries;
    /* settings */
    uint8_t nv[HAL_NV_MAX_BYTES];
    size_t nv_len;
    bool nv_valid;
    bool nv_fail_write;
} fake_hal_t;

extern fake_hal_t fake;

/* Resets the fake (1 MHz clock, lead 5 ticks, unlimited transport) and boots the core. */
void fake_boot(void);
/* Resets only the fake's recordings, keeps settings and reset cause, then core_init(). */
void fake_reboot(void);
/* Runs core_task() until idle. */
void fake_task(void);
/* Advances the clock to `t`, firing the alarm (at its exact tick) on the way, running the core. */
void fake_run_until(uint64_t t);

/* A received frame. */
typedef struct {
    proto_header_t h;
    uint8_t payload[PROTO_MAX_PAYLOAD];
    size_t len;
} fake_frame_t;

/* Sends a request (encoded frame into core_isr_rx), runs the core. Returns the seq used. */
uint16_t fake_request(uint8_t type, const void *payload, size_t len);
/* Next frame the core sent; false when none is left. */
bool fake_next_frame(fake_frame_t *f);
/* Next frame of `type`, skipping others; false when none. */
bool fake_next_of(uint8_t type, fake_frame_t *f);
/* Sends a request and returns the result (status, detail) of its response. */
proto_result_t fake_call(uint8_t type, const void *payload, size_t len);
/* Drops every frame sent so far. */
void fake_drain(void);

/* Protocol helpers. */
proto_config_t fake_default_config(void);
proto_result_t fake_config_set(const proto_config_t *c);
proto_result_t fake_seq_begin(uint16_t count, uint8_t mode, uint32_t loops, uint32_t delay_us);
proto_result_t fake_seq_chunk(uint16_t first, const proto_step_t *steps, uint16_t count);
proto_result_t fake_seq_commit(const proto_step_t *steps, uint16_t count);
/* Begin + chunks + commit; returns the first failing result (or the commit's). */
proto_result_t fake_upload(const proto_step_t *steps, uint16_t count, uint8_t mode, uint32_t loops,
                           uint32_t delay_us);
proto_status_report_t fake_status(void);
/* Pulses on `line` recorded so far, in call order, into out (cap). Returns the count. */
size_t fake_pulses_on(hal_line_t line, fake_pulse_t *out, size_t cap);

#endif

/* Everything unsolicited the core sent, accumulated by fake_collect(). */
#define FAKE_MAX_EVENTS 16384
typedef struct {
    proto_event_t rec[FAKE_MAX_EVENTS];
    uint32_t index[FAKE_MAX_EVENTS];
    size_t n;
    unsigned batches;
    uint16_t max_batch;
    uint64_t lost;
    unsigned loss_msgs;
    uint32_t first_lost;
    bool done;
    proto_seq_done_t done_msg;
    unsigned errors;
    proto_error_t last_error;
    unsigned logs;
    uint16_t last_log_code;
    unsigned responses;
} fake_rx_t;

/* Parses every frame sent since the last call into `rx`. */
void fake_collect(fake_rx_t *rx);
