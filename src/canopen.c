/* The CANopen stack's entry points: initialisation, frame dispatch by
 * COB-ID, the per-tick step, emission within the tick's budget, the
 * acceptance filters and NMT resets (see agv/canopen.h). */
#include "agv/canopen.h"

#include <string.h>

#include "canopen_internal.h"

#define COB_NMT 0x000u
#define COB_SYNC 0x080u
#define COB_EMCY 0x080u
#define COB_SDO_RX 0x600u
#define COB_HEARTBEAT 0x700u

void agv_co_init(agv_co_t *co, bool enabled, uint8_t base_id)
{
    memset(co, 0, sizeof *co);
    co->enabled = enabled && base_id >= 1u && base_id <= AGV_CO_NODE_ID_MAX;
    co->base_id = base_id;
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        co->node[k].nmt = AGV_CO_NMT_INITIALISING;
        co->node[k].emcy_last_us = 0xC0000000u; /* 2^30 us before 0: no inhibit at start */
        co->reset[k] = AGV_CO_RESET_COMM | AGV_CO_RESET_APP; /* power-on: like reset node */
        co_defaults(co, k, AGV_CO_RESET_COMM | AGV_CO_RESET_APP);
    }
}

bool agv_co_rx(agv_co_t *co, const agv_can_frame_t *f, const agv_co_view_t *v)
{
    if (!co->enabled) {
        return false;
    }
    co->now_us = v->now_us;
    const uint16_t id = f->id;
    if (id == COB_NMT) {
        co_nmt_rx(co, f);
        return true;
    }
    if (id == COB_SYNC) {
        co_sync(co, f, v);
        return true;
    }
    const uint32_t k = (uint32_t)(id & 0x7Fu) - co->base_id;
    if ((id & 0x780u) == COB_SDO_RX && k < AGV_CO_NODES) {
        co_sdo_rx(co, (uint8_t)k, f, v);
        return true;
    }
    if ((id & 0x780u) == COB_HEARTBEAT) {
        return co_heartbeat_rx(co, f);
    }
    return co_pdo_rx(co, f, v);
}

#define RESET_ASKED 0x80u /* the node asked for the stored image */

/* A reset waits one tick for the stored image (the node asks the
 * application); one nobody answered completes with the defaults alone. */
static void resets(agv_co_t *co)
{
    bool stale = false;
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        stale = stale || (co->reset[k] & RESET_ASKED) != 0u;
    }
    if (stale) {
        uint8_t scope[AGV_CO_NODES];
        agv_co_reset_begin(co, scope);
    }
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        co->reset[k] = co->reset[k] != 0u ? (uint8_t)(co->reset[k] | RESET_ASKED) : 0u;
    }
}

void agv_co_step(agv_co_t *co, const agv_co_view_t *v, agv_co_motion_t *m)
{
    memset(m, 0, sizeof *m);
    if (!co->enabled) {
        return;
    }
    co->now_us = v->now_us;
    resets(co);
    const bool bus_off = v->bus_state == AGV_BUS_STATE_BUS_OFF;
    const bool bus_off_edge = bus_off && co->bus_state != AGV_BUS_STATE_BUS_OFF;
    co->bus_state = v->bus_state;
    co_402_follow_base(co, v); /* before anything may ask to enable again */
    const bool at_rest = co_at_rest(v);
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        if (bus_off_edge) {
            co_comm_error(co, k);
        }
        co_sdo_timers(co, k);
        co_heartbeat_timers(co, k, v);
        co_pdo_timers(co, k, v);
        if (co_is_drive(k)) {
            co_402_step(co, k, v, at_rest);
        }
    }
    co_motion(co, v, m);
}

/* ---- emission ---------------------------------------------------------------------- */

/* The rare frames first, the TPDOs last: a SYNC every tick (eight TPDOs of
 * the default mapping) must not starve SDO answers or heartbeats. A TPDO
 * that waits is sent, sampled anew, in the next tick. */
typedef enum { PASS_BOOTUP, PASS_EMCY, PASS_HEARTBEAT, PASS_SDO, PASS_TPDO, PASS_COUNT } pass_t;

