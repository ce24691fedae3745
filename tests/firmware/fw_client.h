/*
 * Host-side client of the trigger-controller protocol over a UNIX stream socket, for the
 * conformance program and the benchmark. Target agnostic: the sim's socket or a QEMU chardev.
 * Unsolicited traffic (EVENT, EVENT_LOSS, LOG, ERROR, SEQ_DONE) is collected while waiting.
 */
#ifndef FRINGE_FW_CLIENT_H
#define FRINGE_FW_CLIENT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fringe/proto.h"

typedef struct {
    proto_header_t h;
    uint8_t payload[PROTO_MAX_PAYLOAD];
    size_t len;
} fw_frame_t;

typedef struct {
    int fd;
    proto_decoder_t dec;
    uint8_t dec_buf[PROTO_MAX_ENCODED_FRAME];
    uint16_t seq;
    bool verbose;
    uint8_t rxbuf[4096];
    size_t rx_have, rx_pos;
    /* collected unsolicited traffic */
    proto_event_t *events; /* caller buffer (may be NULL: only counted) */
    size_t events_cap;
    uint64_t events_n;      /* records received */
    uint32_t next_index;    /* running index expected next */
    uint64_t index_gaps;    /* records missing by index */
    uint64_t index_errors;  /* indices going backwards (duplicates) */
    uint64_t lost_reported; /* sum of EVENT_LOSS.lost */
    unsigned loss_msgs;
    unsigned batches;
    bool done;
    proto_seq_done_t done_msg;
    unsigned errors;
    proto_error_t last_error;
    unsigned logs;
    uint16_t last_log_code;
    unsigned rx_bad; /* frames from the device that did not decode */
} fw_client_t;

/* Connects to the UNIX socket at `path`, retrying up to `timeout_ms`. 0 on success. */
int fw_connect(fw_client_t *c, const char *path, int timeout_ms);
void fw_close(fw_client_t *c);
/* Clears the collected counters (keeps the connection). */
void fw_reset_collect(fw_client_t *c);

int fw_send_raw(fw_client_t *c, const void *bytes, size_t n);
/* Sends one frame. Returns the seq used, or -1. */
int fw_send(fw_client_t *c, uint8_t type, const void *payload, size_t len);
int fw_send_hdr(fw_client_t *c, const proto_header_t *h, const void *payload, size_t len);

/* Waits for the next frame (any kind; unsolicited ones are also collected).
 * 1: got one, 0: timeout, -1: connection closed or error. */
int fw_recv(fw_client_t *c, fw_frame_t *f, int timeout_ms);
/* Sends a request and waits for the frame with the same seq, type and PROTO_FLAG_RESPONSE, or
 * an ERROR whose ref_seq is the request's seq. 1 / 0 timeout / -1. */
int fw_request(fw_client_t *c, uint8_t type, const void *payload, size_t len, fw_frame_t *resp,
               int timeout_ms);
/* Result prefix of a response (status 0xFFFF when it cannot be read; ERROR's status). */
proto_result_t fw_result(const fw_frame_t *f);
/* Collects traffic until SEQ_DONE (1), timeout (0) or close (-1). */
int fw_wait_done(fw_client_t *c, int timeout_ms);
/* Collects traffic for `ms` milliseconds (or until closed). */
void fw_pump(fw_client_t *c, int ms);

/* Helpers returning the response result; status 0xFFFF on timeout/closed. */
proto_result_t fw_hello(fw_client_t *c, proto_info_t *info);
proto_result_t fw_config_get(fw_client_t *c, proto_config_t *cfg);
proto_result_t fw_config_set(fw_client_t *c, const proto_config_t *cfg);
proto_result_t fw_upload(fw_client_t *c, const proto_step_t *steps, uint16_t count, uint8_t mode,
                         uint32_t loops, uint32_t delay_us);
proto_result_t fw_simple(fw_client_t *c, uint8_t type); /* START, STOP */
proto_result_t fw_status(fw_client_t *c, proto_status_report_t *st);

/* Milliseconds of a monotonic clock. */
uint64_t fw_ms(void);

#endif
