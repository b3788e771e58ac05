/*
 * The plant's parameters: presets, validation and the constants derived at
 * init (see plant.h).
 */
#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "plant/plant_internal.h"

#include "agv/params.h"

/* ---- parameters -------------------------------------------------------------------- */

/* Plant-only constants (the controller has no such parameter). */
#define BODY_YAW_INERTIA_KG_M2 9.417 /* I_b: a 0.8 x 0.7 m plate of 100 kg */
#define GRAVITY_M_S2 9.81
#define ROLLING_SIGN_SPEED_RAD_S 0.05 /* w_s: tanh(W / w_s) instead of sgn(W) (paper) */
/* The default preset's floor has stiction (friction.c): break-away 1.5 times
 * the Coulomb level, a Stribeck speed of 0.5 rad/s (the values the
 * controller's estimator starts from, est_static_ratio and
 * est_stribeck_speed_rad_s, and its curve's family, so the nominal plant
 * agrees with it) and a sharper sign, so that a wheel below break-away creeps at a
 * few mrad/s at most. */
#define DEFAULT_STATIC_RATIO 1.5
#define DEFAULT_STRIBECK_SPEED_RAD_S 0.5
#define DEFAULT_SIGN_SPEED_RAD_S 0.005
#define SLIP_SPEED_M_S 0.005          /* s0: the contact force saturates past ~3 s0 */
#define DIODE_DROP_V 0.7

int sim_plant_params_from_preset(sim_plant_params_t *p, sim_plant_preset_t preset)
{
    if (p == NULL || (preset != SIM_PRESET_DEFAULT && preset != SIM_PRESET_PAPER)) {
        return -EINVAL;
    }
    memset(p, 0, sizeof *p);
    /* Every value the controller also knows comes from its preset. */
    agv_params_t c;
    agv_params_load_preset(&c, preset == SIM_PRESET_PAPER ? AGV_PRESET_PAPER : AGV_PRESET_DEFAULT);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        p->motor[k] = (sim_motor_params_t){
            .resistance_ohm = (double)c.motor_r_ohm,
            .inductance_h = (double)c.motor_l_h,
            .torque_const_nm_a = (double)c.motor_kt_nm_a,
            .back_emf_v_s_rad = (double)c.motor_ke_v_s_rad,
            .inertia_kg_m2 = (double)c.motor_j_kg_m2,
            .viscous_nm_s_rad = (double)c.motor_b_nm_s_rad,
        };
        p->encoder_polarity[k] = 1;
    }
    p->supply_v = (double)c.supply_nominal_v;
    p->supply_resistance_ohm = 0.0;
    p->diode_drop_v = DIODE_DROP_V;
    p->jack_bearing_nm_s_rad = 0.0;

    agv_kin_geometry_paper(&p->geometry, c.wheel_radius_m, c.half_wheelbase_m, c.half_track_m);
    const double r_m = (double)c.wheel_radius_m;
    p->body_mass_kg = (double)c.body_mass_kg;
    p->wheel_mass_kg = (double)c.wheel_mass_kg;
    p->wheel_inertia_kg_m2 = 0.5 * p->wheel_mass_kg * r_m * r_m; /* a solid disc */
    p->body_yaw_inertia_kg_m2 = BODY_YAW_INERTIA_KG_M2;
    p->gravity_m_s2 = GRAVITY_M_S2;
    p->rolling_mu = (double)c.rolling_mu;
    if (preset == SIM_PRESET_PAPER) {
        p->rolling_sign_speed_rad_s = ROLLING_SIGN_SPEED_RAD_S;
        p->static_ratio = 1.0;                 /* pure Coulomb, as the paper's Eq 7 */
        p->stribeck_speed_rad_s = DEFAULT_STRIBECK_SPEED_RAD_S; /* unused at s = 1 */
    } else {
        p->rolling_sign_speed_rad_s = DEFAULT_SIGN_SPEED_RAD_S;
        p->static_ratio = DEFAULT_STATIC_RATIO;
        p->stribeck_speed_rad_s = DEFAULT_STRIBECK_SPEED_RAD_S;
    }
    p->traction_mu = (double)c.traction_mu;
    p->slip_speed_m_s = SLIP_SPEED_M_S;

    p->counts_per_motor_rev = (uint32_t)c.enc_counts_per_rev;
    p->gear_ratio = (double)c.gear_ratio;
    p->counter_bits = (uint8_t)c.enc_counter_bits;
    p->adc_model = SIM_ADC_MEAN;
    p->adc_supply_rc_s = SIM_ADC_SUPPLY_RC_S;
    p->integrator = SIM_INTEGRATOR_FAST;
    p->max_substep_s = 0.0; /* the integrator's own */
    p->seed = 1;
    return 0;
}

