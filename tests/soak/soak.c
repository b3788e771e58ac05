/*
 * The soak: the unchanged firmware application (src/app/app.c and the core)
 * on the simulated board, lock-step, for a simulated day or more, driven by
 * a random host and random faults, and judged all the way.
 *
 * The host (this file, an in-process node on the simulated bus) enables,
 * drives random twists in the body and the world frame at 50 or 20 Hz,
 * pauses (watchdog stops), disables, e-stops, writes random parameters
 * (live ones while driving, others while idle, also refused ones), reads
 * them back, saves (some saves torn by a power loss), restores defaults.
 * Faults of every kind the board knows come at random (docs/simulation.md,
 * "Soak"). At every wrap of the node's 32-bit
 * microsecond clock (71.6 min) a probe measures the watchdog, the bus-off
 * recovery and the reject warning across the wrap. The last part of the run
 * adds faults that reset the board (a stalled loop, a brown-out).
 *
 * Judged against independent truth:
 *  - every latched fault bit is explained by a fault injected just before
 *    (or the host's e-stop); every fault that must latch one does;
 *  - no stuck state: after each fault the node clears and enables within
 *    2 s; after each reset it is IDLE with RESET_CAUSE and does not move;
 *    every steady command is followed by the plant (truth); a HEARTBEAT
 *    at least every second outside injected losses of telemetry;
 *  - counters: rej_crc equals the bad-CRC commands the node took (CRC-8/
 *    SAE-J1850 computed here from the standard), bus_off_count the bus-offs
 *    injected, each saturating at 255 and never wrapping; rx_overflow stays
 *    0; no counter decreases without a reset; the HEARTBEAT counter steps
 *    by one unless telemetry was lost;
 *  - odometry: ODOM_POSE against perfect wheel odometry (the plant's true
 *    wheel angles through the paper's forward kinematics, exact arc
 *    integration in double, written here), and the slip part against the
 *    plant's true pose reported;
 *  - parameters: every write answers the status the spec gives and reads
 *    back; saves answer 0, 3 while enabled, 5 when torn.
 *
 * Prints its figures at the end; exit status 1 on any failure.
 *   build/host/soak/agv_soak --hours 24.5 [--seed N] [--integrator fast|reference]
 *                            [--substep-us US]
 */
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "agv/can_protocol.h"
#include "agv/param_store.h"
#include "agv/params.h"
#include "agv/status_bits.h"
#include "board/sim_board.h"
#include "common/rng.h"
#include "common/telemetry.h"
#include "faults/faults.h"

#define NODE 1u
#define WRAP_S 4294.967296          /* 2^32 us */
#define FIRST_ACTION_S 0.05
#define MAX_INJECTED 4096
#define MAX_FAILS 24
/* ODOM_POSE against perfect wheel odometry [m] after d metres since the
 * last anchor. The observer's delay of 2 / bw leaves (2 / bw) dv behind at
 * every change dv of the velocity: from one speed to another at most
 * 2.5 ms x 0.9 m/s = 2.25 mm (bw down to 800 rad/s), plus 0.5 mm of
 * telemetry resolution and quantisation; and as the changes come in other
 * headings, a random walk of 0.6 mm steps ((2 / bw) x 0.3 m/s rms) per
 * 1.3 m (the host's segments). */
#define ODOM_BOUND(d) (0.003 + 0.00053 * sqrt(fmax((d), 0.0)))

/* Geometry of the default preset (docs/model.md, Parameters), for the
 * independent forward kinematics of Eq 1. */
#define R_W 0.0762
#define HALF_A 0.30
#define HALF_B 0.25

enum { ST_BOOT = 0, ST_IDLE = 1, ST_ENABLED = 2, ST_FAULT = 3 };

/* ---- bookkeeping ------------------------------------------------------------ */

typedef struct {
    double start_s, end_s;
    sim_fault_kind_t kind;
    uint16_t allowed;     /* fault bits it may latch */
    uint16_t required;    /* fault bits it must latch */
    bool holds;           /* its condition holds while active (clear waits) */
    bool loses_telemetry; /* frames of the node may be lost meanwhile */
    bool resets;
    bool checked;
    bool counted;                  /* a bus-off: in the count once it has begun */
    bool upsets_odometry;          /* lost ticks or a false encoder: re-anchor after it */
    char spec[64];
} injected_t;

typedef struct {
    const char *name;
    uint16_t id;
    double lo, hi;
    bool integer;
    bool live;
} soak_param_t;

/* Parameters the host writes, in ranges where the base still works as the
 * default does (so a fault is never "explained" by a parameter). */
static const soak_param_t k_params[] = {
    {"pid_kp", 0x0401, 0.8, 1.2, false, true},
    {"pid_ki", 0x0402, 150.0, 250.0, false, true},
    {"accel_x_m_s2", 0x0502, 0.5, 1.5, false, true},
    {"accel_y_m_s2", 0x0503, 0.5, 1.5, false, true},
    {"accel_wz_rad_s2", 0x0504, 1.0, 3.0, false, true},
    {"jerk_x_m_s3", 0x050C, 3.0, 8.0, false, true},
    {"slip_warn_rad_s", 0x0603, 0.3, 1.0, false, true},
    {"cmd_timeout_ms", 0x0705, 80.0, 300.0, true, true},
    {"e2e_counter_window", 0x0704, 1.0, 14.0, true, true},
    {"period_body_force_ms", 0x0908, 10.0, 50.0, true, true},
    {"traction_mu", 0x0107, 0.3, 0.7, false, true},
    {"body_mass_kg", 0x0104, 80.0, 130.0, false, true},
    {"enc_observer_bw_rad_s", 0x0304, 800.0, 1200.0, false, false},
    {"ff_follow_w", 0x040C, 0.3, 0.7, false, false},
    {"pid_antiwindup", 0x0406, 1.0, 2.0, true, false},
};
#define N_PARAMS (sizeof k_params / sizeof k_params[0])

typedef enum { P_WAIT, P_IDLE_WORK, P_ENABLING, P_DRIVE, P_RECOVER, P_AFTER_RESET } phase_t;
typedef enum { PROBE_NONE, PROBE_HOLD, PROBE_SILENT } probe_state_t;

typedef struct {
    /* options */
    double hours, reset_phase_s;
    double fault_mean_s;           /* mean time between random faults */
    bool segment_streamed;         /* the host streamed through the whole segment */
    uint64_t seed;
    double substep_s;              /* 0: the integrator's own */
    double plant_substep_s;        /* the one in use */
    sim_integrator_t integrator;
    bool verbose;

    sim_fault_schedule_t faults;
    sim_rng_t rng;
    sim_telemetry_t tlm;
    sim_telemetry_t rx;            /* the commands as the node took them */
    double t;                      /* simulated time of the current tick */
    double end_s;

    /* the host */
    phase_t phase;
    double phase_until;
    uint8_t ctr_mode, ctr_twist, ctr_wheel;
    bool streaming;
    double cmd[3];
    bool cmd_world;
    bool cmd_wheels;
    double next_cmd_s, cmd_period_s;
    double segment_until;
    double steady_since;           /* the command unchanged and the node enabled since */
    double wp[2];
    double last_cmd_sent_s;
    int enable_tries;
    double clear_at;
    double recover_since;
    /* parameters */
    bool param_pending;
    agv_msg_param_t param_req;
    double param_sent_s;
    int param_tries;
    int expect_status;
    float expect_value;
    bool expect_value_valid;
    int idle_ops_left;
    bool tear_next_save;
    int cur_timeout_ms, saved_timeout_ms;
    double cur_bw, saved_bw;       /* enc_observer_bw_rad_s in force and stored */
    bool save_keeps_old;           /* the pending save's first write is torn */

    /* the node as seen */
    int state;
    unsigned faults_seen;          /* the faults of the previous HEARTBEAT */
    double hb_t;
    double silence_reported_s;
    int hb_counter;
    double last_fault_bit_s[16];
    double reject_sent_s;
    double last_odom_s;

    /* faults */
    injected_t inj[MAX_INJECTED];
    int n_inj;
    double next_fault_s;
    double host_estop_s;
    double last_busoff_end_s;
    double last_flood_end_s, last_timing_end_s;
    bool overflow_possible;        /* a flood met a stalled loop: the queue may overflow */
    double idle_since;
    uint64_t injected_by_kind[SIM_FAULT_KIND_COUNT];
    uint64_t busoffs_injected;

    /* boots */
    uint64_t boots_seen;
    double boot_s;
    double next_wrap_s;
    int wrap_index;
    bool reset_verify;
    double reset_boot_s;

    /* probes at the clock wraps */
    probe_state_t probe;
    double probe_wrap_s, probe_stop_s, probe_last_cmd_s;
    double probe_ref_w1;
    bool probe_busoff;
    bool probe_seen_expiry;
    int probe_odom_frames;
    int wraps_crossed, probes_wd, probes_busoff, probes_skipped;
    double wd_delay_min, wd_delay_max, busoff_gap_min, busoff_gap_max;
    double odom_gap_start;
    double max_odom_gap;

    /* counters, independent truth */
    uint64_t bad_crc_taken;
    unsigned long prev_rej[8];
    double sat_s[8];

    /* odometry */
    double ideal[3];
    double delayed[3];             /* the same of the wheel motion 2 / bw ago */
    double inc[16][4];             /* the last ticks' wheel angle increments */
    unsigned inc_n;
    double max_err_delay;
    double phi_prev[4];
    bool ideal_anchor;             /* set the ideal pose to the node's next ODOM_POSE */
    double anchor_after_s;
    double anchor_ideal[3], anchor_truth[3];
    double distance_m;
    uint64_t reanchors;
    uint64_t anchor_boots;
    double anchor_distance_m;
    double max_jump;               /* the largest error found at a re-anchor */
    double last_state_change_s;
    bool race_pending;
    int race_status;
    double max_err_fw, max_err_slip, max_err_th;
    double slip_km_max;

    /* statistics */
    uint64_t twists_sent, wheels_sent, modes_sent, params_sent, saves_ok, saves_torn,
        saves_refused, restores, writes_ok, writes_refused, reads, hb_seen, follow_checks,
        enables, recoveries, reboots_verified, estops_sent;
    uint64_t fault_latched[16];
    int n_fail;
    char fails[MAX_FAILS][200];
    uint64_t fail_count;
} soak_t;

