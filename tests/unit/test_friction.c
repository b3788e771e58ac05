/*
 * The estimator's friction model with stiction (agv/friction.h).
 *
 * Truth: values worked out by hand from the formula in the header (shown
 * in the comments), and its physical properties: odd in W, continuous at
 * the break-away speed, the Stribeck drop monotonic from F_s to F_c, and a
 * wheel at rest passing the motor torque to friction up to F_s, so that a
 * noisy torque at rest leaves exactly nothing for the floor.
 */
#include "support/test_support.h"

#include <errno.h>

#include "agv/friction.h"

/* Default preset levels: b = 0.163763, F_c = mu N r = 0.05 x 264.87 x
 * 0.0762 = 1.00915 N m, s = 1.5, W_s = 0.5 rad/s, w_rest = 0.05 rad/s. */
static agv_friction_t preset(void)
{
    agv_friction_t f;
    assert_int_equal(agv_friction_init(&f, 0.163763f, 1.0091547f, 1.5f, 0.5f, 0.05f), 0);
    return f;
}

static void test_init_checks(void **st)
{
    (void)st;
    agv_friction_t f = preset();
    const agv_friction_t keep = f;
    assert_int_equal(agv_friction_init(NULL, 0.1f, 1.0f, 1.5f, 0.5f, 0.05f), -EINVAL);
    assert_int_equal(agv_friction_init(&f, -0.1f, 1.0f, 1.5f, 0.5f, 0.05f), -EINVAL);
    assert_int_equal(agv_friction_init(&f, 0.1f, -1.0f, 1.5f, 0.5f, 0.05f), -EINVAL);
    assert_int_equal(agv_friction_init(&f, 0.1f, 1.0f, 0.99f, 0.5f, 0.05f), -EINVAL);
    assert_int_equal(agv_friction_init(&f, 0.1f, 1.0f, 1.5f, 0.0f, 0.05f), -EINVAL);
    assert_int_equal(agv_friction_init(&f, 0.1f, 1.0f, 1.5f, NAN, 0.05f), -EINVAL);
    assert_int_equal(agv_friction_init(&f, 0.1f, 1.0f, 1.5f, 0.5f, -0.01f), -EINVAL);
    assert_int_equal(agv_friction_init(&f, NAN, 1.0f, 1.5f, 0.5f, 0.05f), -EINVAL);
    assert_int_equal(agv_friction_init(&f, 0.1f, INFINITY, 1.5f, 0.5f, 0.05f), -EINVAL);
    assert_memory_equal(&f, &keep, sizeof f); /* untouched on error */
    /* W_s infinite: no Stribeck drop, 1/W_s^2 = 0. */
    assert_int_equal(agv_friction_init(&f, 0.1f, 1.0f, 1.5f, INFINITY, 0.05f), 0);
    assert_true(f.stribeck_inv2 == 0.0f);
}

static void test_moving_hand_values(void **st)
{
    (void)st;
    const agv_friction_t f = preset();
    /*
     * f = b W + F_c sgn(W) [1 + 0.5 / (1 + (W/0.5)^2)]
     *  W = 6.5617: x^2 = 172.22, 1 + 0.5/173.22 = 1.0028864
     *      -> 1.0745636 + 1.0120676 = 2.0866312
     *  W = 0.5:    x^2 = 1, level 1.25 -> 0.0818815 + 1.2614434 = 1.3433249
     *  W = -0.1:   x^2 = 0.04, level 1 + 0.5/1.04 = 1.4807692
     *      -> -0.0163763 - 1.4943252 = -1.5107015
     * Tolerance: float rounding, 2e-7 relative of values near 2.
     */
    agv_friction_out_t o = agv_friction_eval(&f, 6.5617f, 0.0f);
    assert_near(o.torque_nm, 2.0866312, 1e-6);
    assert_near(o.coulomb_shape, 1.0028864, 1e-6);
    assert_false(o.at_rest);
    o = agv_friction_eval(&f, 0.5f, 0.0f);
    assert_near(o.torque_nm, 1.3433249, 1e-6);
    assert_near(o.coulomb_shape, 1.25, 1e-6);
    o = agv_friction_eval(&f, -0.1f, 123.0f); /* moving: the motor torque does not matter */
    assert_near(o.torque_nm, -1.5107015, 1e-6);
    assert_near(o.coulomb_shape, -1.4807692, 1e-6);
}

