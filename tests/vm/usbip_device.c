/*
 * The controller's USB device core (firmware/usb/usbd.c, the same source as on the STM32) built
 * for Linux and served to the running kernel's vhci_hcd over USB/IP: the kernel enumerates it
 * and every host driver (usbfs, libusb, lsusb) talks to the firmware's own chapter 9 code.
 *
 *   usbip_device --sim-socket PATH [--port N] [--serial S] [--ready FILE]
 *
 * A connected stream socket pair: one end goes to the kernel through
 * /sys/devices/platform/vhci_hcd.0/attach ("port sockfd devid speed"), this program answers
 * USBIP_CMD_SUBMIT / USBIP_CMD_UNLINK on the other. The bytes of the bulk pipe go to and come
 * from the firmware core running as fringe-trigger-sim (its UNIX socket), so the host stack sees
 * the controller as a real board would present it. Ends when the kernel detaches the port (the
 * socket closes) or on SIGTERM/SIGINT (the kernel then sees the device vanish).
 *
 * The packet-level driver seam (usbd_driver_t) is driven one packet at a time: a control URB
 * becomes SETUP, IN packets until a short one or wLength, and the status stage; a bulk OUT URB
 * becomes 64-byte packets; a bulk IN URB is filled from the packets the core writes. vhci_hcd
 * answers SET_ADDRESS for address 0 itself, so the address is given to the core here, as the bus
 * would.
 */
#define _GNU_SOURCE
#include "usb/usbd.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#define CMD_SUBMIT 1u
#define CMD_UNLINK 2u
#define RET_SUBMIT 3u
#define RET_UNLINK 4u
#define SPEED_FULL 2u
#define MAX_URB 65536u
#define MAX_IN_URBS 64u

static void die(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fputs("usbip_device: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    exit(1);
}

/* ---- the driver seam --------------------------------------------------------------------- */

typedef struct {
    uint8_t ctrl_pkt[USBD_EP0_SIZE];
    uint16_t ctrl_len;
    bool ctrl_pending;
    bool ctrl_stalled;
    uint8_t bulk_pkt[USBD_BULK_SIZE];
    uint16_t bulk_len;
    bool bulk_pending;
    bool halt_in, halt_out;
    uint8_t address;
} port_t;

static port_t port;
static usbd_device_t usb;
static int sim_fd = -1;
static int ip_fd = -1;

static void d_set_address(void *ctx, uint8_t a) {
    (void)ctx;
    port.address = a;
}
static void d_ep_open(void *ctx, uint8_t ep, uint8_t type, uint16_t mps) {
    (void)ctx;
    (void)type;
    (void)mps;
    if (ep == USBD_EP_BULK_IN) {
        port.halt_in = false;
        port.bulk_pending = false;
    }
    if (ep == USBD_EP_BULK_OUT)
        port.halt_out = false;
}
static void d_ep_close(void *ctx, uint8_t ep) {
    (void)ctx;
    if (ep == USBD_EP_BULK_IN)
        port.bulk_pending = false;
}
static void d_ep_stall(void *ctx, uint8_t ep, bool stall) {
    (void)ctx;
    if ((ep & 0x7Fu) == 0)
        port.ctrl_stalled = stall;
    else if (ep == USBD_EP_BULK_IN)
        port.halt_in = stall;
    else if (ep == USBD_EP_BULK_OUT)
        port.halt_out = stall;
}
static void d_ep_write(void *ctx, uint8_t ep, const uint8_t *data, uint16_t len) {
    (void)ctx;
    if (ep == 0x80) {
        if (len > 0)
            memcpy(port.ctrl_pkt, data, len);
        port.ctrl_len = len;
        port.ctrl_pending = true;
    } else if (ep == USBD_EP_BULK_IN) {
        if (len > 0)
            memcpy(port.bulk_pkt, data, len);
        port.bulk_len = len;
        port.bulk_pending = true;
    }
}
static void d_ep_arm_out(void *ctx, uint8_t ep, uint16_t max_len) {
    (void)ctx;
    (void)ep;
    (void)max_len;
}

/* ---- the firmware side of the bulk pipe -------------------------------------------------- */

static uint8_t to_usb[4096];
static size_t to_usb_len;

static void e_rx(void *ctx, const uint8_t *data, size_t len) {
    (void)ctx;
    while (len > 0) {
        ssize_t n = write(sim_fd, data, len);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0)
            die("writing to the firmware socket: %s", strerror(errno));
        data += n;
        len -= (size_t)n;
    }
}
static void flush_to_usb(void) {
    if (to_usb_len == 0)
        return;
    size_t n = usbd_write(&usb, to_usb, to_usb_len);
    memmove(to_usb, to_usb + n, to_usb_len - n);
    to_usb_len -= n;
}
static void e_tx_ready(void *ctx) {
    (void)ctx;
}
static void e_link(void *ctx, bool up) {
    (void)ctx;
    (void)up;
}

