/* The CAN node's cyclic telemetry: the schedule table, the message builders
 * and the period means of WHEEL_TORQUE, BODY_FORCE and TRACTION and the
 * least TRACTION_MARGIN (see agv/node.h). */
#include <errno.h>
#include <stddef.h>
#include <string.h>

#include "node_internal.h"

/* Each message has its own millisecond phase within its period, so that
 * the controller queues at most a frame or two per tick; WHEEL_TORQUE and
 * BODY_FORCE share one, so that their period means cover the same ticks
 * (F = (1/r) J^T tau holds frame for frame). */
typedef struct {
    agv_msg_code_t code;
    uint16_t period_offset; /* offsetof the period parameter in agv_params_t */
    uint16_t phase_ms;
} telemetry_entry_t;

static const telemetry_entry_t telemetry_table[] = {
    {AGV_MSG_HEARTBEAT, offsetof(agv_params_t, period_heartbeat_ms), 0},
    {AGV_MSG_WHEEL_REF, offsetof(agv_params_t, period_wheel_ref_ms), 1},
    {AGV_MSG_WHEEL_SPEED, offsetof(agv_params_t, period_wheel_speed_ms), 2},
    {AGV_MSG_WHEEL_TORQUE, offsetof(agv_params_t, period_wheel_torque_ms), 3},
    {AGV_MSG_BODY_FORCE, offsetof(agv_params_t, period_body_force_ms), 3},
    {AGV_MSG_MOTOR_VOLTAGE, offsetof(agv_params_t, period_motor_voltage_ms), 4},
    {AGV_MSG_MOTOR_CURRENT, offsetof(agv_params_t, period_motor_current_ms), 5},
    {AGV_MSG_BODY_TWIST, offsetof(agv_params_t, period_body_twist_ms), 6},
    {AGV_MSG_ODOM_POSE, offsetof(agv_params_t, period_odom_ms), 8},
    {AGV_MSG_BUS_STATUS, offsetof(agv_params_t, period_bus_status_ms), 9},
    {AGV_MSG_DIAG, offsetof(agv_params_t, period_diag_ms), 7},
    {AGV_MSG_TRACTION, offsetof(agv_params_t, period_traction_ms), 3},
    {AGV_MSG_TRACTION_MARGIN, offsetof(agv_params_t, period_traction_margin_ms), 4},
    {AGV_MSG_PAYLOAD, offsetof(agv_params_t, period_payload_ms), 5},
};

#define TELEMETRY_COUNT (sizeof telemetry_table / sizeof telemetry_table[0])
_Static_assert(TELEMETRY_COUNT == AGV_NODE_TELEMETRY_COUNT,
               "AGV_NODE_TELEMETRY_COUNT (agv/node.h) must be the schedule's entry count");

static uint32_t period_ms_of(const agv_params_t *p, unsigned k)
{
    float period_f;
    memcpy(&period_f, (const unsigned char *)p + telemetry_table[k].period_offset,
           sizeof period_f);
    return (uint32_t)period_f;
}

int agv_node_telemetry_check(const agv_params_t *p, uint32_t tick_us)
{
    for (unsigned k = 0; k < TELEMETRY_COUNT; k++) {
        const uint32_t period_ms = period_ms_of(p, k);
        if (period_ms != 0u && period_ms * AGV_NODE_US_PER_MS < tick_us) {
            return -ERANGE;
        }
    }
    return 0;
}

void agv_node_telemetry_init(agv_node_t *n)
{
    for (unsigned k = 0; k < TELEMETRY_COUNT; k++) {
        n->tlm.next_due_us[k] = telemetry_table[k].phase_ms * AGV_NODE_US_PER_MS;
    }
}

void agv_node_telemetry_sample(agv_node_t *n, const agv_node_input_t *in)
{
    agv_node_telemetry_t *t = &n->tlm;
    t->supply_v = in->supply_v;
    memcpy(t->current_a, in->current_a, sizeof t->current_a);
    if (t->tau_ticks == UINT16_MAX || t->force_ticks == UINT16_MAX) {
        /* A message switched off for a minute: restart its window. */
        memset(t->tau_sum_nm, 0, sizeof t->tau_sum_nm);
        memset(t->force_sum, 0, sizeof t->force_sum);
        t->tau_ticks = 0;
        t->force_ticks = 0;
    }
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        t->tau_sum_nm[i] += n->last.torques.tau_d_nm[i];
    }
    t->tau_ticks++;
    t->force_sum[0] += n->last.force.fx_n;
    t->force_sum[1] += n->last.force.fy_n;
    t->force_sum[2] += n->last.force.mz_nm;
    t->force_ticks++;
    t->overdrive_seen |= n->last.torques.overdrive_mask;
    if (t->traction_ticks == UINT16_MAX) {
        memset(t->traction_sum_n, 0, sizeof t->traction_sum_n);
        t->traction_ticks = 0;
    }
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        t->traction_sum_n[i] += n->last.torques.traction_n[i];
        const float m = n->last.torques.traction_margin[i];
        t->margin_min[i] = (t->margin_open && !(m < t->margin_min[i])) ? t->margin_min[i] : m;
    }
    t->traction_ticks++;
    t->margin_open = true;
}

