/* The CAN node's parameter service: the request queue, read, write, save
 * and restore, and the answer of a save once it is stored (see
 * agv/node.h). */
#include <errno.h>
#include <string.h>

#include "node_internal.h"

int agv_node_apply_params(agv_node_t *n)
{
    /* The tick that runs now and the one the stored value would give. */
    const uint32_t stored_tick_us = (uint32_t)n->params.control_period_us;
    const uint32_t tick_us = n->period_us > stored_tick_us ? n->period_us : stored_tick_us;
    int rc = agv_node_telemetry_check(&n->params, tick_us);
    if (rc == 0) {
        /* Built in place: agv_control_config_from_params leaves the running
         * configuration untouched when it fails, and a copy here would put a
         * second configuration on the deepest stack path (docs/board.md). */
        rc = agv_control_config_from_params(&n->control_cfg, &n->params);
    }
    if ((rc == 0) && (n->period_us != 0u)) {
        /* The tick runs at the period the application configured at boot: a
         * written control_period_us applies after save and reboot (like the
         * bit rate), never to the running loop. */
        agv_control_config_set_dt(&n->control_cfg, (float)n->period_us * 1e-6f);
    }
    return rc;
}

void agv_node_params_enqueue(agv_node_t *n, const agv_can_frame_t *f)
{
    /* Served one per tick: a write rebuilds the configuration (about
     * 31 000 instructions on the M4), and 16 of them in one tick would
     * make it late. */
    agv_node_param_service_t *svc = &n->params_svc;
    if (svc->queue_len < AGV_NODE_PARAM_QUEUE) {
        svc->queue[svc->queue_len++] = *f;
    } else {
        agv_node_note_reject(n, &n->intake.rejects.state);
    }
}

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

/* A write; the status to answer. */
static agv_can_param_status_t write_param(agv_node_t *n, const agv_msg_param_t *req, bool enabled)
{
    const agv_param_desc_t *d = agv_param_find(req->param);
    const float old = d != NULL ? agv_param_get(&n->params, d) : 0.0f;
    agv_can_param_status_t st =
        status_of(agv_param_set(&n->params, req->param, req->value, enabled));
    if (st == AGV_CAN_PST_NOT_A_NUMBER) {
        agv_node_note_reject(n, &n->intake.rejects.range);
    }
    if (st == AGV_CAN_PST_OK && agv_node_apply_params(n) != 0) {
        /* In range alone, but inconsistent with the rest: undo. */
        (void)agv_param_set(&n->params, req->param, old, false);
        st = AGV_CAN_PST_OUT_OF_RANGE;
    }
    return st;
}

/* A save request, answered by agv_node_storage_done. */
static void request_save(agv_node_t *n, const agv_msg_param_t *rsp, agv_node_output_t *out)
{
    agv_node_param_service_t *svc = &n->params_svc;
    /* A second save while one is pending joins it: one answer, with the
     * real storage result, when the write is done. */
    if (!svc->save_pending) {
        svc->save_pending = true;
        svc->pending_rsp = *rsp;
        out->save_params = true;
    }
}

static void handle_param(agv_node_t *n, const agv_can_frame_t *f, agv_node_output_t *out)
{
    agv_msg_param_t req;
    const int rc = agv_decode_param_req(f, &req);
    if (rc != 0) {
        agv_node_note_reject(n, rc == -EBADMSG ? &n->intake.rejects.dlc
                                               : &n->intake.rejects.range);
        return;
    }
    agv_msg_param_t rsp = {.op = req.op, .param = req.param, .status = AGV_CAN_PST_OK};
    /* Identifying drives the motors too: live writes only, no storage. */
    const bool enabled =
        (n->state == AGV_CAN_STATE_ENABLED) || (n->state == AGV_CAN_STATE_IDENTIFY);
    switch (req.op) {
    case AGV_CAN_OP_READ:
        if (agv_param_find(req.param) == NULL) {
            rsp.status = AGV_CAN_PST_UNKNOWN_PARAM;
        }
        break;
    case AGV_CAN_OP_WRITE:
        rsp.status = write_param(n, &req, enabled);
        break;
    case AGV_CAN_OP_SAVE:
        if (!enabled) {
            request_save(n, &rsp, out);
            return; /* answered when stored */
        }
        rsp.status = AGV_CAN_PST_READ_ONLY_WHILE_ENABLED; /* flash erase stalls the CPU */
        break;
    case AGV_CAN_OP_RESTORE_DEFAULTS:
        if (enabled) {
            rsp.status = AGV_CAN_PST_READ_ONLY_WHILE_ENABLED;
        } else {
            agv_params_load_preset(&n->params, n->factory);
            (void)agv_node_apply_params(n);
        }
        break;
    default:
        rsp.status = AGV_CAN_PST_BAD_OP;
        break;
    }
    const agv_param_desc_t *d = agv_param_find(req.param);
    rsp.value = d != NULL ? agv_param_get(&n->params, d) : 0.0f;
    agv_node_emit(n, out, agv_can_msg_find(AGV_MSG_PARAM_RSP), &rsp);
}

void agv_node_params_serve(agv_node_t *n, agv_node_output_t *out)
{
    agv_node_param_service_t *svc = &n->params_svc;
    if (svc->rsp_pending) {
        svc->rsp_pending = false;
        agv_node_emit(n, out, agv_can_msg_find(AGV_MSG_PARAM_RSP), &svc->pending_rsp);
    }
    if (svc->queue_len > 0u) {
        const agv_can_frame_t req = svc->queue[0];
        svc->queue_len--;
        memmove(&svc->queue[0], &svc->queue[1], svc->queue_len * sizeof svc->queue[0]);
        handle_param(n, &req, out);
    }
}

void agv_node_storage_done(agv_node_t *node, int result)
{
    agv_node_param_service_t *svc = &node->params_svc;
    if (node->co.storage_busy) {
        agv_co_storage_done(&node->co, result); /* answers 0x1010 / 0x1011 */
    }
    if (!svc->save_pending) {
        return;
    }
    svc->save_pending = false;
    svc->pending_rsp.status = result == 0 ? AGV_CAN_PST_OK : AGV_CAN_PST_STORAGE_ERROR;
    svc->rsp_pending = true;
}