/* ---- USB/IP ------------------------------------------------------------------------------ */

static void put32(uint8_t *p, uint32_t v) {
    v = htonl(v);
    memcpy(p, &v, 4);
}
static uint32_t get32(const uint8_t *p) {
    uint32_t v;
    memcpy(&v, p, 4);
    return ntohl(v);
}

static void read_full(int fd, void *buf, size_t len, bool *eof) {
    uint8_t *p = buf;
    while (len > 0) {
        ssize_t n = read(fd, p, len);
        if (n < 0 && errno == EINTR)
            continue;
        if (n < 0)
            die("reading the USB/IP socket: %s", strerror(errno));
        if (n == 0) {
            *eof = true;
            return;
        }
        p += n;
        len -= (size_t)n;
    }
}
static void write_full(int fd, const void *buf, size_t len) {
    const uint8_t *p = buf;
    while (len > 0) {
        ssize_t n = write(fd, p, len);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0)
            die("writing the USB/IP socket: %s", strerror(errno));
        p += n;
        len -= (size_t)n;
    }
}

static void ret_submit(uint32_t seq, int32_t status, const uint8_t *data, uint32_t len, bool in) {
    uint8_t h[48];
    memset(h, 0, sizeof h);
    put32(h + 0, RET_SUBMIT);
    put32(h + 4, seq);
    put32(h + 20, (uint32_t)status);
    put32(h + 24, len);
    write_full(ip_fd, h, sizeof h);
    if (in && len > 0)
        write_full(ip_fd, data, len);
}

typedef struct {
    uint32_t seq;
    uint32_t len;
    uint32_t got;
    uint8_t *buf;
} in_urb_t;
static in_urb_t in_q[MAX_IN_URBS];
static unsigned in_n;

/* Moves packets the core wrote into the waiting bulk IN URBs; completes them. */
static void pump_in(void) {
    while (in_n > 0 && port.bulk_pending) {
        in_urb_t *u = &in_q[0];
        port.bulk_pending = false;
        uint16_t n = port.bulk_len;
        int32_t status = 0;
        if (n > u->len - u->got) {
            n = (uint16_t)(u->len - u->got);
            status = -EOVERFLOW;
        }
        memcpy(u->buf + u->got, port.bulk_pkt, n);
        u->got += n;
        bool done = port.bulk_len < USBD_BULK_SIZE || u->got >= u->len || status != 0;
        usbd_in_done(&usb, USBD_EP_BULK_IN);
        if (done) {
            ret_submit(u->seq, status, u->buf, u->got, true);
            free(u->buf);
            memmove(&in_q[0], &in_q[1], (in_n - 1) * sizeof in_q[0]);
            in_n--;
        }
    }
}

static void control(uint32_t seq, const uint8_t setup[8], const uint8_t *out, uint32_t len) {
    static uint8_t buf[MAX_URB];
    const uint16_t wlength = (uint16_t)(setup[6] | (setup[7] << 8));
    const bool in = (setup[0] & 0x80u) != 0;
    port.ctrl_pending = false;
    port.ctrl_stalled = false;
    usbd_setup(&usb, setup);
    if (port.ctrl_stalled) {
        ret_submit(seq, -EPIPE, NULL, 0, in);
        return;
    }
    uint32_t got = 0;
    if (in) {
        while (port.ctrl_pending) {
            port.ctrl_pending = false;
            uint16_t n = port.ctrl_len;
            if (got + n > wlength || got + n > len)
                n = (uint16_t)((wlength < len ? wlength : len) - got);
            memcpy(buf + got, port.ctrl_pkt, n);
            got += n;
            bool last = port.ctrl_len < USBD_EP0_SIZE || got >= wlength;
            usbd_in_done(&usb, 0x80);
            if (last)
                break;
        }
        usbd_out(&usb, 0x00, NULL, 0); /* the status stage */
        ret_submit(seq, port.ctrl_stalled ? -EPIPE : 0, buf, got, true);
        return;
    }
    (void)out;               /* the core has no OUT data requests: it stalls them above */
    if (port.ctrl_pending) { /* status stage: our zero-length IN */
        port.ctrl_pending = false;
        usbd_in_done(&usb, 0x80);
    }
    ret_submit(seq, 0, NULL, len, false);
}

