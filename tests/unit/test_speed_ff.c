/*
 * Dynamic feed-forward (src/speed_ff.c): the reference model and its
 * observer copy, against independent truth.
 *
 * Independent references written here:
 *  - the wheel drive J w' = Kt i - b w, L i' = V - R i - Ke w, theta' = w,
 *    integrated in double precision by classic RK4 at dt / 1000 (the
 *    fastest mode of the default drive is ~4 ms: RK4 at 1 us is exact to far
 *    below float rounding);
 *  - equilibria by hand: i* = b w / Kt, V* = (Ke + R b / Kt) w;
 *  - the encoder observer of src/wheel_encoder.c fed with the exact counts
 *    of the model's angle (a different code path: integer counts, its own
 *    state);
 *  - physical limits: nothing driven at |V| <= Vm can be faster than the
 *    full-voltage response (the speed response to voltage has a positive
 *    impulse response), so the model cannot enter the 2 % band before the
 *    full-voltage trajectory does.
 *
 * Tolerances (stated at each check) are float rounding of the single
 * precision model against the double reference, scaled to the values.
 */
#include "support/test_support.h"

#include <errno.h>
#include <stdbool.h>
#include <string.h>

#include "agv/control.h"
#include "agv/motor_model.h"
#include "agv/speed_ff.h"
#include "agv/wheel_encoder.h"

#define DT 1e-3
#define DT_F 1e-3f
#define WHEEL_J 0.0058064f /* 0.5 m_w r^2 = 0.5 * 2 * 0.0762^2 (docs/model.md, Parameters) */

typedef struct {
    double r, l, kt, ke, j, b;
} drive_t;

static drive_t drive_of(const agv_motor_params_t *m, double extra_j)
{
    drive_t d = {(double)m->resistance_ohm, (double)m->inductance_h,
                 (double)m->torque_const_nm_a, (double)m->back_emf_v_s_rad,
                 (double)m->inertia_kg_m2 + extra_j, (double)m->viscous_nm_s_rad};
    return d;
}

typedef struct {
    double th, w, i;
} xs_t;

static xs_t f_of(const drive_t *d, xs_t x, double v)
{
    xs_t r = {x.w, (d->kt * x.i - d->b * x.w) / d->j, (v - d->r * x.i - d->ke * x.w) / d->l};
    return r;
}

static xs_t add(xs_t x, xs_t k, double h)
{
    xs_t r = {x.th + h * k.th, x.w + h * k.w, x.i + h * k.i};
    return r;
}

/* Trajectory over t with V held, in n RK4 steps. */
static xs_t rk4_n(const drive_t *d, xs_t x, double v, double t, int n)
{
    const double h = t / n;
    for (int s = 0; s < n; s++) {
        const xs_t k1 = f_of(d, x, v);
        const xs_t k2 = f_of(d, add(x, k1, h / 2), v);
        const xs_t k3 = f_of(d, add(x, k2, h / 2), v);
        const xs_t k4 = f_of(d, add(x, k3, h), v);
        x.th += h / 6 * (k1.th + 2 * k2.th + 2 * k3.th + k4.th);
        x.w += h / 6 * (k1.w + 2 * k2.w + 2 * k3.w + k4.w);
        x.i += h / 6 * (k1.i + 2 * k2.i + 2 * k3.i + k4.i);
    }
    return x;
}

/* Exact-enough trajectory over t with V held. */
static xs_t rk4(const drive_t *d, xs_t x, double v, double t)
{
    return rk4_n(d, x, v, t, 1000);
}

/* The count-matching tests' wheel: RK4 at dt / 20 = 50 us against the
 * drive's fastest mode of ~4 ms, a relative error near 1e-8: far below a
 * count over their runs, and 50 times cheaper on the Cortex-M4F, which has
 * no double-precision unit. */
static xs_t wheel_step(const drive_t *d, xs_t x, double v)
{
    return rk4_n(d, x, v, DT, 20);
}

static agv_motor_params_t default_motor(void)
{
    agv_motor_params_t m;
    agv_motor_params_default(&m);
    return m;
}

static agv_speed_ff_config_t make_cfg(float bw, float margin, float horizon, float dt)
{
    const agv_motor_params_t m = default_motor();
    agv_speed_ff_config_t c;
    assert_int_equal(agv_speed_ff_config_init(&c, &m, WHEEL_J, bw, margin, horizon, dt), 0);
    return c;
}

/* ---- configuration --------------------------------------------------------------- */

