/*
 * Host implementation of the HAL (hal/agv_hal.h): the simulated board.
 * See sim_board.h for the model of time and the CAN options.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "agv/app.h"
#include "agv_hal.h"
#include "board/sim_board.h"
#include "board/socketcan.h"
#include "common/rng.h"

#define RX_QUEUE_LEN SIM_BOARD_RX_QUEUE /* power of two */
#define NV_SLOT_BYTES 16384u         /* like one 16 KiB flash sector */
#define CATCH_UP_LIMIT_S 1.0         /* real time: a backlog longer than this is dropped (debugger stop) */
#define SOCKET_RX_PER_TICK 64u       /* bounded drain of the socket per tick */
/* A flooding node's frame: 8 data bytes, 111 bits before stuffing, at most
 * 135 after (docs/can-protocol.md, "Bus load"); a middle value. */
#define FLOOD_BITS_PER_FRAME 125.0

typedef struct {
    sim_board_config_t cfg;
    sim_plant_t plant;
    uint32_t period_us;
    bool started;
    volatile int stop_requested;     /* set from signal handlers */

    /* CAN */
    int fd;                          /* SocketCAN socket, -1: in-process bus */
    bool can_started;
    agv_can_filter_t filters[8];
    size_t filter_count;
    agv_can_frame_t rxq[RX_QUEUE_LEN];
    uint32_t rx_head, rx_tail;
    agv_can_status_t can_status;
    bool bus_off_fault_active;
    uint32_t bitrate_bps;
    double flood_credit;             /* fractional flood frames carried to the next tick */

    /* storage */
    uint8_t nv[AGV_HAL_NV_SLOTS][NV_SLOT_BYTES];
    int nv_writes;

    /* time */
    struct timespec wall_start;
    struct timespec next_deadline;
    bool booted_once;
    int64_t boot_ns;                 /* plant time of the last boot (hal_time_us counts from it) */
    double late_s;                   /* how late the application started the current tick */
    double jitter_s;                 /* offset of the current tick from its nominal instant */
    sim_rng_t rng;                   /* tick jitter draws */

    /* supervision and resets */
    double last_kick_s;
    double hang_over_s;              /* a hang ended by a reset is over */
    uint32_t boot_status;            /* hal_boot_status() of this boot */
    bool reset_pending;
    uint32_t reset_cause;            /* AGV_HAL_BOOT_* of the pending reset */

    sim_tick_hook_t hook;
    void *hook_ctx;
    sim_frame_observer_t observer;
    void *observer_ctx;
    agv_led_pattern_t led;
    sim_board_stats_t stats;
} sim_board_t;

static sim_board_t board = {.fd = -1};

/* ---- helpers -------------------------------------------------------------- */

static double now_s(void) { return sim_plant_time_s(&board.plant); }

static double timespec_s(const struct timespec *t) { return (double)t->tv_sec + (double)t->tv_nsec * 1e-9; }

static void timespec_add_ns(struct timespec *t, long ns)
{
    t->tv_nsec += ns;
    while (t->tv_nsec >= 1000000000L) {
        t->tv_nsec -= 1000000000L;
        t->tv_sec++;
    }
}

static bool filters_pass(uint16_t id)
{
    for (size_t k = 0; k < board.filter_count; k++) {
        if ((id & board.filters[k].mask) == (board.filters[k].match & board.filters[k].mask)) {
            return true;
        }
    }
    return false;
}

static void nv_flush(void)
{
    if (board.cfg.nv_path == NULL) {
        return;
    }
    FILE *f = fopen(board.cfg.nv_path, "wb");
    if (f == NULL || fwrite(board.nv, sizeof board.nv, 1, f) != 1) {
        fprintf(stderr, "agv_sim: cannot write storage file %s\n", board.cfg.nv_path);
    }
    if (f != NULL) {
        fclose(f);
    }
}

/* ---- simulator controls ---------------------------------------------------------- */

