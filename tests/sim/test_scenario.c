/*
 * Tests of sim_host/scenario/scenario.c against the closed forms of docs/model.md
 * ("Turning scenario") and independent integrations done here.
 */
#include "support/test_support.h"

#include <errno.h>
#include <string.h>

#include "scenario/scenario.h"

#define PI     3.14159265358979323846
#define PSI_45 (PI / 4.0)

static sim_scenario_t parse_ok(const char *spec)
{
    sim_scenario_t s;
    memset(&s, 0, sizeof s);
    const int r = sim_scenario_parse(spec, &s);
    if (r != 0) {
        fail_msg("sim_scenario_parse(\"%s\") = %d, want 0", spec, r);
    }
    return s;
}

/* Independent speed law, written from the spec. */
static double ref_speed(double v0, double t)
{
    if (t <= 0.0) {
        return 0.0;
    }
    return t < 2.0 ? v0 * 0.5 * (1.0 - cos(PI * t / 2.0)) : v0;
}

static double sample_v(const sim_scenario_t *s, double t)
{
    sim_scenario_sample_t o;
    assert_int_equal(sim_scenario_sample(s, t, &o), 0);
    return o.v_m_s;
}

static double sample_psi(const sim_scenario_t *s, double t)
{
    sim_scenario_sample_t o;
    assert_int_equal(sim_scenario_sample(s, t, &o), 0);
    return o.psi_rad;
}

/* ---- speed ------------------------------------------------------------------ */

static void test_speed_profile(void **state)
{
    (void)state;
    const sim_scenario_t s = parse_ok("turning");
    const double v0 = 0.5; /* the documented default */
    assert_near(s.v0_m_s, v0, 0.0);
    assert_near(sample_v(&s, 0.0), 0.0, 0.0);
    /* cos(pi/2) = 0: exactly half way at 1 s (1e-15: rounding of cos) */
    assert_near(sample_v(&s, 1.0), v0 / 2.0, 1e-15);
    /* continuity at 2 s: from the left v0 (1 + cos(pi eps/2))/2 differs from
     * v0 by v0 (pi eps / 2)^2 / 4 = 3e-13 for eps = 1e-6; tolerance 1e-12 */
    assert_near(sample_v(&s, 2.0 - 1e-6), v0, 1e-12);
    assert_near(sample_v(&s, 2.0), v0, 0.0);
    assert_near(sample_v(&s, 2.0 + 1e-6), v0, 0.0);
    /* the slope is continuous too (dv/dt(2-) = v0 pi/4 sin(pi) = 0): the
     * one-sided difference over h = 1e-4 is v0 pi^2 h / 16 = 3.1e-5 */
    const double h = 1e-4;
    assert_near((sample_v(&s, 2.0) - sample_v(&s, 2.0 - h)) / h, 0.0, 4e-5);
    for (double t = 0.0; t <= 30.0; t += 0.05) {
        assert_near(sample_v(&s, t), ref_speed(v0, t), 1e-15);
    }
}

/* ---- path direction ------------------------------------------------------------ */

static void test_psi_landmarks(void **state)
{
    (void)state;
    const sim_scenario_t l = parse_ok("turning:left");
    const sim_scenario_t r = parse_ok("turning:right");
    assert_near(l.psi_f_rad, PSI_45, 1e-15);
    assert_near(r.psi_f_rad, -PSI_45, 1e-15);
    /* u = 0, 1/2, 1: sin(2 pi u) = 0, so psi = 0, psi_f/2, psi_f; 1e-15
     * covers sin(pi) ~ 1.2e-16 */
    assert_near(sample_psi(&l, 5.0), 0.0, 0.0);
    assert_near(sample_psi(&l, 10.0), 0.0, 1e-15);
    assert_near(sample_psi(&l, 15.0), PSI_45 / 2.0, 1e-15);
    assert_near(sample_psi(&l, 20.0), PSI_45, 1e-15);
    assert_near(sample_psi(&l, 25.0), PSI_45, 0.0);
    assert_near(sample_psi(&r, 15.0), -PSI_45 / 2.0, 1e-15);
    assert_near(sample_psi(&r, 20.0), -PSI_45, 1e-15);
    /* u = 1/4: psi_f (1/4 - 1/(2 pi)) */
    assert_near(sample_psi(&l, 12.5), PSI_45 * (0.25 - 1.0 / (2.0 * PI)), 1e-15);
}

