/*
 * The encoder update, inline (internal to the core): wheel_encoder.c's
 * agv_encoder_update() is a call of enc_update(), and the
 * control tick (control.c) inlines the same code for its four wheels. The
 * helpers are the configuration functions' too.
 */
#ifndef AGV_WHEEL_ENCODER_INLINE_H
#define AGV_WHEEL_ENCODER_INLINE_H

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "agv/inline_util.h"
#include "agv/wheel_encoder.h"

#define ENC_TWO_PI_F 6.28318530717958647692f

/* Standstill snap: once the counter has not moved this tick and the observer
 * is within these tolerances of it, the estimate is set exactly to rest.
 * 1e-3 count is far below the 0.5-count quantisation, so it never triggers
 * while counts are still arriving (e.g. at 0.01 rad/s, 0.16 count/tick). */
#define ENC_SNAP_ERR_COUNTS 1e-3f
#define ENC_SNAP_STEP_COUNTS 1e-3f

/* Largest whole-count move between the observer's fraction and integer
 * part in one step (keeps the float-to-int conversion in range). */
#define ENC_MAX_STEP_COUNTS 1073741824.0f /* 2^30 */

/* The bit pattern of 1.0f: a float is in [+0, 1) exactly when its bits,
 * read as unsigned, are below it. */
#define ENC_ONE_BITS 0x3F800000u

/* Beyond this bandwidth * dt the discrete pole e^{-u} is below 2e-9: the
 * observer is then exactly the plain difference, so use that directly. */
#define ENC_DEADBEAT_U 20.0f

/* Largest integer-valued count per wheel rev for the exact angle path. */
#define ENC_EXACT_CPR_MAX 16777216.0f /* 2^24 */

/* Two's-complement reinterpretation without implementation-defined casts. */
static inline int32_t enc_u32_to_i32(uint32_t u)
{
    if (u <= (uint32_t)INT32_MAX) {
        return (int32_t)u;
    }
    return (int32_t)(u - 2147483648u) - INT32_MAX - 1;
}

/* a + b modulo 2^32. */
static inline int32_t enc_add_i32(int32_t a, int32_t b)
{
    return enc_u32_to_i32((uint32_t)a + (uint32_t)b);
}

/* a - b modulo 2^32. */
static inline int32_t enc_sub_i32(int32_t a, int32_t b)
{
    return enc_u32_to_i32((uint32_t)a - (uint32_t)b);
}

static inline float enc_counts_per_wheel_rev(const agv_encoder_config_t *c)
{
    return (float)c->counts_per_motor_rev * c->gear_ratio;
}

AGV_ALWAYS_INLINE float enc_rad_per_count(const agv_encoder_config_t *c)
{
    return ENC_TWO_PI_F / enc_counts_per_wheel_rev(c);
}

/* The count geometry of a configuration (see agv_encoder_config_t). */
typedef struct {
    float cpr;
    float rpc;
    int32_t n; /* exact counts per rev, 0 = not whole */
} enc_geometry_t;

static inline enc_geometry_t enc_geometry_compute(const agv_encoder_config_t *c)
{
    enc_geometry_t g;
    g.cpr = enc_counts_per_wheel_rev(c);
    g.rpc = ENC_TWO_PI_F / g.cpr;
    g.n = 0;
    if ((g.cpr >= 1.0f) && (g.cpr <= ENC_EXACT_CPR_MAX) && (g.cpr == (float)(int32_t)g.cpr)) {
        g.n = (int32_t)g.cpr;
    }
    return g;
}

/* The geometry the configuration holds (valid when prepared for its
 * counts and ratio). */
AGV_ALWAYS_INLINE enc_geometry_t enc_geometry_cached(const agv_encoder_config_t *c)
{
    enc_geometry_t g;
    g.cpr = c->cpr;
    g.rpc = c->rad_per_count;
    g.n = c->cpr_exact;
    return g;
}

/* From the configuration when prepared for these inputs (two compares
 * instead of a conversion, a product, a division and the whole-number
 * test on every update), else computed. */