int sim_board_configure(const sim_board_config_t *cfg)
{
    board.cfg = *cfg;
    board.fd = -1;
    if (sim_plant_init(&board.plant, &cfg->plant) != 0) {
        fprintf(stderr, "agv_sim: invalid plant parameters\n");
        return -EINVAL;
    }
    sim_plant_set_support(&board.plant, cfg->support);
    sim_rng_seed(&board.rng, cfg->plant.seed ^ 0x7117E5ull);
    memset(board.nv, 0xFF, sizeof board.nv); /* erased flash reads all ones */
    bool loaded = false;
    if (cfg->nv_path != NULL) {
        FILE *f = fopen(cfg->nv_path, "rb");
        if (f != NULL) {
            loaded = fread(board.nv, sizeof board.nv, 1, f) == 1;
            fclose(f);
        }
    }
    if (!loaded && cfg->nv_initial != NULL && cfg->nv_initial_len <= NV_SLOT_BYTES) {
        memcpy(board.nv[0], cfg->nv_initial, cfg->nv_initial_len);
    }
    if (cfg->can_iface != NULL) {
        const int rc = socketcan_open(cfg->can_iface, &board.fd);
        if (rc != 0) {
            fprintf(stderr, "agv_sim: cannot open CAN interface %s: %s\n", cfg->can_iface,
                    strerror(-rc));
            return rc;
        }
    }
    return 0;
}

void sim_board_set_tick_hook(sim_tick_hook_t hook, void *ctx)
{
    board.hook = hook;
    board.hook_ctx = ctx;
}

void sim_board_set_frame_observer(sim_frame_observer_t observer, void *ctx)
{
    board.observer = observer;
    board.observer_ctx = ctx;
}

int sim_board_inject_rx(const agv_can_frame_t *frame)
{
    /* A controller that is bus-off takes no part in the bus: deaf until it
     * has recovered, whatever put it there (error frame or injected fault). */
    if (!board.can_started || board.can_status.state == AGV_CAN_BUS_OFF ||
        !filters_pass(frame->id)) {
        return 0; /* the controller would not have seen it */
    }
    agv_can_frame_t f = *frame;
    if (board.cfg.faults != NULL && !sim_faults_can_rx(board.cfg.faults, now_s(), &f)) {
        return 0; /* lost on the way */
    }
    if (board.rx_head - board.rx_tail >= RX_QUEUE_LEN) {
        board.can_status.rx_overflow++;
        return -EAGAIN;
    }
    board.rxq[board.rx_head++ % RX_QUEUE_LEN] = f;
    return 0;
}

/* A node flooding the bus with id `flood` wins every arbitration against a
 * higher id: such a frame never gets on the bus while the flood lasts. */
static bool loses_to_flood(uint16_t id)
{
    const int flood = board.cfg.faults != NULL ? sim_faults_can_flood(board.cfg.faults, now_s()) : -1;
    if (flood >= 0 && id >= (uint16_t)flood) {
        board.stats.flood_blocked++;
        return true;
    }
    return false;
}

int sim_board_host_send(const agv_can_frame_t *frame)
{
    if (loses_to_flood(frame->id)) {
        return 0; /* lost: a real host would send it late, stale */
    }
    if (board.fd >= 0) {
        (void)socketcan_send(board.fd, frame); /* let other bus users see it */
    }
    return sim_board_inject_rx(frame);
}

void sim_board_request_stop(void) { board.stop_requested = 1; }

sim_plant_t *sim_board_plant(void) { return &board.plant; }

double sim_board_time_s(void) { return now_s(); }

void sim_board_stats(sim_board_stats_t *stats)
{
    *stats = board.stats;
    stats->nv_writes = (uint64_t)board.nv_writes;
    if (board.cfg.faults != NULL) {
        stats->rx_dropped_fault = board.cfg.faults->rx_dropped;
        stats->rx_corrupted_fault = board.cfg.faults->rx_corrupted;
    }
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    stats->wall_s = timespec_s(&t) - timespec_s(&board.wall_start);
}

void sim_board_shutdown(void)
{
    if (board.fd >= 0) {
        socketcan_close(board.fd);
        board.fd = -1;
    }
}

/* ---- HAL: boot and time --------------------------------------------------------- */

/* Every boot, also after a reset: the MCU's peripherals and RAM start
 * afresh (the CAN controller off the bus, no filters, nothing received),
 * the watchdog runs; the plant, the storage and the bus go on. */
int hal_init(void)
{
    if (!board.booted_once) {
        clock_gettime(CLOCK_MONOTONIC, &board.wall_start);
        board.booted_once = true;
    }
    board.period_us = 1000u;
    memset(&board.can_status, 0, sizeof board.can_status);
    board.can_status.state = AGV_CAN_ERROR_ACTIVE;
    board.can_started = false;
    board.filter_count = 0u;
    board.rx_tail = board.rx_head;
    board.bus_off_fault_active = false;
    board.flood_credit = 0.0;
    board.boot_ns = board.plant.time_ns;
    board.late_s = 0.0;
    board.jitter_s = 0.0;
    board.last_kick_s = now_s(); /* watchdog_start() kicks */
    board.led = AGV_LED_OFF;
    return 0;
}

