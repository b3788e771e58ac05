/*
 * Wheel speed from a wrapping quadrature counter (see agv/wheel_encoder.h).
 *
 * All counter arithmetic is done in uint32_t and converted back to int32_t
 * by an explicit, well-defined path, so wraps of the 16/32-bit hardware
 * counter, of count_acc and of the observer position are all harmless.
 */
#include "agv/wheel_encoder.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>

#include "agv/inline_util.h"
#include "wheel_encoder_inline.h"

int agv_encoder_config_check(const agv_encoder_config_t *c)
{
    if (c == NULL) {
        return -EINVAL;
    }
    if (c->counter_bits != 16u && c->counter_bits != 32u) {
        return -EINVAL;
    }
    if (c->direction != 1 && c->direction != -1) {
        return -EINVAL;
    }
    if (c->counts_per_motor_rev == 0u) {
        return -EINVAL;
    }
    if (!isfinite(c->gear_ratio) || !(c->gear_ratio > 0.0f)) {
        return -EINVAL;
    }
    if (!isfinite(c->observer_bandwidth_rad_s) || c->observer_bandwidth_rad_s < 0.0f) {
        return -EINVAL;
    }
    /* A revolution must span at least one count, and the product must be a
     * usable float (a huge ratio could overflow). */
    const float cpr = enc_counts_per_wheel_rev(c);
    if (!isfinite(cpr) || !(cpr >= 1.0f)) {
        return -EINVAL;
    }
    return 0;
}

float agv_encoder_rad_per_count(const agv_encoder_config_t *c)
{
    return enc_rad_per_count(c);
}

int agv_encoder_config_prepare(agv_encoder_config_t *c, float nominal_dt_s)
{
    const int rc = agv_encoder_config_check(c);
    if (rc != 0) {
        return rc;
    }
    const enc_geometry_t g = enc_geometry_compute(c);
    c->cpr = g.cpr;
    c->rad_per_count = g.rpc;
    c->cpr_exact = g.n;
    c->prepared_cpmr = c->counts_per_motor_rev;
    c->prepared_gear_ratio = c->gear_ratio;
    c->prepared_dt_s = 0.0f;
    c->prepared_bw_rad_s = 0.0f;
    c->obs_alpha = 0.0f;
    c->obs_beta_per_s = 0.0f;
    const float bw = c->observer_bandwidth_rad_s;
    const float u = bw * nominal_dt_s;
    /* The same conditions as the observer path of agv_encoder_update. */
    if (nominal_dt_s > 0.0f && isfinite(nominal_dt_s) && bw > 0.0f && u < ENC_DEADBEAT_U) {
        enc_observer_gains(u, nominal_dt_s, &c->obs_alpha, &c->obs_beta_per_s);
        c->prepared_dt_s = nominal_dt_s;
        c->prepared_bw_rad_s = bw;
    }
    return 0;
}

void agv_encoder_reset(agv_encoder_state_t *s)
{
    if (s == NULL) {
        return;
    }
    s->last_raw = 0u;
    s->count_acc = 0;
    s->pos_est_count = 0;
    s->pos_est_frac = 0.0f;
    s->speed_est_counts_s = 0.0f;
    s->angle_rad = 0.0f;
    s->angle_count = 0;
    s->primed = false;
}

float agv_encoder_update(agv_encoder_state_t *s, const agv_encoder_config_t *c,
                         uint32_t raw_count, float dt_s)
{
    return enc_update(s, c, raw_count, dt_s, false);
}
