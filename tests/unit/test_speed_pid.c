/*
 * Speed PID: hand-computed control laws, and closed-loop step responses on
 * the paper's Table 1 motor against the independently computed reference
 * figures (docs/model.md, PID on the Table 1 plant: Kp = 100, Ki = 200,
 * Kd = 10, 1 kHz, +-24 V, clamping anti-windup, backward-Euler integral,
 * derivative on error with e_prev = 0).
 *
 * Loop convention (see speed_pid.h): at t_k = k dt measure w[k], compute
 * u[k], apply u[k] to the plant's exact ZOH over [t_k, t_k + dt). The step in
 * the reference happens at t_0, with the plant at rest.
 *
 * Time tolerances: the reference figures are printed to 1 ms. It turned
 * out that they use the 10-90 % rise between interpolated crossings and the
 * 2 % settling time at the first sample after which the response stays in
 * the band (step_metrics.h gives both definitions of each). Each time is
 * checked (a) in that matching definition to +-0.5 ms + 1e-9, i.e. only the
 * rounding of the printed figure, and (b) in the other definition to
 * +-1 ms + 1e-9: the two differ by less than one 1 kHz sample.
 * Overshoot: +-0.05 percentage points (the figure's last printed digit is
 * 0.01 pp for 2.63 %, 0.1 pp for 23.2 %).
 */
#include "support/test_support.h"
#include "support/motor_zoh.h"
#include "support/step_metrics.h"

#include "agv/motor_model.h"
#include "agv/speed_pid.h"

#include <string.h>

#define DT_S 1e-3f
#define DT 1e-3
#define V_MAX 24.0f
#define LOOP_N 8000 /* 8 s: the slowest closed-loop mode has long died out */

/* Tolerances described in the file comment. */
#define TOL_T_MATCHED (0.5e-3 + 1e-9)
#define TOL_T_OTHER_DEF (1e-3 + 1e-9)
#define TOL_OVERSHOOT_PP 0.05

static double g_y[LOOP_N];
static double g_u[LOOP_N];

static agv_pid_config_t textbook_config(void)
{
    const agv_pid_config_t c = {
        .kp_v_s_rad = 100.0f,
        .ki_v_rad = 200.0f,
        .kd_v_s2_rad = 10.0f,
        .derivative_tau_s = 0.0f,
        .derivative_on_error = true,
        .antiwindup = AGV_AW_CLAMP,
        .backcalc_tt_s = 0.0f,
    };
    return c;
}

typedef struct {
    size_t at_max;       /* samples with u[k] at +V_MAX */
    float final_integral_v;
} loop_stats_t;

/* Closed loop from rest; load_nm applied from sample load_k on. Fills g_y
 * (speed at t_k) and g_u (voltage applied over [t_k, t_k+1)). */
static loop_stats_t run_loop(const agv_pid_config_t *c, float ref, size_t n, size_t load_k,
                             float load_nm)
{
    agv_motor_params_t p;
    agv_motor_params_paper(&p);
    agv_motor_zoh_t z;
    assert_int_equal(agv_motor_zoh_init(&z, &p, DT_S), 0);
    agv_pid_state_t s;
    agv_pid_reset(&s);
    agv_pid_activate(&s, 0.0f, 0.0f);
    agv_motor_state_t x = {0.0f, 0.0f};
    loop_stats_t st = {0, 0.0f};
    for (size_t k = 0; k < n; ++k) {
        g_y[k] = (double)x.speed_rad_s;
        const agv_pid_result_t r =
            agv_pid_step(&s, c, ref, x.speed_rad_s, 0.0f, -V_MAX, V_MAX, DT_S);
        assert_true(s.active);
        assert_true(r.output_v <= V_MAX && r.output_v >= -V_MAX);
        g_u[k] = (double)r.output_v;
        if (r.output_v >= V_MAX) {
            st.at_max++;
        }
        agv_motor_zoh_step(&z, &x, r.output_v, (k >= load_k) ? load_nm : 0.0f);
    }
    st.final_integral_v = s.integral_v;
    return st;
}

/* Static voltage that holds w on the Table 1 motor: V = R b w / K + K w. */
static double table1_hold_voltage(double w)
{
    return 1.0 * 0.1 * w / 0.01 + 0.01 * w;
}

/* ---- closed-loop reference responses ------------------------------------- */

