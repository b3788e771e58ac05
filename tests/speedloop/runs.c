/* The step, ideal and turning runs (speedloop.h). */
#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "speedloop.h"
#include "scenario/scenario.h"
#include "support/step_metrics.h"

/* ---- the jack-stand step run ------------------------------------------------------------- */

#define PREROLL_TICKS 20

/* One jack-stand step: W1's true speed sampled `fine` times per tick into
 * y (n_ticks * fine + 1 samples), the voltage statistics of the interval
 * before the load step. */
typedef struct {
    double *y;
    double *ref;         /* W1's reference per tick (n_ticks) */
    size_t n;
    size_t n_ticks;
    double h;            /* truth sample spacing */
    long k_load;         /* tick of the load step */
    double v_max_abs;    /* largest |voltage| after the step */
    double v_ss_rms;     /* RMS voltage over the second half before the load step */
} step_trace_t;

static void set_step_inputs(const opts_t *o, long k, sim_plant_t *plant, long k_load,
                            agv_control_input_t *in)
{
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        const bool stepped = o->wheels == 4 || i == 0;
        const bool back = o->t_back_s > 0.0 && (double)k * (1.0 / o->rate_hz) >= o->t_back_s;
        in->wheel_rad_s[i] = (k >= 0 && stepped && !back) ? (float)o->step_rad_s : 0.0f;
    }
    if (k == k_load && o->load_nm != 0.0) {
        for (unsigned i = 0; i < AGV_WHEEL_COUNT; i++) {
            if (o->wheels == 4 || i == 0) {
                sim_plant_set_load_torque(plant, i, o->load_nm);
            }
        }
    }
}

static int simulate_step(const opts_t *o, const agv_control_config_t *cfg, sim_plant_t *plant,
                         FILE *tr, step_trace_t *st_out)
{
    const double dt = (double)cfg->dt_s;
    const long n_ticks = (long)ceil(o->t_end_s / dt - 1e-9);
    const int fine = o->fine;
    step_trace_t r = {.n = (size_t)(n_ticks * fine) + 1, .h = dt / (double)fine,
                      .k_load = (long)floor(o->t_load_s / dt + 0.5)};
    r.n_ticks = (size_t)n_ticks;
    r.y = calloc(r.n, sizeof *r.y);
    r.ref = calloc(r.n_ticks, sizeof *r.ref);
    if (r.y == NULL || r.ref == NULL) {
        free(r.y);
        free(r.ref);
        return -ENOMEM;
    }
    agv_control_state_t st;
    agv_control_reset(&st);
    agv_control_input_t in;
    memset(&in, 0, sizeof in);
    in.kind = AGV_CMD_WHEELS;
    in.cmd_new = true; /* a fresh command every tick: the loop's own step response */
    in.outputs_enabled = true;
    agv_control_output_t out;
    double v_sum_sq = 0.0;
    long v_n = 0;
    for (long k = -PREROLL_TICKS; k < n_ticks; k++) {
        set_step_inputs(o, k, plant, r.k_load, &in);
        read_inputs(plant, &in);
        sim_plant_adc_mark(plant); /* the tick is stepped in `fine` pieces */
        /* The reference model's speed at t_k (dynamic mode), for the trace. */
        const double w_model = (double)st.speed_ff[0].w_rad_s;
        agv_control_step(&st, cfg, &in, &out);
        drive(plant, &out, true);
        if (k >= 0) {
            r.ref[k] = (double)out.wheel_ref_rad_s[0];
            const double v = (double)out.voltage_v[0];
            r.v_max_abs = fmax(r.v_max_abs, fabs(v));
            if (k >= r.k_load / 2 && k < r.k_load) {
                v_sum_sq += v * v;
                v_n++;
            }
        }
        for (int j = 0; j < fine; j++) {
            if (k >= 0) {
                sim_plant_truth_t t;
                sim_plant_truth(plant, &t);
                const size_t idx = (size_t)(k * fine + j);
                r.y[idx] = t.wheel_rad_s[0];
                if (tr != NULL) {
                    fprintf(tr, "%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n", (double)idx * r.h,
                            t.wheel_rad_s[0], (double)out.wheel_ref_rad_s[0],
                            (double)out.wheel_rad_s[0], w_model, (double)out.voltage_v[0],
                            t.current_a[0], plant->load_torque_nm[0]);
                }
            }
            if (sim_plant_step(plant, r.h) != 0) {
                free(r.y);
                free(r.ref);
                return -EINVAL;
            }
        }
    }
    sim_plant_truth_t t;
    sim_plant_truth(plant, &t);
    r.y[r.n - 1] = t.wheel_rad_s[0];
    r.v_ss_rms = v_n > 0 ? sqrt(v_sum_sq / (double)v_n) : (double)NAN;
    *st_out = r;
    return 0;
}

