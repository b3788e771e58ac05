/*
 * The speed-loop harness (tests/speedloop): the firmware's control step
 * closed around the simulated plant. What its files share:
 *   harness.c   options, controller and plant set-up, summary lines
 *   bounds.c    the plant's linear motor model, minimum-time bounds, `bound`
 *   runs.c      the `step`, `ideal` and `turning` runs
 *   check.c     the asserted suite (`check`, make test-speedloop)
 *   main.c      the command line
 * Host test code: double precision for the plant and the metrics; the
 * controller itself is the float firmware.
 */
#ifndef SPEEDLOOP_H
#define SPEEDLOOP_H

#include <stdbool.h>
#include <stdio.h>

#include "agv/control.h"
#include "agv/params.h"
#include "plant/plant.h"

#define MAX_OVERRIDES 32
#define BAND_FRAC 0.02

/* ---- options ---------------------------------------------------------------------- */

typedef struct {
    char name[48];
    float value;
} override_t;

typedef struct {
    agv_preset_t preset;
    double rate_hz;
    double noise_a;          /* sigma of the current-measurement noise */
    int fine;                /* truth samples per control tick */
    int wheels;              /* 1: only W1 is stepped; 4: all four */
    double step_rad_s;       /* W */
    double load_nm;          /* load-torque step (0: none) */
    double t_load_s;         /* after the speed step */
    double t_end_s;          /* after the speed step */
    double t_back_s;         /* the target back to 0 this long after the step (0: never) */
    double cmd_period_s;     /* turning: host command period (0: every tick) */
    double plant_j_scale;    /* robustness study: plant inertia x this */
    double plant_r_scale;
    bool paper_wheel_j;      /* paper preset: add the wheel inertia (default off) */
    sim_adc_model_t adc_model; /* --adc: the plant's ADC model (default speedloop_adc_model) */
    const char *trace;
    const char *summary;
    const char *label;
    override_t ov[MAX_OVERRIDES];
    int nov;
} opts_t;

/* ---- summary lines --------------------------------------------------------------------- */

typedef struct {
    char keys[64][40];
    double vals[64];
    int n;
} summary_t;

/* ---- harness.c ---------------------------------------------------------------------- */
/* The ADC model opts_default() gives (SIM_ADC_END; `speedloop check --adc
 * mean` sets it for the whole suite). */
extern sim_adc_model_t speedloop_adc_model;
void opts_default(opts_t *o, agv_preset_t preset);
int add_override(opts_t *o, const char *name, float value);
int make_controller(const opts_t *o, agv_control_config_t *cfg);
int make_plant(const opts_t *o, sim_plant_t *plant, sim_support_t support);
/* The plant's latched sensors into the control input. */
void read_inputs(const sim_plant_t *plant, agv_control_input_t *in);
/* The control output's duties onto the bridges. */
void drive(sim_plant_t *plant, const agv_control_output_t *out, bool enabled);
void sum_add(summary_t *s, const char *key, double v);
void sum_emit(const summary_t *s, const opts_t *o, const char *run);
double sum_get(const summary_t *s, const char *key);
/* Opens a trace file with its header line (NULL path: no trace). Returns
 * 0, or -EIO (message printed). */
int trace_open(const char *path, const char *header, FILE **out);

/* ---- bounds.c ------------------------------------------------------------------------ */
/* Linear 2-state model of one wheel of the plant on the jack stand:
 * x = [w, i], J w' = Kt i - b w - T, L i' = V - R i - Ke w. */
typedef struct {
    double r, l, kt, ke, j, b, vmax;
    double ad[2][2], bv[2], bt[2]; /* exact ZOH over h */
    double h;
} lin_motor_t;

void lin_motor_from_plant(lin_motor_t *m, const sim_plant_t *plant, double h);
void lin_step(const lin_motor_t *m, double x[2], double v, double t_load);

typedef struct {
    double t_full_s;       /* w reaches W under full voltage (the simple bound) */
    double t_full_band_s;  /* w reaches W (1 - 2 %) under full voltage */
    double simple_settle_s;/* full voltage until W, then the holding voltage: 2 % settling */
    double simple_overshoot_pct;
    double t_band_s;       /* earliest time after which the 2 % band can hold (exact) */
    double t_eq_s;         /* earliest arrival at the equilibrium (W, holding current) */
    double rise_full_s;    /* 10-90 % under full voltage */
    double load_dip_min;   /* smallest possible dip: +Vmax from the instant of the load step */
    double load_dip_delayed; /* ... when the reaction starts one control period later */
    double load_recovery_s;/* earliest time back in the band for good (0: need not leave) */
    double load_recovery_delayed_s;
    double v_hold;
    double i_peak_full;    /* current when w reaches W under full voltage */
    double tau_e_s, wn_rad_s, zeta;
    double band_t1_s, band_d2_s; /* the band-bound trajectory: +Vmax, -Vmax, hold */
    double eq_t1_s;              /* the equilibrium trajectory's switch */
} bounds_t;

bounds_t compute_bounds(const lin_motor_t *m_in, double w_target, double load_nm,
                        double dt_ctrl);

/* ---- the runs ------------------------------------------------------------------------ */
int run_bound(const opts_t *o, summary_t *s);
int run_step(const opts_t *o, summary_t *s);
int run_ideal(const opts_t *o, summary_t *s);
int run_turning(const opts_t *o, summary_t *s, const char *spec);
int check_suite(void);

#endif /* SPEEDLOOP_H */
