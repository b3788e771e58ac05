/*
 * The estimator's friction model of one wheel: what the drive train and the
 * rolling contact take from the motor torque before it reaches the floor
 * (docs/estimator.md, "Friction"). The simulated plant has its own, written
 * independently (sim_host/plant/), so the two can disagree on purpose.
 *
 * Moving, |W| >= w_rest:
 *   f = b W + F_c sgn(W) [1 + (s - 1) / (1 + (W / W_s)^2)]
 * viscous b, Coulomb level F_c, static ratio s = F_s / F_c >= 1 (F_s the
 * break-away level) and a Stribeck speed W_s: the Coulomb part falls from
 * F_s at rest to F_c, along a rational (Lorentzian) Stribeck curve: one
 * division, no exponential.
 *
 * At rest, |W| < w_rest, static friction takes whatever the motor applies up
 * to the break-away level: f = clamp(u, -F_s, F_s), u the motor torque. A
 * wheel that stands passes no force to the floor until u exceeds F_s, and
 * the measurement noise of u stays in f: no chatter.
 *
 * Pure functions; torques in N m in the wheel's W sign.
 */
#ifndef AGV_FRICTION_H
#define AGV_FRICTION_H

#include <stdbool.h>

typedef struct {
    float viscous_nm_s_rad;   /* b */
    float coulomb_nm;         /* F_c */
    float static_excess;      /* s - 1 = (F_s - F_c) / F_c >= 0 */
    float stribeck_inv2;      /* 1 / W_s^2 [s^2/rad^2]; 0: no drop (F_s only at rest) */
    float rest_speed_rad_s;   /* w_rest: below it the wheel is at rest */
} agv_friction_t;

/* One wheel's friction and its parts. */
typedef struct {
    float torque_nm;     /* f */
    float coulomb_shape; /* moving: (f - b W) / F_c = sgn(W) (1 + (s - 1) / (1 + (W/W_s)^2)); at rest 0 */
    bool at_rest;
} agv_friction_out_t;

/* b >= 0, F_c >= 0, s >= 1, W_s > 0 (INFINITY: no Stribeck drop),
 * w_rest >= 0, all but W_s finite. Fills *f; returns 0 or -EINVAL (*f
 * untouched). */
int agv_friction_init(agv_friction_t *f, float viscous_nm_s_rad, float coulomb_nm,
                      float static_ratio, float stribeck_speed_rad_s, float rest_speed_rad_s);

/* The friction of a wheel turning at w_rad_s with motor torque u_nm. A
 * non-finite w or u gives a non-finite torque (the caller checks). */
agv_friction_out_t agv_friction_eval(const agv_friction_t *f, float w_rad_s, float u_nm);

#endif /* AGV_FRICTION_H */
