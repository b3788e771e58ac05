/*
 * Motor identification on the jack stand: a state machine per control tick
 * that drives the four bridges with its own bounded test voltages, reads
 * the currents, encoder counts and supply, and fits the drive model
 *
 *     J w' = Kt i - b w - Tc sgn(w)         (mechanical, at the wheel shaft)
 *     L i' = V - R i - Ke w                 (electrical)
 *
 * per motor, with a quality figure per value, plus the wiring: a motor
 * whose leads are swapped against its encoder, a dead or disconnected
 * channel, an encoder scale that does not fit the motor. Pure: a function
 * of (state, config, input); the caller (the node) maps commands, e-stop,
 * faults and the watchdog to an abort request, and applies the duties.
 *
 * The test sequence (all selected motors at once; docs/identification.md
 * says what each step does to the motor and how long it takes):
 *   REST     wait until no wheel moves (else abort NOT_AT_REST)
 *   WIRING   a small positive voltage pulse: does current flow, with which
 *            sign, does the encoder count, which way (polarity mismatch:
 *            corrected for the rest of the run and reported), does the
 *            current fall as the rotor speeds up (encoder dead) or stay
 *            at V/R (rotor locked)
 *   BRAKE    back to rest with the current bounded
 *   LOCKED   zero-mean voltage patterns one tick per symbol: the rotor's
 *            inertia keeps it (nearly) still, the current answers with the
 *            electrical time constant: R and L from the exact zero-order-hold
 *            recursion i+ = a i + beta (V - Ke w); a wheel that turns more
 *            than lock_angle_rad aborts (MOTION)
 *   LEVELS   a rest window, then constant voltages at +-4 speeds (each:
 *            a current-bounded ramp, settling, an averaging window): Ke from
 *            V - R i = Ke w, b/Kt and Tc/Kt from the steady currents, J/Kt
 *            from the impulse of each transition between two steady states
 *   STOP     current-bounded ramp to rest, a final rest window, coast
 *   DONE     the fits (a few iterations between the electrical and the
 *            mechanical fit, one motor per tick at the end of STOP) and the
 *            checks
 *
 * What the data can separate (docs/identification.md derives it): R, L and
 * Ke are absolute (volts, amperes and the encoder angle). The mechanical
 * side is known only up to the torque scale: scaling Kt, J, b and Tc by the
 * same factor leaves every voltage, current and angle unchanged, so without
 * a known torque or a known inertia only J/Kt, b/Kt and Tc/Kt are
 * observable. Those are exactly what the speed loop needs (the model from
 * voltage to speed and current depends on nothing else). To report SI
 * values the identification keeps the ratio Kt/Ke of the prior (the gear
 * efficiency of the datasheet; 0.705 for the default preset):
 * Kt = (Kt/Ke)_prior * Ke, then J, b, Tc from the ratios. The flag
 * kt_from_ratio says so in every result.
 *
 * Bounds, at all times: |V| <= max_duty * supply; the current is kept under
 * current_bound_a by construction (pattern amplitude sized from the prior,
 * ramps inside the window |V - Ke w| <= R I) and any sample above 0.95 of
 * it aborts (OVERCURRENT); speeds are planned below 0.9 of
 * speed_bound_rad_s and any tick above it aborts (OVERSPEED). An abort
 * coasts every bridge at once (braking a spinning motor would drive
 * Ke w / R through it).
 *
 * Numerics: single precision. The electrical regression keeps centred
 * co-moments (Welford updates); the mechanical least squares scales its
 * columns and solves by Householder QR; variances from the residuals.
 */
#ifndef AGV_MOTOR_IDENT_H
#define AGV_MOTOR_IDENT_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/motor_model.h"
#include "agv/params.h"
#include "agv/wheels.h"

#define AGV_IDENT_SPEED_LEVELS 8u /* +-4 speeds */
#define AGV_IDENT_STEADY (AGV_IDENT_SPEED_LEVELS + 2)      /* rest, levels, rest */
#define AGV_IDENT_TRANSITIONS (AGV_IDENT_SPEED_LEVELS + 1) /* between steady windows */

typedef enum {
    AGV_IDENT_IDLE = 0,    /* not started */
    AGV_IDENT_RUNNING = 1,
    AGV_IDENT_DONE = 2,    /* finished; see each motor's result */
    AGV_IDENT_ABORTED = 3  /* stopped early; abort says why; no results */
} agv_ident_status_t;

typedef enum {
    AGV_IDENT_PH_REST = 0,
    AGV_IDENT_PH_WIRING = 1,
    AGV_IDENT_PH_BRAKE = 2,
    AGV_IDENT_PH_LOCKED = 3,
    AGV_IDENT_PH_LEVELS = 4,
    AGV_IDENT_PH_STOP = 5,
    AGV_IDENT_PH_DONE = 6
} agv_ident_phase_t;

