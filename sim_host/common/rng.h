/*
 * The host simulation's random numbers: splitmix64 (a full-period 64-bit
 * generator, ample for sensor noise and fault injection) with uniform and
 * Gaussian draws. Each user owns its generator, so that, for example, the
 * plant's noise sequence does not depend on the bus traffic the board's CAN
 * fault injection sees. The same seed and the same calls give bit-identical
 * results.
 */
#ifndef SIM_COMMON_RNG_H
#define SIM_COMMON_RNG_H

#include <stdbool.h>
#include <stdint.h>

typedef struct {
    uint64_t state;
    double gauss_spare; /* Box-Muller makes two values; the second waits here */
    bool has_spare;
} sim_rng_t;

void sim_rng_seed(sim_rng_t *r, uint64_t seed);
uint64_t sim_rng_next(sim_rng_t *r);
/* Uniform in [0, 1) with 53 random bits. */
double sim_rng_uniform(sim_rng_t *r);
/* Standard normal (Box-Muller). */
double sim_rng_gauss(sim_rng_t *r);

#endif /* SIM_COMMON_RNG_H */
