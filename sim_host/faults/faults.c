/* Fault injection: the kinds, the spec parser and the schedule (faults.h). */
#include "faults/faults.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define COUNTS_MAX 1e9 /* encoder-glitch and -jitter: |N| */

/* What a kind's spec carries. */
enum {
    F_WHEEL = 1u << 0,    /* :W, 1..4 */
    F_VALUE = 1u << 1,    /* :VALUE */
    F_DURATION = 1u << 2, /* +D is required */
    F_NO_TIME = 1u << 3,  /* no @T at all */
    F_EVENT = 1u << 4,    /* happens once at T: no +D */
    F_PROB = 1u << 5      /* VALUE is a probability 0..1 */
};

typedef struct {
    const char *name;
    unsigned flags;
    const char *syntax;
    const char *meaning;
} kind_desc_t;

static const kind_desc_t k_kinds[SIM_FAULT_KIND_COUNT] = {
    [SIM_FAULT_ENCODER_DEAD] = {"encoder-dead", F_WHEEL, "encoder-dead:W@T[+D]",
                                "wheel W's counter freezes"},
    [SIM_FAULT_STALL] = {"stall", F_WHEEL, "stall:W@T[+D]", "wheel W's rotor is locked"},
    [SIM_FAULT_ENCODER_GLITCH] = {"encoder-glitch", F_WHEEL | F_VALUE | F_EVENT,
                                  "encoder-glitch:W:N@T", "W's counter jumps by N counts"},
    [SIM_FAULT_ENCODER_JITTER] = {"encoder-jitter", F_WHEEL | F_VALUE, "encoder-jitter:W:N@T[+D]",
                                  "each sample of W is off by up to +-N counts"},
    [SIM_FAULT_CURRENT_SPIKE] = {"current-spike", F_WHEEL | F_VALUE | F_DURATION,
                                 "current-spike:W:A@T+D", "A amperes added to W's current samples"},
    [SIM_FAULT_LOAD] = {"load", F_WHEEL | F_VALUE, "load:W:NM@T[+D]",
                        "an external load torque on wheel W"},
    [SIM_FAULT_SUPPLY_SAG] = {"supply-sag", F_VALUE | F_DURATION, "supply-sag:V@T+D",
                              "the source drops to V volts"},
    [SIM_FAULT_PAYLOAD] = {"payload", F_VALUE, "payload:KG@T[+D]",
                           "KG kilograms put on the body (at its centre)"},
    [SIM_FAULT_CAN_DROP] = {"can-drop", F_VALUE | F_PROB, "can-drop:P[@T[+D]]",
                            "each received frame is lost with probability P"},
    [SIM_FAULT_CAN_CORRUPT] = {"can-corrupt", F_VALUE | F_PROB, "can-corrupt:P[@T[+D]]",
                               "each received frame gets one bit flipped with probability P"},
    [SIM_FAULT_BUS_OFF] = {"bus-off", F_DURATION, "bus-off@T+D", "the CAN controller is bus-off"},
    [SIM_FAULT_ESTOP] = {"estop", F_DURATION, "estop@T+D", "the e-stop input is asserted"},
    [SIM_FAULT_NV_TEAR] = {"nv-tear", F_VALUE | F_NO_TIME, "nv-tear:N",
                           "the N-th storage write is torn half way (power loss)"},
};

void sim_faults_init(sim_fault_schedule_t *s, uint64_t seed)
{
    memset(s, 0, sizeof *s);
    sim_rng_seed(&s->rng, seed);
}

static int fail(char *err, size_t n, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int fail(char *err, size_t n, const char *fmt, ...)
{
    if (err != NULL && n > 0) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err, n, fmt, ap);
        va_end(ap);
    }
    return -EINVAL;
}

/* A finite number that ends at one of `stops` (or the string's end). */
static bool take_number(const char **p, const char *stops, double *out)
{
    char *end = NULL;
    const double v = strtod(*p, &end);
    if (end == *p || !isfinite(v) || (*end != '\0' && strchr(stops, *end) == NULL)) {
        return false;
    }
    *out = v;
    *p = end;
    return true;
}

static int parse_kind(const char **p, sim_fault_kind_t *kind)
{
    const size_t len = strcspn(*p, ":@");
    for (int k = 0; k < SIM_FAULT_KIND_COUNT; k++) {
        if (strlen(k_kinds[k].name) == len && strncmp(*p, k_kinds[k].name, len) == 0) {
            *kind = (sim_fault_kind_t)k;
            *p += len;
            return 0;
        }
    }
    return -EINVAL;
}

