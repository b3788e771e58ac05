/*
 * The fast integrator (plant.h, "Integration"): one sub-step of the
 * fourth-order, L-stable Rosenbrock method ROS4 (Hairer and Wanner, Solving
 * Ordinary Differential Equations II, section IV.7, the L-stable parameter
 * set with gamma = 0.57282) on the plant's equations written in the body
 * frame.
 *
 * The equations are those of plant.h (and of plant_rhs() in dynamics.c,
 * which writes the body's in the world frame). In the body frame
 * nu = [vx, vy, wz] = R(theta) [Xdot, Ydot, thetadot] they read
 *    vx' = Fx / M + wz vy,   vy' = Fy / M - wz vx,   wz' = Mz / I_z,
 *    [Fx, Fy, Mz] = sum_k g_k k_k,   s_k = r spin_k W_k - k_k . nu,
 * so the velocities do not depend on the pose and their Jacobian is exact
 * (ROS4 needs the exact one for its order). The pose follows as
 * theta' = wz, [X, Y]' = R(theta)^T [vx, vy], integrated by the same
 * stages with its exact (triangular) Jacobian rows.
 *
 * The stage systems G K = r, G = 1 / (gamma h) - J, are solved by their
 * structure, not by a general LU:
 *   - per wheel k a 2x2 block B_k over (W_k, i_k): Kt/J, b, the contact's
 *     r^2 dg/ds, the rolling resistance's slope, Ke/L, R/L;
 *   - the wheel rows couple to the body only through the contact (e_k: dW_k'
 *     / dnu) and the body rows to the wheels the same way (m_k: dnu'/dW_k);
 *     eliminating the wheel blocks leaves the 3x3 Schur complement
 *     S = 1/(gamma h) - J_nn - sum_k [B_k^-1]_WW m_k e_k^T;
 *   - the supply's internal resistance couples every current to every
 *     other through the bus voltage: a rank-1 term rho u^T, handled by
 *     Sherman-Morrison (one more solve per sub-step, none when R_s = 0).
 * The non-linear parts are per wheel (contact force, rolling resistance):
 * wheel_forces() is the one place a further per-wheel term (static and
 * Coulomb friction, a stick state decided per sub-step like the diode
 * modes) would enter, with its torque and slope.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "plant/plant_internal.h"

enum {
    FW = 0,  /* W_0..W_3 */
    FI = 4,  /* i_0..i_3 */
    FV = 8,  /* vx, vy, wz (body frame) */
    FT = 11, /* theta */
    NS = 12, /* the states f depends on: W, i, nu, theta */
    FP = 12, /* phi_0..phi_3 */
    FX = 16, /* X, Y (world) */
    FY = 17,
    NF = 18,
    /* SIM_ADC_MEAN only (plant.h, "ADC model"): the sensors' integrals,
     * downstream of everything else like phi. */
    FQ = 18, /* Q_0..Q_3, Q_k' = i_k */
    FR = 22, /* the supply RC's output v, v' = (V_bus - v) / tau */
    FS = 23, /* S' = v (tau = 0: S' = V_bus) */
    NA = 24
};

/* ROS4 in the form G K_i = f(y0 + sum_j a_ij K_j) + sum_j c_ij / h K_j,
 * y1 = y0 + sum_i m_i K_i (stage 4 evaluates f where stage 3 does). */
static const double R4_GAMMA = 0.57282;
static const double R4_A21 = 2.0;
static const double R4_A31 = 1.867943637803922;
static const double R4_A32 = 0.2344449711399156;
static const double R4_C21 = -7.137615036412310;
static const double R4_C31 = 2.580708087951457;
static const double R4_C32 = 0.6515950076447975;
static const double R4_C41 = -2.137148994382534;
static const double R4_C42 = -0.3214669691237626;
static const double R4_C43 = -0.6949742501781779;
static const double R4_M[4] = {2.255570073418735, 0.2870493262186792, 0.4353179431840180,
                               1.093502252409163};
/* The embedded third-order solution's difference: err = sum_i e_i K_i. */
static const double R4_E[4] = {-0.2815431932141155, -0.07276199124938920, -0.1082196201495311,
                               -1.093502252409163};