static void test_step_1_rad_s_clamp(void **state)
{
    (void)state;
    const agv_pid_config_t c = textbook_config();
    const loop_stats_t st = run_loop(&c, 1.0f, LOOP_N, LOOP_N, 0.0f);
    const step_metrics_t m = step_metrics(g_y, LOOP_N, DT, 0.0, 1.0, 0.02);

    assert_near(m.rise_s, 0.330, TOL_T_MATCHED);
    assert_near(m.rise_sample_s, 0.330, TOL_T_OTHER_DEF);
    assert_near(m.overshoot_pct, 2.63, TOL_OVERSHOOT_PP);
    assert_near(m.settling_sample_s, 1.034, TOL_T_MATCHED);
    assert_near(m.settling_s, 1.034, TOL_T_OTHER_DEF);
    /* 0.191 s at +24 V: a count of 1 ms samples, +-1 sample. */
    assert_near((double)st.at_max * DT, 0.191, 1e-3 + 1e-9);
    /* Integral action: no steady-state error. 1e-4 rad/s allows the float
     * recursion of plant and controller (errors ~1e-6 seen). */
    assert_near(g_y[LOOP_N - 1], 1.0, 1e-4);
    /* Final voltage = static hold voltage, 10.01 V (1e-3 V: float). */
    assert_near(g_u[LOOP_N - 1], 10.01, 1e-3);
    assert_near(g_u[LOOP_N - 1], table1_hold_voltage(1.0), 1e-3);
    /* With no ff and zero error the integrator carries all of it. */
    assert_near(st.final_integral_v, 10.01, 1e-3);
}

static void test_step_2_rad_s_clamp(void **state)
{
    (void)state;
    const agv_pid_config_t c = textbook_config();
    (void)run_loop(&c, 2.0f, LOOP_N, LOOP_N, 0.0f);
    const step_metrics_t m = step_metrics(g_y, LOOP_N, DT, 0.0, 2.0, 0.02);
    assert_near(m.rise_s, 0.713, TOL_T_MATCHED);
    assert_near(m.rise_sample_s, 0.713, TOL_T_OTHER_DEF);
    /* "No overshoot": the peak never exceeds the reference. */
    assert_true(m.peak <= 2.0);
    assert_near(m.overshoot_pct, 0.0, 0.0);
    assert_near(m.settling_sample_s, 1.244, TOL_T_MATCHED);
    assert_near(m.settling_s, 1.244, TOL_T_OTHER_DEF);
    assert_near(g_y[LOOP_N - 1], 2.0, 1e-4);
    assert_near(g_u[LOOP_N - 1], table1_hold_voltage(2.0), 2e-3);
}

static void test_step_1_rad_s_no_antiwindup(void **state)
{
    (void)state;
    agv_pid_config_t c = textbook_config();
    c.antiwindup = AGV_AW_NONE;
    (void)run_loop(&c, 1.0f, LOOP_N, LOOP_N, 0.0f);
    const step_metrics_t m = step_metrics(g_y, LOOP_N, DT, 0.0, 1.0, 0.02);
    assert_near(m.overshoot_pct, 23.2, TOL_OVERSHOOT_PP);
    assert_near(m.settling_sample_s, 1.677, TOL_T_MATCHED);
    assert_near(m.settling_s, 1.677, TOL_T_OTHER_DEF);
    assert_near(g_y[LOOP_N - 1], 1.0, 1e-4);
}

static void test_load_step_rejection(void **state)
{
    (void)state;
    const agv_pid_config_t c = textbook_config();
    const size_t k_load = 5000; /* 5 s: steady at 1 rad/s (checked) */
    (void)run_loop(&c, 1.0f, LOOP_N, k_load, 0.1f);
    assert_near(g_y[k_load], 1.0, 1e-4);

    double w_min = g_y[k_load];
    for (size_t k = k_load; k < LOOP_N; ++k) {
        if (g_y[k] < w_min) {
            w_min = g_y[k];
        }
    }
    /* 0.399 rad/s printed to 1e-3: +-5e-4 rounding. */
    assert_near(w_min, 0.399, 5e-4);
    /* Back within 2 % of 1 rad/s, measured from the load step. */
    const size_t n = LOOP_N - k_load;
    assert_near(step_settling_sample_time(g_y + k_load, n, DT, 1.0, 0.02), 0.962,
                TOL_T_MATCHED);
    assert_near(step_settling_time(g_y + k_load, n, DT, 1.0, 0.02), 0.962, TOL_T_OTHER_DEF);
    /* Integral action removes the load error; the voltage rises by
     * R T / K = 10 V to 20.01 V. */
    assert_near(g_y[LOOP_N - 1], 1.0, 1e-4);
    assert_near(g_u[LOOP_N - 1], table1_hold_voltage(1.0) + 1.0 * 0.1 / 0.01, 2e-3);
}

/* ---- derivative on measurement ------------------------------------------- */

