/*
 * Torque / friction estimator (Eq 4-8) and body wrench (Eq 13-14).
 *
 * Truth: numbers worked out by hand from the printed equations (shown in the
 * comments), the virtual-power identity sum(tau_i W_i) = F . q with W from an
 * independently coded inverse kinematics, and closed-form wrenches of
 * symmetric torque patterns.
 */
#include "support/test_support.h"

#include <errno.h>

#include "agv/estimator.h"
#include "agv/kinematics.h"

#define PI_D 3.14159265358979323846
#define R_M 0.0762
#define C_M (-(0.30 + 0.25)) /* paper's rotation coefficient c = -(a + b) */

/* Paper defaults: m_b 100 kg, m_w 2 kg, mu 0.05, g 9.81, r 0.0762 m. */
static agv_estimator_config_t paper_cfg(void)
{
    agv_estimator_config_t c = {
        .variant = AGV_EST_PAPER,
        .body_mass_kg = 100.0f,
        .wheel_mass_kg = 2.0f,
        .rolling_mu = 0.05f,
        .traction_mu = 0.5f,
        .gravity_m_s2 = 9.81f,
        .wheel_radius_m = 0.0762f,
        .torque_const_nm_a = 0.0f, /* unused by the paper variant */
        .viscous_nm_s_rad = 0.0f,
        .sign_speed_rad_s = 0.0f,
        /* the payload filter's settings: both variants (the paper's reports
         * the prior) */
        .accel_min_m_s2 = 0.05f,
        .current_sigma_a = 0.05f,
        .standstill_mass_rate_kg = 500.0f,
    };
    return c;
}

/* Datasheet-consistent motor at the wheel shaft (docs/model.md, Table 1),
 * the default preset's friction with stiction and observer. */
static agv_estimator_config_t physical_cfg(void)
{
    agv_estimator_config_t c = paper_cfg();
    c.variant = AGV_EST_PHYSICAL;
    c.torque_const_nm_a = 1.27599f;
    c.viscous_nm_s_rad = 0.163763f;
    c.sign_speed_rad_s = 0.05f;
    c.static_ratio = 1.5f;
    c.stribeck_speed_rad_s = 0.5f;
    c.wheel_inertia_kg_m2 = 0.0634064f;
    c.observer_bw_rad_s = 15.0f;
    c.observer_bw_yaw_rad_s = 2.0f;
    c.adapt = true;
    c.yaw_inertia_kg_m2 = 0.0f;
    c.accel_min_m_s2 = 0.05f;
    c.current_sigma_a = 0.05f;
    c.standstill_mass_rate_kg = 500.0f;
    return c;
}

/* The physical config prepared for the paper layout (the grip per wheel
 * comes from the roller axes). */
static agv_estimator_config_t physical_prepared(void)
{
    agv_kin_geometry_t g;
    agv_kinematics_t kin;
    agv_kin_geometry_paper(&g, 0.0762f, 0.30f, 0.25f);
    assert_int_equal(agv_kin_init(&kin, &g), 0);
    agv_estimator_config_t c = physical_cfg();
    assert_int_equal(agv_estimator_config_prepare(&c, &kin, 0.001f), 0);
    return c;
}

/* Paper layout written out by hand (Eq 1), not via agv_kin_init. */
static agv_kinematics_t hand_kin(void)
{
    agv_kinematics_t k = {0};
    const float c = (float)C_M;
    const float rows[AGV_WHEEL_COUNT][3] = {
        {1.0f, 1.0f, c}, {1.0f, -1.0f, c}, {-1.0f, -1.0f, c}, {-1.0f, 1.0f, c}};
    k.wheel_radius_m = (float)R_M;
    for (int i = 0; i < AGV_WHEEL_COUNT; ++i) {
        for (int j = 0; j < 3; ++j) {
            k.a_rows[i][j] = rows[i][j];
        }
    }
    return k;
}

