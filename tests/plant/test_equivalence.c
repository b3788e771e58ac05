/*
 * The fast integrator against the reference (sim_host/plant/plant.h,
 * "Integration") over the whole turning scenario, for both presets, on the
 * ground and on the jack stand.
 *
 * The drive: the real firmware (agv_control_step, the float core) closes
 * the loop around the REFERENCE plant as tests/speedloop does (no CAN): the
 * commanded twist of `turning:left` (and once `turning:left,follow`, where
 * the heading turns with the path) every 20 ms for 30 s, then 1 s with the
 * outputs off (bridges open: the freewheel diodes conduct, the rolling
 * resistance stops the base), as agv_sim's commander ends a run. Every
 * tick's bridge mode and duties are recorded, and the same sequence is
 * applied open loop to the FAST plant. So both plants see exactly the
 * inputs of a real run (start from rest, the ramps, the turn, the steady
 * cruise, stopping, coasting), and the comparison measures the integrators
 * alone. Closing the loop around each plant separately would not: one
 * encoder count that flips at another tick changes the next duty by a
 * quantum, and the currents then differ by ~0.5 % of peak even between the
 * reference and itself at half its sub-step (printed below, not asserted).
 *
 * Criteria (the issue's): over every 1 ms tick, the largest difference in
 * the wheel speeds, the currents and the body velocity is at most 0.1 % of
 * that signal's peak in the reference run, and the final pose differs by at
 * most 1 mm (position; heading times the half diagonal sqrt(a^2 + b^2), the
 * displacement it causes at a wheel). The body velocity is the twist
 * (vx, vy, (a + b) wz): the yaw rate enters with the lever a + b it has in
 * the wheel rows (k_i = [1, h_i, h_i x_i - y_i]), so that all three are rim
 * speeds; a component that is zero by design (the yaw rate of a fixed-heading
 * turn, peak 6e-5 rad/s, the firmware's noise) cannot set its own scale. Each
 * component's own figure is printed beside it.
 *
 * `test_equivalence --fine` also compares both plants with a fine solution
 * (the reference at 2 us) and the reference's closed loop with itself at
 * half its sub-step (about a minute; the figures are in
 * docs/simulation.md).
 */
#include "support/test_support.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "agv/control.h"
#include "agv/params.h"
#include "plant/plant.h"
#include "scenario/scenario.h"

#define DT_S 1e-3
#define CMD_EVERY 20          /* ticks: the commander's 50 Hz */
#define TAIL_S 1.0            /* outputs off after the scenario */
#define TOL_FRAC 1e-3         /* 0.1 % of peak */
#define TOL_POSE_M 1e-3

static bool fine_runs; /* --fine */

typedef struct {
    double w[AGV_WHEEL_COUNT], i[AGV_WHEEL_COUNT], nu[3];
} sample_t;

typedef struct {
    agv_bridge_mode_t mode;
    double duty[AGV_WHEEL_COUNT];
} drive_t;

typedef struct {
    sample_t *s;
    long n;
    double pose[3];
    double wall_s;
} trace_t;

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static long n_ticks(const char *spec)
{
    sim_scenario_t sc;
    assert_int_equal(sim_scenario_parse(spec, &sc), 0);
    return (long)lround((sim_scenario_duration(&sc) + TAIL_S) / DT_S);
}

static void make_plant(sim_plant_t *pl, sim_plant_preset_t preset, sim_support_t support,
                       sim_integrator_t integ, double substep_s)
{
    sim_plant_params_t p;
    assert_int_equal(sim_plant_params_from_preset(&p, preset), 0);
    p.integrator = integ;
    p.max_substep_s = substep_s;
    assert_int_equal(sim_plant_init(pl, &p), 0);
    sim_plant_set_support(pl, support);
}

static void record(const sim_plant_t *pl, sample_t *s)
{
    sim_plant_truth_t t;
    sim_plant_truth(pl, &t);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        s->w[k] = t.wheel_rad_s[k];
        s->i[k] = t.current_a[k];
    }
    s->nu[0] = t.vx_m_s;
    s->nu[1] = t.vy_m_s;
    s->nu[2] = t.wz_rad_s;
}

