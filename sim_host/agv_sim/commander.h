/*
 * The in-process commander of agv_sim --scenario: a host on the simulated
 * bus that enables the controller, streams the scenario's twists as
 * TWIST_CMD at 50 Hz (as a navigation stack would), then stops and
 * disables. Its frames go through the board like any received frame.
 */
#ifndef SIM_AGV_SIM_COMMANDER_H
#define SIM_AGV_SIM_COMMANDER_H

#include <stdbool.h>
#include <stdint.h>

#include "scenario/scenario.h"

#define SIM_COMMAND_PERIOD_S 0.02 /* a typical host sends twists at 50 Hz */

typedef struct {
    uint8_t node_id;
    sim_scenario_t scenario;
    double scenario_start_s;
    double next_cmd_s;
    uint8_t twist_counter;
    uint8_t mode_counter;
    bool enabled_sent;
    bool finished;
} sim_commander_t;

/* The first command goes out at first_s (after the node has left BOOT). */
void sim_commander_init(sim_commander_t *c, uint8_t node_id, const sim_scenario_t *scenario,
                        double first_s);

/* Called every tick with the simulated time: sends what is due. */
void sim_commander_tick(sim_commander_t *c, double t_s);

#endif /* SIM_AGV_SIM_COMMANDER_H */