/* Error tolerances of a sub-step (the embedded estimate, absolute): far
 * below what the tests compare (0.1 % of peak: 9e-3 rad/s, 1.3e-3 A on the
 * jack stand) and below one encoder count per ms (0.064 rad/s); a regular
 * 1 ms step of the turning scenario estimates at most 1e-4 rad/s, 7e-4 A,
 * 1e-6 m/s. Steps beyond are halved (plant_substep_fast's caller). */
#define TOL_W_RAD_S 1e-3
#define TOL_I_A 2e-3
#define TOL_NU 1e-4 /* m/s, rad/s */
/* SIM_ADC_MEAN: the supply RC's output (a 12 V step into 0.9 ms is split
 * to 250 us at its edge and ends within 5e-4 V of the analytic response). */
#define TOL_RC_V 5e-3

/* tanh to within 4e-16 relative of the C library's, about twice as fast: a
 * rational minimax form below 0.625 (Cephes' coefficients), the exponential
 * above, +-1 beyond 22 (where tanh is 1 in double precision). */
static inline double fast_tanh(double x)
{
    const double ax = fabs(x);
    if (ax < 0.625) {
        const double z = x * x;
        const double p = (-9.64399179425052238628e-1 * z - 9.92877231001918586564e1) * z -
                         1.61468768441708447952e3;
        const double q = ((z + 1.12811678491632931402e2) * z + 2.23548839060100448583e3) * z +
                         4.84406305325125486048e3;
        return x + x * z * p / q;
    }
    if (ax > 22.0) {
        return x > 0.0 ? 1.0 : -1.0;
    }
    const double t = 1.0 - 2.0 / (exp(2.0 * ax) + 1.0);
    return x > 0.0 ? t : -t;
}

/* cos and sin of theta0 + d from those of theta0: a Taylor series for the
 * small angles of a sub-step (|d| < 1e-2: truncation below 2e-17), else
 * the library. */
static void rotate_by(double c0, double s0, double theta, double d, double *c, double *s)
{
    if (fabs(d) < 1e-2) {
        const double d2 = d * d;
        const double cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)));
        const double sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0))));
        *c = c0 * cd - s0 * sd;
        *s = s0 * cd + c0 * sd;
    } else {
        *c = cos(theta);
        *s = sin(theta);
    }
}

/* The Jacobian at the start of the sub-step, in the pieces the structured
 * solve needs. */
typedef struct {
    double jww[AGV_WHEEL_COUNT];   /* dW_k'/dW_k */
    double jwi[AGV_WHEEL_COUNT];   /* dW_k'/di_k */
    double e[AGV_WHEEL_COUNT][3];  /* dW_k'/dnu */
    double jiw[AGV_WHEEL_COUNT];   /* di_k'/dW_k */
    double jii[AGV_WHEEL_COUNT];   /* di_k'/di_k without the supply term */
    double rho[AGV_WHEEL_COUNT];   /* di_k'/di_j = -rho_k u_j (the supply term) */
    double m[AGV_WHEEL_COUNT][3];  /* dnu'/dW_k */
    double jnn[3][3];              /* dnu'/dnu */
    double jxt, jyt;               /* dX'/dtheta, dY'/dtheta */
    double c0, s0;                 /* cos, sin of theta at the start */
} fjac_t;

/* The factored G = 1/(gamma h) - J. */
typedef struct {
    double d;                          /* 1 / (gamma h) */
    double binv[AGV_WHEEL_COUNT][2][2];
    double sinv[3][3];
    bool supply;                       /* rank-1 supply term present */
    double smw[NA];                    /* G0^-1 rho */
    double smden;                      /* 1 + u . (G0^-1 rho) */
} ffact_t;

/* One wheel's contact force g with dg/ds, and its rolling (or bearing)
 * torque with the slope in W (the slopes only if want_slopes). */
typedef struct {
    double g, dg, roll, droll;
} wheel_force_t;

