/*
 * Tests of the simulated plant (sim_host/plant/plant.c) against independent truth:
 * closed-form solutions of the linear motor model (2x2 matrix exponential
 * from its eigenvalues), hand-solved steady states, conservation laws,
 * Newton's second law, and hand-computed encoder vectors.
 *
 * Every test runs twice, once per integrator (plant.h, "Integration"):
 * the fast one (the default) and the reference. Where an assertion is about
 * the integrator itself (its sub-step count, its order of convergence) it
 * says so and holds per integrator; every assertion against the physics is
 * the same for both.
 */
#include "support/test_support.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "plant/plant.h"

static const double PI = 3.14159265358979323846;

/* W-sign voltage patterns of the paper layout, from the rows of the paper's
 * A (docs/model.md, Eq 1): pure +X is W ~ [1, 1, -1, -1], pure yaw W ~ [1, 1, 1, 1]. */
static const double FORWARD[4] = {1.0, 1.0, -1.0, -1.0};
static const double ROTATE[4] = {1.0, 1.0, 1.0, 1.0};

/* The integrator of the present run of the tests. */
static sim_integrator_t integ = SIM_INTEGRATOR_FAST;

static bool fast_mode(void) { return integ == SIM_INTEGRATOR_FAST; }

static sim_plant_params_t preset(sim_plant_preset_t which)
{
    sim_plant_params_t p;
    assert_int_equal(sim_plant_params_from_preset(&p, which), 0);
    p.integrator = integ;
    return p;
}

static void make(sim_plant_t *pl, const sim_plant_params_t *p)
{
    assert_int_equal(sim_plant_init(pl, p), 0);
}

static void drive(sim_plant_t *pl, const double pattern[4], double duty)
{
    double d[4];
    for (int k = 0; k < 4; k++) {
        d[k] = pattern[k] * duty;
    }
    sim_plant_set_bridges(pl, AGV_BRIDGE_DRIVE, d);
}

static void run(sim_plant_t *pl, double seconds, double dt)
{
    long n = lround(seconds / dt);
    for (long s = 0; s < n; s++) {
        assert_int_equal(sim_plant_step(pl, dt), 0);
    }
}

static sim_plant_truth_t truth(const sim_plant_t *pl)
{
    sim_plant_truth_t t;
    sim_plant_truth(pl, &t);
    return t;
}

/* ---- independent linear motor solution -------------------------------------------- */

/* x = [W, i]; x' = A x + u with u = [-T/J, V/L]. */
typedef struct {
    double a[2][2];
    double u[2];
    double xss[2];
} lin_motor_t;

static lin_motor_t lin_motor(const sim_motor_params_t *m, double j, double bearing,
                             double volts, double load_nm)
{
    lin_motor_t s;
    s.a[0][0] = -(m->viscous_nm_s_rad + bearing) / j;
    s.a[0][1] = m->torque_const_nm_a / j;
    s.a[1][0] = -m->back_emf_v_s_rad / m->inductance_h;
    s.a[1][1] = -m->resistance_ohm / m->inductance_h;
    s.u[0] = -load_nm / j;
    s.u[1] = volts / m->inductance_h;
    /* x_ss = -A^-1 u by Cramer's rule. */
    double det = s.a[0][0] * s.a[1][1] - s.a[0][1] * s.a[1][0];
    s.xss[0] = -(s.a[1][1] * s.u[0] - s.a[0][1] * s.u[1]) / det;
    s.xss[1] = -(-s.a[1][0] * s.u[0] + s.a[0][0] * s.u[1]) / det;
    return s;
}

/* exp(A t) of a 2x2 matrix from its eigenvalues s +- d (d real or imaginary):
 * exp(At) = e^{st} [c(t) I + q(t) (A - s I)], c = cosh(dt) or cos(wt),
 * q = sinh(dt)/d or sin(wt)/w. */
static void expm2(const double a[2][2], double t, double e[2][2])
{
    double s = 0.5 * (a[0][0] + a[1][1]);
    double disc = 0.25 * (a[0][0] - a[1][1]) * (a[0][0] - a[1][1]) + a[0][1] * a[1][0];
    double c, q;
    if (disc > 0.0) {
        double d = sqrt(disc);
        c = cosh(d * t);
        q = sinh(d * t) / d;
    } else if (disc < 0.0) {
        double w = sqrt(-disc);
        c = cos(w * t);
        q = sin(w * t) / w;
    } else {
        c = 1.0;
        q = t;
    }
    double g = exp(s * t);
    e[0][0] = g * (c + q * (a[0][0] - s));
    e[0][1] = g * q * a[0][1];
    e[1][0] = g * q * a[1][0];
    e[1][1] = g * (c + q * (a[1][1] - s));
}

/* x(t) = x_ss + exp(At)(x0 - x_ss); phi(t) = phi0 + W_ss t + [A^-1 (exp(At) - I)(x0 - x_ss)]_0 */
static void lin_eval(const lin_motor_t *s, const double x0[2], double t, double x[2],
                     double *phi)
{
    double e[2][2];
    expm2(s->a, t, e);
    double d0 = x0[0] - s->xss[0], d1 = x0[1] - s->xss[1];
    x[0] = s->xss[0] + e[0][0] * d0 + e[0][1] * d1;
    x[1] = s->xss[1] + e[1][0] * d0 + e[1][1] * d1;
    if (phi != NULL) {
        double m0 = (e[0][0] - 1.0) * d0 + e[0][1] * d1;
        double m1 = e[1][0] * d0 + (e[1][1] - 1.0) * d1;
        double det = s->a[0][0] * s->a[1][1] - s->a[0][1] * s->a[1][0];
        *phi = s->xss[0] * t + (s->a[1][1] * m0 - s->a[0][1] * m1) / det;
    }
}

/* Runs wheel 0 on the jack stand at a constant duty from rest and returns the
 * largest deviations from the analytic solution over [0, t_end]. */
static void jack_step_errors(sim_plant_params_t p, double duty, double t_end, double *err_w,
                             double *err_i, double *err_phi, double *w_ss)
{
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridge(&pl, 0, AGV_BRIDGE_DRIVE, duty);
    double j = p.motor[0].inertia_kg_m2 + p.wheel_inertia_kg_m2;
    lin_motor_t lm = lin_motor(&p.motor[0], j, p.jack_bearing_nm_s_rad, duty * p.supply_v, 0.0);
    const double x0[2] = {0.0, 0.0};
    *err_w = *err_i = *err_phi = 0.0;
    long n = lround(t_end / 1e-3);
    for (long s = 1; s <= n; s++) {
        assert_int_equal(sim_plant_step(&pl, 1e-3), 0);
        double x[2], phi;
        lin_eval(&lm, x0, (double)s * 1e-3, x, &phi);
        sim_plant_truth_t t = truth(&pl);
        *err_w = fmax(*err_w, fabs(t.wheel_rad_s[0] - x[0]));
        *err_i = fmax(*err_i, fabs(t.current_a[0] - x[1]));
        *err_phi = fmax(*err_phi, fabs(t.wheel_angle_rad[0] - phi));
    }
    *w_ss = lm.xss[0];
}

/* ---- parameters ---------------------------------------------------------------------- */

static void test_presets_and_derived(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t pl;
    make(&pl, &p);
    /* M = 100 + 4*2; I_z = 9.417 + 4*2*(0.3^2 + 0.25^2) = 10.637; exact in
     * double up to rounding: 1e-12. */
    assert_near(sim_plant_mass_kg(&pl), 108.0, 1e-12);
    /* a and b are float in the geometry (0.30f = 0.3 + 1.2e-8): 1e-6. */
    assert_near(sim_plant_yaw_inertia_kg_m2(&pl), 10.637, 1e-6);
    /* J = 0.0576 (float preset) + 0.5*2*0.0762^2; the float field carries ~1e-9. */
    assert_near(sim_plant_wheel_inertia_kg_m2(&pl, 2), 0.0576 + 0.5 * 2.0 * 0.0762 * 0.0762,
                1e-8);
    /* g_max = 0.5 * 108 * 9.81 / 4 / sqrt(2) = 93.6457 N. */
    assert_near(sim_plant_traction_limit_n(&pl, 1), 0.5 * 108.0 * 9.81 / 4.0 / sqrt(2.0), 1e-9);
    /* 4096 counts x 24 per wheel revolution. */
    assert_near(sim_plant_rad_per_count(&pl), 2.0 * PI / 98304.0, 1e-18);
    /* Motor constants derived from Table 1's datasheet rows (docs/model.md,
     * Table 1; float presets: 1e-6 relative). */
    assert_near(p.motor[3].resistance_ohm, 0.175695, 1e-6);
    assert_near(p.motor[3].torque_const_nm_a, 1.27599, 1e-5);
    assert_near(p.motor[3].back_emf_v_s_rad, 1.81091, 1e-5);
    sim_plant_params_t q = preset(SIM_PRESET_PAPER);
    assert_near(q.motor[0].inductance_h, 0.5, 1e-7);
    assert_near(q.motor[0].inertia_kg_m2, 0.01, 1e-9);

    /* Validation. */
    assert_int_equal(sim_plant_params_from_preset(&q, (sim_plant_preset_t)7), -EINVAL);
    assert_int_equal(sim_plant_params_from_preset(NULL, SIM_PRESET_DEFAULT), -EINVAL);
    q = p;
    q.motor[2].inductance_h = 0.0;
    assert_int_equal(sim_plant_params_check(&q), -EINVAL);
    assert_int_equal(sim_plant_init(&pl, &q), -EINVAL);
    q = p;
    q.counter_bits = 24;
    assert_int_equal(sim_plant_params_check(&q), -EINVAL);
    q = p;
    q.max_substep_s = 2e-3;
    assert_int_equal(sim_plant_params_check(&q), -EINVAL);
    q = p;
    q.geometry.wheel[1].spin_sign = 0;
    assert_int_equal(sim_plant_params_check(&q), -EINVAL);
    q = p;
    q.slip_speed_m_s = NAN;
    assert_int_equal(sim_plant_params_check(&q), -EINVAL);
    assert_int_equal(sim_plant_params_check(&p), 0);

    /* Step argument checks and sub-step count. */
    make(&pl, &p);
    assert_int_equal(sim_plant_step(&pl, 0.0), -EINVAL);
    assert_int_equal(sim_plant_step(&pl, -1e-3), -EINVAL);
    assert_int_equal(sim_plant_step(&pl, NAN), -EINVAL);
    assert_int_equal(sim_plant_step(&pl, 2.0), -EINVAL);
    assert_near(sim_plant_time_s(&pl), 0.0, 0.0);
    /* The integrator's own sub-step: 50 us (reference), 1 ms (fast). */
    const double h_own = fast_mode() ? SIM_FAST_SUBSTEP_S : SIM_DEFAULT_SUBSTEP_S;
    assert_near(sim_plant_substep_s(&pl), h_own, 0.0);
    assert_int_equal(sim_plant_substeps(&pl, 1e-3), (int)lround(1e-3 / h_own));
    q = p;
    q.max_substep_s = 100e-6;
    make(&pl, &q);
    assert_int_equal(sim_plant_substeps(&pl, 1e-3), 10);
    q = p;
    q.integrator = (sim_integrator_t)2;
    assert_int_equal(sim_plant_params_check(&q), -EINVAL);
    make(&pl, &p);
    assert_int_equal(sim_plant_step(&pl, 1e-3), 0);
    assert_near(sim_plant_time_s(&pl), 1e-3, 1e-15);
}

