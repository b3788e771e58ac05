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


/* The fraction of the tick (t0, t1] that the window (start, end] covers. */
static double window_fraction(int64_t t0, int64_t t1, int64_t start, int64_t end)
{
    const int64_t lo = start > t0 ? start : t0;
    const int64_t hi = end < t1 ? end : t1;
    return hi > lo ? (double)(hi - lo) / (double)(t1 - t0) : 0.0;
}

void plant_latch_sensors(sim_plant_t *plant, int64_t t0_ns)
{
    const sim_plant_params_t *p = &plant->p;
    sim_plant_faults_t *fl = &plant->faults;
    const uint64_t mask = p->counter_bits == 16 ? 0xFFFFull : 0xFFFFFFFFull;
    /* SIM_ADC_MEAN over a tick: the means of its integrals; else (and for
     * a latch outside a step) the values at this instant. */
    const int64_t t1_ns = plant->time_ns;
    const bool mean = p->adc_model == SIM_ADC_MEAN && t1_ns > t0_ns;
    const double inv_dt = mean ? 1.0 / ((double)(t1_ns - t0_ns) * 1e-9) : 0.0;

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
        const double ik = mean ? plant->adc_q[k] * inv_dt : plant->i_a[k];
        double i = p->motor_reversed[k] ? -ik : ik; /* at the bridge */
        if (p->current_noise_sigma_a > 0.0) {
            i += p->current_noise_sigma_a * sim_rng_gauss(&plant->rng);
        }
        if (mean) {
            /* The samples the spike covers, of the tick's (its duty in the mean). */
            i += fl->current_spike_a[k] * window_fraction(t0_ns, t1_ns, fl->current_spike_start_ns[k],
                                                          fl->current_spike_end_ns[k]);
        } else if (plant_in_window(plant->time_ns, fl->current_spike_start_ns[k], fl->current_spike_end_ns[k])) {
            i += fl->current_spike_a[k];
        }
        plant->sensors.current_a[k] = quantise(i, p->current_lsb_a, p->current_full_scale_a);
    }
    double vs;
    if (mean) {
        vs = plant->adc_s * inv_dt;
    } else if (p->adc_model == SIM_ADC_MEAN && p->adc_supply_rc_s > 0.0) {
        vs = plant->adc_rc_v; /* the RC's output now */
    } else {
        vs = plant_bus_voltage(plant);
    }
    if (p->supply_noise_sigma_v > 0.0) {
        vs += p->supply_noise_sigma_v * sim_rng_gauss(&plant->rng);
    }
    plant->sensors.supply_v = quantise(vs, p->supply_lsb_v, 0.0);
}

void plant_adc_window_start(sim_plant_t *pl)
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        pl->adc_q[k] = 0.0;
    }
    pl->adc_s = 0.0;
    pl->adc_t0_ns = pl->time_ns;
}

void sim_plant_sample_sensors(sim_plant_t *plant)
{
    if (plant != NULL) {
        plant_latch_sensors(plant, plant->time_ns);
    }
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

