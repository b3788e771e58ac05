/* The in-process commander (commander.h). */
#include "agv_sim/commander.h"

#include <string.h>

#include "agv/can_protocol.h"
#include "board/sim_board.h"

void sim_commander_init(sim_commander_t *c, uint8_t node_id, const sim_scenario_t *scenario,
                        double first_s, double rate_hz, double jitter, uint64_t seed)
{
    memset(c, 0, sizeof *c);
    c->node_id = node_id;
    c->scenario = *scenario;
    c->next_cmd_s = first_s;
    c->period_s = 1.0 / rate_hz;
    c->jitter = jitter;
    sim_rng_seed(&c->rng, seed);
}

void sim_commander_set_loss(sim_commander_t *c, double loss) { c->loss = loss; }

/* The next period: nominal, or jittered uniformly by +-jitter. */
static double next_period(sim_commander_t *c)
{
    if (c->jitter <= 0.0) {
        return c->period_s;
    }
    return c->period_s * (1.0 + c->jitter * (2.0 * sim_rng_uniform(&c->rng) - 1.0));
}

static void send_mode(sim_commander_t *c, agv_can_mode_t mode)
{
    const agv_msg_mode_cmd_t m = {.mode = mode, .counter = c->mode_counter++};
    agv_can_frame_t f;
    if (agv_encode_mode_cmd(&m, c->node_id, &f) >= 0) {
        (void)sim_board_host_send(&f);
    }
}

static void send_twist(sim_commander_t *c, double vx, double vy, double wz, bool world)
{
    const agv_msg_twist_cmd_t m = {.vx_m_s = (float)vx, .vy_m_s = (float)vy,
                                   .wz_rad_s = (float)wz, .counter = c->twist_counter++,
                                   .world_frame = world};
    agv_can_frame_t f;
    if (agv_encode_twist_cmd(&m, c->node_id, &f) >= 0) {
        (void)sim_board_host_send(&f);
    }
}

void sim_commander_tick(sim_commander_t *c, double t_s)
{
    if (c->finished || t_s < c->next_cmd_s - 1e-9) {
        return;
    }
    if (!c->enabled_sent) {
        send_mode(c, AGV_CAN_MODE_ENABLE);
        c->enabled_sent = true;
        c->scenario_start_s = t_s + c->period_s;
        c->next_cmd_s += c->period_s;
        return;
    }
    c->next_cmd_s += next_period(c);
    const double ts = t_s - c->scenario_start_s;
    if (ts > sim_scenario_duration(&c->scenario)) {
        send_twist(c, 0.0, 0.0, 0.0, false);
        send_mode(c, AGV_CAN_MODE_DISABLE);
        c->finished = true;
        return;
    }
    double vx = 0.0;
    double vy = 0.0;
    double wz = 0.0;
    bool world = false;
    sim_scenario_twist(&c->scenario, ts < 0.0 ? 0.0 : ts, &vx, &vy, &wz, &world);
    if (c->loss > 0.0 && sim_rng_uniform(&c->rng) < c->loss) {
        c->twist_counter++; /* lost on the host's side: the next one shows the gap */
        c->twists_lost++;
        return;
    }
    send_twist(c, vx, vy, wz, world);
}
