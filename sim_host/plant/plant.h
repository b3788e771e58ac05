/*
 * Simulated physical plant for the host simulation: four brushed DC motors
 * behind H-bridges driving a rigid four-mecanum-wheel vehicle, with encoder,
 * current and supply sensors and fault injection.
 *
 * The plant is deliberately independent of the controller's model
 * (include/agv/motor_model.h): its own parameters, its own dynamics, so
 * parameter mismatch, noise and faults are simulated honestly. Host-only code:
 * the physics runs in double precision, and every quantity in this interface
 * is SI, as double (callers holding floats cast explicitly).
 *
 * Conventions (as the controller's, docs and include/agv/kinematics.h):
 *  - World frame X forward, Y left, theta counter-clockwise; body twist
 *    nu = [vx, vy, wz] = R(theta) [Xdot, Ydot, thetadot].
 *  - Wheel index 0..3 is the paper's W1..W4. Wheel speed W_i, motor voltage
 *    and current are in the paper's W_i sign; spin_i (+1 left, -1 right for
 *    the paper layout) maps it to forward rolling: w_fwd_i = spin_i W_i.
 *  - Row i of the (forward-positive) inverse kinematics is
 *    k_i = [1, h_i, h_i x_i - y_i]; no-slip rolling means r w_fwd_i = k_i . nu.
 *
 * Model (per wheel, referred to the wheel shaft; the paper's equations as
 * corrected in docs/model.md):
 *    J W' = Kt i - b W - Tc tanh(W / w_s) - spin r g - tau_roll - T_ext   (J = J_m + I_w)
 *    L i' = V_term - R i - Ke W
 *  are Eq 15 and Eq 16 with Kt and Ke kept apart, plus the wheel's contact
 *  and rolling torques (Eq 17-21 are their Laplace forms). Slip
 *  s_i = r w_fwd_i - k_i . nu (m/s; sqrt(2) times the slip along the roller
 *  axis), contact force g_i = g_max tanh(s_i / s0) with
 *  g_max = traction_mu N_i / sqrt(2) (force along the roller axis limited by
 *  mu N; g is its forward component), acting on the body as the generalised
 *  force g_i k_i (body frame) and on the wheel as the torque r g_i.
 *  Rolling resistance with stiction tau_roll = F_c S(W) tanh(W / w_s),
 *  F_c = rolling_mu N_i r (the friction of Eq 6-8 with the per-wheel normal
 *  load and a smooth sign), S(W) = 1 + (s - 1) / (1 + (W / W_s)^2) the
 *  Stribeck rise to the break-away level s F_c at standstill (friction.c;
 *  s = 1 is pure Coulomb).
 *  Body: M = m_b + 4 m_w, I_z = I_b + 4 m_w (a^2 + b^2), Newton-Euler in
 *  the world frame: M Xddot = sum g_i m_i,x, M Yddot = sum g_i m_i,y,
 *  I_z thetaddot = sum g_i m_i,theta with m_i = k_i R(theta) the no-slip row
 *  of Eq 1/3. That is the corrected Euler-Lagrange form of Eq 9-12 (flat
 *  floor, P = 0, the kinetic energy of Eq 12 with the wheels' spin split off
 *  into the motor equations and the contact forces as the generalised
 *  forces of Eq 13/14).
 *  Tc is the drive train's Coulomb friction (0 in the presets), with the
 *  smooth sign of the rolling resistance.
 *  Bridge: DRIVE V_term = duty V_bus (duty clamped to [-1, 1], NaN -> 0;
 *  -duty V_bus for a motor whose leads are swapped, motor_reversed);
 *  BRAKE V_term = 0; COAST: open bridge, current through the freewheel
 *  diodes V_term = -sign(i) (V_bus + 2 V_diode) until it reaches zero (it
 *  never changes sign), then i = 0 and the rotor spins freely; only a
 *  back-EMF above V_bus + 2 V_diode would make the diodes conduct again.
 *  Supply: V_bus = V_source - R_internal I_supply, I_supply = sum of the
 *  averaged bridge input currents (duty i in DRIVE, -|i| for diode
 *  conduction into the supply).
 *
 * Files: params.c (presets, checks, derived constants), dynamics.c (the
 * modes of a sub-step, the world-frame right-hand side plant_rhs() with its
 * Jacobian, the reference ROS2 step, sim_plant_step()), dynamics_fast.c (the
 * body-frame right-hand side and the fast ROS4 step), friction.c (the
 * rolling friction's stiction), sensors.c (encoders,
 * ADC noise and quantisation),
 * faults.c (fault state and windows), plant.c (life cycle, inputs, state
 * set-up, truth).
 *
 * Integration (params.integrator): each call of sim_plant_step() advances by
 * a control period in sub-steps, with the same equations either way.
 *  - SIM_INTEGRATOR_FAST (the default, dynamics_fast.c): the fourth-order,
 *    L-stable Rosenbrock method ROS4 (Hairer and Wanner) in the body frame
 *    (no rotation in the velocity equations: the Jacobian is exact), one
 *    sub-step per 1 ms tick. The linear systems (1/(gamma h) - J) K = r are
 *    solved by their structure: per wheel a 2x2 block (W_i, i_i), coupled
 *    to the 3x3 body block only through the contact, eliminated into a 3x3
 *    Schur complement; the supply resistance's coupling of the currents is
 *    a rank-1 term (Sherman-Morrison). An embedded third-order solution
 *    estimates each sub-step's error; above its tolerance (1e-3 rad/s,
 *    2e-3 A, 1e-4 m/s) the sub-step is repeated as two halves, down to
 *    1 ms / 64 (a saturating, very stiff contact). While a freewheel diode
 *    conducts the sub-steps shrink to the reference's 50 us grid, so the end
 *    of conduction is found at the same instants; supply-sag windows split
 *    the step.
 *  - SIM_INTEGRATOR_REFERENCE (dynamics.c): equal sub-steps of at most
 *    max_substep_s (50 us), each one step of the L-stable, second-order
 *    Rosenbrock method ROS2 (Verwer et al. 1999) on the whole coupled state
 *    in the world frame, with a general LU of the 11x11 velocity Jacobian.
 *    This was the only integrator before the fast one; it is kept unchanged
 *    as the reference the fast one is tested against (tests/plant).
 * Both are stable for the stiff contact and electrical modes at any
 * sub-step. Discrete events (bridge mode, diode conduction ending, faults)
 * take effect at sub-step boundaries.
 *
 * Sensors are latched at the end of every step (and at init/reset); reading
 * them does not change the plant. Noise comes from a seeded generator owned
 * by the plant (sim_host/common/rng.h): the same seed and the same calls
 * give bit-identical results.
 * ADC model (params.adc_model): SIM_ADC_END latches the currents and V_bus
 * at the end of the step. SIM_ADC_MEAN, as the board's HAL
 * (hal/stm32f405/analog.c), reads each current as its mean over the step
 * and the supply as the mean of V_bus through a first-order RC
 * (v' = (V_bus - v) / adc_supply_rc_s; 0: V_bus itself). The fast
 * integrator carries the integrals as extra states (Q_k' = i_k, v, S' = v,
 * downstream of the others like phi, their Jacobian rows exact), the RC's
 * output in its error estimate; the reference accumulates them per
 * sub-step (the currents by the trapezoid rule, the RC exactly for a bus
 * voltage linear over the sub-step). Noise and quantisation apply to the
 * mean, a current spike by the fraction of the step it covers. With
 * SIM_ADC_END nothing of this is computed (bit-identical to before).
 */
