/* One identification run and one jack-stand step per wheel (ident.h). */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ident.h"

#include "../speedloop/speedloop.h"
#include "agv/control.h"
#include "support/step_metrics.h"

#define FINE 10 /* truth samples per control tick */

static void read_ident_inputs(const sim_plant_t *pl, agv_ident_input_t *in)
{
    const sim_plant_sensors_t *s = sim_plant_sensors(pl);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        in->encoder_counts[k] = s->encoder_counts[k];
        in->current_a[k] = (float)s->current_a[k];
    }
    in->supply_v = (float)s->supply_v;
    in->abort = 0u;
}

static void trace_tick(FILE *tr, double t, const agv_ident_state_t *st,
                       const agv_ident_input_t *in, const agv_ident_output_t *out,
                       const sim_plant_truth_t *truth)
{
    fprintf(tr, "%.6f,%d,%d", t, (int)st->phase, (int)st->step);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        fprintf(tr, ",%.6g,%.6g,%.6g,%.6g", (double)out->voltage_v[k], (double)in->current_a[k],
                truth->current_a[k], truth->wheel_rad_s[k]);
    }
    fprintf(tr, ",%.6g\n", (double)in->supply_v);
}

int run_identification(sim_plant_t *pl, const agv_params_t *p, uint8_t motor_mask,
                       tick_hook_t hook, void *ctx, FILE *trace, ident_run_t *out)
{
    agv_ident_config_t cfg;
    if (agv_ident_config_from_params(&cfg, p, motor_mask) != 0) {
        return -EINVAL;
    }
    memset(out, 0, sizeof *out);
    out->abort_time_s = NAN;
    out->coasted_after_abort = true;
    agv_ident_start(&out->st, &cfg);
    const uint32_t limit = agv_ident_max_ticks(&cfg) + 10u;
    const double dt = (double)cfg.dt_s;
    if (trace != NULL) {
        fprintf(trace, "t_s,phase,step");
        for (int k = 1; k <= AGV_WHEEL_COUNT; k++) {
            fprintf(trace, ",v%d,i_meas%d,i_true%d,w_true%d", k, k, k, k);
        }
        fprintf(trace, ",supply_v\n");
    }
    uint32_t tick = 0;
    uint32_t after_abort = 0;
    for (; tick < limit; tick++) {
        agv_ident_input_t in;
        read_ident_inputs(pl, &in);
        sim_plant_adc_mark(pl); /* the next readings: the means over this tick */
        bool coast[AGV_WHEEL_COUNT] = {false, false, false, false};
        if (hook != NULL) {
            hook(ctx, tick, &out->st, pl, &in, coast);
        }
        agv_ident_output_t o;
        agv_ident_step(&out->st, &cfg, &in, &o);
        const bool running = out->st.status == AGV_IDENT_RUNNING;
        for (unsigned k = 0; k < AGV_WHEEL_COUNT; k++) {
            const bool drive = o.drive[k] && !coast[k];
            sim_plant_set_bridge(pl, k, drive ? AGV_BRIDGE_DRIVE : AGV_BRIDGE_COAST,
                                 (double)o.duty[k]);
            if (!running && o.drive[k]) {
                out->coasted_after_abort = false;
            }
        }
        if (!running && isnan(out->abort_time_s)) {
            out->abort_time_s = (double)tick * dt;
        }
        sim_plant_truth_t t;
        sim_plant_truth(pl, &t);
        if (trace != NULL) {
            trace_tick(trace, (double)tick * dt, &out->st, &in, &o, &t);
        }
        for (int j = 0; j < FINE; j++) {
            if (sim_plant_step(pl, dt / FINE) != 0) {
                return -EINVAL;
            }
            sim_plant_truth(pl, &t);
            for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
                if (((motor_mask >> k) & 1u) == 0u) {
                    continue;
                }
                const double ia = fabs(t.current_a[k]), wa = fabs(t.wheel_rad_s[k]);
                if (running) {
                    out->peak_current_true_a = fmax(out->peak_current_true_a, ia);
                    out->peak_speed_true_rad_s = fmax(out->peak_speed_true_rad_s, wa);
                } else if (after_abort < 20u) {
                    out->current_after_abort_a = fmax(out->current_after_abort_a, ia);
                }
            }
        }
        if (!running) {
            if (++after_abort >= 20u) {
                tick++;
                break;
            }
        }
    }
    out->ticks = tick;
    out->duration_s = isnan(out->abort_time_s) ? (double)tick * dt : out->abort_time_s;
    return 0;
}