static void test_path_rate(void **state)
{
    (void)state;
    const sim_scenario_t s = parse_ok("turning:left,follow");
    sim_scenario_sample_t o;
    assert_int_equal(sim_scenario_sample(&s, 15.0, &o), 0);
    /* peak 2 psi_f / 10 s = pi/20 = 0.15708 rad/s (docs/model.md, Turning scenario: 0.157) */
    assert_near(o.psi_dot_rad_s, PI / 20.0, 1e-15);
    assert_near(o.psi_dot_rad_s, 0.1571, 1e-4);
    assert_near(o.theta_dot_rad_s, PI / 20.0, 1e-15);
    /* it is the maximum over the turn (grid 10 ms) */
    double peak = 0.0;
    double t_peak = 0.0;
    for (int i = 0; i <= 1000; i++) {
        const double t = 10.0 + 0.01 * i;
        assert_int_equal(sim_scenario_sample(&s, t, &o), 0);
        if (o.psi_dot_rad_s > peak) {
            peak = o.psi_dot_rad_s;
            t_peak = t;
        }
        assert_true(o.psi_dot_rad_s >= 0.0);
    }
    assert_near(t_peak, 15.0, 1e-9);
    /* The analytic derivative against a central difference of psi (a
     * different computation): error h^2/6 psi''' <= 1e-6 * 0.4 / 6 for
     * h = 1e-3; tolerance 1e-7. */
    const double h = 1e-3;
    for (double t = 10.5; t < 20.0; t += 0.75) {
        assert_int_equal(sim_scenario_sample(&s, t, &o), 0);
        const double num = (sample_psi(&s, t + h) - sample_psi(&s, t - h)) / (2.0 * h);
        assert_near(o.psi_dot_rad_s, num, 1e-7);
        /* heading follows the path */
        assert_near(o.theta_rad, o.psi_rad, 0.0);
    }
    /* the commanded wz is psi_dot when following, 0 when fixed */
    double vx, vy, wz;
    bool world;
    sim_scenario_twist(&s, 15.0, &vx, &vy, &wz, &world);
    assert_near(wz, PI / 20.0, 1e-15);
    assert_true(world);
    const sim_scenario_t f = parse_ok("turning:left");
    sim_scenario_twist(&f, 15.0, &vx, &vy, &wz, &world);
    assert_near(wz, 0.0, 0.0);
    assert_int_equal(sim_scenario_sample(&f, 15.0, &o), 0);
    assert_near(o.theta_rad, 0.0, 0.0);
}

static void test_curvature(void **state)
{
    (void)state;
    const sim_scenario_t s = parse_ok("turning");
    sim_scenario_sample_t o;
    /* psi_dot = psi_f (1 - cos 2 pi u)/10 vanishes at u = 0 and u = 1
     * (1 - cos(2 pi) is exactly 0 in double) */
    assert_int_equal(sim_scenario_sample(&s, 10.0, &o), 0);
    assert_near(o.curvature_1_m, 0.0, 1e-15);
    assert_int_equal(sim_scenario_sample(&s, 20.0, &o), 0);
    assert_near(o.curvature_1_m, 0.0, 1e-15);
    /* and grows smoothly from there: at u = 0.01, kappa = psi_f (1 - cos
     * 0.02 pi) / (10 v0) = 3.1e-4 1/m */
    assert_int_equal(sim_scenario_sample(&s, 10.1, &o), 0);
    assert_near(o.curvature_1_m, PSI_45 * (1.0 - cos(0.02 * PI)) / (10.0 * 0.5), 1e-15);
    /* the middle: kappa = (pi/20) / 0.5 m/s */
    assert_int_equal(sim_scenario_sample(&s, 15.0, &o), 0);
    assert_near(o.curvature_1_m, PI / 10.0, 1e-14);
    /* at rest (t = 0) curvature is defined as 0 */
    assert_int_equal(sim_scenario_sample(&s, 0.0, &o), 0);
    assert_near(o.curvature_1_m, 0.0, 0.0);
}

