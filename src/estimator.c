/*
 * Torque / friction estimator (paper Eq 4-8), the traction observer of the
 * physical variant, and the body wrench (Eq 13-14 as the Jacobian
 * transpose). See agv/estimator.h and docs/estimator.md.
 */
#include "agv/estimator.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "agv/inline_util.h"
#include "friction_inline.h"
#include "payload_inline.h"

/* The paper's friction coefficients are well below 1; 2 is a generous cap
 * that still rejects unit mistakes (e.g. a percentage). */
#define EST_MU_MAX 2.0f

/* Prior uncertainty of the payload estimate (docs/estimator.md, "Payload"):
 * the moving mass is known to within its prior's 3-fold (a forklift's load
 * can be several times the empty base), the rolling resistance follows the
 * mass (rho = mu g M) with another 20 % on mu, the viscous friction to
 * 30 %, the yaw inertia to its prior's 3-fold. */
#define EST_MASS_REL_SIGMA 3.0f
#define EST_MU_REL_SIGMA 0.2f
#define EST_VISC_REL_SIGMA 0.3f
#define EST_YAW_REL_SIGMA 3.0f

/* The payload filter skips windows in which a wheel turns, but slower than
 * this many Stribeck speeds: just above break-away the friction's level is
 * least certain. 0.4 (0.2 rad/s): the acceleration from rest is used from
 * its first tenths of a second, which is what corrects a wrong friction
 * prior in time (docs/estimator.md, "Measured"). */
#define EST_SLOW_STRIBECK 0.4f

/* The observer and the payload windows run once per block of ticks, on the
 * block's mean motor torque: the traction bandwidths (a few rad/s) need no
 * 1 kHz, and the tick keeps only the current filter and one sum per wheel.
 * 4 ms: 250 Hz, 60 times the translation bandwidth. */
#define EST_BLOCK_S 0.004f

/* Slow wheels (below EST_SLOW_BAND_RAD_S) take their speed for friction
 * from the encoder's angle over the last EST_SLOW_HIST blocks (20 ms). */
#define EST_SLOW_BAND_RAD_S 0.1f
#define EST_SLOW_HIST 5u

static bool est_positive_finite(float x)
{
    return isfinite(x) && x > 0.0f;
}

/* 0 (not set) or positive and finite. */
static bool est_unset_or_positive(float x) { return x == 0.0f || est_positive_finite(x); }

/* A per-wheel value where set (non-zero), else the common one. */
static inline float est_wheel_or(float wheel, float common)
{
    return wheel != 0.0f ? wheel : common;
}

int agv_estimator_config_check(const agv_estimator_config_t *c)
{
    if (c == NULL) {
        return -EINVAL;
    }
    if (c->variant != AGV_EST_PAPER && c->variant != AGV_EST_PHYSICAL) {
        return -EINVAL;
    }
    if (!est_positive_finite(c->body_mass_kg) || !est_positive_finite(c->wheel_mass_kg) ||
        !est_positive_finite(c->gravity_m_s2) || !est_positive_finite(c->wheel_radius_m)) {
        return -EINVAL;
    }
    /* rolling_mu may be 0 (no friction term); traction_mu divides the
     * margin, so it must be > 0. */
    if (!(c->rolling_mu >= 0.0f && c->rolling_mu <= EST_MU_MAX)) {
        return -EINVAL;
    }
    if (!(c->traction_mu > 0.0f && c->traction_mu <= EST_MU_MAX)) {
        return -EINVAL;
    }
    if (c->variant == AGV_EST_PHYSICAL) {
        if (!est_positive_finite(c->torque_const_nm_a) ||
            !est_positive_finite(c->sign_speed_rad_s) ||
            !est_positive_finite(c->stribeck_speed_rad_s) ||
            !est_positive_finite(c->wheel_inertia_kg_m2) ||
            !est_positive_finite(c->observer_bw_rad_s) ||
            !est_positive_finite(c->observer_bw_yaw_rad_s)) {
            return -EINVAL;
        }
        if (!(isfinite(c->viscous_nm_s_rad) && c->viscous_nm_s_rad >= 0.0f)) {
            return -EINVAL;
        }
        if (!(isfinite(c->static_ratio) && c->static_ratio >= 1.0f)) {
            return -EINVAL;
        }
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            if (!est_unset_or_positive(c->wheel_kt_nm_a[i]) ||
                !est_unset_or_positive(c->wheel_r_ohm[i]) ||
                !est_unset_or_positive(c->wheel_l_h[i]) ||
                !est_unset_or_positive(c->wheel_ke_v_s_rad[i])) {
                return -EINVAL;
            }
        }
    }
    /* The payload filter's settings (used by both variants: the paper's
     * reports the prior). */
    if (!(isfinite(c->yaw_inertia_kg_m2) && c->yaw_inertia_kg_m2 >= 0.0f) ||
        !est_positive_finite(c->accel_min_m_s2) ||
        !(isfinite(c->current_sigma_a) && c->current_sigma_a >= 0.0f) ||
        !(isfinite(c->standstill_mass_rate_kg) && c->standstill_mass_rate_kg >= 0.0f)) {
        return -EINVAL;
    }
    return 0;
}

