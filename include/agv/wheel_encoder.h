/*
 * Wheel speed from a quadrature encoder counter.
 *
 * The hardware counter (16 or 32 bits, free running, wrapping) is sampled
 * once per control tick. Differences are taken in modular arithmetic, so
 * wraparound is harmless as long as fewer than half a counter range passes
 * per tick. Speed comes from a second-order tracking observer (PLL) on the
 * accumulated count: it is exactly zero at standstill, smooth at speeds of a
 * fraction of a count per tick, and has no lag at constant speed.
 */
#ifndef AGV_WHEEL_ENCODER_H
#define AGV_WHEEL_ENCODER_H

#include <stdbool.h>
#include <stdint.h>

typedef struct {
    uint32_t counts_per_motor_rev; /* after quadrature decoding (4 x lines) */
    float gear_ratio;              /* motor revs per wheel rev (24) */
    uint8_t counter_bits;          /* 16 or 32 */
    int8_t direction;              /* +1 or -1: maps counter direction to W sign */
    float observer_bandwidth_rad_s;/* PLL bandwidth; 0 = plain difference */
    /* Derived by agv_encoder_config_prepare() for the nominal tick: the
     * observer gains (two expm1f) are constant per configuration. An update
     * with another dt or bandwidth (or a config filled by hand, where these
     * are 0) computes them itself, with the same result. */
    float prepared_dt_s;           /* tick the gains are for; 0 = none */
    float prepared_bw_rad_s;       /* bandwidth the gains are for */
    float obs_alpha;               /* 1 - p^2, p = e^{-bw dt} */
    float obs_beta_per_s;          /* (1 - p)^2 / dt [1/s] */
    /* Also derived by agv_encoder_config_prepare(): the count geometry, valid
     * while counts_per_motor_rev and gear_ratio equal the two copies (an
     * update computes it itself otherwise, with the same result). */
    uint32_t prepared_cpmr;        /* counts_per_motor_rev it is for; 0 = none */
    float prepared_gear_ratio;     /* gear_ratio it is for */
    float cpr;                     /* counts per wheel rev */
    float rad_per_count;           /* 2 pi / cpr */
    int32_t cpr_exact;             /* cpr as an integer when whole and <= 2^24, else 0 */
} agv_encoder_config_t;

typedef struct {
    uint32_t last_raw;       /* last hardware count */
    int32_t count_acc;       /* accumulated counts (wraps after 2^31, harmless) */
    int32_t pos_est_count;   /* observer position, integer part */
    float pos_est_frac;      /* observer position, fractional part [counts] */
    float speed_est_counts_s;/* observer speed [counts/s] */
    float angle_rad;         /* wheel angle since reset, wrapped to (-pi, pi] */
    /* The angle as a whole count within the revolution (a revolution of a
     * whole number of counts): used while angle_rad is exactly that count's
     * angle, so an angle written by hand is read from angle_rad again. */
    int32_t angle_count;
    bool primed;             /* first sample taken */
} agv_encoder_state_t;

/* Validates (bits 16/32, direction +-1, positive counts and ratio, at least
 * one count per wheel rev, finite bandwidth >= 0). Returns 0 or -EINVAL. */
int agv_encoder_config_check(const agv_encoder_config_t *c);

/* agv_encoder_config_check, then fills the derived fields for ticks of
 * nominal_dt_s (a dt that is not finite and > 0 leaves them unset).
 * Returns 0 or -EINVAL (derived fields untouched). Call it again after
 * changing the bandwidth or the tick. */
int agv_encoder_config_prepare(agv_encoder_config_t *c, float nominal_dt_s);

/* rad at the wheel per count. */
float agv_encoder_rad_per_count(const agv_encoder_config_t *c);

void agv_encoder_reset(agv_encoder_state_t *s);

/*
 * Feeds one counter sample taken dt_s after the previous one; returns the
 * wheel speed [rad/s]. The first sample after reset only primes the state
 * and returns 0. A dt_s that is not finite and > 0 changes nothing (the
 * sample is not consumed) and returns the last speed.
 *
 * For a 16-bit counter the upper bits of raw_count are ignored. A change of
 * exactly half the counter range reads as negative.
 *
 * The observer is the discrete alpha-beta form of the PLL with kp = 2 bw,
 * ki = bw^2, its two poles placed exactly at e^{-bw dt}: critically damped
 * and stable for any dt; for bw dt >= 20 it is the plain difference. When
 * the counter has not moved and the observer is within 1e-3 count of it
 * (and moving < 1e-3 count per tick), the estimate is set exactly to rest.
 *
 * angle_rad is exact (no drift) when a wheel rev is a whole number of
 * counts (<= 2^24); otherwise rounding accumulates slowly.
 */
float agv_encoder_update(agv_encoder_state_t *s, const agv_encoder_config_t *c,
                         uint32_t raw_count, float dt_s);

#endif /* AGV_WHEEL_ENCODER_H */