AGV_ALWAYS_INLINE enc_geometry_t enc_geometry(const agv_encoder_config_t *c)
{
    enc_geometry_t g;
    if ((c->prepared_cpmr == c->counts_per_motor_rev) &&
        (c->prepared_gear_ratio == c->gear_ratio) && (c->prepared_cpmr != 0u)) {
        g = enc_geometry_cached(c);
    } else {
        g = enc_geometry_compute(c);
    }
    return g;
}

/*
 * Gains of the alpha-beta tracking loop, i.e. the discrete form of the
 * type-2 PLL x' = v + kp e, v' = ki e with kp = 2 bw, ki = bw^2. The gains
 * put both discrete poles exactly at p = e^{-bw dt} (critically damped for
 * every dt): alpha = 1 - p^2, beta = (1 - p)^2. For small bw dt this is
 * alpha = kp dt, beta = ki dt^2; for large bw dt it tends to the plain
 * difference, so a late tick cannot make the loop unstable. expm1f keeps
 * 1 - p accurate when bw dt is small. u = bw dt.
 */
static inline void enc_observer_gains(float u, float dt_s, float *alpha, float *beta_per_s)
{
    const float one_minus_p = -expm1f(-u);
    *alpha = -expm1f(-2.0f * u);
    *beta_per_s = one_minus_p * one_minus_p / dt_s;
}

/* Signed counter change since the last sample, in (-2^(bits-1), 2^(bits-1)]
 * except that exactly half a range reads as the negative extreme. */
static inline int32_t enc_raw_delta(uint32_t raw, uint32_t last, uint8_t bits)
{
    if (bits == 16u) {
        int32_t d = (int32_t)(uint16_t)(raw - last);
        if (d >= 32768) {
            d -= 65536;
        }
        return d;
    }
    return enc_u32_to_i32(raw - last);
}

/*
 * Wheel angle in (-pi, pi]. When a revolution is a whole number of counts
 * (the usual case: 4096 x 24 = 98304) the angle is kept as an exact count
 * within the revolution, *count, so it never drifts however long the wheel
 * turns. *count is used while angle_rad is exactly its angle (one
 * conversion, product and compare); else (an angle written by hand, a
 * change of geometry) the count is recovered from angle_rad by rounding.
 * Otherwise (non-integer gear ratio) the count within the revolution is a
 * float and rounding accumulates.
 */
AGV_ALWAYS_INLINE float enc_angle_update(float angle_rad, int32_t *count, int32_t d, float cpr,
                                         float rpc, int32_t n)
{
    if (n != 0) {
        const uint32_t nu = (uint32_t)n;
        int32_t k = *count;
        /* The stored count is used only within a revolution, -n <= k < n
         * (modulo 2^32 that is k + n < 2n: no wrap for n <= 2^25): a
         * corrupted pair of count and angle far beyond it is recovered
         * from the angle like one written by hand, and k + d cannot
         * overflow below. */
        if ((((uint32_t)k + nu) >= (2u * nu)) || !(((float)k * rpc) == angle_rad)) {
            float kf = angle_rad / rpc; /* within 0.01 of an integer */
            if (!(fabsf(kf) <= cpr)) {
                kf = 0.0f; /* corrupted state: restart the angle */
            }
            k = (int32_t)(kf + (kf >= 0.0f ? 0.5f : -0.5f));
        }
        /* The result is the representative of (k + d) mod n in
         * (-n/2, n/2], which is unique: the usual tick (|d| < n, and k + d
         * already in range) is that sum itself, with one unsigned compare
         * for each range (modulo 2^32: -n < d < n is d + n - 1 < 2n - 1,
         * then m = k + d and -n < 2m <= n is 2m + n - 1 < 2n; |2m| < 4n
         * <= 2^26). */
        const uint32_t sum = (uint32_t)k + (uint32_t)d; /* k + d modulo 2^32 */
        int32_t m;
        if ((((uint32_t)d + (nu - 1u)) < ((2u * nu) - 1u)) &&
            (((2u * sum) + (nu - 1u)) < (2u * nu))) {
            m = k + d;
        } else {
            /* x % n is x for |x| < n: the divisions (2-12 cycles each) only
             * when a tick moved a revolution or the state is off. */
            const int32_t dr = ((d < n) && (d > -n)) ? d : (d % n);
            m = k + dr; /* |m| < 2 n <= 2^25: no overflow */
            if ((m >= n) || (m <= -n)) {
                m %= n;
            }
            if (2 * m > n) {
                m -= n;
            } else if (2 * m <= -n) {
                m += n;
            } else {
                /* already in (-n/2, n/2] */
            }
        }
        *count = m;
        return (float)m * rpc;
    }
    float m = angle_rad / rpc;
    if (!(fabsf(m) <= cpr)) {
        m = 0.0f;
    }
    m += fmodf((float)d, cpr);
    if (m > 0.5f * cpr) {
        m -= cpr;
    } else if (m <= -0.5f * cpr) {
        m += cpr;
    } else {
        /* already in (-cpr/2, cpr/2] */
    }
    return m * rpc;
}

