/*
 * The kinematics of the control tick, inline (internal to the core):
 * kinematics.c's agv_kin_inverse(), agv_kin_forward(),
 * agv_kin_slip_residual() and agv_kin_saturate() are calls of these, and
 * the control tick (control.c) inlines the same code.
 */
#ifndef AGV_KINEMATICS_INLINE_H
#define AGV_KINEMATICS_INLINE_H

#include <stdbool.h>
#include <stddef.h>

#include "agv/inline_util.h"
#include "agv/kinematics.h"

_Static_assert(AGV_WHEEL_COUNT == 4, "kin_inverse and kin_forward are written for 4 wheels");

AGV_ALWAYS_INLINE float inv_rows_dot(const agv_kinematics_t *kin, int i, agv_twist_t body,
                                     float inv_r)
{
    return inv_r * ((kin->a_rows[i][0] * body.vx_m_s) + (kin->a_rows[i][1] * body.vy_m_s) +
                    (kin->a_rows[i][2] * body.wz_rad_s));
}

/* W = (1/r) A nu (agv_kin_inverse). */
AGV_ALWAYS_INLINE void kin_inverse(const agv_kinematics_t *kin, agv_twist_t body,
                                   float wheel_rad_s[AGV_WHEEL_COUNT])
{
    const float inv_r = 1.0f / kin->wheel_radius_m;
    /* Written out per wheel: -Os keeps the loop, and its counter and
     * address arithmetic cost as much as the sums. */
    wheel_rad_s[0] = inv_rows_dot(kin, 0, body, inv_r);
    wheel_rad_s[1] = inv_rows_dot(kin, 1, body, inv_r);
    wheel_rad_s[2] = inv_rows_dot(kin, 2, body, inv_r);
    wheel_rad_s[3] = inv_rows_dot(kin, 3, body, inv_r);
}

AGV_ALWAYS_INLINE float fk_row_dot(const agv_kinematics_t *kin, int p,
                                   const float wheel_rad_s[AGV_WHEEL_COUNT])
{
    const float *const f = kin->fk_rows[p];
    return (((0.0f + (f[0] * wheel_rad_s[0])) + (f[1] * wheel_rad_s[1])) +
            (f[2] * wheel_rad_s[2])) +
           (f[3] * wheel_rad_s[3]);
}

/* nu = r A^+ W (agv_kin_forward). */
AGV_ALWAYS_INLINE agv_twist_t kin_forward(const agv_kinematics_t *kin,
                                          const float wheel_rad_s[AGV_WHEEL_COUNT])
{
    /* The sums of the loop it replaced, in its order (from +0, so that a
     * -0 product still sums to +0); written out for -Os, as above. */
    agv_twist_t body = {.vx_m_s = fk_row_dot(kin, 0, wheel_rad_s),
                        .vy_m_s = fk_row_dot(kin, 1, wheel_rad_s),
                        .wz_rad_s = fk_row_dot(kin, 2, wheel_rad_s)};
    return body;
}

/* (n . W) / (n . n) (agv_kin_slip_residual). */
AGV_ALWAYS_INLINE float kin_slip_residual(const agv_kinematics_t *kin,
                                          const float wheel_rad_s[AGV_WHEEL_COUNT])
{
    /* The loop's sums in its order, written out (-Os keeps the loop). */
    float s = 0.0f;
    s += kin->slip_dir[0] * wheel_rad_s[0];
    s += kin->slip_dir[1] * wheel_rad_s[1];
    s += kin->slip_dir[2] * wheel_rad_s[2];
    s += kin->slip_dir[3] * wheel_rad_s[3];
    return s * kin->slip_norm;
}

/* One wheel of agv_kin_saturate's scan: finiteness probe and largest |w|. */
AGV_ALWAYS_INLINE void sat_scan(float wi, float *w_probe, float *w_max)
{
    *w_probe += agv_finite_probe(wi);
    /* w_max is never NaN; a NaN |w| (then the probe is NaN and w_max
     * unused) leaves it, as fmaxf would. */
    const float a = fabsf(wi);
    *w_max = (a > *w_max) ? a : *w_max;
}

