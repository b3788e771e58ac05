/*
 * The in-process commander of agv_sim --scenario: a host on the simulated
 * bus that enables the controller, streams the scenario's twists as
 * TWIST_CMD at a rate (50 Hz by default, as a navigation stack would), with
 * an optional random jitter of each period, then stops and disables. Its
 * frames go through the board like any received frame (and so through the
 * board's fault injection: `--fault can-drop:P` loses some of them).
 * sim_commander_set_loss() makes the host itself lose each TWIST_CMD with a
 * probability before it reaches the bus (the enable and the final stop are
 * never lost), drawn from the commander's generator.
 */
#ifndef SIM_AGV_SIM_COMMANDER_H
#define SIM_AGV_SIM_COMMANDER_H

#include <stdbool.h>
#include <stdint.h>

#include "scenario/scenario.h"

#include "common/rng.h"

#define SIM_COMMAND_RATE_HZ 50.0 /* a typical host sends twists at 50 Hz */

typedef struct {
    uint8_t node_id;
    sim_scenario_t scenario;
    double scenario_start_s;
    double next_cmd_s;
    double period_s;          /* nominal command period */
    double jitter;            /* each period is period_s (1 +- jitter), uniform */
    sim_rng_t rng;
    uint8_t twist_counter;
    uint8_t mode_counter;
    bool enabled_sent;
    bool finished;
    double loss;              /* probability of losing a TWIST_CMD (0: none) */
    unsigned long twists_lost;
} sim_commander_t;

/* The first command goes out at first_s (after the node has left BOOT);
 * then one every 1 / rate_hz s, each period scaled by a uniform random
 * factor in [1 - jitter, 1 + jitter] (jitter in [0, 1); seed for it). */
void sim_commander_init(sim_commander_t *c, uint8_t node_id, const sim_scenario_t *scenario,
                        double first_s, double rate_hz, double jitter, uint64_t seed);

/* Each TWIST_CMD is lost (not sent; its counter value is used up) with
 * probability loss in [0, 1]. */
void sim_commander_set_loss(sim_commander_t *c, double loss);

/* Called every tick with the simulated time: sends what is due. */
void sim_commander_tick(sim_commander_t *c, double t_s);

#endif /* SIM_AGV_SIM_COMMANDER_H */