static bool unit(int v) { return v == 1 || v == -1; }

int sim_adc_model_parse(const char *name, sim_adc_model_t *m)
{
    if (name != NULL && strcmp(name, "mean") == 0) {
        *m = SIM_ADC_MEAN;
    } else if (name != NULL && strcmp(name, "end") == 0) {
        *m = SIM_ADC_END;
    } else {
        return -EINVAL;
    }
    return 0;
}

const char *sim_adc_model_name(sim_adc_model_t m)
{
    return m == SIM_ADC_MEAN ? "mean" : "end";
}

int sim_plant_params_check(const sim_plant_params_t *p)
{
    if (p == NULL) {
        return -EINVAL;
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const sim_motor_params_t *m = &p->motor[k];
        if (!plant_positive(m->resistance_ohm) || !plant_positive(m->inductance_h) || !plant_positive(m->torque_const_nm_a) ||
            !plant_positive(m->back_emf_v_s_rad) || !plant_positive(m->inertia_kg_m2) ||
            !plant_nonneg(m->viscous_nm_s_rad) || !plant_nonneg(m->coulomb_nm)) {
            return -EINVAL;
        }
        const agv_wheel_geometry_t *w = &p->geometry.wheel[k];
        if (!unit(w->x_sign) || !unit(w->y_sign) || !unit(w->roller_sign) ||
            !unit(w->spin_sign) || !unit(p->encoder_polarity[k]) ||
            !plant_finite(p->normal_load_n[k])) {
            return -EINVAL;
        }
    }
    if (!plant_nonneg(p->wheel_inertia_kg_m2) || !plant_positive(p->supply_v) ||
        !plant_nonneg(p->supply_resistance_ohm) || !plant_nonneg(p->diode_drop_v) ||
        !plant_nonneg(p->jack_bearing_nm_s_rad) || !plant_positive((double)p->geometry.wheel_radius_m) ||
        !plant_positive((double)p->geometry.half_wheelbase_m) || !plant_positive((double)p->geometry.half_track_m) ||
        !plant_positive(p->body_mass_kg) || !plant_nonneg(p->wheel_mass_kg) ||
        !plant_positive(p->body_yaw_inertia_kg_m2) || !plant_positive(p->gravity_m_s2) || !plant_nonneg(p->rolling_mu) ||
        !plant_positive(p->rolling_sign_speed_rad_s) || !plant_nonneg(p->traction_mu) ||
        !(isfinite(p->static_ratio) && p->static_ratio >= 1.0) ||
        !plant_positive(p->stribeck_speed_rad_s) ||
        !plant_positive(p->slip_speed_m_s) || p->counts_per_motor_rev == 0 || !plant_positive(p->gear_ratio) ||
        (p->counter_bits != 16 && p->counter_bits != 32) ||
        !plant_nonneg(p->current_noise_sigma_a) || !plant_nonneg(p->current_lsb_a) ||
        !plant_nonneg(p->current_full_scale_a) || !plant_nonneg(p->supply_noise_sigma_v) ||
        !plant_nonneg(p->supply_lsb_v) || !plant_nonneg(p->max_substep_s) ||
        p->max_substep_s > 1e-3 || !plant_nonneg(p->adc_supply_rc_s) || p->adc_supply_rc_s > 1.0 ||
        (p->adc_model != SIM_ADC_END && p->adc_model != SIM_ADC_MEAN) ||
        (p->integrator != SIM_INTEGRATOR_FAST && p->integrator != SIM_INTEGRATOR_REFERENCE)) {
        return -EINVAL;
    }
    return 0;
}

