/* The plant's linear motor model and the minimum-time bounds (speedloop.h). */
#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "speedloop.h"

/* ---- the plant's motor model and the minimum-time bounds ------------------------------- */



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

void lin_motor_from_plant(lin_motor_t *m, const sim_plant_t *plant, double h)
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

void lin_step(const lin_motor_t *m, double x[2], double v, double t_load)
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

bounds_t compute_bounds(const lin_motor_t *m_in, double w_target, double load_nm,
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

/* ---- the bound run -------------------------------------------------------------------- */

int run_bound(const opts_t *o, summary_t *s)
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

