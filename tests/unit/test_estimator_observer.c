/*
 * The physical estimator's traction observer (agv_estimator_step, with the
 * payload estimate held at its prior so that the friction is known).
 *
 * Truth: a wheel set written here in double by inverse dynamics: the wheel
 * speeds W(t) and the traction torques tau(t) are chosen, the motor torque
 * that produces them is u = J W' + f(W) + tau with the friction formula of
 * docs/estimator.md coded again here, and the current is u / Kt. The
 * observer must return tau. Its responses are checked against the
 * continuous-time closed forms of the design (docs/estimator.md,
 * "Observer"): per mode d_hat / d = (3 w^2 s + w^3) / (s + w)^3, so
 *   step:      y(t) = 1 - e^{-wt} (1 + wt - w^2 t^2)
 *   ramp:      error t (wt + 1) e^{-wt} -> 0
 *   parabola:  error -> 3 c / w^2 for d = c t^2 / 2
 *   white noise of variance s^2 per tick on u: var(d_hat) = 0.75 w dt s^2
 * (the integral of the squared impulse response, 0.75 w). The discrete
 * observer differs from them by terms of order w dt (1.5 % at 15 rad/s).
 */
#include "support/test_support.h"

#include <string.h>

#include "agv/estimator.h"
#include "agv/kinematics.h"

#define DT 0.001
#define R_M 0.0762
#define KT 1.27599
#define B_VISC 0.163763
#define J_W 0.0634064
#define FC (0.05 * 264.87 * 0.0762) /* mu N r */
#define FS (1.5 * FC)
#define W_S 0.5
#define W_REST 0.05
#define BW 15.0
#define BW_YAW 2.0

typedef struct {
    agv_kinematics_t kin;
    agv_estimator_config_t cfg;
    agv_estimator_state_t st;
    double t;
    float angle[AGV_WHEEL_COUNT];
} rig_t;

static rig_t g;

/* The current filter is off here (current_bw 0): these tests drive the
 * mechanical observer with the current itself; voltages are not used. */
static const float NO_VOLTS[AGV_WHEEL_COUNT] = {0.0f, 0.0f, 0.0f, 0.0f};

static void rig_init(rig_t *r)
{
    memset(r, 0, sizeof *r);
    agv_kin_geometry_t geo;
    agv_kin_geometry_paper(&geo, (float)R_M, 0.30f, 0.25f);
    assert_int_equal(agv_kin_init(&r->kin, &geo), 0);
    r->cfg = (agv_estimator_config_t){
        .variant = AGV_EST_PHYSICAL,
        .body_mass_kg = 100.0f,
        .wheel_mass_kg = 2.0f,
        .rolling_mu = 0.05f,
        .traction_mu = 0.5f,
        .gravity_m_s2 = 9.81f,
        .wheel_radius_m = (float)R_M,
        .torque_const_nm_a = (float)KT,
        .viscous_nm_s_rad = (float)B_VISC,
        .sign_speed_rad_s = (float)W_REST,
        .static_ratio = 1.5f,
        .stribeck_speed_rad_s = (float)W_S,
        .wheel_inertia_kg_m2 = (float)J_W,
        .observer_bw_rad_s = (float)BW,
        .observer_bw_yaw_rad_s = (float)BW_YAW,
        .adapt = false, /* friction fixed at the prior: known here */
        .accel_min_m_s2 = 0.05f,
        .current_sigma_a = 0.05f,
        .standstill_mass_rate_kg = 500.0f,
        .current_bw_rad_s = 0.0f,
        .rigid_base = false,
    };
    assert_int_equal(agv_estimator_config_prepare(&r->cfg, &r->kin, (float)DT), 0);
}

/* The friction formula of docs/estimator.md, in double (moving wheel). */
static double friction_moving(double w)
{
    const double x = w / W_S;
    const double level = FC * (1.0 + (FS / FC - 1.0) / (1.0 + x * x));
    return B_VISC * w + (w > 0.0 ? level : -level);
}

/* One tick: wheels at w with acceleration dw, traction tau, extra current
 * noise; returns the estimator's output. */