static inline wheel_force_t wheel_forces(const sim_plant_t *pl, const plant_ctx_t *c, int k,
                                         double w, const double nu[3], bool want_slopes)
{
    const sim_plant_fast_consts_t *fk = &pl->fk;
    wheel_force_t t = {0.0, 0.0, 0.0, 0.0};
    /* The drive train's Coulomb friction Tc tanh(W / w_s) (as dynamics.c;
     * 0 in the presets), carried in the rolling torque's slot. */
    const double tc = pl->p.motor[k].coulomb_nm;
    if (!c->ground) {
        t.roll = pl->p.jack_bearing_nm_s_rad * w;
        t.droll = pl->p.jack_bearing_nm_s_rad;
        if (tc != 0.0) {
            const double tw = fast_tanh(w * fk->inv_ws);
            t.roll += tc * tw;
            t.droll += tc * fk->inv_ws * (1.0 - tw * tw);
        }
        return t;
    }
    const double *kr = pl->k_row[k];
    const double slip = fk->rs[k] * w - (kr[0] * nu[0] + kr[1] * nu[1] + kr[2] * nu[2]);
    const double ts = fast_tanh(slip * fk->inv_s0);
    const double tw = fast_tanh(w * fk->inv_ws);
    double ds;
    const double sf = plant_stribeck_factor(pl, w, &ds); /* stiction (friction.c) */
    t.g = pl->g_max_n[k] * ts;
    t.roll = (fk->roll[k] * sf + tc) * tw;
    if (want_slopes) {
        t.dg = fk->g_s0[k] * (1.0 - ts * ts);
        t.droll = (fk->roll_ws[k] * sf + tc * fk->inv_ws) * (1.0 - tw * tw) + fk->roll[k] * tw * ds;
    }
    return t;
}

/* f(y) in the body frame; with jac != NULL also the Jacobian pieces. cs, sn
 * are cos and sin of y[FT]. */
