/*
 * The plant's equations of motion and their integration (see plant.h for
 * the model and docs/model.md for how they relate to the paper's equations).
 */
#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "plant/plant_internal.h"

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

static const double ROS2_GAMMA = 1.7071067811865475; /* 1 + 1/sqrt(2): L-stable */

/* ---- model ------------------------------------------------------------------------------ */

void plant_build_ctx(const sim_plant_t *pl, double source_v, plant_ctx_t *c)
{
    const sim_plant_params_t *p = &pl->p;
    c->source_v = source_v;
    c->ground = pl->support == SIM_ON_GROUND;
    /* Bus estimate for the back-EMF test of open bridges: drive and conducting
     * loads only, from the present currents. */
    double draw = 0.0;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        c->stalled[k] = pl->faults.motor_stalled[k];
        c->sgn[k] = 0.0;
        c->bus_gain[k] = 0.0;
        c->bus_draw[k] = 0.0;
        switch (pl->mode[k]) {
        case AGV_BRIDGE_DRIVE: {
            /* Swapped leads: the motor sees -duty; the supply draw is the same. */
            const double d = p->motor_reversed[k] ? -pl->duty[k] : pl->duty[k];
            c->emode[k] = E_DRIVE;
            c->bus_gain[k] = d;
            c->bus_draw[k] = d;
            draw += d * pl->i_a[k];
            break;
        }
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
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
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

/* One wheel's contact with the floor (or the stand's bearing): the contact
 * force g along the wheel's forward direction with dg/dslip, and the rolling
 * (or bearing) torque with its derivative in W. */
typedef struct {
    double slip, g, dg, roll, droll;
} wheel_contact_t;

static wheel_contact_t wheel_contact(const sim_plant_t *pl, const plant_ctx_t *c, int k, double w,
                                     const double mk[3], const double q[3])
{
    const sim_plant_params_t *p = &pl->p;
    const double r = (double)p->geometry.wheel_radius_m;
    wheel_contact_t t = {0.0, 0.0, 0.0, 0.0, 0.0};
    if (!c->ground) {
        t.roll = p->jack_bearing_nm_s_rad * w;
        t.droll = p->jack_bearing_nm_s_rad;
        return t;
    }
    t.slip = r * pl->spin[k] * w - (mk[0] * q[0] + mk[1] * q[1] + mk[2] * q[2]);
    const double ts = tanh(t.slip / p->slip_speed_m_s);
    t.g = pl->g_max_n[k] * ts;
    t.dg = pl->g_max_n[k] / p->slip_speed_m_s * (1.0 - ts * ts);
    const double tr = p->rolling_mu * pl->normal_n[k] * r;
    const double tw = tanh(w / p->rolling_sign_speed_rad_s);
    double ds;
    const double sf = plant_stribeck_factor(pl, w, &ds); /* stiction (friction.c) */
    t.roll = tr * tw * sf;
    t.droll = tr / p->rolling_sign_speed_rad_s * (1.0 - tw * tw) * sf + tr * tw * ds;
    return t;
}

static double terminal_voltage(const sim_plant_t *pl, const plant_ctx_t *c, int k, double w,
                               double bus_v)
{
    switch (c->emode[k]) {
    case E_DRIVE:
        return c->bus_gain[k] * bus_v; /* duty, sign of the wiring included */
    case E_DIODE:
        return -c->sgn[k] * (bus_v + 2.0 * pl->p.diode_drop_v);
    case E_OPEN:
        return pl->p.motor[k].back_emf_v_s_rad * w; /* what a voltmeter would show */
    case E_SHORT:
    default:
        return 0.0;
    }
}

/* Wheel k's two rows: J W' (Eq 15 with the contact and rolling torques) and
 * L i' (Eq 16), with their Jacobian rows. */
static void motor_rows(const sim_plant_t *pl, const plant_ctx_t *c, int k, const double *v,
                       const double mk[3], const wheel_contact_t *t, double vt, double f[NY],
                       double jac[NV][NV])
{
    const sim_plant_params_t *p = &pl->p;
    const sim_motor_params_t *m = &p->motor[k];
    const double r = (double)p->geometry.wheel_radius_m;
    const double w = v[IW + k];
    const double i = v[II + k];
    const double jw = pl->wheel_j_kg_m2[k];
    if (c->stalled[k]) {
        f[IW + k] = 0.0;
    } else {
        /* Coulomb friction of the drive train, smooth sign as the rolling's. */
        const double th = tanh(w / p->rolling_sign_speed_rad_s);
        const double tc = m->coulomb_nm * th;
        const double dtc = m->coulomb_nm * (1.0 - th * th) / p->rolling_sign_speed_rad_s;
        f[IW + k] = (m->torque_const_nm_a * i - m->viscous_nm_s_rad * w - tc -
                     pl->spin[k] * r * t->g - t->roll - pl->load_torque_nm[k]) / jw;
        if (jac != NULL) {
            jac[IW + k][IW + k] = (-m->viscous_nm_s_rad - dtc - r * r * t->dg - t->droll) / jw;
            jac[IW + k][II + k] = m->torque_const_nm_a / jw;
            for (int a = 0; a < 3; a++) {
                jac[IW + k][IQ + a] = pl->spin[k] * r * t->dg * mk[a] / jw;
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
            for (int j = 0; j < AGV_WHEEL_COUNT; j++) {
                jac[II + k][II + j] -= p->supply_resistance_ohm * c->bus_gain[k] *
                                       c->bus_draw[j] / m->inductance_h;
            }
        }
    }
}

/* The body's Jacobian rows from wheel k's contact: the generalised force
 * g_k m_k (world frame) depends on W_k and on the body velocity. */
static void body_jacobian(const sim_plant_t *pl, const plant_ctx_t *c, int k, const double mk[3],
                          double dg, const double minv[3], double jac[NV][NV])
{
    const double r = (double)pl->p.geometry.wheel_radius_m;
    for (int a = 0; a < 3; a++) {
        if (!c->stalled[k]) {
            jac[IQ + a][IW + k] += minv[a] * dg * r * pl->spin[k] * mk[a];
        }
        for (int b2 = 0; b2 < 3; b2++) {
            jac[IQ + a][IQ + b2] -= minv[a] * dg * mk[a] * mk[b2];
        }
    }
}

/*
 * The plant's right-hand side f(y) and, if jac != NULL, its Jacobian with
 * respect to the velocity states (the dependence on theta through R(theta)
 * is left out: the ROS2 scheme keeps order 2 for any Jacobian
 * approximation). Per wheel the motor rows; for the body Newton-Euler in the
 * world frame, M q' = sum g_k m_k with m_k = k_k R(theta) (the corrected
 * Eq 9-14, see plant.h).
 */
static void plant_rhs(const sim_plant_t *pl, const plant_ctx_t *c, const double y[NY], double f[NY],
                      double jac[NV][NV], plant_outputs_t *out)
{
    const sim_plant_params_t *p = &pl->p;
    const double *v = y;
    const double th = y[NV + IPOSE + 2];
    const double ct = cos(th), st = sin(th);
    const double *q = v + IQ;

    if (jac != NULL) {
        memset(jac, 0, sizeof(double) * NV * NV);
    }

    /* Supply: V_bus = V_source - R_s I_supply with I_supply linear in i. */
    double draw = 0.0;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        draw += c->bus_draw[k] * v[II + k];
    }
    const double bus_v = c->source_v - p->supply_resistance_ohm * draw;

    double qf[3] = {0.0, 0.0, 0.0};
    double fb[2] = {0.0, 0.0};
    const double minv[3] = {1.0 / pl->mass_kg, 1.0 / pl->mass_kg,
                            1.0 / pl->yaw_inertia_kg_m2};

    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const double w = v[IW + k];
        const double *kr = pl->k_row[k];
        /* m_k = k_k R(theta): the no-slip row in world velocities. */
        const double mk[3] = {kr[0] * ct - kr[1] * st, kr[0] * st + kr[1] * ct, kr[2]};
        const wheel_contact_t t = wheel_contact(pl, c, k, w, mk, q);
        const double vt = terminal_voltage(pl, c, k, w, bus_v);
        motor_rows(pl, c, k, v, mk, &t, vt, f, jac);

        /* Body: generalised force g_k m_k^T in world coordinates. */
        for (int a = 0; a < 3; a++) {
            qf[a] += t.g * mk[a];
        }
        fb[0] += t.g * kr[0];
        fb[1] += t.g * kr[1];
        if (jac != NULL && c->ground) {
            body_jacobian(pl, c, k, mk, t.dg, minv, jac);
        }

        f[NV + IPHI + k] = w;
        if (out != NULL) {
            out->v_term[k] = vt;
            out->g[k] = t.g;
            out->slip[k] = t.slip;
            out->roll[k] = t.roll;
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
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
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
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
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
    for (int j = 0; j < AGV_WHEEL_COUNT; j++) {
        k[NV + IPHI + j] += gh * k[IW + j];
    }
    for (int a = 0; a < 3; a++) {
        k[NV + IPOSE + a] += gh * k[IQ + a];
    }
}

/* SIM_ADC_MEAN, the reference integrator: the integrals of the sensors
 * over one sub-step of length h from the currents i0 at its start to those
 * at its end: the currents by the trapezoid rule, the supply RC exactly for
 * a bus voltage linear over the sub-step (the bus is linear in the
 * currents, V_source - R_s sum u_k i_k, with the modes of the sub-step). */
static void reference_adc(sim_plant_t *pl, const plant_ctx_t *c, double h,
                          const double i0[AGV_WHEEL_COUNT])
{
    double d0 = 0.0, d1 = 0.0;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        pl->adc_q[k] += 0.5 * h * (i0[k] + pl->i_a[k]);
        d0 += c->bus_draw[k] * i0[k];
        d1 += c->bus_draw[k] * pl->i_a[k];
    }
    const double rs = pl->p.supply_resistance_ohm;
    const double ua = c->source_v - rs * d0, ub = c->source_v - rs * d1;
    const double tau = pl->p.adc_supply_rc_s;
    if (!(tau > 0.0)) {
        pl->adc_s += 0.5 * h * (ua + ub);
        return;
    }
    /* v' = (u - v) / tau with u = ua + s t: v(t) = u(t) - tau s + (v0 - ua + tau s) e^(-t/tau). */
    const double sl = (ub - ua) / h;
    const double e = exp(-h / tau);
    const double a0 = pl->adc_rc_v - ua + tau * sl;
    pl->adc_s += 0.5 * h * (ua + ub) - tau * sl * h + a0 * tau * (1.0 - e);
    pl->adc_rc_v = ub - tau * sl + a0 * e;
}

/* One ROS2 sub-step of length h with the source voltage of that interval
 * (the reference integrator). */
static void plant_substep_reference(sim_plant_t *pl, double h, double source_v)
{
    plant_ctx_t c;
    plant_build_ctx(pl, source_v, &c);

    double y[NY], f1[NY], f2[NY], k1[NY], k2[NY], y2[NY];
    double wm[NV][NV];
    int piv[NV];
    double i0[AGV_WHEEL_COUNT];
    memcpy(i0, pl->i_a, sizeof i0);
    pack(pl, y);
    plant_rhs(pl, &c, y, f1, wm, NULL);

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
    plant_rhs(pl, &c, y2, f2, NULL, NULL);
    for (int j = 0; j < NY; j++) {
        k2[j] = f2[j] - 2.0 * k1[j];
    }
    lu_solve(wm, piv, k2);
    finish_positions(k2, gh);

    for (int j = 0; j < NY; j++) {
        y[j] += h * (1.5 * k1[j] + 0.5 * k2[j]);
    }
    unpack(pl, y);
    plant_apply_constraints(pl, &c);
    if (pl->p.adc_model == SIM_ADC_MEAN) {
        reference_adc(pl, &c, h, i0);
    }
}

void plant_apply_constraints(sim_plant_t *pl, const plant_ctx_t *c)
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        if (c->stalled[k]) {
            pl->w_rad_s[k] = 0.0;
        }
        if (c->emode[k] == E_OPEN) {
            pl->i_a[k] = 0.0;
        } else if (c->emode[k] == E_DIODE && c->sgn[k] * pl->i_a[k] <= 0.0) {
            pl->i_a[k] = 0.0; /* the diodes stop conducting; the current never reverses */
        }
    }
    if (!c->ground) {
        pl->qdot[0] = pl->qdot[1] = pl->qdot[2] = 0.0;
    }
}


