/* One control tick (see agv/control.h). */
#include "agv/control.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "agv/inline_util.h"
#include "cmd_interp_inline.h"
#include "kinematics_inline.h"
#include "odometry_inline.h"
#include "speed_ff_inline.h"
#include "speed_pid_inline.h"
#include "wheel_encoder_inline.h"

#define GRAVITY_M_S2 9.81f

static agv_pid_config_t pid_from_params(const agv_params_t *p, int wheel, float dt_s)
{
    agv_pid_config_t pid = {
        .kp_v_s_rad = agv_param_wheel(p, AGV_WP_PID_KP, wheel),
        .ki_v_rad = agv_param_wheel(p, AGV_WP_PID_KI, wheel),
        .kd_v_s2_rad = p->pid_kd,
        .derivative_tau_s = p->pid_d_tau_s,
        .derivative_on_error = p->pid_d_on_error != 0.0f,
        .antiwindup = (agv_antiwindup_t)(int)p->pid_antiwindup,
        .backcalc_tt_s = p->pid_backcalc_tt_s,
    };
    agv_pid_config_prepare(&pid, dt_s);
    return pid;
}

/* Encoders and motor polarity per wheel (one wheel_polarity_mask bit
 * reverses both; a motor_polarity_mask bit reverses the motor alone). */
static int wheels_from_params(agv_control_config_t *c, const agv_params_t *p, float dt_s)
{
    const uint32_t polarity_mask = (uint32_t)p->wheel_polarity_mask;
    const uint32_t motor_mask = (uint32_t)p->motor_polarity_mask;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        const bool reversed = (polarity_mask >> i) & 1u;
        /* The XOR of the masks, not `reversed != motor bit`: GCC 12.2 at -O2
         * (x86-64) miscompiles that bool comparison in this loop. */
        const uint32_t motor_reversed = ((polarity_mask ^ motor_mask) >> (uint32_t)i) & 1u;
        c->motor_polarity[i] = (motor_reversed != 0u) ? -1.0f : 1.0f;
        c->encoder[i] = (agv_encoder_config_t){
            .counts_per_motor_rev = (uint32_t)p->enc_counts_per_rev,
            .gear_ratio = p->gear_ratio,
            .counter_bits = (uint8_t)p->enc_counter_bits,
            .direction = reversed ? -1 : 1,
            .observer_bandwidth_rad_s = p->enc_observer_bw_rad_s,
        };
        if (agv_encoder_config_prepare(&c->encoder[i], dt_s) != 0) {
            return -EINVAL;
        }
    }
    return 0;
}

/* The mean of one motor value over the wheels; the value itself when all
 * four are equal (the common model stays bit-exact). */
static float wheel_mean(const agv_motor_params_t m[AGV_WHEEL_COUNT], size_t offset)
{
    float v[AGV_WHEEL_COUNT];
    bool equal = true;
    float sum = 0.0f;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        memcpy(&v[i], (const unsigned char *)&m[i] + offset, sizeof v[i]);
        equal = equal && v[i] == v[0];
        sum += v[i];
    }
    return equal ? v[0] : sum * (1.0f / (float)AGV_WHEEL_COUNT);
}

/* The estimator's configuration (prepared later, with the kinematics and
 * the tick). The wheel's inertia J_m + I_w as the reference model's. Kt and
 * the current filter's R, L, Ke per wheel; J and b (one value in the modal
 * observer and the payload estimate) and the scalars the wheels' mean. */
static agv_estimator_config_t estimator_from_params(const agv_params_t *p,
                                                    const agv_motor_params_t m[AGV_WHEEL_COUNT])
{
    const float r = p->wheel_radius_m;
    const float lever2 = p->half_wheelbase_m * p->half_wheelbase_m +
                         p->half_track_m * p->half_track_m;
    return (agv_estimator_config_t){
        .variant = (agv_estimator_variant_t)(int)p->est_variant,
        .body_mass_kg = p->body_mass_kg,
        .wheel_mass_kg = p->wheel_mass_kg,
        .rolling_mu = p->rolling_mu,
        .traction_mu = p->traction_mu,
        .gravity_m_s2 = GRAVITY_M_S2,
        .wheel_radius_m = r,
        .torque_const_nm_a = wheel_mean(m, offsetof(agv_motor_params_t, torque_const_nm_a)),
        .viscous_nm_s_rad = wheel_mean(m, offsetof(agv_motor_params_t, viscous_nm_s_rad)),
        .sign_speed_rad_s = p->est_sign_speed_rad_s,
        .static_ratio = p->est_static_ratio,
        .stribeck_speed_rad_s = p->est_stribeck_speed_rad_s,
        .wheel_inertia_kg_m2 = wheel_mean(m, offsetof(agv_motor_params_t, inertia_kg_m2)) +
                               0.5f * p->wheel_mass_kg * r * r,
        .observer_bw_rad_s = p->est_observer_bw_rad_s,
        .observer_bw_yaw_rad_s = p->est_observer_bw_yaw_rad_s,
        .resistance_ohm = wheel_mean(m, offsetof(agv_motor_params_t, resistance_ohm)),
        .inductance_h = wheel_mean(m, offsetof(agv_motor_params_t, inductance_h)),
        .back_emf_v_s_rad = wheel_mean(m, offsetof(agv_motor_params_t, back_emf_v_s_rad)),
        .wheel_kt_nm_a = {m[0].torque_const_nm_a, m[1].torque_const_nm_a, m[2].torque_const_nm_a,
                          m[3].torque_const_nm_a},
        .wheel_r_ohm = {m[0].resistance_ohm, m[1].resistance_ohm, m[2].resistance_ohm,
                        m[3].resistance_ohm},
        .wheel_l_h = {m[0].inductance_h, m[1].inductance_h, m[2].inductance_h, m[3].inductance_h},
        .wheel_ke_v_s_rad = {m[0].back_emf_v_s_rad, m[1].back_emf_v_s_rad, m[2].back_emf_v_s_rad,
                             m[3].back_emf_v_s_rad},
        .current_bw_rad_s = p->est_current_bw_rad_s,
        .rigid_base = p->est_rigid_base != 0.0f,
        .adapt = p->est_adapt != 0.0f,
        /* I_z = I_b + 4 m_w (a^2 + b^2) (docs/model.md, Eq 12); 0 keeps 0 */
        .yaw_inertia_kg_m2 = p->body_yaw_inertia_kg_m2 > 0.0f
                                 ? p->body_yaw_inertia_kg_m2 + 4.0f * p->wheel_mass_kg * lever2
                                 : 0.0f,
        .accel_min_m_s2 = p->est_accel_min_m_s2,
        .current_sigma_a = p->est_current_sigma_a,
        .standstill_mass_rate_kg = p->est_load_rate_kg,
    };
}

