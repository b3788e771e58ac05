/*
 * Unit tests for the mecanum kinematics (src/kinematics.c).
 *
 * Truth used: hand-computed wheel-speed vectors for the paper layout
 * (r = 0.0762 m, a = 0.30 m, b = 0.25 m, so c = -(a + b) = -0.55 m), the
 * paper's Eq 1 sign pattern, a double-precision least-squares solve written
 * here independently, and physical invariants (rigid wheel sets have zero
 * slip residual, FK(IK(nu)) = nu, saturation keeps the direction).
 */
#include "support/test_support.h"
#include "support/kin_closed_form.h"

#include <errno.h>
#include <float.h>
#include <string.h>

#include "agv/kinematics.h"

#define R_PAPER 0.0762f
#define A_PAPER 0.30f
#define B_PAPER 0.25f

/* Relative float accuracy of a handful of multiply-adds: a few ulp
 * (FLT_EPSILON = 1.19e-7); 1e-6 relative leaves margin. */
#define REL_TOL 1e-6

static agv_kinematics_t paper_kin(float r, float a, float b)
{
    agv_kin_geometry_t g;
    agv_kinematics_t kin;
    agv_kin_geometry_paper(&g, r, a, b);
    assert_int_equal(agv_kin_init(&kin, &g), 0);
    return kin;
}

/* xorshift32: deterministic test inputs. */
static float rand_uniform(uint32_t *s, float lo, float hi)
{
    uint32_t x = *s;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    *s = x;
    return lo + (hi - lo) * (float)((double)x / 4294967296.0);
}

static agv_twist_t rand_twist(uint32_t *s, float v_max, float w_max)
{
    agv_twist_t t = {rand_uniform(s, -v_max, v_max), rand_uniform(s, -v_max, v_max),
                     rand_uniform(s, -w_max, w_max)};
    return t;
}

static void assert_wheels(const float w[AGV_WHEEL_COUNT], double w1, double w2, double w3,
                          double w4, double tol)
{
    assert_near(w[0], w1, tol);
    assert_near(w[1], w2, tol);
    assert_near(w[2], w3, tol);
    assert_near(w[3], w4, tol);
}

/* ---- geometry and the matrix A ------------------------------------------ */

static void test_paper_geometry_fields(void **state)
{
    (void)state;
    agv_kin_geometry_t g;
    agv_kin_geometry_paper(&g, R_PAPER, A_PAPER, B_PAPER);
    assert_true(g.wheel_radius_m == R_PAPER);
    assert_true(g.half_wheelbase_m == A_PAPER);
    assert_true(g.half_track_m == B_PAPER);
    /* W1 rear-left, W2 front-left, W3 front-right, W4 rear-right. */
    const int8_t x[4] = {-1, +1, +1, -1};
    const int8_t y[4] = {+1, +1, -1, -1};
    const int8_t spin[4] = {+1, +1, -1, -1}; /* left +1, right -1 */
    for (int i = 0; i < 4; i++) {
        assert_int_equal(g.wheel[i].x_sign, x[i]);
        assert_int_equal(g.wheel[i].y_sign, y[i]);
        assert_int_equal(g.wheel[i].spin_sign, spin[i]);
    }
}

static void test_paper_a_sign_pattern(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    /* Paper Eq 1 rows [1 1 c], [1 -1 c], [-1 -1 c], [-1 1 c], c = -(a+b);
     * a + b = 0.55 rounds to within 1 ulp (6e-8) in float. */
    const double c = -0.55;
    const double expect[4][3] = {{1, 1, c}, {1, -1, c}, {-1, -1, c}, {-1, 1, c}};
    for (int i = 0; i < 4; i++) {
        for (int j = 0; j < 3; j++) {
            assert_near(kin.a_rows[i][j], expect[i][j], 1e-7);
        }
        /* the +-1 entries are exact */
        assert_true(kin.a_rows[i][0] == (float)expect[i][0]);
        assert_true(kin.a_rows[i][1] == (float)expect[i][1]);
    }
    assert_near(kin.rotation_coeff_m, -0.55, 1e-7);
    assert_true(kin.wheel_radius_m == R_PAPER);
}

/* ---- inverse kinematics, hand-computed ---------------------------------- */

/* Wheel speeds ~10 rad/s: float gives ~1e-6 absolute; 1e-5 tolerance. */
#define IK_TOL 1e-5

static void test_ik_pure_vx(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    float w[4];
    /* 0.5 m/s forward: 0.5 / 0.0762 = 6.56167979 rad/s; right wheels
     * negative because their positive spin rolls them backwards. */
    agv_kin_inverse(&kin, (agv_twist_t){0.5f, 0.0f, 0.0f}, w);
    assert_wheels(w, 6.56167979, 6.56167979, -6.56167979, -6.56167979, IK_TOL);
}

static void test_ik_pure_vy(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    float w[4];
    /* 0.3 m/s left: 0.3 / 0.0762 = 3.93700787 rad/s, pattern + - - +. */
    agv_kin_inverse(&kin, (agv_twist_t){0.0f, 0.3f, 0.0f}, w);
    assert_wheels(w, 3.93700787, -3.93700787, -3.93700787, 3.93700787, IK_TOL);
}

static void test_ik_pure_wz(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    float w[4];
    /* 1 rad/s CCW: c / r = -0.55 / 0.0762 = -7.21784777 on every wheel. */
    agv_kin_inverse(&kin, (agv_twist_t){0.0f, 0.0f, 1.0f}, w);
    assert_wheels(w, -7.21784777, -7.21784777, -7.21784777, -7.21784777, IK_TOL);
}

