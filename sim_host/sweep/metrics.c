/* Run metrics for the sweeps (metrics.h). */
#include "sweep/metrics.h"

#include <math.h>
#include <string.h>

#include "agv/can_protocol.h"

#define ROW_PERIOD_S 0.01
#define SETTLE_BAND 0.005      /* of v0: 2.5 mm/s at 0.5 m/s */
#define FIRST_STRAIGHT_S 10.0  /* turning: the turn starts here */

void sim_metrics_init(sim_metrics_t *m, uint8_t node_id, const sim_scenario_t *scenario,
                      double track_limit_rad_s)
{
    memset(m, 0, sizeof *m);
    sim_telemetry_init(&m->tlm, node_id);
    m->scenario = *scenario;
    m->next_row_s = ROW_PERIOD_S;
    m->fault_t = -1.0;
    m->min_bus_v = (double)INFINITY;
    m->track_limit = track_limit_rad_s;
}

void sim_metrics_frame(sim_metrics_t *m, const agv_can_frame_t *frame, bool to_node)
{
    agv_msg_code_t code;
    const agv_can_msg_desc_t *d;
    if (agv_can_parse_id(frame->id, NULL, &code) != 0 || (d = agv_can_msg_find(code)) == NULL) {
        return;
    }
    if (((d->flags & AGV_CAN_MSG_FROM_HOST) != 0u) == to_node) {
        (void)sim_telemetry_feed(&m->tlm, frame);
    }
}

static double kinetic_energy(const sim_plant_t *pl)
{
    double ke = 0.5 * pl->mass_kg * (pl->qdot[0] * pl->qdot[0] + pl->qdot[1] * pl->qdot[1]) +
                0.5 * pl->yaw_inertia_kg_m2 * pl->qdot[2] * pl->qdot[2];
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        ke += 0.5 * pl->wheel_j_kg_m2[k] * pl->w_rad_s[k] * pl->w_rad_s[k] +
              0.5 * pl->p.motor[k].inductance_h * pl->i_a[k] * pl->i_a[k];
    }
    return ke;
}

void sim_metrics_tick(sim_metrics_t *m, double t_s, double ts, bool before_enable,
                      const sim_plant_t *pl)
{
    const sim_telemetry_t *tl = &m->tlm;
    const double speed = hypot(pl->qdot[0], pl->qdot[1]);
    const double duration = sim_scenario_duration(&m->scenario);
    m->end_speed = speed;
    if (before_enable && speed > m->pre_motion) {
        m->pre_motion = speed;
    }
    /* The plant's truth: the bus voltage the controller's supply input sees
     * (without its noise), the largest motor current. */
    const double bus = sim_plant_bus_voltage(pl);
    m->min_bus_v = bus < m->min_bus_v ? bus : m->min_bus_v;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        m->max_current_a = fmax(m->max_current_a, fabs(pl->i_a[k]));
    }

    /* Faults: the first FAULT the firmware reports; motion afterwards. */
    m->fault_bits |= tl->faults;
    m->warn_bits |= tl->warnings;
    const bool faulted = tl->state == AGV_CAN_STATE_FAULT;
    if (faulted && m->fault_t < 0.0) {
        m->fault_t = t_s;
    }
    const bool enabled = tl->state == AGV_CAN_STATE_ENABLED;
    m->was_enabled = m->was_enabled || enabled;
    if (!m->event_seen && m->was_enabled && !enabled) {
        m->event_seen = true;
        m->event_ke = kinetic_energy(pl);
    }
    if (m->event_seen) {
        const double rise = kinetic_energy(pl) - m->event_ke;
        if (rise > m->ke_rise) {
            m->ke_rise = rise;
        }
    }
    if (m->event_seen && !enabled) {
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            if (pl->mode[k] == AGV_BRIDGE_DRIVE && pl->duty[k] != 0.0) {
                m->driven_ticks++;
                break;
            }
        }
    }

    /* The scenario's end: path and odometry. */
    if (!m->end_seen && ts >= duration - 1e-9) {
        m->end_seen = true;
        sim_scenario_sample_t ref;
        (void)sim_scenario_sample(&m->scenario, duration, &ref);
        m->path_err_m = hypot(pl->pose[0] - ref.x_m, pl->pose[1] - ref.y_m);
        m->odom_err_m = hypot(tl->pose[0] - pl->pose[0], tl->pose[1] - pl->pose[1]);
        m->odom_err_rad = fabs(remainder(tl->pose[2] - pl->pose[2], 2.0 * 3.14159265358979323846));
    }

    /* 10 ms samples (the telemetry period). */
    if (t_s < m->next_row_s - 1e-9) {
        return;
    }
    m->next_row_s += ROW_PERIOD_S;
    if (ts < 0.0 || ts > duration) {
        return;
    }
    if (tl->state == AGV_CAN_STATE_ENABLED) {
        bool beyond = false;
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            const double e = pl->w_rad_s[k] - tl->w_ref[k];
            m->err2_sum += e * e;
            m->err_n++;
            m->err_max = fmax(m->err_max, fabs(e));
            m->peak_ref = fmax(m->peak_ref, fabs(tl->w_ref[k]));
            beyond = beyond || (m->track_limit > 0.0 && fabs(e) > m->track_limit);
        }
        m->track_run_s = beyond ? m->track_run_s + ROW_PERIOD_S : 0.0;
        m->track_excess_s = fmax(m->track_excess_s, m->track_run_s);
    }
    if (m->rows < SIM_METRICS_MAX_ROWS) {
        double vx = 0.0, vy = 0.0;
        sim_scenario_twist(&m->scenario, ts, &vx, &vy, NULL, NULL);
        m->speed_err[m->rows] = (float)fabs(speed - hypot(vx, vy));
        m->row_ts[m->rows] = (float)ts;
        m->rows++;
    }
}

