/*
 * Unit tests for dead-reckoning odometry (src/odometry.c).
 *
 * Truth used: analytic paths of a constant body twist (a line, a circle of
 * radius |v|/wz about a known centre, rotation in place), and an
 * independent double-precision numerical integration (composite Simpson)
 * of the world velocity R(theta(t)) v over one step.
 */
#include "support/test_support.h"

#include <float.h>
#include <string.h>

#include "agv/odometry.h"

#define PI_D 3.14159265358979323846

/* Independent truth for one step: integrate the world velocity of a body
 * moving with constant body twist from pose p0 for dt, by Simpson's rule
 * with 2000 panels in double (error ~ (w dt)^4 / 2000^4, negligible). */
static void ref_step(double x0, double y0, double th0, double vx, double vy, double wz,
                     double dt, double *x, double *y, double *th)
{
    const int n = 2000;
    const double h = dt / n;
    double sx = 0.0, sy = 0.0;
    for (int k = 0; k <= n; k++) {
        const double t = k * h;
        const double a = th0 + wz * t;
        const double fx = cos(a) * vx - sin(a) * vy;
        const double fy = sin(a) * vx + cos(a) * vy;
        const double wgt = (k == 0 || k == n) ? 1.0 : ((k % 2) ? 4.0 : 2.0);
        sx += wgt * fx;
        sy += wgt * fy;
    }
    *x = x0 + sx * h / 3.0;
    *y = y0 + sy * h / 3.0;
    *th = th0 + wz * dt;
}

/* Angle difference reduced to (-pi, pi] in double. */
static double angle_diff(double a, double b)
{
    return remainder(a - b, 2.0 * PI_D);
}

static void test_reset_and_set(void **state)
{
    (void)state;
    agv_odometry_t o;
    memset(&o, 0x5A, sizeof o);
    agv_odom_reset(&o);
    assert_true(o.pose.x_m == 0.0f && o.pose.y_m == 0.0f && o.pose.theta_rad == 0.0f);
    assert_true(o.distance_m == 0.0f);

    o.distance_m = 12.5f;
    /* 3 pi / 2 is -pi / 2 after wrapping; distance kept */
    agv_odom_set(&o, (agv_pose_t){1.5f, -2.0f, 4.71238898f});
    assert_true(o.pose.x_m == 1.5f && o.pose.y_m == -2.0f);
    assert_near(o.pose.theta_rad, -PI_D / 2.0, 1e-6); /* float 3pi/2 rounding */
    assert_true(o.distance_m == 12.5f);
    agv_odom_set(&o, (agv_pose_t){0.0f, 0.0f, -3.14159265f}); /* -pi -> +pi */
    assert_true(o.pose.theta_rad > 3.14f);
}

static void test_straight_line(void **state)
{
    (void)state;
    agv_odometry_t o;
    agv_odom_reset(&o);
    const float th0 = 0.523598776f; /* 30 deg */
    agv_odom_set(&o, (agv_pose_t){1.0f, 2.0f, th0});
    /* body (1, 0.5) m/s for 1000 steps of 1 ms: world displacement
     * R(30 deg) (1, 0.5) = (0.616025404, 0.933012702) */
    for (int k = 0; k < 1000; k++) {
        agv_odom_update(&o, (agv_twist_t){1.0f, 0.5f, 0.0f}, 0.001f);
    }
    /* compensated sums: error stays at the ulp of the result (2.4e-7 at
     * 2.9 m) plus float rounding of dt (5e-8 relative); measured 4e-8 */
    assert_near(o.pose.x_m, 1.0 + 0.616025404, 1e-6);
    assert_near(o.pose.y_m, 2.0 + 0.933012702, 1e-6);
    assert_true(o.pose.theta_rad == th0);
    /* path length hypot(1, 0.5) * 1 s = 1.118034 m; measured 2e-8 */
    assert_near(o.distance_m, 1.11803399, 1e-6);
}

static void test_pure_rotation_stays_in_place(void **state)
{
    (void)state;
    agv_odometry_t o;
    agv_odom_reset(&o);
    agv_odom_set(&o, (agv_pose_t){0.3f, -0.7f, 0.1f});
    /* 1.3 rad/s for 10 s at 1 kHz: 13 rad = 2 turns + 0.43363 rad */
    for (int k = 0; k < 10000; k++) {
        agv_odom_update(&o, (agv_twist_t){0.0f, 0.0f, 1.3f}, 0.001f);
        assert_true(o.pose.theta_rad > -3.14159265f && o.pose.theta_rad <= 3.14159265f);
    }
    assert_true(o.pose.x_m == 0.3f && o.pose.y_m == -0.7f); /* exactly: zero velocity */
    assert_true(o.distance_m == 0.0f);
    /* compensated heading sum: measured 3e-8; 2e-6 allows the float dt
     * (13 rad * 5e-8) and the ulp of theta */
    assert_near(angle_diff((double)o.pose.theta_rad, 0.1 + 13.0), 0.0, 2e-6);
}

