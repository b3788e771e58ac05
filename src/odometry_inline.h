/*
 * The odometry step, inline (internal to the core): odometry.c's
 * agv_odom_update() and agv_odom_heading_trig() are calls of these, and the
 * control tick (control.c) inlines the same code.
 *
 * The pose is float and grows without bound while the per-tick increments
 * are tiny (1 mm at 1 m/s and 1 kHz), so every sum is compensated (Kahan):
 * the rounding error of each addition is kept and fed into the next one.
 */
#ifndef AGV_ODOMETRY_INLINE_H
#define AGV_ODOMETRY_INLINE_H

#include <float.h>
#include <math.h>
#include <stdbool.h>

#include "agv/inline_util.h"
#include "agv/kinematics.h"
#include "agv/odometry.h"

/* Below this |wz dt| the series of sin(d)/d and (1-cos d)/d is used: its
 * truncation error is < d^4/120 < 1e-14, far below float resolution. */
#define ODOM_SERIES_MAX_RAD 1e-3f

#define ODOM_PI_F     3.14159265358979f
#define ODOM_TWO_PI_F 6.28318530717959f
/* 2 pi minus its float value: a wrap by ODOM_TWO_PI_F alone would leave
 * this much error per turn. */
#define ODOM_TWO_PI_LO_F (-1.7484555e-7f)
/* The cached cos and sin of the heading are carried from tick to tick by
 * the rotation of the step (a few float operations instead of cosf and
 * sinf); every this many steps they are computed afresh, so the rounding
 * of the rotations (about an ulp each) never adds up to more than some
 * 1e-6. */
#define ODOM_TRIG_REANCHOR 16u

/* sum += inc with the lost low-order part carried in *comp
 * (true sum = *sum - *comp). */
AGV_ALWAYS_INLINE void add_compensated(float *sum, float *comp, float inc)
{
    const float y = inc - *comp;
    const float t = *sum + y;
    *comp = (t - *sum) - y;
    *sum = t;
}

/* agv_odom_heading_trig: true when the
 * cache is for this heading (the same bit pattern; a heading written by
 * hand, a -0 for a +0 included, does not match and is computed). */
AGV_ALWAYS_INLINE bool odom_heading_trig(const agv_odometry_t *odom, float *cos_theta, float *sin_theta)
{
    const float theta = odom->pose.theta_rad;
    const bool hit =
        odom->trig_valid && (agv_float_bits(odom->trig_theta_rad) == agv_float_bits(theta));
    if (hit) {
        *cos_theta = odom->cos_theta;
        *sin_theta = odom->sin_theta;
    } else {
        *cos_theta = cosf(theta);
        *sin_theta = sinf(theta);
    }
    return hit;
}

