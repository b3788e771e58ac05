/*
 * Torque / friction estimator (paper Eq 4-8) and body forces (Eq 13-14).
 *
 * tau_d = tau_c - tau_f            (Eq 4)  developed torque per wheel [N m]
 * tau_f = f r,  f = f_s sgn(W)     (Eq 6, 8)
 * F = (1/r) J(theta)^T tau_d       (Eq 13-14 read as the Jacobian transpose)
 *
 * Two variants:
 *  - AGV_EST_PAPER: exactly as printed, stateless: tau_c = m_w W r (Eq 5,
 *    a momentum-like quantity in kg m/s, not a torque), f_s = mu (m_b +
 *    4 m_w) g (Eq 7, the whole weight on every wheel), hard sgn().
 *  - AGV_EST_PHYSICAL: the traction torque each wheel passes to the floor
 *    (docs/estimator.md): tau_c = Kt i from the measured current, tau_f the
 *    friction with stiction (agv/friction.h), and tau_d = tau_c - tau_f -
 *    J dW/dt, the wheel and rotor inertia taken out, through a designed
 *    observer (a disturbance observer per mode of the base, bandwidth a
 *    parameter). The friction levels and the normal load come from the
 *    online payload estimate (agv/payload.h).
 */
#ifndef AGV_ESTIMATOR_H
#define AGV_ESTIMATOR_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/friction.h"
#include "agv/kinematics.h"
#include "agv/payload.h"

typedef enum {
    AGV_EST_PAPER = 0,
    AGV_EST_PHYSICAL = 1
} agv_estimator_variant_t;

/* Modes of the base: body x, body y, yaw, and the internal (null) mode. */
#define AGV_EST_MODES 4

/* The current filter's constants for one tick (agv_estimator_config_prepare). */
typedef struct {
    float decay;       /* a = e^{-R dt / L} */
    float mean;        /* (1 - a) L / (R dt): the transient's mean over a tick */
    float gain;        /* on the voltage error [V/A]; 0: filter off */
    float conductance; /* 1 / R */
} agv_current_filter_t;

typedef struct {
    agv_estimator_variant_t variant;
    float body_mass_kg;          /* m_b */
    float wheel_mass_kg;         /* m_w */
    float rolling_mu;            /* mu of Eq 7 (rolling resistance) */
    float traction_mu;           /* grip coefficient for the traction margin */
    float gravity_m_s2;          /* g */
    float wheel_radius_m;        /* r */
    /* physical variant */
    float torque_const_nm_a;     /* Kt at the wheel shaft */
    float viscous_nm_s_rad;      /* b (prior of the payload estimate) */
    float sign_speed_rad_s;      /* w_rest: a wheel slower than this is at rest */
    float static_ratio;          /* break-away / Coulomb level of the rolling friction */
    float stribeck_speed_rad_s;  /* W_s of the Stribeck drop */
    float wheel_inertia_kg_m2;   /* J = J_m + I_w */
    float observer_bw_rad_s;     /* bandwidth of the x, y and internal modes */
    float observer_bw_yaw_rad_s; /* bandwidth of the yaw mode */
    float resistance_ohm;        /* R, L, Ke of the motor model: the current filter */
    float inductance_h;
    float back_emf_v_s_rad;
    float current_bw_rad_s;      /* current filter bandwidth; 0 = the measured current */
    /* Per wheel, 0 = the scalar above applies: Kt (the motor torque), and
     * R, L, Ke of the wheel's current filter. J and b stay one value (the
     * modal observer and the payload's viscous level assume equal wheels:
     * the control configuration gives them the wheels' mean). */
    float wheel_kt_nm_a[AGV_WHEEL_COUNT];
    float wheel_r_ohm[AGV_WHEEL_COUNT];
    float wheel_l_h[AGV_WHEEL_COUNT];
    float wheel_ke_v_s_rad[AGV_WHEEL_COUNT];
    bool rigid_base;             /* the body modes' observers model the base's inertia */
    bool adapt;                  /* estimate the payload and friction online */
    bool cur_any;                /* derived: some wheel's cur[] filters (gain > 0) */
    float yaw_inertia_kg_m2;     /* prior I_z of the base (0: from the mass and lever) */
    float accel_min_m_s2;        /* payload: excitation threshold */
    float current_sigma_a;       /* payload: current noise the rows assume */
    float standstill_mass_rate_kg; /* payload: 1-sigma load change per s of standstill */
    /* derived by agv_estimator_config_prepare() */
    agv_payload_config_t payload;
    float modal[AGV_EST_MODES][AGV_WHEEL_COUNT]; /* orthonormal rows: d_m = modal d */
    float grip_per_n[AGV_WHEEL_COUNT]; /* r / |(1, h_i)|: grip torque per N of load and mu */
    float inv_col2[3];           /* 1 / |a_m|^2 of A's columns */
    float prepared_dt_s;         /* tick the constants are for; 0 = none */
    uint16_t block_ticks;        /* ticks per observer block for prepared_dt_s */
    float prepared_block_s;      /* that block's length */
    float gain[AGV_EST_MODES][3];/* observer gains l1, l2/J_m, l3/J_m of each mode, per block */
    agv_current_filter_t cur[AGV_WHEEL_COUNT]; /* the current filters for prepared_dt_s */
    float inv_radius_m;          /* 1 / r */
    float kt_nm_a[AGV_WHEEL_COUNT]; /* each wheel's Kt (wheel_kt_nm_a, or the scalar), for
                                     * the block's torque sums: prepared like the fields
                                     * above, so a Kt changed by hand needs set_dt again */
} agv_estimator_config_t;