static float first_output(const agv_pid_config_t *c, float lim)
{
    agv_pid_state_t s;
    agv_pid_activate(&s, 0.0f, 0.0f);
    return agv_pid_step(&s, c, 1.0f, 0.0f, 0.0f, -lim, lim, DT_S).output_v;
}

static void test_derivative_on_measurement_no_kick(void **state)
{
    (void)state;
    agv_pid_config_t c = textbook_config();
    const float wide = 1e6f; /* no clamp, to see the raw first sample */

    /* On error with e_prev = 0: Kp + Ki dt + Kd / dt = 100 + 0.2 + 10000. */
    assert_near(first_output(&c, wide), 10100.2, 1e-2);

    /* On measurement: the measurement has not moved, so D = 0 and the
     * first sample is Kp*1 + Ki*dt*1 = 100.2 (float: 1e-4). */
    c.derivative_on_error = false;
    assert_near(first_output(&c, wide), 100.2, 1e-4);
    c.derivative_tau_s = 1e-3f;
    assert_near(first_output(&c, wide), 100.2, 1e-4);

    /* Closed loop with the small filter (tau = 1 ms): the response stays
     * close to the reference one. The filter adds about tau of lag to the
     * D path: allow 2 ms on rise, 0.1 pp on overshoot, 10 ms on settling
     * (measured: 0.3302 s, 2.644 %, 1.038 s). */
    (void)run_loop(&c, 1.0f, LOOP_N, LOOP_N, 0.0f);
    const step_metrics_t m = step_metrics(g_y, LOOP_N, DT, 0.0, 1.0, 0.02);
    assert_near(m.rise_s, 0.330, 2e-3);
    assert_near(m.overshoot_pct, 2.63, 0.1);
    assert_near(m.settling_sample_s, 1.034, 10e-3);
    assert_near(g_y[LOOP_N - 1], 1.0, 1e-4);
}

/* The filter is the exact discretisation of tau dD/dt + D = D_raw: for a
 * measurement ramp d(meas)/dt = -1 rad/s^2 with Kd = 1, D_raw = 1 each step
 * and D[k] = 1 - exp(-k dt / tau) exactly (step response of the lag). */
static void test_derivative_filter_is_exact_lag(void **state)
{
    (void)state;
    const agv_pid_config_t c = {
        .kp_v_s_rad = 0.0f,
        .ki_v_rad = 0.0f,
        .kd_v_s2_rad = 1.0f,
        .derivative_tau_s = 5e-3f,
        .derivative_on_error = false,
        .antiwindup = AGV_AW_NONE,
        .backcalc_tt_s = 0.0f,
    };
    agv_pid_state_t s;
    agv_pid_activate(&s, 0.0f, 0.0f);
    for (int k = 1; k <= 30; ++k) {
        const float meas = -(float)k * DT_S;
        const agv_pid_result_t r = agv_pid_step(&s, &c, 0.0f, meas, 0.0f, -10.0f, 10.0f, DT_S);
        /* Float rounding of meas (|meas| <= 0.03: ulp 1.9e-9) in the
         * backward difference over dt = 1e-3: D_raw within ~4e-6 of 1. */
        assert_near(r.output_v, 1.0 - exp(-(double)k * 1e-3 / 5e-3), 2e-5);
    }
}

/* ---- anti-windup laws by hand -------------------------------------------- */

static agv_pid_config_t integrator_only(agv_antiwindup_t aw, float tt)
{
    const agv_pid_config_t c = {
        .kp_v_s_rad = 0.0f,
        .ki_v_rad = 1.0f,
        .kd_v_s2_rad = 0.0f,
        .derivative_tau_s = 0.0f,
        .derivative_on_error = false,
        .antiwindup = aw,
        .backcalc_tt_s = tt,
    };
    return c;
}

/* I-only controller, Ki = 1, dt = 1, limits +-1, error +1 for 10 steps then
 * -1. Hand values: NONE winds up to I = 10 and still outputs +1 after the
 * reversal (I = 9); CLAMP integrates once (I = 1, exactly at the limit, not
 * beyond), then holds, and the reversal gives I = 0 at once. */
