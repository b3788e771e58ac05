/* agv_sim's command line (options.h). */
#include "agv_sim/options.h"

#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "agv/can_protocol.h"
#include "agv_sim/commander.h"

void sim_options_usage(FILE *out)
{
    char faults[2048];
    sim_faults_usage(faults, sizeof faults);
    fputs("usage: agv_sim [options]\n"
          "  --can IFACE         drive the firmware over SocketCAN (e.g. vcan0)\n"
          "  --scenario SPEC     in-process host: turning[:left|right][,follow][,v0=V] or\n"
          "                      step:vx=V,vy=V,wz=W,t0=S (see docs/simulation.md)\n"
          "  --lockstep          virtual time as fast as possible (deterministic)\n"
          "  --duration S        stop after S simulated seconds (default: scenario end + 1 s,\n"
          "                      or until SIGINT/SIGTERM)\n"
          "  --preset NAME       default | paper (controller parameters and plant)\n"
          "  --node-id N         CAN node id 0..7 (default 1)\n"
          "  --log FILE.csv      decoded telemetry and plant truth every 10 ms\n"
          "  --nv FILE           persistent parameter storage (two slots)\n"
          "  --jack-stand        wheels off the ground\n"
          "  --current-noise A   sigma of the current measurement noise\n"
          "  --mismatch K[:W]=F  scale a plant parameter: R, L, Kt, Ke, J, b (every motor,\n"
          "                      or motor W = 1..4), mass, mu (rolling), grip (traction);\n"
          "                      Tc[:W]=NM sets the drive train's Coulomb friction [N m]\n"
          "  --reverse-motor W   wheel W's motor leads swapped at the bridge (repeatable)\n"
          "  --payload KG        extra mass on the body, unknown to the controller\n"
          "  --supply V          source voltage (default: the preset's)\n"
          "  --supply-r OHM      internal resistance of the supply (sag under load)\n"
          "  --current-lsb A     current ADC quantisation step\n"
          "  --supply-noise V    sigma of the supply measurement noise\n"
          "  --cmd-loss P        --scenario: each TWIST_CMD lost with probability P\n"
          "  --integrator NAME   fast (default) | reference: the plant's integrator\n"
          "  --adc end|mean      current and supply readings: a sample at the end of the tick,\n"
          "                      or the tick's mean (default), as the board's HAL\n"
          "  --adc-rc S          --adc mean: the supply divider's RC (default 0.9e-3, 0: none)\n"
          "  --summary           print one line of run metrics at the end (sweeps)\n"
          "  --set NAME=VALUE    a controller parameter in the stored image (repeatable)\n"
          "  --seed N            noise seed\n"
          "  --cmd-rate HZ       the in-process commander's TWIST_CMD rate (1..1000, default 50)\n"
          "  --cmd-jitter F      each command period scaled by 1 +- F, uniform (0..0.9)\n"
          "  --dump-params --json  print the parameter table and the plant constants of\n"
          "                      the preset as JSON, then exit\n"
          "  --fault SPEC        inject a fault (repeatable); SPEC is\n"
          "                      KIND[:WHEEL][:VALUE][@START[+DURATION]], one of\n",
          out);
    fputs(faults, out);
}

/* Prints "agv_sim: " and the message (fmt has one %s for arg); returns 2. */
static int usage_error(const char *fmt, const char *arg)
{
    fputs("agv_sim: ", stderr);
    fprintf(stderr, fmt, arg);
    fputc('\n', stderr);
    return 2;
}

static int usage_message(const char *msg) { return usage_error("%s", msg); }

/* A whole, finite number (strtod without trailing junk). */
static bool parse_number(const char *s, double lo, double hi, double *out)
{
    char *end = NULL;
    const double v = strtod(s, &end);
    if (end == s || *end != '\0' || !isfinite(v) || v < lo || v > hi) {
        return false;
    }
    *out = v;
    return true;
}

static bool parse_seed(const char *s, uint64_t *out)
{
    char *end = NULL;
    errno = 0;
    const unsigned long long v = strtoull(s, &end, 0);
    if (end == s || *end != '\0' || errno != 0 || s[0] == '-') {
        return false;
    }
    *out = (uint64_t)v;
    return true;
}