static void test_circle_returns_to_start(void **state)
{
    (void)state;
    /* vx = 0.5 m/s, wz = 2 pi / 10 s: a circle of radius 0.5 / wz =
     * 0.795774715 m, centred 0.795774715 m to the left of the start,
     * closed after 10 s = 10000 steps of 1 ms. */
    const double wz = 2.0 * PI_D / 10.0;
    const double rad = 0.5 / wz;
    const agv_twist_t tw = {0.5f, 0.0f, (float)wz};
    agv_odometry_t o;
    agv_odom_reset(&o);
    double max_err = 0.0;
    for (int k = 1; k <= 10000; k++) {
        agv_odom_update(&o, tw, 0.001f);
        if (k % 500 == 0) {
            /* analytic point on the circle at phase wz t */
            const double ph = wz * k * 0.001;
            const double ex = (double)o.pose.x_m - rad * sin(ph);
            const double ey = (double)o.pose.y_m - rad * (1.0 - cos(ph));
            max_err = fmax(max_err, hypot(ex, ey));
            assert_near(angle_diff((double)o.pose.theta_rad, ph), 0.0, 5e-6);
        }
    }
    /* Measured: max position error 4.1e-7 m, heading 4.9e-7 rad (float
     * rounding of dt = 0.001f and wz, 5e-8 relative, over 2 pi, plus ulp
     * of the state). Tolerance 5e-6 m / rad: 10x margin, 5 micrometres. */
    assert_near(max_err, 0.0, 5e-6);
    assert_near(o.pose.x_m, 0.0, 5e-6);
    assert_near(o.pose.y_m, 0.0, 5e-6);
    assert_near(angle_diff((double)o.pose.theta_rad, 0.0), 0.0, 5e-6);
    /* circumference 2 pi R = 0.5 m/s * 10 s = 5 m */
    assert_near(o.distance_m, 5.0, 1e-5);
}

static void test_circle_with_sideways_velocity_and_heading(void **state)
{
    (void)state;
    /* Body twist (0.3, -0.4, -0.5): the path is a circle of radius
     * |v|/|wz| = 0.5/0.5 = 1 m (clockwise); after one period 4 pi s the
     * pose returns to the start whatever the start heading. Steps of
     * 4 pi / 8000 s (1.57 ms). */
    const double period = 4.0 * PI_D;
    const float dt = (float)(period / 8000.0);
    agv_odometry_t o;
    agv_odom_reset(&o);
    agv_odom_set(&o, (agv_pose_t){-2.0f, 1.0f, 2.5f});
    for (int k = 0; k < 8000; k++) {
        agv_odom_update(&o, (agv_twist_t){0.3f, -0.4f, -0.5f}, dt);
    }
    /* dt rounding (relative 6e-8) shifts the phase by ~1e-6 rad; measured
     * 1.2e-7 m and 2.4e-7 rad. Tolerance 5e-6 as in the circle test. */
    assert_near(o.pose.x_m, -2.0, 5e-6);
    assert_near(o.pose.y_m, 1.0, 5e-6);
    assert_near(angle_diff((double)o.pose.theta_rad, 2.5), 0.0, 5e-6);
    assert_near(o.distance_m, 0.5 * period, 1e-5);
}

static void test_one_step_matches_numerical_integration(void **state)
{
    (void)state;
    /* Heading changes per step from 1e-6 rad (series branch) through the
     * branch switch at 1e-3 rad up to 3 rad, forward and reverse. */
    const double ds[] = {1e-6, 5e-4, 9.99e-4, 1.001e-3, 0.01, 0.1, 1.0, 3.0, -2e-4, -0.7};
    for (size_t n = 0; n < sizeof ds / sizeof ds[0]; n++) {
        const double dt = 0.5;
        const double wz = ds[n] / dt;
        const double vx = 0.8, vy = -0.35, x0 = 0.4, y0 = -1.1, th0 = -2.0;
        agv_odometry_t o;
        agv_odom_reset(&o);
        agv_odom_set(&o, (agv_pose_t){(float)x0, (float)y0, (float)th0});
        agv_odom_update(&o, (agv_twist_t){(float)vx, (float)vy, (float)wz}, (float)dt);
        double x, y, th;
        ref_step((double)(float)x0, (double)(float)y0, (double)(float)th0, (double)(float)vx,
                 (double)(float)vy, (double)(float)wz, (double)(float)dt, &x, &y, &th);
        /* displacement <= 0.44 m, pose <= 1.5 m: a few float ulp (1.2e-7) */
        assert_near(o.pose.x_m, x, 1e-6);
        assert_near(o.pose.y_m, y, 1e-6);
        assert_near(angle_diff((double)o.pose.theta_rad, th), 0.0, 1e-6);
    }
}

