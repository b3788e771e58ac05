/*
 * agv_sim: the wheel-controller firmware on the host, against the simulated
 * plant. The firmware application (src/app and the core in src) is unchanged; only the
 * HAL is the simulated board (hal_sim.c).
 *
 *   agv_sim --can vcan0                 real time, driven over SocketCAN
 *   agv_sim --scenario turning --lockstep --log out/run.csv
 *                                       in-process: the simulator itself
 *                                       sends TWIST_CMD frames to the node
 */
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "agv/app.h"
#include "agv/can_protocol.h"
#include "agv/param_store.h"
#include "agv/params.h"
#include "plant/plant.h"
#include "scenario/scenario.h"
#include "board/sim_board.h"
#include "agv_sim/sim_log.h"

#define COMMAND_PERIOD_S 0.02 /* a typical host sends twists at 50 Hz */
#define MAX_PLANT_FAULTS 16

typedef enum {
    PF_ENCODER_DEAD,
    PF_STALL,
    PF_CURRENT_SPIKE,
    PF_SUPPLY_SAG,
    PF_LOAD_STEP
} plant_fault_kind_t;

typedef struct {
    plant_fault_kind_t kind;
    int wheel;
    double value;
    double at_s;
    double for_s;
    bool applied;
} plant_fault_t;

typedef struct {
    uint8_t node_id;
    bool have_scenario;
    sim_scenario_t scenario;
    double scenario_start_s;
    double next_cmd_s;
    uint8_t twist_counter;
    uint8_t mode_counter;
    bool enabled_sent;
    bool finished;
    sim_log_t log;
    bool logging;
    plant_fault_t faults[MAX_PLANT_FAULTS];
    int fault_count;
} sim_run_t;

static sim_run_t run;

static void on_signal(int sig)
{
    (void)sig;
    sim_board_request_stop();
}

static void send_mode(agv_can_mode_t mode)
{
    agv_msg_mode_cmd_t m = {.mode = mode, .counter = run.mode_counter++};
    agv_can_frame_t f;
    if (agv_encode_mode_cmd(&m, run.node_id, &f) >= 0) {
        (void)sim_board_host_send(&f);
    }
}

static void send_twist(double vx, double vy, double wz, bool world)
{
    agv_msg_twist_cmd_t m = {.vx_m_s = (float)vx, .vy_m_s = (float)vy, .wz_rad_s = (float)wz,
                             .counter = run.twist_counter++, .world_frame = world};
    agv_can_frame_t f;
    if (agv_encode_twist_cmd(&m, run.node_id, &f) >= 0) {
        (void)sim_board_host_send(&f);
    }
}

/* The in-process host: enable, stream the scenario's twists at 50 Hz, then
 * stop and disable. */
static void drive_scenario(double t)
{
    if (!run.have_scenario || run.finished || t < run.next_cmd_s - 1e-9) {
        return;
    }
    run.next_cmd_s += COMMAND_PERIOD_S;
    if (!run.enabled_sent) {
        send_mode(AGV_CAN_MODE_ENABLE);
        run.enabled_sent = true;
        run.scenario_start_s = t + COMMAND_PERIOD_S;
        return;
    }
    const double ts = t - run.scenario_start_s;
    if (ts > sim_scenario_duration(&run.scenario)) {
        send_twist(0.0, 0.0, 0.0, false);
        send_mode(AGV_CAN_MODE_DISABLE);
        run.finished = true;
        return;
    }
    double vx = 0.0;
    double vy = 0.0;
    double wz = 0.0;
    bool world = false;
    sim_scenario_twist(&run.scenario, ts < 0.0 ? 0.0 : ts, &vx, &vy, &wz, &world);
    send_twist(vx, vy, wz, world);
}