static void test_config_rejects_bad_input(void **state)
{
    (void)state;
    agv_motor_params_t m = default_motor();
    agv_speed_ff_config_t c;
    memset(&c, 0x5a, sizeof c);
    agv_speed_ff_config_t before;
    memcpy(&before, &c, sizeof c); /* a struct assignment need not copy padding */
    assert_int_equal(agv_speed_ff_config_init(NULL, &m, 0.0f, 0.0f, 0.9f, 2e-3f, DT_F), -EINVAL);
    assert_int_equal(agv_speed_ff_config_init(&c, NULL, 0.0f, 0.0f, 0.9f, 2e-3f, DT_F), -EINVAL);
    assert_int_equal(agv_speed_ff_config_init(&c, &m, -1e-3f, 0.0f, 0.9f, 2e-3f, DT_F), -EINVAL);
    assert_int_equal(agv_speed_ff_config_init(&c, &m, 0.0f, -1.0f, 0.9f, 2e-3f, DT_F), -EINVAL);
    assert_int_equal(agv_speed_ff_config_init(&c, &m, 0.0f, NAN, 0.9f, 2e-3f, DT_F), -EINVAL);
    assert_int_equal(agv_speed_ff_config_init(&c, &m, 0.0f, 0.0f, 0.0f, 2e-3f, DT_F), -EINVAL);
    assert_int_equal(agv_speed_ff_config_init(&c, &m, 0.0f, 0.0f, 1.01f, 2e-3f, DT_F), -EINVAL);
    assert_int_equal(agv_speed_ff_config_init(&c, &m, 0.0f, 0.0f, 0.9f, 0.0f, DT_F), -EINVAL);
    assert_int_equal(agv_speed_ff_config_init(&c, &m, 0.0f, 0.0f, 0.9f, 2e-3f, 0.0f), -EINVAL);
    assert_int_equal(agv_speed_ff_config_init(&c, &m, 0.0f, 0.0f, 0.9f, 2e-3f, INFINITY),
                     -EINVAL);
    m.inductance_h = 0.0f;
    assert_int_equal(agv_speed_ff_config_init(&c, &m, 0.0f, 0.0f, 0.9f, 2e-3f, DT_F), -EINVAL);
    assert_memory_equal(&c, &before, sizeof c); /* untouched on error (all bytes) */
}

/* Field by field (padding bytes carry no meaning). */
static bool same_cfg(const agv_speed_ff_config_t *a, const agv_speed_ff_config_t *b)
{
    const float fa[] = {a->ad[0][0], a->ad[0][1], a->ad[1][0], a->ad[1][1], a->bd[0], a->bd[1],
                        a->th_w_s, a->th_i_s, a->th_v_s, a->g_target, a->g_w, a->g_i,
                        a->hold_i_per_w, a->hold_v_per_w, a->back_emf_v_s_rad,
                        a->resistance_ohm, a->v_margin, a->obs_alpha, a->obs_beta_per_s,
                        a->dt_s, a->extra_inertia_kg_m2, a->observer_bw_rad_s, a->horizon_s};
    const float fb[] = {b->ad[0][0], b->ad[0][1], b->ad[1][0], b->ad[1][1], b->bd[0], b->bd[1],
                        b->th_w_s, b->th_i_s, b->th_v_s, b->g_target, b->g_w, b->g_i,
                        b->hold_i_per_w, b->hold_v_per_w, b->back_emf_v_s_rad,
                        b->resistance_ohm, b->v_margin, b->obs_alpha, b->obs_beta_per_s,
                        b->dt_s, b->extra_inertia_kg_m2, b->observer_bw_rad_s, b->horizon_s};
    for (size_t k = 0; k < sizeof fa / sizeof fa[0]; k++) {
        if (fa[k] != fb[k]) {
            return false;
        }
    }
    return a->model_ticks == b->model_ticks && a->obs_plain == b->obs_plain;
}

/* Model steps: horizon / (2 dt) rounded, at least one; set_dt re-derives
 * exactly what init gives for the new period. */
static void test_model_ticks_and_set_dt(void **state)
{
    (void)state;
    assert_int_equal(make_cfg(0.0f, 0.9f, 2e-3f, 1e-3f).model_ticks, 1);
    assert_int_equal(make_cfg(0.0f, 0.9f, 2e-3f, 250e-6f).model_ticks, 4);
    assert_int_equal(make_cfg(0.0f, 0.9f, 1e-4f, 1e-3f).model_ticks, 1);
    const agv_motor_params_t m = default_motor();
    agv_speed_ff_config_t a = make_cfg(150.0f, 0.8f, 2e-3f, 1e-3f);
    assert_int_equal(agv_speed_ff_config_set_dt(&a, &m, 500e-6f), 0);
    const agv_speed_ff_config_t b = make_cfg(150.0f, 0.8f, 2e-3f, 500e-6f);
    assert_true(same_cfg(&a, &b));
    assert_int_equal(agv_speed_ff_config_set_dt(&a, &m, -1.0f), -EINVAL);
    assert_true(same_cfg(&a, &b));
}

/* ---- the model is the physics of its own input -------------------------------------- */

/*
 * From an arbitrary state (w = 2 rad/s, i = 5 A) towards 4 rad/s: after each
 * tick the model state equals the RK4 solution under the voltage it
 * returned, and (plain-difference observer copy) the next reference is the
 * exact mean speed over that tick. Tolerances: 2e-5 rad/s and 2e-4 A (float
 * rounding of a ZOH with entries ~1, states ~10).
 */
static void test_model_matches_rk4(void **state)
{
    (void)state;
    const agv_speed_ff_config_t c = make_cfg(0.0f, 1.0f, 2e-3f, DT_F);
    const agv_motor_params_t m = default_motor();
    const drive_t dr = drive_of(&m, (double)WHEEL_J);
    agv_speed_ff_state_t s;
    agv_speed_ff_reset(&s, 2.0f, 5.0f);
    xs_t x = {0.0, 2.0, 5.0};
    for (int k = 0; k < 12; k++) {
        const agv_speed_ff_out_t o = agv_speed_ff_step(&s, &c, 4.0f, 24.0f, 0.0f);
        assert_true(fabsf(o.ff_v) <= 24.0f);
        const xs_t y = rk4(&dr, x, (double)o.ff_v, DT);
        assert_near(s.w_rad_s, y.w, 2e-5);
        assert_near(s.i_a, y.i, 2e-4);
        /* The next tick's reference is the mean speed over this one. */
        agv_speed_ff_state_t peek = s;
        const agv_speed_ff_out_t o2 = agv_speed_ff_step(&peek, &c, 4.0f, 24.0f, 0.0f);
        assert_near(o2.ref_rad_s, (y.th - x.th) / DT, 2e-5);
        x = y;
    }
}