static double settling_time(const sim_metrics_t *m)
{
    const bool turning = m->scenario.kind == SIM_SCENARIO_TURNING;
    const double v0 = turning ? m->scenario.v0_m_s
                              : hypot(m->scenario.vx_m_s, m->scenario.vy_m_s);
    const double t_end = turning ? FIRST_STRAIGHT_S : sim_scenario_duration(&m->scenario);
    const double band = SETTLE_BAND * (v0 > 0.0 ? v0 : 1.0);
    double settle = 0.0;
    bool any = false;
    for (long k = 0; k < m->rows; k++) {
        if ((double)m->row_ts[k] > t_end) {
            break;
        }
        any = true;
        if ((double)m->speed_err[k] > band) {
            settle = (double)m->row_ts[k] + ROW_PERIOD_S;
        }
    }
    return any && settle < t_end ? settle : (double)INFINITY;
}

void sim_metrics_print(const sim_metrics_t *m, FILE *out)
{
    const double rms = m->err_n > 0 ? sqrt(m->err2_sum / (double)m->err_n) : (double)NAN;
    fprintf(out,
            "summary wheel_rms_pct=%.6g wheel_max_err=%.6g peak_ref=%.6g settle_s=%.6g "
            "path_err_m=%.6g odom_err_m=%.6g odom_err_rad=%.6g fault_bits=%u fault_t=%.6g "
            "warn_bits=%u ke_rise_j=%.6g driven_ticks=%ld pre_motion_m_s=%.6g "
            "end_speed_m_s=%.6g end_seen=%d min_bus_v=%.6g max_current_a=%.6g "
            "track_excess_s=%.6g\n",
            m->peak_ref > 0.0 ? 100.0 * rms / m->peak_ref : (double)NAN, m->err_max, m->peak_ref,
            settling_time(m), m->path_err_m, m->odom_err_m, m->odom_err_rad, m->fault_bits,
            m->fault_t, m->warn_bits, m->ke_rise, m->driven_ticks, m->pre_motion, m->end_speed,
            (int)m->end_seen, m->min_bus_v, m->max_current_a, m->track_excess_s);
}