void plant_derive(sim_plant_t *pl)
{
    const sim_plant_params_t *p = &pl->p;
    const double a = (double)p->geometry.half_wheelbase_m;
    const double b = (double)p->geometry.half_track_m;
    pl->mass_kg = p->body_mass_kg + pl->payload_kg + 4.0 * p->wheel_mass_kg;
    pl->yaw_inertia_kg_m2 = p->body_yaw_inertia_kg_m2;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const agv_wheel_geometry_t *w = &p->geometry.wheel[k];
        const double xk = (double)w->x_sign * a;
        const double yk = (double)w->y_sign * b;
        const double h = (double)w->roller_sign;
        pl->yaw_inertia_kg_m2 += p->wheel_mass_kg * (xk * xk + yk * yk);
        pl->k_row[k][0] = 1.0;
        pl->k_row[k][1] = h;
        pl->k_row[k][2] = h * xk - yk;
        pl->spin[k] = (double)w->spin_sign;
        pl->normal_n[k] = p->normal_load_n[k] > 0.0 ? p->normal_load_n[k]
                                                    : pl->mass_kg * p->gravity_m_s2 / 4.0;
        pl->g_max_n[k] = p->traction_mu * pl->normal_n[k] / sqrt(2.0);
        pl->wheel_j_kg_m2[k] = p->motor[k].inertia_kg_m2 + p->wheel_inertia_kg_m2;
    }
    pl->stribeck_inv = 1.0 / p->stribeck_speed_rad_s;
    pl->rad_per_count =
        2.0 * PLANT_PI / ((double)p->counts_per_motor_rev * p->gear_ratio);
    sim_plant_fast_consts_t *fk = &pl->fk;
    const double r = (double)p->geometry.wheel_radius_m;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const sim_motor_params_t *m = &p->motor[k];
        const double j = pl->wheel_j_kg_m2[k];
        fk->kt_j[k] = m->torque_const_nm_a / j;
        fk->b_j[k] = m->viscous_nm_s_rad / j;
        fk->inv_j[k] = 1.0 / j;
        fk->rs[k] = pl->spin[k] * r;
        fk->rs_j[k] = pl->spin[k] * r / j;
        fk->r2_j[k] = r * r / j;
        fk->inv_l[k] = 1.0 / m->inductance_h;
        fk->r_l[k] = m->resistance_ohm / m->inductance_h;
        fk->ke_l[k] = m->back_emf_v_s_rad / m->inductance_h;
        fk->g_s0[k] = pl->g_max_n[k] / p->slip_speed_m_s;
        fk->roll[k] = p->rolling_mu * pl->normal_n[k] * r;
        fk->roll_ws[k] = fk->roll[k] / p->rolling_sign_speed_rad_s;
    }
    fk->inv_s0 = 1.0 / p->slip_speed_m_s;
    fk->inv_ws = 1.0 / p->rolling_sign_speed_rad_s;
    fk->minv[0] = fk->minv[1] = 1.0 / pl->mass_kg;
    fk->minv[2] = 1.0 / pl->yaw_inertia_kg_m2;
    pl->substep_s = p->max_substep_s > 0.0 ? p->max_substep_s
                    : p->integrator == SIM_INTEGRATOR_REFERENCE ? SIM_DEFAULT_SUBSTEP_S
                                                                : SIM_FAST_SUBSTEP_S;
}

double sim_plant_mass_kg(const sim_plant_t *plant)
{
    return plant != NULL ? plant->mass_kg : (double)NAN;
}

double sim_plant_yaw_inertia_kg_m2(const sim_plant_t *plant)
{
    return plant != NULL ? plant->yaw_inertia_kg_m2 : (double)NAN;
}

double sim_plant_wheel_inertia_kg_m2(const sim_plant_t *plant, unsigned wheel)
{
    return plant != NULL && wheel < AGV_WHEEL_COUNT ? plant->wheel_j_kg_m2[wheel] : (double)NAN;
}

double sim_plant_traction_limit_n(const sim_plant_t *plant, unsigned wheel)
{
    return plant != NULL && wheel < AGV_WHEEL_COUNT ? plant->g_max_n[wheel] : (double)NAN;
}