/* ---- world command -------------------------------------------------------------- */

static void test_command_magnitude(void **state)
{
    (void)state;
    static const char *specs[] = { "turning:left", "turning:right,follow", "turning:left,v0=0.1" };
    static const double v0s[] = { 0.5, 0.5, 0.1 };
    for (size_t k = 0; k < 3; k++) {
        const sim_scenario_t s = parse_ok(specs[k]);
        for (double t = 0.0; t <= 30.0; t += 0.037) {
            double vx, vy, wz;
            bool world;
            sim_scenario_twist(&s, t, &vx, &vy, &wz, &world);
            assert_true(world); /* TWIST_CMD frame = 1 */
            /* |q| = v: 1e-15 relative rounding of cos^2 + sin^2 */
            assert_near(hypot(vx, vy), ref_speed(v0s[k], t), 1e-15);
            /* direction is psi */
            if (ref_speed(v0s[k], t) > 0.0) {
                assert_near(atan2(vy, vx), sample_psi(&s, t), 1e-12);
            }
        }
    }
    /* left turn, fixed heading: vx > 0 and vy > 0 inside the turn (the
     * condition of the paper's W1/W3 claim); right turn: vy < 0 */
    const sim_scenario_t l = parse_ok("turning:left");
    const sim_scenario_t r = parse_ok("turning:right");
    double vx, vy, wz;
    sim_scenario_twist(&l, 15.0, &vx, &vy, &wz, NULL);
    assert_true(vx > 0.0 && vy > 0.0);
    assert_near(vx, 0.5 * cos(PSI_45 / 2.0), 1e-15);
    sim_scenario_twist(&r, 15.0, &vx, &vy, &wz, NULL);
    assert_true(vx > 0.0 && vy < 0.0);
    /* outside [0, duration]: zero, body frame */
    bool world = true;
    sim_scenario_twist(&l, 30.001, &vx, &vy, &wz, &world);
    assert_near(fabs(vx) + fabs(vy) + fabs(wz), 0.0, 0.0);
    assert_false(world);
    sim_scenario_twist(&l, -0.1, &vx, &vy, &wz, &world);
    assert_near(fabs(vx) + fabs(vy) + fabs(wz), 0.0, 0.0);
    sim_scenario_twist(NULL, 1.0, &vx, &vy, &wz, &world);
    assert_near(fabs(vx) + fabs(vy) + fabs(wz), 0.0, 0.0);
    assert_near(sim_scenario_duration(&l), 30.0, 0.0);
}

/* ---- reference path ----------------------------------------------------------------- */

/* Independent integration of the world velocity: midpoint rule with
 * h = 1e-4 s over the spec's own formulas. */
static void ref_path(double v0, double psi_f, double t_end, double *x, double *y)
{
    const double h = 1e-4;
    const int n = (int)llround(t_end / h);
    double sx = 0.0, sy = 0.0;
    for (int i = 0; i < n; i++) {
        const double t = (i + 0.5) * h;
        double psi = 0.0;
        if (t >= 20.0) {
            psi = psi_f;
        } else if (t >= 10.0) {
            const double u = (t - 10.0) / 10.0;
            psi = psi_f * (u - sin(2.0 * PI * u) / (2.0 * PI));
        }
        sx += ref_speed(v0, t) * cos(psi) * h;
        sy += ref_speed(v0, t) * sin(psi) * h;
    }
    *x = sx;
    *y = sy;
}

