/*
 * The motor model's analysis for the tests: its state, derivative, DC gain,
 * steady state and torque (agv/motor_model.h, Eq 15-21). The firmware needs
 * only the state matrices and the static inverse; these are the reference
 * the tests compare them with (docs/model.md, Eq 15-21). Not part of the
 * firmware. Header-only, like motor_zoh.h.
 */
#ifndef AGV_TEST_MOTOR_REF_H
#define AGV_TEST_MOTOR_REF_H

#include "agv/motor_model.h"

typedef struct {
    float speed_rad_s;
    float current_a;
} agv_motor_state_t;

/* Continuous-time derivative of J dw/dt = Kt i - b w - T, L di/dt = V - R i - Ke w. */
static inline agv_motor_state_t agv_motor_derivative(const agv_motor_params_t *p,
                                                     agv_motor_state_t x, float voltage_v,
                                                     float load_torque_nm)
{
    agv_motor_state_t d;
    d.speed_rad_s = (p->torque_const_nm_a * x.current_a - p->viscous_nm_s_rad * x.speed_rad_s -
                     load_torque_nm) /
                    p->inertia_kg_m2;
    d.current_a =
        (voltage_v - p->resistance_ohm * x.current_a - p->back_emf_v_s_rad * x.speed_rad_s) /
        p->inductance_h;
    return d;
}

/* Steady-state speed per volt at no load: Kt / (b R + Kt Ke) [rad/s/V]. */
static inline float agv_motor_dc_gain(const agv_motor_params_t *p)
{
    return p->torque_const_nm_a /
           (p->viscous_nm_s_rad * p->resistance_ohm + p->torque_const_nm_a * p->back_emf_v_s_rad);
}

/* Steady state at voltage V and load T: 0 = Kt i - b w - T, 0 = V - R i - Ke w. */
static inline agv_motor_state_t agv_motor_steady_state(const agv_motor_params_t *p,
                                                       float voltage_v, float load_torque_nm)
{
    agv_motor_state_t x;
    x.speed_rad_s = (p->torque_const_nm_a * voltage_v - p->resistance_ohm * load_torque_nm) /
                    (p->viscous_nm_s_rad * p->resistance_ohm +
                     p->torque_const_nm_a * p->back_emf_v_s_rad);
    x.current_a = (p->viscous_nm_s_rad * x.speed_rad_s + load_torque_nm) / p->torque_const_nm_a;
    return x;
}

/* Shaft torque Kt i [N m]. */
static inline float agv_motor_torque(const agv_motor_params_t *p, float current_a)
{
    return p->torque_const_nm_a * current_a;
}

#endif /* AGV_TEST_MOTOR_REF_H */
