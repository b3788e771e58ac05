/* CSV log of a simulation run (see sim_log.h). */
#include "agv_sim/sim_log.h"

#include <errno.h>
#include <string.h>

#include "agv/can_protocol.h"

static const char header[] =
    "t,vx_cmd,vy_cmd,wz_cmd,cmd_world,x,y,theta,x_true,y_true,theta_true,"
    "vx,vy,wz,vx_true,vy_true,wz_true,slip,"
    "w_ref1,w_ref2,w_ref3,w_ref4,w1,w2,w3,w4,w_true1,w_true2,w_true3,w_true4,"
    "v1,v2,v3,v4,i1,i2,i3,i4,i_true1,i_true2,i_true3,i_true4,"
    "tau1,tau2,tau3,tau4,fx,fy,mz,fx_true,fy_true,mz_true,overdrive,"
    "state,faults,warnings,limited_by,supply_v,"
    "w_true_at_ref1,w_true_at_ref2,w_true_at_ref3,w_true_at_ref4,"
    "ft1,ft2,ft3,ft4,ft_true1,ft_true2,ft_true3,ft_true4,margin1,margin2,margin3,margin4,"
    "mass,mass_sigma,yaw_inertia,yaw_sigma,payload_flags,mass_true,yaw_inertia_true,"
    "fx_true_mean,fy_true_mean,mz_true_mean\n";

int sim_log_open(sim_log_t *log, const char *path, uint8_t node_id, double period_s)
{
    memset(log, 0, sizeof *log);
    log->file = fopen(path, "w");
    if (log->file == NULL) {
        const int err = errno;
        fprintf(stderr, "agv_sim: cannot write log %s: %s\n", path, strerror(err));
        return -err;
    }
    sim_telemetry_init(&log->tlm, node_id);
    log->period_s = period_s;
    log->next_row_s = period_s;
    fputs(header, log->file);
    return 0;
}

void sim_log_frame(sim_log_t *log, const agv_can_frame_t *frame, bool to_node,
                   const sim_plant_t *plant)
{
    agv_msg_code_t code;
    const agv_can_msg_desc_t *d;
    if (log->file == NULL || agv_can_parse_id(frame->id, NULL, &code) != 0 ||
        (d = agv_can_msg_find(code)) == NULL) {
        return;
    }
    /* commands as the node received them, telemetry as it sent it */
    if (((d->flags & AGV_CAN_MSG_FROM_HOST) != 0u) == to_node) {
        (void)sim_telemetry_feed(&log->tlm, frame);
    }
    if (code == AGV_MSG_WHEEL_REF && !to_node && plant != NULL) {
        sim_plant_truth_t tr;
        sim_plant_truth(plant, &tr);
        memcpy(log->w_true_at_ref, tr.wheel_rad_s, sizeof log->w_true_at_ref);
    }
    if (code == AGV_MSG_BODY_FORCE && !to_node && plant != NULL) {
        sim_plant_truth_t tr;
        sim_plant_truth(plant, &tr);
        const double m = sim_plant_mass_kg(plant);
        const double p[3] = {m * tr.xdot_m_s, m * tr.ydot_m_s,
                             sim_plant_yaw_inertia_kg_m2(plant) * tr.thetadot_rad_s};
        const double dt = tr.time_s - log->t_at_force;
        if (log->have_force_frame && dt > 0.0) {
            for (int k = 0; k < 3; k++) {
                log->force_true_mean[k] = (p[k] - log->momentum_at_force[k]) / dt;
            }
        }
        memcpy(log->momentum_at_force, p, sizeof p);
        log->t_at_force = tr.time_s;
        log->have_force_frame = true;
    }
    if (code == AGV_MSG_TRACTION && !to_node && log->contact_ticks > 0u) {
        for (int k = 0; k < 4; k++) {
            log->contact_true_mean[k] = log->contact_sum[k] / (double)log->contact_ticks;
            log->contact_sum[k] = 0.0;
        }
        log->contact_ticks = 0u;
    }
}

static void put4(FILE *f, const double v[4])
{
    fprintf(f, ",%.6g,%.6g,%.6g,%.6g", v[0], v[1], v[2], v[3]);
}

void sim_log_tick(sim_log_t *log, double t_s, const sim_plant_t *plant)
{
    if (log->file == NULL) {
        return;
    }
    {
        /* The contact force each tick, in the sign of W: the traction the
         * wheel passes to the floor is spin_i r g_i (docs/model.md). */
        sim_plant_truth_t ct;
        sim_plant_truth(plant, &ct);
        for (int k = 0; k < 4; k++) {
            log->contact_sum[k] += plant->spin[k] * ct.contact_force_n[k];
        }
        log->contact_ticks++;
    }
    if (t_s < log->next_row_s - 1e-9) {
        return;
    }
    log->next_row_s += log->period_s;
    log->rows++;
    sim_plant_truth_t tr;
    sim_plant_truth(plant, &tr);
    const sim_telemetry_t *m = &log->tlm;
    FILE *f = log->file;
    fprintf(f, "%.4f,%.6g,%.6g,%.6g,%d", t_s, m->cmd_twist[0], m->cmd_twist[1], m->cmd_twist[2],
            (int)m->cmd_world);
    fprintf(f, ",%.6g,%.6g,%.6g,%.6g,%.6g,%.6g", m->pose[0], m->pose[1], m->pose[2], tr.x_m,
            tr.y_m, tr.theta_rad);
    fprintf(f, ",%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g", m->twist[0], m->twist[1], m->twist[2],
            tr.vx_m_s, tr.vy_m_s, tr.wz_rad_s, m->slip);
    put4(f, m->w_ref);
    put4(f, m->w);
    put4(f, tr.wheel_rad_s);
    put4(f, m->v);
    put4(f, m->i);
    put4(f, tr.current_a);
    put4(f, m->tau);
    fprintf(f, ",%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%u", m->force[0], m->force[1], m->force[2],
            tr.force_world_n[0], tr.force_world_n[1], tr.moment_nm, m->overdrive);
    fprintf(f, ",%d,%u,%u,%u,%.4g", m->state, m->faults, m->warnings, m->limited_by,
            m->supply_v);
    put4(f, log->w_true_at_ref);
    put4(f, m->traction);
    put4(f, log->contact_true_mean);
    put4(f, m->margin);
    fprintf(f, ",%.6g,%.6g,%.6g,%.6g,%u,%.6g,%.6g", m->mass, m->mass_sigma, m->yaw_inertia,
            m->yaw_sigma, m->payload_flags, sim_plant_mass_kg(plant),
            sim_plant_yaw_inertia_kg_m2(plant));
    fprintf(f, ",%.6g,%.6g,%.6g", log->force_true_mean[0], log->force_true_mean[1],
            log->force_true_mean[2]);
    fputc('\n', f);
}

void sim_log_close(sim_log_t *log)
{
    if (log->file != NULL) {
        fclose(log->file);
        log->file = NULL;
    }
}