/* Moves whole counts of *frac into *pos so that *frac stays in [0, 1).
 * plus_zero (the normalisation after the correction, whose frac is kept):
 * an integral x = -0 leaves +0, as floorf would. false (after the
 * prediction): -0 stays, for a frac that
 * only enters err and the correction, where -0 and +0 give the same
 * results: D - -0 = D - +0, and -0 + y = +0 + y unless y = -0, which
 * alpha * err with err = D - frac, D an integer, is not. */
AGV_ALWAYS_INLINE void enc_normalize(int32_t *pos, float *frac, bool plus_zero)
{
    const float x = *frac;
    if (fabsf(x) < 8388608.0f) {
        /* The usual case, |x| < 2^23: floorf(x) through one truncation,
         * already an int32 for *pos. */
        int32_t k = (int32_t)x;
        float whole = (float)k;
        if (whole > x) {
            k--;
            whole -= 1.0f;
        }
        *pos = enc_add_i32(*pos, k);
        /* x - whole is exact, and + 0 changes nothing but the -0 of an
         * integral x = -0 (-0 - +0), which becomes +0 as with floorf
         * (x - x). */
        *frac = plus_zero ? ((x - whole) + 0.0f) : (x - whole);
        return;
    }
    float whole = agv_floorf(x);
    if (!(whole >= -ENC_MAX_STEP_COUNTS)) {
        whole = -ENC_MAX_STEP_COUNTS; /* also NaN: the caller's finiteness check resets */
    } else if (whole > ENC_MAX_STEP_COUNTS) {
        whole = ENC_MAX_STEP_COUNTS;
    } else {
        /* within the step bound */
    }
    *pos = enc_add_i32(*pos, (int32_t)whole);
    *frac -= whole;
}

/* Puts the observer exactly on the counter with the given speed. */
static inline void enc_observer_set(agv_encoder_state_t *s, float speed_counts_s)
{
    s->pos_est_count = s->count_acc;
    s->pos_est_frac = 0.0f;
    s->speed_est_counts_s = speed_counts_s;
}

/*
 * Zero when the derived fields of c serve an update with the tick whose
 * bits are dt_bits (agv_float_bits of a dt > 0 and finite, checked by the
 * caller: the control tick checks it once for four wheels): the count
 * geometry and the observer gains were prepared for exactly these counts,
 * ratio, tick and bandwidth. agv_encoder_config_prepare() sets the tick
 * and bandwidth keys only after all its checks (a valid geometry, whose
 * keys it sets too; a tick > 0 and finite; a bandwidth > 0 with bandwidth
 * * tick below the deadbeat bound), so with every key matching, each check
 * of the update takes its prepared branch: the trust the derived fields
 * have always had (the update uses them when the keys match). The keys
 * prepare writes are never NaN, so equal bits are == (a key equal but for
 * the sign of a zero only takes the checked update: the same result).
 */
AGV_ALWAYS_INLINE uint32_t enc_prepared_diff(const agv_encoder_config_t *c, uint32_t dt_bits)
{
    return (c->prepared_cpmr ^ c->counts_per_motor_rev) |
           (agv_float_bits(c->prepared_gear_ratio) ^ agv_float_bits(c->gear_ratio)) |
           (agv_float_bits(c->prepared_dt_s) ^ dt_bits) |
           (agv_float_bits(c->prepared_bw_rad_s) ^ agv_float_bits(c->observer_bandwidth_rad_s));
}