uint32_t hal_boot_status(void) { return board.boot_status; }

/* Since boot, like SysTick's count on the board. */
uint32_t hal_time_us(void) { return (uint32_t)((board.plant.time_ns - board.boot_ns) / 1000); }

int hal_tick_configure(uint32_t period_us)
{
    if (period_us < 250u || period_us > 10000u) {
        return -EINVAL;
    }
    board.period_us = period_us;
    return 0;
}

/* Real time: sleeps to the absolute deadline of this tick; a backlog
 * (host too slow) is worked off back to back, and dropped past a limit. */
static void pace_real_time(void)
{
    if (!board.started) {
        clock_gettime(CLOCK_MONOTONIC, &board.next_deadline);
    }
    timespec_add_ns(&board.next_deadline, (long)board.period_us * 1000L);
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    const double late = timespec_s(&now) - timespec_s(&board.next_deadline);
    if (late > 0.0) {
        board.stats.overruns++;
        if (late > board.stats.max_lateness_s) {
            board.stats.max_lateness_s = late;
        }
        if (late > CATCH_UP_LIMIT_S) {
            board.next_deadline = now;
        }
        return;
    }
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &board.next_deadline, NULL) == EINTR) {
        if (board.stop_requested) {
            return;
        }
    }
}

/* A real CAN interface reports its controller's state in error frames; the
 * simulated controller takes what they say (docs/simulation.md, "CAN error
 * frames"). A bus-off counts once per entry; the restart of the kernel's
 * controller (restart-ms) clears the error counters as a recovery does.
 * Frames lost by the controller count where the board's own losses do. */
static void apply_bus_event(const socketcan_event_t *ev)
{
    agv_can_status_t *st = &board.can_status;
    const bool counters = (ev->flags & SOCKETCAN_EV_COUNTERS) != 0u;
    if (counters) {
        st->tec = ev->tx_errors;
        st->rec = ev->rx_errors;
    }
    if (ev->flags & SOCKETCAN_EV_BUS_OFF) {
        if (st->state != AGV_CAN_BUS_OFF) {
            st->bus_off_count++;
        }
        st->state = AGV_CAN_BUS_OFF;
        if (!counters) {
            st->tec = 255; /* beyond 255 by definition: saturated */
        }
    } else if (ev->flags & SOCKETCAN_EV_RESTARTED) {
        st->state = AGV_CAN_ERROR_ACTIVE;
        if (!counters) {
            st->tec = 0;
            st->rec = 0;
        }
    } else if (ev->flags & SOCKETCAN_EV_ERROR_PASSIVE) {
        st->state = AGV_CAN_ERROR_PASSIVE;
    } else if (ev->flags & SOCKETCAN_EV_ERROR_WARNING) {
        st->state = AGV_CAN_ERROR_WARNING;
    } else if (ev->flags & SOCKETCAN_EV_ERROR_ACTIVE) {
        st->state = AGV_CAN_ERROR_ACTIVE;
    }
    if (ev->flags & SOCKETCAN_EV_RX_OVERFLOW) {
        st->rx_overflow++;
    }
    if (ev->flags & (SOCKETCAN_EV_TX_OVERFLOW | SOCKETCAN_EV_TX_TIMEOUT)) {
        st->tx_dropped++;
    }
    /* SOCKETCAN_EV_ARB_LOST: the controller sends the frame again once the
     * bus is free (how CAN prioritises), nothing is lost. SOCKETCAN_EV_NO_ACK:
     * its effect on the error counters comes as a state change. */
    if (board.bus_off_fault_active) {
        st->state = AGV_CAN_BUS_OFF; /* the injected fault holds it off */
    }
}

