/* The number of wheels, in one place: the HAL, the CAN codec and the control
 * core all size their per-wheel arrays by it. Wheel index 0..3 is the
 * paper's W1..W4 (layout in agv/kinematics.h). */
#ifndef AGV_WHEELS_H
#define AGV_WHEELS_H

#define AGV_WHEEL_COUNT 4

#endif /* AGV_WHEELS_H */
