/*
 * The plant's friction with stiction: the Stribeck factor of the rolling
 * resistance (see plant.h, "Model").
 *
 * The rolling torque of a wheel is
 *
 *     tau_roll = F_c S(W) tanh(W / w_s),
 *     S(W) = 1 + (s - 1) exp(-(W / W_s)^2)
 *
 * F_c = rolling_mu N r the Coulomb level, s = static_ratio the break-away
 * level over F_c, W_s = stribeck_speed_rad_s. At standstill the resistance
 * reaches s F_c (the break-away torque) within a few w_s; it falls to the
 * Coulomb level along the Gaussian Stribeck curve (Armstrong-Helouvry's
 * form) as the wheel speeds up. The tanh regularises sgn(W): a torque below
 * break-away lets the wheel creep at w_s atanh(T / (s F_c)) at most (a few
 * mrad/s with the default preset's w_s), which is this smooth model's
 * sticking. The viscous part, b W, is the motor's (plant.h).
 *
 * Kept apart from the controller's estimator (src/friction.c), which has
 * its own shape (a rational Stribeck drop and a static-friction band), so
 * that the two disagree as a real floor and a model would.
 */
#include <math.h>

#include "plant/plant_internal.h"

/* Beyond this many Stribeck speeds exp(-x^2) < 1e-15: S is 1. */
#define STRIBECK_CUTOFF 6.0

double plant_stribeck_factor(const sim_plant_t *pl, double w, double *ds_dw)
{
    const double excess = pl->p.static_ratio - 1.0;
    if (excess == 0.0) {
        *ds_dw = 0.0;
        return 1.0; /* pure Coulomb: tau_roll = F_c tanh(W / w_s) exactly */
    }
    const double x = w * pl->stribeck_inv;
    if (fabs(x) > STRIBECK_CUTOFF) {
        *ds_dw = 0.0;
        return 1.0;
    }
    const double e = exp(-x * x);
    *ds_dw = -2.0 * excess * x * e * pl->stribeck_inv;
    return 1.0 + excess * e;
}
