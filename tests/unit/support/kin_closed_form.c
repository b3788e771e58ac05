/* The paper's closed-form forward kinematics (see kin_closed_form.h). */
#include "support/kin_closed_form.h"

agv_twist_t agv_kin_forward_closed_form(const agv_kinematics_t *kin,
                                        const float wheel_rad_s[AGV_WHEEL_COUNT])
{
    /* With A^T A diagonal, (A^T A)^-1 A^T is column j of A over its norm^2:
     * for the paper layout vx = r(W1+W2-W3-W4)/4, ..., wz = r(sum W)/(4c). */
    float nu[3];
    for (int j = 0; j < 3; j++) {
        float num = 0.0f;
        float den = 0.0f;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            num += kin->a_rows[i][j] * wheel_rad_s[i];
            den += kin->a_rows[i][j] * kin->a_rows[i][j];
        }
        nu[j] = kin->wheel_radius_m * num / den;
    }
    agv_twist_t body = {.vx_m_s = nu[0], .vy_m_s = nu[1], .wz_rad_s = nu[2]};
    return body;
}