static void test_ik_combined(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    float w[4];
    /* vx 0.4, vy -0.2, wz 0.5 (c wz = -0.275):
     * W1 = ( 0.4 - 0.2 - 0.275)/0.0762 = -0.984251969
     * W2 = ( 0.4 + 0.2 - 0.275)/0.0762 =  4.26509186
     * W3 = (-0.4 + 0.2 - 0.275)/0.0762 = -6.2335958
     * W4 = (-0.4 - 0.2 - 0.275)/0.0762 = -11.4829396 */
    agv_kin_inverse(&kin, (agv_twist_t){0.4f, -0.2f, 0.5f}, w);
    assert_wheels(w, -0.984251969, 4.26509186, -6.2335958, -11.4829396, IK_TOL);
}

static void test_fk_closed_form_hand(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    /* W = [1, 2, 3, 4]: vx = r(1+2-3-4)/4 = -0.0762, vy = r(1-2-3+4)/4 = 0,
     * wz = r(1+2+3+4)/(4c) = 0.0762*10/(4*-0.55) = -0.346363636. */
    const float w[4] = {1.0f, 2.0f, 3.0f, 4.0f};
    const agv_twist_t a = agv_kin_forward_closed_form(&kin, w);
    const agv_twist_t p = agv_kin_forward(&kin, w);
    /* magnitudes <= 0.35: 1e-7 is a few float ulp */
    assert_near(a.vx_m_s, -0.0762, 1e-7);
    assert_near(a.vy_m_s, 0.0, 1e-7);
    assert_near(a.wz_rad_s, -0.346363636, 1e-7);
    assert_near(p.vx_m_s, -0.0762, 1e-7);
    assert_near(p.vy_m_s, 0.0, 1e-7);
    assert_near(p.wz_rad_s, -0.346363636, 1e-7);
    /* and the slip residual of this non-rigid set: (1 - 2 + 3 - 4)/4 = -0.5 */
    assert_near(agv_kin_slip_residual(&kin, w), -0.5, 1e-7);
}

/* ---- frame rotation ------------------------------------------------------ */

static void test_world_to_body_90deg(void **state)
{
    (void)state;
    const float half_pi = 1.57079633f;
    /* heading +90 deg: world +X is the body's right, i.e. body -Y. cosf of
     * the float pi/2 is -4.4e-8, hence 1e-6. */
    const agv_twist_t b = agv_twist_world_to_body((agv_twist_t){1.0f, 0.0f, 0.2f}, half_pi);
    assert_near(b.vx_m_s, 0.0, 1e-6);
    assert_near(b.vy_m_s, -1.0, 1e-6);
    assert_true(b.wz_rad_s == 0.2f);
    /* world +Y is body +X */
    const agv_twist_t b2 = agv_twist_world_to_body((agv_twist_t){0.0f, 1.0f, 0.0f}, half_pi);
    assert_near(b2.vx_m_s, 1.0, 1e-6);
    assert_near(b2.vy_m_s, 0.0, 1e-6);
    /* body +X at 90 deg moves along world +Y */
    const agv_twist_t q = agv_twist_body_to_world((agv_twist_t){1.0f, 0.0f, 0.0f}, half_pi);
    assert_near(q.vx_m_s, 0.0, 1e-6);
    assert_near(q.vy_m_s, 1.0, 1e-6);
}

static void test_world_body_round_trip(void **state)
{
    (void)state;
    uint32_t s = 12345u;
    for (int n = 0; n < 1000; n++) {
        const agv_twist_t q = rand_twist(&s, 2.0f, 3.0f);
        const float th = rand_uniform(&s, -10.0f, 10.0f);
        const agv_twist_t b = agv_twist_world_to_body(q, th);
        /* independent double rotation nu = R(theta) q (Eq 3) */
        const double c = cos((double)th), sn = sin((double)th);
        /* |v| <= 2.83 m/s: float rotation error ~ 5e-7 */
        assert_near(b.vx_m_s, c * (double)q.vx_m_s + sn * (double)q.vy_m_s, 2e-6);
        assert_near(b.vy_m_s, -sn * (double)q.vx_m_s + c * (double)q.vy_m_s, 2e-6);
        const agv_twist_t back = agv_twist_body_to_world(b, th);
        assert_near(back.vx_m_s, q.vx_m_s, 2e-6);
        assert_near(back.vy_m_s, q.vy_m_s, 2e-6);
        assert_true(back.wz_rad_s == q.wz_rad_s);
        /* speed is invariant under rotation */
        assert_near(hypot((double)b.vx_m_s, (double)b.vy_m_s),
                    hypot((double)q.vx_m_s, (double)q.vy_m_s), 2e-6);
    }
}

/* ---- forward kinematics on several geometries -------------------------- */

/* Paper layout renumbered FL, FR, RR, RL with spin +1 on every wheel
 * (e.g. both sides' encoders wired so that positive = forward). */
static agv_kin_geometry_t renumbered_geometry(void)
{
    agv_kin_geometry_t g = {.wheel_radius_m = 0.05f, .half_wheelbase_m = 0.2f,
                            .half_track_m = 0.35f};
    /* X-configuration rollers: h = -x_sign * y_sign (as in the paper). */
    const int8_t xs[4] = {+1, +1, -1, -1};
    const int8_t ys[4] = {+1, -1, -1, +1};
    for (int i = 0; i < 4; i++) {
        g.wheel[i] = (agv_wheel_geometry_t){xs[i], ys[i], (int8_t)(-xs[i] * ys[i]), +1};
    }
    return g;
}

/* Double least squares nu = r (A^T A)^-1 A^T W, with A built here from the
 * geometry definition and the 3x3 system solved by Cramer's rule. */