/* The reference generator's limits. The twist path works in (vx, vy, wz,
 * slip): the slip coordinate (a wheel set no rigid motion explains, left
 * over from a wheel command) takes the per-wheel limits. The stop on a
 * command timeout brakes at the stop deceleration (for the slip: the linear
 * one at the rim) with the normal jerk limits. */
static void reference_limits_from_params(agv_control_config_t *c, const agv_params_t *p)
{
    const float r = p->wheel_radius_m;
    /* the table's limits, then each set prepared in place */
    agv_ref_limits_t *const twist = &c->twist_limits.lim;
    agv_ref_limits_t *const wheel = &c->wheel_limits.lim;
    agv_ref_limits_t *const stop = &c->stop_limits.lim;
    *twist = (agv_ref_limits_t){
        .accel = {p->accel_x_m_s2, p->accel_y_m_s2, p->accel_wz_rad_s2, p->wheel_accel_rad_s2},
        .decel = {p->decel_x_m_s2, p->decel_y_m_s2, p->decel_wz_rad_s2, p->wheel_decel_rad_s2},
        .jerk = {p->jerk_x_m_s3, p->jerk_y_m_s3, p->jerk_wz_rad_s3, p->wheel_jerk_rad_s3},
    };
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        wheel->accel[i] = p->wheel_accel_rad_s2;
        wheel->decel[i] = p->wheel_decel_rad_s2;
        wheel->jerk[i] = p->wheel_jerk_rad_s3;
    }
    const float stop_decel[AGV_REF_DIM] = {p->stop_decel_m_s2, p->stop_decel_m_s2,
                                           p->stop_decel_rad_s2, p->stop_decel_m_s2 / r};
    for (int k = 0; k < AGV_REF_DIM; k++) {
        stop->accel[k] = stop_decel[k];
        stop->decel[k] = stop_decel[k];
        stop->jerk[k] = twist->jerk[k];
    }
    agv_ref_limits_prepare(&c->twist_limits, twist, AGV_REF_DIM);
    agv_ref_limits_prepare(&c->wheel_limits, wheel, AGV_REF_DIM);
    agv_ref_limits_prepare(&c->stop_limits, stop, AGV_REF_DIM);
    c->cmd_smoothing = p->cmd_smoothing != 0.0f;
}

static bool motor_equal(const agv_motor_params_t *a, const agv_motor_params_t *b)
{
    return a->resistance_ohm == b->resistance_ohm && a->inductance_h == b->inductance_h &&
           a->torque_const_nm_a == b->torque_const_nm_a &&
           a->back_emf_v_s_rad == b->back_emf_v_s_rad && a->inertia_kg_m2 == b->inertia_kg_m2 &&
           a->viscous_nm_s_rad == b->viscous_nm_s_rad && a->supply_v == b->supply_v &&
           a->no_load_speed_rad_s == b->no_load_speed_rad_s;
}

/* The reference models, one per wheel on its own motor model and horizon.
 * The wheel is on the shaft: the model's inertia is the motor's plus
 * I_w = m_w r^2 / 2 (docs/model.md, "Parameters"). A wheel whose model and
 * horizon equal an earlier wheel's takes a copy of its configuration (the
 * exact discretisation is the costly part of the build). */
