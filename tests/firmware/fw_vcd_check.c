/*
 * fw_vcd_check: verifies the timing properties of a fringe-trigger-sim VCD trace against the
 * sequence the conformance client ran (fw_scenarios.h), to the tick:
 *   master: CAM_TRIG width = exposure; CAM_TRIG rises no earlier than settle after PAT_LATCH
 *           (and PROJ_TRIG with it); exposures never overlap (dead time kept); the step period
 *           (PAT_LATCH to PAT_LATCH) is exact; the pattern bus holds the step's index at latch.
 *   slave:  CAM_TRIG rises exactly `delay` after the PROJ_VSYNC rise; width = exposure; no
 *           overlap; the index latched before the exposure is the step's.
 *
 *   fw_vcd_check --vcd FILE --mode master|slave [--active-low NAME,NAME] [--ticks-per-us N]
 *
 * Levels in the file are electrical; --active-low names the lines configured active-low.
 * Lines start electrically low before the configuration is applied, so a pulse that begins at
 * time 0 on an active-low line is not a pulse.
 */
#define _GNU_SOURCE
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fw_scenarios.h"

#define MAX_SIG 32
#define MAX_EDGES 200000

typedef struct {
    char id[8];
    char name[32];
    bool active_low;
    uint64_t *t;
    uint8_t *v; /* logical level after the change */
    size_t n;
} sig_t_;

static sig_t_ sig[MAX_SIG];
static int nsig;
static unsigned failures;

#define FAILF(...)                                                                                 \
    do {                                                                                           \
        if (failures < 20) {                                                                       \
            fprintf(stderr, "FAIL ");                                                              \
            fprintf(stderr, __VA_ARGS__);                                                          \
            fputc('\n', stderr);                                                                   \
        }                                                                                          \
        failures++;                                                                                \
    } while (0)

static sig_t_ *by_name(const char *name) {
    for (int i = 0; i < nsig; i++)
        if (!strcmp(sig[i].name, name))
            return &sig[i];
    fprintf(stderr, "fw_vcd_check: the trace has no line %s\n", name);
    exit(1);
}

static int load(const char *path) {
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "fw_vcd_check: cannot read %s\n", path);
        return -1;
    }
    char line[256];
    bool body = false;
    uint64_t t = 0;
    unsigned lineno = 0;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        if (!body) {
            char id[8], name[32];
            if (sscanf(line, "$var wire 1 %7s %31s $end", id, name) == 2 && nsig < MAX_SIG) {
                strcpy(sig[nsig].id, id);
                strcpy(sig[nsig].name, name);
                sig[nsig].t = calloc(MAX_EDGES, sizeof(uint64_t));
                sig[nsig].v = calloc(MAX_EDGES, 1);
                nsig++;
            }
            if (strstr(line, "$enddefinitions"))
                body = true;
            continue;
        }
        if (line[0] == '#') {
            uint64_t nt = strtoull(line + 1, NULL, 10);
            if (nt < t) {
                fprintf(stderr, "fw_vcd_check: %s:%u: time goes back\n", path, lineno);
                fclose(f);
                return -1;
            }
            t = nt;
        } else if (line[0] == '0' || line[0] == '1') {
            char id[8];
            if (sscanf(line + 1, "%7s", id) != 1)
                continue;
            for (int i = 0; i < nsig; i++) {
                if (strcmp(sig[i].id, id))
                    continue;
                if (sig[i].n >= MAX_EDGES) {
                    fprintf(stderr, "fw_vcd_check: too many changes on %s\n", sig[i].name);
                    fclose(f);
                    return -1;
                }
                sig[i].t[sig[i].n] = t;
                sig[i].v[sig[i].n] = (uint8_t)(line[0] == '1');
                sig[i].n++;
            }
        }
    }
    fclose(f);
    return body ? 0 : -1;
}

/* Logical rising and falling edges of a line (repeated equal levels collapse). */
typedef struct {
    uint64_t rise, fall;
} pulse_t;

