/*
 * speedloop: the firmware's speed loop, closed around the simulated plant.
 *
 * Runs the real agv_control_step() (configuration from a parameter preset
 * plus overrides) against sim_host/plant/plant.c at a chosen control rate. Each
 * tick: read the plant's latched sensors (encoder counts, noisy currents,
 * supply) at t_k, compute, drive the bridges with the duty over
 * [t_k, t_k + dt) while the plant integrates. Everything is judged on the
 * plant's TRUE wheel speed, sampled `fine` times per tick.
 *
 * Runs:
 *   bound     minimum-time bounds of the plant's motor model (no controller)
 *   step      jack stand, WHEELS command 0 -> W at t = 0, then a load-torque
 *             step; rise, overshoot, settling, steady-state error, dip,
 *             recovery
 *   ideal     the preset's PID on the exact linear motor model with a perfect
 *             speed measurement (the convention of the reference figures in
 *             docs/model.md, PID on the Table 1 plant)
 *   turning   on the ground, the turning scenario (TWIST_WORLD), RMS of
 *             W_true - W_ref over all wheels and ticks
 *   check     the asserted suite (make test-speedloop)
 *
 * Output: one "key=value" summary line per run on stdout (also appended to
 * --summary FILE as a CSV row), and a per-sample trace with --trace FILE.
 *
 * Host test code: double precision for the plant and the metrics; the
 * controller itself is the float firmware.
 */
#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "agv/control.h"
#include "agv/params.h"
#include "plant/plant.h"
#include "scenario/scenario.h"
#include "support/step_metrics.h"

#define MAX_OVERRIDES 32
#define BAND_FRAC 0.02

/* ---- options ------------------------------------------------------------------ */

typedef struct {
    char name[48];
    float value;
} override_t;

typedef struct {
    agv_preset_t preset;
    double rate_hz;
    double noise_a;          /* sigma of the current-measurement noise */
    int fine;                /* truth samples per control tick */
    int wheels;              /* 1: only W1 is stepped; 4: all four */
    double step_rad_s;       /* W */
    double load_nm;          /* load-torque step (0: none) */
    double t_load_s;         /* after the speed step */
    double t_end_s;          /* after the speed step */
    double cmd_period_s;     /* turning: host command period (0: every tick) */
    double plant_j_scale;    /* robustness study: plant inertia x this */
    double plant_r_scale;
    bool paper_wheel_j;      /* paper preset: add the wheel inertia (default off) */
    const char *trace;
    const char *summary;
    const char *label;
    override_t ov[MAX_OVERRIDES];
    int nov;
} opts_t;

static void opts_default(opts_t *o, agv_preset_t preset)
{
    memset(o, 0, sizeof *o);
    o->preset = preset;
    o->rate_hz = 1000.0;
    o->noise_a = 0.05;
    o->fine = 10;
    o->wheels = 4;
    o->cmd_period_s = 0.02;
    o->plant_j_scale = 1.0;
    o->plant_r_scale = 1.0;
    o->label = "";
    if (preset == AGV_PRESET_PAPER) {
        o->step_rad_s = 1.0;
        o->load_nm = 0.1;
        o->t_load_s = 4.0;
        o->t_end_s = 8.0;
    } else {
        o->step_rad_s = 6.0;
        o->load_nm = 10.0;
        o->t_load_s = 0.2;
        o->t_end_s = 0.4;
    }
}

static int add_override(opts_t *o, const char *name, float value)
{
    if (o->nov >= MAX_OVERRIDES || strlen(name) >= sizeof o->ov[0].name) {
        return -EINVAL;
    }
    snprintf(o->ov[o->nov].name, sizeof o->ov[o->nov].name, "%s", name);
    o->ov[o->nov].value = value;
    o->nov++;
    return 0;
}

/* ---- controller and plant set-up ----------------------------------------------------- */

/* Parameters of the preset with the overrides; the control period follows
 * the rate where the parameter range allows it (>= 250 us). */
static int make_params(const opts_t *o, agv_params_t *p)
{
    agv_params_load_preset(p, o->preset);
    const double period_us = 1e6 / o->rate_hz;
    const double rounded = floor(period_us + 0.5);
    if (rounded >= 250.0 && fabs(rounded - period_us) < 1e-6) {
        const agv_param_desc_t *d = agv_param_find_name("control_period_us");
        if (d == NULL || agv_param_set(p, d->id, (float)rounded, false) != AGV_PARAM_OK) {
            return -EINVAL;
        }
    }
    for (int k = 0; k < o->nov; k++) {
        const agv_param_desc_t *d = agv_param_find_name(o->ov[k].name);
        if (d == NULL) {
            fprintf(stderr, "speedloop: unknown parameter %s\n", o->ov[k].name);
            return -EINVAL;
        }
        if (agv_param_set(p, d->id, o->ov[k].value, false) != AGV_PARAM_OK) {
            fprintf(stderr, "speedloop: %s = %g rejected\n", o->ov[k].name,
                    (double)o->ov[k].value);
            return -EINVAL;
        }
    }
    return 0;
}

static int make_controller(const opts_t *o, agv_control_config_t *cfg)
{
    agv_params_t p;
    if (make_params(o, &p) != 0 || agv_control_config_from_params(cfg, &p) != 0) {
        return -EINVAL;
    }
    const double dt = 1.0 / o->rate_hz;
    if (fabs((double)cfg->dt_s - dt) > 1e-9) {
        /* Faster than the parameter range allows (study only): rebuild the
         * rate-dependent parts of the configuration for this period. */
        agv_control_config_set_dt(cfg, (float)dt);
    }
    return 0;
}

static int make_plant(const opts_t *o, sim_plant_t *plant, sim_support_t support)
{
    sim_plant_params_t pp;
    const sim_plant_preset_t sp =
        o->preset == AGV_PRESET_PAPER ? SIM_PRESET_PAPER : SIM_PRESET_DEFAULT;
    if (sim_plant_params_from_preset(&pp, sp) != 0) {
        return -EINVAL;
    }
    if (o->preset == AGV_PRESET_PAPER && !o->paper_wheel_j) {
        /* Table 1's J is the whole drive train of the paper's model: the
         * reference figures (docs/model.md, PID on the Table 1 plant) are for
         * exactly that plant. */
        pp.wheel_inertia_kg_m2 = 0.0;
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        pp.motor[k].inertia_kg_m2 *= o->plant_j_scale;
        pp.motor[k].resistance_ohm *= o->plant_r_scale;
    }
    pp.current_noise_sigma_a = o->noise_a;
    if (sim_plant_init(plant, &pp) != 0) {
        return -EINVAL;
    }
    sim_plant_set_support(plant, support);
    return 0;
}

