/*
 * Torque / friction estimator (paper Eq 4-8) and body forces (Eq 13-14).
 *
 * tau_d = tau_c - tau_f            (Eq 4)  developed torque per wheel [N m]
 * tau_f = f r,  f = f_s sgn(W)     (Eq 6, 8)
 * F = (1/r) J(theta)^T tau_d       (Eq 13-14 read as the Jacobian transpose)
 *
 * Two variants of tau_c and f_s:
 *  - AGV_EST_PAPER: exactly as printed: tau_c = m_w W r (Eq 5, which is a
 *    momentum-like quantity in kg m/s, not a torque), f_s = mu (m_b + 4 m_w) g
 *    (Eq 7, the whole weight on every wheel), hard sgn().
 *  - AGV_EST_PHYSICAL: tau_c = Kt i (measured current) minus the motor's
 *    viscous loss b W, f_s = mu (m_b + 4 m_w) g / 4 (per-wheel normal load),
 *    smooth sign tanh(W / w_s) near zero speed.
 */
#ifndef AGV_ESTIMATOR_H
#define AGV_ESTIMATOR_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/kinematics.h"

typedef enum {
    AGV_EST_PAPER = 0,
    AGV_EST_PHYSICAL = 1
} agv_estimator_variant_t;

typedef struct {
    agv_estimator_variant_t variant;
    float body_mass_kg;          /* m_b */
    float wheel_mass_kg;         /* m_w */
    float rolling_mu;            /* mu of Eq 7 (rolling resistance) */
    float traction_mu;           /* grip coefficient for the traction margin */
    float gravity_m_s2;          /* g */
    float wheel_radius_m;        /* r */
    float torque_const_nm_a;     /* Kt at the wheel shaft (physical variant) */
    float viscous_nm_s_rad;      /* b to subtract (physical variant; 0 = keep) */
    float sign_speed_rad_s;      /* w_s of the smooth sign (physical variant) */
} agv_estimator_config_t;

typedef struct {
    float tau_c_nm[AGV_WHEEL_COUNT];   /* "current" torque (Eq 5 or Kt i) */
    float tau_f_nm[AGV_WHEEL_COUNT];   /* friction torque (Eq 6) */
    float tau_d_nm[AGV_WHEEL_COUNT];   /* developed torque (Eq 4) */
    float traction_margin[AGV_WHEEL_COUNT]; /* 1 - |tau_c| / (mu_t N r); < 0 over-driven */
    uint8_t overdrive_mask;            /* bit i set: wheel i+1 over-driven */
} agv_wheel_torques_t;

/* Body wrench in the world frame: Fx, Fy [N], Ftheta [N m]. */
typedef struct {
    float fx_n;
    float fy_n;
    float mz_nm;
} agv_body_force_t;

/* Returns 0 or -EINVAL. Requires positive finite masses, g and r,
 * rolling_mu in [0, 2], traction_mu in (0, 2]; for the physical variant
 * also Kt > 0, b >= 0 and w_s > 0 (all finite). */
int agv_estimator_config_check(const agv_estimator_config_t *c);

/* Per-wheel normal load N = (m_b + 4 m_w) g / 4 [N] (centred load). */
float agv_estimator_wheel_normal_load_n(const agv_estimator_config_t *c);

/*
 * Per-wheel torques for a checked config. current_a is not used by the
 * paper variant (may be NULL). A wheel whose speed (or, physical variant,
 * current) is not finite, or all wheels when the physical variant gets
 * current_a == NULL, is reported as tau_c = tau_f = tau_d = 0, margin 1 and
 * not over-driven, so that no NaN reaches the body wrench; detecting the
 * sensor fault is the caller's job. In the paper variant the margin uses
 * Eq 5's tau_c, which is not a torque, so it is only indicative.
 */
void agv_estimate_torques(const agv_estimator_config_t *c,
                          const float wheel_rad_s[AGV_WHEEL_COUNT],
                          const float current_a[AGV_WHEEL_COUNT],
                          agv_wheel_torques_t *out);

/* F = (1/r) J(theta)^T tau, J = A R(theta): world-frame wrench whose power
 * F . q equals sum(tau_i W_i). Non-finite inputs propagate. */
agv_body_force_t agv_body_force(const agv_kinematics_t *kin, float theta_rad,
                                const float tau_nm[AGV_WHEEL_COUNT]);

#endif /* AGV_ESTIMATOR_H */