/* The ":W" and ":VALUE" fields. */
static int parse_fields(const char **p, const kind_desc_t *d, sim_fault_t *f, char *err, size_t n)
{
    double v = 0.0;
    if (d->flags & F_WHEEL) {
        if (**p != ':' || (++*p, !take_number(p, ":@", &v)) || v != floor(v) || v < 1.0 ||
            v > (double)AGV_WHEEL_COUNT) {
            return fail(err, n, "%s needs a wheel 1..%d: %s", d->name, AGV_WHEEL_COUNT,
                        d->syntax);
        }
        f->wheel = (int)v - 1;
    }
    if (d->flags & F_VALUE) {
        if (**p != ':' || (++*p, !take_number(p, "@", &f->value))) {
            return fail(err, n, "%s needs a value: %s", d->name, d->syntax);
        }
        if ((d->flags & F_PROB) && (f->value < 0.0 || f->value > 1.0)) {
            return fail(err, n, "%s: probability %g outside 0..1", d->name, f->value);
        }
        if (f->kind == SIM_FAULT_NV_TEAR &&
            (f->value < 1.0 || f->value > (double)INT_MAX || f->value != floor(f->value))) {
            return fail(err, n, "nv-tear: write number %g is not 1, 2, ... %d", f->value,
                        INT_MAX);
        }
        /* Counts become integers: keep them where the conversion is defined
         * (and far beyond any counter). */
        if ((f->kind == SIM_FAULT_ENCODER_GLITCH || f->kind == SIM_FAULT_ENCODER_JITTER) &&
            !(fabs(f->value) <= COUNTS_MAX)) {
            return fail(err, n, "%s: %g counts outside +-%g", d->name, f->value, COUNTS_MAX);
        }
    }
    return 0;
}

/* The "@T[+D]" part. */
static int parse_window(const char **p, const kind_desc_t *d, sim_fault_t *f, char *err, size_t n)
{
    f->start_s = 0.0;
    f->duration_s = HUGE_VAL; /* a double infinity */
    if (**p == '@') {
        if (d->flags & F_NO_TIME) {
            return fail(err, n, "%s takes no time: %s", d->name, d->syntax);
        }
        ++*p;
        if (!take_number(p, "+", &f->start_s) || f->start_s < 0.0) {
            return fail(err, n, "%s: bad start time (s, >= 0): %s", d->name, d->syntax);
        }
        if (**p == '+') {
            ++*p;
            if ((d->flags & F_EVENT) || !take_number(p, "", &f->duration_s) ||
                !(f->duration_s > 0.0)) {
                return fail(err, n, "%s: bad duration: %s", d->name, d->syntax);
            }
        }
    } else if ((d->flags & (F_DURATION | F_EVENT)) || (d->flags & F_WHEEL)) {
        return fail(err, n, "%s needs a start time: %s", d->name, d->syntax);
    }
    if ((d->flags & F_DURATION) && isinf(f->duration_s)) {
        return fail(err, n, "%s needs a duration: %s", d->name, d->syntax);
    }
    if (**p != '\0') {
        return fail(err, n, "%s: unexpected '%s': %s", d->name, *p, d->syntax);
    }
    return 0;
}

int sim_fault_parse(const char *spec, sim_fault_t *f, char *err, size_t n)
{
    if (spec == NULL || f == NULL) {
        return fail(err, n, "no spec");
    }
    sim_fault_t out = {.wheel = -1};
    const char *p = spec;
    if (parse_kind(&p, &out.kind) != 0) {
        return fail(err, n, "unknown fault '%.*s' (agv_sim --help lists them)",
                    (int)strcspn(spec, ":@"), spec);
    }
    const kind_desc_t *d = &k_kinds[out.kind];
    int rc = parse_fields(&p, d, &out, err, n);
    if (rc == 0) {
        rc = parse_window(&p, d, &out, err, n);
    }
    if (rc == 0) {
        *f = out;
    }
    return rc;
}

int sim_faults_add(sim_fault_schedule_t *s, const char *spec, char *err, size_t n)
{
    sim_fault_t f;
    const int rc = sim_fault_parse(spec, &f, err, n);
    if (rc != 0) {
        return rc;
    }
    if (s->count >= SIM_FAULTS_MAX) {
        (void)fail(err, n, "more than %d faults", SIM_FAULTS_MAX);
        return -ENOSPC;
    }
    s->state[s->count] = 0;
    s->fault[s->count++] = f;
    return 0;
}

void sim_faults_usage(char *buf, size_t n)
{
    size_t used = 0;
    if (n > 0) {
        buf[0] = '\0';
    }
    for (int k = 0; k < SIM_FAULT_KIND_COUNT && used < n; k++) {
        const int w = snprintf(buf + used, n - used, "      %-26s %s\n", k_kinds[k].syntax,
                               k_kinds[k].meaning);
        used += w > 0 ? (size_t)w : 0u;
    }
}

