/*
 * Injected plant faults and their time windows (see plant.h).
 */
#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "plant/plant_internal.h"

/* ---- time windows -------------------------------------------------------------------- */

/* A window covers the interval (start, end]: a value "at t" describes the
 * interval that ends at t (a sub-step ending at t, a sample taken at t). */
bool plant_in_window(int64_t t_ns, int64_t start_ns, int64_t end_ns)
{
    return t_ns > start_ns && t_ns <= end_ns;
}

double plant_source_at(const sim_plant_t *pl, int64_t t_ns)
{
    const sim_plant_faults_t *f = &pl->faults;
    return plant_in_window(t_ns, f->sag_start_ns, f->sag_end_ns) ? f->sag_supply_v : pl->p.supply_v;
}

static int64_t duration_ns(double duration_s)
{
    if (isnan(duration_s) || duration_s <= 0.0) {
        return 0;
    }
    if (duration_s > 9.0e9) { /* beyond ~285 years: until cleared */
        return -1;
    }
    return (int64_t)llround(duration_s * 1e9);
}

/* ---- faults ------------------------------------------------------------------------------ */

void sim_plant_fault_encoder_dead(sim_plant_t *plant, unsigned wheel, bool dead)
{
    if (plant != NULL && wheel < AGV_WHEEL_COUNT) {
        plant->faults.encoder_dead[wheel] = dead;
    }
}

void sim_plant_fault_motor_stall(sim_plant_t *plant, unsigned wheel, bool stalled)
{
    if (plant != NULL && wheel < AGV_WHEEL_COUNT) {
        plant->faults.motor_stalled[wheel] = stalled;
        if (stalled) {
            plant->w_rad_s[wheel] = 0.0; /* locked now: the rotor's energy is lost */
        }
    }
}

void sim_plant_fault_current_spike(sim_plant_t *plant, unsigned wheel, double spike_a,
                                   double duration_s)
{
    if (plant == NULL || wheel >= AGV_WHEEL_COUNT || !plant_finite(spike_a)) {
        return;
    }
    const int64_t d = duration_ns(duration_s);
    plant->faults.current_spike_a[wheel] = spike_a;
    plant->faults.current_spike_start_ns[wheel] = plant->time_ns;
    plant->faults.current_spike_end_ns[wheel] = d < 0 ? INT64_MAX : plant->time_ns + d;
}

void sim_plant_fault_supply_sag(sim_plant_t *plant, double supply_v, double duration_s)
{
    if (plant == NULL || !plant_nonneg(supply_v)) {
        return;
    }
    const int64_t d = duration_ns(duration_s);
    plant->faults.sag_supply_v = supply_v;
    plant->faults.sag_start_ns = plant->time_ns;
    plant->faults.sag_end_ns = d < 0 ? INT64_MAX : plant->time_ns + d;
}

void sim_plant_fault_encoder_glitch(sim_plant_t *plant, unsigned wheel, int32_t counts)
{
    if (plant != NULL && wheel < AGV_WHEEL_COUNT) {
        plant->faults.encoder_glitch_counts[wheel] += counts;
    }
}

void sim_plant_fault_encoder_jitter(sim_plant_t *plant, unsigned wheel, uint32_t counts)
{
    if (plant != NULL && wheel < AGV_WHEEL_COUNT) {
        plant->faults.encoder_jitter_counts[wheel] = counts;
    }
}

void sim_plant_fault_clear_all(sim_plant_t *plant)
{
    if (plant == NULL) {
        return;
    }
    /* All-zero windows (0, 0] are empty: no spike, no sag. */
    memset(&plant->faults, 0, sizeof plant->faults);
}