/*
 * The model current's mean over a tick (what plant following compares with
 * the board's tick-mean ADC reading): im_w w + im_i i + im_v V against the
 * integral of i over the tick by Simpson's rule on 2000 RK4 sub-steps of
 * the continuous motor equations, from several states and voltages; and
 * the state's i_mean_a after a step is that mean. Tolerance 1e-4 A
 * relative to a few amperes (float coefficients).
 */
static void test_mean_current_is_the_tick_integral(void **state)
{
    (void)state;
    const agv_speed_ff_config_t c = make_cfg(0.0f, 1.0f, 2e-3f, DT_F);
    const agv_motor_params_t m = default_motor();
    const drive_t dr = drive_of(&m, (double)WHEEL_J);
    const double cases[][3] = {{0.0, 0.0, 12.0}, {2.0, 5.0, 0.0}, {-3.0, 1.0, 6.0},
                               {5.0, -8.0, -24.0}};
    for (size_t n = 0; n < sizeof cases / sizeof cases[0]; n++) {
        const int steps = 2000; /* even, for Simpson */
        const double h = DT / steps;
        xs_t x = {0.0, cases[n][0], cases[n][1]};
        double sum = x.i;
        for (int k = 1; k <= steps; k++) {
            x = rk4_n(&dr, x, cases[n][2], h, 1);
            sum += (k == steps ? 1.0 : (k % 2 == 1 ? 4.0 : 2.0)) * x.i;
        }
        const double mean = sum * h / 3.0 / DT;
        const double model = (double)c.im_w * cases[n][0] + (double)c.im_i * cases[n][1] +
                             (double)c.im_v * cases[n][2];
        assert_near(model, mean, 1e-4);
    }
    /* After a step from rest the state holds the same mean (the model's
     * own input; the first tick's model input is the one the step chose). */
    agv_speed_ff_state_t st;
    agv_speed_ff_reset(&st, 0.0f, 0.0f);
    assert_true(st.i_mean_a == 0.0f);
    const agv_speed_ff_out_t o = agv_speed_ff_step(&st, &c, 4.0f, 24.0f, 0.0f);
    const double model = (double)c.im_v * (double)o.ff_v;
    assert_near((double)st.i_mean_a, model, 1e-6);
    assert_true(fabsf(st.i_mean_a) > 0.1f); /* a step: the current rose */
}

/*
 * Unclamped, the two-step deadbeat lands exactly on the equilibrium of the
 * target after two model steps and then holds it with the hand-computed
 * holding voltage: 0 -> 0.05 rad/s (small enough that no clamp acts).
 * Also with a model step of two ticks (horizon 4 ms): the voltage is held
 * over both ticks of a model step and the landing is after four ticks.
 * Tolerances: 1e-6 rad/s, 1e-5 A and 1e-5 V (float rounding at these small
 * values).
 */
static void test_deadbeat_lands_on_equilibrium(void **state)
{
    (void)state;
    const agv_motor_params_t m = default_motor();
    const double w_star = 0.05;
    const double i_star = (double)m.viscous_nm_s_rad / (double)m.torque_const_nm_a * w_star;
    const double v_star =
        ((double)m.back_emf_v_s_rad +
         (double)m.resistance_ohm * (double)m.viscous_nm_s_rad / (double)m.torque_const_nm_a) *
        w_star;
    for (int n = 1; n <= 2; n++) {
        const agv_speed_ff_config_t c = make_cfg(0.0f, 1.0f, 2e-3f * (float)n, DT_F);
        assert_int_equal(c.model_ticks, n);
        agv_speed_ff_state_t s;
        agv_speed_ff_reset(&s, 0.0f, 0.0f);
        float v_first = 0.0f;
        for (int k = 0; k < 2 * n; k++) {
            const agv_speed_ff_out_t o = agv_speed_ff_step(&s, &c, (float)w_star, 24.0f, 0.0f);
            assert_true(fabsf(o.ff_v) < 20.0f); /* not clamped */
            if (k % n == 0) {
                v_first = o.ff_v;
            } else {
                assert_true(o.ff_v == v_first); /* held over the model step */
            }
        }
        assert_near(s.w_rad_s, w_star, 1e-6);
        assert_near(s.i_a, i_star, 1e-5);
        for (int k = 0; k < 10; k++) {
            const agv_speed_ff_out_t o = agv_speed_ff_step(&s, &c, (float)w_star, 24.0f, 0.0f);
            assert_near(o.ff_v, v_star, 1e-5);
        }
        assert_near(s.w_rad_s, w_star, 1e-6);
    }
}

/*
 * 0 -> 6 rad/s under margin 0.9 of 24 V: the model's voltage never exceeds
 * 21.6 V (+1e-4 float), it uses it (clamped in the first ticks), it does
 * not overshoot (6 rad/s + 1e-3), and it lands on 6 rad/s. Physical
 * limit: it cannot be inside the 2 % band before the full-21.6 V response
 * from rest gets there (RK4, 10 us resolution); and it is inside by
 * 6 ms (the design: within 1.25 x that limit). Then the holding voltage.
 */