static void test_reference_path(void **state)
{
    (void)state;
    const sim_scenario_t s = parse_ok("turning:left");
    sim_scenario_sample_t o;
    /* straight part, closed form: the ramp covers v0 * 1 s, then 8 s at v0 */
    assert_int_equal(sim_scenario_sample(&s, 10.0, &o), 0);
    assert_near(o.x_m, 9.0 * 0.5, 1e-12);
    assert_near(o.y_m, 0.0, 0.0);
    assert_int_equal(sim_scenario_sample(&s, 2.0, &o), 0);
    assert_near(o.x_m, 0.5, 1e-12);
    /* through and after the turn against the midpoint integration; its
     * error is ~ T h^2 max|f''| / 24 < 1e-9 m, the module's Simpson error
     * is smaller still; tolerance 1e-7 m */
    static const double ts[] = { 12.0, 15.0, 17.3, 20.0, 30.0 };
    for (size_t k = 0; k < sizeof ts / sizeof ts[0]; k++) {
        double x, y;
        ref_path(0.5, PSI_45, ts[k], &x, &y);
        assert_int_equal(sim_scenario_sample(&s, ts[k], &o), 0);
        assert_near(o.x_m, x, 1e-7);
        assert_near(o.y_m, y, 1e-7);
    }
    /* after the turn the path is straight at 45 deg: 10 s at 0.5 m/s adds
     * 5 m along (cos 45, sin 45) */
    sim_scenario_sample_t a, b;
    assert_int_equal(sim_scenario_sample(&s, 20.0, &a), 0);
    assert_int_equal(sim_scenario_sample(&s, 30.0, &b), 0);
    assert_near(b.x_m - a.x_m, 5.0 * cos(PSI_45), 1e-12);
    assert_near(b.y_m - a.y_m, 5.0 * sin(PSI_45), 1e-12);
    /* the right turn is the mirror image */
    const sim_scenario_t r = parse_ok("turning:right");
    sim_scenario_sample_t m;
    assert_int_equal(sim_scenario_sample(&r, 30.0, &m), 0);
    assert_near(m.x_m, b.x_m, 1e-12);
    assert_near(m.y_m, -b.y_m, 1e-12);
    /* path derivative = commanded world velocity (central difference,
     * h = 1e-3: error ~ h^2 v psi_dot^2 / 6 < 1e-8) */
    for (double t = 10.2; t < 20.0; t += 1.3) {
        sim_scenario_sample_t p, q;
        double vx, vy;
        assert_int_equal(sim_scenario_sample(&s, t + 1e-3, &p), 0);
        assert_int_equal(sim_scenario_sample(&s, t - 1e-3, &q), 0);
        sim_scenario_twist(&s, t, &vx, &vy, NULL, NULL);
        assert_near((p.x_m - q.x_m) / 2e-3, vx, 1e-7);
        assert_near((p.y_m - q.y_m) / 2e-3, vy, 1e-7);
    }
}

/* ---- step ----------------------------------------------------------------------------- */

