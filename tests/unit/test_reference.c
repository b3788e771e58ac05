/*
 * Unit tests for the reference generator (src/reference.c): the limiter
 * against hand-computed step counts (ros2_controllers' rate-limiter rules
 * for acceleration and deceleration), the jerk-limited S-curve against its
 * closed form (time V/A + A/J, or 2 sqrt(V/J) below A^2/J), and the
 * interpolator against the first-order hold it promises (delay of one
 * period less one tick, no steps, lost frames, jitter, never through zero).
 */
#include "support/test_support.h"

#include <float.h>
#include <string.h>

#include "agv/reference.h"

#define DT 1e-3f

static agv_ref_limits_t limits1(float accel, float decel, float jerk)
{
    agv_ref_limits_t l;
    memset(&l, 0, sizeof l);
    l.accel[0] = accel;
    l.decel[0] = decel;
    l.jerk[0] = jerk;
    return l;
}

/* Steps a 1-D limiter towards a fixed target until it holds there; returns
 * the number of steps that changed the value. */
static int steps_to(float *y, float *a, float target, const agv_ref_limits_t *l, int max)
{
    const float zero = 0.0f;
    int n = 0;
    for (int k = 0; k < max && *y != target; k++) {
        (void)agv_ref_limit_step(y, a, &target, &zero, 1, l, DT);
        n++;
    }
    return n;
}

/* ---- limiter: acceleration and deceleration (no jerk) ------------------------------ */

/* 0 -> 0.5 at 1 m/s^2: 500 steps of 1 mm/s, the last one lands exactly. */
static void test_accel_step_count(void **state)
{
    (void)state;
    const agv_ref_limits_t l = limits1(1.0f, 2.0f, 0.0f);
    float y = 0.0f, a = 0.0f;
    const float zero = 0.0f, target = 0.5f;
    int n = 0;
    float prev = 0.0f;
    while (y != target && n < 1000) {
        const bool limited = agv_ref_limit_step(&y, &a, &target, &zero, 1, &l, DT);
        assert_true(y - prev <= 1e-3f * (1.0f + 1e-4f) + 64.0f * FLT_EPSILON * 0.5f);
        assert_true(limited == (y != target));
        prev = y;
        n++;
    }
    assert_int_equal(n, 500);
}

/* Slowing down uses the deceleration limit: 0.5 -> 0.1 at 2 m/s^2 is 200
 * steps of 2 mm/s. */
static void test_decel_step_count(void **state)
{
    (void)state;
    const agv_ref_limits_t l = limits1(1.0f, 2.0f, 0.0f);
    float y = 0.5f, a = 0.0f;
    assert_int_equal(steps_to(&y, &a, 0.1f, &l, 1000), 200);
}

/* A reversal 0.5 -> -0.5: the part before zero at the deceleration limit
 * (250 steps of 2 mm/s), the rest at the acceleration limit (500 steps of
 * 1 mm/s), like ros2_controllers' limiter, which chooses by the sign of the
 * present value. */
static void test_reversal_step_count(void **state)
{
    (void)state;
    const agv_ref_limits_t l = limits1(1.0f, 2.0f, 0.0f);
    float y = 0.5f, a = 0.0f;
    const float zero = 0.0f, target = -0.5f;
    int before = 0, after = 0;
    for (int k = 0; k < 2000 && y != target; k++) {
        const float prev = y;
        (void)agv_ref_limit_step(&y, &a, &target, &zero, 1, &l, DT);
        const float d = fabsf(y - prev);
        if (prev > 0.0f) {
            assert_true(d <= 2e-3f * (1.0f + 1e-4f));
            before++;
        } else {
            assert_true(d <= 1e-3f * (1.0f + 1e-4f) + 64.0f * FLT_EPSILON * 0.5f);
            after++;
        }
    }
    print_message("reversal: %d steps before zero, %d after\n", before, after);
    assert_in_range(before, 250, 251); /* float accumulation may leave +1e-8 */
    assert_in_range(after, 499, 500);
    assert_true(y == target);
}

/* The change is scaled as a whole: (0.5, 0.1) from rest with 1 m/s^2 on
 * both axes takes 500 steps and keeps vy / vx = 0.2 all the way. */
