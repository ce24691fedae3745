/* Boot check of the QEMU firmware image, run by run_qemu_conformance.sh before the conformance
 * client: connects to the USART socket, then
 *   - HELLO -> INFO: board "qemu-netduino2", EMULATED, UART and CLOCK_FALLBACK (QEMU has no
 *     HSE) capabilities, no BOOTLOADER,
 *     1 MHz timer;
 *   - PING twice: device time advances, and by about the wall-clock time between them;
 *   - REBOOT_BOOT: accepted; the emulated board has no ROM bootloader, so it restarts, and a
 *     new HELLO gets an answer again (the board survives the reset path).
 *   qemu_boot_check --connect PATH [--timeout-ms N]
 * Exit status 0 when every check passed; each failure is one line on stderr. */
#include <errno.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include "fringe/frame.h"
#include "fringe/proto.h"

static int fd = -1;
static int timeout_ms = 5000;
static uint16_t next_seq = 1;
static proto_decoder_t dec;
static uint8_t dec_buf[PROTO_MAX_ENCODED_FRAME];
static int failures;

#define CHECK(cond, ...)                                                                           \
    do {                                                                                           \
        if (!(cond)) {                                                                             \
            fprintf(stderr, "qemu_boot_check: FAIL: " __VA_ARGS__);                                \
            fputc('\n', stderr);                                                                   \
            failures++;                                                                            \
        }                                                                                          \
    } while (0)

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static int send_msg(uint8_t type, const uint8_t *payload, size_t len) {
    proto_header_t h = {PROTO_VERSION, type, next_seq++, 0, (uint16_t)len};
    uint8_t out[PROTO_MAX_ENCODED_FRAME + 1];
    size_t n = 0;
    out[0] = 0; /* resynchronise the device's decoder */
    if (proto_frame_encode(&h, payload, len, out + 1, sizeof(out) - 1, &n) != PROTO_OK)
        return -1;
    n++;
    for (size_t off = 0; off < n;) {
        ssize_t w = write(fd, out + off, n - off);
        if (w < 0) {
            if (errno == EINTR)
                continue;
            return -1;
        }
        off += (size_t)w;
    }
    return (int)(next_seq - 1);
}

/* Waits for the response to `seq` (skipping unsolicited messages). Returns its payload length,
 * -1 on timeout or a closed link. */
static int wait_response(int seq, uint8_t type, uint8_t *payload, size_t cap) {
    double deadline = now_s() + timeout_ms / 1000.0;
    for (;;) {
        int left = (int)((deadline - now_s()) * 1000.0);
        if (left <= 0)
            return -1;
        struct pollfd p = {fd, POLLIN, 0};
        int r = poll(&p, 1, left);
        if (r < 0 && errno == EINTR)
            continue;
        if (r <= 0)
            return -1;
        uint8_t buf[512];
        ssize_t n = read(fd, buf, sizeof buf);
        if (n <= 0)
            return -1;
        for (ssize_t i = 0; i < n; i++) {
            if (proto_decoder_push(&dec, buf[i]) != PROTO_RX_FRAME)
                continue;
            const proto_header_t *h = proto_decoder_header(&dec);
            if (!(h->flags & PROTO_FLAG_RESPONSE) || h->seq != (uint16_t)seq || h->type != type)
                continue;
            size_t len = h->length < cap ? h->length : cap;
            memcpy(payload, proto_decoder_payload(&dec), len);
            return (int)len;
        }
    }
}

static int hello(proto_info_t *info) {
    uint8_t p[PROTO_HELLO_SIZE], r[256];
    size_t n = 0;
    proto_hello_t req = {PROTO_MAX_PAYLOAD};
    proto_hello_encode(&req, p, sizeof p, &n);
    int seq = send_msg(PROTO_MSG_HELLO, p, n);
    int len = wait_response(seq, PROTO_MSG_HELLO, r, sizeof r);
    if (len < 0)
        return -1;
    return proto_info_decode(r, (size_t)len, info) == PROTO_OK ? 0 : -2;
}

static int ping(uint32_t token, uint64_t *ticks) {
    uint8_t p[PROTO_PING_SIZE], r[64];
    size_t n = 0;
    proto_ping_t req = {token};
    proto_ping_encode(&req, p, sizeof p, &n);
    int seq = send_msg(PROTO_MSG_PING, p, n);
    int len = wait_response(seq, PROTO_MSG_PING, r, sizeof r);
    proto_pong_t pong;
    if (len < 0 || proto_pong_decode(r, (size_t)len, &pong) != PROTO_OK || pong.token != token)
        return -1;
    *ticks = pong.device_ticks;
    return 0;
}

