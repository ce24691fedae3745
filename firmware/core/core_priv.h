/*
 * The core's state and its internal interfaces (sequencer, command handler, event log, link,
 * safety). One static instance, `g_core`; no heap. Unit tests include this header to inspect
 * the state; ports only use hal/hal_port.h.
 */
#ifndef FRINGE_CORE_PRIV_H
#define FRINGE_CORE_PRIV_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/core.h"
#include "core/queue.h"
#include "fringe/frame.h"
#include "fringe/proto.h"
#include "fringe/status.h"
#include "hal/hal.h"

/* VERIFY is for bad input from outside: the caller returns the status. ASSERT is for a core bug:
 * it idles every output and enters FAULT with PROTO_ERR_INTERNAL (detail: source line). */
#define CORE_ASSERT(cond)                                                                          \
    do {                                                                                           \
        if (!(cond))                                                                               \
            core_internal_fault((uint16_t)__LINE__);                                               \
    } while (0)

/* Soft timers multiplexed on the single HAL alarm. */
typedef enum {
    CORE_T_STEP = 0, /* next sequencer action (step start minus lead, or the end of the run) */
    CORE_T_STROBE,   /* the oldest exposure's strobe window closes */
    CORE_T_VSYNC,    /* a WAIT_VSYNC step gives up waiting */
    CORE_T_LINK,     /* host-link silence limit while running */
    CORE_T_FLUSH,    /* oldest unsent event record is due */
    CORE_T_COUNT
} core_timer_t;

/* The uploaded sequence, apart from the run state: what SEQ_CHUNK / SEQ_COMMIT may do, and the
 * state a STOP in FAULT returns to. */
typedef enum {
    CORE_STORE_EMPTY = 0, /* no sequence (boot) */
    CORE_STORE_UPLOADING, /* SEQ_BEGIN taken: chunks, then SEQ_COMMIT */
    CORE_STORE_COMMITTED  /* validated: START may run it */
} core_store_t;

/* An exposure waiting for CAM_STROBE: strobes in [rec.timestamp, close) confirm it. */
typedef struct {
    proto_event_t rec;
    uint64_t close;
} core_pending_t;

#define CORE_PENDING_MAX 8u
#define CORE_EVLOG_SIZE 1024u /* power of two */
#define CORE_TX_SIZE 8192u    /* power of two */
_Static_assert(RING_POW2(CORE_TX_SIZE), "transmit ring size");
/* Free transmit space kept for responses: event batches never use it. */
#define CORE_TX_RESERVE (2u * PROTO_MAX_ENCODED_FRAME)

typedef struct {
    /* configuration (persisted through hal_nv) */
    proto_config_t cfg;
    uint32_t hz;     /* hal_clock_hz() */
    uint32_t lead;   /* hal_timer_min_lead() */
    uint32_t notice; /* how far ahead the core acts on a master step (its alarm): two leads, the
                        lead itself, half a lead of reaction slack and half a lead for placing
                        the step's pulses. The master-mode dead-time floor (INFO notice_us). */
    uint32_t place;  /* least time from a step's check to its first pulse: lead + lead / 2 */

    /* sequence store and upload */
    proto_step_t steps[CORE_MAX_STEPS];
    uint16_t step_count;
    uint8_t mode;
    uint32_t loop_count;
    uint32_t slave_delay_us;
    uint8_t store; /* core_store_t */
    uint16_t upload_next;

    /* run state */
    uint8_t state;  /* proto_state_t: changed only by core_state_enter() */
    uint16_t fault; /* proto_status_t of the last fault or end reason */
    uint16_t cur_step;
    uint16_t last_step;
    uint32_t loop;
    uint64_t t_next;     /* master: start tick of the next step */
    uint64_t end_at;     /* when the last output of the run ends */
    uint64_t busy_until; /* slave: no new exposure before this tick */
    uint64_t latch_free; /* PAT_LATCH pulse hardware free from this tick */
    uint32_t exposure_ticks, settle_ticks, dead_ticks, trig_ticks, delay_ticks, window_ticks;
    bool vsync_wait;
    uint64_t vsync_from;
    uint64_t vsync_latest; /* latest CAM_TRIG start that still ends before the dead time */
    proto_event_t vsync_rec;
    uint32_t vsync_exposure;
    core_pending_t pending[CORE_PENDING_MAX];
    unsigned pending_n;
    uint32_t run_events;
    uint32_t run_strobe_missing;
    uint32_t strobe_missing; /* since boot */
    uint32_t strobe_spurious;
    uint32_t vsync_overrun;

    /* soft timers */
    uint64_t timer_at[CORE_T_COUNT];
    bool timer_on[CORE_T_COUNT];
    bool alarm_on;
    uint64_t alarm_at;

    /* event log: records with their running index; gaps in the index are losses */
    proto_event_t log[CORE_EVLOG_SIZE];
    uint32_t log_index[CORE_EVLOG_SIZE];
    uint32_t log_head, log_tail; /* free-running slot counters */
    uint32_t next_index;         /* running index of the next record produced */
    uint32_t events_produced;
    uint32_t lost_pending;
    uint32_t first_lost_index;
    uint64_t total_lost;
    uint64_t log_oldest; /* tick the oldest unsent record was produced */

    /* link */
    proto_decoder_t dec;
    uint8_t dec_buf[PROTO_MAX_ENCODED_FRAME];
    uint8_t tx_buf[CORE_TX_SIZE];
    ring_t tx; /* bytes of encoded frames, whole frames only */
    bool tx_blocked;
    uint32_t tx_dropped; /* frames that did not fit */
    uint16_t unsolicited_seq;
    uint64_t last_rx;
    bool link_seen;
    uint32_t rx_dropped_reported;
    uint16_t host_max_payload;

    /* queues filled by the upcalls */
    core_evq_t evq;
    core_rxq_t rxq;

    /* system */
    uint16_t reset_cause; /* proto_status_t: PROTO_OK or PROTO_ERR_WATCHDOG */
    bool reset_requested;
    bool bootloader_requested;
} core_t;

