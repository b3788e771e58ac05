/* The CAN node's command intake: frame dispatch, E2E, decoding, the
 * watchdog feed and clamp counting (see agv/node.h). */
#include <math.h>

#include "agv/inline_util.h"
#include "node_internal.h"

void agv_node_note_reject(agv_node_t *n, uint32_t *counter)
{
    *counter = agv_node_saturating_inc(*counter);
    n->intake.any_reject = true;
    n->intake.last_reject_us = n->now_us;
}

void agv_node_intake_reset(agv_node_t *n)
{
    n->intake.kind = AGV_CMD_STOP;
    for (int i = 0; i < AGV_NODE_E2E_COUNT; i++) {
        agv_e2e_reset(&n->intake.e2e[i]);
    }
}

static void feed_watchdog(agv_node_t *n)
{
    n->intake.last_cmd_us = n->now_us;
    n->intake.timed_out = false;
}

/* Entering ENABLED (from protocol v1 or CANopen) forgets the command but
 * not the last accepted counters: the next command may carry any counter
 * except a repeat of the last one (agv_e2e_resync), so a transmitter stuck
 * on one frame is not obeyed again after each re-enable; its frames keep
 * failing and the watchdog stops the base. */
void agv_node_enter_enabled(agv_node_t *n, uint8_t source)
{
    n->state = AGV_CAN_STATE_ENABLED;
    n->enabled_by = source;
    n->intake.kind = AGV_CMD_STOP;
    for (int i = 0; i < AGV_NODE_E2E_COUNT; i++) {
        agv_e2e_resync(&n->intake.e2e[i]);
    }
    feed_watchdog(n);
}

void agv_node_feed_watchdog(agv_node_t *n) { feed_watchdog(n); }

static void handle_mode(agv_node_t *n, const agv_msg_mode_cmd_t *m)
{
    agv_node_rejects_t *rej = &n->intake.rejects;
    /* Any MODE_CMD but identify ends an identification (estop through
     * its fault, see node.c). */
    const bool identifying = n->state == AGV_CAN_STATE_IDENTIFY;
    if (identifying && (m->mode != AGV_CAN_MODE_IDENTIFY) && (m->mode != AGV_CAN_MODE_ESTOP)) {
        agv_node_ident_abort(n, (uint8_t)AGV_IDENT_ABORT_REQUEST);
        n->state = AGV_CAN_STATE_IDLE;
    }
    switch (m->mode) {
    case AGV_CAN_MODE_DISABLE:
        if (n->state == AGV_CAN_STATE_ENABLED) {
            n->state = AGV_CAN_STATE_IDLE;
        }
        break;
    case AGV_CAN_MODE_ENABLE:
        if (identifying) {
            agv_node_note_reject(n, &rej->state); /* stopped, not enabled */
        } else if (n->state == AGV_CAN_STATE_IDLE) {
            agv_node_enter_enabled(n, AGV_CO_OWNER_V1);
        } else if (n->state != AGV_CAN_STATE_ENABLED) {
            agv_node_note_reject(n, &rej->state);
            return;
        }
        break;
    case AGV_CAN_MODE_ESTOP:
        n->estop_requested = true; /* latched in update_state, after any clear */
        break;
    case AGV_CAN_MODE_CLEAR_FAULTS:
        n->clear_requested = true;
        break;
    case AGV_CAN_MODE_IDENTIFY:
        agv_node_ident_mode(n, m->motors);
        break;
    default:
        agv_node_note_reject(n, &rej->range);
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
        n->intake.rejects.clamped = agv_node_saturating_inc(n->intake.rejects.clamped);
    }
}

static agv_node_e2e_slot_t e2e_slot(agv_msg_code_t code)
{
    return code == AGV_MSG_MODE_CMD    ? AGV_NODE_E2E_MODE
           : code == AGV_MSG_TWIST_CMD ? AGV_NODE_E2E_TWIST
                                       : AGV_NODE_E2E_WHEEL;
}

/* Length, CRC and alive counter of a command; true when it passes (the
 * reject is counted otherwise). */
