/*
 * Motion scenarios as pure functions of time. See sim_host/scenario/scenario.h.
 */
#include "scenario/scenario.h"

#include "agv/can_protocol.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define DEG2RAD (M_PI / 180.0)
#define SIMPSON_MAX_STEP_S 0.01 /* error ~ h^4: far below 1e-9 m for this path */

/* ---- turning --------------------------------------------------------------- */

static double turn_speed(const sim_scenario_t *s, double t)
{
    if (t <= 0.0) {
        return 0.0;
    }
    if (t < SIM_TURN_RAMP_S) {
        return s->v0_m_s * (1.0 - cos(M_PI * t / SIM_TURN_RAMP_S)) / 2.0;
    }
    return s->v0_m_s;
}

/* Distance travelled: the integral of turn_speed from 0 to t. */
static double turn_distance(const sim_scenario_t *s, double t)
{
    if (t <= 0.0) {
        return 0.0;
    }
    const double T = SIM_TURN_RAMP_S;
    if (t < T) {
        return s->v0_m_s / 2.0 * (t - T / M_PI * sin(M_PI * t / T));
    }
    return s->v0_m_s * (T / 2.0 + (t - T));
}

static double turn_psi(const sim_scenario_t *s, double t)
{
    if (t < SIM_TURN_START_S) {
        return 0.0;
    }
    if (t > SIM_TURN_START_S + SIM_TURN_LEN_S) {
        return s->psi_f_rad;
    }
    const double u = (t - SIM_TURN_START_S) / SIM_TURN_LEN_S;
    return s->psi_f_rad * (u - sin(2.0 * M_PI * u) / (2.0 * M_PI));
}

/* d psi / dt = psi_f (1 - cos(2 pi u)) / T_turn: zero at both ends of the
 * turn, peak 2 psi_f / T_turn at u = 1/2. */
static double turn_psi_dot(const sim_scenario_t *s, double t)
{
    if (t < SIM_TURN_START_S || t > SIM_TURN_START_S + SIM_TURN_LEN_S) {
        return 0.0;
    }
    const double u = (t - SIM_TURN_START_S) / SIM_TURN_LEN_S;
    return s->psi_f_rad * (1.0 - cos(2.0 * M_PI * u)) / SIM_TURN_LEN_S;
}

/* Integral of (v cos psi, v sin psi) from t_a to t_b inside the turn, where
 * v = v0 (the ramp ended long before): composite Simpson. */
static void turn_integrate(const sim_scenario_t *s, double t_a, double t_b, double *dx,
                           double *dy)
{
    *dx = 0.0;
    *dy = 0.0;
    if (t_b <= t_a) {
        return;
    }
    int n = (int)ceil((t_b - t_a) / SIMPSON_MAX_STEP_S);
    n += n % 2; /* Simpson needs an even count */
    if (n < 2) {
        n = 2;
    }
    const double h = (t_b - t_a) / (double)n;
    double sx = 0.0;
    double sy = 0.0;
    for (int i = 0; i <= n; i++) {
        const double w = (i == 0 || i == n) ? 1.0 : (i % 2 != 0 ? 4.0 : 2.0);
        const double tt = t_a + h * (double)i;
        const double p = turn_psi(s, tt);
        const double v = turn_speed(s, tt);
        sx += w * v * cos(p);
        sy += w * v * sin(p);
    }
    *dx = sx * h / 3.0;
    *dy = sy * h / 3.0;
}

static void turn_position(const sim_scenario_t *s, double t, double *x, double *y)
{
    const double t1 = SIM_TURN_START_S;
    const double t2 = SIM_TURN_START_S + SIM_TURN_LEN_S;
    if (t <= t1) {
        *x = turn_distance(s, t);
        *y = 0.0;
        return;
    }
    double dx;
    double dy;
    turn_integrate(s, t1, t < t2 ? t : t2, &dx, &dy);
    *x = turn_distance(s, t1) + dx;
    *y = dy;
    if (t > t2) {
        /* straight at psi_f; the distance formula covers the speed */
        const double d = turn_distance(s, t) - turn_distance(s, t2);
        *x += d * cos(s->psi_f_rad);
        *y += d * sin(s->psi_f_rad);
    }
}

/* ---- step ------------------------------------------------------------------- */

/* sin(th)/wz and (1 - cos(th))/wz with th = wz tau, without cancellation
 * for small th (series to th^3). */