static void test_odd_and_monotonic_drop(void **st)
{
    (void)st;
    agv_friction_t f = preset();
    f.viscous_nm_s_rad = 0.0f; /* the Coulomb part alone */
    float last = INFINITY;
    for (int k = 0; k <= 2000; k++) {
        const float w = 0.05f + 0.005f * (float)k; /* 0.05 .. 10.05 rad/s */
        const agv_friction_out_t p = agv_friction_eval(&f, w, 0.0f);
        const agv_friction_out_t n = agv_friction_eval(&f, -w, 0.0f);
        assert_true(n.torque_nm == -p.torque_nm);
        /* between F_c and F_s, never rising with speed */
        assert_true(p.torque_nm <= 1.5f * 1.0091547f * (1.0f + 1e-6f));
        assert_true(p.torque_nm >= 1.0091547f * (1.0f - 1e-6f));
        assert_true(p.torque_nm <= last);
        last = p.torque_nm;
    }
}

static void test_rest_takes_motor_torque(void **st)
{
    (void)st;
    const agv_friction_t f = preset();
    const float f_s = 1.5f * 1.0091547f; /* 1.5137321 N m */
    /* Inside the break-away band the friction is the motor torque itself. */
    const float inside[] = {0.0f, 0.3f, -1.2f, 1.5137f, -1.5137f};
    for (unsigned k = 0; k < sizeof inside / sizeof inside[0]; k++) {
        const agv_friction_out_t o = agv_friction_eval(&f, 0.0f, inside[k]);
        assert_true(o.at_rest);
        assert_true(o.torque_nm == inside[k]);
        assert_true(o.coulomb_shape == 0.0f);
    }
    /* Beyond it, the break-away level with the torque's sign. */
    agv_friction_out_t o = agv_friction_eval(&f, 0.0f, 3.0f);
    assert_near(o.torque_nm, f_s, 1e-6);
    o = agv_friction_eval(&f, 0.049f, -3.0f); /* just inside w_rest: still at rest */
    assert_true(o.at_rest);
    assert_near(o.torque_nm, -f_s, 1e-6);

    /* Noise on the motor torque of a standing wheel: u - f is exactly 0 for
     * every sample within the band, whatever the noise. */
    uint32_t seed = 7u;
    for (int n = 0; n < 10000; n++) {
        seed = seed * 1664525u + 1013904223u;
        const float u = 0.4f + 0.064f * ((float)(seed >> 8) / 8388608.0f - 1.0f);
        const agv_friction_out_t r = agv_friction_eval(&f, 0.0f, u);
        assert_true(u - r.torque_nm == 0.0f);
    }
}

static void test_break_away_continuity(void **st)
{
    (void)st;
    /* At w_rest the moving branch gives F_c [1 + 0.5 / (1 + 0.01)] + b w_rest
     * = 1.0091547 x 1.4950495 + 0.0081882 = 1.5169244: within 0.3 % of the
     * static level F_s = 1.5137321 a motor torque beyond break-away meets
     * at rest, so the friction does not jump when the wheel breaks away. */
    const agv_friction_t f = preset();
    const agv_friction_out_t moving = agv_friction_eval(&f, 0.05f, 0.0f);
    const agv_friction_out_t held = agv_friction_eval(&f, 0.0f, 10.0f);
    assert_near(moving.torque_nm, 1.5169244, 1e-6);
    assert_near(held.torque_nm, 1.5137321, 1e-6);
    assert_true(fabsf(moving.torque_nm - held.torque_nm) < 0.003f * held.torque_nm);
}

static void test_non_finite(void **st)
{
    (void)st;
    const agv_friction_t f = preset();
    assert_true(isnan(agv_friction_eval(&f, NAN, 0.0f).torque_nm));
    assert_true(isnan(agv_friction_eval(&f, 0.0f, NAN).torque_nm));
    assert_false(isfinite(agv_friction_eval(&f, INFINITY, 0.0f).torque_nm));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_init_checks),
        cmocka_unit_test(test_moving_hand_values),
        cmocka_unit_test(test_odd_and_monotonic_drop),
        cmocka_unit_test(test_rest_takes_motor_torque),
        cmocka_unit_test(test_break_away_continuity),
        cmocka_unit_test(test_non_finite),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