int main(int argc, char **argv) {
    const char *path = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--connect") && i + 1 < argc)
            path = argv[++i];
        else if (!strcmp(argv[i], "--timeout-ms") && i + 1 < argc)
            timeout_ms = atoi(argv[++i]);
        else {
            fprintf(stderr, "usage: qemu_boot_check --connect PATH [--timeout-ms N]\n");
            return 2;
        }
    }
    if (!path) {
        fprintf(stderr, "qemu_boot_check: --connect PATH is required\n");
        return 2;
    }
    struct sockaddr_un sa = {0};
    sa.sun_family = AF_UNIX;
    if (strlen(path) >= sizeof(sa.sun_path)) {
        fprintf(stderr, "qemu_boot_check: socket path too long: %s\n", path);
        return 2;
    }
    strcpy(sa.sun_path, path);
    fd = socket(AF_UNIX, SOCK_STREAM, 0);
    if (fd < 0 || connect(fd, (struct sockaddr *)&sa, sizeof sa) != 0) {
        fprintf(stderr, "qemu_boot_check: %s: cannot connect: %s\n", path, strerror(errno));
        return 1;
    }
    proto_decoder_init(&dec, dec_buf, sizeof dec_buf);

    /* QEMU's USART drops bytes until the firmware has enabled it: retry for a few seconds. */
    proto_info_t info;
    int saved = timeout_ms, r = -1;
    timeout_ms = 500;
    for (int attempt = 0; attempt < 20 && r == -1; attempt++)
        r = hello(&info);
    timeout_ms = saved;
    CHECK(r == 0, "HELLO: %s", r == -1 ? "no INFO response" : "INFO does not decode");
    if (r == 0) {
        printf("INFO: board '%s' fw %u.%u.%u build %08x caps 0x%04x timer %u Hz reset %u\n",
               info.board, info.fw_major, info.fw_minor, info.fw_patch, (unsigned)info.build_id,
               (unsigned)info.capabilities, (unsigned)info.timer_hz, (unsigned)info.reset_cause);
        CHECK(info.result.status == PROTO_OK, "INFO status %u", info.result.status);
        CHECK(!strcmp(info.board, "qemu-netduino2"), "board is '%s'", info.board);
        CHECK(info.capabilities & PROTO_CAP_EMULATED, "EMULATED capability missing");
        CHECK(info.capabilities & PROTO_CAP_UART, "UART capability missing");
        /* QEMU does not model the RCC ready flags: the HSE start times out, HSI is taken. */
        CHECK(info.capabilities & PROTO_CAP_CLOCK_FALLBACK, "HSI fallback not reported");
        CHECK(!(info.capabilities & PROTO_CAP_BOOTLOADER), "BOOTLOADER claimed under QEMU");
        CHECK(info.timer_hz == 1000000u, "timer_hz %u, expected 1000000", (unsigned)info.timer_hz);
        CHECK(info.build_id != 0, "build id is 0");
    }
    uint64_t t0 = 0, t1 = 0;
    double w0 = now_s();
    CHECK(ping(0x1234, &t0) == 0, "first PING: no PONG");
    struct timespec ts = {0, 200 * 1000 * 1000};
    nanosleep(&ts, NULL);
    CHECK(ping(0x5678, &t1) == 0, "second PING: no PONG");
    double w1 = now_s();
    CHECK(t1 > t0, "device time did not advance (%llu -> %llu)", (unsigned long long)t0,
          (unsigned long long)t1);
    double dev_s = (double)(t1 - t0) / 1e6;
    printf("PING: device %.3f s for %.3f s of wall time\n", dev_s, w1 - w0);
    /* Virtual time (with or without -icount) follows the host loosely: a coarse upper bound. */
    CHECK(dev_s < 20.0 * (w1 - w0) + 1.0, "device time %.3f s implausible", dev_s);

    uint8_t p[PROTO_REBOOT_SIZE], rr[64];
    size_t n = 0;
    proto_reboot_t rb = {PROTO_REBOOT_KEY};
    proto_reboot_encode(&rb, p, sizeof p, &n);
    int seq = send_msg(PROTO_MSG_REBOOT_BOOT, p, n);
    int len = wait_response(seq, PROTO_MSG_REBOOT_BOOT, rr, sizeof rr);
    proto_result_t res = {0, 0};
    CHECK(len >= 0 && proto_result_decode(rr, (size_t)len, &res) == PROTO_OK,
          "REBOOT_BOOT: no RESULT");
    printf("REBOOT_BOOT: status %u (%s)\n", res.status,
           proto_status_str((proto_status_t)res.status));
    /* Whether accepted (then the board restarts) or refused, it must answer HELLO afterwards. */
    nanosleep(&ts, NULL);
    proto_decoder_reset(&dec);
    r = -1;
    timeout_ms = 500;
    for (int attempt = 0; attempt < 20 && r != 0; attempt++)
        r = hello(&info);
    timeout_ms = saved;
    CHECK(r == 0, "no INFO after REBOOT_BOOT: the board did not come back");
    if (r == 0) {
        printf("after reboot: reset cause %u\n", (unsigned)info.reset_cause);
        /* A real restart begins a new timebase. */
        uint64_t t2 = 0;
        CHECK(ping(0x9ABC, &t2) == 0, "PING after reboot: no PONG");
        CHECK(t2 < t1, "device time %llu after reboot is not below %llu: no restart happened",
              (unsigned long long)t2, (unsigned long long)t1);
    }
    close(fd);
    if (failures) {
        fprintf(stderr, "qemu_boot_check: %d check(s) failed\n", failures);
        return 1;
    }
    printf("qemu_boot_check: all checks passed\n");
    return 0;
}