float agv_estimator_wheel_normal_load_n(const agv_estimator_config_t *c)
{
    return (c->body_mass_kg + 4.0f * c->wheel_mass_kg) * c->gravity_m_s2 * 0.25f;
}

/* The observer of one mode (docs/estimator.md, "Observer"): the model
 * J_m W' = u - d with the disturbance d as a ramp (d' = rate, rate' = 0),
 * measured W; predictor form, all three poles at p = e^{-w dt}. With
 * q = 1 - p the gains are l1 = 3 q, l2 = -J_m q^2 (6 - q) / (2 dt),
 * l3 = -J_m q^3 / dt^2 (pole placement, closed form). Returned per unit
 * inertia (l1, l2 / J_m, l3 / J_m): J_m is the wheel's, or the wheel's and
 * its share of the base's (the rigid-base model). */
static void est_mode_gains(float bw_rad_s, float dt_s, float g[3])
{
    const float q = -expm1f(-bw_rad_s * dt_s);
    g[0] = 3.0f * q;
    g[1] = -q * q * (6.0f - q) / (2.0f * dt_s);
    g[2] = -q * q * q / (dt_s * dt_s);
}

/* The current filter's constants for the tick dt_s (docs/estimator.md,
 * "Current"): the electrical equation L i' = V - R i - Ke W, exact over a
 * tick with V held. State (i, voltage error v_e), filter form: the current
 * follows the model (gain 0 on i: the measurement's noise stays out of it),
 * the innovation corrects v_e. The error poles are then a = e^{-R dt/L}
 * (the winding's own) and p = e^{-w_i dt} when l2 = (1 - p)(p - a) / (p b),
 * b = (1 - a) / R the effect of v_e on the next current (their product is
 * det = a, their sum the trace a + 1 - l2 b). Needs p > a: w_i below R / L;
 * else (or w_i = 0) the filter is off (gain 0) and the measurement is used. */
static void est_current_constants(const agv_estimator_config_t *c, int i, float dt_s,
                                  agv_current_filter_t *k)
{
    *k = (agv_current_filter_t){0.0f, 0.0f, 0.0f, 0.0f};
    const float rr = est_wheel_or(c->wheel_r_ohm[i], c->resistance_ohm);
    const float ll = est_wheel_or(c->wheel_l_h[i], c->inductance_h);
    if (c->variant != AGV_EST_PHYSICAL || !(c->current_bw_rad_s > 0.0f) ||
        !est_positive_finite(rr) || !est_positive_finite(ll)) {
        return;
    }
    const float x = rr * dt_s / ll;
    const float a = expf(-x);
    const float p = expf(-c->current_bw_rad_s * dt_s);
    if (p > a) {
        const float b = -expm1f(-x) / rr;
        k->decay = a;
        k->mean = -expm1f(-x) / x;
        k->gain = (1.0f - p) * (p - a) / (p * b);
        k->conductance = 1.0f / rr;
    }
}

/* Ticks per block for the tick dt_s: as many as come closest to EST_BLOCK_S
 * (at least 1, at most 64). */
static uint16_t est_block_ticks(float dt_s)
{
    const float n = floorf(EST_BLOCK_S / dt_s + 0.5f);
    return (uint16_t)(n < 1.0f ? 1.0f : (n > 64.0f ? 64.0f : n));
}

static float est_mode_bw(const agv_estimator_config_t *c, int m)
{
    return m == 2 ? c->observer_bw_yaw_rad_s : c->observer_bw_rad_s;
}

_Static_assert(AGV_EST_MODES == 4, "est_gains_for() lists the modes");