static void test_config_check(void **st)
{
    (void)st;
    agv_estimator_config_t c = paper_cfg();
    assert_int_equal(agv_estimator_config_check(&c), 0); /* Kt etc. unused: not checked */
    c = physical_cfg();
    assert_int_equal(agv_estimator_config_check(&c), 0);
    c.viscous_nm_s_rad = 0.0f; /* b = 0 is allowed */
    assert_int_equal(agv_estimator_config_check(&c), 0);
    assert_int_equal(agv_estimator_config_check(NULL), -EINVAL);

    const float bad_positive[] = {0.0f, -1.0f, NAN, INFINITY};
    for (unsigned k = 0; k < 4; ++k) {
        const float v = bad_positive[k];
        c = paper_cfg();
        c.body_mass_kg = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
        c = paper_cfg();
        c.wheel_mass_kg = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
        c = paper_cfg();
        c.gravity_m_s2 = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
        c = paper_cfg();
        c.wheel_radius_m = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
        c = paper_cfg();
        c.traction_mu = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
        c = physical_cfg();
        c.torque_const_nm_a = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
        c = physical_cfg();
        c.sign_speed_rad_s = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
        c = physical_cfg();
        c.stribeck_speed_rad_s = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
        c = physical_cfg();
        c.wheel_inertia_kg_m2 = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
        c = physical_cfg();
        c.observer_bw_rad_s = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
        c = physical_cfg();
        c.observer_bw_yaw_rad_s = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
        c = physical_cfg();
        c.accel_min_m_s2 = v;
        assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
    }
    c = physical_cfg();
    c.static_ratio = 0.99f; /* break-away below Coulomb: not a friction */
    assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
    c = physical_cfg();
    c.current_sigma_a = -0.01f;
    assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
    c = physical_cfg();
    c.yaw_inertia_kg_m2 = -1.0f;
    assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
    c = paper_cfg();
    c.rolling_mu = 0.0f; /* no friction term: allowed */
    assert_int_equal(agv_estimator_config_check(&c), 0);
    c.rolling_mu = 2.0f;
    assert_int_equal(agv_estimator_config_check(&c), 0);
    c.rolling_mu = 2.01f;
    assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
    c.rolling_mu = -0.01f;
    assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
    c.rolling_mu = NAN;
    assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
    c = paper_cfg();
    c.traction_mu = 2.5f;
    assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
    c = physical_cfg();
    c.viscous_nm_s_rad = -0.1f;
    assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
    c.viscous_nm_s_rad = NAN;
    assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
    c = paper_cfg();
    c.variant = (agv_estimator_variant_t)7;
    assert_int_equal(agv_estimator_config_check(&c), -EINVAL);
}

static void test_normal_load(void **st)
{
    (void)st;
    const agv_estimator_config_t c = paper_cfg();
    /* (100 + 4 x 2) x 9.81 / 4 = 264.87 N; float rounding 1e-4 N. */
    assert_near(agv_estimator_wheel_normal_load_n(&c), 264.87, 1e-4);
}

