/* The CAN node: initialisation, the step and the state machine (see
 * agv/node.h and docs/can-protocol.md); its parts are in node_*.c. */
#include "agv/node.h"

#include <math.h>
#include <string.h>

#include "node_internal.h"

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
    if (agv_node_apply_params(node) != 0) {
        /* Run on factory values so telemetry stays meaningful, but never
         * drive: CONFIG cannot be cleared without a valid configuration. */
        node->persistent_faults |= AGV_FAULT_CONFIG;
        agv_params_load_preset(&node->params, factory);
        (void)agv_node_apply_params(node);
    }
    if (can_start_result != 0) {
        node->persistent_faults |= AGV_FAULT_CAN_INIT;
    }
    node->faults = node->persistent_faults;
    node->node_id = (uint8_t)node->params.node_id;
    node->period_us = (uint32_t)node->params.control_period_us;
    node->state = AGV_CAN_STATE_BOOT;
    agv_control_reset(&node->control);
    agv_node_intake_reset(node);
    agv_node_telemetry_init(node);
    agv_node_canopen_init(node);
}

const agv_params_t *agv_node_params(const agv_node_t *node) { return &node->params; }

void agv_node_can_filter(uint8_t node_id, uint16_t *match, uint16_t *mask)
{
    /* Low 7 bits carry 0x70 | page << 3 | node: accept both pages of ours. */
    *match = (uint16_t)(0x70u | (node_id & 0x07u));
    *mask = 0x077u;
}

size_t agv_node_can_filters(const agv_params_t *p, uint16_t *match, uint16_t *mask,
                            size_t cap)
{
    if (cap < AGV_NODE_FILTERS_MAX) {
        return 0;
    }
    agv_node_can_filter((uint8_t)p->node_id, &match[0], &mask[0]);
    return 1u + agv_co_filters(p->canopen_enable != 0.0f, (uint8_t)p->canopen_node_id,
                               match + 1, mask + 1, cap - 1u);
}

/* Faults: conditions latch; clear_faults drops the latch, and the node
 * leaves FAULT only if no condition is present in the same tick. */
static void update_state(agv_node_t *n, const agv_node_input_t *in)
{
    uint16_t conditions = agv_node_fault_conditions(n, in);
    if (n->estop_requested) {
        /* An estop and a clear_faults in one tick, in either order: the
         * estop stands. */
        conditions |= AGV_FAULT_ESTOP_CMD;
    }
    if (n->clear_requested && n->state == AGV_CAN_STATE_FAULT) {
        n->faults = 0;
    }
    n->faults |= conditions;
    if (n->faults != 0u) {
        if (n->state == AGV_CAN_STATE_IDENTIFY) {
            const bool estop = (n->faults & (AGV_FAULT_ESTOP_CMD | AGV_FAULT_ESTOP_INPUT)) != 0u;
            agv_node_ident_abort(n, (uint8_t)(estop ? AGV_IDENT_ABORT_ESTOP : AGV_IDENT_ABORT_FAULT));
        }
        n->state = AGV_CAN_STATE_FAULT;
    } else if (n->state == AGV_CAN_STATE_FAULT && n->clear_requested) {
        n->state = AGV_CAN_STATE_IDLE;
    }
    if (n->state != AGV_CAN_STATE_ENABLED) {
        n->intake.kind = AGV_CMD_STOP;
        n->intake.timed_out = false;
        n->intake.stop_requested = false;
        n->enabled_by = AGV_CO_OWNER_NONE;
    }
}

/* The control step on the command in force and this tick's sensors. */
static void run_control(agv_node_t *n, const agv_node_input_t *in)
{
    agv_control_input_t cin = {
        .kind = n->intake.kind,
        .twist = n->intake.twist,
        .cmd_new = n->intake.fresh,
        .wheel_limits = n->intake.limits,
        .outputs_enabled = n->state == AGV_CAN_STATE_ENABLED,
        .stopping = n->intake.timed_out || n->intake.stop_requested,
        .supply_v = in->supply_v,
    };
    memcpy(cin.wheel_rad_s, n->intake.wheels, sizeof cin.wheel_rad_s);
    memcpy(cin.encoder_counts, in->encoder_counts, sizeof cin.encoder_counts);
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        /* The estimator must not see an implausible reading (NaN, or far
         * beyond any current); SENSOR has already stopped us. */
        cin.current_a[i] = agv_node_current_plausible(n, in->current_a[i]) ? in->current_a[i]
                                                                            : 0.0f;
    }
    agv_control_step(&n->control, &n->control_cfg, &cin, &n->last);
}

void agv_node_step(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out)
{
    memset(out, 0, sizeof *out);
    const agv_can_ctrl_state_t before = n->state;
    n->tick++;
    n->now_us += n->period_us;
    n->clear_requested = false;
    n->estop_requested = false;
    if (n->intake.any_reject && n->now_us - n->intake.last_reject_us >= AGV_NODE_REJECT_WARN_US) {
        n->intake.any_reject = false; /* so the warning does not come back after a clock wrap */
    }

    if (n->state == AGV_CAN_STATE_BOOT) {
        /* BOOT lasts until the first step, whose frames are handled as in
         * IDLE; a fault present at boot moves on to FAULT below. */
        n->state = AGV_CAN_STATE_IDLE;
    }
    agv_node_supervise_bus(n, in, out);
    agv_node_take_frames(n, in);
    agv_node_params_serve(n, out);
    agv_node_canopen_step(n, in, out);
    agv_node_supervise_watchdog(n);
    agv_node_ident_watchdog(n);
    update_state(n, in);
    agv_node_canopen_follow(n, in);
    run_control(n, in);

    out->drive = n->state == AGV_CAN_STATE_ENABLED;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        out->duty[i] = out->drive ? n->last.duty[i] : 0.0f;
    }
    agv_node_ident_step(n, in, out);
    agv_node_telemetry_sample(n, in);
    agv_node_telemetry(n, in, out);
    agv_node_canopen_emit(n, in, out);
    out->state_changed = n->state != before;
}
