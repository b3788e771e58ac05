/*
 * identify: the motor identification (src/motor_ident.c) against the
 * simulated plant on the jack stand, tick by tick, without CAN; then the
 * self-tuned speed loop on the same plant (tests/ident/ident.h).
 *
 *   identify run [options]     one run: identified against true values,
 *                              bounds, and the jack-stand step of each wheel
 *                              before and after the self-tuning
 *   identify check             the asserted suite (make test-ident)
 *
 * Options: --seed N (per-motor draws; 0: nominal motors), --corners,
 * --free (Kt drawn apart from Ke), --spread X, --reversed W (1..4, 0: none),
 * --encoder-reversed W, --coulomb NM, --bw RAD_S, --trace FILE.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ident.h"

static const char *const k_names[AGV_IDV_COUNT] = {"R", "L", "Ke", "Kt", "J", "b", "Tc"};

static void usage(void)
{
    fprintf(stderr, "usage: identify run|check [--seed N] [--corners] [--free] [--spread X]\n"
                    "       [--reversed W] [--encoder-reversed W] [--coulomb NM] [--bw RAD_S]\n"
                    "       [--trace FILE]\n");
}

static void print_results(const sim_plant_t *pl, const ident_run_t *r)
{
    printf("identify: %s after %.3f s (abort %d), peak |i| %.2f A, peak |w| %.3f rad/s\n",
           r->st.status == AGV_IDENT_DONE ? "done" : "ABORTED", r->duration_s,
           (int)r->st.abort, r->peak_current_true_a, r->peak_speed_true_rad_s);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const agv_ident_result_t *res = &r->st.result[k];
        double tv[AGV_IDV_COUNT];
        plant_truth_values(pl, k, tv);
        printf("W%d: %s flags 0x%02x  offset %.4f A  rms %.3f A\n", k + 1,
               res->valid ? "valid" : "NO RESULT", res->flags, (double)res->current_offset_a,
               (double)res->rms_residual_a);
        for (int v = 0; v < AGV_IDV_COUNT; v++) {
            const double err = ((double)res->value[v] - tv[v]) / tv[v] * 100.0;
            printf("   %-3s true %-11.6g identified %-11.6g error %+7.3f %%  quality %.3f %%\n",
                   k_names[v], tv[v], (double)res->value[v], err,
                   (double)res->quality[v] * 100.0);
        }
    }
}

/* The step of each wheel with the parameters the node applies (every
 * stage of agv_ident_stage: the common rows the mean model, each wheel's
 * rows its own model and tuning), and for comparison with the common rows
 * alone (the mean model on every wheel). */
static void print_applied_steps(const plant_spec_t *ps, const ident_run_t *r, float bw)
{
    agv_params_t live;
    agv_params_load_preset(&live, AGV_PRESET_DEFAULT);
    live.tune_bw_rad_s = bw;
    agv_params_t p;
    if (stage_as_node(&live, r, &p) != 0) {
        printf("applied: staging failed\n");
        return;
    }
    jack_step_overrides(&p);
    agv_params_t common = p;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        for (int w = 0; w < (int)AGV_WP_COUNT; w++) {
            *agv_param_wheel_row(&common, (agv_wheel_param_t)w, k) = 0.0f;
        }
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        step_result_t sr;
        step_result_t sc;
        if (run_step_wheel(ps, &p, k, 6.0, &sr) != 0 ||
            run_step_wheel(ps, &common, k, 6.0, &sc) != 0) {
            printf("W%d: step failed\n", k + 1);
            continue;
        }
        printf("W%d step as applied (Kp %.3f Ki %.1f horizon %.0f ms): settle %.3f ms / bound "
               "%.3f ms = %.2fx, overshoot %.2f %% | mean model alone: %.2fx, overshoot %.2f %%\n",
               k + 1, (double)agv_param_wheel(&p, AGV_WP_PID_KP, k),
               (double)agv_param_wheel(&p, AGV_WP_PID_KI, k),
               (double)agv_param_wheel(&p, AGV_WP_FF_HORIZON, k) * 1e3, sr.settle_s * 1e3,
               sr.bound_s * 1e3, sr.settle_s / sr.bound_s, sr.overshoot_pct,
               sc.settle_s / sc.bound_s, sc.overshoot_pct);
    }
}

