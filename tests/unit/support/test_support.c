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

void test_pin_plain_ramp(agv_params_t *p)
{
    p->cmd_smoothing = 0.0f;
    p->jerk_x_m_s3 = 0.0f;
    p->jerk_y_m_s3 = 0.0f;
    p->jerk_wz_rad_s3 = 0.0f;
    p->wheel_jerk_rad_s3 = 0.0f;
    p->decel_x_m_s2 = p->accel_x_m_s2;
    p->decel_y_m_s2 = p->accel_y_m_s2;
    p->decel_wz_rad_s2 = p->accel_wz_rad_s2;
    const float ax = p->accel_x_m_s2;
    const float ay = p->accel_y_m_s2;
    const float rim = ax > 0.0f && ay > 0.0f ? fminf(ax, ay) : (ax > 0.0f ? ax : ay);
    p->wheel_accel_rad_s2 = rim / p->wheel_radius_m;
    p->wheel_decel_rad_s2 = rim / p->wheel_radius_m;
}