typedef struct {
    float tau_c_nm[AGV_WHEEL_COUNT];   /* "current" torque (Eq 5 or Kt i) */
    float tau_f_nm[AGV_WHEEL_COUNT];   /* friction torque (Eq 6 or the model with stiction) */
    float tau_d_nm[AGV_WHEEL_COUNT];   /* developed (Eq 4) or traction torque */
    float traction_n[AGV_WHEEL_COUNT]; /* tau_d / r: force at the contact, W sign [N] */
    float traction_margin[AGV_WHEEL_COUNT]; /* 1 - |tau| / grip; < 0 over-driven */
    uint8_t overdrive_mask;            /* bit i set: wheel i+1 over-driven */
} agv_wheel_torques_t;

/* The physical variant's state. All zero is a valid start (agv_control_reset). */
typedef struct {
    float w_hat[AGV_EST_MODES];  /* modal wheel speed [rad/s] */
    float d_hat[AGV_EST_MODES];  /* modal traction torque [N m] */
    float r_hat[AGV_EST_MODES];  /* its rate [N m/s] */
    agv_friction_t friction;     /* the levels of the payload estimate */
    float inv_grip_nm[AGV_WHEEL_COUNT]; /* 1 / grip torque of the estimated load */
    float mode_inertia[AGV_EST_MODES];  /* J_m of each mode's model */
    float mode_inv_inertia[AGV_EST_MODES];
    float mode_share[AGV_EST_MODES];    /* kappa = mu / J_m: the base's share (0: wheel alone) */
    agv_payload_state_t payload;
    agv_payload_estimate_t estimate; /* the payload estimate's last value */
    agv_wheel_torques_t held;        /* the last block's result, reported every tick */
    float acc_u[AGV_WHEEL_COUNT];    /* the block's sum of motor torque [N m] */
    float w_first[AGV_WHEEL_COUNT];  /* wheel speeds at the block's first tick */
    float angle_hist[5][AGV_WHEEL_COUNT]; /* wheel angles at the last blocks' ends */
    float inv_hist_s;                /* 1 / (history length) of the last block */
    float pl_theta_rad;              /* the last block's heading and length, for */
    float pl_dt_s;                   /* the rest of its payload tick (pl_due) */
    float i_hat[AGV_WHEEL_COUNT];    /* filtered current [A] */
    float v_err[AGV_WHEEL_COUNT];    /* the voltage the model misses [V] */
    float v_prev[AGV_WHEEL_COUNT];   /* voltage applied over the last tick */
    uint16_t block_ticks;            /* ticks of the open block (0: none open) */
    uint16_t block_count;            /* ticks in it so far */
    uint8_t hist_pos;                /* the oldest entry of angle_hist */
    bool hist_full;
    uint8_t faulted;                 /* wheels with a non-finite input in the block */
    bool driving_prev;               /* the bridges drove over the last tick */
    bool ready;                  /* friction and grip set from the payload estimate */
    bool pl_due;                 /* the last block's payload tick is to be finished */
    bool pl_moving;              /* its any_moving and usable */
    bool pl_usable;
} agv_estimator_state_t;


