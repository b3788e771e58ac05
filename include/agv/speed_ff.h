/*
 * Two-degree-of-freedom speed feed-forward (AGV_FF_MODEL_DYNAMIC): a
 * reference model of the wheel drive that turns any wheel-speed target
 * (a step included) into a trajectory the actuator can follow, its input
 * voltage as the feed-forward, and the reference the feedback compares
 * with the measured speed.
 *
 * Per wheel, per tick:
 *   1. The reference model is the controller's motor model (R, L, Kt, Ke,
 *      b, and J = motor + wheel inertia) discretised exactly (ZOH). Every
 *      model step T_m (= n control periods, n = round(horizon / (2 dt)),
 *      at least 1) its input V_m is the two-step deadbeat voltage that
 *      would bring the model to the equilibrium of the target,
 *      (w*, b w* / Kt), in two model steps, clamped to the fraction
 *      v_margin of the supply clamp (but at least the target's holding
 *      voltage, so any target the supply can hold is reached) and of the
 *      current-limit window |V - Ke W| <= R I_max when one is set, centred
 *      on the observer's view of the model speed (where the output clamp
 *      will see it). Clamped deadbeat on the
 *      exact model is the discrete counterpart of the time-optimal
 *      bang-bang transfer: full voltage, then the braking voltage, then the
 *      holding voltage. The model never leaves the actuator's limits, so the
 *      real drive can follow it: V_ff = V_m, held over the tick.
 *   2. The feedback reference is the model's speed passed through a copy of
 *      the encoder's speed observer (the same alpha-beta loop on the model's
 *      exact angle), so the PID compares like with like: the observer's lag
 *      during a fast transient appears in both and cancels, and only a real
 *      tracking error (load, model error) reaches the feedback.
 *
 *   3. Count matching (agv_speed_ff_measure): the feedback sees only the
 *      tracking error the encoder counts prove. A count says no more than
 *      that the wheel is somewhere within one count. Suppose the wheel had
 *      moved exactly as the model since the counts last showed otherwise:
 *      the positions within the current count at which it could then be
 *      form an interval, which moves with the model's motion less the
 *      counted motion and is cut down to the count read each tick. While
 *      that interval is not empty, every count read is one a wheel on the
 *      model would show, so there is no evidence of an error, and the
 *      feedback's measured speed is the model's own (through the observer
 *      copy). When it empties, the wheel is off the model by at least the
 *      gap: that smallest deviation the counts allow is what the feedback
 *      measures, and the interval moves by it. The counts of a wheel that
 *      follows the model, however coarse, thus never reach the voltage
 *      (docs/speed-loop.md, "The design", item 4), while a load, a model error
 *      or a slip does, within one count.
 *
 * Timing: at t_k the returned reference is the filtered model speed at
 * t_k (to compare with the observer's estimate at t_k), and ff_v is the
 * model's input over [t_k, t_k + dt); the model then advances to t_k+1.
 */
#ifndef AGV_SPEED_FF_H
#define AGV_SPEED_FF_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/motor_model.h"

typedef struct {
    /* Model over one control period: x = [w, i], x+ = ad x + bd V; the
     * wheel angle advances by th_w w + th_i i + th_v V (exact integral). */
    float ad[2][2];
    float bd[2];
    float th_w_s;
    float th_i_s;
    float th_v_s;
    /* The model current's mean over the period, im_w w + im_i i + im_v V
     * (exact): the board's ADC reports each current as the mean of its
     * samples over the last tick, so plant following compares like with
     * like. */
    float im_w;
    float im_i;
    float im_v;
    /* Two-step deadbeat over the model step: V_m = g_t w* - g_w w - g_i i. */
    float g_target;
    float g_w;
    float g_i;
    uint16_t model_ticks;      /* n: control periods per model step */
    uint8_t obs_plain;         /* observer copy: 1 = plain difference (bandwidth 0 or deadbeat) */
    float hold_i_per_w;        /* b / Kt: equilibrium current per rad/s */
    float hold_v_per_w;        /* Ke + R b / Kt: equilibrium voltage per rad/s */
    float back_emf_v_s_rad;    /* Ke */
    float resistance_ohm;      /* R */
    float v_margin;            /* fraction of the clamp the model may use */
    /* Copy of the encoder observer (see wheel_encoder.h). */
    float obs_alpha;
    float obs_beta_per_s;
    float obs_keep;            /* 1 - obs_alpha (the error's share kept per tick) */
    /* Plant following in large transients (agv_speed_ff_follow); 0: off. */
    float follow_w;            /* share of the speed difference taken per tick */
    float follow_i;            /* share of the current difference taken per tick */
    /* Count matching (agv_speed_ff_set_counts); 0: off. */
    float counts_per_rad;      /* encoder counts per wheel radian */
    float rad_per_count;
    float dt_s;
    /* Construction inputs, kept for agv_speed_ff_config_set_dt. */
    float extra_inertia_kg_m2;
    float observer_bw_rad_s;
    float horizon_s;
} agv_speed_ff_config_t;