/* One option with its argument; returns 0, or 2 on a usage error. */
static int take_option(int opt, const char *arg, sim_options_t *o, sim_fault_schedule_t *faults)
{
    double v = 0.0;
    char why[160];
    switch (opt) {
    case 'c': o->can_iface = arg; return 0;
    case 's': o->scenario_spec = arg; return 0;
    case 'l': o->lockstep = true; return 0;
    case 'o': o->log_path = arg; return 0;
    case 'v': o->nv_path = arg; return 0;
    case 'j': o->support = SIM_JACK_STAND; return 0;
    case 'D': o->dump_params = true; return 0;
    case 'd':
        if (!parse_number(arg, 1e-3, 1e7, &o->duration_s)) {
            return usage_error("--duration: '%s' is not a time in s (0.001 .. 1e7)", arg);
        }
        return 0;
    case 'p':
        if (strcmp(arg, "paper") == 0 || strcmp(arg, "default") == 0) {
            o->preset = strcmp(arg, "paper") == 0 ? SIM_PRESET_PAPER : SIM_PRESET_DEFAULT;
            return 0;
        }
        return usage_error("unknown preset '%s' (default | paper)", arg);
    case 'n':
        if (!parse_number(arg, 0.0, (double)AGV_CAN_NODE_MAX, &v) || v != floor(v)) {
            return usage_error("--node-id must be 0..7, not '%s'", arg);
        }
        o->node_id = (uint8_t)v;
        return 0;
    case 'i':
        if (!parse_number(arg, 0.0, 1e3, &o->current_noise_a)) {
            return usage_error("--current-noise: '%s' is not a current in A (0 .. 1000)", arg);
        }
        return 0;
    case 'm':
        if (o->mismatch_count >= SIM_OPTIONS_MISMATCH_MAX) {
            return usage_error("at most 32 --mismatch options (%s)", arg);
        }
        o->mismatch[o->mismatch_count++] = arg;
        return 0;
    case 'W':
        if (!parse_number(arg, 1.0, 4.0, &v) || v != floor(v)) {
            return usage_error("--reverse-motor: '%s' is not a wheel 1..4", arg);
        }
        o->reversed_motors |= (uint8_t)(1u << (unsigned)(v - 1.0));
        return 0;
    case 'P':
        if (o->set_count >= SIM_OPTIONS_SET_MAX) {
            return usage_error("at most 32 --set options (%s)", arg);
        }
        o->set[o->set_count++] = arg;
        return 0;
    case 'S':
        return parse_seed(arg, &o->seed) ? 0 : usage_error("--seed: '%s' is not a number", arg);
    case 'G':
        return parse_number(arg, 0.0, 1e4, &o->payload_kg)
                   ? 0
                   : usage_error("--payload: '%s' is not a mass in kg (0 .. 10000)", arg);
    case 'V':
        return parse_number(arg, 1.0, 100.0, &o->supply_v)
                   ? 0
                   : usage_error("--supply: '%s' is not a voltage (1 .. 100)", arg);
    case 'Q':
        return parse_number(arg, 0.0, 10.0, &o->supply_r_ohm)
                   ? 0
                   : usage_error("--supply-r: '%s' is not a resistance (0 .. 10 ohm)", arg);
    case 'q':
        return parse_number(arg, 0.0, 100.0, &o->current_lsb_a)
                   ? 0
                   : usage_error("--current-lsb: '%s' is not a current (0 .. 100 A)", arg);
    case 'N':
        return parse_number(arg, 0.0, 100.0, &o->supply_noise_v)
                   ? 0
                   : usage_error("--supply-noise: '%s' is not a voltage (0 .. 100)", arg);
    case 'L':
        return parse_number(arg, 0.0, 1.0, &o->cmd_loss)
                   ? 0
                   : usage_error("--cmd-loss: '%s' is not a probability (0 .. 1)", arg);
    case 'M': o->summary = true; return 0;
    case 'I':
        if (strcmp(arg, "fast") == 0 || strcmp(arg, "reference") == 0) {
            o->integrator = strcmp(arg, "reference") == 0 ? SIM_INTEGRATOR_REFERENCE
                                                           : SIM_INTEGRATOR_FAST;
            return 0;
        }
        return usage_error("unknown integrator '%s' (fast | reference)", arg);
    case 'A':
        return sim_adc_model_parse(arg, &o->adc_model) == 0
                   ? 0
                   : usage_error("unknown ADC model '%s' (end | mean)", arg);
    case 'C':
        return parse_number(arg, 0.0, 1.0, &o->adc_rc_s)
                   ? 0
                   : usage_error("--adc-rc: '%s' is not a time constant in s (0 .. 1)", arg);
    case 'R':
        if (!parse_number(arg, 1.0, 1000.0, &o->cmd_rate_hz)) {
            return usage_error("--cmd-rate: '%s' is not a rate in Hz (1 .. 1000)", arg);
        }
        return 0;
    case 'T':
        if (!parse_number(arg, 0.0, 0.9, &o->cmd_jitter)) {
            return usage_error("--cmd-jitter: '%s' is not a fraction (0 .. 0.9)", arg);
        }
        return 0;
    case 'f':
        if (sim_faults_add(faults, arg, why, sizeof why) != 0) {
            fprintf(stderr, "agv_sim: bad --fault '%s': %s\n", arg, why);
            return 2;
        }
        return 0;
    default:
        sim_options_usage(stderr);
        return 2;
    }
}

