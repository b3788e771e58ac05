/* The reference generator: command interpolation and limits (agv/reference.h). */
#include "agv/reference.h"

#include <float.h>
#include <math.h>
#include <string.h>

#include "agv/inline_util.h"
#include "cmd_interp_inline.h"

#define NO_LIMIT FLT_MAX
/* "On the target" to rounding: an absolute floor plus 10 ppm of the value. */
#define TRACK_TOL(v) (1e-6f + 1e-5f * fabsf(v))

/* ---- interpolator ----------------------------------------------------------- */

void agv_cmd_interp_reset(agv_cmd_interp_t *ip, const float *value, uint8_t dim,
                          float period_hint_ticks)
{
    memset(ip, 0, sizeof *ip);
    ip->dim = dim <= AGV_REF_DIM ? dim : AGV_REF_DIM;
    for (uint8_t k = 0; k < ip->dim; k++) {
        ip->value[k] = value[k];
        ip->target[k] = value[k];
    }
    ip->period_ticks = agv_fmaxf(1.0f, period_hint_ticks);
}

void agv_cmd_interp_sample(agv_cmd_interp_t *ip, const float *sample)
{
    cmd_interp_sample(ip, sample);
}

void agv_cmd_interp_hold(agv_cmd_interp_t *ip, const float *sample)
{
    update_period(ip);
    for (uint8_t k = 0; k < ip->dim; k++) {
        ip->target[k] = sample[k];
        ip->value[k] = sample[k];
        ip->slope[k] = 0.0f;
        ip->trend[k] = 0.0f;
        ip->trend_before[k] = 0.0f;
    }
    ip->ticks_left = 0;
    ip->extra_left = 0;
    ip->since_sample = 0;
    ip->has_sample = true;
}

void agv_cmd_interp_tick(agv_cmd_interp_t *ip)
{
    cmd_interp_tick(ip);
}

/* ---- limiter ------------------------------------------------------------------- */

/* A limit of the table, 0 (or less, or NaN) = off. */
AGV_ALWAYS_INLINE float limit_or_none(float l)
{
    return l > 0.0f ? l : NO_LIMIT;
}

/* (in place too: p->lim may be *lim) */
void agv_ref_limits_prepare(agv_ref_limits_prep_t *p, const agv_ref_limits_t *lim, uint8_t dim)
{
    bool rate_on = false;
    bool jerk_on = false;
    for (uint8_t k = 0; k < (uint8_t)AGV_REF_DIM; k++) {
        const float accel = lim->accel[k];
        const float decel = lim->decel[k];
        const float jerk = lim->jerk[k];
        if (k < dim) {
            rate_on = rate_on || accel > 0.0f || decel > 0.0f;
            jerk_on = jerk_on || jerk > 0.0f;
            p->lim.accel[k] = limit_or_none(accel);
            p->lim.decel[k] = limit_or_none(decel);
            /* NaN for off: a minimum with it (min_keep) keeps the other */
            p->lim.jerk[k] = jerk > 0.0f ? jerk : NAN;
        } else {
            /* a coordinate not in use: no limit of its own */
            p->lim.accel[k] = NO_LIMIT;
            p->lim.decel[k] = NO_LIMIT;
            p->lim.jerk[k] = NAN;
        }
    }
    p->rate_on = rate_on;
    p->jerk_on = jerk_on;
}

/* The limits on a rate at value v of coordinate k, for both signs of the
 * rate: acceleration while |v| grows (or from rest), deceleration while it
 * falls. "Grows" is v == 0 || (v > 0) == (rate > 0); for rate > 0 that is
 * v >= 0, for any other rate (0, or NaN) it is !(v > 0). Chosen once per
 * coordinate, then each rate takes its own with one comparison (pick).
 * lim is a prepared set: accel and decel > 0 (NO_LIMIT for off). */
typedef struct {
    float up;   /* for a rate > 0 */
    float down; /* for a rate <= 0 (or NaN) */
} rate_pair_t;

