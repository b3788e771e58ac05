/*
 * Online payload and friction estimation (see agv/payload.h and
 * docs/estimator.md, "Payload").
 *
 * The parameters are kept scaled to their prior (x = theta / prior), so the
 * covariance is of order one whatever the units; the regressors are scaled
 * to match (h_s = h * prior). Each window gives three scalar rows, taken
 * one after the other (the rows' noises are independent: they come from
 * orthogonal combinations of the four current sensors).
 */
#include "agv/payload.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "agv/inline_util.h"
#include "payload_inline.h"

/* Window length (as many ticks as come closest): long enough that the current noise of one window is far
 * below the momentum change of a normal acceleration, short enough that
 * the heading barely turns within it (the window rotates by its mid
 * heading). */
#define PL_WINDOW_S 0.05f

/* Relative model error of each row (friction shape, tick alignment of
 * torque and speed): 2 % of the row's value, as a 1-sigma noise. */
#define PL_MODEL_REL 0.02f

/* Noise of a window's mean velocity from the wheels: the encoder's count
 * (1 count at each end of the window) and, larger, the wheels' own dither
 * against the body through the contact's slip (0.1 to 0.4 mm/s per 20 ms
 * window in the simulated runs). 1-sigma, per window mean. */
#define PL_VEL_SIGMA_M_S 2e-4f

/* Friction drifts (temperature, wear): 0.1 % of the prior per second,
 * 1-sigma, added while the base moves. */
#define PL_FRICTION_DRIFT_PER_S 0.001f

/* The scaled covariance never grows beyond 4 times the prior's variance
 * (a long standstill) and never falls below (1e-4)^2 (float roundoff of a
 * filter that has seen very many windows). */
#define PL_P_CAP 4.0f
#define PL_P_FLOOR 1e-8f

/* agv_payload_state_t.settle: the work agv_payload_settle() has left. */
#define PL_SETTLE_CROSS 0x01u /* condition P's off-diagonal terms */
#define PL_SETTLE_TRIG  0x04u /* cos and sin of the open window's theta0 */
#define PL_SETTLE_ROW   0x08u /* the last row's off-diagonal update (pl_row(), defer) */

/* Lower bounds of the scaled estimates: a mass or inertia of 5 % of the
 * prior at least, friction never negative. */
#define PL_X_MIN_MASS 0.05f

static bool pl_positive(float x) { return isfinite(x) && x > 0.0f; }
static bool pl_nonneg(float x) { return isfinite(x) && x >= 0.0f; }

/* The prior's scaled standard deviation of parameter j. */
static float pl_rel_sigma(const agv_payload_config_t *c, int j)
{
    return c->prior[j] > 0.0f ? c->prior_sigma[j] / c->prior[j] : 0.0f;
}

