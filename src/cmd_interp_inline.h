/*
 * The command interpolator's sample and tick, inline (internal to the
 * core): reference.c's agv_cmd_interp_sample() and agv_cmd_interp_tick()
 * are calls of these, and the control tick (control.c) inlines the same
 * code.
 */
#ifndef AGV_CMD_INTERP_INLINE_H
#define AGV_CMD_INTERP_INLINE_H

#include <math.h>
#include <stdbool.h>
#include <stdint.h>

#include "agv/inline_util.h"
#include "agv/reference.h"

#define PERIOD_EMA_WEIGHT 0.125f  /* the mean of about the last 8 intervals */
#define LOST_FRAME_RATIO 1.6f     /* an interval this much longer: lost frames */
#define LOST_RUN_RATE_CHANGE 4u   /* that many in a row: the sender got slower */
#define PERIOD_MAX_TICKS 60000.0f /* longer silences are the watchdog's business */
/* How long a late or lost sample's trend goes on: two periods bridge one lost
 * frame with its jitter without a hold (a hold, then the catch-up, is a torque
 * dip and a bump on every lost frame). */
#define EXTRAPOLATION_PERIODS 2u

/* The running mean of the arrival interval; a gap of about n periods is n
 * intervals of which n - 1 frames were lost. */
AGV_ALWAYS_INLINE void interp_period_step(agv_cmd_interp_t *ip, float interval_ticks)
{
    float interval = interval_ticks;
    const float periods = interval / ip->period_ticks;
    bool replace = !ip->period_known;
    if (ip->period_known && (periods > LOST_FRAME_RATIO)) {
        /* Lost frames are random; a gap every time is a slower sender (the
         * rate fell from 50 to 20 Hz, say), whose interval is the period. */
        if (++ip->lost_run >= LOST_RUN_RATE_CHANGE) {
            replace = true;
            ip->lost_run = 0u;
        } else {
            interval /= agv_floorf(periods + 0.5f);
        }
    } else {
        ip->lost_run = 0u;
    }
    /* The first interval replaces the hint; later ones are averaged. */
    ip->period_ticks += (replace ? 1.0f : PERIOD_EMA_WEIGHT) * (interval - ip->period_ticks);
    ip->period_known = true;
    /* agv_fminf(agv_fmaxf(p, 1), PERIOD_MAX_TICKS), one comparison each: a
     * NaN p gives 1, and the max is never NaN */
    const float p = ip->period_ticks;
    const float at_least_1 = (p >= 1.0f) ? p : 1.0f;
    ip->period_ticks = (at_least_1 < PERIOD_MAX_TICKS) ? at_least_1 : PERIOD_MAX_TICKS;
}

AGV_ALWAYS_INLINE void update_period(agv_cmd_interp_t *ip)
{
    const float interval = (float)ip->since_sample;
    /* not for the first sample, nor a second one in the same tick */
    if (ip->has_sample && (interval >= 1.0f)) {
        interp_period_step(ip, interval);
    }
}

/* The segments of a new sample, for dim coordinates. */
AGV_ALWAYS_INLINE void start_segments(agv_cmd_interp_t *ip, const float *sample, uint8_t dim,
                                      uint16_t ticks)
{
    #pragma GCC unroll 4
    for (uint8_t k = 0; k < dim; k++) {
        /* The segment catches up from the present value; a late next
         * sample continues the samples' own trend, not the catch-up (which
         * would overshoot a constant command by what it caught up, and
         * again the other way at the next sample: a limit cycle). */
        const float x = sample[k]; /* read once (ip's stores may alias it) */
        ip->trend_before[k] = ip->trend[k];
        ip->trend[k] = (x - ip->target[k]) / (float)ticks;
        ip->target[k] = x;
        ip->slope[k] = (x - ip->value[k]) / (float)ticks;
    }
}

