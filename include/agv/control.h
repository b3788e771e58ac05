/*
 * One control tick of the wheel controller, pure: command, encoder counts,
 * currents and supply in; four motor voltages (and PWM duty) plus every
 * telemetry value out. The application layer calls agv_control_step() once
 * per tick; the host tests call it directly with no HAL at all.
 *
 * Pipeline per tick:
 *   encoders -> wheel speeds W (observer)            [wheel_encoder]
 *   W -> measured twist (FK), slip residual, pose    [kinematics, odometry]
 *   command samples -> interpolation over the command period
 *          -> body twist (field-oriented if asked) -> saturation -> IK
 *          -> acceleration, deceleration and jerk limits -> wheel references
 *                                                    [reference, kinematics]
 *   references -> PID + feed-forward -> voltages     [speed_pid, motor_model]
 *   W, currents -> traction torques (observer), body forces, margins,
 *          payload                                   [estimator, friction, payload]
 */
#ifndef AGV_CONTROL_H
#define AGV_CONTROL_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/estimator.h"
#include "agv/kinematics.h"
#include "agv/motor_model.h"
#include "agv/odometry.h"
#include "agv/params.h"
#include "agv/reference.h"
#include "agv/speed_ff.h"
#include "agv/speed_pid.h"
#include "agv/status_bits.h"
#include "agv/wheel_encoder.h"

/* What the command asks for. */
typedef enum {
    AGV_CMD_STOP = 0,        /* zero twist, at the normal ramp */
    AGV_CMD_TWIST_BODY = 1,  /* twist in the body frame */
    AGV_CMD_TWIST_WORLD = 2, /* twist in the world frame (field-oriented) */
    AGV_CMD_WHEELS = 3       /* direct per-wheel speeds */
} agv_cmd_kind_t;

/* The limiter's coordinates: four wheel speeds (a wheel command), or the
 * twist path's (vx, vy, wz, slip), W = (1/r) A nu + n slip (every other
 * kind, the stop included). */
typedef enum {
    AGV_REF_SPACE_WHEELS = 0,
    AGV_REF_SPACE_TWIST = 1
} agv_ref_space_t;

/* limited_by bits (AGV_LIMIT_*, cf. moteus): agv/status_bits.h. */

/* Per-wheel profile limits a command may carry [rad/s^2] (CANopen drives:
 * 0x6083 profile acceleration, 0x6084 profile deceleration, 0x6085 quick
 * stop deceleration); 0 = not set: the parameter table's ramp applies.
 * accel applies while |W_ref| grows, decel while it falls (the part of a
 * reversal before zero included), stop_decel while `stopping`: a wheel
 * command's per-wheel limits (and the stop's in the twist path's slip
 * coordinate, see control.c) take them where they are set. */
typedef struct {
    float accel_rad_s2[AGV_WHEEL_COUNT];
    float decel_rad_s2[AGV_WHEEL_COUNT];
    float stop_decel_rad_s2[AGV_WHEEL_COUNT];
} agv_wheel_limits_t;

typedef struct {
    /* The tick's per-wheel data first: every field the four wheels read is
     * within the first 1 KiB (one load each on the Cortex-M4: a VLDR
     * offset reaches 1020 bytes). */
    float dt_s;
    float current_limit_a;            /* 0: off */
    float max_duty;
    float wheel_limit_rad_s;
    agv_feedforward_t feedforward;
    /* Per wheel (the table's per-wheel rows, else its common rows): the
     * controller's motor model, the PI(D), the encoder and the reference
     * model. */
    agv_motor_params_t wheel_motor[AGV_WHEEL_COUNT];
    agv_pid_config_t pid[AGV_WHEEL_COUNT];
    agv_encoder_config_t encoder[AGV_WHEEL_COUNT];
    float motor_polarity[AGV_WHEEL_COUNT]; /* +1 or -1 (wiring) */
    agv_speed_ff_config_t speed_ff[AGV_WHEEL_COUNT]; /* for AGV_FF_MODEL_DYNAMIC */
    agv_kinematics_t kin;
    agv_estimator_config_t estimator;
    /* Reference generator limits (agv/reference.h): twists in the
     * coordinates (vx, vy, wz, slip), wheel commands per wheel; the stop on
     * a command timeout in the twist coordinates; prepared for the four
     * coordinates (agv_ref_limits_prepare). */
    agv_ref_limits_prep_t twist_limits;
    agv_ref_limits_prep_t wheel_limits;
    agv_ref_limits_prep_t stop_limits;
    bool cmd_smoothing;               /* interpolate samples (else take them at once) */
} agv_control_config_t;