static void test_big_step_equals_many_small_steps(void **state)
{
    (void)state;
    /* For a constant twist, the exact arc makes the result independent of
     * the step size: one 2 s step = 2000 steps of 1 ms (1.6 rad turned). */
    const agv_twist_t tw = {0.3f, -0.2f, 0.8f};
    agv_odometry_t big, small;
    agv_odom_reset(&big);
    agv_odom_reset(&small);
    agv_odom_set(&big, (agv_pose_t){0.5f, 0.25f, 1.0f});
    agv_odom_set(&small, (agv_pose_t){0.5f, 0.25f, 1.0f});
    agv_odom_update(&big, tw, 2.0f);
    for (int k = 0; k < 2000; k++) {
        agv_odom_update(&small, tw, 0.001f);
    }
    /* compensated sums: measured 6e-8 m, 2.4e-7 rad; tolerance 2e-6
     * (float dt rounding 5e-8 relative over 1.6 rad, plus ulp) */
    assert_near(small.pose.x_m, big.pose.x_m, 2e-6);
    assert_near(small.pose.y_m, big.pose.y_m, 2e-6);
    assert_near(angle_diff((double)small.pose.theta_rad, (double)big.pose.theta_rad), 0.0, 2e-6);
    assert_near(small.distance_m, big.distance_m, 2e-6);
    /* and both match the analytic arc: chord of the circle */
    double x, y, th;
    ref_step(0.5, 0.25, 1.0, 0.3, -0.2, 0.8, 2.0, &x, &y, &th);
    assert_near(big.pose.x_m, x, 1e-6);
    assert_near(big.pose.y_m, y, 1e-6);
    /* a forward-Euler integrator would be off by ~0.1 m here; check the
     * test would notice: |x_euler - x| is large */
    const double xe = 0.5 + 2.0 * (cos(1.0) * 0.3 + sin(1.0) * 0.2);
    assert_true(fabs(xe - x) > 0.05);
}

static void test_theta_wraps(void **state)
{
    (void)state;
    agv_odometry_t o;
    agv_odom_reset(&o);
    /* 1 rad/s for 4 s: 4 rad wraps to 4 - 2 pi = -2.28318531 */
    for (int k = 0; k < 4; k++) {
        agv_odom_update(&o, (agv_twist_t){0.0f, 0.0f, 1.0f}, 1.0f);
    }
    assert_near(o.pose.theta_rad, 4.0 - 2.0 * PI_D, 1e-6);
    /* and the other way: -4 rad -> +2.28318531 */
    agv_odom_reset(&o);
    agv_odom_update(&o, (agv_twist_t){0.0f, 0.0f, -2.0f}, 2.0f);
    assert_near(o.pose.theta_rad, 2.0 * PI_D - 4.0, 1e-6);
    /* a big single step of many turns stays in range */
    agv_odom_update(&o, (agv_twist_t){0.0f, 0.0f, 100.0f}, 10.0f);
    assert_true(o.pose.theta_rad > -3.14159265f && o.pose.theta_rad <= 3.14159265f);
}

static void test_invalid_inputs_leave_pose(void **state)
{
    (void)state;
    agv_odometry_t o;
    agv_odom_reset(&o);
    agv_odom_set(&o, (agv_pose_t){1.0f, 2.0f, 0.5f});
    o.distance_m = 3.0f;
    agv_odometry_t before;
    memcpy(&before, &o, sizeof o);
    const agv_twist_t good = {0.5f, 0.0f, 0.1f};
    agv_odom_update(&o, good, 0.0f);
    agv_odom_update(&o, good, -0.001f);
    agv_odom_update(&o, good, NAN);
    agv_odom_update(&o, good, INFINITY);
    agv_odom_update(&o, (agv_twist_t){NAN, 0.0f, 0.0f}, 0.001f);
    agv_odom_update(&o, (agv_twist_t){0.0f, INFINITY, 0.0f}, 0.001f);
    agv_odom_update(&o, (agv_twist_t){0.0f, 0.0f, -INFINITY}, 0.001f);
    assert_memory_equal(&o, &before, sizeof o);
}