static void apply_plant_faults(double t)
{
    sim_plant_t *p = sim_board_plant();
    for (int k = 0; k < run.fault_count; k++) {
        plant_fault_t *f = &run.faults[k];
        if (f->applied || t < f->at_s) {
            continue;
        }
        f->applied = true;
        switch (f->kind) {
        case PF_ENCODER_DEAD:
            sim_plant_fault_encoder_dead(p, (unsigned)f->wheel, true);
            break;
        case PF_STALL:
            sim_plant_fault_motor_stall(p, (unsigned)f->wheel, true);
            break;
        case PF_CURRENT_SPIKE:
            sim_plant_fault_current_spike(p, (unsigned)f->wheel, f->value, f->for_s);
            break;
        case PF_SUPPLY_SAG:
            sim_plant_fault_supply_sag(p, f->value, f->for_s);
            break;
        case PF_LOAD_STEP:
            sim_plant_set_load_torque(p, (unsigned)f->wheel, f->value);
            break;
        }
    }
}

static void on_tick(void *ctx, double t)
{
    (void)ctx;
    apply_plant_faults(t);
    drive_scenario(t);
    if (run.logging) {
        sim_log_tick(&run.log, t, sim_board_plant());
    }
}

static void on_frame(void *ctx, double t, const agv_can_frame_t *frame, bool to_node)
{
    (void)ctx;
    (void)t;
    if (run.logging) {
        sim_log_frame(&run.log, frame, to_node);
    }
}

/* --fault SPEC: see usage(). Returns 0 or -EINVAL. */
static int parse_fault(const char *spec, sim_board_faults_t *bf)
{
    double a = 0.0, b = 0.0, c = 0.0, d = 0.0;
    int w = 0;
    plant_fault_t pf = {0};
    if (run.fault_count >= MAX_PLANT_FAULTS) {
        return -EINVAL;
    }
    if (sscanf(spec, "encoder-dead:%d@%lf", &w, &a) == 2) {
        pf = (plant_fault_t){.kind = PF_ENCODER_DEAD, .wheel = w - 1, .at_s = a};
    } else if (sscanf(spec, "stall:%d@%lf", &w, &a) == 2) {
        pf = (plant_fault_t){.kind = PF_STALL, .wheel = w - 1, .at_s = a};
    } else if (sscanf(spec, "current-spike:%d:%lf@%lf+%lf", &w, &b, &a, &c) == 4) {
        pf = (plant_fault_t){.kind = PF_CURRENT_SPIKE, .wheel = w - 1, .value = b, .at_s = a,
                             .for_s = c};
    } else if (sscanf(spec, "load:%d:%lf@%lf", &w, &b, &a) == 3) {
        pf = (plant_fault_t){.kind = PF_LOAD_STEP, .wheel = w - 1, .value = b, .at_s = a};
    } else if (sscanf(spec, "supply-sag:%lf@%lf+%lf", &b, &a, &c) == 3) {
        pf = (plant_fault_t){.kind = PF_SUPPLY_SAG, .wheel = 1, .value = b, .at_s = a, .for_s = c};
    } else if (sscanf(spec, "can-drop:%lf", &d) == 1 && d >= 0.0 && d <= 1.0) {
        bf->rx_drop_probability = d;
        return 0;
    } else if (sscanf(spec, "can-corrupt:%lf@%lf", &d, &a) == 2 && d >= 0.0 && d <= 1.0 &&
               a >= 0.0) {
        bf->rx_corrupt_probability = d;
        bf->rx_corrupt_from_s = a;
        return 0;
    } else if (sscanf(spec, "can-corrupt:%lf", &d) == 1 && d >= 0.0 && d <= 1.0) {
        bf->rx_corrupt_probability = d;
        return 0;
    } else if (sscanf(spec, "bus-off@%lf+%lf", &a, &c) == 2) {
        bf->bus_off_at_s = a;
        bf->bus_off_for_s = c;
        return 0;
    } else if (sscanf(spec, "estop@%lf+%lf", &a, &c) == 2) {
        bf->estop_at_s = a;
        bf->estop_for_s = c;
        return 0;
    } else if (sscanf(spec, "nv-tear:%d", &w) == 1 && w > 0) {
        for (size_t k = 0; k < sizeof bf->nv_tear_writes / sizeof bf->nv_tear_writes[0]; k++) {
            if (bf->nv_tear_writes[k] == 0) {
                bf->nv_tear_writes[k] = w;
                return 0;
            }
        }
        return -EINVAL;
    } else {
        return -EINVAL;
    }
    if (pf.wheel < 0 || pf.wheel > 3 || pf.at_s < 0.0) {
        return -EINVAL;
    }
    run.faults[run.fault_count++] = pf;
    return 0;
}