static int speed_ff_from_params(agv_control_config_t *c, const agv_params_t *p, float dt_s)
{
    const float iw = 0.5f * p->wheel_mass_kg * p->wheel_radius_m * p->wheel_radius_m;
    float horizon_s[AGV_WHEEL_COUNT];
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        horizon_s[i] = agv_param_wheel(p, AGV_WP_FF_HORIZON, i);
        int same = -1;
        for (int j = 0; j < i && same < 0; j++) {
            if (horizon_s[j] == horizon_s[i] && motor_equal(&c->wheel_motor[j], &c->wheel_motor[i])) {
                same = j;
            }
        }
        if (same >= 0) {
            c->speed_ff[i] = c->speed_ff[same];
        } else if (agv_speed_ff_config_init(&c->speed_ff[i], &c->wheel_motor[i], iw,
                                            p->enc_observer_bw_rad_s, p->ff_v_margin,
                                            horizon_s[i], dt_s) != 0 ||
                   agv_speed_ff_set_follow(&c->speed_ff[i], p->ff_follow_w, p->ff_follow_i) !=
                       0) {
            return -EINVAL;
        } else {
            /* built */
        }
        /* Count matching on the wheel's own encoder geometry. */
        if (agv_speed_ff_set_counts(&c->speed_ff[i],
                                    1.0f / agv_encoder_rad_per_count(&c->encoder[i])) != 0) {
            return -EINVAL;
        }
    }
    return 0;
}

int agv_control_config_from_params(agv_control_config_t *cfg, const agv_params_t *p)
{
    agv_control_config_t c;
    memset(&c, 0, sizeof c);
    if (agv_params_validate(p, NULL) != 0) {
        return -EINVAL;
    }

    const float dt_s = (float)(uint32_t)p->control_period_us * 1e-6f;

    agv_kin_geometry_t geometry;
    agv_kin_geometry_paper(&geometry, p->wheel_radius_m, p->half_wheelbase_m,
                           p->half_track_m);
    if (agv_kin_init(&c.kin, &geometry) != 0) {
        return -EINVAL;
    }
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        agv_motor_params_of_wheel(p, i, &c.wheel_motor[i]);
        c.pid[i] = pid_from_params(p, i, dt_s);
    }
    c.feedforward = (agv_feedforward_t)(int)p->pid_feedforward;
    if (wheels_from_params(&c, p, dt_s) != 0) {
        return -EINVAL;
    }
    c.estimator = estimator_from_params(p, c.wheel_motor);
    if (agv_estimator_config_prepare(&c.estimator, &c.kin, dt_s) != 0) {
        return -EINVAL;
    }

    reference_limits_from_params(&c, p);
    c.wheel_limit_rad_s = p->wheel_limit_rad_s;
    c.current_limit_a = p->current_limit_a;
    c.max_duty = p->max_duty;
    c.dt_s = dt_s;
    if (speed_ff_from_params(&c, p, dt_s) != 0) {
        return -EINVAL;
    }

    *cfg = c;
    return 0;
}

void agv_control_config_set_dt(agv_control_config_t *cfg, float dt_s)
{
    cfg->dt_s = dt_s;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        agv_pid_config_prepare(&cfg->pid[i], dt_s);
        (void)agv_encoder_config_prepare(&cfg->encoder[i], dt_s); /* checked when built */
        (void)agv_speed_ff_config_set_dt(&cfg->speed_ff[i], &cfg->wheel_motor[i], dt_s);
    }
    (void)agv_estimator_config_set_dt(&cfg->estimator, dt_s);
}

void agv_control_reset(agv_control_state_t *s)
{
    memset(s, 0, sizeof *s);
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        agv_encoder_reset(&s->encoder[i]);
        agv_pid_reset(&s->pid[i]);
    }
    agv_odom_reset(&s->odom);
}

static float feedforward_v(const agv_control_config_t *cfg, int i, float w_ref)
{
    switch (cfg->feedforward) {
    case AGV_FF_EQ22:
        return w_ref / cfg->wheel_motor[i].no_load_speed_rad_s * cfg->wheel_motor[i].supply_v;
    case AGV_FF_MODEL_STATIC:
    case AGV_FF_MODEL_DYNAMIC: /* static part: used for the bumpless start */
        return agv_motor_steady_voltage(&cfg->wheel_motor[i], w_ref, 0.0f);
    case AGV_FF_NONE:
    default:
        return 0.0f;
    }
}

/* Measurement: wheel speeds (wiring polarity folded into the encoder
 * direction), twist, slip, pose; the currents in wheel polarity. */
static void measure(agv_control_state_t *s, const agv_control_config_t *cfg,
                    const agv_control_input_t *in, agv_control_output_t *out,
                    float current_a[AGV_WHEEL_COUNT])
{
    const float dt = cfg->dt_s;
    /* The encoders' derived fields checked once for the four wheels: when
     * they serve this tick, the update's own checks are settled (the same
     * result, wheel_encoder_inline.h); else each wheel takes the checked
     * update. */
    const uint32_t dt_bits = agv_float_bits(dt);
    uint32_t diff = 0u;
#pragma GCC unroll 4
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        diff |= enc_prepared_diff(&cfg->encoder[i], dt_bits);
    }
    if ((diff == 0u) && (dt > 0.0f) && isfinite(dt)) {
#pragma GCC unroll 4
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            out->wheel_rad_s[i] = enc_update(&s->encoder[i], &cfg->encoder[i],
                                             in->encoder_counts[i], dt, true);
        }
    } else {
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            out->wheel_rad_s[i] = agv_encoder_update(&s->encoder[i], &cfg->encoder[i],
                                                     in->encoder_counts[i], dt);
        }
    }