static void test_large_step_respects_limits(void **state)
{
    (void)state;
    const agv_motor_params_t m = default_motor();
    const drive_t dr = drive_of(&m, (double)WHEEL_J);
    const agv_speed_ff_config_t c = make_cfg(0.0f, 0.9f, 2e-3f, DT_F);
    /* Full-voltage entry into the band, independent of the model. */
    double t_full = 0.0;
    {
        xs_t x = {0.0, 0.0, 0.0};
        while (x.w < 0.98 * 6.0 && t_full < 0.1) {
            x = rk4(&dr, x, 21.6, 1e-5);
            t_full += 1e-5;
        }
        assert_true(t_full > 4e-3 && t_full < 6e-3);
    }
    agv_speed_ff_state_t s;
    agv_speed_ff_reset(&s, 0.0f, 0.0f);
    int clamped = 0;
    double t_in = -1.0;
    for (int k = 0; k < 40; k++) {
        const agv_speed_ff_out_t o = agv_speed_ff_step(&s, &c, 6.0f, 24.0f, 0.0f);
        assert_true(fabsf(o.ff_v) <= 21.6f + 1e-4f);
        clamped += fabsf(o.ff_v) >= 21.6f - 1e-4f;
        assert_true(s.w_rad_s <= 6.0f + 1e-3f);
        if (t_in < 0.0 && fabs((double)s.w_rad_s - 6.0) <= 0.12) {
            t_in = (double)(k + 1) * DT;
        }
    }
    assert_true(clamped >= 3);
    assert_true(t_in >= t_full - 1e-9);
    assert_true(t_in <= 6e-3 + 1e-9);
    assert_near(s.w_rad_s, 6.0, 1e-4);
    const double v_hold =
        ((double)m.back_emf_v_s_rad +
         (double)m.resistance_ohm * (double)m.viscous_nm_s_rad / (double)m.torque_const_nm_a) *
        6.0;
    const agv_speed_ff_out_t o = agv_speed_ff_step(&s, &c, 6.0f, 24.0f, 0.0f);
    assert_near(o.ff_v, v_hold, 1e-3);
}

/*
 * A target whose holding voltage (22.0 V at 12 rad/s) lies above the margin
 * (21.6 V) is still reached: the margin never keeps the model from holding
 * what the supply can hold. Beyond the supply (20 rad/s needs 36.7 V) the
 * model settles at the 24 V no-load speed, DC gain x 24 V = 13.09 rad/s
 * (docs/model.md, The datasheet motor), with 24 V applied. Tolerances: 1e-3 V, 2e-3 rad/s.
 */
static void test_margin_never_blocks_holding(void **state)
{
    (void)state;
    const agv_motor_params_t m = default_motor();
    const agv_speed_ff_config_t c = make_cfg(0.0f, 0.9f, 2e-3f, DT_F);
    agv_speed_ff_state_t s;
    agv_speed_ff_reset(&s, 0.0f, 0.0f);
    agv_speed_ff_out_t o = {0};
    for (int k = 0; k < 200; k++) {
        o = agv_speed_ff_step(&s, &c, 12.0f, 24.0f, 0.0f);
        assert_true(fabsf(o.ff_v) <= 24.0f);
    }
    const double hold_per_w =
        (double)m.back_emf_v_s_rad +
        (double)m.resistance_ohm * (double)m.viscous_nm_s_rad / (double)m.torque_const_nm_a;
    assert_near(o.ff_v, 12.0 * hold_per_w, 1e-3);
    assert_near(s.w_rad_s, 12.0, 2e-3);
    agv_speed_ff_reset(&s, 0.0f, 0.0f);
    for (int k = 0; k < 400; k++) {
        o = agv_speed_ff_step(&s, &c, 20.0f, 24.0f, 0.0f);
    }
    assert_near(o.ff_v, 24.0, 1e-5);
    assert_near(s.w_rad_s, 24.0 / hold_per_w, 2e-3);
    assert_near(s.w_rad_s, 13.09, 2e-3);
}

/*
 * Current limit 60 A: every model voltage satisfies the output clamp's
 * window |V - Ke W| <= 0.9 R I_max, W being the reference the same tick
 * returns (what the clamp will see); and the model's current, checked at
 * 10 us resolution by RK4 between ticks, stays below I_max. 1e-4 V float.
 */
static void test_current_window(void **state)
{
    (void)state;
    const agv_motor_params_t m = default_motor();
    const drive_t dr = drive_of(&m, (double)WHEEL_J);
    const agv_speed_ff_config_t c = make_cfg(150.0f, 0.9f, 2e-3f, DT_F);
    agv_speed_ff_state_t s;
    agv_speed_ff_reset(&s, 0.0f, 0.0f);
    const double head = 0.9 * (double)m.resistance_ohm * 60.0;
    double peak_i = 0.0;
    for (int k = 0; k < 60; k++) {
        xs_t x = {0.0, (double)s.w_rad_s, (double)s.i_a};
        const agv_speed_ff_out_t o = agv_speed_ff_step(&s, &c, 6.0f, 24.0f, 60.0f);
        assert_true(fabs((double)o.ff_v - (double)m.back_emf_v_s_rad * (double)o.ref_rad_s) <=
                    head + 1e-4);
        for (int j = 0; j < 100; j++) {
            x = rk4(&dr, x, (double)o.ff_v, DT / 100);
            peak_i = fmax(peak_i, fabs(x.i));
        }
    }
    assert_true(peak_i <= 60.0);
    assert_true(peak_i >= 30.0); /* the limit is used, not avoided */
    assert_near(s.w_rad_s, 6.0, 1e-3);
}

/*
 * The reference is the model speed as the encoder observer would see it:
 * feed src/wheel_encoder.c the exact counts of the model's angle (RK4 of
 * the model's own voltages, 2^20 counts per motor rev x 24, 32-bit: 2.5e-7
 * rad per count) and compare its estimate with the reference, tick by tick,
 * for two bandwidths. Tolerance 2e-3 rad/s: one count of quantisation
 * through the observer's gains (beta q / dt <= 2.5e-4 rad/s / tick at
 * bw = 1000) accumulated over a few ticks, plus float rounding.
 */
