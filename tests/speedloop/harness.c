/* Options, controller and plant set-up, summary lines (speedloop.h). */
#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "speedloop.h"

sim_adc_model_t speedloop_adc_model = SIM_ADC_MEAN;

void opts_default(opts_t *o, agv_preset_t preset)
{
    memset(o, 0, sizeof *o);
    o->adc_model = speedloop_adc_model;
    o->preset = preset;
    o->rate_hz = 1000.0;
    o->noise_a = 0.05;
    o->fine = 10;
    o->wheels = 4;
    o->cmd_period_s = 0.02;
    o->plant_j_scale = 1.0;
    o->plant_r_scale = 1.0;
    o->label = "";
    if (preset == AGV_PRESET_PAPER) {
        o->step_rad_s = 1.0;
        o->load_nm = 0.1;
        o->t_load_s = 4.0;
        o->t_end_s = 8.0;
    } else {
        o->step_rad_s = 6.0;
        o->load_nm = 10.0;
        o->t_load_s = 0.2;
        o->t_end_s = 0.4;
    }
}

int add_override(opts_t *o, const char *name, float value)
{
    if (o->nov >= MAX_OVERRIDES || strlen(name) >= sizeof o->ov[0].name) {
        return -EINVAL;
    }
    snprintf(o->ov[o->nov].name, sizeof o->ov[o->nov].name, "%s", name);
    o->ov[o->nov].value = value;
    o->nov++;
    return 0;
}

/* ---- controller and plant set-up ----------------------------------------------------- */

/* Parameters of the preset with the overrides; the control period follows
 * the rate where the parameter range allows it (>= 250 us). */
static int make_params(const opts_t *o, agv_params_t *p)
{
    agv_params_load_preset(p, o->preset);
    const double period_us = 1e6 / o->rate_hz;
    const double rounded = floor(period_us + 0.5);
    if (rounded >= 250.0 && fabs(rounded - period_us) < 1e-6) {
        const agv_param_desc_t *d = agv_param_find_name("control_period_us");
        if (d == NULL || agv_param_set(p, d->id, (float)rounded, false) != AGV_PARAM_OK) {
            return -EINVAL;
        }
    }
    for (int k = 0; k < o->nov; k++) {
        const agv_param_desc_t *d = agv_param_find_name(o->ov[k].name);
        if (d == NULL) {
            fprintf(stderr, "speedloop: unknown parameter %s\n", o->ov[k].name);
            return -EINVAL;
        }
        if (agv_param_set(p, d->id, o->ov[k].value, false) != AGV_PARAM_OK) {
            fprintf(stderr, "speedloop: %s = %g rejected\n", o->ov[k].name,
                    (double)o->ov[k].value);
            return -EINVAL;
        }
    }
    return 0;
}

int make_controller(const opts_t *o, agv_control_config_t *cfg)
{
    agv_params_t p;
    if (make_params(o, &p) != 0 || agv_control_config_from_params(cfg, &p) != 0) {
        return -EINVAL;
    }
    const double dt = 1.0 / o->rate_hz;
    if (fabs((double)cfg->dt_s - dt) > 1e-9) {
        /* Faster than the parameter range allows (study only): rebuild the
         * rate-dependent parts of the configuration for this period. */
        agv_control_config_set_dt(cfg, (float)dt);
    }
    return 0;
}

int make_plant(const opts_t *o, sim_plant_t *plant, sim_support_t support)
{
    sim_plant_params_t pp;
    const sim_plant_preset_t sp =
        o->preset == AGV_PRESET_PAPER ? SIM_PRESET_PAPER : SIM_PRESET_DEFAULT;
    if (sim_plant_params_from_preset(&pp, sp) != 0) {
        return -EINVAL;
    }
    if (o->preset == AGV_PRESET_PAPER && !o->paper_wheel_j) {
        /* Table 1's J is the whole drive train of the paper's model: the
         * reference figures (docs/model.md, PID on the Table 1 plant) are for
         * exactly that plant. */
        pp.wheel_inertia_kg_m2 = 0.0;
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        pp.motor[k].inertia_kg_m2 *= o->plant_j_scale;
        pp.motor[k].resistance_ohm *= o->plant_r_scale;
    }
    pp.current_noise_sigma_a = o->noise_a;
    pp.adc_model = o->adc_model;
    if (sim_plant_init(plant, &pp) != 0) {
        return -EINVAL;
    }
    sim_plant_set_support(plant, support);
    return 0;
}

void read_inputs(const sim_plant_t *plant, agv_control_input_t *in)
{
    const sim_plant_sensors_t *s = sim_plant_sensors(plant);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        in->encoder_counts[k] = s->encoder_counts[k];
        in->current_a[k] = (float)s->current_a[k];
    }
    in->supply_v = (float)s->supply_v;
}

void drive(sim_plant_t *plant, const agv_control_output_t *out, bool enabled)
{
    double duty[AGV_WHEEL_COUNT];
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        duty[k] = (double)out->duty[k];
    }
    sim_plant_set_bridges(plant, enabled ? AGV_BRIDGE_DRIVE : AGV_BRIDGE_COAST, duty);
}

void sum_add(summary_t *s, const char *key, double v)
{
    if (s->n < 64) {
        snprintf(s->keys[s->n], sizeof s->keys[0], "%s", key);
        s->vals[s->n] = v;
        s->n++;
    }
}

void sum_emit(const summary_t *s, const opts_t *o, const char *run)
{
    printf("run=%s label=%s", run, o->label);
    for (int k = 0; k < s->n; k++) {
        printf(" %s=%.9g", s->keys[k], s->vals[k]);
    }
    printf("\n");
    if (o->summary != NULL) {
        FILE *f = fopen(o->summary, "a");
        if (f == NULL) {
            perror(o->summary);
            return;
        }
        fprintf(f, "run=%s,label=%s", run, o->label);
        for (int k = 0; k < s->n; k++) {
            fprintf(f, ",%s=%.9g", s->keys[k], s->vals[k]);
        }
        fprintf(f, "\n");
        fclose(f);
    }
}

double sum_get(const summary_t *s, const char *key)
{
    for (int k = 0; k < s->n; k++) {
        if (strcmp(s->keys[k], key) == 0) {
            return s->vals[k];
        }
    }
    return NAN;
}


int trace_open(const char *path, const char *header, FILE **out)
{
    *out = NULL;
    if (path == NULL) {
        return 0;
    }
    *out = fopen(path, "w");
    if (*out == NULL) {
        perror(path);
        return -EIO;
    }
    fprintf(*out, "%s\n", header);
    return 0;
}