/* ---- jack stand: the motor alone ----------------------------------------------------- */

static void test_jack_step_matches_analytic(void **state)
{
    (void)state;
    double ew, ei, ephi, wss;

    /* Default motor (complex poles, -176.8 +- 203 j 1/s), 12 V step, 0.3 s. */
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    jack_step_errors(p, 0.5, 0.3, &ew, &ei, &ephi, &wss);
    print_message("jack default 12 V, h = %g us: max |dW| = %.3g rad/s (of %.4g), max |di| = "
                  "%.3g A, max |dphi| = %.3g rad\n",
                  (fast_mode() ? SIM_FAST_SUBSTEP_S : SIM_DEFAULT_SUBSTEP_S) * 1e6, ew, wss, ei,
                  ephi);
    /* ROS2 is second order: the error is ~ (h |lambda|)^2 = (50e-6 * 269)^2
     * = 1.8e-4 of the response. Stated bounds: 2e-4 of the 6.5 rad/s speed,
     * 4e-4 of the ~68 A peak current (measured 1.4e-4 and 2.4e-4). The fast
     * integrator's 1 ms steps meet the same bounds (measured 9e-6 and
     * 1.2e-5). */
    assert_true(ew < 2e-4 * wss);
    assert_true(ei < 4e-4 * 68.0);
    assert_true(ephi < 1e-5);

    if (!fast_mode()) {
        /* The same at the 100 us upper bound of the brief: error x ~4. */
        p.max_substep_s = 100e-6;
        double ew100, ei100, ephi100;
        jack_step_errors(p, 0.5, 0.3, &ew100, &ei100, &ephi100, &wss);
        print_message("jack default 12 V, h = 100 us: max |dW| = %.3g, |di| = %.3g, |dphi| = "
                      "%.3g\n",
                      ew100, ei100, ephi100);
        assert_true(ew100 < 8e-4 * wss);
        /* About the integrator: second order, halving h divides the error by
         * ~4 (3..5 accepted). */
        assert_true(ew100 / ew > 3.0 && ew100 / ew < 5.0);
    } else {
        /* About the integrator: ROS4 is fourth order, halving h divides the
         * error by ~16 (10..22 accepted), at 250 and 125 us. */
        double e1, e2, dummy;
        p.max_substep_s = 250e-6;
        jack_step_errors(p, 0.5, 0.3, &e1, &dummy, &dummy, &wss);
        p.max_substep_s = 125e-6;
        jack_step_errors(p, 0.5, 0.3, &e2, &dummy, &dummy, &wss);
        print_message("jack default 12 V, fast: max |dW| = %.3g at 250 us, %.3g at 125 us "
                      "(ratio %.1f)\n",
                      e1, e2, e1 / e2);
        assert_true(e1 / e2 > 10.0 && e1 / e2 < 22.0);
    }

    /* Paper motor (real poles), with I_w: 24 V, 3 s. */
    p = preset(SIM_PRESET_PAPER);
    jack_step_errors(p, 1.0, 3.0, &ew, &ei, &ephi, &wss);
    print_message("jack paper 24 V: max |dW| = %.3g rad/s (of %.4g), |di| = %.3g A, |dphi| = "
                  "%.3g rad\n",
                  ew, wss, ei, ephi);
    /* Slow poles (|lambda| h <= 5e-4): 1e-6 relative. */
    assert_true(ew < 1e-6 * wss);
    assert_true(ei < 1e-5);
    assert_true(ephi < 1e-6);
}

static void test_jack_dc_gain(void **state)
{
    (void)state;
    for (int which = 0; which < 2; which++) {
        sim_plant_params_t p = preset(which == 0 ? SIM_PRESET_DEFAULT : SIM_PRESET_PAPER);
        p.wheel_inertia_kg_m2 = 0.0; /* the controller's motor exactly */
        sim_plant_t pl;
        make(&pl, &p);
        sim_plant_set_support(&pl, SIM_JACK_STAND);
        sim_plant_set_bridges(&pl, AGV_BRIDGE_DRIVE, (const double[4]){1.0, 1.0, 1.0, 1.0});
        run(&pl, which == 0 ? 1.0 : 8.0, 1e-3);
        const sim_motor_params_t *m = &p.motor[0];
        double gain = m->torque_const_nm_a /
                      (m->viscous_nm_s_rad * m->resistance_ohm +
                       m->torque_const_nm_a * m->back_emf_v_s_rad);
        sim_plant_truth_t t = truth(&pl);
        /* After > 20 slowest time constants the transient is < 1e-9. */
        assert_near(t.wheel_rad_s[1], gain * 24.0, 1e-6);
        /* docs/model.md, Reference figures: 13.09 rad/s, 1.68 A (default);
         * 2.3976 rad/s, 23.98 A (paper). */
        assert_near(t.wheel_rad_s[1], which == 0 ? 13.09 : 2.3976, which == 0 ? 2e-4 : 1e-4);
        assert_near(t.current_a[1], which == 0 ? 1.68 : 23.976, which == 0 ? 1e-4 : 1e-3);
    }

    /* docs/model.md, The Table 1 motor: its 1 V step settles (2 %) in 2.065 s and
     * rises 10-90 % in 1.135 s. Sampled at 1 ms: +-2 ms. */
    sim_plant_params_t p = preset(SIM_PRESET_PAPER);
    p.wheel_inertia_kg_m2 = 0.0;
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridge(&pl, 0, AGV_BRIDGE_DRIVE, 1.0 / 24.0);
    const double wss = 0.0999 * 1.0;
    double t10 = -1, t90 = -1, settle = 0;
    for (int s = 1; s <= 4000; s++) {
        sim_plant_step(&pl, 1e-3);
        double w = truth(&pl).wheel_rad_s[0], t = s * 1e-3;
        if (t10 < 0 && w >= 0.1 * 0.09990) t10 = t;
        if (t90 < 0 && w >= 0.9 * 0.09990) t90 = t;
        if (fabs(w - 0.09990) > 0.02 * 0.09990) settle = t;
    }
    (void)wss;
    assert_near(t90 - t10, 1.135, 2e-3);
    assert_near(settle, 2.065, 2e-3);
}

/* The identification's plant options (docs/simulation.md): a drive train's
 * Coulomb friction Tc tanh(W / w_s) and a motor whose leads are swapped at
 * the bridge. Steady state on the jack stand at duty d: Kt (d V - Ke W) / R
 * = (b + bearing) W + Tc sign(W) (tanh = 1 to 1e-16 at W / w_s > 20), so
 * W = (Kt d V / R - Tc) / (Kt Ke / R + b + bearing); the swapped motor turns
 * the other way, its true current is negative and its sensor (at the
 * bridge) reads it positive. */
static void test_jack_coulomb_and_swapped_leads(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    p.jack_bearing_nm_s_rad = 0.002;
    p.motor[0].coulomb_nm = 0.3;
    p.motor[1].coulomb_nm = 0.3;
    p.motor_reversed[1] = true;
    p.motor_reversed[2] = true;
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    const double d = 0.5;
    drive(&pl, ROTATE, d);
    run(&pl, 2.0, 1e-3);
    sim_plant_truth_t t = truth(&pl);
    sim_plant_sample_sensors(&pl);
    double meas[4];
    sim_plant_read_currents(&pl, meas);
    const sim_motor_params_t *m = &p.motor[0];
    const double v = d * sim_plant_bus_voltage(&pl);
    const double den = m->torque_const_nm_a * m->back_emf_v_s_rad / m->resistance_ohm +
                       m->viscous_nm_s_rad + p.jack_bearing_nm_s_rad;
    const double w_free = m->torque_const_nm_a * v / m->resistance_ohm / den;
    const double w_tc = (m->torque_const_nm_a * v / m->resistance_ohm - 0.3) / den;
    const double want[4] = {w_tc, -w_tc, -w_free, w_free};
    for (int k = 0; k < 4; k++) {
        assert_near(t.wheel_rad_s[k], want[k], 1e-6 * fabs(want[k]));
        const double i = (m->back_emf_v_s_rad * -fabs(want[k]) + v) / m->resistance_ohm;
        assert_near(t.current_a[k], want[k] > 0.0 ? i : -i, 1e-6 * i);
        assert_true(meas[k] > 0.5 * i); /* at the bridge: the sign of the duty */
    }
    print_message("Tc 0.3 N m: %.6f rad/s (analytic %.6f), free %.6f, swapped %.6f\n",
                  t.wheel_rad_s[0], w_tc, t.wheel_rad_s[3], t.wheel_rad_s[2]);
}

/* A coasting motor whose diodes conduct, stepped by a tick that is not a
 * whole number of the reference grid (1 ms / 10 in float, a hair above
 * 1e-4 s: 3 fine pieces of 33 333, 33 333, 33 334 ns): every step must make progress (the fast
 * integrator once met its own rounded-down grid point and looped) and the
 * current must decay to zero through the diodes. */
static void test_coast_odd_tick(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    drive(&pl, ROTATE, 0.8);
    for (unsigned k = 0; k < 4; k++) {
        sim_plant_set_load_torque(&pl, k, 20.0); /* ~16 A: the diodes take ~0.3 ms */
    }
    run(&pl, 0.5, 1e-3);
    assert_true(fabs(truth(&pl).current_a[0]) > 10.0);
    for (unsigned k = 0; k < 4; k++) {
        sim_plant_set_load_torque(&pl, k, 0.0);
    }
    sim_plant_set_bridges(&pl, AGV_BRIDGE_COAST, (const double[4]){0.0, 0.0, 0.0, 0.0});
    const double dt = (double)(1e-3f / 10.0f); /* 1.00000005e-4 s, as tests/ident steps */
    const double t_start = sim_plant_time_s(&pl);
    for (int s = 0; s < 2000; s++) {
        assert_int_equal(sim_plant_step(&pl, dt), 0);
    }
    assert_near(sim_plant_time_s(&pl) - t_start, 2000.0 * dt, 1e-6);
    assert_near(truth(&pl).current_a[0], 0.0, 1e-9);
}

