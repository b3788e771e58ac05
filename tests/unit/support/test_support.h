/* Shared helpers for the cmocka unit tests. */
#ifndef AGV_TEST_SUPPORT_H
#define AGV_TEST_SUPPORT_H

#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include "agv/params.h"

/* Asserts |actual - expected| <= tol, printing the three values on failure. */
#define assert_near(actual, expected, tol)                                          \
    _assert_near((double)(actual), (double)(expected), (double)(tol), #actual,     \
                 __FILE__, __LINE__)

void _assert_near(double actual, double expected, double tol, const char *expr,
                  const char *file, int line);

/* The reference generator as a plain vector ramp, the rules many tests work
 * out by hand: each sample taken at once (no interpolation), no jerk
 * limits, deceleration = acceleration, the wheel ramp at the tighter linear
 * limit at the rim. The generator's own rules are tested in
 * test_reference.c and test_control.c. */
void test_pin_plain_ramp(agv_params_t *p);

#endif
