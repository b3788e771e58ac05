/*
 * Motor model: presets, exact ZOH, steady state and static inverse.
 *
 * Truth used here: the 2x2 matrix exponential in closed form (spectral /
 * Sylvester form of the eigen-decomposition, in double, complex arithmetic so
 * the default motor's complex pole pair is covered too), trace/determinant
 * of A written out from the parameters, Liouville's formula
 * det(exp(A dt)) = exp(tr(A) dt), an RK4 integration in double, the
 * datasheet figures and the reference figures of docs/model.md.
 */
#include "support/test_support.h"
#include "support/motor_zoh.h"
#include "support/step_metrics.h"

#include "agv/motor_model.h"

#include <complex.h>
#include <errno.h>
#include <string.h>

/* ---- independent reference in double ------------------------------------ */

typedef struct {
    double a[2][2];
    double ad[2][2];
    double bv[2];
    double bl[2];
} ref_zoh_t;

/* Continuous A from the parameters (x = [w, i]). */
static void ref_a(const agv_motor_params_t *p, double a[2][2])
{
    const double r = (double)p->resistance_ohm;
    const double l = (double)p->inductance_h;
    const double kt = (double)p->torque_const_nm_a;
    const double ke = (double)p->back_emf_v_s_rad;
    const double j = (double)p->inertia_kg_m2;
    const double b = (double)p->viscous_nm_s_rad;
    a[0][0] = -b / j;
    a[0][1] = kt / j;
    a[1][0] = -ke / l;
    a[1][1] = -r / l;
}

/*
 * exp(A dt) = sum_k exp(l_k dt) P_k and int_0^dt exp(A s) ds =
 * sum_k (exp(l_k dt) - 1) / l_k P_k, with the spectral projectors
 * P_1 = (A - l_2 I)/(l_1 - l_2), P_2 = (A - l_1 I)/(l_2 - l_1) of a 2x2 with
 * distinct eigenvalues l_1, l_2 (real or a complex pair).
 * Then Bd = Gamma B with B = [[0, -1/J], [1/L, 0]].
 */
static void ref_zoh(const agv_motor_params_t *p, double dt, ref_zoh_t *z)
{
    ref_a(p, z->a);
    const double tr = z->a[0][0] + z->a[1][1];
    const double det = z->a[0][0] * z->a[1][1] - z->a[0][1] * z->a[1][0];
    const double complex q = csqrt((double complex)(tr * tr / 4.0 - det));
    const double complex l1 = tr / 2.0 + q;
    const double complex l2 = tr / 2.0 - q;
    const double complex e1 = cexp(l1 * dt);
    const double complex e2 = cexp(l2 * dt);
    const double complex g1 = (e1 - 1.0) / l1;
    const double complex g2 = (e2 - 1.0) / l2;
    double gamma[2][2];
    for (int r = 0; r < 2; ++r) {
        for (int c = 0; c < 2; ++c) {
            const double id = (r == c) ? 1.0 : 0.0;
            const double complex p1 = (z->a[r][c] - l2 * id) / (l1 - l2);
            const double complex p2 = (z->a[r][c] - l1 * id) / (l2 - l1);
            z->ad[r][c] = creal(e1 * p1 + e2 * p2);
            gamma[r][c] = creal(g1 * p1 + g2 * p2);
        }
    }
    for (int r = 0; r < 2; ++r) {
        z->bv[r] = gamma[r][1] / (double)p->inductance_h;
        z->bl[r] = -gamma[r][0] / (double)p->inertia_kg_m2;
    }
}

/* Relative agreement, entry by entry; 1e-5 is ~80 float ulps: room for the
 * rounding of the scaling-and-squaring (measured <= 1.2e-7 at 1 ms and
 * 0.1 ms, <= 4e-6 at 20 ms) while a wrong term count, scaling or matrix
 * layout errs by orders of magnitude more. */
#define ZOH_REL_TOL 1e-5

static void assert_rel(double actual, double expected, double rel)
{
    assert_near(actual, expected, rel * fabs(expected));
}