static void test_paper_variant(void **st)
{
    (void)st;
    const agv_estimator_config_t c = paper_cfg();
    const float w[AGV_WHEEL_COUNT] = {1.5f, 0.5f, -1.5f, -0.5f};
    agv_wheel_torques_t t;
    agv_estimate_torques(&c, w, NULL, &t); /* current unused: NULL allowed */
    /*
     * Eq 5: tau_c = m_w W r = 2 x 0.0762 x W = 0.1524 W
     *       -> 0.2286, 0.0762, -0.2286, -0.0762
     * Eq 7: f_s = 0.05 x (100 + 8) x 9.81 = 52.974 N (whole weight per wheel)
     * Eq 6/8: tau_f = f_s r sgn(W) = 52.974 x 0.0762 = +-4.0366188
     * Eq 4: tau_d = tau_c - tau_f
     *       -> -3.8080188, -3.9604188, 3.8080188, 3.9604188
     * Tolerance 2e-6: float rounding of products of order 4 (1e-7 relative,
     * a few operations).
     */
    const double tau_c[] = {0.2286, 0.0762, -0.2286, -0.0762};
    const double tau_f[] = {4.0366188, 4.0366188, -4.0366188, -4.0366188};
    const double tau_d[] = {-3.8080188, -3.9604188, 3.8080188, 3.9604188};
    /* Margin: grip = 0.5 x 264.87 x 0.0762 = 10.091547; 1 - |tau_c| / grip. */
    const double margin[] = {0.97734738, 0.99244913, 0.97734738, 0.99244913};
    for (int i = 0; i < AGV_WHEEL_COUNT; ++i) {
        assert_near(t.tau_c_nm[i], tau_c[i], 2e-6);
        assert_near(t.tau_f_nm[i], tau_f[i], 2e-6);
        assert_near(t.tau_d_nm[i], tau_d[i], 2e-6);
        assert_near(t.traction_margin[i], margin[i], 1e-6);
    }
    assert_int_equal(t.overdrive_mask, 0);

    /* sgn(0) = 0: a wheel at rest gets no friction, as printed; any non-zero
     * speed, however tiny, gets the full f_s (the chatter the physical
     * variant's static friction avoids). */
    const float w2[AGV_WHEEL_COUNT] = {0.0f, 1e-6f, -1e-6f, -0.0f};
    agv_estimate_torques(&c, w2, NULL, &t);
    assert_true(t.tau_f_nm[0] == 0.0f && t.tau_d_nm[0] == 0.0f);
    assert_near(t.tau_f_nm[1], 4.0366188, 2e-6);
    assert_near(t.tau_f_nm[2], -4.0366188, 2e-6);
    assert_true(t.tau_f_nm[3] == 0.0f);
}

static void test_physical_variant(void **st)
{
    (void)st;
    const agv_estimator_config_t c = physical_prepared();
    const float w[AGV_WHEEL_COUNT] = {1.0f, -2.0f, 0.0f, 0.01f};
    const float i_a[AGV_WHEEL_COUNT] = {2.0f, -1.0f, 0.5f, 10.0f};
    agv_wheel_torques_t t;
    agv_estimate_torques(&c, w, i_a, &t);
    /*
     * Stateless: tau_c = Kt i (Kt = 1.27599), tau_f the friction at the
     * configured levels, tau_d = tau_c - tau_f (no inertia term).
     * F_c = mu N r = 0.05 x 264.87 x 0.0762 = 1.0091547 N m, F_s = 1.5 F_c
     * = 1.5137321, b = 0.163763, W_s = 0.5, w_rest = 0.05:
     *   W1 = 1:    f = 0.163763 + F_c (1 + 0.5/5) = 1.2738332, tau_d = 1.2781468
     *   W2 = -2:   f = -0.327526 - F_c (1 + 0.5/17) = -1.3663617, tau_d = 0.0903717
     *   W3 = 0:    at rest, |u| = 0.637995 < F_s: f = u, tau_d = 0
     *   W4 = 0.01: at rest, u = 12.7599 > F_s: f = F_s, tau_d = 11.246168
     * grip through the 45-degree roller: mu_t N r / sqrt(2) = 7.1358013 N m;
     * margin = 1 - |tau_d| / grip: 0.82088251, 0.98733545, 1, -0.57602033.
     * Tolerances: float rounding of values up to 13 (1e-7 relative).
     */
    const double tau_c[] = {2.55198, -1.27599, 0.637995, 12.7599};
    const double tau_f[] = {1.2738332, -1.3663617, 0.637995, 1.5137321};
    const double tau_d[] = {1.2781468, 0.0903717, 0.0, 11.246168};
    const double margin[] = {0.82088251, 0.98733545, 1.0, -0.57602033};
    for (int k = 0; k < AGV_WHEEL_COUNT; ++k) {
        assert_near(t.tau_c_nm[k], tau_c[k], 4e-6);
        assert_near(t.tau_f_nm[k], tau_f[k], 2e-6);
        assert_near(t.tau_d_nm[k], tau_d[k], 4e-6);
        assert_near(t.traction_n[k], tau_d[k] / 0.0762, 6e-5);
        assert_near(t.traction_margin[k], margin[k], 1e-6);
    }
    assert_true(t.tau_d_nm[2] == 0.0f); /* static friction holds it: exactly 0 */
    assert_int_equal(t.overdrive_mask, 0x08);
}