static void test_jack_brake_and_load(void **state)
{
    (void)state;
    /* Brake from a running state: V = 0, the analytic free response. */
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridge(&pl, 2, AGV_BRIDGE_DRIVE, -0.75);
    run(&pl, 1.0, 1e-3);
    sim_plant_truth_t t0 = truth(&pl);
    double x0[2] = {t0.wheel_rad_s[2], t0.current_a[2]};
    sim_plant_set_bridge(&pl, 2, AGV_BRIDGE_BRAKE, 0.0);
    double j = sim_plant_wheel_inertia_kg_m2(&pl, 2);
    lin_motor_t lm = lin_motor(&p.motor[2], j, 0.0, 0.0, 0.0);
    double err = 0.0;
    for (int s = 1; s <= 200; s++) {
        sim_plant_step(&pl, 1e-3);
        double x[2];
        lin_eval(&lm, x0, s * 1e-3, x, NULL);
        err = fmax(err, fabs(truth(&pl).wheel_rad_s[2] - x[0]));
    }
    print_message("brake from %.3f rad/s: max |W - analytic| = %.3g rad/s\n", x0[0], err);
    /* Same accuracy class as the drive step: 2e-4 of the initial speed. */
    assert_true(err < 2e-4 * fabs(x0[0]));
    assert_true(fabs(truth(&pl).wheel_rad_s[2]) < 1e-6); /* stopped */

    /* External load on the stand: W_ss = (Kt V / R - T) / (b + Kt Ke / R). */
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridge(&pl, 1, AGV_BRIDGE_DRIVE, 0.5);
    sim_plant_set_load_torque(&pl, 1, 20.0);
    run(&pl, 1.0, 1e-3);
    const sim_motor_params_t *m = &p.motor[1];
    double wss = (m->torque_const_nm_a * 12.0 / m->resistance_ohm - 20.0) /
                 (m->viscous_nm_s_rad + m->torque_const_nm_a * m->back_emf_v_s_rad / m->resistance_ohm);
    assert_near(truth(&pl).wheel_rad_s[1], wss, 1e-6);
    /* Current carries the load: i = (T + b W) / Kt. */
    assert_near(truth(&pl).current_a[1], (20.0 + m->viscous_nm_s_rad * wss) / m->torque_const_nm_a,
                1e-5);
}

static void test_jack_coast_diodes(void **state)
{
    (void)state;
    /* Paper motor (L = 0.5 H: the diode phase lasts ~0.3 s), steady at 24 V,
     * then COAST. While the diodes conduct, V = -(Vs + 2 Vd) is constant, so
     * the analytic response applies until i reaches 0; after that i = 0 and
     * J W' = -b W. */
    sim_plant_params_t p = preset(SIM_PRESET_PAPER);
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridge(&pl, 0, AGV_BRIDGE_DRIVE, 1.0);
    run(&pl, 8.0, 1e-3);
    sim_plant_truth_t t0 = truth(&pl);
    double x0[2] = {t0.wheel_rad_s[0], t0.current_a[0]};
    assert_true(x0[1] > 23.9);
    double j = sim_plant_wheel_inertia_kg_m2(&pl, 0);
    double vc = p.supply_v + 2.0 * p.diode_drop_v;
    lin_motor_t lm = lin_motor(&p.motor[0], j, 0.0, -vc, 0.0);
    /* Zero crossing of the analytic current by bisection. */
    double lo = 0.0, hi = 2.0;
    for (int it = 0; it < 100; it++) {
        double mid = 0.5 * (lo + hi), x[2];
        lin_eval(&lm, x0, mid, x, NULL);
        if (x[1] > 0.0) lo = mid; else hi = mid;
    }
    const double t_star = lo;
    double x_star[2];
    lin_eval(&lm, x0, t_star, x_star, NULL);
    print_message("coast: diode conduction ends at %.4f s (analytic), W = %.5f rad/s\n", t_star,
                  x_star[0]);

    sim_plant_set_bridge(&pl, 0, AGV_BRIDGE_COAST, 0.0);
    double err = 0.0, t_zero = -1.0, prev_i = x0[1];
    const sim_motor_params_t *m = &p.motor[0];
    for (int s = 1; s <= 1500; s++) {
        sim_plant_step(&pl, 1e-3);
        double t = s * 1e-3;
        sim_plant_truth_t tr = truth(&pl);
        assert_true(tr.current_a[0] >= 0.0);        /* never reverses */
        assert_true(tr.current_a[0] <= prev_i);     /* decays monotonically */
        prev_i = tr.current_a[0];
        if (t_zero < 0.0 && tr.current_a[0] == 0.0) t_zero = t;
        double ref;
        if (t < t_star) {
            double x[2];
            lin_eval(&lm, x0, t, x, NULL);
            ref = x[0];
            /* Terminal voltage is the clamped diode voltage. */
            assert_near(tr.terminal_v[0], -vc, 1e-12);
        } else {
            ref = x_star[0] * exp(-m->viscous_nm_s_rad / j * (t - t_star));
        }
        /* Skip the step holding t_star: there the sub-step grid straddles it. */
        if (fabs(t - t_star) > 1e-3) err = fmax(err, fabs(tr.wheel_rad_s[0] - ref));
    }
    /* The current reaches 0 within the sub-step holding t_star (50 us), seen
     * at the next 1 ms sample. */
    assert_true(t_zero >= t_star && t_zero <= t_star + 1e-3 + 1e-9);
    /* The end of conduction is resolved to one sub-step (50 us): an error in W
     * of at most |W'| h ~ 2.4 * 50e-6 ~ 1e-4 rad/s; 2e-4 stated. */
    print_message("coast: max |W - analytic| = %.3g rad/s\n", err);
    assert_true(err < 2e-4);
    /* After conduction the open-circuit terminal shows the back-EMF. */
    sim_plant_truth_t tr = truth(&pl);
    assert_near(tr.terminal_v[0], m->back_emf_v_s_rad * tr.wheel_rad_s[0], 1e-12);
}

/* Ticks that are not a whole number of the fine grid's pieces (tick jitter:
 * 914858 ns here, 19 pieces of 48150.4 ns) while a diode conducts: each step
 * advances by its dt and ends, conduction still ends (the soak found a step
 * that never returned: a grid point rounded down was taken as the next one).
 * SIGALRM ends the test if a step hangs. */
static void test_coast_with_jittered_ticks_advances(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_PAPER);
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridge(&pl, 0, AGV_BRIDGE_DRIVE, 1.0);
    run(&pl, 8.0, 1e-3);
    assert_true(truth(&pl).current_a[0] > 23.9);
    sim_plant_set_bridge(&pl, 0, AGV_BRIDGE_COAST, 0.0);
    static const double dts[] = {914858e-9, 1000001e-9, 1085142e-9, 999999e-9, 1234567e-9};
    alarm(20);
    bool ended = false;
    for (int s = 0; s < 1500; s++) {
        const double dt = dts[s % 5];
        const double t_before = sim_plant_time_s(&pl);
        assert_int_equal(sim_plant_step(&pl, dt), 0);
        assert_near(sim_plant_time_s(&pl) - t_before, dt, 1e-9);
        ended = ended || truth(&pl).current_a[0] == 0.0;
    }
    alarm(0);
    assert_true(ended);
}

static void test_coast_emf_above_clamp_conducts(void **state)
{
    (void)state;
    /* A wheel spun (externally) so fast that Ke |W| exceeds Vs + 2 Vd makes
     * the diodes conduct against the EMF: the current opposes the motion and
     * flows into the supply (I_supply < 0), braking until the EMF is below
     * the clamp. Default motor: clamp 25.4 V = Ke * 14.03 rad/s. */
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_wheel_speeds(&pl, (const double[4]){20.0, 10.0, 0.0, 0.0});
    sim_plant_step(&pl, 1e-4);
    sim_plant_truth_t t = truth(&pl);
    assert_true(t.current_a[0] < -1.0);  /* conducting, braking */
    assert_near(t.current_a[1], 0.0, 0.0); /* 10 rad/s: 18.1 V < clamp, open */
    assert_true(t.supply_current_a < 0.0);
    run(&pl, 1.0, 1e-3);
    t = truth(&pl);
    double w_clamp = (p.supply_v + 2.0 * p.diode_drop_v) / p.motor[0].back_emf_v_s_rad;
    assert_true(t.wheel_rad_s[0] < w_clamp + 1e-3);
    assert_near(t.current_a[0], 0.0, 0.0);
}

/* ---- on the ground ------------------------------------------------------------------ */

/* Steady wheel speed with the motor torque balancing viscous loss and rolling
 * resistance (g = 0 by symmetry): Kt (V - Ke W) / R = b W + mu N r tanh(W / w_s),
 * solved by bisection (the left side falls, the right side rises with W). */
static double steady_wheel_speed(const sim_plant_params_t *p, double volts)
{
    const sim_motor_params_t *m = &p->motor[0];
    double n = (p->body_mass_kg + 4.0 * p->wheel_mass_kg) * p->gravity_m_s2 / 4.0;
    double r = (double)p->geometry.wheel_radius_m;
    double lo = 0.0, hi = volts / m->back_emf_v_s_rad;
    for (int it = 0; it < 200; it++) {
        double w = 0.5 * (lo + hi);
        double res = m->torque_const_nm_a * (volts - m->back_emf_v_s_rad * w) / m->resistance_ohm -
                     m->viscous_nm_s_rad * w -
                     p->rolling_mu * n * r * tanh(w / p->rolling_sign_speed_rad_s) *
                         (1.0 + (p->static_ratio - 1.0) /
                                    (1.0 + (w / p->stribeck_speed_rad_s) * (w / p->stribeck_speed_rad_s)));
        if (res > 0.0) lo = w; else hi = w;
    }
    return 0.5 * (lo + hi);
}

static void test_ground_straight_steady(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t pl;
    make(&pl, &p);
    drive(&pl, FORWARD, 0.5);
    run(&pl, 3.0, 1e-3);
    sim_plant_truth_t t = truth(&pl);
    double w = steady_wheel_speed(&p, 12.0);
    double r = 0.0762;
    print_message("straight 12 V: W = %.6f (hand %.6f), vx = %.6f m/s (hand %.6f), vy = %.2g, "
                  "wz = %.2g, y = %.2g, theta = %.2g\n",
                  t.wheel_rad_s[0], w, t.vx_m_s, r * w, t.vy_m_s, t.wz_rad_s, t.y_m, t.theta_rad);
    /* Rolling resistance (1.01 N m per wheel) lowers the speed from the
     * no-load 6.545 rad/s to the hand-solved 6.469 rad/s; after 3 s (> 20
     * time constants of the slowest, vehicle-inertia mode) the residue is
     * < 1e-6 of it. */
    assert_near(t.vx_m_s, r * w, 1e-6);
    for (int k = 0; k < 4; k++) {
        assert_near(t.wheel_rad_s[k], FORWARD[k] * w, 1e-5);
        assert_near(t.contact_force_n[k], 0.0, 1e-3); /* nothing to push against */
    }
    /* Symmetric drive: no lateral or yaw motion beyond round-off. */
    assert_near(t.vy_m_s, 0.0, 1e-9);
    assert_near(t.wz_rad_s, 0.0, 1e-9);
    assert_near(t.y_m, 0.0, 1e-9);
    assert_near(t.theta_rad, 0.0, 1e-9);
    assert_true(t.x_m > 1.0);

    /* Pure +Y (paper A column 2: W ~ [1, -1, -1, 1]): the same steady wheel
     * speed by symmetry, vy = r W, no X or yaw motion. */
    static const double LEFT[4] = {1.0, -1.0, -1.0, 1.0};
    make(&pl, &p);
    drive(&pl, LEFT, 0.5);
    run(&pl, 3.0, 1e-3);
    t = truth(&pl);
    assert_near(t.vy_m_s, r * w, 1e-6);
    assert_near(t.vx_m_s, 0.0, 1e-9);
    assert_near(t.wz_rad_s, 0.0, 1e-9);
    assert_true(t.y_m > 1.0);
}