/* Largest |first| and |second| difference quotient of x (spacing h). */
/* Largest first difference while |x| grows (d1) and while it falls
 * (d1_down: the deceleration limit's), and largest second difference. */
static void max_rates(const double *x, size_t n, double h, double *d1, double *d1_down,
                      double *d2)
{
    *d1 = 0.0;
    *d1_down = 0.0;
    *d2 = 0.0;
    for (size_t k = 1; k < n; k++) {
        const double dx = x[k] - x[k - 1];
        if (dx * x[k] >= 0.0) {
            *d1 = fmax(*d1, fabs(dx) / h);
        } else {
            *d1_down = fmax(*d1_down, fabs(dx) / h);
        }
        if (k >= 2) {
            *d2 = fmax(*d2, fabs(x[k] - 2.0 * x[k - 1] + x[k - 2]) / (h * h));
        }
    }
}

/* Centred moving average of width w samples (shorter at the ends). */
static void box(const double *x, double *out, size_t n, size_t w)
{
    for (size_t k = 0; k < n; k++) {
        const size_t lo = k >= w / 2 ? k - w / 2 : 0;
        const size_t hi = k + w / 2 < n ? k + w / 2 : n - 1;
        double acc = 0.0;
        for (size_t j = lo; j <= hi; j++) {
            acc += x[j];
        }
        out[k] = acc / (double)(hi - lo + 1);
    }
}

/* The truth's acceleration and jerk over a window: the speed averaged over
 * the window, differentiated, averaged again and differentiated; the
 * largest of each away from the ends. The tick-scale ripple of a digital
 * loop (voltage held per tick, one encoder count) is not motion a payload
 * feels; the window says what is meant. */
static void windowed_rates(const step_trace_t *r, double window_s, double *a_max,
                           double *a_down_max, double *j_max)
{
    const size_t w = (size_t)fmax(1.0, floor(window_s / r->h + 0.5));
    double *s = calloc(r->n, sizeof *s);
    double *a = calloc(r->n, sizeof *a);
    *a_max = NAN;
    *a_down_max = NAN;
    *j_max = NAN;
    if (s != NULL && a != NULL && r->n > 4 * w) {
        box(r->y, s, r->n, w);
        for (size_t k = 1; k + 1 < r->n; k++) {
            a[k] = (s[k + 1] - s[k - 1]) / (2.0 * r->h);
        }
        box(a, s, r->n, w);
        *a_max = 0.0;
        *a_down_max = 0.0;
        *j_max = 0.0;
        for (size_t k = 2 * w; k + 2 * w < r->n; k++) {
            /* acceleration while |W| grows, deceleration while it falls */
            if (s[k] * r->y[k] >= 0.0) {
                *a_max = fmax(*a_max, fabs(s[k]));
            } else {
                *a_down_max = fmax(*a_down_max, fabs(s[k]));
            }
            *j_max = fmax(*j_max, fabs(s[k + 1] - s[k - 1]) / (2.0 * r->h));
        }
    }
    free(s);
    free(a);
}