void plant_present_outputs(const sim_plant_t *pl, plant_outputs_t *out)
{
    plant_ctx_t c;
    double y[NY], f[NY];
    plant_build_ctx(pl, plant_source_at(pl, pl->time_ns), &c);
    pack(pl, y);
    plant_rhs(pl, &c, y, f, NULL, out);
}

double plant_bus_voltage(const sim_plant_t *pl)
{
    if (pl->p.supply_resistance_ohm == 0.0) {
        return plant_source_at(pl, pl->time_ns); /* an ideal source (what follows gives) */
    }
    plant_ctx_t c;
    plant_build_ctx(pl, plant_source_at(pl, pl->time_ns), &c);
    double draw = 0.0;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        draw += c.bus_draw[k] * pl->i_a[k];
    }
    return c.source_v - pl->p.supply_resistance_ohm * draw;
}

double sim_plant_bus_voltage(const sim_plant_t *plant)
{
    return plant != NULL ? plant_bus_voltage(plant) : (double)NAN;
}

/* ---- simulation -------------------------------------------------------------------------- */

double sim_plant_substep_s(const sim_plant_t *plant)
{
    return plant != NULL ? plant->substep_s : (double)NAN;
}

unsigned sim_plant_substeps(const sim_plant_t *plant, double dt_s)
{
    if (plant == NULL || !(dt_s > 0.0) || !(dt_s <= 1.0)) {
        return 0;
    }
    /* The small allowance keeps 1 ms / 50 us at 20, not 21, despite rounding. */
    double n = ceil(dt_s / plant->substep_s - 1e-9);
    return n < 1.0 ? 1u : (unsigned)n;
}