static agv_wheel_torques_t rig_tick(rig_t *r, const double w[AGV_WHEEL_COUNT],
                                    const double dw[AGV_WHEEL_COUNT],
                                    const double tau[AGV_WHEEL_COUNT],
                                    const double noise_a[AGV_WHEEL_COUNT])
{
    float wf[AGV_WHEEL_COUNT];
    float ia[AGV_WHEEL_COUNT];
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        const double u = J_W * dw[i] + friction_moving(w[i]) + tau[i];
        wf[i] = (float)w[i];
        ia[i] = (float)(u / KT + (noise_a != NULL ? noise_a[i] : 0.0));
        r->angle[i] = agv_wrap_angle(r->angle[i] + (float)(w[i] * DT));
    }
    agv_wheel_torques_t out;
    agv_payload_estimate_t pl;
    agv_estimator_step(&r->st, &r->cfg, &r->kin, (float)DT, wf, ia, NO_VOLTS, false, r->angle, 0.0f,
                       &out, &pl);
    r->t += DT;
    return out;
}

/* Modal patterns of the paper layout (A's columns and the slip direction),
 * unit length: x [1 1 -1 -1]/2, yaw [1 1 1 1]/2 (times sgn c), internal
 * [1 -1 1 -1]/2. */
static const double PAT_X[AGV_WHEEL_COUNT] = {0.5, 0.5, -0.5, -0.5};
static const double PAT_YAW[AGV_WHEEL_COUNT] = {0.5, 0.5, 0.5, 0.5};
static const double PAT_N[AGV_WHEEL_COUNT] = {0.5, -0.5, 0.5, -0.5};

static double project(const float v[AGV_WHEEL_COUNT], const double pat[AGV_WHEEL_COUNT])
{
    double s = 0.0;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        s += pat[i] * (double)v[i];
    }
    return s;
}

/* Wheels at a steady speed pattern (forward 3 rad/s at the rim sense). */
static const double W_FWD[AGV_WHEEL_COUNT] = {3.0, 3.0, -3.0, -3.0};
static const double ZERO[AGV_WHEEL_COUNT] = {0.0, 0.0, 0.0, 0.0};

static void settle(rig_t *r, double seconds)
{
    const int n = (int)(seconds / DT + 0.5);
    for (int k = 0; k < n; k++) {
        (void)rig_tick(r, W_FWD, ZERO, ZERO, NULL);
    }
}

static double step_response(double w, double t)
{
    return 1.0 - exp(-w * t) * (1.0 + w * t - w * w * t * t);
}

/* A traction step in one mode follows that mode's closed form, and the
 * other modes stay at zero. */
static void check_step(const double pat[AGV_WHEEL_COUNT], double bw)
{
    rig_t *r = &g;
    rig_init(r);
    settle(r, 3.0);
    const double step = 2.0; /* N m in the mode */
    double tau[AGV_WHEEL_COUNT];
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        tau[i] = step * pat[i];
    }
    double worst = 0.0;
    const int n = (int)(8.0 / bw / DT);
    for (int k = 1; k <= n; k++) {
        const agv_wheel_torques_t o = rig_tick(r, W_FWD, ZERO, tau, NULL);
        /* The observer runs once per 4 ms block (4 ticks) and its result is
         * held in between: the estimate after tick k has seen between k - 4
         * and k samples of the step; compare with the closed form over that
         * interval. */
        const double got = project(o.tau_d_nm, pat) / step;
        const double lo = step_response(bw, fmax(0.0, (k - 4) * DT));
        const double hi = step_response(bw, k * DT);
        const double err = got < fmin(lo, hi) ? fmin(lo, hi) - got
                           : got > fmax(lo, hi) ? got - fmax(lo, hi) : 0.0;
        worst = fmax(worst, err);
        const double others = fabs(project(o.tau_d_nm, pat == PAT_X ? PAT_YAW : PAT_X)) +
                              fabs(project(o.tau_d_nm, PAT_N));
        assert_true(others < 1e-4 * step);
    }
    print_message("step, bw %.0f rad/s: worst deviation from the closed form %.4f of the step\n",
                  bw, worst);
    /* 2 % of the step: the discrete poles e^{-w T} against the continuous
     * ones (w T = 0.06 for the 4 ms block), and the block's input hold. */
    assert_true(worst < 0.02);
}