int agv_payload_config_init(agv_payload_config_t *c, const agv_kinematics_t *kin,
                            float accel_min_m_s2, float current_sigma_a,
                            float torque_const_nm_a, float standstill_mass_rate_kg)
{
    if (c == NULL || kin == NULL || !pl_positive(accel_min_m_s2) ||
        !pl_nonneg(current_sigma_a) || !pl_nonneg(torque_const_nm_a) ||
        !pl_nonneg(standstill_mass_rate_kg) || !pl_positive(c->wheel_radius_m) ||
        !pl_nonneg(c->wheel_inertia_kg_m2) ||
        !(isfinite(c->prior_mass_roll_corr) && fabsf(c->prior_mass_roll_corr) < 1.0f)) {
        return -EINVAL;
    }
    for (int j = 0; j < AGV_PAYLOAD_NP; j++) {
        /* rho and b may have a zero prior only if their sigma is zero too
         * (then they stay zero); M and I_z need a positive prior. */
        const bool need_positive = (j == AGV_PL_MASS || j == AGV_PL_YAW);
        if (need_positive ? !pl_positive(c->prior[j]) : !pl_nonneg(c->prior[j])) {
            return -EINVAL;
        }
        if (!pl_nonneg(c->prior_sigma[j])) {
            return -EINVAL;
        }
    }
    c->window_s = PL_WINDOW_S;
    c->accel_min_m_s2 = accel_min_m_s2;
    /* The same rim acceleration in yaw: a / |c| (c the lever of Eq 1). */
    c->alpha_min_rad_s2 = accel_min_m_s2 / fabsf(kin->rotation_coeff_m);
    /* Current noise through (1/r) A^T, per tick: column norms of A (2 and
     * 2|c| for the paper layout). */
    float col2[3] = {0.0f, 0.0f, 0.0f};
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        for (int m = 0; m < 3; m++) {
            col2[m] += kin->a_rows[i][m] * kin->a_rows[i][m];
        }
    }
    const float tau_var = torque_const_nm_a * current_sigma_a * torque_const_nm_a *
                          current_sigma_a / (c->wheel_radius_m * c->wheel_radius_m);
    c->force_var_xy = tau_var * agv_max_nn(col2[0], col2[1]);
    c->force_var_yaw = tau_var * col2[2];
    c->model_rel = PL_MODEL_REL;
    c->vel_sigma_m_s = PL_VEL_SIGMA_M_S;
    c->yaw_rate_sigma_rad_s = PL_VEL_SIGMA_M_S / fabsf(kin->rotation_coeff_m);
    const float q_mass = standstill_mass_rate_kg * standstill_mass_rate_kg /
                         (c->prior[AGV_PL_MASS] * c->prior[AGV_PL_MASS]);
    const float q_drift = PL_FRICTION_DRIFT_PER_S * PL_FRICTION_DRIFT_PER_S;
    c->q_stand[AGV_PL_MASS] = q_mass;
    c->q_stand[AGV_PL_ROLL] = q_mass; /* rho = mu g M moves with M */
    c->q_stand[AGV_PL_VISC] = 0.0f;
    c->q_stand[AGV_PL_YAW] = q_mass;  /* the same relative change */
    c->q_move[AGV_PL_MASS] = 0.0f;
    c->q_move[AGV_PL_ROLL] = q_drift;
    c->q_move[AGV_PL_VISC] = q_drift;
    c->q_move[AGV_PL_YAW] = 0.0f;
    return 0;
}

void agv_payload_reset(agv_payload_state_t *s, const agv_payload_config_t *c)
{
    memset(s, 0, sizeof *s);
    for (int j = 0; j < AGV_PAYLOAD_NP; j++) {
        const float sj = pl_rel_sigma(c, j);
        s->x[j] = 1.0f;
        s->p[j][j] = sj * sj;
    }
    const float cross = c->prior_mass_roll_corr * pl_rel_sigma(c, AGV_PL_MASS) *
                        pl_rel_sigma(c, AGV_PL_ROLL);
    s->p[AGV_PL_MASS][AGV_PL_ROLL] = cross;
    s->p[AGV_PL_ROLL][AGV_PL_MASS] = cross;
    s->ready = true;
    s->flags = c->adapt ? AGV_PAYLOAD_ADAPTING : 0u;
}

/* Process noise; the standstill noise of M and rho is fully correlated (a
 * load changes both by the same share). Capped at PL_P_CAP times the prior
 * variance (but at least the variance the noise itself would give). rs: the
 * prior's scaled sigmas (pl_rel_sigma()). */
static void pl_add_noise(agv_payload_state_t *s, const agv_payload_config_t *c,
                         const float rs[AGV_PAYLOAD_NP], bool standstill, float t_s)
{
    const float *q = standstill ? c->q_stand : c->q_move;
#pragma GCC unroll 4
    for (int j = 0; j < AGV_PAYLOAD_NP; j++) {
        const float sj = rs[j];
        const float qj = q[j] * t_s;
        const float cap = agv_max_nn(PL_P_CAP * sj * sj, qj);
        s->p[j][j] = agv_min_nn(s->p[j][j] + qj, cap);
    }
    if (standstill) {
        /* q_stand of M and rho are equal: the cross term is the same. */
        s->p[AGV_PL_MASS][AGV_PL_ROLL] += c->q_stand[AGV_PL_MASS] * t_s;
        s->p[AGV_PL_ROLL][AGV_PL_MASS] = s->p[AGV_PL_MASS][AGV_PL_ROLL];
    }
}