/* The earliest supply-sag window edge in (t_a, t_b), else t_b. */
static int64_t next_source_edge(const sim_plant_t *pl, int64_t t_a, int64_t t_b)
{
    int64_t e = t_b;
    const int64_t edges[2] = {pl->faults.sag_start_ns, pl->faults.sag_end_ns};
    for (int k = 0; k < 2; k++) {
        if (edges[k] > t_a && edges[k] < e) {
            e = edges[k];
        }
    }
    return e;
}

static bool diode_conducting(const plant_ctx_t *c)
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        if (c->emode[k] == E_DIODE) {
            return true;
        }
    }
    return false;
}

/* The state a fast sub-step changes (to repeat it in halves). */
typedef struct {
    double w[AGV_WHEEL_COUNT], i[AGV_WHEEL_COUNT], phi[AGV_WHEEL_COUNT];
    double pose[3], qdot[3];
    double adc_q[AGV_WHEEL_COUNT], adc_rc_v, adc_s;
    double trig_theta, trig_cos, trig_sin;
    bool trig_valid;
} fast_saved_t;

#define FAST_MAX_HALVINGS 6 /* 1 ms down to 15.6 us */

static void fast_save(const sim_plant_t *pl, fast_saved_t *s)
{
    memcpy(s->w, pl->w_rad_s, sizeof s->w);
    memcpy(s->i, pl->i_a, sizeof s->i);
    memcpy(s->phi, pl->phi_rad, sizeof s->phi);
    memcpy(s->pose, pl->pose, sizeof s->pose);
    memcpy(s->qdot, pl->qdot, sizeof s->qdot);
    memcpy(s->adc_q, pl->adc_q, sizeof s->adc_q);
    s->adc_rc_v = pl->adc_rc_v;
    s->adc_s = pl->adc_s;
    s->trig_theta = pl->trig_theta;
    s->trig_cos = pl->trig_cos;
    s->trig_sin = pl->trig_sin;
    s->trig_valid = pl->trig_valid;
}

