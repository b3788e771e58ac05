/*
 * Executed instructions per control tick on Cortex-M4F, counted exactly
 * under qemu-system-arm -M netduinoplus2 -icount shift=0.
 *
 * Counting method: with -icount shift=0 the virtual clock advances 1 ns per
 * executed guest instruction, and QEMU 7.2's STM32F405 clocks TIM2 at
 * 1 GHz, so with PSC = 0 TIM2->CNT advances once per instruction (a QEMU
 * model detail, not true on silicon, where CNT counts timer clocks). I/O
 * reads end a translation block under icount, so a read sees the exact
 * count. A window is "read CNT, run code, read CNT"; the count of an empty
 * window (the read itself) is subtracted. The calibration below checks the
 * method against straight-line blocks of N NOPs and a counted loop, and
 * the image fails (exit 1) if any of them is off by more than 2.
 *
 * Representative busy tick (public core APIs only):
 *   decode  : parse id, find the descriptor, E2E fields + check (CRC-8,
 *             alive counter), decode one TWIST_CMD frame;
 *   control : build the control input, agv_control_step() on the default
 *             preset, all four wheels enabled and moving (encoders, FK,
 *             slip, odometry, saturation, ramp, IK, 4 PIDs + feed-forward,
 *             estimator, body force are inside);
 *   encode  : pack one WHEEL_SPEED telemetry frame.
 * The wheels follow the reference through a first-order lag (20 ms) that
 * feeds back encoder counts and armature currents; the command alternates
 * between two twists every 250 ticks, so the measured ticks include ramping
 * and steady ones. Optionally also the whole CAN node (agv_node_step with
 * one TWIST_CMD per tick and its telemetry schedule).
 *
 * Build with -DBENCH_PROFILE for the profiling image: a short warm-up, then
 * exactly one full tick between bench_profile_begin() and
 * bench_profile_end(), for tests/target/bench/profile.py to attribute every
 * instruction of that tick to a function from a -singlestep trace.
 */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "agv/can_protocol.h"
#include "agv/control.h"
#include "agv/node.h"
#include "agv/params.h"

#ifndef BENCH_OPT
#define BENCH_OPT "?"
#endif

/* ---- instruction counter (TIM2) ------------------------------------------ */
#define REG32(addr) (*(volatile uint32_t *)(uintptr_t)(addr))
#define RCC_APB1ENR REG32(0x40023840u)
#define TIM2_CR1 REG32(0x40000000u)
#define TIM2_EGR REG32(0x40000014u)
#define TIM2_CNT REG32(0x40000024u)
#define TIM2_PSC REG32(0x40000028u)
#define TIM2_ARR REG32(0x4000002Cu)

#define BARRIER() __asm__ volatile("" ::: "memory")

static inline __attribute__((always_inline, unused)) uint32_t count_now(void)
{
    BARRIER();
    const uint32_t v = TIM2_CNT;
    BARRIER();
    return v;
}

static __attribute__((unused)) void counter_start(void)
{
    RCC_APB1ENR |= 1u;     /* TIM2EN (a placeholder register in QEMU) */
    TIM2_CR1 = 0u;
    TIM2_PSC = 0u;
    TIM2_ARR = 0xFFFFFFFFu;
    TIM2_EGR = 1u;         /* UG: load PSC now */
    TIM2_CR1 = 1u;         /* CEN */
}

#ifndef BENCH_PROFILE
/* ---- calibration ------------------------------------------------------------ */
#define STR_(x) #x
#define STR(x) STR_(x)

static uint32_t g_overhead; /* count of an empty window */

static __attribute__((noinline)) uint32_t window_empty(void)
{
    const uint32_t t0 = count_now();
    const uint32_t t1 = count_now();
    return t1 - t0;
}

#define NOP_WINDOW(n)                                                  \
    static __attribute__((noinline)) uint32_t window_nops_##n(void)    \
    {                                                                  \
        const uint32_t t0 = count_now();                               \
        __asm__ volatile(".rept " STR(n) "\n\tnop\n\t.endr" ::: "memory"); \
        const uint32_t t1 = count_now();                               \
        return t1 - t0;                                                \
    }
NOP_WINDOW(1)
NOP_WINDOW(10)
NOP_WINDOW(100)
NOP_WINDOW(1000)

