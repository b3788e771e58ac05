/*
 * The payload filter's per-tick sums, inline (internal to the core):
 * agv_payload_tick() adds with this, and the estimator's observer block
 * (estimator.c) adds its four wheels with the same code on its own tick,
 * leaving the rest of the tick to agv_payload_tick_added().
 */
#ifndef AGV_PAYLOAD_INLINE_H
#define AGV_PAYLOAD_INLINE_H

#include "agv/inline_util.h"
#include "agv/payload.h"

/* The plain sums s0 of wheel i: the torques that are not friction, the
 * Coulomb shape and W of a moving wheel. Made before the tick's checks: a
 * tick they discard, or that opens a window, zeroes the sums again. */
AGV_ALWAYS_INLINE void agv_payload_add(agv_payload_state_t *s, int i, float y_nm, float shape,
                                       float w_moving)
{
    s->s0[0][i] += y_nm;
    s->s0[1][i] += shape;
    s->s0[2][i] += w_moving;
}

#endif /* AGV_PAYLOAD_INLINE_H */
