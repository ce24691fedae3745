/*
 * fringe-trigger-sim: the trigger-controller core as a Linux process.
 * Transport: a UNIX socket (one client at a time) and/or a pty, carrying the exact byte stream
 * of the USB bulk pipe. See --help and firmware/README.md.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <poll.h>
#include <pty.h>
#include <termios.h>
#include <time.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include "core/core.h"
#include "port/sim/sim.h"

extern const char *sim_settings_path;
int sim_bench_fd_get(void);
void sim_bench_fd_set(int fd);

static volatile sig_atomic_t stop_signal;
static int listen_fd = -1, client_fd = -1, pty_fd = -1;
static int bench_listen_fd = -1;
static const char *socket_path, *bench_path;

static void on_signal(int sig) {
    stop_signal = sig;
}

/* SIGINT/SIGTERM stay blocked except while waiting in ppoll(), so a signal can never slip in
 * between the stop check and a blocking wait. */
static sigset_t wait_mask;

static void usage(FILE *out) {
    fprintf(out,
            "usage: fringe-trigger-sim --socket PATH [options]\n"
            "Runs the trigger-controller firmware core as a process; the host protocol flows\n"
            "over a UNIX stream socket (one client at a time; reconnecting works) and/or a pty.\n"
            "\n"
            "transport:\n"
            "  --socket PATH           listen on this UNIX socket (removed on exit)\n"
            "  --pty                   also open a pty; its path is printed as 'pty: PATH'\n"
            "clock:\n"
            "  --virtual-time          discrete-event clock: jumps to the next scheduled event\n"
            "                          when the core is idle, waits for the host when nothing\n"
            "                          is scheduled (deterministic, as fast as the CPU allows)\n"
            "  --tick-hz N             timebase (1000000, 10000000, 100000000; default 1 MHz)\n"
            "  --lead-us N             timer notice the core needs (default 5 virtual, 1000 real)\n"
            "traces:\n"
            "  --vcd FILE              VCD trace of every line (electrical levels, core ticks)\n"
            "  --bench-socket PATH     stream line changes to a second client, one per line:\n"
            "                          '<tick> <LINE> <0|1>', '<tick> SHOWN <index>' when the\n"
            "                          simulated DMD latches a pattern, '<tick> FRAME <index>\n"
            "                          <exposure_ticks>' when CAM_TRIG falls (-1: pattern changed\n"
            "                          during the exposure)\n"
            "simulated camera and projector:\n"
            "  --cam-latency-us N      CAM_TRIG edge -> CAM_STROBE edge (default 5)\n"
            "  --vsync-period-us N     free-running PROJ_VSYNC period (default 0: off)\n"
            "  --vsync-latency-us N    PROJ_TRIG rise -> PROJ_VSYNC rise (default 20; 0: none)\n"
            "  --vsync-width-us N      PROJ_VSYNC pulse width (default 5)\n"
            "fault injection:\n"
            "  --drop-strobe-every N   the camera misses every Nth strobe\n"
            "  --drop-strobe-prob P    ... or each with probability P (0..1)\n"
            "  --seed N                random seed for --drop-strobe-prob (default fixed)\n"
            "  --link-delay-us N       deliver received bytes N us late\n"
            "  --corrupt-rx-every N    flip a bit in every Nth received byte\n"
            "  --corrupt-tx-every N    flip a bit in every Nth transmitted byte\n"
            "  --link-bytes-per-s N    link bandwidth (default: as fast as the host reads);\n"
            "                          a slow link makes the event log overflow (EVENT_LOSS)\n"
            "  --stall-at-ms T         at time T the core stops running ...\n"
            "  --stall-ms D            ... for D ms (the watchdog resets it when D > 500)\n"
            "other:\n"
            "  --settings FILE         persist settings in FILE (default: memory only)\n"
            "  --help                  this text\n"
            "SIGINT/SIGTERM: outputs idle, socket removed, exit 0.\n");
}

