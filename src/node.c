/* The CAN node: state machine, watchdog, commands, parameters, telemetry
 * (see agv/node.h and docs/can-protocol.md). */
#include "agv/node.h"

#include <errno.h>
#include <math.h>
#include <string.h>

#include "agv/inline_util.h"

#define BUS_OFF_RETRY_US 100000u      /* like SocketCAN restart-ms 100 */
#define REJECT_WARN_US 1000000u       /* CMD_REJECTED stays up this long */
#define OVERCURRENT_DEBOUNCE_TICKS 2u /* one noisy sample never trips */
#define STALL_TIME_US 500000u
#define TRACKING_TIME_US 500000u
#define STALL_DUTY 0.5f               /* share of the drive window at standstill */
#define STALL_SPEED_RAD_S 0.2f

enum { E2E_MODE = 0, E2E_TWIST = 1, E2E_WHEEL = 2 };

static uint32_t saturating_inc(uint32_t v) { return v == UINT32_MAX ? v : v + 1u; }

static void note_reject(agv_node_t *n, uint32_t *counter)
{
    *counter = saturating_inc(*counter);
    n->any_reject = true;
    n->last_reject_us = n->now_us;
}

/* Rebuilds the control configuration; keeps the old one on failure. */
static int apply_params(agv_node_t *n)
{
    agv_control_config_t cfg;
    const int rc = agv_control_config_from_params(&cfg, &n->params);
    if (rc == 0) {
        if (n->period_us != 0u) {
            /* The tick runs at the period the application configured at
             * boot: a written control_period_us applies after save and
             * reboot (like the bit rate), never to the running loop. */
            agv_control_config_set_dt(&cfg, (float)n->period_us * 1e-6f);
        }
        n->control_cfg = cfg;
    }
    return rc;
}

/* Cyclic telemetry. Each message has its own millisecond phase within its
 * period, so that the controller queues at most a frame or two per tick;
 * WHEEL_TORQUE and BODY_FORCE share one, so that their period means cover
 * the same ticks (F = (1/r) J^T tau holds frame for frame). */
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
};

#define TELEMETRY_COUNT (sizeof telemetry_table / sizeof telemetry_table[0])

void agv_node_init(agv_node_t *node, const agv_params_t *params, bool from_storage,
                   agv_preset_t factory, uint16_t boot_warnings, int can_start_result)
{
    memset(node, 0, sizeof *node);
    node->factory = factory;
    node->params = *params;
    node->warnings_sticky = boot_warnings;
    if (!from_storage) {
        node->warnings_sticky |= AGV_WARN_NV_DEFAULTS;
    }
    if (apply_params(node) != 0) {
        /* Run on factory values so telemetry stays meaningful, but never
         * drive: CONFIG cannot be cleared without a valid configuration. */
        node->persistent_faults |= AGV_FAULT_CONFIG;
        agv_params_load_preset(&node->params, factory);
        (void)apply_params(node);
    }
    if (can_start_result != 0) {
        node->persistent_faults |= AGV_FAULT_CAN_INIT;
    }
    node->faults = node->persistent_faults;
    node->node_id = (uint8_t)node->params.node_id;
    node->period_us = (uint32_t)node->params.control_period_us;
    node->state = AGV_CAN_STATE_BOOT;
    node->cmd_kind = AGV_CMD_STOP;
    agv_control_reset(&node->control);
    for (int i = 0; i < 3; i++) {
        agv_e2e_reset(&node->e2e[i]);
    }
    for (unsigned k = 0; k < TELEMETRY_COUNT; k++) {
        node->next_due_us[k] = telemetry_table[k].phase_ms * 1000u;
    }
}

const agv_params_t *agv_node_params(const agv_node_t *node) { return &node->params; }

void agv_node_can_filter(uint8_t node_id, uint16_t *match, uint16_t *mask)
{
    /* Low 7 bits carry 0x70 | page << 3 | node: accept both pages of ours. */
    *match = (uint16_t)(0x70u | (node_id & 0x07u));
    *mask = 0x077u;
}

/* ---- commands ---------------------------------------------------------- */

static void feed_watchdog(agv_node_t *n)
{
    n->last_cmd_us = n->now_us;
    n->timed_out = false;
}