static void ref_forward(const agv_kin_geometry_t *g, const float w[4], double nu[3])
{
    double a[4][3];
    for (int i = 0; i < 4; i++) {
        const double x = g->wheel[i].x_sign * (double)g->half_wheelbase_m;
        const double y = g->wheel[i].y_sign * (double)g->half_track_m;
        const double h = g->wheel[i].roller_sign;
        const double sp = g->wheel[i].spin_sign;
        a[i][0] = sp;
        a[i][1] = sp * h;
        a[i][2] = sp * (h * x - y);
    }
    double m[3][3] = {{0}}, rhs[3] = {0};
    for (int p = 0; p < 3; p++) {
        for (int i = 0; i < 4; i++) {
            rhs[p] += a[i][p] * (double)w[i];
            for (int q = 0; q < 3; q++) {
                m[p][q] += a[i][p] * a[i][q];
            }
        }
    }
    const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                       m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                       m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    for (int col = 0; col < 3; col++) {
        double mc[3][3];
        memcpy(mc, m, sizeof mc);
        for (int p = 0; p < 3; p++) {
            mc[p][col] = rhs[p];
        }
        const double dc = mc[0][0] * (mc[1][1] * mc[2][2] - mc[1][2] * mc[2][1]) -
                          mc[0][1] * (mc[1][0] * mc[2][2] - mc[1][2] * mc[2][0]) +
                          mc[0][2] * (mc[1][0] * mc[2][1] - mc[1][1] * mc[2][0]);
        nu[col] = (double)g->wheel_radius_m * dc / det;
    }
}

/* Float error of FK: each output is a 4-term sum of r * fk * W, so a few
 * ulp of the largest term. Bound: 1e-6 absolute plus 1e-6 relative to the
 * largest |W| times the FK gain (the gain is 1/|c| times larger for wz, 20x
 * for the reversed-roller layout with c = 0.05 m). */
static double fk_tol(const agv_kinematics_t *kin, int row, const float w[4])
{
    double g = 0.0;
    for (int i = 0; i < 4; i++) {
        g += fabs((double)kin->fk_rows[row][i] * (double)w[i]);
    }
    return 1e-6 + 1e-6 * g;
}

static void check_geometry_round_trip(const agv_kin_geometry_t *g, uint32_t seed)
{
    agv_kinematics_t kin;
    assert_int_equal(agv_kin_init(&kin, g), 0);
    uint32_t s = seed;
    for (int n = 0; n < 2000; n++) {
        const agv_twist_t nu = rand_twist(&s, 1.5f, 2.0f);
        float w[4];
        agv_kin_inverse(&kin, nu, w);
        const agv_twist_t back = agv_kin_forward(&kin, w);
        assert_near(back.vx_m_s, nu.vx_m_s, fk_tol(&kin, 0, w));
        assert_near(back.vy_m_s, nu.vy_m_s, fk_tol(&kin, 1, w));
        assert_near(back.wz_rad_s, nu.wz_rad_s, fk_tol(&kin, 2, w));

        /* arbitrary (non-rigid) wheel speeds: pseudoinverse = closed form =
         * independent double least squares */
        float wr[4];
        for (int i = 0; i < 4; i++) {
            wr[i] = rand_uniform(&s, -20.0f, 20.0f);
        }
        const agv_twist_t p = agv_kin_forward(&kin, wr);
        const agv_twist_t c = agv_kin_forward_closed_form(&kin, wr);
        double ref[3];
        ref_forward(g, wr, ref);
        assert_near(p.vx_m_s, ref[0], fk_tol(&kin, 0, wr));
        assert_near(p.vy_m_s, ref[1], fk_tol(&kin, 1, wr));
        assert_near(p.wz_rad_s, ref[2], fk_tol(&kin, 2, wr));
        assert_near(c.vx_m_s, ref[0], fk_tol(&kin, 0, wr));
        assert_near(c.vy_m_s, ref[1], fk_tol(&kin, 1, wr));
        assert_near(c.wz_rad_s, ref[2], fk_tol(&kin, 2, wr));
    }
}

static void test_fk_ik_round_trip_paper(void **state)
{
    (void)state;
    agv_kin_geometry_t g;
    agv_kin_geometry_paper(&g, R_PAPER, A_PAPER, B_PAPER);
    check_geometry_round_trip(&g, 1u);
}

static void test_fk_ik_round_trip_renumbered_spin_plus(void **state)
{
    (void)state;
    const agv_kin_geometry_t g = renumbered_geometry();
    agv_kinematics_t kin;
    assert_int_equal(agv_kin_init(&kin, &g), 0);
    /* FL wheel (h = -1, x = a, y = b): row [1, -1, -(a + b)] = [1, -1, -0.55];
     * FR (h = +1, y = -b): [1, 1, a + b]. */
    assert_near(kin.a_rows[0][0], 1.0, 0.0);
    assert_near(kin.a_rows[0][1], -1.0, 0.0);
    assert_near(kin.a_rows[0][2], -0.55, 1e-7);
    assert_near(kin.a_rows[1][1], 1.0, 0.0);
    assert_near(kin.a_rows[1][2], 0.55, 1e-7);
    assert_near(kin.rotation_coeff_m, -0.55, 1e-7);
    /* pure forward motion drives every wheel forward with spin +1 */
    float w[4];
    agv_kin_inverse(&kin, (agv_twist_t){0.1f, 0.0f, 0.0f}, w);
    assert_wheels(w, 2.0, 2.0, 2.0, 2.0, 1e-6); /* 0.1 / 0.05 */
    check_geometry_round_trip(&g, 2u);
}

static void test_fk_ik_round_trip_square(void **state)
{
    (void)state;
    agv_kin_geometry_t g;
    agv_kin_geometry_paper(&g, 0.1f, 0.3f, 0.3f); /* X-configuration, a = b */
    check_geometry_round_trip(&g, 3u);
    agv_kinematics_t kin;
    assert_int_equal(agv_kin_init(&kin, &g), 0);
    assert_near(kin.rotation_coeff_m, -0.6, 1e-7);
}