static void test_antiwindup_hand_sequences(void **state)
{
    (void)state;
    agv_pid_state_t s;
    agv_pid_result_t r;

    agv_pid_config_t c = integrator_only(AGV_AW_NONE, 0.0f);
    agv_pid_activate(&s, 0.0f, 0.0f);
    for (int k = 1; k <= 10; ++k) {
        r = agv_pid_step(&s, &c, 1.0f, 0.0f, 0.0f, -1.0f, 1.0f, 1.0f);
        assert_near(s.integral_v, (double)k, 0.0);
        assert_near(r.output_v, 1.0, 0.0);
        assert_true(r.saturated == (k > 1));
    }
    r = agv_pid_step(&s, &c, -1.0f, 0.0f, 0.0f, -1.0f, 1.0f, 1.0f);
    assert_near(s.integral_v, 9.0, 0.0);
    assert_near(r.output_v, 1.0, 0.0);

    c = integrator_only(AGV_AW_CLAMP, 0.0f);
    agv_pid_activate(&s, 0.0f, 0.0f);
    for (int k = 1; k <= 10; ++k) {
        r = agv_pid_step(&s, &c, 1.0f, 0.0f, 0.0f, -1.0f, 1.0f, 1.0f);
        assert_near(s.integral_v, 1.0, 0.0);
        assert_near(r.output_v, 1.0, 0.0);
    }
    r = agv_pid_step(&s, &c, -1.0f, 0.0f, 0.0f, -1.0f, 1.0f, 1.0f);
    assert_near(s.integral_v, 0.0, 0.0);
    assert_near(r.output_v, 0.0, 0.0);
    /* Integrating away from the limit is always allowed, also at the lower
     * limit: from 0, e = -1 takes I to -1, then -1 is held. */
    r = agv_pid_step(&s, &c, -1.0f, 0.0f, 0.0f, -1.0f, 1.0f, 1.0f);
    assert_near(s.integral_v, -1.0, 0.0);
    r = agv_pid_step(&s, &c, -1.0f, 0.0f, 0.0f, -1.0f, 1.0f, 1.0f);
    assert_near(s.integral_v, -1.0, 0.0);
    assert_near(r.output_v, -1.0, 0.0);
    r = agv_pid_step(&s, &c, 1.0f, 0.0f, 0.0f, -1.0f, 1.0f, 1.0f);
    assert_near(s.integral_v, 0.0, 0.0);
}

/* Back-calculation: I[k+1] = I + a - kbc (I + a - U) with a = Ki e dt,
 * kbc = dt / Tt. Fixed point I* = U + a (1/kbc - 1); the error to it shrinks
 * by (1 - kbc) per step. Ki = 1, e = 1, dt = 1, U = 1, Tt = 2: I* = 2. */
static void test_backcalc_fixed_point(void **state)
{
    (void)state;
    agv_pid_config_t c = integrator_only(AGV_AW_BACK_CALC, 2.0f);
    agv_pid_state_t s;
    agv_pid_activate(&s, 0.0f, 0.0f);
    agv_pid_result_t r = agv_pid_step(&s, &c, 1.0f, 0.0f, 0.0f, -1.0f, 1.0f, 1.0f);
    assert_near(s.integral_v, 1.0, 0.0); /* not beyond the limit yet */
    r = agv_pid_step(&s, &c, 1.0f, 0.0f, 0.0f, -1.0f, 1.0f, 1.0f);
    assert_near(s.integral_v, 1.5, 1e-7); /* 2 - 0.5 (2 - 1) */
    assert_true(r.saturated);
    for (int k = 0; k < 60; ++k) {
        r = agv_pid_step(&s, &c, 1.0f, 0.0f, 0.0f, -1.0f, 1.0f, 1.0f);
    }
    assert_near(s.integral_v, 2.0, 1e-6); /* 0.5^60 from I* */
    assert_near(r.output_v, 1.0, 0.0);

    /* Tt <= dt (here 0): full correction, I pinned at U. */
    c = integrator_only(AGV_AW_BACK_CALC, 0.0f);
    agv_pid_activate(&s, 0.0f, 0.0f);
    for (int k = 0; k < 5; ++k) {
        (void)agv_pid_step(&s, &c, 1.0f, 0.0f, 0.0f, -1.0f, 1.0f, 1.0f);
        assert_near(s.integral_v, 1.0, 0.0);
    }
}

/* Back-calculation on the closed loop: far less overshoot than no
 * anti-windup, and still zero steady-state error. */
static void test_backcalc_closed_loop(void **state)
{
    (void)state;
    agv_pid_config_t c = textbook_config();
    c.antiwindup = AGV_AW_NONE;
    (void)run_loop(&c, 1.0f, LOOP_N, LOOP_N, 0.0f);
    const step_metrics_t none = step_metrics(g_y, LOOP_N, DT, 0.0, 1.0, 0.02);

    c.antiwindup = AGV_AW_BACK_CALC;
    c.derivative_on_error = false;
    c.backcalc_tt_s = 0.1f;
    (void)run_loop(&c, 1.0f, LOOP_N, LOOP_N, 0.0f);
    const step_metrics_t bc = step_metrics(g_y, LOOP_N, DT, 0.0, 1.0, 0.02);
    assert_true(bc.overshoot_pct < 1.0);
    assert_true(bc.overshoot_pct < none.overshoot_pct);
    assert_true(bc.settling_s < none.settling_s);
    assert_near(g_y[LOOP_N - 1], 1.0, 1e-4);
}