static void test_vector_keeps_direction(void **state)
{
    (void)state;
    agv_ref_limits_t l;
    memset(&l, 0, sizeof l);
    l.accel[0] = l.accel[1] = 1.0f;
    l.decel[0] = l.decel[1] = 1.0f;
    float y[2] = {0.0f, 0.0f}, a[2] = {0.0f, 0.0f};
    const float r[2] = {0.5f, 0.1f}, s[2] = {0.0f, 0.0f};
    int n = 0;
    while ((y[0] != r[0] || y[1] != r[1]) && n < 1000) {
        (void)agv_ref_limit_step(y, a, r, s, 2, &l, DT);
        assert_near(y[1], 0.2 * (double)y[0], 1e-6);
        n++;
    }
    assert_int_equal(n, 500);
}

/* Every limit off: the target passes unchanged with its rate. */
static void test_no_limits_pass_through(void **state)
{
    (void)state;
    agv_ref_limits_t l;
    memset(&l, 0, sizeof l);
    float y[4] = {1, 2, 3, 4}, a[4] = {0};
    const float r[4] = {-5, 7, 0.25f, 1e3f}, s[4] = {1, 2, 3, 4};
    assert_false(agv_ref_limit_step(y, a, r, s, 4, &l, DT));
    for (int k = 0; k < 4; k++) {
        assert_true(y[k] == r[k] && a[k] == s[k]);
    }
}

static void test_non_finite_is_refused(void **state)
{
    (void)state;
    const agv_ref_limits_t l = limits1(1.0f, 1.0f, 10.0f);
    float y = 0.2f, a = 0.0f;
    const float zero = 0.0f, bad = NAN;
    assert_true(agv_ref_limit_step(&y, &a, &bad, &zero, 1, &l, DT));
    assert_true(y == 0.2f && a == 0.0f);
    assert_true(agv_ref_limit_step(&y, &a, &zero, &zero, 1, &l, 0.0f));
    assert_true(y == 0.2f);
}

/* ---- limiter: jerk ----------------------------------------------------------------- */

typedef struct {
    int steps;
    double max_a, max_jerk, max_y;
} curve_t;

static curve_t s_curve(float target, float accel, float jerk)
{
    const agv_ref_limits_t l = limits1(accel, accel, jerk);
    float y = 0.0f, a = 0.0f;
    const float zero = 0.0f;
    curve_t c = {0, 0.0, 0.0, 0.0};
    while (!(y == target && a == 0.0f) && c.steps < 5000) {
        const float a0 = a;
        (void)agv_ref_limit_step(&y, &a, &target, &zero, 1, &l, DT);
        c.max_a = fmax(c.max_a, fabs((double)a));
        c.max_jerk = fmax(c.max_jerk, fabs((double)(a - a0)) / (double)DT);
        c.max_y = fmax(c.max_y, (double)y);
        c.steps++;
    }
    return c;
}

/* 0 -> 0.5 with A = 1 m/s^2, J = 10 m/s^3: V >= A^2/J, so the S-curve takes
 * V/A + A/J = 0.6 s (jerk 0.1 s, cruise 0.4 s, jerk 0.1 s). Discrete: a few
 * ticks more (the rate is held a tick at each corner). */
static void test_jerk_s_curve(void **state)
{
    (void)state;
    const curve_t c = s_curve(0.5f, 1.0f, 10.0f);
    print_message("S-curve 0 -> 0.5: %d steps, max a %.4f, max jerk %.3f, overshoot %.2g\n",
                  c.steps, c.max_a, c.max_jerk, c.max_y - 0.5);
    assert_in_range(c.steps, 600, 606);
    assert_true(c.max_a <= 1.0 * (1.0 + 1e-4));
    assert_true(c.max_jerk <= 10.0 * (1.0 + 1e-3));
    /* No overshoot beyond one jerk step's resolution, J dt^2 = 1e-5. */
    assert_true(c.max_y <= 0.5 + 10.0 * 1e-6);
}

/* A small step, V = 0.01 < A^2/J = 0.1: a triangle, peak rate sqrt(V J) =
 * 0.316 m/s^2, total time 2 sqrt(V/J) = 63.2 ms. */
static void test_jerk_triangle(void **state)
{
    (void)state;
    const curve_t c = s_curve(0.01f, 1.0f, 10.0f);
    print_message("triangle 0 -> 0.01: %d steps, max a %.4f, overshoot %.2g\n", c.steps,
                  c.max_a, c.max_y - 0.01);
    assert_in_range(c.steps, 63, 70);
    assert_near(c.max_a, sqrt(0.01 * 10.0), 0.02);
    assert_true(c.max_jerk <= 10.0 * (1.0 + 1e-3));
    assert_true(c.max_y <= 0.01 + 10.0 * 1e-6);
}