static size_t pulses(sig_t_ *s, pulse_t *out, size_t cap) {
    size_t n = 0;
    bool in_pulse = false;
    uint64_t rise = 0;
    for (size_t i = 0; i < s->n; i++) {
        int lv = s->v[i] ^ (s->active_low ? 1 : 0);
        if (lv && !in_pulse) {
            in_pulse = true;
            rise = s->t[i];
        } else if (!lv && in_pulse) {
            in_pulse = false;
            if (!(s->active_low && rise == 0) && n < cap)
                out[n++] = (pulse_t){rise, s->t[i]};
        }
    }
    return n;
}

/* Logical level of `s` just after time t (changes at t included). */
static int level_at(sig_t_ *s, uint64_t t) {
    int lv = s->active_low ? 1 : 0;
    for (size_t i = 0; i < s->n && s->t[i] <= t; i++)
        lv = s->v[i] ^ (s->active_low ? 1 : 0);
    return lv;
}

static unsigned bus_at(uint64_t t) {
    unsigned v = 0;
    for (unsigned b = 0; b < 8; b++) {
        char name[8];
        snprintf(name, sizeof name, "PAT%u", b);
        if (level_at(by_name(name), t))
            v |= 1u << b;
    }
    return v;
}

static pulse_t cam[MAX_EDGES], lat[MAX_EDGES], prj[MAX_EDGES], vs[MAX_EDGES];

static void check_master(uint64_t tpu) {
    const unsigned steps = TS_MASTER_STEPS, total = TS_MASTER_STEPS * TS_MASTER_LOOPS;
    size_t nc = pulses(by_name("CAM_TRIG"), cam, MAX_EDGES);
    size_t nl = pulses(by_name("PAT_LATCH"), lat, MAX_EDGES);
    size_t np = pulses(by_name("PROJ_TRIG"), prj, MAX_EDGES);
    if (nc != total || nl != total || np != total) {
        FAILF("pulse counts: CAM_TRIG %zu, PAT_LATCH %zu, PROJ_TRIG %zu, want %u each", nc, nl, np,
              total);
        return;
    }
    uint64_t max_settle = 0;
    for (unsigned k = 0; k < total; k++) {
        ts_step_t s = ts_master_step(k % steps);
        uint64_t width = cam[k].fall - cam[k].rise;
        if (width != s.exposure_us * tpu)
            FAILF("exposure %u (step %u): CAM_TRIG width %llu ticks, want %llu", k, k % steps,
                  (unsigned long long)width, (unsigned long long)(s.exposure_us * tpu));
        if (cam[k].rise < lat[k].rise + TS_SETTLE_US * tpu)
            FAILF("exposure %u: CAM_TRIG rises %lld ticks after PAT_LATCH, settle is %u", k,
                  (long long)(cam[k].rise - lat[k].rise), TS_SETTLE_US * (unsigned)tpu);
        if (cam[k].rise - lat[k].rise > max_settle)
            max_settle = cam[k].rise - lat[k].rise;
        if (prj[k].rise != lat[k].rise + TS_SETTLE_US * tpu)
            FAILF("step %u: PROJ_TRIG at +%lld after PAT_LATCH, want +%u", k,
                  (long long)(prj[k].rise - lat[k].rise), TS_SETTLE_US * (unsigned)tpu);
        if (lat[k].fall - lat[k].rise != TS_TRIG_US * tpu)
            FAILF("step %u: PAT_LATCH width %llu", k,
                  (unsigned long long)(lat[k].fall - lat[k].rise));
        if (bus_at(lat[k].rise) != s.pattern)
            FAILF("step %u: PAT bus %u at PAT_LATCH, want %u", k, bus_at(lat[k].rise), s.pattern);
        if (k + 1 < total) {
            if (cam[k + 1].rise < cam[k].fall + TS_DEAD_US * tpu)
                FAILF("exposures %u and %u overlap or break the dead time (%llu -> %llu)", k, k + 1,
                      (unsigned long long)cam[k].fall, (unsigned long long)cam[k + 1].rise);
            if (lat[k + 1].rise - lat[k].rise != s.period_us * tpu)
                FAILF("step %u: period %llu ticks, want %llu", k,
                      (unsigned long long)(lat[k + 1].rise - lat[k].rise),
                      (unsigned long long)(s.period_us * tpu));
        }
    }
    printf("fw_vcd_check master: %u exposures, widths, settle (max %llu ticks), periods, "
           "dead time and pattern bus checked: %u failure(s)\n",
           total, (unsigned long long)max_settle, failures);
}