/* The step's figures: rise, overshoot, settling, steady state. */
static void report_step(const opts_t *o, const agv_control_config_t *cfg,
                        const step_trace_t *r, summary_t *s)
{
    const double dt = (double)cfg->dt_s;
    const double w_target = o->step_rad_s;
    const size_t n_pre = (size_t)(r->k_load * o->fine);
    const step_metrics_t sm = step_metrics(r->y, n_pre, r->h, 0.0, w_target, BAND_FRAC);
    /* Steady state: the second half of the interval before the load step. */
    double acc = 0.0, acc2 = 0.0;
    size_t cnt = 0;
    for (size_t k = n_pre / 2; k < n_pre; k++) {
        acc += r->y[k] - w_target;
        acc2 += (r->y[k] - w_target) * (r->y[k] - w_target);
        cnt++;
    }
    const double ss_mean = acc / (double)cnt;
    const double ss_rms = sqrt(acc2 / (double)cnt);
    sum_add(s, "rate_hz", 1.0 / dt);
    sum_add(s, "noise_a", o->noise_a);
    sum_add(s, "t_load_s", o->t_load_s);
    sum_add(s, "obs_bw", (double)cfg->encoder[0].observer_bandwidth_rad_s);
    sum_add(s, "kp", (double)cfg->pid[0].kp_v_s_rad);
    sum_add(s, "ki", (double)cfg->pid[0].ki_v_rad);
    sum_add(s, "ff_mode", (double)cfg->feedforward);
    sum_add(s, "ff_v_margin", (double)cfg->speed_ff[0].v_margin);
    sum_add(s, "ff_model_step_s", (double)cfg->speed_ff[0].model_ticks * dt);
    sum_add(s, "rad_per_count", (double)agv_encoder_rad_per_count(&cfg->encoder[0]));
    sum_add(s, "w_target", w_target);
    sum_add(s, "rise_s", sm.rise_s);
    sum_add(s, "overshoot_pct", sm.overshoot_pct);
    sum_add(s, "settle_s", sm.settling_s);
    sum_add(s, "settle_sample_s", sm.settling_sample_s);
    sum_add(s, "peak", sm.peak);
    sum_add(s, "ss_err_pct", ss_mean / w_target * 100.0);
    sum_add(s, "ss_rms_pct", ss_rms / w_target * 100.0);
    double ref_a = 0.0;
    double ref_j = 0.0;
    double ref_d = 0.0;
    max_rates(r->ref, r->n_ticks, dt, &ref_a, &ref_d, &ref_j);
    double true_a = 0.0;
    double true_j = 0.0;
    double true_d = 0.0;
    windowed_rates(r, 0.02, &true_a, &true_d, &true_j);
    sum_add(s, "ref_accel_max", ref_a);
    sum_add(s, "ref_jerk_max", ref_j);
    sum_add(s, "ref_decel_max", ref_d);
    sum_add(s, "true_accel_max_20ms", true_a);
    sum_add(s, "true_decel_max_20ms", true_d);
    sum_add(s, "true_jerk_max_20ms", true_j);
    sum_add(s, "v_max_abs", r->v_max_abs);
    sum_add(s, "v_ss_rms", r->v_ss_rms);
}

/* The load step's figures: dip, its time, recovery, steady state. */
static void report_load(const opts_t *o, const step_trace_t *r, summary_t *s)
{
    const double w_target = o->step_rad_s;
    const size_t n_pre = (size_t)(r->k_load * o->fine);
    const double *yl = r->y + n_pre;
    const size_t nl = r->n - n_pre;
    double lowest = yl[0];
    size_t k_low = 0;
    for (size_t k = 0; k < nl; k++) {
        if (yl[k] < lowest) {
            lowest = yl[k];
            k_low = k;
        }
    }
    const double rec = step_settling_time(yl, nl, r->h, w_target, BAND_FRAC * w_target);
    double acc_l = 0.0;
    size_t cnt_l = 0;
    for (size_t k = nl / 2; k < nl; k++) {
        acc_l += yl[k] - w_target;
        cnt_l++;
    }
    sum_add(s, "load_nm", o->load_nm);
    sum_add(s, "load_dip", w_target - lowest);
    sum_add(s, "load_dip_time_s", (double)k_low * r->h);
    sum_add(s, "load_recovery_s", rec);
    sum_add(s, "load_ss_err_pct", acc_l / (double)cnt_l / w_target * 100.0);
}