static void test_observer_copy_matches_encoder(void **state)
{
    (void)state;
    const agv_motor_params_t m = default_motor();
    const drive_t dr = drive_of(&m, (double)WHEEL_J);
    const float bws[2] = {150.0f, 1000.0f};
    for (int n = 0; n < 2; n++) {
        const agv_speed_ff_config_t c = make_cfg(bws[n], 0.9f, 2e-3f, DT_F);
        agv_encoder_config_t ec = {.counts_per_motor_rev = 1048576u,
                                   .gear_ratio = 24.0f,
                                   .counter_bits = 32u,
                                   .direction = 1,
                                   .observer_bandwidth_rad_s = bws[n]};
        assert_int_equal(agv_encoder_config_prepare(&ec, DT_F), 0);
        const double rpc = 2.0 * M_PI / (1048576.0 * 24.0);
        agv_encoder_state_t es;
        agv_encoder_reset(&es);
        (void)agv_encoder_update(&es, &ec, 0u, DT_F); /* primes at t_0 */
        agv_speed_ff_state_t s;
        agv_speed_ff_reset(&s, 0.0f, 0.0f);
        xs_t x = {0.0, 0.0, 0.0};
        double worst = 0.0;
        for (int k = 0; k < 80; k++) {
            const float target = k < 40 ? 6.0f : -3.0f;
            const agv_speed_ff_out_t o = agv_speed_ff_step(&s, &c, target, 24.0f, 0.0f);
            if (k > 0) {
                const uint32_t counts = (uint32_t)(int64_t)llround(x.th / rpc);
                const float w_enc = agv_encoder_update(&es, &ec, counts, DT_F);
                worst = fmax(worst, fabs((double)o.ref_rad_s - (double)w_enc));
            }
            x = rk4(&dr, x, (double)o.ff_v, DT);
        }
        print_message("bw %g: worst |ref - encoder observer| = %.2e rad/s\n", (double)bws[n],
                      worst);
        assert_true(worst < 2e-3);
    }
}

/* Non-finite inputs: zero voltage, and the model restarts at rest. */
static void test_non_finite_inputs(void **state)
{
    (void)state;
    const agv_speed_ff_config_t c = make_cfg(150.0f, 0.9f, 2e-3f, DT_F);
    const float bad[3][3] = {{NAN, 24.0f, 0.0f}, {3.0f, INFINITY, 0.0f}, {3.0f, 24.0f, NAN}};
    for (int n = 0; n < 3; n++) {
        agv_speed_ff_state_t s;
        agv_speed_ff_reset(&s, 5.0f, 2.0f);
        const agv_speed_ff_out_t o = agv_speed_ff_step(&s, &c, bad[n][0], bad[n][1], bad[n][2]);
        assert_true(o.ff_v == 0.0f);
        assert_true(s.w_rad_s == 0.0f && s.i_a == 0.0f && s.obs_speed_rad_s == 0.0f);
    }
    agv_speed_ff_state_t s;
    agv_speed_ff_reset(&s, NAN, INFINITY);
    assert_true(s.w_rad_s == 0.0f && s.i_a == 0.0f);
}

/* ---- count matching ---------------------------------------------------------------- */

/* The count an encoder of counts_per_rad shows for a true angle th [rad]
 * plus an offset b0 [counts] within the first count (floor, as a counter
 * edge-triggered at whole counts). */
static int32_t count_at(double th, double counts_per_rad, double b0)
{
    return (int32_t)(int64_t)floor(th * counts_per_rad + b0);
}

/*
 * A wheel that moves exactly as the model (the RK4 drive under the model's
 * own voltage), started anywhere within a count: the measured speed is the
 * model's filtered speed, the reference, at every tick, so the feedback
 * sees no error at all, through a step to 6 rad/s and a reversal to -3. The
 * encoder observer on the same counts differs from the reference by its
 * quantisation (checked to be far from zero, so that the check can fail).
 * Both the default encoder (4096 x 24 counts per wheel rev) and a coarse
 * one (400 per rev, many ticks per count at low speed).
 */
static void test_match_wheel_on_model(void **state)
{
    (void)state;
    const agv_motor_params_t m = default_motor();
    const drive_t dr = drive_of(&m, (double)WHEEL_J);
    const uint32_t cpmr[2] = {4096u, 400u};
    const float gear[2] = {24.0f, 1.0f};
    const double b0s[3] = {0.02, 0.5, 0.97};
    for (int e = 0; e < 2; e++) {
        const double cpr_rad = (double)cpmr[e] * (double)gear[e] / (2.0 * M_PI);
        agv_encoder_config_t ec = {.counts_per_motor_rev = cpmr[e],
                                   .gear_ratio = gear[e],
                                   .counter_bits = 32u,
                                   .direction = 1,
                                   .observer_bandwidth_rad_s = 1000.0f};
        assert_int_equal(agv_encoder_config_prepare(&ec, DT_F), 0);
        agv_speed_ff_config_t c = make_cfg(1000.0f, 0.9f, 2e-3f, DT_F);
        assert_int_equal(agv_speed_ff_set_counts(&c, (float)cpr_rad), 0);
        for (int n = 0; n < 3; n++) {
            agv_encoder_state_t es;
            agv_encoder_reset(&es);
            agv_speed_ff_state_t s;
            agv_speed_ff_reset(&s, 0.0f, 0.0f);
            xs_t x = {0.0, 0.0, 0.0};
            double worst = 0.0;
            double worst_enc = 0.0;
            for (int k = 0; k < 400; k++) {
                const float target = k < 200 ? 6.0f : -3.0f;
                const int32_t count = count_at(x.th, cpr_rad, b0s[n]);
                const float w_enc = agv_encoder_update(&es, &ec, (uint32_t)count, DT_F);
                const float w_fb = agv_speed_ff_measure(&s, &c, es.count_acc, w_enc);
                const agv_speed_ff_out_t o = agv_speed_ff_step(&s, &c, target, 24.0f, 0.0f);
                worst = fmax(worst, fabs((double)w_fb - (double)o.ref_rad_s));
                worst_enc = fmax(worst_enc, fabs((double)w_enc - (double)o.ref_rad_s));
                x = wheel_step(&dr, x, (double)o.ff_v);
            }
            print_message("%u counts/rev, start %.2f count in: worst |measured - reference| "
                          "%.2e rad/s (encoder observer alone: %.2e)\n",
                          (unsigned)(cpmr[e] * (uint32_t)gear[e]), b0s[n], worst, worst_enc);
            assert_true(worst < 1e-5);
            assert_true(worst_enc > 1e-3);
        }
    }
}