/* Reversed roller handedness on a non-square base is still full rank (lever
 * |a - b|); the round trip must hold there too. */
static void test_fk_ik_round_trip_reversed_rollers_nonsquare(void **state)
{
    (void)state;
    agv_kin_geometry_t g;
    agv_kin_geometry_paper(&g, R_PAPER, A_PAPER, B_PAPER);
    for (int i = 0; i < 4; i++) {
        g.wheel[i].roller_sign = (int8_t)(-g.wheel[i].roller_sign);
    }
    agv_kinematics_t kin;
    assert_int_equal(agv_kin_init(&kin, &g), 0);
    /* W1 rear-left, h = -1: lever = -x - y = 0.30 - 0.25 = 0.05 m */
    assert_near(kin.rotation_coeff_m, 0.05, 1e-7);
    check_geometry_round_trip(&g, 4u);
}

static void test_fk_rows_paper_values(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    /* r A^+ = (r/4) [[1 1 -1 -1], [1 -1 -1 1], [1/c 1/c 1/c 1/c]]:
     * r/4 = 0.01905, r/(4c) = -0.0346363636 */
    const double e[3][4] = {{0.01905, 0.01905, -0.01905, -0.01905},
                            {0.01905, -0.01905, -0.01905, 0.01905},
                            {-0.0346363636, -0.0346363636, -0.0346363636, -0.0346363636}};
    for (int p = 0; p < 3; p++) {
        for (int i = 0; i < 4; i++) {
            assert_near(kin.fk_rows[p][i], e[p][i], 1e-8); /* ~3 ulp at 0.035 */
        }
    }
}

/* ---- slip residual ------------------------------------------------------ */

static void test_slip_zero_for_rigid(void **state)
{
    (void)state;
    /* independent of theta, r and c: several geometries, world commands
     * rotated by random headings */
    const float rs[3] = {0.0762f, 0.03f, 0.2f};
    const float as[3] = {0.30f, 0.10f, 1.2f};
    const float bs[3] = {0.25f, 0.40f, 0.7f};
    uint32_t s = 99u;
    for (int gidx = 0; gidx < 3; gidx++) {
        const agv_kinematics_t kin = paper_kin(rs[gidx], as[gidx], bs[gidx]);
        for (int n = 0; n < 500; n++) {
            const agv_twist_t q = rand_twist(&s, 2.0f, 2.0f);
            const float th = rand_uniform(&s, -3.2f, 3.2f);
            float w[4];
            agv_kin_inverse(&kin, agv_twist_world_to_body(q, th), w);
            double wmax = 0.0;
            for (int i = 0; i < 4; i++) {
                wmax = fmax(wmax, fabs((double)w[i]));
            }
            /* residual is a sum of 4 rounded speeds: few ulp of max|W| */
            assert_near(agv_kin_slip_residual(&kin, w), 0.0, 4e-7 * wmax + 1e-9);
        }
    }
}

static void test_slip_single_wheel_perturbation(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    /* s = (W1 - W2 + W3 - W4)/4: a perturbation d on wheel i gives +-d/4 */
    const double sign[4] = {+1, -1, +1, -1};
    const float d = 0.8f;
    uint32_t s = 7u;
    for (int n = 0; n < 50; n++) {
        float w[4];
        agv_kin_inverse(&kin, rand_twist(&s, 1.0f, 1.0f), w);
        for (int i = 0; i < 4; i++) {
            float wp[4];
            memcpy(wp, w, sizeof wp);
            wp[i] += d;
            /* speeds <= ~30 rad/s: a few ulp is ~1e-5 */
            assert_near(agv_kin_slip_residual(&kin, wp), sign[i] * (double)d / 4.0, 1e-5);
        }
    }
    /* slip_dir and slip_norm for the paper layout */
    for (int i = 0; i < 4; i++) {
        assert_near(kin.slip_dir[i], sign[i], 0.0);
    }
    assert_near(kin.slip_norm, 0.25, 0.0);
}

static void test_slip_dir_general_properties(void **state)
{
    (void)state;
    const agv_kin_geometry_t g = renumbered_geometry();
    agv_kinematics_t kin;
    assert_int_equal(agv_kin_init(&kin, &g), 0);
    /* null vector of A^T, max |n_i| = 1, n_1 > 0 */
    double nmax = 0.0, nn = 0.0;
    for (int j = 0; j < 3; j++) {
        double dot = 0.0;
        for (int i = 0; i < 4; i++) {
            dot += (double)kin.a_rows[i][j] * (double)kin.slip_dir[i];
        }
        assert_near(dot, 0.0, 1e-6);
    }
    for (int i = 0; i < 4; i++) {
        nmax = fmax(nmax, fabs((double)kin.slip_dir[i]));
        nn += (double)kin.slip_dir[i] * (double)kin.slip_dir[i];
    }
    assert_near(nmax, 1.0, 1e-7);
    assert_true(kin.slip_dir[0] > 0.0f);
    assert_near(kin.slip_norm, 1.0 / nn, 1e-7);
    /* the FK residual vector W - IK(FK(W)) is s * n (least squares) */
    const float w[4] = {3.0f, -1.0f, 4.0f, 1.5f};
    float wfit[4];
    agv_kin_inverse(&kin, agv_kin_forward(&kin, w), wfit);
    const float sres = agv_kin_slip_residual(&kin, w);
    for (int i = 0; i < 4; i++) {
        assert_near((double)w[i] - (double)wfit[i], (double)sres * (double)kin.slip_dir[i], 1e-5);
    }
}