/* Keeps P a covariance in float: symmetric, diagonal within [floor, cap],
 * every correlation below 1 in magnitude. In two parts: the diagonal (what
 * the estimate reports) when the window closes, the off-diagonal terms
 * (pl_condition_cross(), read only by the next window's update) by
 * agv_payload_settle(). */
static void pl_condition_diag(agv_payload_state_t *s, const float rs[AGV_PAYLOAD_NP])
{
#pragma GCC unroll 4
    for (int j = 0; j < AGV_PAYLOAD_NP; j++) {
        const float sj = rs[j];
        const float cap = agv_max_nn(PL_P_CAP * sj * sj, PL_P_FLOOR);
        const float pj = s->p[j][j];
        s->p[j][j] = !(pj > PL_P_FLOOR) ? (sj > 0.0f ? PL_P_FLOOR : 0.0f)
                                        : agv_min_nn(pj, cap);
    }
}

static void pl_condition_cross(agv_payload_state_t *s)
{
#pragma GCC unroll 4
    for (int j = 0; j < AGV_PAYLOAD_NP; j++) {
#pragma GCC unroll 4
        for (int k = j + 1; k < AGV_PAYLOAD_NP; k++) {
            const float lim = 0.999f * sqrtf(s->p[j][j] * s->p[k][k]);
            float v = 0.5f * (s->p[j][k] + s->p[k][j]);
            v = v > lim ? lim : (v < -lim ? -lim : v);
            if (!(v == v)) {
                v = 0.0f;
            }
            s->p[j][k] = v;
            s->p[k][j] = v;
        }
    }
}

/* One term of the Joseph-form covariance update of a row (pl_row()):
 * P_jk - K_j (Ph)_k - (Ph)_j K_k + s K_j K_k. */
AGV_ALWAYS_INLINE float pl_cov_term(float p_jk, float kg_j, float ph_j, float kg_k, float ph_k,
                                    float sv)
{
    return p_jk + ((((-kg_j) * ph_k) - (ph_j * kg_k)) + ((sv * kg_j) * kg_k));
}

/* The off-diagonal terms of a row's covariance update (pl_row(), defer). */
static void pl_cov_cross(agv_payload_state_t *s, const float kg[AGV_PAYLOAD_NP],
                         const float ph[AGV_PAYLOAD_NP], float sv)
{
#pragma GCC unroll 4
    for (int j = 0; j < AGV_PAYLOAD_NP; j++) {
#pragma GCC unroll 4
        for (int k = 0; k < AGV_PAYLOAD_NP; k++) {
            if (k != j) {
                s->p[j][k] = pl_cov_term(s->p[j][k], kg[j], ph[j], kg[k], ph[k], sv);
            }
        }
    }
}

/* One scalar row y = h . x + noise (scaled h). Parameters with their bit
 * set in `consider` keep their value (zero gain); the covariance update is
 * the Joseph form, right for any gain. With defer (the window's last row):
 * x and P's diagonal (what the estimate reports) now, the off-diagonal
 * terms by agv_payload_settle(), the gains, P h and its variance kept in
 * s->work until then. */
static void pl_row(agv_payload_state_t *s, const float h[AGV_PAYLOAD_NP], float y, float var,
                   unsigned consider, bool defer)
{
    float ph[AGV_PAYLOAD_NP];
    float innov = y;
    float sv = var;
#pragma GCC unroll 4
    for (int j = 0; j < AGV_PAYLOAD_NP; j++) {
        innov -= h[j] * s->x[j];
        float acc = 0.0f;
#pragma GCC unroll 4
        for (int k = 0; k < AGV_PAYLOAD_NP; k++) {
            acc += s->p[j][k] * h[k];
        }
        ph[j] = acc;
        sv += h[j] * acc;
    }
    if (!(sv > 0.0f) || !isfinite(innov)) {
        return;
    }
    const float inv = 1.0f / sv;
    float kg[AGV_PAYLOAD_NP];
#pragma GCC unroll 4
    for (int j = 0; j < AGV_PAYLOAD_NP; j++) {
        kg[j] = ((consider >> (unsigned)j) & 1u) != 0u ? 0.0f : ph[j] * inv;
        s->x[j] += kg[j] * innov;
    }
    if (defer) {
#pragma GCC unroll 4
        for (int j = 0; j < AGV_PAYLOAD_NP; j++) {
            s->p[j][j] = pl_cov_term(s->p[j][j], kg[j], ph[j], kg[j], ph[j], sv);
            s->work[j] = kg[j];
            s->work[AGV_PAYLOAD_NP + j] = ph[j];
        }
        s->work[2 * AGV_PAYLOAD_NP] = sv;
        s->settle |= PL_SETTLE_ROW;
    } else {
#pragma GCC unroll 4
        for (int j = 0; j < AGV_PAYLOAD_NP; j++) {
#pragma GCC unroll 4
            for (int k = 0; k < AGV_PAYLOAD_NP; k++) {
                s->p[j][k] = pl_cov_term(s->p[j][k], kg[j], ph[j], kg[k], ph[k], sv);
            }
        }
    }
}