static void fast_rhs(const sim_plant_t *pl, const plant_ctx_t *c, const double y[NA], double cs,
                     double sn, double f[NA], fjac_t *jac)
{
    const sim_plant_params_t *p = &pl->p;
    const sim_plant_fast_consts_t *fk = &pl->fk;
    const double *nu = y + FV;
    double draw = 0.0;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        draw += c->bus_draw[k] * y[FI + k];
    }
    const double bus_v = c->source_v - p->supply_resistance_ohm * draw;
    double fb[3] = {0.0, 0.0, 0.0};
    double dgs[AGV_WHEEL_COUNT];
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const double w = y[FW + k];
        const double i = y[FI + k];
        const double *kr = pl->k_row[k];
        const wheel_force_t t = wheel_forces(pl, c, k, w, nu, jac != NULL);
        fb[0] += t.g * kr[0];
        fb[1] += t.g * kr[1];
        fb[2] += t.g * kr[2];
        f[FW + k] = c->stalled[k] ? 0.0
                                  : fk->kt_j[k] * i - fk->b_j[k] * w - fk->rs_j[k] * t.g -
                                        (t.roll + pl->load_torque_nm[k]) * fk->inv_j[k];
        double vt = 0.0;
        if (c->emode[k] == E_DRIVE) {
            vt = c->bus_gain[k] * bus_v; /* the duty, negated for swapped leads */
        } else if (c->emode[k] == E_DIODE) {
            vt = -c->sgn[k] * (bus_v + 2.0 * p->diode_drop_v);
        }
        const bool open = c->emode[k] == E_OPEN;
        f[FI + k] = open ? 0.0 : vt * fk->inv_l[k] - fk->r_l[k] * i - fk->ke_l[k] * w;
        f[FP + k] = w;
        if (jac == NULL) {
            continue;
        }
        dgs[k] = t.dg;
        const double rs_dg = fk->rs_j[k] * t.dg;
        if (c->stalled[k]) {
            jac->jww[k] = jac->jwi[k] = 0.0;
            jac->e[k][0] = jac->e[k][1] = jac->e[k][2] = 0.0;
        } else {
            jac->jww[k] = -fk->b_j[k] - fk->r2_j[k] * t.dg - t.droll * fk->inv_j[k];
            jac->jwi[k] = fk->kt_j[k];
            jac->e[k][0] = rs_dg * kr[0];
            jac->e[k][1] = rs_dg * kr[1];
            jac->e[k][2] = rs_dg * kr[2];
        }
        if (open) {
            jac->jiw[k] = jac->jii[k] = jac->rho[k] = 0.0;
        } else {
            jac->jiw[k] = -fk->ke_l[k];
            jac->jii[k] = -fk->r_l[k];
            jac->rho[k] = p->supply_resistance_ohm * c->bus_gain[k] * fk->inv_l[k];
        }
        const double rdg = c->ground && !c->stalled[k] ? fk->rs[k] * t.dg : 0.0;
        jac->m[k][0] = fk->minv[0] * rdg * kr[0];
        jac->m[k][1] = fk->minv[1] * rdg * kr[1];
        jac->m[k][2] = fk->minv[2] * rdg * kr[2];
    }
    if (c->ground) {
        f[FV + 0] = fb[0] * fk->minv[0] + nu[2] * nu[1];
        f[FV + 1] = fb[1] * fk->minv[1] - nu[2] * nu[0];
        f[FV + 2] = fb[2] * fk->minv[2];
    } else {
        f[FV + 0] = f[FV + 1] = f[FV + 2] = 0.0;
    }
    f[FX] = cs * nu[0] - sn * nu[1];
    f[FY] = sn * nu[0] + cs * nu[1];
    f[FT] = nu[2];
    if (p->adc_model == SIM_ADC_MEAN) {
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            f[FQ + k] = y[FI + k];
        }
        if (p->adc_supply_rc_s > 0.0) {
            f[FR] = (bus_v - y[FR]) / p->adc_supply_rc_s;
            f[FS] = y[FR];
        } else {
            f[FR] = 0.0;
            f[FS] = bus_v;
        }
    }
    if (jac == NULL) {
        return;
    }
    /* dnu'/dnu = -Minv sum_k dg_k k_k k_k^T + the rotation terms. */
    double q[3][3] = {{0.0}};
    if (c->ground) {
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            const double *kr = pl->k_row[k];
            for (int a = 0; a < 3; a++) {
                const double dk = dgs[k] * kr[a];
                q[a][0] += dk * kr[0];
                q[a][1] += dk * kr[1];
                q[a][2] += dk * kr[2];
            }
        }
    }
    for (int a = 0; a < 3; a++) {
        for (int b = 0; b < 3; b++) {
            jac->jnn[a][b] = -fk->minv[a] * q[a][b];
        }
    }
    if (c->ground) {
        jac->jnn[0][1] += nu[2];
        jac->jnn[0][2] += nu[1];
        jac->jnn[1][0] -= nu[2];
        jac->jnn[1][2] -= nu[0];
    }
    jac->jxt = -(sn * nu[0] + cs * nu[1]);
    jac->jyt = cs * nu[0] - sn * nu[1];
    jac->c0 = cs;
    jac->s0 = sn;
}

/* x = G0^-1 r for the structured G0 (without the supply term). */
static void solve_g0(const fjac_t *j, const ffact_t *g, const double r[NA], double x[NA])
{
    /* Per wheel: [W; i] = B^-1 [rW + e . Knu; ri] = p + B^-1[:,0] (e . Knu). */
    double pw[AGV_WHEEL_COUNT], pi[AGV_WHEEL_COUNT];
    double rn[3] = {r[FV + 0], r[FV + 1], r[FV + 2]};
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const double (*b)[2] = g->binv[k];
        pw[k] = b[0][0] * r[FW + k] + b[0][1] * r[FI + k];
        pi[k] = b[1][0] * r[FW + k] + b[1][1] * r[FI + k];
        for (int a = 0; a < 3; a++) {
            rn[a] += j->m[k][a] * pw[k];
        }
    }
    for (int a = 0; a < 3; a++) {
        x[FV + a] = g->sinv[a][0] * rn[0] + g->sinv[a][1] * rn[1] + g->sinv[a][2] * rn[2];
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const double en = j->e[k][0] * x[FV + 0] + j->e[k][1] * x[FV + 1] + j->e[k][2] * x[FV + 2];
        x[FW + k] = pw[k] + g->binv[k][0][0] * en;
        x[FI + k] = pi[k] + g->binv[k][1][0] * en;
    }
}

