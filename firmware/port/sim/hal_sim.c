/*
 * The HAL on a discrete-event engine (see sim.h): a binary heap of timed events. Output line
 * changes are written to the VCD trace and the bench stream with the tick the core scheduled.
 */
#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "core/core.h"
#include "fringe/proto.h"
#include "port/sim/sim.h"

sim_options_t sim_opt;
bool sim_tx_refused;
bool sim_reset_pending;
bool sim_bootloader_pending;

typedef enum {
    EV_LINE = 1, /* output line change from the pulse hardware */
    EV_INPUT,    /* input line change from a simulated peripheral */
    EV_ALARM,
    EV_RX,      /* delayed received bytes */
    EV_TXREADY, /* the simulated link has bandwidth again */
} ev_kind_t;

typedef struct {
    uint64_t tick;
    uint64_t order; /* insertion order: ties run first-in first-out */
    uint8_t kind;
    uint8_t line;
    uint8_t level;
    uint32_t gen; /* pulses and alarms: generation at scheduling (stale ones are skipped) */
    uint32_t rx;  /* EV_RX: slot in the delayed-bytes ring */
} sim_ev_t;

#define HEAP_MAX 65536u
static sim_ev_t heap[HEAP_MAX];
static unsigned heap_n;
static uint64_t order_next;

#define RX_SLOTS 256u
#define RX_SLOT_BYTES 512u
static uint8_t rx_data[RX_SLOTS][RX_SLOT_BYTES];
static size_t rx_len[RX_SLOTS];
static uint32_t rx_next;
static uint64_t rx_count, tx_count;

static uint64_t vnow;
static struct timespec t_start;
static bool level[HAL_LINE_COUNT];
static uint32_t polarity;
static bool capture_on[HAL_LINE_COUNT];
static uint64_t pulse_end[HAL_LINE_COUNT];
static bool alarm_armed;
static uint64_t wd_deadline, wd_timeout;
static bool wd_started;
static FILE *vcd;
static int bench_fd = -1;
static uint64_t vcd_last = UINT64_MAX;
static uint8_t shown_pattern, bus_value;
static bool cam_dropped;
static uint64_t cam_rise, strobes;
static uint8_t cam_pattern;
static bool cam_mixed;
static uint64_t rng_state;
static bool tx_wait; /* an EV_TXREADY is queued */

/* ---- heap ---- */

static bool ev_before(const sim_ev_t *a, const sim_ev_t *b) {
    return a->tick < b->tick || (a->tick == b->tick && a->order < b->order);
}

static uint32_t pulse_gen, alarm_gen;
static void heap_purge(void);

static void heap_push(sim_ev_t ev) {
    if (heap_n == HEAP_MAX)
        heap_purge();
    if (heap_n == HEAP_MAX) {
        fprintf(stderr, "fringe-trigger-sim: event queue full, event dropped\n");
        return;
    }
    ev.order = order_next++;
    unsigned i = heap_n++;
    while (i > 0) {
        unsigned parent = (i - 1) / 2;
        if (!ev_before(&ev, &heap[parent]))
            break;
        heap[i] = heap[parent];
        i = parent;
    }
    heap[i] = ev;
}

static sim_ev_t heap_pop(void) {
    sim_ev_t top = heap[0];
    sim_ev_t last = heap[--heap_n];
    unsigned i = 0;
    for (;;) {
        unsigned l = 2 * i + 1, r = l + 1, m = i;
        const sim_ev_t *best = &last;
        if (l < heap_n && ev_before(&heap[l], best)) {
            m = l;
            best = &heap[l];
        }
        if (r < heap_n && ev_before(&heap[r], best))
            m = r;
        if (m == i)
            break;
        heap[i] = heap[m];
        i = m;
    }
    if (heap_n)
        heap[i] = last;
    return top;
}