#ifndef SIM_PLANT_H
#define SIM_PLANT_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/kinematics.h"
#include "agv_hal.h"
#include "common/rng.h"

typedef enum {
    SIM_PRESET_DEFAULT = 0, /* the `default` parameter preset: datasheet-consistent motor */
    SIM_PRESET_PAPER = 1    /* the `paper` parameter preset: Table 1 textbook motor */
} sim_plant_preset_t;

typedef enum {
    SIM_INTEGRATOR_FAST = 0,      /* body-frame ROS4, 1 ms sub-steps, structured solve */
    SIM_INTEGRATOR_REFERENCE = 1  /* world-frame ROS2, 50 us sub-steps, general LU */
} sim_integrator_t;

/* What a current or supply reading is (docs/simulation.md, "The plant"). */
typedef enum {
    SIM_ADC_END = 0,  /* a point sample at the end of the tick */
    SIM_ADC_MEAN = 1  /* the board's (the default): the mean over the tick (the HAL
                         averages the samples at every PWM peak); the supply through an
                         RC first */
} sim_adc_model_t;
/* "end" or "mean" (the option and dump spelling): 0, or -EINVAL (*m untouched). */
int sim_adc_model_parse(const char *name, sim_adc_model_t *m);
const char *sim_adc_model_name(sim_adc_model_t m);