static void test_ground_pure_rotation(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t pl;
    make(&pl, &p);
    drive(&pl, ROTATE, 0.4);
    run(&pl, 4.0, 1e-3);
    sim_plant_truth_t t = truth(&pl);
    double w = steady_wheel_speed(&p, 0.4 * 24.0);
    /* W = (c / r) wz with c = -(a + b) = -0.55 m: positive W turns clockwise. */
    double wz = 0.0762 * w / -0.55;
    print_message("rotation 9.6 V: wz = %.6f rad/s (hand %.6f), |x|,|y| = %.2g, %.2g\n",
                  t.wz_rad_s, wz, t.x_m, t.y_m);
    assert_near(t.wz_rad_s, wz, 1e-6);
    /* Pure yaw: the centre does not move (round-off only). */
    assert_near(t.x_m, 0.0, 1e-9);
    assert_near(t.y_m, 0.0, 1e-9);
    assert_near(t.xdot_m_s, 0.0, 1e-9);
    assert_near(t.ydot_m_s, 0.0, 1e-9);
}

static void test_glide_momentum(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    p.rolling_mu = 0.0;
    for (int k = 0; k < 4; k++) p.motor[k].viscous_nm_s_rad = 0.0;
    sim_plant_t pl;

    /* (a) Translation with matched wheels, bridges open: nothing acts on the
     * body, momentum M q and the pose rate stay exactly constant. */
    make(&pl, &p);
    sim_plant_set_pose(&pl, 0.0, 0.0, 0.4);
    sim_plant_set_world_velocity(&pl, 0.6, -0.3, 0.0);
    sim_plant_match_wheels_to_body(&pl);
    run(&pl, 2.0, 1e-3);
    sim_plant_truth_t t = truth(&pl);
    assert_near(t.xdot_m_s, 0.6, 1e-9);
    assert_near(t.ydot_m_s, -0.3, 1e-9);
    assert_near(t.thetadot_rad_s, 0.0, 1e-9);
    assert_near(t.x_m, 1.2, 1e-8);
    assert_near(t.y_m, -0.6, 1e-8);

    /* (b) Straight glide with the wheels spinning faster than the body: slip
     * transfers momentum. Along X with all wheels alike, M vx + sum J w_fwd / r
     * is invariant, so the common final speed is
     * v = (M v0 + 4 J w0 / r) / (M + 4 J / r^2); kinetic energy is lost. */
    make(&pl, &p);
    const double v0 = 0.5, r = 0.0762, wf0 = 0.8 / r;
    sim_plant_set_world_velocity(&pl, v0, 0.0, 0.0);
    double w[4];
    for (int k = 0; k < 4; k++) w[k] = FORWARD[k] * wf0;
    sim_plant_set_wheel_speeds(&pl, w);
    double m = sim_plant_mass_kg(&pl), j = sim_plant_wheel_inertia_kg_m2(&pl, 0);
    double e0 = truth(&pl).kinetic_energy_j;
    double inv0 = m * v0 + 4.0 * j * wf0 / r, worst = 0.0;
    for (int s = 0; s < 500; s++) {
        sim_plant_step(&pl, 1e-3);
        t = truth(&pl);
        double inv = m * t.xdot_m_s;
        for (int k = 0; k < 4; k++) inv += j * FORWARD[k] * t.wheel_rad_s[k] / r;
        worst = fmax(worst, fabs(inv - inv0));
    }
    print_message("glide: max drift of the linear invariant %.3g kg m/s (of %.4g)\n", worst, inv0);
    /* A linear invariant is kept by a Rosenbrock scheme with the exact
     * Jacobian up to round-off (10^4 sub-steps with ~100 N stiff terms):
     * 1e-8 relative. */
    assert_true(worst < 1e-8 * inv0);
    double v_end = inv0 / (m + 4.0 * j / (r * r));
    assert_near(t.xdot_m_s, v_end, 1e-6);
    assert_near(t.wheel_rad_s[0] * r, v_end, 1e-6);
    assert_true(t.kinetic_energy_j < e0);

    /* (c) General glide (translation + rotation): the wheels must follow the
     * rotating body twist, so momentum is exchanged with them, but energy is
     * only ever dissipated by slip: it never increases, and the loss is tiny. */
    make(&pl, &p);
    sim_plant_set_world_velocity(&pl, 0.5, 0.2, 0.3);
    sim_plant_match_wheels_to_body(&pl);
    double e_prev = truth(&pl).kinetic_energy_j, e_start = e_prev;
    for (int s = 0; s < 2000; s++) {
        sim_plant_step(&pl, 1e-3);
        double e = truth(&pl).kinetic_energy_j;
        assert_true(e <= e_prev * (1.0 + 1e-12));
        e_prev = e;
    }
    print_message("glide with rotation: energy %.6f -> %.6f J\n", e_start, e_prev);
    assert_true(e_prev > 0.999 * e_start);
}

static void test_overdrive_slip_saturates(void **state)
{
    (void)state;
    /* 24 V on all wheels from rest: the motor's 174 N m stall torque far
     * exceeds r g_max = 7.1 N m, the wheels spin up and slide. */
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t pl;
    make(&pl, &p);
    drive(&pl, FORWARD, 1.0);
    run(&pl, 0.05, 1e-3);
    double gmax = sim_plant_traction_limit_n(&pl, 0);
    sim_plant_truth_t a = truth(&pl);
    sim_plant_step(&pl, 1e-3);
    sim_plant_truth_t b = truth(&pl);
    for (int k = 0; k < 4; k++) {
        assert_true(b.slip_m_s[k] > 0.3); /* tanh(60) = 1: saturated */
        assert_true(b.contact_force_n[k] <= gmax);
        assert_near(b.contact_force_n[k], gmax, 1e-9 * gmax);
    }
    /* Body acceleration at the traction limit: 4 g_max / M = 3.4686 m/s^2 =
     * mu g / sqrt(2) for a centred load. Finite difference over 1 ms of a
     * constant acceleration: exact up to round-off. */
    double acc = (b.xdot_m_s - a.xdot_m_s) / 1e-3;
    print_message("overdrive: slip %.3f m/s, g = %.4f N (limit %.4f), a = %.5f m/s^2 (limit "
                  "%.5f)\n",
                  b.slip_m_s[0], b.contact_force_n[0], gmax, acc, 4.0 * gmax / 108.0);
    assert_near(acc, 0.5 * 9.81 / sqrt(2.0), 1e-6);
    assert_near(b.ydot_m_s, 0.0, 1e-9);
}

static void test_net_force_equals_mass_acceleration(void **state)
{
    (void)state;
    /* Unequal voltages: the body translates in X and Y and turns, partly in
     * slip. Newton: F = M a, Mz = I_z thetadd, with a from the central
     * difference of the true velocity over +-0.1 ms. */
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_bridges(&pl, AGV_BRIDGE_DRIVE, (const double[4]){0.30, 0.05, -0.10, 0.20});
    double m = sim_plant_mass_kg(&pl), iz = sim_plant_yaw_inertia_kg_m2(&pl);
    const double h = 1e-4;
    double worst_f = 0.0, worst_m = 0.0, peak_f = 0.0, peak_m = 0.0;
    sim_plant_truth_t prev = truth(&pl), cur;
    sim_plant_step(&pl, h);
    cur = truth(&pl);
    for (int s = 0; s < 20000; s++) {
        sim_plant_step(&pl, h);
        sim_plant_truth_t next = truth(&pl);
        if (s > 100) { /* after the first 10 ms of electrical transient */
            double ax = (next.xdot_m_s - prev.xdot_m_s) / (2 * h);
            double ay = (next.ydot_m_s - prev.ydot_m_s) / (2 * h);
            double al = (next.thetadot_rad_s - prev.thetadot_rad_s) / (2 * h);
            worst_f = fmax(worst_f, fmax(fabs(m * ax - cur.force_world_n[0]),
                                         fabs(m * ay - cur.force_world_n[1])));
            worst_m = fmax(worst_m, fabs(iz * al - cur.moment_nm));
            peak_f = fmax(peak_f, hypot(cur.force_world_n[0], cur.force_world_n[1]));
            peak_m = fmax(peak_m, fabs(cur.moment_nm));
        }
        prev = cur;
        cur = next;
    }
    sim_plant_truth_t t = cur;
    print_message("F = M a: max |M a - F| = %.3g N (peak |F| %.4g N), max |Iz al - Mz| = %.3g N m "
                  "(peak %.4g); end: v = (%.3f, %.3f) wz = %.3f\n",
                  worst_f, peak_f, worst_m, peak_m, t.vx_m_s, t.vy_m_s, t.wz_rad_s);
    assert_true(fabs(t.vy_m_s) > 0.05 && fabs(t.wz_rad_s) > 0.05); /* really 3-D motion */
    /* The central difference is exact to O(h^2 F''); 1 % of the peak force is
     * the stated bound (it is met with a wide margin). */
    assert_true(worst_f < 0.01 * peak_f);
    assert_true(worst_m < 0.01 * peak_m);

    /* The body-frame force is the world force rotated by theta. */
    double ct = cos(t.theta_rad), st = sin(t.theta_rad);
    assert_near(t.force_body_n[0], ct * t.force_world_n[0] + st * t.force_world_n[1], 1e-9);
    assert_near(t.force_body_n[1], -st * t.force_world_n[0] + ct * t.force_world_n[1], 1e-9);
}

