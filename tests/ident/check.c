/*
 * The asserted suite (make test-ident). Truth is the plant's own
 * parameters (sim_host/plant/, double precision, independent of the
 * controller's model) and its exact minimum-time bound
 * (tests/speedloop/bounds.c).
 *
 * Criteria of issue 11, on the jack stand with 0.05 A current noise,
 * quantised 16-bit encoders, supply-sensor noise and (for the
 * identification) a 20 mOhm source that makes the bus ripple with the
 * four loads:
 *   - motors drawn within +-25 % of the preset per parameter (Coulomb
 *     friction: +-25 % of 0.5 N m, the preset has none), different per
 *     motor, W3's leads swapped: R, Ke, Kt, J within 3 %, L, b, Tc within
 *     10 %, the swap found and corrected;
 *   - all four in <= 10 s, never above the current and speed bounds;
 *   - the self-tuned jack-stand step 0 -> 6 rad/s within 1.5x the plant
 *     motor's exact 2 % bound, <= 2 % overshoot (on an ideal source, the
 *     bound's assumption);
 *   - Kt drawn apart from Ke: what is observable (R, L, Ke, J/Kt, b/Kt,
 *     Tc/Kt) within the same limits, Kt off by exactly the prior's Kt/Ke
 *     error, and the tuned step still within the limits;
 *   - every abort path, every channel fault.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ident.h"

static int g_fail;
static int g_pass;

static void expect(bool ok, const char *what, double value, const char *rel, double limit)
{
    printf("  %s %-58s %12.6g %s %-10.6g\n", ok ? "PASS" : "FAIL", what, value, rel, limit);
    if (ok) {
        g_pass++;
    } else {
        g_fail++;
    }
}

static const char *const k_names[AGV_IDV_COUNT] = {"R", "L", "Ke", "Kt", "J", "b", "Tc"};
static const double k_limit[AGV_IDV_COUNT] = {0.03, 0.10, 0.03, 0.03, 0.03, 0.10, 0.10};

static void default_params(agv_params_t *p)
{
    agv_params_load_preset(p, AGV_PRESET_DEFAULT);
}

static int identify(const plant_spec_t *ps, const agv_params_t *p, tick_hook_t hook, void *ctx,
                    sim_plant_t *pl, ident_run_t *r)
{
    if (make_ident_plant(ps, pl) != 0) {
        return -1;
    }
    return run_identification(pl, p, 0x0Fu, hook, ctx, NULL, r);
}

/* Bounds and duration of a completed run. */
static void check_bounds_of(const ident_run_t *r, const agv_params_t *p)
{
    expect(r->st.status == AGV_IDENT_DONE, "run completed (status DONE)", (double)r->st.status,
           "==", (double)AGV_IDENT_DONE);
    expect(r->duration_s <= 10.0, "all four motors identified in [s]", r->duration_s, "<=", 10.0);
    expect(r->peak_current_true_a <= (double)p->ident_current_a,
           "largest true |i| during the run [A]", r->peak_current_true_a, "<=",
           (double)p->ident_current_a);
    expect(r->peak_speed_true_rad_s <= (double)p->ident_speed_rad_s,
           "largest true |w| during the run [rad/s]", r->peak_speed_true_rad_s, "<=",
           (double)p->ident_speed_rad_s);
}

/* Identified against true, per motor; `free_kt`: Kt, J, b, Tc are judged as
 * the ratios the data determine, and Kt against the prior's ratio. */
static void check_values(const sim_plant_t *pl, const ident_run_t *r, bool free_kt,
                         int reversed)
{
    agv_params_t p;
    default_params(&p);
    const double eta = (double)p.motor_kt_nm_a / (double)p.motor_ke_v_s_rad;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const agv_ident_result_t *res = &r->st.result[k];
        char what[96];
        snprintf(what, sizeof what, "W%d result valid, flags 0x%02x", k + 1, res->flags);
        expect(res->valid, what, res->valid ? 1.0 : 0.0, "==", 1.0);
        const bool rev = (res->flags & AGV_IDENT_F_REVERSED) != 0u;
        snprintf(what, sizeof what, "W%d swapped leads %s", k + 1,
                 k == reversed ? "found" : "not reported");
        expect(rev == (k == reversed), what, rev ? 1.0 : 0.0, "==", k == reversed ? 1.0 : 0.0);
        double tv[AGV_IDV_COUNT];
        plant_truth_values(pl, k, tv);
        const double kt_true = tv[AGV_IDV_KT];
        for (int v = 0; v < AGV_IDV_COUNT; v++) {
            double id = (double)res->value[v], truth = tv[v];
            const char *tag = "";
            if (free_kt && v == AGV_IDV_KT) {
                truth = eta * tv[AGV_IDV_KE]; /* what the jack stand can know */
                tag = " (vs prior Kt/Ke x true Ke)";
            } else if (free_kt && v >= AGV_IDV_J) {
                id /= (double)res->value[AGV_IDV_KT]; /* J/Kt, b/Kt, Tc/Kt */
                truth /= kt_true;
                tag = " / Kt";
            }
            const double err = fabs(id - truth) / truth;
            snprintf(what, sizeof what, "W%d %s%s relative error", k + 1, k_names[v], tag);
            expect(err <= k_limit[v], what, err, "<=", k_limit[v]);
        }
    }
}

