/*
 * Simulated plant: life cycle, inputs, state set-up and the truth snapshot.
 * See plant.h for the model. Host-only, double precision.
 */
#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "plant/plant_internal.h"

/* ---- life cycle -------------------------------------------------------------------------- */

int sim_plant_init(sim_plant_t *plant, const sim_plant_params_t *p)
{
    if (plant == NULL || sim_plant_params_check(p) != 0) {
        return -EINVAL;
    }
    memset(plant, 0, sizeof *plant);
    plant->p = *p;
    plant_derive(plant);
    sim_plant_reset(plant);
    return 0;
}

void sim_plant_reset(sim_plant_t *plant)
{
    if (plant == NULL) {
        return;
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        plant->w_rad_s[k] = 0.0;
        plant->i_a[k] = 0.0;
        plant->phi_rad[k] = 0.0;
        plant->mode[k] = AGV_BRIDGE_COAST;
        plant->duty[k] = 0.0;
        plant->load_torque_nm[k] = 0.0;
    }
    for (int a = 0; a < 3; a++) {
        plant->pose[a] = 0.0;
        plant->qdot[a] = 0.0;
    }
    plant->time_ns = 0;
    plant_adc_window_start(plant);
    plant->adc_rc_v = plant->p.supply_v; /* at rest, charged to the source */
    plant->adc_marked = false;
    plant->support = SIM_ON_GROUND;
    if (plant->payload_kg != 0.0) {
        plant->payload_kg = 0.0;
        plant_derive(plant);
    }
    memset(&plant->sensors, 0, sizeof plant->sensors);
    sim_rng_seed(&plant->rng, plant->p.seed);
    sim_plant_fault_clear_all(plant);
    sim_plant_sample_sensors(plant);
}

/* ---- inputs -------------------------------------------------------------------------------- */

void sim_plant_set_bridge(sim_plant_t *plant, unsigned wheel, agv_bridge_mode_t mode,
                          double duty)
{
    if (plant == NULL || wheel >= AGV_WHEEL_COUNT) {
        return;
    }
    if (mode != AGV_BRIDGE_DRIVE && mode != AGV_BRIDGE_BRAKE) {
        mode = AGV_BRIDGE_COAST; /* unknown modes fail safe: bridge open */
    }
    if (!isfinite(duty)) {
        duty = 0.0;
    }
    plant->mode[wheel] = mode;
    duty = duty > -1.0 ? duty : -1.0; /* as fmin(fmax(duty, -1), 1), without the calls */
    duty = duty < 1.0 ? duty : 1.0;
    plant->duty[wheel] = mode == AGV_BRIDGE_DRIVE ? duty : 0.0;
}

void sim_plant_set_bridges(sim_plant_t *plant, agv_bridge_mode_t mode,
                           const double duty[AGV_WHEEL_COUNT])
{
    if (plant == NULL) {
        return;
    }
    for (unsigned k = 0; k < AGV_WHEEL_COUNT; k++) {
        sim_plant_set_bridge(plant, k, mode, duty != NULL ? duty[k] : 0.0);
    }
}

void sim_plant_set_load_torque(sim_plant_t *plant, unsigned wheel, double torque_nm)
{
    if (plant != NULL && wheel < AGV_WHEEL_COUNT && isfinite(torque_nm)) {
        plant->load_torque_nm[wheel] = torque_nm;
    }
}

void sim_plant_set_payload(sim_plant_t *plant, double payload_kg)
{
    if (plant != NULL && plant_nonneg(payload_kg)) {
        plant->payload_kg = payload_kg;
        plant_derive(plant); /* mass, normal loads, grip, rolling levels */
    }
}

void sim_plant_set_support(sim_plant_t *plant, sim_support_t support)
{
    if (plant == NULL) {
        return;
    }
    plant->support = support == SIM_JACK_STAND ? SIM_JACK_STAND : SIM_ON_GROUND;
    if (plant->support == SIM_JACK_STAND) {
        plant->qdot[0] = plant->qdot[1] = plant->qdot[2] = 0.0;
    }
}

/* ---- state set-up ------------------------------------------------------------------------ */

void sim_plant_set_pose(sim_plant_t *plant, double x_m, double y_m, double theta_rad)
{
    if (plant != NULL && plant_finite(x_m) && plant_finite(y_m) && plant_finite(theta_rad)) {
        plant->pose[0] = x_m;
        plant->pose[1] = y_m;
        plant->pose[2] = theta_rad;
    }
}