static void test_energy_balance(void **state)
{
    (void)state;
    /* Power: sum V i = d/dt(kinetic + magnetic) + R i^2 + b W^2 + tau_roll W
     * + (Ke - Kt) i W (gear loss) + sum g s (slip). Integrated by the
     * trapezoid rule over 0.5 s of a transient with slip. */
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_bridges(&pl, AGV_BRIDGE_DRIVE, (const double[4]){0.6, 0.2, -0.4, 0.1});
    const double h = 1e-4;
    double e0 = truth(&pl).kinetic_energy_j, acc = 0.0, in_total = 0.0, prev_p = 0.0;
    for (int s = 0; s < 5000; s++) {
        sim_plant_truth_t t = truth(&pl);
        double pw = 0.0, pin = 0.0;
        for (int k = 0; k < 4; k++) {
            const sim_motor_params_t *m = &p.motor[k];
            double i = t.current_a[k], w = t.wheel_rad_s[k];
            pin += t.terminal_v[k] * i;
            pw += t.terminal_v[k] * i - m->resistance_ohm * i * i - m->viscous_nm_s_rad * w * w -
                  t.rolling_torque_nm[k] * w -
                  (m->back_emf_v_s_rad - m->torque_const_nm_a) * i * w -
                  t.contact_force_n[k] * t.slip_m_s[k];
        }
        if (s > 0) {
            acc += 0.5 * h * (prev_p + pw);
            in_total += fabs(pin) * h;
        }
        prev_p = pw;
        sim_plant_step(&pl, h);
    }
    sim_plant_truth_t t = truth(&pl);
    double pw = 0.0;
    for (int k = 0; k < 4; k++) {
        const sim_motor_params_t *m = &p.motor[k];
        double i = t.current_a[k], w = t.wheel_rad_s[k];
        pw += t.terminal_v[k] * i - m->resistance_ohm * i * i - m->viscous_nm_s_rad * w * w -
              t.rolling_torque_nm[k] * w - (m->back_emf_v_s_rad - m->torque_const_nm_a) * i * w -
              t.contact_force_n[k] * t.slip_m_s[k];
    }
    acc += 0.5 * h * (prev_p + pw);
    double de = t.kinetic_energy_j - e0;
    print_message("energy: stored %.4f J, integrated net power %.4f J, input %.2f J\n", de, acc,
                  in_total);
    /* Trapezoid quadrature of the power (which has fast electrical edges):
     * 1e-3 of the energy that went in. */
    assert_near(de, acc, 1e-3 * in_total);
}

static void test_substep_convergence(void **state)
{
    (void)state;
    /* A ground run with slip, stick and turning: end state at the default
     * sub-step and at 100 us against a 5 us reference. */
    double ref[6] = {0}, res[2][6];
    const double hs[3] = {5e-6, 0.0 /* the integrator's own */, 100e-6};
    for (int c = 0; c < 3; c++) {
        sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
        p.max_substep_s = hs[c];
        sim_plant_t pl;
        make(&pl, &p);
        for (int s = 0; s < 1000; s++) {
            double u = 0.6 * sin(2.0 * PI * s / 400.0);
            sim_plant_set_bridges(&pl, AGV_BRIDGE_DRIVE,
                                  (const double[4]){0.5 + u, 0.1, -0.3 + u, -0.2});
            sim_plant_step(&pl, 1e-3);
        }
        sim_plant_truth_t t = truth(&pl);
        double *o = c == 0 ? ref : res[c - 1];
        o[0] = t.x_m; o[1] = t.y_m; o[2] = t.theta_rad;
        o[3] = t.vx_m_s; o[4] = t.wheel_rad_s[0]; o[5] = t.current_a[0];
    }
    double e[2] = {0, 0};
    for (int c = 0; c < 2; c++) {
        for (int k = 0; k < 3; k++) e[c] = fmax(e[c], fabs(res[c][k] - ref[k]));
    }
    print_message("sub-step convergence (1 s of slip/stick manoeuvre): pose error %.3g m|rad at "
                  "%g us, %.3g at 100 us; ref pose (%.4f, %.4f, %.4f)\n",
                  e[0], (fast_mode() ? SIM_FAST_SUBSTEP_S : SIM_DEFAULT_SUBSTEP_S) * 1e6, e[1],
                  ref[0], ref[1], ref[2]);
    /* Pose within 1 mm / 1 mrad of the fine reference at either sub-step. */
    assert_true(e[0] < 1e-3);
    assert_true(e[1] < 1e-3);
}

/* The manoeuvre of test_stiff_stability: sinusoidal differential drive
 * with slip (turning ~50 degrees), then a steady straight push. */
static sim_plant_truth_t stiff_run(double h, double s0, double *max_g, double *g_lim)
{
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    p.max_substep_s = h;
    p.slip_speed_m_s = s0;
    sim_plant_t pl;
    make(&pl, &p);
    *max_g = 0.0;
    *g_lim = sim_plant_traction_limit_n(&pl, 0);
    for (int s = 0; s < 5000; s++) {
        double u = 0.5 * sin(2.0 * PI * s / 1500.0);
        double d[4] = {0.3 + u, 0.3 - u, -0.3 + u, -0.3 - u};
        if (s > 3000) d[0] = d[1] = d[2] = d[3] = 0.25;
        sim_plant_set_bridges(&pl, AGV_BRIDGE_DRIVE, d);
        sim_plant_step(&pl, 1e-3);
        sim_plant_truth_t t = truth(&pl);
        for (int k = 0; k < 4; k++) *max_g = fmax(*max_g, fabs(t.contact_force_n[k]));
    }
    return truth(&pl);
}

static void test_stiff_stability(void **state)
{
    (void)state;
    /* Contact 10x stiffer than the default (s0 = 0.5 mm/s: contact time
     * constant J / (r^2 g_max / s0) = 17 us) integrated with one 1 ms
     * sub-step per step, i.e. h / tau = 58: an explicit scheme would blow
     * up; the L-stable scheme stays bounded and close to a 20 us reference. */
    double mg_ref, mg_big, lim;
    sim_plant_truth_t ref = stiff_run(20e-6, 0.0005, &mg_ref, &lim);
    sim_plant_truth_t big = stiff_run(1e-3, 0.0005, &mg_big, &lim);
    double e = fmax(fabs(big.x_m - ref.x_m), fmax(fabs(big.y_m - ref.y_m),
                                                  fabs(big.theta_unwrapped_rad - ref.theta_unwrapped_rad)));
    print_message("stiff contact, h = 1 ms: pose error %.3g m|rad after 5 s (pose %.4f, %.4f, "
                  "%.4f), max |g| %.3f N (limit %.3f)\n",
                  e, ref.x_m, ref.y_m, ref.theta_unwrapped_rad, mg_big, lim);
    assert_true(isfinite(big.x_m) && isfinite(big.wheel_rad_s[0]));
    /* The force never overshoots the traction limit (tanh bounds it) and the
     * end state agrees to 1 % of the 0.82 m travelled. */
    assert_true(mg_big <= lim);
    assert_true(e < 0.01 * 0.82);
    /* Steady end phase: wheel speeds identical to the reference (the steady
     * state does not depend on the sub-step). */
    assert_near(big.wheel_rad_s[0], ref.wheel_rad_s[0], 1e-6);
}

/* ---- sensors ---------------------------------------------------------------------- */

static void test_encoder_counts_and_wrap(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    p.encoder_polarity[2] = -1;
    p.encoder_offset[3] = 65530;
    sim_plant_t pl;
    make(&pl, &p);
    /* Hand vectors, 98304 counts per wheel rev: 1 rad = 15645.56 counts. */
    sim_plant_set_wheel_angle(&pl, 0, 1.0);
    sim_plant_set_wheel_angle(&pl, 1, -1.0);   /* floor(-15645.56) = -15646 -> 49890 */
    sim_plant_set_wheel_angle(&pl, 2, 1.0);    /* polarity -1: -15646 -> 49890 */
    sim_plant_set_wheel_angle(&pl, 3, 0.001);  /* 15.6 -> 15; + 65530 = 65545 -> 9 */
    sim_plant_sample_sensors(&pl);
    uint32_t c[4];
    sim_plant_read_encoders(&pl, c);
    assert_int_equal(c[0], 15645);
    assert_int_equal(c[1], 49890);
    assert_int_equal(c[2], 49890);
    assert_int_equal(c[3], 9);
    /* 4.5 rad = 70405.0 counts (wraps once: 4869). */
    sim_plant_set_wheel_angle(&pl, 0, 4.5);
    sim_plant_sample_sensors(&pl);
    sim_plant_read_encoders(&pl, c);
    assert_int_equal(c[0], 70405 - 65536);

    /* 32-bit counter: no wrap at 2^16; -1 count -> 0xFFFFFFFF. */
    p = preset(SIM_PRESET_DEFAULT);
    p.counter_bits = 32;
    make(&pl, &p);
    sim_plant_set_wheel_angle(&pl, 0, 4.5);
    sim_plant_set_wheel_angle(&pl, 1, -1e-6);
    sim_plant_sample_sensors(&pl);
    sim_plant_read_encoders(&pl, c);
    assert_int_equal(c[0], 70405);
    assert_int_equal(c[1], 0xFFFFFFFFu);

    /* Running on the stand: every sample is floor(angle / rad_per_count)
     * mod 2^16, and the counter wraps several times. */
    p = preset(SIM_PRESET_DEFAULT);
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridge(&pl, 0, AGV_BRIDGE_DRIVE, 1.0);
    sim_plant_set_bridge(&pl, 1, AGV_BRIDGE_DRIVE, -1.0);
    double rpc = 2.0 * PI / 98304.0;
    int wraps = 0;
    uint32_t last = 0;
    for (int s = 0; s < 1000; s++) {
        sim_plant_step(&pl, 1e-3);
        sim_plant_read_encoders(&pl, c);
        sim_plant_truth_t t = truth(&pl);
        for (int k = 0; k < 2; k++) {
            long long n = (long long)floor(t.wheel_angle_rad[k] / rpc);
            assert_int_equal(c[k], (uint32_t)((unsigned long long)n & 0xFFFFull));
        }
        if (c[0] < last) wraps++;
        last = c[0];
    }
    assert_true(wraps >= 2);
}

static void test_current_noise_statistics(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    p.adc_model = SIM_ADC_END; /* the point sample (the mean's: test_adc_*) */
    p.current_noise_sigma_a = 0.05;
    p.supply_noise_sigma_v = 0.1;
    p.seed = 12345;
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    /* Stalled rotor at a fixed voltage: a constant true current. */
    sim_plant_fault_motor_stall(&pl, 0, true);
    sim_plant_set_bridge(&pl, 0, AGV_BRIDGE_DRIVE, 0.1);
    run(&pl, 0.1, 1e-3);
    const double i_true = 2.4 / p.motor[0].resistance_ohm;
    const int n = 40000;
    double sum[4] = {0}, sq[4] = {0}, vs = 0, vq = 0, cross = 0;
    double prev = 0;
    for (int s = 0; s < n; s++) {
        sim_plant_step(&pl, 1e-3);
        double i[4];
        sim_plant_read_currents(&pl, i);
        for (int k = 0; k < 4; k++) {
            double e = i[k] - (k == 0 ? i_true : 0.0);
            sum[k] += e;
            sq[k] += e * e;
        }
        cross += (i[1]) * prev; /* lag-1 correlation of wheel 1 */
        prev = i[1];
        double v = sim_plant_read_supply(&pl) - 24.0;
        vs += v;
        vq += v * v;
    }
    for (int k = 0; k < 4; k++) {
        double mean = sum[k] / n, sd = sqrt(sq[k] / n - mean * mean);
        /* Mean: 5 standard errors (5 * 0.05 / sqrt(40000) = 1.25e-3);
         * sd: 5 standard errors of the sd (5 * 0.05 / sqrt(2n) = 8.8e-4). */
        assert_near(mean, 0.0, 1.25e-3);
        assert_near(sd, 0.05, 8.8e-4);
    }
    /* White: lag-1 correlation within 5 / sqrt(n) = 0.025 of 0. */
    assert_near(cross / n / (0.05 * 0.05), 0.0, 0.025);
    double vm = vs / n;
    assert_near(vm, 0.0, 5 * 0.1 / sqrt(n));
    assert_near(sqrt(vq / n - vm * vm), 0.1, 5 * 0.1 / sqrt(2.0 * n));

    /* ADC quantisation and clipping: every sample a multiple of the lsb,
     * within lsb/2 of the truth (noise off), clipped at full scale. */
    p = preset(SIM_PRESET_DEFAULT);
    p.adc_model = SIM_ADC_END;
    p.current_lsb_a = 0.02;
    p.current_full_scale_a = 50.0;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridge(&pl, 0, AGV_BRIDGE_DRIVE, 0.3);
    sim_plant_set_bridge(&pl, 1, AGV_BRIDGE_DRIVE, 1.0); /* start-up peak > 50 A */
    bool clipped = false;
    for (int s = 0; s < 200; s++) {
        sim_plant_step(&pl, 1e-4);
        double i[4];
        sim_plant_read_currents(&pl, i);
        sim_plant_truth_t t = truth(&pl);
        for (int k = 0; k < 2; k++) {
            double q = i[k] / 0.02;
            assert_near(q, round(q), 1e-9);
            if (fabs(t.current_a[k]) < 50.0) {
                assert_true(fabs(i[k] - t.current_a[k]) <= 0.01 + 1e-12);
            } else {
                assert_near(i[k], 50.0, 1e-12);
                clipped = true;
            }
        }
    }
    assert_true(clipped);
}