/* A target moving at 0.3 m/s (ramp) from rest: the reference joins it
 * without passing it, within the limits, then follows it exactly. */
static void test_jerk_joins_a_ramp(void **state)
{
    (void)state;
    const agv_ref_limits_t l = limits1(1.0f, 1.0f, 10.0f);
    float y = 0.0f, a = 0.0f;
    const float rate = 0.3f;
    double max_a = 0.0, max_jerk = 0.0, worst_ahead = -1.0;
    int joined = -1;
    for (int k = 1; k <= 2000; k++) {
        const float r = rate * (float)k * DT;
        const float a0 = a;
        const bool limited = agv_ref_limit_step(&y, &a, &r, &rate, 1, &l, DT);
        worst_ahead = fmax(worst_ahead, (double)(y - r));
        max_a = fmax(max_a, fabs((double)a));
        max_jerk = fmax(max_jerk, fabs((double)(a - a0)) / (double)DT);
        if (!limited && joined < 0) {
            joined = k;
        }
    }
    print_message("ramp joined after %d steps, at most %.2g ahead\n", joined, worst_ahead);
    assert_true(worst_ahead <= 10.0 * 1e-6); /* J dt^2 */
    assert_true(joined > 0 && joined < 200);
    assert_true(max_a <= 1.0 * (1.0 + 1e-4));
    assert_true(max_jerk <= 10.0 * (1.0 + 1e-3));
}

/* ---- interpolator ------------------------------------------------------------------ */

/* Samples of a ramp every 20 ticks: the output is that ramp delayed by 19
 * ticks, increasing by the same amount every tick (no steps). */
static void test_interp_first_order_hold(void **state)
{
    (void)state;
    agv_cmd_interp_t ip;
    const float zero[1] = {0.0f};
    agv_cmd_interp_reset(&ip, zero, 1, 20.0f);
    const float slope = 1e-3f; /* per tick */
    float prev = 0.0f;
    for (int t = 0; t < 400; t++) {
        if (t % 20 == 0) {
            const float sample = slope * (float)t;
            agv_cmd_interp_sample(&ip, &sample);
        }
        agv_cmd_interp_tick(&ip);
        if (t >= 40) {
            assert_near(ip.value[0], slope * (float)(t - 19), 1e-5);
            assert_near(ip.value[0] - prev, slope, 1e-5);
        }
        prev = ip.value[0];
    }
    assert_near(ip.period_ticks, 20.0, 1e-4);
}

/* The period estimate: a mean of the intervals; a gap of two periods is a
 * lost frame, not a new period. */
static void test_interp_period_and_lost_frames(void **state)
{
    (void)state;
    agv_cmd_interp_t ip;
    const float zero[1] = {0.0f};
    agv_cmd_interp_reset(&ip, zero, 1, 50.0f); /* start from a wrong hint */
    const float v = 0.1f;
    for (int t = 0; t < 2000; t++) {
        if (t % 20 == 0 && t != 1000) { /* the frame at 1000 is lost */
            agv_cmd_interp_sample(&ip, &v);
        }
        agv_cmd_interp_tick(&ip);
        if (t > 1000 && t < 1020) {
            assert_near(ip.period_ticks, 20.0, 0.5);
        }
    }
    assert_near(ip.period_ticks, 20.0, 1e-2);
}

/* A lost frame in a ramp: the slope goes on for half a period, then holds
 * until the next sample; the reference never turns back. */
static void test_interp_bridges_a_lost_frame(void **state)
{
    (void)state;
    agv_cmd_interp_t ip;
    const float zero[1] = {0.0f};
    agv_cmd_interp_reset(&ip, zero, 1, 20.0f);
    const float slope = 1e-3f;
    float prev = 0.0f;
    double worst_lag = 0.0;
    for (int t = 0; t < 400; t++) {
        if (t % 20 == 0 && t != 200) {
            const float sample = slope * (float)t;
            agv_cmd_interp_sample(&ip, &sample);
        }
        agv_cmd_interp_tick(&ip);
        assert_true(ip.value[0] >= prev); /* monotonic */
        if (t >= 40) {
            worst_lag = fmax(worst_lag, (double)(slope * (float)(t - 19) - ip.value[0]));
        }
        prev = ip.value[0];
    }
    /* Held for the second half of the lost period: at most 10 ticks behind. */
    print_message("lost frame: worst extra lag %.4f (%.1f ticks)\n", worst_lag,
                  worst_lag / (double)slope);
    assert_true(worst_lag <= 10.5 * (double)slope);
}