static void read_inputs(const sim_plant_t *plant, agv_control_input_t *in)
{
    const sim_plant_sensors_t *s = sim_plant_sensors(plant);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        in->encoder_counts[k] = s->encoder_counts[k];
        in->current_a[k] = (float)s->current_a[k];
    }
    in->supply_v = (float)s->supply_v;
}

static void drive(sim_plant_t *plant, const agv_control_output_t *out, bool enabled)
{
    double duty[AGV_WHEEL_COUNT];
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        duty[k] = (double)out->duty[k];
    }
    sim_plant_set_bridges(plant, enabled ? AGV_BRIDGE_DRIVE : AGV_BRIDGE_COAST, duty);
}

/* ---- the plant's motor model and the minimum-time bounds ------------------------------- */

/* Linear 2-state model of one wheel of the plant on the jack stand:
 * x = [w, i], J w' = Kt i - b w - T, L i' = V - R i - Ke w. */
typedef struct {
    double r, l, kt, ke, j, b, vmax;
    double ad[2][2], bv[2], bt[2]; /* exact ZOH over h */
    double h;
} lin_motor_t;

/* exp(M) for a small dense matrix by scaling and squaring with a Taylor
 * series (double; config-free host code). n <= 4. */
static void expm_small(int n, double m_in[4][4], double e[4][4])
{
    double norm = 0.0;
    for (int i = 0; i < n; i++) {
        double row = 0.0;
        for (int j = 0; j < n; j++) {
            row += fabs(m_in[i][j]);
        }
        norm = fmax(norm, row);
    }
    int s = 0;
    while (norm > 0.25 && s < 60) {
        norm *= 0.5;
        s++;
    }
    const double scale = ldexp(1.0, -s);
    double a[4][4], term[4][4], sum[4][4];
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) {
            a[i][j] = m_in[i][j] * scale;
            term[i][j] = (i == j) ? 1.0 : 0.0;
            sum[i][j] = term[i][j];
        }
    }
    for (int k = 1; k <= 18; k++) {
        double next[4][4];
        for (int i = 0; i < n; i++) {
            for (int j = 0; j < n; j++) {
                double acc = 0.0;
                for (int q = 0; q < n; q++) {
                    acc += term[i][q] * a[q][j];
                }
                next[i][j] = acc / (double)k;
            }
        }
        for (int i = 0; i < n; i++) {
            for (int j = 0; j < n; j++) {
                term[i][j] = next[i][j];
                sum[i][j] += term[i][j];
            }
        }
    }
    for (int r = 0; r < s; r++) {
        double sq[4][4];
        for (int i = 0; i < n; i++) {
            for (int j = 0; j < n; j++) {
                double acc = 0.0;
                for (int q = 0; q < n; q++) {
                    acc += sum[i][q] * sum[q][j];
                }
                sq[i][j] = acc;
            }
        }
        memcpy(sum, sq, sizeof sum);
    }
    memcpy(e, sum, sizeof sum);
}

static void lin_motor_set_h(lin_motor_t *m, double h)
{
    double a[4][4] = {{0}};
    a[0][0] = -m->b / m->j;
    a[0][1] = m->kt / m->j;
    a[0][3] = -1.0 / m->j; /* load torque input */
    a[1][0] = -m->ke / m->l;
    a[1][1] = -m->r / m->l;
    a[1][2] = 1.0 / m->l;  /* voltage input */
    double e[4][4];
    for (int i = 0; i < 4; i++) {
        for (int j = 0; j < 4; j++) {
            a[i][j] *= h;
        }
    }
    expm_small(4, a, e);
    for (int i = 0; i < 2; i++) {
        m->ad[i][0] = e[i][0];
        m->ad[i][1] = e[i][1];
        m->bv[i] = e[i][2];
        m->bt[i] = e[i][3];
    }
    m->h = h;
}

static void lin_motor_from_plant(lin_motor_t *m, const sim_plant_t *plant, double h)
{
    const sim_motor_params_t *mp = &plant->p.motor[0];
    m->r = mp->resistance_ohm;
    m->l = mp->inductance_h;
    m->kt = mp->torque_const_nm_a;
    m->ke = mp->back_emf_v_s_rad;
    m->j = sim_plant_wheel_inertia_kg_m2(plant, 0);
    m->b = mp->viscous_nm_s_rad + plant->p.jack_bearing_nm_s_rad;
    m->vmax = plant->p.supply_v;
    lin_motor_set_h(m, h);
}

static void lin_step(const lin_motor_t *m, double x[2], double v, double t_load)
{
    const double w = m->ad[0][0] * x[0] + m->ad[0][1] * x[1] + m->bv[0] * v + m->bt[0] * t_load;
    const double i = m->ad[1][0] * x[0] + m->ad[1][1] * x[1] + m->bv[1] * v + m->bt[1] * t_load;
    x[0] = w;
    x[1] = i;
}

/* Equilibrium at speed w against load T: current and voltage. */
static double lin_hold_current(const lin_motor_t *m, double w, double t_load)
{
    return (m->b * w + t_load) / m->kt;
}
static double lin_hold_voltage(const lin_motor_t *m, double w, double t_load)
{
    return m->r * lin_hold_current(m, w, t_load) + m->ke * w;
}

/* First time w crosses `level` upwards under +Vmax from x0 (NAN if not
 * within t_max), interpolated between samples. */
static double lin_full_crossing(const lin_motor_t *m, const double x0[2], double t_load,
                                double level, double t_max)
{
    double x[2] = {x0[0], x0[1]};
    /* Starting at or above the level (a load step at W): the crossing after
     * the dip counts. */
    bool below = x[0] < level;
    const long n = (long)ceil(t_max / m->h);
    for (long k = 0; k < n; k++) {
        const double prev = x[0];
        lin_step(m, x, m->vmax, t_load);
        if (!below) {
            below = x[0] < level;
            continue;
        }
        if (x[0] >= level) {
            return ((double)k + (level - prev) / (x[0] - prev)) * m->h;
        }
    }
    return NAN;
}