extern core_t g_core;

/* timers.c */
uint64_t core_us_to_ticks(uint64_t us);
/* g_core.notice in microseconds, rounded up (INFO notice_us, the master-mode dead-time floor). */
uint32_t core_notice_us(void);
void core_timer_set(core_timer_t t, uint64_t at);
void core_timer_clear(core_timer_t t);
/* The earliest timer due at `now`, switched off; false when none is due. */
bool core_timer_take_due(uint64_t now, core_timer_t *due);
/* Sets the HAL alarm to the earliest running timer (cancels it when none runs). */
void core_timer_rearm_alarm(void);

/* settings.c */
/* Takes a configuration within the device's limits (PROTO_ERR_CONFIG, detail the field offset,
 * and nothing changes otherwise). */
proto_status_t core_config_apply(const proto_config_t *cfg, uint16_t *detail);
void core_settings_save(void);
/* The persisted configuration, or the defaults (and a LOG saying why) when it is unusable. */
void core_settings_load(void);

/* receive.c */
void core_receive_init(void);
/* Received bytes -> frames -> core_cmd_handle(); bounded per call. */
void core_receive_poll(void);

/* link.c */
void core_link_init(void);
void core_link_flush(void);
uint32_t core_link_free(void);
/* Queues one frame; returns false (counted in tx_dropped) when it does not fit. */
bool core_link_send(uint8_t type, uint16_t seq, uint8_t flags, const uint8_t *payload, size_t len);
void core_send_result(uint8_t type, uint16_t seq, proto_status_t st, uint16_t detail);
/* Every ERROR is unsolicited, with the running seq; ref_seq / ref_type name the offending frame
 * when its header is trustworthy, else 0xFFFF / 0 (PROTOCOL.md §4.12). */
void core_send_error(proto_status_t st, uint16_t detail, uint16_t ref_seq, uint8_t ref_type);
void core_send_log(uint8_t level, proto_status_t code, const char *text, uint32_t number);

/* cmd.c */
void core_cmd_handle(const proto_header_t *h, const uint8_t *payload);
/* True for a request the device refuses with BUSY while a run is active (its table entry). */
bool core_cmd_idle_only(uint8_t type);

/* validate.c */
proto_status_t core_seq_validate(uint16_t *detail);

/* evlog.c */
void core_evlog_reset(void);
void core_evlog_put(const proto_event_t *rec);
/* Sends due batches (all when `force`) and the loss report, as transmit space allows. */
void core_evlog_pump(bool force);

/* run.c */
/* The one way g_core.state changes. A transition the state machine does not allow is a core
 * bug: INTERNAL fault, detail 0x4000 | from << 4 | to. */
void core_state_enter(proto_state_t to);
bool core_state_allowed(proto_state_t from, proto_state_t to);
/* SEQ_BEGIN: a new upload replaces the stored sequence (and acknowledges a fault): IDLE. */
void core_seq_begin(const proto_seq_begin_t *b);
/* SEQ_COMMIT of a validated sequence: ARMED. */
void core_seq_commit(void);
/* Idles every output and enters FAULT with PROTO_ERR_INTERNAL (detail: where). */
void core_internal_fault(uint16_t line);
proto_status_t core_run_start(void);
void core_run_stop(void);
void core_run_fault(proto_status_t why, uint16_t detail);
void core_run_on_timer(core_timer_t t, uint64_t now);
void core_run_on_edge(hal_line_t line, bool asserted, uint64_t tick);
bool core_run_active(void);

#endif
