/*
 * libFuzzer harness: fault specs (sim_host/faults/faults.c), under ASan and
 * UBSan.
 *
 * Any string goes to sim_fault_parse. When it is accepted, the fault must
 * satisfy what faults.h documents (wheel 1..4 where the kind has one, a
 * probability in 0..1, start >= 0, duration > 0 or open, nv-tear's write
 * number 1, 2, ...), and a spec written back from it with the syntax of
 * faults.h (written here, not by the code) must parse to the same fault
 * (parse(spec(x)) = x). The accepted fault then goes through the schedule
 * (sim_faults_add, the board's queries and sim_faults_tick on a plant) at
 * times around its window: no crash, no undefined behaviour.
 */
#include <math.h>

#include "faults/faults.h"
#include "fuzz_util.h"
#include "plant/plant.h"

/* The syntax of each kind, from faults.h (enum order). */
typedef enum { T_NONE, T_REQUIRED, T_OPTIONAL } timing_t;
typedef struct {
    const char *name;
    bool wheel, value, prob;
    timing_t start, duration; /* duration T_NONE: an event or no time */
} syntax_t;
static const syntax_t k_syntax[SIM_FAULT_KIND_COUNT] = {
    {"encoder-dead", true, false, false, T_REQUIRED, T_OPTIONAL},
    {"stall", true, false, false, T_REQUIRED, T_OPTIONAL},
    {"encoder-glitch", true, true, false, T_REQUIRED, T_NONE},
    {"encoder-jitter", true, true, false, T_REQUIRED, T_OPTIONAL},
    {"current-spike", true, true, false, T_REQUIRED, T_REQUIRED},
    {"load", true, true, false, T_REQUIRED, T_OPTIONAL},
    {"supply-sag", false, true, false, T_REQUIRED, T_REQUIRED},
    {"payload", false, true, false, T_REQUIRED, T_OPTIONAL},
    {"can-drop", false, true, true, T_OPTIONAL, T_OPTIONAL},
    {"can-corrupt", false, true, true, T_OPTIONAL, T_OPTIONAL},
    {"bus-off", false, false, false, T_REQUIRED, T_REQUIRED},
    {"estop", false, false, false, T_REQUIRED, T_REQUIRED},
    {"nv-tear", false, true, false, T_NONE, T_NONE},
};

static sim_plant_t g_plant;
static bool g_plant_ready;

static void check_fault(const char *spec, const sim_fault_t *f)
{
    if ((unsigned)f->kind >= SIM_FAULT_KIND_COUNT) {
        fz_fail(0, "'%s': kind %d", spec, (int)f->kind);
    }
    const syntax_t *k = &k_syntax[f->kind];
    if (strncmp(spec, k->name, strlen(k->name)) != 0) {
        fz_fail(0, "'%s' parsed as %s", spec, k->name);
    }
    if (k->wheel ? (f->wheel < 0 || f->wheel > 3) : f->wheel != -1) {
        fz_fail(0, "'%s': wheel %d", spec, f->wheel);
    }
    if (!isfinite(f->value) || (k->prob && !(f->value >= 0.0 && f->value <= 1.0)) ||
        (f->kind == SIM_FAULT_NV_TEAR && !(f->value >= 1.0 && f->value == floor(f->value)))) {
        fz_fail(0, "'%s': value %g", spec, f->value);
    }
    if (!(f->start_s >= 0.0) || !isfinite(f->start_s) || !(f->duration_s > 0.0) ||
        isnan(f->duration_s)) {
        fz_fail(0, "'%s': window %g + %g", spec, f->start_s, f->duration_s);
    }
    if (k->duration == T_REQUIRED && isinf(f->duration_s)) {
        fz_fail(0, "'%s': a duration is required, got none", spec);
    }
}

/* The spec of a fault, with the documented syntax KIND[:W][:VALUE][@T[+D]]. */
static void write_spec(const sim_fault_t *f, char *buf, size_t n)
{
    const syntax_t *k = &k_syntax[f->kind];
    int used = snprintf(buf, n, "%s", k->name);
    if (k->wheel) {
        used += snprintf(buf + used, n - (size_t)used, ":%d", f->wheel + 1);
    }
    if (k->value) {
        used += snprintf(buf + used, n - (size_t)used, ":%.17g", f->value);
    }
    if (k->start != T_NONE && (k->start == T_REQUIRED || f->start_s != 0.0 ||
                               !isinf(f->duration_s))) {
        used += snprintf(buf + used, n - (size_t)used, "@%.17g", f->start_s);
        if (!isinf(f->duration_s)) {
            (void)snprintf(buf + used, n - (size_t)used, "+%.17g", f->duration_s);
        }
    }
}

static void exercise(const sim_fault_t *f, const char *spec)
{
    if (!g_plant_ready) {
        sim_plant_params_t p;
        if (sim_plant_params_from_preset(&p, SIM_PRESET_DEFAULT) != 0 ||
            sim_plant_init(&g_plant, &p) != 0) {
            fz_fail(0, "plant init");
        }
        g_plant_ready = true;
    }
    sim_plant_reset(&g_plant);
    sim_fault_schedule_t s;
    sim_faults_init(&s, 1u);
    char err[200];
    if (sim_faults_add(&s, spec, err, sizeof err) != 0) {
        fz_fail(0, "'%s' parses alone but sim_faults_add refuses it: %s", spec, err);
    }
    const double times[] = {0.0, f->start_s, f->start_s + 1e-9,
                            isinf(f->duration_s) ? 1e9 : f->start_s + f->duration_s, 1e300};
    agv_can_frame_t frame = {0x0F1u, 8u, {1, 2, 3, 4, 5, 6, 7, 8}};
    for (size_t i = 0; i < sizeof times / sizeof times[0]; i++) {
        sim_faults_tick(&s, &g_plant, times[i]);
        (void)sim_faults_estop(&s, times[i]);
        (void)sim_faults_bus_off(&s, times[i]);
        (void)sim_faults_can_rx(&s, times[i], &frame);
    }
    (void)sim_faults_nv_tear(&s, 1);
    (void)sim_faults_nv_tear(&s, 2147483647);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char spec[256];
    const size_t n = size < sizeof spec - 1u ? size : sizeof spec - 1u;
    memcpy(spec, data, n);
    spec[n] = '\0';
    sim_fault_t f;
    char err[200];
    if (sim_fault_parse(spec, &f, err, sizeof err) != 0) {
        if (strlen(err) == 0u) {
            fz_fail(0, "'%s' refused without a reason", spec);
        }
        return 0;
    }
    check_fault(spec, &f);
    char again[512];
    write_spec(&f, again, sizeof again);
    sim_fault_t g;
    if (sim_fault_parse(again, &g, err, sizeof err) != 0) {
        fz_fail(0, "'%s' -> '%s' does not parse: %s", spec, again, err);
    }
    if (g.kind != f.kind || g.wheel != f.wheel || memcmp(&g.value, &f.value, sizeof g.value) != 0 ||
        g.start_s != f.start_s || g.duration_s != f.duration_s) {
        fz_fail(0, "'%s' -> '%s' parses to another fault", spec, again);
    }
    exercise(&f, spec);
    return 0;
}