/* Drops replaced alarms and cancelled pulse edges, then restores the heap order. */
static void heap_purge(void) {
    unsigned n = 0;
    for (unsigned i = 0; i < heap_n; i++) {
        const sim_ev_t *e = &heap[i];
        bool stale = (e->kind == EV_ALARM && e->gen != alarm_gen) ||
                     (e->kind == EV_LINE && e->gen != pulse_gen);
        if (!stale)
            heap[n++] = *e;
    }
    heap_n = n;
    for (unsigned i = heap_n / 2; i-- > 0;) {
        unsigned j = i;
        for (;;) {
            unsigned l = 2 * j + 1, r = l + 1, m = j;
            if (l < heap_n && ev_before(&heap[l], &heap[m]))
                m = l;
            if (r < heap_n && ev_before(&heap[r], &heap[m]))
                m = r;
            if (m == j)
                break;
            sim_ev_t t = heap[j];
            heap[j] = heap[m];
            heap[m] = t;
            j = m;
        }
    }
}

/* ---- clock ---- */

/* Real time: the wall clock in ticks. */
uint64_t sim_wall_now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    uint64_t ns = (uint64_t)(t.tv_sec - t_start.tv_sec) * 1000000000u +
                  (uint64_t)((int64_t)t.tv_nsec - (int64_t)t_start.tv_nsec);
    return ns / (1000000000u / sim_opt.tick_hz);
}

/* What the core and the hardware agree is now. In real time it follows the wall clock, but only
 * as far as the simulated hardware has run (sim_run_due): a timer can never look due before an
 * input edge that happened earlier has been delivered, however late this process is scheduled. */
static uint64_t hw_now;

uint64_t sim_now(void) {
    return sim_opt.virtual_time ? vnow : hw_now;
}

void sim_set_now(uint64_t t) {
    if (t > vnow)
        vnow = t;
}

static uint64_t us(uint64_t v) {
    return v * sim_opt.tick_hz / 1000000u;
}

/* ---- trace outputs ---- */

static const char vcd_id[HAL_LINE_COUNT] = {'a', 'b', 'c', 'd', 'e', 'f', 'g',
                                            'h', 'l', 'p', 't', 'v', 's'};

static void vcd_header(void) {
    const char *scale = "1us";
    switch (sim_opt.tick_hz) {
        case 1000000u:
            scale = "1us";
            break;
        case 10000000u:
            scale = "100ns";
            break;
        case 100000000u:
            scale = "10ns";
            break;
        case 1000000000u:
            scale = "1ns";
            break;
        default:
            break;
    }
    fprintf(vcd, "$comment fringe-trigger-sim: electrical levels, time in core ticks $end\n");
    fprintf(vcd, "$timescale %s $end\n$scope module fringe_trigger $end\n", scale);
    for (unsigned i = 0; i < HAL_LINE_COUNT; i++)
        fprintf(vcd, "$var wire 1 %c %s $end\n", vcd_id[i], hal_line_name((hal_line_t)i));
    fprintf(vcd, "$upscope $end\n$enddefinitions $end\n#0\n$dumpvars\n");
    for (unsigned i = 0; i < HAL_LINE_COUNT; i++)
        fprintf(vcd, "%d%c\n", (polarity >> i) & 1u ? 1 : 0, vcd_id[i]);
    fprintf(vcd, "$end\n");
    vcd_last = 0;
}

static void bench_write(const char *buf, size_t n) {
    if (bench_fd < 0)
        return;
    while (n) {
        ssize_t w = write(bench_fd, buf, n);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0) {
            close(bench_fd);
            bench_fd = -1; /* the bench client left; main.c accepts a new one */
            return;
        }
        buf += w;
        n -= (size_t)w;
    }
}

int sim_bench_fd_get(void);
void sim_bench_fd_set(int fd);
int sim_bench_fd_get(void) {
    return bench_fd;
}
void sim_bench_fd_set(int fd) {
    bench_fd = fd;
}

