/*
 * The plant's sensors: encoder counters, current and supply ADC with noise
 * and quantisation, latched at the end of every step (see plant.h).
 */
#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "plant/plant_internal.h"

/* ---- sensors ---------------------------------------------------------------------------- */

static double quantise(double x, double lsb, double full_scale)
{
    if (lsb > 0.0) {
        x = floor(x / lsb + 0.5) * lsb;
    }
    if (full_scale > 0.0) {
        x = x > -full_scale ? x : -full_scale; /* fmin(fmax(..)), NaN to -full_scale too */
        x = x < full_scale ? x : full_scale;
    }
    return x;
}


void sim_plant_sample_sensors(sim_plant_t *plant)
{
    if (plant == NULL) {
        return;
    }
    const sim_plant_params_t *p = &plant->p;
    sim_plant_faults_t *fl = &plant->faults;
    const uint64_t mask = p->counter_bits == 16 ? 0xFFFFull : 0xFFFFFFFFull;

    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        if (!fl->encoder_dead[k]) {
            double c = floor((double)p->encoder_polarity[k] * plant->phi_rad[k] /
                             plant->rad_per_count);
            /* Beyond +-2^62 counts the angle is meaningless; keep the cast defined. */
            c = c > -4.6e18 ? c : -4.6e18; /* NaN too */
            c = c < 4.6e18 ? c : 4.6e18;
            int64_t n = (int64_t)c + (int64_t)p->encoder_offset[k] + fl->encoder_glitch_counts[k];
            if (fl->encoder_jitter_counts[k] > 0) {
                const uint64_t span = 2ull * fl->encoder_jitter_counts[k] + 1ull;
                n += (int64_t)(sim_rng_next(&plant->rng) % span) - (int64_t)fl->encoder_jitter_counts[k];
            }
            plant->sensors.encoder_counts[k] = (uint32_t)((uint64_t)n & mask);
        }
        double i = p->motor_reversed[k] ? -plant->i_a[k] : plant->i_a[k]; /* at the bridge */
        if (p->current_noise_sigma_a > 0.0) {
            i += p->current_noise_sigma_a * sim_rng_gauss(&plant->rng);
        }
        if (plant_in_window(plant->time_ns, fl->current_spike_start_ns[k], fl->current_spike_end_ns[k])) {
            i += fl->current_spike_a[k];
        }
        plant->sensors.current_a[k] = quantise(i, p->current_lsb_a, p->current_full_scale_a);
    }
    double vs = plant_bus_voltage(plant);
    if (p->supply_noise_sigma_v > 0.0) {
        vs += p->supply_noise_sigma_v * sim_rng_gauss(&plant->rng);
    }
    plant->sensors.supply_v = quantise(vs, p->supply_lsb_v, 0.0);
}


/* ---- sensors (latched) ------------------------------------------------------------------ */

const sim_plant_sensors_t *sim_plant_sensors(const sim_plant_t *plant)
{
    return plant != NULL ? &plant->sensors : NULL;
}

void sim_plant_read_encoders(const sim_plant_t *plant, uint32_t counts[AGV_WHEEL_COUNT])
{
    if (plant != NULL && counts != NULL) {
        memcpy(counts, plant->sensors.encoder_counts, sizeof plant->sensors.encoder_counts);
    }
}

void sim_plant_read_currents(const sim_plant_t *plant, double current_a[AGV_WHEEL_COUNT])
{
    if (plant != NULL && current_a != NULL) {
        memcpy(current_a, plant->sensors.current_a, sizeof plant->sensors.current_a);
    }
}

double sim_plant_read_supply(const sim_plant_t *plant)
{
    return plant != NULL ? plant->sensors.supply_v : (double)NAN;
}

double sim_plant_rad_per_count(const sim_plant_t *plant)
{
    return plant != NULL ? plant->rad_per_count : (double)NAN;
}