/* odom_update for a finite twist and a finite dt_s > 0. */
AGV_ALWAYS_INLINE void odom_step(agv_odometry_t *odom, agv_twist_t body, float dt_s)
{
    const float d = body.wz_rad_s * dt_s; /* heading change over the step */

    /* The start-frame velocity is R(wz t)[vx, vy]; integrated over dt it is
     * dt * [S vx - C vy, C vx + S vy] with S = sin(d)/d, C = (1 - cos d)/d. */
    float s_over_d;
    float c_over_d;
    float sin_d;           /* sin d */
    float one_minus_cos_d; /* 1 - cos d */
    if (fabsf(d) < ODOM_SERIES_MAX_RAD) {
        const float d2 = d * d;
        s_over_d = 1.0f - (d2 / 6.0f);
        c_over_d = d * (0.5f - (d2 / 24.0f));
        sin_d = d * s_over_d;
        one_minus_cos_d = d * c_over_d;
    } else {
        /* 1 - cos d = 2 sin^2(d/2) avoids cancellation for small d. */
        const float sh = sinf(0.5f * d);
        sin_d = sinf(d);
        one_minus_cos_d = 2.0f * sh * sh;
        s_over_d = sin_d / d;
        c_over_d = one_minus_cos_d / d;
    }
    const float dx_body = dt_s * ((s_over_d * body.vx_m_s) - (c_over_d * body.vy_m_s));
    const float dy_body = dt_s * ((c_over_d * body.vx_m_s) + (s_over_d * body.vy_m_s));

    const float theta0 = odom->pose.theta_rad;
    float c0;
    float s0;
    const bool cached = odom_heading_trig(odom, &c0, &s0);
    add_compensated(&odom->pose.x_m, &odom->comp_x_m, (c0 * dx_body) - (s0 * dy_body));
    add_compensated(&odom->pose.y_m, &odom->comp_y_m, (s0 * dx_body) + (c0 * dy_body));

    /* Heading: whole turns of a long step first (rare), then the compensated
     * sum stays within (-2 pi, 2 pi] and one exact correction wraps it; the
     * part of 2 pi that the float constant misses goes into the remainder. */
    float theta = theta0;
    float comp = odom->comp_theta_rad;
    /* agv_wrap_angle returns an angle in (-pi, pi] as it is (ODOM_PI_F is
     * the same float as its KIN_PI_F): the call only for the rest. */
    const bool d_in_range = (d > -ODOM_PI_F) && (d <= ODOM_PI_F);
    const float d_wrapped = d_in_range ? d : agv_wrap_angle(d);
    add_compensated(&theta, &comp, d_wrapped);
    if (!((theta > -ODOM_PI_F) && (theta <= ODOM_PI_F))) { /* (the common case tested once) */
        if (theta > ODOM_PI_F) {
            theta -= ODOM_TWO_PI_F; /* exact (Sterbenz) */
            comp += ODOM_TWO_PI_LO_F;
        } else if (theta <= -ODOM_PI_F) {
            theta += ODOM_TWO_PI_F;
            comp -= ODOM_TWO_PI_LO_F;
        } else {
            /* NaN */
        }
        if (!((theta > -ODOM_PI_F) && (theta <= ODOM_PI_F))) {
            /* theta0 was written out of range by hand: plain wrap */
            theta = agv_wrap_angle(theta);
            comp = 0.0f;
        }
    }
    odom->pose.theta_rad = theta;
    odom->comp_theta_rad = comp;
    /* For the next update and this tick's body wrench. */
    odom->trig_theta_rad = theta;
    if (cached && d_in_range && (odom->trig_age < ODOM_TRIG_REANCHOR)) {
        /* cos and sin of theta0 + d by the rotation of the step */
        odom->cos_theta = c0 - ((c0 * one_minus_cos_d) + (s0 * sin_d));
        odom->sin_theta = s0 + ((c0 * sin_d) - (s0 * one_minus_cos_d));
        odom->trig_age++;
    } else {
        odom->cos_theta = cosf(theta);
        odom->sin_theta = sinf(theta);
        odom->trig_age = 0u;
    }
    odom->trig_valid = true;

    /* |v| by one square root; hypotf where the squares would overflow */
    const float speed2 = (body.vx_m_s * body.vx_m_s) + (body.vy_m_s * body.vy_m_s);
    const float speed = (speed2 <= FLT_MAX) ? sqrtf(speed2) : hypotf(body.vx_m_s, body.vy_m_s);
    add_compensated(&odom->distance_m, &odom->comp_distance_m, speed * dt_s);
}

/* agv_odom_update */
AGV_ALWAYS_INLINE void odom_update(agv_odometry_t *odom, agv_twist_t body, float dt_s)
{
    /* isfinite of all four with one comparison (agv/inline_util.h); a bad
     * sample never poisons the pose */
    if (((agv_finite_probe(dt_s) + agv_finite_probe(body.vx_m_s) + agv_finite_probe(body.vy_m_s) +
          agv_finite_probe(body.wz_rad_s)) == 0.0f) &&
        (dt_s > 0.0f)) {
        odom_step(odom, body, dt_s);
    }
}

#endif /* AGV_ODOMETRY_INLINE_H */