/* The observer gains of every mode for a block of dt_b, into g; returns g. */
static const float (*est_gains_for(const agv_estimator_config_t *c, float dt_b,
                                   float g[AGV_EST_MODES][3]))[3]
{
    est_mode_gains(est_mode_bw(c, 0), dt_b, g[0]);
    est_mode_gains(est_mode_bw(c, 1), dt_b, g[1]);
    est_mode_gains(est_mode_bw(c, 2), dt_b, g[2]);
    est_mode_gains(est_mode_bw(c, 3), dt_b, g[3]);
    return (const float (*)[3])g;
}

/* The payload filter's configuration from the prior (docs/estimator.md,
 * "Payload"). */
static int est_payload_prepare(agv_estimator_config_t *c, const agv_kinematics_t *kin)
{
    const float m0 = c->body_mass_kg + 4.0f * c->wheel_mass_kg;
    const float a = fabsf(kin->rotation_coeff_m);
    agv_payload_config_t *pl = &c->payload;
    pl->prior[AGV_PL_MASS] = m0;
    pl->prior[AGV_PL_ROLL] = c->rolling_mu * c->gravity_m_s2 * m0;
    pl->prior[AGV_PL_VISC] = c->viscous_nm_s_rad;
    /* Without a configured I_z: the mass at gyration radius (a + b) / sqrt(3). */
    pl->prior[AGV_PL_YAW] = c->yaw_inertia_kg_m2 > 0.0f ? c->yaw_inertia_kg_m2
                                                        : m0 * a * a / 3.0f;
    pl->prior_sigma[AGV_PL_MASS] = EST_MASS_REL_SIGMA * m0;
    /* rho = mu g M: its variance from M's and from mu's. */
    const float sr_m = EST_MASS_REL_SIGMA;
    const float sr_rho = sqrtf(sr_m * sr_m + EST_MU_REL_SIGMA * EST_MU_REL_SIGMA);
    pl->prior_sigma[AGV_PL_ROLL] = sr_rho * pl->prior[AGV_PL_ROLL];
    pl->prior_mass_roll_corr = sr_m / sr_rho;
    pl->prior_sigma[AGV_PL_VISC] = EST_VISC_REL_SIGMA * c->viscous_nm_s_rad;
    pl->prior_sigma[AGV_PL_YAW] = EST_YAW_REL_SIGMA * pl->prior[AGV_PL_YAW];
    pl->wheel_inertia_kg_m2 = c->wheel_inertia_kg_m2;
    pl->wheel_radius_m = c->wheel_radius_m;
    pl->adapt = c->adapt && c->variant == AGV_EST_PHYSICAL;
    return agv_payload_config_init(pl, kin, c->accel_min_m_s2, c->current_sigma_a,
                                   c->torque_const_nm_a, c->standstill_mass_rate_kg);
}

int agv_estimator_config_set_dt(agv_estimator_config_t *c, float dt_s)
{
    if (c == NULL || !est_positive_finite(dt_s)) {
        return -EINVAL;
    }
    c->block_ticks = est_block_ticks(dt_s);
    c->prepared_block_s = (float)c->block_ticks * dt_s;
    if (c->variant == AGV_EST_PHYSICAL) {
        for (int m = 0; m < AGV_EST_MODES; m++) {
            est_mode_gains(est_mode_bw(c, m), c->prepared_block_s, c->gain[m]);
        }
    }
    c->inv_radius_m = 1.0f / c->wheel_radius_m;
    c->cur_any = false;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        c->kt_nm_a[i] = est_wheel_or(c->wheel_kt_nm_a[i], c->torque_const_nm_a);
        est_current_constants(c, i, dt_s, &c->cur[i]);
        c->cur_any = c->cur_any || (c->cur[i].gain > 0.0f);
    }
    c->prepared_dt_s = dt_s;
    return 0;
}

int agv_estimator_config_prepare(agv_estimator_config_t *c, const agv_kinematics_t *kin,
                                 float dt_s)
{
    if (agv_estimator_config_check(c) != 0 || kin == NULL || !est_positive_finite(dt_s)) {
        return -EINVAL;
    }
    /* Modal basis: A's columns (orthogonal for every rectangular layout,
     * agv_kin_init) and the slip direction, each normalised. */
    for (int m = 0; m < AGV_EST_MODES; m++) {
        float nn = 0.0f;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            const float v = m < 3 ? kin->a_rows[i][m] : kin->slip_dir[i];
            nn += v * v;
        }
        if (!(nn > 0.0f)) {
            return -EINVAL;
        }
        const float inv = 1.0f / sqrtf(nn);
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            c->modal[m][i] = (m < 3 ? kin->a_rows[i][m] : kin->slip_dir[i]) * inv;
        }
        if (m < 3) {
            c->inv_col2[m] = 1.0f / nn;
        }
    }
    /* The roller passes force only along its axis (1, h_i) in the body
     * frame, and the floor limits that force to mu N: the traction (its
     * forward component) is at most mu N / |(1, h_i)|. */
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        const float hx = kin->a_rows[i][0];
        const float hy = kin->a_rows[i][1];
        c->grip_per_n[i] = c->wheel_radius_m / sqrtf(hx * hx + hy * hy);
    }
    if (est_payload_prepare(c, kin) != 0) {
        return -EINVAL;
    }
    return agv_estimator_config_set_dt(c, dt_s);
}