static void check_zoh_against_closed_form(const agv_motor_params_t *p, double dt)
{
    agv_motor_zoh_t z;
    assert_int_equal(agv_motor_zoh_init(&z, p, (float)dt), 0);
    ref_zoh_t ref;
    ref_zoh(p, dt, &ref);
    for (int r = 0; r < 2; ++r) {
        for (int c = 0; c < 2; ++c) {
            assert_rel((double)z.ad[r][c], ref.ad[r][c], ZOH_REL_TOL);
        }
        assert_rel((double)z.b_voltage[r], ref.bv[r], ZOH_REL_TOL);
        assert_rel((double)z.b_load[r], ref.bl[r], ZOH_REL_TOL);
    }
    assert_near(z.dt_s, (float)dt, 0.0);

    /* Liouville: det(Ad) = exp(tr(A) dt). Same relative tolerance. */
    const double det_ad = (double)z.ad[0][0] * (double)z.ad[1][1] -
                          (double)z.ad[0][1] * (double)z.ad[1][0];
    assert_rel(det_ad, exp((ref.a[0][0] + ref.a[1][1]) * dt), ZOH_REL_TOL);
}

static void test_zoh_paper_matches_closed_form(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_paper(&p);
    check_zoh_against_closed_form(&p, 1e-3);
    check_zoh_against_closed_form(&p, 1e-4);
    check_zoh_against_closed_form(&p, 20e-3); /* needs squarings (||M dt|| ~ 2.2) */
}

static void test_zoh_default_matches_closed_form(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_default(&p);
    /* Complex pole pair (-177 +- 223j): covers the oscillatory case and a
     * scaling that needs several squarings (||M dt|| ~ 6 at 1 ms). */
    check_zoh_against_closed_form(&p, 1e-3);
    check_zoh_against_closed_form(&p, 1e-4);
    /* 20 ms: ||M dt|| ~ 120, 8 squarings; worst entry 4e-6 relative
     * (cancellation in the oscillatory Ad entries). */
    check_zoh_against_closed_form(&p, 20e-3);
}

/* RK4 on agv_motor_derivative (a different algorithm through a different
 * function) agrees with one ZOH step from a non-zero state. */
static void test_zoh_step_matches_rk4_of_derivative(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_default(&p);
    const float dt = 1e-3f;
    agv_motor_zoh_t z;
    assert_int_equal(agv_motor_zoh_init(&z, &p, dt), 0);

    const float v = 17.0f;
    const float tl = 12.5f;
    agv_motor_state_t x = {.speed_rad_s = 3.0f, .current_a = -4.0f};
    double w = 3.0, i = -4.0;
    agv_motor_zoh_step(&z, &x, v, tl);

    /* 1000 RK4 sub-steps of 1 us: truncation error ~ (h |lambda|)^4 ~ 1e-14. */
    const int n = 1000;
    const double h = (double)dt / n;
    for (int k = 0; k < n; ++k) {
        double kw[4], ki[4];
        for (int s = 0; s < 4; ++s) {
            const double f = (s == 0) ? 0.0 : ((s == 3) ? 1.0 : 0.5);
            agv_motor_state_t xs;
            xs.speed_rad_s = (float)(w + (s == 0 ? 0.0 : f * h * kw[s - 1]));
            xs.current_a = (float)(i + (s == 0 ? 0.0 : f * h * ki[s - 1]));
            const agv_motor_state_t d = agv_motor_derivative(&p, xs, v, tl);
            kw[s] = (double)d.speed_rad_s;
            ki[s] = (double)d.current_a;
        }
        w += h / 6.0 * (kw[0] + 2.0 * kw[1] + 2.0 * kw[2] + kw[3]);
        i += h / 6.0 * (ki[0] + 2.0 * ki[1] + 2.0 * ki[2] + ki[3]);
    }
    /* The derivative is evaluated in float (state rounded to float at each
     * stage): ~1e-7 relative per evaluation; 1e-4 absolute on |x| ~ 20. */
    assert_near(x.speed_rad_s, w, 1e-4);
    assert_near(x.current_a, i, 1e-4);
}

static void test_derivative_hand_values(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_paper(&p);
    const agv_motor_state_t x = {.speed_rad_s = 1.0f, .current_a = 2.0f};
    const agv_motor_state_t d = agv_motor_derivative(&p, x, 3.0f, 0.5f);
    /* dw = (0.01*2 - 0.1*1 - 0.5)/0.01 = -58; di = (3 - 1*2 - 0.01*1)/0.5 = 1.98.
     * Float rounding of 0.01, 0.1: 1e-5. */
    assert_near(d.speed_rad_s, -58.0, 1e-5);
    assert_near(d.current_a, 1.98, 1e-5);
}

/* ---- Table 1 motor ------------------------------------------------------- */

