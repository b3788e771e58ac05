/*
 * The core's inline float helpers (include/agv/inline_util.h), which stand
 * in for libm calls on the control tick's path.
 *
 * Truth: the C library's own fmaxf, fminf, floorf and isfinite (an
 * independent implementation: glibc on the host, newlib on the target),
 * compared bit for bit, over hand-picked special values and a sweep of bit
 * patterns that covers every exponent. No tolerances: the helpers must
 * return exactly the library's value.
 */
#include "support/test_support.h"

#include <float.h>
#include <stdbool.h>
#include <string.h>

#include "agv/inline_util.h"

static uint32_t bits_of(float x)
{
    uint32_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static float float_of(uint32_t u)
{
    float x;
    memcpy(&x, &u, sizeof x);
    return x;
}

/* Equal as values, and NaN exactly when the reference is NaN. */
static void assert_same_value(float got, float want)
{
    if (isnan(want)) {
        assert_true(isnan(got));
    } else {
        assert_true(got == want);
    }
}

static const float k_special[] = {
    0.0f, -0.0f, 1.0f, -1.0f, 0.5f, -0.5f, 1.5f, -1.5f, 2.5f, -2.5f, 0.99999994f, -0.99999994f,
    1e-45f, -1e-45f, 1.1754944e-38f, -1.1754944e-38f, 8388607.5f, -8388607.5f, 8388608.0f,
    -8388608.0f, 8388609.0f, -8388609.0f, 16777216.0f, -16777216.0f, 1073741824.0f,
    -1073741824.0f, 3.0e9f, -3.0e9f, FLT_MAX, -FLT_MAX, INFINITY, -INFINITY, NAN,
};
#define N_SPECIAL (sizeof k_special / sizeof k_special[0])

static void test_fmax_fmin_match_libm(void **state)
{
    (void)state;
    for (size_t i = 0; i < N_SPECIAL; i++) {
        for (size_t j = 0; j < N_SPECIAL; j++) {
            const float x = k_special[i];
            const float y = k_special[j];
            assert_same_value(agv_fmaxf(x, y), fmaxf(x, y));
            assert_same_value(agv_fminf(x, y), fminf(x, y));
        }
    }
    /* NaN is ignored, whichever side it is on */
    assert_true(agv_fmaxf(NAN, -3.0f) == -3.0f);
    assert_true(agv_fmaxf(-3.0f, NAN) == -3.0f);
    assert_true(agv_fminf(NAN, 7.0f) == 7.0f);
    assert_true(agv_fminf(7.0f, NAN) == 7.0f);
    assert_true(isnan(agv_fmaxf(NAN, NAN)) && isnan(agv_fminf(NAN, NAN)));
}

static void test_max_min_nn_without_nan(void **state)
{
    (void)state;
    for (size_t i = 0; i < N_SPECIAL; i++) {
        for (size_t j = 0; j < N_SPECIAL; j++) {
            const float x = k_special[i];
            const float y = k_special[j];
            if (isnan(x) || isnan(y)) {
                continue; /* outside their contract */
            }
            assert_true(agv_max_nn(x, y) == fmaxf(x, y));
            assert_true(agv_min_nn(x, y) == fminf(x, y));
        }
    }
}

static void assert_floor_exact(float x)
{
    const float got = agv_floorf(x);
    const float want = floorf(x);
    if (isnan(want)) {
        assert_true(isnan(got));
    } else {
        assert_int_equal(bits_of(got), bits_of(want)); /* also the sign of a zero */
    }
}

static void test_floorf_matches_libm(void **state)
{
    (void)state;
    for (size_t i = 0; i < N_SPECIAL; i++) {
        assert_floor_exact(k_special[i]);
    }
    /* a sweep of 65536 bit patterns per sign: every exponent, many mantissas */
    for (uint32_t u = 0u; u < 0x80000000u - 32768u; u += 32768u + 1u) {
        assert_floor_exact(float_of(u));
        assert_floor_exact(float_of(u | 0x80000000u));
    }
    /* every float near the integers -3..3 and near 2^23 */
    for (int k = -3; k <= 3; k++) {
        float x = (float)k;
        float lo = x;
        float hi = x;
        for (int n = 0; n < 200; n++) {
            lo = nextafterf(lo, -INFINITY);
            hi = nextafterf(hi, INFINITY);
            assert_floor_exact(lo);
            assert_floor_exact(hi);
        }
    }
    float x = 8388608.0f;
    for (int n = 0; n < 64; n++) {
        x = nextafterf(x, 0.0f);
        assert_floor_exact(x);
        assert_floor_exact(-x);
    }
}

static void test_finite_probe(void **state)
{
    (void)state;
    static const float v[] = { 0.0f, -0.0f, 1.0f, -3.5f, 1e-45f, FLT_MAX, -FLT_MAX,
                               INFINITY, -INFINITY, NAN };
    const size_t n = sizeof v / sizeof v[0];
    for (size_t i = 0; i < n; i++) {
        for (size_t j = 0; j < n; j++) {
            for (size_t k = 0; k < n; k++) {
                const bool want = isfinite(v[i]) && isfinite(v[j]) && isfinite(v[k]);
                const bool got =
                    agv_finite_probe(v[i]) + agv_finite_probe(v[j]) + agv_finite_probe(v[k]) ==
                    0.0f;
                assert_int_equal(got, want);
            }
        }
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fmax_fmin_match_libm),
        cmocka_unit_test(test_max_min_nn_without_nan),
        cmocka_unit_test(test_floorf_matches_libm),
        cmocka_unit_test(test_finite_probe),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
