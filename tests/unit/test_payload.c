/*
 * The online payload estimate (agv/payload.h), through agv_estimator_step.
 *
 * Truth: a rigid four-wheel base coded here in double, by inverse dynamics.
 * The body's motion is chosen (world-frame acceleration and yaw
 * acceleration as functions of time, integrated with the midpoint rule per
 * tick); the wheels roll without slip (W = (1/r) A R(theta) q, the paper's
 * Eq 1 written out here); the traction torques are the minimum-norm set
 * whose wrench (1/r) A^T tau moves the body (M a, I_z alpha); the motor
 * torque is u = J dW/dt + b W + (rho r / 4) shape(W) + tau over each tick
 * (friction formula of docs/estimator.md coded again), and the current the
 * estimator reads is u / Kt (plus noise where a test says so). The
 * estimate must find the mass, the yaw inertia and the friction the truth
 * was built with, must not move while nothing excites it, and must follow
 * a load put on at standstill.
 */
#include "support/test_support.h"

#include <string.h>

#include "agv/estimator.h"
#include "agv/kinematics.h"

#define DT 0.001
#define R_M 0.0762
#define C_M (-(0.30 + 0.25))
#define KT 1.27599
#define J_W 0.0634064
#define MU_R 0.05
#define G 9.81
#define B_TRUE 0.163763
#define S_RATIO 1.5
#define W_S 0.5

static const double A[AGV_WHEEL_COUNT][3] = {
    {1, 1, C_M}, {1, -1, C_M}, {-1, -1, C_M}, {-1, 1, C_M}};

typedef struct {
    /* truth */
    double mass, yaw_inertia, rho, b;
    double q[3];     /* world X, Y velocity, yaw rate */
    double theta;
    double w[AGV_WHEEL_COUNT];
    float angle[AGV_WHEEL_COUNT];
    double t;
    /* the estimator */
    agv_kinematics_t kin;
    agv_estimator_config_t cfg;
    agv_estimator_state_t st;
    agv_payload_estimate_t est;
    uint64_t seed;
    double noise_a;
} base_t;

static base_t g;

static void wheel_speeds(const double q[3], double theta, double w[AGV_WHEEL_COUNT])
{
    const double c = cos(theta), s = sin(theta);
    const double nu[3] = {c * q[0] + s * q[1], -s * q[0] + c * q[1], q[2]};
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        w[i] = (A[i][0] * nu[0] + A[i][1] * nu[1] + A[i][2] * nu[2]) / R_M;
    }
}

static void base_init(base_t *b, double mass, double yaw_inertia)
{
    memset(b, 0, sizeof *b);
    b->mass = mass;
    b->yaw_inertia = yaw_inertia;
    b->rho = MU_R * G * mass; /* rolling resistance of the whole base */
    b->b = B_TRUE;
    b->seed = 77u;
    agv_kin_geometry_t geo;
    agv_kin_geometry_paper(&geo, (float)R_M, 0.30f, 0.25f);
    assert_int_equal(agv_kin_init(&b->kin, &geo), 0);
    /* The controller's prior: the default preset (100 kg body, 2 kg wheels,
     * I_z 10.637 kg m^2). */
    b->cfg = (agv_estimator_config_t){
        .variant = AGV_EST_PHYSICAL,
        .body_mass_kg = 100.0f,
        .wheel_mass_kg = 2.0f,
        .rolling_mu = (float)MU_R,
        .traction_mu = 0.5f,
        .gravity_m_s2 = (float)G,
        .wheel_radius_m = (float)R_M,
        .torque_const_nm_a = (float)KT,
        .viscous_nm_s_rad = (float)B_TRUE,
        .sign_speed_rad_s = 0.05f,
        .static_ratio = (float)S_RATIO,
        .stribeck_speed_rad_s = (float)W_S,
        .wheel_inertia_kg_m2 = (float)J_W,
        .observer_bw_rad_s = 15.0f,
        .observer_bw_yaw_rad_s = 2.0f,
        .adapt = true,
        .yaw_inertia_kg_m2 = 10.637f,
        .accel_min_m_s2 = 0.05f,
        .current_sigma_a = 0.05f,
        .standstill_mass_rate_kg = 500.0f,
    };
    assert_int_equal(agv_estimator_config_prepare(&b->cfg, &b->kin, (float)DT), 0);
}