void sim_plant_set_world_velocity(sim_plant_t *plant, double xdot_m_s, double ydot_m_s,
                                  double thetadot_rad_s)
{
    if (plant != NULL && plant->support == SIM_ON_GROUND && plant_finite(xdot_m_s) && plant_finite(ydot_m_s) &&
        plant_finite(thetadot_rad_s)) {
        plant->qdot[0] = xdot_m_s;
        plant->qdot[1] = ydot_m_s;
        plant->qdot[2] = thetadot_rad_s;
    }
}

void sim_plant_set_wheel_speeds(sim_plant_t *plant, const double w_rad_s[AGV_WHEEL_COUNT])
{
    if (plant == NULL || w_rad_s == NULL) {
        return;
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        if (plant_finite(w_rad_s[k]) && !plant->faults.motor_stalled[k]) {
            plant->w_rad_s[k] = w_rad_s[k];
        }
    }
}

void sim_plant_match_wheels_to_body(sim_plant_t *plant)
{
    if (plant == NULL) {
        return;
    }
    const double r = (double)plant->p.geometry.wheel_radius_m;
    const double th = plant->pose[2];
    const double ct = cos(th), st = sin(th);
    const double nu[3] = {ct * plant->qdot[0] + st * plant->qdot[1],
                          -st * plant->qdot[0] + ct * plant->qdot[1], plant->qdot[2]};
    double w[AGV_WHEEL_COUNT];
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const double *kr = plant->k_row[k];
        w[k] = plant->spin[k] * (kr[0] * nu[0] + kr[1] * nu[1] + kr[2] * nu[2]) / r;
    }
    sim_plant_set_wheel_speeds(plant, w);
}

void sim_plant_set_wheel_angle(sim_plant_t *plant, unsigned wheel, double angle_rad)
{
    if (plant != NULL && wheel < AGV_WHEEL_COUNT && plant_finite(angle_rad)) {
        plant->phi_rad[wheel] = angle_rad;
    }
}



/* ---- truth -------------------------------------------------------------------------------- */

void sim_plant_truth(const sim_plant_t *plant, sim_plant_truth_t *t)
{
    if (plant == NULL || t == NULL) {
        return;
    }
    plant_outputs_t out;
    plant_present_outputs(plant, &out);
    memset(t, 0, sizeof *t);
    t->time_s = sim_plant_time_s(plant);
    t->x_m = plant->pose[0];
    t->y_m = plant->pose[1];
    t->theta_unwrapped_rad = plant->pose[2];
    double th = remainder(plant->pose[2], 2.0 * PLANT_PI); /* [-pi, pi] */
    t->theta_rad = th <= -PLANT_PI ? th + 2.0 * PLANT_PI : th;
    t->xdot_m_s = plant->qdot[0];
    t->ydot_m_s = plant->qdot[1];
    t->thetadot_rad_s = plant->qdot[2];
    const double ct = cos(plant->pose[2]), st = sin(plant->pose[2]);
    t->vx_m_s = ct * plant->qdot[0] + st * plant->qdot[1];
    t->vy_m_s = -st * plant->qdot[0] + ct * plant->qdot[1];
    t->wz_rad_s = plant->qdot[2];
    double ke = 0.5 * plant->mass_kg * (plant->qdot[0] * plant->qdot[0] + plant->qdot[1] * plant->qdot[1]) +
                0.5 * plant->yaw_inertia_kg_m2 * plant->qdot[2] * plant->qdot[2];
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const sim_motor_params_t *m = &plant->p.motor[k];
        t->wheel_rad_s[k] = plant->w_rad_s[k];
        t->wheel_angle_rad[k] = plant->phi_rad[k];
        t->current_a[k] = plant->i_a[k];
        t->terminal_v[k] = out.v_term[k];
        t->contact_force_n[k] = out.g[k];
        t->slip_m_s[k] = out.slip[k];
        t->rolling_torque_nm[k] = out.roll[k];
        t->motor_torque_nm[k] = m->torque_const_nm_a * plant->i_a[k];
        ke += 0.5 * plant->wheel_j_kg_m2[k] * plant->w_rad_s[k] * plant->w_rad_s[k] +
              0.5 * m->inductance_h * plant->i_a[k] * plant->i_a[k];
    }
    t->bus_v = out.bus_v;
    t->supply_current_a = out.supply_a;
    t->force_world_n[0] = out.q_world[0];
    t->force_world_n[1] = out.q_world[1];
    t->moment_nm = out.q_world[2];
    t->force_body_n[0] = out.f_body[0];
    t->force_body_n[1] = out.f_body[1];
    t->kinetic_energy_j = ke;
}

