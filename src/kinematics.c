/*
 * Mecanum-base kinematics (paper Eq 1-3 with the 1/r factor restored).
 * See include/agv/kinematics.h for frames and sign conventions.
 */
#include "agv/kinematics.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stddef.h>

#include "agv/inline_util.h"
#include "kinematics_inline.h"

#define KIN_PI_F     3.14159265358979f
#define KIN_TWO_PI_F 6.28318530717959f

/* A lever arm |h_i x_i - y_i| below this fraction of (a + b) is treated as
 * zero: the wz column of A would make FK amplify wheel noise by more than
 * 1000x, i.e. the base cannot usefully rotate (square O-configuration). */
#define KIN_MIN_LEVER_REL 1e-3f
/* Off-diagonal of A^T A relative to its diagonal that still counts as zero
 * (entries are +-1 and +-c, so exact layouts give exactly zero). */
#define KIN_DIAG_TOL_REL 1e-5f
/* The ramp takes the target when the remaining change exceeds the allowed
 * step by no more than float accumulation noise of the earlier steps:
 * RAMP_SNAP_REL of the step, or RAMP_SNAP_ULPS ulp of the speed itself
 * (a velocity error of 7.6e-6 relative, physically nil). Without it a
 * whole-number ratio change/step can end with an extra ulp-sized step. */
#define RAMP_SNAP_REL  1e-4f
#define RAMP_SNAP_ULPS 64.0f

void agv_kin_geometry_paper(agv_kin_geometry_t *geometry, float wheel_radius_m,
                            float half_wheelbase_m, float half_track_m)
{
    /* x_sign, y_sign, roller h, spin: W1 RL, W2 FL, W3 FR, W4 RR (Eq 1). */
    static const agv_wheel_geometry_t paper_wheels[AGV_WHEEL_COUNT] = {
        {-1, +1, +1, +1},
        {+1, +1, -1, +1},
        {+1, -1, +1, -1},
        {-1, -1, -1, -1},
    };
    if (geometry == NULL) {
        return;
    }
    geometry->wheel_radius_m = wheel_radius_m;
    geometry->half_wheelbase_m = half_wheelbase_m;
    geometry->half_track_m = half_track_m;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        geometry->wheel[i] = paper_wheels[i];
    }
}

static bool is_unit_sign(int8_t s)
{
    return s == 1 || s == -1;
}

static bool positive_finite(float v)
{
    return isfinite(v) && v > 0.0f;
}

/* Determinant of A (kin->a_rows) with row `skip` removed (a 3x3 minor). */
static float minor_without_row(const agv_kinematics_t *kin, int skip)
{
    const float *r[3];
    int k = 0;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        if (i != skip) {
            r[k++] = kin->a_rows[i];
        }
    }
    return r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) -
           r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0]) +
           r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
}

/* Row i of A for each wheel: spin_i * [1, h_i, h_i x_i - y_i]. Each corner
 * once, every lever long enough; 0 or -EINVAL. */
static int build_rows(agv_kinematics_t *k, const agv_kin_geometry_t *geometry, float a, float b)
{
    unsigned corners_seen = 0u;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        const agv_wheel_geometry_t *w = &geometry->wheel[i];
        if (!is_unit_sign(w->x_sign) || !is_unit_sign(w->y_sign) ||
            !is_unit_sign(w->roller_sign) || !is_unit_sign(w->spin_sign)) {
            return -EINVAL;
        }
        /* One bit per corner: front/rear x left/right. */
        const unsigned corner = 1u << ((w->x_sign > 0 ? 1u : 0u) * 2u + (w->y_sign > 0 ? 1u : 0u));
        if ((corners_seen & corner) != 0u) {
            return -EINVAL;
        }
        corners_seen |= corner;

        const float x = (float)w->x_sign * a;
        const float y = (float)w->y_sign * b;
        const float h = (float)w->roller_sign;
        const float spin = (float)w->spin_sign;
        const float lever = h * x - y;
        if (!(fabsf(lever) >= KIN_MIN_LEVER_REL * (a + b))) {
            return -EINVAL;
        }
        k->a_rows[i][0] = spin;
        k->a_rows[i][1] = spin * h;
        k->a_rows[i][2] = spin * lever;
    }
    return 0;
}