/* ---- clamp ---------------------------------------------------------------- */

static void test_clamp_and_saturated_flag(void **state)
{
    (void)state;
    const agv_pid_config_t c = {
        .kp_v_s_rad = 2.0f, .ki_v_rad = 0.0f, .kd_v_s2_rad = 0.0f,
        .derivative_tau_s = 0.0f, .derivative_on_error = false,
        .antiwindup = AGV_AW_CLAMP, .backcalc_tt_s = 0.0f,
    };
    agv_pid_state_t s;
    agv_pid_activate(&s, 0.0f, 0.0f);
    /* u = ff + Kp e = 1 + 2 * 3 = 7 inside [-8, 8]. */
    agv_pid_result_t r = agv_pid_step(&s, &c, 3.0f, 0.0f, 1.0f, -8.0f, 8.0f, DT_S);
    assert_near(r.output_v, 7.0, 0.0);
    assert_false(r.saturated);
    /* Narrowed asymmetric clamp (current limit): [2, 5]. */
    r = agv_pid_step(&s, &c, 3.0f, 0.0f, 1.0f, 2.0f, 5.0f, DT_S);
    assert_near(r.output_v, 5.0, 0.0);
    assert_true(r.saturated);
    r = agv_pid_step(&s, &c, -3.0f, 0.0f, 1.0f, 2.0f, 5.0f, DT_S);
    assert_near(r.output_v, 2.0, 0.0);
    assert_true(r.saturated);
    /* Degenerate clamp [0, 0] (no supply) is valid and gives 0. */
    r = agv_pid_step(&s, &c, 3.0f, 0.0f, 1.0f, 0.0f, 0.0f, DT_S);
    assert_near(r.output_v, 0.0, 0.0);
    assert_true(s.active);
}

/* ---- bumpless transfer ------------------------------------------------------ */

static void test_activate_is_bumpless(void **state)
{
    (void)state;
    agv_pid_config_t c = textbook_config();
    for (int mode = 0; mode < 2; ++mode) {
        c.derivative_on_error = (mode == 1);
        c.derivative_tau_s = (mode == 1) ? 0.0f : 2e-3f;
        agv_pid_state_t s;
        agv_pid_activate(&s, 0.7f, 5.3f);
        assert_true(s.active);
        const agv_pid_result_t r = agv_pid_step(&s, &c, 0.7f, 0.7f, 0.0f, -V_MAX, V_MAX, DT_S);
        assert_near(r.output_v, 5.3, 1e-6);
        assert_false(r.saturated);
    }
}

/* Open-loop drive at the hold voltage while the PID is inactive, then hand
 * over: the first PID output is the voltage that was applied plus only what
 * the (tiny) residual error asks for, and no later sample jumps. Derivative
 * on measurement (the default preset): with derivative on error the first
 * step would add the documented kick Kd e / dt, checked at the end. */
static void test_toggle_inactive_active_no_jump(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_paper(&p);
    agv_motor_zoh_t z;
    assert_int_equal(agv_motor_zoh_init(&z, &p, DT_S), 0);
    agv_pid_config_t c = textbook_config();
    c.derivative_on_error = false;
    c.derivative_tau_s = 2e-3f;
    agv_pid_state_t s;
    agv_pid_reset(&s);

    const float v0 = (float)table1_hold_voltage(1.0);
    agv_motor_state_t x = {0.0f, 0.0f};
    for (int k = 0; k < 10000; ++k) {
        /* Inactive: outputs 0 and follows the measurement. */
        const agv_pid_result_t r =
            agv_pid_step(&s, &c, 1.0f, x.speed_rad_s, 0.0f, -V_MAX, V_MAX, DT_S);
        assert_near(r.output_v, 0.0, 0.0);
        assert_false(r.saturated);
        assert_false(s.active);
        assert_near(s.prev_meas_rad_s, x.speed_rad_s, 0.0);
        agv_motor_zoh_step(&z, &x, v0, 0.0f);
    }
    /* After 10 s at 10.01 V the speed is 1 rad/s to ~1e-5. */
    assert_near(x.speed_rad_s, 1.0, 1e-4);

    for (int cycle = 0; cycle < 3; ++cycle) {
        agv_pid_activate(&s, x.speed_rad_s, v0);
        float u_prev = v0;
        for (int k = 0; k < 500; ++k) {
            const double e = 1.0 - (double)x.speed_rad_s;
            const agv_pid_result_t r =
                agv_pid_step(&s, &c, 1.0f, x.speed_rad_s, 0.0f, -V_MAX, V_MAX, DT_S);
            if (k == 0) {
                /* u = V0 + Kp e + Ki e dt, D = 0 (measurement unchanged). */
                assert_near(r.output_v, (double)v0 + 100.0 * e + 200.0 * e * DT, 1e-5);
            }
            /* |e| stays ~1e-5 rad/s: Kp |e| ~ 1e-3 V. No sample jumps by
             * more than 0.01 V. */
            assert_near(r.output_v, u_prev, 0.01);
            u_prev = r.output_v;
            agv_motor_zoh_step(&z, &x, r.output_v, 0.0f);
        }
        assert_near(u_prev, v0, 0.01);
        agv_pid_reset(&s); /* inactive again: next cycle re-activates */
        const agv_pid_result_t off =
            agv_pid_step(&s, &c, 1.0f, x.speed_rad_s, 0.0f, -V_MAX, V_MAX, DT_S);
        assert_near(off.output_v, 0.0, 0.0);
    }

    /* Derivative on error: e_prev = 0 at activation, so the first output
     * adds Kd e / dt to the bumpless value (exact, documented). */
    c.derivative_on_error = true;
    c.derivative_tau_s = 0.0f;
    agv_pid_activate(&s, 0.9f, v0);
    const agv_pid_result_t r =
        agv_pid_step(&s, &c, 1.0f, 0.9f, 0.0f, -1e6f, 1e6f, DT_S);
    const double e = 1.0 - (double)0.9f;
    assert_near(r.output_v, (double)v0 + 100.0 * e + 200.0 * e * DT + 10.0 * e / DT, 1e-3);
}

