/*
 * Per-wheel discrete PID speed controller (see include/agv/speed_pid.h for
 * the conventions: backward-Euler integral, exact first-order derivative
 * filter, clamp, anti-windup, fault handling and bumpless activation).
 */
#include "agv/speed_pid.h"

#include <math.h>
#include <stddef.h>

#include "agv/inline_util.h"
#include "speed_pid_inline.h"

void agv_pid_activate(agv_pid_state_t *s, float meas_rad_s, float output_v)
{
    if (s == NULL) {
        return;
    }
    agv_pid_reset_inline(s);
    if (!isfinite(meas_rad_s) || !isfinite(output_v)) {
        return; /* stays inactive: nothing sane to continue from */
    }
    /* With zero error and no feed-forward P = 0 and D = 0 on the first step
     * (measurement unchanged, e_prev = 0 = e), so u = I = output_v. */
    s->integral_v = output_v;
    s->prev_meas_rad_s = meas_rad_s;
    s->prev_error_rad_s = 0.0f;
    s->derivative_v = 0.0f;
    s->output_v = output_v;
    s->active = true;
}

void agv_pid_config_prepare(agv_pid_config_t *c, float nominal_dt_s)
{
    if (c == NULL) {
        return;
    }
    c->prepared_dt_s = 0.0f;
    c->prepared_tau_s = 0.0f;
    c->d_alpha = 1.0f;
    if (isfinite(nominal_dt_s) && nominal_dt_s > 0.0f) {
        c->d_alpha = pid_d_alpha(c->derivative_tau_s, nominal_dt_s);
        c->prepared_dt_s = nominal_dt_s;
        c->prepared_tau_s = c->derivative_tau_s;
    }
}

void agv_pid_reset(agv_pid_state_t *s)
{
    agv_pid_reset_inline(s);
}

agv_pid_result_t agv_pid_step(agv_pid_state_t *s, const agv_pid_config_t *c,
                              float ref_rad_s, float meas_rad_s, float ff_v,
                              float out_min_v, float out_max_v, float dt_s)
{
    return pid_step(s, c, ref_rad_s, meas_rad_s, ff_v, out_min_v, out_max_v, dt_s, false, false, false);
}