static void trace(hal_line_t line, bool lv, uint64_t tick) {
    if (vcd) {
        if (tick != vcd_last) {
            fprintf(vcd, "#%llu\n", (unsigned long long)tick);
            vcd_last = tick;
        }
        bool electrical = lv ^ (((polarity >> line) & 1u) != 0);
        fprintf(vcd, "%d%c\n", electrical ? 1 : 0, vcd_id[line]);
    }
    if (bench_fd >= 0) {
        char b[80];
        int n = snprintf(b, sizeof b, "%llu %s %d\n", (unsigned long long)tick, hal_line_name(line),
                         lv ? 1 : 0);
        bench_write(b, (size_t)n);
    }
}

static void bench_record(const char *what, uint64_t tick, unsigned a, long long b) {
    if (bench_fd < 0)
        return;
    char buf[96];
    int n;
    if (b < 0 && strcmp(what, "SHOWN") == 0)
        n = snprintf(buf, sizeof buf, "%llu %s %u\n", (unsigned long long)tick, what, a);
    else
        n = snprintf(buf, sizeof buf, "%llu %s %u %lld\n", (unsigned long long)tick, what, a, b);
    bench_write(buf, (size_t)n);
}

/* ---- peripherals ---- */

static double rng_uniform(void) {
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (double)(rng_state >> 11) / 9007199254740992.0;
}

static void input_at(hal_line_t line, bool lv, uint64_t tick) {
    sim_ev_t ev = {.tick = tick, .kind = EV_INPUT, .line = (uint8_t)line, .level = lv};
    heap_push(ev);
}

/* What the simulated camera and projector do when an output changes. */
static void peripherals_on_output(hal_line_t line, bool lv, uint64_t tick) {
    if (line == HAL_LINE_CAM_TRIG) {
        if (lv) {
            strobes++;
            cam_dropped = (sim_opt.drop_every && strobes % sim_opt.drop_every == 0) ||
                          (sim_opt.drop_prob > 0 && rng_uniform() < sim_opt.drop_prob);
            cam_rise = tick;
            cam_pattern = shown_pattern;
            cam_mixed = false;
        } else {
            bench_record("FRAME", tick, cam_pattern, cam_mixed ? -1 : (long long)(tick - cam_rise));
        }
        if (!cam_dropped)
            input_at(HAL_LINE_CAM_STROBE, lv, tick + us(sim_opt.cam_latency_us));
    } else if (line == HAL_LINE_PAT_LATCH && lv) {
        shown_pattern = bus_value;
        if (level[HAL_LINE_CAM_TRIG])
            cam_mixed = true;
        bench_record("SHOWN", tick, shown_pattern, -1);
    } else if (line == HAL_LINE_PROJ_TRIG && lv && sim_opt.vsync_latency_us) {
        uint64_t t = tick + us(sim_opt.vsync_latency_us);
        input_at(HAL_LINE_PROJ_VSYNC, true, t);
        input_at(HAL_LINE_PROJ_VSYNC, false, t + us(sim_opt.vsync_width_us));
    }
}

static void set_output(hal_line_t line, bool lv, uint64_t tick) {
    if (level[line] == lv)
        return;
    level[line] = lv;
    trace(line, lv, tick);
    peripherals_on_output(line, lv, tick);
}

static uint64_t vsync_next;

static void vsync_schedule(uint64_t from) {
    if (!sim_opt.vsync_period_us)
        return;
    vsync_next = from + us(sim_opt.vsync_period_us);
    input_at(HAL_LINE_PROJ_VSYNC, true, vsync_next);
    input_at(HAL_LINE_PROJ_VSYNC, false, vsync_next + us(sim_opt.vsync_width_us));
}

/* ---- engine ---- */

void sim_engine_init(FILE *vcd_file, int bench) {
    clock_gettime(CLOCK_MONOTONIC, &t_start);
    vcd = vcd_file;
    bench_fd = bench;
    rng_state = sim_opt.seed ? sim_opt.seed : 0x9E3779B97F4A7C15ull;
    if (vcd)
        vcd_header();
    vsync_schedule(0);
}

void sim_engine_close(void) {
    if (vcd) {
        fprintf(vcd, "#%llu\n", (unsigned long long)(sim_now() > vcd_last ? sim_now() : vcd_last));
        fclose(vcd);
        vcd = NULL;
    }
}