static void print_steps(const plant_spec_t *ps, const ident_run_t *r, float bw)
{
    agv_params_t pre;
    agv_params_load_preset(&pre, AGV_PRESET_DEFAULT);
    jack_step_overrides(&pre);
    pre.pid_feedforward = 3.0f;
    pre.pid_ki = 200.0f;
    pre.enc_observer_bw_rad_s = 1000.0f;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        step_result_t before, after;
        agv_params_t tuned;
        agv_params_load_preset(&tuned, AGV_PRESET_DEFAULT);
        jack_step_overrides(&tuned);
        const agv_ident_result_t *res = &r->st.result[k];
        if ((res->flags & AGV_IDENT_F_REVERSED) != 0u) {
            tuned.motor_polarity_mask = (float)(1u << k);
        }
        const float iw = 0.5f * tuned.wheel_mass_kg * tuned.wheel_radius_m * tuned.wheel_radius_m;
        const int rc_t = agv_ident_tune(&tuned, res, bw, iw);
        if (getenv("IDENT_HORIZON") != NULL) {
            tuned.ff_horizon_s = strtof(getenv("IDENT_HORIZON"), NULL);
        }
        if (getenv("IDENT_MARGIN") != NULL) {
            tuned.ff_v_margin = strtof(getenv("IDENT_MARGIN"), NULL);
        }
        if (run_step_wheel(ps, &pre, k, 6.0, &before) != 0 ||
            (rc_t == 0 && run_step_wheel(ps, &tuned, k, 6.0, &after) != 0)) {
            printf("W%d: step failed\n", k + 1);
            continue;
        }
        printf("W%d step 0->6 rad/s: bound %.3f ms | preset: settle %.3f ms (%.2fx) overshoot "
               "%.2f %% peak %.3g | tuned: ",
               k + 1, before.bound_s * 1e3, before.settle_s * 1e3,
               before.settle_s / before.bound_s, before.overshoot_pct, before.peak_rad_s);
        if (rc_t == 0) {
            printf("settle %.3f ms (%.2fx) overshoot %.2f %% ss %.4f %% (Kp %.3f Ki %.1f)\n",
                   after.settle_s * 1e3, after.settle_s / after.bound_s, after.overshoot_pct,
                   after.ss_err_pct, (double)tuned.pid_kp, (double)tuned.pid_ki);
        } else {
            printf("no tuning (%d)\n", rc_t);
        }
    }
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        usage();
        return 2;
    }
    if (strcmp(argv[1], "check") == 0) {
        return check_suite();
    }
    if (strcmp(argv[1], "run") != 0) {
        usage();
        return 2;
    }
    plant_spec_t ps;
    plant_spec_default(&ps);
    float bw = 100.0f;
    float cpr = 0.0f;
    const char *trace = NULL;
    for (int k = 2; k < argc; k++) {
        const char *a = argv[k];
        const char *v = k + 1 < argc ? argv[k + 1] : NULL;
        if (strcmp(a, "--corners") == 0) {
            ps.corners = true;
        } else if (strcmp(a, "--free") == 0) {
            ps.tied = false;
        } else if (v == NULL) {
            usage();
            return 2;
        } else if (strcmp(a, "--seed") == 0) {
            ps.seed = strtoull(v, NULL, 10), k++;
        } else if (strcmp(a, "--spread") == 0) {
            ps.spread = strtod(v, NULL), k++;
        } else if (strcmp(a, "--reversed") == 0) {
            ps.reversed = atoi(v) - 1, k++;
        } else if (strcmp(a, "--encoder-reversed") == 0) {
            ps.encoder_reversed = atoi(v) - 1, k++;
        } else if (strcmp(a, "--supply-r") == 0) {
            ps.supply_r_ohm = strtod(v, NULL), k++;
        } else if (strcmp(a, "--noise") == 0) {
            ps.noise_a = strtod(v, NULL), k++;
        } else if (strcmp(a, "--cpr") == 0) {
            cpr = strtof(v, NULL), k++;
        } else if (strcmp(a, "--coulomb") == 0) {
            ps.coulomb_nm = strtod(v, NULL), k++;
        } else if (strcmp(a, "--bw") == 0) {
            bw = strtof(v, NULL), k++;
        } else if (strcmp(a, "--trace") == 0) {
            trace = v, k++;
        } else {
            usage();
            return 2;
        }
    }
    sim_plant_t pl;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    if (cpr > 0.0f) {
        p.enc_counts_per_rev = cpr; /* the controller's belief; the plant keeps 4096 */
    }
    if (make_ident_plant(&ps, &pl) != 0) {
        return 1;
    }
    FILE *tr = trace != NULL ? fopen(trace, "w") : NULL;
    ident_run_t r;
    const int rc = run_identification(&pl, &p, 0x0Fu, NULL, NULL, tr, &r);
    if (tr != NULL) {
        fclose(tr);
    }
    if (rc != 0) {
        fprintf(stderr, "identify: run failed\n");
        return 1;
    }
    print_results(&pl, &r);
    print_steps(&ps, &r, bw);
    print_applied_steps(&ps, &r, bw);
    return 0;
}