static double gauss(uint64_t *s)
{
    *s = *s * 6364136223846793005ull + 1442695040888963407ull;
    const double u1 = ((double)(*s >> 11) + 0.5) / 9007199254740992.0;
    *s = *s * 6364136223846793005ull + 1442695040888963407ull;
    const double u2 = ((double)(*s >> 11) + 0.5) / 9007199254740992.0;
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

/* Coulomb and Stribeck part of the friction per unit of F_c (moving wheel). */
static double shape(double w)
{
    const double x = w / W_S;
    const double level = 1.0 + (S_RATIO - 1.0) / (1.0 + x * x);
    return w > 0.0 ? level : -level;
}

/* One tick with world acceleration (ax, ay) and yaw acceleration alpha,
 * held over the tick. */
static void base_tick(base_t *b, double ax, double ay, double alpha)
{
    const double q0[3] = {b->q[0], b->q[1], b->q[2]};
    const double th0 = b->theta;
    double w0[AGV_WHEEL_COUNT];
    memcpy(w0, b->w, sizeof w0);
    b->q[0] += ax * DT;
    b->q[1] += ay * DT;
    b->q[2] += alpha * DT;
    b->theta += 0.5 * (q0[2] + b->q[2]) * DT;
    wheel_speeds(b->q, b->theta, b->w);
    /* The tick's mean body wrench in the body frame (mid heading), and the
     * minimum-norm traction torques: A^T A = diag(4, 4, 4 c^2). */
    const double thm = 0.5 * (th0 + b->theta);
    const double fx = b->mass * ax, fy = b->mass * ay, mz = b->yaw_inertia * alpha;
    const double fb[3] = {cos(thm) * fx + sin(thm) * fy, -sin(thm) * fx + cos(thm) * fy, mz};
    const double coef[3] = {fb[0] / 4.0, fb[1] / 4.0, fb[2] / (4.0 * C_M * C_M)};
    float wf[AGV_WHEEL_COUNT];
    float ia[AGV_WHEEL_COUNT];
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        const double tau = R_M * (A[i][0] * coef[0] + A[i][1] * coef[1] + A[i][2] * coef[2]);
        const double wm = 0.5 * (w0[i] + b->w[i]);
        double fric = 0.0;
        if (fabs(wm) > 1e-9) {
            fric = b->b * wm + 0.25 * b->rho * R_M * shape(wm);
        }
        const double u = J_W * (b->w[i] - w0[i]) / DT + fric + tau;
        /* the estimator reads the speed at the tick and the current whose
         * torque drives the coming tick */
        wf[i] = (float)w0[i];
        ia[i] = (float)(u / KT + b->noise_a * gauss(&b->seed));
    }
    agv_wheel_torques_t out;
    static const float volts[AGV_WHEEL_COUNT] = {0.0f, 0.0f, 0.0f, 0.0f};
    agv_estimator_step(&b->st, &b->cfg, &b->kin, (float)DT, wf, ia, volts, false, b->angle,
                       agv_wrap_angle((float)th0), &out, &b->est);
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        /* the encoder's angle, exact, wrapped, after the tick */
        b->angle[i] = agv_wrap_angle(b->angle[i] + (float)(0.5 * (w0[i] + b->w[i]) * DT));
    }
    b->t += DT;
}

/* The turning scenario's speed ramp: v = v0 (1 - cos(pi t / T)) / 2 along
 * direction psi over T seconds (accelerating, or braking with v0 < 0). */
static void ramp(base_t *b, double v0, double psi, double t_ramp)
{
    const int n = (int)(t_ramp / DT + 0.5);
    for (int k = 0; k < n; k++) {
        const double t = (k + 0.5) * DT;
        const double a = v0 * M_PI / (2.0 * t_ramp) * sin(M_PI * t / t_ramp);
        base_tick(b, a * cos(psi), a * sin(psi), 0.0);
    }
}

static void hold(base_t *b, double seconds)
{
    const int n = (int)(seconds / DT + 0.5);
    for (int k = 0; k < n; k++) {
        base_tick(b, 0.0, 0.0, 0.0);
    }
}

/* 100, 300 and 600 kg bases (the controller thinks 108 kg): within 5 %
 * after the 2 s acceleration of the turning scenario, and nothing moves at
 * constant velocity. */
