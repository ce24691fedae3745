/*
 * bench_fw_throughput: virtual-time throughput of the trigger-controller core in
 * fringe-trigger-sim. Starts the sim (--virtual-time) on a private socket, runs long master
 * sequences at 20,000 and 40,000 steps per simulated second with the camera on every step,
 * and reports steps per simulated second (from the device's own trigger timestamps), events
 * delivered and lost, and the wall-clock cost per simulated step. Numbers only: it fails only
 * when the run itself fails (lost or missing events, no SEQ_DONE).
 *
 *   bench_fw_throughput --sim build/bin/fringe-trigger-sim [--steps N]
 */
#define _GNU_SOURCE
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "firmware/fw_client.h"

static double now_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

static proto_step_t steps[4096];

/* One run: `total` steps of period `period_us`. Returns 0 when every event arrived. */
static int run(fw_client_t *c, uint32_t period_us, uint32_t total, uint32_t hz) {
    proto_config_t cfg = {.polarity = 0,
                          .min_exposure_us = 5,
                          .max_exposure_us = 1000000,
                          .settle_us = 5,
                          .dead_time_us = 10,
                          .strobe_window_us = period_us / 2,
                          .link_timeout_ms = 0,
                          .pattern_count = 256,
                          .trig_pulse_us = 2};
    proto_result_t r = fw_config_set(c, &cfg);
    if (r.status != PROTO_OK) {
        fprintf(stderr, "bench: CONFIG_SET failed: %s\n", proto_status_str(r.status));
        return -1;
    }
    const uint16_t n = 4000;
    for (unsigned i = 0; i < n; i++)
        steps[i] =
            (proto_step_t){.pattern = (uint16_t)(i % 256),
                           .flags = PROTO_STEP_SET_INDEX | PROTO_STEP_PROJ_TRIG | PROTO_STEP_CAMERA,
                           .exposure_us = period_us - cfg.settle_us - cfg.dead_time_us - 1,
                           .period_us = period_us};
    uint32_t loops = total / n;
    r = fw_upload(c, steps, n, PROTO_MODE_MASTER, loops, 0);
    if (r.status != PROTO_OK) {
        fprintf(stderr, "bench: upload failed: %s (step %u)\n", proto_status_str(r.status),
                r.detail);
        return -1;
    }
    fw_reset_collect(c);
    proto_status_report_t st0;
    fw_status(c, &st0);
    uint64_t produced0 = st0.events_produced;
    c->next_index = (uint32_t)produced0;
    double t0 = now_s();
    r = fw_simple(c, PROTO_MSG_START);
    if (r.status != PROTO_OK) {
        fprintf(stderr, "bench: START failed: %s\n", proto_status_str(r.status));
        return -1;
    }
    static proto_event_t *evs;
    if (!evs)
        evs = calloc(1000000, sizeof *evs);
    c->events = evs;
    c->events_cap = evs ? 1000000 : 0;
    if (fw_wait_done(c, 600000) != 1) {
        fprintf(stderr, "bench: no SEQ_DONE\n");
        return -1;
    }
    double wall = now_s() - t0;
    uint64_t want = (uint64_t)loops * n;
    /* Simulated time as the device measured it: first to last trigger, plus one period. */
    double sim_s = (double)want * period_us * 1e-6;
    if (c->events && c->events_n >= 2 && c->events_n <= c->events_cap)
        sim_s =
            (double)(c->events[c->events_n - 1].timestamp - c->events[0].timestamp) / (double)hz +
            period_us * 1e-6;
    printf("  period %u us: %llu steps in %.3f s simulated, %.3f s wall: %.0f steps per "
           "simulated second, %.2f us wall per simulated step (%.1fx real time)\n",
           period_us, (unsigned long long)want, sim_s, wall, (double)want / sim_s,
           wall * 1e6 / (double)want, sim_s / wall);
    printf("  events: %llu received, %llu lost (EVENT_LOSS), %llu index gaps, %u strobe missing, "
           "%u batches\n",
           (unsigned long long)c->events_n, (unsigned long long)c->lost_reported,
           (unsigned long long)c->index_gaps, c->done_msg.strobe_missing, c->batches);
    if (c->events_n != want || c->lost_reported || c->index_gaps || c->done_msg.reason != 0) {
        fprintf(stderr, "bench: events missing or lost\n");
        return -1;
    }
    return 0;
}

int main(int argc, char **argv) {
    const char *sim = NULL;
    uint32_t total = 400000;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--sim") && i + 1 < argc)
            sim = argv[++i];
        else if (!strcmp(argv[i], "--steps") && i + 1 < argc)
            total = (uint32_t)strtoul(argv[++i], NULL, 10);
        else {
            fprintf(stderr, "usage: bench_fw_throughput --sim PATH [--steps N]\n");
            return 2;
        }
    }
    if (!sim || total < 4000) {
        fprintf(stderr, "bench_fw_throughput: --sim PATH is required (and --steps >= 4000)\n");
        return 2;
    }
    char dir[] = "/tmp/fringe-bench.XXXXXX";
    if (!mkdtemp(dir)) {
        perror("bench_fw_throughput: mkdtemp");
        return 1;
    }
    char sock[128];
    snprintf(sock, sizeof sock, "%s/sim.sock", dir);
    pid_t pid = fork();
    if (pid == 0) {
        execl(sim, sim, "--socket", sock, "--virtual-time", (char *)NULL);
        perror("bench_fw_throughput: exec");
        _exit(127);
    }
    fw_client_t c;
    int rc = 1;
    if (fw_connect(&c, sock, 5000) == 0) {
        proto_info_t info;
        if (fw_hello(&c, &info).status == PROTO_OK) {
            printf("bench_fw_throughput: fringe-trigger-sim --virtual-time, tick %u Hz\n",
                   info.timer_hz);
            rc = run(&c, 50, total, info.timer_hz) || run(&c, 25, total, info.timer_hz) ? 1 : 0;
        }
        fw_close(&c);
    }
    kill(pid, SIGTERM);
    int status = 0;
    waitpid(pid, &status, 0);
    rmdir(dir);
    return rc;
}