typedef enum {
    SIM_ON_GROUND = 0,  /* wheels on the floor: contact and rolling resistance */
    SIM_JACK_STAND = 1  /* body held, wheels in the air: inertia and bearings only */
} sim_support_t;

/* One motor + gearbox, at the wheel shaft. */
typedef struct {
    double resistance_ohm;      /* R */
    double inductance_h;        /* L */
    double torque_const_nm_a;   /* Kt */
    double back_emf_v_s_rad;    /* Ke */
    double inertia_kg_m2;       /* J_m: rotor + gearbox reflected to the wheel */
    double viscous_nm_s_rad;    /* b */
    double coulomb_nm;          /* Tc: Coulomb friction Tc tanh(W / w_s) of the drive train (0: none) */
} sim_motor_params_t;

typedef struct {
    /* drive train */
    sim_motor_params_t motor[AGV_WHEEL_COUNT];
    double wheel_inertia_kg_m2;     /* I_w, added to J_m (0 = controller's exact J) */
    double supply_v;                /* ideal source voltage */
    double supply_resistance_ohm;   /* internal resistance (0 = ideal) */
    double diode_drop_v;            /* freewheel diode forward drop */
    double jack_bearing_nm_s_rad;   /* viscous bearing friction on the jack stand */
    bool motor_reversed[AGV_WHEEL_COUNT]; /* leads swapped at the bridge: the motor sees
                                             -duty V_bus, the bridge's current sensor -i */

    /* vehicle */
    agv_kin_geometry_t geometry;    /* r, a, b and per-wheel signs */
    double body_mass_kg;            /* m_b */
    double wheel_mass_kg;           /* m_w */
    double body_yaw_inertia_kg_m2;  /* I_b */
    double gravity_m_s2;
    double normal_load_n[AGV_WHEEL_COUNT]; /* per-wheel N_i; <= 0: M g / 4 (centred) */
    double rolling_mu;              /* rolling-resistance coefficient */
    double rolling_sign_speed_rad_s;/* w_s of tanh(W / w_s) */
    double static_ratio;            /* s >= 1: break-away / Coulomb level of tau_roll */
    double stribeck_speed_rad_s;    /* W_s of the Stribeck drop 1 / (1 + (W / W_s)^2) */
    double traction_mu;             /* grip along the roller axis */
    double slip_speed_m_s;          /* s0 of tanh(s / s0) */

    /* sensors */
    uint32_t counts_per_motor_rev;  /* after x4 quadrature decoding */
    double gear_ratio;              /* motor revs per wheel rev */
    uint8_t counter_bits;           /* 16 or 32 */
    int8_t encoder_polarity[AGV_WHEEL_COUNT];  /* +1: counts up for positive W_i */
    uint32_t encoder_offset[AGV_WHEEL_COUNT];  /* counter value at angle 0 */
    double current_noise_sigma_a;   /* Gaussian noise on each current sample */
    double current_lsb_a;           /* ADC quantisation step (0 = none) */
    double current_full_scale_a;    /* ADC clips at +-this (0 = none) */
    double supply_noise_sigma_v;
    double supply_lsb_v;
    sim_adc_model_t adc_model;      /* default SIM_ADC_MEAN */
    double adc_supply_rc_s;         /* SIM_ADC_MEAN: the supply divider's RC [s], [0, 1]
                                       (0 = none); the presets: SIM_ADC_SUPPLY_RC_S */

    /* integration and noise */
    sim_integrator_t integrator;    /* default SIM_INTEGRATOR_FAST */
    double max_substep_s;           /* (0, 1e-3], or 0: the integrator's own
                                       (SIM_DEFAULT_SUBSTEP_S, SIM_FAST_SUBSTEP_S) */
    uint64_t seed;
} sim_plant_params_t;

#define SIM_DEFAULT_SUBSTEP_S 50e-6 /* the reference integrator's sub-step */
#define SIM_FAST_SUBSTEP_S 1e-3     /* the fast integrator's sub-step */
#define SIM_ADC_SUPPLY_RC_S 0.9e-3  /* about 9 kOhm x 100 nF (docs/board.md) */

/* Faults; set through the sim_plant_fault_* functions at any time. */
typedef struct {
    bool encoder_dead[AGV_WHEEL_COUNT];      /* counter frozen at its last value */
    bool motor_stalled[AGV_WHEEL_COUNT];     /* rotor locked: W = 0 */
    uint32_t encoder_jitter_counts[AGV_WHEEL_COUNT]; /* uniform +-n counts per sample */
    int64_t encoder_glitch_counts[AGV_WHEEL_COUNT];  /* accumulated counter jumps */
    double current_spike_a[AGV_WHEEL_COUNT];
    int64_t current_spike_start_ns[AGV_WHEEL_COUNT];
    int64_t current_spike_end_ns[AGV_WHEEL_COUNT];
    double sag_supply_v;
    int64_t sag_start_ns;
    int64_t sag_end_ns;                 /* INT64_MAX: until cleared */
} sim_plant_faults_t;

