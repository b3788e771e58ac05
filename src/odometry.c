/*
 * Dead-reckoning odometry by exact arc integration of a body twist.
 *
 * The pose is float and grows without bound while the per-tick increments
 * are tiny (1 mm at 1 m/s and 1 kHz), so every sum is compensated (Kahan):
 * the rounding error of each addition is kept and fed into the next one.
 */
#include "agv/odometry.h"

#include <float.h>
#include <math.h>
#include <stddef.h>

#include "agv/inline_util.h"
#include "odometry_inline.h"

void agv_odom_reset(agv_odometry_t *odom)
{
    odom->pose.x_m = 0.0f;
    odom->pose.y_m = 0.0f;
    odom->pose.theta_rad = 0.0f;
    odom->distance_m = 0.0f;
    odom->comp_x_m = 0.0f;
    odom->comp_y_m = 0.0f;
    odom->comp_theta_rad = 0.0f;
    odom->comp_distance_m = 0.0f;
    odom->trig_valid = false;
    odom->trig_age = 0u;
}

void agv_odom_set(agv_odometry_t *odom, agv_pose_t pose)
{
    odom->pose.x_m = pose.x_m;
    odom->pose.y_m = pose.y_m;
    odom->pose.theta_rad = agv_wrap_angle(pose.theta_rad);
    odom->comp_x_m = 0.0f;
    odom->comp_y_m = 0.0f;
    odom->comp_theta_rad = 0.0f;
}

void agv_odom_update(agv_odometry_t *odom, agv_twist_t body, float dt_s)
{
    odom_update(odom, body, dt_s);
}

void agv_odom_heading_trig(const agv_odometry_t *odom, float *cos_theta, float *sin_theta)
{
    (void)odom_heading_trig(odom, cos_theta, sin_theta);
}