/* ---- validation ---------------------------------------------------------- */

static void expect_reject(const agv_kin_geometry_t *g)
{
    agv_kinematics_t kin;
    memset(&kin, 0xA5, sizeof kin);
    agv_kinematics_t before;
    memcpy(&before, &kin, sizeof kin);
    assert_int_equal(agv_kin_init(&kin, g), -EINVAL);
    assert_memory_equal(&kin, &before, sizeof kin); /* kin untouched */
}

static void test_init_rejects_o_configuration(void **state)
{
    (void)state;
    /* Square base with reversed rollers: h x - y = 0 on every wheel, so
     * the base cannot rotate and A has rank 2. */
    agv_kin_geometry_t g;
    agv_kin_geometry_paper(&g, 0.1f, 0.3f, 0.3f);
    for (int i = 0; i < 4; i++) {
        g.wheel[i].roller_sign = (int8_t)(-g.wheel[i].roller_sign);
    }
    expect_reject(&g);
    /* nearly square (lever 1e-7 m, far below 1e-3 (a + b)) */
    g.half_track_m = 0.3000001f;
    expect_reject(&g);
}

static void test_init_rejects_mixed_rollers(void **state)
{
    (void)state;
    /* one wheel's rollers reversed: A^T A not diagonal -> closed form FK
     * invalid, rejected */
    agv_kin_geometry_t g;
    agv_kin_geometry_paper(&g, R_PAPER, A_PAPER, B_PAPER);
    g.wheel[2].roller_sign = (int8_t)(-g.wheel[2].roller_sign);
    expect_reject(&g);
}

static void test_init_rejects_corners(void **state)
{
    (void)state;
    agv_kin_geometry_t g;
    agv_kin_geometry_paper(&g, R_PAPER, A_PAPER, B_PAPER);
    g.wheel[3].x_sign = +1; /* W4 moved onto W3's front-right corner */
    expect_reject(&g);
    agv_kin_geometry_paper(&g, R_PAPER, A_PAPER, B_PAPER);
    g.wheel[1] = g.wheel[0]; /* duplicate rear-left */
    expect_reject(&g);
}

static void test_init_rejects_lengths(void **state)
{
    (void)state;
    const float bad[5] = {0.0f, -0.1f, NAN, INFINITY, -0.0f};
    for (int k = 0; k < 5; k++) {
        agv_kin_geometry_t g;
        agv_kin_geometry_paper(&g, bad[k], A_PAPER, B_PAPER);
        expect_reject(&g);
        agv_kin_geometry_paper(&g, R_PAPER, bad[k], B_PAPER);
        expect_reject(&g);
        agv_kin_geometry_paper(&g, R_PAPER, A_PAPER, bad[k]);
        expect_reject(&g);
    }
}

static void test_init_rejects_signs(void **state)
{
    (void)state;
    const int8_t bad[3] = {0, 2, -2};
    for (int k = 0; k < 3; k++) {
        for (int field = 0; field < 4; field++) {
            agv_kin_geometry_t g;
            agv_kin_geometry_paper(&g, R_PAPER, A_PAPER, B_PAPER);
            int8_t *f = field == 0   ? &g.wheel[1].x_sign
                        : field == 1 ? &g.wheel[1].y_sign
                        : field == 2 ? &g.wheel[1].roller_sign
                                     : &g.wheel[1].spin_sign;
            *f = bad[k];
            expect_reject(&g);
        }
    }
}

static void test_init_rejects_null(void **state)
{
    (void)state;
    agv_kin_geometry_t g;
    agv_kinematics_t kin;
    agv_kin_geometry_paper(&g, R_PAPER, A_PAPER, B_PAPER);
    assert_int_equal(agv_kin_init(NULL, &g), -EINVAL);
    assert_int_equal(agv_kin_init(&kin, NULL), -EINVAL);
}

/* ---- saturation ---------------------------------------------------------- */

static double ref_max_wheel(const agv_kinematics_t *kin, agv_twist_t t)
{
    /* paper layout written out: |vx +- vy + c wz| / r */
    (void)kin;
    const double c = -0.55, r = 0.0762;
    const double vx = t.vx_m_s, vy = t.vy_m_s, wz = t.wz_rad_s;
    const double w[4] = {vx + vy + c * wz, vx - vy + c * wz, -vx - vy + c * wz, -vx + vy + c * wz};
    double m = 0.0;
    for (int i = 0; i < 4; i++) {
        m = fmax(m, fabs(w[i]) / r);
    }
    return m;
}

static void test_saturate_keeps_direction(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    const float limit = 12.5f;
    uint32_t s = 4242u;
    int limited_count = 0;
    for (int n = 0; n < 2000; n++) {
        const agv_twist_t in = rand_twist(&s, 1.5f, 3.0f);
        agv_twist_t out = in;
        float w[4];
        bool limited = false;
        const float f = agv_kin_saturate(&kin, &out, limit, w, &limited);
        const double m_in = ref_max_wheel(&kin, in);
        if (m_in > (double)limit) {
            limited_count++;
            assert_true(limited);
            /* factor = limit / max|W| (independent double max) */
            assert_near(f, (double)limit / m_in, 1e-6);
            /* max|W| of the result is the limit, never above it */
            assert_near(ref_max_wheel(&kin, out), limit, 2e-5);
            double wm = 0.0;
            for (int i = 0; i < 4; i++) {
                wm = fmax(wm, fabs((double)w[i]));
            }
            assert_true(wm <= (double)limit);
            assert_near(wm, limit, 2e-5);
        } else {
            assert_false(limited);
            assert_true(f == 1.0f);
            assert_true(out.vx_m_s == in.vx_m_s && out.vy_m_s == in.vy_m_s &&
                        out.wz_rad_s == in.wz_rad_s);
        }
        /* direction kept: 3D cross product of in and out ~ 0, same sense,
         * every component scaled by the same factor */
        const double ix = in.vx_m_s, iy = in.vy_m_s, iz = in.wz_rad_s;
        const double ox = out.vx_m_s, oy = out.vy_m_s, oz = out.wz_rad_s;
        const double cx = iy * oz - iz * oy, cy = iz * ox - ix * oz, cz = ix * oy - iy * ox;
        assert_near(sqrt(cx * cx + cy * cy + cz * cz), 0.0, 1e-5);
        assert_true(ix * ox + iy * oy + iz * oz >= 0.0);
        assert_near(ox, (double)f * ix, 1e-6);
        assert_near(oy, (double)f * iy, 1e-6);
        assert_near(oz, (double)f * iz, 1e-6);
        /* reported wheel speeds are those of the result */
        float wo[4];
        agv_kin_inverse(&kin, out, wo);
        for (int i = 0; i < 4; i++) {
            assert_near(w[i], wo[i], 2e-5);
        }
    }
    assert_true(limited_count > 500); /* the sample exercises both branches */
    assert_true(limited_count < 1990);
}

