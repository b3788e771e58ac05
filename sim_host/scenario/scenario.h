/*
 * Host-side motion scenarios: commanded twists as pure functions of time.
 *
 * "turning" is the stand-in for the paper's Figure 7 input (docs/model.md,
 * "Turning scenario"): X forward, Y left, start at rest at the origin,
 *   v(t)   = v0 (1 - cos(pi t / 2)) / 2 for 0 <= t < 2 s, then v0;
 *   psi(t) = 0 for t < 10 s; psi_f (u - sin(2 pi u) / (2 pi)), u = (t - 10)/10,
 *            for 10 <= t <= 20 s; psi_f after; end at 30 s;
 *   psi_f  = +45 deg (left) or -45 deg (right);
 *   heading theta = 0 (fixed, the paper's thetadot_D = 0) or theta = psi
 *            (following the path, thetadot = dpsi/dt, analytic).
 * Its command is the world-frame q = [v cos psi, v sin psi, thetadot],
 * sent as TWIST_CMD with frame = 1: the controller applies R(theta) with its
 * odometry heading, i.e. W = (1/r) A R(theta) q as in the paper.
 *
 * "step" is a constant twist (vx, vy, wz) switched on at t0, in the body
 * frame unless `world` is given; with on=S it is switched off again after S
 * seconds, and with period=P it repeats every P seconds (on for S, off for
 * P - S): moves with standstills between, e.g. for a load put on at rest.
 *
 * Spec strings (sim_scenario_parse):
 *   turning[:OPT,OPT...]   OPT: left | right | fixed | follow | v0=M_S |
 *                          angle=DEG (|psi_f|, default 45) | duration=S
 *   step[:OPT,...]         OPT: vx=M_S | vy=M_S | wz=RAD_S | t0=S | duration=S |
 *                          world | body | on=S | period=S (period needs on, on < period)
 * Defaults: turning = left, fixed heading, v0 = 0.5 m/s, 30 s;
 *           step = all zero, t0 = 0, duration = t0 + 5 s, body frame.
 * Examples: "turning", "turning:right,follow", "turning:left,v0=0.1",
 *           "step:vx=0.3,t0=0.5", "step:vx=0.5,t0=0.5,on=4,period=10,duration=20".
 *
 * Times in s, speeds in m/s, angles in rad (angle= in the spec is degrees).
 */
#ifndef SIM_SCENARIO_H
#define SIM_SCENARIO_H

#include <stdbool.h>
#include <stddef.h>

#define SIM_TURN_RAMP_S        2.0  /* speed ramp 0 -> v0 */
#define SIM_TURN_START_S       10.0 /* turn begins */
#define SIM_TURN_LEN_S         10.0 /* turn lasts */
#define SIM_TURN_DURATION_S    30.0
#define SIM_TURN_V0_DEFAULT    0.5  /* m/s: within the wheel limit at 45 deg */
#define SIM_TURN_ANGLE_DEG     45.0
#define SIM_STEP_TAIL_S        5.0  /* step default duration after t0 */
#define SIM_SCENARIO_T_MAX     3600.0 /* longest accepted duration [s] */

typedef enum {
    SIM_SCENARIO_TURNING = 0,
    SIM_SCENARIO_STEP = 1
} sim_scenario_kind_t;

typedef struct {
    sim_scenario_kind_t kind;
    double duration_s;
    /* turning */
    double v0_m_s;
    double psi_f_rad;    /* signed: + left, - right */
    bool follow_heading; /* theta = psi (else theta = 0) */
    /* step */
    double vx_m_s;
    double vy_m_s;
    double wz_rad_s;
    double t0_s;
    bool step_world; /* (vx, vy) in the world frame */
    double on_s;     /* > 0: on for this long from t0 (and from each period) */
    double period_s; /* > 0: the step repeats with this period */
} sim_scenario_t;

/* The reference state of the scenario at time t. */
typedef struct {
    double v_m_s;          /* path speed |(xdot, ydot)| */
    double psi_rad;        /* path direction in the world frame (0 when at rest) */
    double psi_dot_rad_s;  /* d psi / dt */
    double theta_rad;      /* commanded heading */
    double theta_dot_rad_s;
    double curvature_1_m;  /* psi_dot / v; 0 while v == 0 */
    double x_m;            /* commanded path, world frame, from the origin */
    double y_m;
} sim_scenario_sample_t;

/* Parses `spec` into *s. Returns 0, or -EINVAL (unknown scenario or option,
 * malformed or non-finite number, value out of range: |v| > sim_scenario_speed_limit(),
 * v0 <= 0, angle outside 0..180, t0 < 0, duration <= 0, > 3600 s or for step
 * not after t0, left and right both given, an option given twice).
 * sim_scenario_parse_ex also writes a one-line reason into err (if err
 * != NULL and err_len > 0). *s is untouched on error. */
int sim_scenario_parse(const char *spec, sim_scenario_t *s);
int sim_scenario_parse_ex(const char *spec, sim_scenario_t *s, char *err, size_t err_len);

/* The largest |speed| a scenario may command [m/s, rad/s]: what TWIST_CMD
 * can carry (from the codec's message tables, 32.767). */
double sim_scenario_speed_limit(void);

/* Last time of the scenario [s]. */
double sim_scenario_duration(const sim_scenario_t *s);

/* The command at time t: (vx, vy) [m/s] and wz [rad/s], and whether (vx,
 * vy) are in the world frame (TWIST_CMD frame = 1). Zero twist for t < 0,
 * t > duration or a NULL scenario (then world_frame = false). Outputs may be
 * NULL. */
void sim_scenario_twist(const sim_scenario_t *s, double t, double *vx, double *vy, double *wz,
                        bool *world_frame);

/* The reference state at t (t clamped to 0..duration); x, y are the
 * commanded path: analytic where a closed form exists, else composite
 * Simpson over the turn with a step <= 10 ms (error < 1e-9 m). Returns 0 or
 * -EINVAL (null pointer). */
int sim_scenario_sample(const sim_scenario_t *s, double t, sim_scenario_sample_t *out);

/* Writes a canonical spec string (parseable again) into buf. Returns buf. */
char *sim_scenario_describe(const sim_scenario_t *s, char *buf, size_t n);

#endif /* SIM_SCENARIO_H */