#pragma GCC unroll 4
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        current_a[i] = cfg->motor_polarity[i] * in->current_a[i];
    }
    out->twist_meas = kin_forward(&cfg->kin, out->wheel_rad_s);
    out->slip_residual_rad_s = kin_slip_residual(&cfg->kin, out->wheel_rad_s);
    odom_update(&s->odom, out->twist_meas, dt);
    out->pose = s->odom.pose;
}

/* ---- reference -------------------------------------------------------------- */

#define CMD_PERIOD_HINT_S 0.02f /* assumed until two samples have come (50 Hz) */

static bool twist_is_finite(agv_twist_t t)
{
    return isfinite(t.vx_m_s) && isfinite(t.vy_m_s) && isfinite(t.wz_rad_s);
}

/* The command kind's space: 3 twist coordinates, or 4 wheel speeds. */
static uint8_t kind_dim(agv_cmd_kind_t kind) { return kind == AGV_CMD_WHEELS ? 4u : 3u; }

/* Wheel space <-> the twist path's coordinates (vx, vy, wz, slip):
 * W = (1/r) A nu + n s, exactly invertible (n is orthogonal to A's range). */
static void wheels_to_twist_coords(const agv_kinematics_t *kin, const float w[AGV_WHEEL_COUNT],
                                   float y[AGV_REF_DIM])
{
    const agv_twist_t t = agv_kin_forward(kin, w);
    y[0] = t.vx_m_s;
    y[1] = t.vy_m_s;
    y[2] = t.wz_rad_s;
    y[3] = agv_kin_slip_residual(kin, w);
}

AGV_ALWAYS_INLINE void twist_coords_to_wheels(const agv_kinematics_t *kin,
                                              const float y[AGV_REF_DIM],
                                              float w[AGV_WHEEL_COUNT])
{
    kin_inverse(kin, (agv_twist_t){y[0], y[1], y[2]}, w);
    w[0] += kin->slip_dir[0] * y[3];
    w[1] += kin->slip_dir[1] * y[3];
    w[2] += kin->slip_dir[2] * y[3];
    w[3] += kin->slip_dir[3] * y[3];
}

/* The body twist of the limited reference. */
static agv_twist_t ref_twist(const agv_control_state_t *s, const agv_control_config_t *cfg)
{
    if (s->ref_space == AGV_REF_SPACE_TWIST) {
        return (agv_twist_t){s->ref_y[0], s->ref_y[1], s->ref_y[2]};
    }
    return agv_kin_forward(&cfg->kin, s->ref_w);
}

/* The reference, expressed in the space of command kind `kind`: the
 * interpolator restarts from there when the kind changes. */
static void ref_in_kind(const agv_control_state_t *s, const agv_control_config_t *cfg,
                        agv_cmd_kind_t kind, float v[AGV_REF_DIM])
{
    if (kind == AGV_CMD_WHEELS) {
        memcpy(v, s->ref_w, AGV_WHEEL_COUNT * sizeof v[0]);
        return;
    }
    agv_twist_t t = ref_twist(s, cfg);
    if (kind == AGV_CMD_TWIST_WORLD) {
        t = agv_twist_body_to_world(t, s->odom.pose.theta_rad);
    }
    v[0] = t.vx_m_s;
    v[1] = t.vy_m_s;
    v[2] = t.wz_rad_s;
    v[3] = 0.0f;
}

/* Feeds this tick's command (a new sample or none) to the interpolator; kind
 * replaces in->kind (STOP while stopping). */
static void interpolate(agv_control_state_t *s, const agv_control_config_t *cfg,
                        const agv_control_input_t *in, agv_cmd_kind_t kind)
{
    if (!s->interp_valid || s->interp_kind != kind) {
        float start[AGV_REF_DIM];
        ref_in_kind(s, cfg, kind, start);
        const float hint = s->interp_valid ? s->interp.period_ticks
                                           : CMD_PERIOD_HINT_S / cfg->dt_s;
        agv_cmd_interp_reset(&s->interp, start, kind_dim(kind), hint);
        s->interp_kind = kind;
        s->interp_valid = true;
    }
    if (in->cmd_new && kind != AGV_CMD_STOP) {
        const float sample[AGV_REF_DIM] = {
            kind == AGV_CMD_WHEELS ? in->wheel_rad_s[0] : in->twist.vx_m_s,
            kind == AGV_CMD_WHEELS ? in->wheel_rad_s[1] : in->twist.vy_m_s,
            kind == AGV_CMD_WHEELS ? in->wheel_rad_s[2] : in->twist.wz_rad_s,
            kind == AGV_CMD_WHEELS ? in->wheel_rad_s[3] : 0.0f,
        };
        if (cfg->cmd_smoothing) {
            cmd_interp_sample(&s->interp, sample);
        } else {
            agv_cmd_interp_hold(&s->interp, sample);
        }
    }
    cmd_interp_tick(&s->interp);
}

/* The target of the interpolated command in the limiter's coordinates:
 * field-oriented commands rotated by the odometry heading, then saturated
 * as a whole (direction kept). A non-finite command or STOP targets
 * standstill. */