static void test_step(void **state)
{
    (void)state;
    const sim_scenario_t s = parse_ok("step:vx=0.3,wz=0.5,t0=0.5");
    assert_near(sim_scenario_duration(&s), 5.5, 0.0); /* t0 + 5 s */
    double vx, vy, wz;
    bool world = true;
    sim_scenario_twist(&s, 0.49, &vx, &vy, &wz, &world);
    assert_near(fabs(vx) + fabs(vy) + fabs(wz), 0.0, 0.0);
    assert_false(world);
    sim_scenario_twist(&s, 0.5, &vx, &vy, &wz, &world);
    assert_near(vx, 0.3, 0.0);
    assert_near(vy, 0.0, 0.0);
    assert_near(wz, 0.5, 0.0);
    assert_false(world); /* body frame by default */
    /* a body twist (v, w) drives a circle of radius v/w = 0.6 m: after half
     * a turn (tau = pi / w) the vehicle is a diameter to the left */
    sim_scenario_sample_t o;
    const sim_scenario_t c = parse_ok("step:vx=0.3,wz=0.5,t0=0.5,duration=10");
    assert_int_equal(sim_scenario_sample(&c, 0.5 + PI / 0.5, &o), 0);
    assert_near(o.x_m, 0.0, 1e-12);
    assert_near(o.y_m, 1.2, 1e-12);
    assert_near(o.theta_rad, PI, 1e-12);
    assert_near(o.curvature_1_m, 0.5 / 0.3, 1e-12);
    /* tiny wz: the series branch agrees with the straight line */
    const sim_scenario_t t = parse_ok("step:vx=1,vy=0.5,wz=1e-9");
    assert_int_equal(sim_scenario_sample(&t, 2.0, &o), 0);
    assert_near(o.x_m, 2.0, 1e-8);
    assert_near(o.y_m, 1.0, 1e-8);
    /* world frame: constant world velocity */
    const sim_scenario_t w = parse_ok("step:vx=0.2,vy=-0.1,wz=0.3,world,duration=4");
    sim_scenario_twist(&w, 1.0, &vx, &vy, &wz, &world);
    assert_true(world);
    assert_int_equal(sim_scenario_sample(&w, 3.0, &o), 0);
    assert_near(o.x_m, 0.6, 1e-15);
    assert_near(o.y_m, -0.3, 1e-15);
    assert_near(o.theta_rad, 0.9, 1e-15);
    assert_near(sim_scenario_duration(&w), 4.0, 0.0);
}

/* Pulsed steps: on for `on` from t0 and from every period after; the path
 * pauses while off (it is the path of the on-time). */
static void test_step_pulses(void **state)
{
    (void)state;
    const sim_scenario_t s = parse_ok("step:vx=0.5,t0=1,on=3,period=10,duration=30");
    double vx, vy, wz;
    bool world;
    const struct { double t; double vx; } at[] = {
        {0.99, 0.0}, {1.0, 0.5}, {3.99, 0.5}, {4.0, 0.0}, {10.99, 0.0}, {11.0, 0.5},
        {13.5, 0.5}, {14.01, 0.0}, {21.5, 0.5}, {29.9, 0.0},
    };
    for (size_t k = 0; k < sizeof at / sizeof at[0]; k++) {
        sim_scenario_twist(&s, at[k].t, &vx, &vy, &wz, &world);
        assert_near(vx, at[k].vx, 0.0);
    }
    sim_scenario_sample_t o;
    /* by 12 s: 3 s of the first pulse and 1 s of the second: 2 m */
    assert_int_equal(sim_scenario_sample(&s, 12.0, &o), 0);
    assert_near(o.x_m, 2.0, 1e-12);
    assert_near(o.v_m_s, 0.5, 0.0);
    /* standing between pulses: 1.5 m, no speed */
    assert_int_equal(sim_scenario_sample(&s, 7.0, &o), 0);
    assert_near(o.x_m, 1.5, 1e-12);
    assert_near(o.v_m_s, 0.0, 0.0);
    /* a single pulse (on without period) */
    const sim_scenario_t p = parse_ok("step:vx=0.2,t0=0.5,on=2,duration=6");
    assert_int_equal(sim_scenario_sample(&p, 5.0, &o), 0);
    assert_near(o.x_m, 0.4, 1e-12);
    sim_scenario_twist(&p, 2.6, &vx, &vy, &wz, &world);
    assert_near(vx, 0.0, 0.0);
    /* round trip through describe */
    char buf[160];
    const sim_scenario_t b = parse_ok(sim_scenario_describe(&s, buf, sizeof buf));
    assert_near(b.on_s, 3.0, 0.0);
    assert_near(b.period_s, 10.0, 0.0);
}

/* ---- parsing -------------------------------------------------------------------------- */