static void arc_terms(double wz, double tau, double *S, double *C)
{
    const double th = wz * tau;
    if (fabs(th) < 1e-4) {
        *S = tau * (1.0 - th * th / 6.0);
        *C = tau * th / 2.0 * (1.0 - th * th / 12.0);
    } else {
        *S = sin(th) / wz;
        *C = (1.0 - cos(th)) / wz;
    }
}

/* ---- public ------------------------------------------------------------------ */

/* Time the step has been on by t (pulses: the on-time of each period). */
static double step_on_time(const sim_scenario_t *s, double t)
{
    const double u = t - s->t0_s;
    if (u <= 0.0) {
        return 0.0;
    }
    if (!(s->on_s > 0.0)) {
        return u;
    }
    if (!(s->period_s > 0.0)) {
        return fmin(u, s->on_s);
    }
    const double k = floor(u / s->period_s);
    return k * s->on_s + fmin(s->on_s, u - k * s->period_s);
}

/* Whether the step is on at t. */
static bool step_is_on(const sim_scenario_t *s, double t)
{
    const double u = t - s->t0_s;
    if (u < 0.0) {
        return false;
    }
    if (!(s->on_s > 0.0)) {
        return true;
    }
    const double ph = s->period_s > 0.0 ? u - floor(u / s->period_s) * s->period_s : u;
    return ph < s->on_s;
}

double sim_scenario_duration(const sim_scenario_t *s)
{
    return s != NULL ? s->duration_s : 0.0;
}

void sim_scenario_twist(const sim_scenario_t *s, double t, double *vx, double *vy, double *wz,
                        bool *world_frame)
{
    double ox = 0.0;
    double oy = 0.0;
    double ow = 0.0;
    bool world = false;
    if (s != NULL && t >= 0.0 && t <= s->duration_s) {
        if (s->kind == SIM_SCENARIO_TURNING) {
            const double v = turn_speed(s, t);
            const double p = turn_psi(s, t);
            ox = v * cos(p);
            oy = v * sin(p);
            ow = s->follow_heading ? turn_psi_dot(s, t) : 0.0;
            world = true;
        } else {
            world = s->step_world;
            if (step_is_on(s, t)) {
                ox = s->vx_m_s;
                oy = s->vy_m_s;
                ow = s->wz_rad_s;
            }
        }
    }
    if (vx != NULL) {
        *vx = ox;
    }
    if (vy != NULL) {
        *vy = oy;
    }
    if (wz != NULL) {
        *wz = ow;
    }
    if (world_frame != NULL) {
        *world_frame = world;
    }
}

int sim_scenario_sample(const sim_scenario_t *s, double t, sim_scenario_sample_t *out)
{
    if (s == NULL || out == NULL) {
        return -EINVAL;
    }
    if (!(t >= 0.0)) {
        t = 0.0; /* also NaN */
    }
    if (t > s->duration_s) {
        t = s->duration_s;
    }
    sim_scenario_sample_t o;
    memset(&o, 0, sizeof o);
    if (s->kind == SIM_SCENARIO_TURNING) {
        o.v_m_s = turn_speed(s, t);
        o.psi_rad = turn_psi(s, t);
        o.psi_dot_rad_s = turn_psi_dot(s, t);
        o.theta_rad = s->follow_heading ? o.psi_rad : 0.0;
        o.theta_dot_rad_s = s->follow_heading ? o.psi_dot_rad_s : 0.0;
        turn_position(s, t, &o.x_m, &o.y_m);
    } else if (t >= s->t0_s) {
        /* Off phases pause the motion: the path is that of the on-time. */
        const double tau = step_on_time(s, t);
        const bool on = step_is_on(s, t);
        o.theta_rad = s->wz_rad_s * tau;
        o.theta_dot_rad_s = on ? s->wz_rad_s : 0.0;
        o.v_m_s = on ? hypot(s->vx_m_s, s->vy_m_s) : 0.0;
        if (s->step_world) {
            o.psi_rad = o.v_m_s > 0.0 ? atan2(s->vy_m_s, s->vx_m_s) : 0.0;
            o.x_m = s->vx_m_s * tau;
            o.y_m = s->vy_m_s * tau;
        } else {
            /* body velocity turns with the heading: an arc */
            const double c = cos(o.theta_rad);
            const double sn = sin(o.theta_rad);
            const double wx = c * s->vx_m_s - sn * s->vy_m_s;
            const double wy = sn * s->vx_m_s + c * s->vy_m_s;
            o.psi_rad = o.v_m_s > 0.0 ? atan2(wy, wx) : 0.0;
            o.psi_dot_rad_s = o.v_m_s > 0.0 ? s->wz_rad_s : 0.0;
            double S;
            double C;
            arc_terms(s->wz_rad_s, tau, &S, &C);
            o.x_m = s->vx_m_s * S - s->vy_m_s * C;
            o.y_m = s->vx_m_s * C + s->vy_m_s * S;
        }
    }
    o.curvature_1_m = o.v_m_s > 0.0 ? o.psi_dot_rad_s / o.v_m_s : 0.0;
    *out = o;
    return 0;
}

