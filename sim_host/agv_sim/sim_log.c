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
    "state,faults,warnings,limited_by,supply_v\n";

int sim_log_open(sim_log_t *log, const char *path, uint8_t node_id, double period_s)
{
    memset(log, 0, sizeof *log);
    log->file = fopen(path, "w");
    if (log->file == NULL) {
        const int err = errno;
        fprintf(stderr, "agv_sim: cannot write log %s: %s\n", path, strerror(err));
        return -err;
    }
    log->node_id = node_id;
    log->period_s = period_s;
    log->next_row_s = period_s;
    fputs(header, log->file);
    return 0;
}

static void copy4(double dst[4], const float src[4])
{
    for (int k = 0; k < 4; k++) {
        dst[k] = (double)src[k];
    }
}

void sim_log_frame(sim_log_t *log, const agv_can_frame_t *frame, bool to_node)
{
    uint8_t node = 0;
    agv_msg_code_t code;
    if (log->file == NULL || agv_can_parse_id(frame->id, &node, &code) != 0 ||
        node != log->node_id) {
        return;
    }
    union {
        agv_msg_twist_cmd_t twist;
        agv_msg_wheel_speeds_t ws;
        agv_msg_wheel_torque_t wt;
        agv_msg_motor_voltage_t mv;
        agv_msg_motor_current_t mc;
        agv_msg_body_twist_t bt;
        agv_msg_body_force_t bf;
        agv_msg_odom_pose_t op;
        agv_msg_heartbeat_t hb;
        agv_msg_diag_t dg;
    } m;
    if (to_node) {
        if (code == AGV_MSG_TWIST_CMD && agv_decode_twist_cmd(frame, &m.twist) == 0) {
            log->cmd[0] = (double)m.twist.vx_m_s;
            log->cmd[1] = (double)m.twist.vy_m_s;
            log->cmd[2] = (double)m.twist.wz_rad_s;
            log->cmd_world = m.twist.world_frame;
        }
        return;
    }
    switch (code) {
    case AGV_MSG_WHEEL_REF:
        if (agv_decode_wheel_ref(frame, &m.ws) == 0) {
            copy4(log->w_ref, m.ws.w_rad_s);
        }
        break;
    case AGV_MSG_WHEEL_SPEED:
        if (agv_decode_wheel_speed(frame, &m.ws) == 0) {
            copy4(log->w, m.ws.w_rad_s);
        }
        break;
    case AGV_MSG_WHEEL_TORQUE:
        if (agv_decode_wheel_torque(frame, &m.wt) == 0) {
            copy4(log->tau, m.wt.tau_nm);
        }
        break;
    case AGV_MSG_MOTOR_VOLTAGE:
        if (agv_decode_motor_voltage(frame, &m.mv) == 0) {
            copy4(log->v, m.mv.v_v);
        }
        break;
    case AGV_MSG_MOTOR_CURRENT:
        if (agv_decode_motor_current(frame, &m.mc) == 0) {
            copy4(log->i, m.mc.i_a);
        }
        break;
    case AGV_MSG_BODY_TWIST:
        if (agv_decode_body_twist(frame, &m.bt) == 0) {
            log->twist[0] = (double)m.bt.vx_m_s;
            log->twist[1] = (double)m.bt.vy_m_s;
            log->twist[2] = (double)m.bt.wz_rad_s;
            log->slip = (double)m.bt.slip_rad_s;
        }
        break;
    case AGV_MSG_BODY_FORCE:
        if (agv_decode_body_force(frame, &m.bf) == 0) {
            log->force[0] = (double)m.bf.fx_n;
            log->force[1] = (double)m.bf.fy_n;
            log->force[2] = (double)m.bf.mz_nm;
            log->overdrive = m.bf.overdrive;
        }
        break;
    case AGV_MSG_ODOM_POSE:
        if (agv_decode_odom_pose(frame, &m.op) == 0) {
            log->pose[0] = (double)m.op.x_m;
            log->pose[1] = (double)m.op.y_m;
            log->pose[2] = (double)m.op.theta_rad;
        }
        break;
    case AGV_MSG_HEARTBEAT:
        if (agv_decode_heartbeat(frame, &m.hb) == 0) {
            log->state = (int)m.hb.state;
            log->faults = m.hb.faults;
            log->warnings = m.hb.warnings;
            log->limited_by = m.hb.limited_by;
        }
        break;
    case AGV_MSG_DIAG:
        if (agv_decode_diag(frame, &m.dg) == 0) {
            log->supply_v = (double)m.dg.supply_v;
        }
        break;
    default:
        break;
    }
}

static void put4(FILE *f, const double v[4])
{
    fprintf(f, ",%.6g,%.6g,%.6g,%.6g", v[0], v[1], v[2], v[3]);
}

void sim_log_tick(sim_log_t *log, double t_s, const sim_plant_t *plant)
{
    if (log->file == NULL || t_s < log->next_row_s - 1e-9) {
        return;
    }
    log->next_row_s += log->period_s;
    log->rows++;
    sim_plant_truth_t tr;
    sim_plant_truth(plant, &tr);
    FILE *f = log->file;
    fprintf(f, "%.4f,%.6g,%.6g,%.6g,%d", t_s, log->cmd[0], log->cmd[1], log->cmd[2],
            log->cmd_world);
    fprintf(f, ",%.6g,%.6g,%.6g,%.6g,%.6g,%.6g", log->pose[0], log->pose[1], log->pose[2],
            tr.x_m, tr.y_m, tr.theta_rad);
    fprintf(f, ",%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g", log->twist[0], log->twist[1],
            log->twist[2], tr.vx_m_s, tr.vy_m_s, tr.wz_rad_s, log->slip);
    put4(f, log->w_ref);
    put4(f, log->w);
    put4(f, tr.wheel_rad_s);
    put4(f, log->v);
    put4(f, log->i);
    put4(f, tr.current_a);
    put4(f, log->tau);
    fprintf(f, ",%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%d", log->force[0], log->force[1],
            log->force[2], tr.force_world_n[0], tr.force_world_n[1], tr.moment_nm,
            log->overdrive);
    fprintf(f, ",%d,%d,%d,%d,%.4g\n", log->state, log->faults, log->warnings,
            log->limited_by, log->supply_v);
}

void sim_log_close(sim_log_t *log)
{
    if (log->file != NULL) {
        fclose(log->file);
        log->file = NULL;
    }
}
