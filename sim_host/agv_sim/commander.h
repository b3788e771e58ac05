/*
 * The in-process commander of agv_sim --scenario: a host on the simulated
 * bus that enables the controller, streams the scenario's twists as
 * TWIST_CMD at 50 Hz (as a navigation stack would), then stops and
 * disables. Its frames go through the board like any received frame.
 *
 * A less regular host (sim_commander_set_timing): another command rate,
 * send times with a uniform jitter of +-jitter_s around the nominal grid
 * (each send still waits for the next control tick at or after its time,
 * and never before the previous one), and a probability of losing each
 * TWIST_CMD before it reaches the bus (the enable and the final stop are
 * never lost). Drawn from the commander's own generator (seeded from
 * --seed): the same seed gives the same sends.
 */
#ifndef SIM_AGV_SIM_COMMANDER_H
#define SIM_AGV_SIM_COMMANDER_H

#include <stdbool.h>
#include <stdint.h>

#include "common/rng.h"
#include "scenario/scenario.h"

#define SIM_COMMAND_PERIOD_S 0.02 /* a typical host sends twists at 50 Hz */

typedef struct {
    uint8_t node_id;
    sim_scenario_t scenario;
    double scenario_start_s;
    double next_cmd_s;     /* nominal time of the next send */
    double due_s;          /* next_cmd_s with its jitter */
    uint8_t twist_counter;
    uint8_t mode_counter;
    bool enabled_sent;
    bool finished;
    double period_s;       /* SIM_COMMAND_PERIOD_S unless set */
    double jitter_s;
    double loss;           /* probability of losing a TWIST_CMD */
    sim_rng_t rng;
    unsigned long twists_sent, twists_lost;
} sim_commander_t;

/* The first command goes out at first_s (after the node has left BOOT). */
void sim_commander_init(sim_commander_t *c, uint8_t node_id, const sim_scenario_t *scenario,
                        double first_s);

/* Command period (> 0), send jitter (>= 0, below half the period) and
 * loss probability (0..1); the generator's seed. */
void sim_commander_set_timing(sim_commander_t *c, double period_s, double jitter_s, double loss,
                              uint64_t seed);

/* Called every tick with the simulated time: sends what is due. */
void sim_commander_tick(sim_commander_t *c, double t_s);

#endif /* SIM_AGV_SIM_COMMANDER_H */