static void test_saturate_inside_unchanged(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    /* 0.5 m/s forward is 6.56 rad/s per wheel, inside 12.5 */
    agv_twist_t t = {0.5f, 0.0f, 0.0f};
    float w[4];
    bool limited = true;
    assert_true(agv_kin_saturate(&kin, &t, 12.5f, w, &limited) == 1.0f);
    assert_false(limited);
    assert_true(t.vx_m_s == 0.5f && t.vy_m_s == 0.0f && t.wz_rad_s == 0.0f);
    assert_wheels(w, 6.56167979, 6.56167979, -6.56167979, -6.56167979, IK_TOL);
    /* exactly at the limit: not limited */
    agv_twist_t z = {0.0f, 0.0f, 0.0f};
    assert_true(agv_kin_saturate(&kin, &z, 12.5f, NULL, NULL) == 1.0f);
}

static void test_saturate_hand_case(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    /* 2 m/s forward: 26.2467192 rad/s per wheel; limit 13.12335958 halves it */
    agv_twist_t t = {2.0f, 0.0f, 0.0f};
    float w[4];
    bool limited = false;
    const float f = agv_kin_saturate(&kin, &t, 13.12335958f, w, &limited);
    assert_true(limited);
    assert_near(f, 0.5, 1e-6);
    assert_near(t.vx_m_s, 1.0, 2e-6);
    assert_wheels(w, 13.1233596, 13.1233596, -13.1233596, -13.1233596, 2e-5);
}

static void test_saturate_fail_safe(void **state)
{
    (void)state;
    const agv_kinematics_t kin = paper_kin(R_PAPER, A_PAPER, B_PAPER);
    const float bad_limits[5] = {0.0f, -1.0f, NAN, INFINITY, -INFINITY};
    for (int k = 0; k < 5; k++) {
        agv_twist_t t = {0.1f, 0.1f, 0.1f};
        float w[4] = {1, 1, 1, 1};
        bool limited = false;
        assert_true(agv_kin_saturate(&kin, &t, bad_limits[k], w, &limited) == 0.0f);
        assert_true(limited);
        assert_true(t.vx_m_s == 0.0f && t.vy_m_s == 0.0f && t.wz_rad_s == 0.0f);
        assert_wheels(w, 0, 0, 0, 0, 0);
    }
    const agv_twist_t bad_twists[4] = {
        {NAN, 0, 0}, {0, INFINITY, 0}, {0, 0, -INFINITY}, {FLT_MAX, FLT_MAX, 0} /* W overflows */};
    for (int k = 0; k < 4; k++) {
        agv_twist_t t = bad_twists[k];
        float w[4] = {1, 1, 1, 1};
        bool limited = false;
        assert_true(agv_kin_saturate(&kin, &t, 12.5f, w, &limited) == 0.0f);
        assert_true(limited);
        assert_true(t.vx_m_s == 0.0f && t.vy_m_s == 0.0f && t.wz_rad_s == 0.0f);
        assert_wheels(w, 0, 0, 0, 0, 0);
    }
}

/* ---- twist ramp ---------------------------------------------------------- */

/* Runs the ramp to the target; checks per-step limits, direction and no
 * overshoot; returns the number of steps. */
static int run_ramp(agv_twist_t start, agv_twist_t target, agv_accel_limits_t lim, float dt,
                    int max_steps)
{
    agv_twist_t cur = start;
    const double d0[3] = {(double)target.vx_m_s - (double)start.vx_m_s,
                          (double)target.vy_m_s - (double)start.vy_m_s,
                          (double)target.wz_rad_s - (double)start.wz_rad_s};
    const double s0[3] = {start.vx_m_s, start.vy_m_s, start.wz_rad_s};
    const double lims[3] = {lim.ax_m_s2, lim.ay_m_s2, lim.alpha_rad_s2};
    int steps = 0;
    bool active = true;
    while (active && steps < max_steps) {
        const agv_twist_t prev = cur;
        active = agv_twist_ramp(&cur, target, &lim, dt);
        steps++;
        const double step[3] = {(double)cur.vx_m_s - (double)prev.vx_m_s,
                                (double)cur.vy_m_s - (double)prev.vy_m_s,
                                (double)cur.wz_rad_s - (double)prev.wz_rad_s};
        const double prog[3] = {(double)cur.vx_m_s - (double)start.vx_m_s,
                                (double)cur.vy_m_s - (double)start.vy_m_s,
                                (double)cur.wz_rad_s - (double)start.wz_rad_s};
        for (int j = 0; j < 3; j++) {
            if (lims[j] > 0.0) {
                /* allowed step plus the documented snap slack (1e-4 of
                 * the step or 64 ulp of the speed) */
                const double speed = fmax(fabs(s0[j]), fabs(s0[j] + d0[j]));
                assert_true(fabs(step[j]) <= lims[j] * (double)dt * (1.0 + 1e-4) +
                                                 64.0 * (double)FLT_EPSILON * speed);
            }
            /* no overshoot: progress stays between 0 and the full change */
            assert_true(prog[j] * d0[j] >= -1e-12);
            assert_true(fabs(prog[j]) <= fabs(d0[j]) + 1e-6);
        }
        /* direction kept: progress parallel to the total change */
        const double cx = prog[1] * d0[2] - prog[2] * d0[1];
        const double cy = prog[2] * d0[0] - prog[0] * d0[2];
        const double cz = prog[0] * d0[1] - prog[1] * d0[0];
        assert_near(sqrt(cx * cx + cy * cy + cz * cz), 0.0, 1e-5);
    }
    assert_false(active);
    /* reached exactly */
    assert_true(cur.vx_m_s == target.vx_m_s && cur.vy_m_s == target.vy_m_s &&
                cur.wz_rad_s == target.wz_rad_s);
    return steps;
}