static bool next_frame(agv_co_t *co, uint8_t k, pass_t pass, const agv_co_view_t *v,
                       agv_can_frame_t *f)
{
    agv_co_node_t *n = &co->node[k];
    const uint8_t id = co_node_id(co, k);
    switch (pass) {
    case PASS_BOOTUP:
    case PASS_HEARTBEAT: {
        const uint8_t bit = pass == PASS_BOOTUP ? AGV_CO_PEND_BOOTUP : AGV_CO_PEND_HEARTBEAT;
        if ((n->pending & bit) == 0u || (pass == PASS_HEARTBEAT &&
                                         (n->pending & AGV_CO_PEND_BOOTUP) != 0u)) {
            return false;
        }
        n->pending &= (uint8_t)~bit;
        *f = (agv_can_frame_t){.id = (uint16_t)(COB_HEARTBEAT + id), .dlc = 1,
                               .data = {pass == PASS_BOOTUP ? 0u : n->nmt}};
        return true;
    }
    case PASS_EMCY:
        return (n->pending & AGV_CO_PEND_BOOTUP) == 0u && co_emcy_build(co, k, v, f);
    case PASS_TPDO:
        for (uint8_t p = 0; p < AGV_CO_TPDOS && n->nmt == AGV_CO_NMT_OPERATIONAL; p++) {
            if ((n->tpdo[p].flags & AGV_CO_TPDO_QUEUED) != 0u) {
                return co_tpdo_build(co, k, p, v, f);
            }
        }
        return false;
    case PASS_SDO:
    default:
        if (!n->sdo.rsp_pending) {
            return false;
        }
        n->sdo.rsp_pending = false;
        *f = n->sdo.rsp;
        return true;
    }
}

static bool anything_left(const agv_co_t *co)
{
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        const agv_co_node_t *n = &co->node[k];
        bool tpdo = false;
        for (uint8_t p = 0; p < AGV_CO_TPDOS; p++) {
            tpdo = tpdo || (n->tpdo[p].flags & AGV_CO_TPDO_QUEUED) != 0u;
        }
        if (n->pending != 0u || n->sdo.rsp_pending ||
            (tpdo && n->nmt == AGV_CO_NMT_OPERATIONAL)) {
            return true;
        }
    }
    return false;
}

uint8_t agv_co_emit(agv_co_t *co, const agv_co_view_t *v, agv_can_frame_t *out, uint8_t cap)
{
    if (!co->enabled) {
        return 0;
    }
    uint8_t count = 0;
    for (int pass = 0; pass < PASS_COUNT; pass++) {
        for (uint8_t j = 0; j < AGV_CO_NODES; j++) {
            const uint8_t k = (uint8_t)((co->emit_next + j) % AGV_CO_NODES);
            while (count < cap && next_frame(co, k, (pass_t)pass, v, &out[count])) {
                count++;
            }
        }
    }
    co->emit_next = (uint8_t)((co->emit_next + 1u) % AGV_CO_NODES);
    if (anything_left(co)) {
        co->rejects.tx_deferred = co_sat_inc(co->rejects.tx_deferred);
    }
    return count;
}

size_t agv_co_filters(bool enabled, uint8_t base_id, uint16_t *match, uint16_t *mask,
                      size_t cap)
{
    if (!enabled || base_id < 1u || base_id > AGV_CO_NODE_ID_MAX || cap < AGV_CO_FILTERS_MAX) {
        return 0;
    }
    size_t n = 0;
    match[n] = COB_NMT; /* NMT 0x000 and SYNC 0x080 */
    mask[n++] = 0x77Fu;
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        match[n] = (uint16_t)(base_id + k); /* every COB-ID of the node: SDO, RPDOs */
        mask[n++] = 0x07Fu;
    }
    match[n] = COB_HEARTBEAT; /* heartbeats of the producers we consume */
    mask[n++] = 0x780u;
    return n;
}

/* ---- NMT resets --------------------------------------------------------------------- */

bool agv_co_reset_pending(const agv_co_t *co)
{
    bool any = false;
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        any = any || co->reset[k] != 0u;
    }
    return co->enabled && any;
}

void agv_co_reset_begin(agv_co_t *co, uint8_t scope[AGV_CO_NODES])
{
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        agv_co_node_t *n = &co->node[k];
        scope[k] = (uint8_t)(co->reset[k] & (AGV_CO_RESET_COMM | AGV_CO_RESET_APP));
        if (scope[k] == 0u) {
            continue;
        }
        co->reset[k] = 0;
        co_defaults(co, k, scope[k]);
        n->sdo = (agv_co_sdo_t){0};
        n->reported = 0;
        n->pending = AGV_CO_PEND_BOOTUP;
        /* Each node's heartbeat in its own millisecond. */
        n->hb_next_us = co->now_us + (uint32_t)n->hb_producer_ms * 1000u + k * 1000u;
        co_nmt_enter(co, k, AGV_CO_NMT_PRE_OPERATIONAL);
    }
}
