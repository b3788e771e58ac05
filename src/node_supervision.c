/* The CAN node's supervision: fault conditions with their debouncing, the
 * bus, the command watchdog's expiry and the warnings (see agv/node.h). */
#include <math.h>
#include <string.h>

#include "agv/inline_util.h"
#include "node_internal.h"

#define BUS_OFF_RETRY_US 100000u      /* like SocketCAN restart-ms 100 */
#define OVERCURRENT_DEBOUNCE_TICKS 2u /* one noisy sample never trips */
#define UNDERVOLTAGE_DEBOUNCE_TICKS 5u /* neither do a few near the threshold */
#define STALL_TIME_US 500000u
#define TRACKING_TIME_US 500000u
#define STALL_DUTY 0.5f               /* share of the drive window at standstill */
#define STALL_SPEED_RAD_S 0.2f
#define TICK_MISSED_AT_ONCE 2u        /* the tick did not come within two periods */
#define TICK_DEBT_PER_MISS 16u        /* sustained: more than one missed tick in 16 */
#define TICK_DEBT_LIMIT 32u
#define TICK_DEBT_HOLD (TICK_DEBT_LIMIT + TICK_DEBT_PER_MISS)

/* Counts the consecutive ticks of a condition; true once they span
 * limit_us, the count then held at the limit. */
static bool persisted(uint16_t *ticks, bool condition, uint32_t period_us, uint32_t limit_us)
{
    *ticks = condition ? (uint16_t)(*ticks + 1u) : 0u;
    if ((uint32_t)*ticks * period_us >= limit_us) {
        *ticks = (uint16_t)(limit_us / period_us);
        return true;
    }
    return false;
}

bool agv_node_current_plausible(const agv_node_t *n, float current_a)
{
    return fabsf(current_a) <= AGV_NODE_CURRENT_PLAUSIBLE_X * n->params.overcurrent_a;
}

/* Missed ticks. The node's clock, speed measurement, ramps and watchdog
 * count ticks of one period each, so a tick the application did not run is
 * time they do not see. Two at once (the tick did not come within two
 * periods), or more than one in 16 on average (an overloaded loop): TICK.
 * A single late tick now and then is within the loop's margin. The first
 * tick after boot is not judged: booting takes what it takes. */
static bool ticks_missed(agv_node_t *n, const agv_node_input_t *in)
{
    agv_node_supervision_t *sup = &n->sup;
    uint32_t missed = 0u;
    if (n->tick > 1u) {
        missed = in->ticks_missed;
    }
    uint32_t debt = sup->tick_debt;
    if (missed >= TICK_DEBT_LIMIT) {
        debt += TICK_DEBT_LIMIT * TICK_DEBT_PER_MISS;
    } else {
        debt += missed * TICK_DEBT_PER_MISS;
    }
    const bool fault =
        (missed >= TICK_MISSED_AT_ONCE) || ((missed > 0u) && (debt > TICK_DEBT_LIMIT));
    /* Held below limit + one miss: after an overload, 48 good ticks make a
     * single late one harmless again; one is paid back per tick. */
    if (debt > TICK_DEBT_HOLD) {
        debt = TICK_DEBT_HOLD;
    }
    if (debt > 0u) {
        debt--;
    }
    sup->tick_debt = (uint16_t)debt;
    return fault;
}

/* Supply and e-stop inputs, implausible sensors and over-current
 * (debounced). */
static uint16_t input_conditions(agv_node_t *n, const agv_node_input_t *in)
{
    const agv_params_t *p = &n->params;
    uint16_t f = 0;
    if (in->estop_input) {
        f |= AGV_FAULT_ESTOP_INPUT;
    }
    if (in->tick_late || ticks_missed(n, in)) {
        f |= AGV_FAULT_TICK;
    }
    const bool supply_finite = isfinite(in->supply_v);
    if (!supply_finite) {
        f |= AGV_FAULT_SENSOR;
    }
    if (supply_finite && (in->supply_v > p->overvoltage_v)) {
        f |= AGV_FAULT_OVERVOLTAGE;
    }
    /* Under-voltage needs UNDERVOLTAGE_DEBOUNCE_TICKS samples in a row: a
     * bus running just above the threshold with a noisy measurement does
     * not trip on one low sample (a real sag lasts far longer). */
    agv_node_supervision_t *sup = &n->sup;
    const bool under = supply_finite && (in->supply_v < p->undervoltage_v);
    sup->undervoltage_ticks = under ? (uint16_t)(sup->undervoltage_ticks + 1u) : 0u;
    if (sup->undervoltage_ticks >= UNDERVOLTAGE_DEBOUNCE_TICKS) {
        f |= AGV_FAULT_UNDERVOLTAGE;
        sup->undervoltage_ticks = UNDERVOLTAGE_DEBOUNCE_TICKS;
    }
    bool over = false;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        if (!agv_node_current_plausible(n, in->current_a[i])) {
            f |= AGV_FAULT_SENSOR; /* NaN included: the comparison fails */
        } else if (fabsf(in->current_a[i]) > p->overcurrent_a) {
            over = true;
        }
    }
    sup->overcurrent_ticks = over ? (uint16_t)(sup->overcurrent_ticks + 1u) : 0u;
    if (sup->overcurrent_ticks >= OVERCURRENT_DEBOUNCE_TICKS) {
        f |= AGV_FAULT_OVERCURRENT;
        sup->overcurrent_ticks = OVERCURRENT_DEBOUNCE_TICKS;
    }
    return f;
}