/* Body wrench in the world frame: Fx, Fy [N], Ftheta [N m]. */
typedef struct {
    float fx_n;
    float fy_n;
    float mz_nm;
} agv_body_force_t;

/* Returns 0 or -EINVAL. Requires positive finite masses, g and r,
 * rolling_mu in [0, 2], traction_mu in (0, 2]; for the physical variant
 * also Kt > 0, b >= 0, w_s > 0, static ratio >= 1, W_s > 0, J > 0,
 * bandwidths > 0, I_z >= 0, accel_min > 0, current sigma and standstill
 * rate >= 0 (all finite). */
int agv_estimator_config_check(const agv_estimator_config_t *c);

/* Checks, then derives the modal basis from kin, the observer gains for
 * dt_s and the payload prior and noises (agv_payload_config_init()).
 * Returns 0 or -EINVAL. */
int agv_estimator_config_prepare(agv_estimator_config_t *c, const agv_kinematics_t *kin,
                                 float dt_s);

/* Moves the observer gains to a prepared config's new tick (the payload
 * filter counts time and needs nothing). 0 or -EINVAL. */
int agv_estimator_config_set_dt(agv_estimator_config_t *c, float dt_s);

/* Per-wheel normal load N = (m_b + 4 m_w) g / 4 [N] (centred load, the
 * configured masses). */
float agv_estimator_wheel_normal_load_n(const agv_estimator_config_t *c);

/*
 * The stateless per-wheel evaluation. Paper variant: Eq 4-8 as printed
 * (current_a unused, may be NULL). Physical variant: tau_c = Kt i, tau_f
 * the friction at the configured levels, tau_d = tau_c - tau_f (no
 * inertia, no observer: agv_estimator_step() adds both). A wheel whose
 * speed (or, physical variant, current) is not finite, or all wheels when
 * the physical variant gets current_a == NULL, is reported as zero torques,
 * margin 1 and not over-driven, so that no NaN reaches the body wrench;
 * detecting the sensor fault is the caller's job. In the paper variant the
 * margin uses Eq 5's tau_c, which is not a torque, so it is only indicative.
 */
void agv_estimate_torques(const agv_estimator_config_t *c,
                          const float wheel_rad_s[AGV_WHEEL_COUNT],
                          const float current_a[AGV_WHEEL_COUNT],
                          agv_wheel_torques_t *out);

/*
 * One tick of the estimator. Paper variant: agv_estimate_torques(), and the
 * payload estimate is the configured prior. Physical variant: friction,
 * the modal disturbance observer, the traction force and its margin to the
 * grip of the estimated load, and the payload estimate (updated once per
 * window, on the tick after the window's last observer block: that block's
 * tick and the next share the close's work). voltage_v is the voltage this
 * tick has just set for the next one (driving: the bridges apply it),
 * wheel_angle_rad are the encoders' angles (agv_encoder_state_t), theta the
 * odometry heading. A non-finite speed or current of a wheel makes that
 * wheel report zero (as above) and leaves the observer's state finite.
 */
void agv_estimator_step(agv_estimator_state_t *s, const agv_estimator_config_t *c,
                        const agv_kinematics_t *kin, float dt_s,
                        const float wheel_rad_s[AGV_WHEEL_COUNT],
                        const float current_a[AGV_WHEEL_COUNT],
                        const float voltage_v[AGV_WHEEL_COUNT], bool driving,
                        const float wheel_angle_rad[AGV_WHEEL_COUNT], float theta_rad,
                        agv_wheel_torques_t *out, agv_payload_estimate_t *payload);

/* F = (1/r) J(theta)^T tau, J = A R(theta): world-frame wrench whose power
 * F . q equals sum(tau_i W_i). Non-finite inputs propagate. */
agv_body_force_t agv_body_force(const agv_kinematics_t *kin, float theta_rad,
                                const float tau_nm[AGV_WHEEL_COUNT]);

/* The same with cos(theta) and sin(theta) given (agv_body_force() is this
 * with cosf and sinf of its theta). */
agv_body_force_t agv_body_force_trig(const agv_kinematics_t *kin, float cos_theta,
                                     float sin_theta, const float tau_nm[AGV_WHEEL_COUNT]);

#endif /* AGV_ESTIMATOR_H */
