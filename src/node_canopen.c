/* The node's side of CANopen (agv/canopen.h): the view the stack gets of
 * the node, what the stack asks of the node applied through the node's
 * own command intake (the same watchdog, saturation and ramps as protocol
 * v1), the storage of its objects in the parameter image, and its frames
 * within their budget. */
#include <math.h>
#include <string.h>

#include "agv/param_store.h"
#include "node_internal.h"

void agv_node_canopen_init(agv_node_t *n)
{
    agv_co_init(&n->co, n->params.canopen_enable != 0.0f, (uint8_t)n->params.canopen_node_id);
}

static void view_of(const agv_node_t *n, const agv_node_input_t *in, agv_co_view_t *v)
{
    const bool enabled = n->state == AGV_CAN_STATE_ENABLED;
    const float supply = in->supply_v;
    *v = (agv_co_view_t){
        .now_us = n->now_us,
        .cmd_timeout_us = agv_node_cmd_timeout_us(n),
        .v1_state = (uint8_t)n->state,
        .owner = enabled ? n->enabled_by : (uint8_t)AGV_CO_OWNER_NONE,
        .faults = n->faults,
        .warnings = agv_node_warnings(n, in),
        .bus_state = in->bus_state,
        .cmd_timed_out = n->intake.timed_out,
        .supply_ok = isfinite(supply) && supply >= n->params.undervoltage_v &&
                     supply <= n->params.overvoltage_v,
        .enable_blocked = n->state == AGV_CAN_STATE_FAULT || n->state == AGV_CAN_STATE_BOOT ||
                          n->state == AGV_CAN_STATE_IDENTIFY || n->faults != 0u || (enabled && n->enabled_by == AGV_CO_OWNER_V1),
        .ctl = &n->last,
        .current_a = n->tlm.current_a,
    };
}

void agv_node_canopen_rx(agv_node_t *n, const agv_can_frame_t *f, const agv_node_input_t *in)
{
    if (n->co.enabled) {
        agv_co_view_t v;
        view_of(n, in, &v);
        (void)agv_co_rx(&n->co, f, &v);
    }
}

/* CANopen's requests through the node's own paths: enable and disable as
 * MODE_CMD would, the command into the intake (fresh ones feed the
 * watchdog; after a timeout only a fresh one is taken, as on v1). */
static void apply_motion(agv_node_t *n, const agv_co_motion_t *m)
{
    if (m->clear_faults) {
        n->clear_requested = true;
    }
    if (m->request == AGV_CO_REQ_ENABLE && n->state == AGV_CAN_STATE_IDLE) {
        agv_node_enter_enabled(n, AGV_CO_OWNER_DRIVES);
    } else if (m->request == AGV_CO_REQ_DISABLE && n->state == AGV_CAN_STATE_ENABLED &&
               n->enabled_by == AGV_CO_OWNER_DRIVES) {
        n->state = AGV_CAN_STATE_IDLE;
    }
    agv_node_intake_t *c = &n->intake;
    if (n->state != AGV_CAN_STATE_ENABLED || n->enabled_by != AGV_CO_OWNER_DRIVES ||
        !m->command) {
        return;
    }
    c->limits = m->limits;
    c->stop_requested = m->stop;
    if (m->stop) {
        return;
    }
    if (m->fresh) {
        agv_node_feed_watchdog(n);
        c->fresh = true; /* a sample for the reference generator */
    }
    if (!c->timed_out) {
        c->kind = m->kind;
        c->twist = m->twist;
        memcpy(c->wheels, m->wheels_rad_s, sizeof c->wheels);
    }
}

void agv_node_canopen_step(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out)
{
    if (!n->co.enabled) {
        return;
    }
    agv_co_view_t v;
    view_of(n, in, &v);
    agv_co_motion_t m;
    agv_co_step(&n->co, &v, &m);
    apply_motion(n, &m);
    if (n->co.save_request) {
        n->co.save_request = false;
        n->co.storage_busy = true;
        out->save_params = true; /* one save with protocol v1's, if both asked */
    }
    out->load_stored = agv_co_reset_pending(&n->co);
}

void agv_node_canopen_follow(agv_node_t *n, const agv_node_input_t *in)
{
    if (n->co.enabled) {
        agv_co_view_t v;
        view_of(n, in, &v);
        agv_co_follow_node(&n->co, &v);
    }
}

void agv_node_canopen_emit(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out)
{
    if (!n->co.enabled) {
        return;
    }
    agv_co_view_t v;
    view_of(n, in, &v);
    const uint8_t room = (uint8_t)(AGV_NODE_TX_MAX - out->tx_count);
    const uint8_t cap = room < AGV_NODE_TX_CO_MAX ? room : (uint8_t)AGV_NODE_TX_CO_MAX;
    out->tx_count = (uint8_t)(out->tx_count + agv_co_emit(&n->co, &v, &out->tx[out->tx_count], cap));
}

/* ---- storage --------------------------------------------------------------------- */

int agv_node_store_encode(const agv_node_t *node, uint32_t sequence, uint8_t *buf, size_t cap)
{
    int len = agv_param_store_begin(&node->params, sequence, buf, cap);
    uint16_t id = 0;
    uint16_t aux = 0;
    uint32_t bits = 0;
    agv_co_store_cursor_t cursor = {0};
    while (len >= 0 && agv_co_store_next(&node->co, &cursor, &id, &aux, &bits)) {
        len = agv_param_store_add(buf, len, cap, id, aux, bits);
    }
    return agv_param_store_end(buf, len, cap);
}

void agv_node_load_stored(agv_node_t *node, const uint8_t *buf, size_t len)
{
    if (!agv_co_reset_pending(&node->co)) {
        return;
    }
    uint8_t scope[AGV_CO_NODES];
    agv_co_reset_begin(&node->co, scope);
    const int count = agv_param_store_entries(buf, len);
    for (int i = 0; i < count; i++) {
        uint16_t id = 0;
        uint16_t aux = 0;
        uint32_t bits = 0;
        agv_param_store_entry(buf, (size_t)i, &id, &aux, &bits);
        if (id >= AGV_PARAM_STORE_EXT_MIN) {
            /* A bad entry keeps its default. */
            (void)agv_co_store_load(&node->co, id, aux, bits, scope);
        }
    }
}