static void usage(FILE *out)
{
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
          "  --mismatch K=F      scale a plant parameter: R, L, Kt, Ke, J, b, mass, mu\n"
          "  --seed N            noise seed\n"
          "  --dump-params --json  print the parameter table and the plant constants of\n"
          "                      the preset as JSON, then exit\n"
          "  --fault SPEC        encoder-dead:W@T  stall:W@T  current-spike:W:A@T+D\n"
          "                      load:W:NM@T  supply-sag:V@T+D  can-drop:P  can-corrupt:P[@T]\n"
          "                      bus-off@T+D  estop@T+D  nv-tear:N   (repeatable)\n",
          out);
}

static int apply_mismatch(sim_plant_params_t *p, const char *spec)
{
    char key[16];
    double f = 0.0;
    if (sscanf(spec, "%15[^=]=%lf", key, &f) != 2 || !(f > 0.0) || !isfinite(f)) {
        return -EINVAL;
    }
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        sim_motor_params_t *m = &p->motor[i];
        if (strcmp(key, "R") == 0) m->resistance_ohm *= f;
        else if (strcmp(key, "L") == 0) m->inductance_h *= f;
        else if (strcmp(key, "Kt") == 0) m->torque_const_nm_a *= f;
        else if (strcmp(key, "Ke") == 0) m->back_emf_v_s_rad *= f;
        else if (strcmp(key, "J") == 0) m->inertia_kg_m2 *= f;
        else if (strcmp(key, "b") == 0) m->viscous_nm_s_rad *= f;
        else if (strcmp(key, "mass") != 0 && strcmp(key, "mu") != 0) return -EINVAL;
    }
    if (strcmp(key, "mass") == 0) p->body_mass_kg *= f;
    if (strcmp(key, "mu") == 0) p->rolling_mu *= f;
    return 0;
}

/* --dump-params --json: the controller's parameter table and the plant's
 * constants for one preset, so that tools read them from the program
 * instead of parsing C. */
static void dump_json_number(FILE *out, const char *key, double v, bool comma)
{
    fprintf(out, "    \"%s\": %.9g%s\n", key, v, comma ? "," : "");
}

