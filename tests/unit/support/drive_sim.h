/*
 * Four independent brushed DC wheel drives for the identification tests
 * (test_motor_ident.c, test_node_ident.c), written from the model
 *   J w' = Kt i - b w - Tc tanh(w / 0.05),  L i' = V - R i - Ke w,  theta' = w
 * and integrated in double precision by classic RK4 at dt / 20 (the
 * fastest mode of these drives is about 1 ms). Ideal bridges on a 24 V
 * source; an open bridge holds i = 0 (the back-EMF stays below the
 * supply); encoder counters floor(theta / rad_per_count); no noise. A drive
 * may have its leads swapped (it sees -V, its current reads -i). The
 * current readings are the value at the end of the period, or (mean_adc)
 * its mean over the period, as the board's ADC reports it.
 */
#ifndef AGV_TEST_DRIVE_SIM_H
#define AGV_TEST_DRIVE_SIM_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/params.h"
#include "agv/wheels.h"

typedef struct {
    double r, l, kt, ke, j, b, tc; /* j: motor + wheel */
    bool swapped;
    double w, i, th;
    double q_as, q_dt_s; /* the integral of i over the last step, and its length */
} drive_t;

typedef struct {
    drive_t d[AGV_WHEEL_COUNT];
    double rad_per_count;
    double supply_v;
    uint32_t counter_mask;
    bool mean_adc; /* currents read as the mean over the last period */
} drive_rig_t;

/* Four different drives around the motor of p (factors up to +-20 %, the
 * prior's Kt/Ke kept), Coulomb friction about 0.4 N m, W2's leads swapped. */
void drive_rig_init(drive_rig_t *rg, const agv_params_t *p);
/* dx/dt of one drive. */
void drive_deriv(const drive_t *d, double w, double i, double v, double *dw, double *di);
/* One period of dt_s at terminal voltage v (RK4 in 20 steps). */
void drive_step(drive_t *d, double v, double dt_s);
/* Sensor readings: raw counters (masked to the counter width), currents. */
void drive_rig_read(const drive_rig_t *rg, uint32_t counts[AGV_WHEEL_COUNT],
                    float current_a[AGV_WHEEL_COUNT]);
/* Bridge k driven at duty (hardware sign) or open, for one period. */
void drive_rig_apply(drive_rig_t *rg, int k, bool drive, float duty, double dt_s);

#endif