static void test_determinism(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    p.current_noise_sigma_a = 0.05;
    p.supply_noise_sigma_v = 0.02;
    p.seed = 777;
    sim_plant_t a, b, c;
    make(&a, &p);
    make(&b, &p);
    p.seed = 778;
    make(&c, &p);
    bool differs = false;
    for (int s = 0; s < 500; s++) {
        double u[4] = {0.3 * sin(s * 0.01), 0.2, -0.25, -0.1 * cos(s * 0.02)};
        sim_plant_t *all[3] = {&a, &b, &c};
        for (int k = 0; k < 3; k++) {
            sim_plant_set_bridges(all[k], AGV_BRIDGE_DRIVE, u);
            sim_plant_fault_encoder_jitter(all[k], 3, 2);
            sim_plant_step(all[k], 1e-3);
        }
        sim_plant_truth_t ta = truth(&a), tb = truth(&b);
        assert_memory_equal(sim_plant_sensors(&a), sim_plant_sensors(&b),
                            sizeof(sim_plant_sensors_t));
        assert_memory_equal(&ta, &tb, sizeof ta);
        if (memcmp(sim_plant_sensors(&a)->current_a, sim_plant_sensors(&c)->current_a,
                   sizeof(double) * 4) != 0) {
            differs = true;
        }
    }
    assert_true(differs);
    /* Reset replays the same sequence. */
    double first[4];
    sim_plant_reset(&a);
    sim_plant_reset(&b);
    sim_plant_step(&a, 1e-3);
    sim_plant_read_currents(&a, first);
    sim_plant_step(&b, 1e-3);
    assert_memory_equal(first, sim_plant_sensors(&b)->current_a, sizeof first);
}

/* ---- faults -------------------------------------------------------------------------- */

static void test_fault_dead_encoder_and_glitch(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridges(&pl, AGV_BRIDGE_DRIVE, (const double[4]){0.5, 0.5, 0.5, 0.5});
    run(&pl, 0.2, 1e-3);
    uint32_t c0[4], c[4];
    sim_plant_read_encoders(&pl, c0);
    sim_plant_fault_encoder_dead(&pl, 1, true);
    sim_plant_fault_encoder_glitch(&pl, 2, 1000);
    run(&pl, 0.1, 1e-3);
    sim_plant_read_encoders(&pl, c);
    sim_plant_truth_t t = truth(&pl);
    double rpc = sim_plant_rad_per_count(&pl);
    assert_int_equal(c[1], c0[1]);                       /* frozen */
    assert_true(t.wheel_rad_s[1] > 5.0);                 /* although the wheel turns */
    uint32_t expect0 = (uint32_t)((unsigned long long)(long long)floor(t.wheel_angle_rad[0] / rpc) & 0xFFFF);
    uint32_t expect2 = (uint32_t)((unsigned long long)((long long)floor(t.wheel_angle_rad[2] / rpc) + 1000) & 0xFFFF);
    assert_int_equal(c[0], expect0);                     /* healthy */
    assert_int_equal(c[2], expect2);                     /* shifted by the glitch */
    /* Revived: counts again from the true angle (the lost counts are gone). */
    sim_plant_fault_encoder_dead(&pl, 1, false);
    sim_plant_step(&pl, 1e-3);
    sim_plant_read_encoders(&pl, c);
    t = truth(&pl);
    assert_int_equal(c[1], (uint32_t)((unsigned long long)(long long)floor(t.wheel_angle_rad[1] / rpc) & 0xFFFF));

    /* Jitter: within +-3 counts of the clean value, and not always zero. */
    sim_plant_fault_encoder_jitter(&pl, 0, 3);
    bool moved = false;
    for (int s = 0; s < 200; s++) {
        sim_plant_step(&pl, 1e-3);
        sim_plant_read_encoders(&pl, c);
        t = truth(&pl);
        long long clean = (long long)floor(t.wheel_angle_rad[0] / rpc);
        long long d = ((long long)c[0] - (clean & 0xFFFF) + 65536 + 32768) % 65536 - 32768;
        assert_true(d >= -3 && d <= 3);
        if (d != 0) moved = true;
    }
    assert_true(moved);
}

static void test_fault_stall_and_supply_resistance(void **state)
{
    (void)state;
    /* All rotors locked, full duty, source with 20 mOhm internal resistance:
     * i = Vs / (R + 4 Rs) per motor, V_bus = Vs - 4 Rs i (hand-solved). */
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    p.supply_resistance_ohm = 0.02;
    sim_plant_t pl;
    make(&pl, &p);
    for (unsigned k = 0; k < 4; k++) sim_plant_fault_motor_stall(&pl, k, true);
    drive(&pl, FORWARD, 1.0);
    run(&pl, 0.1, 1e-3); /* 35 electrical time constants */
    sim_plant_truth_t t = truth(&pl);
    double r = p.motor[0].resistance_ohm;
    double i = 24.0 / (r + 4.0 * 0.02);
    for (int k = 0; k < 4; k++) {
        assert_near(t.wheel_rad_s[k], 0.0, 0.0);
        assert_near(t.wheel_angle_rad[k], 0.0, 0.0);
        assert_near(fabs(t.current_a[k]), i, 1e-6);
    }
    assert_near(t.bus_v, 24.0 - 4.0 * 0.02 * i, 1e-6);
    assert_near(sim_plant_read_supply(&pl), 24.0 - 4.0 * 0.02 * i, 1e-6);
    /* Locked wheels on the floor hold the vehicle. */
    assert_near(t.xdot_m_s, 0.0, 0.0);

    /* One wheel stalled while driving on the ground: that wheel stays at 0
     * and slides (slip = -k . nu) while the others push. */
    p = preset(SIM_PRESET_DEFAULT);
    make(&pl, &p);
    drive(&pl, FORWARD, 0.5);
    run(&pl, 1.0, 1e-3);
    sim_plant_fault_motor_stall(&pl, 3, true);
    run(&pl, 0.5, 1e-3);
    t = truth(&pl);
    assert_near(t.wheel_rad_s[3], 0.0, 0.0);
    assert_true(t.slip_m_s[3] < -0.01);
    assert_near(t.contact_force_n[3], -sim_plant_traction_limit_n(&pl, 3), 1.0);
    /* Cleared: the wheel turns again. */
    sim_plant_fault_motor_stall(&pl, 3, false);
    run(&pl, 0.5, 1e-3);
    assert_true(truth(&pl).wheel_rad_s[3] < -1.0);
}

static void test_fault_current_spike(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    p.adc_model = SIM_ADC_END; /* the point sample (the mean's: test_adc_*) */
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridge(&pl, 2, AGV_BRIDGE_DRIVE, 0.2);
    run(&pl, 0.5, 1e-3);
    sim_plant_fault_current_spike(&pl, 2, 80.0, 5e-3);
    int hits = 0;
    for (int s = 0; s < 20; s++) {
        sim_plant_step(&pl, 1e-3);
        double i[4];
        sim_plant_read_currents(&pl, i);
        sim_plant_truth_t t = truth(&pl);
        double extra = i[2] - t.current_a[2];
        if (s < 5) {
            assert_near(extra, 80.0, 1e-9);
            hits++;
        } else {
            assert_near(extra, 0.0, 0.0);
        }
        assert_near(i[1], t.current_a[1], 0.0); /* other wheels unaffected */
    }
    assert_int_equal(hits, 5); /* 5 ms spike = 5 samples at 1 kHz */
    /* The physics never saw it. */
    assert_near(truth(&pl).wheel_rad_s[2], 0.545417 * 4.8, 1e-4);
}

static void test_fault_supply_sag(void **state)
{
    (void)state;
    /* Jack stand, duty 1: sag to 12 V for 1 s; the speed settles at the DC
     * gain times 12 V, then returns to 24 V's. */
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    p.adc_model = SIM_ADC_END; /* the point sample (the mean's: test_adc_*) */
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridge(&pl, 0, AGV_BRIDGE_DRIVE, 1.0);
    run(&pl, 0.5, 1e-3);
    const sim_motor_params_t *m = &p.motor[0];
    double gain = m->torque_const_nm_a / (m->viscous_nm_s_rad * m->resistance_ohm +
                                          m->torque_const_nm_a * m->back_emf_v_s_rad);
    assert_near(truth(&pl).wheel_rad_s[0], gain * 24.0, 1e-5);
    sim_plant_fault_supply_sag(&pl, 12.0, 1.0);
    sim_plant_step(&pl, 1e-3);
    assert_near(sim_plant_read_supply(&pl), 12.0, 1e-12);
    assert_near(truth(&pl).terminal_v[0], 12.0, 1e-12);
    run(&pl, 0.999, 1e-3);
    assert_near(sim_plant_read_supply(&pl), 12.0, 1e-12); /* last sagged sample (t = 1 s) */
    assert_near(truth(&pl).wheel_rad_s[0], gain * 12.0, 1e-5);
    sim_plant_step(&pl, 1e-3);
    assert_near(sim_plant_read_supply(&pl), 24.0, 1e-12);
    run(&pl, 0.5, 1e-3);
    assert_near(truth(&pl).wheel_rad_s[0], gain * 24.0, 1e-5);

    /* Indefinite sag, cleared by clear_all. */
    sim_plant_fault_supply_sag(&pl, 5.0, INFINITY);
    run(&pl, 0.1, 1e-3);
    assert_near(sim_plant_read_supply(&pl), 5.0, 1e-12);
    sim_plant_fault_clear_all(&pl);
    sim_plant_step(&pl, 1e-3);
    assert_near(sim_plant_read_supply(&pl), 24.0, 1e-12);
}

/* ---- ADC model: tick means (plant.h, "ADC model") ----------------------------------- */