/*
 * A wheel that runs 0.05 rad/s faster than the model (from 0.1 s on, the
 * model holding 3 rad/s): the integral of the measured deviation (measured
 * speed less the reference) follows the true deviation to within 2 counts
 * (one count of quantisation, one of the interval) plus the observer's lag
 * on a ramp (the integral of a type-2 loop's speed trails a ramp of rate R
 * by kp R / ki = 2 R / bw: 1.56 counts here), and its rate over the half
 * second before 1.1 s is the true rate. Then a slip: the wheel jumps back
 * by 7 counts at once, and 30 ms later the measured deviation is again
 * within that bound of the true one.
 */
static void test_match_proven_deviation(void **state)
{
    (void)state;
    const agv_motor_params_t m = default_motor();
    const drive_t dr = drive_of(&m, (double)WHEEL_J);
    const double cpr_rad = 4096.0 * 24.0 / (2.0 * M_PI);
    agv_speed_ff_config_t c = make_cfg(1000.0f, 0.9f, 2e-3f, DT_F);
    assert_int_equal(agv_speed_ff_set_counts(&c, (float)cpr_rad), 0);
    agv_speed_ff_state_t s;
    agv_speed_ff_reset(&s, 0.0f, 0.0f);
    xs_t x = {0.0, 0.0, 0.0};
    const double dev_rate = 0.05;
    double dev_true = 0.0;     /* [rad] */
    double dev_measured = 0.0; /* integral of (measured - reference) [rad] */
    double worst = 0.0;
    double at_600 = 0.0;
    double rate = 0.0;
    double after_slip = 0.0;
    for (int k = 0; k < 1131; k++) {
        if (k == 600) {
            at_600 = dev_measured;
        } else if (k == 1100) {
            rate = (dev_measured - at_600) / 0.5;
            dev_true -= 7.0 / cpr_rad;
        } else {
            /* no event */
        }
        const int32_t count = count_at(x.th + dev_true, cpr_rad, 0.3);
        const float w_fb = agv_speed_ff_measure(&s, &c, count, 0.0f);
        const agv_speed_ff_out_t o = agv_speed_ff_step(&s, &c, 3.0f, 24.0f, 0.0f);
        if (k < 1100) {
            worst = fmax(worst, fabs(dev_measured - dev_true));
        } else if (k == 1130) {
            after_slip = fabs(dev_measured - dev_true);
        } else {
            /* the slip settles */
        }
        dev_measured += ((double)w_fb - (double)o.ref_rad_s) * DT;
        x = wheel_step(&dr, x, (double)o.ff_v);
        if (k >= 100) {
            dev_true += dev_rate * DT;
        }
    }
    print_message("deviation 0.05 rad/s: worst |measured - true| %.2f counts, rate %.5f rad/s; "
                  "30 ms after a 7-count slip %.2f counts\n",
                  worst * cpr_rad, rate, after_slip * cpr_rad);
    const double bound_counts = 2.0 + 2.0 * dev_rate * cpr_rad / 1000.0;
    assert_true(worst * cpr_rad <= bound_counts);
    assert_true(fabs(rate - dev_rate) <= 4.0 / cpr_rad / 0.5);
    assert_true(after_slip * cpr_rad <= bound_counts);
}

/* Off, non-finite, and a count that wraps: defined results, no false
 * deviation. */
