/*
 * make bench: nanoseconds per control step on this host, default preset;
 * and the simulated plant's two integrators against each other.
 *
 * One step is agv_control_step() with all four wheels enabled and moving
 * (synthetic encoder counts advancing at 5 rad/s, currents, supply), i.e.
 * encoders, FK, odometry, saturation, ramp, IK, four PIDs with feed-forward
 * and the estimator. Also the whole node step (command decode with E2E, the
 * control step, telemetry packing). Prints the median over batches, which
 * is robust against the noise of a shared machine; the instruction count
 * on the target is `make bench-target`.
 *
 * The plant: the firmware's control step closes the loop around the
 * simulated plant (sim_host/plant) through the turning scenario (as
 * tests/plant/test_equivalence.c does), once with the fast integrator and
 * once with the reference, in alternating batches of 1 s of simulated time
 * in this one process; the medians per 1 ms tick and their ratio.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "agv/control.h"
#include "agv/node.h"
#include "plant/plant.h"
#include "scenario/scenario.h"

#define BATCHES 101
#define STEPS_PER_BATCH 2000

static double now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}

static int cmp_double(const void *a, const void *b)
{
    const double x = *(const double *)a;
    const double y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Encoder counts of a wheel turning at w rad/s, k ticks in. */
static uint32_t counts_at(unsigned k, float w_rad_s, float sign)
{
    const double counts_per_rad = 4096.0 * 24.0 / 6.283185307179586;
    return (uint32_t)(int64_t)((double)sign * (double)w_rad_s * 1e-3 * k * counts_per_rad);
}

static volatile float sink;

static double bench_control(void)
{
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    agv_control_config_t cfg;
    if (agv_control_config_from_params(&cfg, &p) != 0) {
        fprintf(stderr, "bench: bad default configuration\n");
        exit(1);
    }
    agv_control_state_t s;
    agv_control_reset(&s);
    agv_control_input_t in = {.kind = AGV_CMD_TWIST_WORLD,
                              .twist = {0.35f, 0.2f, 0.1f},
                              .outputs_enabled = true,
                              .supply_v = 24.0f,
                              .current_a = {3.0f, -2.5f, 2.0f, -1.5f}};
    agv_control_output_t out;
    double per_step[BATCHES];
    unsigned k = 0;
    static const float sign[4] = {1.0f, 1.0f, -1.0f, -1.0f};
    for (int b = 0; b < BATCHES; b++) {
        const double t0 = now_ns();
        for (int j = 0; j < STEPS_PER_BATCH; j++, k++) {
            for (int i = 0; i < 4; i++) {
                in.encoder_counts[i] = counts_at(k, 5.0f, sign[i]);
            }
            agv_control_step(&s, &cfg, &in, &out);
        }
        per_step[b] = (now_ns() - t0) / STEPS_PER_BATCH;
        sink = out.voltage_v[0];
    }
    qsort(per_step, BATCHES, sizeof per_step[0], cmp_double);
    return per_step[BATCHES / 2];
}

static double bench_node(void)
{
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    static agv_node_t node;
    agv_node_init(&node, &p, true, AGV_PRESET_DEFAULT, 0, 0);
    agv_node_output_t out;
    agv_node_input_t in = {.supply_v = 24.0f};
    agv_can_frame_t frame;
    agv_msg_mode_cmd_t enable = {.mode = AGV_CAN_MODE_ENABLE, .counter = 0};
    agv_encode_mode_cmd(&enable, 1, &frame);
    in.rx = &frame;
    in.rx_count = 1;
    agv_node_step(&node, &in, &out);
    double per_step[BATCHES];
    unsigned k = 0;
    uint8_t counter = 0;
    static const float sign[4] = {1.0f, 1.0f, -1.0f, -1.0f};
    for (int b = 0; b < BATCHES; b++) {
        const double t0 = now_ns();
        for (int j = 0; j < STEPS_PER_BATCH; j++, k++) {
            agv_msg_twist_cmd_t tw = {.vx_m_s = 0.35f, .vy_m_s = 0.2f, .wz_rad_s = 0.1f,
                                      .counter = ++counter};
            agv_encode_twist_cmd(&tw, 1, &frame);
            for (int i = 0; i < 4; i++) {
                in.encoder_counts[i] = counts_at(k, 5.0f, sign[i]);
            }
            agv_node_step(&node, &in, &out);
        }
        per_step[b] = (now_ns() - t0) / STEPS_PER_BATCH;
        sink = out.duty[0];
    }
    qsort(per_step, BATCHES, sizeof per_step[0], cmp_double);
    return per_step[BATCHES / 2];
}