/* mov + k x (subs, bne): 1 + 2k instructions. */
static __attribute__((noinline)) uint32_t window_loop(uint32_t k)
{
    const uint32_t t0 = count_now();
    __asm__ volatile("mov r0, %0\n"
                     "1: subs r0, r0, #1\n"
                     "bne 1b\n"
                     :
                     : "r"(k)
                     : "r0", "cc", "memory");
    const uint32_t t1 = count_now();
    return t1 - t0;
}

static bool calibrate(void)
{
    bool ok = true;
    g_overhead = window_empty();
    for (int i = 0; i < 9; i++) {
        if (window_empty() != g_overhead) {
            ok = false; /* the empty window must be deterministic */
        }
    }
    struct {
        const char *name;
        uint32_t expected;
        uint32_t measured;
    } c[] = {
        {"1 nop", 1u, window_nops_1() - g_overhead},
        {"10 nop", 10u, window_nops_10() - g_overhead},
        {"100 nop", 100u, window_nops_100() - g_overhead},
        {"1000 nop", 1000u, window_nops_1000() - g_overhead},
        {"loop 2*500+1", 1001u, window_loop(500u) - g_overhead},
        {"loop 2*5000+1", 10001u, window_loop(5000u) - g_overhead},
    };
    printf("bench-target [%s]: calibration (empty window %lu):", BENCH_OPT,
           (unsigned long)g_overhead);
    for (size_t i = 0; i < sizeof c / sizeof c[0]; i++) {
        const int32_t err = (int32_t)(c[i].measured - c[i].expected);
        printf(" %s=%lu", c[i].name, (unsigned long)c[i].measured);
        if (err > 2 || err < -2) {
            ok = false;
        }
    }
    printf(" -> %s\n", ok ? "OK (each within +-2)" : "FAILED");
    return ok;
}
#endif /* !BENCH_PROFILE */

/* ---- synthetic plant ---------------------------------------------------------- */
#define NODE_ID 1u
#define PLANT_TAU_S 0.02f

typedef struct {
    float w_rad_s[AGV_WHEEL_COUNT];
    int32_t counts[AGV_WHEEL_COUNT];
    float frac[AGV_WHEEL_COUNT];
    float current_a[AGV_WHEEL_COUNT];
    float counts_per_rad;
    float r_ohm;
    float ke;
} plant_t;

static void plant_init(plant_t *p, const agv_params_t *prm)
{
    memset(p, 0, sizeof *p);
    p->counts_per_rad = prm->enc_counts_per_rev * prm->gear_ratio / 6.2831853f;
    p->r_ohm = prm->motor_r_ohm;
    p->ke = prm->motor_ke_v_s_rad;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        p->counts[i] = 1000 * i; /* arbitrary, distinct start counts */
    }
}

/* Wheels lag the reference; counts integrate the speed; current from the
 * armature equation at steady state, clamped. */
static void plant_step(plant_t *p, const float w_ref[AGV_WHEEL_COUNT],
                       const float volt[AGV_WHEEL_COUNT], float dt)
{
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        p->w_rad_s[i] += (w_ref[i] - p->w_rad_s[i]) * (dt / PLANT_TAU_S);
        const float dc = p->w_rad_s[i] * p->counts_per_rad * dt + p->frac[i];
        const float whole = floorf(dc);
        p->frac[i] = dc - whole;
        p->counts[i] += (int32_t)whole;
        const float ia = (volt[i] - p->ke * p->w_rad_s[i]) / p->r_ohm;
        p->current_a[i] = fmaxf(-60.0f, fminf(60.0f, ia));
    }
}

/* ---- the measured parts -------------------------------------------------------- */
typedef struct {
    agv_params_t params;
    agv_control_config_t cfg;
    agv_control_state_t st;
    agv_control_input_t in;
    agv_control_output_t out;
    agv_e2e_rx_state_t e2e;
    plant_t plant;
    agv_can_frame_t rx;
    agv_can_frame_t tx;
    agv_msg_twist_cmd_t cmd;
    int decode_rc;
    int encode_rc;
} bench_t;

static bench_t g_b;

/* The node's receive path of a TWIST_CMD (src/node_commands.c, handle_twist):
 * id, length, E2E and decode in agv_can_rx_twist_cmd. */
static __attribute__((noinline)) void part_decode(bench_t *b)
{
    const agv_twist_rx_opts_t opts = {
        .node = (uint8_t)NODE_ID,
        .window = AGV_E2E_WINDOW_DEFAULT,
        .e2e_enabled = true,
        .resync = false,
    };
    const agv_twist_rx_result_t r = agv_can_rx_twist_cmd(&b->rx, &b->e2e, opts, &b->cmd);
    b->decode_rc = r == AGV_TWIST_RX_TAKEN ? 0 : -(int)r;
}

