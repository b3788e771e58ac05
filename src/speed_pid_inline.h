/*
 * The PID step, inline (internal to the core): speed_pid.c's agv_pid_step()
 * and agv_pid_reset() are calls of these, and the control tick (control.c)
 * inlines the same code for its four wheels.
 */
#ifndef AGV_SPEED_PID_INLINE_H
#define AGV_SPEED_PID_INLINE_H

#include <math.h>
#include <stdbool.h>
#include <stddef.h>

#include "agv/inline_util.h"
#include "agv/speed_pid.h"

/* agv_pid_reset() (agv/speed_pid.h), inline. */
AGV_ALWAYS_INLINE void agv_pid_reset_inline(agv_pid_state_t *s)
{
    if (s == NULL) {
        return;
    }
    s->integral_v = 0.0f;
    s->prev_meas_rad_s = 0.0f;
    s->prev_error_rad_s = 0.0f;
    s->derivative_v = 0.0f;
    s->output_v = 0.0f;
    s->active = false;
}

/* Derivative filter coefficient: the first-order lag tau dD/dt + D = d_raw
 * discretised exactly for d_raw held over the step; tau <= 0 (or not
 * finite) is no filter. */
static inline float pid_d_alpha(float tau_s, float dt_s)
{
    if (isfinite(tau_s) && tau_s > 0.0f) {
        return 1.0f - expf(-dt_s / tau_s);
    }
    return 1.0f;
}

static inline float clampf(float x, float lo, float hi)
{
    return (x > hi) ? hi : ((x < lo) ? lo : x);
}

/* The filtered derivative term for error e (or the measurement). */
AGV_ALWAYS_INLINE float derivative_term(const agv_pid_state_t *s, const agv_pid_config_t *c,
                                        float e, float meas_rad_s, float dt_s)
{
    /* Raw derivative by backward difference. */
    const float diff = c->derivative_on_error ? e - s->prev_error_rad_s
                                              : meas_rad_s - s->prev_meas_rad_s;
    /* Kd == 0 and D == 0 with one test: both are +0 or -0, all bits but
     * the sign clear (a NaN has other bits set, like a number != 0) */
    if (((agv_float_bits_at(&c->kd_v_s2_rad) | agv_float_bits_at(&s->derivative_v)) << 1u) == 0u) {
        /* No derivative action and no filtered D left to decay (Kd may be
         * set to 0 live): D is exactly +0 for a finite difference, what
         * the general path gives here, without its division and filter.
         * diff - diff is that +0, and NaN for a difference that is not
         * finite, where the general path's D is NaN too (0 * inf): either
         * NaN makes the step fail safe (the check after the clamp). */
        return agv_finite_probe(diff);
    }
    const float d_raw = c->derivative_on_error ? c->kd_v_s2_rad * diff / dt_s
                                               : -c->kd_v_s2_rad * diff / dt_s;
    /* First-order lag tau dD/dt + D = d_raw, discretised exactly for
     * d_raw held over the step: alpha = 1 - exp(-dt / tau), from the
     * configuration for the nominal tick. */
    const float alpha = (dt_s == c->prepared_dt_s && c->derivative_tau_s == c->prepared_tau_s)
                            ? c->d_alpha
                            : pid_d_alpha(c->derivative_tau_s, dt_s);
    return s->derivative_v + alpha * (d_raw - s->derivative_v);
}

/*
 * agv_pid_step() (agv/speed_pid.h), inline. checked: the caller has
 * established s != NULL, c != NULL, dt_s > 0 and finite, and out_min_v,
 * out_max_v finite with out_min_v <= out_max_v (the control tick: once per
 * tick, see control.c); the checks these settle are left out (the same
 * result). active: the caller has also found s->active true. model: ff_v
 * and ref_rad_s come from the reference model's step (ff_step: its ff_v
 * is always finite) and ref_rad_s is a term of the float sum meas_rad_s
 * (the control tick's count-matched speed, agv/speed_ff.h), whose
 * finiteness then proves its own: only meas_rad_s is probed.
 * agv_pid_step() passes false for all three.
 */