/* The jack-stand step of each wheel with the parameters the node applies
 * after the run (stage_as_node: the common rows the mean, each wheel's rows
 * its own model and tuning), all four wheels on one parameter set, on the
 * same motors with an ideal source. */
static void check_steps(plant_spec_t ps, const ident_run_t *r)
{
    ps.supply_r_ohm = 0.0;
    agv_params_t live;
    default_params(&live);
    agv_params_t p;
    const bool staged = stage_as_node(&live, r, &p) == 0;
    expect(staged, "the node's staging of the results succeeds", staged ? 1.0 : 0.0, "==", 1.0);
    jack_step_overrides(&p);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        step_result_t sr;
        const bool ok = staged && run_step_wheel(&ps, &p, k, 6.0, &sr) == 0;
        char what[112];
        snprintf(what, sizeof what, "W%d applied step: 2 %% settling / exact bound %.3f ms", k + 1,
                 ok ? sr.bound_s * 1e3 : (double)NAN);
        const double ratio = ok ? sr.settle_s / sr.bound_s : (double)NAN;
        expect(ratio <= 1.5, what, ratio, "<=", 1.5);
        snprintf(what, sizeof what, "W%d applied step: overshoot [%%]", k + 1);
        expect(ok && sr.overshoot_pct <= 2.0, what, ok ? sr.overshoot_pct : (double)NAN, "<=", 2.0);
    }
}

static int check_criteria(void)
{
    static const struct {
        uint64_t seed;
        bool corners;
        bool tied;
    } cases[] = {{1, false, true}, {2, false, true}, {3, false, true}, {0, true, true},
                 {4, false, false}};
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        plant_spec_t ps;
        plant_spec_default(&ps);
        ps.seed = cases[c].seed;
        ps.corners = cases[c].corners;
        ps.tied = cases[c].tied;
        char motors[48];
        if (ps.corners) {
            snprintf(motors, sizeof motors, "at corners of +-25 %%");
        } else {
            snprintf(motors, sizeof motors, "drawn within +-25 %% (seed %llu)",
                     (unsigned long long)ps.seed);
        }
        printf("identify check: motors %s, Kt %s, W3 leads swapped, 20 mOhm source\n", motors,
               ps.tied ? "tied to Ke" : "drawn apart from Ke");
        agv_params_t p;
        default_params(&p);
        sim_plant_t pl;
        ident_run_t r;
        if (identify(&ps, &p, NULL, NULL, &pl, &r) != 0) {
            return -1;
        }
        check_bounds_of(&r, &p);
        check_values(&pl, &r, !ps.tied, ps.reversed);
        check_steps(ps, &r);
    }
    return 0;
}

/* ---- channel faults ------------------------------------------------------------------------- */

typedef struct {
    int wheel;
    int kind; /* 0 disconnected motor, 1 dead current sense, 2 current sense reversed */
} channel_ctx_t;

static void channel_hook(void *ctx, uint32_t tick, const agv_ident_state_t *st, sim_plant_t *pl,
                         agv_ident_input_t *in, bool coast[AGV_WHEEL_COUNT])
{
    (void)tick;
    (void)st;
    (void)pl;
    const channel_ctx_t *c = ctx;
    if (c->kind == 0) {
        coast[c->wheel] = true; /* nothing flows: the motor is not connected */
    } else if (c->kind == 1) {
        in->current_a[c->wheel] = 0.0f;
    } else {
        in->current_a[c->wheel] = -in->current_a[c->wheel];
    }
}