static void dump_params_json(FILE *out, sim_plant_preset_t preset)
{
    static const char *const types[] = {"F32", "U32", "BOOL", "ENUM"};
    agv_params_t params;
    agv_params_load_preset(&params, preset == SIM_PRESET_PAPER ? AGV_PRESET_PAPER
                                                               : AGV_PRESET_DEFAULT);
    fprintf(out, "{\n  \"preset\": \"%s\",\n  \"params\": [\n",
            preset == SIM_PRESET_PAPER ? "paper" : "default");
    const size_t n = agv_param_count();
    for (size_t k = 0; k < n; k++) {
        const agv_param_desc_t *d = agv_param_desc_at(k);
        fprintf(out,
                "    {\"id\": %u, \"name\": \"%s\", \"unit\": \"%s\", \"type\": \"%s\", "
                "\"min\": %.9g, \"max\": %.9g, \"value\": %.9g, \"default\": %.9g, "
                "\"paper\": %.9g, \"live\": %s, \"description\": \"%s\"}%s\n",
                (unsigned)d->id, d->name, d->unit, types[d->type & 3u], (double)d->min,
                (double)d->max, (double)agv_param_get(&params, d), (double)d->default_value,
                (double)d->paper_value, (d->flags & AGV_PF_LIVE) != 0u ? "true" : "false",
                d->description, k + 1 < n ? "," : "");
    }
    sim_plant_params_t pp;
    sim_plant_t plant;
    (void)sim_plant_params_from_preset(&pp, preset);
    (void)sim_plant_init(&plant, &pp);
    const agv_kin_geometry_t *g = &pp.geometry;
    fprintf(out, "  ],\n  \"plant\": {\n");
    dump_json_number(out, "wheel_radius_m", (double)g->wheel_radius_m, true);
    dump_json_number(out, "half_wheelbase_m", (double)g->half_wheelbase_m, true);
    dump_json_number(out, "half_track_m", (double)g->half_track_m, true);
    dump_json_number(out, "body_mass_kg", pp.body_mass_kg, true);
    dump_json_number(out, "wheel_mass_kg", pp.wheel_mass_kg, true);
    dump_json_number(out, "wheel_inertia_kg_m2", pp.wheel_inertia_kg_m2, true);
    dump_json_number(out, "body_yaw_inertia_kg_m2", pp.body_yaw_inertia_kg_m2, true);
    dump_json_number(out, "gravity_m_s2", pp.gravity_m_s2, true);
    dump_json_number(out, "rolling_mu", pp.rolling_mu, true);
    dump_json_number(out, "rolling_sign_speed_rad_s", pp.rolling_sign_speed_rad_s, true);
    dump_json_number(out, "traction_mu", pp.traction_mu, true);
    dump_json_number(out, "slip_speed_m_s", pp.slip_speed_m_s, true);
    dump_json_number(out, "supply_v", pp.supply_v, true);
    dump_json_number(out, "diode_drop_v", pp.diode_drop_v, true);
    dump_json_number(out, "motor_r_ohm", pp.motor[0].resistance_ohm, true);
    dump_json_number(out, "motor_l_h", pp.motor[0].inductance_h, true);
    dump_json_number(out, "motor_kt_nm_a", pp.motor[0].torque_const_nm_a, true);
    dump_json_number(out, "motor_ke_v_s_rad", pp.motor[0].back_emf_v_s_rad, true);
    dump_json_number(out, "motor_j_kg_m2", pp.motor[0].inertia_kg_m2, true);
    dump_json_number(out, "motor_b_nm_s_rad", pp.motor[0].viscous_nm_s_rad, true);
    dump_json_number(out, "counts_per_motor_rev", (double)pp.counts_per_motor_rev, true);
    dump_json_number(out, "gear_ratio", pp.gear_ratio, true);
    dump_json_number(out, "mass_kg", sim_plant_mass_kg(&plant), true);
    dump_json_number(out, "yaw_inertia_kg_m2", sim_plant_yaw_inertia_kg_m2(&plant), true);
    dump_json_number(out, "wheel_j_kg_m2", sim_plant_wheel_inertia_kg_m2(&plant, 0), true);
    dump_json_number(out, "traction_limit_n", sim_plant_traction_limit_n(&plant, 0), false);
    fprintf(out, "  }\n}\n");
}