/* ---- parsing ------------------------------------------------------------------ */

static int fail(char *err, size_t err_len, const char *fmt, ...)
{
    if (err != NULL && err_len > 0u) {
        va_list ap;
        va_start(ap, fmt);
        (void)vsnprintf(err, err_len, fmt, ap);
        va_end(ap);
    }
    return -EINVAL;
}

static int parse_number(const char *text, double *out)
{
    if (text == NULL || *text == '\0') {
        return -EINVAL;
    }
    char *end = NULL;
    errno = 0;
    const double v = strtod(text, &end);
    if (end == text || *end != '\0' || errno == ERANGE || !isfinite(v)) {
        return -EINVAL;
    }
    *out = v;
    return 0;
}

enum {
    SEEN_DIR = 1 << 0,
    SEEN_HEADING = 1 << 1,
    SEEN_V0 = 1 << 2,
    SEEN_ANGLE = 1 << 3,
    SEEN_DURATION = 1 << 4,
    SEEN_VX = 1 << 5,
    SEEN_VY = 1 << 6,
    SEEN_WZ = 1 << 7,
    SEEN_T0 = 1 << 8,
    SEEN_FRAME = 1 << 9,
    SEEN_ON = 1 << 10,
    SEEN_PERIOD = 1 << 11
};

typedef struct {
    const char *key;
    int kind; /* SIM_SCENARIO_* it belongs to */
    int seen_bit;
    bool has_value;
} opt_def_t;

static const opt_def_t k_opts[] = {
    { "left", SIM_SCENARIO_TURNING, SEEN_DIR, false },
    { "right", SIM_SCENARIO_TURNING, SEEN_DIR, false },
    { "fixed", SIM_SCENARIO_TURNING, SEEN_HEADING, false },
    { "follow", SIM_SCENARIO_TURNING, SEEN_HEADING, false },
    { "v0", SIM_SCENARIO_TURNING, SEEN_V0, true },
    { "angle", SIM_SCENARIO_TURNING, SEEN_ANGLE, true },
    { "duration", -1, SEEN_DURATION, true },
    { "vx", SIM_SCENARIO_STEP, SEEN_VX, true },
    { "vy", SIM_SCENARIO_STEP, SEEN_VY, true },
    { "wz", SIM_SCENARIO_STEP, SEEN_WZ, true },
    { "t0", SIM_SCENARIO_STEP, SEEN_T0, true },
    { "world", SIM_SCENARIO_STEP, SEEN_FRAME, false },
    { "body", SIM_SCENARIO_STEP, SEEN_FRAME, false },
    { "on", SIM_SCENARIO_STEP, SEEN_ON, true },
    { "period", SIM_SCENARIO_STEP, SEEN_PERIOD, true },
};

int sim_scenario_parse(const char *spec, sim_scenario_t *s)
{
    return sim_scenario_parse_ex(spec, s, NULL, 0u);
}

/* What the options said, beyond the scenario itself. */
typedef struct {
    int seen;
    bool right;
    double angle_deg;
} parse_state_t;

static const opt_def_t *find_option(const char *key, sim_scenario_kind_t kind)
{
    for (size_t i = 0; i < sizeof k_opts / sizeof k_opts[0]; i++) {
        if (strcmp(key, k_opts[i].key) == 0 && (k_opts[i].kind < 0 || k_opts[i].kind == (int)kind)) {
            return &k_opts[i];
        }
    }
    return NULL;
}