int run_step(const opts_t *o, summary_t *s)
{
    agv_control_config_t cfg;
    sim_plant_t plant;
    if (make_controller(o, &cfg) != 0 || make_plant(o, &plant, SIM_JACK_STAND) != 0) {
        return -EINVAL;
    }
    FILE *tr = NULL;
    if (trace_open(o->trace, "t_s,w_true,w_ref,w_meas,w_model,voltage_v,current_a,load_nm",
                   &tr) != 0) {
        return -EIO;
    }
    step_trace_t r;
    const int rc = simulate_step(o, &cfg, &plant, tr, &r);
    if (tr != NULL) {
        fclose(tr);
    }
    if (rc != 0) {
        return rc;
    }
    report_step(o, &cfg, &r, s);
    const long n_ticks = (long)ceil(o->t_end_s / (double)cfg.dt_s - 1e-9);
    if (o->load_nm != 0.0 && r.k_load < n_ticks) {
        report_load(o, &r, s);
    }
    free(r.y);
    free(r.ref);
    return 0;
}

/* ---- the ideal loop (the reference figures' convention) ------------------------------------- */

/*
 * The preset's PID (agv_pid_step, the firmware's own code) on the exact ZOH
 * of the plant's linear motor model, with a perfect speed measurement at
 * t_k and the output applied over [t_k, t_k + dt): the convention of the
 * reference figures of docs/model.md (no encoder, no observer). Static or Eq 22
 * feed-forward as configured (the dynamic mode needs the observer: not
 * here). Times at the control-rate samples.
 */
int run_ideal(const opts_t *o, summary_t *s)
{
    agv_control_config_t cfg;
    sim_plant_t plant;
    if (make_controller(o, &cfg) != 0 || make_plant(o, &plant, SIM_JACK_STAND) != 0) {
        return -EINVAL;
    }
    const double dt = (double)cfg.dt_s;
    lin_motor_t m;
    lin_motor_from_plant(&m, &plant, dt);
    const double w_target = o->step_rad_s;
    const long n = (long)ceil(o->t_end_s / dt - 1e-9);
    const long k_load = (long)floor(o->t_load_s / dt + 0.5);
    double *y = calloc((size_t)n + 1, sizeof *y);
    if (y == NULL) {
        return -ENOMEM;
    }
    agv_pid_state_t pid;
    agv_pid_activate(&pid, 0.0f, 0.0f);
    double x[2] = {0.0, 0.0};
    for (long k = 0; k <= n; k++) {
        y[k] = x[0];
        if (k == n) {
            break;
        }
        float ff = 0.0f;
        if (cfg.feedforward == AGV_FF_EQ22) {
            ff = (float)w_target / cfg.wheel_motor[0].no_load_speed_rad_s * cfg.wheel_motor[0].supply_v;
        } else if (cfg.feedforward == AGV_FF_MODEL_STATIC) {
            ff = agv_motor_steady_voltage(&cfg.wheel_motor[0], (float)w_target, 0.0f);
        }
        const float vmax = cfg.max_duty * (float)m.vmax;
        const agv_pid_result_t r =
            agv_pid_step(&pid, &cfg.pid[0], (float)w_target, (float)x[0], ff, -vmax, vmax, cfg.dt_s);
        lin_step(&m, x, (double)r.output_v, k >= k_load ? o->load_nm : 0.0);
    }
    if (o->trace != NULL) {
        FILE *tr = fopen(o->trace, "w");
        if (tr == NULL) {
            perror(o->trace);
            free(y);
            return -EIO;
        }
        fprintf(tr, "t_s,w_true\n");
        for (long k = 0; k <= n; k++) {
            fprintf(tr, "%.9g,%.9g\n", (double)k * dt, y[k]);
        }
        fclose(tr);
    }
    const size_t n_pre = (size_t)k_load;
    const step_metrics_t sm = step_metrics(y, n_pre, dt, 0.0, w_target, BAND_FRAC);
    sum_add(s, "rate_hz", 1.0 / dt);
    sum_add(s, "t_load_s", o->t_load_s);
    sum_add(s, "w_target", w_target);
    sum_add(s, "rise_s", sm.rise_s);
    sum_add(s, "overshoot_pct", sm.overshoot_pct);
    sum_add(s, "settle_s", sm.settling_s);
    sum_add(s, "settle_sample_s", sm.settling_sample_s);
    double lowest = y[n_pre];
    for (long k = k_load; k <= n; k++) {
        lowest = fmin(lowest, y[k]);
    }
    sum_add(s, "load_nm", o->load_nm);
    sum_add(s, "load_dip", w_target - lowest);
    sum_add(s, "load_recovery_s",
            step_settling_time(y + n_pre, (size_t)(n + 1) - n_pre, dt, w_target,
                               BAND_FRAC * w_target));
    sum_add(s, "load_recovery_sample_s",
            step_settling_sample_time(y + n_pre, (size_t)(n + 1) - n_pre, dt, w_target,
                                      BAND_FRAC * w_target));
    free(y);
    return 0;
}