/* A sender silent for longer than the command timeout may have restarted
 * with any counter: its E2E state is resynchronised on its next frame. */
static bool e2e_sender_silent(const agv_node_t *n, agv_node_e2e_slot_t slot)
{
    return n->now_us - n->intake.e2e_last_us[slot] > agv_node_cmd_timeout_us(n);
}

/* A motion command taken: the watchdog fed, and a sample for the
 * reference generator. */
static void command_taken(agv_node_t *n)
{
    feed_watchdog(n);
    n->intake.fresh = true;
}

static bool e2e_accept(agv_node_t *n, const agv_can_frame_t *f, agv_msg_code_t code)
{
    agv_node_intake_t *in = &n->intake;
    const agv_can_msg_desc_t *d = agv_can_msg_find(code);
    const agv_node_e2e_slot_t slot = e2e_slot(code);
    uint8_t crc_index = 0;
    uint8_t counter = 0;
    if (f->dlc != d->dlc || agv_can_e2e_fields(d, f, &crc_index, &counter) != 0) {
        agv_node_note_reject(n, &in->rejects.dlc);
        return false;
    }
    if (e2e_sender_silent(n, slot)) {
        agv_e2e_resync(&in->e2e[slot]);
    }
    const agv_e2e_result_t e2e =
        agv_e2e_check(&in->e2e[slot], f, crc_index, counter,
                      (uint8_t)n->params.e2e_counter_window, n->params.e2e_enable != 0.0f);
    switch (e2e) {
    case AGV_E2E_OK:
        in->e2e_last_us[slot] = n->now_us;
        return true;
    case AGV_E2E_BAD_CRC:
        agv_node_note_reject(n, &in->rejects.crc);
        return false;
    case AGV_E2E_REPEATED:
    case AGV_E2E_JUMP:
    default:
        agv_node_note_reject(n, &in->rejects.counter);
        return false;
    }
}

/* Motion commands are only taken while enabled, and only while protocol
 * v1 enabled the base (not while CANopen owns it): a stale twist must
 * never be waiting when the base is enabled. */
static bool v1_may_command(const agv_node_t *n)
{
    return n->state == AGV_CAN_STATE_ENABLED && n->enabled_by == AGV_CO_OWNER_V1;
}

/* Each returns true when taken. take_twist: a decoded TWIST_CMD. */
static bool take_twist(agv_node_t *n, const agv_msg_twist_cmd_t *m)
{
    agv_node_intake_t *in = &n->intake;
    if (!v1_may_command(n)) {
        agv_node_note_reject(n, &in->rejects.state);
        return false;
    }
    in->kind = m->world_frame ? AGV_CMD_TWIST_WORLD : AGV_CMD_TWIST_BODY;
    in->twist = (agv_twist_t){m->vx_m_s, m->vy_m_s, m->wz_rad_s};
    note_if_clamped(n, m->world_frame
                           ? agv_twist_world_to_body(in->twist, n->control.odom.pose.theta_rad)
                           : in->twist);
    return true;
}

static bool take_wheels(agv_node_t *n, const agv_can_frame_t *f)
{
    agv_node_intake_t *in = &n->intake;
    agv_msg_wheel_cmd_t m;
    if (agv_decode_wheel_cmd(f, &m) != 0) {
        agv_node_note_reject(n, &in->rejects.range);
        return false;
    }
    if (!v1_may_command(n)) {
        agv_node_note_reject(n, &in->rejects.state);
        return false;
    }
    in->kind = AGV_CMD_WHEELS;
    float largest = 0.0f;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        in->wheels[i] = m.w_rad_s[i];
        largest = agv_fmaxf(largest, fabsf(m.w_rad_s[i]));
    }
    if (largest > n->control_cfg.wheel_limit_rad_s) {
        in->rejects.clamped = agv_node_saturating_inc(in->rejects.clamped);
    }
    return true;
}

