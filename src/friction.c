/* The estimator's friction model of one wheel (see agv/friction.h). */
#include "agv/friction.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>

#include "friction_inline.h"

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
    return fr_eval(f, w_rad_s, u_nm);
}
