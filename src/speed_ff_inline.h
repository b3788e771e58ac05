/*
 * The feed-forward's per-tick steps, inline (internal to the core):
 * speed_ff.c's agv_speed_ff_follow(), agv_speed_ff_reset() and
 * agv_speed_ff_step() are calls of these, and the control tick (control.c)
 * inlines the same code for its four wheels.
 */
#ifndef AGV_SPEED_FF_INLINE_H
#define AGV_SPEED_FF_INLINE_H

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "agv/inline_util.h"
#include "agv/speed_ff.h"

/* Count matching: a tick's shift beyond this many counts (2^24, where a
 * float stops resolving a count) is taken for a corrupted state. */
#define FF_MATCH_SHIFT_MAX_COUNTS 16777216.0f

/* The observer copy's constants (agv_speed_ff_config_t), read once for
 * its two uses per tick (the stores between them would make the compiler
 * read them again). */
typedef struct {
    uint8_t plain;
    float dt_s;
    float beta_per_s;
    float keep;
} ff_obs_t;

AGV_ALWAYS_INLINE ff_obs_t ff_obs_of(const agv_speed_ff_config_t *c)
{
    const ff_obs_t o = {c->obs_plain, c->dt_s, c->obs_beta_per_s, c->obs_keep};
    return o;
}

/* One step of the encoder observer's copy on an angle advancing by
 * dtheta_rad, in error form (predict with the estimate, correct by alpha
 * and beta), as wheel_encoder.c; err: angle minus estimate. Returns the
 * new speed, also stored in *speed_rad_s (the caller uses the value, not a
 * load after the stores). */
AGV_ALWAYS_INLINE float ff_observer_step(const ff_obs_t *o, float *err_rad, float *speed_rad_s,
                                         float dtheta_rad)
{
    float speed;
    if (o->plain != 0u) {
        speed = dtheta_rad / o->dt_s;
        *err_rad = 0.0f;
    } else {
        const float err = (*err_rad + dtheta_rad) - (*speed_rad_s * o->dt_s);
        speed = *speed_rad_s + (o->beta_per_s * err);
        *err_rad = o->keep * err; /* (1 - alpha) err */
    }
    *speed_rad_s = speed;
    return speed;
}

/* agv_speed_ff_follow() (agv/speed_ff.h), inline. */
AGV_ALWAYS_INLINE void agv_speed_ff_follow_inline(agv_speed_ff_state_t *s,
                                                  const agv_speed_ff_config_t *c,
                                                  float target_rad_s, float w_observed_rad_s,
                                                  float i_a)
{
    if (s == NULL || c == NULL ||
        !(agv_finite_probe(target_rad_s) + agv_finite_probe(w_observed_rad_s) +
              agv_finite_probe(i_a) ==
          0.0f)) {
        return;
    }
    const float off_plant = w_observed_rad_s - s->obs_speed_rad_s;
    if (fabsf(target_rad_s - s->w_rad_s) > AGV_FF_FOLLOW_TRANSIENT_RAD_S) {
        s->follow_ticks = AGV_FF_FOLLOW_HOLD_TICKS;
    } else if (s->follow_ticks > 0u && fabsf(off_plant) < AGV_FF_FOLLOW_NEAR_RAD_S) {
        s->follow_ticks--;
    } else {
        /* still off the model, or not following: the count stands */
    }
    if (s->follow_ticks > 0u) {
        s->w_rad_s += c->follow_w * off_plant;
        /* i_a is the tick's mean (the board's ADC): against the model's
         * mean over the same tick, not its value at the tick's end */
        s->i_a += c->follow_i * (i_a - s->i_mean_a);
    }
}

/* agv_speed_ff_reset() (agv/speed_ff.h), inline. */
AGV_ALWAYS_INLINE void agv_speed_ff_reset_inline(agv_speed_ff_state_t *s, float w_rad_s,
                                                 float i_a)
{
    if (s == NULL) {
        return;
    }
    s->w_rad_s = isfinite(w_rad_s) ? w_rad_s : 0.0f;
    s->i_a = isfinite(i_a) ? i_a : 0.0f;
    s->v_m = 0.0f;
    s->tick = 0u;
    s->obs_err_rad = 0.0f;
    s->obs_speed_rad_s = s->w_rad_s;
    s->follow_ticks = 0u;
    s->dtheta_rad = 0.0f;
    s->i_mean_a = s->i_a;
    s->match_lo_counts = -0.5f;
    s->match_hi_counts = 0.5f;
    s->match_count = 0;
    s->match_primed = false;
    s->dev_err_rad = 0.0f;
    s->dev_speed_rad_s = 0.0f;
}