static __attribute__((noinline)) void part_control(bench_t *b)
{
    agv_control_input_t *in = &b->in;
    in->kind = b->cmd.world_frame ? AGV_CMD_TWIST_WORLD : AGV_CMD_TWIST_BODY;
    in->twist.vx_m_s = b->cmd.vx_m_s;
    in->twist.vy_m_s = b->cmd.vy_m_s;
    in->twist.wz_rad_s = b->cmd.wz_rad_s;
    in->cmd_new = b->decode_rc == 0; /* a fresh sample on every decoded frame */
    in->outputs_enabled = true;
    in->stopping = false;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        in->encoder_counts[i] = (uint32_t)b->plant.counts[i] & 0xFFFFu; /* 16-bit timers */
        in->current_a[i] = b->plant.current_a[i];
    }
    in->supply_v = 24.0f;
    agv_control_step(&b->st, &b->cfg, in, &b->out);
}

static __attribute__((noinline)) void part_encode(bench_t *b)
{
    agv_msg_wheel_speeds_t m;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        m.w_rad_s[i] = b->out.wheel_rad_s[i];
    }
    b->encode_rc = agv_encode_wheel_speed(&m, (uint8_t)NODE_ID, &b->tx);
}

/* The command the host would send on tick k (built outside the windows). */
static void host_command(uint32_t k, agv_can_frame_t *f)
{
    agv_msg_twist_cmd_t c;
    memset(&c, 0, sizeof c);
    if ((k / 250u) % 2u == 0u) {
        c.vx_m_s = 0.40f;
        c.vy_m_s = 0.20f;
        c.wz_rad_s = 0.30f;
    } else {
        c.vx_m_s = -0.20f;
        c.vy_m_s = 0.30f;
        c.wz_rad_s = -0.50f;
    }
    c.counter = (uint8_t)k;
    c.world_frame = false;
    (void)agv_encode_twist_cmd(&c, (uint8_t)NODE_ID, f);
}

static int bench_setup(bench_t *b)
{
    memset(b, 0, sizeof *b);
    agv_params_load_preset(&b->params, AGV_PRESET_DEFAULT);
    if (agv_control_config_from_params(&b->cfg, &b->params) != 0) {
        printf("bench-target: agv_control_config_from_params failed\n");
        return -1;
    }
    agv_control_reset(&b->st);
    agv_e2e_reset(&b->e2e);
    plant_init(&b->plant, &b->params);
    return 0;
}

static uint32_t g_errors;

/* FNV-1a over the bit patterns of every tick's outputs (printed after the
 * run): an optimisation that keeps the behaviour keeps this number. */
static uint32_t g_out_hash = 2166136261u;

static void hash_floats(const float *x, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        uint32_t u;
        memcpy(&u, &x[i], sizeof u);
        for (int k = 0; k < 4; k++) {
            g_out_hash = (g_out_hash ^ ((u >> (8 * k)) & 0xFFu)) * 16777619u;
        }
    }
}

static void hash_outputs(const agv_control_output_t *o)
{
    hash_floats(o->voltage_v, AGV_WHEEL_COUNT);
    hash_floats(o->duty, AGV_WHEEL_COUNT);
    hash_floats(o->wheel_ref_rad_s, AGV_WHEEL_COUNT);
    hash_floats(o->wheel_rad_s, AGV_WHEEL_COUNT);
    const float v[] = {o->twist_ref.vx_m_s, o->twist_ref.vy_m_s, o->twist_ref.wz_rad_s,
                       o->twist_meas.vx_m_s, o->twist_meas.vy_m_s, o->twist_meas.wz_rad_s,
                       o->pose.x_m, o->pose.y_m, o->pose.theta_rad,
                       o->force.fx_n, o->force.fy_n, o->force.mz_nm,
                       o->slip_residual_rad_s, (float)o->limited_by,
                       (float)o->torques.overdrive_mask, o->payload.mass_kg,
                       o->payload.yaw_inertia_kg_m2, o->payload.rolling_force_n,
                       o->payload.viscous_nm_s_rad};
    hash_floats(v, sizeof v / sizeof v[0]);
    hash_floats(o->torques.tau_c_nm, AGV_WHEEL_COUNT);
    hash_floats(o->torques.tau_f_nm, AGV_WHEEL_COUNT);
    hash_floats(o->torques.tau_d_nm, AGV_WHEEL_COUNT);
    hash_floats(o->torques.traction_margin, AGV_WHEEL_COUNT);
}

