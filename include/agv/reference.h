/*
 * The reference generator: between the command intake and the speed loops,
 * it turns command samples that arrive at any rate (10-200 Hz, with jitter
 * and lost frames) into a reference at the control rate that is smooth and
 * respects acceleration, deceleration and jerk limits.
 *
 * Two stages, both pure:
 *
 *  1. The interpolator (agv_cmd_interp_*), in the command's own space (a
 *     body twist, a world twist or four wheel speeds): a first-order hold
 *     over the measured command period. Each sample starts a straight
 *     segment from the present value to the sample, ending one estimated
 *     period later, so the reference has no step at a command instant and
 *     lags the commands by one period less one tick. The period is a
 *     running mean of the arrival intervals (a gap of about n periods counts
 *     as n lost frames; four such gaps in a row are a slower sender, whose
 *     interval becomes the period). When a segment ends before the next
 *     sample (jitter, a lost frame), the samples' own trend, where the last
 *     two intervals agree on it (a ramp), is continued for at most two
 *     periods, never through zero, then held: a constant command and a step
 *     are held, never overshot.
 *
 *  2. The limiter (agv_ref_limit_step), on the reference and its rate in
 *     some linear coordinates with a limit per coordinate: the maximum
 *     acceleration while |v| grows, the maximum deceleration while |v|
 *     falls (also the part of a reversal before zero; the rule of
 *     ros2_controllers' speed limiter), and the maximum jerk, each 0 = off.
 *     The change is scaled as a whole vector, so the direction of motion is
 *     kept, and with a jerk limit the acceleration is brought back to the
 *     target's rate along the braking curve a = sqrt(2 J |e|), so that the
 *     reference meets a target without overshoot.
 *
 * The control step (agv/control.h) runs the limiter on one state in wheel
 * space for every kind of command: body and world twists are limited in the
 * coordinates (vx, vy, wz, slip), wheel commands per wheel. A change of
 * command kind therefore never makes the reference jump.
 */
#ifndef AGV_REFERENCE_H
#define AGV_REFERENCE_H

#include <stdbool.h>
#include <stdint.h>

#define AGV_REF_DIM 4 /* the largest command or coordinate vector */

/* ---- interpolator --------------------------------------------------------- */

typedef struct {
    float value[AGV_REF_DIM];  /* the interpolated command at this tick */
    float target[AGV_REF_DIM]; /* the latest sample */
    float slope[AGV_REF_DIM];  /* change per tick of the present segment */
    float trend[AGV_REF_DIM];  /* the samples' own change per tick over the last
                                  interval (0 for a constant command) */
    float trend_before[AGV_REF_DIM]; /* the same over the interval before: a late
                                  sample continues only a trend both agree on */
    float period_ticks;        /* estimated command period [ticks] */
    uint32_t since_sample;     /* ticks since the latest sample */
    uint16_t ticks_left;       /* of the present segment */
    uint16_t extra_left;       /* ticks the slope may still be continued */
    uint8_t dim;               /* coordinates in use */
    uint8_t lost_run;          /* intervals in a row taken for lost frames */
    bool has_sample;           /* at least one sample since the reset */
    bool period_known;         /* an interval was measured (else the hint) */
} agv_cmd_interp_t;

/* Starts the interpolator at `value` (the present reference in the new
 * command's space), at rest. period_hint_ticks is the period assumed until
 * two samples have arrived (>= 1). */
void agv_cmd_interp_reset(agv_cmd_interp_t *ip, const float *value, uint8_t dim,
                          float period_hint_ticks);

/* A new sample this tick (call before agv_cmd_interp_tick). */
void agv_cmd_interp_sample(agv_cmd_interp_t *ip, const float *sample);

/* Advances by one tick; the result is ip->value. */
void agv_cmd_interp_tick(agv_cmd_interp_t *ip);

/* With smoothing off: every sample is taken at once (the value jumps). */
void agv_cmd_interp_hold(agv_cmd_interp_t *ip, const float *sample);

/* ---- limiter --------------------------------------------------------------- */

typedef struct {
    float accel[AGV_REF_DIM]; /* max |rate| while |v| grows [unit/s^2]; <= 0: off */
    float decel[AGV_REF_DIM]; /* max |rate| while |v| falls [unit/s^2]; <= 0: off */
    float jerk[AGV_REF_DIM];  /* max |d rate/dt| [unit/s^3]; <= 0: off */
} agv_ref_limits_t;

/*
 * One tick of the limiter in dim (<= AGV_REF_DIM) coordinates: moves the
 * reference y (and its rate a, unit/s) towards the target r moving at rate
 * s, within the limits, by dt_s. With every limit off, y = r and a = s.
 * With only acceleration and deceleration limits, the change r - y is
 * scaled as a whole so that no coordinate exceeds its limit (for one
 * coordinate: ros2_controllers' rate limiter). With jerk limits, the rate
 * follows a jerk-limited approach to the target's rate. Returns true when a
 * limit shaped this step. Non-finite inputs leave y and a unchanged and
 * return true. y, a, r and s are four distinct arrays.
 */
bool agv_ref_limit_step(float *y, float *a, const float *r, const float *s, uint8_t dim,
                        const agv_ref_limits_t *lim, float dt_s);

/* A limit set prepared once (the control configuration) for the tick: the
 * "off" of each limit resolved, and which kinds of limits are on in the
 * first dim coordinates (the others: off). */
typedef struct {
    agv_ref_limits_t lim; /* accel, decel > 0 (FLT_MAX: off); jerk > 0 (NaN: off) */
    bool rate_on;         /* an acceleration or deceleration limit > 0 */
    bool jerk_on;         /* a jerk limit > 0 */
} agv_ref_limits_prep_t;

/* p from lim (p->lim may be lim itself) for the first dim coordinates. */
void agv_ref_limits_prepare(agv_ref_limits_prep_t *p, const agv_ref_limits_t *lim, uint8_t dim);

/*
 * agv_ref_limit_step on a prepared set, for dim 3 or 4 (any other dim is
 * run as 3). The step of agv_ref_limit_step with p prepared for dim; with
 * dim 3 it is also the step in four coordinates, with p prepared for 4,
 * whose fourth coordinate is +0 in y, a, r and s (it stays so).
 */
bool agv_ref_limit_step_prepared(float *y, float *a, const float *r, const float *s, uint8_t dim,
                                 const agv_ref_limits_prep_t *p, float dt_s);

#endif /* AGV_REFERENCE_H */