static void test_step_translation(void **st)
{
    (void)st;
    check_step(PAT_X, BW);
}

static void test_step_yaw(void **st)
{
    (void)st;
    check_step(PAT_YAW, BW_YAW);
}

static void test_ramp_and_parabola(void **st)
{
    (void)st;
    rig_t *r = &g;
    rig_init(r);
    settle(r, 3.0);
    /* Ramp 5 N m/s per wheel in the x pattern: no lag once settled. */
    const double k_ramp = 5.0;
    for (int k = 1; k <= 2000; k++) {
        double tau[AGV_WHEEL_COUNT];
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            tau[i] = k_ramp * (k * DT) * (PAT_X[i] * 2.0);
        }
        const agv_wheel_torques_t o = rig_tick(r, W_FWD, ZERO, tau, NULL);
        if (k == 2000) {
            /* closed-form error t (wt + 1) e^{-wt} at 2 s: 1e-11, i.e. no
             * lag; the discrete loop holds each block's mean input over the
             * block and its result until the next: up to one block (4 ticks,
             * 0.02 N m) behind */
            for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
                assert_near(o.tau_d_nm[i], tau[i], 4.0 * k_ramp * DT);
                /* the force at the contact: the torque over the radius */
                assert_near(o.traction_n[i], (double)o.tau_d_nm[i] / R_M, 1e-5 * fabs(tau[i] / R_M));
            }
        }
    }
    /* Parabola d = c t^2 / 2 per wheel: the steady error is 3 c / w^2. */
    rig_init(r);
    settle(r, 3.0);
    const double c = 4.0; /* N m/s^2 */
    double err = 0.0;
    for (int k = 1; k <= 2000; k++) {
        const double t = k * DT;
        double tau[AGV_WHEEL_COUNT];
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            tau[i] = 0.5 * c * t * t * (PAT_X[i] * 2.0);
        }
        const agv_wheel_torques_t o = rig_tick(r, W_FWD, ZERO, tau, NULL);
        err = tau[0] - (double)o.tau_d_nm[0];
    }
    const double want = 3.0 * c / (BW * BW);
    print_message("parabola: error %.5f N m, closed form 3c/w^2 = %.5f\n", err, want);
    /* plus at most one block of lag on the slope c t = 8 N m/s (as for the
     * ramp), and 2 % */
    assert_near(err, want, c * 2.0 * 4.0 * DT + 0.02 * want);
}

/* A wheel that accelerates with no load: the inertia J W' is the motor's,
 * not the floor's. */
static void test_inertia_removed(void **st)
{
    (void)st;
    rig_t *r = &g;
    rig_init(r);
    settle(r, 3.0);
    double w[AGV_WHEEL_COUNT];
    memcpy(w, W_FWD, sizeof w);
    const double acc[AGV_WHEEL_COUNT] = {4.0, 4.0, -4.0, -4.0}; /* rad/s^2 */
    double worst = 0.0;
    for (int k = 1; k <= 1500; k++) {
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            w[i] += acc[i] * DT;
        }
        const agv_wheel_torques_t o = rig_tick(r, w, acc, ZERO, NULL);
        if (k > 500) {
            for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
                worst = fmax(worst, fabs(o.tau_d_nm[i]));
            }
        }
    }
    /* J W' = 0.254 N m per wheel would be reported without it; what is left
     * is the one-tick Euler model of the observer against the speed ramp
     * (J a dt / ... ~ 1e-4) */
    print_message("accelerating, no load: largest traction %.2e N m (J W' = %.3f)\n", worst,
                  J_W * 4.0);
    assert_true(worst < 2e-3);
}