static void expect_fault_only(const ident_run_t *r, int wheel, uint8_t flag, const char *name)
{
    expect(r->peak_current_true_a <= 30.0, "  largest true |i| of the run [A]",
           r->peak_current_true_a, "<=", 30.0);
    char what[96];
    snprintf(what, sizeof what, "W%d reported %s, no parameters", wheel + 1, name);
    const agv_ident_result_t *res = &r->st.result[wheel];
    expect(!res->valid && (res->flags & flag) != 0u, what, (double)res->flags, "has",
           (double)flag);
    int others = 0;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        others += k != wheel && r->st.result[k].valid ? 1 : 0;
    }
    snprintf(what, sizeof what, "the other three identified (with W%d %s)", wheel + 1, name);
    expect(r->st.status == AGV_IDENT_DONE && others == 3, what, (double)others, "==", 3.0);
}

static int check_channels(void)
{
    printf("identify check: dead or disconnected channels are faults, not parameters\n");
    plant_spec_t ps;
    plant_spec_default(&ps);
    ps.reversed = -1;
    agv_params_t p;
    default_params(&p);
    sim_plant_t pl;
    ident_run_t r;

    if (make_ident_plant(&ps, &pl) != 0) {
        return -1;
    }
    sim_plant_fault_encoder_dead(&pl, 0, true);
    (void)run_identification(&pl, &p, 0x0Fu, NULL, NULL, NULL, &r);
    expect_fault_only(&r, 0, AGV_IDENT_F_ENCODER_DEAD, "ENCODER_DEAD (encoder-dead)");

    if (make_ident_plant(&ps, &pl) != 0) {
        return -1;
    }
    sim_plant_fault_motor_stall(&pl, 1, true);
    (void)run_identification(&pl, &p, 0x0Fu, NULL, NULL, NULL, &r);
    expect_fault_only(&r, 1, AGV_IDENT_F_ROTOR_LOCKED, "ROTOR_LOCKED (stall)");

    static const struct {
        int wheel, kind;
        uint8_t flag;
        const char *name;
    } hooks[] = {{3, 0, AGV_IDENT_F_NO_CURRENT, "NO_CURRENT (motor disconnected)"},
                 {2, 1, AGV_IDENT_F_CURRENT_SENSE, "CURRENT_SENSE (reads zero)"},
                 {1, 2, AGV_IDENT_F_CURRENT_SENSE, "CURRENT_SENSE (reads reversed)"}};
    for (size_t h = 0; h < sizeof hooks / sizeof hooks[0]; h++) {
        channel_ctx_t ctx = {hooks[h].wheel, hooks[h].kind};
        if (identify(&ps, &p, channel_hook, &ctx, &pl, &r) != 0) {
            return -1;
        }
        expect_fault_only(&r, hooks[h].wheel, hooks[h].flag, hooks[h].name);
    }

    /* Counts per revolution set to 1024 on a 4096-count encoder: every Ke
     * comes out 4x too small. */
    agv_params_t q = p;
    q.enc_counts_per_rev = 1024.0f;
    if (identify(&ps, &q, NULL, NULL, &pl, &r) != 0) {
        return -1;
    }
    int scale = 0;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        scale += !r.st.result[k].valid &&
                         (r.st.result[k].flags & AGV_IDENT_F_ENCODER_SCALE) != 0u
                     ? 1
                     : 0;
    }
    expect(scale == 4, "enc_counts_per_rev 1024 (true 4096): ENCODER_SCALE on all four",
           (double)scale, "==", 4.0);
    expect(r.st.status == AGV_IDENT_ABORTED && r.st.abort == AGV_IDENT_ABORT_NO_MOTOR,
           "  ... and the run ends: no motor left (NO_MOTOR)", (double)r.st.abort, "==",
           (double)AGV_IDENT_ABORT_NO_MOTOR);
    q.enc_counts_per_rev = 2048.0f;
    if (identify(&ps, &q, NULL, NULL, &pl, &r) != 0) {
        return -1;
    }
    scale = 0;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        scale += !r.st.result[k].valid &&
                         (r.st.result[k].flags & AGV_IDENT_F_ENCODER_SCALE) != 0u
                     ? 1
                     : 0;
    }
    expect(scale == 4, "enc_counts_per_rev 2048 (true 4096): ENCODER_SCALE on all four",
           (double)scale, "==", 4.0);
    return 0;
}

