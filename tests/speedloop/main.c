/*
 * speedloop: the firmware's speed loop, closed around the simulated plant.
 *
 * Runs the real agv_control_step() (configuration from a parameter preset
 * plus overrides) against sim_host/plant/plant.c at a chosen control rate. Each
 * tick: read the plant's latched sensors (encoder counts, noisy currents,
 * supply) at t_k, compute, drive the bridges with the duty over
 * [t_k, t_k + dt) while the plant integrates. Everything is judged on the
 * plant's TRUE wheel speed, sampled `fine` times per tick.
 *
 * Runs:
 *   bound     minimum-time bounds of the plant's motor model (no controller)
 *   step      jack stand, WHEELS command 0 -> W at t = 0, then a load-torque
 *             step; rise, overshoot, settling, steady-state error, dip,
 *             recovery
 *   ideal     the preset's PID on the exact linear motor model with a perfect
 *             speed measurement (the convention of the reference figures in
 *             docs/model.md, PID on the Table 1 plant)
 *   turning   on the ground, the turning scenario (TWIST_WORLD), RMS of
 *             W_true - W_ref over all wheels and ticks
 *   check     the asserted suite (make test-speedloop)
 *
 * Output: one "key=value" summary line per run on stdout (also appended to
 * --summary FILE as a CSV row), and a per-sample trace with --trace FILE.
 *
 * Files: see speedloop.h.
 *
 * Host test code: double precision for the plant and the metrics; the
 * controller itself is the float firmware.
 */
#include <errno.h>
#include <stddef.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "speedloop.h"

/* ---- command line ------------------------------------------------------------------- */

static void usage(void)
{
    fprintf(stderr,
            "usage: speedloop RUN [options]\n"
            "  RUN: bound | step | ideal | turning | check\n"
            "  --preset default|paper   parameter preset and plant (default: default)\n"
            "  --rate HZ                control rate (default 1000)\n"
            "  --set NAME=VALUE         parameter override (repeatable)\n"
            "  --noise A                current-measurement noise sigma (default 0.05)\n"
            "  --step W                 speed step [rad/s]\n"
            "  --load NM --t-load S     load-torque step and its time after the step\n  --t-back S               the target back to 0 this long after the step\n"
            "  --t-end S                run length after the step\n"
            "  --wheels 1|4             stepped wheels\n"
            "  --fine N                 truth samples per tick (default 10)\n"
            "  --cmd-period S           turning: host command period (default 0.02)\n"
            "  --scenario SPEC          turning spec (default turning)\n"
            "  --plant-j-scale X --plant-r-scale X   plant mismatch study\n"
            "  --adc end|mean           the plant's ADC model (default mean; also: check --adc end|mean)\n"
            "  --trace FILE --summary FILE --label NAME\n");
}

/* Numeric options: name, field. */
typedef struct {
    const char *name;
    size_t offset; /* of a double in opts_t */
} num_opt_t;

static const num_opt_t k_num_opts[] = {
    {"--rate", offsetof(opts_t, rate_hz)},         {"--noise", offsetof(opts_t, noise_a)},
    {"--step", offsetof(opts_t, step_rad_s)},      {"--load", offsetof(opts_t, load_nm)},
    {"--t-load", offsetof(opts_t, t_load_s)},      {"--t-end", offsetof(opts_t, t_end_s)},
    {"--t-back", offsetof(opts_t, t_back_s)},
    {"--cmd-period", offsetof(opts_t, cmd_period_s)},
    {"--plant-j-scale", offsetof(opts_t, plant_j_scale)},
    {"--plant-r-scale", offsetof(opts_t, plant_r_scale)},
};

/* --set NAME=VALUE. Returns 0 or -EINVAL. */
static int parse_set(opts_t *o, const char *v)
{
    char name[48];
    const char *eq = strchr(v, '=');
    if (eq == NULL || (size_t)(eq - v) >= sizeof name) {
        return -EINVAL;
    }
    memcpy(name, v, (size_t)(eq - v));
    name[eq - v] = '\0';
    return add_override(o, name, strtof(eq + 1, NULL));
}

