/*
 * The plant's friction with stiction: the Stribeck factor of the rolling
 * resistance (see plant.h, "Model").
 *
 * The rolling torque of a wheel is
 *
 *     tau_roll = F_c S(W) tanh(W / w_s),
 *     S(W) = 1 + (s - 1) / (1 + (W / W_s)^2)
 *
 * F_c = rolling_mu N r the Coulomb level, s = static_ratio the break-away
 * level over F_c, W_s = stribeck_speed_rad_s. At standstill the resistance
 * reaches s F_c (the break-away torque) within a few w_s; it falls to the
 * Coulomb level along a Lorentzian Stribeck curve as the wheel speeds
 * up (the family the controller's estimator assumes, so that the nominal
 * plant agrees with it; a Gaussian drop, exp(-(W / W_s)^2), sits up to
 * 0.09 F_c below this one around 2 W_s, enough to show in the force
 * criteria of issue 10). The tanh regularises sgn(W): a torque below
 * break-away lets the wheel creep at w_s atanh(T / (s F_c)) at most (a few
 * mrad/s with the default preset's w_s), which is this smooth model's
 * sticking. The viscous part, b W, is the motor's (plant.h).
 *
 * Kept apart from the controller's estimator (src/friction.c, a static
 * band at rest instead of the smooth sign, its own parameters), so that a
 * mismatch is set up by changing the plant's parameters.
 */
#include <math.h>

#include "plant/plant_internal.h"

double plant_stribeck_factor(const sim_plant_t *pl, double w, double *ds_dw)
{
    const double excess = pl->p.static_ratio - 1.0;
    if (excess == 0.0) {
        *ds_dw = 0.0;
        return 1.0; /* pure Coulomb: tau_roll = F_c tanh(W / w_s) exactly */
    }
    const double x = w * pl->stribeck_inv;
    const double q = 1.0 / (1.0 + x * x);
    *ds_dw = -2.0 * excess * x * q * q * pl->stribeck_inv;
    return 1.0 + excess * q;
}
