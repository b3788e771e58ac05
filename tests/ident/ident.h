/*
 * The identification harness (tests/ident): src/motor_ident.c driven per
 * control tick against the simulated plant on the jack stand (no CAN),
 * then the self-tuned speed loop on the same plant. Files:
 *   plant.c   the mismatched plant (per-motor draws, a reversed motor)
 *   run.c     one identification run, one jack-stand step per wheel
 *   check.c   the asserted suite (make test-ident): criteria, every abort path
 *   main.c    the command line
 * Host test code: double precision; the identification and the controller
 * are the float firmware.
 */
#ifndef IDENT_HARNESS_H
#define IDENT_HARNESS_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "agv/motor_ident.h"
#include "agv/params.h"
#include "plant/plant.h"

/* ---- plant.c ------------------------------------------------------------------------- */

typedef struct {
    uint64_t seed;          /* the per-motor draws (0: every motor nominal) */
    double spread;          /* factors uniform in [1 - spread, 1 + spread] */
    bool tied;              /* Kt drawn with Ke (the prior's Kt/Ke holds), else independent */
    bool corners;           /* instead of draws: each motor at a corner of the +-spread box */
    int reversed;           /* wheel 0..3 with swapped leads, -1: none */
    int encoder_reversed;   /* wheel 0..3 whose encoder counts the other way, -1: none */
    double coulomb_nm;      /* nominal Coulomb friction (the preset has none) */
    double noise_a;         /* current noise sigma */
    double supply_r_ohm;    /* source resistance: the bus ripples with the load */
    double supply_noise_v;  /* supply sensor noise sigma */
    uint64_t noise_seed;
} plant_spec_t;

void plant_spec_default(plant_spec_t *ps);
/* The plant of ps on the jack stand, at rest. 0 or -EINVAL. */
int make_ident_plant(const plant_spec_t *ps, sim_plant_t *pl);
/* Motor k's true values in the order of agv_ident_value_t (J: motor + wheel). */
void plant_truth_values(const sim_plant_t *pl, int k, double v[AGV_IDV_COUNT]);

/* ---- run.c ---------------------------------------------------------------------------- */

/* Called before each tick's identification step: may inject faults, set
 * in->abort, force a bridge open (coast[k]) or change the readings. */
typedef void (*tick_hook_t)(void *ctx, uint32_t tick, const agv_ident_state_t *st,
                            sim_plant_t *pl, agv_ident_input_t *in, bool coast[AGV_WHEEL_COUNT]);

typedef struct {
    agv_ident_state_t st;
    uint32_t ticks;
    double duration_s;
    double peak_current_true_a;  /* largest |i| of the plant, sampled 10 per tick */
    double peak_speed_true_rad_s;
    double abort_time_s;         /* first tick not RUNNING */
    double current_after_abort_a;/* largest |i| 20 ms after the abort */
    bool coasted_after_abort;    /* every bridge open from the abort on */
} ident_run_t;

int run_identification(sim_plant_t *pl, const agv_params_t *p, uint8_t motor_mask,
                       tick_hook_t hook, void *ctx, FILE *trace, ident_run_t *out);

typedef struct {
    double bound_s;        /* the plant motor's exact 2 % band bound (tests/speedloop) */
    double settle_s;       /* 2 % settling of the true speed (NAN: never) */
    double overshoot_pct;
    double ss_err_pct;     /* mean error over the second half */
    double peak_rad_s;
} step_result_t;

/* The loop of docs/speed-loop.md's jack-stand step: no ramp, no current
 * limit. */
void jack_step_overrides(agv_params_t *p);
/* WHEEL_CMD 0 -> w_target on wheel k only, 0.2 s, on a fresh plant of ps
 * with controller p. 0 or -EINVAL. */
int run_step_wheel(const plant_spec_t *ps, const agv_params_t *p, int k, double w_target,
                   step_result_t *r);

/* The parameters the node applies after run r on live parameters p: every
 * stage of agv_ident_stage in turn (src/node_ident.c's sequence), with the
 * wheel inertia of the identification's configuration. 0 or -EINVAL. */
int stage_as_node(const agv_params_t *p, const ident_run_t *r, agv_params_t *out);

/* ---- check.c --------------------------------------------------------------------------- */
int check_suite(void);

#endif /* IDENT_HARNESS_H */
