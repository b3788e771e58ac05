/*
 * agv_sim's command line: what to simulate and how (see sim_options_usage).
 */
#ifndef SIM_AGV_SIM_OPTIONS_H
#define SIM_AGV_SIM_OPTIONS_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "agv/params.h"
#include "faults/faults.h"
#include "plant/plant.h"

#define SIM_OPTIONS_MISMATCH_MAX 32
#define SIM_OPTIONS_SET_MAX 32

typedef struct {
    sim_plant_preset_t preset;   /* controller parameters and plant */
    const char *can_iface;       /* NULL: no SocketCAN */
    const char *scenario_spec;   /* NULL: no in-process host */
    bool lockstep;
    double duration_s;           /* < 0: not given */
    uint8_t node_id;
    const char *log_path;
    const char *nv_path;
    sim_support_t support;
    double current_noise_a;
    uint64_t seed;
    const char *mismatch[SIM_OPTIONS_MISMATCH_MAX];
    int mismatch_count;
    uint8_t reversed_motors;     /* --reverse-motor W: bit W-1, leads swapped */
    const char *set[SIM_OPTIONS_SET_MAX];  /* --set NAME=VALUE: stored parameters */
    int set_count;
    bool dump_params;            /* --dump-params --json */
    double cmd_rate_hz;          /* the commander's rate */
    double cmd_jitter;           /* its period jitter, fraction */
    double cmd_loss;             /* --cmd-loss: each TWIST_CMD lost with this probability */
    sim_integrator_t integrator; /* --integrator (default fast) */
    sim_adc_model_t adc_model;   /* --adc (default mean, the board's) */
    double adc_rc_s;             /* --adc-rc: the supply RC (< 0: the preset's) */
    /* plant conditions beyond --mismatch */
    double payload_kg;           /* --payload: unknown to the controller */
    double supply_v;             /* --supply: source voltage (0: the preset's) */
    double supply_r_ohm;         /* --supply-r: internal resistance */
    double current_lsb_a;        /* --current-lsb: ADC quantisation */
    double supply_noise_v;       /* --supply-noise */
    bool summary;                /* --summary: one line of run metrics (sweep/metrics.h) */
} sim_options_t;

/* Parses argv into *o and the --fault specs into *faults (initialised
 * here, seeded from --seed). Returns 0 to run, 1 when the program should
 * exit 0 (--help printed), 2 on a usage error (message printed). */
int sim_options_parse(int argc, char **argv, sim_options_t *o, sim_fault_schedule_t *faults);

void sim_options_usage(FILE *out);

/* --set NAME=VALUE: writes parameter NAME of the stored image with the
 * firmware's own checks. Returns 0 or -EINVAL (message printed). */
int sim_options_apply_set(agv_params_t *p, const char *spec);

/* --mismatch K[:W]=F: scales plant parameter K by F > 0: R, L, Kt, Ke, J,
 * b of every motor, or of motor W (1..4) only; mass (body), mu (rolling
 * resistance), grip (traction_mu); Tc[:W]=NM sets the drive train's Coulomb
 * friction [N m] (the presets have none). Returns 0 or -EINVAL. */
int sim_options_apply_mismatch(sim_plant_params_t *p, const char *spec);

#endif /* SIM_AGV_SIM_OPTIONS_H */