/* Latched sensor values (what the HAL would read). */
typedef struct {
    uint32_t encoder_counts[AGV_WHEEL_COUNT];/* zero-extended raw counter */
    double current_a[AGV_WHEEL_COUNT];       /* W_i sign */
    double supply_v;
} sim_plant_sensors_t;

/* Ground truth at the current instant. */
typedef struct {
    double time_s;
    double x_m, y_m, theta_rad;         /* theta wrapped to (-pi, pi] */
    double theta_unwrapped_rad;
    double xdot_m_s, ydot_m_s, thetadot_rad_s;   /* world frame */
    double vx_m_s, vy_m_s, wz_rad_s;             /* body frame */
    double wheel_rad_s[AGV_WHEEL_COUNT];     /* W_i (paper sign) */
    double wheel_angle_rad[AGV_WHEEL_COUNT]; /* integral of W_i */
    double current_a[AGV_WHEEL_COUNT];
    double terminal_v[AGV_WHEEL_COUNT];      /* V_term (open bridge: the back-EMF Ke W) */
    double bus_v;                       /* V_bus after the internal resistance */
    double supply_current_a;            /* I_supply */
    double contact_force_n[AGV_WHEEL_COUNT]; /* g_i */
    double slip_m_s[AGV_WHEEL_COUNT];        /* s_i */
    double rolling_torque_nm[AGV_WHEEL_COUNT];/* tau_roll (or bearing torque on the stand) */
    double motor_torque_nm[AGV_WHEEL_COUNT]; /* Kt i */
    double force_world_n[2];            /* net force on the body, world frame */
    double moment_nm;                   /* net yaw moment */
    double force_body_n[2];             /* the same force in the body frame */
    double kinetic_energy_j;            /* body + wheel spin + 1/2 L i^2 */
} sim_plant_truth_t;

/* Constants of the fast integrator's right-hand side (dynamics_fast.c),
 * derived at init: quotients taken once instead of per evaluation. */
typedef struct {
    double kt_j[AGV_WHEEL_COUNT];   /* Kt / J */
    double b_j[AGV_WHEEL_COUNT];    /* b / J */
    double inv_j[AGV_WHEEL_COUNT];  /* 1 / J */
    double rs[AGV_WHEEL_COUNT];     /* spin r */
    double rs_j[AGV_WHEEL_COUNT];   /* spin r / J */
    double r2_j[AGV_WHEEL_COUNT];   /* r^2 / J */
    double inv_l[AGV_WHEEL_COUNT];  /* 1 / L */
    double r_l[AGV_WHEEL_COUNT];    /* R / L */
    double ke_l[AGV_WHEEL_COUNT];   /* Ke / L */
    double g_s0[AGV_WHEEL_COUNT];   /* g_max / s0 */
    double roll[AGV_WHEEL_COUNT];   /* rolling_mu N r */
    double roll_ws[AGV_WHEEL_COUNT];/* rolling_mu N r / w_s */
    double inv_s0, inv_ws;
    double minv[3];                 /* 1/M, 1/M, 1/I_z */
} sim_plant_fast_consts_t;