/* Gaussian deviate (Box-Muller on a 64-bit LCG). */
static double gauss(uint64_t *s)
{
    *s = *s * 6364136223846793005ull + 1442695040888963407ull;
    const double u1 = ((double)(*s >> 11) + 0.5) / 9007199254740992.0;
    *s = *s * 6364136223846793005ull + 1442695040888963407ull;
    const double u2 = ((double)(*s >> 11) + 0.5) / 9007199254740992.0;
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

static void test_noise_gain(void **st)
{
    (void)st;
    rig_t *r = &g;
    rig_init(r);
    settle(r, 3.0);
    const double sigma_a = 0.05;
    uint64_t seed = 12345u;
    const int n = 200000;
    double s2x = 0.0, s2y = 0.0, s2n = 0.0;
    for (int k = 0; k < 2000 + n; k++) {
        double noise[AGV_WHEEL_COUNT];
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            noise[i] = sigma_a * gauss(&seed);
        }
        const agv_wheel_torques_t o = rig_tick(r, W_FWD, ZERO, ZERO, noise);
        if (k >= 2000) {
            const double x = project(o.tau_d_nm, PAT_X);
            const double y = project(o.tau_d_nm, PAT_YAW);
            const double z = project(o.tau_d_nm, PAT_N);
            s2x += x * x;
            s2y += y * y;
            s2n += z * z;
        }
    }
    /* Orthonormal patterns carry the per-wheel noise variance (Kt s)^2. */
    const double su2 = KT * sigma_a * KT * sigma_a;
    const double want_t = 0.75 * BW * DT * su2;
    const double want_y = 0.75 * BW_YAW * DT * su2;
    print_message("noise: x mode %.3g (closed form %.3g), internal %.3g, yaw %.3g (%.3g) "
                  "[(N m)^2]\n", s2x / n, want_t, s2n / n, s2y / n, want_y);
    /* 10 %: the sample variance of 2e5 correlated samples (about 2 % for
     * 15 rad/s, 5 % for 2 rad/s) and the discrete-continuous difference. */
    assert_near(s2x / n, want_t, 0.1 * want_t);
    assert_near(s2n / n, want_t, 0.1 * want_t);
    assert_near(s2y / n, want_y, 0.1 * want_y);
}

/* Wheels standing still with a noisy motor torque inside the break-away
 * band: static friction takes it all, the floor sees exactly nothing. */
static void test_rest_no_chatter(void **st)
{
    (void)st;
    rig_t *r = &g;
    rig_init(r);
    uint64_t seed = 99u;
    for (int k = 0; k < 5000; k++) {
        float wf[AGV_WHEEL_COUNT] = {0.0f, 0.0f, 0.0f, 0.0f};
        float ia[AGV_WHEEL_COUNT];
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            /* 0.4 N m held, 0.2 A noise: |u| stays far inside F_s = 1.51 */
            ia[i] = (float)((i % 2 ? -0.4 : 0.4) / KT + 0.2 * gauss(&seed));
        }
        agv_wheel_torques_t o;
        agv_payload_estimate_t pl;
        agv_estimator_step(&r->st, &r->cfg, &r->kin, (float)DT, wf, ia, NO_VOLTS, false, r->angle,
                           0.0f, &o, &pl);
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            assert_true(o.tau_d_nm[i] == 0.0f);
            assert_true(o.traction_n[i] == 0.0f);
            assert_true(o.traction_margin[i] == 1.0f);
        }
    }
    /* Beyond break-away (the wheel held by something else, e.g. a wall),
     * the excess reaches the floor: 3 N m on a standing wheel gives
     * 3 - F_s = 1.4862679 N m once the observer has settled (one wheel
     * excites every mode; the yaw mode's tail at 2 rad/s needs 10 s:
     * e^{-20} 400 = 8e-7). */
    agv_wheel_torques_t o;
    for (int k = 0; k < 10000; k++) {
        float wf[AGV_WHEEL_COUNT] = {0.0f, 0.0f, 0.0f, 0.0f};
        float ia[AGV_WHEEL_COUNT] = {(float)(3.0 / KT), 0.0f, 0.0f, 0.0f};
        agv_payload_estimate_t pl;
        agv_estimator_step(&r->st, &r->cfg, &r->kin, (float)DT, wf, ia, NO_VOLTS, false, r->angle,
                           0.0f, &o, &pl);
    }
    assert_near(o.tau_d_nm[0], 3.0 - FS, 1e-4);
    assert_near(o.tau_d_nm[1], 0.0, 1e-4);
}

