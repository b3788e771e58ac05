/* agv_sim --dump-params --json (dump.h). */
#include "agv_sim/dump.h"

#include <stdbool.h>

#include "agv/params.h"

/* One number of the "plant" object. */
static void dump_json_number(FILE *out, const char *key, double v, bool comma)
{
    fprintf(out, "    \"%s\": %.9g%s\n", key, v, comma ? "," : "");
}

void sim_dump_params_json(FILE *out, sim_plant_preset_t preset)
{
    static const char *const types[] = {"F32", "U32", "BOOL", "ENUM"};
    agv_params_t params;
    agv_params_load_preset(&params, preset == SIM_PRESET_PAPER ? AGV_PRESET_PAPER
                                                               : AGV_PRESET_DEFAULT);
    fprintf(out, "{\n  \"preset\": \"%s\",\n  \"params\": [\n",
            preset == SIM_PRESET_PAPER ? "paper" : "default");
    const size_t n = agv_param_count();
    for (size_t k = 0; k < n; k++) {
        const agv_param_desc_t *d = agv_param_desc_at(k);
        fprintf(out,
                "    {\"id\": %u, \"name\": \"%s\", \"unit\": \"%s\", \"type\": \"%s\", "
                "\"min\": %.9g, \"max\": %.9g, \"value\": %.9g, \"default\": %.9g, "
                "\"paper\": %.9g, \"live\": %s, \"description\": \"%s\"}%s\n",
                (unsigned)d->id, d->name, d->unit, types[d->type & 3u], (double)d->min,
                (double)d->max, (double)agv_param_get(&params, d), (double)d->default_value,
                (double)d->paper_value, (d->flags & AGV_PF_LIVE) != 0u ? "true" : "false",
                d->description, k + 1 < n ? "," : "");
    }
    sim_plant_params_t pp;
    sim_plant_t plant;
    (void)sim_plant_params_from_preset(&pp, preset);
    (void)sim_plant_init(&plant, &pp);
    const agv_kin_geometry_t *g = &pp.geometry;
    fprintf(out, "  ],\n  \"plant\": {\n");
    dump_json_number(out, "wheel_radius_m", (double)g->wheel_radius_m, true);
    dump_json_number(out, "half_wheelbase_m", (double)g->half_wheelbase_m, true);
    dump_json_number(out, "half_track_m", (double)g->half_track_m, true);
    dump_json_number(out, "body_mass_kg", pp.body_mass_kg, true);
    dump_json_number(out, "wheel_mass_kg", pp.wheel_mass_kg, true);
    dump_json_number(out, "wheel_inertia_kg_m2", pp.wheel_inertia_kg_m2, true);
    dump_json_number(out, "body_yaw_inertia_kg_m2", pp.body_yaw_inertia_kg_m2, true);
    dump_json_number(out, "gravity_m_s2", pp.gravity_m_s2, true);
    dump_json_number(out, "rolling_mu", pp.rolling_mu, true);
    dump_json_number(out, "rolling_sign_speed_rad_s", pp.rolling_sign_speed_rad_s, true);
    dump_json_number(out, "static_ratio", pp.static_ratio, true);
    dump_json_number(out, "stribeck_speed_rad_s", pp.stribeck_speed_rad_s, true);
    dump_json_number(out, "traction_mu", pp.traction_mu, true);
    dump_json_number(out, "slip_speed_m_s", pp.slip_speed_m_s, true);
    dump_json_number(out, "supply_v", pp.supply_v, true);
    dump_json_number(out, "diode_drop_v", pp.diode_drop_v, true);
    dump_json_number(out, "motor_r_ohm", pp.motor[0].resistance_ohm, true);
    dump_json_number(out, "motor_l_h", pp.motor[0].inductance_h, true);
    dump_json_number(out, "motor_kt_nm_a", pp.motor[0].torque_const_nm_a, true);
    dump_json_number(out, "motor_ke_v_s_rad", pp.motor[0].back_emf_v_s_rad, true);
    dump_json_number(out, "motor_j_kg_m2", pp.motor[0].inertia_kg_m2, true);
    dump_json_number(out, "motor_b_nm_s_rad", pp.motor[0].viscous_nm_s_rad, true);
    dump_json_number(out, "counts_per_motor_rev", (double)pp.counts_per_motor_rev, true);
    dump_json_number(out, "gear_ratio", pp.gear_ratio, true);
    fprintf(out, "    \"adc_model\": \"%s\",\n", sim_adc_model_name(pp.adc_model));
    dump_json_number(out, "adc_supply_rc_s", pp.adc_supply_rc_s, true);
    dump_json_number(out, "mass_kg", sim_plant_mass_kg(&plant), true);
    dump_json_number(out, "yaw_inertia_kg_m2", sim_plant_yaw_inertia_kg_m2(&plant), true);
    dump_json_number(out, "wheel_j_kg_m2", sim_plant_wheel_inertia_kg_m2(&plant, 0), true);
    dump_json_number(out, "traction_limit_n", sim_plant_traction_limit_n(&plant, 0), false);
    fprintf(out, "  }\n}\n");
}