int main(int argc, char **argv)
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
        {NULL, 0, NULL, 0}};

    sim_board_config_t cfg;
    memset(&cfg, 0, sizeof cfg);
    cfg.faults.bus_off_at_s = -1.0;
    cfg.faults.estop_at_s = -1.0;
    sim_plant_preset_t preset = SIM_PRESET_DEFAULT;
    const char *log_path = NULL;
    const char *scenario_spec = NULL;
    const char *mismatch[8];
    int mismatch_count = 0;
    double duration = -1.0;
    double current_noise = 0.0;
    unsigned long long seed = 1;
    long node_id = 1;
    bool dump_params = false;
    bool json = false;
    int opt;
    while ((opt = getopt_long(argc, argv, "h", options, NULL)) != -1) {
        switch (opt) {
        case 'c': cfg.can_iface = optarg; break;
        case 's': scenario_spec = optarg; break;
        case 'l': cfg.lockstep = true; break;
        case 'd': duration = strtod(optarg, NULL); break;
        case 'p':
            if (strcmp(optarg, "paper") == 0) {
                preset = SIM_PRESET_PAPER;
            } else if (strcmp(optarg, "default") != 0) {
                fprintf(stderr, "agv_sim: unknown preset '%s' (default | paper)\n", optarg);
                return 2;
            }
            break;
        case 'n': node_id = strtol(optarg, NULL, 0); break;
        case 'o': log_path = optarg; break;
        case 'v': cfg.nv_path = optarg; break;
        case 'j': cfg.support = SIM_JACK_STAND; break;
        case 'i': current_noise = strtod(optarg, NULL); break;
        case 'm':
            if (mismatch_count < 8) {
                mismatch[mismatch_count++] = optarg;
            }
            break;
        case 'S': seed = strtoull(optarg, NULL, 0); break;
        case 'f':
            if (parse_fault(optarg, &cfg.faults) != 0) {
                fprintf(stderr, "agv_sim: bad --fault '%s'\n", optarg);
                usage(stderr);
                return 2;
            }
            break;
        case 'D': dump_params = true; break;
        case 'J': json = true; break;
        case 'h': usage(stdout); return 0;
        default: usage(stderr); return 2;
        }
    }
    if (dump_params) {
        if (!json) {
            fprintf(stderr, "agv_sim: --dump-params needs --json (the only format)\n");
            return 2;
        }
        dump_params_json(stdout, preset);
        return 0;
    }
    if (node_id < 0 || node_id > 7) {
        fprintf(stderr, "agv_sim: --node-id must be 0..7\n");
        return 2;
    }
    if (cfg.can_iface == NULL && scenario_spec == NULL) {
        fprintf(stderr, "agv_sim: give --can IFACE, --scenario SPEC, or both\n");
        usage(stderr);
        return 2;
    }
    run.node_id = (uint8_t)node_id;
    if (scenario_spec != NULL) {
        if (sim_scenario_parse(scenario_spec, &run.scenario) != 0) {
            fprintf(stderr, "agv_sim: bad --scenario '%s'\n", scenario_spec);
            return 2;
        }
        run.have_scenario = true;
        run.next_cmd_s = 0.05; /* the node leaves BOOT first */
        if (duration < 0.0) {
            duration = sim_scenario_duration(&run.scenario) + 1.0;
        }
    }
    cfg.duration_s = duration;

    if (sim_plant_params_from_preset(&cfg.plant, preset) != 0) {
        return 1;
    }
    cfg.plant.current_noise_sigma_a = current_noise;
    cfg.plant.seed = seed;
    for (int k = 0; k < mismatch_count; k++) {
        if (apply_mismatch(&cfg.plant, mismatch[k]) != 0) {
            fprintf(stderr, "agv_sim: bad --mismatch '%s'\n", mismatch[k]);
            return 2;
        }
    }

    /* The board's storage comes from the factory holding the chosen preset
     * and node id (as if saved), unless --nv names an existing image. */
    static uint8_t image[1024];
    agv_params_t params;
    agv_params_load_preset(&params, preset == SIM_PRESET_PAPER ? AGV_PRESET_PAPER
                                                                 : AGV_PRESET_DEFAULT);
    params.node_id = (float)node_id;
    const int len = agv_param_store_encode(&params, 1u, image, sizeof image);
    if (len > 0) {
        cfg.nv_initial = image;
        cfg.nv_initial_len = (uint32_t)len;
    }

    if (sim_board_configure(&cfg) != 0) {
        return 1;
    }
    if (log_path != NULL) {
        if (sim_log_open(&run.log, log_path, run.node_id, 0.01) != 0) {
            return 1;
        }
        run.logging = true;
    }
    sim_board_set_tick_hook(on_tick, NULL);
    sim_board_set_frame_observer(on_frame, NULL);
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);

    const int rc = agv_app_main();

    sim_board_stats_t st;
    sim_board_stats(&st);
    sim_log_close(&run.log);
    sim_board_shutdown();
    const double sim_s = sim_board_time_s();
    fprintf(stderr,
            "agv_sim: simulated %.3f s in %.3f s wall (%.1f x real time), %llu ticks, "
            "%llu late ticks (max %.2f ms), rx %llu, tx %llu frames\n",
            sim_s, st.wall_s, st.wall_s > 0.0 ? sim_s / st.wall_s : 0.0,
            (unsigned long long)st.ticks, (unsigned long long)st.overruns,
            st.max_lateness_s * 1e3, (unsigned long long)st.rx_frames,
            (unsigned long long)st.tx_frames);
    return rc == 0 ? 0 : 1;
}