static void poll_socket(void)
{
    if (board.fd < 0) {
        return;
    }
    for (unsigned k = 0; k < SOCKET_RX_PER_TICK; k++) {
        agv_can_frame_t f;
        socketcan_event_t ev;
        const int rc = socketcan_recv(board.fd, &f, &ev, NULL);
        if (rc == SOCKETCAN_RX_DATA) {
            if (filters_pass(f.id) && board.can_status.state != AGV_CAN_BUS_OFF &&
                board.observer != NULL) {
                board.observer(board.observer_ctx, now_s(), &f, true);
            }
            (void)sim_board_inject_rx(&f);
        } else if (rc == SOCKETCAN_RX_EVENT) {
            apply_bus_event(&ev);
        } else if (rc < 0) {
            return; /* -EAGAIN: drained; other errors: try again next tick */
        }
    }
}

static void update_bus_fault(void)
{
    const bool off = board.cfg.faults != NULL && sim_faults_bus_off(board.cfg.faults, now_s());
    if (off && !board.bus_off_fault_active) {
        if (board.can_status.state != AGV_CAN_BUS_OFF) {
            board.can_status.bus_off_count++;
        }
        board.can_status.state = AGV_CAN_BUS_OFF;
        board.can_status.tec = 255;
        board.rx_tail = board.rx_head; /* the controller lost what it had */
    }
    board.bus_off_fault_active = off;
}

/* A flooding node fills the bus: frames of its id at the bit rate, those
 * that pass the filters into the receive queue (where overflow counts).
 * The frames of one period: how many (fractions carried over), and how
 * many of them come before the other senders' frames of the period (the
 * hook's), drawn uniformly: those arrive at some instant within it. */
static unsigned flood_frames(double dt_s, unsigned *before)
{
    const int id = board.cfg.faults != NULL ? sim_faults_can_flood(board.cfg.faults, now_s()) : -1;
    if (id < 0 || !board.can_started) {
        board.flood_credit = 0.0;
        *before = 0u;
        return 0u;
    }
    board.flood_credit += dt_s * (double)board.bitrate_bps / FLOOD_BITS_PER_FRAME;
    const unsigned n = (unsigned)floor(board.flood_credit);
    board.flood_credit -= (double)n;
    *before = (unsigned)floor(sim_rng_uniform(&board.rng) * (double)(n + 1u));
    *before = *before > n ? n : *before;
    return n;
}

static void flood_inject(unsigned n)
{
    const int id = board.cfg.faults != NULL ? sim_faults_can_flood(board.cfg.faults, now_s()) : -1;
    const agv_can_frame_t f = {.id = (uint16_t)(id < 0 ? 0 : id), .dlc = 8u};
    for (unsigned k = 0; k < n && id >= 0; k++) {
        if (filters_pass(f.id) && board.can_status.state != AGV_CAN_BUS_OFF) {
            board.stats.flood_frames++;
            (void)sim_board_inject_rx(&f);
        }
    }
}

static bool run_over(void)
{
    return board.stop_requested ||
           (board.cfg.duration_s > 0.0 && now_s() >= board.cfg.duration_s - 1e-9);
}

/* One period of the world: the plant, the bus, the faults, the hooks.
 * Returns 0, or -ECANCELED when the run ends. */
static int advance(double dt_s)
{
    if (run_over()) {
        return -ECANCELED;
    }
    if (!board.cfg.lockstep) {
        pace_real_time();
    }
    board.started = true;
    if (sim_plant_step(&board.plant, dt_s) != 0) {
        return -ECANCELED;
    }
    board.stats.ticks++;
    update_bus_fault();
    poll_socket();
    unsigned before = 0u;
    const unsigned flooded = flood_frames(dt_s, &before);
    flood_inject(before);
    if (board.cfg.faults != NULL) {
        sim_faults_tick(board.cfg.faults, &board.plant, now_s());
    }
    if (board.hook != NULL) {
        board.hook(board.hook_ctx, now_s());
    }
    flood_inject(flooded - before);
    return 0;
}

static bool browned_out(void) { return sim_plant_read_supply(&board.plant) < SIM_BOARD_BROWNOUT_V; }

/* The MCU resets: the bridges coast at once (their pins fall to the reset
 * state), and the application ends so that sim_board_run boots it again. */
static int board_reset(uint32_t cause, const char *why)
{
    const double zero[AGV_WHEEL_COUNT] = {0.0, 0.0, 0.0, 0.0};
    sim_plant_set_bridges(&board.plant, AGV_BRIDGE_COAST, zero);
    board.reset_pending = true;
    board.reset_cause = cause;
    if (cause == AGV_HAL_BOOT_WATCHDOG_RESET) {
        board.stats.resets_watchdog++;
    } else {
        board.stats.resets_brownout++;
    }
    fprintf(stderr, "[%9.3f] sim_board: reset (%s)\n", now_s(), why);
    return -ECANCELED;
}

