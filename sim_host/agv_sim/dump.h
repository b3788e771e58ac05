/*
 * agv_sim --dump-params --json: the controller's parameter table and the
 * plant's constants for one preset, so that tools (the Python generators in sim_host/tools)
 * read them from the program instead of parsing C.
 */
#ifndef SIM_AGV_SIM_DUMP_H
#define SIM_AGV_SIM_DUMP_H

#include <stdio.h>

#include "plant/plant.h"

void sim_dump_params_json(FILE *out, sim_plant_preset_t preset);

#endif /* SIM_AGV_SIM_DUMP_H */