/* ---- the turning scenario on the vehicle ---------------------------------------------------- */

int run_turning(const opts_t *o, summary_t *s, const char *spec)
{
    agv_control_config_t cfg;
    sim_plant_t plant;
    sim_scenario_t sc;
    if (make_controller(o, &cfg) != 0 || make_plant(o, &plant, SIM_ON_GROUND) != 0 ||
        sim_scenario_parse(spec, &sc) != 0) {
        return -EINVAL;
    }
    const double dt = (double)cfg.dt_s;
    const long n_ticks = (long)ceil(sim_scenario_duration(&sc) / dt - 1e-9);
    const long cmd_every =
        o->cmd_period_s > 0.0 ? (long)floor(o->cmd_period_s / dt + 0.5) : 1;
    FILE *tr = NULL;
    if (trace_open(o->trace, "t_s,w1_ref,w1_true,w2_ref,w2_true,w3_ref,w3_true,w4_ref,w4_true",
                   &tr) != 0) {
        return -EIO;
    }
    agv_control_state_t st;
    agv_control_reset(&st);
    agv_control_input_t in;
    memset(&in, 0, sizeof in);
    in.kind = AGV_CMD_TWIST_WORLD;
    in.outputs_enabled = true;
    agv_control_output_t out;
    double err2 = 0.0, err_max = 0.0, peak_ref = 0.0;
    double err2_wheel[AGV_WHEEL_COUNT] = {0};
    long cnt = 0;
    const int decim = (int)fmax(1.0, floor(0.001 / dt + 0.5)); /* trace every 1 ms */
    for (long k = 0; k < n_ticks; k++) {
        const double t = (double)k * dt;
        in.cmd_new = k % cmd_every == 0;
        if (in.cmd_new) {
            double vx, vy, wz;
            bool world;
            sim_scenario_twist(&sc, t, &vx, &vy, &wz, &world);
            in.kind = world ? AGV_CMD_TWIST_WORLD : AGV_CMD_TWIST_BODY;
            in.twist = (agv_twist_t){(float)vx, (float)vy, (float)wz};
        }
        read_inputs(&plant, &in);
        agv_control_step(&st, &cfg, &in, &out);
        drive(&plant, &out, true);
        sim_plant_truth_t tt;
        sim_plant_truth(&plant, &tt);
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            const double e = tt.wheel_rad_s[i] - (double)out.wheel_ref_rad_s[i];
            err2 += e * e;
            err2_wheel[i] += e * e;
            err_max = fmax(err_max, fabs(e));
            peak_ref = fmax(peak_ref, fabs((double)out.wheel_ref_rad_s[i]));
        }
        cnt++;
        if (tr != NULL && k % decim == 0) {
            fprintf(tr, "%.6f", t);
            for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
                fprintf(tr, ",%.6g,%.6g", (double)out.wheel_ref_rad_s[i], tt.wheel_rad_s[i]);
            }
            fprintf(tr, "\n");
        }
        if (sim_plant_step(&plant, dt) != 0) {
            if (tr != NULL) {
                fclose(tr);
            }
            return -EINVAL;
        }
    }
    if (tr != NULL) {
        fclose(tr);
    }
    const double rms = sqrt(err2 / (double)(cnt * AGV_WHEEL_COUNT));
    sum_add(s, "rate_hz", 1.0 / dt);
    sum_add(s, "noise_a", o->noise_a);
    sum_add(s, "cmd_period_s", o->cmd_period_s);
    sum_add(s, "vehicle_mass_kg", sim_plant_mass_kg(&plant));
    sum_add(s, "peak_ref", peak_ref);
    sum_add(s, "rms_err", rms);
    sum_add(s, "rms_err_pct", rms / peak_ref * 100.0);
    sum_add(s, "max_err", err_max);
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        char key[24];
        snprintf(key, sizeof key, "rms_w%d", i + 1);
        sum_add(s, key, sqrt(err2_wheel[i] / (double)cnt));
    }
    return 0;
}

