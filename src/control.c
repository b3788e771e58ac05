/* One control tick (see agv/control.h). */
#include "agv/control.h"

#include <errno.h>
#include <math.h>
#include <string.h>

#include "agv/inline_util.h"

#define GRAVITY_M_S2 9.81f

static agv_pid_config_t pid_from_params(const agv_params_t *p, float dt_s)
{
    agv_pid_config_t pid = {
        .kp_v_s_rad = p->pid_kp,
        .ki_v_rad = p->pid_ki,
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
        const uint32_t motor_reversed = ((polarity_mask ^ motor_mask) >> i) & 1u;
        c->motor_polarity[i] = motor_reversed != 0u ? -1.0f : 1.0f;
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

static agv_estimator_config_t estimator_from_params(const agv_params_t *p)
{
    return (agv_estimator_config_t){
        .variant = (agv_estimator_variant_t)(int)p->est_variant,
        .body_mass_kg = p->body_mass_kg,
        .wheel_mass_kg = p->wheel_mass_kg,
        .rolling_mu = p->rolling_mu,
        .traction_mu = p->traction_mu,
        .gravity_m_s2 = GRAVITY_M_S2,
        .wheel_radius_m = p->wheel_radius_m,
        .torque_const_nm_a = p->motor_kt_nm_a,
        .viscous_nm_s_rad = p->motor_b_nm_s_rad,
        .sign_speed_rad_s = p->est_sign_speed_rad_s,
    };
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
    agv_motor_params_from(p, &c.motor);
    c.pid = pid_from_params(p, dt_s);
    c.feedforward = (agv_feedforward_t)(int)p->pid_feedforward;
    if (wheels_from_params(&c, p, dt_s) != 0) {
        return -EINVAL;
    }
    c.estimator = estimator_from_params(p);
    if (agv_estimator_config_check(&c.estimator) != 0) {
        return -EINVAL;
    }

    c.accel = (agv_accel_limits_t){p->accel_x_m_s2, p->accel_y_m_s2, p->accel_wz_rad_s2};
    c.stop_decel = (agv_accel_limits_t){p->stop_decel_m_s2, p->stop_decel_m_s2,
                                        p->stop_decel_rad_s2};
    c.wheel_limit_rad_s = p->wheel_limit_rad_s;
    c.current_limit_a = p->current_limit_a;
    c.max_duty = p->max_duty;
    c.dt_s = dt_s;
    /* The wheel is on the shaft: the reference model's inertia is the
     * motor's plus I_w = m_w r^2 / 2 (docs/model.md, "Parameters"). */
    if (agv_speed_ff_config_init(&c.speed_ff, &c.motor,
                                 0.5f * p->wheel_mass_kg * p->wheel_radius_m * p->wheel_radius_m,
                                 p->enc_observer_bw_rad_s, p->ff_v_margin, p->ff_horizon_s,
                                 dt_s) != 0) {
        return -EINVAL;
    }

    *cfg = c;
    return 0;
}

void agv_control_config_set_dt(agv_control_config_t *cfg, float dt_s)
{
    cfg->dt_s = dt_s;
    agv_pid_config_prepare(&cfg->pid, dt_s);
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        (void)agv_encoder_config_prepare(&cfg->encoder[i], dt_s); /* checked when built */
    }
    (void)agv_speed_ff_config_set_dt(&cfg->speed_ff, &cfg->motor, dt_s);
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

static bool twist_is_finite(agv_twist_t t)
{
    return isfinite(t.vx_m_s) && isfinite(t.vy_m_s) && isfinite(t.wz_rad_s);
}

/* Ramps a wheel-speed vector towards target keeping the ratios of the
 * change (same idea as agv_twist_ramp). Returns true while limiting. */
static bool wheel_ramp(float current[AGV_WHEEL_COUNT], const float target[AGV_WHEEL_COUNT],
                       float max_step_rad_s)
{
    float delta[AGV_WHEEL_COUNT];
    float largest = 0.0f;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        delta[i] = target[i] - current[i];
        largest = agv_fmaxf(largest, fabsf(delta[i]));
    }
    const bool limit = max_step_rad_s > 0.0f && largest > max_step_rad_s;
    const float scale = limit ? max_step_rad_s / largest : 1.0f;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        current[i] = limit ? current[i] + delta[i] * scale : target[i];
    }
    return limit;
}