bool sim_next_event(uint64_t *tick) {
    if (!heap_n)
        return false;
    *tick = heap[0].tick;
    return true;
}

unsigned sim_run_due(void) {
    unsigned ran = 0;
    if (!sim_opt.virtual_time) {
        uint64_t wall = sim_wall_now();
        if (wall > hw_now)
            hw_now = wall;
    }
    while (heap_n && heap[0].tick <= sim_now()) {
        sim_ev_t ev = heap_pop();
        ran++;
        switch (ev.kind) {
            case EV_LINE:
                if (ev.gen == pulse_gen)
                    set_output((hal_line_t)ev.line, ev.level != 0, ev.tick);
                break;
            case EV_INPUT: {
                hal_line_t line = (hal_line_t)ev.line;
                if (line == HAL_LINE_PROJ_VSYNC && ev.level && ev.tick == vsync_next &&
                    sim_opt.vsync_period_us)
                    vsync_schedule(ev.tick);
                if (level[line] != (ev.level != 0)) {
                    level[line] = ev.level != 0;
                    trace(line, level[line], ev.tick);
                    if (capture_on[line])
                        core_isr_edge(line, level[line], ev.tick);
                }
                break;
            }
            case EV_ALARM:
                if (alarm_armed && ev.gen == alarm_gen) {
                    alarm_armed = false;
                    core_isr_alarm(ev.tick);
                }
                break;
            case EV_RX:
                core_isr_rx(rx_data[ev.rx], rx_len[ev.rx]);
                break;
            case EV_TXREADY:
                tx_wait = false;
                core_isr_tx_ready();
                break;
            default:
                break;
        }
    }
    return ran;
}

void sim_link_rx(const uint8_t *data, size_t len) {
    while (len) {
        size_t n = len < RX_SLOT_BYTES ? len : RX_SLOT_BYTES;
        uint32_t slot = rx_next++ % RX_SLOTS;
        memcpy(rx_data[slot], data, n);
        for (size_t i = 0; i < n; i++) {
            rx_count++;
            if (sim_opt.corrupt_rx_every && rx_count % sim_opt.corrupt_rx_every == 0)
                rx_data[slot][i] ^= 0x01u;
        }
        if (sim_opt.link_delay_us == 0) {
            core_isr_rx(rx_data[slot], n);
        } else {
            rx_len[slot] = n;
            sim_ev_t ev = {
                .tick = sim_now() + us(sim_opt.link_delay_us), .kind = EV_RX, .rx = slot};
            heap_push(ev);
        }
        data += n;
        len -= n;
    }
}

void sim_hw_reset(void) {
    pulse_gen++;
    alarm_armed = false;
    uint64_t now = sim_now();
    for (unsigned i = 0; i < HAL_OUTPUT_COUNT; i++) {
        set_output((hal_line_t)i, false, now);
        pulse_end[i] = 0;
    }
    for (unsigned i = 0; i < HAL_LINE_COUNT; i++)
        capture_on[i] = false;
    wd_started = false;
}

uint64_t sim_watchdog_deadline(void) {
    return wd_deadline;
}
bool sim_watchdog_started(void) {
    return wd_started;
}

/* ---- the HAL ---- */

uint32_t hal_clock_hz(void) {
    return sim_opt.tick_hz;
}
uint64_t hal_clock_now(void) {
    return sim_now();
}
uint32_t hal_timer_min_lead(void) {
    return sim_opt.lead_ticks;
}

void hal_alarm_set(uint64_t at) {
    alarm_gen++;
    alarm_armed = true;
    sim_ev_t ev = {.tick = at, .kind = EV_ALARM, .gen = alarm_gen};
    heap_push(ev);
}

void hal_alarm_cancel(void) {
    alarm_gen++;
    alarm_armed = false;
}