/* agv_speed_ff_measure() (agv/speed_ff.h), inline. counts_on: the caller
 * has established s, c != NULL and c->counts_per_rad > 0 (the control
 * tick, once per tick); the result is then always the sum
 * s->obs_speed_rad_s + the deviation's speed. obs: c's observer constants
 * (ff_obs_of), or NULL to read them here. agv_speed_ff_measure() passes
 * false and NULL. */
AGV_ALWAYS_INLINE float agv_speed_ff_measure_inline(agv_speed_ff_state_t *s,
                                                    const agv_speed_ff_config_t *c,
                                                    int32_t count, float w_encoder_rad_s,
                                                    bool counts_on, const ff_obs_t *obs)
{
    if (!counts_on && ((s == NULL) || (c == NULL) || !(c->counts_per_rad > 0.0f))) {
        return w_encoder_rad_s;
    }
    /* Counted motion since the last tick, modulo 2^32 like the count. */
    const uint32_t du = (uint32_t)count - (uint32_t)s->match_count;
    /* du as a two's-complement int32 (no implementation-defined cast):
     * one signed conversion, the value of (float)du or -(float)(0 - du)
     * (rounding to nearest is symmetric) */
    const uint32_t du_low = du - 2147483648u; /* du - 2^31 when du > INT32_MAX */
    const int32_t di = (du <= (uint32_t)INT32_MAX) ? (int32_t)du
                                                   : (((int32_t)du_low - INT32_MAX) - 1);
    const float counted = (float)di;
    s->match_count = count;
    if (!s->match_primed) {
        s->match_primed = true;
        return s->obs_speed_rad_s + s->dev_speed_rad_s;
    }
    /* Where a wheel on the model would be within the count now read. */
    float shift = (s->dtheta_rad * c->counts_per_rad) - counted;
    if (!(fabsf(shift) < FF_MATCH_SHIFT_MAX_COUNTS)) {
        /* not finite, or far beyond any wheel's tick: start again from
         * the whole count (no deviation measured) */
        s->match_lo_counts = -0.5f;
        s->match_hi_counts = 0.5f;
        shift = 0.0f;
    }
    float lo = s->match_lo_counts + shift;
    float hi = s->match_hi_counts + shift;
    /* Off the count: the wheel has left the model by at least the gap. */
    float gap = 0.0f;
    if (lo > 0.5f) {
        gap = 0.5f - lo;
    } else if (hi < -0.5f) {
        gap = -0.5f - hi;
    } else {
        /* a wheel on the model shows this count: no evidence of an error */
    }
    /* lo and hi are finite here (the shift is bounded above) */
    s->match_lo_counts = agv_max_nn(lo + gap, -0.5f);
    s->match_hi_counts = agv_min_nn(hi + gap, 0.5f);
    /* The same observer copy on the proven deviation. */
    const ff_obs_t o = (obs != NULL) ? *obs : ff_obs_of(c);
    const float dev_speed =
        ff_observer_step(&o, &s->dev_err_rad, &s->dev_speed_rad_s, gap * c->rad_per_count);
    return s->obs_speed_rad_s + dev_speed;
}

/*
 * agv_speed_ff_step() (agv/speed_ff.h), inline. The ff_v it returns is
 * always finite: 0 on a reset, else the model input v, and the new model
 * speed checked finite below is a float sum with the term bd[0] * v, which
 * is not finite for an infinite or NaN v (0 * inf is NaN). checked: the
 * caller has established s != NULL, c != NULL and v_max_v, i_limit_a
 * finite (the control tick: once per tick); those checks are then left out
 * (the same result). agv_speed_ff_step() passes false. i_on is
 * i_limit_a > 0.0f (the tick compares once for four wheels). obs: c's
 * observer constants (ff_obs_of), or NULL to read them here.
 */