typedef enum {
    AGV_IDENT_ABORT_NONE = 0,
    /* from the caller (agv_ident_input_t.abort) */
    AGV_IDENT_ABORT_REQUEST = 1,     /* a command (MODE_CMD) */
    AGV_IDENT_ABORT_ESTOP = 2,
    AGV_IDENT_ABORT_FAULT = 3,       /* a node fault */
    AGV_IDENT_ABORT_WATCHDOG = 4,    /* no valid host frame in time */
    /* found by the identification itself */
    AGV_IDENT_ABORT_OVERCURRENT = 5, /* a current sample above 0.95 current_bound_a */
    AGV_IDENT_ABORT_OVERSPEED = 6,   /* a wheel faster than speed_bound_rad_s */
    AGV_IDENT_ABORT_MOTION = 7,      /* the locked-rotor step turned a wheel by more than lock_angle_rad */
    AGV_IDENT_ABORT_NOT_AT_REST = 8, /* a wheel kept moving before the start */
    AGV_IDENT_ABORT_SUPPLY = 9,      /* supply below supply_min_v or not finite */
    AGV_IDENT_ABORT_NO_MOTOR = 10,   /* no selected motor left to identify */
    AGV_IDENT_ABORT_CONFIG = 11,     /* invalid configuration */
    AGV_IDENT_ABORT_CHANNEL = 12     /* a channel failed while its wheel ran at a level:
                                        everything coasts (see the motor's flags) */
} agv_ident_abort_t;

/* Per-motor findings. A motor with any AGV_IDENT_F_FAULTS bit gets no
 * parameters. Found before the levels (the wheel turns slowly at most), the
 * motor is brought to rest inside the current window (at 0 V when its speed
 * reading cannot be trusted), then coasts, and the others go on; found at a
 * level, the run aborts (CHANNEL). */
#define AGV_IDENT_F_NO_CURRENT     0x01u /* no current under voltage, wheel still: motor open, bridge dead */
#define AGV_IDENT_F_CURRENT_SENSE  0x02u /* current reads reversed, or zero while the wheel turns */
#define AGV_IDENT_F_ENCODER_DEAD   0x04u /* current falls as a free rotor speeds up, but no counts */
#define AGV_IDENT_F_ROTOR_LOCKED   0x08u /* current stays at V / R and no counts: rotor held */
#define AGV_IDENT_F_ENCODER_SCALE  0x10u /* Ke far from its prior: counts per revolution or gear ratio wrong */
#define AGV_IDENT_F_FIT            0x20u /* a fit failed or its quality is beyond the limits */
#define AGV_IDENT_F_FAULTS         0x3Fu
#define AGV_IDENT_F_REVERSED       0x40u /* not a fault: leads swapped against the encoder, corrected */

/* The identified values, in this order everywhere (CAN, agvctl). */
typedef enum {
    AGV_IDV_R = 0,  /* ohm */
    AGV_IDV_L = 1,  /* H */
    AGV_IDV_KE = 2, /* V s/rad */
    AGV_IDV_KT = 3, /* N m/A (Kt/Ke of the prior times Ke, see above) */
    AGV_IDV_J = 4,  /* kg m^2, motor + wheel at the shaft */
    AGV_IDV_B = 5,  /* N m s/rad */
    AGV_IDV_TC = 6, /* N m, Coulomb friction */
    AGV_IDV_COUNT = 7
} agv_ident_value_t;

typedef struct {
    /* hard bounds of the run */
    float current_bound_a;     /* |i| (> 0) */
    float speed_bound_rad_s;   /* |w| (> 0) */
    float lock_angle_rad;      /* allowed turn during the locked-rotor step (> 0) */
    float supply_min_v;        /* abort below (>= 0) */
    float max_duty;            /* (0, 1] */
    float dt_s;                /* control period (> 0) */
    /* priors: size the tests, give Kt/Ke, and the encoder-scale check */
    agv_motor_params_t prior;  /* inertia is the motor's, as in the parameter table */
    float wheel_inertia_kg_m2; /* I_w, added to the prior's J (>= 0) */
    /* the channels as configured */
    float rad_per_count;       /* wheel angle per count (> 0) */
    uint8_t counter_bits;      /* 16 or 32 */
    int8_t encoder_direction[AGV_WHEEL_COUNT]; /* +-1 */
    int8_t motor_polarity[AGV_WHEEL_COUNT];    /* +-1 */
    uint8_t motor_mask;        /* bit k: identify motor k (the others coast) */
} agv_ident_config_t;