/* Body-twist command path: target twist -> saturation -> ramp -> IK. */
static uint8_t twist_reference(agv_control_state_t *s, const agv_control_config_t *cfg,
                               const agv_control_input_t *in, float w_ref[AGV_WHEEL_COUNT])
{
    uint8_t limited = 0;
    agv_twist_t target = {0.0f, 0.0f, 0.0f};
    if (!in->stopping && twist_is_finite(in->twist)) {
        if (in->kind == AGV_CMD_TWIST_BODY) {
            target = in->twist;
        } else if (in->kind == AGV_CMD_TWIST_WORLD) {
            target = agv_twist_world_to_body(in->twist, s->odom.pose.theta_rad);
        }
    }
    float w_target[AGV_WHEEL_COUNT];
    bool saturated = false;
    (void)agv_kin_saturate(&cfg->kin, &target, cfg->wheel_limit_rad_s, w_target, &saturated);
    if (saturated) {
        limited |= AGV_LIMIT_WHEEL_SPEED;
    }
    const agv_accel_limits_t *ramp = in->stopping ? &cfg->stop_decel : &cfg->accel;
    if (agv_twist_ramp(&s->twist_ref, target, ramp, cfg->dt_s)) {
        limited |= AGV_LIMIT_ACCEL;
    }
    agv_kin_inverse(&cfg->kin, s->twist_ref, w_ref);
    memcpy(s->wheel_cmd_ref, w_ref, sizeof s->wheel_cmd_ref);
    return limited;
}

/* Direct wheel path: ratio-keeping saturation and ramp per wheel vector. */
static uint8_t wheel_reference(agv_control_state_t *s, const agv_control_config_t *cfg,
                               const agv_control_input_t *in, float w_ref[AGV_WHEEL_COUNT])
{
    uint8_t limited = 0;
    float target[AGV_WHEEL_COUNT] = {0.0f, 0.0f, 0.0f, 0.0f};
    float largest = 0.0f;
    bool finite = true;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        finite = finite && isfinite(in->wheel_rad_s[i]);
        largest = agv_fmaxf(largest, fabsf(in->wheel_rad_s[i]));
    }
    if (!in->stopping && finite) {
        const float scale = largest > cfg->wheel_limit_rad_s ? cfg->wheel_limit_rad_s / largest
                                                             : 1.0f;
        if (scale < 1.0f) {
            limited |= AGV_LIMIT_WHEEL_SPEED;
        }
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            target[i] = in->wheel_rad_s[i] * scale;
        }
    }
    /* The wheel ramp uses the tighter linear limit, expressed at the rim. */
    const agv_accel_limits_t *ramp = in->stopping ? &cfg->stop_decel : &cfg->accel;
    /* The tighter of the linear limits that are set (0 means "none"). */
    const float ax = ramp->ax_m_s2;
    const float ay = ramp->ay_m_s2;
    const float rim_accel = ax > 0.0f && ay > 0.0f ? agv_fminf(ax, ay) : (ax > 0.0f ? ax : ay);
    const float step = rim_accel > 0.0f ? rim_accel / cfg->kin.wheel_radius_m * cfg->dt_s : 0.0f;
    if (wheel_ramp(s->wheel_cmd_ref, target, step)) {
        limited |= AGV_LIMIT_ACCEL;
    }
    memcpy(w_ref, s->wheel_cmd_ref, sizeof s->wheel_cmd_ref);
    s->twist_ref = agv_kin_forward(&cfg->kin, w_ref);
    return limited;
}

static float feedforward_v(const agv_control_config_t *cfg, float w_ref)
{
    switch (cfg->feedforward) {
    case AGV_FF_EQ22:
        return w_ref / cfg->motor.no_load_speed_rad_s * cfg->motor.supply_v;
    case AGV_FF_MODEL_STATIC:
    case AGV_FF_MODEL_DYNAMIC: /* static part: used for the bumpless start */
        return agv_motor_steady_voltage(&cfg->motor, w_ref, 0.0f);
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
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        out->wheel_rad_s[i] = agv_encoder_update(&s->encoder[i], &cfg->encoder[i],
                                                 in->encoder_counts[i], dt);
        current_a[i] = cfg->motor_polarity[i] * in->current_a[i];
    }
    out->twist_meas = agv_kin_forward(&cfg->kin, out->wheel_rad_s);
    out->slip_residual_rad_s = agv_kin_slip_residual(&cfg->kin, out->wheel_rad_s);
    agv_odom_update(&s->odom, out->twist_meas, dt);
    out->pose = s->odom.pose;
}

/* Reference. While disabled the references follow the measurement, so
 * enabling a coasting base continues from where it is (bumpless). */
static void reference(agv_control_state_t *s, const agv_control_config_t *cfg,
                      const agv_control_input_t *in, agv_control_output_t *out,
                      float w_ref[AGV_WHEEL_COUNT])
{
    if (!in->outputs_enabled) {
        s->twist_ref = out->twist_meas;
        memcpy(s->wheel_cmd_ref, out->wheel_rad_s, sizeof s->wheel_cmd_ref);
        memcpy(w_ref, out->wheel_rad_s, AGV_WHEEL_COUNT * sizeof w_ref[0]);
    } else if (in->kind == AGV_CMD_WHEELS) {
        out->limited_by |= wheel_reference(s, cfg, in, w_ref);
    } else {
        out->limited_by |= twist_reference(s, cfg, in, w_ref);
    }
    if (in->outputs_enabled && in->stopping) {
        out->limited_by |= AGV_LIMIT_STOPPING;
    }
    out->twist_ref = s->twist_ref;
}