/* sgn() of Eq 8 with sgn(0) = 0. */
static float est_sgn(float x)
{
    if (x > 0.0f) {
        return 1.0f;
    }
    if (x < 0.0f) {
        return -1.0f;
    }
    return 0.0f;
}

/* The friction at the configured (prior) levels. */
static agv_friction_t est_prior_friction(const agv_estimator_config_t *c)
{
    agv_friction_t f;
    const float f_c = c->rolling_mu * agv_estimator_wheel_normal_load_n(c) * c->wheel_radius_m;
    if (agv_friction_init(&f, c->viscous_nm_s_rad, f_c, c->static_ratio,
                          c->stribeck_speed_rad_s, c->sign_speed_rad_s) != 0) {
        memset(&f, 0, sizeof f); /* unreachable for a checked config */
    }
    return f;
}

static void est_zero_wheel(agv_wheel_torques_t *out, unsigned i)
{
    out->tau_c_nm[i] = 0.0f;
    out->tau_f_nm[i] = 0.0f;
    out->tau_d_nm[i] = 0.0f;
    out->traction_n[i] = 0.0f;
    out->traction_margin[i] = 1.0f;
}

void agv_estimate_torques(const agv_estimator_config_t *c,
                          const float wheel_rad_s[AGV_WHEEL_COUNT],
                          const float current_a[AGV_WHEEL_COUNT],
                          agv_wheel_torques_t *out)
{
    if (c == NULL || wheel_rad_s == NULL || out == NULL) {
        return;
    }
    const bool paper = (c->variant == AGV_EST_PAPER);
    const float r = c->wheel_radius_m;
    const float normal_n = agv_estimator_wheel_normal_load_n(c);
    /* Eq 7 as printed loads every wheel with the whole weight. */
    const float f_s_n = c->rolling_mu * (c->body_mass_kg + 4.0f * c->wheel_mass_kg) *
                        c->gravity_m_s2;
    /* Largest torque the contact can pass before the wheel spins: the
     * paper variant's mu N r; the physical one's through the roller axis. */
    const float grip_paper_nm = c->traction_mu * normal_n * r;
    agv_friction_t fr;
    memset(&fr, 0, sizeof fr);
    if (!paper) {
        fr = est_prior_friction(c);
    }

    unsigned overdrive = 0u;
    for (unsigned i = 0u; i < AGV_WHEEL_COUNT; ++i) {
        const float w = wheel_rad_s[i];
        const bool valid =
            paper ? isfinite(w)
                  : (current_a != NULL &&
                     agv_finite_probe(w) + agv_finite_probe(current_a[i]) == 0.0f);
        if (!valid) {
            /* A faulted sensor must not spread NaN into the body wrench:
             * this wheel contributes nothing and is not flagged (fault
             * detection belongs to the sensor layer). */
            est_zero_wheel(out, i);
            continue;
        }
        float tau_c;
        float tau_f;
        float tau_m; /* the torque the margin compares with the grip */
        float grip_nm;
        if (paper) {
            tau_c = c->wheel_mass_kg * w * r;  /* Eq 5 as printed [kg m/s] */
            tau_f = f_s_n * est_sgn(w) * r;    /* Eq 8, Eq 6 */
            tau_m = tau_c;
            grip_nm = grip_paper_nm;
        } else {
            tau_c = est_wheel_or(c->wheel_kt_nm_a[i], c->torque_const_nm_a) * current_a[i];
            tau_f = agv_friction_eval(&fr, w, tau_c).torque_nm;
            tau_m = tau_c - tau_f;
            grip_nm = c->traction_mu * normal_n * c->grip_per_n[i];
        }
        out->tau_c_nm[i] = tau_c;
        out->tau_f_nm[i] = tau_f;
        out->tau_d_nm[i] = tau_c - tau_f;      /* Eq 4 */
        out->traction_n[i] = (tau_c - tau_f) / r;
        const float margin = 1.0f - fabsf(tau_m) / grip_nm;
        out->traction_margin[i] = margin;
        if (margin < 0.0f) {
            overdrive |= 1u << (unsigned)i;
        }
    }
    out->overdrive_mask = (uint8_t)overdrive;
}