int sim_options_parse(int argc, char **argv, sim_options_t *o, sim_fault_schedule_t *faults)
{
    static const struct option options[] = {
        {"can", required_argument, NULL, 'c'},      {"scenario", required_argument, NULL, 's'},
        {"lockstep", no_argument, NULL, 'l'},       {"duration", required_argument, NULL, 'd'},
        {"preset", required_argument, NULL, 'p'},   {"node-id", required_argument, NULL, 'n'},
        {"log", required_argument, NULL, 'o'},      {"nv", required_argument, NULL, 'v'},
        {"jack-stand", no_argument, NULL, 'j'},     {"current-noise", required_argument, NULL, 'i'},
        {"mismatch", required_argument, NULL, 'm'}, {"seed", required_argument, NULL, 'S'},
        {"fault", required_argument, NULL, 'f'},    {"help", no_argument, NULL, 'h'},
        {"dump-params", no_argument, NULL, 'D'},    {"json", no_argument, NULL, 'J'},
        {"cmd-rate", required_argument, NULL, 'R'}, {"cmd-jitter", required_argument, NULL, 'T'},
        {"set", required_argument, NULL, 'P'},
        {"integrator", required_argument, NULL, 'I'}, {"payload", required_argument, NULL, 'G'},
        {"supply", required_argument, NULL, 'V'},     {"supply-r", required_argument, NULL, 'Q'},
        {"current-lsb", required_argument, NULL, 'q'},
        {"supply-noise", required_argument, NULL, 'N'},
        {"cmd-loss", required_argument, NULL, 'L'},   {"summary", no_argument, NULL, 'M'},
        {"reverse-motor", required_argument, NULL, 'W'},
        {"adc", required_argument, NULL, 'A'},        {"adc-rc", required_argument, NULL, 'C'},
        {NULL, 0, NULL, 0}};
    memset(o, 0, sizeof *o);
    o->duration_s = -1.0;
    o->node_id = AGV_CAN_NODE_DEFAULT;
    o->seed = 1;
    o->cmd_rate_hz = SIM_COMMAND_RATE_HZ;
    o->adc_rc_s = -1.0;
    o->adc_model = SIM_ADC_MEAN; /* the board's ADC */
    sim_faults_init(faults, 0);
    bool json = false;
    int opt;
    while ((opt = getopt_long(argc, argv, "h", options, NULL)) != -1) {
        if (opt == 'h') {
            sim_options_usage(stdout);
            return 1;
        }
        if (opt == 'J') {
            json = true;
            continue;
        }
        const int rc = take_option(opt, optarg, o, faults);
        if (rc != 0) {
            return rc;
        }
    }
    if (optind < argc) {
        return usage_error("unexpected argument '%s'", argv[optind]);
    }
    if (o->dump_params && !json) {
        return usage_message("--dump-params needs --json (the only format)");
    }
    if (!o->dump_params && o->can_iface == NULL && o->scenario_spec == NULL) {
        sim_options_usage(stderr);
        return usage_message("give --can IFACE, --scenario SPEC, or both");
    }
    /* The CAN fault draws have their own sequence, independent of the
     * plant's noise but given by the same seed. */
    sim_rng_seed(&faults->rng, o->seed ^ 0xC0FFEEull);
    return 0;
}

