/* Protocol client over a UNIX stream socket (see fw_client.h). */
#define _GNU_SOURCE
#include "fw_client.h"

#include <errno.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include "fringe/crc32c.h"

#define RPC_TIMEOUT_MS 5000

uint64_t fw_ms(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000u + (uint64_t)t.tv_nsec / 1000000u;
}

int fw_connect(fw_client_t *c, const char *path, int timeout_ms) {
    memset(c, 0, sizeof *c);
    c->fd = -1;
    c->seq = 1;
    proto_decoder_init(&c->dec, c->dec_buf, sizeof c->dec_buf);
    struct sockaddr_un sa;
    if (strlen(path) >= sizeof sa.sun_path) {
        fprintf(stderr, "fw_client: socket path too long: %s\n", path);
        return -1;
    }
    memset(&sa, 0, sizeof sa);
    sa.sun_family = AF_UNIX;
    strcpy(sa.sun_path, path);
    uint64_t end = fw_ms() + (uint64_t)timeout_ms;
    for (;;) {
        int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
        if (fd < 0)
            return -1;
        if (connect(fd, (struct sockaddr *)&sa, sizeof sa) == 0) {
            c->fd = fd;
            uint8_t zero = 0; /* resynchronise the device's decoder */
            return fw_send_raw(c, &zero, 1);
        }
        close(fd);
        if (fw_ms() >= end) {
            fprintf(stderr, "fw_client: cannot connect to %s: %s\n", path, strerror(errno));
            return -1;
        }
        usleep(20000);
    }
}

void fw_close(fw_client_t *c) {
    if (c->fd >= 0)
        close(c->fd);
    c->fd = -1;
}

void fw_reset_collect(fw_client_t *c) {
    c->events_n = 0;
    c->index_gaps = 0;
    c->index_errors = 0;
    c->lost_reported = 0;
    c->loss_msgs = 0;
    c->batches = 0;
    c->done = false;
    c->errors = 0;
    c->logs = 0;
    c->rx_bad = 0;
    memset(&c->last_error, 0, sizeof c->last_error);
    memset(&c->done_msg, 0, sizeof c->done_msg);
}

int fw_send_raw(fw_client_t *c, const void *bytes, size_t n) {
    const uint8_t *p = bytes;
    while (n) {
        ssize_t w = send(c->fd, p, n, MSG_NOSIGNAL);
        if (w < 0) {
            if (errno == EINTR)
                continue;
            return -1;
        }
        p += w;
        n -= (size_t)w;
    }
    return 0;
}

int fw_send_hdr(fw_client_t *c, const proto_header_t *h, const void *payload, size_t len) {
    static uint8_t frame[PROTO_MAX_ENCODED_FRAME];
    size_t n = 0;
    if (proto_frame_encode(h, payload, len, frame, sizeof frame, &n) != PROTO_OK)
        return -1;
    return fw_send_raw(c, frame, n);
}

int fw_send(fw_client_t *c, uint8_t type, const void *payload, size_t len) {
    proto_header_t h = {.version = PROTO_VERSION, .type = type, .seq = c->seq++, .flags = 0};
    if (c->seq == 0xFFFF)
        c->seq = 1;
    if (fw_send_hdr(c, &h, payload, len) < 0)
        return -1;
    return h.seq;
}