/* The position rows, downstream of the velocities: G K = r with the exact
 * rows dphi' = dW, dtheta' = dwz, d[X, Y]' = R^T d[vx, vy] + d/dtheta. */
static void solve_positions(const fjac_t *j, const ffact_t *g, const double r[NA], double x[NA])
{
    const double inv_d = 1.0 / g->d;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        x[FP + k] = (r[FP + k] + x[FW + k]) * inv_d;
    }
    x[FT] = (r[FT] + x[FV + 2]) * inv_d;
    x[FX] = (r[FX] + j->c0 * x[FV + 0] - j->s0 * x[FV + 1] + j->jxt * x[FT]) * inv_d;
    x[FY] = (r[FY] + j->s0 * x[FV + 0] + j->c0 * x[FV + 1] + j->jyt * x[FT]) * inv_d;
}

/* SIM_ADC_MEAN: the sensors' rows, downstream of the currents, exact:
 * G K = r with dQ_k' = di_k, dv' = -(dv + R_s sum u_j di_j) / tau and
 * dS' = dv (tau = 0: dS' = -R_s sum u_j di_j). */
static void solve_adc(const sim_plant_t *pl, const ffact_t *g, const plant_ctx_t *c,
                      const double r[NA], double x[NA])
{
    const double inv_d = 1.0 / g->d;
    double du = 0.0;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        x[FQ + k] = (r[FQ + k] + x[FI + k]) * inv_d;
        du += c->bus_draw[k] * x[FI + k];
    }
    const double rs = pl->p.supply_resistance_ohm;
    const double tau = pl->p.adc_supply_rc_s;
    if (tau > 0.0) {
        const double it = 1.0 / tau;
        x[FR] = (r[FR] - rs * it * du) / (g->d + it);
        x[FS] = (r[FS] + x[FR]) * inv_d;
    } else {
        x[FR] = 0.0;
        x[FS] = (r[FS] - rs * du) * inv_d;
    }
}

/* x = G^-1 r (velocities, then positions, then the sensors' integrals). */
static void solve_g(const sim_plant_t *pl, const fjac_t *j, const ffact_t *g, const plant_ctx_t *c,
                    const double r[NA], double x[NA])
{
    solve_g0(j, g, r, x);
    if (g->supply) {
        /* Sherman-Morrison: G = G0 + rho u^T over the current rows/columns. */
        double uz = 0.0;
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            uz += c->bus_draw[k] * x[FI + k];
        }
        const double s = uz / g->smden;
        for (int a = 0; a < FT; a++) {
            x[a] -= s * g->smw[a];
        }
    }
    solve_positions(j, g, r, x);
    if (pl->p.adc_model == SIM_ADC_MEAN) {
        solve_adc(pl, g, c, r, x);
    }
}

static bool invert3(double a[3][3], double inv[3][3])
{
    const double c00 = a[1][1] * a[2][2] - a[1][2] * a[2][1];
    const double c01 = a[1][2] * a[2][0] - a[1][0] * a[2][2];
    const double c02 = a[1][0] * a[2][1] - a[1][1] * a[2][0];
    const double det = a[0][0] * c00 + a[0][1] * c01 + a[0][2] * c02;
    if (det == 0.0 || !isfinite(det)) {
        return false;
    }
    const double id = 1.0 / det;
    inv[0][0] = c00 * id;
    inv[1][0] = c01 * id;
    inv[2][0] = c02 * id;
    inv[0][1] = (a[0][2] * a[2][1] - a[0][1] * a[2][2]) * id;
    inv[1][1] = (a[0][0] * a[2][2] - a[0][2] * a[2][0]) * id;
    inv[2][1] = (a[0][1] * a[2][0] - a[0][0] * a[2][1]) * id;
    inv[0][2] = (a[0][1] * a[1][2] - a[0][2] * a[1][1]) * id;
    inv[1][2] = (a[0][2] * a[1][0] - a[0][0] * a[1][2]) * id;
    inv[2][2] = (a[0][0] * a[1][1] - a[0][1] * a[1][0]) * id;
    return true;
}

