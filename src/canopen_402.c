/* The CiA 402 power state machine of one wheel drive: controlword
 * commands, automatic transitions (start-up, end of a quick stop or a
 * fault reaction), the reactions to a lost connection (0x6007), to the
 * node's faults and to protocol v1 taking the base, and the statusword.
 * Which drive state moves the base: canopen_motion.c. */
#include <math.h>

#include "agv/can_protocol.h"
#include "canopen_internal.h"

typedef enum {
    CMD_NONE,
    CMD_SHUTDOWN,
    CMD_SWITCH_ON,        /* also "disable operation" */
    CMD_ENABLE_OPERATION, /* also "switch on + enable operation" */
    CMD_DISABLE_VOLTAGE,
    CMD_QUICK_STOP
} command_t;

#define CW_FAULT_RESET 0x0080u
#define CW_HALT 0x0100u

void co_402_init(agv_co_drive_t *d)
{
    d->state = AGV_CO_402_NOT_READY;
    d->flags = 0;
    d->controlword = 0;
    d->error_code = 0;
    d->target = 0;
}

static command_t command_of(uint16_t cw)
{
    if ((cw & CW_FAULT_RESET) != 0u) {
        return CMD_NONE; /* fault reset: only its rising edge counts, in FAULT */
    }
    if ((cw & 0x0002u) == 0u) {
        return CMD_DISABLE_VOLTAGE;
    }
    if ((cw & 0x0006u) == 0x0002u) {
        return CMD_QUICK_STOP;
    }
    if ((cw & 0x0007u) == 0x0006u) {
        return CMD_SHUTDOWN;
    }
    return (cw & 0x000Fu) == 0x000Fu ? CMD_ENABLE_OPERATION : CMD_SWITCH_ON;
}

/* Operation enabled only while protocol v1 does not own the base and the
 * node can drive; otherwise the drive stays switched on (warning bit). */
static void try_enable(agv_co_drive_t *d, const agv_co_view_t *v)
{
    if (v->enable_blocked) {
        d->state = AGV_CO_402_SWITCHED_ON;
        d->flags |= AGV_CO_DRV_REFUSED;
        return;
    }
    d->state = AGV_CO_402_OPERATION_ENABLED;
    d->flags &= (uint8_t)~(AGV_CO_DRV_REFUSED | AGV_CO_DRV_FRESH);
}

static void quick_stop(agv_co_drive_t *d)
{
    if (d->qs_option == 0) {
        d->state = AGV_CO_402_SWITCH_ON_DISABLED; /* disable drive function: coast */
        return;
    }
    d->state = AGV_CO_402_QUICK_STOP_ACTIVE;
    d->flags = (uint8_t)((d->flags & ~AGV_CO_DRV_SLOW_STOP) |
                         (d->qs_option == 1 || d->qs_option == 5 ? AGV_CO_DRV_SLOW_STOP : 0u));
}

static void apply_command(agv_co_drive_t *d, command_t c, const agv_co_view_t *v)
{
    const uint8_t s = d->state;
    const bool powered = s == AGV_CO_402_READY_TO_SWITCH_ON || s == AGV_CO_402_SWITCHED_ON ||
                         s == AGV_CO_402_OPERATION_ENABLED || s == AGV_CO_402_QUICK_STOP_ACTIVE;
    if (c == CMD_DISABLE_VOLTAGE && powered) {
        d->state = AGV_CO_402_SWITCH_ON_DISABLED;
        return;
    }
    switch (s) {
    case AGV_CO_402_SWITCH_ON_DISABLED:
        d->state = c == CMD_SHUTDOWN ? AGV_CO_402_READY_TO_SWITCH_ON : s;
        break;
    case AGV_CO_402_READY_TO_SWITCH_ON:
    case AGV_CO_402_SWITCHED_ON:
        if (c == CMD_QUICK_STOP) {
            d->state = AGV_CO_402_SWITCH_ON_DISABLED;
        } else if (c == CMD_SHUTDOWN) {
            d->state = AGV_CO_402_READY_TO_SWITCH_ON;
        } else if (c == CMD_SWITCH_ON) {
            d->state = AGV_CO_402_SWITCHED_ON;
        } else if (c == CMD_ENABLE_OPERATION) {
            try_enable(d, v); /* from ready to switch on: 3 and 4 at once */
        }
        break;
    case AGV_CO_402_OPERATION_ENABLED:
        if (c == CMD_QUICK_STOP) {
            quick_stop(d);
        } else if (c == CMD_SHUTDOWN) {
            d->state = AGV_CO_402_READY_TO_SWITCH_ON;
        } else if (c == CMD_SWITCH_ON) {
            d->state = AGV_CO_402_SWITCHED_ON;
        }
        break;
    case AGV_CO_402_QUICK_STOP_ACTIVE:
        if (c == CMD_ENABLE_OPERATION && d->qs_option >= 5) {
            try_enable(d, v);
        }
        break;
    default:
        break; /* not ready, fault reaction, fault: only automatic transitions */
    }
}

