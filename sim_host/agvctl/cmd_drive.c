/* agvctl drive SCENARIO: MODE enable, the scenario's twists, zero twist,
 * MODE disable, a summary. */
#include <math.h>
#include <string.h>

#include "agvctl/agvctl.h"
#include "common/telemetry.h"
#include "scenario/scenario.h"

#define DRIVE_SETTLE_MS     20  /* after MODE enable, before the first twist */
#define DRIVE_ENABLE_WAIT_S 1.0 /* heartbeats seen but never ENABLED by then: abort */

typedef struct {
    const sim_scenario_t *scn;
    sim_telemetry_t tlm;
    unsigned hb_count;
    bool ever_enabled;
    bool fault;
    double max_speed;
    const char *abort_reason;
} drive_t;

static int on_drive_frame(void *ctx, const agv_can_frame_t *f, uint64_t ts)
{
    drive_t *dr = ctx;
    (void)ts;
    if (sim_telemetry_feed(&dr->tlm, f) == (int)AGV_MSG_HEARTBEAT) {
        dr->hb_count++;
        if (dr->tlm.state == AGV_CAN_STATE_ENABLED) {
            dr->ever_enabled = true;
        } else if (dr->tlm.state == AGV_CAN_STATE_FAULT) {
            dr->fault = true;
        }
    }
    return 0;
}

static int make_drive_twist(void *ctx, bus_t *b, double t_s, bool stop, agv_can_frame_t *f)
{
    drive_t *dr = ctx;
    if (!stop && dr->fault) {
        dr->abort_reason = "the controller reported FAULT";
        return 1;
    }
    if (!stop && dr->hb_count > 0u && !dr->ever_enabled && t_s >= DRIVE_ENABLE_WAIT_S) {
        dr->abort_reason = "the controller did not enable within 1 s";
        return 1;
    }
    double vx = 0.0;
    double vy = 0.0;
    double wz = 0.0;
    bool world = false;
    sim_scenario_twist(dr->scn, t_s, &vx, &vy, &wz, &world);
    if (stop) {
        vx = vy = wz = 0.0;
    }
    const double sp = hypot(vx, vy);
    dr->max_speed = sp > dr->max_speed ? sp : dr->max_speed;
    return make_twist(b, vx, vy, wz, world, f);
}

/* " estop_cmd tracking": the names of the fault bits, agv/status_bits.h. */
static void print_fault_names(unsigned faults)
{
    for (unsigned bit = 0; bit < 16u; bit++) {
        if ((faults & (1u << bit)) != 0u) {
            char name[32];
            printf(" %s", status_bit_name(AGV_STATUS_FAULT, bit, name, sizeof name));
        }
    }
}

/* MODE enable, then DRIVE_SETTLE_MS listening. */
static int drive_enable(bus_t *b, drive_t *dr)
{
    int e = send_mode(b, AGV_CAN_MODE_ENABLE, "MODE_CMD enable");
    if (e != EX_OK) {
        return e;
    }
    const uint64_t settle = mono_ns() + DRIVE_SETTLE_MS * 1000000ull;
    while (e == EX_OK && !g_stop && mono_ns() < settle) {
        e = bus_pump(b, 1 + (int)((settle - mono_ns()) / 1000000ull), on_drive_frame, dr);
    }
    return g_stop ? EX_INTR : e;
}

static void drive_report(const bus_t *b, const drive_t *dr, const stream_stats_t *st, int d)
{
    const sim_scenario_t *scn = dr->scn;
    sim_scenario_sample_t ref;
    sim_scenario_sample(scn, sim_scenario_duration(scn), &ref);
    printf("  sent %u TWIST_CMD (%s frame, zero twist last) in %.2f s, max send lateness "
           "%.1f ms, %u queue-full retries; then MODE disable%s\n",
           st->frames, scn->kind == SIM_SCENARIO_TURNING || scn->step_world ? "world" : "body",
           st->elapsed_s, st->max_late_ms, b->send_retries, d == EX_OK ? "" : " FAILED");
    printf("  commanded: max speed %.3f m/s; reference end pose x=%.4f m y=%.4f m "
           "theta=%.4f rad\n", dr->max_speed, ref.x_m, ref.y_m, ref.theta_rad);
    if (dr->hb_count == 0u) {
        printf("  controller: no HEARTBEAT from node %u seen (is it running?)\n", b->node);
    } else {
        char state[32];
        printf("  controller: %u heartbeats, last state %s, faults 0x%04X", dr->hb_count,
               state_name((unsigned)dr->tlm.state, state, sizeof state), dr->tlm.faults);
        print_fault_names(dr->tlm.faults);
        printf(", warnings 0x%04X\n", dr->tlm.warnings);
    }
    if (sim_telemetry_seen(&dr->tlm, AGV_MSG_ODOM_POSE)) {
        printf("  odometry end pose: x=%.4f m y=%.4f m theta=%.4f rad\n", dr->tlm.pose[0],
               dr->tlm.pose[1], dr->tlm.pose[2]);
    }
}

/* Enable, stream, disable (always tried); the summary. */
static int drive_run(bus_t *b, drive_t *dr, double rate)
{
    stream_stats_t st;
    memset(&st, 0, sizeof st);
    int e = drive_enable(b, dr);
    if (e == EX_OK) {
        e = stream(b, rate, sim_scenario_duration(dr->scn), make_drive_twist, dr,
                   on_drive_frame, dr, "TWIST_CMD", &st);
    }
    /* always try to leave the controller disabled */
    const int d = b->bus_off ? EX_BUS : send_mode(b, AGV_CAN_MODE_DISABLE, "MODE_CMD disable");
    if (e == EX_OK) {
        e = d;
    }
    (void)bus_pump(b, 0, on_drive_frame, dr);
    drive_report(b, dr, &st, d);
    if (st.aborted) {
        errmsg("drive aborted: %s", dr->abort_reason != NULL ? dr->abort_reason : "?");
    } else if (e == EX_INTR) {
        errmsg("drive interrupted; zero twist and MODE disable sent");
    }
    return e;
}

int cmd_drive(const opts_t *o, const agvctl_cmd_t *c)
{
    (void)c; /* its arguments are checked by the dispatcher */
    int e = EX_OK;
    sim_scenario_t scn;
    char why[160];
    if (sim_scenario_parse_ex(o->pos[0], &scn, why, sizeof why) != 0) {
        errmsg("drive: bad scenario '%s': %s", o->pos[0], why);
        return EX_USAGE;
    }
    const double rate = (o->given & O_RATE) != 0u ? o->rate_hz : (double)DEFAULT_RATE_HZ;
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    if ((e = bus_filter_node(&b, false)) != EX_OK) {
        bus_close(&b);
        return e;
    }
    install_signals();
    drive_t dr = { .scn = &scn };
    sim_telemetry_init(&dr.tlm, b.node);
    char desc[160];
    sim_scenario_describe(&scn, desc, sizeof desc);
    printf("drive %s: node %u on %s, %g Hz, %.2f s\n", desc, b.node, b.iface, rate,
           sim_scenario_duration(&scn));
    fflush(stdout);
    e = drive_run(&b, &dr, rate);
    bus_close(&b);
    return e;
}
