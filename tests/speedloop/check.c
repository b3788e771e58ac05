/* The asserted suite: make test-speedloop (speedloop.h). */
#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "speedloop.h"

/* ---- the asserted suite --------------------------------------------------------------------- */

/* The loop under test is the default preset's as shipped: the dynamic
 * feed-forward (reference model) with its PI and observer. */

/* The jack-stand step "under the 24 V limit" with the limits off: no ramp
 * (a true step), no current limit (the default 60 A limit is for normal
 * operation). */
static void jack_step(opts_t *o)
{
    (void)add_override(o, "wheel_accel_rad_s2", 0.0f);
    (void)add_override(o, "wheel_decel_rad_s2", 0.0f);
    (void)add_override(o, "wheel_jerk_rad_s3", 0.0f);
    (void)add_override(o, "current_limit_a", 0.0f);
}

static int g_fail;

static void expect(bool ok, const char *what, double value, const char *rel, double limit)
{
    printf("  %s %-52s %12.6g %s %-12.6g\n", ok ? "PASS" : "FAIL", what, value, rel, limit);
    if (!ok) {
        g_fail++;
    }
}

/* 1. The bound solver and the paper's PID against docs/model.md. */
static int check_paper_figures(void)
{
    opts_t o;
    summary_t bp;
    /* The Table 1 motor cannot reach and hold 1 rad/s sooner than 0.394 s
     * (docs/model.md, Minimum-time bounds; printed to 1 ms). */
    printf("speedloop check: minimum-time bounds\n");
    opts_default(&o, AGV_PRESET_PAPER);
    memset(&bp, 0, sizeof bp);
    if (run_bound(&o, &bp) != 0) {
        return -1;
    }
    expect(fabs(sum_get(&bp, "t_eq_s") - 0.394) <= 0.5e-3 + 1e-9,
           "paper 0->1 rad/s reach-and-hold bound [s] ~ 0.394", sum_get(&bp, "t_eq_s"), "~",
           0.394);
    /* The firmware's PID with the paper preset in the ideal loop reproduces
     * the reference figures of docs/model.md (printed to 1 ms / 0.01 %): rise
     * (interpolated) 0.330 s, 2.63 %, settling (first sample in the band for
     * good) 1.034 s, 0.1 N m load: back in 2 % after 0.962 s. */
    printf("speedloop check: the paper's PID, ideal loop, against the reference figures\n");
    summary_t si;
    memset(&si, 0, sizeof si);
    opts_default(&o, AGV_PRESET_PAPER);
    if (run_ideal(&o, &si) != 0) {
        return -1;
    }
    expect(fabs(sum_get(&si, "rise_s") - 0.330) <= 0.5e-3 + 1e-9, "rise [s] ~ 0.330",
           sum_get(&si, "rise_s"), "~", 0.330);
    expect(fabs(sum_get(&si, "overshoot_pct") - 2.63) <= 0.05, "overshoot [%] ~ 2.63",
           sum_get(&si, "overshoot_pct"), "~", 2.63);
    expect(fabs(sum_get(&si, "settle_sample_s") - 1.034) <= 0.5e-3 + 1e-9,
           "2 % settling [s] ~ 1.034", sum_get(&si, "settle_sample_s"), "~", 1.034);
    expect(fabs(sum_get(&si, "load_recovery_sample_s") - 0.962) <= 0.5e-3 + 1e-9,
           "load recovery [s] ~ 0.962", sum_get(&si, "load_recovery_sample_s"), "~", 0.962);
    return 0;
}

/* The default plant's 2 % band bound for 0 -> 6 rad/s [s], or NAN. */
static double default_band_bound(void)
{
    opts_t o;
    summary_t bd;
    opts_default(&o, AGV_PRESET_DEFAULT);
    memset(&bd, 0, sizeof bd);
    if (run_bound(&o, &bd) != 0) {
        return (double)NAN;
    }
    const double t_band = sum_get(&bd, "t_band_s");
    /* Ordering: no control enters the band before full voltage does, and
     * holding the band is easier than landing exactly. */
    expect(sum_get(&bd, "t_full_band_s") <= t_band && t_band <= sum_get(&bd, "t_eq_s"),
           "default: full-V entry <= band bound <= equilibrium", t_band, "in",
           sum_get(&bd, "t_eq_s"));
    return t_band;
}

/* 2. Jack stand, 0 -> 6 rad/s at 1 kHz (and faster loops). */
static int check_jack_steps(double t_band)
{
    const double rates[] = {1000.0, 2000.0, 5000.0, 10000.0};
    for (size_t k = 0; k < sizeof rates / sizeof rates[0]; k++) {
        printf("speedloop check: jack stand 0 -> 6 rad/s, 10 N m load step, %.0f Hz\n",
               rates[k]);
        opts_t o;
        opts_default(&o, AGV_PRESET_DEFAULT);
        o.rate_hz = rates[k];
        o.fine = (int)fmax(1.0, floor(10000.0 / rates[k] + 0.5));
        jack_step(&o);
        summary_t s;
        memset(&s, 0, sizeof s);
        if (run_step(&o, &s) != 0) {
            return -1;
        }
        expect(sum_get(&s, "settle_s") <= 1.5 * t_band, "2 % settling [s] <= 1.5 x bound",
               sum_get(&s, "settle_s"), "<=", 1.5 * t_band);
        expect(sum_get(&s, "overshoot_pct") <= 2.0, "overshoot [%] <= 2",
               sum_get(&s, "overshoot_pct"), "<=", 2.0);
        expect(fabs(sum_get(&s, "ss_err_pct")) < 0.1, "|steady-state error| [%] < 0.1",
               fabs(sum_get(&s, "ss_err_pct")), "<", 0.1);
        expect(isfinite(sum_get(&s, "load_recovery_s")),
               "load step recovered (back in 2 % band) [s]", sum_get(&s, "load_recovery_s"),
               "<", o.t_end_s - o.t_load_s);
        expect(fabs(sum_get(&s, "load_ss_err_pct")) < 0.5,
               "|steady-state error under load| [%] < 0.5", fabs(sum_get(&s, "load_ss_err_pct")),
               "<", 0.5);
    }
    return 0;
}

