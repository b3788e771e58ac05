/*
 * The friction model's evaluation, inline (internal to the core):
 * friction.c's agv_friction_eval() is a call of this, and the estimator's
 * observer block (estimator.c) inlines the same code for its four wheels.
 */
#ifndef AGV_FRICTION_INLINE_H
#define AGV_FRICTION_INLINE_H

#include <math.h>
#include <stdbool.h>

#include "agv/friction.h"
#include "agv/inline_util.h"

AGV_ALWAYS_INLINE agv_friction_out_t fr_eval(const agv_friction_t *f, float w_rad_s,
                                             float u_nm)
{
    agv_friction_out_t o;
    if (fabsf(w_rad_s) < f->rest_speed_rad_s) {
        /* Static friction holds the wheel: it takes the motor torque up to
         * the break-away level F_s = F_c s. */
        const float f_s = f->coulomb_nm * (1.0f + f->static_excess);
        o.torque_nm = (u_nm > f_s) ? f_s : ((u_nm < -f_s) ? -f_s : u_nm);
        o.coulomb_shape = 0.0f;
        o.at_rest = true;
    } else {
        const float x2 = (w_rad_s * w_rad_s) * f->stribeck_inv2;
        const float level = 1.0f + (f->static_excess / (1.0f + x2));
        /* A NaN speed fails both comparisons above and lands here: NaN out. */
        o.coulomb_shape = (w_rad_s > 0.0f) ? level : ((w_rad_s < 0.0f) ? -level : w_rad_s);
        o.torque_nm = (f->viscous_nm_s_rad * w_rad_s) + (f->coulomb_nm * o.coulomb_shape);
        o.at_rest = false;
    }
    return o;
}

#endif /* AGV_FRICTION_INLINE_H */