AGV_ALWAYS_INLINE rate_pair_t rate_limits_at(const agv_ref_limits_t *lim, uint8_t k, float v)
{
    const float acc = lim->accel[k];
    const float dec = lim->decel[k];
    const rate_pair_t p = {(v >= 0.0f) ? acc : dec, (v > 0.0f) ? dec : acc};
    return p;
}

AGV_ALWAYS_INLINE float pick(rate_pair_t p, float rate)
{
    return (rate > 0.0f) ? p.up : p.down;
}

/* The limit on a rate of the given sign at value v. */
AGV_ALWAYS_INLINE float rate_limit(const agv_ref_limits_t *lim, uint8_t k, float v, float rate)
{
    return pick(rate_limits_at(lim, k, v), rate);
}

/* fminf(x, y) for an x that is never NaN (each use says why): a NaN y
 * gives x, as fminf does, and equal operands give y, as agv_fminf does. */
AGV_ALWAYS_INLINE float min_keep(float x, float y)
{
    return (y <= x) ? y : x;
}

/* isfinite of every element of the four arrays, with one comparison
 * (agv_finite_probe). */
AGV_ALWAYS_INLINE bool all_finite4(const float *y, const float *a, const float *r, const float *s,
                        uint8_t dim)
{
    float probe = 0.0f;
    #pragma GCC unroll 4
    for (uint8_t k = 0; k < dim; k++) {
        probe += agv_finite_probe(y[k]) + agv_finite_probe(a[k]) + agv_finite_probe(r[k]) +
                 agv_finite_probe(s[k]);
    }
    return probe == 0.0f;
}

/* Without jerk limits: the change r - y, scaled as a whole. */
AGV_ALWAYS_INLINE bool rate_limited_step(float *y, float *a, const float *r, uint8_t dim,
                              const agv_ref_limits_t *lim, float dt)
{
    float scale = 1.0f;
    #pragma GCC unroll 4
    for (uint8_t k = 0; k < dim; k++) {
        const float d = r[k] - y[k];
        const float step = rate_limit(lim, k, y[k], d) * dt;
        /* A rest beyond the step by rounding noise only (1e-4 of the step or
         * 64 ulp of the target) is completed now: a whole number of steps is
         * not followed by an ulp-sized extra one. */
        const float noise = agv_fmaxf(1e-4f * step, 64.0f * FLT_EPSILON * fabsf(r[k]));
        if (fabsf(d) > step + noise) {
            scale = min_keep(scale, step / fabsf(d)); /* scale is never NaN */
        }
    }
    #pragma GCC unroll 4
    for (uint8_t k = 0; k < dim; k++) {
        const float next = scale < 1.0f ? y[k] + (r[k] - y[k]) * scale : r[k];
        a[k] = (next - y[k]) / dt;
        y[k] = next;
    }
    return scale < 1.0f;
}

/* The largest factor f <= 1 (running in *f) with |f v| <= bound: one
 * coordinate of a scaling "as a whole" (the minimum over k, in k's order).
 * *f starts at 1 and is never NaN (min_keep). */
AGV_ALWAYS_INLINE void fit_one(float *f, float v, float bound)
{
    if (fabsf(v) > bound) {
        *f = min_keep(*f, bound / fabsf(v));
    }
}

/* With jerk limits: the rate is brought towards s + gain e (capped by the
 * acceleration limits), by at most the jerk limit per tick. Each loop runs
 * over the coordinates once; the minima are taken in the coordinates'
 * order. */
