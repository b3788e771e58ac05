/*
 * Mecanum-base kinematics (paper Eq 1-3, corrected as in docs/architecture.md).
 *
 * Frames: world X forward, Y left, theta counter-clockwise. The body twist
 * nu = [vx, vy, wz] is expressed in the body frame; a world-frame velocity
 * q = [Xdot, Ydot, thetadot] maps to it by nu = R(theta) q (Eq 3).
 *
 * Inverse kinematics: W = (1/r) A nu, W in rad/s at the wheel, where row i of
 * A is spin_i * [1, h_i, h_i x_i - y_i] for wheel i at body position
 * (x_i, y_i) with roller handedness h_i (+1 or -1) and spin sign spin_i
 * (+1 when a positive W_i rolls the wheel forward). With the paper's spin
 * convention (positive clockwise looking outward from the base), left wheels
 * have spin +1 and right wheels -1, and A equals the paper's Eq 1 with the
 * rotation coefficient c = -(a + b).
 *
 * Pure functions: no globals, no HAL, no allocation.
 */
#ifndef AGV_KINEMATICS_H
#define AGV_KINEMATICS_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/wheels.h"

/* Body twist: vx, vy [m/s], wz [rad/s]. */
typedef struct {
    float vx_m_s;
    float vy_m_s;
    float wz_rad_s;
} agv_twist_t;

/* Planar pose in the world frame: x, y [m], theta [rad] in (-pi, pi]. */
typedef struct {
    float x_m;
    float y_m;
    float theta_rad;
} agv_pose_t;

/* One wheel of a rectangular mecanum base. */
typedef struct {
    int8_t x_sign;      /* +1 front axle (x = +a), -1 rear axle (x = -a) */
    int8_t y_sign;      /* +1 left side (y = +b), -1 right side (y = -b) */
    int8_t roller_sign; /* h_i: +1 if pure +vy drives the wheel forward */
    int8_t spin_sign;   /* +1 if positive W_i rolls the wheel forward */
} agv_wheel_geometry_t;

/* Geometry as configured by the integrator. */
typedef struct {
    float wheel_radius_m;   /* r */
    float half_wheelbase_m; /* a: centre to axle line */
    float half_track_m;     /* b: centre to wheel contact line */
    agv_wheel_geometry_t wheel[AGV_WHEEL_COUNT];
} agv_kin_geometry_t;

/*
 * Derived, validated kinematics, computed once at configuration time by
 * agv_kin_init(). Everything on the control path uses only this.
 */
typedef struct {
    float wheel_radius_m;
    float a_rows[AGV_WHEEL_COUNT][3];   /* A, paper order */
    float fk_rows[3][AGV_WHEEL_COUNT];  /* r * A^+ (pseudoinverse) */
    float slip_dir[AGV_WHEEL_COUNT];    /* null vector of A^T, max |n_i| = 1, n_1 > 0 */
    float slip_norm;                    /* 1 / (n . n) */
    float rotation_coeff_m;             /* c of the paper's A (column 3, wheel 1) */
} agv_kinematics_t;

/* Paper geometry (Eq 1 numbering): W1 rear-left, W2 front-left,
 * W3 front-right, W4 rear-right, spin positive clockwise looking outward. */
void agv_kin_geometry_paper(agv_kin_geometry_t *geometry, float wheel_radius_m,
                            float half_wheelbase_m, float half_track_m);

/* Validates the geometry (positive finite lengths, signs +-1, each corner
 * used once, A of full rank: every lever |h_i x_i - y_i| at least 1e-3 (a + b),
 * which rejects a square O-configuration; A^T A diagonal) and fills kin.
 * Returns 0 or -EINVAL (kin untouched). */
int agv_kin_init(agv_kinematics_t *kin, const agv_kin_geometry_t *geometry);

/* nu = R(theta) q: world-frame velocity to body twist. */
agv_twist_t agv_twist_world_to_body(agv_twist_t world, float theta_rad);
/* q = R(theta)^T nu. */
agv_twist_t agv_twist_body_to_world(agv_twist_t body, float theta_rad);

/* W = (1/r) A nu. */
void agv_kin_inverse(const agv_kinematics_t *kin, agv_twist_t body,
                     float wheel_rad_s[AGV_WHEEL_COUNT]);

/* Forward kinematics by the precomputed pseudoinverse: nu = r A^+ W. */
agv_twist_t agv_kin_forward(const agv_kinematics_t *kin,
                            const float wheel_rad_s[AGV_WHEEL_COUNT]);

/* Least-squares residual of FK along the null vector of A^T, in rad/s:
 * s = (n . W) / (n . n); for the paper's layout s = (W1 - W2 + W3 - W4)/4.
 * Zero for every rigid (non-slipping) set of wheel speeds. */
float agv_kin_slip_residual(const agv_kinematics_t *kin,
                            const float wheel_rad_s[AGV_WHEEL_COUNT]);

/*
 * Kinematics-aware saturation: if any |W_i| of IK(body) exceeds
 * wheel_limit_rad_s, scales the whole twist by the largest factor in (0, 1]
 * that brings every wheel within the limit, so the direction of motion is
 * kept. Returns the applied factor (1 when not limited); *limited tells
 * whether it was < 1. wheel_rad_s receives the wheel speeds of the result.
 * Fail safe: a non-finite twist (or one whose wheel speeds overflow), or a
 * limit that is not finite and positive, gives the zero twist, factor 0 and
 * *limited = true. wheel_rad_s and limited may be NULL.
 */
float agv_kin_saturate(const agv_kinematics_t *kin, agv_twist_t *body,
                       float wheel_limit_rad_s, float wheel_rad_s[AGV_WHEEL_COUNT],
                       bool *limited);

/* Body acceleration limits [m/s^2, m/s^2, rad/s^2] for the twist ramp. */
typedef struct {
    float ax_m_s2;
    float ay_m_s2;
    float alpha_rad_s2;
} agv_accel_limits_t;

/*
 * Moves *current towards target in one step of dt_s. The change is scaled
 * as a whole vector so that no axis exceeds its limit: the direction of the
 * change is kept (a diagonal command ramps along the diagonal). Returns
 * true while limiting is active. Non-positive limits mean "no limit".
 * A remaining change that exceeds the allowed step only by float rounding
 * noise (1e-4 of the step or 64 ulp of the speed) is completed in that step,
 * so a whole number of steps is not followed by an ulp-sized extra one.
 * A non-finite target or dt_s <= 0 leaves *current unchanged.
 */
bool agv_twist_ramp(agv_twist_t *current, agv_twist_t target,
                    const agv_accel_limits_t *limits, float dt_s);

/* Wraps any finite angle to (-pi, pi] in bounded time (pi as a float).
 * A NaN or infinite input returns NaN. */
float agv_wrap_angle(float angle_rad);

#endif /* AGV_KINEMATICS_H */