static void submit(const uint8_t h[48], bool *eof) {
    static uint8_t data[MAX_URB];
    const uint32_t seq = get32(h + 4), dir = get32(h + 12), ep = get32(h + 16);
    const uint32_t len = get32(h + 24), npk = get32(h + 32);
    const uint8_t *setup = h + 40;
    if (len > MAX_URB)
        die("URB of %u bytes", len);
    if (dir == 0 && len > 0) {
        read_full(ip_fd, data, len, eof);
        if (*eof)
            return;
    }
    if (npk != 0 && npk != 0xFFFFFFFFu)
        die("isochronous URB on endpoint %u (none exist)", ep);
    if (ep == 0) {
        control(seq, setup, data, len);
    } else if (ep == (USBD_EP_BULK_OUT & 0x7Fu) && dir == 0) {
        if (port.halt_out || !usbd_configured(&usb)) {
            ret_submit(seq, -EPIPE, NULL, 0, false);
            return;
        }
        for (uint32_t off = 0; off < len || (len == 0 && off == 0);) {
            uint16_t n = (uint16_t)(len - off < USBD_BULK_SIZE ? len - off : USBD_BULK_SIZE);
            usbd_out(&usb, USBD_EP_BULK_OUT, data + off, n);
            off += n;
            if (n == 0)
                break;
        }
        ret_submit(seq, 0, NULL, len, false);
    } else if (ep == (USBD_EP_BULK_IN & 0x7Fu) && dir == 1) {
        if (port.halt_in || !usbd_configured(&usb)) {
            ret_submit(seq, -EPIPE, NULL, 0, true);
            return;
        }
        if (in_n == MAX_IN_URBS)
            die("more than %u bulk IN URBs queued", MAX_IN_URBS);
        in_q[in_n].seq = seq;
        in_q[in_n].len = len;
        in_q[in_n].got = 0;
        in_q[in_n].buf = malloc(len ? len : 1);
        if (!in_q[in_n].buf)
            die("out of memory");
        in_n++;
    } else {
        ret_submit(seq, -EPIPE, NULL, 0, dir == 1);
    }
}

static void unlink_urb(const uint8_t h[48]) {
    const uint32_t seq = get32(h + 4), victim = get32(h + 20);
    int32_t status = 0;
    for (unsigned i = 0; i < in_n; i++)
        if (in_q[i].seq == victim) {
            free(in_q[i].buf);
            memmove(&in_q[i], &in_q[i + 1], (in_n - i - 1) * sizeof in_q[0]);
            in_n--;
            status = -ECONNRESET;
            break;
        }
    uint8_t r[48];
    memset(r, 0, sizeof r);
    put32(r + 0, RET_UNLINK);
    put32(r + 4, seq);
    put32(r + 20, (uint32_t)status);
    write_full(ip_fd, r, sizeof r);
}

static volatile sig_atomic_t stop_flag;
static void on_signal(int s) {
    (void)s;
    stop_flag = 1;
}