/*
 * One candidate of the bang-bang family: +Vmax on [0, t1), -Vmax on
 * [t1, t1 + d2), then the holding voltage of (W, T) forever (simulated up to
 * `horizon`). Reports the first entry into [W - band, W + band] from below
 * (NAN if none), whether the trajectory stays in the band from that entry
 * on, and the largest excursion above and below after the entry.
 */
typedef struct {
    double entry_s;
    double max_after;
    double min_after;
    double settle_s; /* end of the last interval outside the band */
    double first_peak; /* first local maximum of w after t1 (monotone in d2) */
} family_eval_t;

static family_eval_t lin_family(const lin_motor_t *m, const double x0[2], double t_load,
                                double w_target, double band, double t1, double d2,
                                double horizon)
{
    family_eval_t r = {NAN, -INFINITY, INFINITY, 0.0, NAN};
    double x[2] = {x0[0], x0[1]};
    const double v_hold = lin_hold_voltage(m, w_target, t_load);
    const long n = (long)ceil(horizon / m->h);
    const long n1 = (long)floor(t1 / m->h + 0.5);
    const long n2 = n1 + (long)floor(d2 / m->h + 0.5);
    bool inside = fabs(x[0] - w_target) <= band;
    bool entered = false; /* entry: crossing the lower edge upwards */
    for (long k = 0; k < n; k++) {
        const double v = k < n1 ? m->vmax : (k < n2 ? -m->vmax : v_hold);
        const double prev = x[0];
        lin_step(m, x, v, t_load);
        const bool now_inside = fabs(x[0] - w_target) <= band;
        if (!entered && prev < w_target - band && x[0] >= w_target - band) {
            r.entry_s = ((double)k + (w_target - band - prev) / (x[0] - prev)) * m->h;
            entered = true;
        }
        if (inside && !now_inside) {
            r.settle_s = NAN; /* left again: settle time updated on re-entry */
        }
        if (!inside && now_inside) {
            const double edge = prev < w_target ? w_target - band : w_target + band;
            r.settle_s = ((double)k + (edge - prev) / (x[0] - prev)) * m->h;
        }
        inside = now_inside;
        if (k >= n1 && isnan(r.first_peak) && x[0] < prev) {
            r.first_peak = prev;
        }
        if (entered) {
            r.max_after = fmax(r.max_after, x[0]);
            r.min_after = fmin(r.min_after, x[0]);
        }
    }
    if (!inside) {
        r.settle_s = NAN;
    }
    if (isnan(r.first_peak)) {
        r.first_peak = x[0];
    }
    return r;
}

/*
 * Earliest time after which |w - W| <= band can hold for ever under
 * |V| <= Vmax, from x0 with a constant load T, searched over the bang-bang
 * family above (the structure of the time-optimal solution: the exact
 * linear-programme solution of the discretised problem has this shape, see
 * docs/speed-loop.md). For each t1 the braking time d2 is the shortest that
 * keeps the peak inside; t1 is the latest for which the trajectory then also
 * stays above the lower edge. Returns 0 if the trajectory can stay inside
 * throughout (x0 inside and +Vmax from the start never leaves).
 */
static double lin_band_bound(const lin_motor_t *m, const double x0[2], double t_load,
                             double w_target, double band, double t1_lo, double t1_hi,
                             double horizon, double *t1_out, double *d2_out)
{
    const double up = w_target + band;
    const double lo = w_target - band;
    double entry_ok = NAN;
    double a = t1_lo, b = t1_hi;
    for (int it = 0; it < 60 && (it == 0 || b - a > 0.25 * m->h); it++) {
        const double t1 = (it == 0) ? t1_lo : 0.5 * (a + b);
        /* Shortest braking keeping the peak at or below the upper edge. */
        double da = 0.0, db = t1_hi;
        family_eval_t e = lin_family(m, x0, t_load, w_target, band, t1, db, horizon);
        bool ok = false;
        if (e.first_peak <= up) {
            for (int jt = 0; jt < 60 && db - da > 0.25 * m->h; jt++) {
                const double d2 = 0.5 * (da + db);
                const family_eval_t f =
                    lin_family(m, x0, t_load, w_target, band, t1, d2, horizon);
                if (f.first_peak <= up && !isnan(f.entry_s)) {
                    db = d2;
                } else {
                    da = d2;
                }
            }
            e = lin_family(m, x0, t_load, w_target, band, t1, db, horizon);
            ok = !isnan(e.entry_s) && e.max_after <= up && e.min_after >= lo;
        }
        if (it == 0) {
            if (!ok) {
                return NAN; /* the lower end must be viable (the equilibrium switch) */
            }
            entry_ok = e.entry_s;
            *t1_out = t1;
            *d2_out = db;
        } else if (ok) {
            a = t1;
            entry_ok = e.entry_s;
            *t1_out = t1;
            *d2_out = db;
        } else {
            b = t1;
        }
    }
    return entry_ok;
}

static double lin_equilibrium_bound(const lin_motor_t *m, const double x0[2], double t_load,
                                    double w_target, double t1_max, double *t1_out);

/* The band bound from x0 (below the band, or about to fall below it under a
 * load): t1 between the equilibrium switch and the full-voltage crossing of
 * W. */
static double lin_band_bound_from(const lin_motor_t *m, const double x0[2], double t_load,
                                  double w_target, double band, double horizon,
                                  double *t1_out, double *d2_out)
{
    const double t_cross = lin_full_crossing(m, x0, t_load, w_target, horizon);
    if (isnan(t_cross)) {
        return NAN;
    }
    double t1_eq = 0.0;
    (void)lin_equilibrium_bound(m, x0, t_load, w_target, t_cross, &t1_eq);
    return lin_band_bound(m, x0, t_load, w_target, band, t1_eq, t_cross, horizon, t1_out,
                          d2_out);
}

/* Time-optimal transfer to the equilibrium (W, T): +Vmax for t1, then
 * -Vmax until the current has fallen to the holding current; t1 chosen so
 * that w is then exactly W (bisection). Returns the arrival time. */
