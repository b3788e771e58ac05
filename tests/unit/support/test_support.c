#include "support/test_support.h"

#include <stdio.h>

void _assert_near(double actual, double expected, double tol, const char *expr,
                  const char *file, int line)
{
    if (!(fabs(actual - expected) <= tol)) {
        print_error("%s = %.9g, expected %.9g +- %.3g\n", expr, actual, expected, tol);
        _fail(file, line);
    }
}