static void test_paper_preset_values(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_paper(&p);
    assert_near(p.inductance_h, 0.5, 0.0);
    assert_near(p.torque_const_nm_a, 0.01f, 0.0);
    assert_near(p.back_emf_v_s_rad, 0.01f, 0.0);
    assert_near(p.inertia_kg_m2, 0.01f, 0.0);
    assert_near(p.viscous_nm_s_rad, 0.1f, 0.0);
    assert_near(p.resistance_ohm, 1.0, 0.0);
    assert_near(p.supply_v, 24.0, 0.0);
    assert_near(p.no_load_speed_rad_s, 13.09f, 0.0);
    assert_int_equal(agv_motor_params_validate(&p), 0);
}

static void test_paper_dc_gain_and_poles(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_paper(&p);
    /* docs/model.md, The Table 1 motor: 0.0999 rad/s/V (4 digits: +-1e-4); the exact value
     * K/(bR + K^2) = 0.01/0.1001 to float precision (1e-7). */
    assert_near(agv_motor_dc_gain(&p), 0.0999, 1e-4);
    assert_near(agv_motor_dc_gain(&p), 0.01 / 0.1001, 1e-7);

    /* Poles from trace/det of A written from the parameters. */
    double a[2][2];
    ref_a(&p, a);
    const double tr = a[0][0] + a[1][1];
    const double det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    const double disc = tr * tr / 4.0 - det;
    assert_true(disc > 0.0); /* real distinct poles */
    /* 4-decimal figures: +-5e-5 rounding (+ float parameter rounding). */
    assert_near(tr / 2.0 + sqrt(disc), -2.0025, 6e-5);
    assert_near(tr / 2.0 - sqrt(disc), -9.9975, 6e-5);

    /* The same poles recovered from the float ZOH: eig(Ad) = exp(p dt).
     * Entry rounding (~6e-8) over dt = 1e-3 gives ~1e-4 on p at worst. */
    agv_motor_zoh_t z;
    assert_int_equal(agv_motor_zoh_init(&z, &p, 1e-3f), 0);
    const double trd = (double)z.ad[0][0] + (double)z.ad[1][1];
    const double detd = (double)z.ad[0][0] * (double)z.ad[1][1] -
                        (double)z.ad[0][1] * (double)z.ad[1][0];
    const double discd = trd * trd / 4.0 - detd;
    assert_true(discd > 0.0);
    assert_near(log(trd / 2.0 + sqrt(discd)) / 1e-3, -2.0025, 2e-4);
    assert_near(log(trd / 2.0 - sqrt(discd)) / 1e-3, -9.9975, 2e-4);
}

#define OPEN_LOOP_N 8000 /* 8 s at 1 kHz: slow pole leaves e^-16 */
static double g_y[OPEN_LOOP_N];

static void test_paper_open_loop_step(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_paper(&p);
    agv_motor_zoh_t z;
    assert_int_equal(agv_motor_zoh_init(&z, &p, 1e-3f), 0);
    agv_motor_state_t x = {0.0f, 0.0f};
    for (size_t k = 0; k < OPEN_LOOP_N; ++k) {
        g_y[k] = (double)x.speed_rad_s;
        agv_motor_zoh_step(&z, &x, 1.0f, 0.0f);
    }
    /* ZOH of a constant input samples the continuous response exactly, so
     * the interpolated times are those of the continuous step; +-2 ms covers
     * the 1 ms figure rounding and the interpolation. */
    const double final_value = 0.01 / 0.1001;
    const step_metrics_t m = step_metrics(g_y, OPEN_LOOP_N, 1e-3, 0.0, final_value, 0.02);
    assert_near(m.settling_s, 2.065, 2e-3);
    assert_near(m.rise_s, 1.135, 2e-3);
    /* Overdamped: never above the final value, except that the float
     * recursion's fixed point sits a few 1e-6 relative above the exact DC
     * gain (Ad, Bd and each update rounded to float): allow 1e-3 %. */
    assert_near(m.overshoot_pct, 0.0, 1e-3);
    assert_near(g_y[OPEN_LOOP_N - 1], final_value, 1e-6);
}

static void test_paper_24v_steady_state(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_paper(&p);
    const agv_motor_state_t ss = agv_motor_steady_state(&p, 24.0f, 0.0f);
    /* docs/model.md, The Table 1 motor: 2.3976 rad/s (+-5e-5 rounding), 23.98 A (+-5e-3). */
    assert_near(ss.speed_rad_s, 2.3976, 5e-5);
    assert_near(ss.current_a, 23.98, 5e-3);

    /* And the ZOH model driven at 24 V for 10 s gets there. Tolerance:
     * float recursion bias (2e-5 relative, see open-loop test). */
    agv_motor_zoh_t z;
    assert_int_equal(agv_motor_zoh_init(&z, &p, 1e-3f), 0);
    agv_motor_state_t x = {0.0f, 0.0f};
    for (int k = 0; k < 10000; ++k) {
        agv_motor_zoh_step(&z, &x, 24.0f, 0.0f);
    }
    assert_near(x.speed_rad_s, 2.3976, 1e-4);
    assert_near(x.current_a, 23.98, 1e-2);
}