AGV_ALWAYS_INLINE agv_pid_result_t pid_step(agv_pid_state_t *s, const agv_pid_config_t *c,
                                            float ref_rad_s, float meas_rad_s, float ff_v,
                                            float out_min_v, float out_max_v, float dt_s,
                                            bool checked, bool active, bool model)
{
    agv_pid_result_t res = {0.0f, false};
    if (!checked && (s == NULL)) {
        return res;
    }
    /* isfinite of the inputs with one comparison (agv/inline_util.h); the
     * order of the terms does not change whether the sum is 0 */
    float probe = agv_finite_probe(meas_rad_s);
    if (!model) {
        probe += agv_finite_probe(ff_v) + agv_finite_probe(ref_rad_s);
    }
    if (!checked) {
        probe += agv_finite_probe(out_min_v) + agv_finite_probe(out_max_v) +
                 agv_finite_probe(dt_s);
    }
    if ((!checked && (c == NULL)) || !(probe == 0.0f) ||
        (!checked && (!(out_min_v <= out_max_v) || !(dt_s > 0.0f)))) {
        agv_pid_reset_inline(s); /* fault: 0 V and inactive until re-activated */
        return res;
    }
    if (!active && !s->active) {
        /* Track so that the state never holds stale history. */
        agv_pid_reset_inline(s);
        s->prev_meas_rad_s = meas_rad_s;
        return res;
    }

    const float e = ref_rad_s - meas_rad_s;
    const float d = derivative_term(s, c, e, meas_rad_s, dt_s);

    const float p = c->kp_v_s_rad * e;
    const float di = c->ki_v_rad * e * dt_s;
    float integral = s->integral_v + di; /* backward Euler: used this step */
    float u_unsat = ff_v + p + integral + d;

    /* The window [out_min_v, out_max_v] (finite, out_min_v <= out_max_v):
     * above or below it, the clamp anti-windup may hold I; within it (the
     * usual step) the clamp leaves u_unsat as it is. NaN takes neither
     * branch, and the clamp would return it unchanged too. */
    float u = u_unsat;
    bool in_window = false; /* then finite: out_min_v and out_max_v are */
    if (u_unsat > out_max_v) {
        if ((c->antiwindup == AGV_AW_CLAMP) && (di > 0.0f)) {
            /* Integrating would push further into the limit: hold I. */
            integral = s->integral_v;
            u_unsat = ff_v + p + integral + d;
        }
        u = clampf(u_unsat, out_min_v, out_max_v);
    } else if (u_unsat < out_min_v) {
        if ((c->antiwindup == AGV_AW_CLAMP) && (di < 0.0f)) {
            integral = s->integral_v;
            u_unsat = ff_v + p + integral + d;
        }
        u = clampf(u_unsat, out_min_v, out_max_v);
        /* cppcheck-suppress knownConditionTrueFalse ; false for NaN (not modelled) */
    } else if (u_unsat >= out_min_v) {
        in_window = true; /* clampf would return u_unsat */
    } else {
        /* NaN: clampf would return it */
    }

    /* u_unsat = ((ff + p) + integral) + d: a finite float sum has finite
     * terms (an infinite or NaN term makes it infinite or NaN), so a
     * finite u_unsat proves integral and d finite; back-calculation then
     * changes the integral, which is probed itself. */
    float fin = in_window ? 0.0f : agv_finite_probe(u_unsat);
    if (c->antiwindup == AGV_AW_BACK_CALC) {
        /* Bleed I towards the limit; the gain dt / Tt is capped at 1 (a
         * larger gain over-corrects in one step) and used as 1 when Tt is
         * not a positive number. */
        float k_bc = 1.0f;
        if (isfinite(c->backcalc_tt_s) && c->backcalc_tt_s > dt_s) {
            k_bc = dt_s / c->backcalc_tt_s;
        }
        integral += (u - u_unsat) * k_bc;
        fin += agv_finite_probe(integral);
    }

    if (!(fin == 0.0f)) {
        agv_pid_reset_inline(s); /* overflow or corrupt state/config: fail safe */
        return res;
    }

    s->integral_v = integral;
    s->derivative_v = d;
    s->prev_meas_rad_s = meas_rad_s;
    s->prev_error_rad_s = e;
    s->output_v = u;

    res.output_v = u;
    /* u_unsat is finite here and out_min_v <= out_max_v: the clamp moved
     * it exactly when it was outside the window */
    res.saturated = u != u_unsat;
    return res;
}

#endif /* AGV_SPEED_PID_INLINE_H */
