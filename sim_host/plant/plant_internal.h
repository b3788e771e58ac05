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

/* params.c: the constants derived from the parameters at init. */
void plant_derive(sim_plant_t *pl);

/* faults.c: a window covers the interval (start, end]: a value "at t"
 * describes the interval that ends at t (a sub-step ending at t, a sample
 * taken at t). */
bool plant_in_window(int64_t t_ns, int64_t start_ns, int64_t end_ns);
/* The source voltage at t, supply sag included. */
double plant_source_at(const sim_plant_t *pl, int64_t t_ns);

/* dynamics.c: the outputs of the present state (no integration). */
void plant_present_outputs(const sim_plant_t *pl, plant_outputs_t *out);

#endif /* SIM_PLANT_INTERNAL_H */