/* The world runs on while the application works (or hangs) for busy_s
 * past the start of its tick: the ticks that pass are missed, the
 * watchdog is not kicked, the brown-out detector watches the supply.
 * Returns the ticks missed (>= 0), or -ECANCELED (reset or end of run). */
static int run_while_busy(double busy_s)
{
    const double period_s = (double)board.period_us * 1e-6;
    const double end = board.late_s + busy_s; /* since the current tick */
    if (end < period_s) {
        /* On time: the next tick, off its instant by the jitter. */
        const double amp = board.cfg.faults != NULL
                               ? fmin(sim_faults_tick_jitter_s(board.cfg.faults, now_s()),
                                      0.45 * period_s)
                               : 0.0;
        const double next = amp > 0.0 ? amp * (2.0 * sim_rng_uniform(&board.rng) - 1.0) : 0.0;
        const int rc = advance(period_s + next - board.jitter_s);
        board.jitter_s = next;
        board.late_s = 0.0;
        return rc != 0 ? rc : (browned_out() ? board_reset(AGV_HAL_BOOT_BROWNOUT_RESET, "brown-out")
                                             : 0);
    }
    const double ticks = floor(end / period_s + 1e-9);
    for (double k = 0.0; k < ticks; k += 1.0) {
        const int rc = advance(period_s);
        if (rc != 0) {
            return rc;
        }
        if (browned_out()) {
            return board_reset(AGV_HAL_BOOT_BROWNOUT_RESET, "brown-out");
        }
        if (now_s() - board.last_kick_s >= SIM_BOARD_IWDG_TIMEOUT_S - 1e-9) {
            return board_reset(AGV_HAL_BOOT_WATCHDOG_RESET, "watchdog: main loop stalled");
        }
    }
    board.late_s = fmax(end - ticks * period_s, 0.0);
    const double missed = ticks - 1.0;
    board.stats.ticks_missed += (uint64_t)missed;
    return missed > (double)INT32_MAX ? INT32_MAX : (int)missed;
}

int hal_wait_tick(void)
{
    if (run_over()) {
        return -ECANCELED;
    }
    /* What the application's last tick cost: an injected overrun, or a
     * hang of the main loop until its window ends (or a reset ends it). */
    double busy = 0.0;
    double hang_end = 0.0;
    if (board.cfg.faults != NULL) {
        busy = sim_faults_tick_overrun_s(board.cfg.faults, now_s());
        if (sim_faults_hang(board.cfg.faults, now_s(), &hang_end) &&
            hang_end > board.hang_over_s) {
            busy = fmax(busy, hang_end - now_s());
            board.hang_over_s = hang_end;
        }
    }
    return run_while_busy(busy);
}

int sim_board_run(void)
{
    for (;;) {
        const int rc = agv_app_main();
        if (!board.reset_pending) {
            return rc;
        }
        board.reset_pending = false;
        /* Held in reset while the supply is below the release level. */
        const double period_s = (double)board.period_us * 1e-6;
        while (sim_plant_read_supply(&board.plant) < SIM_BOARD_BROWNOUT_RELEASE_V) {
            if (advance(period_s) != 0) {
                return 0;
            }
        }
        board.boot_status = board.reset_cause;
        fprintf(stderr, "[%9.3f] sim_board: boot after the reset\n", now_s());
    }
}

/* ---- HAL: motors and sensors ----------------------------------------------------- */

void hal_motor_output(agv_bridge_mode_t mode, const float duty[AGV_WHEEL_COUNT])
{
    double d[AGV_WHEEL_COUNT];
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        d[i] = (double)duty[i];
    }
    sim_plant_set_bridges(&board.plant, mode, d);
}

void hal_encoder_read(uint32_t counts[AGV_WHEEL_COUNT])
{
    sim_plant_read_encoders(&board.plant, counts);
}

int hal_analog_read(float current_a[AGV_WHEEL_COUNT], float *supply_v)
{
    double i[AGV_WHEEL_COUNT];
    sim_plant_read_currents(&board.plant, i);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        current_a[k] = (float)i[k];
    }
    *supply_v = (float)sim_plant_read_supply(&board.plant);
    return 0;
}

bool hal_estop_active(void)
{
    return board.cfg.faults != NULL && sim_faults_estop(board.cfg.faults, now_s());
}