static void enter_enabled(agv_node_t *n)
{
    n->state = AGV_CAN_STATE_ENABLED;
    n->cmd_kind = AGV_CMD_STOP;
    for (int i = 0; i < 3; i++) {
        agv_e2e_reset(&n->e2e[i]);
    }
    feed_watchdog(n);
}

static void handle_mode(agv_node_t *n, const agv_msg_mode_cmd_t *m)
{
    switch (m->mode) {
    case AGV_CAN_MODE_DISABLE:
        if (n->state == AGV_CAN_STATE_ENABLED) {
            n->state = AGV_CAN_STATE_IDLE;
        }
        break;
    case AGV_CAN_MODE_ENABLE:
        if (n->state == AGV_CAN_STATE_IDLE) {
            enter_enabled(n);
        } else if (n->state != AGV_CAN_STATE_ENABLED) {
            note_reject(n, &n->rejects.state);
            return;
        }
        break;
    case AGV_CAN_MODE_ESTOP:
        n->faults |= AGV_FAULT_ESTOP_CMD;
        break;
    case AGV_CAN_MODE_CLEAR_FAULTS:
        n->clear_requested = true;
        break;
    default:
        note_reject(n, &n->rejects.range);
        return;
    }
    /* MODE_CMD does not feed the watchdog: it guards the motion command
     * stream, and a host that only repeats "enable" is not commanding
     * motion. Entering ENABLED starts the timer. */
}

/* Counts a command whose wheel speeds exceed the limit (it is saturated by
 * the control step, keeping its direction). */
static void note_if_clamped(agv_node_t *n, agv_twist_t body)
{
    float w[AGV_WHEEL_COUNT];
    bool limited = false;
    (void)agv_kin_saturate(&n->control_cfg.kin, &body, n->control_cfg.wheel_limit_rad_s, w,
                           &limited);
    if (limited) {
        n->rejects.clamped = saturating_inc(n->rejects.clamped);
    }
}

static void handle_command(agv_node_t *n, const agv_can_frame_t *f, agv_msg_code_t code)
{
    const agv_can_msg_desc_t *d = agv_can_msg_find(code);
    const int slot = code == AGV_MSG_MODE_CMD ? E2E_MODE
                     : code == AGV_MSG_TWIST_CMD ? E2E_TWIST : E2E_WHEEL;
    uint8_t crc_index = 0;
    uint8_t counter = 0;
    if (f->dlc != d->dlc || agv_can_e2e_fields(d, f, &crc_index, &counter) != 0) {
        note_reject(n, &n->rejects.dlc);
        return;
    }
    /* A sender silent for longer than the command timeout may have
     * restarted with any counter. */
    if (n->now_us - n->e2e_last_us[slot] > (uint32_t)n->params.cmd_timeout_ms * 1000u) {
        agv_e2e_resync(&n->e2e[slot]);
    }
    const agv_e2e_result_t e2e =
        agv_e2e_check(&n->e2e[slot], f, crc_index, counter,
                      (uint8_t)n->params.e2e_counter_window, n->params.e2e_enable != 0.0f);
    switch (e2e) {
    case AGV_E2E_OK:
        n->e2e_last_us[slot] = n->now_us;
        break;
    case AGV_E2E_BAD_CRC:
        note_reject(n, &n->rejects.crc);
        return;
    case AGV_E2E_REPEATED:
    case AGV_E2E_JUMP:
    default:
        note_reject(n, &n->rejects.counter);
        return;
    }

    if (code == AGV_MSG_MODE_CMD) {
        agv_msg_mode_cmd_t m;
        if (agv_decode_mode_cmd(f, &m) != 0) {
            note_reject(n, &n->rejects.range);
            return;
        }
        handle_mode(n, &m);
        return;
    }
    /* Motion commands are only taken while enabled: a stale twist must never
     * be waiting when the base is enabled. */
    if (code == AGV_MSG_TWIST_CMD) {
        agv_msg_twist_cmd_t m;
        if (agv_decode_twist_cmd(f, &m) != 0) {
            note_reject(n, &n->rejects.range);
            return;
        }
        if (n->state != AGV_CAN_STATE_ENABLED) {
            note_reject(n, &n->rejects.state);
            return;
        }
        n->cmd_kind = m.world_frame ? AGV_CMD_TWIST_WORLD : AGV_CMD_TWIST_BODY;
        n->cmd_twist = (agv_twist_t){m.vx_m_s, m.vy_m_s, m.wz_rad_s};
        note_if_clamped(n, m.world_frame ? agv_twist_world_to_body(
                                               n->cmd_twist, n->control.odom.pose.theta_rad)
                                         : n->cmd_twist);
    } else {
        agv_msg_wheel_cmd_t m;
        if (agv_decode_wheel_cmd(f, &m) != 0) {
            note_reject(n, &n->rejects.range);
            return;
        }
        if (n->state != AGV_CAN_STATE_ENABLED) {
            note_reject(n, &n->rejects.state);
            return;
        }
        n->cmd_kind = AGV_CMD_WHEELS;
        float largest = 0.0f;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            n->cmd_wheels[i] = m.w_rad_s[i];
            largest = agv_fmaxf(largest, fabsf(m.w_rad_s[i]));
        }
        if (largest > n->control_cfg.wheel_limit_rad_s) {
            n->rejects.clamped = saturating_inc(n->rejects.clamped);
        }
    }
    feed_watchdog(n);
}