static void test_overdrive_mask(void **st)
{
    (void)st;
    /* grip = mu_t N r / sqrt(2) = 7.1358013 N m; at rest the traction is
     * what the motor torque exceeds the break-away level F_s = 1.5137321 by. */
    const agv_estimator_config_t c = physical_prepared();
    const float w[AGV_WHEEL_COUNT] = {0.0f, -2.0f, 0.0f, 0.0f};
    const float i_a[AGV_WHEEL_COUNT] = {6.80f, -9.0f, 8.00f, -7.95f};
    agv_wheel_torques_t t;
    agv_estimate_torques(&c, w, i_a, &t);
    /* W1: 8.676732 - 1.5137321 = 7.1629999 -> 1 - 7.163 / 7.1358 = -0.0038116
     * W2: -11.48391 + 1.3663617 = -10.1175483 -> -0.41785734 (a reversed
     *     torque beyond grip counts too)
     * W3: 10.20792 - 1.5137321 = 8.6941879 -> -0.21838986
     * W4: -10.1441205 + 1.5137321 = -8.6303884 -> -0.20944910 */
    assert_near(t.traction_margin[0], 1.0 - 7.1629999 / 7.1358013, 1e-6);
    assert_near(t.traction_margin[1], -0.41785734, 1e-6);
    assert_near(t.traction_margin[2], -0.21838986, 1e-6);
    assert_near(t.traction_margin[3], -0.20944910, 1e-6);
    assert_int_equal(t.overdrive_mask, 0x0F);
    /* Just inside the grip: 6.5 A -> 8.293935 - 1.5137321 = 6.7802029 */
    const float i_b[AGV_WHEEL_COUNT] = {6.5f, 0.0f, 0.0f, 0.0f};
    agv_estimate_torques(&c, w, i_b, &t);
    assert_near(t.traction_margin[0], 1.0 - 6.7802029 / 7.1358013, 1e-6);
    assert_true((t.overdrive_mask & 1u) == 0u);
}

static void test_non_finite_inputs(void **st)
{
    (void)st;
    agv_wheel_torques_t t;
    /* Physical: NaN speed on wheel 2, infinite current on wheel 3 -> those
     * wheels contribute zeros and margin 1, no flag; others unaffected
     * (wheel 4 would be over-driven and still is). */
    agv_estimator_config_t c = physical_prepared();
    const float w[AGV_WHEEL_COUNT] = {1.0f, NAN, 0.0f, 0.01f};
    const float i_a[AGV_WHEEL_COUNT] = {2.0f, 50.0f, INFINITY, 10.0f};
    agv_estimate_torques(&c, w, i_a, &t);
    for (int k = 1; k <= 2; ++k) {
        assert_true(t.tau_c_nm[k] == 0.0f && t.tau_f_nm[k] == 0.0f && t.tau_d_nm[k] == 0.0f);
        assert_true(t.traction_n[k] == 0.0f && t.traction_margin[k] == 1.0f);
    }
    assert_near(t.tau_d_nm[0], 1.2781468, 4e-6);
    assert_near(t.tau_d_nm[3], 11.246168, 4e-6);
    assert_int_equal(t.overdrive_mask, 0x08);

    /* Physical without a current array: every wheel is unknown. */
    agv_estimate_torques(&c, w, NULL, &t);
    for (int k = 0; k < AGV_WHEEL_COUNT; ++k) {
        assert_true(t.tau_d_nm[k] == 0.0f && t.traction_margin[k] == 1.0f);
    }
    assert_int_equal(t.overdrive_mask, 0);

    /* Paper: current is not an input, so a NaN current changes nothing;
     * an infinite speed zeroes that wheel. */
    c = paper_cfg();
    const float wp[AGV_WHEEL_COUNT] = {1.5f, -INFINITY, -1.5f, -0.5f};
    const float ip[AGV_WHEEL_COUNT] = {NAN, NAN, NAN, NAN};
    agv_estimate_torques(&c, wp, ip, &t);
    assert_near(t.tau_d_nm[0], -3.8080188, 2e-6);
    assert_true(t.tau_d_nm[1] == 0.0f);
    assert_near(t.tau_d_nm[3], 3.9604188, 2e-6);
}

