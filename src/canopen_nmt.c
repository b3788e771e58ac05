/* CANopen NMT slave: the state machine (initialising, pre-operational,
 * operational, stopped; reset node and reset communication), boot-up and
 * heartbeat producer (0x1017), heartbeat consumers (0x1016) and the
 * error behaviour after a communication error (0x1029). */
#include "canopen_internal.h"

#define NMT_START 0x01u
#define NMT_STOP 0x02u
#define NMT_PRE_OPERATIONAL 0x80u
#define NMT_RESET_NODE 0x81u
#define NMT_RESET_COMM 0x82u

void co_nmt_enter(agv_co_t *co, uint8_t k, uint8_t state)
{
    agv_co_node_t *n = &co->node[k];
    if (n->nmt == state) {
        return;
    }
    n->nmt = state;
    co_pdo_nmt_changed(co, k);
    if (state != AGV_CO_NMT_OPERATIONAL) {
        n->sdo.state = 0; /* a stopped node forgets its transfer; so does a restart */
    }
    if (state == (uint8_t)AGV_CO_NMT_STOPPED) {
        /* An answer not sent yet is dropped: a stopped node sends only its
         * heartbeat (found by tests/fuzz/fuzz_canopen.c: a request and a stop
         * in one tick). */
        n->sdo.rsp_pending = false;
    }
}

static void nmt_command(agv_co_t *co, uint8_t k, uint8_t cs)
{
    agv_co_node_t *n = &co->node[k];
    if (n->nmt == AGV_CO_NMT_INITIALISING) {
        return; /* a reset in progress */
    }
    switch (cs) {
    case NMT_START: co_nmt_enter(co, k, AGV_CO_NMT_OPERATIONAL); break;
    case NMT_STOP: co_nmt_enter(co, k, AGV_CO_NMT_STOPPED); break;
    case NMT_PRE_OPERATIONAL: co_nmt_enter(co, k, AGV_CO_NMT_PRE_OPERATIONAL); break;
    case NMT_RESET_NODE:
    case NMT_RESET_COMM:
        co->reset[k] = cs == NMT_RESET_NODE ? (AGV_CO_RESET_COMM | AGV_CO_RESET_APP)
                                            : AGV_CO_RESET_COMM;
        co_nmt_enter(co, k, AGV_CO_NMT_INITIALISING);
        n->pending = 0;
        n->sdo.rsp_pending = false;
        if ((cs == NMT_RESET_NODE) && co_is_drive(k)) {
            /* The drive leaves operation enabled now, not when the reset
             * completes after this tick: the base is given up at once
             * (docs/canopen.md; found by tests/fuzz/fuzz_canopen.c). */
            co->drive[k - 1u].state = AGV_CO_402_NOT_READY;
        }
        break;
    default: break;
    }
}

void co_nmt_rx(agv_co_t *co, const agv_can_frame_t *f)
{
    const uint8_t cs = f->data[0];
    const bool known = cs == NMT_START || cs == NMT_STOP || cs == NMT_PRE_OPERATIONAL ||
                       cs == NMT_RESET_NODE || cs == NMT_RESET_COMM;
    if (f->dlc != 2u || !known) {
        co->rejects.nmt = co_sat_inc(co->rejects.nmt);
        return;
    }
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        if (f->data[1] == 0u || f->data[1] == co_node_id(co, k)) {
            nmt_command(co, k, cs);
        }
    }
}

/* ---- heartbeat consumer ------------------------------------------------------------ */

static uint8_t consumer_node(uint32_t entry) { return (uint8_t)(entry >> 16); }
static uint16_t consumer_ms(uint32_t entry) { return (uint16_t)entry; }

/* The heartbeat error of node k stays until every lost producer is back. */
static void update_hb_error(agv_co_t *co, uint8_t k)
{
    bool lost = false;
    for (int c = 0; c < AGV_CO_HB_CONSUMERS; c++) {
        lost = lost || co->node[k].hb[c].lost;
    }
    co_error_set(co, k, CO_ERR_HEARTBEAT, lost);
}

bool co_heartbeat_rx(agv_co_t *co, const agv_can_frame_t *f)
{
    const uint8_t producer = (uint8_t)(f->id - 0x700u);
    bool taken = false;
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        for (int c = 0; c < AGV_CO_HB_CONSUMERS; c++) {
            agv_co_hb_consumer_t *h = &co->node[k].hb[c];
            if (consumer_ms(h->entry) == 0u || consumer_node(h->entry) != producer) {
                continue;
            }
            taken = true;
            if (f->dlc != 1u) {
                continue; /* not a heartbeat: does not count */
            }
            h->last_us = co->now_us;
            h->active = true;
            h->lost = false;
            update_hb_error(co, k);
        }
    }
    return taken;
}

uint32_t co_hb_consumer_write(agv_co_t *co, uint8_t k, uint8_t s_off, uint32_t value,
                              uint8_t how)
{
    agv_co_node_t *n = &co->node[k];
    if ((value & 0xFF000000u) != 0u) {
        return CO_ABORT_INVALID; /* bits 24..31 are reserved */
    }
    for (int c = 0; c < AGV_CO_HB_CONSUMERS; c++) {
        const uint32_t other = n->hb[c].entry;
        if (c != s_off && consumer_ms(value) != 0u && consumer_ms(other) != 0u &&
            consumer_node(other) == consumer_node(value)) {
            return CO_ABORT_INCOMPATIBLE; /* one entry per producer */
        }
    }
    if ((how & CO_SET_CHECK) == 0u) {
        n->hb[s_off] = (agv_co_hb_consumer_t){.entry = value};
        update_hb_error(co, k);
    }
    return 0u;
}

void co_comm_error(agv_co_t *co, uint8_t k)
{
    agv_co_node_t *n = &co->node[k];
    if (n->error_behaviour == 0u && n->nmt == AGV_CO_NMT_OPERATIONAL) {
        co_nmt_enter(co, k, AGV_CO_NMT_PRE_OPERATIONAL);
    } else if (n->error_behaviour == 2u && n->nmt != AGV_CO_NMT_INITIALISING) {
        co_nmt_enter(co, k, AGV_CO_NMT_STOPPED);
    }
}

void co_heartbeat_timers(agv_co_t *co, uint8_t k, const agv_co_view_t *v)
{
    (void)v;
    agv_co_node_t *n = &co->node[k];
    if (n->nmt == AGV_CO_NMT_INITIALISING) {
        return;
    }
    for (int c = 0; c < AGV_CO_HB_CONSUMERS; c++) {
        agv_co_hb_consumer_t *h = &n->hb[c];
        const uint32_t limit_us = (uint32_t)consumer_ms(h->entry) * 1000u;
        if (!h->active || limit_us == 0u || !co_elapsed(co->now_us, h->last_us, limit_us)) {
            continue;
        }
        h->active = false; /* monitoring restarts with the next heartbeat */
        h->lost = true;
        update_hb_error(co, k);
        co_comm_error(co, k);
        if (co_is_drive(k)) {
            co_402_connection_lost(co, k, co_error_code(CO_ERR_HEARTBEAT));
        } else {
            co->vehicle.written = false; /* the twist is stale: stop */
        }
    }
    const uint32_t period_us = (uint32_t)n->hb_producer_ms * 1000u;
    if (period_us != 0u && (int32_t)(co->now_us - n->hb_next_us) >= 0) {
        n->pending |= AGV_CO_PEND_HEARTBEAT;
        n->hb_next_us += period_us;
        if ((int32_t)(co->now_us - n->hb_next_us) >= 0) {
            n->hb_next_us = co->now_us + period_us; /* fell behind: no burst */
        }
    }
}