/* Continuing a slope never passes through zero: a stop is not extrapolated
 * into a reversal. */
static void test_interp_never_through_zero(void **state)
{
    (void)state;
    agv_cmd_interp_t ip;
    const float start[1] = {0.03f};
    agv_cmd_interp_reset(&ip, start, 1, 20.0f);
    const float s1 = 0.002f;
    agv_cmd_interp_sample(&ip, &s1); /* slope -0.0014 per tick */
    for (int t = 0; t < 100; t++) {
        agv_cmd_interp_tick(&ip);
        assert_true(ip.value[0] >= 0.0f);
    }
    assert_true(ip.value[0] == 0.0f);
    /* A sample of zero is held at zero. */
    const float z = 0.0f;
    agv_cmd_interp_sample(&ip, &z);
    for (int t = 0; t < 100; t++) {
        agv_cmd_interp_tick(&ip);
        assert_true(ip.value[0] == 0.0f);
    }
}

/* Arrival jitter of +-25 %: the values are the command at the send time;
 * the per-tick increments stay close to the command's slope. */
static void test_interp_jitter(void **state)
{
    (void)state;
    agv_cmd_interp_t ip;
    const float zero[1] = {0.0f};
    agv_cmd_interp_reset(&ip, zero, 1, 50.0f);
    const float slope = 1e-3f;
    uint32_t lcg = 12345u;
    int next = 0;
    double worst = 0.0;
    float prev = 0.0f;
    for (int t = 0; t < 4000; t++) {
        if (t == next) {
            const float sample = slope * (float)t;
            agv_cmd_interp_sample(&ip, &sample);
            lcg = lcg * 1664525u + 1013904223u;
            next = t + 50 + (int)((lcg >> 16) % 25u) - 12; /* 50 +- 12 ticks */
        }
        agv_cmd_interp_tick(&ip);
        if (t > 500) {
            worst = fmax(worst, fabs((double)(ip.value[0] - prev) - (double)slope));
        }
        prev = ip.value[0];
    }
    print_message("jitter +-25 %%: worst increment error %.1f %% of the slope\n",
                  100.0 * worst / (double)slope);
    assert_true(worst <= 0.6 * (double)slope);
}

/* A rate above the limits (the limits lowered live, or a rate carried over
 * from another command kind's coordinates) is scaled back at once, as a
 * whole: the rate limits are hard, the jerk limit gives way. */
static void test_rate_above_limits_is_cut_at_once(void **state)
{
    (void)state;
    agv_ref_limits_t lim;
    memset(&lim, 0, sizeof lim);
    for (int k = 0; k < 2; k++) {
        lim.accel[k] = 2.0f;
        lim.decel[k] = 4.0f;
        lim.jerk[k] = 10.0f;
    }
    float y[2] = {1.0f, 1.0f};
    float a[2] = {6.0f, 3.0f}; /* growing: the accel limit 2 binds on the first */
    const float r[2] = {5.0f, 5.0f};
    const float s[2] = {0.0f, 0.0f};
    assert_true(agv_ref_limit_step(y, a, r, s, 2, &lim, 1e-3f));
    /* scaled by 2/6 first (direction kept), then at most one jerk step */
    assert_true(fabsf(a[0]) <= 2.0f + 1e-6f && fabsf(a[1]) <= 2.0f + 1e-6f);
    assert_float_equal(a[0] / a[1], 2.0f, 0.05f);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_rate_above_limits_is_cut_at_once),
        cmocka_unit_test(test_accel_step_count),
        cmocka_unit_test(test_decel_step_count),
        cmocka_unit_test(test_reversal_step_count),
        cmocka_unit_test(test_vector_keeps_direction),
        cmocka_unit_test(test_no_limits_pass_through),
        cmocka_unit_test(test_non_finite_is_refused),
        cmocka_unit_test(test_jerk_s_curve),
        cmocka_unit_test(test_jerk_triangle),
        cmocka_unit_test(test_jerk_joins_a_ramp),
        cmocka_unit_test(test_interp_first_order_hold),
        cmocka_unit_test(test_interp_period_and_lost_frames),
        cmocka_unit_test(test_interp_bridges_a_lost_frame),
        cmocka_unit_test(test_interp_never_through_zero),
        cmocka_unit_test(test_interp_jitter),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
