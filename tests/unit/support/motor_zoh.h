/*
 * The exact zero-order-hold discretisation of the motor model
 * (agv/motor_model.h) for the tests: a reference plant stepped at the
 * control period. Not part of the firmware.
 *
 * Header-only, functions not inlined, so that callers see the state written
 * through a pointer (as with a function of another file).
 */
#ifndef AGV_TEST_MOTOR_ZOH_H
#define AGV_TEST_MOTOR_ZOH_H

#include <errno.h>
#include <math.h>
#include <stddef.h>

#include "agv/matrix_exp.h"
#include "agv/motor_model.h"
#include "support/motor_ref.h"

#define AGV_TEST_OUT_OF_LINE static __attribute__((noinline, unused))

/* x[k+1] = Ad x[k] + Bv V + Bl T_load, x = [w, i]. */
typedef struct {
    float ad[2][2];
    float b_voltage[2];
    float b_load[2];
    float dt_s;
} agv_motor_zoh_t;

/* Exact ZOH of the continuous model for sample time dt_s (V and T_load held
 * over the interval): [Ad, Bd] is the top of exp([[A, B], [0, 0]] dt),
 * computed in float by scaling and squaring (||M dt|| / 2^s < 0.5, at most
 * 40 squarings) with a 10-term Taylor series. Returns 0, or -EINVAL (zoh left
 * untouched) for parameters failing agv_motor_params_validate, dt <= 0 or
 * non-finite, or a non-finite result. */
AGV_TEST_OUT_OF_LINE int agv_motor_zoh_init(agv_motor_zoh_t *zoh, const agv_motor_params_t *p,
                                             float dt_s)
{
    if (zoh == NULL || agv_motor_params_validate(p) != 0 || !isfinite(dt_s) ||
        !(dt_s > 0.0f)) {
        return -EINVAL;
    }

    /* Augmented system M = [[A, B], [0, 0]]: states (w, i), held inputs
     * (V, T_load); exp(M dt) = [[Ad, Bd], [0, I]]. */
    agv_motor_state_matrix_t s;
    agv_motor_state_matrix(p, 0.0f, &s);
    const agv_mat4_t m = {{
        {s.a[0][0], s.a[0][1], s.b_voltage[0], s.b_load[0]},
        {s.a[1][0], s.a[1][1], s.b_voltage[1], s.b_load[1]},
        {0.0f, 0.0f, 0.0f, 0.0f},
        {0.0f, 0.0f, 0.0f, 0.0f},
    }};
    agv_mat4_t e;
    if (agv_mat4_exp(&m, dt_s, &e) != 0) {
        return -EINVAL;
    }

    /* Top row block of exp: [Ad, Bd]; Bd columns are voltage and load. */
    for (int r = 0; r < 2; ++r) {
        zoh->ad[r][0] = e.m[r][0];
        zoh->ad[r][1] = e.m[r][1];
        zoh->b_voltage[r] = e.m[r][2];
        zoh->b_load[r] = e.m[r][3];
    }
    zoh->dt_s = dt_s;
    return 0;
}

AGV_TEST_OUT_OF_LINE void agv_motor_zoh_step(const agv_motor_zoh_t *zoh, agv_motor_state_t *x,
                                              float voltage_v, float load_torque_nm)
{
    const float w = x->speed_rad_s;
    const float i = x->current_a;
    x->speed_rad_s = zoh->ad[0][0] * w + zoh->ad[0][1] * i +
                     zoh->b_voltage[0] * voltage_v + zoh->b_load[0] * load_torque_nm;
    x->current_a = zoh->ad[1][0] * w + zoh->ad[1][1] * i +
                   zoh->b_voltage[1] * voltage_v + zoh->b_load[1] * load_torque_nm;
}

#endif /* AGV_TEST_MOTOR_ZOH_H */
