/* Two-degree-of-freedom speed feed-forward (see agv/speed_ff.h). */
#include "agv/speed_ff.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "agv/inline_util.h"
#include "agv/matrix_exp.h"
#include "speed_ff_inline.h"

/* Observer: beyond this bandwidth * dt it is the plain difference
 * (as wheel_encoder.c). */
#define FF_DEADBEAT_U 20.0f
/* Longest model step in control periods. */
#define FF_MAX_MODEL_TICKS 1000u

typedef agv_mat4_t ff_mat_t;

/* What the augmented model's first state integrates (ff_expm). */
typedef enum { FF_INTEGRATE_SPEED = 1, FF_INTEGRATE_CURRENT = 2 } ff_integrand_t;

/*
 * exp(M h) for the augmented wheel model z = [q, w, i, V] with V held:
 * M = [[0, e_w, e_i, 0], [0, A, b_voltage], [0, 0, 0, 0]] with the motor's
 * state matrices (agv_motor_state_matrix; the load torque is not modelled)
 * and q the integral of w (the angle, FF_INTEGRATE_SPEED) or of i.
 * Returns 0 or -EINVAL (non-finite).
 */
static int ff_expm(ff_mat_t *e, const agv_motor_state_matrix_t *s, float h_s,
                   ff_integrand_t integrand)
{
    const float e_w = integrand == FF_INTEGRATE_SPEED ? 1.0f : 0.0f;
    const float e_i = integrand == FF_INTEGRATE_CURRENT ? 1.0f : 0.0f;
    const ff_mat_t m = {{
        {0.0f, e_w, e_i, 0.0f},
        {0.0f, s->a[0][0], s->a[0][1], s->b_voltage[0]},
        {0.0f, s->a[1][0], s->a[1][1], s->b_voltage[1]},
        {0.0f, 0.0f, 0.0f, 0.0f},
    }};
    return agv_mat4_exp(&m, h_s, e);
}

/* The model's step over one control period, its exact angle increment and
 * its current's exact mean. */
static int period_step(agv_speed_ff_config_t *k, const agv_motor_state_matrix_t *s, float dt_s)
{
    ff_mat_t e; /* one matrix for both (the configuration's stack is the deepest) */
    if (ff_expm(&e, s, dt_s, FF_INTEGRATE_CURRENT) != 0) {
        return -EINVAL;
    }
    k->im_w = e.m[0][1] / dt_s;
    k->im_i = e.m[0][2] / dt_s;
    k->im_v = e.m[0][3] / dt_s;
    if (ff_expm(&e, s, dt_s, FF_INTEGRATE_SPEED) != 0) {
        return -EINVAL;
    }
    k->ad[0][0] = e.m[1][1];
    k->ad[0][1] = e.m[1][2];
    k->ad[1][0] = e.m[2][1];
    k->ad[1][1] = e.m[2][2];
    k->bd[0] = e.m[1][3];
    k->bd[1] = e.m[2][3];
    k->th_w_s = e.m[0][1];
    k->th_i_s = e.m[0][2];
    k->th_v_s = e.m[0][3];
    return 0;
}

/* The model voltage law: n whole control periods spanning half the
 * horizon per model step, and the gains that reach the target in two. */
static int model_gains(agv_speed_ff_config_t *k, const agv_motor_params_t *motor,
                       const agv_motor_state_matrix_t *s, float horizon_s, float dt_s)
{
    const float n_f = floorf(horizon_s / (2.0f * dt_s) + 0.5f);
    const uint16_t n = n_f < 1.0f ? 1u
                                  : (n_f > (float)FF_MAX_MODEL_TICKS ? (uint16_t)FF_MAX_MODEL_TICKS
                                                                    : (uint16_t)n_f);
    ff_mat_t em;
    if (ff_expm(&em, s, (float)n * dt_s, FF_INTEGRATE_SPEED) != 0) {
        return -EINVAL;
    }
    const float a11 = em.m[1][1];
    const float a12 = em.m[1][2];
    const float a21 = em.m[2][1];
    const float a22 = em.m[2][2];
    const float b1 = em.m[1][3];
    const float b2 = em.m[2][3];
    /* Two steps: x2 = A^2 x + A B V0 + B V1. Only V0 is applied: the first
     * row of [A B, B]^-1 (Cramer). */
    const float ab1 = a11 * b1 + a12 * b2;
    const float ab2 = a21 * b1 + a22 * b2;
    const float det = ab1 * b2 - b1 * ab2;
    if (!isfinite(det) || fabsf(det) < 1e-30f) {
        return -EINVAL;
    }
    const float r0 = b2 / det;  /* V0 = r0 d_w + r1 d_i, d = x* - A^2 x */
    const float r1 = -b1 / det;
    const float aa11 = a11 * a11 + a12 * a21, aa12 = a11 * a12 + a12 * a22;
    const float aa21 = a21 * a11 + a22 * a21, aa22 = a21 * a12 + a22 * a22;
    k->hold_i_per_w = motor->viscous_nm_s_rad / motor->torque_const_nm_a;
    k->hold_v_per_w = motor->back_emf_v_s_rad + motor->resistance_ohm * k->hold_i_per_w;
    k->g_target = r0 + r1 * k->hold_i_per_w;
    k->g_w = r0 * aa11 + r1 * aa21;
    k->g_i = r0 * aa12 + r1 * aa22;
    k->model_ticks = n;
    return 0;
}