static soak_t S;

static void fail(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void fail(const char *fmt, ...)
{
    S.fail_count++;
    if (S.n_fail < MAX_FAILS) {
        va_list ap;
        va_start(ap, fmt);
        int n = snprintf(S.fails[S.n_fail], sizeof S.fails[0], "t=%.3f s: ", S.t);
        vsnprintf(S.fails[S.n_fail] + n, sizeof S.fails[0] - (size_t)n, fmt, ap);
        va_end(ap);
        if (S.verbose) {
            fprintf(stderr, "soak: FAIL %s\n", S.fails[S.n_fail]);
        }
        S.n_fail++;
    }
}

static double uni(double lo, double hi) { return lo + (hi - lo) * sim_rng_uniform(&S.rng); }
/* Times go into fault specs in ms: the window the schedule has is this one. */
static double ms_round(double s) { return fmax(floor(s * 1000.0 + 0.5) / 1000.0, 0.001); }
static bool chance(double p) { return sim_rng_uniform(&S.rng) < p; }

/* ---- CRC-8/SAE-J1850 from the standard (poly 0x1D, init 0xFF, xorout 0xFF,
 * not reflected), over id & 0xFF, id >> 8 and the payload without the CRC byte. */
static uint8_t crc8_j1850(const uint8_t *b, size_t n)
{
    uint8_t c = 0xFF;
    for (size_t i = 0; i < n; i++) {
        c ^= b[i];
        for (int k = 0; k < 8; k++) {
            c = (uint8_t)((c & 0x80u) != 0u ? ((unsigned)c << 1) ^ 0x1Du : (unsigned)c << 1);
        }
    }
    return (uint8_t)(c ^ 0xFFu);
}

/* The CRC byte of MODE_CMD is byte 2, of TWIST_CMD and WHEEL_CMD byte 7
 * (docs/can-protocol.md, Signals). */
static bool crc_ok(const agv_can_frame_t *f, unsigned crc_byte)
{
    uint8_t buf[10];
    size_t n = 0;
    buf[n++] = (uint8_t)(f->id & 0xFFu);
    buf[n++] = (uint8_t)(f->id >> 8);
    for (unsigned i = 0; i < f->dlc; i++) {
        if (i != crc_byte) {
            buf[n++] = f->data[i];
        }
    }
    return crc8_j1850(buf, n) == f->data[crc_byte];
}

/* ---- sending ---------------------------------------------------------------- */

static void send(const agv_can_frame_t *f)
{
    (void)sim_board_host_send(f);
}

static void send_mode(agv_can_mode_t mode)
{
    const agv_msg_mode_cmd_t m = {.mode = mode, .counter = S.ctr_mode++};
    agv_can_frame_t f;
    if (agv_encode_mode_cmd(&m, NODE, &f) >= 0) {
        send(&f);
        S.modes_sent++;
    }
}

static void send_twist(bool corrupt_crc)
{
    const agv_msg_twist_cmd_t m = {.vx_m_s = (float)S.cmd[0], .vy_m_s = (float)S.cmd[1],
                                   .wz_rad_s = (float)S.cmd[2], .counter = S.ctr_twist++,
                                   .world_frame = S.cmd_world};
    agv_can_frame_t f;
    if (agv_encode_twist_cmd(&m, NODE, &f) >= 0) {
        if (corrupt_crc) {
            f.data[7] ^= 0x5Au;
            S.ctr_twist--; /* a host that sends a broken frame does not count it */
        }
        send(&f);
        S.twists_sent++;
    }
}

/* Wheel speeds of the twist (Eq 1 with the corrected signs: a rigid set). */
static void send_wheels(void)
{
    const double c = -(HALF_A + HALF_B);
    const double rows[4][3] = {{1, 1, c}, {1, -1, c}, {-1, -1, c}, {-1, 1, c}};
    agv_msg_wheel_cmd_t m = {.counter = S.ctr_wheel++};
    for (int i = 0; i < 4; i++) {
        m.w_rad_s[i] =
            (float)((rows[i][0] * S.cmd[0] + rows[i][1] * S.cmd[1] + rows[i][2] * S.cmd[2]) / R_W);
    }
    agv_can_frame_t f;
    if (agv_encode_wheel_cmd(&m, NODE, &f) >= 0) {
        send(&f);
        S.wheels_sent++;
    }
}

static void send_param(unsigned op, uint16_t id, float value, int expect_status, bool check_value)
{
    S.param_req = (agv_msg_param_t){.op = (agv_can_param_op_t)op, .param = id, .value = value};
    agv_can_frame_t f;
    if (agv_encode_param_req(&S.param_req, NODE, &f) < 0) {
        return;
    }
    send(&f);
    S.params_sent++;
    S.param_pending = true;
    S.param_sent_s = S.t;
    S.expect_status = expect_status;
    S.expect_value = value;
    S.expect_value_valid = check_value;
}

/* ---- the fault schedule --------------------------------------------------------- */

static bool any_active(double t, bool (*pred)(const injected_t *))
{
    for (int k = S.n_inj - 1; k >= 0 && k >= S.n_inj - 64; k--) {
        const injected_t *f = &S.inj[k];
        if (t >= f->start_s - 0.01 && t <= f->end_s + 0.3 && (pred == NULL || pred(f))) {
            return true;
        }
    }
    return false;
}

/* An injected fault active at some time in [t0, t1], or within recover_s
 * before t0 (what it upset, a watchdog stop say, takes that to recover). */
static bool any_during(double t0, double t1, double recover_s)
{
    for (int k = S.n_inj - 1; k >= 0 && k >= S.n_inj - 64; k--) {
        const injected_t *f = &S.inj[k];
        if (f->start_s - 0.01 <= t1 && f->end_s + recover_s >= t0) {
            return true;
        }
    }
    return false;
}

static bool holds(const injected_t *f) { return f->holds; }
static bool loses(const injected_t *f) { return f->loses_telemetry; }
static bool corrupts(const injected_t *f)
{
    return f->kind == SIM_FAULT_CAN_CORRUPT || f->kind == SIM_FAULT_CAN_DROP ||
           f->kind == SIM_FAULT_CAN_FLOOD || f->kind == SIM_FAULT_BUS_OFF;
}
/* Begun and not yet followed by its re-anchor. */
static bool upsets_now(double t)
{
    for (int k = S.n_inj - 1; k >= 0 && k >= S.n_inj - 64; k--) {
        if (S.inj[k].upsets_odometry && t >= S.inj[k].start_s - 0.01) {
            return true;
        }
    }
    return false;
}
static bool timing(const injected_t *f)
{
    return f->kind == SIM_FAULT_TICK_OVERRUN || f->kind == SIM_FAULT_HANG;
}

static injected_t *inject(const char *spec, double start, double dur, uint16_t allowed,
                          uint16_t required, bool holds_condition, bool loses_telemetry)
{
    char err[160];
    sim_board_stats_t st;
    sim_board_stats(&st);
    sim_faults_prune(&S.faults, S.t - 2.0, (int)st.nv_writes);
    if (S.n_inj >= MAX_INJECTED) {
        /* keep the recent ones: they are the only ones that still explain */
        memmove(&S.inj[0], &S.inj[MAX_INJECTED / 2], sizeof S.inj[0] * (MAX_INJECTED / 2));
        S.n_inj = MAX_INJECTED / 2;
    }
    if (sim_faults_add(&S.faults, spec, err, sizeof err) != 0) {
        fail("fault spec '%s' refused: %s", spec, err);
        return NULL;
    }
    injected_t *f = &S.inj[S.n_inj++];
    memset(f, 0, sizeof *f);
    f->start_s = start;
    f->end_s = start + dur;
    f->kind = S.faults.fault[S.faults.count - 1].kind;
    f->allowed = allowed | required;
    f->required = required;
    f->holds = holds_condition;
    f->loses_telemetry = loses_telemetry;
    f->upsets_odometry = f->kind == SIM_FAULT_TICK_OVERRUN || f->kind == SIM_FAULT_HANG ||
                         f->kind == SIM_FAULT_ENCODER_DEAD || f->kind == SIM_FAULT_ENCODER_GLITCH ||
                         f->kind == SIM_FAULT_ENCODER_JITTER;
    snprintf(f->spec, sizeof f->spec, "%s", spec);
    S.injected_by_kind[f->kind]++;
    if (S.verbose) {
        fprintf(stderr, "soak: t %.3f inject %s\n", S.t, spec);
    }
    /* a flood while the loop does not drain the queue: it may overflow */
    if (f->kind == SIM_FAULT_CAN_FLOOD) {
        S.overflow_possible |= f->start_s < S.last_timing_end_s + 0.1;
        S.last_flood_end_s = fmax(S.last_flood_end_s, f->end_s);
    }
    if (f->kind == SIM_FAULT_TICK_OVERRUN || f->kind == SIM_FAULT_HANG) {
        S.overflow_possible |= f->start_s < S.last_flood_end_s + 0.1;
        S.last_timing_end_s = fmax(S.last_timing_end_s, f->end_s);
    }
    return f;
}

static bool near_wrap(double t, double margin)
{
    return fabs(t - S.next_wrap_s) < margin || fabs(t - (S.next_wrap_s - WRAP_S)) < margin;
}

static void schedule_fault(void)
{
    const double t0 = ms_round(S.t + 0.3);
    char spec[64];
    const int w = 1 + (int)(sim_rng_uniform(&S.rng) * 4.0);
    const bool reset_phase = S.t >= S.end_s - S.reset_phase_s;
    const double r = sim_rng_uniform(&S.rng);
    double d;
    if (reset_phase && r < 0.35) {
        if (chance(0.5)) {
            d = ms_round(uni(0.08, 0.5));
            snprintf(spec, sizeof spec, "hang@%.3f+%.3f", t0, d);
            injected_t *f = inject(spec, t0, d, AGV_FAULT_TICK, 0, false, true);
            if (f) f->resets = true;
        } else {
            d = ms_round(uni(0.02, 0.5));
            snprintf(spec, sizeof spec, "supply-sag:%.1f@%.3f+%.3f", uni(2.0, 6.5), t0, d);
            injected_t *f = inject(spec, t0, d, AGV_FAULT_UNDERVOLTAGE, 0, true, true);
            if (f) f->resets = true;
        }
        return;
    }
    if (r < 0.08) {
        d = ms_round(uni(1.0, 10.0));
        snprintf(spec, sizeof spec, "can-drop:%.2f@%.3f+%.3f", uni(0.05, 0.5), t0, d);
        inject(spec, t0, d, 0, 0, false, false);
    } else if (r < 0.16) {
        d = ms_round(uni(1.0, 10.0));
        snprintf(spec, sizeof spec, "can-corrupt:%.2f@%.3f+%.3f", uni(0.05, 0.5), t0, d);
        inject(spec, t0, d, 0, 0, false, false);
    } else if (r < 0.24) {
        /* one bus-off at a time, the last one recovered: each is one entry */
        if (t0 < S.last_busoff_end_s + 0.5) {
            return;
        }
        d = ms_round(uni(0.02, 1.5));
        snprintf(spec, sizeof spec, "bus-off@%.3f+%.3f", t0, d);
        inject(spec, t0, d, 0, 0, false, true);
        S.last_busoff_end_s = t0 + d;
    } else if (r < 0.30) {
        d = ms_round(uni(0.01, 0.5));
        snprintf(spec, sizeof spec, "estop@%.3f+%.3f", t0, d);
        inject(spec, t0, d, 0, AGV_FAULT_ESTOP_INPUT, true, false);
    } else if (r < 0.36) {
        const double v = uni(10.0, 23.0);
        d = ms_round(uni(0.01, 1.0));
        snprintf(spec, sizeof spec, "supply-sag:%.1f@%.3f+%.3f", v, t0, d);
        /* below 18 V (with margin for the reading's rounding) it must latch */
        inject(spec, t0, d, v < 18.2 ? AGV_FAULT_UNDERVOLTAGE : 0,
               v < 17.8 ? AGV_FAULT_UNDERVOLTAGE : 0, true, false);
    } else if (r < 0.42) {
        const bool long_spike = chance(0.5);
        d = long_spike ? 0.005 : 0.001;
        snprintf(spec, sizeof spec, "current-spike:%d:200@%.3f+%.3f", w, t0, d);
        inject(spec, t0, d, 0, long_spike ? AGV_FAULT_OVERCURRENT : 0, false, false);
    } else if (r < 0.48) {
        d = ms_round(uni(0.5, 3.0));
        snprintf(spec, sizeof spec, "%s:%d@%.3f+%.3f", chance(0.5) ? "stall" : "encoder-dead", w,
                 t0, d);
        inject(spec, t0, d, AGV_FAULT_STALL | AGV_FAULT_TRACKING, 0, false, false);
    } else if (r < 0.54) {
        d = ms_round(uni(1.0, 10.0));
        snprintf(spec, sizeof spec, "load:%d:%.2f@%.3f+%.3f", w, uni(-2.0, 2.0), t0, d);
        inject(spec, t0, d, 0, 0, false, false);
    } else if (r < 0.60) {
        d = ms_round(uni(1.0, 10.0));
        snprintf(spec, sizeof spec, "encoder-jitter:%d:%d@%.3f+%.3f", w,
                 1 + (int)(sim_rng_uniform(&S.rng) * 3.0), t0, d);
        inject(spec, t0, d, 0, 0, false, false);
    } else if (r < 0.66) {
        snprintf(spec, sizeof spec, "encoder-glitch:%d:%d@%.3f", w,
                 (chance(0.5) ? 1 : -1) * (50 + (int)(sim_rng_uniform(&S.rng) * 450.0)), t0);
        inject(spec, t0, 0.0, 0, 0, false, false);
    } else if (r < 0.72) {
        d = ms_round(uni(1.0, 10.0));
        snprintf(spec, sizeof spec, "tick-jitter:%d@%.3f+%.3f", 50 + (int)uni(0.0, 350.0), t0, d);
        inject(spec, t0, d, 0, 0, false, false);
    } else if (r < 0.80) {
        const double ms = uni(2.0, 5.0);
        d = ms_round(uni(0.01, 0.05));
        snprintf(spec, sizeof spec, "tick-overrun:%.2f@%.3f+%.3f", ms, t0, d);
        /* from 3 ms on two ticks are missed at once: TICK must latch */
        inject(spec, t0, d, AGV_FAULT_TICK, ms >= 3.0 ? AGV_FAULT_TICK : 0, false, true);
    } else if (r < 0.85) {
        d = ms_round(uni(0.01, 0.06));
        snprintf(spec, sizeof spec, "hang@%.3f+%.3f", t0, d);
        inject(spec, t0, d, AGV_FAULT_TICK, AGV_FAULT_TICK, false, true);
    } else if (r < 0.93) {
        static const int ids[] = {0x6F2, 0x001, 0x771, 0x0F2};
        const int id = ids[(int)(sim_rng_uniform(&S.rng) * 4.0) & 3];
        d = ms_round(uni(0.1, 2.0));
        snprintf(spec, sizeof spec, "can-flood:%d@%.3f+%.3f", id, t0, d);
        inject(spec, t0, d, 0, 0, false, true);
    } else if (S.state == ST_ENABLED && S.phase == P_DRIVE) {
        send_mode(AGV_CAN_MODE_ESTOP);
        S.estops_sent++;
        S.host_estop_s = S.t;
    }
}

/* ---- judging the node's faults ---------------------------------------------------- */

static double grace_for(unsigned bit)
{
    /* STALL and TRACKING persist 0.5 s; every report waits for a HEARTBEAT */
    return (bit == 6u || bit == 11u) ? 0.8 : 0.35;
}

static void judge_new_faults(unsigned new_bits)
{
    for (unsigned b = 0; b < 16; b++) {
        if (!(new_bits & (1u << b))) {
            continue;
        }
        S.fault_latched[b]++;
        bool explained = (1u << b) == AGV_FAULT_ESTOP_CMD && S.t - S.host_estop_s < 0.3;
        for (int k = S.n_inj - 1; k >= 0 && k >= S.n_inj - 64 && !explained; k--) {
            const injected_t *f = &S.inj[k];
            explained = (f->allowed & (1u << b)) && S.t >= f->start_s - 0.002 &&
                        S.t <= f->end_s + grace_for(b);
        }
        if (!explained) {
            fail("unexplained fault bit %u (%s), faults 0x%04x", b,
                 agv_status_name(AGV_STATUS_FAULT, b) ? agv_status_name(AGV_STATUS_FAULT, b) : "?",
                 S.tlm.faults);
        }
    }
}

/* Faults that must have latched a bit: checked once their grace is over.
 * Bus-offs enter the count when they begin; faults that upset the
 * odometry re-anchor the perfect wheel odometry once they are over. */
static void judge_required(void)
{
    for (int k = S.n_inj - 1; k >= 0 && k >= S.n_inj - 64; k--) {
        injected_t *f = &S.inj[k];
        if (f->kind == SIM_FAULT_BUS_OFF && !f->counted && S.t >= f->start_s) {
            f->counted = true;
            S.busoffs_injected++;
        }
        if (f->upsets_odometry && S.t >= f->end_s + 0.5) {
            f->upsets_odometry = false;
            S.ideal_anchor = true;
            S.anchor_after_s = S.t;
            S.reanchors++;
        }
        if (f->checked || S.t < f->end_s + 0.5) {
            continue;
        }
        f->checked = true;
        for (unsigned b = 0; b < 16; b++) {
            /* seen latched in a HEARTBEAT since the fault began */
            if ((f->required & (1u << b)) && !(S.last_fault_bit_s[b] >= f->start_s)) {
                fail("%s did not latch fault bit %u", f->spec, b);
            }
        }
    }
}

/* ---- telemetry ------------------------------------------------------------------- */

static void on_heartbeat(void)
{
    S.hb_seen++;
    const int ctr = (int)S.tlm.heartbeat_counter;
    if (S.hb_counter >= 0 && ctr != ((S.hb_counter + 1) & 15) &&
        !any_active(S.t, loses) && !any_active(S.t - 0.15, loses) && S.t - S.boot_s > 0.5) {
        fail("HEARTBEAT counter %d after %d, no telemetry loss injected", ctr, S.hb_counter);
    }
    S.hb_counter = ctr;
    S.hb_t = S.t;
    if (S.race_pending) {
        S.race_pending = false;
        if ((S.race_status == 0) == (S.tlm.state == ST_ENABLED)) {
            fail("PARAM 0x%04x answered %d, but the node is in state %d", S.param_req.param,
                 S.race_status, S.tlm.state);
        }
    }
    if (S.state != S.tlm.state) {
        S.last_state_change_s = S.t;
    }
    S.state = S.tlm.state;
    for (unsigned b = 0; b < 16; b++) {
        if (S.tlm.faults & (1u << b)) {
            S.last_fault_bit_s[b] = S.t;
        }
    }
    const unsigned new_bits = S.tlm.faults & ~S.faults_seen;
    if (new_bits != 0u) {
        judge_new_faults(new_bits);
    }
    S.faults_seen = S.tlm.faults;
}

/* Counters never decrease (between resets) and saturate at 255; the ones
 * with an independent count equal it. */
static void check_counter(int k, const char *name, unsigned long v, long long truth)
{
    if (v > 255u) {
        fail("%s = %lu beyond its 8 bits", name, v);
    }
    if (v < S.prev_rej[k]) {
        fail("%s went down from %lu to %lu", name, S.prev_rej[k], v);
    }
    if (v == 255u && S.sat_s[k] < 0.0) {
        S.sat_s[k] = S.t;
    }
    if (truth >= 0 && (long long)v != (truth > 255 ? 255 : truth)) {
        fail("%s = %lu, the count is %lld", name, v, truth);
    }
    S.prev_rej[k] = v;
}

static void on_bus_status(void)
{
    check_counter(0, "bus_off_count", S.tlm.bus_off_count,
                  S.boots_seen <= 1u ? (long long)S.busoffs_injected : -1);
    check_counter(1, "rej_crc", S.tlm.rej_crc, (long long)S.bad_crc_taken);
    check_counter(2, "rej_counter", S.tlm.rej_counter, -1);
    check_counter(3, "rej_dlc", S.tlm.rej_dlc, 0);
    check_counter(4, "rej_range", S.tlm.rej_range, -1);
}

static void on_diag(void)
{
    check_counter(5, "cmd_timeouts", S.tlm.cmd_timeouts, -1);
    check_counter(6, "tx_dropped", S.tlm.tx_dropped, -1);
    check_counter(7, "rx_overflow", S.tlm.rx_overflow, S.overflow_possible ? -1 : 0);
}

static double wrap_pi(double a)
{
    while (a > M_PI) {
        a -= 2.0 * M_PI;
    }
    while (a <= -M_PI) {
        a += 2.0 * M_PI;
    }
    return a;
}

static void on_odom(void)
{
    if (S.probe != PROBE_NONE && fabs(S.t - S.probe_wrap_s) < 1.0) {
        S.probe_odom_frames++;
    }
    if (S.last_odom_s > 0.0 && S.t - S.last_odom_s > S.max_odom_gap &&
        !any_active(S.t, loses) && !any_active(S.last_odom_s, loses) &&
        !any_active(S.t, timing) && S.t - S.boot_s > 0.5) {
        S.max_odom_gap = S.t - S.last_odom_s;
    }
    S.last_odom_s = S.t;
    if (S.ideal_anchor) {
        if (S.t < S.anchor_after_s) {
            return;
        }
        S.ideal_anchor = false;
        if (S.boots_seen == S.anchor_boots) {
            S.max_jump = fmax(S.max_jump, hypot(S.tlm.pose[0] - S.ideal[0], S.tlm.pose[1] - S.ideal[1]));
        }
        S.anchor_boots = S.boots_seen;
        const sim_plant_t *p = sim_board_plant();
        S.anchor_distance_m = S.distance_m;
        for (int k = 0; k < 3; k++) {
            S.delayed[k] = S.tlm.pose[k];
            S.ideal[k] = S.tlm.pose[k];
            S.anchor_ideal[k] = S.ideal[k];
            S.anchor_truth[k] = p->pose[k];
        }
        return;
    }
    if (upsets_now(S.t)) {
        return; /* judged again from the re-anchor after it */
    }
    const double e = hypot(S.tlm.pose[0] - S.ideal[0], S.tlm.pose[1] - S.ideal[1]);
    const double ed = hypot(S.tlm.pose[0] - S.delayed[0], S.tlm.pose[1] - S.delayed[1]);
    S.max_err_delay = fmax(S.max_err_delay, ed);
    const double eth = fabs(wrap_pi(S.tlm.pose[2] - S.ideal[2]));
    S.max_err_fw = fmax(S.max_err_fw, e);
    static double next_trace;
    if (S.verbose && S.t >= next_trace) {
        next_trace = S.t + 60.0;
        fprintf(stderr, "soak: t %.0f s, %.1f m: odometry %.2f mm from perfect wheel odometry, "
                        "%.4f rad, %.3f mm from its delayed model; state %d\n",
                S.t, S.distance_m, e * 1e3, eth, ed * 1e3, S.state);
    }
    S.max_err_th = fmax(S.max_err_th, eth);
    /* the stated model (docs/simulation.md, Soak): the observer's lag of
     * 2 / bw leaves (2 / bw) dv behind at every change dv of the velocity,
     * in the heading of the moment; the changes' directions walk at random */
    const double bound = ODOM_BOUND(S.distance_m - S.anchor_distance_m);
    if (e > bound) {
        fail("ODOM_POSE %.4f m from perfect wheel odometry (bound %.4f m after %.0f m)", e, bound,
             S.distance_m);
        S.ideal_anchor = true; /* report once per excursion */
        S.anchor_after_s = S.t;
    }
    /* the truth predicted from the ideal's path since the anchor */
    const sim_plant_t *p = sim_board_plant();
    const double rot = S.anchor_truth[2] - S.anchor_ideal[2];
    const double ix = S.ideal[0] - S.anchor_ideal[0], iy = S.ideal[1] - S.anchor_ideal[1];
    const double px = S.anchor_truth[0] + cos(rot) * ix - sin(rot) * iy;
    const double py = S.anchor_truth[1] + sin(rot) * ix + cos(rot) * iy;
    S.max_err_slip = fmax(S.max_err_slip, hypot(p->pose[0] - px, p->pose[1] - py));
}

static void on_wheel_ref(void)
{
    if (S.probe == PROBE_SILENT && !S.probe_busoff && !S.probe_seen_expiry &&
        fabs(S.tlm.w_ref[0]) < fabs(S.probe_ref_w1) - 0.005) {
        S.probe_seen_expiry = true;
        const double delay = S.t - S.probe_last_cmd_s;
        const double want = (double)S.cur_timeout_ms * 1e-3;
        S.wd_delay_min = fmin(S.wd_delay_min, delay);
        S.wd_delay_max = fmax(S.wd_delay_max, delay);
        /* expiry at the timeout, then up to one WHEEL_REF period and the
         * jerk-limited start of the stop ramp (5 mm/s down in < 25 ms) */
        if (delay < want - 0.0015 || delay > want + 0.035) {
            fail("watchdog across the clock wrap at %.3f s: stop after %.4f s, want %.3f s",
                 S.probe_wrap_s, delay, want);
        }
    }
}

static void on_param_rsp(const agv_msg_param_t *rsp)
{
    if (!S.param_pending || rsp->op != S.param_req.op || rsp->param != S.param_req.param) {
        return;
    }
    S.param_pending = false;
    const int st = (int)rsp->status;
    /* a non-live write while the state changes (a fault, the end of a
     * drive) is answered by the state at the time it is served */
    const bool racy = S.param_req.op == AGV_CAN_OP_WRITE && (st == 0 || st == 3) &&
                      (S.expect_status == 0 || S.expect_status == 3);
    if (racy && st != S.expect_status) {
        /* the state the host saw was not the one the node served it in:
         * the next HEARTBEAT must show that state (0: not ENABLED) */
        S.expect_value_valid = st == 0;
        S.race_pending = true;
        S.race_status = st;
    } else if (st != S.expect_status) {
        fail("PARAM op %d 0x%04x value %g: status %d, want %d", (int)rsp->op, rsp->param,
             (double)S.param_req.value, st, S.expect_status);
        return;
    }
    if (rsp->op == AGV_CAN_OP_WRITE) {
        if (st == 0) {
            S.writes_ok++;
            if (rsp->param == 0x0705) {
                S.cur_timeout_ms = (int)rsp->value;
            }
            if (rsp->param == 0x0304) {
                S.cur_bw = rsp->value;
            }
        } else {
            S.writes_refused++;
        }
    }
    if (rsp->op == AGV_CAN_OP_READ) {
        S.reads++;
    }
    if (S.expect_value_valid && rsp->value != S.expect_value) {
        fail("PARAM 0x%04x reads %.9g, written %.9g", rsp->param, (double)rsp->value,
             (double)S.expect_value);
    }
    if (rsp->op == AGV_CAN_OP_SAVE) {
        /* what a reboot loads: the new image unless the first write tore */
        if (st == 0 || (st == 5 && !S.save_keeps_old)) {
            S.saved_timeout_ms = S.cur_timeout_ms;
            S.saved_bw = S.cur_bw;
        }
        if (st == 0) {
            S.saves_ok++;
        } else if (st == 5) {
            S.saves_torn++;
        } else {
            S.saves_refused++;
        }
    }
    if (rsp->op == AGV_CAN_OP_RESTORE_DEFAULTS && st == 0) {
        S.restores++;
        S.cur_timeout_ms = 100;
        S.cur_bw = 1000.0;
    }
}

static void on_frame(void *ctx, double t, const agv_can_frame_t *frame, bool to_node)
{
    (void)ctx;
    S.t = t;
    uint8_t node = 0;
    agv_msg_code_t code;
    if (agv_can_parse_id(frame->id, &node, &code) != 0 || node != NODE) {
        return;
    }
    if (to_node) {
        (void)sim_telemetry_feed(&S.rx, frame);
        /* what the node takes: its E2E commands with the right length,
         * checked here against the standard's CRC */
        const unsigned crc_byte = code == AGV_MSG_MODE_CMD ? 2u : 7u;
        const uint8_t dlc = code == AGV_MSG_MODE_CMD ? 3u : 8u;
        if ((code == AGV_MSG_MODE_CMD || code == AGV_MSG_TWIST_CMD || code == AGV_MSG_WHEEL_CMD) &&
            frame->dlc == dlc && !crc_ok(frame, crc_byte)) {
            S.bad_crc_taken++;
        }
        return;
    }
    if (code == AGV_MSG_PARAM_RSP) {
        agv_msg_param_t rsp;
        if (agv_decode_param_rsp(frame, &rsp) == 0) {
            on_param_rsp(&rsp);
        }
        return;
    }
    switch (sim_telemetry_feed(&S.tlm, frame)) {
    case AGV_MSG_HEARTBEAT:
        on_heartbeat();
        break;
    case AGV_MSG_BUS_STATUS:
        on_bus_status();
        break;
    case AGV_MSG_DIAG:
        on_diag();
        break;
    case AGV_MSG_ODOM_POSE:
        on_odom();
        break;
    case AGV_MSG_WHEEL_REF:
        on_wheel_ref();
        break;
    default:
        break;
    }
}

/* ---- perfect wheel odometry (Eq 1, forward kinematics, exact arc) ------------------ */

/* One tick of exact arc integration of the forward kinematics (Eq 1) of
 * the wheel angle increments d into pose. Returns the distance. */
static double integrate(double pose[3], const double d[4])
{
    const double c = -(HALF_A + HALF_B);
    const double dx = R_W * (d[0] + d[1] - d[2] - d[3]) / 4.0;
    const double dy = R_W * (d[0] - d[1] - d[2] + d[3]) / 4.0;
    const double dth = R_W * (d[0] + d[1] + d[2] + d[3]) / (4.0 * c);
    const double th0 = pose[2];
    double wx, wy;
    if (fabs(dth) < 1e-9) {
        wx = dx * cos(th0) - dy * sin(th0);
        wy = dx * sin(th0) + dy * cos(th0);
    } else {
        const double th1 = th0 + dth;
        const double s = (sin(th1) - sin(th0)) / dth;
        const double k = (cos(th0) - cos(th1)) / dth;
        wx = dx * s - dy * k;
        wy = dx * k + dy * s;
    }
    pose[0] += wx;
    pose[1] += wy;
    pose[2] = wrap_pi(th0 + dth);
    return hypot(wx, wy);
}

/* Perfect wheel odometry from the plant's true wheel angles, and the same
 * of the motion delayed by the encoder observer's 2 / bw (the stated
 * model: the firmware integrates the observer's speeds, which follow the
 * wheels' with that delay). */
static void ideal_odometry(void)
{
    const sim_plant_t *p = sim_board_plant();
    double d[4];
    for (int i = 0; i < 4; i++) {
        d[i] = p->phi_rad[i] - S.phi_prev[i];
        S.phi_prev[i] = p->phi_rad[i];
    }
    S.distance_m += integrate(S.ideal, d);
    memcpy(S.inc[S.inc_n % 16u], d, sizeof d);
    S.inc_n++;
    const double lag = 2.0 / S.cur_bw / 1e-3; /* ticks */
    const unsigned whole = (unsigned)lag;
    const double frac = lag - (double)whole;
    if (S.inc_n > whole + 2u) {
        const double *a = S.inc[(S.inc_n - 1u - whole) % 16u];
        const double *b = S.inc[(S.inc_n - 2u - whole) % 16u];
        double dd[4];
        for (int i = 0; i < 4; i++) {
            dd[i] = (1.0 - frac) * a[i] + frac * b[i];
        }
        (void)integrate(S.delayed, dd);
    }
}

/* ---- the host's plan ---------------------------------------------------------------- */

static void new_command(void)
{
    S.cmd_wheels = chance(0.1);
    S.cmd_world = !S.cmd_wheels && chance(0.5);
    const double vmax = 0.45;
    if (S.cmd_world) {
        /* towards a waypoint in a 10 m box, as the odometry sees it */
        if (chance(0.3)) {
            S.wp[0] = uni(-5.0, 5.0);
            S.wp[1] = uni(-5.0, 5.0);
        }
        double vx = 0.5 * (S.wp[0] - S.tlm.pose[0]);
        double vy = 0.5 * (S.wp[1] - S.tlm.pose[1]);
        const double v = hypot(vx, vy);
        if (v > vmax) {
            vx *= vmax / v;
            vy *= vmax / v;
        }
        S.cmd[0] = vx;
        S.cmd[1] = vy;
    } else {
        /* body frame: random, but heading home when far out */
        const double far = hypot(S.tlm.pose[0], S.tlm.pose[1]);
        S.cmd[0] = uni(-vmax, vmax) * 0.7;
        S.cmd[1] = uni(-vmax, vmax) * 0.5;
        if (far > 6.0) {
            const double th = S.tlm.pose[2];
            const double hx = -S.tlm.pose[0] / far * 0.3, hy = -S.tlm.pose[1] / far * 0.3;
            S.cmd[0] = cos(th) * hx + sin(th) * hy;
            S.cmd[1] = -sin(th) * hx + cos(th) * hy;
        }
    }
    S.cmd[2] = chance(0.3) ? 0.0 : uni(-0.4, 0.4);
    S.cmd_period_s = chance(0.8) ? 0.02 : 0.05;
    S.segment_until = S.t + uni(1.0, 8.0);
    S.steady_since = S.t;
    S.segment_streamed = true;
}

/* The plant follows a steady command (truth): checked at the end of
 * every steady body-frame segment of 2 s or more with no injected fault in
 * it, nor in the 1.5 s before its end (a flood or a bus-off in the middle
 * of it stops the base by the watchdog, and the ramp back takes time). */
static void check_following(void)
{
    if (S.cmd_world || !S.segment_streamed || S.state != ST_ENABLED || S.t - S.steady_since < 2.0 ||
        any_during(S.steady_since, S.t, 1.5) || S.probe != PROBE_NONE) {
        return;
    }
    const sim_plant_t *p = sim_board_plant();
    sim_plant_truth_t tr;
    sim_plant_truth(p, &tr);
    S.follow_checks++;
    const double ev = hypot(tr.vx_m_s - S.cmd[0], tr.vy_m_s - S.cmd[1]);
    const double ew = fabs(tr.wz_rad_s - S.cmd[2]);
    if (ev > 0.02 || ew > 0.03) {
        fail("not following: command (%.3f, %.3f, %.3f), plant (%.3f, %.3f, %.3f)%s; node "
             "measures (%.3f, %.3f, %.3f), limited_by 0x%x warnings 0x%x", S.cmd[0],
             S.cmd[1], S.cmd[2], tr.vx_m_s, tr.vy_m_s, tr.wz_rad_s, S.cmd_wheels ? " (wheels)" : "",
             S.tlm.twist[0], S.tlm.twist[1], S.tlm.twist[2], S.tlm.limited_by, S.tlm.warnings);
        if (S.verbose) {
            fprintf(stderr, "soak: node took twist (%.4f %.4f %.4f) world %d, wheels (%.3f %.3f %.3f %.3f)\n",
                    S.rx.cmd_twist[0], S.rx.cmd_twist[1], S.rx.cmd_twist[2], (int)S.rx.cmd_world,
                    S.rx.cmd_wheels[0], S.rx.cmd_wheels[1], S.rx.cmd_wheels[2], S.rx.cmd_wheels[3]);
        }
    }
}

static void stream(void)
{
    if (!S.streaming || S.t < S.next_cmd_s - 1e-9) {
        return;
    }
    S.next_cmd_s = S.t + S.cmd_period_s;
    S.last_cmd_sent_s = S.t;
    if (S.cmd_wheels) {
        send_wheels();
    } else {
        send_twist(false);
    }
}

static void param_work(bool enabled)
{
    if (S.param_pending) {
        if (S.t - S.param_sent_s > 0.3) { /* lost (drop, flood, bus-off): again */
            if (++S.param_tries > 20) {
                fail("no PARAM_RSP to op %d 0x%04x after 20 tries", (int)S.param_req.op,
                     S.param_req.param);
                S.param_pending = false;
                return;
            }
            const agv_msg_param_t r = S.param_req;
            send_param(r.op, r.param, r.value, S.expect_status, S.expect_value_valid);
        }
        return;
    }
    if (any_active(S.t, corrupts)) {
        return; /* PARAM_REQ carries no CRC: a flipped bit would be another request */
    }
    S.param_tries = 0;
    const double r = sim_rng_uniform(&S.rng);
    const soak_param_t *p = &k_params[(size_t)(sim_rng_uniform(&S.rng) * N_PARAMS) % N_PARAMS];
    double v = uni(p->lo, p->hi);
    if (p->integer) {
        v = floor(v + 0.5);
    }
    if (p->id == 0x0908) {
        v = chance(0.5) ? 10.0 : 20.0;
    }
    if (r < 0.5) {
        const bool refused = enabled && !p->live;
        send_param(AGV_CAN_OP_WRITE, p->id, (float)v, refused ? 3 : 0, !refused);
    } else if (r < 0.6) {
        send_param(AGV_CAN_OP_WRITE, p->id, (float)(p->hi * 1e6 + 1e6), 2, false);
    } else if (r < 0.65) {
        send_param(AGV_CAN_OP_WRITE, 0x7E7E, 1.0f, 1, false);
    } else if (r < 0.7) {
        send_param(AGV_CAN_OP_WRITE, p->id, NAN, 6, false);
    } else if (r < 0.85 || enabled) {
        send_param(AGV_CAN_OP_READ, p->id, 0.0f, 0, false);
    } else if (r < 0.97) {
        sim_board_stats_t st;
        sim_board_stats(&st);
        if (chance(0.15)) {
            char spec[32];
            S.save_keeps_old = chance(0.5);
            snprintf(spec, sizeof spec, "nv-tear:%d", (int)st.nv_writes + (S.save_keeps_old ? 1 : 2));
            inject(spec, S.t, 0.0, 0, 0, false, false);
            send_param(AGV_CAN_OP_SAVE, 0, 0.0f, 5, false);
        } else {
            S.save_keeps_old = false;
            send_param(AGV_CAN_OP_SAVE, 0, 0.0f, 0, false);
        }
    } else {
        send_param(AGV_CAN_OP_RESTORE_DEFAULTS, 0, 0.0f, 0, false);
    }
}

static void start_drive(void)
{
    S.phase = P_DRIVE;
    S.phase_until = S.t + uni(10.0, 90.0);
    S.streaming = true;
    new_command();
}

static void probe_tick(void)
{
    switch (S.probe) {
    case PROBE_NONE:
        if (S.t < S.next_wrap_s - 3.0) {
            return;
        }
        if (S.state == ST_ENABLED && S.phase == P_DRIVE && !S.param_pending &&
            !any_active(S.t, NULL) && S.t < S.next_wrap_s - 2.5) {
            S.probe = PROBE_HOLD;
            S.probe_wrap_s = S.next_wrap_s;
            S.probe_busoff = (S.wrap_index & 1) != 0;
            S.probe_stop_s = S.next_wrap_s - 0.04 - uni(0.0, 0.1);
            S.probe_seen_expiry = false;
            S.probe_odom_frames = 0;
            S.cmd_world = false;
            S.cmd_wheels = false;
            S.cmd[0] = 0.2;
            S.cmd[1] = 0.0;
            S.cmd[2] = 0.0;
            S.cmd_period_s = 0.02;
            S.steady_since = S.t;
            S.reject_sent_s = S.probe_busoff ? 0.0 : -1.0; /* the bus-off costs rejects too */
            S.streaming = true;
        } else if (S.t >= S.next_wrap_s - 2.5) {
            S.probes_skipped++;
            S.next_wrap_s += WRAP_S;
            S.wrap_index++;
        }
        return;
    case PROBE_HOLD:
        S.segment_until = S.t + 1.0; /* hold the command */
        if (S.reject_sent_s < 0.0 && S.t >= S.probe_wrap_s - 0.9) {
            send_twist(true); /* one bad CRC: CMD_REJECTED for 1 s across the wrap */
            S.reject_sent_s = S.t;
        }
        if (S.probe_busoff && S.t >= S.probe_stop_s) {
            char spec[48];
            snprintf(spec, sizeof spec, "bus-off@%.4f+0.02", S.t + 0.001);
            inject(spec, S.t + 0.001, 0.02, 0, 0, false, true);
            S.odom_gap_start = S.last_odom_s;
            S.probe = PROBE_SILENT;
        } else if (!S.probe_busoff && S.t >= S.probe_stop_s) {
            S.probe_ref_w1 = S.tlm.w_ref[0];
            S.probe_last_cmd_s = S.last_cmd_sent_s;
            S.streaming = false;
            S.probe = PROBE_SILENT;
        }
        return;
    case PROBE_SILENT:
        if (S.probe_busoff && S.odom_gap_start > 0.0 && S.last_odom_s > S.probe_stop_s + 0.002) {
            const double gap = S.last_odom_s - S.odom_gap_start;
            S.busoff_gap_min = fmin(S.busoff_gap_min, gap);
            S.busoff_gap_max = fmax(S.busoff_gap_max, gap);
            /* 100 ms to the retry, +- one ODOM_POSE period */
            if (gap < 0.085 || gap > 0.13) {
                fail("bus-off recovery across the clock wrap at %.3f s: telemetry gap %.4f s",
                     S.probe_wrap_s, gap);
            }
            S.odom_gap_start = -1.0;
        }
        if (S.t >= S.reject_sent_s + 1.25 && S.reject_sent_s > 0.0) {
            if (S.tlm.warnings & AGV_WARN_CMD_REJECTED && S.hb_t > S.reject_sent_s + 1.15) {
                fail("CMD_REJECTED still set %.2f s after the one reject (clock wrap at %.3f s)",
                     S.hb_t - S.reject_sent_s, S.probe_wrap_s);
            }
            S.reject_sent_s = 0.0;
        }
        if (S.t < S.probe_wrap_s + 1.5) {
            return;
        }
        if (S.probe_busoff) {
            S.probes_busoff++;
        } else {
            S.probes_wd++;
            if (!S.probe_seen_expiry) {
                fail("watchdog across the clock wrap at %.3f s: never stopped", S.probe_wrap_s);
            }
            if (abs(S.probe_odom_frames - 200) > 1) {
                fail("%d ODOM_POSE frames in the 2 s around the clock wrap, want 200",
                     S.probe_odom_frames);
            }
        }
        S.wraps_crossed++;
        S.probe = PROBE_NONE;
        S.next_wrap_s += WRAP_S;
        S.wrap_index++;
        S.streaming = true;
        new_command();
        return;
    }
}

static void host_tick(void)
{
    const bool enabled = S.state == ST_ENABLED;
    if (S.probe != PROBE_NONE || S.t >= S.next_wrap_s - 3.0) {
        probe_tick();
        if (S.probe != PROBE_NONE) {
            stream();
            return;
        }
    }
    if (S.state == ST_FAULT && S.phase != P_RECOVER && S.phase != P_AFTER_RESET) {
        S.phase = P_RECOVER;
        S.streaming = false;
        S.recover_since = S.t;
        S.clear_at = S.t + 0.3;
    }
    switch (S.phase) {
    case P_WAIT:
        if (S.state == ST_IDLE) {
            S.phase = P_IDLE_WORK;
            S.idle_ops_left = (int)uni(0.0, 6.0);
        }
        break;
    case P_IDLE_WORK:
        if (S.idle_ops_left > 0 || S.param_pending) {
            if (!S.param_pending) {
                S.idle_ops_left--;
            }
            param_work(false);
        } else {
            send_mode(AGV_CAN_MODE_ENABLE);
            S.phase = P_ENABLING;
            S.phase_until = S.t + 0.5;
            S.enable_tries = 1;
        }
        break;
    case P_ENABLING:
        if (enabled) {
            S.enables++;
            start_drive();
        } else if (S.t > S.phase_until) {
            if (++S.enable_tries > 4) {
                fail("not ENABLED after 4 enables (state %d, faults 0x%04x)", S.state, S.tlm.faults);
                S.phase = P_WAIT;
            } else {
                send_mode(AGV_CAN_MODE_ENABLE);
                S.phase_until = S.t + 0.5;
            }
        }
        break;
    case P_DRIVE:
        if (!enabled) {
            /* a state change on its way (FAULT is handled above) */
            if (S.state == ST_IDLE && S.t - S.idle_since > 1.0) {
                fail("left ENABLED for IDLE without a disable");
                S.phase = P_IDLE_WORK;
            }
            break;
        }
        S.idle_since = S.t;
        if (S.t >= S.segment_until) {
            check_following();
            if (chance(0.15)) {
                S.streaming = false; /* a pause: the watchdog stops the base */
                S.segment_streamed = false;
                S.segment_until = S.t + uni(0.2, 2.0);
            } else {
                S.streaming = true;
                new_command();
            }
        }
        if (chance(0.002)) {
            param_work(true);
        } else if (S.param_pending) {
            param_work(true);
        }
        if (S.t >= S.phase_until && !S.param_pending) {
            S.streaming = false;
            send_mode(AGV_CAN_MODE_DISABLE);
            S.phase = P_WAIT;
        }
        break;
    case P_RECOVER:
        if (S.state == ST_IDLE) {
            S.recoveries++;
            S.phase = P_IDLE_WORK;
            S.idle_ops_left = 0;
            break;
        }
        if (any_active(S.t, holds)) {
            S.clear_at = S.t + 0.3;
            S.recover_since = S.t;
        } else if (S.t >= S.clear_at) {
            send_mode(AGV_CAN_MODE_CLEAR_FAULTS);
            S.clear_at = S.t + 0.5;
        }
        if (S.t - S.recover_since > 3.0) {
            fail("stuck in FAULT 0x%04x for 3 s with no fault injected", S.tlm.faults);
            S.recover_since = S.t;
        }
        break;
    case P_AFTER_RESET:
        /* the host does not know yet: it streams on for a second */
        S.streaming = true;
        if (S.t > S.reset_boot_s + 2.0) {
            const sim_plant_t *p = sim_board_plant();
            sim_plant_truth_t tr;
            sim_plant_truth(p, &tr);
            if (hypot(tr.vx_m_s, tr.vy_m_s) > 0.005 || fabs(tr.wz_rad_s) > 0.01) {
                fail("after the reset: the base moves (%.3f m/s, %.3f rad/s) without an enable",
                     hypot(tr.vx_m_s, tr.vy_m_s), tr.wz_rad_s);
            }
            const bool ok = S.state == ST_IDLE && (S.tlm.warnings & AGV_WARN_RESET_CAUSE) &&
                            S.tlm.faults == 0u;
            if (!ok && !any_active(S.t, holds)) {
                fail("after the reset: state %d warnings 0x%04x faults 0x%04x", S.state,
                     S.tlm.warnings, S.tlm.faults);
            }
            for (int i = 0; i < 4; i++) {
                if (fabs(S.tlm.v[i]) > 1e-6) {
                    fail("after the reset: motor %d driven (%.2f V)", i + 1, S.tlm.v[i]);
                }
            }
            S.reboots_verified++;
            S.streaming = false;
            S.phase = S.state == ST_FAULT ? P_RECOVER : P_IDLE_WORK;
            S.recover_since = S.t;
            S.clear_at = S.t + 0.3;
            S.idle_ops_left = 0;
        }
        break;
    }
    stream();
}

static void on_tick(void *ctx, double t)
{
    (void)ctx;
    S.t = t;
    ideal_odometry();
    /* a reboot: the node's clock, odometry and counters start afresh */
    sim_board_stats_t st;
    sim_board_stats(&st);
    const uint64_t boots = 1u + st.resets_watchdog + st.resets_brownout;
    if (boots != S.boots_seen) {
        S.boots_seen = boots;
        S.boot_s = t;
        S.next_wrap_s = t - 0.001 + WRAP_S; /* hal_init a tick before this one */
        S.ideal_anchor = true;
        S.anchor_after_s = t + 0.5;
        memset(S.prev_rej, 0, sizeof S.prev_rej);
        S.bad_crc_taken = 0u;
        S.busoffs_injected = 0u;
        S.hb_counter = -1;
        S.faults_seen = 0u;
        S.param_pending = false;
        S.cur_timeout_ms = S.saved_timeout_ms; /* the stored values come back */
        S.cur_bw = S.saved_bw;
        if (boots > 1u) {
            S.phase = P_AFTER_RESET;
            S.reset_boot_s = t;
            S.probe = PROBE_NONE;
            S.state = ST_BOOT;
        }
    }
    if (t < FIRST_ACTION_S) {
        return;
    }
    /* no stuck node or bus: a HEARTBEAT at least every second, except
     * while an injected fault may cost telemetry (and just after a boot) */
    if (t - S.hb_t > 1.0 && t - S.boot_s > 1.0 && !any_active(t, loses)) {
        if (t - S.silence_reported_s > 1.0) {
            fail("no HEARTBEAT for %.2f s, no telemetry loss injected", t - S.hb_t);
        }
        S.silence_reported_s = t;
    }
    if (t >= S.next_fault_s) {
        if (!near_wrap(t, 6.0) && S.probe == PROBE_NONE) {
            schedule_fault();
        }
        S.next_fault_s = t + 2.0 - (S.fault_mean_s - 2.0) * log(1.0 - sim_rng_uniform(&S.rng) * 0.999);
    }
    judge_required();
    host_tick();
}

/* ---- main ---------------------------------------------------------------------------- */

static void usage(void)
{
    fputs("usage: agv_soak [--hours H] [--seed N] [--integrator fast|reference] [--substep-us US]\n"
          "                [--reset-phase-min M] [--fault-mean-s S] [-v]\n"
          "  the firmware on the simulated board, lock-step, with a random host and random\n"
          "  faults (docs/simulation.md, Soak); prints its figures, exit 1 on any failure\n",
          stderr);
}

static int parse(int argc, char **argv)
{
    static const struct option opts[] = {{"hours", required_argument, NULL, 'H'},
                                         {"seed", required_argument, NULL, 's'},
                                         {"substep-us", required_argument, NULL, 'u'},
                                         {"integrator", required_argument, NULL, 'i'},
                                         {"reset-phase-min", required_argument, NULL, 'r'},
                                         {"fault-mean-s", required_argument, NULL, 'f'},
                                         {"help", no_argument, NULL, 'h'},
                                         {NULL, 0, NULL, 0}};
    S.hours = 24.5;
    S.seed = 1;
    S.substep_s = 0.0; /* the fast integrator's own 1 ms sub-step */
    S.integrator = SIM_INTEGRATOR_FAST;
    S.reset_phase_s = 1200.0;
    S.fault_mean_s = 30.0;
    int o;
    while ((o = getopt_long(argc, argv, "hv", opts, NULL)) != -1) {
        switch (o) {
        case 'H': S.hours = atof(optarg); break;
        case 's': S.seed = strtoull(optarg, NULL, 0); break;
        case 'u': S.substep_s = atof(optarg) * 1e-6; break;
        case 'i':
            if (strcmp(optarg, "fast") != 0 && strcmp(optarg, "reference") != 0) {
                usage();
                return 2;
            }
            S.integrator = strcmp(optarg, "reference") == 0 ? SIM_INTEGRATOR_REFERENCE
                                                            : SIM_INTEGRATOR_FAST;
            break;
        case 'r': S.reset_phase_s = atof(optarg) * 60.0; break;
        case 'f': S.fault_mean_s = atof(optarg); break;
        case 'v': S.verbose = true; break;
        default: usage(); return 2;
        }
    }
    if (!(S.hours > 0.0) || !(S.substep_s >= 0.0 && S.substep_s <= 1e-3) || S.reset_phase_s < 0.0 ||
        !(S.fault_mean_s > 2.0)) {
        usage();
        return 2;
    }
    return 0;
}

static void report(double wall_s)
{
    const double sim_s = sim_board_time_s();
    sim_board_stats_t st;
    sim_board_stats(&st);
    printf("soak: %.2f simulated h in %.0f s wall (%.0f x real time), seed %llu, plant: %s "
           "integrator, sub-step %.0f us\n",
           sim_s / 3600.0, wall_s, sim_s / wall_s, (unsigned long long)S.seed,
           S.integrator == SIM_INTEGRATOR_FAST ? "fast" : "reference", S.plant_substep_s * 1e6);
    printf("soak: %llu ticks, %d clock wraps crossed with a probe (%d watchdog, %d bus-off), %d skipped\n",
           (unsigned long long)st.ticks, S.wraps_crossed, S.probes_wd, S.probes_busoff,
           S.probes_skipped);
    if (S.probes_wd > 0) {
        printf("soak: watchdog stop across the wraps after %.4f .. %.4f s\n", S.wd_delay_min,
               S.wd_delay_max);
    }
    if (S.probes_busoff > 0) {
        printf("soak: bus-off gap across the wraps %.4f .. %.4f s\n", S.busoff_gap_min,
               S.busoff_gap_max);
    }
    printf("soak: host sent %llu twists, %llu wheel commands, %llu mode, %llu param requests; "
           "%llu enables, %llu e-stops\n",
           (unsigned long long)S.twists_sent, (unsigned long long)S.wheels_sent,
           (unsigned long long)S.modes_sent, (unsigned long long)S.params_sent,
           (unsigned long long)S.enables, (unsigned long long)S.estops_sent);
    printf("soak: params: %llu writes ok, %llu refused as expected, %llu reads, %llu saves, "
           "%llu torn saves reported, %llu refused, %llu restores\n",
           (unsigned long long)S.writes_ok, (unsigned long long)S.writes_refused,
           (unsigned long long)S.reads, (unsigned long long)S.saves_ok,
           (unsigned long long)S.saves_torn, (unsigned long long)S.saves_refused,
           (unsigned long long)S.restores);
    printf("soak: faults injected:");
    for (int k = 0; k < SIM_FAULT_KIND_COUNT; k++) {
        if (S.injected_by_kind[k]) {
            printf(" %s %llu", sim_fault_kind_name((sim_fault_kind_t)k), (unsigned long long)S.injected_by_kind[k]);
        }
    }
    printf("\nsoak: faults latched:");
    for (unsigned b = 0; b < 16; b++) {
        if (S.fault_latched[b]) {
            const char *n = agv_status_name(AGV_STATUS_FAULT, b);
            printf(" %s %llu", n ? n : "?", (unsigned long long)S.fault_latched[b]);
        }
    }
    printf("\nsoak: %llu recoveries (clear + enable), %llu resets (%llu watchdog, %llu brown-out), "
           "%llu reboots verified safe, %llu following checks\n",
           (unsigned long long)S.recoveries,
           (unsigned long long)(st.resets_watchdog + st.resets_brownout),
           (unsigned long long)st.resets_watchdog, (unsigned long long)st.resets_brownout,
           (unsigned long long)S.reboots_verified, (unsigned long long)S.follow_checks);
    static const char *const cn[8] = {"bus_off_count", "rej_crc", "rej_counter", "rej_dlc",
                                      "rej_range", "cmd_timeouts", "tx_dropped", "rx_overflow"};
    printf("soak: counters (last value, since the last boot; when one first reached 255):");
    for (int k = 0; k < 8; k++) {
        printf(" %s %lu", cn[k], S.prev_rej[k]);
        if (S.sat_s[k] >= 0.0) {
            printf(" (255 at %.2f h)", S.sat_s[k] / 3600.0);
        }
    }
    printf("\nsoak: bad-CRC commands taken %llu, bus-offs injected %llu\n",
           (unsigned long long)S.bad_crc_taken, (unsigned long long)S.busoffs_injected);
    printf("soak: odometry over %.2f km: ODOM_POSE vs perfect wheel odometry max %.2f mm, "
           "%.2g rad (bound 3 mm + 0.53 mm x sqrt(m since the anchor): %.1f mm over the whole "
           "run), %.2f mm from the same delayed by the observer's 2 / bw; %llu re-anchors after "
           "faults that upset it (largest offset then %.1f mm); perfect wheel odometry vs the "
           "plant (slip, faults included) max %.1f mm\n",
           S.distance_m / 1000.0, S.max_err_fw * 1e3, S.max_err_th,
           ODOM_BOUND(S.distance_m) * 1e3, S.max_err_delay * 1e3, (unsigned long long)S.reanchors,
           S.max_jump * 1e3, S.max_err_slip * 1e3);
    printf("soak: HEARTBEATs %llu, largest ODOM_POSE gap outside injected losses %.1f ms\n",
           (unsigned long long)S.hb_seen, S.max_odom_gap * 1e3);
    for (int k = 0; k < S.n_fail; k++) {
        printf("soak: FAIL %s\n", S.fails[k]);
    }
    const int need_wraps = (int)floor((S.hours * 3600.0 - S.reset_phase_s) / WRAP_S) - 1;
    if (S.wraps_crossed < need_wraps) {
        printf("soak: FAIL only %d clock wraps probed, want %d\n", S.wraps_crossed, need_wraps);
        S.fail_count++;
    }
    printf("soak: %s, %llu failures\n", S.fail_count == 0 ? "PASS" : "FAIL",
           (unsigned long long)S.fail_count);
}

int main(int argc, char **argv)
{
    const int prc = parse(argc, argv);
    if (prc != 0) {
        return prc;
    }
    sim_faults_init(&S.faults, S.seed ^ 0xC0FFEEull);
    sim_rng_seed(&S.rng, S.seed ^ 0x50A4ull);
    sim_telemetry_init(&S.tlm, NODE);
    sim_telemetry_init(&S.rx, NODE);
    S.end_s = S.hours * 3600.0;
    S.hb_counter = -1;
    S.next_fault_s = 5.0;
    S.host_estop_s = -1e9;
    S.wd_delay_min = S.busoff_gap_min = 1e9;
    S.last_busoff_end_s = S.last_flood_end_s = S.last_timing_end_s = -1e9;
    S.cur_timeout_ms = S.saved_timeout_ms = 100;
    S.cur_bw = S.saved_bw = 1000.0;
    for (int k = 0; k < 8; k++) {
        S.sat_s[k] = -1.0;
    }
    for (unsigned b = 0; b < 16; b++) {
        S.last_fault_bit_s[b] = -1e9;
    }

    static uint8_t image[AGV_PARAM_STORE_CAPACITY];
    agv_params_t params;
    agv_params_load_preset(&params, AGV_PRESET_DEFAULT);
    params.node_id = (float)NODE;
    const int len = agv_param_store_encode(&params, 1u, image, sizeof image);
    sim_board_config_t cfg;
    memset(&cfg, 0, sizeof cfg);
    if (sim_plant_params_from_preset(&cfg.plant, SIM_PRESET_DEFAULT) != 0 || len <= 0) {
        return 1;
    }
    cfg.plant.max_substep_s = S.substep_s;
    cfg.plant.integrator = S.integrator;
    S.plant_substep_s = S.substep_s > 0.0 ? S.substep_s
                        : S.integrator == SIM_INTEGRATOR_FAST ? SIM_FAST_SUBSTEP_S
                                                              : SIM_DEFAULT_SUBSTEP_S;
    cfg.plant.seed = S.seed;
    cfg.lockstep = true;
    cfg.duration_s = S.end_s;
    cfg.faults = &S.faults;
    cfg.nv_initial = image;
    cfg.nv_initial_len = (uint32_t)len;
    if (sim_board_configure(&cfg) != 0) {
        return 1;
    }
    sim_board_set_tick_hook(on_tick, NULL);
    sim_board_set_frame_observer(on_frame, NULL);
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    (void)sim_board_run();
    clock_gettime(CLOCK_MONOTONIC, &t1);
    sim_board_shutdown();
    report((double)(t1.tv_sec - t0.tv_sec) + (double)(t1.tv_nsec - t0.tv_nsec) * 1e-9);
    return S.fail_count == 0 ? 0 : 1;
}