/* Range-checks and stores one option's value. */
static int set_option(sim_scenario_t *r, parse_state_t *ps, const char *key, double num, char *err,
                      size_t err_len)
{
    const double v_max = sim_scenario_speed_limit();
    if (strcmp(key, "right") == 0) {
        ps->right = true;
    } else if (strcmp(key, "follow") == 0) {
        r->follow_heading = true;
    } else if (strcmp(key, "v0") == 0) {
        if (!(num > 0.0 && num <= v_max)) {
            return fail(err, err_len, "v0=%g out of range (0, %g] m/s", num, v_max);
        }
        r->v0_m_s = num;
    } else if (strcmp(key, "angle") == 0) {
        if (!(num >= 0.0 && num <= 180.0)) {
            return fail(err, err_len, "angle=%g out of range 0..180 deg", num);
        }
        ps->angle_deg = num;
    } else if (strcmp(key, "duration") == 0) {
        if (!(num > 0.0 && num <= SIM_SCENARIO_T_MAX)) {
            return fail(err, err_len, "duration=%g out of range (0, %g] s", num,
                        SIM_SCENARIO_T_MAX);
        }
        r->duration_s = num;
    } else if (strcmp(key, "vx") == 0 || strcmp(key, "vy") == 0 || strcmp(key, "wz") == 0) {
        if (!(fabs(num) <= v_max)) {
            return fail(err, err_len, "%s=%g out of range +-%g", key, num, v_max);
        }
        *(key[1] == 'x' ? &r->vx_m_s : key[1] == 'y' ? &r->vy_m_s : &r->wz_rad_s) = num;
    } else if (strcmp(key, "t0") == 0) {
        if (!(num >= 0.0 && num < SIM_SCENARIO_T_MAX)) {
            return fail(err, err_len, "t0=%g out of range [0, %g) s", num, SIM_SCENARIO_T_MAX);
        }
        r->t0_s = num;
    } else if (strcmp(key, "world") == 0) {
        r->step_world = true;
    } else if (strcmp(key, "on") == 0 || strcmp(key, "period") == 0) {
        if (!(num > 0.0 && num <= SIM_SCENARIO_T_MAX)) {
            return fail(err, err_len, "%s=%g out of range (0, %g] s", key, num,
                        SIM_SCENARIO_T_MAX);
        }
        *(key[0] == 'o' ? &r->on_s : &r->period_s) = num;
    }
    /* left, fixed and body are the defaults */
    return 0;
}

/* One "key[=value]" option (NUL-terminated, modified in place). */
static int parse_option(sim_scenario_t *r, parse_state_t *ps, char *p, const char *spec,
                        const char *name, char *err, size_t err_len)
{
    if (*p == '\0') {
        return fail(err, err_len, "empty option in '%s'", spec);
    }
    char *val = strchr(p, '=');
    if (val != NULL) {
        *val++ = '\0';
    }
    const opt_def_t *o = find_option(p, r->kind);
    if (o == NULL) {
        return fail(err, err_len, "unknown option '%s' for scenario %s", p, name);
    }
    if ((ps->seen & o->seen_bit) != 0) {
        return fail(err, err_len, "option '%s' conflicts with or repeats an earlier one", p);
    }
    ps->seen |= o->seen_bit;
    double num = 0.0;
    if (o->has_value) {
        if (val == NULL || parse_number(val, &num) != 0) {
            return fail(err, err_len, "option '%s' needs a finite number (%s=VALUE)", p, p);
        }
    } else if (val != NULL) {
        return fail(err, err_len, "option '%s' takes no value", p);
    }
    return set_option(r, ps, p, num, err, err_len);
}

/* Derived values once every option is in. */
static int finish(sim_scenario_t *r, const parse_state_t *ps, char *err, size_t err_len)
{
    if (r->kind == SIM_SCENARIO_TURNING) {
        r->psi_f_rad = (ps->right ? -ps->angle_deg : ps->angle_deg) * DEG2RAD;
        return 0;
    }
    if ((ps->seen & SEEN_PERIOD) != 0 && !(r->on_s > 0.0 && r->on_s < r->period_s)) {
        return fail(err, err_len, "period=%g needs on=S with 0 < on < period", r->period_s);
    }
    if ((ps->seen & SEEN_DURATION) == 0) {
        r->duration_s = r->t0_s + SIM_STEP_TAIL_S;
        if (r->duration_s > SIM_SCENARIO_T_MAX) {
            return fail(err, err_len, "t0 + %g s exceeds %g s", SIM_STEP_TAIL_S,
                        SIM_SCENARIO_T_MAX);
        }
    } else if (!(r->duration_s > r->t0_s)) {
        return fail(err, err_len, "duration=%g must be after t0=%g", r->duration_s, r->t0_s);
    }
    return 0;
}