/* An encoder that counts the other way looks, on the jack stand, exactly
 * like swapped motor leads: the identification reports the mismatch and
 * corrects the motor. The loop is then consistent, but that wheel turns the
 * other way (docs/identification.md, "Wiring"). */
static int check_encoder_reversed(void)
{
    printf("identify check: an encoder counting the other way (W2)\n");
    plant_spec_t ps;
    plant_spec_default(&ps);
    ps.reversed = -1;
    ps.encoder_reversed = 1;
    agv_params_t p;
    default_params(&p);
    sim_plant_t pl;
    ident_run_t r;
    if (identify(&ps, &p, NULL, NULL, &pl, &r) != 0) {
        return -1;
    }
    const agv_ident_result_t *res = &r.st.result[1];
    expect(res->valid && (res->flags & AGV_IDENT_F_REVERSED) != 0u,
           "W2 mismatch reported (REVERSED), parameters valid", (double)res->flags, "has",
           (double)AGV_IDENT_F_REVERSED);
    double tv[AGV_IDV_COUNT];
    plant_truth_values(&pl, 1, tv);
    const double err = fabs((double)res->value[AGV_IDV_J] - tv[AGV_IDV_J]) / tv[AGV_IDV_J];
    expect(err <= 0.03, "W2 J relative error (values unaffected)", err, "<=", 0.03);
    jack_step_overrides(&p);
    p.motor_polarity_mask = 2.0f;
    const float iw = 0.5f * p.wheel_mass_kg * p.wheel_radius_m * p.wheel_radius_m;
    step_result_t sr;
    ps.supply_r_ohm = 0.0;
    if (agv_ident_tune(&p, res, p.tune_bw_rad_s, iw) != 0 ||
        run_step_wheel(&ps, &p, 1, 6.0, &sr) != 0) {
        return -1;
    }
    expect(fabs(sr.ss_err_pct + 200.0) < 1.0,
           "after the correction W2 holds 6 rad/s by its encoder: true speed -6 (mean error %)",
           sr.ss_err_pct, "~", -200.0);
    return 0;
}

/* ---- aborts ------------------------------------------------------------------------------- */

typedef enum {
    EV_INPUT,      /* in->abort = code from a phase on */
    EV_LOAD,       /* a load torque on the wheel from a phase on */
    EV_SPIKE,      /* a current spike */
    EV_SAG,        /* supply sag */
    EV_SPIN,       /* the wheel is driven at the start */
    EV_ENC_DEAD    /* the wheel's encoder stops counting */
} ev_kind_t;

typedef struct {
    ev_kind_t kind;
    agv_ident_phase_t phase; /* from this phase on (LEVELS: and this window) */
    uint8_t step;
    int wheel;
    double value;
    uint8_t code;
    bool fired;
} abort_ctx_t;

static void abort_hook(void *ctx, uint32_t tick, const agv_ident_state_t *st, sim_plant_t *pl,
                       agv_ident_input_t *in, bool coast[AGV_WHEEL_COUNT])
{
    (void)coast;
    abort_ctx_t *a = ctx;
    if (a->kind == EV_SPIN) {
        if (tick == 0u) {
            const double w[AGV_WHEEL_COUNT] = {2.0, 0.0, 0.0, 0.0};
            sim_plant_set_wheel_speeds(pl, w);
        }
        sim_plant_set_load_torque(pl, (unsigned)a->wheel, a->value); /* keeps it turning */
        return;
    }
    const bool due = st->phase > a->phase || (st->phase == a->phase && st->step >= a->step);
    if (!due || st->status != AGV_IDENT_RUNNING) {
        return;
    }
    switch (a->kind) {
    case EV_INPUT:
        in->abort = a->code;
        break;
    case EV_LOAD:
        sim_plant_set_load_torque(pl, (unsigned)a->wheel, a->value);
        break;
    case EV_SPIKE:
        if (!a->fired) {
            sim_plant_fault_current_spike(pl, (unsigned)a->wheel, a->value, 0.005);
        }
        break;
    case EV_SAG:
        if (!a->fired) {
            sim_plant_fault_supply_sag(pl, a->value, INFINITY);
        }
        break;
    case EV_ENC_DEAD:
        sim_plant_fault_encoder_dead(pl, (unsigned)a->wheel, true);
        break;
    case EV_SPIN:
    default:
        break;
    }
    a->fired = true;
}