static double lin_equilibrium_bound(const lin_motor_t *m, const double x0[2], double t_load,
                                    double w_target, double t1_max, double *t1_out)
{
    const double i_hold = lin_hold_current(m, w_target, t_load);
    double a = 0.0, b = t1_max, arrival = NAN;
    for (int it = 0; it < 80 && b - a > 1e-3 * m->h; it++) {
        const double t1 = 0.5 * (a + b);
        double x[2] = {x0[0], x0[1]};
        const long n1 = (long)floor(t1 / m->h);
        for (long k = 0; k < n1; k++) {
            lin_step(m, x, m->vmax, t_load);
        }
        /* Remainder of t1 as a partial step at +Vmax. */
        lin_motor_t part = *m;
        const double rest = t1 - (double)n1 * m->h;
        if (rest > 0.0) {
            lin_motor_set_h(&part, rest);
            lin_step(&part, x, m->vmax, t_load);
        }
        double t = t1;
        long guard = (long)ceil(10.0 * t1_max / m->h);
        while (x[1] > i_hold && guard-- > 0) {
            double y[2] = {x[0], x[1]};
            lin_step(m, y, -m->vmax, t_load);
            if (y[1] <= i_hold) {
                /* Interpolate the arrival within the step. */
                const double f = (x[1] - i_hold) / (x[1] - y[1]);
                x[0] += f * (y[0] - x[0]);
                x[1] = i_hold;
                t += f * m->h;
                break;
            }
            x[0] = y[0];
            x[1] = y[1];
            t += m->h;
        }
        if (x[0] > w_target) {
            b = t1;
        } else {
            a = t1;
        }
        arrival = t;
        *t1_out = t1;
    }
    return arrival;
}

typedef struct {
    double t_full_s;       /* w reaches W under full voltage (the simple bound) */
    double t_full_band_s;  /* w reaches W (1 - 2 %) under full voltage */
    double simple_settle_s;/* full voltage until W, then the holding voltage: 2 % settling */
    double simple_overshoot_pct;
    double t_band_s;       /* earliest time after which the 2 % band can hold (exact) */
    double t_eq_s;         /* earliest arrival at the equilibrium (W, holding current) */
    double rise_full_s;    /* 10-90 % under full voltage */
    double load_dip_min;   /* smallest possible dip: +Vmax from the instant of the load step */
    double load_dip_delayed; /* ... when the reaction starts one control period later */
    double load_recovery_s;/* earliest time back in the band for good (0: need not leave) */
    double load_recovery_delayed_s;
    double v_hold;
    double i_peak_full;    /* current when w reaches W under full voltage */
    double tau_e_s, wn_rad_s, zeta;
    double band_t1_s, band_d2_s; /* the band-bound trajectory: +Vmax, -Vmax, hold */
    double eq_t1_s;              /* the equilibrium trajectory's switch */
} bounds_t;

static double lin_min_under_full(const lin_motor_t *m, const double x0[2], double t_load,
                                 double delay_s, double v_before, double horizon)
{
    double x[2] = {x0[0], x0[1]};
    double lowest = x[0];
    const long n = (long)ceil(horizon / m->h);
    const long nd = (long)floor(delay_s / m->h + 0.5);
    for (long k = 0; k < n; k++) {
        lin_step(m, x, k < nd ? v_before : m->vmax, t_load);
        lowest = fmin(lowest, x[0]);
        if (x[0] > x0[0]) {
            break; /* recovered above the start: the dip is over */
        }
    }
    return lowest;
}

static bounds_t compute_bounds(const lin_motor_t *m_in, double w_target, double load_nm,
                               double control_dt)
{
    lin_motor_t m = *m_in;
    bounds_t bd;
    memset(&bd, 0, sizeof bd);
    const double x0[2] = {0.0, 0.0};
    const double band = BAND_FRAC * w_target;
    /* Natural time scales: the step h resolves the fastest one. */
    bd.tau_e_s = m.l / m.r;
    const double a2 = m.j * m.l, a1 = m.j * m.r + m.b * m.l, a0 = m.b * m.r + m.kt * m.ke;
    bd.wn_rad_s = sqrt(a0 / a2);
    bd.zeta = a1 / (2.0 * sqrt(a0 * a2));
    const double t_scale = fmax(bd.tau_e_s, 1.0 / bd.wn_rad_s);
    lin_motor_set_h(&m, t_scale / 4000.0);

    const double t_max = 200.0 * t_scale;
    bd.t_full_s = lin_full_crossing(&m, x0, 0.0, w_target, t_max);
    bd.t_full_band_s = lin_full_crossing(&m, x0, 0.0, w_target - band, t_max);
    bd.rise_full_s = lin_full_crossing(&m, x0, 0.0, 0.9 * w_target, t_max) -
                     lin_full_crossing(&m, x0, 0.0, 0.1 * w_target, t_max);
    bd.v_hold = lin_hold_voltage(&m, w_target, 0.0);

    /* Simple strategy: full voltage until W, then the holding voltage. */
    {
        double x[2] = {0.0, 0.0};
        const long n = (long)ceil(60.0 * t_scale / m.h) + (long)ceil(bd.t_full_s / m.h);
        double peak = 0.0, last_out = 0.0;
        bool switched = false;
        for (long k = 0; k < n; k++) {
            lin_step(&m, x, switched ? bd.v_hold : m.vmax, 0.0);
            if (!switched && x[0] >= w_target) {
                switched = true;
                bd.i_peak_full = x[1];
            }
            peak = fmax(peak, x[0]);
            if (fabs(x[0] - w_target) > band) {
                last_out = (double)(k + 1) * m.h;
            }
        }
        bd.simple_settle_s = last_out;
        bd.simple_overshoot_pct = (peak - w_target) / w_target * 100.0;
    }
    const double horizon = bd.t_full_s + 60.0 * t_scale;
    double t1_eq = 0.0;
    bd.t_eq_s = lin_equilibrium_bound(&m, x0, 0.0, w_target, bd.t_full_s, &t1_eq);
    bd.eq_t1_s = t1_eq;
    bd.t_band_s =
        lin_band_bound_from(&m, x0, 0.0, w_target, band, horizon, &bd.band_t1_s, &bd.band_d2_s);

    /* Load step T at the equilibrium of W. */
    if (load_nm > 0.0) {
        const double xe[2] = {w_target, lin_hold_current(&m, w_target, 0.0)};
        bd.load_dip_min = w_target - lin_min_under_full(&m, xe, load_nm, 0.0, 0.0, horizon);
        bd.load_dip_delayed =
            w_target - lin_min_under_full(&m, xe, load_nm, control_dt, bd.v_hold, horizon);
        if (bd.load_dip_min <= band) {
            bd.load_recovery_s = 0.0;
        } else {
            double t1, d2;
            bd.load_recovery_s =
                lin_band_bound_from(&m, xe, load_nm, w_target, band, horizon, &t1, &d2);
        }
        if (bd.load_dip_delayed <= band) {
            bd.load_recovery_delayed_s = 0.0;
        } else {
            /* Hold V for one period, then the same search from there. */
            double xd[2] = {xe[0], xe[1]};
            const long nd = (long)floor(control_dt / m.h + 0.5);
            for (long k = 0; k < nd; k++) {
                lin_step(&m, xd, bd.v_hold, load_nm);
            }
            double t1, d2;
            bd.load_recovery_delayed_s =
                control_dt +
                lin_band_bound_from(&m, xd, load_nm, w_target, band, horizon, &t1, &d2);
        }
    }
    return bd;
}