static void handle_command(agv_node_t *n, const agv_can_frame_t *f, agv_msg_code_t code)
{
    if (!e2e_accept(n, f, code)) {
        return;
    }
    if (code == AGV_MSG_MODE_CMD) {
        agv_msg_mode_cmd_t m;
        if (agv_decode_mode_cmd(f, &m) != 0) {
            agv_node_note_reject(n, &n->intake.rejects.range);
            return;
        }
        handle_mode(n, &m);
        return;
    }
    if (take_wheels(n, f)) { /* WHEEL_CMD (TWIST_CMD: handle_twist) */
        command_taken(n);
    }
}

/* TWIST_CMD, the command of every control tick, through the codec's
 * one-call receiver: the steps of e2e_accept and take_twist's decode, with
 * the same rejects. False when f is not a TWIST_CMD for this node. */
static bool handle_twist(agv_node_t *n, const agv_can_frame_t *f)
{
    agv_node_intake_t *in = &n->intake;
    /* (the resync applies once the length is right, as in e2e_accept) */
    const agv_twist_rx_opts_t opts = {
        .node = n->node_id,
        .window = (uint8_t)n->params.e2e_counter_window,
        .e2e_enabled = n->params.e2e_enable != 0.0f,
        .resync = e2e_sender_silent(n, AGV_NODE_E2E_TWIST),
    };
    agv_msg_twist_cmd_t m;
    bool handled = true;
    switch (agv_can_rx_twist_cmd(f, &in->e2e[AGV_NODE_E2E_TWIST], opts, &m)) {
    case AGV_TWIST_RX_TAKEN:
        in->e2e_last_us[AGV_NODE_E2E_TWIST] = n->now_us;
        if (take_twist(n, &m)) {
            command_taken(n);
        }
        break;
    case AGV_TWIST_RX_RANGE:
        in->e2e_last_us[AGV_NODE_E2E_TWIST] = n->now_us; /* E2E passed */
        agv_node_note_reject(n, &in->rejects.range);
        break;
    case AGV_TWIST_RX_BAD_LENGTH:
        agv_node_note_reject(n, &in->rejects.dlc);
        break;
    case AGV_TWIST_RX_BAD_CRC:
        agv_node_note_reject(n, &in->rejects.crc);
        break;
    case AGV_TWIST_RX_REPEATED:
    case AGV_TWIST_RX_JUMP:
        agv_node_note_reject(n, &in->rejects.counter);
        break;
    case AGV_TWIST_RX_OTHER:
    default:
        handled = false;
        break;
    }
    return handled;
}

/* twist_id: agv_can_id(n->node_id, AGV_MSG_TWIST_CMD), once per tick (the
 * other frames then cost one comparison on the way past handle_twist). */
static void handle_frame(agv_node_t *n, const agv_node_input_t *in, const agv_can_frame_t *f,
                         uint16_t twist_id)
{
    if ((f->id == twist_id) && handle_twist(n, f)) {
        return;
    }
    uint8_t node_id = 0;
    agv_msg_code_t code = AGV_MSG_MODE_CMD;
    if (agv_can_parse_id(f->id, &node_id, &code) != 0) {
        agv_node_canopen_rx(n, f, in); /* not protocol v1: CANopen's, or nobody's */
        return;
    }
    if (node_id != n->node_id) {
        return; /* another controller's traffic */
    }
    switch (code) {
    case AGV_MSG_MODE_CMD:
    case AGV_MSG_WHEEL_CMD: /* TWIST_CMD: handle_twist */
        handle_command(n, f, code);
        break;
    case AGV_MSG_PARAM_REQ:
        agv_node_params_enqueue(n, f);
        break;
    default:
        agv_node_note_reject(n, &n->intake.rejects.unknown); /* our id, but nothing we accept */
        break;
    }
}

void agv_node_take_frames(agv_node_t *n, const agv_node_input_t *in)
{
    n->intake.fresh = false;
    const uint8_t rx_count = in->rx_count < AGV_NODE_RX_MAX ? in->rx_count : AGV_NODE_RX_MAX;
    const uint16_t twist_id = agv_can_id(n->node_id, AGV_MSG_TWIST_CMD);
    for (uint8_t k = 0; k < rx_count; k++) {
        handle_frame(n, in, &in->rx[k], twist_id);
    }
}
