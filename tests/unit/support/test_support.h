/* Shared helpers for the cmocka unit tests. */
#ifndef AGV_TEST_SUPPORT_H
#define AGV_TEST_SUPPORT_H

#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

/* Asserts |actual - expected| <= tol, printing the three values on failure. */
#define assert_near(actual, expected, tol)                                          \
    _assert_near((double)(actual), (double)(expected), (double)(tol), #actual,     \
                 __FILE__, __LINE__)

void _assert_near(double actual, double expected, double tol, const char *expr,
                  const char *file, int line);

#endif