/* ---- faults ------------------------------------------------------------------ */

static void expect_fault(agv_pid_state_t *s, const agv_pid_config_t *c, float ref,
                         float meas, float ff, float lo, float hi, float dt)
{
    agv_pid_activate(s, 0.5f, 3.0f);
    assert_true(s->active);
    const agv_pid_result_t r = agv_pid_step(s, c, ref, meas, ff, lo, hi, dt);
    assert_true(isfinite(r.output_v));
    assert_near(r.output_v, 0.0, 0.0);
    assert_false(r.saturated);
    assert_false(s->active);
    assert_near(s->integral_v, 0.0, 0.0);
    /* Recovery: re-activation works and gives finite, normal output. */
    agv_pid_activate(s, 0.5f, 3.0f);
    const agv_pid_result_t ok = agv_pid_step(s, c, 0.5f, 0.5f, 0.0f, -V_MAX, V_MAX, DT_S);
    assert_near(ok.output_v, 3.0, 1e-6);
}

static void test_non_finite_inputs_give_finite_output(void **state)
{
    (void)state;
    const agv_pid_config_t c = textbook_config();
    agv_pid_state_t s;
    const float bad[] = {NAN, INFINITY, -INFINITY};
    for (size_t b = 0; b < 3; ++b) {
        const float x = bad[b];
        expect_fault(&s, &c, x, 0.5f, 0.0f, -V_MAX, V_MAX, DT_S);
        expect_fault(&s, &c, 1.0f, x, 0.0f, -V_MAX, V_MAX, DT_S);
        expect_fault(&s, &c, 1.0f, 0.5f, x, -V_MAX, V_MAX, DT_S);
        expect_fault(&s, &c, 1.0f, 0.5f, 0.0f, x, V_MAX, DT_S);
        expect_fault(&s, &c, 1.0f, 0.5f, 0.0f, -V_MAX, x, DT_S);
        expect_fault(&s, &c, 1.0f, 0.5f, 0.0f, -V_MAX, V_MAX, x);
    }
    expect_fault(&s, &c, 1.0f, 0.5f, 0.0f, -V_MAX, V_MAX, 0.0f);
    expect_fault(&s, &c, 1.0f, 0.5f, 0.0f, -V_MAX, V_MAX, -1e-3f);
    expect_fault(&s, &c, 1.0f, 0.5f, 0.0f, V_MAX, -V_MAX, DT_S); /* min > max */
    /* Finite but overflowing: 1e38 rad/s error times Kp overflows. */
    expect_fault(&s, &c, 1e38f, -1e38f, 0.0f, -V_MAX, V_MAX, DT_S);

    /* NaN gain in the configuration. */
    agv_pid_config_t bad_c = c;
    bad_c.ki_v_rad = NAN;
    agv_pid_activate(&s, 0.0f, 0.0f);
    const agv_pid_result_t r = agv_pid_step(&s, &bad_c, 1.0f, 0.0f, 0.0f, -V_MAX, V_MAX, DT_S);
    assert_true(isfinite(r.output_v));
    assert_false(s.active);

    /* Non-finite activation leaves the controller inactive, outputting 0. */
    agv_pid_activate(&s, NAN, 1.0f);
    assert_false(s.active);
    agv_pid_activate(&s, 0.0f, INFINITY);
    assert_false(s.active);
    const agv_pid_result_t r2 = agv_pid_step(&s, &c, 1.0f, 0.0f, 0.0f, -V_MAX, V_MAX, DT_S);
    assert_near(r2.output_v, 0.0, 0.0);

    /* A NaN burst in the middle of a closed loop: every output finite. */
    agv_pid_activate(&s, 0.0f, 0.0f);
    for (int k = 0; k < 100; ++k) {
        const float meas = (k % 7 == 3) ? NAN : 0.01f * (float)k;
        const agv_pid_result_t rk = agv_pid_step(&s, &c, 1.0f, meas, 0.0f, -V_MAX, V_MAX, DT_S);
        assert_true(isfinite(rk.output_v));
        assert_true(rk.output_v >= -V_MAX && rk.output_v <= V_MAX);
        if (!s.active) {
            agv_pid_activate(&s, 0.01f * (float)k, rk.output_v);
        }
    }

    /* NULL pointers are tolerated. */
    agv_pid_reset(NULL);
    agv_pid_activate(NULL, 0.0f, 0.0f);
    const agv_pid_result_t rn = agv_pid_step(NULL, &c, 1.0f, 0.0f, 0.0f, -1.0f, 1.0f, DT_S);
    assert_near(rn.output_v, 0.0, 0.0);
    agv_pid_activate(&s, 0.0f, 0.0f);
    const agv_pid_result_t rc = agv_pid_step(&s, NULL, 1.0f, 0.0f, 0.0f, -1.0f, 1.0f, DT_S);
    assert_near(rc.output_v, 0.0, 0.0);
    assert_false(s.active);
}

