/* Who owns the motion, and the command CANopen gives the node.
 *
 * The four drives share one power stage, so CANopen powers the base only
 * while all four drives are in operation enabled ("run"); the node then
 * is ENABLED for CANopen and protocol v1's motion commands are refused.
 * While running, a drive with a target of its own (0x60FF within 0x607F,
 * not halted, not 0) gives the drives the motion: the command is the four
 * wheel speeds. With every drive target at 0, a fresh twist of the vehicle
 * node (0x2000) owns it. A drive in quick stop or fault reaction ramps the
 * whole base to standstill; any other drive leaving operation enabled
 * gives the base up (bridges off, as v1's disable). docs/canopen.md,
 * "Who owns the motion". */
#include <math.h>

#include "canopen_internal.h"

#define REST_REF_RAD_S 1e-3f  /* the ramp has reached zero */
#define REST_MEAS_RAD_S 0.05f /* and the wheels have (the loop holds them) */
#define MILLI 1e-3f

bool co_at_rest(const agv_co_view_t *v)
{
    bool rest = true;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        rest = rest && fabsf(v->ctl->wheel_ref_rad_s[i]) < REST_REF_RAD_S &&
               fabsf(v->ctl->wheel_rad_s[i]) < REST_MEAS_RAD_S;
    }
    return rest;
}

static void limits_of(const agv_co_t *co, agv_wheel_limits_t *l)
{
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        const agv_co_drive_t *d = &co->drive[i];
        l->accel_rad_s2[i] = (float)d->accel * MILLI;
        l->decel_rad_s2[i] = (float)d->decel * MILLI;
        l->stop_decel_rad_s2[i] =
            (float)((d->flags & AGV_CO_DRV_SLOW_STOP) != 0u ? d->decel : d->qs_decel) * MILLI;
    }
}

/* The drives' wheel speeds; fresh when every target was written within
 * the command timeout since the base was enabled, one of them now. */
static void drives_command(agv_co_t *co, const agv_co_view_t *v, agv_co_motion_t *m)
{
    bool all_recent = true;
    bool now = false;
    for (uint8_t k = 1; k <= AGV_CO_DRIVES; k++) {
        const agv_co_drive_t *d = &co->drive[k - 1u];
        all_recent = all_recent && (d->flags & AGV_CO_DRV_FRESH) != 0u &&
                     !co_elapsed(co->now_us, d->target_us, v->cmd_timeout_us);
        now = now || ((d->flags & AGV_CO_DRV_FRESH) != 0u && d->target_us == co->now_us);
        m->wheels_rad_s[k - 1u] = (float)co_402_target(co, k) * MILLI;
    }
    m->kind = AGV_CMD_WHEELS;
    m->fresh = all_recent && now;
    co->owner = AGV_CO_OWNER_DRIVES;
}

static void vehicle_command(agv_co_t *co, agv_co_motion_t *m)
{
    const agv_co_vehicle_t *t = &co->vehicle;
    m->kind = t->frame != 0u ? AGV_CMD_TWIST_WORLD : AGV_CMD_TWIST_BODY;
    m->twist = (agv_twist_t){(float)t->vx * MILLI, (float)t->vy * MILLI, (float)t->wz * MILLI};
    m->fresh = t->written_us == co->now_us;
    co->owner = AGV_CO_OWNER_VEHICLE;
}

void co_motion(agv_co_t *co, const agv_co_view_t *v, agv_co_motion_t *m)
{
    bool all_oe = true;
    bool stopping = false;
    bool own_target = false;
    for (uint8_t k = 1; k <= AGV_CO_DRIVES; k++) {
        const agv_co_drive_t *d = &co->drive[k - 1u];
        all_oe = all_oe && d->state == AGV_CO_402_OPERATION_ENABLED;
        stopping = stopping || d->state == AGV_CO_402_QUICK_STOP_ACTIVE ||
                   d->state == AGV_CO_402_FAULT_REACTION_ACTIVE;
        own_target = own_target || co_402_target(co, k) != 0;
        m->clear_faults = m->clear_faults || (d->flags & AGV_CO_DRV_RESET_REQ) != 0u;
    }
    limits_of(co, &m->limits);
    if (v->owner != AGV_CO_OWNER_DRIVES) {
        co->owner = v->owner == AGV_CO_OWNER_V1 ? AGV_CO_OWNER_V1 : AGV_CO_OWNER_NONE;
        if (all_oe && !v->enable_blocked) {
            /* Only targets written after this moment move the base. */
            m->request = AGV_CO_REQ_ENABLE;
            for (int i = 0; i < AGV_CO_DRIVES; i++) {
                co->drive[i].flags &= (uint8_t)~AGV_CO_DRV_FRESH;
            }
            co->vehicle.written = false;
            co->owner = AGV_CO_OWNER_DRIVES;
        }
        return;
    }
    if (all_oe) {
        const agv_co_vehicle_t *t = &co->vehicle;
        const bool twist_fresh = t->written && !co_elapsed(co->now_us, t->written_us,
                                                           v->cmd_timeout_us);
        if (!own_target && twist_fresh) {
            vehicle_command(co, m);
        } else {
            drives_command(co, v, m);
        }
        m->command = true;
    } else if (stopping) {
        m->stop = true;
        m->command = true;
    } else {
        m->request = AGV_CO_REQ_DISABLE; /* the drives keep their states */
        co->owner = AGV_CO_OWNER_NONE;
    }
}
