/* The CAN node's identification mode (see agv/node.h, agv/motor_ident.h and
 * docs/identification.md): MODE identify from IDLE starts a run, repeated
 * MODE identify keeps it alive, anything else ends it; the run drives the
 * bridges; its results go into the live parameters (not stored); its state
 * and results are reported in IDENT_STATUS and IDENT_RESULT. */
#include <math.h>
#include <string.h>

#include "node_internal.h"

#define IDENT_STATUS_PERIOD_US 50000u  /* IDENT_STATUS while identifying */
#define IDENT_REPORT_AFTER_US 1000000u /* ... and this long after */
#define IDENT_RESULT_PERIOD_TICKS 10u  /* one IDENT_RESULT per 10 ticks once done */

void agv_node_ident_mode(agv_node_t *n, uint8_t motors)
{
    agv_node_ident_t *id = &n->ident;
    if (n->state == AGV_CAN_STATE_IDENTIFY) {
        id->keepalive_us = n->now_us;
        return;
    }
    const uint8_t mask = motors == 0u ? 0x0Fu : motors;
    if (n->state != AGV_CAN_STATE_IDLE ||
        agv_ident_config_from_params(&id->cfg, &n->params, mask) != 0) {
        agv_node_note_reject(n, &n->intake.rejects.state);
        return;
    }
    agv_ident_start(&id->run, &id->cfg);
    id->keepalive_us = n->now_us;
    id->status_due_us = n->now_us;
    id->abort_request = (uint8_t)AGV_IDENT_ABORT_NONE;
    id->result_next = 0u;
    id->started = true;
    id->apply_stage = 0u;
    id->applied = false;
    n->state = AGV_CAN_STATE_IDENTIFY;
}

void agv_node_ident_abort(agv_node_t *n, uint8_t why)
{
    if (n->ident.abort_request == (uint8_t)AGV_IDENT_ABORT_NONE) {
        n->ident.abort_request = why;
    }
    n->ident.left_us = n->now_us;
}

void agv_node_ident_watchdog(agv_node_t *n)
{
    if (n->state == AGV_CAN_STATE_IDENTIFY &&
        n->now_us - n->ident.keepalive_us >= agv_node_cmd_timeout_us(n)) {
        n->sup.cmd_timeouts = agv_node_saturating_inc(n->sup.cmd_timeouts);
        agv_node_ident_abort(n, (uint8_t)AGV_IDENT_ABORT_WATCHDOG);
        n->state = AGV_CAN_STATE_IDLE;
    }
}

/* The results into the live parameters, over six ticks (the tuning of one
 * model and the rebuild of the configuration each take a good part of a
 * 1 ms tick on the Cortex-M4F): stage 1 the common rows, the mean model of
 * the motors with results, with the speed loop tuned for it when
 * tune_bw_rad_s > 0, and each swapped motor's bit toggled in
 * motor_polarity_mask; stages 2..5 wheel 1..4's own rows (its model, and
 * its gains and horizon tuned for it), for each wheel with a result; then
 * the whole set, all or nothing (a set that does not form a valid
 * configuration is not applied). Not stored until save. */
#define IDENT_STAGE_COMMON 1u
#define IDENT_STAGE_APPLY (IDENT_STAGE_COMMON + 1u + (uint8_t)AGV_WHEEL_COUNT)

static bool stage_results(agv_node_t *n, uint8_t stage)
{
    agv_node_ident_t *id = &n->ident;
    if (stage == IDENT_STAGE_COMMON) {
        id->staged = n->params;
    }
    return agv_ident_stage(&id->staged, id->run.result, id->cfg.motor_mask,
                           id->cfg.wheel_inertia_kg_m2, (unsigned)stage - IDENT_STAGE_COMMON) == 0;
}

static void apply_staged(agv_node_t *n)
{
    const agv_params_t before = n->params;
    n->params = n->ident.staged;
    if (agv_node_apply_params(n) != 0) {
        n->params = before;
        return;
    }
    n->ident.applied = true;
}

static void send_status(agv_node_t *n, agv_node_output_t *out)
{
    const agv_node_ident_t *id = &n->ident;
    agv_msg_ident_status_t m;
    memset(&m, 0, sizeof m);
    m.status = (uint8_t)id->run.status;
    m.phase = (uint8_t)id->run.phase;
    m.abort_reason = (uint8_t)id->run.abort;
    m.step = id->run.step;
    m.progress_pct = agv_ident_progress_pct(&id->run);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        m.flags[k] = id->run.status == AGV_IDENT_RUNNING ? id->run.m[k].flags
                                                         : id->run.result[k].flags;
    }
    m.motors = id->cfg.motor_mask;
    m.applied = id->applied ? 1u : 0u;
    agv_node_emit(n, out, agv_can_msg_find(AGV_MSG_IDENT_STATUS), &m);
}