typedef struct {
    agv_encoder_state_t encoder[AGV_WHEEL_COUNT];
    agv_pid_state_t pid[AGV_WHEEL_COUNT];
    agv_speed_ff_state_t speed_ff[AGV_WHEEL_COUNT]; /* reference models */
    /* Reference generator: the interpolator in the command's space, and
     * the limiter's state in its coordinates (ref_space): converted, never
     * restarted, when the command kind changes. */
    agv_cmd_interp_t interp;
    agv_cmd_kind_t interp_kind;            /* the space interp works in */
    bool interp_valid;                     /* false: restart it from ref_w */
    agv_ref_space_t ref_space;
    float ref_y[AGV_REF_DIM];              /* limited reference [rad/s | m/s, rad/s] */
    float ref_rate_y[AGV_REF_DIM];         /* its rate [per s] */
    float target_y[AGV_REF_DIM];           /* last tick's target */
    bool target_valid;
    float ref_w[AGV_WHEEL_COUNT];          /* wheel reference of ref_y [rad/s] */
    agv_odometry_t odom;
    agv_estimator_state_t est;             /* traction observer, payload estimate */
    bool enabled;                          /* outputs were enabled last tick */
} agv_control_state_t;

typedef struct {
    agv_cmd_kind_t kind;
    agv_twist_t twist;                     /* for TWIST_BODY / TWIST_WORLD */
    float wheel_rad_s[AGV_WHEEL_COUNT];    /* for WHEELS */
    bool cmd_new;                          /* a command sample arrived this tick */
    agv_wheel_limits_t wheel_limits;       /* per-wheel profile limits (0 = table's) */
    bool outputs_enabled;                  /* false: voltages 0, PIDs track */
    bool stopping;                         /* ramp to zero at the stop limits */
    uint32_t encoder_counts[AGV_WHEEL_COUNT];
    float current_a[AGV_WHEEL_COUNT];
    float supply_v;
} agv_control_input_t;

typedef struct {
    float voltage_v[AGV_WHEEL_COUNT];      /* demanded motor voltage */
    float duty[AGV_WHEEL_COUNT];           /* voltage / supply, in [-max_duty, max_duty] */
    float wheel_ref_rad_s[AGV_WHEEL_COUNT];
    float wheel_rad_s[AGV_WHEEL_COUNT];    /* measured */
    agv_twist_t twist_ref;                 /* body frame: FK of the wheel reference */
    agv_twist_t twist_meas;                /* body frame, FK of measured wheels */
    agv_pose_t pose;
    agv_wheel_torques_t torques;
    agv_body_force_t force;                /* world frame */
    agv_payload_estimate_t payload;        /* moving mass, yaw inertia, friction levels */
    float slip_residual_rad_s;
    uint8_t limited_by;                    /* AGV_LIMIT_* */
} agv_control_output_t;

/* Builds the runtime configuration from the parameter table (config time:
 * kinematics, ZOH, observers). Returns 0 or -EINVAL (cfg untouched). */
int agv_control_config_from_params(agv_control_config_t *cfg, const agv_params_t *p);

/* Sets the tick of a built configuration and re-derives what depends on it
 * (observer and derivative-filter gains). A cfg->dt_s changed by hand
 * still works: the tick then computes those gains itself (slower). */
void agv_control_config_set_dt(agv_control_config_t *cfg, float dt_s);

/* Resets every state; the pose becomes the origin. */
void agv_control_reset(agv_control_state_t *s);

void agv_control_step(agv_control_state_t *s, const agv_control_config_t *cfg,
                      const agv_control_input_t *in, agv_control_output_t *out);

#endif /* AGV_CONTROL_H */
