/*
 * What the plant's files share (the .c files of sim_host/plant); not an
 * interface.
 */
#ifndef SIM_PLANT_INTERNAL_H
#define SIM_PLANT_INTERNAL_H

#include <stdbool.h>
#include <stdint.h>

#include "plant/plant.h"

#include <math.h>

#define PLANT_PI 3.14159265358979323846

/* Argument checks shared by the setters and the parameter validation. */
static inline bool plant_finite(double v) { return isfinite(v); }
static inline bool plant_positive(double v) { return isfinite(v) && v > 0.0; }
static inline bool plant_nonneg(double v) { return isfinite(v) && v >= 0.0; }

/* Per-evaluation outputs of plant_rhs(), used for the truth snapshot and the
 * supply sensor. */
typedef struct {
    double v_term[AGV_WHEEL_COUNT];
    double bus_v;
    double supply_a;
    double g[AGV_WHEEL_COUNT];
    double slip[AGV_WHEEL_COUNT];
    double roll[AGV_WHEEL_COUNT];
    double q_world[3]; /* generalised force: FX, FY, Mz */
    double f_body[2];
} plant_outputs_t;

/* The electrical mode of one motor over a sub-step. */
typedef enum {
    E_DRIVE = 0, /* V = duty V_bus */
    E_SHORT = 1, /* V = 0 (brake) */
    E_DIODE = 2, /* V = -sgn (V_bus + 2 V_d): freewheel diodes conduct */
    E_OPEN = 3   /* i held at 0 */
} plant_elec_mode_t;

/* Discrete state frozen over one sub-step (both integrators). */
typedef struct {
    double source_v;
    plant_elec_mode_t emode[AGV_WHEEL_COUNT];
    double sgn[AGV_WHEEL_COUNT];        /* E_DIODE: sign the current keeps */
    double bus_gain[AGV_WHEEL_COUNT];   /* c_i = dV_i/dV_bus */
    double bus_draw[AGV_WHEEL_COUNT];   /* u_i = dI_supply/di_i */
    bool stalled[AGV_WHEEL_COUNT];
    bool ground;
} plant_ctx_t;

/* dynamics.c: each motor's electrical mode for the coming sub-step from the
 * present state. */
void plant_build_ctx(const sim_plant_t *pl, double source_v, plant_ctx_t *c);
/* The bus voltage V_source - R_s I_supply of the present state (what
 * plant_rhs() computes, without the rest). */
double plant_bus_voltage(const sim_plant_t *pl);
/* The discrete constraints after a sub-step: a stalled rotor stays at 0, an
 * open bridge carries no current, a conducting diode stops at zero current,
 * the jack stand holds the body. */
void plant_apply_constraints(sim_plant_t *pl, const plant_ctx_t *c);

/* dynamics_fast.c: one sub-step of length h of the fast integrator (ROS4,
 * body frame) with the modes of c. Returns its error estimate over the
 * tolerances (> 1: too large; the caller repeats the interval in halves). */
double plant_substep_fast(sim_plant_t *pl, double h, const plant_ctx_t *c);

/* friction.c: the Stribeck factor S(W) of the rolling resistance
 * (tau_roll = F_c S(W) tanh(W / w_s)) and dS/dW in *ds_dw. 1 (and 0) when
 * static_ratio is 1. */
double plant_stribeck_factor(const sim_plant_t *pl, double w, double *ds_dw);

/* params.c: the constants derived from the parameters at init. */
void plant_derive(sim_plant_t *pl);

/* faults.c: a window covers the interval (start, end]: a value "at t"
 * describes the interval that ends at t (a sub-step ending at t, a sample
 * taken at t). */
bool plant_in_window(int64_t t_ns, int64_t start_ns, int64_t end_ns);
/* The source voltage at t, supply sag included. */
double plant_source_at(const sim_plant_t *pl, int64_t t_ns);

/* sensors.c: latches the sensors at the present time; with SIM_ADC_MEAN
 * and t0_ns before it, the currents and the supply as the means over the
 * tick (t0_ns, time_ns] of the integrals in adc_q and adc_s. */
void plant_latch_sensors(sim_plant_t *pl, int64_t t0_ns);
/* sensors.c: starts the ADC's averaging window at the present time (the
 * integrals back to 0). */
void plant_adc_window_start(sim_plant_t *pl);

/* dynamics.c: the outputs of the present state (no integration). */
void plant_present_outputs(const sim_plant_t *pl, plant_outputs_t *out);

#endif /* SIM_PLANT_INTERNAL_H */