static bool active(const sim_fault_t *f, double t_s)
{
    return t_s >= f->start_s && t_s - f->start_s < f->duration_s;
}

/* Starts (on = true) or ends a plant fault. */
static void apply_to_plant(const sim_fault_t *f, sim_plant_t *plant, bool on)
{
    const unsigned w = (unsigned)f->wheel;
    switch (f->kind) {
    case SIM_FAULT_ENCODER_DEAD:
        sim_plant_fault_encoder_dead(plant, w, on);
        break;
    case SIM_FAULT_STALL:
        sim_plant_fault_motor_stall(plant, w, on);
        break;
    case SIM_FAULT_ENCODER_GLITCH:
        sim_plant_fault_encoder_glitch(plant, w, (int32_t)f->value);
        break;
    case SIM_FAULT_ENCODER_JITTER:
        sim_plant_fault_encoder_jitter(plant, w, on ? (uint32_t)fabs(f->value) : 0u);
        break;
    case SIM_FAULT_CURRENT_SPIKE:
        /* The plant keeps its own window: the spike covers the samples of
         * the next duration_s. */
        if (on) {
            sim_plant_fault_current_spike(plant, w, f->value, f->duration_s);
        }
        break;
    case SIM_FAULT_LOAD:
        sim_plant_set_load_torque(plant, w, on ? f->value : 0.0);
        break;
    case SIM_FAULT_SUPPLY_SAG:
        if (on) {
            sim_plant_fault_supply_sag(plant, f->value, f->duration_s);
        }
        break;
    case SIM_FAULT_PAYLOAD:
        sim_plant_set_payload(plant, on ? f->value : 0.0);
        break;
    default:
        break; /* the board's faults are asked for, not applied */
    }
}

static bool is_plant_fault(sim_fault_kind_t k) { return k <= SIM_FAULT_PAYLOAD; }

void sim_faults_tick(sim_fault_schedule_t *s, sim_plant_t *plant, double t_s)
{
    for (int k = 0; k < s->count; k++) {
        const sim_fault_t *f = &s->fault[k];
        if (!is_plant_fault(f->kind)) {
            continue;
        }
        if (s->state[k] == 0u && t_s >= f->start_s) {
            apply_to_plant(f, plant, true);
            s->state[k] = 1u;
        }
        if (s->state[k] != 1u) {
            continue;
        }
        /* A spike and a sag end by the plant's own window, a glitch is one
         * jump; the others are switched off when their window ends. */
        if (f->kind == SIM_FAULT_CURRENT_SPIKE || f->kind == SIM_FAULT_SUPPLY_SAG ||
            f->kind == SIM_FAULT_ENCODER_GLITCH) {
            s->state[k] = 2u;
        } else if (t_s - f->start_s >= f->duration_s) {
            apply_to_plant(f, plant, false);
            s->state[k] = 2u;
        }
    }
}

static const sim_fault_t *find_active(const sim_fault_schedule_t *s, sim_fault_kind_t kind,
                                      double t_s)
{
    for (int k = 0; k < s->count; k++) {
        if (s->fault[k].kind == kind && active(&s->fault[k], t_s)) {
            return &s->fault[k];
        }
    }
    return NULL;
}

bool sim_faults_estop(const sim_fault_schedule_t *s, double t_s)
{
    return find_active(s, SIM_FAULT_ESTOP, t_s) != NULL;
}

bool sim_faults_bus_off(const sim_fault_schedule_t *s, double t_s)
{
    return find_active(s, SIM_FAULT_BUS_OFF, t_s) != NULL;
}

bool sim_faults_can_rx(sim_fault_schedule_t *s, double t_s, agv_can_frame_t *frame)
{
    const sim_fault_t *drop = find_active(s, SIM_FAULT_CAN_DROP, t_s);
    if (drop != NULL && sim_rng_uniform(&s->rng) < drop->value) {
        s->rx_dropped++;
        return false;
    }
    const sim_fault_t *corrupt = find_active(s, SIM_FAULT_CAN_CORRUPT, t_s);
    if (corrupt != NULL && frame->dlc > 0 && sim_rng_uniform(&s->rng) < corrupt->value) {
        const unsigned bit = (unsigned)(sim_rng_uniform(&s->rng) * 8.0 * frame->dlc);
        frame->data[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
        s->rx_corrupted++;
    }
    return true;
}

bool sim_faults_nv_tear(const sim_fault_schedule_t *s, int write_number)
{
    for (int k = 0; k < s->count; k++) {
        if (s->fault[k].kind == SIM_FAULT_NV_TEAR && (int)s->fault[k].value == write_number) {
            return true;
        }
    }
    return false;
}