/* Friction levels and grip from the payload estimate (kept in the state:
 * it changes once per window). */
static void est_apply_payload(agv_estimator_state_t *s, const agv_estimator_config_t *c)
{
    const agv_payload_estimate_t e = agv_payload_estimate(&s->payload, &c->payload);
    s->estimate = e;
    if (agv_friction_init(&s->friction, e.viscous_nm_s_rad,
                          0.25f * e.rolling_force_n * c->wheel_radius_m, c->static_ratio,
                          c->stribeck_speed_rad_s, c->sign_speed_rad_s) != 0) {
        s->friction = est_prior_friction(c);
    }
    /* The modes' inertias: the wheels' J, plus with the rigid-base model
     * the base's share, mu = M r^2 / |a_m|^2 for x and y and I_z r^2 / |a_3|^2
     * for yaw (a_m the column of A: d_m = mu W_m' for a rigid base); the
     * internal mode has no body to move. */
    const float r2 = c->wheel_radius_m * c->wheel_radius_m;
    const float mu[AGV_EST_MODES] = {
        c->rigid_base ? e.mass_kg * r2 * c->inv_col2[0] : 0.0f,
        c->rigid_base ? e.mass_kg * r2 * c->inv_col2[1] : 0.0f,
        c->rigid_base ? e.yaw_inertia_kg_m2 * r2 * c->inv_col2[2] : 0.0f, 0.0f};
#pragma GCC unroll 4
    for (int m = 0; m < AGV_EST_MODES; m++) {
        s->mode_inertia[m] = c->wheel_inertia_kg_m2 + mu[m];
        s->mode_inv_inertia[m] = 1.0f / s->mode_inertia[m];
        s->mode_share[m] = mu[m] * s->mode_inv_inertia[m];
    }
    const float grip_n = c->traction_mu * 0.25f * e.mass_kg * c->gravity_m_s2;
#pragma GCC unroll 4
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        s->inv_grip_nm[i] = 1.0f / (grip_n * c->grip_per_n[i]);
    }
}

/* The current of wheel i over the coming tick (docs/estimator.md,
 * "Current"): the measurement alone, or the filter that predicts it from the
 * last tick's voltage and corrects the voltage error with it; then its mean
 * over the coming tick under the new voltage. */
static float est_current(agv_estimator_state_t *s, const agv_estimator_config_t *c,
                         const agv_current_filter_t *cur, int i, float w, float i_meas,
                         float v_new, bool driving)
{
    if (!(cur->gain > 0.0f)) {
        return i_meas;
    }
    const float emf = est_wheel_or(c->wheel_ke_v_s_rad[i], c->back_emf_v_s_rad) * w;
    float i_now = i_meas;
    if (s->driving_prev) {
        const float i_inf = (s->v_prev[i] + s->v_err[i] - emf) * cur->conductance;
        i_now = i_inf + cur->decay * (s->i_hat[i] - i_inf);
        s->v_err[i] += cur->gain * (i_meas - i_now);
    }
    s->i_hat[i] = i_now;
    s->v_prev[i] = v_new;
    if (!driving) {
        return i_now;
    }
    const float i_inf = (v_new + s->v_err[i] - emf) * cur->conductance;
    return i_inf + cur->mean * (i_now - i_inf);
}

/* One block of the observer (EST_BLOCK_S): friction of the block's mean
 * torque at the present speed, the modal observer over the block, the
 * traction per wheel into s->held, and the payload windows. */
static void est_block(agv_estimator_state_t *s, const agv_estimator_config_t *c,
                      const agv_kinematics_t *kin, float dt_b,
                      const float wheel_rad_s[AGV_WHEEL_COUNT],
                      const float wheel_angle_rad[AGV_WHEEL_COUNT], float theta_rad)
{
    /* A block the gains were not derived for: derive them (slow path). */
    float gain_tmp[AGV_EST_MODES][3];
    const float (*gain)[3] =
        dt_b == c->prepared_block_s ? c->gain : est_gains_for(c, dt_b, gain_tmp);
    const float inv_n = 1.0f / (float)s->block_ticks;
    agv_wheel_torques_t *out = &s->held;
    float drive[AGV_WHEEL_COUNT];
    float w_meas[AGV_WHEEL_COUNT];
    /* Zeroed with stores (an initialiser is a memset call at -Os); the loop
     * below sets every element again. */
#pragma GCC unroll 4
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        drive[i] = 0.0f;
        w_meas[i] = 0.0f;
    }
    bool any_moving = false;
    bool usable = s->faulted == 0u;
    const bool adapt = c->payload.adapt;
    const float w_slow = EST_SLOW_STRIBECK * c->stribeck_speed_rad_s;