/* A creeping wheel (0.03 rad/s, 3 w_rest) whose speed reading carries the
 * speed observer's count blips (+-0.05 rad/s, so its sign flips): friction
 * takes the sign of the angle's 20 ms mean, which stays right, and the
 * traction stays near its truth instead of flipping by 2 F_s. */
static void test_slow_wheel_sign(void **st)
{
    (void)st;
    rig_t *r = &g;
    rig_init(r);
    r->cfg.sign_speed_rad_s = 0.01f;
    assert_int_equal(agv_estimator_config_prepare(&r->cfg, &r->kin, (float)DT), 0);
    const double w_true = 0.03;
    const double tau = 0.2;
    double worst = 0.0;
    for (int k = 0; k < 6000; k++) {
        float wf[AGV_WHEEL_COUNT];
        float ia[AGV_WHEEL_COUNT];
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            /* a zero-mean ripple of +-0.05 rad/s over 3 ticks: one reading
             * in three has the wrong sign */
            const double blip = 0.05 * sin(2.0 * M_PI * (double)(k + i) / 3.0);
            wf[i] = (float)(w_true + blip);
            ia[i] = (float)((friction_moving(w_true) + tau) / KT);
            r->angle[i] = agv_wrap_angle(r->angle[i] + (float)(w_true * DT));
        }
        agv_wheel_torques_t o;
        agv_payload_estimate_t pl;
        agv_estimator_step(&r->st, &r->cfg, &r->kin, (float)DT, wf, ia, NO_VOLTS, false, r->angle,
                           0.0f, &o, &pl);
        if (k > 3000) {
            for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
                worst = fmax(worst, fabs((double)o.tau_d_nm[i] - tau));
            }
        }
    }
    print_message("creeping wheel with speed blips: largest traction error %.4f N m (2 F_s = %.2f)\n",
                  worst, 2.0 * FS);
    /* The Stribeck level at 0.03 rad/s against the blip-free truth:
     * friction evaluated at the angle's mean speed is the truth's. */
    assert_true(worst < 0.02);
}

static void test_faulted_wheel(void **st)
{
    (void)st;
    rig_t *r = &g;
    rig_init(r);
    settle(r, 3.0);
    const double tau[AGV_WHEEL_COUNT] = {1.0, 0.5, -1.0, -0.5};
    for (int k = 0; k < 3000; k++) {
        (void)rig_tick(r, W_FWD, ZERO, tau, NULL);
    }
    /* Wheel 3's current is lost for 0.2 s. */
    for (int k = 0; k < 200; k++) {
        float wf[AGV_WHEEL_COUNT];
        float ia[AGV_WHEEL_COUNT];
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            wf[i] = (float)W_FWD[i];
            ia[i] = (float)((friction_moving(W_FWD[i]) + tau[i]) / KT);
        }
        ia[2] = NAN;
        agv_wheel_torques_t o;
        agv_payload_estimate_t pl;
        agv_estimator_step(&r->st, &r->cfg, &r->kin, (float)DT, wf, ia, NO_VOLTS, false, r->angle,
                           0.0f, &o, &pl);
        assert_true(o.tau_d_nm[2] == 0.0f && o.traction_margin[2] == 1.0f);
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            assert_true(isfinite(o.tau_d_nm[i]));
        }
        /* the others hold their values: the lost wheel is "as predicted" */
        assert_near(o.tau_d_nm[0], 1.0, 1e-3);
        assert_near(o.tau_d_nm[3], -0.5, 1e-3);
    }
    agv_wheel_torques_t o;
    for (int k = 0; k < 2000; k++) {
        o = rig_tick(r, W_FWD, ZERO, tau, NULL);
    }
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        assert_near(o.tau_d_nm[i], tau[i], 1e-4);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_step_translation),
        cmocka_unit_test(test_step_yaw),
        cmocka_unit_test(test_ramp_and_parabola),
        cmocka_unit_test(test_inertia_removed),
        cmocka_unit_test(test_noise_gain),
        cmocka_unit_test(test_rest_no_chatter),
        cmocka_unit_test(test_slow_wheel_sign),
        cmocka_unit_test(test_faulted_wheel),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