int sim_scenario_parse_ex(const char *spec, sim_scenario_t *s, char *err, size_t err_len)
{
    if (err != NULL && err_len > 0u) {
        err[0] = '\0';
    }
    if (spec == NULL || s == NULL) {
        return fail(err, err_len, "no scenario given");
    }
    char buf[256];
    if (strlen(spec) >= sizeof buf) {
        return fail(err, err_len, "scenario spec longer than %zu characters", sizeof buf - 1u);
    }
    memcpy(buf, spec, strlen(spec) + 1u);

    char *opts = strchr(buf, ':');
    if (opts != NULL) {
        *opts++ = '\0';
    }
    sim_scenario_t r;
    memset(&r, 0, sizeof r);
    if (strcmp(buf, "turning") == 0) {
        r.kind = SIM_SCENARIO_TURNING;
        r.v0_m_s = SIM_TURN_V0_DEFAULT;
        r.duration_s = SIM_TURN_DURATION_S;
    } else if (strcmp(buf, "step") == 0) {
        r.kind = SIM_SCENARIO_STEP;
    } else {
        return fail(err, err_len, "unknown scenario '%s' (known: turning, step)", buf);
    }

    parse_state_t ps = {0, false, SIM_TURN_ANGLE_DEG};
    for (char *p = opts; p != NULL;) {
        char *comma = strchr(p, ',');
        if (comma != NULL) {
            *comma = '\0';
        }
        const int rc = parse_option(&r, &ps, p, spec, buf, err, err_len);
        if (rc != 0) {
            return rc;
        }
        p = comma != NULL ? comma + 1 : NULL;
    }
    const int rc = finish(&r, &ps, err, err_len);
    if (rc == 0) {
        *s = r;
    }
    return rc;
}

double sim_scenario_speed_limit(void)
{
    /* The narrower of the TWIST_CMD speed signals (the codec's tables). */
    const agv_can_msg_desc_t *d = agv_can_msg_find(AGV_MSG_TWIST_CMD);
    double limit = 0.0;
    for (uint8_t k = 0; d != NULL && k < d->n_signals; k++) {
        float lo = 0.0f;
        float hi = 0.0f;
        const agv_can_signal_t *sig = &d->signals[k];
        if (sig->field_kind == AGV_FIELD_FLOAT && agv_can_signal_range(sig, &lo, &hi) == 0) {
            const double m = fmin(-(double)lo, (double)hi);
            limit = limit == 0.0 ? m : fmin(limit, m);
        }
    }
    return limit;
}

char *sim_scenario_describe(const sim_scenario_t *s, char *buf, size_t n)
{
    if (buf == NULL || n == 0u) {
        return buf;
    }
    if (s == NULL) {
        buf[0] = '\0';
    } else if (s->kind == SIM_SCENARIO_TURNING) {
        (void)snprintf(buf, n, "turning:%s,%s,v0=%.10g,angle=%.10g,duration=%.10g",
                       s->psi_f_rad < 0.0 ? "right" : "left",
                       s->follow_heading ? "follow" : "fixed", s->v0_m_s,
                       fabs(s->psi_f_rad) / DEG2RAD, s->duration_s);
    } else {
        const int k = snprintf(buf, n, "step:vx=%.10g,vy=%.10g,wz=%.10g,t0=%.10g,duration=%.10g,%s",
                               s->vx_m_s, s->vy_m_s, s->wz_rad_s, s->t0_s, s->duration_s,
                               s->step_world ? "world" : "body");
        if (k > 0 && (size_t)k < n && s->on_s > 0.0) {
            if (s->period_s > 0.0) {
                (void)snprintf(buf + k, n - (size_t)k, ",on=%.10g,period=%.10g", s->on_s,
                               s->period_s);
            } else {
                (void)snprintf(buf + k, n - (size_t)k, ",on=%.10g", s->on_s);
            }
        }
    }
    return buf;
}