/* Factors G = d - J by its structure. False if singular (not for valid
 * parameters: the system is dissipative). */
static bool factor(const fjac_t *j, const plant_ctx_t *c, double d, ffact_t *g)
{
    g->d = d;
    double s[3][3];
    for (int a = 0; a < 3; a++) {
        for (int b = 0; b < 3; b++) {
            s[a][b] = (a == b ? d : 0.0) - j->jnn[a][b];
        }
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        /* B = [[d - jww, -jwi], [-jiw, d - jii]] */
        const double b00 = d - j->jww[k], b01 = -j->jwi[k];
        const double b10 = -j->jiw[k], b11 = d - j->jii[k];
        const double det = b00 * b11 - b01 * b10;
        if (det == 0.0 || !isfinite(det)) {
            return false;
        }
        const double id = 1.0 / det;
        g->binv[k][0][0] = b11 * id;
        g->binv[k][0][1] = -b01 * id;
        g->binv[k][1][0] = -b10 * id;
        g->binv[k][1][1] = b00 * id;
        for (int a = 0; a < 3; a++) {
            for (int b = 0; b < 3; b++) {
                s[a][b] -= g->binv[k][0][0] * j->m[k][a] * j->e[k][b];
            }
        }
    }
    if (!invert3(s, g->sinv)) {
        return false;
    }
    g->supply = false;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        g->supply = g->supply || (j->rho[k] != 0.0 && c->bus_draw[k] != 0.0);
    }
    if (g->supply) {
        double rho[NA];
        memset(rho, 0, sizeof rho);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            rho[FI + k] = j->rho[k];
        }
        solve_g0(j, g, rho, g->smw);
        double uw = 0.0;
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            uw += c->bus_draw[k] * g->smw[FI + k];
        }
        g->smden = 1.0 + uw;
        if (g->smden == 0.0 || !isfinite(g->smden)) {
            return false;
        }
    }
    return true;
}

/* cos and sin at the stage's theta. */
static void stage_trig(const fjac_t *j, const double y0[NA], const double ys[NA], double *c,
                       double *s)
{
    rotate_by(j->c0, j->s0, ys[FT], ys[FT] - y0[FT], c, s);
}

