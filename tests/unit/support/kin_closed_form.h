/* The paper's closed-form forward kinematics, a reference for the tests of
 * agv_kin_forward (the firmware uses the precomputed pseudoinverse). */
#ifndef AGV_TEST_KIN_CLOSED_FORM_H
#define AGV_TEST_KIN_CLOSED_FORM_H

#include "agv/kinematics.h"

/* Forward kinematics in the paper's closed form (valid because A^T A is
 * diagonal for every rectangular layout agv_kin_init accepts). */
agv_twist_t agv_kin_forward_closed_form(const agv_kinematics_t *kin,
                                        const float wheel_rad_s[AGV_WHEEL_COUNT]);

#endif /* AGV_TEST_KIN_CLOSED_FORM_H */
