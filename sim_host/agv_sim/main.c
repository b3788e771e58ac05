/*
 * agv_sim: the wheel-controller firmware on the host, against the simulated
 * plant. The firmware application (src/app and the core in src) is
 * unchanged; only the HAL is the simulated board (sim_host/board/).
 *
 *   agv_sim --can vcan0                 real time, driven over SocketCAN
 *   agv_sim --scenario turning --lockstep --log out/run.csv
 *                                       in-process: the commander sends the
 *                                       scenario's TWIST_CMD frames
 *   agv_sim --dump-params --json        the parameter table and plant constants
 *
 * Rooms: options.c (command line), commander.c (the in-process host),
 * sim_log.c (CSV of telemetry and truth), dump.c (--dump-params).
 */
#include <signal.h>
#include <stdio.h>
#include <string.h>

#include "agv/app.h"
#include "agv/param_store.h"
#include "agv/params.h"
#include "agv_sim/commander.h"
#include "agv_sim/dump.h"
#include "agv_sim/options.h"
#include "agv_sim/sim_log.h"
#include "board/sim_board.h"
#include "sweep/metrics.h"

#define FIRST_COMMAND_S 0.05 /* the node leaves BOOT first */
#define LOG_PERIOD_S 0.01    /* the telemetry period */

typedef struct {
    bool commanding;
    sim_commander_t commander;
    bool logging;
    sim_log_t log;
    bool metering;         /* --summary */
    sim_metrics_t metrics;
} sim_run_t;

static sim_run_t run;

static void on_signal(int sig)
{
    (void)sig;
    sim_board_request_stop();
}

static void on_tick(void *ctx, double t)
{
    (void)ctx;
    if (run.commanding) {
        sim_commander_tick(&run.commander, t);
    }
    if (run.logging) {
        sim_log_tick(&run.log, t, sim_board_plant());
    }
    if (run.metering) {
        const sim_commander_t *c = &run.commander;
        const double ts = c->enabled_sent ? t - c->scenario_start_s : -1.0;
        sim_metrics_tick(&run.metrics, t, ts, !c->enabled_sent, sim_board_plant());
    }
}

static void on_frame(void *ctx, double t, const agv_can_frame_t *frame, bool to_node)
{
    (void)ctx;
    (void)t;
    if (run.logging) {
        sim_log_frame(&run.log, frame, to_node, sim_board_plant());
    }
    if (run.metering) {
        sim_metrics_frame(&run.metrics, frame, to_node);
    }
}

/* The board's configuration from the options; 0 or 2 (usage error). */
static int board_config(const sim_options_t *o, sim_fault_schedule_t *faults,
                        sim_board_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->lockstep = o->lockstep;
    cfg->can_iface = o->can_iface;
    cfg->nv_path = o->nv_path;
    cfg->support = o->support;
    cfg->faults = faults;
    cfg->duration_s = o->duration_s;
    if (sim_plant_params_from_preset(&cfg->plant, o->preset) != 0) {
        return 2;
    }
    cfg->plant.current_noise_sigma_a = o->current_noise_a;
    cfg->plant.current_lsb_a = o->current_lsb_a;
    cfg->plant.supply_noise_sigma_v = o->supply_noise_v;
    cfg->plant.supply_resistance_ohm = o->supply_r_ohm;
    if (o->supply_v > 0.0) {
        cfg->plant.supply_v = o->supply_v;
    }
    cfg->plant.body_mass_kg += o->payload_kg;
    cfg->plant.seed = o->seed;
    cfg->plant.integrator = o->integrator;
    cfg->plant.adc_model = o->adc_model;
    if (o->adc_rc_s >= 0.0) {
        cfg->plant.adc_supply_rc_s = o->adc_rc_s;
    }
    for (int k = 0; k < o->mismatch_count; k++) {
        if (sim_options_apply_mismatch(&cfg->plant, o->mismatch[k]) != 0) {
            fprintf(stderr, "agv_sim: bad --mismatch '%s'\n", o->mismatch[k]);
            return 2;
        }
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        cfg->plant.motor_reversed[k] = ((o->reversed_motors >> k) & 1u) != 0u;
    }
    /* The board's storage comes from the factory holding the chosen preset
     * and node id (as if saved), unless --nv names an existing image. */
    static uint8_t image[AGV_PARAM_STORE_CAPACITY];
    agv_params_t params;
    agv_params_load_preset(&params, o->preset == SIM_PRESET_PAPER ? AGV_PRESET_PAPER
                                                                    : AGV_PRESET_DEFAULT);
    params.node_id = (float)o->node_id;
    for (int k = 0; k < o->set_count; k++) {
        if (sim_options_apply_set(&params, o->set[k]) != 0) {
            return 2;
        }
    }
    const int len = agv_param_store_encode(&params, 1u, image, sizeof image);
    if (len > 0) {
        cfg->nv_initial = image;
        cfg->nv_initial_len = (uint32_t)len;
    }
    return 0;
}