/* Deterministic uniform in [lo, hi). */
static double uniform(uint32_t *s, double lo, double hi)
{
    *s = *s * 1664525u + 1013904223u;
    return lo + (hi - lo) * (double)(*s >> 8) / 16777216.0;
}

static void virtual_power_check(const agv_kinematics_t *kin)
{
    uint32_t seed = 2024u;
    const double a[AGV_WHEEL_COUNT][3] = {
        {1, 1, C_M}, {1, -1, C_M}, {-1, -1, C_M}, {-1, 1, C_M}};
    double worst = 0.0;
    for (int n = 0; n < 2000; ++n) {
        const double th = uniform(&seed, -PI_D, PI_D);
        const double q[3] = {uniform(&seed, -1.5, 1.5), uniform(&seed, -1.5, 1.5),
                             uniform(&seed, -1.0, 1.0)};
        float tau[AGV_WHEEL_COUNT];
        for (int i = 0; i < AGV_WHEEL_COUNT; ++i) {
            tau[i] = (float)uniform(&seed, -10.0, 10.0);
        }
        /* Independent IK in double: W = (1/r) A R(theta) q. */
        const double nu[3] = {cos(th) * q[0] + sin(th) * q[1],
                              -sin(th) * q[0] + cos(th) * q[1], q[2]};
        double p_wheels = 0.0;
        double scale = 0.0;
        for (int i = 0; i < AGV_WHEEL_COUNT; ++i) {
            const double wi = (a[i][0] * nu[0] + a[i][1] * nu[1] + a[i][2] * nu[2]) / R_M;
            p_wheels += (double)tau[i] * wi;
            scale += fabs((double)tau[i] * wi);
        }
        const agv_body_force_t f = agv_body_force(kin, (float)th, tau);
        const double p_body = (double)f.fx_n * q[0] + (double)f.fy_n * q[1] +
                              (double)f.mz_nm * q[2];
        /* Float evaluation of F (sums of 4 products, sin/cos of theta):
         * 1e-5 relative to the sum of |power terms| avoids cancellation. */
        const double rel = fabs(p_body - p_wheels) / fmax(scale, 1e-12);
        worst = fmax(worst, rel);
        assert_true(rel <= 1e-5);
    }
    print_message("virtual power: worst relative mismatch %.3g over 2000 cases\n", worst);
}