/* The open window's sums back to zero. */
static void pl_zero_sums(agv_payload_state_t *s)
{
#pragma GCC unroll 4
    for (int q = 0; q < 3; q++) {
#pragma GCC unroll 4
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            s->s0[q][i] = 0.0f; /* stores, not memset calls */
            s->s1[q][i] = 0.0f;
        }
    }
}

/* Opens a window at these angles and heading, its sums zeroed; the
 * heading's cosine and sine by agv_payload_settle() (before the window's
 * close at the latest). */
static void pl_open(agv_payload_state_t *s, const float angle[AGV_WHEEL_COUNT], float theta)
{
    pl_zero_sums(s);
    s->close_ready = false;
    s->settle |= PL_SETTLE_TRIG;
    memcpy(s->angle0, angle, sizeof s->angle0);
    s->theta0 = theta;
    s->ticks = 0u;
    s->elapsed_s = 0.0f;
    s->moving = false;
    s->window_open = true;
}

bool agv_payload_settle_step(agv_payload_state_t *s)
{
    const unsigned pending = s->settle;
    if ((pending & (PL_SETTLE_ROW | PL_SETTLE_CROSS)) != 0u) {
        s->settle = (uint8_t)(pending & ~(PL_SETTLE_ROW | PL_SETTLE_CROSS));
        if ((pending & PL_SETTLE_ROW) != 0u) {
            pl_cov_cross(s, s->work, &s->work[AGV_PAYLOAD_NP], s->work[2 * AGV_PAYLOAD_NP]);
        }
        if ((pending & PL_SETTLE_CROSS) != 0u) {
            pl_condition_cross(s);
        }
    } else if ((pending & PL_SETTLE_TRIG) != 0u) {
        s->settle = (uint8_t)(pending & ~PL_SETTLE_TRIG);
        s->cos_theta0 = cosf(s->theta0);
        s->sin_theta0 = sinf(s->theta0);
    } else {
        s->settle = 0u;
    }
    return s->settle != 0u;
}

void agv_payload_settle(agv_payload_state_t *s)
{
    if (agv_payload_settle_step(s)) {
        (void)agv_payload_settle_step(s);
    }
}


/* A window's sum weighted by each tick's place, sum_j ((j - 1/2) / n) v_j dt,
 * from its plain sum s0 and its tick-indexed sum s1: ((n + 1/2) s0 - s1)
 * dt / n, with nh = n + 1/2 and wdt = dt / n. */
AGV_ALWAYS_INLINE float pl_weighted_sum(float s0, float s1, float nh, float wdt)
{
    return ((nh * s0) - s1) * wdt;
}

/* A closing window's mean wheel speeds and velocity (world X, Y, yaw rate)
 * over its n ticks. */
static void pl_means(const agv_payload_state_t *s, const agv_kinematics_t *kin, float n,
                     float dt_s, const float angle[AGV_WHEEL_COUNT], float theta,
                     float wbar[AGV_WHEEL_COUNT], float v[3])
{
    const float t_win = n * dt_s;
    const float inv_t = 1.0f / t_win;
#pragma GCC unroll 4
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        wbar[i] = agv_wrap_angle(angle[i] - s->angle0[i]) * inv_t;
    }
    const agv_twist_t tb = agv_kin_forward(kin, wbar);
    const float mid = s->theta0 + 0.5f * agv_wrap_angle(theta - s->theta0);
    const float cm = cosf(mid);
    const float sm = sinf(mid);
    v[0] = (cm * tb.vx_m_s) - (sm * tb.vy_m_s);
    v[1] = (sm * tb.vx_m_s) + (cm * tb.vy_m_s);
    v[2] = tb.wz_rad_s;
}