static void send_result(agv_node_t *n, agv_node_output_t *out)
{
    agv_node_ident_t *id = &n->ident;
    const uint8_t k = (uint8_t)(id->result_next / AGV_IDV_COUNT);
    const uint8_t v = (uint8_t)(id->result_next % AGV_IDV_COUNT);
    id->result_next = (uint8_t)((id->result_next + 1u) % (AGV_WHEEL_COUNT * AGV_IDV_COUNT));
    const agv_ident_result_t *r = &id->run.result[k];
    const float q = r->quality[v] * 100.0f;
    const agv_msg_ident_result_t m = {
        .motor = k,
        .item = v,
        .valid = r->valid ? 1u : 0u,
        .quality_pct = isfinite(q) ? q : 65.535f,
        .value = r->valid ? r->value[v] : 0.0f,
    };
    agv_node_emit(n, out, agv_can_msg_find(AGV_MSG_IDENT_RESULT), &m);
}

/* The run's messages: IDENT_STATUS every 50 ms in IDENTIFY and for a second
 * after, IDENT_RESULT in turn once the run is done. */
static void reports(agv_node_t *n, agv_node_output_t *out)
{
    agv_node_ident_t *id = &n->ident;
    const bool identifying = n->state == AGV_CAN_STATE_IDENTIFY;
    if (!id->started || (!identifying && n->now_us - id->left_us > IDENT_REPORT_AFTER_US)) {
        return;
    }
    const uint32_t since_due = n->now_us - id->status_due_us; /* wraps: due if < 2^31 */
    if (since_due < 0x80000000u) {
        id->status_due_us = n->now_us + IDENT_STATUS_PERIOD_US;
        send_status(n, out);
    }
    if (identifying && id->run.status == AGV_IDENT_DONE &&
        n->tick % IDENT_RESULT_PERIOD_TICKS == 5u) {
        send_result(n, out);
    }
}

void agv_node_ident_step(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out)
{
    agv_node_ident_t *id = &n->ident;
    if (id->apply_stage == IDENT_STAGE_APPLY) {
        id->apply_stage = 0u;
        apply_staged(n);
    } else if (id->apply_stage != 0u) {
        id->apply_stage = stage_results(n, id->apply_stage) ? (uint8_t)(id->apply_stage + 1u) : 0u;
    } else {
        /* nothing to apply */
    }
    if (id->run.status == AGV_IDENT_RUNNING) {
        agv_ident_input_t ii;
        memcpy(ii.encoder_counts, in->encoder_counts, sizeof ii.encoder_counts);
        memcpy(ii.current_a, in->current_a, sizeof ii.current_a);
        ii.supply_v = in->supply_v;
        ii.abort = id->abort_request;
        if (ii.abort == (uint8_t)AGV_IDENT_ABORT_NONE && n->state != AGV_CAN_STATE_IDENTIFY) {
            ii.abort = (uint8_t)AGV_IDENT_ABORT_FAULT; /* left IDENTIFY some other way */
        }
        agv_ident_output_t o;
        agv_ident_step(&id->run, &id->cfg, &ii, &o);
        /* The bridges are the run's only in IDENTIFY: a run aborted in a tick
         * that left it (e.g. disable and enable in one tick) leaves this
         * tick's outputs to the state the node is in now. */
        if (n->state == AGV_CAN_STATE_IDENTIFY) {
            const bool drive = id->run.status == AGV_IDENT_RUNNING;
            bool any = false;
            for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
                /* One bridge mode for all four: a motor the run does not
                 * drive gets 0 V (it is at rest then, see agv/motor_ident.h). */
                out->duty[k] = drive && o.drive[k] ? o.duty[k] : 0.0f;
                n->last.voltage_v[k] = drive && o.drive[k] ? o.voltage_v[k] : 0.0f;
                any = any || (drive && o.drive[k]);
            }
            out->drive = any;
        }
        if (id->run.status == AGV_IDENT_DONE) {
            id->apply_stage = IDENT_STAGE_COMMON;
        }
    }
    id->abort_request = (uint8_t)AGV_IDENT_ABORT_NONE;
    reports(n, out);
}
