/*
 * Brushed DC motor (paper Eq 15-21), referred to the wheel shaft (gearbox
 * included): speed w [rad/s], armature current i [A].
 *
 *   J dw/dt = Kt i - b w - T_load
 *   L di/dt = V - R i - Ke w
 *
 * Kt and Ke are kept separate: at the wheel shaft they differ by the gear
 * efficiency. agv_motor_state_matrix gives the model as state-space matrices;
 * the speed feed-forward (agv/speed_ff.h) discretises them exactly at
 * configuration time.
 */
#ifndef AGV_MOTOR_MODEL_H
#define AGV_MOTOR_MODEL_H

#include "agv/params.h"

typedef struct {
    float resistance_ohm;        /* R */
    float inductance_h;          /* L (> 0) */
    float torque_const_nm_a;     /* Kt at the wheel shaft */
    float back_emf_v_s_rad;      /* Ke at the wheel shaft */
    float inertia_kg_m2;         /* J at the wheel shaft (> 0) */
    float viscous_nm_s_rad;      /* b */
    float supply_v;              /* nominal supply Vs */
    float no_load_speed_rad_s;   /* Wmax of Eq 22 at Vs */
} agv_motor_params_t;

/* Table 1 of the paper (textbook motor: L = 0.5 H, K = Kt = Ke = 0.01,
 * J = 0.01, b = 0.1, R = 1, Vs = 24 V). no_load_speed is the datasheet row
 * (13.09 rad/s) used by Eq 22, but this model itself only reaches
 * 0.0999 rad/s/V * 24 V = 2.3976 rad/s (23.98 A): the two halves of Table 1
 * describe different motors. */
void agv_motor_params_paper(agv_motor_params_t *p);
/* Datasheet-consistent 24 V, 24:1 motor at the output shaft, derived from
 * the datasheet rows: R = Vs / I_stall, Kt = T_stall / I_stall,
 * Ke = (Vs - R I_noload) / Wmax, b = Kt I_noload / Wmax; L = 0.5 mH and
 * J = 0.0576 kg m^2 are assumptions. Reproduces 13.09 rad/s and 1.68 A at no
 * load, 136.6 A and 174.3 N m at stall; DC gain = Wmax / Vs, so Eq 22 is its
 * exact static inverse. */
void agv_motor_params_default(agv_motor_params_t *p);
/* Both are the motor of the parameter table's preset (include/agv/params.h,
 * whose `default` column derives R, Kt, Ke, b from the datasheet rows). */

/* The controller's motor model from a parameter set. */
void agv_motor_params_from(const agv_params_t *params, agv_motor_params_t *p);
/* Wheel `wheel` (0..3)'s motor model: each of R, L, Kt, Ke, J, b from the
 * wheel's own row where set (non-zero), else the common row (supply and
 * no-load speed are common). */
void agv_motor_params_of_wheel(const agv_params_t *params, int wheel, agv_motor_params_t *p);

/* 0 if all fields are finite, R, L, J, Kt, Ke > 0 and b >= 0; else -EINVAL.
 * The steady-state helpers below assume parameters that pass this check. */
int agv_motor_params_validate(const agv_motor_params_t *p);

/* The continuous model as state-space matrices, x = [w, i]:
 *   dx/dt = A x + b_voltage V + b_load T_load
 * A = [[-b/J, Kt/J], [-Ke/L, -R/L]], b_voltage = [0, 1/L], b_load = [-1/J, 0]. */
typedef struct {
    float a[2][2];
    float b_voltage[2];
    float b_load[2];
} agv_motor_state_matrix_t;

/* The matrices of motor p with J = inertia_kg_m2 + extra_inertia_kg_m2 (a
 * load inertia reflected to the shaft; 0 for the bare motor). Assumes p
 * passes agv_motor_params_validate and extra_inertia_kg_m2 >= 0. */
void agv_motor_state_matrix(const agv_motor_params_t *p, float extra_inertia_kg_m2,
                            agv_motor_state_matrix_t *m);

/* Static inverse: voltage that holds speed w against load T. */
float agv_motor_steady_voltage(const agv_motor_params_t *p, float speed_rad_s,
                               float load_torque_nm);
/* The model's analysis (derivative, DC gain, steady state, torque) is the
 * tests' reference, in tests/unit/support/motor_ref.h: the firmware needs
 * only the matrices above and the static inverse. */

#endif /* AGV_MOTOR_MODEL_H */
