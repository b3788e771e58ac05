/*
 * Simulated plant: see plant.h for the model. Host-only, double precision.
 */
#include "plant/plant.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "agv/motor_model.h"

/* Velocity-like states (coupled through the Jacobian) and position-like
 * states (pure integrals of velocities). */
enum {
    IW = 0,            /* W_0..W_3 */
    II = 4,            /* i_0..i_3 */
    IQ = 8,            /* Xdot, Ydot, thetadot */
    NV = 11,
    IPHI = 0,          /* phi_0..phi_3 (offsets into the position part) */
    IPOSE = 4,         /* X, Y, theta */
    NP = 7,
    NY = NV + NP
};

typedef enum {
    E_DRIVE = 0, /* V = duty V_bus */
    E_SHORT = 1, /* V = 0 (brake) */
    E_DIODE = 2, /* V = -sgn (V_bus + 2 V_d): freewheel diodes conduct */
    E_OPEN = 3   /* i held at 0 */
} elec_mode_t;

/* Discrete state frozen over one sub-step. */
typedef struct {
    double source_v;
    elec_mode_t emode[SIM_WHEELS];
    double sgn[SIM_WHEELS];        /* E_DIODE: sign the current keeps */
    double bus_gain[SIM_WHEELS];   /* c_i = dV_i/dV_bus */
    double bus_draw[SIM_WHEELS];   /* u_i = dI_supply/di_i */
    bool stalled[SIM_WHEELS];
    bool ground;
} ctx_t;

/* Per-evaluation outputs used for the truth snapshot. */
typedef struct {
    double v_term[SIM_WHEELS];
    double bus_v;
    double supply_a;
    double g[SIM_WHEELS];
    double slip[SIM_WHEELS];
    double roll[SIM_WHEELS];
    double q_world[3];  /* generalised force: FX, FY, Mz */
    double f_body[2];
} eval_out_t;

static const double ROS2_GAMMA = 1.7071067811865475; /* 1 + 1/sqrt(2): L-stable */
static const double PI_D = 3.14159265358979323846;

/* ---- random numbers ------------------------------------------------------------ */