/* ---- parameters -------------------------------------------------------- */

static agv_can_param_status_t status_of(agv_param_status_t st)
{
    switch (st) {
    case AGV_PARAM_OK:
        return AGV_CAN_PST_OK;
    case AGV_PARAM_UNKNOWN:
        return AGV_CAN_PST_UNKNOWN_PARAM;
    case AGV_PARAM_NOT_LIVE:
        return AGV_CAN_PST_READ_ONLY_WHILE_ENABLED;
    case AGV_PARAM_NOT_A_NUMBER:
        return AGV_CAN_PST_NOT_A_NUMBER;
    case AGV_PARAM_OUT_OF_RANGE:
    default:
        return AGV_CAN_PST_OUT_OF_RANGE;
    }
}

static void emit(agv_node_t *n, agv_node_output_t *out, const agv_can_msg_desc_t *d,
                 const void *msg)
{
    if (out->tx_count >= AGV_NODE_TX_MAX) {
        n->tx_dropped = saturating_inc(n->tx_dropped);
        return;
    }
    if (agv_can_encode(d, msg, n->node_id, &out->tx[out->tx_count]) >= 0) {
        out->tx_count++;
    }
}

static void handle_param(agv_node_t *n, const agv_can_frame_t *f, agv_node_output_t *out)
{
    agv_msg_param_t req;
    const int rc = agv_decode_param_req(f, &req);
    if (rc == -EBADMSG) {
        note_reject(n, &n->rejects.dlc);
        return;
    }
    if (rc != 0) {
        note_reject(n, &n->rejects.range);
        return;
    }
    agv_msg_param_t rsp = {.op = req.op, .param = req.param, .status = AGV_CAN_PST_OK};
    const bool enabled = n->state == AGV_CAN_STATE_ENABLED;
    const agv_param_desc_t *d = agv_param_find(req.param);

    switch (req.op) {
    case AGV_CAN_OP_READ:
        if (d == NULL) {
            rsp.status = AGV_CAN_PST_UNKNOWN_PARAM;
        }
        break;
    case AGV_CAN_OP_WRITE: {
        const float old = d != NULL ? agv_param_get(&n->params, d) : 0.0f;
        rsp.status = status_of(agv_param_set(&n->params, req.param, req.value, enabled));
        if (rsp.status == AGV_CAN_PST_NOT_A_NUMBER) {
            note_reject(n, &n->rejects.range);
        }
        if (rsp.status == AGV_CAN_PST_OK && apply_params(n) != 0) {
            /* In range alone, but inconsistent with the rest: undo. */
            (void)agv_param_set(&n->params, req.param, old, false);
            rsp.status = AGV_CAN_PST_OUT_OF_RANGE;
        }
        break;
    }
    case AGV_CAN_OP_SAVE:
        if (enabled) {
            rsp.status = AGV_CAN_PST_READ_ONLY_WHILE_ENABLED; /* flash erase stalls the CPU */
        } else {
            /* A second save while one is pending joins it: one answer, with
             * the real storage result, when the write is done. */
            if (!n->save_pending) {
                n->save_pending = true;
                n->pending_rsp = rsp;
                out->save_params = true;
            }
            return; /* answered by agv_node_storage_done */
        }
        break;
    case AGV_CAN_OP_RESTORE_DEFAULTS:
        if (enabled) {
            rsp.status = AGV_CAN_PST_READ_ONLY_WHILE_ENABLED;
        } else {
            agv_params_load_preset(&n->params, n->factory);
            (void)apply_params(n);
        }
        break;
    default:
        rsp.status = AGV_CAN_PST_BAD_OP;
        break;
    }
    d = agv_param_find(req.param);
    rsp.value = d != NULL ? agv_param_get(&n->params, d) : 0.0f;
    emit(n, out, agv_can_msg_find(AGV_MSG_PARAM_RSP), &rsp);
}