/* ---- HAL: CAN -------------------------------------------------------------------- */

int hal_can_start(uint32_t bitrate_bps)
{
    if (bitrate_bps != 125000u && bitrate_bps != 250000u && bitrate_bps != 500000u &&
        bitrate_bps != 1000000u) {
        return -EINVAL;
    }
    board.can_started = true; /* SocketCAN: the interface's bit rate is set by ip link */
    board.bitrate_bps = bitrate_bps;
    return 0;
}

int hal_can_set_filters(const agv_can_filter_t *filters, size_t count)
{
    if (count > sizeof board.filters / sizeof board.filters[0]) {
        return -EINVAL;
    }
    memcpy(board.filters, filters, count * sizeof *filters);
    board.filter_count = count;
    if (board.fd >= 0) {
        uint16_t match[8];
        uint16_t mask[8];
        for (size_t k = 0; k < count; k++) {
            match[k] = filters[k].match;
            mask[k] = filters[k].mask;
        }
        (void)socketcan_set_filters(board.fd, match, mask, count);
    }
    return 0;
}

int hal_can_send(const agv_can_frame_t *frame)
{
    if (frame->id > 0x7FFu || frame->dlc > 8u) {
        return -EINVAL;
    }
    if (!board.can_started || board.can_status.state == AGV_CAN_BUS_OFF) {
        return -ENETDOWN;
    }
    if (loses_to_flood(frame->id)) {
        board.can_status.tx_dropped++; /* the transmit queue is full within two ticks */
        return -EAGAIN;
    }
    if (board.fd >= 0) {
        const int rc = socketcan_send(board.fd, frame);
        if (rc == -EAGAIN) {
            board.can_status.tx_dropped++;
            return rc;
        }
        if (rc != 0) {
            return rc;
        }
    }
    board.stats.tx_frames++;
    if (board.observer != NULL) {
        board.observer(board.observer_ctx, now_s(), frame, false);
    }
    return 0;
}

int hal_can_receive(agv_can_frame_t *frame)
{
    if (board.rx_tail == board.rx_head) {
        return -EAGAIN;
    }
    *frame = board.rxq[board.rx_tail++ % RX_QUEUE_LEN];
    board.stats.rx_frames++;
    if (board.fd < 0 && board.observer != NULL) {
        board.observer(board.observer_ctx, now_s(), frame, true);
    }
    return 0;
}

void hal_can_status(agv_can_status_t *status) { *status = board.can_status; }

int hal_can_recover(void)
{
    if (board.can_status.state != AGV_CAN_BUS_OFF) {
        return -EALREADY;
    }
    if (!board.bus_off_fault_active) {
        /* Rejoins with both error counters cleared (ISO 11898-1). */
        board.can_status.state = AGV_CAN_ERROR_ACTIVE;
        board.can_status.tec = 0;
        board.can_status.rec = 0;
    }
    return 0;
}

/* ---- HAL: storage, supervision ---------------------------------------------------- */

size_t hal_nv_slot_size(void) { return NV_SLOT_BYTES; }

int hal_nv_read(unsigned slot, void *buf, size_t len)
{
    if (slot >= AGV_HAL_NV_SLOTS || len > NV_SLOT_BYTES) {
        return -EINVAL;
    }
    memcpy(buf, board.nv[slot], len);
    return 0;
}

int hal_nv_write(unsigned slot, const void *buf, size_t len)
{
    if (slot >= AGV_HAL_NV_SLOTS || len > NV_SLOT_BYTES) {
        return -EINVAL;
    }
    board.nv_writes++;
    memset(board.nv[slot], 0xFF, NV_SLOT_BYTES);
    if (board.cfg.faults != NULL && sim_faults_nv_tear(board.cfg.faults, board.nv_writes)) {
        /* Power lost half way through programming. */
        memcpy(board.nv[slot], buf, len / 2u);
        nv_flush();
        return -EIO;
    }
    memcpy(board.nv[slot], buf, len);
    nv_flush();
    return 0;
}

void hal_watchdog_kick(void)
{
    board.stats.watchdog_kicks++;
    board.last_kick_s = now_s();
}

void hal_led_set(agv_led_pattern_t pattern) { board.led = pattern; }

void hal_log(const char *line)
{
    fprintf(stderr, "[%9.3f] %s\n", now_s(), line);
}