typedef struct {
    sim_plant_params_t p;

    /* derived at init */
    double mass_kg, yaw_inertia_kg_m2;
    double wheel_j_kg_m2[AGV_WHEEL_COUNT];
    double k_row[AGV_WHEEL_COUNT][3];
    double spin[AGV_WHEEL_COUNT];
    double normal_n[AGV_WHEEL_COUNT];
    double g_max_n[AGV_WHEEL_COUNT];
    double rad_per_count;
    double payload_kg;                  /* sim_plant_set_payload(), on top of m_b */
    double stribeck_inv;                /* 1 / stribeck_speed_rad_s */
    double substep_s;                   /* max_substep_s or the integrator's own */
    sim_plant_fast_consts_t fk;

    /* state */
    double w_rad_s[AGV_WHEEL_COUNT];
    double i_a[AGV_WHEEL_COUNT];
    double phi_rad[AGV_WHEEL_COUNT];
    double pose[3];     /* X, Y, theta (unwrapped) */
    double qdot[3];     /* Xdot, Ydot, thetadot */
    int64_t time_ns;
    /* SIM_ADC_MEAN: integrals since the start of the present tick (reset by
     * sim_plant_step) and the supply RC's output (a state across ticks). */
    double adc_q[AGV_WHEEL_COUNT];  /* integral of i_k [A s] */
    double adc_rc_v;                /* the RC's output (adc_supply_rc_s > 0) */
    double adc_s;                   /* integral of the RC's output (or of V_bus) [V s] */
    int64_t adc_t0_ns;              /* the start of the averaging window */
    bool adc_marked;                /* the caller marks the windows (sim_plant_adc_mark) */

    /* inputs */
    agv_bridge_mode_t mode[AGV_WHEEL_COUNT];
    double duty[AGV_WHEEL_COUNT];
    double load_torque_nm[AGV_WHEEL_COUNT];
    sim_support_t support;

    sim_plant_faults_t faults;
    sim_plant_sensors_t sensors;
    sim_rng_t rng;                      /* sensor noise and encoder jitter */

    /* fast integrator: cos and sin of pose[2] == trig_theta (a cache) */
    double trig_theta, trig_cos, trig_sin;
    bool trig_valid;
} sim_plant_t;

/* Fills p for a preset. The values the controller also has (geometry r, a,
 * b; masses m_b, m_w; the motor R, L, Kt, Ke, J, b; supply; rolling and
 * traction mu; encoder counts, gear ratio and counter width) come from the
 * controller's parameter table preset of the same name (include/agv/params.h,
 * sources in docs/model.md, "Parameters"), so that the nominal plant and the
 * controller agree and a mismatch is always deliberate. Plant-only values:
 * I_w = 0.5 m_w r^2, I_b = 9.417 kg m^2, g = 9.81, the rolling friction's
 * stiction (default preset: s = 1.5, W_s = 0.5 rad/s, w_s = 5 mrad/s; paper
 * preset: pure Coulomb, s = 1, w_s = 0.05 rad/s),
 * s0 = 5 mm/s, no noise, ideal source, 0.7 V diodes, the fast integrator
 * with its own sub-step (max_substep_s = 0), seed 1.
 * Note: the paper preset's Table 1 motor stalls at 0.24 N m, below the
 * 1.01 N m rolling resistance of each wheel: on the ground it barely creeps
 * (use the jack stand to reproduce its step responses).
 * Returns 0 or -EINVAL. */
int sim_plant_params_from_preset(sim_plant_params_t *p, sim_plant_preset_t preset);

/* 0 if the parameters are usable, else -EINVAL. */
int sim_plant_params_check(const sim_plant_params_t *p);

/* Validates and copies p, resets to rest at the origin on the ground with
 * every bridge coasting, no faults, RNG seeded from p->seed. 0 or -EINVAL. */
int sim_plant_init(sim_plant_t *plant, const sim_plant_params_t *p);
/* Back to the state just after init (same seed), keeping the parameters. */
void sim_plant_reset(sim_plant_t *plant);

/* ---- inputs -------------------------------------------------------------- */
void sim_plant_set_bridge(sim_plant_t *plant, unsigned wheel, agv_bridge_mode_t mode,
                          double duty);
/* All four at once, as hal_motor_output(). */
void sim_plant_set_bridges(sim_plant_t *plant, agv_bridge_mode_t mode,
                           const double duty[AGV_WHEEL_COUNT]);
/* External load torque on the wheel [N m], opposing positive W_i like the
 * controller model's T_load. */
void sim_plant_set_load_torque(sim_plant_t *plant, unsigned wheel, double torque_nm);
/* Extra mass on the body [kg, >= 0] from now on (a load put on, at the
 * body's centre: the yaw inertia stays): the mass, the wheels' normal loads
 * and with them the rolling friction and the grip follow. The velocity is
 * kept (meant for standstill). Negative or non-finite values are ignored. */
void sim_plant_set_payload(sim_plant_t *plant, double payload_kg);
/* Switching to the jack stand stops the body (it is held). */
void sim_plant_set_support(sim_plant_t *plant, sim_support_t support);

/* ---- state set-up (tests, scenarios) ---------------------------------------- */
/* Non-finite values are ignored throughout. */
void sim_plant_set_pose(sim_plant_t *plant, double x_m, double y_m, double theta_rad);
/* Ignored on the jack stand (the body is held). */
void sim_plant_set_world_velocity(sim_plant_t *plant, double xdot_m_s, double ydot_m_s,
                                  double thetadot_rad_s);