static int parse_u32(const char *opt, const char *arg, uint32_t *out) {
    char *end = NULL;
    errno = 0;
    unsigned long long v = strtoull(arg, &end, 10);
    if (errno || !end || *end || arg[0] == '-' || v > 0xFFFFFFFFull) {
        fprintf(stderr, "fringe-trigger-sim: %s: '%s' is not a number in 0..4294967295\n", opt,
                arg);
        return -1;
    }
    *out = (uint32_t)v;
    return 0;
}

static int listen_unix(const char *path) {
    struct sockaddr_un sa;
    if (strlen(path) >= sizeof sa.sun_path) {
        fprintf(stderr, "fringe-trigger-sim: socket path too long: %s\n", path);
        return -1;
    }
    int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0) {
        perror("fringe-trigger-sim: socket");
        return -1;
    }
    memset(&sa, 0, sizeof sa);
    sa.sun_family = AF_UNIX;
    strcpy(sa.sun_path, path);
    struct stat st;
    if (lstat(path, &st) == 0 && S_ISSOCK(st.st_mode))
        unlink(path); /* a stale socket from an earlier run */
    if (bind(fd, (struct sockaddr *)&sa, sizeof sa) < 0 || listen(fd, 1) < 0) {
        fprintf(stderr, "fringe-trigger-sim: cannot listen on %s: %s\n", path, strerror(errno));
        close(fd);
        return -1;
    }
    fcntl(fd, F_SETFL, O_NONBLOCK);
    return fd;
}

size_t sim_transport_out(const uint8_t *data, size_t len) {
    size_t done = len; /* with nobody listening the bytes are lost, as on an unplugged cable */
    sim_tx_refused = false;
    if (client_fd >= 0) {
        ssize_t w = send(client_fd, data, len, MSG_NOSIGNAL | MSG_DONTWAIT);
        if (w < 0) {
            if (errno == EAGAIN || errno == EWOULDBLOCK) {
                done = 0;
                sim_tx_refused = true;
            }
        } else {
            done = (size_t)w;
            sim_tx_refused = done < len;
        }
    }
    if (pty_fd >= 0) {
        ssize_t w = write(pty_fd, data, done);
        (void)w; /* a pty nobody reads fills up; those bytes are lost like on a closed port */
    }
    return done;
}

static void drop_client(void) {
    if (client_fd >= 0) {
        close(client_fd);
        client_fd = -1;
        core_isr_link_down();
    }
}

/* When the host last sent bytes (ticks of each clock): see pace_virtual_time(). */
static uint64_t rx_wall = 0, rx_virt = 0;

static void note_host_rx(void) {
    rx_wall = sim_wall_now();
    rx_virt = sim_now();
}

/* Accepts clients, reads input, reports writability. Waits up to `timeout_us` (< 0: blocks). */
static void service_io_us(int64_t timeout_us) {
    struct pollfd p[5];
    int n = 0, i_listen = -1, i_client = -1, i_pty = -1, i_bench = -1;
    if (listen_fd >= 0) {
        i_listen = n;
        p[n++] = (struct pollfd){.fd = listen_fd, .events = POLLIN};
    }
    if (client_fd >= 0) {
        i_client = n;
        p[n++] = (struct pollfd){.fd = client_fd,
                                 .events = (short)(POLLIN | (sim_tx_refused ? POLLOUT : 0))};
    }
    if (pty_fd >= 0) {
        i_pty = n;
        p[n++] = (struct pollfd){.fd = pty_fd, .events = POLLIN};
    }
    if (bench_listen_fd >= 0) {
        i_bench = n;
        p[n++] = (struct pollfd){.fd = bench_listen_fd, .events = POLLIN};
    }
    struct timespec ts = {.tv_sec = (time_t)(timeout_us / 1000000),
                          .tv_nsec = (long)(timeout_us % 1000000) * 1000};
    int r = ppoll(p, (nfds_t)n, timeout_us < 0 ? NULL : &ts, &wait_mask);
    if (r <= 0)
        return;
    if (i_listen >= 0 && (p[i_listen].revents & POLLIN)) {
        int fd = accept4(listen_fd, NULL, NULL, SOCK_CLOEXEC | SOCK_NONBLOCK);
        if (fd >= 0) {
            if (client_fd >= 0) {
                close(fd); /* one client at a time */
            } else {
                client_fd = fd;
                int sz = 1 << 20; /* room for bursts of event batches */
                setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &sz, sizeof sz);
                sim_tx_refused = false;
            }
        }
    }
    if (i_client >= 0 && p[i_client].revents) {
        if (p[i_client].revents & POLLOUT) {
            sim_tx_refused = false;
            core_isr_tx_ready();
        }
        if (p[i_client].revents & (POLLIN | POLLHUP | POLLERR)) {
            uint8_t buf[4096];
            ssize_t got = recv(client_fd, buf, sizeof buf, MSG_DONTWAIT);
            if (got > 0) {
                note_host_rx();
                sim_link_rx(buf, (size_t)got);
            } else if (got == 0 || (errno != EAGAIN && errno != EINTR))
                drop_client();
        }
    }
    if (i_pty >= 0 && (p[i_pty].revents & POLLIN)) {
        uint8_t buf[4096];
        ssize_t got = read(pty_fd, buf, sizeof buf);
        if (got > 0) {
            note_host_rx();
            sim_link_rx(buf, (size_t)got);
        }
    }
    if (i_bench >= 0 && (p[i_bench].revents & POLLIN)) {
        int fd = accept4(bench_listen_fd, NULL, NULL, SOCK_CLOEXEC);
        if (fd >= 0) {
            if (sim_bench_fd_get() >= 0)
                close(sim_bench_fd_get());
            sim_bench_fd_set(fd);
        }
    }
}