static uint8_t limiter_target(const agv_control_state_t *s, const agv_control_config_t *cfg,
                              agv_cmd_kind_t kind, float y[AGV_REF_DIM])
{
    const float *v = s->interp.value;
    bool limited = false;
    if (s->ref_space == AGV_REF_SPACE_WHEELS && kind != AGV_CMD_WHEELS) {
        memset(y, 0, AGV_REF_DIM * sizeof y[0]); /* a per-wheel stop */
        return 0u;
    }
    if (kind == AGV_CMD_WHEELS) {
        float largest = 0.0f;
        bool finite = true;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            finite = finite && isfinite(v[i]);
            largest = agv_fmaxf(largest, fabsf(v[i]));
        }
        limited = largest > cfg->wheel_limit_rad_s;
        const float scale = !finite ? 0.0f : limited ? cfg->wheel_limit_rad_s / largest : 1.0f;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            y[i] = finite ? v[i] * scale : 0.0f;
        }
        return limited ? AGV_LIMIT_WHEEL_SPEED : 0u;
    }
    agv_twist_t t = {0.0f, 0.0f, 0.0f};
    if (kind != AGV_CMD_STOP) {
        t = (agv_twist_t){v[0], v[1], v[2]};
    }
    if (kind == AGV_CMD_TWIST_WORLD) {
        t = agv_twist_world_to_body(t, s->odom.pose.theta_rad);
    }
    if (!twist_is_finite(t)) {
        t = (agv_twist_t){0.0f, 0.0f, 0.0f};
    }
    /* agv_kin_saturate for the finite t, no wheel speeds wanted */
    (void)kin_saturate(&cfg->kin, &t, cfg->wheel_limit_rad_s, NULL, &limited, true);
    y[0] = t.vx_m_s;
    y[1] = t.vy_m_s;
    y[2] = t.wz_rad_s;
    y[3] = 0.0f; /* a rigid motion: no slip */
    return limited ? AGV_LIMIT_WHEEL_SPEED : 0u;
}

/* A wheel command's limits: the table's per-wheel limits, each replaced by
 * the command's own (CANopen 0x6083 / 0x6084) where it carries one (the
 * set prepared as agv_ref_limits_prepare would: an own limit is > 0). */
static const agv_ref_limits_prep_t *wheel_cmd_limits(const agv_control_config_t *cfg,
                                                     const agv_wheel_limits_t *cmd,
                                                     agv_ref_limits_prep_t *own)
{
    *own = cfg->wheel_limits;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        if (cmd->accel_rad_s2[i] > 0.0f) {
            own->lim.accel[i] = cmd->accel_rad_s2[i];
            own->rate_on = true;
        }
        if (cmd->decel_rad_s2[i] > 0.0f) {
            own->lim.decel[i] = cmd->decel_rad_s2[i];
            own->rate_on = true;
        }
    }
    return own;
}

/* A stop with per-wheel decelerations (CANopen 0x6085, or 0x6084 for some
 * quick-stop codes): each wheel brakes at its own, the slip coordinate's
 * stop deceleration where none is set, under the wheel jerk limit. False
 * (own untouched) when the command carries none: the stop is then the twist
 * path's. (Prepared as agv_ref_limits_prepare would: the stop limits are
 * prepared, a wheel's own is > 0, so some rate limit is on.) */
static bool wheel_stop_limits(const agv_control_config_t *cfg, const agv_wheel_limits_t *cmd,
                              agv_ref_limits_prep_t *own)
{
    bool any = false;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        any = any || cmd->stop_decel_rad_s2[i] > 0.0f;
    }
    if (!any) {
        return false;
    }
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        const float d = cmd->stop_decel_rad_s2[i] > 0.0f ? cmd->stop_decel_rad_s2[i]
                                                          : cfg->stop_limits.lim.decel[3];
        own->lim.accel[i] = d;
        own->lim.decel[i] = d;
        own->lim.jerk[i] = cfg->wheel_limits.lim.jerk[i];
    }
    own->rate_on = true;
    own->jerk_on = cfg->wheel_limits.jerk_on;
    return true;
}

/* Moves the limiter's state into `space` (the reference and its rate are
 * converted: a change of command kind never makes the reference jump). */
static void enter_ref_space(agv_control_state_t *s, const agv_control_config_t *cfg,
                            agv_ref_space_t space)
{
    if (s->ref_space == space) {
        return;
    }
    float y[AGV_REF_DIM];
    float a[AGV_REF_DIM];
    if (space == AGV_REF_SPACE_TWIST) {
        wheels_to_twist_coords(&cfg->kin, s->ref_y, y);
        wheels_to_twist_coords(&cfg->kin, s->ref_rate_y, a);
    } else {
        twist_coords_to_wheels(&cfg->kin, s->ref_y, y);
        twist_coords_to_wheels(&cfg->kin, s->ref_rate_y, a);
    }
    memcpy(s->ref_y, y, sizeof y);
    memcpy(s->ref_rate_y, a, sizeof a);
    s->ref_space = space;
    s->target_valid = false;
}

/* The last guard of the wheel limit: a reference beyond it is scaled back
 * as a whole (direction kept; both spaces are linear in W); the limiter's
 * targets are within it, so this acts only on rounding. */