static void final_pose(const sim_plant_t *pl, trace_t *tr)
{
    sim_plant_truth_t t;
    sim_plant_truth(pl, &t);
    tr->pose[0] = t.x_m;
    tr->pose[1] = t.y_m;
    tr->pose[2] = t.theta_unwrapped_rad;
}

/* The firmware's control step closing the loop around a plant; records
 * the drive when rec != NULL. */
static void run_closed(const char *spec, sim_plant_preset_t preset, sim_support_t support,
                       sim_integrator_t integ, double substep_s, drive_t *rec, trace_t *tr)
{
    agv_params_t params;
    agv_params_load_preset(&params,
                           preset == SIM_PRESET_PAPER ? AGV_PRESET_PAPER : AGV_PRESET_DEFAULT);
    agv_control_config_t cfg;
    assert_int_equal(agv_control_config_from_params(&cfg, &params), 0);
    sim_plant_t pl;
    make_plant(&pl, preset, support, integ, substep_s);
    sim_scenario_t sc;
    assert_int_equal(sim_scenario_parse(spec, &sc), 0);
    const double t_end = sim_scenario_duration(&sc);

    agv_control_state_t st;
    agv_control_reset(&st);
    agv_control_input_t in;
    memset(&in, 0, sizeof in);
    agv_control_output_t out;
    const double t0 = now_s();
    for (long k = 0; k < tr->n; k++) {
        const double t = (double)k * DT_S;
        in.outputs_enabled = t <= t_end;
        in.cmd_new = k % CMD_EVERY == 0;
        if (in.cmd_new) {
            double vx, vy, wz;
            bool world;
            sim_scenario_twist(&sc, t, &vx, &vy, &wz, &world);
            in.kind = world ? AGV_CMD_TWIST_WORLD : AGV_CMD_TWIST_BODY;
            in.twist = (agv_twist_t){(float)vx, (float)vy, (float)wz};
        }
        const sim_plant_sensors_t *s = sim_plant_sensors(&pl);
        for (int j = 0; j < AGV_WHEEL_COUNT; j++) {
            in.encoder_counts[j] = s->encoder_counts[j];
            in.current_a[j] = (float)s->current_a[j];
        }
        in.supply_v = (float)s->supply_v;
        agv_control_step(&st, &cfg, &in, &out);
        drive_t d = {in.outputs_enabled ? AGV_BRIDGE_DRIVE : AGV_BRIDGE_COAST, {0.0}};
        for (int j = 0; j < AGV_WHEEL_COUNT; j++) {
            d.duty[j] = (double)out.duty[j];
        }
        if (rec != NULL) {
            rec[k] = d;
        }
        sim_plant_set_bridges(&pl, d.mode, d.duty);
        assert_int_equal(sim_plant_step(&pl, DT_S), 0);
        record(&pl, &tr->s[k]);
    }
    tr->wall_s = now_s() - t0;
    final_pose(&pl, tr);
}

/* A recorded drive applied open loop. */
static void run_replay(sim_plant_preset_t preset, sim_support_t support, sim_integrator_t integ,
                       double substep_s, const drive_t *rec, trace_t *tr)
{
    sim_plant_t pl;
    make_plant(&pl, preset, support, integ, substep_s);
    const double t0 = now_s();
    for (long k = 0; k < tr->n; k++) {
        sim_plant_set_bridges(&pl, rec[k].mode, rec[k].duty);
        assert_int_equal(sim_plant_step(&pl, DT_S), 0);
        record(&pl, &tr->s[k]);
    }
    tr->wall_s = now_s() - t0;
    final_pose(&pl, tr);
}