/* ---- datasheet-consistent default motor ---------------------------------- */

static void test_default_preset_derivation(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_default(&p);
    assert_int_equal(agv_motor_params_validate(&p), 0);
    /* docs/model.md, Table 1 values (6 significant digits: relative 5e-6 + float). */
    assert_rel(p.resistance_ohm, 0.175695, 1e-5);
    assert_rel(p.torque_const_nm_a, 1.27599, 1e-5);
    assert_rel(p.back_emf_v_s_rad, 1.81091, 1e-5);
    assert_rel(p.viscous_nm_s_rad, 0.163763, 1e-5);
    assert_rel((double)p.torque_const_nm_a / (double)p.back_emf_v_s_rad, 0.7046, 1e-4);
    assert_near(p.inductance_h, 0.5e-3, 1e-10);
    assert_near(p.inertia_kg_m2, 0.0576, 1e-9);
    assert_near(p.supply_v, 24.0, 0.0);
    assert_near(p.no_load_speed_rad_s, 13.09, 1e-6);
}

static void test_default_reproduces_datasheet(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_default(&p);
    /* The parameters are derived from these figures, so only float
     * rounding separates them (~1e-6 relative): 1e-5 relative. */
    const agv_motor_state_t nl = agv_motor_steady_state(&p, 24.0f, 0.0f);
    assert_rel(nl.speed_rad_s, 13.09, 1e-5);
    assert_rel(nl.current_a, 1.68, 1e-5);

    /* Stall: a load equal to the stall torque holds w = 0 at 136.6 A.
     * w is a difference of two ~30.6 terms: 1e-4 rad/s absolute. */
    const agv_motor_state_t st = agv_motor_steady_state(&p, 24.0f, 174.3f);
    assert_near(st.speed_rad_s, 0.0, 1e-4);
    assert_rel(st.current_a, 136.6, 1e-5);
    assert_rel(agv_motor_torque(&p, st.current_a), 174.3, 1e-5);
    /* Locked rotor at 136.6 A is an equilibrium of the electrical equation. */
    const agv_motor_state_t locked = {.speed_rad_s = 0.0f, .current_a = 136.6f};
    const agv_motor_state_t d = agv_motor_derivative(&p, locked, 24.0f, 174.3f);
    assert_near(d.current_a, 0.0, 24.0 / 0.5e-3 * 1e-6);   /* 1e-6 of V/L */
    assert_near(d.speed_rad_s, 0.0, 174.3 / 0.0576 * 1e-6); /* 1e-6 of T/J */

    /* DC gain equals Wmax / Vs exactly (so Eq 22 is the static inverse). */
    assert_rel(agv_motor_dc_gain(&p), 13.09 / 24.0, 1e-5);
    assert_near(agv_motor_dc_gain(&p), 0.545417, 1e-6);

    /* The ZOH model reaches the no-load point (poles at -177 1/s: 1 s is
     * plenty). Float recursion: 1e-4 relative. */
    agv_motor_zoh_t z;
    assert_int_equal(agv_motor_zoh_init(&z, &p, 1e-3f), 0);
    agv_motor_state_t x = {0.0f, 0.0f};
    for (int k = 0; k < 1000; ++k) {
        agv_motor_zoh_step(&z, &x, 24.0f, 0.0f);
    }
    assert_rel(x.speed_rad_s, 13.09, 1e-4);
    assert_rel(x.current_a, 1.68, 1e-4);
}

/* ---- static inverse ------------------------------------------------------- */

static void check_static_inverse(const agv_motor_params_t *p, float w_ref, float load,
                                 int steps)
{
    const float v = agv_motor_steady_voltage(p, w_ref, load);
    /* Hand form: V = R (b w + T)/Kt + Ke w. */
    const double v_hand = (double)p->resistance_ohm *
                              ((double)p->viscous_nm_s_rad * (double)w_ref + (double)load) /
                              (double)p->torque_const_nm_a +
                          (double)p->back_emf_v_s_rad * (double)w_ref;
    assert_rel(v, v_hand, 1e-6);

    agv_motor_zoh_t z;
    assert_int_equal(agv_motor_zoh_init(&z, p, 1e-3f), 0);
    agv_motor_state_t x = {0.0f, 0.0f};
    for (int k = 0; k < steps; ++k) {
        agv_motor_zoh_step(&z, &x, v, load);
    }
    /* Float recursion bias and the residual of the slowest mode: 1e-4. */
    assert_rel(x.speed_rad_s, w_ref, 1e-4);
    assert_rel(x.current_a, ((double)p->viscous_nm_s_rad * (double)w_ref + (double)load) /
                                (double)p->torque_const_nm_a,
               1e-4);
}