/* One option with its value v. Returns 0 or -EINVAL. */
static int parse_option(opts_t *o, const char *a, const char *v, const char **spec)
{
    for (size_t k = 0; k < sizeof k_num_opts / sizeof k_num_opts[0]; k++) {
        if (strcmp(a, k_num_opts[k].name) == 0) {
            double *field = (double *)(void *)((char *)o + k_num_opts[k].offset);
            *field = strtod(v, NULL);
            return 0;
        }
    }
    if (strcmp(a, "--preset") == 0) {
        return 0; /* read before the defaults */
    } else if (strcmp(a, "--set") == 0) {
        return parse_set(o, v);
    } else if (strcmp(a, "--wheels") == 0) {
        o->wheels = atoi(v) == 1 ? 1 : 4;
    } else if (strcmp(a, "--fine") == 0) {
        o->fine = atoi(v) > 0 ? atoi(v) : 1;
    } else if (strcmp(a, "--scenario") == 0) {
        *spec = v;
    } else if (strcmp(a, "--trace") == 0) {
        o->trace = v;
    } else if (strcmp(a, "--summary") == 0) {
        o->summary = v;
    } else if (strcmp(a, "--label") == 0) {
        o->label = v;
    } else if (strcmp(a, "--adc") == 0) {
        return sim_adc_model_parse(v, &o->adc_model);
    } else {
        return -EINVAL;
    }
    return 0;
}

/* The preset first: the other defaults depend on it. */
static agv_preset_t preset_of(int argc, char **argv)
{
    for (int k = 2; k + 1 < argc; k++) {
        if (strcmp(argv[k], "--preset") == 0 && strcmp(argv[k + 1], "paper") == 0) {
            return AGV_PRESET_PAPER;
        }
    }
    return AGV_PRESET_DEFAULT;
}

static bool is_run(const char *name)
{
    return strcmp(name, "bound") == 0 || strcmp(name, "step") == 0 ||
           strcmp(name, "ideal") == 0 || strcmp(name, "turning") == 0;
}

static int run(const char *name, const opts_t *o, const char *spec, summary_t *s)
{
    if (strcmp(name, "bound") == 0) {
        return run_bound(o, s);
    } else if (strcmp(name, "step") == 0) {
        return run_step(o, s);
    } else if (strcmp(name, "ideal") == 0) {
        return run_ideal(o, s);
    }
    return run_turning(o, s, spec);
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        usage();
        return 2;
    }
    const char *name = argv[1];
    if (strcmp(name, "check") == 0) {
        const bool adc = argc == 4 && strcmp(argv[2], "--adc") == 0;
        if ((adc && sim_adc_model_parse(argv[3], &speedloop_adc_model) != 0) ||
            (!adc && argc != 2)) {
            usage();
            return 2;
        }
        return check_suite();
    }
    opts_t o;
    opts_default(&o, preset_of(argc, argv));
    const char *spec = "turning";
    for (int k = 2; k < argc; k++) {
        if (strcmp(argv[k], "--paper-wheel-j") == 0) {
            o.paper_wheel_j = true;
        } else if (k + 1 >= argc || parse_option(&o, argv[k], argv[k + 1], &spec) != 0) {
            usage();
            return 2;
        } else {
            k++;
        }
    }
    if (!is_run(name) || !(o.rate_hz >= 10.0 && o.rate_hz <= 1e6) || !(o.t_end_s > 0.0)) {
        usage();
        return 2;
    }
    summary_t s;
    memset(&s, 0, sizeof s);
    const int rc = run(name, &o, spec, &s);
    if (rc != 0) {
        fprintf(stderr, "speedloop: run %s failed (%d)\n", name, rc);
        return 1;
    }
    sum_emit(&s, &o, name);
    return 0;
}
