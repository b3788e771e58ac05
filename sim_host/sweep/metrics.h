/*
 * Run metrics of one agv_sim --scenario run (agv_sim --summary), computed
 * in the process from the plant's truth and the firmware's own telemetry
 * (decoded from the frames it sent, as a host on the bus sees them), and
 * printed as one line `summary key=value ...` for the sweeps
 * (sim_host/tools/sweep.py, docs/simulation.md "Robustness sweeps").
 *
 * What is measured (scenario time ts = 0 when the commander starts the
 * scenario):
 *   wheel_rms_pct   RMS over every 10 ms sample while ENABLED and
 *                   0 <= ts <= end of the true wheel speed minus the
 *                   firmware's wheel reference (WHEEL_REF), in % of the
 *                   largest |reference|; wheel_max_err [rad/s] the largest
 *   settle_s        the earliest ts after which the true path speed stays
 *                   within 0.5 % of v0 (2.5 mm/s at 0.5 m/s) of the
 *                   commanded path speed until the end of the first
 *                   straight (10 s; a step: its end); infinite if never
 *   path_err_m      at the scenario's end, the plant's position against the
 *                   commanded path's (sim_scenario_sample)
 *   odom_err_m/_rad at the scenario's end, the firmware's ODOM_POSE against
 *                   the plant's pose
 *   fault_bits, fault_t, warn_bits: HEARTBEAT faults OR-ed over the run,
 *                   the first time it reported FAULT (-1: never), warnings
 *   ke_rise_j       once HEARTBEAT reports that the controller left ENABLED
 *                   (FAULT, or IDLE after the final disable), the largest
 *                   rise of the plant's kinetic energy (body, wheel spin,
 *                   1/2 L i^2) above its value then: > 0 means something
 *                   drove the base again
 *   driven_ticks    ticks after that with a bridge in DRIVE at non-zero duty
 *   pre_motion_m_s  the largest body speed before the host sends the enable
 *                   (the bridges are open: nothing may move the base)
 *   end_speed_m_s   the body speed at the end of the run
 *   min_bus_v, max_current_a  the plant's true extremes (to tell a justified
 *                   UNDERVOLTAGE or OVERCURRENT from a false one)
 *   track_excess_s  the longest stretch of 10 ms samples in which a wheel's
 *                   true speed was more than `track_limit` (the firmware's
 *                   tracking_fault_rad_s) off its reference (a justified
 *                   TRACKING fault needs 0.5 s)
 */
#ifndef SIM_SWEEP_METRICS_H
#define SIM_SWEEP_METRICS_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "agv/can_frame.h"
#include "common/telemetry.h"
#include "plant/plant.h"
#include "scenario/scenario.h"

#define SIM_METRICS_MAX_ROWS 40000 /* 10 ms samples: 400 s */

typedef struct {
    sim_telemetry_t tlm;
    sim_scenario_t scenario;
    double next_row_s;
    /* wheel tracking */
    double err2_sum, err_max, peak_ref;
    long err_n;
    /* settling: per 10 ms sample of the first straight, |speed error| */
    float speed_err[SIM_METRICS_MAX_ROWS];
    float row_ts[SIM_METRICS_MAX_ROWS];
    long rows;
    /* at the scenario's end */
    bool end_seen;
    double path_err_m, odom_err_m, odom_err_rad;
    /* faults and motion */
    double fault_t;
    unsigned fault_bits, warn_bits;
    bool was_enabled;
    bool event_seen;            /* the controller left ENABLED */
    double event_ke;
    double ke_rise;
    long driven_ticks;
    double pre_motion;
    double end_speed;
    double min_bus_v, max_current_a;
    double track_limit, track_run_s, track_excess_s;
} sim_metrics_t;

/* track_limit_rad_s: the tracking-fault threshold the excess is measured
 * against. */
void sim_metrics_init(sim_metrics_t *m, uint8_t node_id, const sim_scenario_t *scenario,
                      double track_limit_rad_s);
/* Every frame the node sends or receives. */
void sim_metrics_frame(sim_metrics_t *m, const agv_can_frame_t *frame, bool to_node);
/* Every tick: t_s the board time, ts the scenario time (< 0 before the
 * start), before_enable true until the host has sent the enable. */
void sim_metrics_tick(sim_metrics_t *m, double t_s, double ts, bool before_enable,
                      const sim_plant_t *plant);
/* The `summary key=value ...` line. */
void sim_metrics_print(const sim_metrics_t *m, FILE *out);

#endif /* SIM_SWEEP_METRICS_H */