static void test_static_inverse_holds_speed(void **state)
{
    (void)state;
    agv_motor_params_t p;
    agv_motor_params_paper(&p);
    check_static_inverse(&p, 1.0f, 0.0f, 10000);  /* slow pole 2/s: 10 s */
    check_static_inverse(&p, 2.0f, 0.05f, 10000);
    check_static_inverse(&p, -1.5f, -0.02f, 10000);
    agv_motor_params_default(&p);
    check_static_inverse(&p, 10.0f, 20.0f, 2000);
    check_static_inverse(&p, -6.0f, 0.0f, 2000);
}

/* ---- validation ----------------------------------------------------------- */

static void expect_rejected(const agv_motor_params_t *p, float dt)
{
    agv_motor_zoh_t z;
    memset(&z, 0x5a, sizeof z);
    agv_motor_zoh_t before = z;
    assert_int_equal(agv_motor_zoh_init(&z, p, dt), -EINVAL);
    assert_memory_equal(&z, &before, sizeof z); /* untouched on error */
}

static void test_zoh_rejects_bad_input(void **state)
{
    (void)state;
    agv_motor_params_t good;
    agv_motor_params_paper(&good);
    agv_motor_params_t p;

    float *fields[] = {&p.resistance_ohm, &p.inductance_h, &p.torque_const_nm_a,
                       &p.back_emf_v_s_rad, &p.inertia_kg_m2, &p.viscous_nm_s_rad,
                       &p.supply_v, &p.no_load_speed_rad_s};
    for (size_t f = 0; f < sizeof fields / sizeof fields[0]; ++f) {
        p = good;
        *fields[f] = NAN;
        expect_rejected(&p, 1e-3f);
        p = good;
        *fields[f] = INFINITY;
        expect_rejected(&p, 1e-3f);
    }
    /* Strictly positive: R, L, Kt, Ke, J. */
    for (size_t f = 0; f < 5; ++f) {
        p = good;
        *fields[f] = 0.0f;
        expect_rejected(&p, 1e-3f);
        p = good;
        *fields[f] = -1.0f;
        expect_rejected(&p, 1e-3f);
    }
    p = good;
    p.viscous_nm_s_rad = -0.1f;
    expect_rejected(&p, 1e-3f);
    p = good;
    p.viscous_nm_s_rad = 0.0f; /* b = 0 is physical (frictionless) */
    agv_motor_zoh_t z;
    assert_int_equal(agv_motor_zoh_init(&z, &p, 1e-3f), 0);

    expect_rejected(&good, 0.0f);
    expect_rejected(&good, -1e-3f);
    expect_rejected(&good, NAN);
    expect_rejected(&good, INFINITY);
    expect_rejected(&good, 1e30f); /* would need > 40 squarings */
    expect_rejected(NULL, 1e-3f);
    assert_int_equal(agv_motor_zoh_init(NULL, &good, 1e-3f), -EINVAL);
    assert_int_equal(agv_motor_params_validate(NULL), -EINVAL);

    /* A long but representable dt is fine and decays: Ad -> 0. */
    assert_int_equal(agv_motor_zoh_init(&z, &good, 100.0f), 0);
    assert_near(z.ad[0][0], 0.0, 1e-6);
    assert_near(z.ad[1][1], 0.0, 1e-6);
    /* Bd -> the DC map: speed per volt = DC gain (float squaring: 1e-4). */
    assert_near(z.b_voltage[0], 0.01 / 0.1001, 1e-4);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_zoh_paper_matches_closed_form),
        cmocka_unit_test(test_zoh_default_matches_closed_form),
        cmocka_unit_test(test_zoh_step_matches_rk4_of_derivative),
        cmocka_unit_test(test_derivative_hand_values),
        cmocka_unit_test(test_paper_preset_values),
        cmocka_unit_test(test_paper_dc_gain_and_poles),
        cmocka_unit_test(test_paper_open_loop_step),
        cmocka_unit_test(test_paper_24v_steady_state),
        cmocka_unit_test(test_default_preset_derivation),
        cmocka_unit_test(test_default_reproduces_datasheet),
        cmocka_unit_test(test_static_inverse_holds_speed),
        cmocka_unit_test(test_zoh_rejects_bad_input),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