typedef struct {
    double peak[5];   /* w, i, vx, vy, wz (of the first trace) */
    double diff[5];
    double frac[5];   /* diff / peak (0 where the peak is 0) */
    double twist_peak, twist_diff, twist_frac; /* (vx, vy, lever wz) */
    double pose_m;    /* position difference */
    double heading_m; /* heading difference x half diagonal */
} cmp_t;

static cmp_t compare(const trace_t *a, const trace_t *b, double half_diag_m, double lever_m)
{
    cmp_t c;
    memset(&c, 0, sizeof c);
    for (long k = 0; k < a->n; k++) {
        const sample_t *x = &a->s[k], *y = &b->s[k];
        for (int j = 0; j < AGV_WHEEL_COUNT; j++) {
            c.peak[0] = fmax(c.peak[0], fabs(x->w[j]));
            c.diff[0] = fmax(c.diff[0], fabs(x->w[j] - y->w[j]));
            c.peak[1] = fmax(c.peak[1], fabs(x->i[j]));
            c.diff[1] = fmax(c.diff[1], fabs(x->i[j] - y->i[j]));
        }
        for (int j = 0; j < 3; j++) {
            const double scale = j == 2 ? lever_m : 1.0;
            c.peak[2 + j] = fmax(c.peak[2 + j], fabs(x->nu[j]));
            c.diff[2 + j] = fmax(c.diff[2 + j], fabs(x->nu[j] - y->nu[j]));
            c.twist_peak = fmax(c.twist_peak, scale * fabs(x->nu[j]));
            c.twist_diff = fmax(c.twist_diff, scale * fabs(x->nu[j] - y->nu[j]));
        }
    }
    c.twist_frac = c.twist_peak > 0.0 ? c.twist_diff / c.twist_peak : 0.0;
    for (int j = 0; j < 5; j++) {
        c.frac[j] = c.peak[j] > 0.0 ? c.diff[j] / c.peak[j] : 0.0;
    }
    c.pose_m = hypot(a->pose[0] - b->pose[0], a->pose[1] - b->pose[1]);
    c.heading_m = fabs(a->pose[2] - b->pose[2]) * half_diag_m;
    return c;
}

static void print_cmp(const char *what, const cmp_t *c)
{
    print_message("  %-28s W %.4f %%  i %.4f %%  twist %.4f %% (vx %.4f, vy %.4f, wz %.4f)  "
                  "pose %.2g mm, heading %.2g mm\n",
                  what, 100.0 * c->frac[0], 100.0 * c->frac[1], 100.0 * c->twist_frac,
                  100.0 * c->frac[2], 100.0 * c->frac[3], 100.0 * c->frac[4], 1e3 * c->pose_m,
                  1e3 * c->heading_m);
}

static trace_t new_trace(long n)
{
    trace_t t;
    memset(&t, 0, sizeof t);
    t.n = n;
    t.s = calloc((size_t)n, sizeof *t.s);
    assert_non_null(t.s);
    return t;
}