static void check_slave(uint64_t tpu) {
    const unsigned steps = TS_SLAVE_STEPS, total = TS_SLAVE_STEPS * TS_SLAVE_LOOPS;
    size_t nc = pulses(by_name("CAM_TRIG"), cam, MAX_EDGES);
    size_t nv = pulses(by_name("PROJ_VSYNC"), vs, MAX_EDGES);
    sig_t_ *latch = by_name("PAT_LATCH");
    if (nc != total) {
        FAILF("CAM_TRIG pulses %zu, want %u", nc, total);
        return;
    }
    size_t v = 0;
    for (unsigned k = 0; k < total; k++) {
        ts_step_t s = ts_slave_step(k % steps);
        while (v + 1 < nv && vs[v + 1].rise <= cam[k].rise)
            v++;
        if (nv == 0 || vs[v].rise > cam[k].rise) {
            FAILF("exposure %u: no PROJ_VSYNC before it", k);
            continue;
        }
        if (cam[k].rise - vs[v].rise != TS_SLAVE_DELAY_US * tpu)
            FAILF("exposure %u: CAM_TRIG %llu ticks after PROJ_VSYNC, want %llu", k,
                  (unsigned long long)(cam[k].rise - vs[v].rise),
                  (unsigned long long)(TS_SLAVE_DELAY_US * tpu));
        if (cam[k].fall - cam[k].rise != s.exposure_us * tpu)
            FAILF("exposure %u: width %llu, want %llu", k,
                  (unsigned long long)(cam[k].fall - cam[k].rise),
                  (unsigned long long)(s.exposure_us * tpu));
        if (k + 1 < total && cam[k + 1].rise < cam[k].fall + TS_DEAD_US * tpu)
            FAILF("exposures %u and %u overlap", k, k + 1);
        /* the index latched last before this exposure is the step's */
        uint64_t last_latch = 0;
        bool any = false;
        for (size_t i = 0; i < latch->n; i++) {
            int lv = latch->v[i] ^ (latch->active_low ? 1 : 0);
            if (latch->t[i] > cam[k].rise)
                break;
            if (lv) {
                last_latch = latch->t[i];
                any = true;
            }
        }
        if (!any || bus_at(last_latch) != s.pattern)
            FAILF("exposure %u: latched index %u, want %u", k, any ? bus_at(last_latch) : 999u,
                  s.pattern);
    }
    printf("fw_vcd_check slave: %u exposures, PROJ_VSYNC delay, widths, overlap and latched "
           "index checked: %u failure(s)\n",
           total, failures);
}

int main(int argc, char **argv) {
    const char *path = NULL, *mode = NULL, *low = NULL;
    uint64_t tpu = 1;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--vcd") && i + 1 < argc)
            path = argv[++i];
        else if (!strcmp(argv[i], "--mode") && i + 1 < argc)
            mode = argv[++i];
        else if (!strcmp(argv[i], "--active-low") && i + 1 < argc)
            low = argv[++i];
        else if (!strcmp(argv[i], "--ticks-per-us") && i + 1 < argc)
            tpu = strtoull(argv[++i], NULL, 10);
        else {
            fprintf(stderr, "usage: fw_vcd_check --vcd FILE --mode master|slave "
                            "[--active-low NAME,NAME] [--ticks-per-us N]\n");
            return 2;
        }
    }
    if (!path || !mode || tpu == 0) {
        fprintf(stderr, "fw_vcd_check: --vcd and --mode are required\n");
        return 2;
    }
    if (load(path) != 0) {
        fprintf(stderr, "fw_vcd_check: %s is not a complete VCD trace\n", path);
        return 1;
    }
    if (low) {
        char *copy = strdup(low);
        for (char *tok = strtok(copy, ","); tok; tok = strtok(NULL, ","))
            by_name(tok)->active_low = true;
        free(copy);
    }
    if (!strcmp(mode, "master"))
        check_master(tpu);
    else if (!strcmp(mode, "slave"))
        check_slave(tpu);
    else {
        fprintf(stderr, "fw_vcd_check: --mode: '%s' is not master or slave\n", mode);
        return 2;
    }
    return failures ? 1 : 0;
}