static void collect(fw_client_t *c, const fw_frame_t *f) {
    if (f->h.flags & PROTO_FLAG_RESPONSE)
        return;
    switch (f->h.type) {
        case PROTO_MSG_EVENT: {
            proto_event_batch_t b;
            if (proto_event_batch_decode(f->payload, f->len, &b) != PROTO_OK) {
                c->rx_bad++;
                return;
            }
            c->batches++;
            if (b.first_index < c->next_index)
                c->index_errors++;
            else
                c->index_gaps += b.first_index - c->next_index;
            for (uint16_t i = 0; i < b.count; i++) {
                if (c->events && c->events_n < c->events_cap)
                    proto_batch_event(&b, i, &c->events[c->events_n]);
                c->events_n++;
            }
            c->next_index = b.first_index + b.count;
            break;
        }
        case PROTO_MSG_EVENT_LOSS: {
            proto_event_loss_t l;
            if (proto_event_loss_decode(f->payload, f->len, &l) == PROTO_OK) {
                c->lost_reported += l.lost;
                c->loss_msgs++;
            } else {
                c->rx_bad++;
            }
            break;
        }
        case PROTO_MSG_SEQ_DONE:
            if (proto_seq_done_decode(f->payload, f->len, &c->done_msg) == PROTO_OK)
                c->done = true;
            else
                c->rx_bad++;
            break;
        case PROTO_MSG_ERROR:
            if (proto_error_decode(f->payload, f->len, &c->last_error) == PROTO_OK)
                c->errors++;
            else
                c->rx_bad++;
            break;
        case PROTO_MSG_LOG: {
            proto_log_t l;
            if (proto_log_decode(f->payload, f->len, &l) == PROTO_OK) {
                c->logs++;
                c->last_log_code = l.code;
                if (c->verbose)
                    fprintf(stderr, "  device log [%u] %.*s\n", l.level, (int)l.text_len, l.text);
            } else {
                c->rx_bad++;
            }
            break;
        }
        default:
            c->rx_bad++;
            break;
    }
}

int fw_recv(fw_client_t *c, fw_frame_t *f, int timeout_ms) {
    uint64_t end = fw_ms() + (uint64_t)(timeout_ms < 0 ? 0 : timeout_ms);
    for (;;) {
        while (c->rx_pos < c->rx_have) {
            proto_rx_t rx = proto_decoder_push(&c->dec, c->rxbuf[c->rx_pos++]);
            if (rx == PROTO_RX_FRAME) {
                f->h = *proto_decoder_header(&c->dec);
                f->len = f->h.length;
                memcpy(f->payload, proto_decoder_payload(&c->dec), f->len);
                collect(c, f);
                return 1;
            }
            if (rx != PROTO_RX_NONE)
                c->rx_bad++;
        }
        uint64_t now = fw_ms();
        int wait = now >= end ? 0 : (int)(end - now);
        struct pollfd p = {.fd = c->fd, .events = POLLIN};
        int r = poll(&p, 1, wait);
        if (r < 0 && errno == EINTR)
            continue;
        if (r <= 0)
            return 0;
        ssize_t got = recv(c->fd, c->rxbuf, sizeof c->rxbuf, 0);
        if (got <= 0)
            return -1;
        c->rx_have = (size_t)got;
        c->rx_pos = 0;
    }
}

int fw_request(fw_client_t *c, uint8_t type, const void *payload, size_t len, fw_frame_t *resp,
               int timeout_ms) {
    int seq = fw_send(c, type, payload, len);
    if (seq < 0)
        return -1;
    uint64_t end = fw_ms() + (uint64_t)timeout_ms;
    for (;;) {
        uint64_t now = fw_ms();
        if (now >= end)
            return 0;
        int r = fw_recv(c, resp, (int)(end - now));
        if (r <= 0)
            return r;
        if (resp->h.seq == (uint16_t)seq && (resp->h.flags & PROTO_FLAG_RESPONSE) &&
            resp->h.type == type)
            return 1;
        /* An ERROR is unsolicited; its ref_seq names the request the device refused. */
        proto_error_t e;
        if (resp->h.type == PROTO_MSG_ERROR &&
            proto_error_decode(resp->payload, resp->len, &e) == PROTO_OK &&
            e.ref_seq == (uint16_t)seq)
            return 1;
    }
}

proto_result_t fw_result(const fw_frame_t *f) {
    proto_result_t r = {0xFFFF, 0xFFFF};
    if (f->h.type == PROTO_MSG_ERROR) {
        proto_error_t e;
        if (proto_error_decode(f->payload, f->len, &e) == PROTO_OK) {
            r.status = e.status;
            r.detail = e.detail;
        }
        return r;
    }
    if (proto_result_decode(f->payload, f->len, &r) != PROTO_OK) {
        r.status = 0xFFFF;
        r.detail = 0xFFFF;
    }
    return r;
}

int fw_wait_done(fw_client_t *c, int timeout_ms) {
    uint64_t end = fw_ms() + (uint64_t)timeout_ms;
    fw_frame_t f;
    while (!c->done) {
        uint64_t now = fw_ms();
        if (now >= end)
            return 0;
        if (fw_recv(c, &f, (int)(end - now)) < 0)
            return c->done ? 1 : -1;
    }
    return 1;
}