#pragma GCC unroll 4
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        if (((s->faulted >> (unsigned)i) & 1u) != 0u) {
            /* A faulted wheel is "as predicted" (no innovation): its drive
             * keeps the modes' disturbance, its speed the observer's. */
            float w_pred = 0.0f;
            float d_prev = 0.0f;
            for (int m = 0; m < AGV_EST_MODES; m++) {
                w_pred += c->modal[m][i] * s->w_hat[m];
                d_prev += c->modal[m][i] * s->d_hat[m];
            }
            drive[i] = d_prev;
            w_meas[i] = w_pred;
            continue; /* adds nothing: the block is not usable */
        }
        /* The block's torque drove the wheel from its speed at the block's
         * first tick (the observer's measurement) over the block; friction
         * at the speed halfway, or, for a slow wheel, at its mean speed
         * over the last EST_SLOW_HIST blocks from the encoder's angle: the
         * speed observer turns each count into a blip of a few hundredths
         * of a rad/s, which would flip the Coulomb sign of a wheel that
         * stands or creeps; the angle over 20 ms resolves 3 mrad/s. */
        float w = 0.5f * (s->w_first[i] + wheel_rad_s[i]);
        if (fabsf(w) < EST_SLOW_BAND_RAD_S && s->hist_full) {
            w = agv_wrap_angle(wheel_angle_rad[i] - s->angle_hist[s->hist_pos][i]) *
                s->inv_hist_s;
        }
        const float u = s->acc_u[i] * inv_n;
        const agv_friction_out_t f = fr_eval(&s->friction, w, u);
        drive[i] = u - f.torque_nm;
        w_meas[i] = s->w_first[i];
        out->tau_c_nm[i] = u;
        out->tau_f_nm[i] = f.torque_nm;
        if (adapt) {
            agv_payload_add(&s->payload, i, f.at_rest ? drive[i] : u, f.coulomb_shape,
                            f.at_rest ? 0.0f : w);
        }
        any_moving = any_moving || !f.at_rest;
        if (!f.at_rest && !(fabsf(w) >= w_slow)) {
            usable = false;
        }
    }

    /* The observer, one mode at a time. A mode with the rigid-base model
     * (inertia J + mu, mu the base's share) reports the traction as
     * kappa u + (1 - kappa) d_hat, kappa = mu / (J + mu): what the base's
     * inertia takes of the drive now, and the disturbance the model misses. */
    float d_mode[AGV_EST_MODES];
#pragma GCC unroll 4
    for (int m = 0; m < AGV_EST_MODES; m++) {
        const float *t = c->modal[m];
        const float um = t[0] * drive[0] + t[1] * drive[1] + t[2] * drive[2] + t[3] * drive[3];
        const float wm = t[0] * w_meas[0] + t[1] * w_meas[1] + t[2] * w_meas[2] +
                         t[3] * w_meas[3];
        const float jm = s->mode_inertia[m];
        const float h = dt_b * s->mode_inv_inertia[m];
        const float e = wm - s->w_hat[m];
        const float d = s->d_hat[m];
        const float rt = s->r_hat[m];
        s->w_hat[m] += h * (um - d - 0.5f * dt_b * rt) + gain[m][0] * e;
        s->d_hat[m] = d + dt_b * rt + jm * gain[m][1] * e;
        s->r_hat[m] = rt + jm * gain[m][2] * e;
        d_mode[m] = s->mode_share[m] * um + (1.0f - s->mode_share[m]) * s->d_hat[m];
    }

    /* Back to the wheels: traction torque, force and margin. */
    unsigned overdrive = 0u;