/* agv_kin_saturate's output, w scaled by factor: 0 gives zeros (the limit
 * may be invalid then: no clamp), below 1 the scaled speeds clamped to the
 * limit (rounding of limit / w_max can leave one ulp above it), else w as
 * it is. One test of factor for the four wheels. */
AGV_ALWAYS_INLINE void sat_wheels(const float w[AGV_WHEEL_COUNT], float factor,
                                  float wheel_limit_rad_s, float out[AGV_WHEEL_COUNT])
{
    if (factor == 0.0f) {
        out[0] = 0.0f;
        out[1] = 0.0f;
        out[2] = 0.0f;
        out[3] = 0.0f;
    } else if (factor < 1.0f) {
        /* all finite here (factor in (0, 1) needs finite inputs) */
        out[0] = agv_min_nn(agv_max_nn(w[0] * factor, -wheel_limit_rad_s), wheel_limit_rad_s);
        out[1] = agv_min_nn(agv_max_nn(w[1] * factor, -wheel_limit_rad_s), wheel_limit_rad_s);
        out[2] = agv_min_nn(agv_max_nn(w[2] * factor, -wheel_limit_rad_s), wheel_limit_rad_s);
        out[3] = agv_min_nn(agv_max_nn(w[3] * factor, -wheel_limit_rad_s), wheel_limit_rad_s);
    } else {
        /* not limited */
        out[0] = w[0];
        out[1] = w[1];
        out[2] = w[2];
        out[3] = w[3];
    }
}

/* agv_kin_saturate; body_finite: the caller has found the twist finite
 * (its test drops out). */
AGV_ALWAYS_INLINE float kin_saturate(const agv_kinematics_t *kin, agv_twist_t *body,
                                     float wheel_limit_rad_s, float wheel_rad_s[AGV_WHEEL_COUNT],
                                     bool *limited, bool body_finite)
{
    float w[AGV_WHEEL_COUNT];
    kin_inverse(kin, *body, w);
    float w_max = 0.0f;
    float w_probe = 0.0f; /* a finite twist can still overflow a wheel speed */
    /* Written out per wheel for -Os (the loop's overhead was half of it). */
    sat_scan(w[0], &w_probe, &w_max);
    sat_scan(w[1], &w_probe, &w_max);
    sat_scan(w[2], &w_probe, &w_max);
    sat_scan(w[3], &w_probe, &w_max);

    float factor;
    const float body_probe = body_finite ? 0.0f
                                         : agv_finite_probe(body->vx_m_s) +
                                               agv_finite_probe(body->vy_m_s) +
                                               agv_finite_probe(body->wz_rad_s);
    const bool all_finite = (w_probe + agv_finite_probe(wheel_limit_rad_s) + body_probe) == 0.0f;
    if (!all_finite || !(wheel_limit_rad_s > 0.0f)) {
        /* Fail safe: a bad limit or a bad command stops the base. */
        factor = 0.0f;
    } else if (w_max <= wheel_limit_rad_s) {
        factor = 1.0f;
    } else {
        factor = wheel_limit_rad_s / w_max;
    }

    if (factor < 1.0f) {
        body->vx_m_s *= factor;
        body->vy_m_s *= factor;
        body->wz_rad_s *= factor;
        if (factor == 0.0f) {
            /* Exactly zero, also for a non-finite input (NaN * 0 = NaN). */
            body->vx_m_s = 0.0f;
            body->vy_m_s = 0.0f;
            body->wz_rad_s = 0.0f;
        }
    }
    if (wheel_rad_s != NULL) {
        sat_wheels(w, factor, wheel_limit_rad_s, wheel_rad_s);
    }
    if (limited != NULL) {
        *limited = factor < 1.0f;
    }
    return factor;
}

#endif /* AGV_KINEMATICS_INLINE_H */