/* ---- summary output ------------------------------------------------------------------ */

typedef struct {
    char keys[64][40];
    double vals[64];
    int n;
} summary_t;

static void sum_add(summary_t *s, const char *key, double v)
{
    if (s->n < 64) {
        snprintf(s->keys[s->n], sizeof s->keys[0], "%s", key);
        s->vals[s->n] = v;
        s->n++;
    }
}

static void sum_emit(const summary_t *s, const opts_t *o, const char *run)
{
    printf("run=%s label=%s", run, o->label);
    for (int k = 0; k < s->n; k++) {
        printf(" %s=%.9g", s->keys[k], s->vals[k]);
    }
    printf("\n");
    if (o->summary != NULL) {
        FILE *f = fopen(o->summary, "a");
        if (f == NULL) {
            perror(o->summary);
            return;
        }
        fprintf(f, "run=%s,label=%s", run, o->label);
        for (int k = 0; k < s->n; k++) {
            fprintf(f, ",%s=%.9g", s->keys[k], s->vals[k]);
        }
        fprintf(f, "\n");
        fclose(f);
    }
}

static double sum_get(const summary_t *s, const char *key)
{
    for (int k = 0; k < s->n; k++) {
        if (strcmp(s->keys[k], key) == 0) {
            return s->vals[k];
        }
    }
    return NAN;
}

/* ---- the bound run -------------------------------------------------------------------- */

static int run_bound(const opts_t *o, summary_t *s)
{
    sim_plant_t plant;
    if (make_plant(o, &plant, SIM_JACK_STAND) != 0) {
        return -EINVAL;
    }
    lin_motor_t m;
    lin_motor_from_plant(&m, &plant, 1e-6);
    const bounds_t b = compute_bounds(&m, o->step_rad_s, o->load_nm, 1.0 / o->rate_hz);
    if (o->trace != NULL) {
        /* The two time-optimal trajectories (band and exact equilibrium),
         * sampled at 1/400 of the bound. */
        FILE *tr = fopen(o->trace, "w");
        if (tr == NULL) {
            perror(o->trace);
            return -EIO;
        }
        fprintf(tr, "t_s,w_band,v_band,w_eq,v_eq\n");
        lin_motor_t mt = m;
        const double h = b.t_band_s / 400.0;
        lin_motor_set_h(&mt, h);
        const double v_hold = lin_hold_voltage(&mt, o->step_rad_s, 0.0);
        const double i_hold = lin_hold_current(&mt, o->step_rad_s, 0.0);
        double xb[2] = {0.0, 0.0}, xq[2] = {0.0, 0.0};
        bool eq_braking_done = false;
        for (int k = 0; k <= 4000; k++) {
            const double t = (double)k * h;
            const double vb = t < b.band_t1_s ? m.vmax
                                              : (t < b.band_t1_s + b.band_d2_s ? -m.vmax : v_hold);
            double vq;
            if (t < b.eq_t1_s) {
                vq = m.vmax;
            } else if (!eq_braking_done && xq[1] > i_hold) {
                vq = -m.vmax;
            } else {
                eq_braking_done = true;
                vq = v_hold;
            }
            fprintf(tr, "%.9g,%.9g,%.9g,%.9g,%.9g\n", t, xb[0], vb, xq[0], vq);
            lin_step(&mt, xb, vb, 0.0);
            lin_step(&mt, xq, vq, 0.0);
        }
        fclose(tr);
    }
    sum_add(s, "w_target", o->step_rad_s);
    sum_add(s, "load_nm", o->load_nm);
    sum_add(s, "plant_j", m.j);
    sum_add(s, "plant_wheel_j", plant.p.wheel_inertia_kg_m2);
    sum_add(s, "plant_r", m.r);
    sum_add(s, "plant_l", m.l);
    sum_add(s, "plant_kt", m.kt);
    sum_add(s, "plant_ke", m.ke);
    sum_add(s, "plant_b", m.b);
    sum_add(s, "vmax", m.vmax);
    sum_add(s, "tau_e_s", b.tau_e_s);
    sum_add(s, "wn_rad_s", b.wn_rad_s);
    sum_add(s, "zeta", b.zeta);
    sum_add(s, "v_hold", b.v_hold);
    sum_add(s, "i_peak_full", b.i_peak_full);
    sum_add(s, "t_full_s", b.t_full_s);
    sum_add(s, "t_full_band_s", b.t_full_band_s);
    sum_add(s, "simple_settle_s", b.simple_settle_s);
    sum_add(s, "simple_overshoot_pct", b.simple_overshoot_pct);
    sum_add(s, "t_band_s", b.t_band_s);
    sum_add(s, "t_eq_s", b.t_eq_s);
    sum_add(s, "band_t1_s", b.band_t1_s);
    sum_add(s, "band_d2_s", b.band_d2_s);
    sum_add(s, "eq_t1_s", b.eq_t1_s);
    sum_add(s, "rise_full_s", b.rise_full_s);
    sum_add(s, "load_dip_min", b.load_dip_min);
    sum_add(s, "load_dip_delayed", b.load_dip_delayed);
    sum_add(s, "load_recovery_s", b.load_recovery_s);
    sum_add(s, "load_recovery_delayed_s", b.load_recovery_delayed_s);
    return 0;
}