typedef struct {
    uint32_t encoder_counts[AGV_WHEEL_COUNT]; /* raw counters, as the HAL gives them */
    float current_a[AGV_WHEEL_COUNT];         /* hardware sign, as the HAL gives them */
    float supply_v;
    uint8_t abort;                            /* agv_ident_abort_t from the caller, 0 = none */
} agv_ident_input_t;

typedef struct {
    bool drive[AGV_WHEEL_COUNT];      /* false: coast */
    float duty[AGV_WHEEL_COUNT];      /* hardware sign, |duty| <= max_duty */
    float voltage_v[AGV_WHEEL_COUNT]; /* the test voltage, wheel sign (telemetry) */
} agv_ident_output_t;

typedef struct {
    bool valid;                       /* parameters below are usable */
    uint8_t flags;                    /* AGV_IDENT_F_* */
    bool kt_from_ratio;               /* always true on the jack stand (see above) */
    float value[AGV_IDV_COUNT];
    /* relative standard error of each value (1 sigma) estimated from the
     * residuals of its fit; for Kt, J, b and Tc it includes Ke's (through
     * the ratio) but not the ratio's own error */
    float quality[AGV_IDV_COUNT];
    float j_over_kt_s2;               /* the observable ratios [A s^2/rad] */
    float b_over_kt;                  /* [A s/rad] */
    float tc_over_kt_a;               /* [A] */
    float current_offset_a;           /* current sensor offset found */
    float rms_residual_a;             /* RMS residual of the mechanical fit [A] */
} agv_ident_result_t;

/* ---- internal state (fields are not an interface) --------------------------------------- */

typedef struct {
    float v_mean;
    float i_mean;
    float w_mean;                     /* from the counts over the window */
    uint16_t n;
} agv_ident_steady_t;

typedef struct {
    float i_int_as;                   /* trapezoid of the sampled current [A s] */
    float dtheta_rad;
    float sgn_int_s;                  /* integral of sgn(w) [s] */
    float t_s;
    uint16_t n;                       /* ticks */
} agv_ident_transition_t;

/* The locked-rotor sample: i_k, V_k, w_k (mean over the tick), the tick
 * before's V_k-1 and w_k-1, and i_k+1. */
#define AGV_IDENT_MOMENT_VARS 6
typedef struct {
    uint16_t n;
    float mean[AGV_IDENT_MOMENT_VARS];
    float c[AGV_IDENT_MOMENT_VARS][AGV_IDENT_MOMENT_VARS]; /* centred co-moments, upper
                                                              triangle used */
} agv_ident_moments_t;

typedef struct {
    bool active;
    bool halt;                        /* dropped out: being brought to rest */
    uint16_t still_ticks;             /* ticks since the count last changed */
    uint8_t flags;
    float flip;                       /* -1 when the leads are swapped against the encoder */
    uint32_t last_raw;
    int32_t count;                    /* accumulated, wheel sign */
    int32_t count_mark;               /* count at the start of the present window */
    int32_t count_prev;               /* count one tick ago */
    float i_a;                        /* current, wheel sign, this tick */
    float i_prev_a;                   /* ... last tick */
    float v_prev_v;                   /* voltage commanded for the last tick */
    float v_applied_v;                /* ... as applied: its duty times the mean of the
                                         supply measured at both ends of the tick */
    float w_tick_rad_s;               /* count difference of the last tick */
    float v_applied_prev_v;           /* v_applied_v and w_tick_rad_s a tick before */
    float w_tick_prev_rad_s;
    /* wiring pulse */
    float wire_i_end;
    float wire_i_peak;
    float wire_i_trough;
    int32_t wire_count_tail;          /* count WIRE_TAIL ticks before the pulse ends */
    /* estimates while running (size the next steps) */
    float r_est;
    float ke_est;
    float a0_est;
    float v_level;
    /* locked rotor */
    agv_ident_moments_t mom;
    /* steady windows and transitions */
    float win_v_sum;
    float win_i_sum;
    agv_ident_steady_t steady[AGV_IDENT_STEADY];
    agv_ident_transition_t tr[AGV_IDENT_TRANSITIONS];
    float tr_i_first;                 /* first current sample of the transition */
} agv_ident_motor_t;

typedef struct {
    agv_ident_status_t status;
    agv_ident_phase_t phase;
    agv_ident_abort_t abort;
    uint32_t tick;                    /* since start */
    uint32_t phase_tick;              /* since the phase (or sub-step) began */
    uint32_t still_ticks;             /* BRAKE: ticks without a count */
    uint8_t step;                     /* LEVELS and STOP: steady window 0..9 */
    uint8_t sub;                      /* 0 ramp, 1 settle, 2 average; 3 fitting (STOP) */
    uint8_t fit_next;                 /* fitting: the next motor (one per tick) */
    bool primed;
    bool channel_failed;              /* a motor dropped out at a level */
    float supply_prev_v;              /* supply measured one tick ago */
    float peak_current_a;             /* largest |i| sample of the run */
    float peak_speed_rad_s;           /* largest |w| (count difference) of the run */
    float v_pattern;                  /* locked-rotor amplitude */
    agv_ident_motor_t m[AGV_WHEEL_COUNT];
    agv_ident_result_t result[AGV_WHEEL_COUNT];
} agv_ident_state_t;