static void after_tick(bench_t *b, uint32_t k)
{
    hash_outputs(&b->out);
    if (b->decode_rc != 0 || b->encode_rc < 0) {
        if (g_errors < 5u) {
            printf("bench-target: tick %lu: decode %d encode %d\n", (unsigned long)k,
                   b->decode_rc, b->encode_rc);
        }
        g_errors++;
    }
    plant_step(&b->plant, b->out.wheel_ref_rad_s, b->out.voltage_v, b->cfg.dt_s);
}

/* ---- statistics ------------------------------------------------------------------ */
#define WARMUP_TICKS 1000u
#define MEASURED_TICKS 1000u

typedef struct {
    uint32_t min;
    uint32_t median;
    uint32_t max;
    uint32_t mean;
} stats_t;

static uint32_t g_sort[MEASURED_TICKS];

static __attribute__((unused)) stats_t stats_of(const uint32_t *v, size_t n)
{
    memcpy(g_sort, v, n * sizeof v[0]);
    for (size_t i = 1; i < n; i++) { /* insertion sort: n is small */
        const uint32_t x = g_sort[i];
        size_t j = i;
        while (j > 0u && g_sort[j - 1u] > x) {
            g_sort[j] = g_sort[j - 1u];
            j--;
        }
        g_sort[j] = x;
    }
    uint64_t sum = 0;
    for (size_t i = 0; i < n; i++) {
        sum += v[i];
    }
    /* Median of an even count: the lower middle value (an actual tick). */
    const stats_t s = {g_sort[0], g_sort[(n - 1u) / 2u], g_sort[n - 1u],
                       (uint32_t)((sum + n / 2u) / n)};
    return s;
}

static __attribute__((unused)) void print_stats(const char *what, stats_t s)
{
    printf("bench-target [%s]: %-34s min %6lu  median %6lu  max %6lu  mean %6lu\n",
           BENCH_OPT, what, (unsigned long)s.min, (unsigned long)s.median,
           (unsigned long)s.max, (unsigned long)s.mean);
}

#ifdef BENCH_PROFILE
/* Markers for profile.py: the traced tick runs between these two calls. */
void bench_profile_begin(void);
void bench_profile_end(void);
__attribute__((noinline)) void bench_profile_begin(void)
{
    BARRIER();
}
__attribute__((noinline)) void bench_profile_end(void)
{
    BARRIER();
}

int main(void)
{
    bench_t *b = &g_b;
    if (bench_setup(b) != 0) {
        return 1;
    }
    const uint32_t warmup = 100u; /* moving and ramping; short to keep the trace small */
    for (uint32_t k = 0; k <= warmup; k++) {
        host_command(k, &b->rx);
        if (k == warmup) {
            bench_profile_begin();
        }
        part_decode(b);
        part_control(b);
        part_encode(b);
        if (k == warmup) {
            bench_profile_end();
        }
        after_tick(b, k);
    }
    return g_errors != 0u;
}
#else

static uint32_t g_dec[MEASURED_TICKS];
static uint32_t g_ctl[MEASURED_TICKS];
static uint32_t g_enc[MEASURED_TICKS];
static uint32_t g_all[MEASURED_TICKS];