/* ---- the jack-stand step run ------------------------------------------------------------- */

#define PREROLL_TICKS 20

static int run_step(const opts_t *o, summary_t *s)
{
    agv_control_config_t cfg;
    sim_plant_t plant;
    if (make_controller(o, &cfg) != 0 || make_plant(o, &plant, SIM_JACK_STAND) != 0) {
        return -EINVAL;
    }
    const double dt = (double)cfg.dt_s;
    const double w_target = o->step_rad_s;
    const long n_ticks = (long)ceil(o->t_end_s / dt - 1e-9);
    const long k_load = (long)floor(o->t_load_s / dt + 0.5);
    const int fine = o->fine;
    const size_t n_fine = (size_t)(n_ticks * fine) + 1;
    double *y = calloc(n_fine, sizeof *y);
    FILE *tr = NULL;
    if (y == NULL) {
        return -ENOMEM;
    }
    if (o->trace != NULL) {
        tr = fopen(o->trace, "w");
        if (tr == NULL) {
            perror(o->trace);
            free(y);
            return -EIO;
        }
        fprintf(tr, "t_s,w_true,w_ref,w_meas,w_model,voltage_v,current_a,load_nm\n");
    }

    agv_control_state_t st;
    agv_control_reset(&st);
    agv_control_input_t in;
    memset(&in, 0, sizeof in);
    in.kind = AGV_CMD_WHEELS;
    in.outputs_enabled = true;
    agv_control_output_t out;
    double v_sum_sq = 0.0, v_max_abs = 0.0;
    long v_n = 0;
    const double h = dt / (double)fine;

    for (long k = -PREROLL_TICKS; k < n_ticks; k++) {
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            const bool stepped = o->wheels == 4 || i == 0;
            in.wheel_rad_s[i] = (k >= 0 && stepped) ? (float)w_target : 0.0f;
        }
        if (k == k_load && o->load_nm != 0.0) {
            for (unsigned i = 0; i < AGV_WHEEL_COUNT; i++) {
                if (o->wheels == 4 || i == 0) {
                    sim_plant_set_load_torque(&plant, i, o->load_nm);
                }
            }
        }
        read_inputs(&plant, &in);
        /* The reference model's speed at t_k (dynamic mode), for the trace. */
        const double w_model = (double)st.speed_ff[0].w_rad_s;
        agv_control_step(&st, &cfg, &in, &out);
        drive(&plant, &out, true);
        if (k >= 0) {
            const double v = (double)out.voltage_v[0];
            v_max_abs = fmax(v_max_abs, fabs(v));
            if (k >= k_load / 2 && k < k_load) {
                v_sum_sq += v * v;
                v_n++;
            }
        }
        for (int j = 0; j < fine; j++) {
            if (k >= 0) {
                sim_plant_truth_t t;
                sim_plant_truth(&plant, &t);
                const size_t idx = (size_t)(k * fine + j);
                y[idx] = t.wheel_rad_s[0];
                if (tr != NULL) {
                    fprintf(tr, "%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n", (double)idx * h,
                            t.wheel_rad_s[0], (double)out.wheel_ref_rad_s[0],
                            (double)out.wheel_rad_s[0], w_model, (double)out.voltage_v[0],
                            t.current_a[0], plant.load_torque_nm[0]);
                }
            }
            if (sim_plant_step(&plant, h) != 0) {
                free(y);
                if (tr != NULL) {
                    fclose(tr);
                }
                return -EINVAL;
            }
        }
    }
    {
        sim_plant_truth_t t;
        sim_plant_truth(&plant, &t);
        y[n_fine - 1] = t.wheel_rad_s[0];
    }
    if (tr != NULL) {
        fclose(tr);
    }

    const size_t n_pre = (size_t)(k_load * fine);
    const step_metrics_t sm = step_metrics(y, n_pre, h, 0.0, w_target, BAND_FRAC);
    /* Steady state: the second half of the interval before the load step. */
    double acc = 0.0, acc2 = 0.0;
    size_t cnt = 0;
    for (size_t k = n_pre / 2; k < n_pre; k++) {
        acc += y[k] - w_target;
        acc2 += (y[k] - w_target) * (y[k] - w_target);
        cnt++;
    }
    const double ss_mean = acc / (double)cnt;
    const double ss_rms = sqrt(acc2 / (double)cnt);
    sum_add(s, "rate_hz", 1.0 / dt);
    sum_add(s, "noise_a", o->noise_a);
    sum_add(s, "t_load_s", o->t_load_s);
    sum_add(s, "obs_bw", (double)cfg.encoder[0].observer_bandwidth_rad_s);
    sum_add(s, "kp", (double)cfg.pid.kp_v_s_rad);
    sum_add(s, "ki", (double)cfg.pid.ki_v_rad);
    sum_add(s, "ff_mode", (double)cfg.feedforward);
    sum_add(s, "ff_v_margin", (double)cfg.speed_ff.v_margin);
    sum_add(s, "ff_model_step_s", (double)cfg.speed_ff.model_ticks * dt);
    sum_add(s, "rad_per_count", (double)agv_encoder_rad_per_count(&cfg.encoder[0]));
    sum_add(s, "w_target", w_target);
    sum_add(s, "rise_s", sm.rise_s);
    sum_add(s, "overshoot_pct", sm.overshoot_pct);
    sum_add(s, "settle_s", sm.settling_s);
    sum_add(s, "settle_sample_s", sm.settling_sample_s);
    sum_add(s, "peak", sm.peak);
    sum_add(s, "ss_err_pct", ss_mean / w_target * 100.0);
    sum_add(s, "ss_rms_pct", ss_rms / w_target * 100.0);
    sum_add(s, "v_max_abs", v_max_abs);
    sum_add(s, "v_ss_rms", v_n > 0 ? sqrt(v_sum_sq / (double)v_n) : (double)NAN);
    if (o->load_nm != 0.0 && k_load < n_ticks) {
        const double *yl = y + n_pre;
        const size_t nl = n_fine - n_pre;
        double lowest = yl[0];
        size_t k_low = 0;
        for (size_t k = 0; k < nl; k++) {
            if (yl[k] < lowest) {
                lowest = yl[k];
                k_low = k;
            }
        }
        const double rec = step_settling_time(yl, nl, h, w_target, BAND_FRAC * w_target);
        double acc_l = 0.0;
        size_t cnt_l = 0;
        for (size_t k = nl / 2; k < nl; k++) {
            acc_l += yl[k] - w_target;
            cnt_l++;
        }
        sum_add(s, "load_nm", o->load_nm);
        sum_add(s, "load_dip", w_target - lowest);
        sum_add(s, "load_dip_time_s", (double)k_low * h);
        sum_add(s, "load_recovery_s", rec);
        sum_add(s, "load_ss_err_pct", acc_l / (double)cnt_l / w_target * 100.0);
    }
    free(y);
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
static int run_ideal(const opts_t *o, summary_t *s)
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
            ff = (float)w_target / cfg.motor.no_load_speed_rad_s * cfg.motor.supply_v;
        } else if (cfg.feedforward == AGV_FF_MODEL_STATIC) {
            ff = agv_motor_steady_voltage(&cfg.motor, (float)w_target, 0.0f);
        }
        const float vmax = cfg.max_duty * (float)m.vmax;
        const agv_pid_result_t r =
            agv_pid_step(&pid, &cfg.pid, (float)w_target, (float)x[0], ff, -vmax, vmax, cfg.dt_s);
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