static void test_match_edges(void **state)
{
    (void)state;
    agv_speed_ff_config_t c = make_cfg(1000.0f, 0.9f, 2e-3f, DT_F);
    assert_int_equal(agv_speed_ff_set_counts(&c, -1.0f), -EINVAL);
    assert_int_equal(agv_speed_ff_set_counts(&c, NAN), -EINVAL);
    assert_int_equal(agv_speed_ff_set_counts(NULL, 1.0f), -EINVAL);
    agv_speed_ff_state_t s;
    agv_speed_ff_reset(&s, 0.0f, 0.0f);
    /* Off (init leaves it off): the encoder's speed, unchanged. */
    assert_true(agv_speed_ff_measure(&s, &c, 12, 1.25f) == 1.25f);

    const double cpr_rad = 4096.0 * 24.0 / (2.0 * M_PI);
    assert_int_equal(agv_speed_ff_set_counts(&c, (float)cpr_rad), 0);
    /* set_dt keeps it on. */
    const agv_motor_params_t m = default_motor();
    assert_int_equal(agv_speed_ff_config_set_dt(&c, &m, DT_F), 0);
    assert_true(c.counts_per_rad == (float)cpr_rad);

    /* A model angle that is not finite: the interval starts again, the
     * measurement stays finite and shows no deviation. */
    agv_speed_ff_reset(&s, 0.0f, 0.0f);
    (void)agv_speed_ff_measure(&s, &c, 100, 0.0f);
    s.dtheta_rad = NAN;
    const float w = agv_speed_ff_measure(&s, &c, 101, 0.0f);
    assert_true(isfinite(w) && w == s.obs_speed_rad_s);
    assert_true(s.match_lo_counts == -0.5f && s.match_hi_counts == 0.5f);

    /* A wheel on the model at 6 rad/s while the count wraps past
     * INT32_MAX: no deviation is measured. */
    agv_speed_ff_reset(&s, 0.0f, 0.0f);
    const drive_t dr = drive_of(&m, (double)WHEEL_J);
    xs_t x = {0.0, 0.0, 0.0};
    double worst = 0.0;
    for (int k = 0; k < 300; k++) {
        const int64_t raw = (int64_t)INT32_MAX - 20000 + (int64_t)floor(x.th * cpr_rad + 0.5);
        const int32_t count = (int32_t)(uint32_t)(uint64_t)raw;
        const float w_fb = agv_speed_ff_measure(&s, &c, count, 0.0f);
        const agv_speed_ff_out_t o = agv_speed_ff_step(&s, &c, 6.0f, 24.0f, 0.0f);
        worst = fmax(worst, fabs((double)w_fb - (double)o.ref_rad_s));
        x = wheel_step(&dr, x, (double)o.ff_v);
    }
    assert_true(x.th * cpr_rad > 20000.0); /* it did wrap */
    assert_true(worst < 1e-5);
}

/* ---- in the control tick ------------------------------------------------------------ */

/*
 * Default preset with pid_feedforward = 3 (ramp and current limit off), one
 * tick from rest towards 3.937 rad/s (vx = 0.3 m/s): the output is the
 * reference model's first voltage (the PID sees zero error: its reference
 * is the model's filtered speed, 0, like the measurement), which is the
 * clamped deadbeat voltage: 0.9 x 24 = 21.6 V here (the static inverse
 * would give 7.2 V). Paper preset: unchanged by the new mode (its
 * feed-forward stays 0): the textbook first output, clamped at 24 V.
 */
static void test_control_first_output(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    p.pid_feedforward = (float)AGV_FF_MODEL_DYNAMIC;
    test_pin_plain_ramp(&p); /* a true step: taken at once, */
    p.accel_x_m_s2 = 0.0f;   /* no ramp on vx */
    p.current_limit_a = 0.0f;
    agv_control_config_t cfg;
    assert_int_equal(agv_control_config_from_params(&cfg, &p), 0);
    agv_control_state_t s;
    agv_control_reset(&s);
    agv_control_input_t in;
    memset(&in, 0, sizeof in);
    in.kind = AGV_CMD_TWIST_BODY;
    in.cmd_new = true;
    in.twist.vx_m_s = 0.3f;
    in.outputs_enabled = true;
    in.supply_v = 24.0f;
    agv_control_output_t out;
    agv_control_step(&s, &cfg, &in, &out);
    assert_near(out.voltage_v[0], 21.6, 1e-4);
    assert_near(out.voltage_v[2], -21.6, 1e-4);
    assert_near(out.wheel_ref_rad_s[0], 0.3 / 0.0762, 1e-4);
}

/*
 * A wheel coasting at 5 rad/s (counts advancing steadily, zero current) is
 * enabled with a reference equal to its speed: the first voltage is close
 * to the back-emf Ke W = 9.05 V (a start from 0 V would brake with -51 A).
 * The model starts from the measured state (W, 0 A) and its deadbeat builds
 * the holding current 0.64 A in two ticks, so the first voltage lies a
 * little above Ke W (measured 0.44 V: about L 0.64 A / 1 ms + R 0.64 A
 * driven by a first-step overshoot of the deadbeat), never below it (no
 * braking). 0.6 V is the bound test_control.c uses for the other modes
 * (0.6 V / R = 3.4 A at most).
 */
static void test_control_bumpless_enable(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    p.pid_feedforward = (float)AGV_FF_MODEL_DYNAMIC;
    agv_control_config_t cfg;
    assert_int_equal(agv_control_config_from_params(&cfg, &p), 0);
    agv_control_state_t s;
    agv_control_reset(&s);
    agv_control_input_t in;
    memset(&in, 0, sizeof in);
    in.kind = AGV_CMD_WHEELS;
    in.supply_v = 24.0f;
    const double counts_per_rad = 4096.0 * 24.0 / (2.0 * M_PI);
    const float w[AGV_WHEEL_COUNT] = {5.0f, 5.0f, -5.0f, -5.0f};
    agv_control_output_t out;
    for (int k = 0; k < 400; k++) {
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            in.encoder_counts[i] =
                (uint32_t)(int64_t)floor((double)w[i] * (double)k * DT * counts_per_rad);
            in.wheel_rad_s[i] = w[i];
        }
        in.outputs_enabled = k >= 300;
        agv_control_step(&s, &cfg, &in, &out);
        if (k == 300) {
            /* The first driven tick starts from the coasting terminals'
             * back-emf: never below it (that would brake), and above it
             * only by the model's deadbeat from zero current towards the
             * current that balances the viscous loss. */
            for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
                const double bemf = (double)p.motor_ke_v_s_rad * (double)w[i];
                print_message("bumpless: W%d %.3f V, back-emf %.3f V\n", i + 1,
                              (double)out.voltage_v[i], bemf);
                assert_near(out.voltage_v[i], bemf, 0.6);
                assert_true(fabs((double)out.voltage_v[i]) >= fabs(bemf) - 0.2);
            }
        }
    }
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        assert_true(isfinite(out.voltage_v[i]) && fabsf(out.voltage_v[i]) <= 24.0f);
    }
}

