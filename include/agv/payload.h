/*
 * Online payload estimation (docs/estimator.md, "Payload"): the moving mass
 * M, the yaw inertia I_z and the two friction levels the traction estimate
 * depends on, from the motor torques and the measured motion, recursively.
 *
 * The momentum balance of the rigid base, taken between the mean
 * velocities of two consecutive windows of n ticks (world frame X, Y, and
 * yaw):
 *
 *   R(theta)^T (1/r) A^T sum_k w_k (u_k - f_k - ...) dt - J DWbar-terms = M Dvbar
 *
 * with u = Kt i the motor torques, f the friction (rolling force rho shared
 * by the four wheels, r/4 rho shape(W) each, and viscous b W), J DWbar the
 * wheels' own spin momentum, and w_k the triangular weight that turns a
 * difference of window means into a sum of forces. Window means come from
 * the encoders' angles, so they are exact (up to one count) and have none
 * of the speed observer's lag. Written as a linear regression in
 * theta = [M, rho, b, I_z]:
 *
 *   y_X = M Dv_X + rho phi_rho,X + b phi_b,X
 *   y_Y = M Dv_Y + rho phi_rho,Y + b phi_b,Y
 *   y_w = I_z Dw + rho phi_rho,w + b phi_b,w
 *
 * a Kalman filter on theta (scaled to the prior) takes the three rows once
 * per window. A parameter is only updated when its regressor is excited:
 * M when |Dv| >= the excitation threshold, I_z when |Dw| >= its threshold;
 * otherwise it is a "consider" parameter (its gain is zero, its covariance
 * still correct; Schmidt-Kalman update), so at constant velocity M and I_z
 * do not move at all. A window with every wheel at rest adds process noise
 * to M (and, coupled, to rho = mu g M) and I_z: a load can only change at
 * standstill, and the next acceleration finds it.
 *
 * Wheels at rest are held by static friction, which is not a function of
 * theta: such a wheel enters y with u - f (its excess over the break-away
 * level) and the regressors with zero.
 *
 * Pure and allocation-free; float only.
 */
#ifndef AGV_PAYLOAD_H
#define AGV_PAYLOAD_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/kinematics.h"

#define AGV_PAYLOAD_NP 4 /* M, rho, b, I_z */

/* The parameters' places in the state vector. */
#define AGV_PL_MASS 0
#define AGV_PL_ROLL 1
#define AGV_PL_VISC 2
#define AGV_PL_YAW 3

/* Flags of agv_payload_estimate_t. */
#define AGV_PAYLOAD_MASS_EXCITED 0x01u /* the last window updated M */
#define AGV_PAYLOAD_YAW_EXCITED  0x02u /* the last window updated I_z */
#define AGV_PAYLOAD_STANDSTILL   0x04u /* the last window had every wheel at rest */
#define AGV_PAYLOAD_ADAPTING     0x08u /* estimation on (else the prior is held) */

typedef struct {
    float prior[AGV_PAYLOAD_NP];     /* M [kg], rho [N], b [N m s/rad], I_z [kg m^2] */
    float prior_sigma[AGV_PAYLOAD_NP];
    float prior_mass_roll_corr;      /* correlation of the prior M and rho (rho = mu g M) */
    float wheel_inertia_kg_m2;       /* J of one wheel (rotor + wheel) */
    float wheel_radius_m;
    bool adapt;                      /* false: hold the prior */
    /* derived by agv_payload_config_init() (independent of the tick) */
    float window_s;                  /* window length [s]: ticks until it is reached */
    float accel_min_m_s2;            /* excitation of M: |Dv| >= this x window */
    float alpha_min_rad_s2;          /* excitation of I_z: |Dw| >= this x window */
    float force_var_xy;              /* noise of one tick's (1/r) A^T u, X and Y [N^2] */
    float force_var_yaw;             /* the same for the yaw moment [(N m)^2] */
    float model_rel;                 /* relative model error added to each row's noise */
    float vel_sigma_m_s;             /* noise of a window's mean velocity */
    float yaw_rate_sigma_rad_s;      /* noise of a window's mean yaw rate */
    float q_stand[AGV_PAYLOAD_NP];   /* scaled variance added per second of standstill */
    float q_move[AGV_PAYLOAD_NP];    /* scaled variance added per second of motion */
} agv_payload_config_t;

typedef struct {
    float x[AGV_PAYLOAD_NP];          /* theta / prior (scaled estimate) */
    float p[AGV_PAYLOAD_NP][AGV_PAYLOAD_NP]; /* its covariance */
    /* The open window's sums per wheel of the torques that are not
     * friction [N m], the Coulomb shape of moving wheels and W of moving
     * wheels [rad/s]: plain (s0) and of the running sums (s1), turned into
     * the weighted sums at the window's end; the previous window's
     * weighted sums (times dt). */
    float s0[3][AGV_WHEEL_COUNT];
    float s1[3][AGV_WHEEL_COUNT];
    float prev_s1[3][AGV_WHEEL_COUNT];
    float angle0[AGV_WHEEL_COUNT];    /* wheel angles at the window's start */
    float prev_wbar[AGV_WHEEL_COUNT]; /* previous window's mean wheel speeds */
    float prev_v[3];                  /* its mean velocity: world X, Y, yaw rate */
    float theta0;                     /* heading at the window's start */
    float cos_theta0;                 /* its cosine and sine (agv_payload_settle()) */
    float sin_theta0;
    /* Between agv_payload_prepare_close() and the close: the window's mean
     * velocity and its forces (y, rho and b parts, body frame); after the
     * close, for agv_payload_settle(): the last row's gains, P h and their
     * variance (the off-diagonal terms of its covariance update). */
    float work[12];
    uint16_t ticks;                   /* ticks in the window so far */
    float elapsed_s;                  /* their time */
    bool moving;                      /* a wheel moved in this window */
    bool prev_moving;
    bool window_open;
    bool have_prev;                   /* the previous window is usable */
    bool ready;                       /* initialised from the prior */
    uint8_t flags;                    /* AGV_PAYLOAD_* of the last update */
    uint8_t settle;                   /* agv_payload_settle()'s work to do (bits) */
    bool close_ready;                 /* agv_payload_prepare_close() has done its part */
} agv_payload_state_t;