/* ---- the plant's integrators ----------------------------------------------------------- */

#define PLANT_BATCHES 31 /* the 31 s of an agv_sim turning run */
#define PLANT_BATCH_TICKS 1000

typedef struct {
    agv_control_config_t cfg;
    agv_control_state_t st;
    agv_control_input_t in;
    sim_plant_t plant;
    sim_scenario_t sc;
    long k;
} plant_loop_t;

static void plant_loop_init(plant_loop_t *l, sim_integrator_t integ)
{
    memset(l, 0, sizeof *l);
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    sim_plant_params_t pp;
    if (agv_control_config_from_params(&l->cfg, &p) != 0 ||
        sim_plant_params_from_preset(&pp, SIM_PRESET_DEFAULT) != 0 ||
        sim_scenario_parse("turning:left", &l->sc) != 0) {
        fprintf(stderr, "bench: bad plant set-up\n");
        exit(1);
    }
    pp.integrator = integ;
    if (sim_plant_init(&l->plant, &pp) != 0) {
        fprintf(stderr, "bench: bad plant parameters\n");
        exit(1);
    }
    agv_control_reset(&l->st);
    l->in.outputs_enabled = true;
}

/* One batch of ticks; returns ns per tick. */
static double plant_batch(plant_loop_t *l)
{
    agv_control_output_t out;
    const double t0 = now_ns();
    for (int j = 0; j < PLANT_BATCH_TICKS; j++, l->k++) {
        l->in.cmd_new = l->k % 20 == 0;
        if (l->in.cmd_new) {
            double vx, vy, wz;
            bool world;
            sim_scenario_twist(&l->sc, (double)l->k * 1e-3, &vx, &vy, &wz, &world);
            l->in.kind = world ? AGV_CMD_TWIST_WORLD : AGV_CMD_TWIST_BODY;
            l->in.twist = (agv_twist_t){(float)vx, (float)vy, (float)wz};
        }
        const sim_plant_sensors_t *s = sim_plant_sensors(&l->plant);
        for (int i = 0; i < 4; i++) {
            l->in.encoder_counts[i] = s->encoder_counts[i];
            l->in.current_a[i] = (float)s->current_a[i];
        }
        l->in.supply_v = (float)s->supply_v;
        agv_control_step(&l->st, &l->cfg, &l->in, &out);
        double duty[4];
        for (int i = 0; i < 4; i++) {
            duty[i] = (double)out.duty[i];
        }
        sim_plant_set_bridges(&l->plant, AGV_BRIDGE_DRIVE, duty);
        (void)sim_plant_step(&l->plant, 1e-3);
    }
    return (now_ns() - t0) / PLANT_BATCH_TICKS;
}

static void bench_plant(double *fast_ns, double *ref_ns)
{
    static plant_loop_t fast, ref;
    plant_loop_init(&fast, SIM_INTEGRATOR_FAST);
    plant_loop_init(&ref, SIM_INTEGRATOR_REFERENCE);
    double tf[PLANT_BATCHES], tr[PLANT_BATCHES];
    for (int b = 0; b < PLANT_BATCHES; b++) {
        tf[b] = plant_batch(&fast);
        tr[b] = plant_batch(&ref);
    }
    qsort(tf, PLANT_BATCHES, sizeof tf[0], cmp_double);
    qsort(tr, PLANT_BATCHES, sizeof tr[0], cmp_double);
    *fast_ns = tf[PLANT_BATCHES / 2];
    *ref_ns = tr[PLANT_BATCHES / 2];
}

int main(void)
{
    const double control_ns = bench_control();
    const double node_ns = bench_node();
    printf("bench: agv_control_step (default preset, 4 wheels): %.0f ns per step (median of %d "
           "batches of %d)\n",
           control_ns, BATCHES, STEPS_PER_BATCH);
    printf("bench: agv_node_step (TWIST_CMD decode + E2E, control, telemetry): %.0f ns per "
           "step\n",
           node_ns);
    printf("bench: a 1 kHz node tick keeps %.3f %% of one core of this host busy\n",
           node_ns / 1e6 * 100.0);
    double fast_ns, ref_ns;
    bench_plant(&fast_ns, &ref_ns);
    printf("bench: plant + control step per 1 ms tick (turning:left, closed loop, median of %d "
           "alternating 1 s batches): fast integrator %.0f ns, reference %.0f ns\n",
           PLANT_BATCHES, fast_ns, ref_ns);
    printf("bench: plant speed ratio fast / reference: %.1f x (%.0f x and %.0f x real time)\n",
           ref_ns / fast_ns, 1e6 / fast_ns, 1e6 / ref_ns);
    return 0;
}
