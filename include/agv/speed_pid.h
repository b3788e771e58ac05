/*
 * Per-wheel discrete speed controller: PID with output clamp, anti-windup,
 * filtered derivative and feed-forward. Output is a motor voltage [V].
 *
 * u = ff + Kp e + I + D,  e = ref - meas
 * I[k] = I[k-1] + Ki e[k] dt       (backward Euler: this step's error counts
 *                                   in this step's output; anti-windup may
 *                                   hold or bleed it)
 * D    = -Kd d(meas)/dt filtered    (or Kd de/dt when derivative_on_error)
 * u_sat = clamp(u, out_min, out_max)
 *
 * Derivatives are backward differences over dt. The optional filter is the
 * first-order lag tau dD/dt + D = D_raw discretised exactly for D_raw held
 * over the step: D[k] = D[k-1] + alpha (D_raw[k] - D[k-1]),
 * alpha = 1 - exp(-dt / tau); tau <= 0 (or non-finite) means unfiltered.
 *
 * Sampling convention (under which the reference step responses checked in
 * tests/unit/test_speed_pid.c reproduce): at t_k measure, compute u[k], apply
 * u[k] over [t_k, t_k + dt) (zero-order hold); no extra delay.
 */
#ifndef AGV_SPEED_PID_H
#define AGV_SPEED_PID_H

#include <stdbool.h>

typedef enum {
    AGV_AW_NONE = 0,     /* plain integration: windup visible (for comparison) */
    /* Conditional integration: skip this step's Ki e dt when adding it
     * leaves the unclamped output beyond a limit and the increment points
     * further into that limit. */
    AGV_AW_CLAMP = 1,
    /* After the output is formed, I += (u_sat - u) * min(dt / Tt, 1);
     * Tt <= dt or non-finite uses 1 (full correction in one step). */
    AGV_AW_BACK_CALC = 2
} agv_antiwindup_t;

typedef enum {
    AGV_FF_NONE = 0,
    AGV_FF_EQ22 = 1,        /* D = W / Wmax * Vs (paper Eq 22) */
    AGV_FF_MODEL_STATIC = 2, /* motor model static inverse incl. viscous loss */
    AGV_FF_MODEL_DYNAMIC = 3 /* reference model + dynamic inverse (agv/speed_ff.h) */
} agv_feedforward_t;

typedef struct {
    float kp_v_s_rad;          /* V per rad/s */
    float ki_v_rad;            /* V per rad */
    float kd_v_s2_rad;         /* V per rad/s^2 */
    float derivative_tau_s;    /* first-order filter on D; 0 = unfiltered */
    bool derivative_on_error;  /* false: on measurement (no setpoint kick) */
    agv_antiwindup_t antiwindup;
    float backcalc_tt_s;       /* tracking time constant for AGV_AW_BACK_CALC */
    /* Derived by agv_pid_config_prepare() for the nominal tick (an expf
     * that is constant per configuration). A step with another dt or tau
     * (or a config filled by hand, where these are 0) computes the filter
     * coefficient itself, with the same result. */
    float prepared_dt_s;       /* tick d_alpha is for; 0 = none */
    float prepared_tau_s;      /* derivative_tau_s d_alpha is for */
    float d_alpha;             /* 1 - exp(-dt / tau); 1 when unfiltered */
} agv_pid_config_t;

typedef struct {
    float integral_v;
    float prev_meas_rad_s;
    float prev_error_rad_s;
    float derivative_v;
    float output_v;
    bool active;
} agv_pid_state_t;

typedef struct {
    float output_v;     /* clamped output */
    bool saturated;     /* the clamp was active this step */
} agv_pid_result_t;

/* Fills the derived fields of c for steps of nominal_dt_s (a dt that is not
 * finite and > 0 leaves them unset). Call it again after changing
 * derivative_tau_s or the tick. */
void agv_pid_config_prepare(agv_pid_config_t *c, float nominal_dt_s);

/* Clears all state; the controller becomes inactive. */
void agv_pid_reset(agv_pid_state_t *s);

/*
 * Bumpless start: makes the controller active so that its first output
 * continues from output_v at measurement meas: integral = output_v,
 * prev_meas = meas, prev_error = 0, filtered D = 0. With zero error and
 * ff_v = 0 the first output is exactly output_v (clamped); a caller that also
 * applies feed-forward should pass output_v - ff_v. With derivative_on_error
 * the first step sees e_prev = 0, so a non-zero error at activation gives the
 * textbook derivative kick Kd e / dt (this reproduces the reference
 * responses); use derivative on measurement for no kick.
 * Non-finite meas or output_v: the controller is left reset (inactive).
 */
void agv_pid_activate(agv_pid_state_t *s, float meas_rad_s, float output_v);

/*
 * One controller step. ff_v is the feed-forward voltage (0 if none);
 * out_min_v/out_max_v are the clamp (normally -Vs, +Vs, possibly narrowed
 * by a current limit). An inactive controller outputs 0 and keeps its
 * history following the measurement, so a later activate is bumpless.
 *
 * Faults: a non-finite ref, meas, ff, limit or dt, dt <= 0, out_min > out_max,
 * or a step whose output, integral or derivative would be non-finite (e.g.
 * NaN gains, overflow) returns {0 V, saturated = false} and resets the state
 * (inactive, as agv_pid_reset). The output is therefore always finite; the
 * caller sees the fault as s->active == false and must re-activate.
 * `saturated` is true when the unclamped output (after the anti-windup
 * decision) lay outside [out_min, out_max].
 */
agv_pid_result_t agv_pid_step(agv_pid_state_t *s, const agv_pid_config_t *c,
                              float ref_rad_s, float meas_rad_s, float ff_v,
                              float out_min_v, float out_max_v, float dt_s);

#endif /* AGV_SPEED_PID_H */