/* Virtual time and the host link (PROTOCOL.md §4.13, link_timeout_ms): while link silence can
 * end a run, the virtual clock may run at most VT_HOST_SLACK_US ahead of the host's own time
 * since the last byte it sent, so a timeout of T fires only after at least T - 20 ms of real
 * host silence, however fast the simulation runs. Without an armed link limit it runs free. */
#define VT_HOST_SLACK_US 20000u

/* Returns true when `next` is beyond what the host's clock allows yet (after waiting a little
 * for it, and for host input); false when the clock may advance to `next`. */
static bool pace_virtual_time(uint64_t next) {
    if (!core_link_watch_armed())
        return false;
    uint64_t slack = (uint64_t)VT_HOST_SLACK_US * sim_opt.tick_hz / 1000000u;
    uint64_t allowed = rx_virt + slack + (sim_wall_now() - rx_wall);
    if (next <= allowed)
        return false;
    uint64_t wait_us = (next - allowed) * 1000000u / sim_opt.tick_hz;
    service_io_us((int64_t)(wait_us < 1000u ? wait_us + 1u : 1000u));
    return true;
}

static void service_io(int timeout_ms) {
    service_io_us(timeout_ms < 0 ? -1 : (int64_t)timeout_ms * 1000);
}

static bool stalled(void) {
    if (sim_opt.stall_at_ms < 0)
        return false;
    uint64_t from = (uint64_t)sim_opt.stall_at_ms * sim_opt.tick_hz / 1000u;
    uint64_t to = from + (uint64_t)sim_opt.stall_ms * sim_opt.tick_hz / 1000u;
    uint64_t now = sim_now();
    return now >= from && now < to;
}

static uint64_t stall_end(void) {
    uint64_t from = (uint64_t)sim_opt.stall_at_ms * sim_opt.tick_hz / 1000u;
    return from + (uint64_t)sim_opt.stall_ms * sim_opt.tick_hz / 1000u;
}

/* The simulated watchdog: the core did not kick in time (only possible while stalled in
 * virtual time, since the core runs whenever anything happens there). */
static void watchdog_check(void) {
    if (!sim_watchdog_started() || sim_now() <= sim_watchdog_deadline())
        return;
    if (sim_opt.virtual_time && !stalled())
        return;
    fprintf(stderr, "fringe-trigger-sim: watchdog expired at tick %llu: reset\n",
            (unsigned long long)sim_now());
    sim_hw_reset();
    sim_opt.watchdog_reset = true;
    sim_opt.stall_at_ms = -1; /* one stall per run */
    core_init();
}

