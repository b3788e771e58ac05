/* The mismatched plant of the identification criteria (ident.h). */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "ident.h"

#include "common/rng.h"

void plant_spec_default(plant_spec_t *ps)
{
    memset(ps, 0, sizeof *ps);
    ps->seed = 1;
    ps->spread = 0.25;
    ps->tied = true;
    ps->reversed = 2; /* W3 */
    ps->encoder_reversed = -1;
    /* The drive train's Coulomb friction: the preset has none (its b takes
     * the whole no-load loss); 0.5 N m is a quarter of that loss at 13 rad/s. */
    ps->coulomb_nm = 0.5;
    ps->noise_a = 0.05;
    ps->supply_r_ohm = 0.02;   /* 1.4 V sag at 70 A: the bus ripples with the load */
    ps->supply_noise_v = 0.02; /* supply sensor */
    ps->noise_seed = 7;
}

/* Factor for parameter q of motor k: a draw in [1 - s, 1 + s], or a corner
 * of the box (the bits of k and q choose the sign; every motor differs). */
static double factor(const plant_spec_t *ps, sim_rng_t *rng, int k, int q)
{
    static const int8_t corner[AGV_WHEEL_COUNT][AGV_IDV_COUNT] = {
        {1, -1, 1, -1, 1, -1, 1},
        {-1, 1, -1, 1, -1, 1, -1},
        {1, 1, -1, -1, 1, 1, -1},
        {-1, -1, 1, 1, -1, -1, 1},
    };
    if (ps->corners) {
        return 1.0 + ps->spread * (double)corner[k][q];
    }
    if (ps->seed == 0) {
        return 1.0;
    }
    return 1.0 + ps->spread * (2.0 * sim_rng_uniform(rng) - 1.0);
}

int make_ident_plant(const plant_spec_t *ps, sim_plant_t *pl)
{
    sim_plant_params_t pp;
    if (sim_plant_params_from_preset(&pp, SIM_PRESET_DEFAULT) != 0) {
        return -EINVAL;
    }
    sim_rng_t rng;
    sim_rng_seed(&rng, ps->seed);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        sim_motor_params_t *m = &pp.motor[k];
        const double fr = factor(ps, &rng, k, 0), fl = factor(ps, &rng, k, 1);
        const double fke = factor(ps, &rng, k, 2), fkt_free = factor(ps, &rng, k, 3);
        const double fj = factor(ps, &rng, k, 4), fb = factor(ps, &rng, k, 5);
        const double ftc = factor(ps, &rng, k, 6);
        m->resistance_ohm *= fr;
        m->inductance_h *= fl;
        m->back_emf_v_s_rad *= fke;
        m->torque_const_nm_a *= ps->tied ? fke : fkt_free;
        m->inertia_kg_m2 *= fj;
        m->viscous_nm_s_rad *= fb;
        m->coulomb_nm = ps->coulomb_nm * ftc;
        pp.motor_reversed[k] = k == ps->reversed;
        pp.encoder_polarity[k] = k == ps->encoder_reversed ? -1 : 1;
    }
    pp.current_noise_sigma_a = ps->noise_a;
    pp.supply_resistance_ohm = ps->supply_r_ohm;
    pp.supply_noise_sigma_v = ps->supply_noise_v;
    pp.seed = ps->noise_seed;
    if (sim_plant_init(pl, &pp) != 0) {
        return -EINVAL;
    }
    sim_plant_set_support(pl, SIM_JACK_STAND);
    return 0;
}

void plant_truth_values(const sim_plant_t *pl, int k, double v[AGV_IDV_COUNT])
{
    const sim_motor_params_t *m = &pl->p.motor[k];
    v[AGV_IDV_R] = m->resistance_ohm;
    v[AGV_IDV_L] = m->inductance_h;
    v[AGV_IDV_KE] = m->back_emf_v_s_rad;
    v[AGV_IDV_KT] = m->torque_const_nm_a;
    v[AGV_IDV_J] = sim_plant_wheel_inertia_kg_m2(pl, (unsigned)k);
    v[AGV_IDV_B] = m->viscous_nm_s_rad + pl->p.jack_bearing_nm_s_rad;
    v[AGV_IDV_TC] = m->coulomb_nm;
}