static void equivalence(const char *spec, sim_plant_preset_t preset, sim_support_t support,
                        const char *name)
{
    const long n = n_ticks(spec);
    drive_t *rec = calloc((size_t)n, sizeof *rec);
    assert_non_null(rec);
    trace_t ref = new_trace(n), fast = new_trace(n), fine = new_trace(n);
    trace_t ref_closed2 = new_trace(n), fast_closed = new_trace(n);

    /* The reference run (closed loop) and its drive; then the fast plant
     * and a fine solution under the same drive. */
    run_closed(spec, preset, support, SIM_INTEGRATOR_REFERENCE, 0.0, rec, &ref);
    run_replay(preset, support, SIM_INTEGRATOR_FAST, 0.0, rec, &fast);
    /* Each plant in its own closed loop. */
    run_closed(spec, preset, support, SIM_INTEGRATOR_FAST, 0.0, NULL, &fast_closed);
    if (fine_runs) {
        run_replay(preset, support, SIM_INTEGRATOR_REFERENCE, 2e-6, rec, &fine);
        run_closed(spec, preset, support, SIM_INTEGRATOR_REFERENCE, 25e-6, NULL, &ref_closed2);
    }

    sim_plant_params_t p;
    assert_int_equal(sim_plant_params_from_preset(&p, preset), 0);
    const double a = (double)p.geometry.half_wheelbase_m, b = (double)p.geometry.half_track_m;
    const double half_diag = hypot(a, b);
    const cmp_t c = compare(&ref, &fast, half_diag, a + b);
    const cmp_t c_ref_fine = compare(&fine, &ref, half_diag, a + b);
    const cmp_t c_fast_fine = compare(&fine, &fast, half_diag, a + b);
    const cmp_t c_closed = compare(&ref, &fast_closed, half_diag, a + b);
    const cmp_t c_closed_self = compare(&ref, &ref_closed2, half_diag, a + b);
    print_message("%s, %s: peaks W %.4g rad/s, i %.4g A, vx %.3g m/s, vy %.3g m/s, wz %.3g "
                  "rad/s; final pose (%.4f, %.4f) m, %.4f rad\n",
                  name, spec, c.peak[0], c.peak[1], c.peak[2], c.peak[3], c.peak[4],
                  ref.pose[0], ref.pose[1], ref.pose[2]);
    print_cmp("fast - reference (asserted)", &c);
    print_cmp("closed loops: fast - ref", &c_closed);
    if (fine_runs) {
        print_cmp("reference - fine (2 us)", &c_ref_fine);
        print_cmp("fast - fine (2 us)", &c_fast_fine);
        print_cmp("closed loops: ref/2 - ref", &c_closed_self);
    }
    print_message("  wall: reference %.3f s, fast %.3f s (plant + truth, open loop)\n",
                  ref.wall_s, fast.wall_s);

    assert_true(c.diff[0] <= TOL_FRAC * c.peak[0]);
    assert_true(c.diff[1] <= TOL_FRAC * c.peak[1]);
    assert_true(c.twist_diff <= TOL_FRAC * c.twist_peak);
    if (strstr(spec, "follow") != NULL) {
        /* Turning with the path, the yaw rate is a signal of its own. */
        assert_true(c.diff[4] <= TOL_FRAC * c.peak[4]);
    }
    assert_true(c.pose_m <= TOL_POSE_M);
    assert_true(c.heading_m <= TOL_POSE_M);
    /* Closed loop the base ends within the same 1 mm (the firmware's
     * odometry corrects the wheels, not the currents). */
    assert_true(c_closed.pose_m <= TOL_POSE_M);
    assert_true(c_closed.heading_m <= TOL_POSE_M);

    free(rec);
    free(ref.s);
    free(fast.s);
    free(fine.s);
    free(ref_closed2.s);
    free(fast_closed.s);
}

static void test_default_ground(void **state)
{
    (void)state;
    equivalence("turning:left", SIM_PRESET_DEFAULT, SIM_ON_GROUND, "default preset, ground");
}

static void test_default_jack(void **state)
{
    (void)state;
    equivalence("turning:left", SIM_PRESET_DEFAULT, SIM_JACK_STAND, "default preset, jack stand");
}

static void test_paper_ground(void **state)
{
    (void)state;
    equivalence("turning:left", SIM_PRESET_PAPER, SIM_ON_GROUND, "paper preset, ground");
}

static void test_paper_jack(void **state)
{
    (void)state;
    equivalence("turning:left", SIM_PRESET_PAPER, SIM_JACK_STAND, "paper preset, jack stand");
}

static void test_default_ground_follow(void **state)
{
    (void)state;
    equivalence("turning:left,follow", SIM_PRESET_DEFAULT, SIM_ON_GROUND,
                "default preset, ground, heading along the path");
}

int main(int argc, char **argv)
{
    fine_runs = argc > 1 && strcmp(argv[1], "--fine") == 0;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_default_ground),
        cmocka_unit_test(test_default_ground_follow),
        cmocka_unit_test(test_default_jack),
        cmocka_unit_test(test_paper_ground),
        cmocka_unit_test(test_paper_jack),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