static void run_core_bench(void)
{
    bench_t *b = &g_b;
    for (uint32_t k = 0; k < WARMUP_TICKS + MEASURED_TICKS; k++) {
        host_command(k, &b->rx);
        const uint32_t t0 = count_now();
        part_decode(b);
        const uint32_t t1 = count_now();
        part_control(b);
        const uint32_t t2 = count_now();
        part_encode(b);
        const uint32_t t3 = count_now();
        if (k >= WARMUP_TICKS) {
            const uint32_t j = k - WARMUP_TICKS;
            g_dec[j] = t1 - t0 - g_overhead;
            g_ctl[j] = t2 - t1 - g_overhead;
            g_enc[j] = t3 - t2 - g_overhead;
            g_all[j] = t3 - t0 - 3u * g_overhead;
        }
        after_tick(b, k);
    }
    printf("bench-target [%s]: %u ticks after %u warm-up, executed instructions per tick\n",
           BENCH_OPT, (unsigned)MEASURED_TICKS, (unsigned)WARMUP_TICKS);
    print_stats("decode TWIST_CMD (id, E2E, decode)", stats_of(g_dec, MEASURED_TICKS));
    print_stats("agv_control_step (+ input)", stats_of(g_ctl, MEASURED_TICKS));
    print_stats("encode WHEEL_SPEED", stats_of(g_enc, MEASURED_TICKS));
    const stats_t all = stats_of(g_all, MEASURED_TICKS);
    print_stats("full tick", all);
    printf("bench-target [%s]: full-tick-median=%lu\n", BENCH_OPT, (unsigned long)all.median);
    uint32_t k_max = 0;
    for (uint32_t j = 0; j < MEASURED_TICKS; j++) {
        k_max = g_all[j] > g_all[k_max] ? j : k_max;
    }
    printf("bench-target [%s]: the max is tick %lu (the profile traces one tick: BENCH_PROFILE)\n",
           BENCH_OPT, (unsigned long)(WARMUP_TICKS + k_max));
    printf("bench-target [%s]: state after the run: wheel 1 %.3f rad/s (ref %.3f), "
           "pose x %.3f m y %.3f m theta %.3f rad, limited_by 0x%02x\n",
           BENCH_OPT, (double)b->out.wheel_rad_s[0], (double)b->out.wheel_ref_rad_s[0],
           (double)b->out.pose.x_m, (double)b->out.pose.y_m, (double)b->out.pose.theta_rad,
           b->out.limited_by);
    printf("bench-target [%s]: outputs of the %u ticks: hash 0x%08lx (FNV-1a of the bit patterns)\n",
           BENCH_OPT, (unsigned)(WARMUP_TICKS + MEASURED_TICKS), (unsigned long)g_out_hash);
}

/* The whole CAN node: one TWIST_CMD per tick, telemetry on its schedule. */
static agv_node_t g_node;

static void node_frame_mode(agv_can_frame_t *f, uint8_t counter)
{
    agv_msg_mode_cmd_t m = {AGV_CAN_MODE_ENABLE, counter, 0u};
    (void)agv_encode_mode_cmd(&m, (uint8_t)NODE_ID, f);
}

static void run_node_bench(void)
{
    bench_t *b = &g_b;
    agv_node_t *n = &g_node;
    agv_node_input_t in;
    agv_node_output_t out;
    agv_can_frame_t rx[2];
    agv_node_init(n, &b->params, true, AGV_PRESET_DEFAULT, 0u, 0);
    plant_init(&b->plant, &b->params);
    memset(&out, 0, sizeof out);
    uint32_t tx_frames = 0;
    uint32_t tx_ticks = 0;
    uint32_t quiet_max = 0;
    for (uint32_t k = 0; k < WARMUP_TICKS + MEASURED_TICKS; k++) {
        memset(&in, 0, sizeof in);
        uint8_t nrx = 0;
        if (k < 3u) {
            node_frame_mode(&rx[nrx++], (uint8_t)k); /* BOOT -> IDLE -> ENABLED */
        }
        host_command(k, &rx[nrx++]);
        in.rx = rx;
        in.rx_count = nrx;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            in.encoder_counts[i] = (uint32_t)b->plant.counts[i] & 0xFFFFu;
            in.current_a[i] = b->plant.current_a[i];
        }
        in.supply_v = 24.0f;
        const uint32_t t0 = count_now();
        agv_node_step(n, &in, &out);
        const uint32_t t1 = count_now();
        if (k >= WARMUP_TICKS) {
            const uint32_t j = k - WARMUP_TICKS;
            g_all[j] = t1 - t0 - g_overhead;
            tx_frames += out.tx_count;
            if (out.tx_count != 0u) {
                tx_ticks++;
            } else if (g_all[j] > quiet_max) {
                quiet_max = g_all[j];
            }
        }
        plant_step(&b->plant, n->last.wheel_ref_rad_s, n->last.voltage_v, b->cfg.dt_s);
    }
    const bool enabled = n->state == AGV_CAN_STATE_ENABLED;
    printf("bench-target [%s]: agv_node_step, %u ticks: state %s, drive %d, %lu frames sent "
           "on %lu ticks, wheel 1 %.3f rad/s\n",
           BENCH_OPT, (unsigned)MEASURED_TICKS, enabled ? "ENABLED" : "NOT ENABLED", out.drive,
           (unsigned long)tx_frames, (unsigned long)tx_ticks, (double)n->last.wheel_rad_s[0]);
    print_stats("agv_node_step (all ticks)", stats_of(g_all, MEASURED_TICKS));
    printf("bench-target [%s]: %-34s max %6lu\n", BENCH_OPT, "agv_node_step (ticks sending none)",
           (unsigned long)quiet_max);
}