static int run_turning(const opts_t *o, summary_t *s, const char *spec)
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
    if (o->trace != NULL) {
        tr = fopen(o->trace, "w");
        if (tr == NULL) {
            perror(o->trace);
            return -EIO;
        }
        fprintf(tr, "t_s,w1_ref,w1_true,w2_ref,w2_true,w3_ref,w3_true,w4_ref,w4_true\n");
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
        if (k % cmd_every == 0) {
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

/* ---- command line ------------------------------------------------------------------- */

static void usage(void)
{
    fprintf(stderr,
            "usage: speedloop RUN [options]\n"
            "  RUN: bound | step | ideal | turning | check\n"
            "  --preset default|paper   parameter preset and plant (default: default)\n"
            "  --rate HZ                control rate (default 1000)\n"
            "  --set NAME=VALUE         parameter override (repeatable)\n"
            "  --noise A                current-measurement noise sigma (default 0.05)\n"
            "  --step W                 speed step [rad/s]\n"
            "  --load NM --t-load S     load-torque step and its time after the step\n"
            "  --t-end S                run length after the step\n"
            "  --wheels 1|4             stepped wheels\n"
            "  --fine N                 truth samples per tick (default 10)\n"
            "  --cmd-period S           turning: host command period (default 0.02)\n"
            "  --scenario SPEC          turning spec (default turning)\n"
            "  --plant-j-scale X --plant-r-scale X   plant mismatch study\n"
            "  --trace FILE --summary FILE --label NAME\n");
}

static int check_suite(void);

int main(int argc, char **argv)
{
    if (argc < 2) {
        usage();
        return 2;
    }
    const char *run = argv[1];
    if (strcmp(run, "check") == 0) {
        return check_suite();
    }
    agv_preset_t preset = AGV_PRESET_DEFAULT;
    for (int k = 2; k + 1 < argc; k++) {
        if (strcmp(argv[k], "--preset") == 0 && strcmp(argv[k + 1], "paper") == 0) {
            preset = AGV_PRESET_PAPER;
        }
    }
    opts_t o;
    opts_default(&o, preset);
    const char *spec = "turning";
    for (int k = 2; k < argc; k++) {
        const char *a = argv[k];
        const char *v = k + 1 < argc ? argv[k + 1] : NULL;
        if (v == NULL && strcmp(a, "--paper-wheel-j") != 0) {
            usage();
            return 2;
        }
        if (strcmp(a, "--preset") == 0) {
            k++;
        } else if (strcmp(a, "--rate") == 0) {
            o.rate_hz = strtod(v, NULL);
            k++;
        } else if (strcmp(a, "--set") == 0) {
            char name[48];
            const char *eq = strchr(v, '=');
            if (eq == NULL || (size_t)(eq - v) >= sizeof name) {
                usage();
                return 2;
            }
            memcpy(name, v, (size_t)(eq - v));
            name[eq - v] = '\0';
            if (add_override(&o, name, strtof(eq + 1, NULL)) != 0) {
                return 2;
            }
            k++;
        } else if (strcmp(a, "--noise") == 0) {
            o.noise_a = strtod(v, NULL);
            k++;
        } else if (strcmp(a, "--step") == 0) {
            o.step_rad_s = strtod(v, NULL);
            k++;
        } else if (strcmp(a, "--load") == 0) {
            o.load_nm = strtod(v, NULL);
            k++;
        } else if (strcmp(a, "--t-load") == 0) {
            o.t_load_s = strtod(v, NULL);
            k++;
        } else if (strcmp(a, "--t-end") == 0) {
            o.t_end_s = strtod(v, NULL);
            k++;
        } else if (strcmp(a, "--wheels") == 0) {
            o.wheels = atoi(v) == 1 ? 1 : 4;
            k++;
        } else if (strcmp(a, "--fine") == 0) {
            o.fine = atoi(v) > 0 ? atoi(v) : 1;
            k++;
        } else if (strcmp(a, "--cmd-period") == 0) {
            o.cmd_period_s = strtod(v, NULL);
            k++;
        } else if (strcmp(a, "--scenario") == 0) {
            spec = v;
            k++;
        } else if (strcmp(a, "--plant-j-scale") == 0) {
            o.plant_j_scale = strtod(v, NULL);
            k++;
        } else if (strcmp(a, "--plant-r-scale") == 0) {
            o.plant_r_scale = strtod(v, NULL);
            k++;
        } else if (strcmp(a, "--paper-wheel-j") == 0) {
            o.paper_wheel_j = true;
        } else if (strcmp(a, "--trace") == 0) {
            o.trace = v;
            k++;
        } else if (strcmp(a, "--summary") == 0) {
            o.summary = v;
            k++;
        } else if (strcmp(a, "--label") == 0) {
            o.label = v;
            k++;
        } else {
            usage();
            return 2;
        }
    }
    if (!(o.rate_hz >= 10.0 && o.rate_hz <= 1e6) || !(o.t_end_s > 0.0)) {
        usage();
        return 2;
    }
    summary_t s;
    memset(&s, 0, sizeof s);
    int rc;
    if (strcmp(run, "bound") == 0) {
        rc = run_bound(&o, &s);
    } else if (strcmp(run, "step") == 0) {
        rc = run_step(&o, &s);
    } else if (strcmp(run, "ideal") == 0) {
        rc = run_ideal(&o, &s);
    } else if (strcmp(run, "turning") == 0) {
        rc = run_turning(&o, &s, spec);
    } else {
        usage();
        return 2;
    }
    if (rc != 0) {
        fprintf(stderr, "speedloop: run %s failed (%d)\n", run, rc);
        return 1;
    }
    sum_emit(&s, &o, run);
    return 0;
}

/* ---- the asserted suite --------------------------------------------------------------------- */

/* The project's speed loop on the default preset: the dynamic feed-forward
 * (reference model) with its PI gains and observer bandwidth. */
static void ours(opts_t *o)
{
    (void)add_override(o, "pid_feedforward", 3.0f);
    (void)add_override(o, "pid_ki", 200.0f);
    (void)add_override(o, "enc_observer_bw_rad_s", 1000.0f);
}

/* The jack-stand step "under the 24 V limit": no ramp (a true step), no
 * current limit (the default 60 A limit is for normal operation). */
static void jack_step(opts_t *o)
{
    (void)add_override(o, "accel_x_m_s2", 0.0f);
    (void)add_override(o, "accel_y_m_s2", 0.0f);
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

static int check_suite(void)
{
    g_fail = 0;
    opts_t o;
    summary_t bp, bd;

    /* 1. The bound solver against docs/model.md, Minimum-time bounds: the
     *    Table 1 motor cannot reach and hold 1 rad/s sooner than 0.394 s
     *    (printed to 1 ms). */
    printf("speedloop check: minimum-time bounds\n");
    opts_default(&o, AGV_PRESET_PAPER);
    memset(&bp, 0, sizeof bp);
    if (run_bound(&o, &bp) != 0) {
        return 1;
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
        return 1;
    }
    expect(fabs(sum_get(&si, "rise_s") - 0.330) <= 0.5e-3 + 1e-9, "rise [s] ~ 0.330",
           sum_get(&si, "rise_s"), "~", 0.330);
    expect(fabs(sum_get(&si, "overshoot_pct") - 2.63) <= 0.05, "overshoot [%] ~ 2.63",
           sum_get(&si, "overshoot_pct"), "~", 2.63);
    expect(fabs(sum_get(&si, "settle_sample_s") - 1.034) <= 0.5e-3 + 1e-9,
           "2 % settling [s] ~ 1.034", sum_get(&si, "settle_sample_s"), "~", 1.034);
    expect(fabs(sum_get(&si, "load_recovery_sample_s") - 0.962) <= 0.5e-3 + 1e-9,
           "load recovery [s] ~ 0.962", sum_get(&si, "load_recovery_sample_s"), "~", 0.962);

    opts_default(&o, AGV_PRESET_DEFAULT);
    memset(&bd, 0, sizeof bd);
    if (run_bound(&o, &bd) != 0) {
        return 1;
    }
    const double t_band = sum_get(&bd, "t_band_s");
    /* Ordering: no control enters the band before full voltage does, and
     * holding the band is easier than landing exactly. */
    expect(sum_get(&bd, "t_full_band_s") <= t_band && t_band <= sum_get(&bd, "t_eq_s"),
           "default: full-V entry <= band bound <= equilibrium", t_band, "in",
           sum_get(&bd, "t_eq_s"));

    /* 2. Jack stand, 0 -> 6 rad/s at 1 kHz (and faster loops). */
    const double rates[] = {1000.0, 2000.0, 5000.0, 10000.0};
    for (size_t k = 0; k < sizeof rates / sizeof rates[0]; k++) {
        printf("speedloop check: jack stand 0 -> 6 rad/s, 10 N m load step, %.0f Hz\n",
               rates[k]);
        opts_default(&o, AGV_PRESET_DEFAULT);
        o.rate_hz = rates[k];
        o.fine = (int)fmax(1.0, floor(10000.0 / rates[k] + 0.5));
        ours(&o);
        jack_step(&o);
        summary_t s;
        memset(&s, 0, sizeof s);
        if (run_step(&o, &s) != 0) {
            return 1;
        }
        expect(sum_get(&s, "settle_s") <= 2.0 * t_band, "2 % settling [s] <= 2 x bound",
               sum_get(&s, "settle_s"), "<=", 2.0 * t_band);
        expect(sum_get(&s, "overshoot_pct") <= 2.0, "overshoot [%] <= 2",
               sum_get(&s, "overshoot_pct"), "<=", 2.0);
        expect(fabs(sum_get(&s, "ss_err_pct")) < 0.5, "|steady-state error| [%] < 0.5",
               fabs(sum_get(&s, "ss_err_pct")), "<", 0.5);
        expect(isfinite(sum_get(&s, "load_recovery_s")),
               "load step recovered (back in 2 % band) [s]", sum_get(&s, "load_recovery_s"),
               "<", o.t_end_s - o.t_load_s);
        expect(fabs(sum_get(&s, "load_ss_err_pct")) < 0.5,
               "|steady-state error under load| [%] < 0.5", fabs(sum_get(&s, "load_ss_err_pct")),
               "<", 0.5);
    }

    /* 3. On the vehicle: the turning scenario. */
    printf("speedloop check: turning scenario on the ground, 1 kHz\n");
    opts_default(&o, AGV_PRESET_DEFAULT);
    ours(&o);
    summary_t st;
    memset(&st, 0, sizeof st);
    if (run_turning(&o, &st, "turning") != 0) {
        return 1;
    }
    expect(sum_get(&st, "rms_err_pct") < 1.0, "RMS wheel-speed error [% of peak] < 1",
           sum_get(&st, "rms_err_pct"), "<", 1.0);

    printf("speedloop check: %s (%d failed)\n", g_fail == 0 ? "all passed" : "FAILED", g_fail);
    return g_fail == 0 ? 0 : 1;
}
