/*
 * The kinematics of the control tick, inline (internal to the core):
 * kinematics.c's agv_kin_inverse(), agv_kin_forward() and
 * agv_kin_slip_residual() are calls of these, and the control tick
 * (control.c) inlines the same code.
 */
#ifndef AGV_KINEMATICS_INLINE_H
#define AGV_KINEMATICS_INLINE_H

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

#endif /* AGV_KINEMATICS_INLINE_H */