/* Runs the core until it is idle. Returns false when it should stop (bootloader entry). */
static bool run_core(void) {
    for (unsigned guard = 0; guard < 100000u; guard++) {
        if (stalled()) {
            /* The core is frozen; the timers, lines and peripherals go on. */
            while (sim_run_due())
                ;
            return true;
        }
        /* Hardware first: every line change and input edge up to now has happened (and been
         * posted) before the core reads the clock, as on a board where they run in parallel. */
        unsigned ran = sim_run_due();
        bool more = core_task();
        if (sim_bootloader_pending) {
            fprintf(stderr, "fringe-trigger-sim: bootloader entry requested: exiting\n");
            return false;
        }
        if (sim_reset_pending) {
            sim_reset_pending = false;
            sim_hw_reset();
            sim_opt.watchdog_reset = false;
            core_init();
            continue;
        }
        ran += sim_run_due();
        if (!more && ran == 0)
            return true;
    }
    return true;
}

int main(int argc, char **argv) {
    enum {
        O_SOCKET = 256,
        O_PTY,
        O_VT,
        O_TICK,
        O_LEAD,
        O_VCD,
        O_BENCH,
        O_CAMLAT,
        O_VPER,
        O_VLAT,
        O_VW,
        O_DROPN,
        O_DROPP,
        O_SEED,
        O_LDELAY,
        O_CRX,
        O_CTX,
        O_LBPS,
        O_STALLAT,
        O_STALL,
        O_SETTINGS,
        O_HELP
    };
    static const struct option opts[] = {{"socket", required_argument, 0, O_SOCKET},
                                         {"pty", no_argument, 0, O_PTY},
                                         {"virtual-time", no_argument, 0, O_VT},
                                         {"tick-hz", required_argument, 0, O_TICK},
                                         {"lead-us", required_argument, 0, O_LEAD},
                                         {"vcd", required_argument, 0, O_VCD},
                                         {"bench-socket", required_argument, 0, O_BENCH},
                                         {"cam-latency-us", required_argument, 0, O_CAMLAT},
                                         {"vsync-period-us", required_argument, 0, O_VPER},
                                         {"vsync-latency-us", required_argument, 0, O_VLAT},
                                         {"vsync-width-us", required_argument, 0, O_VW},
                                         {"drop-strobe-every", required_argument, 0, O_DROPN},
                                         {"drop-strobe-prob", required_argument, 0, O_DROPP},
                                         {"seed", required_argument, 0, O_SEED},
                                         {"link-delay-us", required_argument, 0, O_LDELAY},
                                         {"corrupt-rx-every", required_argument, 0, O_CRX},
                                         {"corrupt-tx-every", required_argument, 0, O_CTX},
                                         {"link-bytes-per-s", required_argument, 0, O_LBPS},
                                         {"stall-at-ms", required_argument, 0, O_STALLAT},
                                         {"stall-ms", required_argument, 0, O_STALL},
                                         {"settings", required_argument, 0, O_SETTINGS},
                                         {"help", no_argument, 0, O_HELP},
                                         {0, 0, 0, 0}};
    memset(&sim_opt, 0, sizeof sim_opt);
    sim_opt.tick_hz = 1000000u;
    sim_opt.cam_latency_us = 5;
    sim_opt.vsync_latency_us = 20;
    sim_opt.vsync_width_us = 5;
    sim_opt.stall_at_ms = -1;
    uint32_t lead_us = 0, seed = 0, stall_at = 0;
    bool lead_given = false, want_pty = false;
    const char *vcd_path = NULL;
    int c;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        int bad = 0;
        switch (c) {
            case O_SOCKET:
                socket_path = optarg;
                break;
            case O_PTY:
                want_pty = true;
                break;
            case O_VT:
                sim_opt.virtual_time = true;
                break;
            case O_TICK:
                bad = parse_u32("--tick-hz", optarg, &sim_opt.tick_hz);
                if (!bad && sim_opt.tick_hz != 1000000u && sim_opt.tick_hz != 10000000u &&
                    sim_opt.tick_hz != 100000000u) {
                    fprintf(stderr,
                            "fringe-trigger-sim: --tick-hz: %s is not one of 1000000, 10000000, "
                            "100000000\n",
                            optarg);
                    bad = -1;
                }
                break;
            case O_LEAD:
                bad = parse_u32("--lead-us", optarg, &lead_us);
                lead_given = true;
                if (!bad && lead_us == 0) {
                    fprintf(stderr, "fringe-trigger-sim: --lead-us: must be at least 1\n");
                    bad = -1;
                }
                break;
            case O_VCD:
                vcd_path = optarg;
                break;
            case O_BENCH:
                bench_path = optarg;
                break;
            case O_CAMLAT:
                bad = parse_u32("--cam-latency-us", optarg, &sim_opt.cam_latency_us);
                break;
            case O_VPER:
                bad = parse_u32("--vsync-period-us", optarg, &sim_opt.vsync_period_us);
                break;
            case O_VLAT:
                bad = parse_u32("--vsync-latency-us", optarg, &sim_opt.vsync_latency_us);
                break;
            case O_VW:
                bad = parse_u32("--vsync-width-us", optarg, &sim_opt.vsync_width_us);
                if (!bad && sim_opt.vsync_width_us == 0) {
                    fprintf(stderr, "fringe-trigger-sim: --vsync-width-us: must be at least 1\n");
                    bad = -1;
                }
                break;
            case O_DROPN:
                bad = parse_u32("--drop-strobe-every", optarg, &sim_opt.drop_every);
                break;
            case O_DROPP: {
                char *end = NULL;
                sim_opt.drop_prob = strtod(optarg, &end);
                if (!end || *end || !(sim_opt.drop_prob >= 0.0 && sim_opt.drop_prob <= 1.0)) {
                    fprintf(stderr, "fringe-trigger-sim: --drop-strobe-prob: '%s' is not in 0..1\n",
                            optarg);
                    bad = -1;
                }
                break;
            }
            case O_SEED:
                bad = parse_u32("--seed", optarg, &seed);
                sim_opt.seed = seed;
                break;
            case O_LDELAY:
                bad = parse_u32("--link-delay-us", optarg, &sim_opt.link_delay_us);
                break;
            case O_CRX:
                bad = parse_u32("--corrupt-rx-every", optarg, &sim_opt.corrupt_rx_every);
                break;
            case O_CTX:
                bad = parse_u32("--corrupt-tx-every", optarg, &sim_opt.corrupt_tx_every);
                break;
            case O_LBPS:
                bad = parse_u32("--link-bytes-per-s", optarg, &sim_opt.link_bytes_per_s);
                break;
            case O_STALLAT:
                bad = parse_u32("--stall-at-ms", optarg, &stall_at);
                sim_opt.stall_at_ms = stall_at;
                break;
            case O_STALL:
                bad = parse_u32("--stall-ms", optarg, &sim_opt.stall_ms);
                break;
            case O_SETTINGS:
                sim_settings_path = optarg;
                break;
            case O_HELP:
                usage(stdout);
                return 0;
            default:
                fprintf(stderr, "fringe-trigger-sim: unknown or incomplete option '%s'\n",
                        argv[optind - 1]);
                usage(stderr);
                return 2;
        }
        if (bad)
            return 2;
    }
    if (optind < argc) {
        fprintf(stderr, "fringe-trigger-sim: unexpected argument '%s'\n", argv[optind]);
        return 2;
    }
    if (!socket_path && !want_pty) {
        fprintf(stderr, "fringe-trigger-sim: give --socket PATH and/or --pty (see --help)\n");
        return 2;
    }
    if (sim_opt.stall_at_ms >= 0 && sim_opt.stall_ms == 0) {
        fprintf(stderr, "fringe-trigger-sim: --stall-at-ms needs --stall-ms\n");
        return 2;
    }
    if (!lead_given)
        lead_us = sim_opt.virtual_time ? 5u : 1000u;
    sim_opt.lead_ticks = (uint32_t)((uint64_t)lead_us * sim_opt.tick_hz / 1000000u);

    FILE *vcd = NULL;
    if (vcd_path) {
        vcd = fopen(vcd_path, "w");
        if (!vcd) {
            fprintf(stderr, "fringe-trigger-sim: cannot write --vcd %s: %s\n", vcd_path,
                    strerror(errno));
            return 1;
        }
    }
    /* The handlers are in place before the socket exists: whoever sees the socket may signal at
     * once (a process started in the background of a script inherits SIGINT ignored, and a
     * signal before sigaction() would be lost). Blocked from here on, the signal stays pending
     * until the first ppoll(). */
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    sigset_t block;
    sigemptyset(&block);
    sigaddset(&block, SIGINT);
    sigaddset(&block, SIGTERM);
    sigprocmask(SIG_BLOCK, &block, &wait_mask);
    sigdelset(&wait_mask, SIGINT);
    sigdelset(&wait_mask, SIGTERM);
    signal(SIGPIPE, SIG_IGN);
    if (socket_path && (listen_fd = listen_unix(socket_path)) < 0)
        return 1;
    if (bench_path && (bench_listen_fd = listen_unix(bench_path)) < 0) {
        if (socket_path)
            unlink(socket_path);
        return 1;
    }
    if (want_pty) {
        int slave = -1;
        char name[256];
        if (openpty(&pty_fd, &slave, name, NULL, NULL) < 0) {
            perror("fringe-trigger-sim: openpty");
            return 1;
        }
        struct termios tio;
        if (tcgetattr(slave, &tio) == 0) {
            cfmakeraw(&tio);
            tcsetattr(slave, TCSANOW, &tio);
        }
        fcntl(pty_fd, F_SETFL, O_NONBLOCK);
        printf("pty: %s\n", name);
        fflush(stdout);
    }

    sim_engine_init(vcd, -1);
    core_init();
    int rc = 0;
    while (!stop_signal) {
        if (!run_core())
            break;
        watchdog_check();
        if (sim_opt.virtual_time) {
            /* Host input (without waiting) at least every 200 us of virtual time, then advance
             * to the next event. */
            static uint64_t last_io = UINT64_MAX;
            uint64_t io_every = (uint64_t)sim_opt.tick_hz / 5000u;
            if (last_io == UINT64_MAX || sim_now() - last_io >= io_every) {
                service_io(0);
                last_io = sim_now();
                if (!run_core())
                    break;
            }
            if (sim_tx_refused) {
                service_io(100); /* the host reads slowly: time stands still meanwhile */
                continue;
            }
            uint64_t next;
            bool have = sim_next_event(&next);
            if (have && !stalled() && pace_virtual_time(next))
                continue; /* waited for the host clock (and looked at the host meanwhile) */
            if (stalled()) {
                uint64_t end = stall_end();
                if (!have || next > end)
                    next = end;
                uint64_t wd = sim_watchdog_deadline() + 1u;
                if (sim_watchdog_started() && wd < next)
                    next = wd;
                have = true;
            }
            if (have) {
                sim_set_now(next);
            } else if (last_io != sim_now()) {
                last_io = UINT64_MAX; /* nothing scheduled: look at the host before waiting */
            } else {
                service_io(-1); /* nothing scheduled: wait for the host */
            }
        } else {
            uint64_t next;
            int64_t timeout_us = 20000;
            if (sim_next_event(&next)) {
                uint64_t now = sim_wall_now();
                uint64_t dt = next > now ? (next - now) * 1000000u / sim_opt.tick_hz : 0;
                if (dt < (uint64_t)timeout_us)
                    timeout_us = (int64_t)dt;
            }
            service_io_us(timeout_us);
        }
    }
    hal_gpio_all_idle();
    sim_engine_close();
    if (client_fd >= 0)
        close(client_fd);
    if (listen_fd >= 0)
        close(listen_fd);
    if (socket_path)
        unlink(socket_path);
    if (bench_listen_fd >= 0)
        close(bench_listen_fd);
    if (bench_path)
        unlink(bench_path);
    if (sim_bench_fd_get() >= 0)
        close(sim_bench_fd_get());
    if (stop_signal)
        fprintf(stderr, "fringe-trigger-sim: signal %d: outputs idle, exiting\n", (int)stop_signal);
    return rc;
}
