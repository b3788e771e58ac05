/*
 * Small helpers for the control core's hot path, inlined at every use.
 *
 * Why: newlib's fmaxf/fminf are out-of-line calls that classify both
 * operands (__fpclassifyf twice), about 30 instructions each on the
 * Cortex-M4 for what is one compare; the control tick calls them a few
 * dozen times. These have exactly the C99 semantics of fmaxf/fminf for
 * NaN (a NaN operand is ignored: the other one is returned; NaN only when
 * both are NaN), so they are drop-in replacements. For equal operands
 * (two zeros of opposite sign) they return the second one, as newlib does
 * (C99 leaves that choice open).
 *
 * Internal to the core (src/); not part of any module's API.
 */
#ifndef AGV_INLINE_UTIL_H
#define AGV_INLINE_UTIL_H

#include <math.h>
#include <stdint.h>
#include <string.h>

/* -Os does not inline small static functions called from several places;
 * the few helpers below are worth it on the tick path. */
#if defined(__GNUC__)
#define AGV_ALWAYS_INLINE static inline __attribute__((always_inline))
#else
#define AGV_ALWAYS_INLINE static inline
#endif

/* fmaxf: the larger operand; a NaN operand is ignored. */
AGV_ALWAYS_INLINE float agv_fmaxf(float x, float y)
{
    if (x != x) {
        return y;
    }
    if (y != y) {
        return x;
    }
    return x > y ? x : y;
}

/* fminf: the smaller operand; a NaN operand is ignored. */
AGV_ALWAYS_INLINE float agv_fminf(float x, float y)
{
    if (x != x) {
        return y;
    }
    if (y != y) {
        return x;
    }
    return x < y ? x : y;
}

/* max and min for operands that cannot be NaN at the call site (each use
 * says why): a single comparison, the same value as fmaxf/fminf there. */
AGV_ALWAYS_INLINE float agv_max_nn(float x, float y)
{
    return x > y ? x : y;
}

AGV_ALWAYS_INLINE float agv_min_nn(float x, float y)
{
    return x < y ? x : y;
}

/* floorf, exactly (-0 stays -0, NaN and infinities pass through): below
 * 2^23 the truncation through int32_t is exact, and from 2^23 on every
 * float is an integer already. */
AGV_ALWAYS_INLINE float agv_floorf(float x)
{
    if (!(fabsf(x) < 8388608.0f)) {
        return x;
    }
    const float t = (float)(int32_t)x;
    if (t > x) {
        return t - 1.0f; /* negative, not an integer */
    }
    return t == x ? x : t; /* x itself keeps the sign of a zero */
}

/* Finiteness of several values with one comparison: x - x is +0 for a
 * finite x and NaN for an infinity or a NaN, and a NaN survives a sum, so
 *   agv_finite_probe(a) + agv_finite_probe(b) + ... == 0.0f
 * is isfinite(a) && isfinite(b) && ... (no overflow: the terms are 0). */
AGV_ALWAYS_INLINE float agv_finite_probe(float x)
{
    return x - x;
}

/* The bit pattern of x (for equality of values that are never NaN: then
 * equal bits imply ==, and == implies equal bits except for +0 and -0). */
AGV_ALWAYS_INLINE uint32_t agv_float_bits(float x)
{
    union agv_float_u32 {
        float f;
        uint32_t u;
    } v;
    v.f = x;
    return v.u; /* C11 6.5.2.3: the bytes of f read as uint32_t */
}

/* The bit pattern of the float stored at p, read as an integer (one
 * integer load, where agv_float_bits(*p) loads into a float register and
 * moves it over). */
AGV_ALWAYS_INLINE uint32_t agv_float_bits_at(const float *p)
{
    uint32_t u;
    (void)memcpy((void *)&u, (const void *)p, sizeof u); /* the float's bytes */
    return u;
}

#endif /* AGV_INLINE_UTIL_H */