/* fk_rows = r (A^T A)^-1 A^T; A^T A must be diagonal (the closed-form FK
 * needs it) and A of full rank. 0 or -EINVAL. */
static int build_forward(agv_kinematics_t *k, float r)
{
    float m[3][3];
    for (int p = 0; p < 3; p++) {
        for (int q = 0; q < 3; q++) {
            float s = 0.0f;
            for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
                s += k->a_rows[i][p] * k->a_rows[i][q];
            }
            m[p][q] = s;
        }
    }
    for (int p = 0; p < 3; p++) {
        for (int q = 0; q < 3; q++) {
            if (p != q && !(fabsf(m[p][q]) <= KIN_DIAG_TOL_REL * sqrtf(m[p][p] * m[q][q]))) {
                return -EINVAL;
            }
        }
    }

    /* General 3x3 inverse by the adjugate (M symmetric, but not assumed). */
    float adj[3][3];
    adj[0][0] = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    adj[0][1] = m[0][2] * m[2][1] - m[0][1] * m[2][2];
    adj[0][2] = m[0][1] * m[1][2] - m[0][2] * m[1][1];
    adj[1][0] = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    adj[1][1] = m[0][0] * m[2][2] - m[0][2] * m[2][0];
    adj[1][2] = m[0][2] * m[1][0] - m[0][0] * m[1][2];
    adj[2][0] = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    adj[2][1] = m[0][1] * m[2][0] - m[0][0] * m[2][1];
    adj[2][2] = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    const float det = m[0][0] * adj[0][0] + m[0][1] * adj[1][0] + m[0][2] * adj[2][0];
    if (!isfinite(det) || !(det > 0.0f)) { /* A^T A is positive definite iff A has full rank */
        return -EINVAL;
    }
    for (int p = 0; p < 3; p++) {
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            float s = 0.0f;
            for (int q = 0; q < 3; q++) {
                s += adj[p][q] * k->a_rows[i][q];
            }
            k->fk_rows[p][i] = r * s / det;
        }
    }
    return 0;
}

/* The slip direction: the null vector of A^T (generalised cross product of
 * A's three columns), scaled to +-1 with slip_dir[0] > 0. 0 or -EINVAL. */
static int build_slip_direction(agv_kinematics_t *k)
{
    float n[AGV_WHEEL_COUNT];
    float n_max = 0.0f;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        n[i] = ((i % 2) == 0 ? 1.0f : -1.0f) * minor_without_row(k, i);
        if (fabsf(n[i]) > n_max) {
            n_max = fabsf(n[i]);
        }
    }
    /* Accepted layouts give |n_i| all equal, so n_1 is never zero. */
    if (!(n_max > 0.0f) || n[0] == 0.0f) {
        return -EINVAL;
    }
    const float n_scale = (n[0] > 0.0f ? 1.0f : -1.0f) / n_max;
    float nn = 0.0f;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        k->slip_dir[i] = n[i] * n_scale;
        nn += k->slip_dir[i] * k->slip_dir[i];
    }
    k->slip_norm = 1.0f / nn;
    return 0;
}

int agv_kin_init(agv_kinematics_t *kin, const agv_kin_geometry_t *geometry)
{
    if (kin == NULL || geometry == NULL) {
        return -EINVAL;
    }
    const float r = geometry->wheel_radius_m;
    const float a = geometry->half_wheelbase_m;
    const float b = geometry->half_track_m;
    if (!positive_finite(r) || !positive_finite(a) || !positive_finite(b)) {
        return -EINVAL;
    }
    agv_kinematics_t k;
    if (build_rows(&k, geometry, a, b) != 0 || build_forward(&k, r) != 0 ||
        build_slip_direction(&k) != 0) {
        return -EINVAL;
    }
    k.wheel_radius_m = r;
    k.rotation_coeff_m = k.a_rows[0][2];
    *kin = k;
    return 0;
}

agv_twist_t agv_twist_world_to_body(agv_twist_t world, float theta_rad)
{
    const float c = cosf(theta_rad);
    const float s = sinf(theta_rad);
    agv_twist_t body = {
        .vx_m_s = c * world.vx_m_s + s * world.vy_m_s,
        .vy_m_s = -s * world.vx_m_s + c * world.vy_m_s,
        .wz_rad_s = world.wz_rad_s,
    };
    return body;
}