/* The node with a CANopen master: NMT start, the four drives enabled by
 * PDO, then every 10 ticks four RPDOs (controlword, target) and a SYNC, the
 * eight TPDOs of the default mapping on every SYNC. SYNC ticks and the
 * others apart. */
static void co_frame(agv_can_frame_t *f, uint16_t id, uint8_t dlc, const uint8_t *d)
{
    memset(f, 0, sizeof *f);
    f->id = id;
    f->dlc = dlc;
    memcpy(f->data, d, dlc);
}

static void run_canopen_bench(void)
{
    bench_t *b = &g_b;
    agv_node_t *n = &g_node;
    agv_node_input_t in;
    agv_node_output_t out;
    agv_can_frame_t rx[6];
    static uint32_t sync_ticks[MEASURED_TICKS / 10u];
    uint32_t n_sync = 0;
    uint32_t n_other = 0;
    agv_node_init(n, &b->params, true, AGV_PRESET_DEFAULT, 0u, 0);
    plant_init(&b->plant, &b->params);
    for (uint32_t k = 0; k < WARMUP_TICKS + MEASURED_TICKS; k++) {
        memset(&in, 0, sizeof in);
        uint8_t nrx = 0;
        if (k == 5u) {
            const uint8_t start[2] = {0x01, 0x00};
            co_frame(&rx[nrx++], 0x000, 2, start);
        }
        const bool sync = k > 10u && k % 10u == 0u;
        if (sync) {
            const uint16_t cw = k < 40u ? 0x0006 : (k < 50u ? 0x0007 : 0x000F);
            const uint8_t d[6] = {(uint8_t)cw, 0, 0xD0, 0x07, 0, 0}; /* 2000 mrad/s */
            for (uint16_t w = 1; w <= 4; w++) {
                co_frame(&rx[nrx++], (uint16_t)(0x200u + 0x20u + w), 6, d);
            }
            co_frame(&rx[nrx++], 0x080, 0, d);
        }
        in.rx = rx;
        in.rx_count = nrx;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            in.encoder_counts[i] = (uint32_t)b->plant.counts[i] & 0xFFFFu;
            in.current_a[i] = b->plant.current_a[i];
        }
        in.supply_v = 24.0f;
        const uint32_t t0 = count_now();
        agv_node_step(n, &in, &out);
        const uint32_t t1 = count_now();
        if (out.load_stored) {
            agv_node_load_stored(n, NULL, 0u);
        }
        if (k >= WARMUP_TICKS) {
            if (sync) {
                sync_ticks[n_sync++] = t1 - t0 - g_overhead;
            } else {
                g_all[n_other++] = t1 - t0 - g_overhead;
            }
        }
        plant_step(&b->plant, n->last.wheel_ref_rad_s, n->last.voltage_v, b->cfg.dt_s);
    }
    printf("bench-target [%s]: agv_node_step with a CANopen master (100 Hz SYNC, 4 RPDOs, "
           "8 TPDOs): state %s, owner %u, wheel 1 %.3f rad/s\n",
           BENCH_OPT, n->state == AGV_CAN_STATE_ENABLED ? "ENABLED" : "NOT ENABLED",
           (unsigned)n->enabled_by, (double)n->last.wheel_rad_s[0]);
    print_stats("agv_node_step, CANopen SYNC ticks", stats_of(sync_ticks, n_sync));
    print_stats("agv_node_step, CANopen other ticks", stats_of(g_all, n_other));
}

/* What a parameter write costs the tick: the node rebuilds the whole
 * configuration (kinematics, observers, filters, reference-model ZOH). */
static __attribute__((noinline)) void report_config_rebuild(void)
{
    static agv_control_config_t cfg;
    const uint32_t t0 = count_now();
    const int rc = agv_control_config_from_params(&cfg, &g_b.params);
    const uint32_t t1 = count_now();
    printf("bench-target [%s]: configuration rebuild (one parameter write): %lu instructions"
           " (rc %d)\n", BENCH_OPT, (unsigned long)(t1 - t0 - g_overhead), rc);
}

int main(void)
{
    counter_start();
    const bool calibrated = calibrate();
    if (bench_setup(&g_b) != 0) {
        return 1;
    }
    report_config_rebuild();
    run_core_bench();
    run_node_bench();
    run_canopen_bench();
    if (g_errors != 0u) {
        printf("bench-target [%s]: %lu ticks with codec errors\n", BENCH_OPT,
               (unsigned long)g_errors);
    }
    return (calibrated && g_errors == 0u) ? 0 : 1;
}
#endif