static void test_parse_accepts(void **state)
{
    (void)state;
    sim_scenario_t s = parse_ok("turning");
    assert_int_equal(s.kind, SIM_SCENARIO_TURNING);
    assert_false(s.follow_heading);
    assert_true(s.psi_f_rad > 0.0);
    s = parse_ok("turning:right,follow");
    assert_true(s.psi_f_rad < 0.0);
    assert_true(s.follow_heading);
    s = parse_ok("turning:left,v0=0.1");
    assert_near(s.v0_m_s, 0.1, 0.0);
    s = parse_ok("turning:angle=90,duration=25,fixed");
    assert_near(s.psi_f_rad, PI / 2.0, 1e-15);
    assert_near(s.duration_s, 25.0, 0.0);
    s = parse_ok("step:vx=0.3,t0=0.5");
    assert_int_equal(s.kind, SIM_SCENARIO_STEP);
    assert_near(s.vx_m_s, 0.3, 0.0);
    assert_near(s.t0_s, 0.5, 0.0);
    assert_false(s.step_world);
    /* describe() gives a spec that parses back to the same scenario */
    static const char *specs[] = { "turning:right,follow,v0=0.25", "step:vx=-0.3,vy=0.1,wz=2,t0=1,world" };
    for (size_t k = 0; k < 2; k++) {
        const sim_scenario_t a = parse_ok(specs[k]);
        char buf[200];
        sim_scenario_describe(&a, buf, sizeof buf);
        const sim_scenario_t b = parse_ok(buf);
        assert_int_equal(a.kind, b.kind);
        assert_near(a.duration_s, b.duration_s, 0.0);
        assert_near(a.v0_m_s, b.v0_m_s, 0.0);
        assert_near(a.psi_f_rad, b.psi_f_rad, 1e-12);
        assert_int_equal(a.follow_heading, b.follow_heading);
        assert_near(a.vx_m_s, b.vx_m_s, 0.0);
        assert_near(a.vy_m_s, b.vy_m_s, 0.0);
        assert_near(a.wz_rad_s, b.wz_rad_s, 0.0);
        assert_near(a.t0_s, b.t0_s, 0.0);
        assert_int_equal(a.step_world, b.step_world);
    }
}

static void test_parse_rejects(void **state)
{
    (void)state;
    static const char *bad[] = {
        "", "turn", "TURNING", "turning:", "turning:,left", "turning:left,", "turning:up",
        "turning:left,right", "turning:follow,fixed", "turning:v0", "turning:v0=", "turning:v0=abc",
        "turning:v0=0.1x", "turning:v0=-1", "turning:v0=0", "turning:v0=nan", "turning:v0=inf",
        "turning:v0=40", "turning:v0=0.1,v0=0.2", "turning:left=1", "turning:angle=200",
        "turning:duration=0", "turning:duration=4000", "turning:vx=1", "step:left",
        "step:vx=40", "step:wz=-33", "step:t0=-1", "step:t0=2,duration=1", "step:world,body",
        "step:vx=1e999", "step:t0=3599", "steps", "turning;left", "step:period=5",
        "step:on=5,period=5", "step:on=0", "turning:on=1",
    };
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        sim_scenario_t s;
        memset(&s, 0x5A, sizeof s);
        char err[160] = "";
        const int r = sim_scenario_parse_ex(bad[k], &s, err, sizeof err);
        if (r != -EINVAL) {
            fail_msg("spec \"%s\": got %d, want -EINVAL", bad[k], r);
        }
        assert_true(strlen(err) > 0u); /* a reason is given */
        /* untouched on error */
        unsigned char want[sizeof s];
        memset(want, 0x5A, sizeof want);
        assert_memory_equal(&s, want, sizeof s);
    }
    sim_scenario_t s;
    assert_int_equal(sim_scenario_parse(NULL, &s), -EINVAL);
    assert_int_equal(sim_scenario_parse("turning", NULL), -EINVAL);
    assert_int_equal(sim_scenario_sample(NULL, 1.0, NULL), -EINVAL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_speed_profile),   cmocka_unit_test(test_psi_landmarks),
        cmocka_unit_test(test_path_rate),       cmocka_unit_test(test_curvature),
        cmocka_unit_test(test_command_magnitude), cmocka_unit_test(test_reference_path),
        cmocka_unit_test(test_step),            cmocka_unit_test(test_step_pulses),            cmocka_unit_test(test_parse_accepts),
        cmocka_unit_test(test_parse_rejects),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