void agv_node_storage_done(agv_node_t *node, int result)
{
    if (!node->save_pending) {
        return;
    }
    node->save_pending = false;
    node->pending_rsp.status = result == 0 ? AGV_CAN_PST_OK : AGV_CAN_PST_STORAGE_ERROR;
    node->rsp_pending = true;
}

static void handle_frame(agv_node_t *n, const agv_can_frame_t *f)
{
    uint8_t node_id = 0;
    agv_msg_code_t code = AGV_MSG_MODE_CMD;
    if (agv_can_parse_id(f->id, &node_id, &code) != 0 || node_id != n->node_id) {
        return; /* another device's or another controller's traffic */
    }
    switch (code) {
    case AGV_MSG_MODE_CMD:
    case AGV_MSG_TWIST_CMD:
    case AGV_MSG_WHEEL_CMD:
        handle_command(n, f, code);
        break;
    case AGV_MSG_PARAM_REQ:
        /* Served one per tick: a write rebuilds the configuration (about
         * 31 000 instructions on the M4), and 16 of them in one tick would
         * make it late. */
        if (n->param_queue_len < AGV_NODE_PARAM_QUEUE) {
            n->param_queue[n->param_queue_len++] = *f;
        } else {
            note_reject(n, &n->rejects.state);
        }
        break;
    default:
        note_reject(n, &n->rejects.unknown); /* our id, but nothing we accept */
        break;
    }
}

/* ---- supervision --------------------------------------------------------- */

static uint16_t fault_conditions(agv_node_t *n, const agv_node_input_t *in)
{
    const agv_params_t *p = &n->params;
    uint16_t f = n->persistent_faults;
    if (in->estop_input) {
        f |= AGV_FAULT_ESTOP_INPUT;
    }
    if (in->tick_late) {
        f |= AGV_FAULT_TICK;
    }
    if (!isfinite(in->supply_v)) {
        f |= AGV_FAULT_SENSOR;
    } else if (in->supply_v < p->undervoltage_v) {
        f |= AGV_FAULT_UNDERVOLTAGE;
    } else if (in->supply_v > p->overvoltage_v) {
        f |= AGV_FAULT_OVERVOLTAGE;
    }
    bool over = false;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        if (!isfinite(in->current_a[i])) {
            f |= AGV_FAULT_SENSOR;
        } else if (fabsf(in->current_a[i]) > p->overcurrent_a) {
            over = true;
        }
    }
    n->overcurrent_ticks = over ? (uint16_t)(n->overcurrent_ticks + 1u) : 0u;
    if (n->overcurrent_ticks >= OVERCURRENT_DEBOUNCE_TICKS) {
        f |= AGV_FAULT_OVERCURRENT;
        n->overcurrent_ticks = OVERCURRENT_DEBOUNCE_TICKS;
    }
    /* A wheel driven hard that does not turn: locked rotor or dead encoder.
     * Either way the loop is open and must stop. "Hard" is relative to the
     * window the speed loop has at standstill: supply times max duty,
     * narrowed by the current limit to R I_max (duty 0.44 with the
     * defaults, so a fixed duty threshold of 0.5 would never trip). */
    bool stalled = false;
    if (n->state == AGV_CAN_STATE_ENABLED) {
        const agv_control_config_t *c = &n->control_cfg;
        float window_v = c->max_duty * in->supply_v;
        if (c->current_limit_a > 0.0f) {
            window_v = agv_fminf(window_v, c->motor.resistance_ohm * c->current_limit_a);
        }
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            stalled = stalled || (fabsf(n->last.voltage_v[i]) > STALL_DUTY * window_v &&
                                  fabsf(n->last.wheel_rad_s[i]) < STALL_SPEED_RAD_S);
        }
    }
    n->stall_ticks = stalled ? (uint16_t)(n->stall_ticks + 1u) : 0u;
    if ((uint32_t)n->stall_ticks * n->period_us >= STALL_TIME_US) {
        f |= AGV_FAULT_STALL;
        n->stall_ticks = (uint16_t)(STALL_TIME_US / n->period_us);
    }
    /* A wheel that keeps running away from its reference: a reversed
     * encoder or motor, a broken coupling. The references are ramped, so a
     * healthy loop stays far inside the threshold. */
    bool off_track = false;
    const float tracking_limit = n->params.tracking_fault_rad_s;
    if (n->state == AGV_CAN_STATE_ENABLED && tracking_limit > 0.0f) {
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            off_track = off_track ||
                        fabsf(n->last.wheel_ref_rad_s[i] - n->last.wheel_rad_s[i]) > tracking_limit;
        }
    }
    n->tracking_ticks = off_track ? (uint16_t)(n->tracking_ticks + 1u) : 0u;
    if ((uint32_t)n->tracking_ticks * n->period_us >= TRACKING_TIME_US) {
        f |= AGV_FAULT_TRACKING;
        n->tracking_ticks = (uint16_t)(TRACKING_TIME_US / n->period_us);
    }
    return f;
}

