/*
 * Torque / friction estimator (paper Eq 4-8) and body wrench (Eq 13-14 as
 * the Jacobian transpose). See agv/estimator.h for the two variants.
 */
#include "agv/estimator.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>

#include "agv/inline_util.h"

/* The paper's friction coefficients are well below 1; 2 is a generous cap
 * that still rejects unit mistakes (e.g. a percentage). */
#define EST_MU_MAX 2.0f

static bool est_positive_finite(float x)
{
    return isfinite(x) && x > 0.0f;
}

int agv_estimator_config_check(const agv_estimator_config_t *c)
{
    if (c == NULL) {
        return -EINVAL;
    }
    if (c->variant != AGV_EST_PAPER && c->variant != AGV_EST_PHYSICAL) {
        return -EINVAL;
    }
    if (!est_positive_finite(c->body_mass_kg) || !est_positive_finite(c->wheel_mass_kg) ||
        !est_positive_finite(c->gravity_m_s2) || !est_positive_finite(c->wheel_radius_m)) {
        return -EINVAL;
    }
    /* rolling_mu may be 0 (no friction term); traction_mu divides the
     * margin, so it must be > 0. */
    if (!(c->rolling_mu >= 0.0f && c->rolling_mu <= EST_MU_MAX)) {
        return -EINVAL;
    }
    if (!(c->traction_mu > 0.0f && c->traction_mu <= EST_MU_MAX)) {
        return -EINVAL;
    }
    if (c->variant == AGV_EST_PHYSICAL) {
        if (!est_positive_finite(c->torque_const_nm_a) ||
            !est_positive_finite(c->sign_speed_rad_s)) {
            return -EINVAL;
        }
        if (!(isfinite(c->viscous_nm_s_rad) && c->viscous_nm_s_rad >= 0.0f)) {
            return -EINVAL;
        }
    }
    return 0;
}

float agv_estimator_wheel_normal_load_n(const agv_estimator_config_t *c)
{
    return (c->body_mass_kg + 4.0f * c->wheel_mass_kg) * c->gravity_m_s2 * 0.25f;
}

/* sgn() of Eq 8 with sgn(0) = 0. */
static float est_sgn(float x)
{
    if (x > 0.0f) {
        return 1.0f;
    }
    if (x < 0.0f) {
        return -1.0f;
    }
    return 0.0f;
}

/* Beyond this |x|, float tanh(x) is exactly +-1: 1 - tanh(9.1) =
 * 2 / (e^18.2 + 1) = 2.5e-8, below half the float spacing under 1
 * (2^-25 = 2.98e-8), so tanhf rounds to 1 there; from 9.0109 on this holds
 * for the exact value. */
#define EST_TANH_ONE_X 9.1f

/* tanhf(x), the same value, without the library call where it is +-1
 * (any wheel faster than 9.1 w_s, i.e. nearly every moving wheel). */
static float est_smooth_sign(float x)
{
    if (fabsf(x) >= EST_TANH_ONE_X) {
        return x > 0.0f ? 1.0f : -1.0f;
    }
    return tanhf(x);
}

void agv_estimate_torques(const agv_estimator_config_t *c,
                          const float wheel_rad_s[AGV_WHEEL_COUNT],
                          const float current_a[AGV_WHEEL_COUNT],
                          agv_wheel_torques_t *out)
{
    if (c == NULL || wheel_rad_s == NULL || out == NULL) {
        return;
    }
    const bool paper = (c->variant == AGV_EST_PAPER);
    const float r = c->wheel_radius_m;
    const float normal_n = agv_estimator_wheel_normal_load_n(c);
    /* Eq 7 as printed loads every wheel with the whole weight; the physical
     * variant uses the per-wheel share. */
    const float f_s_n = paper ? c->rolling_mu * (c->body_mass_kg + 4.0f * c->wheel_mass_kg) *
                                    c->gravity_m_s2
                              : c->rolling_mu * normal_n;
    /* Largest torque the contact can pass before the wheel spins. */
    const float grip_nm = c->traction_mu * normal_n * r;

    unsigned overdrive = 0u;
    for (unsigned i = 0u; i < AGV_WHEEL_COUNT; ++i) {
        const float w = wheel_rad_s[i];
        const bool valid =
            paper ? isfinite(w)
                  : (current_a != NULL &&
                     agv_finite_probe(w) + agv_finite_probe(current_a[i]) == 0.0f);
        if (!valid) {
            /* A faulted sensor must not spread NaN into the body wrench:
             * this wheel contributes nothing and is not flagged (fault
             * detection belongs to the sensor layer). */
            out->tau_c_nm[i] = 0.0f;
            out->tau_f_nm[i] = 0.0f;
            out->tau_d_nm[i] = 0.0f;
            out->traction_margin[i] = 1.0f;
            continue;
        }
        float tau_c;
        float f_n;
        if (paper) {
            tau_c = c->wheel_mass_kg * w * r;  /* Eq 5 as printed [kg m/s] */
            f_n = f_s_n * est_sgn(w);          /* Eq 8 */
        } else {
            tau_c = c->torque_const_nm_a * current_a[i] - c->viscous_nm_s_rad * w;
            f_n = f_s_n * est_smooth_sign(w / c->sign_speed_rad_s); /* no chatter at W = 0 */
        }
        const float tau_f = f_n * r;           /* Eq 6 */
        out->tau_c_nm[i] = tau_c;
        out->tau_f_nm[i] = tau_f;
        out->tau_d_nm[i] = tau_c - tau_f;      /* Eq 4 */
        const float margin = 1.0f - fabsf(tau_c) / grip_nm;
        out->traction_margin[i] = margin;
        if (margin < 0.0f) {
            overdrive |= 1u << i;
        }
    }
    out->overdrive_mask = (uint8_t)overdrive;
}

agv_body_force_t agv_body_force(const agv_kinematics_t *kin, float theta_rad,
                                const float tau_nm[AGV_WHEEL_COUNT])
{
    agv_body_force_t f = {0.0f, 0.0f, 0.0f};
    if (kin == NULL || tau_nm == NULL) {
        return f;
    }
    /* Body-frame wrench (1/r) A^T tau; then F = R(theta)^T of it, since
     * J = A R(theta) gives J^T tau = R^T (A^T tau). */
    float bx = 0.0f;
    float by = 0.0f;
    float bz = 0.0f;
    for (unsigned i = 0u; i < AGV_WHEEL_COUNT; ++i) {
        bx += kin->a_rows[i][0] * tau_nm[i];
        by += kin->a_rows[i][1] * tau_nm[i];
        bz += kin->a_rows[i][2] * tau_nm[i];
    }
    const float inv_r = 1.0f / kin->wheel_radius_m;
    bx *= inv_r;
    by *= inv_r;
    bz *= inv_r;
    const float c = cosf(theta_rad);
    const float s = sinf(theta_rad);
    f.fx_n = c * bx - s * by;
    f.fy_n = s * bx + c * by;
    f.mz_nm = bz;
    return f;
}