static void guard_wheel_limit(agv_control_state_t *s, const agv_control_config_t *cfg)
{
    float largest = 0.0f;
#pragma GCC unroll 4
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        /* agv_fmaxf(largest, |w|) for the largest that is never NaN: a
         * NaN |w| leaves it */
        const float a = fabsf(s->ref_w[i]);
        largest = (a > largest) ? a : largest;
    }
    if (largest > cfg->wheel_limit_rad_s) {
        const float scale = cfg->wheel_limit_rad_s / largest;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            s->ref_w[i] *= scale;
        }
        for (int k = 0; k < AGV_REF_DIM; k++) {
            s->ref_y[k] *= scale;
        }
    }
}

/* Reference. While disabled the references follow the measurement, so
 * enabling a coasting base continues from where it is (bumpless). */
static void reference(agv_control_state_t *s, const agv_control_config_t *cfg,
                      const agv_control_input_t *in, agv_control_output_t *out,
                      float w_ref[AGV_WHEEL_COUNT])
{
    if (!in->outputs_enabled || !s->enabled) {
        /* Disabled, and in the tick that enables: from this tick's
         * measurement (last tick's would differ by the observer's ripple,
         * which a model-based loop answers with a voltage kick). */
        s->ref_space = AGV_REF_SPACE_WHEELS;
        memcpy(s->ref_y, out->wheel_rad_s, sizeof s->ref_y);
        memset(s->ref_rate_y, 0, sizeof s->ref_rate_y);
        memcpy(s->ref_w, out->wheel_rad_s, sizeof s->ref_w);
        s->interp_valid = false;
        s->target_valid = false;
    }
    if (!in->outputs_enabled) {
        memcpy(w_ref, s->ref_w, sizeof s->ref_w);
        out->twist_ref = out->twist_meas;
        return;
    }
    const agv_cmd_kind_t kind = in->stopping ? AGV_CMD_STOP : in->kind;
    interpolate(s, cfg, in, kind); /* no copy of *in (a 100-byte memcpy) */
    agv_ref_limits_prep_t own;
    const bool per_wheel_stop = in->stopping && wheel_stop_limits(cfg, &in->wheel_limits, &own);
    enter_ref_space(s, cfg, kind == AGV_CMD_WHEELS || per_wheel_stop ? AGV_REF_SPACE_WHEELS
                                                                     : AGV_REF_SPACE_TWIST);

    float target[AGV_REF_DIM];
    float rate[AGV_REF_DIM];
    out->limited_by |= limiter_target(s, cfg, kind, target);
    const float dt = cfg->dt_s;
    const bool target_valid = s->target_valid;
#pragma GCC unroll 4
    for (int k = 0; k < AGV_REF_DIM; k++) {
        /* (stores, not the memset call of an initialiser) */
        rate[k] = target_valid ? (target[k] - s->target_y[k]) / dt : 0.0f;
    }
#pragma GCC unroll 4
    for (int k = 0; k < AGV_REF_DIM; k++) {
        s->target_y[k] = target[k]; /* stores, not a memcpy call */
    }
    s->target_valid = true;

    const agv_ref_limits_prep_t *lim = &cfg->twist_limits;
    if (per_wheel_stop) {
        lim = &own;
    } else if (in->stopping) {
        lim = &cfg->stop_limits;
    } else if (kind == AGV_CMD_WHEELS) {
        lim = wheel_cmd_limits(cfg, &in->wheel_limits, &own);
    } else {
        /* a twist command: the twist path's limits */
    }
    /* A twist with no slip (the slip coordinate, its rate and their
     * targets +0, the usual case) runs in the three twist coordinates: the
     * same step (agv_ref_limit_step_prepared). */
    const uint32_t slip_bits = agv_float_bits(s->ref_y[3]) | agv_float_bits(s->ref_rate_y[3]) |
                               agv_float_bits(target[3]) | agv_float_bits(rate[3]);
    const uint8_t dim =
        (s->ref_space == AGV_REF_SPACE_TWIST) && (slip_bits == 0u) ? 3u : (uint8_t)AGV_REF_DIM;
    if (agv_ref_limit_step_prepared(s->ref_y, s->ref_rate_y, target, rate, dim, lim,
                                    cfg->dt_s)) {
        out->limited_by |= AGV_LIMIT_ACCEL;
    }
    if (s->ref_space == AGV_REF_SPACE_TWIST) {
        twist_coords_to_wheels(&cfg->kin, s->ref_y, s->ref_w);
    } else {
        memcpy(s->ref_w, s->ref_y, sizeof s->ref_w);
    }
    guard_wheel_limit(s, cfg);
    if (in->stopping) {
        out->limited_by |= AGV_LIMIT_STOPPING;
    }
#pragma GCC unroll 4
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        w_ref[i] = s->ref_w[i]; /* stores, not a memcpy call */
    }
    out->twist_ref = ref_twist(s, cfg);
}

/* The output window of wheel speed w: [-v_max, v_max], narrowed by the
 * current limit i_limit (cfg->current_limit_a) through the back-emf,
 * |V - Ke W| <= R I_max. Returns true when the current limit narrows it.
 * For v_max finite and >= 0 both ends are finite and lo <= hi: lo is
 * -v_max or min(x, v_max) with x > -v_max, hi is v_max or max(y, lo) with
 * y < v_max, or -v_max < lo = x < hi = y < v_max (speed_loops relies on
 * it). */
