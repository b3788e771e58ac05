/*
 * The simulator's CSV log. It is a bus listener: the controller's values
 * come from decoding the frames the firmware sent (telemetry) and received
 * (commands), exactly what a host on the bus would see; the plant's ground
 * truth is added beside them. One row per log period (10 ms default, the
 * telemetry period), with the latest value of every signal.
 */
#ifndef SIM_LOG_H
#define SIM_LOG_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "agv/can_frame.h"
#include "common/telemetry.h"
#include "plant/plant.h"

typedef struct {
    FILE *file;
    double period_s;
    double next_row_s;
    uint64_t rows;
    sim_telemetry_t tlm; /* latest decoded values of the node's frames */
    /* The plant's true wheel speeds when the last WHEEL_REF was sent: the
     * reference and the speed at the same instant (tracking without the
     * up to 10 ms between a telemetry frame and the next row). */
    double w_true_at_ref[4];
    /* The truth over the interval the last BODY_FORCE and TRACTION frames
     * cover (each reports a mean since the previous frame): the body's
     * momentum at each BODY_FORCE frame (the mean net force is its change
     * over the time between), and the sum of the contact forces sampled
     * every tick since the last TRACTION frame. */
    double momentum_at_force[3];    /* M Xdot, M Ydot, I_z thetadot at the last frame */
    double t_at_force;
    bool have_force_frame;
    double force_true_mean[3];      /* fx, fy [N], mz [N m] over the last frame's interval */
    double contact_sum[4];          /* spin_i g_i, summed each tick [N] */
    unsigned long contact_ticks;
    double contact_true_mean[4];    /* over the last TRACTION frame's interval */
} sim_log_t;

/* Returns 0 or -errno (message on stderr). */
int sim_log_open(sim_log_t *log, const char *path, uint8_t node_id, double period_s);
void sim_log_frame(sim_log_t *log, const agv_can_frame_t *frame, bool to_node,
                   const sim_plant_t *plant);
/* Writes the row(s) due at time t_s. */
void sim_log_tick(sim_log_t *log, double t_s, const sim_plant_t *plant);
void sim_log_close(sim_log_t *log);

#endif /* SIM_LOG_H */