static void fast_restore(sim_plant_t *pl, const fast_saved_t *s)
{
    memcpy(pl->w_rad_s, s->w, sizeof s->w);
    memcpy(pl->i_a, s->i, sizeof s->i);
    memcpy(pl->phi_rad, s->phi, sizeof s->phi);
    memcpy(pl->pose, s->pose, sizeof s->pose);
    memcpy(pl->qdot, s->qdot, sizeof s->qdot);
    memcpy(pl->adc_q, s->adc_q, sizeof s->adc_q);
    pl->adc_rc_v = s->adc_rc_v;
    pl->adc_s = s->adc_s;
    pl->trig_theta = s->trig_theta;
    pl->trig_cos = s->trig_cos;
    pl->trig_sin = s->trig_sin;
    pl->trig_valid = s->trig_valid;
}

/* One piece (t_a, t_b] with the modes at t_a and the source of the piece;
 * repeated as two halves while the error estimate is above tolerance. */
static void fast_piece(sim_plant_t *pl, int64_t t_a, int64_t t_b, int depth,
                       const plant_ctx_t *built)
{
    plant_ctx_t c;
    if (built != NULL) {
        c = *built;
    } else {
        plant_build_ctx(pl, plant_source_at(pl, t_b), &c);
    }
    fast_saved_t saved;
    const bool may_split = depth < FAST_MAX_HALVINGS && t_b - t_a >= 2;
    if (may_split) {
        fast_save(pl, &saved);
    }
    const double err = plant_substep_fast(pl, (double)(t_b - t_a) * 1e-9, &c);
    if (err > 1.0 && may_split) {
        fast_restore(pl, &saved);
        const int64_t t_m = t_a + (t_b - t_a) / 2;
        fast_piece(pl, t_a, t_m, depth + 1, &c);
        fast_piece(pl, t_m, t_b, depth + 1, NULL);
    }
}