static bool output_window(const agv_control_config_t *cfg, int i, float w, float v_max,
                          float i_limit, bool i_on, float *lo_out, float *hi_out)
{
    float lo = -v_max;
    float hi = v_max;
    bool current_clamp = false;
    if (i_on) { /* i_limit > 0 */
        const float emf = cfg->wheel_motor[i].back_emf_v_s_rad * w;
        const float headroom = cfg->wheel_motor[i].resistance_ohm * i_limit;
        const float a = emf - headroom;
        const float b = emf + headroom;
        if ((a > lo) && (b < hi) && (a < b)) {
            /* The current window inside the supply's (the usual case):
             * it is the window (below: a < b < hi, so min(a, hi) = a and
             * max(b, a) = b). */
            lo = a;
            hi = b;
            current_clamp = true;
        } else {
            /* A comparison that holds rules out NaN, and lo, hi are never
             * NaN: min/max need no NaN handling here. */
            if (a > lo) {
                lo = agv_min_nn(a, hi);
                current_clamp = true;
            }
            if (b < hi) {
                hi = agv_max_nn(b, lo);
                current_clamp = true;
            }
        }
    }
    *lo_out = lo;
    *hi_out = hi;
    return current_clamp;
}

/* What the speed loops of one tick share (speed_loops). */
typedef struct {
    bool enabled;     /* in->outputs_enabled */
    bool was_enabled; /* s->enabled: last tick's */
    bool model;       /* enabled, with the dynamic feed-forward */
    bool supply_ok;   /* supply finite and > 1 V */
    bool drive;       /* enabled and supply_ok */
    bool checked;     /* see speed_loops */
    bool i_on;        /* current limit > 0 */
    float supply_v;
    float v_max;      /* the clamp: max duty x supply, 0 without a supply */
    float i_limit;    /* cfg->current_limit_a */
    float dt;         /* cfg->dt_s */
} loop_tick_t;

/* One wheel's speed loop. busy: the caller has found enabled, model,
 * supply_ok, checked and i_on true, every wheel's PID active, count
 * matching on and the observer copies not plain (the usual tick), so
 * their tests and the activation drop out of this copy; false: every flag
 * is tested. */
AGV_ALWAYS_INLINE void speed_loop_wheel(agv_control_state_t *s, const agv_control_config_t *cfg,
                                        agv_control_output_t *out, loop_tick_t t,
                                        int i, float w_ref, float current_a, bool busy)
{
    const bool enabled = busy || t.enabled;
    const bool model = busy || t.model;
    const bool drive = busy || t.drive;
    const bool supply_ok = busy || t.supply_ok;
    const bool checked = busy || t.checked;
    const bool i_on = busy || t.i_on;
    const float w = out->wheel_rad_s[i];
    out->wheel_ref_rad_s[i] = w_ref;
    float pid_ref = w_ref;
    /* Activation is bumpless: for a reference equal to the measured
     * speed W the first output is the back-emf Ke W, what a coasting
     * motor's terminals show (zero current), whatever the feed-forward
     * (0 V would brake a spinning wheel with -Ke W / R). From rest this
     * is integral 0. It also re-arms a PID that dropped out on a
     * non-finite input. (busy: active already, enabled.) */
    bool active = busy || s->pid[i].active;
    if (busy) {
        /* running */
    } else if (enabled && !active) {
        agv_pid_activate(&s->pid[i], w,
                         cfg->wheel_motor[i].back_emf_v_s_rad * w - feedforward_v(cfg, i, w));
        agv_speed_ff_reset_inline(&s->speed_ff[i], w, current_a);
        active = s->pid[i].active;
    } else if (!enabled && t.was_enabled) {
        agv_pid_reset_inline(&s->pid[i]);
        active = false;
    } else {
        /* running, or staying off */
    }
    float lo;
    float hi;
    const bool current_clamp = output_window(cfg, i, w, t.v_max, t.i_limit, i_on, &lo, &hi);
    float ff_v;
    float w_fb = w; /* the feedback's measured speed */
    if (model && active) {
        /* 2-DOF: the reference model's voltage, its speed as seen
         * through the observer for the feedback, and the wheel's
         * speed as the feedback measures it: the model's plus the
         * deviation the counts prove (agv/speed_ff.h). */
        ff_obs_t obs = ff_obs_of(&cfg->speed_ff[i]); /* for both observer copies */
        if (busy) {
            obs.plain = 0u; /* found 0 for the four wheels by the caller */
        }
        agv_speed_ff_follow_inline(&s->speed_ff[i], &cfg->speed_ff[i], w_ref, w, current_a);
        w_fb = agv_speed_ff_measure_inline(&s->speed_ff[i], &cfg->speed_ff[i],
                                           s->encoder[i].count_acc, w, busy, &obs);
        const agv_speed_ff_out_t f =
            checked ? ff_step(&s->speed_ff[i], &cfg->speed_ff[i], w_ref, t.v_max, t.i_limit,
                              i_on, true, &obs)
                    : agv_speed_ff_step(&s->speed_ff[i], &cfg->speed_ff[i], w_ref, t.v_max,
                                        t.i_limit);
        ff_v = f.ff_v;
        pid_ref = f.ref_rad_s;
    } else {
        ff_v = enabled ? feedforward_v(cfg, i, w_ref) : 0.0f;
    }
    const agv_pid_result_t r =
        checked ? pid_step(&s->pid[i], &cfg->pid[i], pid_ref, w_fb, ff_v, lo, hi, t.dt, true, busy,
                           busy)
                : agv_pid_step(&s->pid[i], &cfg->pid[i], pid_ref, w_fb, ff_v, lo, hi, t.dt);
    const float v = drive ? r.output_v : 0.0f;
    if (enabled && r.saturated) {
        const bool at_supply = fabsf(v) >= t.v_max * 0.999f;
        out->limited_by |= (current_clamp && !at_supply) ? AGV_LIMIT_CURRENT : AGV_LIMIT_VOLTAGE;
    }
    out->voltage_v[i] = v;
    out->duty[i] = supply_ok ? cfg->motor_polarity[i] * v / t.supply_v : 0.0f;
}