/* The forces between the two window means (a window that has a previous
 * one), body frame: the previous window's weighted sum and the complement
 * of this one's; this one's weighted sums and means become the previous
 * ones. `last` is the tick's plain sums when its running sums are not made
 * yet (agv_payload_prepare_close()): s1 + s0 then, as the tick makes it. */
static void pl_forces(agv_payload_state_t *s, const agv_payload_config_t *c,
                      const agv_kinematics_t *kin, float n, float dt_s,
                      const float wbar[AGV_WHEEL_COUNT], bool last, float yb[3], float fr[3],
                      float fb[3])
{
    const float nh = n + 0.5f;
    const float wdt = dt_s / n;
    const float inv_r = 1.0f / c->wheel_radius_m;
    const float jw = c->wheel_inertia_kg_m2;
#pragma GCC unroll 3
    for (int m = 0; m < 3; m++) {
        yb[m] = 0.0f;
        fr[m] = 0.0f;
        fb[m] = 0.0f;
    }
#pragma GCC unroll 4
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        float s0c[3];
        float s1c[3];
#pragma GCC unroll 3
        for (int q = 0; q < 3; q++) {
            const float plain = s->s0[q][i];
            const float run = last ? (s->s1[q][i] + plain) : s->s1[q][i];
            s1c[q] = pl_weighted_sum(plain, run, nh, wdt);
            s0c[q] = plain * dt_s;
        }
        const float yi = (s->prev_s1[0][i] + s0c[0] - s1c[0] -
                          jw * (wbar[i] - s->prev_wbar[i])) * inv_r;
        const float ri = 0.25f * (s->prev_s1[1][i] + s0c[1] - s1c[1]);
        const float bi = (s->prev_s1[2][i] + s0c[2] - s1c[2]) * inv_r;
        s->prev_s1[0][i] = s1c[0];
        s->prev_s1[1][i] = s1c[1];
        s->prev_s1[2][i] = s1c[2];
        s->prev_wbar[i] = wbar[i];
        const float *a = kin->a_rows[i];
#pragma GCC unroll 3
        for (int m = 0; m < 3; m++) {
            yb[m] += a[m] * yi;
            fr[m] += a[m] * ri;
            fb[m] += a[m] * bi;
        }
    }
}

static void pl_rows(agv_payload_state_t *s, const agv_payload_config_t *c, float n, float dt_s,
                    const float v[3], const float yb[3], const float fr[3], const float fb[3]);

/* Closes a window: its mean wheel speeds and velocity; with the previous
 * window, the three rows of the momentum balance between the two means
 * (their first part from agv_payload_prepare_close(), if it ran). Leaves
 * the rest to agv_payload_settle() (the settle bits). */
static bool pl_close(agv_payload_state_t *s, const agv_payload_config_t *c,
                     const agv_kinematics_t *kin, float dt_s,
                     const float angle[AGV_WHEEL_COUNT], float theta)
{
    const float n = (float)s->ticks;
    float v[3] = {0.0f, 0.0f, 0.0f};
    float yb[3] = {0.0f, 0.0f, 0.0f};
    float fr[3] = {0.0f, 0.0f, 0.0f};
    float fb[3] = {0.0f, 0.0f, 0.0f};
    const bool prepared = s->close_ready && s->have_prev;
    const bool updated = s->have_prev;
    s->close_ready = false;
    float wbar[AGV_WHEEL_COUNT] = {0.0f, 0.0f, 0.0f, 0.0f};
    if (prepared) {
#pragma GCC unroll 3
        for (int m = 0; m < 3; m++) {
            v[m] = s->work[m];
            yb[m] = s->work[3 + m];
            fr[m] = s->work[6 + m];
            fb[m] = s->work[9 + m];
        }
    } else {
        pl_means(s, kin, n, dt_s, angle, theta, wbar, v);
    }
    if (!s->have_prev) {
        const float nh = n + 0.5f;
        const float wdt = dt_s / n;
        for (int q = 0; q < 3; q++) {
            for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
                s->prev_s1[q][i] = pl_weighted_sum(s->s0[q][i], s->s1[q][i], nh, wdt);
            }
        }
        memcpy(s->prev_wbar, wbar, sizeof s->prev_wbar);
        memcpy(s->prev_v, v, sizeof s->prev_v);
        s->prev_moving = s->moving;
        s->have_prev = true;
    } else {
        if (!prepared) {
            pl_forces(s, c, kin, n, dt_s, wbar, false, yb, fr, fb);
        }
        pl_rows(s, c, n, dt_s, v, yb, fr, fb);
        s->settle |= PL_SETTLE_CROSS;
    }
    return updated;
}