void agv_node_emit(agv_node_t *n, agv_node_output_t *out, const agv_can_msg_desc_t *d,
                   const void *msg)
{
    if (out->tx_count >= AGV_NODE_TX_V1_MAX) { /* v1 emits first: tx_count is its own */
        n->tlm.tx_dropped = agv_node_saturating_inc(n->tlm.tx_dropped);
        return;
    }
    if (agv_can_encode(d, msg, n->node_id, &out->tx[out->tx_count]) >= 0) {
        out->tx_count++;
    }
}

static uint8_t sat_u8(uint32_t v) { return v > UINT8_MAX ? UINT8_MAX : (uint8_t)v; }

/* The mean since the last WHEEL_TORQUE: a single tick's value would alias
 * the current pulses of each new command step. */
static agv_msg_wheel_torque_t wheel_torque_mean(agv_node_telemetry_t *t)
{
    agv_msg_wheel_torque_t m;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        m.tau_nm[i] = t->tau_sum_nm[i] / (float)t->tau_ticks;
        t->tau_sum_nm[i] = 0.0f;
    }
    t->tau_ticks = 0;
    return m;
}

/* Mean wrench since the last BODY_FORCE; over-drive if any tick was. */
static agv_msg_body_force_t body_force_mean(agv_node_telemetry_t *t)
{
    const agv_msg_body_force_t m = {t->force_sum[0] / (float)t->force_ticks,
                                    t->force_sum[1] / (float)t->force_ticks,
                                    t->force_sum[2] / (float)t->force_ticks, t->overdrive_seen};
    memset(t->force_sum, 0, sizeof t->force_sum);
    t->force_ticks = 0;
    t->overdrive_seen = 0;
    return m;
}

/* Mean traction force since the last TRACTION. */
static agv_msg_traction_t traction_mean(agv_node_telemetry_t *t)
{
    agv_msg_traction_t m;
    const float inv = t->traction_ticks > 0u ? 1.0f / (float)t->traction_ticks : 0.0f;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        m.f_n[i] = t->traction_sum_n[i] * inv;
        t->traction_sum_n[i] = 0.0f;
    }
    t->traction_ticks = 0;
    return m;
}

/* Least margin since the last TRACTION_MARGIN (1 before the first tick). */
static agv_msg_traction_margin_t traction_margin_min(agv_node_telemetry_t *t)
{
    agv_msg_traction_margin_t m;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        m.margin[i] = t->margin_open ? t->margin_min[i] : 1.0f;
    }
    t->margin_open = false;
    return m;
}

static agv_msg_payload_t payload(const agv_control_output_t *c)
{
    return (agv_msg_payload_t){.mass_kg = c->payload.mass_kg,
                               .mass_sigma_kg = c->payload.mass_sigma_kg,
                               .yaw_inertia_kg_m2 = c->payload.yaw_inertia_kg_m2,
                               .yaw_sigma_kg_m2 = c->payload.yaw_sigma_kg_m2,
                               .flags = (uint8_t)(c->payload.flags & 0x0Fu)};
}

static agv_msg_bus_status_t bus_status(const agv_node_t *n, const agv_node_input_t *in)
{
    const agv_node_rejects_t *r = &n->intake.rejects;
    return (agv_msg_bus_status_t){.tec = in->tec, .rec = in->rec, .bus_state = in->bus_state,
                                  .bus_off_count = in->bus_off_count, .rej_crc = r->crc,
                                  .rej_counter = r->counter, .rej_dlc = r->dlc,
                                  .rej_range = r->range};
}

static agv_msg_diag_t diag(const agv_node_t *n, const agv_node_input_t *in)
{
    return (agv_msg_diag_t){.supply_v = n->tlm.supply_v,
                            .rej_unknown = n->intake.rejects.unknown,
                            .rej_state = n->intake.rejects.state,
                            .cmd_timeouts = n->sup.cmd_timeouts,
                            .tx_dropped = sat_u8(n->tlm.tx_dropped + in->tx_dropped),
                            .rx_overflow = sat_u8(in->rx_overflow)};
}