double plant_substep_fast(sim_plant_t *pl, double h, const plant_ctx_t *c)
{
    double y0[NA];
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        y0[FW + k] = pl->w_rad_s[k];
        y0[FI + k] = pl->i_a[k];
        y0[FP + k] = pl->phi_rad[k];
    }
    const double th = pl->pose[2];
    if (!pl->trig_valid || pl->trig_theta != th) {
        pl->trig_cos = cos(th);
        pl->trig_sin = sin(th);
        pl->trig_theta = th;
        pl->trig_valid = true;
    }
    const double c0 = pl->trig_cos, s0 = pl->trig_sin;
    y0[FV + 0] = c0 * pl->qdot[0] + s0 * pl->qdot[1];
    y0[FV + 1] = -s0 * pl->qdot[0] + c0 * pl->qdot[1];
    y0[FV + 2] = pl->qdot[2];
    y0[FX] = pl->pose[0];
    y0[FY] = pl->pose[1];
    y0[FT] = th;

    fjac_t jac;
    ffact_t g;
    const bool adc = pl->p.adc_model == SIM_ADC_MEAN;
    const int nx = adc ? NA : NF; /* the states integrated */
    if (adc) {
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            y0[FQ + k] = pl->adc_q[k];
        }
        y0[FR] = pl->adc_rc_v;
        y0[FS] = pl->adc_s;
    }
    double f[NA], r[NA], ys[NA], k1[NA], k2[NA], k3[NA], k4[NA];
    fast_rhs(pl, c, y0, c0, s0, f, &jac);
    if (!factor(&jac, c, 1.0 / (R4_GAMMA * h), &g)) {
        return 0.0; /* unreachable for valid parameters; leave the state as is */
    }
    const double ih = 1.0 / h;
    const double c21 = R4_C21 * ih, c31 = R4_C31 * ih, c32 = R4_C32 * ih;
    const double c41 = R4_C41 * ih, c42 = R4_C42 * ih, c43 = R4_C43 * ih;
    double cs, sn;

    solve_g(pl, &jac, &g, c, f, k1);

    /* Stage 2 (f needs only the first NS states). */
    for (int a = 0; a < NS; a++) {
        ys[a] = y0[a] + R4_A21 * k1[a];
    }
    ys[FR] = adc ? y0[FR] + R4_A21 * k1[FR] : 0.0; /* the RC's row depends on v */
    stage_trig(&jac, y0, ys, &cs, &sn);
    fast_rhs(pl, c, ys, cs, sn, f, NULL);
    for (int a = 0; a < nx; a++) {
        r[a] = f[a] + c21 * k1[a];
    }
    solve_g(pl, &jac, &g, c, r, k2);

    /* Stage 3, and stage 4 at the same point. */
    for (int a = 0; a < NS; a++) {
        ys[a] = y0[a] + R4_A31 * k1[a] + R4_A32 * k2[a];
    }
    ys[FR] = adc ? y0[FR] + R4_A31 * k1[FR] + R4_A32 * k2[FR] : 0.0;
    stage_trig(&jac, y0, ys, &cs, &sn);
    fast_rhs(pl, c, ys, cs, sn, f, NULL);
    for (int a = 0; a < nx; a++) {
        r[a] = f[a] + c31 * k1[a] + c32 * k2[a];
    }
    solve_g(pl, &jac, &g, c, r, k3);
    for (int a = 0; a < nx; a++) {
        r[a] = f[a] + c41 * k1[a] + c42 * k2[a] + c43 * k3[a];
    }
    solve_g(pl, &jac, &g, c, r, k4);

    double y1[NF];
    for (int a = 0; a < NF; a++) {
        y1[a] = y0[a] + R4_M[0] * k1[a] + R4_M[1] * k2[a] + R4_M[2] * k3[a] + R4_M[3] * k4[a];
    }
    double err = 0.0;
    for (int a = 0; a < FT; a++) {
        const double e = R4_E[0] * k1[a] + R4_E[1] * k2[a] + R4_E[2] * k3[a] + R4_E[3] * k4[a];
        const double inv_tol = a < FI ? 1.0 / TOL_W_RAD_S : a < FV ? 1.0 / TOL_I_A : 1.0 / TOL_NU;
        const double ea = fabs(e) * inv_tol;
        err = ea > err ? ea : err;
    }
    if (adc) {
        const double e = R4_E[0] * k1[FR] + R4_E[1] * k2[FR] + R4_E[2] * k3[FR] + R4_E[3] * k4[FR];
        const double ea = fabs(e) * (1.0 / TOL_RC_V);
        err = ea > err ? ea : err;
        double ya[NA - NF];
        for (int a = 0; a < NA - NF; a++) {
            const int x = NF + a;
            ya[a] = y0[x] + R4_M[0] * k1[x] + R4_M[1] * k2[x] + R4_M[2] * k3[x] + R4_M[3] * k4[x];
        }
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            pl->adc_q[k] = ya[FQ - NF + k];
        }
        pl->adc_rc_v = ya[FR - NF];
        pl->adc_s = ya[FS - NF];
    }

    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        pl->w_rad_s[k] = y1[FW + k];
        pl->i_a[k] = y1[FI + k];
        pl->phi_rad[k] = y1[FP + k];
    }
    const double th1 = y1[FT];
    const double c1 = cos(th1), s1 = sin(th1);
    pl->pose[0] = y1[FX];
    pl->pose[1] = y1[FY];
    pl->pose[2] = th1;
    pl->trig_theta = th1;
    pl->trig_cos = c1;
    pl->trig_sin = s1;
    pl->qdot[0] = c1 * y1[FV + 0] - s1 * y1[FV + 1];
    pl->qdot[1] = s1 * y1[FV + 0] + c1 * y1[FV + 1];
    pl->qdot[2] = y1[FV + 2];
    plant_apply_constraints(pl, c);
    return err;
}