void co_402_controlword(agv_co_t *co, uint8_t k, uint16_t cw, const agv_co_view_t *v)
{
    agv_co_drive_t *d = &co->drive[k - 1u];
    const bool reset_edge = (cw & CW_FAULT_RESET) != 0u && (d->controlword & CW_FAULT_RESET) == 0u;
    d->controlword = cw;
    if (reset_edge && d->state == AGV_CO_402_FAULT) {
        d->flags |= AGV_CO_DRV_RESET_REQ;
    }
    apply_command(d, command_of(cw), v);
}

void co_402_fault(agv_co_drive_t *d, uint16_t code)
{
    if (d->state != AGV_CO_402_FAULT && d->state != AGV_CO_402_FAULT_REACTION_ACTIVE) {
        d->state = AGV_CO_402_FAULT_REACTION_ACTIVE;
        d->error_code = code;
        d->flags = (uint8_t)((d->flags & ~AGV_CO_DRV_SLOW_STOP) |
                             (d->fault_reaction == 1 ? AGV_CO_DRV_SLOW_STOP : 0u));
    }
}

void co_402_connection_lost(agv_co_t *co, uint8_t k, uint16_t code)
{
    agv_co_drive_t *d = &co->drive[k - 1u];
    const uint8_t s = d->state;
    const bool running = s >= AGV_CO_402_READY_TO_SWITCH_ON && s <= AGV_CO_402_QUICK_STOP_ACTIVE;
    const agv_co_view_t none = {.enable_blocked = true};
    switch (d->abort_option) {
    case 1:
        if (running) {
            co_402_fault(d, code);
            d->flags |= AGV_CO_DRV_COMM_FAULT;
        }
        break;
    case 2: apply_command(d, CMD_DISABLE_VOLTAGE, &none); break;
    case 3: apply_command(d, CMD_QUICK_STOP, &none); break;
    default: break; /* 0: no action */
    }
}

/* The lowest set fault bit's EMCY code. */
static uint16_t device_code(uint16_t faults)
{
    uint8_t bit = 0;
    while (bit < 15u && (faults & (1u << bit)) == 0u) {
        bit++;
    }
    return co_error_code(bit);
}

void co_402_step(agv_co_t *co, uint8_t k, const agv_co_view_t *v, bool at_rest)
{
    agv_co_drive_t *d = &co->drive[k - 1u];
    /* The stop ramp only runs while CANopen powers the base. */
    const bool done = at_rest || v->owner != AGV_CO_OWNER_DRIVES;
    switch (d->state) {
    case AGV_CO_402_NOT_READY:
        d->state = AGV_CO_402_SWITCH_ON_DISABLED; /* self-test passed */
        break;
    case AGV_CO_402_FAULT_REACTION_ACTIVE:
        if (done || d->fault_reaction == 0) {
            d->state = AGV_CO_402_FAULT;
        }
        break;
    case AGV_CO_402_QUICK_STOP_ACTIVE:
        if (done && (d->qs_option == 1 || d->qs_option == 2)) {
            d->state = AGV_CO_402_SWITCH_ON_DISABLED;
        }
        break;
    default:
        break;
    }
}

void co_402_follow_base(agv_co_t *co, const agv_co_view_t *v)
{
    const bool lost_base = (co->owner == AGV_CO_OWNER_DRIVES || co->owner == AGV_CO_OWNER_VEHICLE) &&
                           v->owner != AGV_CO_OWNER_DRIVES;
    for (uint8_t k = 1; k <= AGV_CO_DRIVES; k++) {
        agv_co_drive_t *d = &co->drive[k - 1u];
        const bool moving = d->state == AGV_CO_402_OPERATION_ENABLED ||
                            d->state == AGV_CO_402_QUICK_STOP_ACTIVE;
        if (moving && (v->owner == AGV_CO_OWNER_V1 || lost_base)) {
            /* Protocol v1 took or disabled the base: local control. */
            d->state = AGV_CO_402_SWITCH_ON_DISABLED;
        } else if (d->state == AGV_CO_402_FAULT_REACTION_ACTIVE && lost_base) {
            d->state = AGV_CO_402_FAULT;
        }
    }
    if (lost_base) {
        co->owner = v->owner;
    }
}