/* A wheel driven hard that does not turn: locked rotor or dead encoder.
 * Either way the loop is open and must stop. "Hard" is relative to the
 * window the speed loop has at standstill: supply times max duty,
 * narrowed by the current limit to R I_max (duty 0.44 with the
 * defaults, so a fixed duty threshold of 0.5 would never trip). */
static bool stalled(const agv_node_t *n, const agv_node_input_t *in)
{
    bool stall = false;
    if (n->state == AGV_CAN_STATE_ENABLED) {
        const agv_control_config_t *c = &n->control_cfg;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            float window_v = c->max_duty * in->supply_v;
            if (c->current_limit_a > 0.0f) {
                window_v = agv_fminf(window_v,
                                     c->wheel_motor[i].resistance_ohm * c->current_limit_a);
            }
            stall = stall || (fabsf(n->last.voltage_v[i]) > STALL_DUTY * window_v &&
                              fabsf(n->last.wheel_rad_s[i]) < STALL_SPEED_RAD_S);
        }
    }
    return stall;
}

/* A wheel that keeps running away from its reference: a reversed
 * encoder or motor, a broken coupling. The references are ramped, so a
 * healthy loop stays far inside the threshold. */
static bool off_track(const agv_node_t *n)
{
    bool off = false;
    const float tracking_limit = n->params.tracking_fault_rad_s;
    if (n->state == AGV_CAN_STATE_ENABLED && tracking_limit > 0.0f) {
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            const float error = n->last.wheel_ref_rad_s[i] - n->last.wheel_rad_s[i];
            off = off || fabsf(error) > tracking_limit;
        }
    }
    return off;
}

uint16_t agv_node_fault_conditions(agv_node_t *n, const agv_node_input_t *in)
{
    uint16_t f = n->persistent_faults | input_conditions(n, in);
    if (persisted(&n->sup.stall_ticks, stalled(n, in), n->period_us, STALL_TIME_US)) {
        f |= AGV_FAULT_STALL;
    }
    if (persisted(&n->sup.tracking_ticks, off_track(n), n->period_us, TRACKING_TIME_US)) {
        f |= AGV_FAULT_TRACKING;
    }
    return f;
}

void agv_node_supervise_bus(agv_node_t *n, const agv_node_input_t *in, agv_node_output_t *out)
{
    agv_node_supervision_t *sup = &n->sup;
    if (in->bus_off_count > 0u) {
        n->warnings_sticky |= AGV_WARN_BUS_OFF_SEEN;
    }
    if (in->bus_state == (uint8_t)AGV_BUS_STATE_BUS_OFF) {
        if (!sup->bus_off) {
            sup->bus_off = true;
            sup->bus_off_since_us = n->now_us;
        } else if (n->now_us - sup->bus_off_since_us >= BUS_OFF_RETRY_US) {
            out->can_recover = true;
            sup->bus_off_since_us = n->now_us;
        }
    } else {
        sup->bus_off = false;
    }
}

void agv_node_supervise_watchdog(agv_node_t *n)
{
    if (n->state != AGV_CAN_STATE_ENABLED) {
        return;
    }
    agv_node_intake_t *cmd = &n->intake;
    const uint32_t timeout_us = agv_node_cmd_timeout_us(n);
    if (!cmd->timed_out && n->now_us - cmd->last_cmd_us >= timeout_us) {
        cmd->timed_out = true;
        n->sup.cmd_timeouts = agv_node_saturating_inc(n->sup.cmd_timeouts);
        /* The stale command is forgotten, not paused: only a fresh motion
         * command may move the base again. */
        cmd->kind = AGV_CMD_STOP;
        cmd->twist = (agv_twist_t){0.0f, 0.0f, 0.0f};
        memset(cmd->wheels, 0, sizeof cmd->wheels);
        if (n->params.timeout_latches != 0.0f) {
            n->faults |= AGV_FAULT_CMD_TIMEOUT;
        }
    }
}

uint16_t agv_node_warnings(const agv_node_t *n, const agv_node_input_t *in)
{
    uint16_t w = n->warnings_sticky;
    const bool enabled = n->state == AGV_CAN_STATE_ENABLED;
    if (enabled && n->intake.timed_out) {
        w |= AGV_WARN_CMD_TIMEOUT;
    }
    if (enabled && fabsf(n->last.slip_residual_rad_s) > n->params.slip_warn_rad_s) {
        w |= AGV_WARN_SLIP;
    }
    if (enabled && n->last.torques.overdrive_mask != 0u) {
        w |= AGV_WARN_OVERDRIVE;
    }
    if (in->bus_state >= (uint8_t)AGV_BUS_STATE_ERROR_PASSIVE) {
        w |= AGV_WARN_CAN_PASSIVE;
    }
    if (n->intake.any_reject && n->now_us - n->intake.last_reject_us < AGV_NODE_REJECT_WARN_US) {
        w |= AGV_WARN_CMD_REJECTED;
    }
    return w;
}