/* 3. A loop that depends on the motor model degrades gracefully: the
 * plant's inertia +20 % and resistance -10 % against the preset. */
static int check_mismatch(double t_band)
{
    printf("speedloop check: jack stand 0 -> 6 rad/s, plant J +20 %% and R -10 %% "
           "against the preset\n");
    opts_t o;
    opts_default(&o, AGV_PRESET_DEFAULT);
    jack_step(&o);
    o.plant_j_scale = 1.2;
    o.plant_r_scale = 0.9;
    summary_t s;
    memset(&s, 0, sizeof s);
    if (run_step(&o, &s) != 0) {
        return -1;
    }
    expect(sum_get(&s, "overshoot_pct") <= 5.0, "overshoot [%] <= 5",
           sum_get(&s, "overshoot_pct"), "<=", 5.0);
    expect(sum_get(&s, "settle_s") <= 3.0 * t_band, "2 % settling [s] <= 3 x bound",
           sum_get(&s, "settle_s"), "<=", 3.0 * t_band);
    return 0;
}

/* 4. The same step with the default limits on (wheel acceleration,
 * deceleration and jerk), and back to 0 at 0.75 s: the reference keeps
 * them, and the wheel's true acceleration, deceleration and jerk (over
 * 20 ms) too. */
static int check_limits_on(void)
{
    printf("speedloop check: jack stand 0 -> 6 rad/s with the default wheel limits\n");
    opts_t o;
    opts_default(&o, AGV_PRESET_DEFAULT);
    (void)add_override(&o, "current_limit_a", 0.0f);
    o.load_nm = 0.0;
    o.t_end_s = 1.5;
    o.t_back_s = 0.75;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    summary_t s;
    memset(&s, 0, sizeof s);
    if (run_step(&o, &s) != 0) {
        return -1;
    }
    const double a_lim = 1.02 * (double)p.wheel_accel_rad_s2;
    const double d_lim = 1.02 * (double)p.wheel_decel_rad_s2;
    const double j_lim = 1.02 * (double)p.wheel_jerk_rad_s3;
    expect(sum_get(&s, "ref_accel_max") <= a_lim, "reference acceleration [rad/s^2] <= 1.02 x limit",
           sum_get(&s, "ref_accel_max"), "<=", a_lim);
    expect(sum_get(&s, "ref_jerk_max") <= j_lim, "reference jerk [rad/s^3] <= 1.02 x limit",
           sum_get(&s, "ref_jerk_max"), "<=", j_lim);
    expect(sum_get(&s, "ref_decel_max") <= d_lim, "reference deceleration [rad/s^2] <= 1.02 x limit",
           sum_get(&s, "ref_decel_max"), "<=", d_lim);
    expect(sum_get(&s, "true_accel_max_20ms") <= a_lim,
           "wheel acceleration, 20 ms [rad/s^2] <= 1.02 x limit",
           sum_get(&s, "true_accel_max_20ms"), "<=", a_lim);
    expect(sum_get(&s, "true_decel_max_20ms") <= d_lim &&
               sum_get(&s, "true_decel_max_20ms") >= 0.9 * (double)p.wheel_decel_rad_s2,
           "wheel deceleration, 20 ms [rad/s^2] <= 1.02 x limit (and reached)",
           sum_get(&s, "true_decel_max_20ms"), "<=", d_lim);
    expect(sum_get(&s, "true_jerk_max_20ms") <= j_lim,
           "wheel jerk, 20 ms [rad/s^3] <= 1.02 x limit", sum_get(&s, "true_jerk_max_20ms"),
           "<=", j_lim);
    expect(sum_get(&s, "overshoot_pct") <= 2.0, "overshoot [%] <= 2",
           sum_get(&s, "overshoot_pct"), "<=", 2.0);
    return 0;
}

/* 5. On the vehicle: the turning scenario. */
static int check_turning(void)
{
    printf("speedloop check: turning scenario on the ground, 1 kHz\n");
    opts_t o;
    opts_default(&o, AGV_PRESET_DEFAULT);
    summary_t st;
    memset(&st, 0, sizeof st);
    if (run_turning(&o, &st, "turning") != 0) {
        return -1;
    }
    expect(sum_get(&st, "rms_err_pct") < 1.0, "RMS wheel-speed error [% of peak] < 1",
           sum_get(&st, "rms_err_pct"), "<", 1.0);
    return 0;
}

int check_suite(void)
{
    g_fail = 0;
    const double t_band = default_band_bound();
    if (check_paper_figures() != 0 || check_jack_steps(t_band) != 0 ||
        check_mismatch(t_band) != 0 || check_limits_on() != 0 || check_turning() != 0) {
        return 1;
    }
    printf("speedloop check: %s (%d failed)\n", g_fail == 0 ? "all passed" : "FAILED", g_fail);
    return g_fail == 0 ? 0 : 1;
}