/* The rows of a window that has a previous one (pl_close()). */
static void pl_rows(agv_payload_state_t *s, const agv_payload_config_t *c, float n, float dt_s,
                    const float v[3], const float yb[3], const float fr[3], const float fb[3])
{
    const float t_win = n * dt_s;
    /* Body to world by the heading between the two means. */
    const float cb = s->cos_theta0;
    const float sb = s->sin_theta0;
    const float yw[2] = {cb * yb[0] - sb * yb[1], sb * yb[0] + cb * yb[1]};
    const float rw[2] = {cb * fr[0] - sb * fr[1], sb * fr[0] + cb * fr[1]};
    const float bw[2] = {cb * fb[0] - sb * fb[1], sb * fb[0] + cb * fb[1]};
    const float dv[2] = {v[0] - s->prev_v[0], v[1] - s->prev_v[1]};
    const float dw = v[2] - s->prev_v[2];
    float rs[AGV_PAYLOAD_NP];
#pragma GCC unroll 4
    for (int j = 0; j < AGV_PAYLOAD_NP; j++) {
        rs[j] = pl_rel_sigma(c, j);
    }
    if (!s->moving && !s->prev_moving) {
        pl_add_noise(s, c, rs, true, t_win);
        s->flags = AGV_PAYLOAD_STANDSTILL | AGV_PAYLOAD_ADAPTING;
    } else {
        pl_add_noise(s, c, rs, false, t_win);
        const float dv_min = c->accel_min_m_s2 * t_win;
        const bool mass_exc = dv[0] * dv[0] + dv[1] * dv[1] >= dv_min * dv_min;
        const bool yaw_exc = fabsf(dw) >= c->alpha_min_rad_s2 * t_win;
        const float var_xy = n * dt_s * dt_s * c->force_var_xy;
        const float var_yaw = n * dt_s * dt_s * c->force_var_yaw;
        unsigned consider = 0u;
        if (!mass_exc) {
            consider |= 1u << (unsigned)AGV_PL_MASS;
        }
        if (!yaw_exc) {
            consider |= 1u << (unsigned)AGV_PL_YAW;
        }
        const float *pr = c->prior;
        /* Row noise: the currents, the two window means' velocity
         * noise times the present mass (inertia), the model error. */
        const float mv = s->x[AGV_PL_MASS] * pr[AGV_PL_MASS] * c->vel_sigma_m_s;
#pragma GCC unroll 2
        for (int a = 0; a < 2; a++) {
            const float h[AGV_PAYLOAD_NP] = {dv[a] * pr[AGV_PL_MASS], rw[a] * pr[AGV_PL_ROLL],
                                             bw[a] * pr[AGV_PL_VISC], 0.0f};
            const float e = c->model_rel * yw[a];
            pl_row(s, h, yw[a], var_xy + 2.0f * mv * mv + e * e, consider, false);
        }
        const float hy[AGV_PAYLOAD_NP] = {0.0f, fr[2] * pr[AGV_PL_ROLL],
                                          fb[2] * pr[AGV_PL_VISC], dw * pr[AGV_PL_YAW]};
        const float iw = s->x[AGV_PL_YAW] * pr[AGV_PL_YAW] * c->yaw_rate_sigma_rad_s;
        const float ey = c->model_rel * yb[2];
        pl_row(s, hy, yb[2], var_yaw + 2.0f * iw * iw + ey * ey, consider, true);
        s->x[AGV_PL_MASS] = agv_fmaxf(s->x[AGV_PL_MASS], PL_X_MIN_MASS);
        s->x[AGV_PL_YAW] = agv_fmaxf(s->x[AGV_PL_YAW], PL_X_MIN_MASS);
        s->x[AGV_PL_ROLL] = agv_fmaxf(s->x[AGV_PL_ROLL], 0.0f);
        s->x[AGV_PL_VISC] = agv_fmaxf(s->x[AGV_PL_VISC], 0.0f);
        s->flags = (uint8_t)(AGV_PAYLOAD_ADAPTING | (mass_exc ? AGV_PAYLOAD_MASS_EXCITED : 0u) |
                             (yaw_exc ? AGV_PAYLOAD_YAW_EXCITED : 0u));
    }
    pl_condition_diag(s, rs);
    memcpy(s->prev_v, v, sizeof s->prev_v);
    s->prev_moving = s->moving;
}