/* ---- API ------------------------------------------------------------------------------ */

/* The configuration from a parameter set: bounds from ident_current_a,
 * ident_speed_rad_s, ident_lock_angle_rad, undervoltage_v, max_duty; the
 * prior from the motor rows; the channels from the encoder rows,
 * wheel_polarity_mask and motor_polarity_mask. motor_mask as given.
 * Returns 0 or -EINVAL. */
int agv_ident_config_from_params(agv_ident_config_t *c, const agv_params_t *p,
                                 uint8_t motor_mask);

/* 0 if c is usable, else -EINVAL. */
int agv_ident_config_check(const agv_ident_config_t *c);

/* Starts a run (status RUNNING, phase REST). An invalid c gives ABORTED
 * with AGV_IDENT_ABORT_CONFIG. */
void agv_ident_start(agv_ident_state_t *s, const agv_ident_config_t *c);

/* One control tick: sensors in, bridge commands out. Not RUNNING: every
 * bridge coasts. The first tick after the start only primes the counters. */
void agv_ident_step(agv_ident_state_t *s, const agv_ident_config_t *c,
                    const agv_ident_input_t *in, agv_ident_output_t *out);

/* How far the run has come through its schedule [%]: 100 once done. */
uint8_t agv_ident_progress_pct(const agv_ident_state_t *s);

/* Total test time for c in ticks (the schedule is fixed, except the ramps
 * and the wait for rest, which have bounded durations): an upper bound. */
uint32_t agv_ident_max_ticks(const agv_ident_config_t *c);

/* ---- self-tuning ------------------------------------------------------------------------ */

/* The speed-loop design for one identified motor and one bandwidth
 * (docs/identification.md, "Self-tuning"):
 *   a0 = Ke + R b / Kt  [V s/rad]    (volts per rad/s held)
 *   a1 = (J R + b L) / Kt [V s^2/rad] (volts per rad/s^2, the dominant lag)
 *   Kp = bw a1, Ki = bw a0, Kd = 0: the PI zero cancels the drive's
 *   dominant time constant a1 / a0, the loop is bw / s up to the drive's
 *   second-order corner; observer bandwidth 10 bw (within [150, 5000]);
 *   feed-forward mode 3 on the identified model (J less the wheel's I_w).
 * Writes motor_r_ohm, motor_l_h, motor_kt_nm_a, motor_ke_v_s_rad,
 * motor_j_kg_m2, motor_b_nm_s_rad, pid_kp, pid_ki, pid_kd,
 * enc_observer_bw_rad_s and pid_feedforward; each through the table's range
 * check. Returns 0, or -EINVAL (p untouched) for an invalid result or a
 * value out of range. */
int agv_ident_tune(agv_params_t *p, const agv_ident_result_t *r, float bandwidth_rad_s,
                   float wheel_inertia_kg_m2);

/* The one model of the parameter table from several motors: the mean of
 * each value over the valid results of motor_mask (qualities: the largest
 * of the means' inputs). Returns the number averaged (0: out untouched). */
unsigned agv_ident_combine(const agv_ident_result_t r[AGV_WHEEL_COUNT], uint8_t motor_mask,
                           agv_ident_result_t *out);

/* The results of a run into parameter set p, in AGV_WHEEL_COUNT + 1 stages
 * (one model's tuning per call: the node spreads them over ticks).
 * Stage 0: the common rows 0x0201.. get the mean model of the valid results
 * of motor_mask (agv_ident_combine), tuned when p->tune_bw_rad_s > 0
 * (agv_ident_tune), and each reversed motor's bit is toggled in
 * motor_polarity_mask. Stage 1 + k: wheel k's own rows (wK_motor_*, and with
 * tune_bw_rad_s > 0 wK_pid_kp, wK_pid_ki, wK_ff_horizon_s) get its own
 * model, tuned for it; a wheel without a result keeps its rows. Returns 0,
 * or -EINVAL (p untouched by that stage) for no result or a value out of
 * range. */
int agv_ident_stage(agv_params_t *p, const agv_ident_result_t r[AGV_WHEEL_COUNT],
                    uint8_t motor_mask, float wheel_inertia_kg_m2, unsigned stage);

#endif /* AGV_MOTOR_IDENT_H */