static uint64_t rng_next(sim_plant_t *pl)
{
    /* splitmix64: a full-period 64-bit generator; ample for sensor noise. */
    uint64_t z = (pl->rng += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* Uniform in [0, 1) with 53 random bits. */
static double rng_uniform(sim_plant_t *pl)
{
    return (double)(rng_next(pl) >> 11) * (1.0 / 9007199254740992.0);
}

static double rng_gauss(sim_plant_t *pl)
{
    if (pl->gauss_has_spare) {
        pl->gauss_has_spare = false;
        return pl->gauss_spare;
    }
    double u1 = 1.0 - rng_uniform(pl); /* (0, 1]: log is finite */
    double u2 = rng_uniform(pl);
    double rad = sqrt(-2.0 * log(u1));
    pl->gauss_spare = rad * sin(2.0 * PI_D * u2);
    pl->gauss_has_spare = true;
    return rad * cos(2.0 * PI_D * u2);
}

/* ---- parameters -------------------------------------------------------------------- */

static void motor_from_core(sim_motor_params_t *m, const agv_motor_params_t *c)
{
    m->resistance_ohm = (double)c->resistance_ohm;
    m->inductance_h = (double)c->inductance_h;
    m->torque_const_nm_a = (double)c->torque_const_nm_a;
    m->back_emf_v_s_rad = (double)c->back_emf_v_s_rad;
    m->inertia_kg_m2 = (double)c->inertia_kg_m2;
    m->viscous_nm_s_rad = (double)c->viscous_nm_s_rad;
}

int sim_plant_params_from_preset(sim_plant_params_t *p, sim_plant_preset_t preset)
{
    if (p == NULL || (preset != SIM_PRESET_DEFAULT && preset != SIM_PRESET_PAPER)) {
        return -EINVAL;
    }
    memset(p, 0, sizeof *p);
    agv_motor_params_t core;
    if (preset == SIM_PRESET_PAPER) {
        agv_motor_params_paper(&core);
    } else {
        agv_motor_params_default(&core);
    }
    for (int k = 0; k < SIM_WHEELS; k++) {
        motor_from_core(&p->motor[k], &core);
    }
    p->supply_v = (double)core.supply_v;
    p->supply_resistance_ohm = 0.0;
    p->diode_drop_v = 0.7;
    p->jack_bearing_nm_s_rad = 0.0;

    const double r_m = 0.0762;
    agv_kin_geometry_paper(&p->geometry, (float)r_m, 0.30f, 0.25f);
    p->body_mass_kg = 100.0;
    p->wheel_mass_kg = 2.0;
    p->wheel_inertia_kg_m2 = 0.5 * p->wheel_mass_kg * r_m * r_m;
    p->body_yaw_inertia_kg_m2 = 9.417;
    p->gravity_m_s2 = 9.81;
    p->rolling_mu = 0.05;
    p->rolling_sign_speed_rad_s = 0.05;
    p->traction_mu = 0.5;
    p->slip_speed_m_s = 0.005;

    p->counts_per_motor_rev = 4096;
    p->gear_ratio = 24.0;
    p->counter_bits = 16;
    for (int k = 0; k < SIM_WHEELS; k++) {
        p->encoder_polarity[k] = 1;
    }
    p->max_substep_s = SIM_DEFAULT_SUBSTEP_S;
    p->seed = 1;
    return 0;
}

static bool fin(double v) { return isfinite(v); }
static bool pos(double v) { return isfinite(v) && v > 0.0; }
static bool nonneg(double v) { return isfinite(v) && v >= 0.0; }
static bool unit(int v) { return v == 1 || v == -1; }

int sim_plant_params_check(const sim_plant_params_t *p)
{
    if (p == NULL) {
        return -EINVAL;
    }
    for (int k = 0; k < SIM_WHEELS; k++) {
        const sim_motor_params_t *m = &p->motor[k];
        if (!pos(m->resistance_ohm) || !pos(m->inductance_h) || !pos(m->torque_const_nm_a) ||
            !pos(m->back_emf_v_s_rad) || !pos(m->inertia_kg_m2) ||
            !nonneg(m->viscous_nm_s_rad)) {
            return -EINVAL;
        }
        const agv_wheel_geometry_t *w = &p->geometry.wheel[k];
        if (!unit(w->x_sign) || !unit(w->y_sign) || !unit(w->roller_sign) ||
            !unit(w->spin_sign) || !unit(p->encoder_polarity[k]) ||
            !fin(p->normal_load_n[k])) {
            return -EINVAL;
        }
    }
    if (!nonneg(p->wheel_inertia_kg_m2) || !pos(p->supply_v) ||
        !nonneg(p->supply_resistance_ohm) || !nonneg(p->diode_drop_v) ||
        !nonneg(p->jack_bearing_nm_s_rad) || !pos((double)p->geometry.wheel_radius_m) ||
        !pos((double)p->geometry.half_wheelbase_m) || !pos((double)p->geometry.half_track_m) ||
        !pos(p->body_mass_kg) || !nonneg(p->wheel_mass_kg) ||
        !pos(p->body_yaw_inertia_kg_m2) || !pos(p->gravity_m_s2) || !nonneg(p->rolling_mu) ||
        !pos(p->rolling_sign_speed_rad_s) || !nonneg(p->traction_mu) ||
        !pos(p->slip_speed_m_s) || p->counts_per_motor_rev == 0 || !pos(p->gear_ratio) ||
        (p->counter_bits != 16 && p->counter_bits != 32) ||
        !nonneg(p->current_noise_sigma_a) || !nonneg(p->current_lsb_a) ||
        !nonneg(p->current_full_scale_a) || !nonneg(p->supply_noise_sigma_v) ||
        !nonneg(p->supply_lsb_v) || !pos(p->max_substep_s) || p->max_substep_s > 1e-3) {
        return -EINVAL;
    }
    return 0;
}

static void derive(sim_plant_t *pl)
{
    const sim_plant_params_t *p = &pl->p;
    const double a = (double)p->geometry.half_wheelbase_m;
    const double b = (double)p->geometry.half_track_m;
    pl->mass_kg = p->body_mass_kg + 4.0 * p->wheel_mass_kg;
    pl->yaw_inertia_kg_m2 = p->body_yaw_inertia_kg_m2;
    for (int k = 0; k < SIM_WHEELS; k++) {
        const agv_wheel_geometry_t *w = &p->geometry.wheel[k];
        const double xk = (double)w->x_sign * a;
        const double yk = (double)w->y_sign * b;
        const double h = (double)w->roller_sign;
        pl->yaw_inertia_kg_m2 += p->wheel_mass_kg * (xk * xk + yk * yk);
        pl->k_row[k][0] = 1.0;
        pl->k_row[k][1] = h;
        pl->k_row[k][2] = h * xk - yk;
        pl->spin[k] = (double)w->spin_sign;
        pl->normal_n[k] = p->normal_load_n[k] > 0.0 ? p->normal_load_n[k]
                                                    : pl->mass_kg * p->gravity_m_s2 / 4.0;
        pl->g_max_n[k] = p->traction_mu * pl->normal_n[k] / sqrt(2.0);
        pl->wheel_j_kg_m2[k] = p->motor[k].inertia_kg_m2 + p->wheel_inertia_kg_m2;
    }
    pl->rad_per_count =
        2.0 * PI_D / ((double)p->counts_per_motor_rev * p->gear_ratio);
}

/* ---- time windows -------------------------------------------------------------------- */

/* A window covers the interval (start, end]: a value "at t" describes the
 * interval that ends at t (a sub-step ending at t, a sample taken at t). */
static bool in_window(int64_t t_ns, int64_t start_ns, int64_t end_ns)
{
    return t_ns > start_ns && t_ns <= end_ns;
}

static double source_at(const sim_plant_t *pl, int64_t t_ns)
{
    const sim_plant_faults_t *f = &pl->faults;
    return in_window(t_ns, f->sag_start_ns, f->sag_end_ns) ? f->sag_supply_v : pl->p.supply_v;
}

static int64_t duration_ns(double duration_s)
{
    if (isnan(duration_s) || duration_s <= 0.0) {
        return 0;
    }
    if (duration_s > 9.0e9) { /* beyond ~285 years: until cleared */
        return -1;
    }
    return (int64_t)llround(duration_s * 1e9);
}

/* ---- model ------------------------------------------------------------------------------ */

/* Decides each motor's electrical mode for the coming sub-step from the
 * present state. */
static void build_ctx(const sim_plant_t *pl, double source_v, ctx_t *c)
{
    const sim_plant_params_t *p = &pl->p;
    c->source_v = source_v;
    c->ground = pl->support == SIM_ON_GROUND;
    /* Bus estimate for the back-EMF test of open bridges: drive and conducting
     * loads only, from the present currents. */
    double draw = 0.0;
    for (int k = 0; k < SIM_WHEELS; k++) {
        c->stalled[k] = pl->faults.motor_stalled[k];
        c->sgn[k] = 0.0;
        c->bus_gain[k] = 0.0;
        c->bus_draw[k] = 0.0;
        switch (pl->mode[k]) {
        case AGV_BRIDGE_DRIVE:
            c->emode[k] = E_DRIVE;
            c->bus_gain[k] = pl->duty[k];
            c->bus_draw[k] = pl->duty[k];
            draw += pl->duty[k] * pl->i_a[k];
            break;
        case AGV_BRIDGE_BRAKE:
            c->emode[k] = E_SHORT;
            break;
        case AGV_BRIDGE_COAST:
        default:
            if (pl->i_a[k] != 0.0) {
                c->emode[k] = E_DIODE;
                c->sgn[k] = pl->i_a[k] > 0.0 ? 1.0 : -1.0;
                draw -= fabs(pl->i_a[k]);
            } else {
                c->emode[k] = E_OPEN;
            }
            break;
        }
    }
    const double bus_est = source_v - p->supply_resistance_ohm * draw;
    for (int k = 0; k < SIM_WHEELS; k++) {
        if (c->emode[k] == E_OPEN) {
            /* With i = 0 the terminals float at the back-EMF; beyond the
             * clamp the diodes start conducting (current against the EMF). */
            const double emf = p->motor[k].back_emf_v_s_rad * pl->w_rad_s[k];
            if (fabs(emf) > bus_est + 2.0 * p->diode_drop_v) {
                c->emode[k] = E_DIODE;
                c->sgn[k] = emf > 0.0 ? -1.0 : 1.0;
            }
        }
        if (c->emode[k] == E_DIODE) {
            c->bus_gain[k] = -c->sgn[k];
            c->bus_draw[k] = -c->sgn[k];
        }
    }
}

/*
 * Right-hand side f(y) and, if jac != NULL, its Jacobian with respect to the
 * velocity states (the dependence on theta through R(theta) is left out: the
 * ROS2 scheme keeps order 2 for any Jacobian approximation).
 */
static void eval(const sim_plant_t *pl, const ctx_t *c, const double y[NY], double f[NY],
                 double jac[NV][NV], eval_out_t *out)
{
    const sim_plant_params_t *p = &pl->p;
    const double r = (double)p->geometry.wheel_radius_m;
    const double *v = y;
    const double *ps = y + NV;
    const double th = ps[IPOSE + 2];
    const double ct = cos(th), st = sin(th);
    const double *q = v + IQ;

    if (jac != NULL) {
        memset(jac, 0, sizeof(double) * NV * NV);
    }

    /* Supply: V_bus = V_source - R_s I_supply with I_supply linear in i. */
    double draw = 0.0;
    for (int k = 0; k < SIM_WHEELS; k++) {
        draw += c->bus_draw[k] * v[II + k];
    }
    const double bus_v = c->source_v - p->supply_resistance_ohm * draw;

    double qf[3] = {0.0, 0.0, 0.0};
    double fb[2] = {0.0, 0.0};
    const double minv[3] = {1.0 / pl->mass_kg, 1.0 / pl->mass_kg,
                            1.0 / pl->yaw_inertia_kg_m2};

    for (int k = 0; k < SIM_WHEELS; k++) {
        const sim_motor_params_t *m = &p->motor[k];
        const double w = v[IW + k];
        const double i = v[II + k];
        const double *kr = pl->k_row[k];
        /* m_k = k_k R(theta): the no-slip row in world velocities. */
        const double mk[3] = {kr[0] * ct - kr[1] * st, kr[0] * st + kr[1] * ct, kr[2]};

        double g = 0.0, gp = 0.0, slip = 0.0, roll, droll;
        if (c->ground) {
            slip = r * pl->spin[k] * w - (mk[0] * q[0] + mk[1] * q[1] + mk[2] * q[2]);
            const double t = tanh(slip / p->slip_speed_m_s);
            g = pl->g_max_n[k] * t;
            gp = pl->g_max_n[k] / p->slip_speed_m_s * (1.0 - t * t);
            const double tr = p->rolling_mu * pl->normal_n[k] * r;
            const double tw = tanh(w / p->rolling_sign_speed_rad_s);
            roll = tr * tw;
            droll = tr / p->rolling_sign_speed_rad_s * (1.0 - tw * tw);
        } else {
            roll = p->jack_bearing_nm_s_rad * w;
            droll = p->jack_bearing_nm_s_rad;
        }

        /* Terminal voltage. */
        double vt;
        switch (c->emode[k]) {
        case E_DRIVE:
            vt = pl->duty[k] * bus_v;
            break;
        case E_DIODE:
            vt = -c->sgn[k] * (bus_v + 2.0 * p->diode_drop_v);
            break;
        case E_OPEN:
            vt = m->back_emf_v_s_rad * w; /* what a voltmeter would show */
            break;
        case E_SHORT:
        default:
            vt = 0.0;
            break;
        }

        const double jw = pl->wheel_j_kg_m2[k];
        if (c->stalled[k]) {
            f[IW + k] = 0.0;
        } else {
            f[IW + k] = (m->torque_const_nm_a * i - m->viscous_nm_s_rad * w -
                         pl->spin[k] * r * g - roll - pl->load_torque_nm[k]) / jw;
            if (jac != NULL) {
                jac[IW + k][IW + k] = (-m->viscous_nm_s_rad - r * r * gp - droll) / jw;
                jac[IW + k][II + k] = m->torque_const_nm_a / jw;
                for (int a = 0; a < 3; a++) {
                    jac[IW + k][IQ + a] = pl->spin[k] * r * gp * mk[a] / jw;
                }
            }
        }

        if (c->emode[k] == E_OPEN) {
            f[II + k] = 0.0;
        } else {
            f[II + k] = (vt - m->resistance_ohm * i - m->back_emf_v_s_rad * w) / m->inductance_h;
            if (jac != NULL) {
                jac[II + k][IW + k] = -m->back_emf_v_s_rad / m->inductance_h;
                jac[II + k][II + k] = -m->resistance_ohm / m->inductance_h;
                for (int j = 0; j < SIM_WHEELS; j++) {
                    jac[II + k][II + j] -= p->supply_resistance_ohm * c->bus_gain[k] *
                                           c->bus_draw[j] / m->inductance_h;
                }
            }
        }

        /* Body: generalised force g_k m_k^T in world coordinates. */
        for (int a = 0; a < 3; a++) {
            qf[a] += g * mk[a];
        }
        fb[0] += g * kr[0];
        fb[1] += g * kr[1];
        if (jac != NULL && c->ground) {
            for (int a = 0; a < 3; a++) {
                if (!c->stalled[k]) {
                    jac[IQ + a][IW + k] += minv[a] * gp * r * pl->spin[k] * mk[a];
                }
                for (int b2 = 0; b2 < 3; b2++) {
                    jac[IQ + a][IQ + b2] -= minv[a] * gp * mk[a] * mk[b2];
                }
            }
        }

        f[NV + IPHI + k] = w;
        if (out != NULL) {
            out->v_term[k] = vt;
            out->g[k] = g;
            out->slip[k] = slip;
            out->roll[k] = roll;
        }
    }

    for (int a = 0; a < 3; a++) {
        f[IQ + a] = c->ground ? qf[a] * minv[a] : 0.0;
        f[NV + IPOSE + a] = q[a];
    }
    if (!c->ground && jac != NULL) {
        for (int a = 0; a < 3; a++) {
            for (int b2 = 0; b2 < NV; b2++) {
                jac[IQ + a][b2] = 0.0;
            }
        }
    }
    if (out != NULL) {
        out->bus_v = bus_v;
        out->supply_a = draw;
        for (int a = 0; a < 3; a++) {
            out->q_world[a] = qf[a];
        }
        out->f_body[0] = fb[0];
        out->f_body[1] = fb[1];
    }
}

/* LU with partial pivoting of an NV x NV matrix, in place. Returns false if
 * singular (cannot happen for I - gamma h J of this dissipative system, but
 * guarded anyway). */
static bool lu_factor(double a[NV][NV], int piv[NV])
{
    for (int col = 0; col < NV; col++) {
        int best = col;
        for (int r = col + 1; r < NV; r++) {
            if (fabs(a[r][col]) > fabs(a[best][col])) {
                best = r;
            }
        }
        piv[col] = best;
        if (a[best][col] == 0.0) {
            return false;
        }
        if (best != col) {
            for (int j = 0; j < NV; j++) {
                double t = a[col][j];
                a[col][j] = a[best][j];
                a[best][j] = t;
            }
        }
        for (int r = col + 1; r < NV; r++) {
            double l = a[r][col] / a[col][col];
            a[r][col] = l;
            if (l != 0.0) {
                for (int j = col + 1; j < NV; j++) {
                    a[r][j] -= l * a[col][j];
                }
            }
        }
    }
    return true;
}

static void lu_solve(double a[NV][NV], const int piv[NV], double x[NV])
{
    for (int col = 0; col < NV; col++) {
        if (piv[col] != col) {
            double t = x[col];
            x[col] = x[piv[col]];
            x[piv[col]] = t;
        }
        for (int r = col + 1; r < NV; r++) {
            x[r] -= a[r][col] * x[col];
        }
    }
    for (int r = NV - 1; r >= 0; r--) {
        double s = x[r];
        for (int j = r + 1; j < NV; j++) {
            s -= a[r][j] * x[j];
        }
        x[r] = s / a[r][r];
    }
}

static void pack(const sim_plant_t *pl, double y[NY])
{
    for (int k = 0; k < SIM_WHEELS; k++) {
        y[IW + k] = pl->w_rad_s[k];
        y[II + k] = pl->i_a[k];
        y[NV + IPHI + k] = pl->phi_rad[k];
    }
    for (int a = 0; a < 3; a++) {
        y[IQ + a] = pl->qdot[a];
        y[NV + IPOSE + a] = pl->pose[a];
    }
}

static void unpack(sim_plant_t *pl, const double y[NY])
{
    for (int k = 0; k < SIM_WHEELS; k++) {
        pl->w_rad_s[k] = y[IW + k];
        pl->i_a[k] = y[II + k];
        pl->phi_rad[k] = y[NV + IPHI + k];
    }
    for (int a = 0; a < 3; a++) {
        pl->qdot[a] = y[IQ + a];
        pl->pose[a] = y[NV + IPOSE + a];
    }
}

/* Position rows of (I - gamma h J) k = rhs: k_pos = rhs_pos + gamma h P k_vel,
 * P mapping W_k -> phi_k and qdot -> pose. */
static void finish_positions(double k[NY], double gh)
{
    for (int j = 0; j < SIM_WHEELS; j++) {
        k[NV + IPHI + j] += gh * k[IW + j];
    }
    for (int a = 0; a < 3; a++) {
        k[NV + IPOSE + a] += gh * k[IQ + a];
    }
}

/* One ROS2 sub-step of length h with the source voltage of that interval. */
static void substep(sim_plant_t *pl, double h, double source_v)
{
    ctx_t c;
    build_ctx(pl, source_v, &c);

    double y[NY], f1[NY], f2[NY], k1[NY], k2[NY], y2[NY];
    double wm[NV][NV];
    int piv[NV];
    pack(pl, y);
    eval(pl, &c, y, f1, wm, NULL);

    const double gh = ROS2_GAMMA * h;
    for (int r = 0; r < NV; r++) {
        for (int j = 0; j < NV; j++) {
            wm[r][j] = (r == j ? 1.0 : 0.0) - gh * wm[r][j];
        }
    }
    if (!lu_factor(wm, piv)) {
        return; /* unreachable for valid parameters; leave the state as is */
    }

    memcpy(k1, f1, sizeof k1);
    lu_solve(wm, piv, k1);
    finish_positions(k1, gh);

    for (int j = 0; j < NY; j++) {
        y2[j] = y[j] + h * k1[j];
    }
    eval(pl, &c, y2, f2, NULL, NULL);
    for (int j = 0; j < NY; j++) {
        k2[j] = f2[j] - 2.0 * k1[j];
    }
    lu_solve(wm, piv, k2);
    finish_positions(k2, gh);

    for (int j = 0; j < NY; j++) {
        y[j] += h * (1.5 * k1[j] + 0.5 * k2[j]);
    }
    unpack(pl, y);

    /* Discrete constraints. */
    for (int k = 0; k < SIM_WHEELS; k++) {
        if (c.stalled[k]) {
            pl->w_rad_s[k] = 0.0;
        }
        if (c.emode[k] == E_OPEN) {
            pl->i_a[k] = 0.0;
        } else if (c.emode[k] == E_DIODE && c.sgn[k] * pl->i_a[k] <= 0.0) {
            pl->i_a[k] = 0.0; /* the diodes stop conducting; the current never reverses */
        }
    }
    if (!c.ground) {
        pl->qdot[0] = pl->qdot[1] = pl->qdot[2] = 0.0;
    }
}

/* ---- sensors ---------------------------------------------------------------------------- */

static double quantise(double x, double lsb, double full_scale)
{
    if (lsb > 0.0) {
        x = floor(x / lsb + 0.5) * lsb;
    }
    if (full_scale > 0.0) {
        x = fmin(fmax(x, -full_scale), full_scale);
    }
    return x;
}

static void present_outputs(const sim_plant_t *pl, eval_out_t *out)
{
    ctx_t c;
    double y[NY], f[NY];
    build_ctx(pl, source_at(pl, pl->time_ns), &c);
    pack(pl, y);
    eval(pl, &c, y, f, NULL, out);
}

void sim_plant_sample_sensors(sim_plant_t *plant)
{
    if (plant == NULL) {
        return;
    }
    const sim_plant_params_t *p = &plant->p;
    sim_plant_faults_t *fl = &plant->faults;
    const uint64_t mask = p->counter_bits == 16 ? 0xFFFFull : 0xFFFFFFFFull;
    eval_out_t out;
    present_outputs(plant, &out);

    for (int k = 0; k < SIM_WHEELS; k++) {
        if (!fl->encoder_dead[k]) {
            double c = floor((double)p->encoder_polarity[k] * plant->phi_rad[k] /
                             plant->rad_per_count);
            /* Beyond +-2^62 counts the angle is meaningless; keep the cast defined. */
            c = fmin(fmax(c, -4.6e18), 4.6e18);
            int64_t n = (int64_t)c + (int64_t)p->encoder_offset[k] + fl->encoder_glitch_counts[k];
            if (fl->encoder_jitter_counts[k] > 0) {
                const uint64_t span = 2ull * fl->encoder_jitter_counts[k] + 1ull;
                n += (int64_t)(rng_next(plant) % span) - (int64_t)fl->encoder_jitter_counts[k];
            }
            plant->sensors.encoder_counts[k] = (uint32_t)((uint64_t)n & mask);
        }
        double i = plant->i_a[k];
        if (p->current_noise_sigma_a > 0.0) {
            i += p->current_noise_sigma_a * rng_gauss(plant);
        }
        if (in_window(plant->time_ns, fl->current_spike_start_ns[k], fl->current_spike_end_ns[k])) {
            i += fl->current_spike_a[k];
        }
        plant->sensors.current_a[k] = quantise(i, p->current_lsb_a, p->current_full_scale_a);
    }
    double vs = out.bus_v;
    if (p->supply_noise_sigma_v > 0.0) {
        vs += p->supply_noise_sigma_v * rng_gauss(plant);
    }
    plant->sensors.supply_v = quantise(vs, p->supply_lsb_v, 0.0);
}

/* ---- life cycle -------------------------------------------------------------------------- */

int sim_plant_init(sim_plant_t *plant, const sim_plant_params_t *p)
{
    if (plant == NULL || sim_plant_params_check(p) != 0) {
        return -EINVAL;
    }
    memset(plant, 0, sizeof *plant);
    plant->p = *p;
    derive(plant);
    sim_plant_reset(plant);
    return 0;
}

void sim_plant_reset(sim_plant_t *plant)
{
    if (plant == NULL) {
        return;
    }
    for (int k = 0; k < SIM_WHEELS; k++) {
        plant->w_rad_s[k] = 0.0;
        plant->i_a[k] = 0.0;
        plant->phi_rad[k] = 0.0;
        plant->mode[k] = AGV_BRIDGE_COAST;
        plant->duty[k] = 0.0;
        plant->load_torque_nm[k] = 0.0;
    }
    for (int a = 0; a < 3; a++) {
        plant->pose[a] = 0.0;
        plant->qdot[a] = 0.0;
    }
    plant->time_ns = 0;
    plant->support = SIM_ON_GROUND;
    memset(&plant->sensors, 0, sizeof plant->sensors);
    plant->rng = plant->p.seed;
    plant->gauss_spare = 0.0;
    plant->gauss_has_spare = false;
    sim_plant_fault_clear_all(plant);
    sim_plant_sample_sensors(plant);
}

/* ---- inputs -------------------------------------------------------------------------------- */

void sim_plant_set_bridge(sim_plant_t *plant, unsigned wheel, agv_bridge_mode_t mode,
                          double duty)
{
    if (plant == NULL || wheel >= SIM_WHEELS) {
        return;
    }
    if (mode != AGV_BRIDGE_DRIVE && mode != AGV_BRIDGE_BRAKE) {
        mode = AGV_BRIDGE_COAST; /* unknown modes fail safe: bridge open */
    }
    if (!isfinite(duty)) {
        duty = 0.0;
    }
    plant->mode[wheel] = mode;
    plant->duty[wheel] = mode == AGV_BRIDGE_DRIVE ? fmin(fmax(duty, -1.0), 1.0) : 0.0;
}

void sim_plant_set_bridges(sim_plant_t *plant, agv_bridge_mode_t mode,
                           const double duty[SIM_WHEELS])
{
    if (plant == NULL) {
        return;
    }
    for (unsigned k = 0; k < SIM_WHEELS; k++) {
        sim_plant_set_bridge(plant, k, mode, duty != NULL ? duty[k] : 0.0);
    }
}

void sim_plant_set_load_torque(sim_plant_t *plant, unsigned wheel, double torque_nm)
{
    if (plant != NULL && wheel < SIM_WHEELS && isfinite(torque_nm)) {
        plant->load_torque_nm[wheel] = torque_nm;
    }
}

void sim_plant_set_support(sim_plant_t *plant, sim_support_t support)
{
    if (plant == NULL) {
        return;
    }
    plant->support = support == SIM_JACK_STAND ? SIM_JACK_STAND : SIM_ON_GROUND;
    if (plant->support == SIM_JACK_STAND) {
        plant->qdot[0] = plant->qdot[1] = plant->qdot[2] = 0.0;
    }
}

/* ---- state set-up ------------------------------------------------------------------------ */

void sim_plant_set_pose(sim_plant_t *plant, double x_m, double y_m, double theta_rad)
{
    if (plant != NULL && fin(x_m) && fin(y_m) && fin(theta_rad)) {
        plant->pose[0] = x_m;
        plant->pose[1] = y_m;
        plant->pose[2] = theta_rad;
    }
}

void sim_plant_set_world_velocity(sim_plant_t *plant, double xdot_m_s, double ydot_m_s,
                                  double thetadot_rad_s)
{
    if (plant != NULL && plant->support == SIM_ON_GROUND && fin(xdot_m_s) && fin(ydot_m_s) &&
        fin(thetadot_rad_s)) {
        plant->qdot[0] = xdot_m_s;
        plant->qdot[1] = ydot_m_s;
        plant->qdot[2] = thetadot_rad_s;
    }
}

void sim_plant_set_wheel_speeds(sim_plant_t *plant, const double w_rad_s[SIM_WHEELS])
{
    if (plant == NULL || w_rad_s == NULL) {
        return;
    }
    for (int k = 0; k < SIM_WHEELS; k++) {
        if (fin(w_rad_s[k]) && !plant->faults.motor_stalled[k]) {
            plant->w_rad_s[k] = w_rad_s[k];
        }
    }
}

void sim_plant_match_wheels_to_body(sim_plant_t *plant)
{
    if (plant == NULL) {
        return;
    }
    const double r = (double)plant->p.geometry.wheel_radius_m;
    const double th = plant->pose[2];
    const double ct = cos(th), st = sin(th);
    const double nu[3] = {ct * plant->qdot[0] + st * plant->qdot[1],
                          -st * plant->qdot[0] + ct * plant->qdot[1], plant->qdot[2]};
    double w[SIM_WHEELS];
    for (int k = 0; k < SIM_WHEELS; k++) {
        const double *kr = plant->k_row[k];
        w[k] = plant->spin[k] * (kr[0] * nu[0] + kr[1] * nu[1] + kr[2] * nu[2]) / r;
    }
    sim_plant_set_wheel_speeds(plant, w);
}

void sim_plant_set_wheel_angle(sim_plant_t *plant, unsigned wheel, double angle_rad)
{
    if (plant != NULL && wheel < SIM_WHEELS && fin(angle_rad)) {
        plant->phi_rad[wheel] = angle_rad;
    }
}

void sim_plant_set_currents(sim_plant_t *plant, const double i_a[SIM_WHEELS])
{
    if (plant == NULL || i_a == NULL) {
        return;
    }
    for (int k = 0; k < SIM_WHEELS; k++) {
        if (fin(i_a[k])) {
            plant->i_a[k] = i_a[k];
        }
    }
}

/* ---- simulation -------------------------------------------------------------------------- */

unsigned sim_plant_substeps(const sim_plant_t *plant, double dt_s)
{
    if (plant == NULL || !(dt_s > 0.0) || !(dt_s <= 1.0)) {
        return 0;
    }
    /* The small allowance keeps 1 ms / 50 us at 20, not 21, despite rounding. */
    double n = ceil(dt_s / plant->p.max_substep_s - 1e-9);
    return n < 1.0 ? 1u : (unsigned)n;
}

int sim_plant_step(sim_plant_t *plant, double dt_s)
{
    const unsigned n = sim_plant_substeps(plant, dt_s);
    if (n == 0) {
        return -EINVAL;
    }
    const int64_t t0 = plant->time_ns;
    const int64_t dt_ns = (int64_t)llround(dt_s * 1e9);
    const double h = dt_s / (double)n;
    for (unsigned s = 0; s < n; s++) {
        const int64_t t_end = t0 + (dt_ns * (int64_t)(s + 1)) / (int64_t)n;
        substep(plant, h, source_at(plant, t_end));
    }
    plant->time_ns = t0 + dt_ns;
    sim_plant_sample_sensors(plant);
    return 0;
}

double sim_plant_time_s(const sim_plant_t *plant)
{
    return plant != NULL ? (double)plant->time_ns * 1e-9 : 0.0;
}

/* ---- sensors (latched) ------------------------------------------------------------------ */

const sim_plant_sensors_t *sim_plant_sensors(const sim_plant_t *plant)
{
    return plant != NULL ? &plant->sensors : NULL;
}

void sim_plant_read_encoders(const sim_plant_t *plant, uint32_t counts[SIM_WHEELS])
{
    if (plant != NULL && counts != NULL) {
        memcpy(counts, plant->sensors.encoder_counts, sizeof plant->sensors.encoder_counts);
    }
}

void sim_plant_read_currents(const sim_plant_t *plant, double current_a[SIM_WHEELS])
{
    if (plant != NULL && current_a != NULL) {
        memcpy(current_a, plant->sensors.current_a, sizeof plant->sensors.current_a);
    }
}

double sim_plant_read_supply(const sim_plant_t *plant)
{
    return plant != NULL ? plant->sensors.supply_v : (double)NAN;
}

double sim_plant_rad_per_count(const sim_plant_t *plant)
{
    return plant != NULL ? plant->rad_per_count : (double)NAN;
}

/* ---- truth -------------------------------------------------------------------------------- */

void sim_plant_truth(const sim_plant_t *plant, sim_plant_truth_t *t)
{
    if (plant == NULL || t == NULL) {
        return;
    }
    eval_out_t out;
    present_outputs(plant, &out);
    memset(t, 0, sizeof *t);
    t->time_s = sim_plant_time_s(plant);
    t->x_m = plant->pose[0];
    t->y_m = plant->pose[1];
    t->theta_unwrapped_rad = plant->pose[2];
    double th = remainder(plant->pose[2], 2.0 * PI_D); /* [-pi, pi] */
    t->theta_rad = th <= -PI_D ? th + 2.0 * PI_D : th;
    t->xdot_m_s = plant->qdot[0];
    t->ydot_m_s = plant->qdot[1];
    t->thetadot_rad_s = plant->qdot[2];
    const double ct = cos(plant->pose[2]), st = sin(plant->pose[2]);
    t->vx_m_s = ct * plant->qdot[0] + st * plant->qdot[1];
    t->vy_m_s = -st * plant->qdot[0] + ct * plant->qdot[1];
    t->wz_rad_s = plant->qdot[2];
    double ke = 0.5 * plant->mass_kg * (plant->qdot[0] * plant->qdot[0] + plant->qdot[1] * plant->qdot[1]) +
                0.5 * plant->yaw_inertia_kg_m2 * plant->qdot[2] * plant->qdot[2];
    for (int k = 0; k < SIM_WHEELS; k++) {
        const sim_motor_params_t *m = &plant->p.motor[k];
        t->wheel_rad_s[k] = plant->w_rad_s[k];
        t->wheel_angle_rad[k] = plant->phi_rad[k];
        t->current_a[k] = plant->i_a[k];
        t->terminal_v[k] = out.v_term[k];
        t->contact_force_n[k] = out.g[k];
        t->slip_m_s[k] = out.slip[k];
        t->rolling_torque_nm[k] = out.roll[k];
        t->motor_torque_nm[k] = m->torque_const_nm_a * plant->i_a[k];
        ke += 0.5 * plant->wheel_j_kg_m2[k] * plant->w_rad_s[k] * plant->w_rad_s[k] +
              0.5 * m->inductance_h * plant->i_a[k] * plant->i_a[k];
    }
    t->bus_v = out.bus_v;
    t->supply_current_a = out.supply_a;
    t->force_world_n[0] = out.q_world[0];
    t->force_world_n[1] = out.q_world[1];
    t->moment_nm = out.q_world[2];
    t->force_body_n[0] = out.f_body[0];
    t->force_body_n[1] = out.f_body[1];
    t->kinetic_energy_j = ke;
}

double sim_plant_mass_kg(const sim_plant_t *plant)
{
    return plant != NULL ? plant->mass_kg : (double)NAN;
}

double sim_plant_yaw_inertia_kg_m2(const sim_plant_t *plant)
{
    return plant != NULL ? plant->yaw_inertia_kg_m2 : (double)NAN;
}

double sim_plant_wheel_inertia_kg_m2(const sim_plant_t *plant, unsigned wheel)
{
    return plant != NULL && wheel < SIM_WHEELS ? plant->wheel_j_kg_m2[wheel] : (double)NAN;
}

double sim_plant_traction_limit_n(const sim_plant_t *plant, unsigned wheel)
{
    return plant != NULL && wheel < SIM_WHEELS ? plant->g_max_n[wheel] : (double)NAN;
}

/* ---- faults ------------------------------------------------------------------------------ */

void sim_plant_fault_encoder_dead(sim_plant_t *plant, unsigned wheel, bool dead)
{
    if (plant != NULL && wheel < SIM_WHEELS) {
        plant->faults.encoder_dead[wheel] = dead;
    }
}

void sim_plant_fault_motor_stall(sim_plant_t *plant, unsigned wheel, bool stalled)
{
    if (plant != NULL && wheel < SIM_WHEELS) {
        plant->faults.motor_stalled[wheel] = stalled;
        if (stalled) {
            plant->w_rad_s[wheel] = 0.0; /* locked now: the rotor's energy is lost */
        }
    }
}

void sim_plant_fault_current_spike(sim_plant_t *plant, unsigned wheel, double spike_a,
                                   double duration_s)
{
    if (plant == NULL || wheel >= SIM_WHEELS || !fin(spike_a)) {
        return;
    }
    const int64_t d = duration_ns(duration_s);
    plant->faults.current_spike_a[wheel] = spike_a;
    plant->faults.current_spike_start_ns[wheel] = plant->time_ns;
    plant->faults.current_spike_end_ns[wheel] = d < 0 ? INT64_MAX : plant->time_ns + d;
}

void sim_plant_fault_supply_sag(sim_plant_t *plant, double supply_v, double duration_s)
{
    if (plant == NULL || !nonneg(supply_v)) {
        return;
    }
    const int64_t d = duration_ns(duration_s);
    plant->faults.sag_supply_v = supply_v;
    plant->faults.sag_start_ns = plant->time_ns;
    plant->faults.sag_end_ns = d < 0 ? INT64_MAX : plant->time_ns + d;
}

void sim_plant_fault_encoder_glitch(sim_plant_t *plant, unsigned wheel, int32_t counts)
{
    if (plant != NULL && wheel < SIM_WHEELS) {
        plant->faults.encoder_glitch_counts[wheel] += counts;
    }
}

void sim_plant_fault_encoder_jitter(sim_plant_t *plant, unsigned wheel, uint32_t counts)
{
    if (plant != NULL && wheel < SIM_WHEELS) {
        plant->faults.encoder_jitter_counts[wheel] = counts;
    }
}

void sim_plant_fault_clear_all(sim_plant_t *plant)
{
    if (plant == NULL) {
        return;
    }
    /* All-zero windows (0, 0] are empty: no spike, no sag. */
    memset(&plant->faults, 0, sizeof plant->faults);
}