#pragma GCC unroll 4
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        if (((s->faulted >> (unsigned)i) & 1u) != 0u) {
            est_zero_wheel(out, (unsigned)i);
            continue;
        }
        const float d = c->modal[0][i] * d_mode[0] + c->modal[1][i] * d_mode[1] +
                        c->modal[2][i] * d_mode[2] + c->modal[3][i] * d_mode[3];
        out->tau_d_nm[i] = d;
        out->traction_n[i] = d * c->inv_radius_m;
        const float margin = 1.0f - fabsf(d) * s->inv_grip_nm[i];
        out->traction_margin[i] = margin;
        if (margin < 0.0f) {
            overdrive |= 1u << (unsigned)i;
        }
    }
    out->overdrive_mask = (uint8_t)overdrive;

    /* The rest of the payload tick on a tick without a block (est_payload_work()). */
    s->pl_due = true;
    s->pl_theta_rad = theta_rad;
    s->pl_dt_s = dt_b;
    s->pl_moving = any_moving;
    s->pl_usable = usable;
    if (adapt) {
        /* A window that closes then: its means and forces now (this tick's
         * angles and heading), its rows then. */
        agv_payload_prepare_close(&s->payload, &c->payload, kin, dt_b, wheel_angle_rad,
                                  theta_rad, usable);
    }
    /* The angle history of the slow-wheel speed. */
    memcpy(s->angle_hist[s->hist_pos], wheel_angle_rad, sizeof s->angle_hist[0]);
    s->hist_pos = (uint8_t)((s->hist_pos + 1u) % EST_SLOW_HIST);
    if (s->hist_pos == 0u) {
        s->hist_full = true;
    }
    s->inv_hist_s = 1.0f / ((float)EST_SLOW_HIST * dt_b);
}

/* The angles of the last block's end (est_block() keeps them in angle_hist). */
static const float *est_last_angles(const agv_estimator_state_t *s)
{
    return s->angle_hist[(s->hist_pos + (EST_SLOW_HIST - 1u)) % EST_SLOW_HIST];
}

/* On a block's first tick (the tick after a block): the rest of the last
 * block's payload tick; a window that closes there updates the estimate,
 * which the next block works with; otherwise one piece of the last close's
 * remaining work (agv_payload_settle_step()). The other ticks do none of
 * it. */
static void est_payload_work(agv_estimator_state_t *s, const agv_estimator_config_t *c,
                             const agv_kinematics_t *kin)
{
    bool updated = false;
    if (s->pl_due) {
        s->pl_due = false;
        updated = agv_payload_tick_added(&s->payload, &c->payload, kin, s->pl_dt_s,
                                         est_last_angles(s), s->pl_theta_rad, s->pl_moving,
                                         s->pl_usable);
    }
    if (updated) {
        est_apply_payload(s, c);
    } else {
        if (s->payload.settle != 0u) {
            (void)agv_payload_settle_step(&s->payload);
        }
    }
}