static void test_ramp_diagonal(void **state)
{
    (void)state;
    const agv_accel_limits_t lim = {1.0f, 1.0f, 2.0f};
    /* 1.05 m/s on both axes at 1 m/s^2, dt 0.1 s: step 0.1, ceil(10.5) = 11 */
    const agv_twist_t target = {1.05f, 1.05f, 0.0f};
    agv_twist_t cur = {0, 0, 0};
    assert_true(agv_twist_ramp(&cur, target, &lim, 0.1f));
    assert_true(cur.vx_m_s == cur.vy_m_s); /* along the diagonal */
    assert_near(cur.vx_m_s, 0.1, 1e-7);
    assert_int_equal(run_ramp((agv_twist_t){0, 0, 0}, target, lim, 0.1f, 100), 11);
}

static void test_ramp_step_counts(void **state)
{
    (void)state;
    /* unequal axes: vy = 2 at 1 m/s^2 dominates (20 steps of 0.1 s), vx
     * and wz follow in proportion */
    assert_int_equal(run_ramp((agv_twist_t){0, 0, 0}, (agv_twist_t){1.0f, 2.0f, 0.5f},
                              (agv_accel_limits_t){1.0f, 1.0f, 1.0f}, 0.1f, 100),
                     20);
    /* wz dominates: 3 rad/s at 2 rad/s^2, dt 0.01: ceil(150) = 150 */
    assert_int_equal(run_ramp((agv_twist_t){0, 0, 0}, (agv_twist_t){0.2f, -0.1f, 3.0f},
                              (agv_accel_limits_t){1.0f, 1.0f, 2.0f}, 0.01f, 1000),
                     150);
    /* deceleration to standstill: 1.5 m/s at 1.5 m/s^2, dt 1 ms: 1000 */
    assert_int_equal(run_ramp((agv_twist_t){1.5f, 0.0f, 0.0f}, (agv_twist_t){0, 0, 0},
                              (agv_accel_limits_t){1.5f, 1.5f, 3.0f}, 0.001f, 2000),
                     1000);
    /* non-integer ratio: 0.37 / 0.05 = 7.4 -> 8 */
    assert_int_equal(run_ramp((agv_twist_t){0.1f, 0, 0}, (agv_twist_t){0.47f, 0, 0},
                              (agv_accel_limits_t){0.5f, 0.5f, 0.5f}, 0.1f, 100),
                     8);
}

static void test_ramp_unlimited_axes(void **state)
{
    (void)state;
    /* vx unlimited (0), vy limited: the whole change is still scaled so the
     * direction is kept; vy needs ceil(1 / 0.1) = 10 steps */
    assert_int_equal(run_ramp((agv_twist_t){0, 0, 0}, (agv_twist_t){5.0f, 1.0f, 0.0f},
                              (agv_accel_limits_t){0.0f, 1.0f, -1.0f}, 0.1f, 100),
                     10);
    /* all unlimited: one step, not limiting */
    agv_twist_t cur = {0, 0, 0};
    const agv_accel_limits_t none = {0.0f, -2.0f, 0.0f};
    assert_false(agv_twist_ramp(&cur, (agv_twist_t){3.0f, -2.0f, 1.0f}, &none, 0.001f));
    assert_true(cur.vx_m_s == 3.0f && cur.vy_m_s == -2.0f && cur.wz_rad_s == 1.0f);
}

static void test_ramp_invalid_inputs_hold(void **state)
{
    (void)state;
    const agv_accel_limits_t lim = {1.0f, 1.0f, 1.0f};
    agv_twist_t cur = {0.2f, 0.1f, 0.0f};
    assert_true(agv_twist_ramp(&cur, (agv_twist_t){NAN, 0, 0}, &lim, 0.01f));
    assert_true(cur.vx_m_s == 0.2f && cur.vy_m_s == 0.1f && cur.wz_rad_s == 0.0f);
    assert_true(agv_twist_ramp(&cur, (agv_twist_t){1, 0, 0}, &lim, 0.0f));
    assert_true(agv_twist_ramp(&cur, (agv_twist_t){1, 0, 0}, &lim, -0.01f));
    assert_true(agv_twist_ramp(&cur, (agv_twist_t){1, 0, 0}, &lim, NAN));
    assert_true(cur.vx_m_s == 0.2f && cur.vy_m_s == 0.1f && cur.wz_rad_s == 0.0f);
    /* at the target already: not limiting */
    assert_false(agv_twist_ramp(&cur, cur, &lim, 0.01f));
}