int sim_options_apply_mismatch(sim_plant_params_t *p, const char *spec)
{
    char key[16];
    double f = 0.0;
    char tail = 0;
    if (sscanf(spec, "%15[^=]=%lf%c", key, &f, &tail) != 2 || !isfinite(f) || !(f >= 0.0)) {
        return -EINVAL;
    }
    /* K:W names motor W (1..4) only. */
    int first = 0, last = AGV_WHEEL_COUNT - 1;
    char *colon = strchr(key, ':');
    if (colon != NULL) {
        *colon = '\0';
        const char *w = colon + 1;
        if (w[0] < '1' || w[0] > '0' + AGV_WHEEL_COUNT || w[1] != '\0') {
            return -EINVAL;
        }
        first = last = w[0] - '1';
    }
    const bool per_motor = colon != NULL;
    if (!(f > 0.0) && strcmp(key, "Tc") != 0) {
        return -EINVAL; /* a factor; only Tc, a value, may be 0 */
    }
    if (strcmp(key, "mass") == 0 && !per_motor) {
        p->body_mass_kg *= f;
        return 0;
    }
    if (strcmp(key, "mu") == 0 && !per_motor) {
        p->rolling_mu *= f;
        return 0;
    }
    if (strcmp(key, "grip") == 0 && !per_motor) {
        p->traction_mu *= f;
        return 0;
    }
    for (int i = first; i <= last; i++) {
        sim_motor_params_t *m = &p->motor[i];
        if (strcmp(key, "Tc") == 0) {
            m->coulomb_nm = f;
            continue;
        }
        double *field = strcmp(key, "R") == 0    ? &m->resistance_ohm
                        : strcmp(key, "L") == 0  ? &m->inductance_h
                        : strcmp(key, "Kt") == 0 ? &m->torque_const_nm_a
                        : strcmp(key, "Ke") == 0 ? &m->back_emf_v_s_rad
                        : strcmp(key, "J") == 0  ? &m->inertia_kg_m2
                        : strcmp(key, "b") == 0  ? &m->viscous_nm_s_rad
                                                 : NULL;
        if (field == NULL) {
            return -EINVAL;
        }
        *field *= f;
    }
    return 0;
}

int sim_options_apply_set(agv_params_t *p, const char *spec)
{
    char name[48];
    const char *eq = strchr(spec, '=');
    char *end = NULL;
    const double v = eq != NULL ? strtod(eq + 1, &end) : 0.0;
    if (eq == NULL || (size_t)(eq - spec) >= sizeof name || end == eq + 1 || *end != '\0') {
        fprintf(stderr, "agv_sim: --set '%s' is not NAME=VALUE\n", spec);
        return -EINVAL;
    }
    memcpy(name, spec, (size_t)(eq - spec));
    name[eq - spec] = '\0';
    const agv_param_desc_t *d = agv_param_find_name(name);
    if (d == NULL) {
        fprintf(stderr, "agv_sim: --set: no parameter '%s' (agvctl params lists them)\n", name);
        return -EINVAL;
    }
    if (agv_param_set(p, d->id, (float)v, false) != AGV_PARAM_OK) {
        fprintf(stderr, "agv_sim: --set %s=%g: refused (range %g .. %g)\n", name, v,
                (double)d->min, (double)d->max);
        return -EINVAL;
    }
    return 0;
}
