/*
 * Brushed DC motor model (paper Eq 15-21): parameter presets, the
 * state-space matrices, steady state and its static inverse.
 */
#include "agv/motor_model.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>

void agv_motor_params_paper(agv_motor_params_t *p)
{
    if (p == NULL) {
        return;
    }
    /* Table 1 electrical/mechanical rows (K = Kt = Ke). This is the textbook
     * DC-motor-speed example, not the datasheet motor of the same table:
     * its DC gain is K / (b R + K^2) = 0.0999 rad/s/V, so 24 V gives only
     * 2.3976 rad/s (23.98 A), far from the 13.09 rad/s no-load speed of the
     * datasheet rows kept below for Eq 22. */
    p->resistance_ohm = 1.0f;
    p->inductance_h = 0.5f;
    p->torque_const_nm_a = 0.01f;
    p->back_emf_v_s_rad = 0.01f;
    p->inertia_kg_m2 = 0.01f;
    p->viscous_nm_s_rad = 0.1f;
    p->supply_v = 24.0f;
    p->no_load_speed_rad_s = 13.09f; /* datasheet row, 125 rpm at the wheel */
}

void agv_motor_params_default(agv_motor_params_t *p)
{
    if (p == NULL) {
        return;
    }
    /* Datasheet rows of Table 1 (24 V, 24:1), referred to the output shaft. */
    const float vs_v = 24.0f;
    const float stall_current_a = 136.6f;
    const float stall_torque_nm = 174.3f;
    const float no_load_current_a = 1.68f;
    const float no_load_speed_rad_s = 13.09f;

    /* Stall (w = 0): all of Vs drops across R and Kt converts the current. */
    const float r_ohm = vs_v / stall_current_a;
    const float kt_nm_a = stall_torque_nm / stall_current_a;
    /* No load: the back-EMF takes what R leaves, and the no-load current
     * only covers viscous loss. Kt / Ke = 0.70 is the gear efficiency. */
    const float ke_v_s_rad = (vs_v - r_ohm * no_load_current_a) / no_load_speed_rad_s;
    const float b_nm_s_rad = kt_nm_a * no_load_current_a / no_load_speed_rad_s;

    p->resistance_ohm = r_ohm;
    p->inductance_h = 0.5e-3f;    /* not on the datasheet: assumed */
    p->torque_const_nm_a = kt_nm_a;
    p->back_emf_v_s_rad = ke_v_s_rad;
    p->inertia_kg_m2 = 0.0576f;   /* reflected rotor, assumed */
    p->viscous_nm_s_rad = b_nm_s_rad;
    p->supply_v = vs_v;
    p->no_load_speed_rad_s = no_load_speed_rad_s;
}

int agv_motor_params_validate(const agv_motor_params_t *p)
{
    if (p == NULL) {
        return -EINVAL;
    }
    const float v[] = {p->resistance_ohm, p->inductance_h, p->torque_const_nm_a,
                       p->back_emf_v_s_rad, p->inertia_kg_m2, p->viscous_nm_s_rad,
                       p->supply_v, p->no_load_speed_rad_s};
    for (size_t k = 0; k < sizeof v / sizeof v[0]; ++k) {
        if (!isfinite(v[k])) {
            return -EINVAL;
        }
    }
    if (!(p->resistance_ohm > 0.0f) || !(p->inductance_h > 0.0f) ||
        !(p->torque_const_nm_a > 0.0f) || !(p->back_emf_v_s_rad > 0.0f) ||
        !(p->inertia_kg_m2 > 0.0f) || !(p->viscous_nm_s_rad >= 0.0f)) {
        return -EINVAL;
    }
    return 0;
}

void agv_motor_state_matrix(const agv_motor_params_t *p, float extra_inertia_kg_m2,
                            agv_motor_state_matrix_t *m)
{
    const float inv_j = 1.0f / (p->inertia_kg_m2 + extra_inertia_kg_m2);
    const float inv_l = 1.0f / p->inductance_h;
    m->a[0][0] = -p->viscous_nm_s_rad * inv_j;
    m->a[0][1] = p->torque_const_nm_a * inv_j;
    m->a[1][0] = -p->back_emf_v_s_rad * inv_l;
    m->a[1][1] = -p->resistance_ohm * inv_l;
    m->b_voltage[0] = 0.0f;
    m->b_voltage[1] = inv_l;
    m->b_load[0] = -inv_j;
    m->b_load[1] = 0.0f;
}

agv_motor_state_t agv_motor_derivative(const agv_motor_params_t *p,
                                       agv_motor_state_t x, float voltage_v,
                                       float load_torque_nm)
{
    agv_motor_state_t d;
    d.speed_rad_s = (p->torque_const_nm_a * x.current_a -
                     p->viscous_nm_s_rad * x.speed_rad_s - load_torque_nm) /
                    p->inertia_kg_m2;
    d.current_a = (voltage_v - p->resistance_ohm * x.current_a -
                   p->back_emf_v_s_rad * x.speed_rad_s) /
                  p->inductance_h;
    return d;
}

float agv_motor_dc_gain(const agv_motor_params_t *p)
{
    return p->torque_const_nm_a /
           (p->viscous_nm_s_rad * p->resistance_ohm +
            p->torque_const_nm_a * p->back_emf_v_s_rad);
}

agv_motor_state_t agv_motor_steady_state(const agv_motor_params_t *p,
                                         float voltage_v, float load_torque_nm)
{
    /* From 0 = Kt i - b w - T and 0 = V - R i - Ke w. */
    agv_motor_state_t x;
    x.speed_rad_s = (p->torque_const_nm_a * voltage_v - p->resistance_ohm * load_torque_nm) /
                    (p->viscous_nm_s_rad * p->resistance_ohm +
                     p->torque_const_nm_a * p->back_emf_v_s_rad);
    x.current_a = (p->viscous_nm_s_rad * x.speed_rad_s + load_torque_nm) /
                  p->torque_const_nm_a;
    return x;
}

float agv_motor_steady_voltage(const agv_motor_params_t *p, float speed_rad_s,
                               float load_torque_nm)
{
    /* Current that balances viscous loss plus load, then Ohm plus back-EMF. */
    const float i_a = (p->viscous_nm_s_rad * speed_rad_s + load_torque_nm) /
                      p->torque_const_nm_a;
    return p->resistance_ohm * i_a + p->back_emf_v_s_rad * speed_rad_s;
}

float agv_motor_torque(const agv_motor_params_t *p, float current_a)
{
    return p->torque_const_nm_a * current_a;
}