/* ---- angle wrapping ------------------------------------------------------ */

static void test_wrap_angle_values(void **state)
{
    (void)state;
    const float pi_f = 3.14159265f;
    assert_true(agv_wrap_angle(0.0f) == 0.0f);
    assert_true(agv_wrap_angle(pi_f) == pi_f);  /* upper end included */
    assert_true(agv_wrap_angle(-pi_f) == pi_f); /* lower end excluded */
    assert_true(agv_wrap_angle(1.0f) == 1.0f);
    assert_true(agv_wrap_angle(-3.0f) == -3.0f);
    /* 7 - 2 pi = 0.716814693; float 2 pi differs by 1.7e-7 */
    assert_near(agv_wrap_angle(7.0f), 0.716814693, 1e-6);
    assert_near(agv_wrap_angle(-7.0f), -0.716814693, 1e-6);
    /* 3.5 pi -> -0.5 pi */
    assert_near(agv_wrap_angle(10.9955743f), -1.57079633, 2e-6);
    assert_true(isnan(agv_wrap_angle(NAN)));
    assert_true(isnan(agv_wrap_angle(INFINITY)));
    assert_true(isnan(agv_wrap_angle(-INFINITY)));
}

static void test_wrap_angle_sweep(void **state)
{
    (void)state;
    const float pi_f = 3.14159265f;
    /* Truth: remainder(x, 2 pi) in double. The function wraps by the float
     * 2 pi, which is 1.75e-7 larger, so after k turns the result differs by
     * k * 1.75e-7 = |x| * 2.8e-8: below half an ulp of x, i.e. within the
     * input's own resolution. Tolerance: ulp(x) + 1e-6. */
    uint32_t s = 2024u;
    for (int n = 0; n < 20000; n++) {
        const float mag = powf(10.0f, rand_uniform(&s, -3.0f, 7.0f));
        const float x = (n % 2 == 0) ? mag : -mag;
        const float y = agv_wrap_angle(x);
        assert_true(y > -pi_f && y <= pi_f);
        double ref = remainder((double)x, 2.0 * M_PI);
        double diff = (double)y - ref;
        diff -= 2.0 * M_PI * rint(diff / (2.0 * M_PI)); /* same angle mod 2 pi */
        const double ulp_x = (double)nextafterf(mag, INFINITY) - (double)mag;
        assert_near(diff, 0.0, ulp_x + 1e-6);
    }
    /* huge inputs: bounded time, result in range */
    const float huge[6] = {FLT_MAX, -FLT_MAX, 1e30f, -1e30f, 16777216.0f, 6.28318548f};
    for (int k = 0; k < 6; k++) {
        const float y = agv_wrap_angle(huge[k]);
        assert_true(y > -pi_f && y <= pi_f);
    }
    /* just around the boundaries */
    const float edges[6] = {nextafterf(pi_f, 0.0f), nextafterf(pi_f, 4.0f),
                            nextafterf(-pi_f, 0.0f), nextafterf(-pi_f, -4.0f),
                            2.0f * pi_f, -2.0f * pi_f};
    for (int k = 0; k < 6; k++) {
        const float y = agv_wrap_angle(edges[k]);
        assert_true(y > -pi_f && y <= pi_f);
    }
    assert_true(agv_wrap_angle(nextafterf(pi_f, 4.0f)) < 0.0f);   /* just above pi wraps */
    assert_true(agv_wrap_angle(nextafterf(-pi_f, -4.0f)) > 0.0f); /* just below -pi wraps */
    assert_true(agv_wrap_angle(2.0f * pi_f) == 0.0f);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_paper_geometry_fields),
        cmocka_unit_test(test_paper_a_sign_pattern),
        cmocka_unit_test(test_ik_pure_vx),
        cmocka_unit_test(test_ik_pure_vy),
        cmocka_unit_test(test_ik_pure_wz),
        cmocka_unit_test(test_ik_combined),
        cmocka_unit_test(test_fk_closed_form_hand),
        cmocka_unit_test(test_fk_rows_paper_values),
        cmocka_unit_test(test_world_to_body_90deg),
        cmocka_unit_test(test_world_body_round_trip),
        cmocka_unit_test(test_fk_ik_round_trip_paper),
        cmocka_unit_test(test_fk_ik_round_trip_renumbered_spin_plus),
        cmocka_unit_test(test_fk_ik_round_trip_square),
        cmocka_unit_test(test_fk_ik_round_trip_reversed_rollers_nonsquare),
        cmocka_unit_test(test_slip_zero_for_rigid),
        cmocka_unit_test(test_slip_single_wheel_perturbation),
        cmocka_unit_test(test_slip_dir_general_properties),
        cmocka_unit_test(test_init_rejects_o_configuration),
        cmocka_unit_test(test_init_rejects_mixed_rollers),
        cmocka_unit_test(test_init_rejects_corners),
        cmocka_unit_test(test_init_rejects_lengths),
        cmocka_unit_test(test_init_rejects_signs),
        cmocka_unit_test(test_init_rejects_null),
        cmocka_unit_test(test_saturate_keeps_direction),
        cmocka_unit_test(test_saturate_inside_unchanged),
        cmocka_unit_test(test_saturate_hand_case),
        cmocka_unit_test(test_saturate_fail_safe),
        cmocka_unit_test(test_ramp_diagonal),
        cmocka_unit_test(test_ramp_step_counts),
        cmocka_unit_test(test_ramp_unlimited_axes),
        cmocka_unit_test(test_ramp_invalid_inputs_hold),
        cmocka_unit_test(test_wrap_angle_values),
        cmocka_unit_test(test_wrap_angle_sweep),
    };
    return cmocka_run_group_tests(tests, 0, NULL);
}
