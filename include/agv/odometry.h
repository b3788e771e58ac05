/*
 * Dead-reckoning odometry: integrates the forward-kinematics body twist into
 * a world-frame pose. Pure: state in, state out.
 */
#ifndef AGV_ODOMETRY_H
#define AGV_ODOMETRY_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/kinematics.h"

typedef struct {
    agv_pose_t pose;
    float distance_m; /* path length travelled, for diagnostics */
    /* Internal: compensated-summation remainders (what float rounding dropped
     * from each sum). Without them a 1 kHz update at 1 m/s 100 m from the
     * origin loses 0.35 % of the distance. Cleared by reset; set clears the
     * pose ones. */
    float comp_x_m;
    float comp_y_m;
    float comp_theta_rad;
    float comp_distance_m;
    /* Internal: cos and sin of the heading trig_theta_rad (bit pattern),
     * valid when trig_valid; the update's next step and the body wrench of
     * the same tick use them. The update carries them by the rotation of
     * its step (to some 1e-6) and computes them afresh with cosf and sinf
     * every 16 steps (trig_age counts the steps since). A heading written
     * by hand does not match and is computed. */
    float trig_theta_rad;
    float cos_theta;
    float sin_theta;
    bool trig_valid;
    uint8_t trig_age;
} agv_odometry_t;

void agv_odom_reset(agv_odometry_t *odom);
/* Sets the pose (theta wrapped); distance is kept. */
void agv_odom_set(agv_odometry_t *odom, agv_pose_t pose);

/*
 * Integrates a body twist held constant over dt_s exactly along the arc
 * (the twist is constant in the body frame, so the path is a circle or a
 * line); falls back to the series form when |wz dt| is tiny so the
 * result stays accurate in single precision. Theta is wrapped to (-pi, pi].
 * A non-finite twist or dt_s <= 0 (or non-finite) leaves odom unchanged.
 */
void agv_odom_update(agv_odometry_t *odom, agv_twist_t body, float dt_s);

/* cos and sin of odom->pose.theta_rad: from the update's cache when it is
 * for that heading (to some 1e-6: see trig_age), else cosf and sinf. */
void agv_odom_heading_trig(const agv_odometry_t *odom, float *cos_theta, float *sin_theta);

#endif /* AGV_ODOMETRY_H */