static void print_stats(void)
{
    sim_board_stats_t st;
    sim_board_stats(&st);
    const double sim_s = sim_board_time_s();
    fprintf(stderr,
            "agv_sim: simulated %.3f s in %.3f s wall (%.1f x real time), %llu ticks, "
            "%llu late ticks (max %.2f ms), rx %llu, tx %llu frames\n",
            sim_s, st.wall_s, st.wall_s > 0.0 ? sim_s / st.wall_s : 0.0,
            (unsigned long long)st.ticks, (unsigned long long)st.overruns,
            st.max_lateness_s * 1e3, (unsigned long long)st.rx_frames,
            (unsigned long long)st.tx_frames);
    if (st.ticks_missed + st.resets_watchdog + st.resets_brownout + st.flood_blocked > 0u) {
        fprintf(stderr,
                "agv_sim: %llu ticks missed, resets: %llu watchdog, %llu brown-out; flood: %llu "
                "frames received, %llu frames lost arbitration\n",
                (unsigned long long)st.ticks_missed, (unsigned long long)st.resets_watchdog,
                (unsigned long long)st.resets_brownout, (unsigned long long)st.flood_frames,
                (unsigned long long)st.flood_blocked);
    }
}

int main(int argc, char **argv)
{
    static sim_options_t opt;
    static sim_fault_schedule_t faults;
    const int prc = sim_options_parse(argc, argv, &opt, &faults);
    if (prc != 0) {
        return prc == 1 ? 0 : 2;
    }
    if (opt.dump_params) {
        sim_dump_params_json(stdout, opt.preset);
        return 0;
    }
    if (opt.scenario_spec != NULL) {
        sim_scenario_t scenario;
        char why[160];
        if (sim_scenario_parse_ex(opt.scenario_spec, &scenario, why, sizeof why) != 0) {
            fprintf(stderr, "agv_sim: bad --scenario '%s': %s\n", opt.scenario_spec, why);
            return 2;
        }
        sim_commander_init(&run.commander, opt.node_id, &scenario, FIRST_COMMAND_S,
                           opt.cmd_rate_hz, opt.cmd_jitter, opt.seed ^ 0xC0DEull);
        sim_commander_set_loss(&run.commander, opt.cmd_loss);
        run.commanding = true;
        if (opt.summary) {
            agv_params_t nominal;
            agv_params_load_preset(&nominal, opt.preset == SIM_PRESET_PAPER ? AGV_PRESET_PAPER
                                                                             : AGV_PRESET_DEFAULT);
            sim_metrics_init(&run.metrics, opt.node_id, &scenario,
                             (double)nominal.tracking_fault_rad_s);
            run.metering = true;
        }
        if (opt.duration_s < 0.0) {
            opt.duration_s = sim_scenario_duration(&scenario) + 1.0;
        }
    }

    sim_board_config_t cfg;
    if (board_config(&opt, &faults, &cfg) != 0) {
        return 2;
    }
    if (sim_board_configure(&cfg) != 0) {
        return 1;
    }
    if (opt.log_path != NULL) {
        if (sim_log_open(&run.log, opt.log_path, opt.node_id, LOG_PERIOD_S) != 0) {
            return 1;
        }
        run.logging = true;
    }
    sim_board_set_tick_hook(on_tick, NULL);
    sim_board_set_frame_observer(on_frame, NULL);
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);

    const int rc = sim_board_run(); /* agv_app_main(), again after each reset */

    sim_log_close(&run.log);
    sim_board_shutdown();
    if (run.metering) {
        sim_metrics_print(&run.metrics, stdout);
    }
    print_stats();
    return rc == 0 ? 0 : 1;
}