/* int_0^t x = x_ss t + A^-1 (exp(At) - I)(x0 - x_ss), both components. */
static void lin_integral(const lin_motor_t *s, const double x0[2], double t, double out[2])
{
    double e[2][2];
    expm2(s->a, t, e);
    const double d0 = x0[0] - s->xss[0], d1 = x0[1] - s->xss[1];
    const double m0 = (e[0][0] - 1.0) * d0 + e[0][1] * d1;
    const double m1 = e[1][0] * d0 + (e[1][1] - 1.0) * d1;
    const double det = s->a[0][0] * s->a[1][1] - s->a[0][1] * s->a[1][0];
    out[0] = s->xss[0] * t + (s->a[1][1] * m0 - s->a[0][1] * m1) / det;
    out[1] = s->xss[1] * t + (-s->a[1][0] * m0 + s->a[0][0] * m1) / det;
}

/* Wheel 0 on the jack stand at a constant duty from rest, SIM_ADC_MEAN:
 * each tick's current reading against the closed-form mean of i over the
 * tick, (int_0^t1 i - int_0^t0 i) / dt; also the largest gap between the
 * closed-form mean and the closed-form end value (what the end model
 * reads), so that the check can tell one from the other. */
static void jack_mean_errors(sim_plant_params_t p, double duty, double t_end, int pieces,
                             double *err, double *gap, double *peak)
{
    p.adc_model = SIM_ADC_MEAN;
    sim_plant_t pl;
    make(&pl, &p);
    sim_plant_set_support(&pl, SIM_JACK_STAND);
    sim_plant_set_bridge(&pl, 0, AGV_BRIDGE_DRIVE, duty);
    const double j = p.motor[0].inertia_kg_m2 + p.wheel_inertia_kg_m2;
    const lin_motor_t lm = lin_motor(&p.motor[0], j, p.jack_bearing_nm_s_rad, duty * p.supply_v, 0.0);
    const double x0[2] = {0.0, 0.0};
    double prev[2] = {0.0, 0.0};
    *err = *gap = *peak = 0.0;
    const long n = lround(t_end / 1e-3);
    for (long s = 1; s <= n; s++) {
        if (pieces > 1) {
            /* A tick stepped in pieces, the window marked at its start. */
            sim_plant_adc_mark(&pl);
            for (int q = 0; q < pieces; q++) {
                assert_int_equal(sim_plant_step(&pl, 1e-3 / pieces), 0);
            }
        } else {
            assert_int_equal(sim_plant_step(&pl, 1e-3), 0);
        }
        double in[2], x[2];
        lin_integral(&lm, x0, (double)s * 1e-3, in);
        lin_eval(&lm, x0, (double)s * 1e-3, x, NULL);
        const double mean_i = (in[1] - prev[1]) / 1e-3;
        prev[0] = in[0];
        prev[1] = in[1];
        double i[4];
        sim_plant_read_currents(&pl, i);
        *err = fmax(*err, fabs(i[0] - mean_i));
        *gap = fmax(*gap, fabs(x[1] - mean_i));
        *peak = fmax(*peak, fabs(x[1]));
        assert_near(i[1], 0.0, 0.0); /* the open bridges carry nothing */
    }
}

static void test_adc_mean_jack_closed_form(void **state)
{
    (void)state;
    double err, gap, peak;
    /* Default motor, 12 V step from rest, 0.3 s. The end value leads the
     * tick mean by up to `gap` (half a tick of di/dt at the start). */
    jack_mean_errors(preset(SIM_PRESET_DEFAULT), 0.5, 0.3, 1, &err, &gap, &peak);
    print_message("adc mean, jack default 12 V: max |mean - closed form| = %.3g A "
                  "(end vs mean up to %.3g A, peak %.4g A)\n",
                  err, gap, peak);
    /* The means are as close as the point values of the same run
     * (test_jack_step_matches_analytic): measured 7.8e-4 A (fast, 1.8e-5 of
     * the peak) and 0.016 A (reference: ROS2 at 50 us and the trapezoid
     * rule's h^2/12 i'' on that grid, 3.8e-4); bounds 3e-5 and 6e-4 of the
     * peak, against a gap of 9.35 A to the end value. */
    assert_true(gap > 5.0);
    assert_true(err < (fast_mode() ? 3e-5 : 6e-4) * peak);

    /* Paper motor (real, slow poles), 24 V, 3 s: 1e-6 relative (measured
     * 2e-11 A fast, 1.3e-7 A reference). */
    jack_mean_errors(preset(SIM_PRESET_PAPER), 1.0, 3.0, 1, &err, &gap, &peak);
    print_message("adc mean, jack paper 24 V: max |mean - closed form| = %.3g A (end vs mean "
                  "up to %.3g A, peak %.4g A)\n",
                  err, gap, peak);
    assert_true(gap > 0.02);
    assert_true(err < 1e-6 * peak);

    /* The default motor again, each tick in 4 steps of 250 us with the
     * window marked at the tick's start (sim_plant_adc_mark): the mean is
     * still the tick's (the 250 us steps are closer: the same bounds). */
    jack_mean_errors(preset(SIM_PRESET_DEFAULT), 0.5, 0.3, 4, &err, &gap, &peak);
    print_message("adc mean, jack default 12 V, ticks in 4 steps: max |mean - closed form| = "
                  "%.3g A\n", err);
    assert_true(err < (fast_mode() ? 3e-5 : 6e-4) * peak);
}

/* The extra states are downstream of the others: with an ideal source the
 * physics is the same bit for bit with either ADC model; the end model's
 * readings are the state at the end of the tick exactly. */
static void test_adc_mean_leaves_physics(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t a, b;
    p.adc_model = SIM_ADC_END;
    make(&a, &p);
    p.adc_model = SIM_ADC_MEAN;
    make(&b, &p);
    drive(&a, FORWARD, 0.6);
    drive(&b, FORWARD, 0.6);
    double dmax = 0.0;
    for (int s = 0; s < 1500; s++) {
        if (s == 700) {
            drive(&a, ROTATE, -0.3);
            drive(&b, ROTATE, -0.3);
        }
        sim_plant_step(&a, 1e-3);
        sim_plant_step(&b, 1e-3);
        sim_plant_truth_t ta = truth(&a), tb = truth(&b);
        double ia[4], ib[4];
        sim_plant_read_currents(&a, ia);
        sim_plant_read_currents(&b, ib);
        for (int k = 0; k < 4; k++) {
            assert_true(ta.wheel_rad_s[k] == tb.wheel_rad_s[k]);
            assert_true(ta.current_a[k] == tb.current_a[k]);
            assert_true(ia[k] == ta.current_a[k]); /* end: the state itself */
            dmax = fmax(dmax, fabs(ib[k] - ia[k]));
        }
        assert_true(ta.x_m == tb.x_m && ta.theta_rad == tb.theta_rad);
        assert_true(sim_plant_read_supply(&a) == 24.0);
        assert_near(sim_plant_read_supply(&b), 24.0, 1e-12);
    }
    print_message("adc: end and mean readings differ by up to %.3g A on the ground\n", dmax);
    assert_true(dmax > 1.0); /* the means are not the end values */
}

/* The supply RC against its step response. At rest (no current) V_bus is
 * the source; a sag to Vs from V0 at t = 0 gives v(t) = Vs + (V0 - Vs)
 * e^(-t / tau), and the reading of tick n is its mean over
 * ((n - 1) dt, n dt]: Vs + (V0 - Vs) tau / dt (e^(-(n-1) dt / tau) -
 * e^(-n dt / tau)); after the sag ends at T the same towards V0 from v(T). */
static double rc_mean(double v_from, double v_to, double tau, double t0, double t1)
{
    return v_to + (v_from - v_to) * tau / (t1 - t0) * (exp(-t0 / tau) - exp(-t1 / tau));
}

static void test_adc_supply_rc_step(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    p.adc_model = SIM_ADC_MEAN;
    assert_near(p.adc_supply_rc_s, 0.9e-3, 0.0);
    sim_plant_t pl;
    make(&pl, &p);
    assert_near(sim_plant_read_supply(&pl), 24.0, 0.0); /* charged at rest */
    run(&pl, 0.1, 1e-3);
    const double tau = p.adc_supply_rc_s, dt = 1e-3;
    /* 12 V for 4.5 ms (the edge inside a tick), then back to 24 V. */
    const double T = 4.5e-3;
    sim_plant_fault_supply_sag(&pl, 12.0, T);
    const double v_T = 12.0 + 12.0 * exp(-T / tau);
    double err = 0.0;
    for (int n = 1; n <= 12; n++) {
        sim_plant_step(&pl, dt);
        const double t0 = (n - 1) * dt, t1 = n * dt;
        double expect;
        if (t1 <= T) {
            expect = rc_mean(24.0, 12.0, tau, t0, t1);
        } else if (t0 >= T) {
            expect = rc_mean(v_T, 24.0, tau, t0 - T, t1 - T);
        } else { /* the tick with the edge: the two pieces, weighted */
            expect = ((T - t0) * rc_mean(24.0, 12.0, tau, t0, T) +
                      (t1 - T) * rc_mean(v_T, 24.0, tau, 0.0, t1 - T)) / dt;
        }
        err = fmax(err, fabs(sim_plant_read_supply(&pl) - expect));
        if (n == 1) {
            /* The point value would read 12 V; the RC's mean is far above. */
            assert_true(sim_plant_read_supply(&pl) > 12.0 + 7.0);
        }
    }
    print_message("adc supply RC 0.9 ms, 24 -> 12 -> 24 V: max |reading - analytic| = %.3g V\n",
                  err);
    /* Fast: ROS4 with the RC in its error estimate (TOL_RC_V 5e-3 V),
     * measured 7.4e-4 V; the reference integrates it exactly per sub-step
     * (rounding only, 7e-15 V). */
    assert_true(err < (fast_mode() ? 1e-3 : 1e-9));

    /* Without the RC the reading is the tick's mean of V_bus: a 0.5 ms sag
     * to 12 V reads 18 V, then 24 V. */
    p.adc_supply_rc_s = 0.0;
    make(&pl, &p);
    run(&pl, 0.1, 1e-3);
    sim_plant_fault_supply_sag(&pl, 12.0, 0.5e-3);
    sim_plant_step(&pl, dt);
    assert_near(sim_plant_read_supply(&pl), 18.0, 1e-9);
    sim_plant_step(&pl, dt);
    assert_near(sim_plant_read_supply(&pl), 24.0, 1e-9);
    /* The end model does not see it at all. */
    p.adc_model = SIM_ADC_END;
    make(&pl, &p);
    run(&pl, 0.1, 1e-3);
    sim_plant_fault_supply_sag(&pl, 12.0, 0.5e-3);
    sim_plant_step(&pl, dt);
    assert_near(sim_plant_read_supply(&pl), 24.0, 0.0);

    /* Validation of the new parameters. */
    sim_plant_params_t q = preset(SIM_PRESET_DEFAULT);
    q.adc_supply_rc_s = -1e-3;
    assert_int_equal(sim_plant_params_check(&q), -EINVAL);
    q.adc_supply_rc_s = 2.0;
    assert_int_equal(sim_plant_params_check(&q), -EINVAL);
    q = preset(SIM_PRESET_DEFAULT);
    q.adc_model = (sim_adc_model_t)2;
    assert_int_equal(sim_plant_params_check(&q), -EINVAL);
}