hal_status_t hal_pulse_schedule(hal_line_t line, uint64_t start, uint32_t width) {
    if (line != HAL_LINE_PAT_LATCH && line != HAL_LINE_PROJ_TRIG && line != HAL_LINE_CAM_TRIG)
        return HAL_ERR_ARG;
    if (width == 0)
        return HAL_ERR_ARG;
    uint64_t now = sim_now();
    if (pulse_end[line] > now)
        return HAL_ERR_BUSY;
    if (start < now + sim_opt.lead_ticks)
        return HAL_ERR_LATE;
    pulse_end[line] = start + width;
    sim_ev_t on = {
        .tick = start, .kind = EV_LINE, .line = (uint8_t)line, .level = 1, .gen = pulse_gen};
    sim_ev_t off = on;
    off.tick = start + width;
    off.level = 0;
    heap_push(on);
    heap_push(off);
    return HAL_OK;
}

hal_status_t hal_capture_enable(hal_line_t line, bool enable) {
    if (line != HAL_LINE_PROJ_VSYNC && line != HAL_LINE_CAM_STROBE)
        return HAL_ERR_ARG;
    capture_on[line] = enable;
    return HAL_OK;
}

void hal_gpio_set_polarity(uint32_t active_low_mask) {
    polarity = active_low_mask;
    if (vcd) {
        /* Electrical levels change with the polarity while logical ones stay. */
        uint64_t now = sim_now();
        for (unsigned i = 0; i < HAL_LINE_COUNT; i++)
            trace((hal_line_t)i, level[i],
                  now > vcd_last || vcd_last == UINT64_MAX ? now : vcd_last);
    }
}

void hal_gpio_write_pattern(uint8_t index) {
    uint64_t now = sim_now();
    bus_value = index;
    for (unsigned i = 0; i < 8; i++)
        set_output((hal_line_t)(HAL_LINE_PAT0 + i), ((index >> i) & 1u) != 0, now);
}

void hal_gpio_write(hal_line_t line, bool asserted) {
    if (!hal_line_is_output(line))
        return;
    if (line <= HAL_LINE_PAT7) {
        if (asserted)
            bus_value = (uint8_t)(bus_value | (1u << line));
        else
            bus_value = (uint8_t)(bus_value & ~(1u << line));
    }
    set_output(line, asserted, sim_now());
}

bool hal_gpio_read(hal_line_t line) {
    return (unsigned)line < HAL_LINE_COUNT && level[line];
}

void hal_gpio_all_idle(void) {
    pulse_gen++; /* every queued pulse edge is void */
    uint64_t now = sim_now();
    bus_value = 0;
    for (unsigned i = 0; i < HAL_OUTPUT_COUNT; i++) {
        set_output((hal_line_t)i, false, now);
        pulse_end[i] = 0;
    }
    capture_on[HAL_LINE_PROJ_VSYNC] = false;
    capture_on[HAL_LINE_CAM_STROBE] = false;
}

/* Token bucket of the simulated link bandwidth (--link-bytes-per-s). */
#define LINK_BUCKET_BYTES 2048u
static uint64_t bucket_tick;
static uint64_t bucket;
static bool bucket_init;

static size_t link_budget(size_t len) {
    if (!sim_opt.link_bytes_per_s)
        return len;
    uint64_t now = sim_now();
    if (!bucket_init) {
        bucket_init = true;
        bucket_tick = now;
        bucket = LINK_BUCKET_BYTES;
    }
    uint64_t add = (now - bucket_tick) * sim_opt.link_bytes_per_s / sim_opt.tick_hz;
    if (add) {
        bucket_tick += add * sim_opt.tick_hz / sim_opt.link_bytes_per_s;
        bucket = bucket + add > LINK_BUCKET_BYTES ? LINK_BUCKET_BYTES : bucket + add;
    }
    size_t n = len < bucket ? len : (size_t)bucket;
    bucket -= n;
    if (n < len && !tx_wait) {
        /* Wake the core when 256 bytes (or what it wants) fit again. */
        uint64_t want = len - n < 256u ? len - n : 256u;
        sim_ev_t ev = {.tick = now + (want * sim_opt.tick_hz + sim_opt.link_bytes_per_s - 1) /
                                         sim_opt.link_bytes_per_s,
                       .kind = EV_TXREADY};
        heap_push(ev);
        tx_wait = true;
    }
    return n;
}