void agv_co_follow_node(agv_co_t *co, const agv_co_view_t *v)
{
    if (!co->enabled) {
        return;
    }
    co_emcy_device(co, v->faults, v->bus_state);
    for (uint8_t k = 1; k <= AGV_CO_DRIVES; k++) {
        agv_co_drive_t *d = &co->drive[k - 1u];
        if (v->faults != 0u) {
            if (d->state != AGV_CO_402_FAULT) {
                d->state = AGV_CO_402_FAULT; /* the bridges are off already */
                d->error_code = device_code(v->faults);
            }
        } else if ((d->flags & AGV_CO_DRV_RESET_REQ) != 0u && d->state == AGV_CO_402_FAULT) {
            d->state = AGV_CO_402_SWITCH_ON_DISABLED;
            d->error_code = 0;
            d->flags = 0;
        }
        d->flags &= (uint8_t)~AGV_CO_DRV_RESET_REQ;
    }
    co_402_follow_base(co, v);
}

/* The velocity the drive asks for [mrad/s], after the halt bit and the
 * max profile velocity; 0 unless operation is enabled. */
static int32_t drive_target(const agv_co_drive_t *d)
{
    if (d->state != AGV_CO_402_OPERATION_ENABLED || (d->controlword & CW_HALT) != 0u) {
        return 0;
    }
    const int32_t limit = d->max_vel > (uint32_t)INT32_MAX ? INT32_MAX : (int32_t)d->max_vel;
    return d->target > limit ? limit : (d->target < -limit ? -limit : d->target);
}

int32_t co_402_target(const agv_co_t *co, uint8_t k) { return drive_target(&co->drive[k - 1u]); }

int32_t co_402_demand(const agv_co_t *co, uint8_t k, const agv_co_view_t *v)
{
    (void)co;
    const bool powered = v->owner == AGV_CO_OWNER_DRIVES;
    const float w = v->ctl->wheel_ref_rad_s[k - 1u] * 1000.0f;
    return powered && w == w ? (int32_t)lrintf(w > 2.0e9f ? 2.0e9f : (w < -2.0e9f ? -2.0e9f : w))
                             : 0;
}

static const uint16_t k_state_bits[] = {
    [AGV_CO_402_NOT_READY] = 0x0000u,
    [AGV_CO_402_SWITCH_ON_DISABLED] = 0x0040u,
    [AGV_CO_402_READY_TO_SWITCH_ON] = 0x0021u,
    [AGV_CO_402_SWITCHED_ON] = 0x0023u,
    [AGV_CO_402_OPERATION_ENABLED] = 0x0027u,
    [AGV_CO_402_QUICK_STOP_ACTIVE] = 0x0007u,
    [AGV_CO_402_FAULT_REACTION_ACTIVE] = 0x000Fu,
    [AGV_CO_402_FAULT] = 0x0008u,
};

#define SW_VOLTAGE 0x0010u
#define SW_WARNING 0x0080u
#define SW_REMOTE 0x0200u
#define SW_TARGET_REACHED 0x0400u
#define SW_INTERNAL_LIMIT 0x0800u
#define SW_SPEED_ZERO 0x1000u

uint16_t co_402_statusword(const agv_co_t *co, uint8_t k, const agv_co_view_t *v)
{
    const agv_co_drive_t *d = &co->drive[k - 1u];
    uint16_t sw = (uint16_t)(k_state_bits[d->state & 7u] | SW_REMOTE);
    if (v->supply_ok) {
        sw |= SW_VOLTAGE;
    }
    if (v->warnings != 0u || (d->flags & AGV_CO_DRV_REFUSED) != 0u) {
        sw |= SW_WARNING;
    }
    const float actual = v->ctl->wheel_rad_s[k - 1u] * 1000.0f;
    if (fabsf(actual) <= (float)d->vel_threshold) {
        sw |= SW_SPEED_ZERO;
    }
    const bool oe = d->state == AGV_CO_402_OPERATION_ENABLED;
    if (oe || d->state == AGV_CO_402_QUICK_STOP_ACTIVE) {
        const bool powered = v->owner == AGV_CO_OWNER_DRIVES;
        const int32_t target = powered && co->owner == AGV_CO_OWNER_DRIVES ? drive_target(d) : 0;
        if (fabsf(actual - (float)target) <= (float)d->vel_window) {
            sw |= SW_TARGET_REACHED;
        }
        const uint8_t limits = AGV_LIMIT_WHEEL_SPEED | AGV_LIMIT_VOLTAGE | AGV_LIMIT_CURRENT;
        const uint32_t target_mag = d->target >= 0 ? (uint32_t)d->target
                                                   : 0u - (uint32_t)d->target;
        const bool clamped = target_mag > d->max_vel;
        if (oe && (!powered || clamped || (v->ctl->limited_by & limits) != 0u)) {
            sw |= SW_INTERNAL_LIMIT;
        }
    }
    return sw;
}