static void supervise_bus(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out)
{
    if (in->bus_off_count > 0u) {
        n->warnings_sticky |= AGV_WARN_BUS_OFF_SEEN;
    }
    if (in->bus_state == (uint8_t)3) {
        if (!n->bus_off) {
            n->bus_off = true;
            n->bus_off_since_us = n->now_us;
        } else if (n->now_us - n->bus_off_since_us >= BUS_OFF_RETRY_US) {
            out->can_recover = true;
            n->bus_off_since_us = n->now_us;
        }
    } else {
        n->bus_off = false;
    }
}

static void supervise_watchdog(agv_node_t *n)
{
    if (n->state != AGV_CAN_STATE_ENABLED) {
        return;
    }
    const uint32_t timeout_us = (uint32_t)n->params.cmd_timeout_ms * 1000u;
    if (!n->timed_out && n->now_us - n->last_cmd_us >= timeout_us) {
        n->timed_out = true;
        n->cmd_timeouts = saturating_inc(n->cmd_timeouts);
        /* The stale command is forgotten, not paused: only a fresh motion
         * command may move the base again. */
        n->cmd_kind = AGV_CMD_STOP;
        n->cmd_twist = (agv_twist_t){0.0f, 0.0f, 0.0f};
        memset(n->cmd_wheels, 0, sizeof n->cmd_wheels);
        if (n->params.timeout_latches != 0.0f) {
            n->faults |= AGV_FAULT_CMD_TIMEOUT;
        }
    }
}

static uint16_t warnings(const agv_node_t *n, const agv_node_input_t *in)
{
    uint16_t w = n->warnings_sticky;
    const bool enabled = n->state == AGV_CAN_STATE_ENABLED;
    if (enabled && n->timed_out) {
        w |= AGV_WARN_CMD_TIMEOUT;
    }
    if (enabled && fabsf(n->last.slip_residual_rad_s) > n->params.slip_warn_rad_s) {
        w |= AGV_WARN_SLIP;
    }
    if (enabled && n->last.torques.overdrive_mask != 0u) {
        w |= AGV_WARN_OVERDRIVE;
    }
    if (in->bus_state >= (uint8_t)2) {
        w |= AGV_WARN_CAN_PASSIVE;
    }
    if (n->any_reject && n->now_us - n->last_reject_us < REJECT_WARN_US) {
        w |= AGV_WARN_CMD_REJECTED;
    }
    return w;
}

/* ---- telemetry ----------------------------------------------------------- */