static int check_aborts(void)
{
    printf("identify check: every abort path (the run stops, every bridge coasts)\n");
    static const struct {
        abort_ctx_t ev;
        agv_ident_abort_t expect;
        const char *what;
    } cases[] = {
        {{EV_INPUT, AGV_IDENT_PH_LEVELS, 3, 0, 0.0, AGV_IDENT_ABORT_REQUEST, false},
         AGV_IDENT_ABORT_REQUEST, "a command (MODE_CMD) during the levels"},
        {{EV_INPUT, AGV_IDENT_PH_LOCKED, 0, 0, 0.0, AGV_IDENT_ABORT_ESTOP, false},
         AGV_IDENT_ABORT_ESTOP, "e-stop during the locked-rotor step"},
        {{EV_INPUT, AGV_IDENT_PH_WIRING, 0, 0, 0.0, AGV_IDENT_ABORT_FAULT, false},
         AGV_IDENT_ABORT_FAULT, "a node fault during the wiring pulse"},
        {{EV_INPUT, AGV_IDENT_PH_STOP, 9, 0, 0.0, AGV_IDENT_ABORT_WATCHDOG, false},
         AGV_IDENT_ABORT_WATCHDOG, "the bus watchdog during the final stop"},
        {{EV_LOAD, AGV_IDENT_PH_LOCKED, 0, 1, 5.0, 0, false}, AGV_IDENT_ABORT_MOTION,
         "W2 pushed (5 N m) while the rotor must stay still"},
        {{EV_SPIKE, AGV_IDENT_PH_LEVELS, 2, 0, 40.0, 0, false}, AGV_IDENT_ABORT_OVERCURRENT,
         "W1 current reads 40 A more (5 ms)"},
        {{EV_LOAD, AGV_IDENT_PH_LEVELS, 4, 3, -15.0, 0, false}, AGV_IDENT_ABORT_OVERSPEED,
         "W4 driven (15 N m) at the top speed"},
        {{EV_SAG, AGV_IDENT_PH_LEVELS, 1, 0, 15.0, 0, false}, AGV_IDENT_ABORT_SUPPLY,
         "supply sags to 15 V (undervoltage 18 V)"},
        {{EV_SPIN, AGV_IDENT_PH_REST, 0, 0, -2.0, 0, false}, AGV_IDENT_ABORT_NOT_AT_REST,
         "W1 kept turning at the start"},
        {{EV_ENC_DEAD, AGV_IDENT_PH_LEVELS, 3, 2, 0.0, 0, false}, AGV_IDENT_ABORT_CHANNEL,
         "W3's encoder dies at 7 rad/s"},
    };
    agv_params_t p;
    default_params(&p);
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        plant_spec_t ps;
        plant_spec_default(&ps);
        abort_ctx_t ev = cases[c].ev;
        sim_plant_t pl;
        ident_run_t r;
        if (identify(&ps, &p, abort_hook, &ev, &pl, &r) != 0) {
            return -1;
        }
        int valid = 0;
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            valid += r.st.result[k].valid ? 1 : 0;
        }
        char what[120];
        snprintf(what, sizeof what, "%s: ABORTED, reason", cases[c].what);
        expect(r.st.status == AGV_IDENT_ABORTED && r.st.abort == cases[c].expect, what,
               (double)r.st.abort, "==", (double)cases[c].expect);
        snprintf(what, sizeof what, "  ... no results, bridges open from that tick");
        expect(valid == 0 && r.coasted_after_abort, what, (double)valid, "==", 0.0);
        if (cases[c].expect == AGV_IDENT_ABORT_CHANNEL) {
            const uint8_t f = r.st.result[2].flags;
            expect((f & AGV_IDENT_F_ENCODER_DEAD) != 0u, "  ... W3 reported ENCODER_DEAD",
                   (double)f, "has", (double)AGV_IDENT_F_ENCODER_DEAD);
        }
        snprintf(what, sizeof what, "  ... largest true |i| [A] (run and 20 ms after)");
        const double peak = fmax(r.peak_current_true_a, r.current_after_abort_a);
        expect(peak <= (double)p.ident_current_a, what, peak, "<=", (double)p.ident_current_a);
    }
    return 0;
}

int check_suite(void)
{
    if (check_criteria() != 0 || check_channels() != 0 || check_encoder_reversed() != 0 ||
        check_aborts() != 0) {
        printf("identify check: harness error\n");
        return 1;
    }
    printf("identify check: %d passed, %d failed\n", g_pass, g_fail);
    return g_fail == 0 ? 0 : 1;
}
