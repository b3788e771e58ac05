/* The estimator's friction model of one wheel (see agv/friction.h). */
#include "agv/friction.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>

static bool fr_nonneg(float x) { return isfinite(x) && x >= 0.0f; }

int agv_friction_init(agv_friction_t *f, float viscous_nm_s_rad, float coulomb_nm,
                      float static_ratio, float stribeck_speed_rad_s, float rest_speed_rad_s)
{
    if (f == NULL || !fr_nonneg(viscous_nm_s_rad) || !fr_nonneg(coulomb_nm) ||
        !(isfinite(static_ratio) && static_ratio >= 1.0f) ||
        !(stribeck_speed_rad_s > 0.0f) || !fr_nonneg(rest_speed_rad_s)) {
        return -EINVAL;
    }
    const float inv = 1.0f / stribeck_speed_rad_s; /* 0 for an infinite W_s */
    *f = (agv_friction_t){
        .viscous_nm_s_rad = viscous_nm_s_rad,
        .coulomb_nm = coulomb_nm,
        .static_excess = static_ratio - 1.0f,
        .stribeck_inv2 = inv * inv,
        .rest_speed_rad_s = rest_speed_rad_s,
    };
    return 0;
}

agv_friction_out_t agv_friction_eval(const agv_friction_t *f, float w_rad_s, float u_nm)
{
    agv_friction_out_t o;
    if (fabsf(w_rad_s) < f->rest_speed_rad_s) {
        /* Static friction holds the wheel: it takes the motor torque up to
         * the break-away level F_s = F_c s. */
        const float f_s = f->coulomb_nm * (1.0f + f->static_excess);
        o.torque_nm = u_nm > f_s ? f_s : (u_nm < -f_s ? -f_s : u_nm);
        o.coulomb_shape = 0.0f;
        o.at_rest = true;
        return o;
    }
    const float x2 = w_rad_s * w_rad_s * f->stribeck_inv2;
    const float level = 1.0f + f->static_excess / (1.0f + x2);
    /* A NaN speed fails both comparisons above and lands here: NaN out. */
    o.coulomb_shape = w_rad_s > 0.0f ? level : (w_rad_s < 0.0f ? -level : w_rad_s);
    o.torque_nm = f->viscous_nm_s_rad * w_rad_s + f->coulomb_nm * o.coulomb_shape;
    o.at_rest = false;
    return o;
}