AGV_ALWAYS_INLINE bool jerk_limited_step(float *y, float *a, const float *r, const float *s, uint8_t dim,
                              const agv_ref_limits_prep_t *p, float dt)
{
    const agv_ref_limits_t *lim = &p->lim;
    /* (zeroed: GCC cannot see that the loops fill the first dim) */
    float e[AGV_REF_DIM] = {0.0f, 0.0f, 0.0f, 0.0f};
    float eb[AGV_REF_DIM] = {0.0f, 0.0f, 0.0f, 0.0f};
    float want[AGV_REF_DIM] = {0.0f, 0.0f, 0.0f, 0.0f};
    float bound[AGV_REF_DIM] = {0.0f, 0.0f, 0.0f, 0.0f};
    /* The rate limits are hard: a rate above them (limits lowered live, or
     * a rate carried over from another command kind's limits) is scaled
     * back at once, as a whole. */
    float over = 1.0f;
    /* y does not change before the last loop: each coordinate's pair of
     * rate limits serves the three rates below. */
    rate_pair_t at[AGV_REF_DIM] = {{0.0f, 0.0f}, {0.0f, 0.0f}, {0.0f, 0.0f}, {0.0f, 0.0f}};
    #pragma GCC unroll 4
    for (uint8_t k = 0; k < dim; k++) {
        at[k] = rate_limits_at(lim, k, y[k]);
        fit_one(&over, a[k], pick(at[k], a[k]));
    }
    /* The closing gain along the error eb: the rate that the binding
     * coordinate's acceleration limit allows, and the discrete braking curve
     * g = sqrt(2 mu + (mu dt / 2)^2) - mu dt / 2, mu = J / |e|, of its jerk
     * limit, both as a fraction of e per second (unit-free, so the
     * direction of e is kept). */
    if (over < 1.0f) {
        /* (a * 1 is a for the finite a here: the common case skips it) */
        #pragma GCC unroll 4
        for (uint8_t k = 0; k < dim; k++) {
            a[k] *= over;
        }
    }
    float by_rate = 1.0f / dt; /* at most the whole error in one tick */
    float mu = NO_LIMIT;
    #pragma GCC unroll 4
    for (uint8_t k = 0; k < dim; k++) {
        e[k] = r[k] - y[k];
        /* The braking curve is for the error before the target's own move
         * in this tick: the step then closes exactly what it removes. */
        eb[k] = e[k] - s[k] * dt;
        if (eb[k] != 0.0f) {
            /* by_rate and mu are never NaN: 1 / dt with dt > 0, FLT_MAX,
             * and min_keep's results */
            by_rate = min_keep(by_rate, pick(at[k], eb[k]) / fabsf(eb[k]));
            /* (a jerk limit that is off is NaN: min_keep keeps mu) */
            mu = min_keep(mu, lim->jerk[k] / fabsf(eb[k]));
        }
    }
    float gain = by_rate;
    if (mu != NO_LIMIT) {
        const float half = 0.5f * mu * dt;
        gain = min_keep(by_rate, sqrtf(half * half + 2.0f * mu) - half);
    }
    float cap = 1.0f;
    #pragma GCC unroll 4
    for (uint8_t k = 0; k < dim; k++) {
        want[k] = s[k] + eb[k] * gain;
        fit_one(&cap, want[k], pick(at[k], want[k]));
    }
    float jerk_fit = 1.0f;
    #pragma GCC unroll 4
    for (uint8_t k = 0; k < dim; k++) {
        want[k] = (want[k] * cap) - a[k]; /* now the change of the rate */
        bound[k] = lim->jerk[k] > 0.0f ? lim->jerk[k] * dt : NO_LIMIT;
        fit_one(&jerk_fit, want[k], bound[k]);
    }
    bool met = true;
    #pragma GCC unroll 4
    for (uint8_t k = 0; k < dim; k++) {
        const float a_prev = a[k];
        a[k] += want[k] * jerk_fit;
        const float next = y[k] + a[k] * dt;
        /* Met: the step reaches the target, and the rate can take the
         * target's from the last one in one jerk step. */
        met = met && (e[k] * (r[k] - next) <= 0.0f || fabsf(r[k] - next) <= TRACK_TOL(r[k])) &&
              fabsf(s[k] - a_prev) <= bound[k];
        y[k] = next;
    }
    if (met) {
        #pragma GCC unroll 4
        for (uint8_t k = 0; k < dim; k++) {
            y[k] = r[k];
            a[k] = s[k];
        }
    }
    return !met;
}

/* The reference is on the target's track (to rounding) and the target's
 * own rate is within every limit: the step simply follows the target. The
 * common case while a command is tracked, so it is tried first; false for
 * any non-finite input. */