static void test_reset_clears_everything(void **state)
{
    (void)state;
    agv_pid_state_t s;
    memset(&s, 0x7f, sizeof s);
    agv_pid_reset(&s);
    assert_false(s.active);
    assert_near(s.integral_v, 0.0, 0.0);
    assert_near(s.prev_meas_rad_s, 0.0, 0.0);
    assert_near(s.prev_error_rad_s, 0.0, 0.0);
    assert_near(s.derivative_v, 0.0, 0.0);
    assert_near(s.output_v, 0.0, 0.0);
}

/* agv_pid_config_prepare: the filter coefficient of the nominal tick from
 * its definition alpha = 1 - exp(-dt / tau) in double; tolerance 1e-6
 * relative (expf within an ulp, one subtraction from 1 that is exact here
 * plus the rounding of dt / tau). Unfiltered (tau <= 0 or not finite) is 1. */
static void test_prepare_derivative_alpha(void **state)
{
    (void)state;
    agv_pid_config_t c = textbook_config();
    c.derivative_tau_s = 0.002f;
    agv_pid_config_prepare(&c, DT_S);
    assert_true(c.prepared_dt_s == DT_S);
    assert_true(c.prepared_tau_s == 0.002f);
    const double alpha = 1.0 - exp(-(double)DT_S / (double)0.002f);
    assert_near(c.d_alpha, alpha, 1e-6 * alpha);
    c.derivative_tau_s = 0.0f;
    agv_pid_config_prepare(&c, DT_S);
    assert_true(c.d_alpha == 1.0f);
    c.derivative_tau_s = NAN;
    agv_pid_config_prepare(&c, DT_S);
    assert_true(c.d_alpha == 1.0f);
    c.derivative_tau_s = 0.002f;
    agv_pid_config_prepare(&c, -1.0f); /* no usable tick: nothing prepared */
    assert_true(c.prepared_dt_s == 0.0f && c.d_alpha == 1.0f);
    agv_pid_config_prepare(NULL, DT_S); /* no crash */
}

/* The precomputed coefficient is a cache: a prepared configuration and one
 * filled by hand (derived fields 0) give bit-identical outputs and states,
 * at the nominal tick, at other ticks, and after tau was changed by hand
 * without a new prepare (the stale coefficient must not be used). Both
 * derivative forms, filtered. */