/* One switch over the messages, one case each: splitting it would only
 * scatter the table of what each message carries. */
static void telemetry_message(agv_node_t *n, const agv_node_input_t *in, agv_msg_code_t code,
                              agv_node_output_t *out)
{
    const agv_control_output_t *c = &n->last;
    union {
        agv_msg_heartbeat_t hb;
        agv_msg_wheel_speeds_t ws;
        agv_msg_wheel_torque_t wt;
        agv_msg_motor_voltage_t mv;
        agv_msg_motor_current_t mc;
        agv_msg_body_twist_t bt;
        agv_msg_body_force_t bf;
        agv_msg_odom_pose_t op;
        agv_msg_bus_status_t bs;
        agv_msg_diag_t dg;
        agv_msg_traction_t tr;
        agv_msg_traction_margin_t tm;
        agv_msg_payload_t pl;
    } m;
    memset(&m, 0, sizeof m);
    switch (code) {
    case AGV_MSG_HEARTBEAT:
        m.hb = (agv_msg_heartbeat_t){.state = n->state, .faults = n->faults,
                                     .warnings = agv_node_warnings(n, in),
                                     .limited_by = c->limited_by,
                                     .protocol_version = AGV_CAN_PROTOCOL_VERSION,
                                     .counter = n->tlm.heartbeat_counter++};
        break;
    case AGV_MSG_WHEEL_REF:
        memcpy(m.ws.w_rad_s, c->wheel_ref_rad_s, sizeof m.ws.w_rad_s);
        break;
    case AGV_MSG_WHEEL_SPEED:
        memcpy(m.ws.w_rad_s, c->wheel_rad_s, sizeof m.ws.w_rad_s);
        break;
    case AGV_MSG_WHEEL_TORQUE:
        m.wt = wheel_torque_mean(&n->tlm);
        break;
    case AGV_MSG_MOTOR_VOLTAGE:
        memcpy(m.mv.v_v, c->voltage_v, sizeof m.mv.v_v);
        break;
    case AGV_MSG_MOTOR_CURRENT:
        memcpy(m.mc.i_a, n->tlm.current_a, sizeof m.mc.i_a);
        break;
    case AGV_MSG_BODY_TWIST:
        m.bt = (agv_msg_body_twist_t){c->twist_meas.vx_m_s, c->twist_meas.vy_m_s,
                                      c->twist_meas.wz_rad_s, c->slip_residual_rad_s};
        break;
    case AGV_MSG_BODY_FORCE:
        m.bf = body_force_mean(&n->tlm);
        break;
    case AGV_MSG_ODOM_POSE:
        m.op = (agv_msg_odom_pose_t){c->pose.x_m, c->pose.y_m, c->pose.theta_rad};
        break;
    case AGV_MSG_BUS_STATUS:
        m.bs = bus_status(n, in);
        break;
    case AGV_MSG_DIAG:
        m.dg = diag(n, in);
        break;
    case AGV_MSG_TRACTION:
        m.tr = traction_mean(&n->tlm);
        break;
    case AGV_MSG_TRACTION_MARGIN:
        m.tm = traction_margin_min(&n->tlm);
        break;
    case AGV_MSG_PAYLOAD:
        m.pl = payload(c);
        break;
    default:
        return;
    }
    agv_node_emit(n, out, agv_can_msg_find(code), &m);
}

void agv_node_telemetry(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out)
{
    /* Scheduled in microseconds with wrap-safe differences: now_us wraps
     * after 71.6 minutes, and so may every due time. */
    uint32_t *next_due_us = n->tlm.next_due_us;
    for (unsigned k = 0; k < TELEMETRY_COUNT; k++) {
        const uint32_t period_us = period_ms_of(&n->params, k) * AGV_NODE_US_PER_MS;
        if (period_us == 0u) {
            /* Off: due the moment it is switched on, however long that
             * takes (a frozen due time would compare wrongly after 35.8
             * minutes, half the clock's range). */
            next_due_us[k] = n->now_us;
            continue;
        }
        if ((int32_t)(n->now_us - next_due_us[k]) < 0) {
            continue;
        }
        next_due_us[k] += period_us;
        if ((int32_t)(n->now_us - next_due_us[k]) >= 0) {
            next_due_us[k] = n->now_us + period_us; /* fell behind: no burst */
        }
        telemetry_message(n, in, telemetry_table[k].code, out);
    }
}