/* What the estimate says. */
typedef struct {
    float mass_kg;             /* M: moving mass (body, payload, wheels) */
    float mass_sigma_kg;       /* 1-sigma of M */
    float yaw_inertia_kg_m2;   /* I_z about the centre */
    float yaw_sigma_kg_m2;
    float rolling_force_n;     /* rho: rolling resistance of the whole base */
    float viscous_nm_s_rad;    /* b of each wheel */
    uint8_t flags;             /* AGV_PAYLOAD_* */
} agv_payload_estimate_t;

/* Derives the thresholds and noises from the prior (set before):
 * accel_min_m_s2 (excitation), current_sigma_a and torque_const_nm_a (the
 * measurement noise), kin (the wheel lever arms), standstill_mass_rate_kg
 * (1-sigma a load may change by per second of standstill). Nothing depends
 * on the tick: the window counts time. Returns 0 or -EINVAL. */
int agv_payload_config_init(agv_payload_config_t *c, const agv_kinematics_t *kin,
                            float accel_min_m_s2, float current_sigma_a,
                            float torque_const_nm_a, float standstill_mass_rate_kg);

/* Back to the prior. */
void agv_payload_reset(agv_payload_state_t *s, const agv_payload_config_t *c);

/*
 * One tick: per wheel y (u, or u - f for a wheel at rest), the Coulomb
 * shape and W of the moving wheels (0 for resting ones), the wheel angles
 * (the encoders' exact angle, wrapped), the heading. Closes the window
 * every window_ticks and then updates. Returns true when the estimate
 * changed. A tick that is not `usable` (a faulted sensor: the torques need
 * not be finite then; a wheel where the friction model is least certain,
 * just above rest), or a non-finite angle or heading, discards the windows
 * so far.
 */
bool agv_payload_tick(agv_payload_state_t *s, const agv_payload_config_t *c,
                      const agv_kinematics_t *kin, float dt_s,
                      const float y_nm[AGV_WHEEL_COUNT], const float shape[AGV_WHEEL_COUNT],
                      const float w_moving[AGV_WHEEL_COUNT],
                      const float wheel_angle_rad[AGV_WHEEL_COUNT], float theta_rad,
                      bool any_moving, bool usable);

/* The rest of a tick whose plain sums agv_payload_add() (src/payload_inline.h)
 * has made: agv_payload_tick() is agv_payload_settle(), these sums and this.
 * A caller that spreads the work (the estimator: the sums on its observer
 * block's tick, this on the next tick) calls it before the next sums.
 * Returns true when the estimate changed. */
bool agv_payload_tick_added(agv_payload_state_t *s, const agv_payload_config_t *c,
                            const agv_kinematics_t *kin, float dt_s,
                            const float wheel_angle_rad[AGV_WHEEL_COUNT], float theta_rad,
                            bool any_moving, bool usable);

/* Before agv_payload_tick_added() of a tick whose plain sums are made: if
 * that call will close the window (the same checks), the first part of the
 * close now (the window's means and forces; the rest of the close then
 * uses them), so that a caller can spread the close over two ticks. The
 * same arithmetic as a close in one call. */
void agv_payload_prepare_close(agv_payload_state_t *s, const agv_payload_config_t *c,
                               const agv_kinematics_t *kin, float dt_s,
                               const float wheel_angle_rad[AGV_WHEEL_COUNT], float theta_rad,
                               bool usable);

/* The rest of the last window's close and the next one's preparation:
 * the last row's off-diagonal covariance terms and conditioning P's
 * off-diagonal terms (the estimate reads only x and the diagonal,
 * conditioned at the close), the cosine and sine of the new window's start
 * heading. agv_payload_tick() does it first thing, so calling this is
 * optional; a caller that ticks the filter less often than it runs (the
 * estimator: once per observer block) calls it on ticks in between, to
 * spread the work. Nothing to do: returns at once. */
void agv_payload_settle(agv_payload_state_t *s);

/* One piece of agv_payload_settle()'s work (the covariance terms, or the
 * cosine and sine); true when more is left. */
bool agv_payload_settle_step(agv_payload_state_t *s);

/* The estimate in SI units. */
agv_payload_estimate_t agv_payload_estimate(const agv_payload_state_t *s,
                                            const agv_payload_config_t *c);

#endif /* AGV_PAYLOAD_H */