void agv_estimator_step(agv_estimator_state_t *s, const agv_estimator_config_t *c,
                        const agv_kinematics_t *kin, float dt_s,
                        const float wheel_rad_s[AGV_WHEEL_COUNT],
                        const float current_a[AGV_WHEEL_COUNT],
                        const float voltage_v[AGV_WHEEL_COUNT], bool driving,
                        const float wheel_angle_rad[AGV_WHEEL_COUNT], float theta_rad,
                        agv_wheel_torques_t *out, agv_payload_estimate_t *payload)
{
    if (c->variant != AGV_EST_PHYSICAL) {
        agv_estimate_torques(c, wheel_rad_s, current_a, out);
        *payload = agv_payload_estimate(&s->payload, &c->payload);
        return;
    }
    if (!s->ready) {
        agv_payload_reset(&s->payload, &c->payload);
        est_apply_payload(s, c);
        for (unsigned i = 0u; i < AGV_WHEEL_COUNT; i++) {
            est_zero_wheel(&s->held, i);
        }
        s->held.overdrive_mask = 0u;
        s->ready = true;
    }
    agv_current_filter_t cur_tmp[AGV_WHEEL_COUNT];
    const agv_current_filter_t *cur = c->cur;
    /* false: every wheel's filter is off (est_current() is the measurement). */
    bool cur_any = c->cur_any;
    if (dt_s != c->prepared_dt_s) {
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            est_current_constants(c, i, dt_s, &cur_tmp[i]); /* slow path, as the gains */
        }
        cur = cur_tmp;
        cur_any = true; /* est_current() checks each */
    }
    if (s->block_ticks == 0u) {
        /* A block starts: as many ticks as come closest to EST_BLOCK_S. */
        s->block_ticks = dt_s == c->prepared_dt_s ? c->block_ticks : est_block_ticks(dt_s);
        s->block_count = 0u;
        s->faulted = 0u;
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            s->acc_u[i] = 0.0f; /* stores, not a memset call */
        }
        /* The last block's payload work (before this block's sums). */
        est_payload_work(s, c, kin);
    }
    /* Every tick: the current filter and the block's sum of motor torque.
     * A wheel whose speed or current is not finite reports zero at once and
     * is left out of the block (agv_estimate_torques' rule). */
    unsigned bad = 0u; /* the wheels with a non-finite input on this tick */
    if (agv_finite_probe(wheel_rad_s[0]) + agv_finite_probe(current_a[0]) +
        agv_finite_probe(wheel_rad_s[1]) + agv_finite_probe(current_a[1]) +
        agv_finite_probe(wheel_rad_s[2]) + agv_finite_probe(current_a[2]) +
        agv_finite_probe(wheel_rad_s[3]) + agv_finite_probe(current_a[3]) != 0.0f) {
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            if (agv_finite_probe(wheel_rad_s[i]) + agv_finite_probe(current_a[i]) != 0.0f) {
                bad |= 1u << (unsigned)i;
                est_zero_wheel(&s->held, (unsigned)i);
            }
        }
        s->faulted |= (uint8_t)bad;
        s->held.overdrive_mask &= (uint8_t)~bad;
    }
    /* The speeds at the block's first tick (a faulted wheel's is not read). */
    if (s->block_count == 0u) {
#pragma GCC unroll 4
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            s->w_first[i] = wheel_rad_s[i];
        }
    }
    if ((bad == 0u) && !cur_any) {
        /* The common case: every input finite, no current filter. */
#pragma GCC unroll 4
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            s->acc_u[i] += c->kt_nm_a[i] * current_a[i];
        }
    } else {
#pragma GCC unroll 4
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            if (((bad >> (unsigned)i) & 1u) != 0u) {
                continue;
            }
            const float i_a = cur_any ? est_current(s, c, &cur[i], i, wheel_rad_s[i],
                                                    current_a[i], voltage_v[i], driving)
                                      : current_a[i];
            s->acc_u[i] += c->kt_nm_a[i] * i_a;
        }
    }
    s->driving_prev = driving;
    if (++s->block_count >= s->block_ticks) {
        est_block(s, c, kin, (float)s->block_ticks * dt_s, wheel_rad_s, wheel_angle_rad, theta_rad);
        s->block_ticks = 0u;
    }
    /* Field by field: the struct assignment is a memcpy call. */
#pragma GCC unroll 4
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        out->tau_c_nm[i] = s->held.tau_c_nm[i];
        out->tau_f_nm[i] = s->held.tau_f_nm[i];
        out->tau_d_nm[i] = s->held.tau_d_nm[i];
        out->traction_n[i] = s->held.traction_n[i];
        out->traction_margin[i] = s->held.traction_margin[i];
    }
    out->overdrive_mask = s->held.overdrive_mask;
    *payload = s->estimate;
}

agv_body_force_t agv_body_force_trig(const agv_kinematics_t *kin, float cos_theta,
                                     float sin_theta, const float tau_nm[AGV_WHEEL_COUNT])
{
    agv_body_force_t f = {0.0f, 0.0f, 0.0f};
    if (kin == NULL || tau_nm == NULL) {
        return f;
    }
    /* Body-frame wrench (1/r) A^T tau; then F = R(theta)^T of it, since
     * J = A R(theta) gives J^T tau = R^T (A^T tau). */
    float bx = 0.0f;
    float by = 0.0f;
    float bz = 0.0f;
#pragma GCC unroll 4
    for (unsigned i = 0u; i < AGV_WHEEL_COUNT; ++i) {
        bx += kin->a_rows[i][0] * tau_nm[i];
        by += kin->a_rows[i][1] * tau_nm[i];
        bz += kin->a_rows[i][2] * tau_nm[i];
    }
    const float inv_r = 1.0f / kin->wheel_radius_m;
    bx *= inv_r;
    by *= inv_r;
    bz *= inv_r;
    const float c = cos_theta;
    const float s = sin_theta;
    f.fx_n = c * bx - s * by;
    f.fy_n = s * bx + c * by;
    f.mz_nm = bz;
    return f;
}

agv_body_force_t agv_body_force(const agv_kinematics_t *kin, float theta_rad,
                                const float tau_nm[AGV_WHEEL_COUNT])
{
    return agv_body_force_trig(kin, cosf(theta_rad), sinf(theta_rad), tau_nm);
}