AGV_ALWAYS_INLINE bool follows_target(const float *y, const float *a, const float *r, const float *s,
                           uint8_t dim, const agv_ref_limits_prep_t *p, float dt)
{
    const agv_ref_limits_t *lim = &p->lim;
    #pragma GCC unroll 4
    for (uint8_t k = 0; k < dim; k++) {
        const float off_track = r[k] - y[k] - s[k] * dt;
        const float jerk_step = lim->jerk[k] > 0.0f ? lim->jerk[k] * dt : NO_LIMIT;
        if (!(fabsf(off_track) <= TRACK_TOL(r[k]) &&
              fabsf(s[k]) <= rate_limit(lim, k, y[k], s[k]) &&
              fabsf(s[k] - a[k]) <= jerk_step)) {
            return false;
        }
    }
    return true;
}

AGV_ALWAYS_INLINE bool limit_step(float *y, float *a, const float *r, const float *s, uint8_t dim,
                                  const agv_ref_limits_prep_t *p, float dt_s)
{
    const agv_ref_limits_t *lim = &p->lim;
    if (dim > AGV_REF_DIM || !(dt_s > 0.0f)) {
        return true;
    }
    if (follows_target(y, a, r, s, dim, p, dt_s)) {
        #pragma GCC unroll 4
        for (uint8_t k = 0; k < dim; k++) {
            y[k] = r[k];
            a[k] = s[k];
        }
        return false;
    }
    if (!all_finite4(y, a, r, s, dim)) {
        return true;
    }
    if (p->jerk_on) {
        return jerk_limited_step(y, a, r, s, dim, p, dt_s);
    }
    if (p->rate_on) {
        return rate_limited_step(y, a, r, dim, lim, dt_s);
    }
    #pragma GCC unroll 4
    for (uint8_t k = 0; k < dim; k++) {
        y[k] = r[k];
        a[k] = s[k];
    }
    return false;
}

/* The loops unrolled for the two dimensions (a constant trip count). A
 * coordinate at rest at a target at rest (all four +0) takes no part in
 * any minimum or test of the step and stays there: dimension 3 is
 * dimension 4 with such a fourth coordinate, and any smaller dimension is
 * run as 3 with zeros in the coordinates not in use (their limits are off:
 * agv_ref_limits_prepare). */
bool agv_ref_limit_step_prepared(float *y, float *a, const float *r, const float *s, uint8_t dim,
                                 const agv_ref_limits_prep_t *p, float dt_s)
{
    return (dim == (uint8_t)AGV_REF_DIM) ? limit_step(y, a, r, s, AGV_REF_DIM, p, dt_s)
                                         : limit_step(y, a, r, s, 3u, p, dt_s);
}

bool agv_ref_limit_step(float *y, float *a, const float *r, const float *s, uint8_t dim,
                        const agv_ref_limits_t *lim, float dt_s)
{
    bool limited = true; /* a dim beyond AGV_REF_DIM: nothing done */
    agv_ref_limits_prep_t p;
    if (dim == (uint8_t)AGV_REF_DIM) {
        agv_ref_limits_prepare(&p, lim, dim);
        limited = agv_ref_limit_step_prepared(y, a, r, s, AGV_REF_DIM, &p, dt_s);
    } else if (dim < (uint8_t)AGV_REF_DIM) {
        agv_ref_limits_prepare(&p, lim, dim);
        float y3[3] = {0.0f, 0.0f, 0.0f};
        float a3[3] = {0.0f, 0.0f, 0.0f};
        float r3[3] = {0.0f, 0.0f, 0.0f};
        float s3[3] = {0.0f, 0.0f, 0.0f};
        for (uint8_t k = 0; k < dim; k++) {
            y3[k] = y[k];
            a3[k] = a[k];
            r3[k] = r[k];
            s3[k] = s[k];
        }
        limited = agv_ref_limit_step_prepared(y3, a3, r3, s3, 3u, &p, dt_s);
        for (uint8_t k = 0; k < dim; k++) {
            y[k] = y3[k];
            a[k] = a3[k];
        }
    } else {
        /* out of range */
    }
    return limited;
}