static size_t transport_out(const uint8_t *data, size_t len) {
    size_t n = link_budget(len);
    if (n == 0)
        return 0;
    size_t done = sim_transport_out(data, n);
    if (done < n && sim_opt.link_bytes_per_s)
        bucket += n - done; /* not sent: not spent */
    return done;
}

size_t hal_transport_write(const uint8_t *data, size_t len) {
    static uint8_t copy[4096];
    if (!sim_opt.corrupt_tx_every)
        return transport_out(data, len);
    size_t n = len < sizeof copy ? len : sizeof copy;
    memcpy(copy, data, n);
    for (size_t i = 0; i < n; i++)
        if (++tx_count % sim_opt.corrupt_tx_every == 0)
            copy[i] ^= 0x01u;
    size_t done = transport_out(copy, n);
    tx_count -= (n - done); /* bytes not taken are offered again */
    return done;
}

hal_irq_state_t hal_critical_enter(void) {
    return 0;
}
void hal_critical_exit(hal_irq_state_t state) {
    (void)state;
}

void hal_watchdog_start(uint32_t timeout_ms) {
    wd_timeout = us((uint64_t)timeout_ms * 1000u);
    wd_started = true;
    wd_deadline = sim_now() + wd_timeout;
}

void hal_watchdog_kick(void) {
    if (wd_started)
        wd_deadline = sim_now() + wd_timeout;
}

void hal_system_info(hal_board_info_t *info) {
    memset(info, 0, sizeof *info);
    strncpy(info->board, "sim", sizeof info->board - 1);
    info->capabilities =
        PROTO_CAP_SIM | PROTO_CAP_BOOTLOADER | (sim_opt.virtual_time ? PROTO_CAP_VIRTUAL_TIME : 0u);
    for (unsigned i = 0; i < sizeof info->uid; i++)
        info->uid[i] = (uint8_t)(0xA0u + i);
    info->build_id = 0x51u;
}

hal_reset_cause_t hal_system_reset_cause(void) {
    return sim_opt.watchdog_reset ? HAL_RESET_WATCHDOG : HAL_RESET_POWER_ON;
}

void hal_system_reset(void) {
    sim_reset_pending = true;
}
void hal_system_enter_bootloader(void) {
    sim_bootloader_pending = true;
}

/* Settings live in memory, or in the file given with --settings. */
const char *sim_settings_path;
static uint8_t nv_mem[HAL_NV_MAX_BYTES];
static size_t nv_len;
static bool nv_valid;

hal_status_t hal_nv_read(uint8_t *buf, size_t cap, size_t *len) {
    if (sim_settings_path) {
        FILE *f = fopen(sim_settings_path, "rb");
        if (!f)
            return HAL_ERR_EMPTY;
        size_t n = fread(nv_mem, 1, sizeof nv_mem, f);
        int extra = fgetc(f);
        fclose(f);
        if (extra != EOF)
            return HAL_ERR_IO;
        nv_len = n;
        nv_valid = true;
    }
    if (!nv_valid)
        return HAL_ERR_EMPTY;
    if (nv_len > cap)
        return HAL_ERR_IO;
    memcpy(buf, nv_mem, nv_len);
    *len = nv_len;
    return HAL_OK;
}

hal_status_t hal_nv_write(const uint8_t *buf, size_t len) {
    if (len > HAL_NV_MAX_BYTES)
        return HAL_ERR_ARG;
    memcpy(nv_mem, buf, len);
    nv_len = len;
    nv_valid = true;
    if (sim_settings_path) {
        FILE *f = fopen(sim_settings_path, "wb");
        if (!f)
            return HAL_ERR_IO;
        bool ok = fwrite(buf, 1, len, f) == len;
        ok = (fclose(f) == 0) && ok;
        return ok ? HAL_OK : HAL_ERR_IO;
    }
    return HAL_OK;
}
