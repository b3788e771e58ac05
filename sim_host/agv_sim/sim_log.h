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
} sim_log_t;

/* Returns 0 or -errno (message on stderr). */
int sim_log_open(sim_log_t *log, const char *path, uint8_t node_id, double period_s);
void sim_log_frame(sim_log_t *log, const agv_can_frame_t *frame, bool to_node,
                   const sim_plant_t *plant);
/* Writes the row(s) due at time t_s. */
void sim_log_tick(sim_log_t *log, double t_s, const sim_plant_t *plant);
void sim_log_close(sim_log_t *log);

#endif /* SIM_LOG_H */
