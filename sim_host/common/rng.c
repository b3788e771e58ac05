/* splitmix64 and the draws built on it (see rng.h). */
#include "common/rng.h"

#include <math.h>

void sim_rng_seed(sim_rng_t *r, uint64_t seed)
{
    r->state = seed;
    r->gauss_spare = 0.0;
    r->has_spare = false;
}

uint64_t sim_rng_next(sim_rng_t *r)
{
    uint64_t z = (r->state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

double sim_rng_uniform(sim_rng_t *r)
{
    return (double)(sim_rng_next(r) >> 11) * 0x1.0p-53;
}

double sim_rng_gauss(sim_rng_t *r)
{
    if (r->has_spare) {
        r->has_spare = false;
        return r->gauss_spare;
    }
    const double two_pi = 6.283185307179586476925;
    const double u1 = 1.0 - sim_rng_uniform(r); /* (0, 1]: log is finite */
    const double u2 = sim_rng_uniform(r);
    const double rad = sqrt(-2.0 * log(u1));
    r->gauss_spare = rad * sin(two_pi * u2);
    r->has_spare = true;
    return rad * cos(two_pi * u2);
}