int stage_as_node(const agv_params_t *p, const ident_run_t *r, agv_params_t *out)
{
    agv_ident_config_t c;
    if (agv_ident_config_from_params(&c, p, 0x0Fu) != 0) {
        return -EINVAL;
    }
    agv_params_t q = *p;
    for (unsigned stage = 0u; stage <= (unsigned)AGV_WHEEL_COUNT; stage++) {
        if (agv_ident_stage(&q, r->st.result, c.motor_mask, c.wheel_inertia_kg_m2, stage) != 0) {
            return -EINVAL;
        }
    }
    *out = q;
    return 0;
}

/* ---- the jack-stand step ------------------------------------------------------------------- */

void jack_step_overrides(agv_params_t *p)
{
    p->wheel_accel_rad_s2 = 0.0f;
    p->wheel_decel_rad_s2 = 0.0f;
    p->wheel_jerk_rad_s3 = 0.0f;
    p->current_limit_a = 0.0f;
}

/* The exact 2 % band bound of plant motor k (tests/speedloop/bounds.c). */
static double band_bound(const sim_plant_t *pl, int k, double w_target, double dt)
{
    const sim_motor_params_t *mp = &pl->p.motor[k];
    lin_motor_t m;
    memset(&m, 0, sizeof m);
    m.r = mp->resistance_ohm;
    m.l = mp->inductance_h;
    m.kt = mp->torque_const_nm_a;
    m.ke = mp->back_emf_v_s_rad;
    m.j = sim_plant_wheel_inertia_kg_m2(pl, (unsigned)k);
    m.b = mp->viscous_nm_s_rad + pl->p.jack_bearing_nm_s_rad;
    m.vmax = pl->p.supply_v;
    const bounds_t b = compute_bounds(&m, w_target, 0.0, dt);
    return b.t_band_s;
}

int run_step_wheel(const plant_spec_t *ps, const agv_params_t *p, int k, double w_target,
                   step_result_t *r)
{
    sim_plant_t pl;
    agv_control_config_t cfg;
    if (make_ident_plant(ps, &pl) != 0 || agv_control_config_from_params(&cfg, p) != 0) {
        return -EINVAL;
    }
    const double dt = (double)cfg.dt_s;
    const long n_ticks = (long)ceil(0.2 / dt);
    const size_t n = (size_t)n_ticks * FINE + 1u;
    double *y = calloc(n, sizeof *y);
    if (y == NULL) {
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
    for (long t = -20; t < n_ticks; t++) {
        in.wheel_rad_s[k] = t >= 0 ? (float)w_target : 0.0f;
        read_inputs(&pl, &in);
        sim_plant_adc_mark(&pl); /* the next readings: the means over this tick */
        agv_control_step(&st, &cfg, &in, &out);
        drive(&pl, &out, true);
        for (int j = 0; j < FINE; j++) {
            if (t >= 0) {
                sim_plant_truth_t tr;
                sim_plant_truth(&pl, &tr);
                y[(size_t)t * FINE + (size_t)j] = tr.wheel_rad_s[k];
            }
            (void)sim_plant_step(&pl, dt / FINE);
        }
    }
    sim_plant_truth_t tr;
    sim_plant_truth(&pl, &tr);
    y[n - 1] = tr.wheel_rad_s[k];
    const step_metrics_t sm = step_metrics(y, n, dt / FINE, 0.0, w_target, BAND_FRAC);
    double acc = 0.0;
    for (size_t q = n / 2; q < n; q++) {
        acc += y[q] - w_target;
    }
    r->settle_s = sm.settling_s;
    r->overshoot_pct = sm.overshoot_pct;
    r->peak_rad_s = sm.peak;
    r->ss_err_pct = acc / (double)(n - n / 2) / w_target * 100.0;
    r->bound_s = band_bound(&pl, k, w_target, dt);
    free(y);
    return 0;
}