/* agv_cmd_interp_sample */
AGV_ALWAYS_INLINE void cmd_interp_sample(agv_cmd_interp_t *ip, const float *sample)
{
    update_period(ip);
    const float n = agv_floorf(ip->period_ticks + 0.5f);
    /* agv_fmaxf(1, n) with one comparison (a NaN n gives 1) */
    const uint16_t ticks = (uint16_t)((n >= 1.0f) ? n : 1.0f);
    /* The control tick's dimensions (a twist: 3, wheels: 4) with the loop
     * unrolled, any other through the same code with the count. */
    if (ip->dim == 3u) {
        start_segments(ip, sample, 3u, ticks);
    } else if (ip->dim == (uint8_t)AGV_REF_DIM) {
        start_segments(ip, sample, AGV_REF_DIM, ticks);
    } else {
        start_segments(ip, sample, ip->dim, ticks);
    }
    ip->ticks_left = ticks;
    const uint32_t extra = EXTRAPOLATION_PERIODS * (uint32_t)ticks;
    ip->extra_left = (uint16_t)((extra < UINT16_MAX) ? extra : UINT16_MAX);
    ip->since_sample = 0;
    ip->has_sample = true;
}

/* The change per tick past the end of a segment: the segment's slope, but
 * only along a trend the last two intervals agree on (a ramp: a step is one
 * interval's trend, and continuing it would overshoot the step by its own
 * size) and never faster than either (a constant command is held:
 * continuing the catch-up would overshoot it). */
static inline float extrapolation_step(float slope, float trend, float trend_before)
{
    float step = 0.0f;
    if (((slope * trend) > 0.0f) && ((trend * trend_before) > 0.0f)) {
        step = (fabsf(slope) <= fabsf(trend)) ? slope : trend;
        step = (fabsf(step) <= fabsf(trend_before)) ? step : trend_before;
    }
    return step;
}

/* Past the end of the segment: the motion goes on for a while (a late or
 * lost sample), but a coordinate never passes through zero: stopping is
 * never extrapolated into a reversal. */
static inline void extrapolate(agv_cmd_interp_t *ip)
{
    for (uint8_t k = 0; k < ip->dim; k++) {
        const float next = ip->value[k] + extrapolation_step(ip->slope[k], ip->trend[k],
                                                                  ip->trend_before[k]);
        if ((ip->target[k] == 0.0f) || ((next * ip->target[k]) < 0.0f)) {
            ip->value[k] = (ip->target[k] == 0.0f) ? ip->value[k] : 0.0f;
            ip->slope[k] = 0.0f;
            ip->trend[k] = 0.0f;
            ip->trend_before[k] = 0.0f;
        } else {
            ip->value[k] = next;
        }
    }
}

/* One tick along the segments, for dim coordinates; at the end exactly on
 * the sample, whatever the rounding. */
AGV_ALWAYS_INLINE void advance_segments(agv_cmd_interp_t *ip, uint8_t dim, bool end)
{
    if (end) {
        #pragma GCC unroll 4
        for (uint8_t k = 0; k < dim; k++) {
            ip->value[k] = ip->target[k];
        }
    } else {
        #pragma GCC unroll 4
        for (uint8_t k = 0; k < dim; k++) {
            ip->value[k] = ip->value[k] + ip->slope[k];
        }
    }
}

/* agv_cmd_interp_tick */
AGV_ALWAYS_INLINE void cmd_interp_tick(agv_cmd_interp_t *ip)
{
    if (ip->since_sample < UINT32_MAX) {
        ip->since_sample++;
    }
    if (ip->ticks_left > 0u) {
        ip->ticks_left--;
        const bool end = ip->ticks_left == 0u;
        if (ip->dim == 3u) {
            advance_segments(ip, 3u, end);
        } else if (ip->dim == (uint8_t)AGV_REF_DIM) {
            advance_segments(ip, AGV_REF_DIM, end);
        } else {
            advance_segments(ip, ip->dim, end);
        }
    } else if (ip->extra_left > 0u) {
        ip->extra_left--;
        extrapolate(ip);
    } else {
        for (int k = 0; k < AGV_REF_DIM; k++) {
            ip->slope[k] = 0.0f; /* stores, not a memset call (37 instructions) */
        }
    }
}

#endif /* AGV_CMD_INTERP_INLINE_H */