/* Plant following: hand-computed updates of the rule in agv/speed_ff.h. */
static void test_follow_only_in_large_transients(void **state)
{
    (void)state;
    agv_speed_ff_config_t c = make_cfg(1000.0f, 0.9f, 0.002f, DT_F);
    assert_true(c.follow_w == 0.0f && c.follow_i == 0.0f); /* off unless set */
    assert_int_equal(agv_speed_ff_set_follow(&c, 1.5f, 0.3f), -EINVAL);
    assert_int_equal(agv_speed_ff_set_follow(&c, 0.5f, -0.1f), -EINVAL);
    assert_int_equal(agv_speed_ff_set_follow(&c, 0.5f, NAN), -EINVAL);
    assert_true(c.follow_w == 0.0f);
    assert_int_equal(agv_speed_ff_set_follow(&c, 0.5f, 0.25f), 0);
    /* set_dt keeps the gains (they are per tick). */
    const agv_motor_params_t m = default_motor();
    assert_int_equal(agv_speed_ff_config_set_dt(&c, &m, 0.5e-3f), 0);
    assert_true(c.follow_w == 0.5f && c.follow_i == 0.25f);
    assert_int_equal(agv_speed_ff_config_set_dt(&c, &m, DT_F), 0);

    agv_speed_ff_state_t s;
    /* 1. A step (target 6, model at 2): the model takes half the speed
     * difference and a quarter of the current difference. */
    agv_speed_ff_reset(&s, 2.0f, 1.0f);
    agv_speed_ff_follow(&s, &c, 6.0f, 1.0f, 3.0f);
    assert_float_equal(s.w_rad_s, 2.0f + 0.5f * (1.0f - 2.0f), 1e-6f);
    assert_float_equal(s.i_a, 1.0f + 0.25f * (3.0f - 1.0f), 1e-6f);
    assert_int_equal(s.follow_ticks, AGV_FF_FOLLOW_HOLD_TICKS);
    /* 2. The model at its target (within 0.2 rad/s), no transient before:
     * a wheel 1 rad/s off (a load) leaves the model alone. */
    agv_speed_ff_reset(&s, 6.0f, 2.0f);
    agv_speed_ff_follow(&s, &c, 6.1f, 5.0f, 9.0f);
    assert_true(s.w_rad_s == 6.0f && s.i_a == 2.0f && s.follow_ticks == 0u);
    /* 3. After a transient: following goes on while the wheel is off the
     * model, and ends after HOLD ticks with the wheel near it. */
    agv_speed_ff_reset(&s, 5.5f, 0.0f);
    agv_speed_ff_follow(&s, &c, 6.0f, 5.5f, 0.0f); /* transient: 0.5 > 0.2 */
    s.w_rad_s = 6.0f;
    s.obs_speed_rad_s = 6.0f;
    for (int k = 0; k < 10; k++) {
        agv_speed_ff_follow(&s, &c, 6.0f, 6.5f, 0.0f); /* 0.5 off: keeps following */
        assert_int_equal(s.follow_ticks, AGV_FF_FOLLOW_HOLD_TICKS);
        s.w_rad_s = 6.0f; /* hold the model for the check */
    }
    for (unsigned k = 0; k < AGV_FF_FOLLOW_HOLD_TICKS; k++) {
        agv_speed_ff_follow(&s, &c, 6.0f, 6.05f, 0.0f); /* near: counts down */
    }
    assert_int_equal(s.follow_ticks, 0);
    const float w_before = s.w_rad_s;
    agv_speed_ff_follow(&s, &c, 6.0f, 6.5f, 0.0f); /* done: a load now is the PI's */
    assert_true(s.w_rad_s == w_before);
    /* 4. Non-finite measurements change nothing. */
    agv_speed_ff_reset(&s, 0.0f, 0.0f);
    agv_speed_ff_follow(&s, &c, 6.0f, NAN, 0.0f);
    agv_speed_ff_follow(&s, &c, 6.0f, 0.0f, INFINITY);
    assert_true(s.w_rad_s == 0.0f && s.i_a == 0.0f && s.follow_ticks == 0u);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_config_rejects_bad_input),
        cmocka_unit_test(test_model_ticks_and_set_dt),
        cmocka_unit_test(test_model_matches_rk4),
        cmocka_unit_test(test_mean_current_is_the_tick_integral),
        cmocka_unit_test(test_deadbeat_lands_on_equilibrium),
        cmocka_unit_test(test_large_step_respects_limits),
        cmocka_unit_test(test_margin_never_blocks_holding),
        cmocka_unit_test(test_current_window),
        cmocka_unit_test(test_observer_copy_matches_encoder),
        cmocka_unit_test(test_non_finite_inputs),
        cmocka_unit_test(test_match_wheel_on_model),
        cmocka_unit_test(test_match_proven_deviation),
        cmocka_unit_test(test_match_edges),
        cmocka_unit_test(test_control_first_output),
        cmocka_unit_test(test_control_bumpless_enable),
        cmocka_unit_test(test_follow_only_in_large_transients),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
