/*
 * Brushed DC motor model (paper Eq 15-21): parameter presets, the
 * state-space matrices, steady state and its static inverse.
 */
#include "agv/motor_model.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>

void agv_motor_params_from(const agv_params_t *params, agv_motor_params_t *p)
{
    *p = (agv_motor_params_t){
        .resistance_ohm = params->motor_r_ohm,
        .inductance_h = params->motor_l_h,
        .torque_const_nm_a = params->motor_kt_nm_a,
        .back_emf_v_s_rad = params->motor_ke_v_s_rad,
        .inertia_kg_m2 = params->motor_j_kg_m2,
        .viscous_nm_s_rad = params->motor_b_nm_s_rad,
        .supply_v = params->supply_nominal_v,
        .no_load_speed_rad_s = params->wheel_no_load_rad_s,
    };
}

void agv_motor_params_of_wheel(const agv_params_t *params, int wheel, agv_motor_params_t *p)
{
    agv_motor_params_from(params, p);
    p->resistance_ohm = agv_param_wheel(params, AGV_WP_MOTOR_R, wheel);
    p->inductance_h = agv_param_wheel(params, AGV_WP_MOTOR_L, wheel);
    p->torque_const_nm_a = agv_param_wheel(params, AGV_WP_MOTOR_KT, wheel);
    p->back_emf_v_s_rad = agv_param_wheel(params, AGV_WP_MOTOR_KE, wheel);
    p->inertia_kg_m2 = agv_param_wheel(params, AGV_WP_MOTOR_J, wheel);
    p->viscous_nm_s_rad = agv_param_wheel(params, AGV_WP_MOTOR_B, wheel);
}

/* The presets' motors are the parameter table's: one source for both. */
static void motor_of_preset(agv_motor_params_t *p, agv_preset_t preset)
{
    if (p == NULL) {
        return;
    }
    agv_params_t params;
    agv_params_load_preset(&params, preset);
    agv_motor_params_from(&params, p);
}

void agv_motor_params_paper(agv_motor_params_t *p) { motor_of_preset(p, AGV_PRESET_PAPER); }

void agv_motor_params_default(agv_motor_params_t *p) { motor_of_preset(p, AGV_PRESET_DEFAULT); }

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

float agv_motor_steady_voltage(const agv_motor_params_t *p, float speed_rad_s,
                               float load_torque_nm)
{
    /* Current that balances viscous loss plus load, then Ohm plus back-EMF. */
    const float i_a = (p->viscous_nm_s_rad * speed_rad_s + load_torque_nm) /
                      p->torque_const_nm_a;
    return p->resistance_ohm * i_a + p->back_emf_v_s_rad * speed_rad_s;
}