typedef struct {
    float w_rad_s;             /* model speed at this tick */
    float i_a;                 /* model current at this tick */
    float v_m;                 /* model input, held over a model step */
    uint16_t tick;             /* control period within the model step */
    float obs_err_rad;         /* observer copy: model angle minus its estimate */
    float obs_speed_rad_s;     /* observer copy: filtered model speed */
    uint16_t follow_ticks;     /* following the plant for this many more ticks */
    float dtheta_rad;          /* model angle advanced over the last tick */
    float i_mean_a;            /* model current's mean over the last tick */
    /* Count matching: the positions within the count [counts, in
     * [-0.5, 0.5] about its centre] at which a wheel on the model could be,
     * the count they are for, and the observer copy on the proven
     * deviation (its angle minus its estimate, and its speed). */
    float match_lo_counts;
    float match_hi_counts;
    int32_t match_count;
    bool match_primed;         /* false: the next count starts the interval */
    float dev_err_rad;
    float dev_speed_rad_s;
} agv_speed_ff_state_t;

typedef struct {
    float ff_v;                /* feed-forward voltage over [t_k, t_k + dt) */
    float ref_rad_s;           /* feedback reference at t_k */
} agv_speed_ff_out_t;

/*
 * Config-time precomputation. motor: the controller's model (its inertia is
 * the motor's); extra_inertia_kg_m2 is added to it (the wheel). observer_bw:
 * the encoder observer's bandwidth (0 = plain difference). v_margin in
 * (0, 1]; horizon_s > 0 (two model steps); dt_s > 0. Returns 0, or -EINVAL
 * (c untouched) for invalid arguments or a singular or non-finite result.
 */
int agv_speed_ff_config_init(agv_speed_ff_config_t *c, const agv_motor_params_t *motor,
                             float extra_inertia_kg_m2, float observer_bw_rad_s,
                             float v_margin, float horizon_s, float dt_s);

/* Re-derives c for another control period with the same inputs (motor as
 * given to init). Returns 0 or -EINVAL (c untouched). */
int agv_speed_ff_config_set_dt(agv_speed_ff_config_t *c, const agv_motor_params_t *motor,
                               float dt_s);

/* Sets the plant-following gains (each in [0, 1]; 0 turns it off; init
 * leaves both 0). Returns 0 or -EINVAL (c untouched). */
int agv_speed_ff_set_follow(agv_speed_ff_config_t *c, float follow_w, float follow_i);

/* Turns count matching on for an encoder of counts_per_rad counts per
 * wheel radian (0: off; init leaves it off). Returns 0 or -EINVAL (c
 * untouched) for a negative or non-finite value. */
int agv_speed_ff_set_counts(agv_speed_ff_config_t *c, float counts_per_rad);

/*
 * Plant following, before agv_speed_ff_step: a model that is far from its
 * target (a step, not a ramp the model keeps up with) is pulled towards the
 * measured drive each tick, by follow_w of the speed difference (the
 * encoder observer's estimate against the model's observer copy: like for
 * like) and follow_i of the current difference (i_a is the measured mean
 * over the last tick, as the board's ADC reports it, against the model's
 * mean over the same tick: like for like too). The deadbeat then plans
 * from where the real wheel is, so a wrong inertia or resistance does not
 * leave it braking at the wrong time. It goes on until the wheel has stayed
 * near the model for a few ticks, and never acts while the model tracks
 * its target: a load step in steady state is the PI's (else the model
 * would follow the load and the loop give way), and the quantisation noise
 * of a wheel at constant or slowly changing speed never reaches the model.
 */
#define AGV_FF_FOLLOW_TRANSIENT_RAD_S 0.2f /* target this far from the model */
#define AGV_FF_FOLLOW_NEAR_RAD_S 0.1f      /* the wheel this near the model ... */
#define AGV_FF_FOLLOW_HOLD_TICKS 5u        /* ... for this many ticks: done */
void agv_speed_ff_follow(agv_speed_ff_state_t *s, const agv_speed_ff_config_t *c,
                         float target_rad_s, float w_observed_rad_s, float i_a);

/*
 * The feedback's measured speed at t_k, after agv_speed_ff_follow and
 * before agv_speed_ff_step: the model's speed through the observer copy
 * (the reference agv_speed_ff_step returns) plus the speed, through the
 * same observer, of the deviation the counts prove (see 3. above).
 * count: the encoder's accumulated count at t_k, in the wheel's direction
 * (it may wrap). With count matching off, w_encoder_rad_s (the encoder
 * observer's estimate) is returned unchanged. The first call after a reset
 * starts the interval at the whole count and measures no deviation.
 */
float agv_speed_ff_measure(agv_speed_ff_state_t *s, const agv_speed_ff_config_t *c,
                           int32_t count, float w_encoder_rad_s);

/* Puts the model at speed w and current i (bumpless start from the
 * measured state); non-finite values count as 0. */
void agv_speed_ff_reset(agv_speed_ff_state_t *s, float w_rad_s, float i_a);

/*
 * One tick towards target_rad_s. v_max_v: the supply clamp (max duty x
 * supply); i_limit_a: the current limit (0 = off). A non-finite target or
 * clamp gives {0, current model reference} and resets the model to rest.
 */
agv_speed_ff_out_t agv_speed_ff_step(agv_speed_ff_state_t *s, const agv_speed_ff_config_t *c,
                                     float target_rad_s, float v_max_v, float i_limit_a);

#endif /* AGV_SPEED_FF_H */