agv_twist_t agv_twist_body_to_world(agv_twist_t body, float theta_rad)
{
    const float c = cosf(theta_rad);
    const float s = sinf(theta_rad);
    agv_twist_t world = {
        .vx_m_s = c * body.vx_m_s - s * body.vy_m_s,
        .vy_m_s = s * body.vx_m_s + c * body.vy_m_s,
        .wz_rad_s = body.wz_rad_s,
    };
    return world;
}

void agv_kin_inverse(const agv_kinematics_t *kin, agv_twist_t body,
                     float wheel_rad_s[AGV_WHEEL_COUNT])
{
    kin_inverse(kin, body, wheel_rad_s);
}

agv_twist_t agv_kin_forward(const agv_kinematics_t *kin,
                            const float wheel_rad_s[AGV_WHEEL_COUNT])
{
    return kin_forward(kin, wheel_rad_s);
}

float agv_kin_slip_residual(const agv_kinematics_t *kin,
                            const float wheel_rad_s[AGV_WHEEL_COUNT])
{
    return kin_slip_residual(kin, wheel_rad_s);
}

float agv_kin_saturate(const agv_kinematics_t *kin, agv_twist_t *body,
                       float wheel_limit_rad_s, float wheel_rad_s[AGV_WHEEL_COUNT],
                       bool *limited)
{
    return kin_saturate(kin, body, wheel_limit_rad_s, wheel_rad_s, limited, false);
}

bool agv_twist_ramp(agv_twist_t *current, agv_twist_t target,
                    const agv_accel_limits_t *limits, float dt_s)
{
    const float delta[3] = {
        target.vx_m_s - current->vx_m_s,
        target.vy_m_s - current->vy_m_s,
        target.wz_rad_s - current->wz_rad_s,
    };
    if (!isfinite(dt_s) || !(dt_s > 0.0f) || !isfinite(delta[0]) || !isfinite(delta[1]) ||
        !isfinite(delta[2])) {
        /* No valid step: hold (never jump to a non-finite target). */
        return !(delta[0] == 0.0f && delta[1] == 0.0f && delta[2] == 0.0f);
    }
    const float limit[3] = {limits->ax_m_s2, limits->ay_m_s2, limits->alpha_rad_s2};

    const float now[3] = {current->vx_m_s, current->vy_m_s, current->wz_rad_s};
    const float goal[3] = {target.vx_m_s, target.vy_m_s, target.wz_rad_s};

    float k = 1.0f;     /* scale of the whole change this step */
    bool snap = true;   /* every limited axis is within its step (+ noise) */
    for (int j = 0; j < 3; j++) {
        const float mag = fabsf(delta[j]);
        if (limit[j] > 0.0f && isfinite(limit[j]) && mag > 0.0f) {
            const float allowed = limit[j] * dt_s;
            if (allowed < mag) {
                /* No NaN here: the finite delta needs finite now and goal,
                 * and 0 < allowed < mag, so every operand is finite. */
                k = agv_min_nn(k, allowed / mag);
                const float noise = agv_max_nn(RAMP_SNAP_REL * allowed,
                                               RAMP_SNAP_ULPS * FLT_EPSILON *
                                                   agv_max_nn(fabsf(now[j]), fabsf(goal[j])));
                snap = snap && (mag - allowed <= noise);
            }
        }
    }
    if (snap) {
        *current = target;
        return false;
    }
    current->vx_m_s += k * delta[0];
    current->vy_m_s += k * delta[1];
    current->wz_rad_s += k * delta[2];
    return true;
}

float agv_wrap_angle(float angle_rad)
{
    float r = angle_rad;
    /* fmodf is exact and bounded; skip it on the common path. */
    if (!(fabsf(r) <= KIN_TWO_PI_F)) {
        r = fmodf(r, KIN_TWO_PI_F); /* |r| < 2 pi, sign of the input; NaN for inf/NaN */
    }
    /* Both corrections are exact (Sterbenz), so the result stays in (-pi, pi]. */
    if (r > KIN_PI_F) {
        r -= KIN_TWO_PI_F;
    } else if (r <= -KIN_PI_F) {
        r += KIN_TWO_PI_F;
    }
    return r;
}