int agv_speed_ff_config_init(agv_speed_ff_config_t *c, const agv_motor_params_t *motor,
                             float extra_inertia_kg_m2, float observer_bw_rad_s,
                             float v_margin, float horizon_s, float dt_s)
{
    if (c == NULL || agv_motor_params_validate(motor) != 0 ||
        !isfinite(extra_inertia_kg_m2) || !(extra_inertia_kg_m2 >= 0.0f) ||
        !isfinite(observer_bw_rad_s) || !(observer_bw_rad_s >= 0.0f) ||
        !(v_margin > 0.0f && v_margin <= 1.0f) || !isfinite(horizon_s) ||
        !(horizon_s > 0.0f) || !isfinite(dt_s) || !(dt_s > 0.0f)) {
        return -EINVAL;
    }
    agv_speed_ff_config_t k;
    memset(&k, 0, sizeof k);
    agv_motor_state_matrix_t s;
    agv_motor_state_matrix(motor, extra_inertia_kg_m2, &s);
    if (period_step(&k, &s, dt_s) != 0 || model_gains(&k, motor, &s, horizon_s, dt_s) != 0) {
        return -EINVAL;
    }
    k.back_emf_v_s_rad = motor->back_emf_v_s_rad;
    k.resistance_ohm = motor->resistance_ohm;
    k.v_margin = v_margin;

    /* Observer copy: the alpha-beta gains of wheel_encoder.c. */
    const float u = observer_bw_rad_s * dt_s;
    k.obs_plain = (observer_bw_rad_s > 0.0f && u < FF_DEADBEAT_U) ? 0u : 1u;
    const float one_minus_p = -expm1f(-u);
    k.obs_alpha = -expm1f(-2.0f * u);
    k.obs_beta_per_s = one_minus_p * one_minus_p / dt_s;
    k.obs_keep = 1.0f - k.obs_alpha;
    k.dt_s = dt_s;
    k.extra_inertia_kg_m2 = extra_inertia_kg_m2;
    k.observer_bw_rad_s = observer_bw_rad_s;
    k.horizon_s = horizon_s;

    if (!isfinite(k.g_target) || !isfinite(k.g_w) || !isfinite(k.g_i) ||
        !isfinite(k.th_v_s) || !isfinite(k.obs_beta_per_s) || !isfinite(k.im_w) ||
        !isfinite(k.im_i) || !isfinite(k.im_v)) {
        return -EINVAL;
    }
    *c = k;
    return 0;
}

int agv_speed_ff_config_set_dt(agv_speed_ff_config_t *c, const agv_motor_params_t *motor,
                               float dt_s)
{
    if (c == NULL) {
        return -EINVAL;
    }
    const float follow_w = c->follow_w;
    const float follow_i = c->follow_i;
    const float counts_per_rad = c->counts_per_rad;
    const float rad_per_count = c->rad_per_count;
    const int rc = agv_speed_ff_config_init(c, motor, c->extra_inertia_kg_m2,
                                            c->observer_bw_rad_s, c->v_margin, c->horizon_s,
                                            dt_s);
    c->follow_w = follow_w; /* per tick, not per second: the same at any rate */
    c->follow_i = follow_i;
    c->counts_per_rad = counts_per_rad;
    c->rad_per_count = rad_per_count;
    return rc;
}

int agv_speed_ff_set_follow(agv_speed_ff_config_t *c, float follow_w, float follow_i)
{
    if (c == NULL || !(follow_w >= 0.0f && follow_w <= 1.0f) ||
        !(follow_i >= 0.0f && follow_i <= 1.0f)) {
        return -EINVAL;
    }
    c->follow_w = follow_w;
    c->follow_i = follow_i;
    return 0;
}

int agv_speed_ff_set_counts(agv_speed_ff_config_t *c, float counts_per_rad)
{
    if ((c == NULL) || !isfinite(counts_per_rad) || !(counts_per_rad >= 0.0f)) {
        return -EINVAL;
    }
    c->counts_per_rad = counts_per_rad;
    c->rad_per_count = (counts_per_rad > 0.0f) ? (1.0f / counts_per_rad) : 0.0f;
    return 0;
}

float agv_speed_ff_measure(agv_speed_ff_state_t *s, const agv_speed_ff_config_t *c,
                           int32_t count, float w_encoder_rad_s)
{
    return agv_speed_ff_measure_inline(s, c, count, w_encoder_rad_s, false, NULL);
}

void agv_speed_ff_follow(agv_speed_ff_state_t *s, const agv_speed_ff_config_t *c,
                         float target_rad_s, float w_observed_rad_s, float i_a)
{
    agv_speed_ff_follow_inline(s, c, target_rad_s, w_observed_rad_s, i_a);
}

void agv_speed_ff_reset(agv_speed_ff_state_t *s, float w_rad_s, float i_a)
{
    agv_speed_ff_reset_inline(s, w_rad_s, i_a);
}

agv_speed_ff_out_t agv_speed_ff_step(agv_speed_ff_state_t *s, const agv_speed_ff_config_t *c,
                                     float target_rad_s, float v_max_v, float i_limit_a)
{
    return ff_step(s, c, target_rad_s, v_max_v, i_limit_a, i_limit_a > 0.0f, false, NULL);
}