static void test_fk_to_odometry_chain(void **state)
{
    (void)state;
    /* Wheel speeds of a rigid forward + left-turn motion on the paper base
     * fed through FK and odometry give the same arc as the twist itself. */
    agv_kin_geometry_t g;
    agv_kinematics_t kin;
    agv_kin_geometry_paper(&g, 0.0762f, 0.30f, 0.25f);
    assert_int_equal(agv_kin_init(&kin, &g), 0);
    const agv_twist_t tw = {0.6f, 0.1f, 0.3f};
    float w[4];
    agv_kin_inverse(&kin, tw, w);
    agv_odometry_t o;
    agv_odom_reset(&o);
    for (int k = 0; k < 3000; k++) {
        agv_odom_update(&o, agv_kin_forward(&kin, w), 0.001f);
    }
    double x, y, th;
    ref_step(0.0, 0.0, 0.0, 0.6, 0.1, 0.3, 3.0, &x, &y, &th);
    /* the FK round trip changes the twist by ~1e-7 relative (few ulp), so
     * the 1.9 m arc moves by ~1e-6 m; 1e-5 m / rad leaves 10x margin */
    assert_near(o.pose.x_m, x, 1e-5);
    assert_near(o.pose.y_m, y, 1e-5);
    assert_near(o.pose.theta_rad, th, 1e-5);
}

static void test_far_from_origin_no_drift(void **state)
{
    (void)state;
    /* 1 mm steps added to x = 100 m (ulp 7.6e-6 m): plain float sums lose
     * 0.35 % here (0.21 m over 60 m); compensated sums keep the ulp of the
     * result (1.5e-5 m at 160 m). */
    agv_odometry_t o;
    agv_odom_reset(&o);
    agv_odom_set(&o, (agv_pose_t){100.0f, -50.0f, 0.0f});
    for (int k = 0; k < 60000; k++) {
        agv_odom_update(&o, (agv_twist_t){1.0f, 0.0f, 0.0f}, 0.001f);
    }
    /* truth: 60000 steps of (float)0.001 s at 1 m/s */
    const double travelled = 60000.0 * (double)0.001f;
    assert_near(o.pose.x_m, 100.0 + travelled, 5e-5);
    assert_true(o.pose.y_m == -50.0f);
    assert_near(o.distance_m, travelled, 5e-5);
}

static void test_one_hour_no_drift(void **state)
{
    (void)state;
    /* One hour at 1 kHz (3.6e6 steps). Truth: the exact sum of the float
     * inputs. Plain float sums end 70 m short of 3600 m and 0.08 rad off
     * in heading; compensated: ulp of the result (2.4e-4 m at 3600 m). */
    agv_odometry_t o;
    agv_odom_reset(&o);
    for (long k = 0; k < 3600000L; k++) {
        agv_odom_update(&o, (agv_twist_t){1.0f, 0.0f, 0.0f}, 0.001f);
    }
    const double travelled = 3600000.0 * (double)0.001f;
    assert_near(o.distance_m, travelled, 1e-3);
    assert_near(o.pose.x_m, travelled, 1e-3);

    agv_odom_reset(&o);
    for (long k = 0; k < 3600000L; k++) {
        agv_odom_update(&o, (agv_twist_t){0.0f, 0.0f, 0.5f}, 0.001f);
    }
    /* 1800 rad; each wrap also removes the part of 2 pi the float constant
     * misses (1.7e-7 rad per turn, 5e-5 rad over 286 turns) */
    const double turned = 3600000.0 * (double)(0.5f * 0.001f);
    assert_near(angle_diff((double)o.pose.theta_rad, turned), 0.0, 2e-6);
    assert_true(o.pose.x_m == 0.0f && o.pose.y_m == 0.0f);
}

static void test_out_of_range_theta_written_directly(void **state)
{
    (void)state;
    /* a caller writing pose.theta_rad without agv_odom_set: still wrapped */
    agv_odometry_t o;
    agv_odom_reset(&o);
    o.pose.theta_rad = 20.0f; /* 20 - 6 pi = 1.15044408 */
    agv_odom_update(&o, (agv_twist_t){0.0f, 0.0f, 0.1f}, 0.01f);
    assert_near(o.pose.theta_rad, 20.001 - 6.0 * PI_D, 2e-6);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_reset_and_set),
        cmocka_unit_test(test_straight_line),
        cmocka_unit_test(test_pure_rotation_stays_in_place),
        cmocka_unit_test(test_circle_returns_to_start),
        cmocka_unit_test(test_circle_with_sideways_velocity_and_heading),
        cmocka_unit_test(test_one_step_matches_numerical_integration),
        cmocka_unit_test(test_big_step_equals_many_small_steps),
        cmocka_unit_test(test_theta_wraps),
        cmocka_unit_test(test_invalid_inputs_leave_pose),
        cmocka_unit_test(test_fk_to_odometry_chain),
        cmocka_unit_test(test_far_from_origin_no_drift),
        cmocka_unit_test(test_one_hour_no_drift),
        cmocka_unit_test(test_out_of_range_theta_written_directly),
    };
    return cmocka_run_group_tests(tests, 0, NULL);
}