/*
 * agv_encoder_update() (agv/wheel_encoder.h), inline. prepared: the caller
 * has established s != NULL, c != NULL, dt_s > 0 and finite, and
 * enc_prepared_diff(c, bits of dt_s) == 0; the checks these settle are left
 * out (their outcome is known: the same result). agv_encoder_update()
 * passes false.
 */
AGV_ALWAYS_INLINE float enc_update(agv_encoder_state_t *s, const agv_encoder_config_t *c,
                                   uint32_t raw_count, float dt_s, bool prepared)
{
    if (!prepared && (s == NULL || c == NULL)) {
        return 0.0f;
    }
    const enc_geometry_t g = prepared ? enc_geometry_cached(c) : enc_geometry(c);
    const float rpc = g.rpc;
    /* the upper bits of a 16-bit timer register are not counts */
    const uint32_t count = (c->counter_bits == 16u) ? (raw_count & 0xFFFFu) : raw_count;
    if (!s->primed) {
        /* The first sample is only the reference: no time base yet. */
        s->last_raw = count;
        s->primed = true;
        return 0.0f;
    }
    if (!prepared && (!(dt_s > 0.0f) || !isfinite(dt_s))) {
        /* No usable time base: keep the sample for the next good tick. */
        return s->speed_est_counts_s * rpc;
    }

    const int32_t raw_d = enc_raw_delta(count, s->last_raw, c->counter_bits);
    s->last_raw = count;
    /* Direction applied modulo 2^32 (negating INT32_MIN must not overflow). */
    const int32_t d = (c->direction < 0) ? enc_sub_i32(0, raw_d) : raw_d;
    s->count_acc = enc_add_i32(s->count_acc, d);
    s->angle_rad = enc_angle_update(s->angle_rad, &s->angle_count, d, g.cpr, rpc, g.n);

    const float bw = c->observer_bandwidth_rad_s;
    const float u = bw * dt_s;
    if (!prepared && (!(bw > 0.0f) || !(u < ENC_DEADBEAT_U))) {
        enc_observer_set(s, (float)d / dt_s);
        return s->speed_est_counts_s * rpc;
    }

    /* Alpha-beta tracking loop (see enc_observer_gains); the gains of the
     * nominal tick come precomputed with the configuration. */
    float alpha;
    float beta_per_s;
    if (prepared || (dt_s == c->prepared_dt_s && bw == c->prepared_bw_rad_s)) {
        alpha = c->obs_alpha;
        beta_per_s = c->obs_beta_per_s;
    } else {
        enc_observer_gains(u, dt_s, &alpha, &beta_per_s);
    }

    int32_t pos = s->pos_est_count;
    float frac = s->pos_est_frac + s->speed_est_counts_s * dt_s; /* predict */
    enc_normalize(&pos, &frac, false);
    /* Integer parts differenced in int32 first: exact at any count_acc. */
    const float err = (float)enc_sub_i32(s->count_acc, pos) - frac;
    frac += alpha * err;
    const float speed = s->speed_est_counts_s + beta_per_s * err;
    float probe = agv_finite_probe(speed);
    if (agv_float_bits(frac) < ENC_ONE_BITS) {
        /* Already in [+0, 1) (the usual case; the bits of a float in it
         * are below those of 1.0f, and of every other float, -0 and NaN
         * included, not), and so finite: floorf is 0, frac - 0 is frac
         * (frac + 0 would be too). */
    } else {
        enc_normalize(&pos, &frac, true);
        probe += agv_finite_probe(frac);
    }
    if (!(probe == 0.0f)) {
        /* Only reachable with absurd inputs; restart on the counter. */
        enc_observer_set(s, (float)d / dt_s);
        return s->speed_est_counts_s * rpc;
    }
    s->pos_est_count = pos;
    s->pos_est_frac = frac;
    s->speed_est_counts_s = speed;

    float speed_out = speed; /* in a local: not read back after the stores */
    if (d == 0 && fabsf(err) <= ENC_SNAP_ERR_COUNTS &&
        fabsf(speed * dt_s) <= ENC_SNAP_STEP_COUNTS) {
        /* At rest the decaying estimate would only approach zero: make it 0. */
        enc_observer_set(s, 0.0f);
        speed_out = 0.0f;
    }
    return speed_out * rpc;
}

#endif /* AGV_WHEEL_ENCODER_INLINE_H */