static void check_mass(double mass, double noise_a)
{
    base_t *b = &g;
    base_init(b, mass, 10.637 * mass / 108.0);
    b->noise_a = noise_a;
    hold(b, 0.5);
    ramp(b, 0.5, 0.0, 2.0);
    hold(b, 0.1);
    const double m_acc = b->est.mass_kg;
    print_message("moving mass %.0f kg (noise %.2f A): %.1f kg +- %.1f after the ramp\n", mass,
                  noise_a, m_acc, (double)b->est.mass_sigma_kg);
    assert_near(m_acc, mass, 0.05 * mass);
    /* Constant velocity for 5 s: no excitation, no update. */
    const float m0 = b->est.mass_kg;
    const float s0 = b->est.mass_sigma_kg;
    for (int k = 0; k < 5000; k++) {
        base_tick(b, 0.0, 0.0, 0.0);
        assert_true(b->est.mass_kg == m0);
        assert_true((b->est.flags & AGV_PAYLOAD_MASS_EXCITED) == 0u);
    }
    assert_true(b->est.mass_sigma_kg == s0);
    /* The friction at the cruise speed (what the traction needs): rolling
     * force and viscous loss together within 2 %. */
    const double w = 0.5 / R_M;
    const double truth = 0.25 * b->rho * R_M * shape(w) + b->b * w;
    const double est = 0.25 * (double)b->est.rolling_force_n * R_M * shape(w) +
                       (double)b->est.viscous_nm_s_rad * w;
    print_message("  friction at %.2f rad/s: %.4f N m (true %.4f)\n", w, est, truth);
    assert_near(est, truth, 0.02 * truth);
}

static void test_mass_100(void **st)
{
    (void)st;
    check_mass(108.0, 0.0);
}

static void test_mass_300(void **st)
{
    (void)st;
    check_mass(308.0, 0.0);
}

static void test_mass_600(void **st)
{
    (void)st;
    check_mass(608.0, 0.0);
}

static void test_mass_noisy(void **st)
{
    (void)st;
    check_mass(308.0, 0.05);
}

/* A 200 kg load put on while the base stands: followed within 3 s of the
 * next acceleration (to 5 %). */
static void test_load_change(void **st)
{
    (void)st;
    base_t *b = &g;
    base_init(b, 108.0, 10.637);
    hold(b, 0.5);
    ramp(b, 0.5, 0.0, 2.0);
    hold(b, 2.0);
    ramp(b, -0.5, 0.0, 2.0); /* to rest */
    hold(b, 0.5);
    assert_near(b->est.mass_kg, 108.0, 0.05 * 108.0);
    /* The load: mass and rolling resistance grow together. */
    b->mass += 200.0;
    b->rho = MU_R * G * b->mass;
    b->yaw_inertia += 200.0 * 0.3 * 0.3;
    hold(b, 3.0);
    assert_true((b->est.flags & AGV_PAYLOAD_STANDSTILL) != 0u);
    assert_near(b->est.mass_kg, 108.0, 0.05 * 108.0); /* nothing to see at rest */
    const double t0 = b->t;
    ramp(b, 0.5, 0.0, 2.0);
    hold(b, 1.0);
    print_message("load 200 kg: %.1f kg +- %.1f, %.1f s after the next acceleration began\n",
                  (double)b->est.mass_kg, (double)b->est.mass_sigma_kg, b->t - t0);
    assert_near(b->est.mass_kg, b->mass, 0.05 * b->mass);
}

/* Yaw inertia: a spin-up in place excites I_z (not M). */
static void test_yaw_inertia(void **st)
{
    (void)st;
    base_t *b = &g;
    base_init(b, 108.0, 14.0); /* the controller's prior is 10.637 */
    hold(b, 0.5);
    const float m0 = b->est.mass_kg;
    const int n = 2000;
    for (int k = 0; k < n; k++) {
        const double t = (k + 0.5) * DT;
        base_tick(b, 0.0, 0.0, 0.6 * M_PI / 4.0 * sin(M_PI * t / 2.0)); /* to 0.6 rad/s */
    }
    hold(b, 0.2);
    print_message("yaw inertia 14.0 kg m^2: %.2f +- %.2f; mass %.1f (not excited)\n",
                  (double)b->est.yaw_inertia_kg_m2, (double)b->est.yaw_sigma_kg_m2,
                  (double)b->est.mass_kg);
    assert_near(b->est.yaw_inertia_kg_m2, 14.0, 0.05 * 14.0);
    assert_true(b->est.mass_kg == m0); /* pure rotation: M is not updated */
}

/* Estimation off: the prior is held, whatever happens. */
static void test_adapt_off(void **st)
{
    (void)st;
    base_t *b = &g;
    base_init(b, 308.0, 20.0);
    b->cfg.adapt = false;
    assert_int_equal(agv_estimator_config_prepare(&b->cfg, &b->kin, (float)DT), 0);
    hold(b, 0.5);
    ramp(b, 0.5, 0.0, 2.0);
    assert_true(b->est.mass_kg == 108.0f);
    assert_true((b->est.flags & AGV_PAYLOAD_ADAPTING) == 0u);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_mass_100),
        cmocka_unit_test(test_mass_300),
        cmocka_unit_test(test_mass_600),
        cmocka_unit_test(test_mass_noisy),
        cmocka_unit_test(test_load_change),
        cmocka_unit_test(test_yaw_inertia),
        cmocka_unit_test(test_adapt_off),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