int main(int argc, char **argv) {
    const char *sim_path = NULL, *serial = "FRINGEVM0001", *ready = NULL;
    unsigned port_no = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--sim-socket") && i + 1 < argc)
            sim_path = argv[++i];
        else if (!strcmp(argv[i], "--port") && i + 1 < argc)
            port_no = (unsigned)atoi(argv[++i]);
        else if (!strcmp(argv[i], "--serial") && i + 1 < argc)
            serial = argv[++i];
        else if (!strcmp(argv[i], "--ready") && i + 1 < argc)
            ready = argv[++i];
        else
            die("usage: usbip_device --sim-socket PATH [--port N] [--serial S] [--ready FILE]");
    }
    if (!sim_path)
        die("--sim-socket PATH is required");
    signal(SIGPIPE, SIG_IGN);
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);

    sim_fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    struct sockaddr_un sun;
    memset(&sun, 0, sizeof sun);
    sun.sun_family = AF_UNIX;
    snprintf(sun.sun_path, sizeof sun.sun_path, "%s", sim_path);
    if (connect(sim_fd, (struct sockaddr *)&sun, sizeof sun) != 0)
        die("%s: cannot connect to the firmware: %s", sim_path, strerror(errno));

    static const usbd_driver_t drv = {NULL,       d_set_address, d_ep_open,   d_ep_close,
                                      d_ep_stall, d_ep_write,    d_ep_arm_out};
    const usbd_config_t cfg = {0x1209u,
                               0xF51Fu,
                               0x0100u,
                               "fringe",
                               "fringe trigger controller",
                               serial,
                               "fringe trigger protocol"};
    const usbd_events_t ev = {NULL, e_rx, e_tx_ready, e_link};
    usbd_init(&usb, &drv, &cfg, &ev);

    int sv[2];
    if (socketpair(AF_UNIX, SOCK_STREAM, 0, sv) != 0)
        die("socketpair: %s", strerror(errno));
    ip_fd = sv[0];
    const uint32_t devnum = 2, busnum = 1;
    const char *attach = "/sys/devices/platform/vhci_hcd.0/attach";
    FILE *f = fopen(attach, "w");
    if (!f)
        die("%s: %s (is vhci-hcd loaded?)", attach, strerror(errno));
    fprintf(f, "%u %d %u %u", port_no, sv[1], (busnum << 16) | devnum, SPEED_FULL);
    if (fclose(f) != 0)
        die("%s: attach refused: %s", attach, strerror(errno));
    close(sv[1]); /* the kernel holds its own reference */

    /* The bus reset and SET_ADDRESS that vhci_hcd performs without the device. */
    usbd_bus_reset(&usb);
    const uint8_t set_address[8] = {0x00, 0x05, (uint8_t)devnum, 0, 0, 0, 0, 0};
    usbd_setup(&usb, set_address);
    if (port.ctrl_pending) {
        port.ctrl_pending = false;
        usbd_in_done(&usb, 0x80);
    }
    if (ready) {
        FILE *r = fopen(ready, "w");
        if (r)
            fclose(r);
    }

    bool eof = false;
    while (!stop_flag && !eof) {
        struct pollfd p[2] = {{ip_fd, POLLIN, 0}, {sim_fd, POLLIN, 0}};
        int np = to_usb_len < sizeof to_usb && usbd_configured(&usb) ? 2 : 1;
        int r = poll(p, (nfds_t)np, 200);
        if (r < 0 && errno == EINTR)
            continue;
        if (r < 0)
            die("poll: %s", strerror(errno));
        if (p[0].revents & (POLLIN | POLLHUP | POLLERR)) {
            uint8_t h[48];
            read_full(ip_fd, h, sizeof h, &eof);
            if (eof)
                break;
            uint32_t cmd = get32(h);
            if (cmd == CMD_SUBMIT)
                submit(h, &eof);
            else if (cmd == CMD_UNLINK)
                unlink_urb(h);
            else
                die("unknown USB/IP command %u", cmd);
        }
        if (np == 2 && (p[1].revents & (POLLIN | POLLHUP))) {
            ssize_t n = read(sim_fd, to_usb + to_usb_len, sizeof to_usb - to_usb_len);
            if (n == 0)
                die("the firmware closed its socket");
            if (n > 0)
                to_usb_len += (size_t)n;
        }
        flush_to_usb();
        pump_in();
        flush_to_usb();
    }
    fprintf(stderr, "usbip_device: %s; %u setups, %u stalls, %u bytes out, %u bytes in\n",
            eof ? "detached by the host" : "stopped", usb.stats.setups, usb.stats.stalls,
            usb.stats.rx_bytes, usb.stats.tx_bytes);
    return 0;
}
