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
#include "plant/plant.h"

typedef struct {
    FILE *file;
    uint8_t node_id;
    double period_s;
    double next_row_s;
    uint64_t rows;
    /* latest decoded values */
    double cmd[3];
    int cmd_world;
    double pose[3];
    double twist[3];
    double slip;
    double w_ref[4], w[4], v[4], i[4], tau[4];
    double force[3];
    int overdrive;
    int state, faults, warnings, limited_by;
    double supply_v;
} sim_log_t;

/* Returns 0 or -errno (message on stderr). */
int sim_log_open(sim_log_t *log, const char *path, uint8_t node_id, double period_s);
void sim_log_frame(sim_log_t *log, const agv_can_frame_t *frame, bool to_node);
/* Writes the row(s) due at time t_s. */
void sim_log_tick(sim_log_t *log, double t_s, const sim_plant_t *plant);
void sim_log_close(sim_log_t *log);

#endif /* SIM_LOG_H */