/* The output window of wheel speed w: [-v_max, v_max], narrowed by the
 * current limit through the back-emf, |V - Ke W| <= R I_max. Returns true
 * when the current limit narrows it. */
static bool output_window(const agv_control_config_t *cfg, float w, float v_max, float *lo_out,
                          float *hi_out)
{
    float lo = -v_max;
    float hi = v_max;
    bool current_clamp = false;
    if (cfg->current_limit_a > 0.0f) {
        const float emf = cfg->motor.back_emf_v_s_rad * w;
        const float headroom = cfg->motor.resistance_ohm * cfg->current_limit_a;
        /* A comparison that holds rules out NaN, and lo, hi are never
         * NaN: min/max need no NaN handling here. */
        if (emf - headroom > lo) {
            lo = agv_min_nn(emf - headroom, hi);
            current_clamp = true;
        }
        if (emf + headroom < hi) {
            hi = agv_max_nn(emf + headroom, lo);
            current_clamp = true;
        }
    }
    *lo_out = lo;
    *hi_out = hi;
    return current_clamp;
}

/* Speed loops. The clamp is the supply (times max duty), narrowed by the
 * current limit (output_window). */
static void speed_loops(agv_control_state_t *s, const agv_control_config_t *cfg,
                        const agv_control_input_t *in, agv_control_output_t *out,
                        const float w_ref[AGV_WHEEL_COUNT],
                        const float current_a[AGV_WHEEL_COUNT])
{
    const bool supply_ok = isfinite(in->supply_v) && in->supply_v > 1.0f;
    const float v_max = supply_ok ? cfg->max_duty * in->supply_v : 0.0f;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        out->wheel_ref_rad_s[i] = w_ref[i];
        float ff_v = in->outputs_enabled ? feedforward_v(cfg, w_ref[i]) : 0.0f;
        float pid_ref = w_ref[i];
        const bool dynamic = cfg->feedforward == AGV_FF_MODEL_DYNAMIC;
        /* Activation is bumpless: for a reference equal to the measured
         * speed W the first output is the back-emf Ke W, what a coasting
         * motor's terminals show (zero current), whatever the feed-forward
         * (0 V would brake a spinning wheel with -Ke W / R). From rest this
         * is integral 0. It also re-arms a PID that dropped out on a
         * non-finite input. */
        if (in->outputs_enabled && !s->pid[i].active) {
            agv_pid_activate(&s->pid[i], out->wheel_rad_s[i],
                             cfg->motor.back_emf_v_s_rad * out->wheel_rad_s[i] -
                                 feedforward_v(cfg, out->wheel_rad_s[i]));
            agv_speed_ff_reset(&s->speed_ff[i], out->wheel_rad_s[i], current_a[i]);
        } else if (!in->outputs_enabled && s->enabled) {
            agv_pid_reset(&s->pid[i]);
        }
        float lo;
        float hi;
        const bool current_clamp = output_window(cfg, out->wheel_rad_s[i], v_max, &lo, &hi);
        if (dynamic && in->outputs_enabled && s->pid[i].active) {
            /* 2-DOF: the reference model's voltage, and its speed as seen
             * through the observer for the feedback (agv/speed_ff.h). */
            const agv_speed_ff_out_t f = agv_speed_ff_step(&s->speed_ff[i], &cfg->speed_ff,
                                                           w_ref[i], v_max, cfg->current_limit_a);
            ff_v = f.ff_v;
            pid_ref = f.ref_rad_s;
        }
        const agv_pid_result_t r = agv_pid_step(&s->pid[i], &cfg->pid, pid_ref,
                                                out->wheel_rad_s[i], ff_v, lo, hi, cfg->dt_s);
        const float v = in->outputs_enabled && supply_ok ? r.output_v : 0.0f;
        if (in->outputs_enabled && r.saturated) {
            const bool at_supply = fabsf(v) >= v_max * 0.999f;
            out->limited_by |= (current_clamp && !at_supply) ? AGV_LIMIT_CURRENT
                                                             : AGV_LIMIT_VOLTAGE;
        }
        out->voltage_v[i] = v;
        out->duty[i] = supply_ok ? cfg->motor_polarity[i] * v / in->supply_v : 0.0f;
    }
    s->enabled = in->outputs_enabled;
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
    agv_estimate_torques(&cfg->estimator, out->wheel_rad_s, current_a, &out->torques);
    out->force = agv_body_force(&cfg->kin, out->pose.theta_rad, out->torques.tau_d_nm);
}
