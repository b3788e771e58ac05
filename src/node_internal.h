/*
 * What the parts of the CAN node share (src/node.c, node_commands.c,
 * node_params.c, node_supervision.c, node_telemetry.c); not a public header.
 * Each function works on the whole agv_node_t but writes only its own part
 * of it (intake, params_svc, sup, tlm), except where noted.
 */
#ifndef AGV_NODE_INTERNAL_H
#define AGV_NODE_INTERNAL_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/node.h"

#define AGV_NODE_REJECT_WARN_US 1000000u /* CMD_REJECTED stays up this long */
#define AGV_NODE_US_PER_MS 1000u

static inline uint32_t agv_node_saturating_inc(uint32_t v)
{
    return v == UINT32_MAX ? v : v + 1u;
}

/* The command timeout (parameter cmd_timeout_ms) [us]: the watchdog's, and
 * the silence after which a sender may have restarted its counters. */
static inline uint32_t agv_node_cmd_timeout_us(const agv_node_t *n)
{
    return (uint32_t)n->params.cmd_timeout_ms * AGV_NODE_US_PER_MS;
}

/* ---- command intake (node_commands.c) ------------------------------------ */

/* Resets the E2E receivers; no command is in force. */
void agv_node_intake_reset(agv_node_t *n);

/* A current reading is plausible when finite and within this multiple of
 * the over-current trip level: far beyond it is no current a board with
 * that trip level measures (a broken sensor or HAL), so it is a SENSOR
 * fault at once rather than an over-current after the debounce. */
#define AGV_NODE_CURRENT_PLAUSIBLE_X 10.0f
bool agv_node_current_plausible(const agv_node_t *n, float current_a);
/* Counts a refused frame in *counter (one of n->intake.rejects) and raises
 * CMD_REJECTED for AGV_NODE_REJECT_WARN_US. */
void agv_node_note_reject(agv_node_t *n, uint32_t *counter);
/* Takes the frames received since the last tick (at most AGV_NODE_RX_MAX):
 * commands now, parameter requests into the queue. May change n->state
 * (enable, disable) and n->faults (estop). */
void agv_node_take_frames(agv_node_t *n, const agv_node_input_t *in);

/* ---- parameter service (node_params.c) ------------------------------------ */

/* Rebuilds n->control_cfg from n->params; keeps the old one on failure.
 * Returns 0 or -EINVAL. */
int agv_node_apply_params(agv_node_t *n);
/* Queues a PARAM_REQ (refused as "state" when the queue is full). */
void agv_node_params_enqueue(agv_node_t *n, const agv_can_frame_t *f);
/* Sends the answer of a finished save, then serves one queued request. */
void agv_node_params_serve(agv_node_t *n, agv_node_output_t *out);

/* ---- supervision (node_supervision.c) ------------------------------------- */

/* The fault conditions present this tick (with debouncing), including the
 * persistent ones. */
uint16_t agv_node_fault_conditions(agv_node_t *n, const agv_node_input_t *in);
/* Bus-off: asks for recovery every BUS_OFF_RETRY_US; notes BUS_OFF_SEEN. */
void agv_node_supervise_bus(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out);
/* Watchdog expiry: forgets the command (n->intake), may latch CMD_TIMEOUT. */
void agv_node_supervise_watchdog(agv_node_t *n);
/* The HEARTBEAT warnings: sticky ones plus the live conditions. */
uint16_t agv_node_warnings(const agv_node_t *n, const agv_node_input_t *in);

/* Enters ENABLED for a command source (AGV_CO_OWNER_V1 or _DRIVES): the
 * E2E receivers restart, the watchdog starts. */
void agv_node_enter_enabled(agv_node_t *n, uint8_t source);
/* A valid, fresh motion command arrived (any source). */
void agv_node_feed_watchdog(agv_node_t *n);

/* ---- CANopen (node_canopen.c) ----------------------------------------------- */

/* Starts the stack with the parameters (canopen_enable, canopen_node_id). */
void agv_node_canopen_init(agv_node_t *n);
/* A frame that is not protocol v1's. */
void agv_node_canopen_rx(agv_node_t *n, const agv_can_frame_t *f, const agv_node_input_t *in);
/* After the frames: CANopen's timers and drive states, then what it asks of
 * the node (enable, disable, command, stop, clear, save, stored image). */
void agv_node_canopen_step(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out);
/* After the state update: the drives follow the node. */
void agv_node_canopen_follow(agv_node_t *n, const agv_node_input_t *in);
/* CANopen's frames of this tick, within AGV_NODE_TX_CO_MAX. */
void agv_node_canopen_emit(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out);
/* ---- identification (node_ident.c) ---------------------------------------- */

/* MODE identify: from IDLE starts a run on `motors` (0 = all four) and
 * enters IDENTIFY; in IDENTIFY it is the keep-alive; refused otherwise. */
void agv_node_ident_mode(agv_node_t *n, uint8_t motors);
/* Any other MODE_CMD, a fault or the keep-alive's expiry ends the run with
 * `why` (agv_ident_abort_t); the caller sets the next state. */
void agv_node_ident_abort(agv_node_t *n, uint8_t why);
/* Keep-alive expiry in IDENTIFY: abort (WATCHDOG), back to IDLE. */
void agv_node_ident_watchdog(agv_node_t *n);
/* One tick of the run on this tick's sensors: the bridges while in
 * IDENTIFY, the results into the parameters once done, and the
 * identification's messages. */
void agv_node_ident_step(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out);

/* ---- telemetry (node_telemetry.c) ---------------------------------------- */

/* First due time of each scheduled message: its phase. */
void agv_node_telemetry_init(agv_node_t *n);

/* 0 when every enabled telemetry period is at least the tick (a message
 * goes out at most once per tick), -ERANGE otherwise. */
int agv_node_telemetry_check(const agv_params_t *p, uint32_t tick_us);
/* Adds the tick's sensor readings and control output to what the messages
 * report (period means of WHEEL_TORQUE and BODY_FORCE). */
void agv_node_telemetry_sample(agv_node_t *n, const agv_node_input_t *in);
/* Sends the messages that are due. */
void agv_node_telemetry(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out);
/* Encodes one frame into out (counted as dropped when protocol v1's
 * budget, AGV_NODE_TX_V1_MAX, is used up). */
void agv_node_emit(agv_node_t *n, agv_node_output_t *out, const agv_can_msg_desc_t *d,
                   const void *msg);

#endif /* AGV_NODE_INTERNAL_H */