bool agv_payload_tick_added(agv_payload_state_t *s, const agv_payload_config_t *c,
                            const agv_kinematics_t *kin, float dt_s,
                            const float wheel_angle_rad[AGV_WHEEL_COUNT], float theta_rad,
                            bool any_moving, bool usable)
{
    if (!s->ready) {
        agv_payload_reset(s, c);
    }
    if (!c->adapt) {
        /* Estimation off (a live parameter): the windows start again when
         * it comes back. The open window may hold a block's sums without
         * their tick (turned off between the block and this call), or
         * agv_payload_prepare_close()'s part of a close; and a window
         * spanning the time off would not be the mean it stands for. */
        s->close_ready = false;
        s->window_open = false;
        s->have_prev = false;
        return false;
    }
    /* The caller passes finite torques for usable ticks; the angles and
     * the heading come from the encoders and odometry, finite by
     * construction, but a NaN there would poison the estimate for good. */
    if (!usable || agv_finite_probe(theta_rad) + agv_finite_probe(wheel_angle_rad[0]) +
                           agv_finite_probe(wheel_angle_rad[1]) +
                           agv_finite_probe(wheel_angle_rad[2]) +
                           agv_finite_probe(wheel_angle_rad[3]) != 0.0f) {
        /* A faulted sensor, an unmodelled speed: start again. */
        s->window_open = false;
        s->have_prev = false;
        s->close_ready = false;
        return false;
    }
    if (!s->window_open) {
        pl_open(s, wheel_angle_rad, theta_rad);
        return false;
    }
    /* The sums of the running sums s1 (agv_payload_add() has made the plain
     * ones s0): at the window's end sum_j (j - 1/2) v_j = (n + 1/2) s0 - s1
     * (tick j stands for the interval ((j-1) dt, j dt], weighted by its
     * centre's place in the window); dt and 1/n are applied then. Made
     * before the checks above, the plain sums of a tick that discards the
     * window or opens one are zeroed with it. */
    if (!s->close_ready) { /* else the window closes now, from the prepared sums */
#pragma GCC unroll 4
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            s->s1[0][i] += s->s0[0][i];
            s->s1[1][i] += s->s0[1][i];
            s->s1[2][i] += s->s0[2][i];
        }
    }
    s->ticks++;
    s->elapsed_s += dt_s;
    s->moving = s->moving || any_moving;
    if (s->elapsed_s < c->window_s - 0.5f * dt_s) {
        return false;
    }
    if (s->settle != 0u) {
        agv_payload_settle(s); /* the last close's, if the caller left it */
    }
    const bool updated = pl_close(s, c, kin, dt_s, wheel_angle_rad, theta_rad);
    pl_open(s, wheel_angle_rad, theta_rad);
    return updated;
}

static void pl_prepare(agv_payload_state_t *s, const agv_payload_config_t *c,
                       const agv_kinematics_t *kin, float dt_s,
                       const float wheel_angle_rad[AGV_WHEEL_COUNT], float theta_rad);