/* The fast integrator over one regular sub-step (t_a, t_b]: pieces split at
 * the supply-sag edges; while a diode conducts, the reference's grid of
 * SIM_DEFAULT_SUBSTEP_S within the tick [t0, t0 + dt] (n_fine pieces), so
 * that conduction ends at the same instants as in the reference. */
static void fast_interval(sim_plant_t *pl, int64_t t_a, int64_t t_b, int64_t t0, int64_t dt_ns,
                          int64_t n_fine)
{
    int64_t t = t_a;
    while (t < t_b) {
        int64_t t_end = next_source_edge(pl, t, t_b);
        plant_ctx_t c;
        plant_build_ctx(pl, plant_source_at(pl, t_end), &c);
        if (diode_conducting(&c) && n_fine > 1) {
            /* The next point of the fine grid after t. */
            const int64_t j = ((t - t0) * n_fine) / dt_ns + 1;
            int64_t t_grid = t0 + (dt_ns * j) / n_fine;
            if (t_grid <= t) {
                /* t is grid point j itself, rounded down (a tick that is not a
                 * multiple of n_fine ns): the next one, or the loop would not
                 * advance (found by the soak: a jittered tick while a diode
                 * conducts) */
                t_grid = t0 + (dt_ns * (j + 1)) / n_fine;
            }
            if (t_grid < t_end) {
                t_end = t_grid; /* the same source: no edge before t_end */
            }
        }
        fast_piece(pl, t, t_end, 0, &c);
        t = t_end;
    }
}

int sim_plant_step(sim_plant_t *plant, double dt_s)
{
    const unsigned n = sim_plant_substeps(plant, dt_s);
    if (n == 0) {
        return -EINVAL;
    }
    const int64_t t0 = plant->time_ns;
    const int64_t dt_ns = (int64_t)llround(dt_s * 1e9);
    if (plant->p.adc_model == SIM_ADC_MEAN && !plant->adc_marked) {
        plant_adc_window_start(plant); /* the integrals of this tick */
    }
    if (plant->p.integrator == SIM_INTEGRATOR_REFERENCE) {
        const double h = dt_s / (double)n;
        for (unsigned s = 0; s < n; s++) {
            const int64_t t_end = t0 + (dt_ns * (int64_t)(s + 1)) / (int64_t)n;
            plant_substep_reference(plant, h, plant_source_at(plant, t_end));
        }
    } else {
        double nf = ceil(dt_s / SIM_DEFAULT_SUBSTEP_S - 1e-9);
        const int64_t n_fine = nf < (double)n ? (int64_t)n : (int64_t)nf;
        for (unsigned s = 0; s < n; s++) {
            const int64_t t_a = t0 + (dt_ns * (int64_t)s) / (int64_t)n;
            const int64_t t_b = t0 + (dt_ns * (int64_t)(s + 1)) / (int64_t)n;
            fast_interval(plant, t_a, t_b, t0, dt_ns, n_fine);
        }
    }
    plant->time_ns = t0 + dt_ns;
    plant_latch_sensors(plant, plant->p.adc_model == SIM_ADC_MEAN ? plant->adc_t0_ns : t0);
    return 0;
}

void sim_plant_adc_mark(sim_plant_t *plant)
{
    if (plant == NULL || plant->p.adc_model != SIM_ADC_MEAN) {
        return;
    }
    plant_adc_window_start(plant);
    plant->adc_marked = true;
}

double sim_plant_time_s(const sim_plant_t *plant)
{
    return plant != NULL ? (double)plant->time_ns * 1e-9 : 0.0;
}