/* A stalled wheel keeps W = 0. */
void sim_plant_set_wheel_speeds(sim_plant_t *plant, const double w_rad_s[AGV_WHEEL_COUNT]);
/* Sets every W_i to the no-slip speed of the current body twist. */
void sim_plant_match_wheels_to_body(sim_plant_t *plant);
void sim_plant_set_wheel_angle(sim_plant_t *plant, unsigned wheel, double angle_rad);
/* Re-latches the sensors from the present state (draws noise). */
void sim_plant_sample_sensors(sim_plant_t *plant);
/* SIM_ADC_MEAN: starts the averaging window now. By default each
 * sim_plant_step() averages over its own dt (one step per control tick, as
 * agv_sim); once this is called, the window runs from the last mark to the
 * latch, for a caller that steps a control tick in several pieces and
 * marks once per tick, after reading. Nothing with SIM_ADC_END. */
void sim_plant_adc_mark(sim_plant_t *plant);

/* ---- simulation ------------------------------------------------------------ */
/* Advances by dt_s (0 < dt_s <= 1 s) in ceil(dt_s / h) equal sub-steps (h
 * the integrator's sub-step; the fast one may split further, see
 * "Integration"), then latches the sensors (SIM_ADC_MEAN: the means over
 * the step, or since the last sim_plant_adc_mark()). Returns 0 or -EINVAL (nothing
 * done). */
int sim_plant_step(sim_plant_t *plant, double dt_s);
double sim_plant_time_s(const sim_plant_t *plant);
/* Sub-steps per step of dt_s (the regular ones, without the fast
 * integrator's splits). */
unsigned sim_plant_substeps(const sim_plant_t *plant, double dt_s);
/* The sub-step h in use: max_substep_s, or the integrator's own. */
double sim_plant_substep_s(const sim_plant_t *plant);

/* ---- sensors (latched) -------------------------------------------------------- */
const sim_plant_sensors_t *sim_plant_sensors(const sim_plant_t *plant);
void sim_plant_read_encoders(const sim_plant_t *plant, uint32_t counts[AGV_WHEEL_COUNT]);
void sim_plant_read_currents(const sim_plant_t *plant, double current_a[AGV_WHEEL_COUNT]);
double sim_plant_read_supply(const sim_plant_t *plant);
/* Wheel angle per encoder count [rad]. */
double sim_plant_rad_per_count(const sim_plant_t *plant);

/* ---- ground truth ------------------------------------------------------------- */
void sim_plant_truth(const sim_plant_t *plant, sim_plant_truth_t *truth);
/* The bus voltage V_bus of the present state (truth.bus_v, without
 * evaluating the rest of the truth). */
double sim_plant_bus_voltage(const sim_plant_t *plant);
double sim_plant_mass_kg(const sim_plant_t *plant);
double sim_plant_yaw_inertia_kg_m2(const sim_plant_t *plant);
/* J_m + I_w of one wheel. */
double sim_plant_wheel_inertia_kg_m2(const sim_plant_t *plant, unsigned wheel);
/* Traction limit of |g_i|: traction_mu N_i / sqrt(2). */
double sim_plant_traction_limit_n(const sim_plant_t *plant, unsigned wheel);

/* ---- faults (effective immediately; windows start at the present time) --------- */
void sim_plant_fault_encoder_dead(sim_plant_t *plant, unsigned wheel, bool dead);
void sim_plant_fault_motor_stall(sim_plant_t *plant, unsigned wheel, bool stalled);
/* Adds spike_a to the measured current of the samples taken within the next
 * duration_s (a 5 ms spike shows in 5 samples at 1 kHz). */
void sim_plant_fault_current_spike(sim_plant_t *plant, unsigned wheel, double spike_a,
                                   double duration_s);
/* The source drops to supply_v for duration_s (INFINITY: until cleared;
 * <= 0 clears). */
void sim_plant_fault_supply_sag(sim_plant_t *plant, double supply_v, double duration_s);
/* The counter jumps by counts (spurious or lost edges), permanently. */
void sim_plant_fault_encoder_glitch(sim_plant_t *plant, unsigned wheel, int32_t counts);
/* Each sample gets a uniform random error in [-counts, +counts]. */
void sim_plant_fault_encoder_jitter(sim_plant_t *plant, unsigned wheel, uint32_t counts);
void sim_plant_fault_clear_all(sim_plant_t *plant);

#endif /* SIM_PLANT_H */