static uint8_t sat_u8(uint32_t v) { return v > 255u ? 255u : (uint8_t)v; }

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
    } m;
    memset(&m, 0, sizeof m);
    switch (code) {
    case AGV_MSG_HEARTBEAT:
        m.hb = (agv_msg_heartbeat_t){.state = n->state, .faults = n->faults,
                                     .warnings = warnings(n, in), .limited_by = c->limited_by,
                                     .protocol_version = AGV_CAN_PROTOCOL_VERSION,
                                     .counter = n->heartbeat_counter++};
        break;
    case AGV_MSG_WHEEL_REF:
        memcpy(m.ws.w_rad_s, c->wheel_ref_rad_s, sizeof m.ws.w_rad_s);
        break;
    case AGV_MSG_WHEEL_SPEED:
        memcpy(m.ws.w_rad_s, c->wheel_rad_s, sizeof m.ws.w_rad_s);
        break;
    case AGV_MSG_WHEEL_TORQUE:
        /* The mean since the last WHEEL_TORQUE: a single tick's value would
         * alias the current pulses of each new command step. */
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            m.wt.tau_nm[i] = n->tau_sum_nm[i] / (float)n->tau_ticks;
            n->tau_sum_nm[i] = 0.0f;
        }
        n->tau_ticks = 0;
        break;
    case AGV_MSG_MOTOR_VOLTAGE:
        memcpy(m.mv.v_v, c->voltage_v, sizeof m.mv.v_v);
        break;
    case AGV_MSG_MOTOR_CURRENT:
        memcpy(m.mc.i_a, n->current_a, sizeof m.mc.i_a);
        break;
    case AGV_MSG_BODY_TWIST:
        m.bt = (agv_msg_body_twist_t){c->twist_meas.vx_m_s, c->twist_meas.vy_m_s,
                                      c->twist_meas.wz_rad_s, c->slip_residual_rad_s};
        break;
    case AGV_MSG_BODY_FORCE:
        /* Mean wrench since the last BODY_FORCE; over-drive if any tick was. */
        m.bf = (agv_msg_body_force_t){n->force_sum[0] / (float)n->force_ticks,
                                      n->force_sum[1] / (float)n->force_ticks,
                                      n->force_sum[2] / (float)n->force_ticks,
                                      n->overdrive_seen};
        memset(n->force_sum, 0, sizeof n->force_sum);
        n->force_ticks = 0;
        n->overdrive_seen = 0;
        break;
    case AGV_MSG_ODOM_POSE:
        m.op = (agv_msg_odom_pose_t){c->pose.x_m, c->pose.y_m, c->pose.theta_rad};
        break;
    case AGV_MSG_BUS_STATUS:
        m.bs = (agv_msg_bus_status_t){.tec = in->tec, .rec = in->rec,
                                      .bus_state = in->bus_state,
                                      .bus_off_count = in->bus_off_count,
                                      .rej_crc = n->rejects.crc,
                                      .rej_counter = n->rejects.counter,
                                      .rej_dlc = n->rejects.dlc,
                                      .rej_range = n->rejects.range};
        break;
    case AGV_MSG_DIAG:
        m.dg = (agv_msg_diag_t){.supply_v = n->supply_v, .rej_unknown = n->rejects.unknown,
                                .rej_state = n->rejects.state,
                                .cmd_timeouts = n->cmd_timeouts,
                                .tx_dropped = sat_u8(n->tx_dropped + in->tx_dropped),
                                .rx_overflow = sat_u8(in->rx_overflow)};
        break;
    default:
        return;
    }
    emit(n, out, agv_can_msg_find(code), &m);
}

static void telemetry(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out)
{
    /* Scheduled in microseconds with wrap-safe differences: now_us wraps
     * after 71.6 minutes, and so may every due time. */
    for (unsigned k = 0; k < TELEMETRY_COUNT; k++) {
        float period_f;
        memcpy(&period_f, (const unsigned char *)&n->params + telemetry_table[k].period_offset,
               sizeof period_f);
        const uint32_t period_us = (uint32_t)period_f * 1000u;
        if (period_us == 0u || (int32_t)(n->now_us - n->next_due_us[k]) < 0) {
            continue;
        }
        n->next_due_us[k] += period_us;
        if ((int32_t)(n->now_us - n->next_due_us[k]) >= 0) {
            n->next_due_us[k] = n->now_us + period_us; /* fell behind: no burst */
        }
        telemetry_message(n, in, telemetry_table[k].code, out);
    }
}