void agv_payload_prepare_close(agv_payload_state_t *s, const agv_payload_config_t *c,
                               const agv_kinematics_t *kin, float dt_s,
                               const float wheel_angle_rad[AGV_WHEEL_COUNT], float theta_rad,
                               bool usable)
{
    /* agv_payload_tick_added()'s checks (the window's end first: the
     * others are rarely needed). */
    const bool closes =
        !((s->elapsed_s + dt_s) < (c->window_s - (0.5f * dt_s))) && s->window_open &&
        s->ready && c->adapt && usable && s->have_prev &&
        ((agv_finite_probe(theta_rad) + agv_finite_probe(wheel_angle_rad[0]) +
          agv_finite_probe(wheel_angle_rad[1]) + agv_finite_probe(wheel_angle_rad[2]) +
          agv_finite_probe(wheel_angle_rad[3])) == 0.0f);
    if (closes) {
        pl_prepare(s, c, kin, dt_s, wheel_angle_rad, theta_rad);
    }
}

/* agv_payload_prepare_close()'s part of a close. */
static void pl_prepare(agv_payload_state_t *s, const agv_payload_config_t *c,
                       const agv_kinematics_t *kin, float dt_s,
                       const float wheel_angle_rad[AGV_WHEEL_COUNT], float theta_rad)
{
    if (s->settle != 0u) {
        agv_payload_settle(s); /* s->work is free again */
    }
    const float n = (float)(uint16_t)(s->ticks + 1u);
    float wbar[AGV_WHEEL_COUNT];
    float v[3];
    float yb[3];
    float fr[3];
    float fb[3];
    pl_means(s, kin, n, dt_s, wheel_angle_rad, theta_rad, wbar, v);
    pl_forces(s, c, kin, n, dt_s, wbar, true, yb, fr, fb);
#pragma GCC unroll 3
    for (int m = 0; m < 3; m++) {
        s->work[m] = v[m];
        s->work[3 + m] = yb[m];
        s->work[6 + m] = fr[m];
        s->work[9 + m] = fb[m];
    }
    s->close_ready = true;
}

bool agv_payload_tick(agv_payload_state_t *s, const agv_payload_config_t *c,
                      const agv_kinematics_t *kin, float dt_s,
                      const float y_nm[AGV_WHEEL_COUNT], const float shape[AGV_WHEEL_COUNT],
                      const float w_moving[AGV_WHEEL_COUNT],
                      const float wheel_angle_rad[AGV_WHEEL_COUNT], float theta_rad,
                      bool any_moving, bool usable)
{
    if (s->settle != 0u) {
        agv_payload_settle(s);
    }
    if (c->adapt) {
#pragma GCC unroll 4
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            agv_payload_add(s, i, y_nm[i], shape[i], w_moving[i]);
        }
    }
    return agv_payload_tick_added(s, c, kin, dt_s, wheel_angle_rad, theta_rad, any_moving,
                                  usable);
}

agv_payload_estimate_t agv_payload_estimate(const agv_payload_state_t *s,
                                            const agv_payload_config_t *c)
{
    agv_payload_estimate_t e;
    const float *pr = c->prior;
    if (!s->ready) {
        e.mass_kg = pr[AGV_PL_MASS];
        e.mass_sigma_kg = c->prior_sigma[AGV_PL_MASS];
        e.yaw_inertia_kg_m2 = pr[AGV_PL_YAW];
        e.yaw_sigma_kg_m2 = c->prior_sigma[AGV_PL_YAW];
        e.rolling_force_n = pr[AGV_PL_ROLL];
        e.viscous_nm_s_rad = pr[AGV_PL_VISC];
        e.flags = c->adapt ? AGV_PAYLOAD_ADAPTING : 0u;
        return e;
    }
    e.mass_kg = s->x[AGV_PL_MASS] * pr[AGV_PL_MASS];
    e.mass_sigma_kg = sqrtf(s->p[AGV_PL_MASS][AGV_PL_MASS]) * pr[AGV_PL_MASS];
    e.yaw_inertia_kg_m2 = s->x[AGV_PL_YAW] * pr[AGV_PL_YAW];
    e.yaw_sigma_kg_m2 = sqrtf(s->p[AGV_PL_YAW][AGV_PL_YAW]) * pr[AGV_PL_YAW];
    e.rolling_force_n = s->x[AGV_PL_ROLL] * pr[AGV_PL_ROLL];
    e.viscous_nm_s_rad = s->x[AGV_PL_VISC] * pr[AGV_PL_VISC];
    e.flags = s->flags;
    return e;
}