AGV_ALWAYS_INLINE agv_speed_ff_out_t ff_step(agv_speed_ff_state_t *s,
                                             const agv_speed_ff_config_t *c,
                                             float target_rad_s, float v_max_v,
                                             float i_limit_a, bool i_on, bool checked,
                                             const ff_obs_t *obs)
{
    agv_speed_ff_out_t out = {0.0f, 0.0f};
    if (!checked && (s == NULL || c == NULL)) {
        return out;
    }
    /* isfinite of all three with one comparison (agv/inline_util.h); the
     * order of the terms does not change whether the sum is 0 */
    float probe = agv_finite_probe(target_rad_s);
    if (!checked) {
        probe += agv_finite_probe(v_max_v) + agv_finite_probe(i_limit_a);
    }
    if (!(probe == 0.0f)) {
        agv_speed_ff_reset_inline(s, 0.0f, 0.0f);
        return out;
    }
    /* The filtered model speed at t_k, like the observer's estimate. */
    out.ref_rad_s = s->obs_speed_rad_s;

    float v_model; /* the new input, or the held one (in a local: not read back) */
    if (s->tick == 0u) {
        float v = c->g_target * target_rad_s - c->g_w * s->w_rad_s - c->g_i * s->i_a;
        /* The margin leaves the feedback headroom during transients, but
         * never keeps the model from holding a target the supply can hold. */
        const float v_hold = c->hold_v_per_w * target_rad_s;
        float room = c->v_margin * v_max_v;
        room = fabsf(v_hold) > room ? fabsf(v_hold) : room;
        room = room > v_max_v ? v_max_v : room;
        /* The current window of the output clamp, |V - Ke W| <= R I_max,
         * centred where the clamp will see the speed: on the observer's
         * view of the model (it lags the model in a fast transient). */
        const float emf = c->back_emf_v_s_rad * s->obs_speed_rad_s;
        const float head = c->v_margin * c->resistance_ohm * i_limit_a;
        if (i_on && (fabsf(v) <= room) && (fabsf(v - emf) <= head)) {
            /* Within both windows (the usual step; |v| <= room is
             * -room <= v <= room, both false for a room < 0 or NaN, and
             * |v - emf| <= head the current window up to rounding, false
             * for a head < 0 or NaN): then the clamp below would leave v
             * as it is, or move it by the rounding of emf +- head. */
        } else {
            float hi = room;
            float lo = -room;
            if (i_on) {
                lo = emf - head > lo ? emf - head : lo;
                hi = emf + head < hi ? emf + head : hi;
                if (lo > hi) {
                    lo = hi;
                }
            }
            v = v > hi ? hi : (v < lo ? lo : v);
        }
        s->v_m = v;
        v_model = v;
    } else {
        v_model = s->v_m;
    }
    s->tick = (uint16_t)(s->tick + 1u >= c->model_ticks ? 0u : s->tick + 1u);
    const float v = v_model;
    out.ff_v = v;

    /* Advance the model over [t_k, t_k+1) and its exact angle increment. */
    const float dtheta = c->th_w_s * s->w_rad_s + c->th_i_s * s->i_a + c->th_v_s * v;
    const float w = c->ad[0][0] * s->w_rad_s + c->ad[0][1] * s->i_a + c->bd[0] * v;
    const float i = c->ad[1][0] * s->w_rad_s + c->ad[1][1] * s->i_a + c->bd[1] * v;
    /* finite when w and i are (the same finite state and v, finite
     * coefficients): the check below covers it */
    const float i_mean = c->im_w * s->w_rad_s + c->im_i * s->i_a + c->im_v * v;
    s->w_rad_s = w;
    s->i_a = i;
    s->dtheta_rad = dtheta;
    s->i_mean_a = i_mean;

    const ff_obs_t o = (obs != NULL) ? *obs : ff_obs_of(c);
    const float obs_speed = ff_observer_step(&o, &s->obs_err_rad, &s->obs_speed_rad_s, dtheta);
    if (!(agv_finite_probe(w) + agv_finite_probe(i) + agv_finite_probe(obs_speed) == 0.0f)) {
        agv_speed_ff_reset_inline(s, 0.0f, 0.0f);
        out.ff_v = 0.0f;
    }
    return out;
}

#endif /* AGV_SPEED_FF_INLINE_H */