static void hand_force_cases(const agv_kinematics_t *kin)
{
    /* Tolerances: float rounding of terms of order 50-60 (1e-7 relative
     * times a few operations) -> 2e-5 absolute. */
    const float t = 2.0f;
    const float all[AGV_WHEEL_COUNT] = {t, t, t, t};
    agv_body_force_t f = agv_body_force(kin, 0.0f, all);
    /* A^T [t t t t] = [0, 0, 4 c t]: pure yaw, Ftheta = 4 c t / r
     * = 4 x -0.55 x 2 / 0.0762 = -57.742782 N m. */
    assert_near(f.fx_n, 0.0, 1e-6);
    assert_near(f.fy_n, 0.0, 1e-6);
    assert_near(f.mz_nm, -57.742782, 2e-5);
    /* A pure yaw wrench does not depend on heading. */
    f = agv_body_force(kin, 1.0f, all);
    assert_near(f.fx_n, 0.0, 1e-6);
    assert_near(f.fy_n, 0.0, 1e-6);
    assert_near(f.mz_nm, -57.742782, 2e-5);

    /* [1 1 -1 -1] N m: A^T tau = [4, 0, 0] -> Fx = 4 / 0.0762 = 52.493438 N
     * along the body x axis; at theta = 30 deg that is (cos 30, sin 30) x
     * 52.493438 = (45.460651, 26.246719) in the world frame. */
    const float fwd[AGV_WHEEL_COUNT] = {1.0f, 1.0f, -1.0f, -1.0f};
    f = agv_body_force(kin, 0.0f, fwd);
    assert_near(f.fx_n, 52.493438, 2e-5);
    assert_near(f.fy_n, 0.0, 1e-6);
    assert_near(f.mz_nm, 0.0, 1e-6);
    f = agv_body_force(kin, (float)(PI_D / 6.0), fwd);
    assert_near(f.fx_n, 45.460651, 2e-5);
    assert_near(f.fy_n, 26.246719, 2e-5);
    assert_near(f.mz_nm, 0.0, 1e-6);

    /* [1 -1 -1 1]: A^T tau = [0, 4, 0] -> body +y; at 30 deg world
     * (-sin 30, cos 30) x 52.493438 = (-26.246719, 45.460651). */
    const float left[AGV_WHEEL_COUNT] = {1.0f, -1.0f, -1.0f, 1.0f};
    f = agv_body_force(kin, (float)(PI_D / 6.0), left);
    assert_near(f.fx_n, -26.246719, 2e-5);
    assert_near(f.fy_n, 45.460651, 2e-5);
    assert_near(f.mz_nm, 0.0, 1e-6);

    /* The slip pattern [1 -1 1 -1] is in the null space of A^T: no wrench. */
    const float slip[AGV_WHEEL_COUNT] = {1.0f, -1.0f, 1.0f, -1.0f};
    f = agv_body_force(kin, 0.7f, slip);
    assert_near(f.fx_n, 0.0, 1e-6);
    assert_near(f.fy_n, 0.0, 1e-6);
    assert_near(f.mz_nm, 0.0, 1e-5);
}

static void test_body_force_hand_kin(void **st)
{
    (void)st;
    const agv_kinematics_t kin = hand_kin();
    hand_force_cases(&kin);
    virtual_power_check(&kin);
}

static void test_body_force_kin_init(void **st)
{
    (void)st;
    /* The same checks on the kinematics the firmware actually configures. */
    agv_kin_geometry_t g;
    agv_kinematics_t kin;
    agv_kin_geometry_paper(&g, 0.0762f, 0.30f, 0.25f);
    assert_int_equal(agv_kin_init(&kin, &g), 0);
    hand_force_cases(&kin);
    virtual_power_check(&kin);
}

static void test_paper_friction_opposes_motion(void **st)
{
    (void)st;
    /* With the paper's estimator, the wrench of pure friction (tau_c
     * dropped) along a pure forward motion W = (v/r)[1 1 -1 -1] must be
     * -4 f_s along X: -4 x 52.974 = -211.896 N (Eq 7 puts the whole weight
     * on every wheel). */
    const agv_estimator_config_t c = paper_cfg();
    const agv_kinematics_t kin = hand_kin();
    const float w[AGV_WHEEL_COUNT] = {6.0f, 6.0f, -6.0f, -6.0f};
    agv_wheel_torques_t t;
    agv_estimate_torques(&c, w, NULL, &t);
    float neg_tau_f[AGV_WHEEL_COUNT];
    for (int i = 0; i < AGV_WHEEL_COUNT; ++i) {
        neg_tau_f[i] = -t.tau_f_nm[i];
    }
    const agv_body_force_t f = agv_body_force(&kin, 0.0f, neg_tau_f);
    assert_near(f.fx_n, -211.896, 1e-3); /* float rounding of 4 x 52.974 */
    assert_near(f.fy_n, 0.0, 1e-5);
    assert_near(f.mz_nm, 0.0, 1e-5);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_config_check),
        cmocka_unit_test(test_normal_load),
        cmocka_unit_test(test_paper_variant),
        cmocka_unit_test(test_physical_variant),
        cmocka_unit_test(test_overdrive_mask),
        cmocka_unit_test(test_non_finite_inputs),
        cmocka_unit_test(test_body_force_hand_kin),
        cmocka_unit_test(test_body_force_kin_init),
        cmocka_unit_test(test_paper_friction_opposes_motion),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