/* Speed loops. The clamp is the supply (times max duty), narrowed by the
 * current limit (output_window). */
static void speed_loops(agv_control_state_t *s, const agv_control_config_t *cfg,
                        const agv_control_input_t *in, agv_control_output_t *out,
                        const float w_ref[AGV_WHEEL_COUNT],
                        const float current_a[AGV_WHEEL_COUNT])
{
    /* What is the same for the four wheels, read once (the wheels' stores
     * would make the compiler read the fields again for every wheel). */
    loop_tick_t t;
    t.enabled = in->outputs_enabled;
    t.was_enabled = false; /* both set below where they are read */
    t.drive = false;
    t.model = t.enabled && (cfg->feedforward == AGV_FF_MODEL_DYNAMIC);
    t.supply_v = in->supply_v;
    t.supply_ok = isfinite(t.supply_v) && (t.supply_v > 1.0f);
    t.v_max = t.supply_ok ? (cfg->max_duty * t.supply_v) : 0.0f;
    t.i_limit = cfg->current_limit_a;
    t.i_on = t.i_limit > 0.0f;
    t.dt = cfg->dt_s;
    /* The checks the PID and the reference model would make for every
     * wheel, settled once: a usable tick, a finite window with lo <= hi
     * (v_max finite and >= 0, see output_window) and a finite current
     * limit. Otherwise every wheel takes the checked steps (the same
     * results). */
    t.checked = (t.dt > 0.0f) && isfinite(t.dt) && (t.v_max >= 0.0f) && isfinite(t.v_max) &&
                isfinite(t.i_limit);
    if (t.model && t.supply_ok && t.checked && t.i_on && s->pid[0].active && s->pid[1].active &&
        s->pid[2].active && s->pid[3].active && (cfg->speed_ff[0].counts_per_rad > 0.0f) &&
        (cfg->speed_ff[1].counts_per_rad > 0.0f) && (cfg->speed_ff[2].counts_per_rad > 0.0f) &&
        (cfg->speed_ff[3].counts_per_rad > 0.0f) && (cfg->speed_ff[0].obs_plain == 0u) &&
        (cfg->speed_ff[1].obs_plain == 0u) && (cfg->speed_ff[2].obs_plain == 0u) &&
        (cfg->speed_ff[3].obs_plain == 0u)) {
        /* the busy tick: driving on the dynamic feed-forward with count
         * matching, under a current limit, every wheel running (the PID's
         * reference, the reference model's filtered speed, is then a term
         * of the count-matched speed it is compared with) */
#pragma GCC unroll 4
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            speed_loop_wheel(s, cfg, out, t, i, w_ref[i], current_a[i], true);
        }
    } else {
        t.was_enabled = s->enabled;
        t.drive = t.enabled && t.supply_ok;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            speed_loop_wheel(s, cfg, out, t, i, w_ref[i], current_a[i], false);
        }
    }
    s->enabled = t.enabled;
}

void agv_control_step(agv_control_state_t *s, const agv_control_config_t *cfg,
                      const agv_control_input_t *in, agv_control_output_t *out)
{
    /* Every field of *out is written below (no memset of the whole struct
     * on the tick path); limited_by collects bits. */
    out->limited_by = 0u;
    float current_a[AGV_WHEEL_COUNT];
    measure(s, cfg, in, out, current_a);
    float w_ref[AGV_WHEEL_COUNT];
    reference(s, cfg, in, out, w_ref);
    speed_loops(s, cfg, in, out, w_ref, current_a);

    /* Estimator and body wrench. */
    const float angle_rad[AGV_WHEEL_COUNT] = {s->encoder[0].angle_rad, s->encoder[1].angle_rad,
                                              s->encoder[2].angle_rad, s->encoder[3].angle_rad};
    agv_estimator_step(&s->est, &cfg->estimator, &cfg->kin, cfg->dt_s, out->wheel_rad_s,
                       current_a, out->voltage_v, in->outputs_enabled, angle_rad,
                       out->pose.theta_rad, &out->torques, &out->payload);
    /* The heading's cos and sin from the odometry (computed there once). */
    float cos_theta;
    float sin_theta;
    (void)odom_heading_trig(&s->odom, &cos_theta, &sin_theta);
    out->force = agv_body_force_trig(&cfg->kin, cos_theta, sin_theta, out->torques.tau_d_nm);
}