static void test_prepared_equals_computed(void **state)
{
    (void)state;
    for (int form = 0; form < 2; form++) {
        agv_pid_config_t by_hand = textbook_config();
        by_hand.kd_v_s2_rad = 0.5f;
        by_hand.derivative_tau_s = 0.003f;
        by_hand.derivative_on_error = form == 1;
        agv_pid_config_t prepared = by_hand;
        agv_pid_config_prepare(&prepared, DT_S);
        agv_pid_state_t a;
        agv_pid_state_t b;
        agv_pid_activate(&a, 0.0f, 0.0f);
        agv_pid_activate(&b, 0.0f, 0.0f);
        float meas = 0.0f;
        for (int k = 0; k < 2000; k++) {
            if (k == 1500) {
                prepared.derivative_tau_s = 0.01f;
                by_hand.derivative_tau_s = 0.01f;
            }
            const float dt = (k % 5 == 2) ? 0.0017f : DT_S;
            const float ref = (k / 300) % 2 ? 1.5f : -0.7f;
            const agv_pid_result_t ra =
                agv_pid_step(&a, &prepared, ref, meas, 0.1f, -V_MAX, V_MAX, dt);
            const agv_pid_result_t rb =
                agv_pid_step(&b, &by_hand, ref, meas, 0.1f, -V_MAX, V_MAX, dt);
            assert_true(ra.output_v == rb.output_v);
            assert_int_equal(ra.saturated, rb.saturated);
            assert_true(a.integral_v == b.integral_v && a.derivative_v == b.derivative_v);
            meas += (0.05f * ra.output_v - 0.02f * meas); /* a crude first-order plant */
        }
    }
}

/* Kd = 0: D is exactly 0 (the fast path skips the derivative), so the
 * output is the PI law ff + Kp e + I with I += Ki e dt, computed here in
 * double. Tolerance 1e-4 V: |I| stays below 2 V, so each of the 500 float
 * additions to I rounds by at most 1.2e-7 (6e-5 in the worst case), plus
 * the rounding of outputs below 16 V (1e-6). And Kd set to 0 live while a filtered D is non-zero: D must decay
 * through the filter, D[k+1] = D[k] (1 - alpha), not vanish at once
 * (tolerance 1e-6 relative: two float roundings per step). */
static void test_kd_zero(void **state)
{
    (void)state;
    agv_pid_config_t c = textbook_config();
    c.kd_v_s2_rad = 0.0f;
    c.antiwindup = AGV_AW_NONE;
    agv_pid_config_prepare(&c, DT_S);
    agv_pid_state_t s;
    agv_pid_activate(&s, 0.0f, 0.0f);
    double integral = 0.0;
    float meas = 0.0f;
    for (int k = 0; k < 500; k++) {
        const float ref = 0.1f;
        const agv_pid_result_t r = agv_pid_step(&s, &c, ref, meas, 0.25f, -1e4f, 1e4f, DT_S);
        const double e = (double)ref - (double)meas;
        integral += 200.0 * e * (double)DT_S;
        assert_near(r.output_v, 0.25 + 100.0 * e + integral, 1e-4);
        assert_true(s.derivative_v == 0.0f);
        meas += 1e-4f * r.output_v;
    }

    c = textbook_config();
    c.derivative_on_error = false;
    c.derivative_tau_s = 0.004f;
    agv_pid_config_prepare(&c, DT_S);
    agv_pid_activate(&s, 0.0f, 0.0f);
    (void)agv_pid_step(&s, &c, 0.0f, -0.01f, 0.0f, -V_MAX, V_MAX, DT_S); /* meas moves: D != 0 */
    float d = s.derivative_v;
    assert_true(d != 0.0f);
    c.kd_v_s2_rad = 0.0f; /* live change */
    const double keep = exp(-(double)DT_S / 0.004);
    for (int k = 0; k < 20; k++) {
        (void)agv_pid_step(&s, &c, 0.0f, -0.01f, 0.0f, -V_MAX, V_MAX, DT_S);
        assert_near(s.derivative_v, (double)d * keep, 1e-6 * fabs((double)d));
        d = s.derivative_v;
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_step_1_rad_s_clamp),
        cmocka_unit_test(test_step_2_rad_s_clamp),
        cmocka_unit_test(test_step_1_rad_s_no_antiwindup),
        cmocka_unit_test(test_load_step_rejection),
        cmocka_unit_test(test_derivative_on_measurement_no_kick),
        cmocka_unit_test(test_derivative_filter_is_exact_lag),
        cmocka_unit_test(test_antiwindup_hand_sequences),
        cmocka_unit_test(test_backcalc_fixed_point),
        cmocka_unit_test(test_backcalc_closed_loop),
        cmocka_unit_test(test_clamp_and_saturated_flag),
        cmocka_unit_test(test_activate_is_bumpless),
        cmocka_unit_test(test_toggle_inactive_active_no_jump),
        cmocka_unit_test(test_non_finite_inputs_give_finite_output),
        cmocka_unit_test(test_reset_clears_everything),
        cmocka_unit_test(test_prepare_derivative_alpha),
        cmocka_unit_test(test_prepared_equals_computed),
        cmocka_unit_test(test_kd_zero),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