/* ---- the step -------------------------------------------------------------- */

void agv_node_step(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out)
{
    memset(out, 0, sizeof *out);
    const agv_can_ctrl_state_t before = n->state;
    n->tick++;
    n->now_us += n->period_us;
    n->supply_v = in->supply_v;
    memcpy(n->current_a, in->current_a, sizeof n->current_a);
    n->clear_requested = false;
    if (n->any_reject && n->now_us - n->last_reject_us >= REJECT_WARN_US) {
        n->any_reject = false; /* so the warning does not come back after a clock wrap */
    }

    if (n->rsp_pending) {
        n->rsp_pending = false;
        emit(n, out, agv_can_msg_find(AGV_MSG_PARAM_RSP), &n->pending_rsp);
    }
    supervise_bus(n, in, out);
    const uint8_t rx_count = in->rx_count < AGV_NODE_RX_MAX ? in->rx_count : AGV_NODE_RX_MAX;
    for (uint8_t k = 0; k < rx_count; k++) {
        handle_frame(n, &in->rx[k]);
    }
    if (n->param_queue_len > 0u) {
        const agv_can_frame_t req = n->param_queue[0];
        n->param_queue_len--;
        memmove(&n->param_queue[0], &n->param_queue[1],
                n->param_queue_len * sizeof n->param_queue[0]);
        handle_param(n, &req, out);
    }
    supervise_watchdog(n);

    /* Faults: conditions latch; clear_faults drops the latch, and the node
     * leaves FAULT only if no condition is present in the same tick. */
    const uint16_t conditions = fault_conditions(n, in);
    if (n->clear_requested && n->state == AGV_CAN_STATE_FAULT) {
        n->faults = 0;
    }
    n->faults |= conditions;
    if (n->state == AGV_CAN_STATE_BOOT) {
        n->state = n->faults != 0u ? AGV_CAN_STATE_FAULT : AGV_CAN_STATE_IDLE;
    } else if (n->faults != 0u) {
        n->state = AGV_CAN_STATE_FAULT;
    } else if (n->state == AGV_CAN_STATE_FAULT && n->clear_requested) {
        n->state = AGV_CAN_STATE_IDLE;
    }
    if (n->state != AGV_CAN_STATE_ENABLED) {
        n->cmd_kind = AGV_CMD_STOP;
        n->timed_out = false;
    }

    agv_control_input_t cin = {
        .kind = n->cmd_kind,
        .twist = n->cmd_twist,
        .outputs_enabled = n->state == AGV_CAN_STATE_ENABLED,
        .stopping = n->timed_out,
        .supply_v = in->supply_v,
    };
    memcpy(cin.wheel_rad_s, n->cmd_wheels, sizeof cin.wheel_rad_s);
    memcpy(cin.encoder_counts, in->encoder_counts, sizeof cin.encoder_counts);
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        /* The estimator must not see NaN; SENSOR has already stopped us. */
        cin.current_a[i] = isfinite(in->current_a[i]) ? in->current_a[i] : 0.0f;
    }
    agv_control_step(&n->control, &n->control_cfg, &cin, &n->last);

    out->drive = n->state == AGV_CAN_STATE_ENABLED;
    if (n->tau_ticks == UINT16_MAX || n->force_ticks == UINT16_MAX) {
        /* A message switched off for a minute: restart its window. */
        memset(n->tau_sum_nm, 0, sizeof n->tau_sum_nm);
        memset(n->force_sum, 0, sizeof n->force_sum);
        n->tau_ticks = 0;
        n->force_ticks = 0;
    }
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        out->duty[i] = out->drive ? n->last.duty[i] : 0.0f;
        n->tau_sum_nm[i] += n->last.torques.tau_d_nm[i];
    }
    n->tau_ticks++;
    n->force_sum[0] += n->last.force.fx_n;
    n->force_sum[1] += n->last.force.fy_n;
    n->force_sum[2] += n->last.force.mz_nm;
    n->force_ticks++;
    n->overdrive_seen |= n->last.torques.overdrive_mask;
    telemetry(n, in, out);
    out->state_changed = n->state != before;
}