void fw_pump(fw_client_t *c, int ms) {
    uint64_t end = fw_ms() + (uint64_t)ms;
    fw_frame_t f;
    for (;;) {
        uint64_t now = fw_ms();
        if (now >= end)
            return;
        if (fw_recv(c, &f, (int)(end - now)) < 0)
            return;
    }
}

static proto_result_t call(fw_client_t *c, uint8_t type, const void *p, size_t n,
                           fw_frame_t *resp) {
    proto_result_t bad = {0xFFFF, 0xFFFF};
    if (fw_request(c, type, p, n, resp, RPC_TIMEOUT_MS) != 1)
        return bad;
    return fw_result(resp);
}

proto_result_t fw_hello(fw_client_t *c, proto_info_t *info) {
    static fw_frame_t f;
    uint8_t b[PROTO_HELLO_SIZE];
    size_t n = 0;
    proto_hello_t h = {.host_max_payload = PROTO_MAX_PAYLOAD};
    proto_hello_encode(&h, b, sizeof b, &n);
    proto_result_t r = call(c, PROTO_MSG_HELLO, b, n, &f);
    if (r.status == PROTO_OK && info && proto_info_decode(f.payload, f.len, info) != PROTO_OK)
        r.status = 0xFFFE;
    return r;
}

proto_result_t fw_config_get(fw_client_t *c, proto_config_t *cfg) {
    static fw_frame_t f;
    proto_result_t r = call(c, PROTO_MSG_CONFIG_GET, NULL, 0, &f);
    proto_config_resp_t resp;
    if (r.status == PROTO_OK) {
        if (proto_config_resp_decode(f.payload, f.len, &resp) != PROTO_OK)
            r.status = 0xFFFE;
        else
            *cfg = resp.config;
    }
    return r;
}

proto_result_t fw_config_set(fw_client_t *c, const proto_config_t *cfg) {
    static fw_frame_t f;
    uint8_t b[PROTO_CONFIG_SIZE];
    size_t n = 0;
    proto_config_encode(cfg, b, sizeof b, &n);
    return call(c, PROTO_MSG_CONFIG_SET, b, n, &f);
}

proto_result_t fw_upload(fw_client_t *c, const proto_step_t *steps, uint16_t count, uint8_t mode,
                         uint32_t loops, uint32_t delay_us) {
    static fw_frame_t f;
    uint8_t b[PROTO_MAX_PAYLOAD];
    size_t n = 0;
    proto_seq_begin_t m = {
        .step_count = count, .mode = mode, .loop_count = loops, .slave_delay_us = delay_us};
    proto_seq_begin_encode(&m, b, sizeof b, &n);
    proto_result_t r = call(c, PROTO_MSG_SEQ_BEGIN, b, n, &f);
    if (r.status != PROTO_OK)
        return r;
    uint32_t crc = proto_crc32c_init();
    for (uint16_t i = 0; i < count;) {
        uint16_t k = (uint16_t)(count - i);
        if (k > PROTO_MAX_CHUNK_STEPS)
            k = (uint16_t)PROTO_MAX_CHUNK_STEPS;
        proto_seq_chunk_encode(i, steps + i, k, b, sizeof b, &n);
        r = call(c, PROTO_MSG_SEQ_CHUNK, b, n, &f);
        if (r.status != PROTO_OK)
            return r;
        i = (uint16_t)(i + k);
    }
    for (uint16_t i = 0; i < count; i++)
        crc = proto_steps_crc_update(crc, &steps[i]);
    proto_seq_commit_t cm = {.steps_crc = proto_crc32c_final(crc)};
    proto_seq_commit_encode(&cm, b, sizeof b, &n);
    return call(c, PROTO_MSG_SEQ_COMMIT, b, n, &f);
}

proto_result_t fw_simple(fw_client_t *c, uint8_t type) {
    static fw_frame_t f;
    return call(c, type, NULL, 0, &f);
}

proto_result_t fw_status(fw_client_t *c, proto_status_report_t *st) {
    static fw_frame_t f;
    proto_result_t r = call(c, PROTO_MSG_STATUS, NULL, 0, &f);
    if (r.status == PROTO_OK && proto_status_report_decode(f.payload, f.len, st) != PROTO_OK)
        r.status = 0xFFFE;
    return r;
}