/* A current spike in the mean: its duty within the tick (as the board's
 * HAL averaging the samples it covers); in the end model all or nothing. */
static void test_adc_mean_current_spike(void **state)
{
    (void)state;
    for (int model = 0; model < 2; model++) {
        sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
        p.adc_model = model == 0 ? SIM_ADC_END : SIM_ADC_MEAN;
        sim_plant_t pl;
        make(&pl, &p);
        sim_plant_set_support(&pl, SIM_JACK_STAND);
        sim_plant_set_bridge(&pl, 2, AGV_BRIDGE_DRIVE, 0.2);
        run(&pl, 1.0, 1e-3); /* steady: the mean is the constant current */
        sim_plant_fault_current_spike(&pl, 2, 80.0, 2.5e-3);
        const double mean_expect[4] = {80.0, 80.0, 40.0, 0.0};
        const double end_expect[4] = {80.0, 80.0, 0.0, 0.0};
        for (int s = 0; s < 4; s++) {
            sim_plant_step(&pl, 1e-3);
            double i[4];
            sim_plant_read_currents(&pl, i);
            const double extra = i[2] - truth(&pl).current_a[2];
            assert_near(extra, model == 0 ? end_expect[s] : mean_expect[s], 1e-6);
        }
    }
}

static void test_inputs_clamped_and_jack_switch(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t a, b;
    make(&a, &p);
    make(&b, &p);
    sim_plant_set_support(&a, SIM_JACK_STAND);
    sim_plant_set_support(&b, SIM_JACK_STAND);
    /* Duty beyond +-1 clamps; NaN and unknown modes fail safe. */
    sim_plant_set_bridges(&a, AGV_BRIDGE_DRIVE, (const double[4]){3.0, -7.0, NAN, 0.0});
    sim_plant_set_bridges(&b, AGV_BRIDGE_DRIVE, (const double[4]){1.0, -1.0, 0.0, 0.0});
    sim_plant_set_bridge(&a, 3, (agv_bridge_mode_t)9, 1.0);
    run(&a, 0.05, 1e-3);
    run(&b, 0.05, 1e-3);
    sim_plant_truth_t ta = truth(&a), tb = truth(&b);
    assert_near(ta.wheel_rad_s[0], tb.wheel_rad_s[0], 0.0);
    assert_near(ta.wheel_rad_s[1], tb.wheel_rad_s[1], 0.0);
    assert_near(ta.current_a[2], 0.0, 0.0);
    assert_near(ta.current_a[3], 0.0, 0.0); /* treated as COAST: open */
    assert_near(ta.xdot_m_s, 0.0, 0.0);     /* body held on the stand */

    /* Bearing friction on the stand: W_ss = Kt V / R / (b + bb + Kt Ke / R). */
    p.jack_bearing_nm_s_rad = 0.05;
    make(&a, &p);
    sim_plant_set_support(&a, SIM_JACK_STAND);
    sim_plant_set_bridge(&a, 0, AGV_BRIDGE_DRIVE, 0.5);
    run(&a, 1.0, 1e-3);
    const sim_motor_params_t *m = &p.motor[0];
    assert_near(truth(&a).wheel_rad_s[0],
                m->torque_const_nm_a * 12.0 / m->resistance_ohm /
                    (m->viscous_nm_s_rad + 0.05 + m->torque_const_nm_a * m->back_emf_v_s_rad / m->resistance_ohm),
                1e-6);
    assert_near(truth(&a).contact_force_n[0], 0.0, 0.0);
}

/* The rolling friction's stiction (sim_host/plant/friction.c) against its
 * formula written out here: F_c (1 + (s - 1) / (1 + (W / W_s)^2)) tanh(W / w_s),
 * and its effect: a drive between the Coulomb and the break-away level
 * leaves the wheels stuck (creeping at a few mrad/s), where pure Coulomb
 * friction lets them roll. */
static void test_stiction(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    assert_near(p.static_ratio, 1.5, 0.0);
    assert_near(p.stribeck_speed_rad_s, 0.5, 0.0);
    assert_near(p.rolling_sign_speed_rad_s, 0.005, 0.0);
    const double fc = 0.05 * 108.0 * 9.81 / 4.0 * 0.0762; /* mu N r, 1.009 N m */
    sim_plant_t pl;
    make(&pl, &p);
    static const double speeds[] = {0.0, 0.002, 0.01, 0.1, 0.5, 1.0, 3.0, -0.3};
    for (size_t n = 0; n < sizeof speeds / sizeof speeds[0]; n++) {
        const double w = speeds[n];
        sim_plant_set_wheel_speeds(&pl, (const double[4]){w, w, w, w});
        const double hand = fc * (1.0 + 0.5 / (1.0 + (w / 0.5) * (w / 0.5))) * tanh(w / 0.005);
        assert_near(truth(&pl).rolling_torque_nm[0], hand, 1e-6 * fc);
    }
    assert_near(fc, 1.0088, 1e-3);

    /* Stall torque Kt V / R: duty 0.0075 (0.18 V) gives 1.31 N m, between
     * F_c and the break-away 1.5 F_c = 1.51 N m. */
    const sim_motor_params_t *m = &p.motor[0];
    const double duty = 0.0075;
    const double t_stall = m->torque_const_nm_a * duty * p.supply_v / m->resistance_ohm;
    assert_true(t_stall > 1.2 * fc && t_stall < 1.4 * fc);
    make(&pl, &p);
    drive(&pl, FORWARD, duty);
    run(&pl, 3.0, 1e-3);
    const double w_stuck = truth(&pl).wheel_rad_s[0];
    p.static_ratio = 1.0; /* pure Coulomb: the same drive rolls */
    make(&pl, &p);
    drive(&pl, FORWARD, duty);
    run(&pl, 3.0, 1e-3);
    const double w_coulomb = truth(&pl).wheel_rad_s[0];
    print_message("stiction: drive %.3f N m (F_c %.3f, break-away %.3f): W %.4f rad/s, "
                  "pure Coulomb %.4f rad/s\n", t_stall, fc, 1.5 * fc, w_stuck, w_coulomb);
    assert_true(fabs(w_stuck) < 0.01);
    assert_true(w_coulomb > 0.015);
    /* Above break-away it rolls. */
    p.static_ratio = 1.5;
    make(&pl, &p);
    drive(&pl, FORWARD, 2.0 * duty);
    run(&pl, 3.0, 1e-3);
    assert_true(truth(&pl).wheel_rad_s[0] > 0.05);
}

/* A load put on the body: mass, grip and rolling level follow; reset
 * takes it off. */
static void test_payload_set(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    sim_plant_t pl;
    make(&pl, &p);
    const double iz = sim_plant_yaw_inertia_kg_m2(&pl);
    sim_plant_set_payload(&pl, 200.0);
    assert_near(sim_plant_mass_kg(&pl), 308.0, 1e-12);
    assert_near(sim_plant_traction_limit_n(&pl, 2), 0.5 * 308.0 * 9.81 / 4.0 / sqrt(2.0), 1e-9);
    assert_near(sim_plant_yaw_inertia_kg_m2(&pl), iz, 0.0); /* at the centre */
    sim_plant_set_wheel_speeds(&pl, (const double[4]){1.0, 1.0, 1.0, 1.0});
    const double fc = 0.05 * 308.0 * 9.81 / 4.0 * 0.0762;
    assert_near(truth(&pl).rolling_torque_nm[1], fc * (1.0 + 0.5 / 5.0) * tanh(200.0), 1e-6 * fc);
    sim_plant_set_payload(&pl, -1.0); /* ignored */
    assert_near(sim_plant_mass_kg(&pl), 308.0, 1e-12);
    sim_plant_reset(&pl);
    assert_near(sim_plant_mass_kg(&pl), 108.0, 1e-12);
}

static void test_sim_speed(void **state)
{
    (void)state;
    sim_plant_params_t p = preset(SIM_PRESET_DEFAULT);
    p.current_noise_sigma_a = 0.05;
    sim_plant_t pl;
    make(&pl, &p);
    drive(&pl, FORWARD, 0.5);
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    const int n = 5000;
    for (int s = 0; s < n; s++) {
        sim_plant_step(&pl, 1e-3);
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double sec = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    print_message("sim speed: %.0f plant steps/s of 1 ms (%u sub-steps each), %.1fx real time\n",
                  n / sec, sim_plant_substeps(&pl, 1e-3), n * 1e-3 / sec);
    assert_true(sec > 0.0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_presets_and_derived),
        cmocka_unit_test(test_jack_step_matches_analytic),
        cmocka_unit_test(test_jack_dc_gain),
        cmocka_unit_test(test_jack_coulomb_and_swapped_leads),
        cmocka_unit_test(test_coast_odd_tick),
        cmocka_unit_test(test_jack_brake_and_load),
        cmocka_unit_test(test_jack_coast_diodes),
        cmocka_unit_test(test_coast_emf_above_clamp_conducts),
        cmocka_unit_test(test_coast_with_jittered_ticks_advances),
        cmocka_unit_test(test_ground_straight_steady),
        cmocka_unit_test(test_ground_pure_rotation),
        cmocka_unit_test(test_glide_momentum),
        cmocka_unit_test(test_stiction),
        cmocka_unit_test(test_payload_set),
        cmocka_unit_test(test_overdrive_slip_saturates),
        cmocka_unit_test(test_net_force_equals_mass_acceleration),
        cmocka_unit_test(test_energy_balance),
        cmocka_unit_test(test_substep_convergence),
        cmocka_unit_test(test_stiff_stability),
        cmocka_unit_test(test_encoder_counts_and_wrap),
        cmocka_unit_test(test_current_noise_statistics),
        cmocka_unit_test(test_determinism),
        cmocka_unit_test(test_fault_dead_encoder_and_glitch),
        cmocka_unit_test(test_fault_stall_and_supply_resistance),
        cmocka_unit_test(test_fault_current_spike),
        cmocka_unit_test(test_fault_supply_sag),
        cmocka_unit_test(test_adc_mean_jack_closed_form),
        cmocka_unit_test(test_adc_mean_leaves_physics),
        cmocka_unit_test(test_adc_supply_rc_step),
        cmocka_unit_test(test_adc_mean_current_spike),
        cmocka_unit_test(test_inputs_clamped_and_jack_switch),
        cmocka_unit_test(test_sim_speed),
    };
    integ = SIM_INTEGRATOR_FAST;
    const int failed_fast = cmocka_run_group_tests_name("plant, fast integrator", tests, NULL, NULL);
    integ = SIM_INTEGRATOR_REFERENCE;
    const int failed_ref =
        cmocka_run_group_tests_name("plant, reference integrator", tests, NULL, NULL);
    return failed_fast + failed_ref;
}
