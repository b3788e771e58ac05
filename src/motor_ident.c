/* Motor identification on the jack stand (see agv/motor_ident.h). */
#include "agv/motor_ident.h"

#include "agv/matrix_exp.h"
#include "agv/speed_ff.h"
#include "agv/speed_pid.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

/* ---- the schedule ------------------------------------------------------------------------ */

#define T_STILL_S 0.05f      /* no count for this long: at rest */
#define T_REST_MAX_S 2.0f    /* longest wait for rest before the start */
#define T_WIRING_S 0.03f     /* wiring pulse */
#define T_BRAKE_MAX_S 1.0f   /* longest wait for rest after the pulse */
#define T_SETTLE_S 0.05f     /* after a ramp, before averaging */
#define T_AVERAGE_S 0.1f     /* steady window at a speed */
#define T_REST_AVG_S 0.05f   /* steady window at rest */
#define T_RAMP_MAX_S 0.3f    /* a ramp longer than this: the wheel does not follow */
#define LOCKED_CYCLES 4u

/* Shares of the current bound. */
#define WIRE_CURRENT_FRAC 0.3f    /* wiring pulse, at the prior's R */
#define PATTERN_CURRENT_FRAC 0.5f /* peak of the locked-rotor patterns, prior model */
#define RAMP_CURRENT_FRAC 0.6f    /* window of the ramps */
#define ABORT_CURRENT_FRAC 0.95f  /* any sample above: abort */

/* The locked-rotor patterns: see pattern_symbol(). */
#define PATTERN_A_TICKS 60u
#define PATTERN_CYCLE_TICKS 124u


/* Wiring verdict thresholds. */
#define WIRE_MIN_CURRENT_FRAC 0.15f /* of the expected V / R */
#define WIRE_MIN_COUNTS 20
#define WIRE_LOCKED_FRAC 0.5f       /* end current / peak current above: rotor held */
#define WIRE_TAIL 5u                /* ticks at the end of the pulse for its back-EMF */

/* Acceptance of the fits (relative standard errors) and of Ke against
 * its prior: beyond 0.7 .. 1/0.7 the encoder scale is wrong. For motors
 * within +-25 % of the prior this tells a factor of 2 or more (x1, x2, x4
 * decoding, a wrong gear ratio) from the spread. */
#define Q_MAX_R 0.05f
#define Q_MAX_L 0.2f
#define Q_MAX_KE 0.02f
#define Q_MAX_J 0.05f
#define KE_RATIO_MIN 0.7f
#define KE_RATIO_MAX 1.43f
#define FIT_ROUNDS 3

static uint32_t ticks_of(float t_s, float dt_s)
{
    const float n = floorf(t_s / dt_s + 0.5f);
    return n < 1.0f ? 1u : (uint32_t)n;
}

static float ident_clamp(float x, float lo, float hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

static bool selected(const agv_ident_config_t *c, int k)
{
    return ((c->motor_mask >> (unsigned)k) & 1u) != 0u;
}

/* ---- configuration ------------------------------------------------------------------------ */

int agv_ident_config_check(const agv_ident_config_t *c)
{
    if (c == NULL || !(c->current_bound_a > 0.0f) || !isfinite(c->current_bound_a) ||
        !(c->speed_bound_rad_s > 0.0f) || !isfinite(c->speed_bound_rad_s) ||
        !(c->lock_angle_rad > 0.0f) || !isfinite(c->lock_angle_rad) ||
        !(c->supply_min_v >= 0.0f) || !isfinite(c->supply_min_v) ||
        !(c->max_duty > 0.0f && c->max_duty <= 1.0f) || !(c->dt_s > 0.0f) ||
        !isfinite(c->dt_s) || agv_motor_params_validate(&c->prior) != 0 ||
        !(c->wheel_inertia_kg_m2 >= 0.0f) || !isfinite(c->wheel_inertia_kg_m2) ||
        !(c->rad_per_count > 0.0f) || !isfinite(c->rad_per_count) ||
        (c->counter_bits != 16u && c->counter_bits != 32u) ||
        (c->motor_mask & ~0x0Fu) != 0u || c->motor_mask == 0u) {
        return -EINVAL;
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        if ((c->encoder_direction[k] != 1 && c->encoder_direction[k] != -1) ||
            (c->motor_polarity[k] != 1 && c->motor_polarity[k] != -1)) {
            return -EINVAL;
        }
    }
    return 0;
}

int agv_ident_config_from_params(agv_ident_config_t *c, const agv_params_t *p,
                                 uint8_t motor_mask)
{
    if (c == NULL || p == NULL || agv_params_validate(p, NULL) != 0) {
        return -EINVAL;
    }
    agv_ident_config_t k;
    memset(&k, 0, sizeof k);
    k.current_bound_a = p->ident_current_a;
    k.speed_bound_rad_s = p->ident_speed_rad_s;
    k.lock_angle_rad = p->ident_lock_angle_rad;
    k.supply_min_v = p->undervoltage_v;
    k.max_duty = p->max_duty;
    k.dt_s = (float)(uint32_t)p->control_period_us * 1e-6f;
    agv_motor_params_from(p, &k.prior);
    k.wheel_inertia_kg_m2 = 0.5f * p->wheel_mass_kg * p->wheel_radius_m * p->wheel_radius_m;
    k.rad_per_count = 6.28318531f / (p->enc_counts_per_rev * p->gear_ratio);
    k.counter_bits = (uint8_t)p->enc_counter_bits;
    const uint32_t wheel_mask = (uint32_t)p->wheel_polarity_mask;
    const uint32_t motor_rev = (uint32_t)p->motor_polarity_mask;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        /* XOR of the masks (as control.c: GCC 12.2 -O2 miscompiles the
         * bool comparison form). */
        k.encoder_direction[i] = (((wheel_mask >> (uint32_t)i) & 1u) != 0u) ? -1 : 1;
        k.motor_polarity[i] = ((((wheel_mask ^ motor_rev) >> (uint32_t)i) & 1u) != 0u) ? -1 : 1;
    }
    k.motor_mask = motor_mask;
    if (agv_ident_config_check(&k) != 0) {
        return -EINVAL;
    }
    *c = k;
    return 0;
}

/* The prior's volts per rad/s held, Ke + R b / Kt. */
static float prior_a0(const agv_ident_config_t *c)
{
    return c->prior.back_emf_v_s_rad +
           c->prior.resistance_ohm * c->prior.viscous_nm_s_rad / c->prior.torque_const_nm_a;
}

/* Top speed of the levels: the bound, or 80 % of what the nominal supply
 * can hold on the prior, whichever is lower. */
static float top_speed(const agv_ident_config_t *c)
{
    const float w_supply = 0.8f * c->max_duty * c->prior.supply_v / prior_a0(c);
    return c->speed_bound_rad_s < w_supply ? c->speed_bound_rad_s : w_supply;
}

/* Zero-mean symbol patterns of the locked-rotor step (one symbol per
 * tick): A alternates fastest, B holds two ticks; both integrate to zero,
 * so the rotor only jitters. Two spectra make i_k and V_k independent
 * regressors. A cycle is A ten times, then B eight times. */
static int8_t pattern_symbol(uint32_t t)
{
    static const int8_t PATTERN_A[6] = {1, -1, -1, 1, -1, 1};
    static const int8_t PATTERN_B[8] = {1, 1, -1, -1, -1, -1, 1, 1};
    const uint32_t p = t % PATTERN_CYCLE_TICKS;
    return p < PATTERN_A_TICKS ? PATTERN_A[p % 6u] : PATTERN_B[(p - PATTERN_A_TICKS) % 8u];
}

/* Peak |i| per volt of one pattern cycle on the prior's electrical model
 * with the rotor held (i+ = a i + beta V), run twice to reach the cycle's
 * periodic state. */
static float pattern_peak_per_volt(const agv_ident_config_t *c)
{
    const float tau = c->prior.inductance_h / c->prior.resistance_ohm;
    const float a = expf(-c->dt_s / tau);
    const float beta = -expm1f(-c->dt_s / tau) / c->prior.resistance_ohm;
    float i = 0.0f;
    float peak = 0.0f;
    for (uint32_t t = 0; t < 2u * PATTERN_CYCLE_TICKS; t++) {
        i = a * i + beta * (float)pattern_symbol(t);
        peak = fabsf(i) > peak ? fabsf(i) : peak;
    }
    return peak;
}

uint32_t agv_ident_max_ticks(const agv_ident_config_t *c)
{
    if (agv_ident_config_check(c) != 0) {
        return 0u;
    }
    const float dt = c->dt_s;
    const uint32_t level = ticks_of(T_RAMP_MAX_S, dt) + ticks_of(T_SETTLE_S, dt) +
                           ticks_of(T_AVERAGE_S, dt);
    const uint32_t rest = ticks_of(T_RAMP_MAX_S, dt) + ticks_of(T_SETTLE_S, dt) +
                          ticks_of(T_REST_AVG_S, dt);
    return 1u + ticks_of(T_REST_MAX_S, dt) + ticks_of(T_WIRING_S, dt) +
           ticks_of(T_BRAKE_MAX_S, dt) + LOCKED_CYCLES * PATTERN_CYCLE_TICKS + 1u +
           2u * rest + AGV_IDENT_SPEED_LEVELS * level + 1u;
}

uint8_t agv_ident_progress_pct(const agv_ident_state_t *s)
{
    if (s == NULL || s->status == AGV_IDENT_IDLE) {
        return 0u;
    }
    if (s->status == AGV_IDENT_DONE) {
        return 100u;
    }
    /* Shares of the nominal schedule (docs/identification.md). */
    switch (s->phase) {
    case AGV_IDENT_PH_REST:
        return 0u;
    case AGV_IDENT_PH_WIRING:
    case AGV_IDENT_PH_BRAKE:
        return 3u;
    case AGV_IDENT_PH_LOCKED:
        return (uint8_t)(6u + 19u * (s->phase_tick < LOCKED_CYCLES * PATTERN_CYCLE_TICKS
                                         ? s->phase_tick
                                         : LOCKED_CYCLES * PATTERN_CYCLE_TICKS) /
                                   (LOCKED_CYCLES * PATTERN_CYCLE_TICKS));
    case AGV_IDENT_PH_LEVELS:
    case AGV_IDENT_PH_STOP:
        return (uint8_t)(25u + 7u * (uint32_t)s->step + 2u * (uint32_t)s->sub);
    case AGV_IDENT_PH_DONE:
    default:
        return 99u;
    }
}

/* ---- life cycle ------------------------------------------------------------------------------ */

/* No parameters, but what was found about each channel stays reported. */
static void set_abort(agv_ident_state_t *s, agv_ident_abort_t why)
{
    s->status = AGV_IDENT_ABORTED;
    s->abort = why;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        s->result[k].valid = false;
        s->result[k].flags = s->m[k].flags;
        s->m[k].active = false;
        s->m[k].halt = false;
    }
}

void agv_ident_start(agv_ident_state_t *s, const agv_ident_config_t *c)
{
    if (s == NULL) {
        return;
    }
    memset(s, 0, sizeof *s);
    if (agv_ident_config_check(c) != 0) {
        set_abort(s, AGV_IDENT_ABORT_CONFIG);
        return;
    }
    s->status = AGV_IDENT_RUNNING;
    s->phase = AGV_IDENT_PH_REST;
    const float v_cap = 0.25f * c->max_duty * c->prior.supply_v;
    const float v_pat = PATTERN_CURRENT_FRAC * c->current_bound_a / pattern_peak_per_volt(c);
    s->v_pattern = v_pat < v_cap ? v_pat : v_cap;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        agv_ident_motor_t *m = &s->m[k];
        m->active = selected(c, k);
        m->flip = 1.0f;
        m->r_est = c->prior.resistance_ohm;
        m->ke_est = c->prior.back_emf_v_s_rad;
        m->a0_est = prior_a0(c);
        s->result[k].kt_from_ratio = true;
    }
}

/* ---- per-tick measurement and bounds --------------------------------------------------------- */

static int32_t count_delta(const agv_ident_config_t *c, uint32_t raw, uint32_t last)
{
    const uint32_t d32 = raw - last;
    if (c->counter_bits == 16u) {
        return (int32_t)(int16_t)(uint16_t)d32;
    }
    return (int32_t)d32;
}

/* Counts, speed and current of every motor, in wheel sign. */
static void ident_measure(agv_ident_state_t *s, const agv_ident_config_t *c,
                    const agv_ident_input_t *in)
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        agv_ident_motor_t *m = &s->m[k];
        const int32_t d = s->primed ? count_delta(c, in->encoder_counts[k], m->last_raw) : 0;
        m->last_raw = in->encoder_counts[k];
        m->count_prev = m->count;
        m->count += (int32_t)c->encoder_direction[k] * d;
        if (d != 0) {
            m->still_ticks = 0u;
        } else if (m->still_ticks < UINT16_MAX) {
            m->still_ticks++;
        } else {
            /* still for a minute: stays at the maximum */
        }
        const int32_t dc = m->count - m->count_prev;
        m->w_tick_prev_rad_s = m->w_tick_rad_s;
        m->v_applied_prev_v = m->v_applied_v;
        m->w_tick_rad_s = (float)dc * c->rad_per_count / c->dt_s;
        m->i_prev_a = m->i_a;
        m->i_a = (float)c->motor_polarity[k] * m->flip * in->current_a[k];
        /* The bus sags and recovers with the load within a tick (source
         * resistance): the duty computed from the supply at t_k met the
         * mean of the bus over the tick, about the mean of both ends. */
        const bool bus_ok = s->primed && s->supply_prev_v > 1.0f && isfinite(in->supply_v);
        m->v_applied_v = bus_ok ? m->v_prev_v * 0.5f * (s->supply_prev_v + in->supply_v) /
                                      s->supply_prev_v
                                : m->v_prev_v;
    }
}

/* The reasons to stop at once, in order of precedence. */
static agv_ident_abort_t check_bounds(agv_ident_state_t *s, const agv_ident_config_t *c,
                                      const agv_ident_input_t *in)
{
    if (in->abort != 0u) {
        /* The caller's reasons pass through; anything else stops as a request. */
        return in->abort <= (uint8_t)AGV_IDENT_ABORT_WATCHDOG ? (agv_ident_abort_t)in->abort
                                                              : AGV_IDENT_ABORT_REQUEST;
    }
    if (!isfinite(in->supply_v) || in->supply_v < c->supply_min_v || in->supply_v <= 1.0f) {
        return AGV_IDENT_ABORT_SUPPLY;
    }
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        if (!selected(c, k)) {
            continue;
        }
        const float i = fabsf(s->m[k].i_a);
        const float w = fabsf(s->m[k].w_tick_rad_s);
        s->peak_current_a = i > s->peak_current_a ? i : s->peak_current_a;
        s->peak_speed_rad_s = w > s->peak_speed_rad_s ? w : s->peak_speed_rad_s;
        if (!(i <= ABORT_CURRENT_FRAC * c->current_bound_a)) {
            return AGV_IDENT_ABORT_OVERCURRENT; /* NaN included */
        }
        if (w > c->speed_bound_rad_s) {
            return AGV_IDENT_ABORT_OVERSPEED;
        }
    }
    return AGV_IDENT_ABORT_NONE;
}

/* The voltage towards target inside the current window
 * |V - Ke w| <= R I_ramp around the present speed. Sets *inside when the
 * target itself lies in the window. */
static float windowed(const agv_ident_motor_t *m, const agv_ident_config_t *c, float target,
                      bool *inside)
{
    const float emf = m->ke_est * m->w_tick_rad_s;
    const float head = m->r_est * RAMP_CURRENT_FRAC * c->current_bound_a;
    const float v = ident_clamp(target, emf - head, emf + head);
    if (inside != NULL) {
        *inside = v == target;
    }
    return v;
}

static bool any_moved(const agv_ident_state_t *s)
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        if (s->m[k].active && s->m[k].count != s->m[k].count_prev) {
            return true;
        }
    }
    return false;
}

static unsigned active_count(const agv_ident_state_t *s)
{
    unsigned n = 0u;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        n += s->m[k].active ? 1u : 0u;
    }
    return n;
}

/* ---- phases ------------------------------------------------------------------------------- */

/* Motor m drops out with `flag`: no parameters; it is brought to rest. */
static void drop(agv_ident_motor_t *m, uint8_t flag)
{
    m->flags |= flag;
    m->active = false;
    m->halt = true;
}

/* Dropped-out motors: towards 0 V inside the current window while their
 * speed reading is trusted, else at 0 V (the speed is low then: the fault
 * was found by the wiring pulse or the locked-rotor step), until the
 * counter has been still for T_STILL_S. */
static void halt_motors(agv_ident_state_t *s, const agv_ident_config_t *c, float v_out[])
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        agv_ident_motor_t *m = &s->m[k];
        if (!m->halt) {
            continue;
        }
        const bool trusted =
            (m->flags & (AGV_IDENT_F_ENCODER_DEAD | AGV_IDENT_F_ENCODER_SCALE)) == 0u;
        v_out[k] = trusted ? windowed(m, c, 0.0f, NULL) : 0.0f;
        if (m->still_ticks >= ticks_of(T_STILL_S, c->dt_s)) {
            m->halt = false;
        }
    }
}

static void enter(agv_ident_state_t *s, agv_ident_phase_t ph)
{
    s->phase = ph;
    s->phase_tick = 0u;
}

/* Wiring: what the pulse showed, per motor. */
static void wiring_verdict(agv_ident_motor_t *m, const agv_ident_config_t *c, uint32_t n,
                           float v_w)
{
    const float i_expect = v_w / c->prior.resistance_ohm;
    const int32_t moved = m->count - m->count_mark;
    const int32_t still = moved < 0 ? -moved : moved;
    /* The current peaks within a few electrical time constants, before
     * the back-EMF of a free rotor pulls it down. */
    const float swing = m->wire_i_peak > -m->wire_i_trough ? m->wire_i_peak : -m->wire_i_trough;
    (void)n;
    if (swing < WIRE_MIN_CURRENT_FRAC * i_expect) {
        m->flags |= still >= WIRE_MIN_COUNTS ? AGV_IDENT_F_CURRENT_SENSE
                                             : AGV_IDENT_F_NO_CURRENT;
    } else if (-m->wire_i_trough > m->wire_i_peak) {
        m->flags |= AGV_IDENT_F_CURRENT_SENSE;
    } else if (still < WIRE_MIN_COUNTS) {
        m->flags |= m->wire_i_end > WIRE_LOCKED_FRAC * m->wire_i_peak ? AGV_IDENT_F_ROTOR_LOCKED
                                                                        : AGV_IDENT_F_ENCODER_DEAD;
    } else {
        if (moved < 0) {
            m->flags |= AGV_IDENT_F_REVERSED;
            m->flip = -1.0f;
        }
        /* Near the end the rotor runs at about V / (Ke + R b / Kt): the
         * back-EMF per count rate says whether the encoder scale fits the
         * motor (a wrong count per revolution or gear ratio scales Ke). */
        const int32_t tail = m->count - m->wire_count_tail;
        const float w_end = fabsf((float)tail) * c->rad_per_count /
                            ((float)WIRE_TAIL * c->dt_s);
        const float ke = (v_w - c->prior.resistance_ohm * m->wire_i_end) / w_end;
        const float ratio = ke / c->prior.back_emf_v_s_rad;
        if (!(ratio >= KE_RATIO_MIN && ratio <= KE_RATIO_MAX)) {
            m->flags |= AGV_IDENT_F_ENCODER_SCALE;
        } else {
            m->ke_est = ke;
        }
    }
    if ((m->flags & AGV_IDENT_F_FAULTS) != 0u) {
        drop(m, 0u);
    }
}

static void phase_wiring(agv_ident_state_t *s, const agv_ident_config_t *c, float v_out[]);

static void phase_rest(agv_ident_state_t *s, const agv_ident_config_t *c, float v_out[])
{
    if (any_moved(s)) {
        s->phase_tick = 0u;
    }
    if (s->phase_tick >= ticks_of(T_STILL_S, c->dt_s)) {
        enter(s, AGV_IDENT_PH_WIRING);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            s->m[k].count_mark = s->m[k].count;
        }
        phase_wiring(s, c, v_out); /* the pulse starts in the tick rest is confirmed */
    } else if (s->tick > ticks_of(T_REST_MAX_S, c->dt_s)) {
        set_abort(s, AGV_IDENT_ABORT_NOT_AT_REST);
    } else {
        /* still waiting for rest */
    }
}

static void phase_wiring(agv_ident_state_t *s, const agv_ident_config_t *c, float v_out[])
{
    const uint32_t n = ticks_of(T_WIRING_S, c->dt_s);
    float v_w = WIRE_CURRENT_FRAC * c->current_bound_a * c->prior.resistance_ohm;
    v_w = v_w < 0.25f * c->max_duty * c->prior.supply_v ? v_w
                                                         : 0.25f * c->max_duty * c->prior.supply_v;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        agv_ident_motor_t *m = &s->m[k];
        if (!m->active) {
            continue;
        }
        if (s->phase_tick >= 1u) { /* this sample answers the pulse */
            m->wire_i_peak = m->i_a > m->wire_i_peak ? m->i_a : m->wire_i_peak;
            m->wire_i_trough = m->i_a < m->wire_i_trough ? m->i_a : m->wire_i_trough;
            m->wire_i_end = m->i_a;
        }
        if (s->phase_tick + WIRE_TAIL == n) {
            m->wire_count_tail = m->count;
        }
        if (s->phase_tick >= n) {
            wiring_verdict(m, c, n, v_w);
        } else {
            v_out[k] = v_w;
        }
    }
    if (s->phase_tick >= n) {
        enter(s, AGV_IDENT_PH_BRAKE);
        if (active_count(s) == 0u) {
            set_abort(s, AGV_IDENT_ABORT_NO_MOTOR);
        }
    }
}

static void phase_brake(agv_ident_state_t *s, const agv_ident_config_t *c, float v_out[])
{
    s->still_ticks = any_moved(s) ? 0u : s->still_ticks + 1u;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        if (s->m[k].active) {
            v_out[k] = windowed(&s->m[k], c, 0.0f, NULL);
            s->m[k].count_mark = s->m[k].count;
        }
    }
    if (s->still_ticks >= ticks_of(T_STILL_S, c->dt_s)) {
        enter(s, AGV_IDENT_PH_LOCKED);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            v_out[k] = s->m[k].active ? s->v_pattern * (float)pattern_symbol(0u) : 0.0f;
        }
    } else if (s->phase_tick > ticks_of(T_BRAKE_MAX_S, c->dt_s)) {
        set_abort(s, AGV_IDENT_ABORT_NOT_AT_REST);
    } else {
        /* still braking */
    }
}

/* Welford update of the centred co-moments with one sample x. */
static void moments_add(agv_ident_moments_t *mo, const float x[AGV_IDENT_MOMENT_VARS])
{
    mo->n++;
    const float inv_n = 1.0f / (float)mo->n;
    float d[AGV_IDENT_MOMENT_VARS];
    for (int a = 0; a < AGV_IDENT_MOMENT_VARS; a++) {
        d[a] = x[a] - mo->mean[a];
        mo->mean[a] += d[a] * inv_n;
    }
    for (int a = 0; a < AGV_IDENT_MOMENT_VARS; a++) {
        const float da = x[a] - mo->mean[a]; /* after the update */
        for (int b = a; b < AGV_IDENT_MOMENT_VARS; b++) {
            mo->c[a][b] += d[b] * da;
        }
    }
}

static void elec_estimate(agv_ident_motor_t *m, float ke, float kt_over_j, float dt,
                          float *r, float *l, float *q_r, float *q_l);

static void phase_locked(agv_ident_state_t *s, const agv_ident_config_t *c, float v_out[])
{
    const uint32_t n = LOCKED_CYCLES * PATTERN_CYCLE_TICKS;
    const uint32_t t = s->phase_tick;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        agv_ident_motor_t *m = &s->m[k];
        if (!m->active) {
            continue;
        }
        if (t >= 1u) { /* the sample of the last tick (agv_ident_moments_t) */
            const float x[AGV_IDENT_MOMENT_VARS] = {m->i_prev_a,         m->v_applied_v,
                                                    m->w_tick_rad_s,     m->v_applied_prev_v,
                                                    m->w_tick_prev_rad_s, m->i_a};
            moments_add(&m->mom, x);
        }
        const int32_t turned = m->count - m->count_mark;
        if ((float)(turned < 0 ? -turned : turned) * c->rad_per_count > c->lock_angle_rad) {
            set_abort(s, AGV_IDENT_ABORT_MOTION);
            return;
        }
        if (t < n) {
            v_out[k] = s->v_pattern * (float)pattern_symbol(t);
        } else {
            float r;
            float l;
            float qr;
            float ql;
            elec_estimate(m, c->prior.back_emf_v_s_rad, 0.0f, c->dt_s, &r, &l, &qr, &ql);
            if (isfinite(r) && r > 0.0f) {
                m->r_est = r;
            } else {
                drop(m, AGV_IDENT_F_FIT);
            }
        }
    }
    if (t >= n) {
        enter(s, AGV_IDENT_PH_LEVELS);
        s->step = 0u;
        s->sub = 1u; /* the rest window needs no ramp */
        if (active_count(s) == 0u) {
            set_abort(s, AGV_IDENT_ABORT_NO_MOTOR);
        }
    }
}

/* The target speed of steady window j (0 and the last: rest). */
static float window_speed(const agv_ident_config_t *c, uint8_t j)
{
    /* Speeds of the steady windows 1..8 as fractions of the top speed. */
    static const float LEVEL_FRAC[AGV_IDENT_SPEED_LEVELS] = {0.2f,  0.45f,  0.7f,  0.9f,
                                                             -0.2f, -0.45f, -0.7f, -0.9f};
    if (j == 0u || j > AGV_IDENT_SPEED_LEVELS) {
        return 0.0f;
    }
    return LEVEL_FRAC[j - 1u] * top_speed(c);
}

/* Steady window j of motor m closes at this tick's counts. */
static void close_window(agv_ident_state_t *s, agv_ident_motor_t *m,
                         const agv_ident_config_t *c, uint8_t j, uint32_t n)
{
    agv_ident_steady_t *st = &m->steady[j];
    st->n = (uint16_t)n;
    st->v_mean = m->win_v_sum / (float)n;
    st->i_mean = m->win_i_sum / (float)n;
    const int32_t counted = m->count - m->count_mark;
    st->w_mean = (float)counted * c->rad_per_count / ((float)n * c->dt_s);
    const float w_t = window_speed(c, j);
    if (w_t == 0.0f) {
        return;
    }
    if (fabsf(st->w_mean) < 0.25f * fabsf(w_t)) {
        /* Driven but not turning (or not counting). */
        drop(m, fabsf(st->i_mean) * m->r_est > 0.5f * fabsf(st->v_mean)
                    ? AGV_IDENT_F_ROTOR_LOCKED
                    : AGV_IDENT_F_ENCODER_DEAD);
        s->channel_failed = true;
        return;
    }
    m->a0_est = st->v_mean / st->w_mean;
    m->ke_est = (st->v_mean - m->r_est * st->i_mean) / st->w_mean;
}

/* One tick of transition j (from window j to j+1): the current sample,
 * the direction of the last tick. */
static void transition_add(agv_ident_motor_t *m, agv_ident_transition_t *tr, float dt)
{
    tr->i_int_as += m->i_a;
    const int32_t d = m->count - m->count_prev;
    tr->sgn_int_s += d > 0 ? dt : (d < 0 ? -dt : 0.0f);
    tr->n++;
}

static void transition_close(agv_ident_motor_t *m, agv_ident_transition_t *tr,
                             const agv_ident_config_t *c)
{
    /* i_int_as holds the sum of the samples from the first to this one:
     * the trapezoid takes half of each end. */
    tr->i_int_as = c->dt_s * (tr->i_int_as - 0.5f * (m->tr_i_first + m->i_a));
    const int32_t counted = m->count - m->count_mark;
    tr->dtheta_rad = (float)counted * c->rad_per_count;
    tr->t_s = (float)tr->n * c->dt_s;
}

static void finish(agv_ident_state_t *s, const agv_ident_config_t *c);

static uint32_t average_ticks(const agv_ident_config_t *c, uint8_t j)
{
    const bool rest = j == 0u || j > AGV_IDENT_SPEED_LEVELS;
    return ticks_of(rest ? T_REST_AVG_S : T_AVERAGE_S, c->dt_s);
}

/* The averaging of window j ends at this tick: close it and open the
 * transition to window j + 1 with this tick's sample. Returns true when
 * that was the last window. */
static bool levels_next(agv_ident_state_t *s, const agv_ident_config_t *c)
{
    const uint8_t j = s->step;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        agv_ident_motor_t *m = &s->m[k];
        if (!m->active) {
            continue;
        }
        close_window(s, m, c, j, average_ticks(c, j));
        if (m->active && j <= AGV_IDENT_SPEED_LEVELS) {
            m->tr_i_first = m->i_a;
            m->tr[j].i_int_as = m->i_a;
            m->tr[j].sgn_int_s = 0.0f;
            m->tr[j].n = 0u;
            m->count_mark = m->count;
            m->v_level = m->a0_est * window_speed(c, (uint8_t)(j + 1u));
        }
    }
    if (j > AGV_IDENT_SPEED_LEVELS) {
        return true;
    }
    s->step = (uint8_t)(j + 1u);
    s->sub = 0u;
    s->phase_tick = 0u;
    s->phase = s->step > AGV_IDENT_SPEED_LEVELS ? AGV_IDENT_PH_STOP : AGV_IDENT_PH_LEVELS;
    return false;
}

/* Settling of window j ends at this tick: close the transition into it,
 * start averaging with this tick's sample. */
static void levels_average(agv_ident_state_t *s, const agv_ident_config_t *c)
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        agv_ident_motor_t *m = &s->m[k];
        if (!m->active) {
            continue;
        }
        if (s->step > 0u) {
            transition_close(m, &m->tr[s->step - 1u], c);
        }
        m->count_mark = m->count;
        m->win_i_sum = m->i_a;
        m->win_v_sum = 0.0f;
    }
    s->sub = 2u;
    s->phase_tick = 0u;
}

/* The voltages of window j: towards its level inside the current window.
 * A ramp that does not arrive in time takes its motor out. */
static void levels_drive(agv_ident_state_t *s, const agv_ident_config_t *c, float v_out[])
{
    const bool rest = s->step == 0u || s->step > AGV_IDENT_SPEED_LEVELS;
    bool all_inside = true;
    bool late = s->sub == 0u && s->phase_tick > ticks_of(T_RAMP_MAX_S, c->dt_s);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        agv_ident_motor_t *m = &s->m[k];
        if (!m->active) {
            continue;
        }
        bool inside = true;
        v_out[k] = windowed(m, c, rest ? 0.0f : m->v_level, &inside);
        if (late && !inside) {
            /* The wheel does not follow its voltage: not a count since the
             * while (T_STILL_S) means the encoder, else the drive. */
            drop(m, m->still_ticks >= ticks_of(T_STILL_S, c->dt_s) ? AGV_IDENT_F_ENCODER_DEAD
                                                                   : AGV_IDENT_F_FIT);
            s->channel_failed = true;
        }
        all_inside = all_inside && (inside || !m->active);
    }
    if (s->sub == 0u && all_inside) {
        s->sub = 1u; /* the level is reached this tick: settle from here */
        s->phase_tick = 0u;
    }
}

/*
 * LEVELS and STOP: steady windows 0 (rest), 1..8 (speeds), 9 (rest), each
 * a ramp (sub 0), settling (sub 1) and an average (sub 2); transition j-1
 * runs from the tick window j-1 closes to the tick window j starts
 * averaging, both samples included.
 */
static void fit_step(agv_ident_state_t *s, const agv_ident_config_t *c);

static void phase_levels(agv_ident_state_t *s, const agv_ident_config_t *c, float v_out[])
{
    if (s->sub == 3u) {
        fit_step(s, c);
        return;
    }
    const uint32_t p = s->phase_tick;
    const uint8_t j = s->step;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        agv_ident_motor_t *m = &s->m[k];
        if (!m->active) {
            continue;
        }
        if (s->sub == 2u && p >= 1u) { /* the voltage of the last tick, the current now */
            m->win_v_sum += m->v_applied_v;
            m->win_i_sum += p < average_ticks(c, j) ? m->i_a : 0.0f;
        } else if (s->sub != 2u && p >= 1u && j > 0u) {
            transition_add(m, &m->tr[j - 1u], c->dt_s);
        } else {
            /* the first tick of a sub-step: its sample was taken when it began */
        }
    }
    if (s->sub == 2u && p >= average_ticks(c, j)) {
        const bool last = levels_next(s, c);
        if (s->channel_failed) {
            set_abort(s, AGV_IDENT_ABORT_CHANNEL);
            return;
        }
        if (last) {
            s->sub = 3u; /* fitting, one motor per tick from the next */
            s->fit_next = 0u;
            return;
        }
    } else if (s->sub == 1u && p >= ticks_of(T_SETTLE_S, c->dt_s)) {
        levels_average(s, c);
    } else {
        /* ramping, settling or averaging on */
    }
    if (active_count(s) == 0u) {
        set_abort(s, AGV_IDENT_ABORT_NO_MOTOR);
        return;
    }
    levels_drive(s, c, v_out);
    if (s->channel_failed) {
        set_abort(s, AGV_IDENT_ABORT_CHANNEL);
    }
}

/* ---- the step ------------------------------------------------------------------------------ */

static void outputs(const agv_ident_state_t *s, const agv_ident_config_t *c,
                    const agv_ident_input_t *in, const float v[], agv_ident_output_t *out)
{
    const bool running = s->status == AGV_IDENT_RUNNING;
    const float v_max = c->max_duty * in->supply_v;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const bool fitting = s->phase == AGV_IDENT_PH_STOP && s->sub == 3u;
        const bool drive = running && (s->m[k].active || s->m[k].halt) && isfinite(v_max) &&
                           v_max > 0.0f && s->phase != AGV_IDENT_PH_REST && !fitting;
        const float vk = drive ? ident_clamp(v[k], -v_max, v_max) : 0.0f;
        out->drive[k] = drive;
        out->voltage_v[k] = vk;
        out->duty[k] = drive ? (float)c->motor_polarity[k] * s->m[k].flip * vk / in->supply_v
                             : 0.0f;
    }
}

void agv_ident_step(agv_ident_state_t *s, const agv_ident_config_t *c,
                    const agv_ident_input_t *in, agv_ident_output_t *out)
{
    if (out == NULL) {
        return;
    }
    memset(out, 0, sizeof *out);
    if (s == NULL || c == NULL || in == NULL || s->status != AGV_IDENT_RUNNING) {
        return;
    }
    ident_measure(s, c, in);
    const agv_ident_abort_t why = check_bounds(s, c, in);
    s->primed = true;
    if (why != AGV_IDENT_ABORT_NONE) {
        set_abort(s, why);
        return;
    }
    float v[AGV_WHEEL_COUNT] = {0.0f, 0.0f, 0.0f, 0.0f};
    switch (s->phase) {
    case AGV_IDENT_PH_REST:
        phase_rest(s, c, v);
        break;
    case AGV_IDENT_PH_WIRING:
        phase_wiring(s, c, v);
        break;
    case AGV_IDENT_PH_BRAKE:
        phase_brake(s, c, v);
        break;
    case AGV_IDENT_PH_LOCKED:
        phase_locked(s, c, v);
        break;
    case AGV_IDENT_PH_LEVELS:
    case AGV_IDENT_PH_STOP:
        phase_levels(s, c, v);
        break;
    case AGV_IDENT_PH_DONE:
    default:
        break;
    }
    if (s->status == AGV_IDENT_RUNNING) {
        halt_motors(s, c, v);
    }
    outputs(s, c, in, v, out);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        s->m[k].v_prev_v = out->voltage_v[k];
    }
    s->supply_prev_v = in->supply_v;
    s->tick++;
    s->phase_tick++;
}

/* ---- the fits --------------------------------------------------------------------------------- */

/*
 * Electrical fit from the co-moments: i_k+1 = a i_k + b0 u_k + b1 u_k-1,
 * u = V - Ke w (centred, so a sensor offset drops out), beta = b0 + b1: a
 * point sample of the current has b1 = 0, the board's tick mean b1 != 0
 * (docs/identification.md). Then the correction for the
 * rotor's acceleration within a tick: the exact recursion weighs the
 * back-EMF by exp(-(dt - s)/tau), the mean speed w_k weighs it evenly;
 * with w' = (Kt/J) i the difference is -c (i_k + i_k+1) with
 * c = Ke (Kt/J) tau^2 f(x) / (2 L), f(x) = (x/2)(1 - a) - (1 - a) + x a,
 * x = dt / tau (docs/identification.md). So the fitted pair is
 * ((a - c)/(1 + c), beta/(1 + c)). kt_over_j = 0 skips the correction.
 * Then R = (1 - a)/beta and L = R tau, tau = -dt / ln a. Qualities are
 * relative standard errors from the residual. Non-finite on failure.
 */
static void elec_estimate(agv_ident_motor_t *m, float ke, float kt_over_j, float dt,
                          float *r, float *l, float *q_r, float *q_l)
{
    const agv_ident_moments_t *mo = &m->mom;
    *r = NAN;
    *l = NAN;
    *q_r = NAN;
    *q_l = NAN;
    if (mo->n < 8u) {
        return;
    }
    /* Regressors i_k, u_k = V_k - Ke w_k and u_k-1; the response i_k+1. */
    const float (*cm)[AGV_IDENT_MOMENT_VARS] = mo->c;
    const float kk = ke * ke;
    const float s11 = cm[0][0];
    const float s12 = cm[0][1] - ke * cm[0][2];
    const float s13 = cm[0][3] - ke * cm[0][4];
    const float s22 = cm[1][1] - 2.0f * ke * cm[1][2] + kk * cm[2][2];
    const float s23 = cm[1][3] - ke * cm[1][4] - ke * cm[2][3] + kk * cm[2][4];
    const float s33 = cm[3][3] - 2.0f * ke * cm[3][4] + kk * cm[4][4];
    const float s1y = cm[0][5];
    const float s2y = cm[1][5] - ke * cm[2][5];
    const float s3y = cm[3][5] - ke * cm[4][5];
    /* The symmetric 3x3 inverse by cofactors. */
    const float c11 = s22 * s33 - s23 * s23;
    const float c12 = s13 * s23 - s12 * s33;
    const float c13 = s12 * s23 - s13 * s22;
    const float det = s11 * c11 + s12 * c12 + s13 * c13;
    if (!(det > 0.0f)) {
        return;
    }
    const float c22 = s11 * s33 - s13 * s13;
    const float c23 = s12 * s13 - s11 * s23;
    const float c33 = s11 * s22 - s12 * s12;
    const float th1 = (c11 * s1y + c12 * s2y + c13 * s3y) / det;
    const float th2 = (c12 * s1y + c22 * s2y + c23 * s3y) / det;
    const float th3 = (c13 * s1y + c23 * s2y + c33 * s3y) / det;
    /* A point sample of the current (the value at t_k+1) has th3 = 0; the
     * board's mean over the tick has th3 != 0, and both have
     * th2 + th3 = (1 - a) / R (docs/identification.md). */
    const float af = th1;
    const float bf = th2 + th3;
    float rss = cm[5][5] - th1 * s1y - th2 * s2y - th3 * s3y;
    rss = rss > 0.0f ? rss : 0.0f;
    const uint32_t dof = (uint32_t)mo->n - 4u;
    const float var = rss / (float)dof;
    const float var_a = var * c11 / det;
    const float var_b = var * (c22 + c33 + 2.0f * c23) / det;
    const float cov_ab = var * (c12 + c13) / det;
    float a = af;
    float b = bf;
    for (int it = 0; it < 3 && kt_over_j > 0.0f; it++) {
        if (!(a > 0.0f && a < 1.0f) || !(b > 0.0f)) {
            return;
        }
        const float x = -logf(a);
        const float one_a = -expm1f(-x);
        const float tau = dt / x;
        const float f = 0.5f * x * one_a - one_a + x * expf(-x);
        const float r_it = (1.0f - a) / b;
        const float cc = ke * kt_over_j * tau * tau * f / (2.0f * r_it * tau);
        a = af * (1.0f + cc) + cc;
        b = bf * (1.0f + cc);
    }
    if (!(a > 0.0f && a < 1.0f) || !(b > 0.0f)) {
        return;
    }
    const float one_a = 1.0f - a;
    const float ln_a = logf(a);
    *r = one_a / b;
    *l = -(*r) * dt / ln_a;
    /* d ln R = -da/(1-a) - db/b;  d ln L = -da (1/(1-a) + 1/(a ln a)) - db/b */
    const float ga_r = -1.0f / one_a;
    const float gb = -1.0f / b;
    const float ga_l = ga_r - 1.0f / (a * ln_a);
    *q_r = sqrtf(fabsf(ga_r * ga_r * var_a + 2.0f * ga_r * gb * cov_ab + gb * gb * var_b));
    *q_l = sqrtf(fabsf(ga_l * ga_l * var_a + 2.0f * ga_l * gb * cov_ab + gb * gb * var_b));
}

/* Ke from the steady windows at speed: V - R i = Ke w, weighted by the
 * window lengths; relative standard error from the residual and from R's. */
static void ke_estimate(const agv_ident_motor_t *m, float r, float q_r, float *ke, float *q)
{
    float num = 0.0f;
    float den = 0.0f;
    float iw = 0.0f;
    for (unsigned j = 1u; j <= AGV_IDENT_SPEED_LEVELS; j++) {
        const agv_ident_steady_t *st = &m->steady[j];
        const float n = (float)st->n;
        num += n * (st->v_mean - r * st->i_mean) * st->w_mean;
        den += n * st->w_mean * st->w_mean;
        iw += n * st->i_mean * st->w_mean;
    }
    *ke = den > 0.0f ? num / den : NAN;
    float rss = 0.0f;
    for (unsigned j = 1u; j <= AGV_IDENT_SPEED_LEVELS; j++) {
        const agv_ident_steady_t *st = &m->steady[j];
        const float e = st->v_mean - r * st->i_mean - *ke * st->w_mean;
        rss += (float)st->n * e * e;
    }
    const uint32_t dof = AGV_IDENT_SPEED_LEVELS - 1u; /* one slope fitted */
    const float var_fit = rss / (float)dof / den;
    const float dke_dr = -iw / den * r * q_r; /* absolute, from R's relative error */
    *q = sqrtf(var_fit + dke_dr * dke_dr) / fabsf(*ke);
}

/*
 * Weighted least squares A x = y (m rows <= 24, n = 4 columns) by
 * Householder QR after scaling the columns to unit norm. Returns the
 * residual sum of squares, x and the diagonal of (A^T A)^-1; negative if
 * rank deficient.
 */
#define LS_ROWS 24
#define LS_COLS 4
static float lsq_solve(float a[LS_ROWS][LS_COLS], float y[LS_ROWS], int m, float x[LS_COLS],
                       float var_diag[LS_COLS])
{
    const int n = LS_COLS;
    float scale[LS_COLS];
    for (int j = 0; j < n; j++) {
        float s2 = 0.0f;
        for (int i = 0; i < m; i++) {
            s2 += a[i][j] * a[i][j];
        }
        scale[j] = s2 > 0.0f ? 1.0f / sqrtf(s2) : 0.0f;
        if (scale[j] == 0.0f) {
            return -1.0f;
        }
        for (int i = 0; i < m; i++) {
            a[i][j] *= scale[j];
        }
    }
    for (int k = 0; k < n; k++) {
        float norm2 = 0.0f;
        for (int i = k; i < m; i++) {
            norm2 += a[i][k] * a[i][k];
        }
        const float norm = sqrtf(norm2);
        if (!(norm > 1e-6f)) {
            return -1.0f;
        }
        const float alpha = a[k][k] > 0.0f ? -norm : norm;
        const float v0 = a[k][k] - alpha;
        const float vnorm2 = norm2 - a[k][k] * a[k][k] + v0 * v0;
        a[k][k] = v0; /* v = (v0, a[k+1..][k]) */
        for (int j = k + 1; j <= n; j++) {
            float dot = 0.0f;
            for (int i = k; i < m; i++) {
                dot += a[i][k] * (j < n ? a[i][j] : y[i]);
            }
            const float f = 2.0f * dot / vnorm2;
            for (int i = k; i < m; i++) {
                if (j < n) {
                    a[i][j] -= f * a[i][k];
                } else {
                    y[i] -= f * a[i][k];
                }
            }
        }
        a[k][k] = alpha; /* R's diagonal; the reflector is no longer needed */
    }
    float rinv[LS_COLS][LS_COLS];
    memset(rinv, 0, sizeof rinv);
    for (int j = n - 1; j >= 0; j--) {
        float s = y[j];
        for (int q = j + 1; q < n; q++) {
            s -= a[j][q] * x[q];
        }
        x[j] = s / a[j][j];
        rinv[j][j] = 1.0f / a[j][j];
        for (int q = j + 1; q < n; q++) {
            float t = 0.0f;
            for (int p = j + 1; p <= q; p++) {
                t += a[j][p] * rinv[p][q];
            }
            rinv[j][q] = -t / a[j][j];
        }
    }
    float rss = 0.0f;
    for (int i = n; i < m; i++) {
        rss += y[i] * y[i];
    }
    for (int j = 0; j < n; j++) {
        float d = 0.0f;
        for (int q = j; q < n; q++) {
            d += rinv[j][q] * rinv[j][q];
        }
        var_diag[j] = d * scale[j] * scale[j];
        x[j] *= scale[j];
    }
    return rss;
}

/*
 * Mechanical fit, x = [J/Kt, b/Kt, Tc/Kt, i_offset]:
 *   steady window:  i = (b/Kt) w + (Tc/Kt) sgn(w) + i_off
 *   transition:     integral of i = (J/Kt) dw + (b/Kt) dtheta + (Tc/Kt) S + i_off T
 * (the integral of J w' = Kt i - b w - Tc sgn(w)), each row weighted to unit
 * current noise. The trapezoid of the sampled current misses
 * (dt^2/12) integral of i'', whose rotor part, -(Ke/L) w', sums to
 * -(Ke dt^2 / (12 L)) dw: added back to J/Kt (docs/identification.md).
 * Returns the RMS residual [A] or a negative value.
 */
static float mech_estimate(const agv_ident_motor_t *m, float ke, float l, float dt,
                           float x[LS_COLS], float sd[LS_COLS])
{
    float a[LS_ROWS][LS_COLS];
    float y[LS_ROWS];
    int rows = 0;
    for (unsigned j = 0u; j < AGV_IDENT_STEADY; j++) {
        const agv_ident_steady_t *st = &m->steady[j];
        const float wgt = sqrtf((float)st->n);
        const float sg = st->w_mean > 0.0f ? 1.0f : (st->w_mean < 0.0f ? -1.0f : 0.0f);
        a[rows][0] = 0.0f;
        a[rows][1] = wgt * st->w_mean;
        a[rows][2] = wgt * sg;
        a[rows][3] = wgt;
        y[rows] = wgt * st->i_mean;
        rows++;
    }
    for (unsigned t = 0u; t < AGV_IDENT_TRANSITIONS; t++) {
        const agv_ident_transition_t *tr = &m->tr[t];
        const float wgt = 1.0f / (dt * sqrtf((float)(tr->n > 0u ? tr->n : 1u)));
        a[rows][0] = wgt * (m->steady[t + 1].w_mean - m->steady[t].w_mean);
        a[rows][1] = wgt * tr->dtheta_rad;
        a[rows][2] = wgt * tr->sgn_int_s;
        a[rows][3] = wgt * tr->t_s;
        y[rows] = wgt * tr->i_int_as;
        rows++;
    }
    float var[LS_COLS] = {0.0f, 0.0f, 0.0f, 0.0f};
    const float rss = lsq_solve(a, y, rows, x, var);
    if (!(rss >= 0.0f)) {
        return -1.0f;
    }
    x[0] += ke * dt * dt / (12.0f * l);
    const int dof = rows - LS_COLS;
    const float s2 = rss / (float)dof;
    for (int j = 0; j < LS_COLS; j++) {
        sd[j] = sqrtf(s2 * var[j]);
    }
    return sqrtf(rss / (float)rows);
}

static bool ident_finite(const float *v, int n)
{
    for (int k = 0; k < n; k++) {
        if (!isfinite(v[k])) {
            return false;
        }
    }
    return true;
}

static float rel(float sd, float v)
{
    return sd / fabsf(v);
}

/* The fits of one motor, iterated (each needs a little of the others),
 * then SI values, qualities and checks. */
static void fit_motor(agv_ident_motor_t *m, const agv_ident_config_t *c,
                      agv_ident_result_t *res)
{
    const float dt = c->dt_s;
    float r = NAN;
    float l = NAN;
    float q_r = NAN;
    float q_l = NAN;
    float ke = c->prior.back_emf_v_s_rad;
    float q_ke = NAN;
    float kt_over_j = 0.0f;
    float x[LS_COLS] = {NAN, NAN, NAN, NAN};
    float sd[LS_COLS] = {NAN, NAN, NAN, NAN};
    float rms = -1.0f;
    bool going = true;
    for (int it = 0; it < FIT_ROUNDS && going; it++) {
        elec_estimate(m, ke, kt_over_j, dt, &r, &l, &q_r, &q_l);
        going = isfinite(r);
        if (going) {
            ke_estimate(m, r, q_r, &ke, &q_ke);
            rms = mech_estimate(m, ke, l, dt, x, sd);
            going = (rms >= 0.0f) && (x[0] > 0.0f);
        }
        if (going) {
            kt_over_j = 1.0f / x[0];
        }
    }
    const float kt = c->prior.torque_const_nm_a / c->prior.back_emf_v_s_rad * ke;
    res->value[AGV_IDV_R] = r;
    res->value[AGV_IDV_L] = l;
    res->value[AGV_IDV_KE] = ke;
    res->value[AGV_IDV_KT] = kt;
    res->value[AGV_IDV_J] = x[0] * kt;
    res->value[AGV_IDV_B] = x[1] * kt;
    res->value[AGV_IDV_TC] = x[2] * kt;
    res->quality[AGV_IDV_R] = q_r;
    res->quality[AGV_IDV_L] = q_l;
    res->quality[AGV_IDV_KE] = q_ke;
    res->quality[AGV_IDV_KT] = q_ke;
    for (int j = 0; j < 3; j++) {
        const float qx = rel(sd[j], x[j]);
        res->quality[AGV_IDV_J + j] = sqrtf(qx * qx + q_ke * q_ke);
    }
    res->j_over_kt_s2 = x[0];
    res->b_over_kt = x[1];
    res->tc_over_kt_a = x[2];
    res->current_offset_a = x[3];
    res->rms_residual_a = rms;

    const bool finite = ident_finite(res->value, AGV_IDV_COUNT) &&
                        ident_finite(res->quality, AGV_IDV_COUNT) && rms >= 0.0f;
    if (!finite || !(r > 0.0f) || !(l > 0.0f) || !(x[0] > 0.0f) || q_r > Q_MAX_R ||
        q_l > Q_MAX_L || q_ke > Q_MAX_KE || res->quality[AGV_IDV_J] > Q_MAX_J) {
        m->flags |= AGV_IDENT_F_FIT;
    }
    const float ke_ratio = ke / c->prior.back_emf_v_s_rad;
    if (isfinite(ke_ratio) && (ke_ratio < KE_RATIO_MIN || ke_ratio > KE_RATIO_MAX)) {
        m->flags |= AGV_IDENT_F_ENCODER_SCALE;
    }
    /* A drive with less friction than the noise floor: zero, not negative. */
    if (res->value[AGV_IDV_B] < 0.0f && x[1] > -3.0f * sd[1]) {
        res->value[AGV_IDV_B] = 0.0f;
    }
    if (res->value[AGV_IDV_TC] < 0.0f && x[2] > -3.0f * sd[2]) {
        res->value[AGV_IDV_TC] = 0.0f;
    }
    if (res->value[AGV_IDV_B] < 0.0f || res->value[AGV_IDV_TC] < 0.0f) {
        m->flags |= AGV_IDENT_F_FIT;
    }
}

static void finish(agv_ident_state_t *s, const agv_ident_config_t *c)
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        agv_ident_motor_t *m = &s->m[k];
        agv_ident_result_t *res = &s->result[k];
        res->flags = m->flags;
        res->valid = selected(c, k) && (m->flags & AGV_IDENT_F_FAULTS) == 0u && m->active;
        m->active = false;
    }
    s->phase = AGV_IDENT_PH_DONE;
    s->status = AGV_IDENT_DONE;
}

/* The fits of one motor per tick (about 30 000 instructions each on the
 * Cortex-M4F: four in one tick would not fit in a 1 ms period), then the
 * results. The bridges are off meanwhile (every wheel is at rest). */
static void fit_step(agv_ident_state_t *s, const agv_ident_config_t *c)
{
    while (s->fit_next < AGV_WHEEL_COUNT && !s->m[s->fit_next].active) {
        s->fit_next++;
    }
    if (s->fit_next < AGV_WHEEL_COUNT) {
        agv_ident_motor_t *m = &s->m[s->fit_next];
        fit_motor(m, c, &s->result[s->fit_next]);
        s->fit_next++;
        return;
    }
    finish(s, c);
}

/* ---- self-tuning ---------------------------------------------------------------------------- */

#define TUNE_MAX_MODEL_TICKS 3u
#define TUNE_OVERSHOOT_MAX 0.005f /* of the step, within the ticks too */
#define TUNE_STEP_TICKS 30u         /* the model's transient takes at most ~15 */
#define TUNE_SUBSTEPS 4
#define TUNE_AMPLITUDES 5

/* The model over a quarter of a tick, exactly: (w, i) under V held. */
typedef struct {
    float a[2][2];
    float b[2];
} sub_step_t;

static int sub_step_init(sub_step_t *st, const agv_motor_params_t *m, float extra_j, float h)
{
    agv_motor_state_matrix_t s;
    agv_motor_state_matrix(m, extra_j, &s);
    const agv_mat4_t mm = {{
        {s.a[0][0], s.a[0][1], s.b_voltage[0], 0.0f},
        {s.a[1][0], s.a[1][1], s.b_voltage[1], 0.0f},
        {0.0f, 0.0f, 0.0f, 0.0f},
        {0.0f, 0.0f, 0.0f, 0.0f},
    }};
    agv_mat4_t e;
    if (agv_mat4_exp(&mm, h, &e) != 0) {
        return -EINVAL;
    }
    for (int r = 0; r < 2; r++) {
        st->a[r][0] = e.m[r][0];
        st->a[r][1] = e.m[r][1];
        st->b[r] = e.m[r][2];
    }
    return 0;
}

/* Largest overshoot of the reference model of q (agv/speed_ff.h), within
 * the ticks as well, over steps from rest to 10, 30, 50, 70 and 90 % of the
 * speed the model's share of the nominal supply holds. */
static float ff_overshoot(const agv_params_t *q, float wheel_inertia_kg_m2)
{
    agv_motor_params_t motor;
    agv_motor_params_from(q, &motor);
    agv_speed_ff_config_t ff;
    sub_step_t sub;
    const float dt = (float)(uint32_t)q->control_period_us * 1e-6f;
    if (agv_speed_ff_config_init(&ff, &motor, wheel_inertia_kg_m2, q->enc_observer_bw_rad_s,
                                 q->ff_v_margin, q->ff_horizon_s, dt) != 0 ||
        sub_step_init(&sub, &motor, wheel_inertia_kg_m2, dt / (float)TUNE_SUBSTEPS) != 0) {
        return INFINITY;
    }
    const float v_max = q->max_duty * q->supply_nominal_v;
    const float w_hold = q->ff_v_margin * v_max / ff.hold_v_per_w;
    float worst = 0.0f;
    for (int a = 1; a <= TUNE_AMPLITUDES; a++) {
        const float w_t = (0.2f * (float)a - 0.1f) * w_hold;
        agv_speed_ff_state_t st;
        agv_speed_ff_reset(&st, 0.0f, 0.0f);
        float peak = 0.0f;
        for (uint32_t t = 0; t < TUNE_STEP_TICKS; t++) {
            float w = st.w_rad_s;
            float i = st.i_a;
            const agv_speed_ff_out_t o = agv_speed_ff_step(&st, &ff, w_t, v_max, 0.0f);
            for (int k = 0; k < TUNE_SUBSTEPS; k++) {
                const float w2 = sub.a[0][0] * w + sub.a[0][1] * i + sub.b[0] * o.ff_v;
                i = sub.a[1][0] * w + sub.a[1][1] * i + sub.b[1] * o.ff_v;
                w = w2;
                peak = w > peak ? w : peak;
            }
        }
        const float over = (peak - w_t) / w_t;
        worst = over > worst ? over : worst;
    }
    return worst;
}

/* The shortest deadbeat horizon (two model steps of 1, 2 or 3 ticks) whose
 * reference model does not overshoot: a drive whose current needs longer
 * than one tick to reverse cannot brake the model in two single ticks. */
static void tune_horizon(agv_params_t *q, float wheel_inertia_kg_m2)
{
    const float dt = (float)(uint32_t)q->control_period_us * 1e-6f;
    for (uint32_t n = 1u; n <= TUNE_MAX_MODEL_TICKS; n++) {
        q->ff_horizon_s = 2.0f * (float)n * dt;
        if (ff_overshoot(q, wheel_inertia_kg_m2) <= TUNE_OVERSHOOT_MAX) {
            return;
        }
    }
}

int agv_ident_tune(agv_params_t *p, const agv_ident_result_t *r, float bandwidth_rad_s,
                   float wheel_inertia_kg_m2)
{
    if (p == NULL || r == NULL || !r->valid || !ident_finite(r->value, AGV_IDV_COUNT) ||
        !(bandwidth_rad_s > 0.0f) || !isfinite(bandwidth_rad_s) ||
        !(wheel_inertia_kg_m2 >= 0.0f)) {
        return -EINVAL;
    }
    const float rr = r->value[AGV_IDV_R];
    const float ll = r->value[AGV_IDV_L];
    const float ke = r->value[AGV_IDV_KE];
    const float kt = r->value[AGV_IDV_KT];
    const float jj = r->value[AGV_IDV_J];
    const float bb = r->value[AGV_IDV_B];
    const float a0 = ke + rr * bb / kt;
    const float a1 = (jj * rr + bb * ll) / kt;
    agv_params_t q = *p;
    q.motor_r_ohm = rr;
    q.motor_l_h = ll;
    q.motor_kt_nm_a = kt;
    q.motor_ke_v_s_rad = ke;
    q.motor_j_kg_m2 = jj - wheel_inertia_kg_m2;
    q.motor_b_nm_s_rad = bb;
    q.pid_kp = bandwidth_rad_s * a1;
    q.pid_ki = bandwidth_rad_s * a0;
    q.pid_kd = 0.0f;
    q.enc_observer_bw_rad_s = ident_clamp(10.0f * bandwidth_rad_s, 150.0f, 5000.0f);
    q.pid_feedforward = (float)AGV_FF_MODEL_DYNAMIC;
    if (agv_params_validate(&q, NULL) != 0) {
        return -EINVAL;
    }
    tune_horizon(&q, wheel_inertia_kg_m2);
    if (agv_params_validate(&q, NULL) != 0) {
        return -EINVAL;
    }
    *p = q;
    return 0;
}

unsigned agv_ident_combine(const agv_ident_result_t r[AGV_WHEEL_COUNT], uint8_t motor_mask,
                           agv_ident_result_t *out)
{
    if (r == NULL || out == NULL) {
        return 0u;
    }
    agv_ident_result_t acc;
    memset(&acc, 0, sizeof acc);
    unsigned n = 0u;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        if ((((unsigned)motor_mask >> (unsigned)k) & 1u) == 0u || !r[k].valid) {
            continue;
        }
        n++;
        for (int v = 0; v < AGV_IDV_COUNT; v++) {
            acc.value[v] += r[k].value[v];
            acc.quality[v] = r[k].quality[v] > acc.quality[v] ? r[k].quality[v] : acc.quality[v];
        }
        acc.j_over_kt_s2 += r[k].j_over_kt_s2;
        acc.b_over_kt += r[k].b_over_kt;
        acc.tc_over_kt_a += r[k].tc_over_kt_a;
        acc.current_offset_a += r[k].current_offset_a;
        acc.rms_residual_a = r[k].rms_residual_a > acc.rms_residual_a ? r[k].rms_residual_a
                                                                      : acc.rms_residual_a;
        acc.flags |= r[k].flags;
    }
    if (n == 0u) {
        return 0u;
    }
    const float inv = 1.0f / (float)n;
    for (int v = 0; v < AGV_IDV_COUNT; v++) {
        acc.value[v] *= inv;
    }
    acc.j_over_kt_s2 *= inv;
    acc.b_over_kt *= inv;
    acc.tc_over_kt_a *= inv;
    acc.current_offset_a *= inv;
    acc.valid = true;
    acc.kt_from_ratio = true;
    *out = acc;
    return n;
}

/* ---- the results into a parameter set ------------------------------------------------------ */

/* The model of r (tuned when tune_bw_rad_s > 0) into p's common rows. */
static int stage_model(agv_params_t *p, const agv_ident_result_t *r, float iw)
{
    if (p->tune_bw_rad_s > 0.0f) {
        return agv_ident_tune(p, r, p->tune_bw_rad_s, iw);
    }
    agv_params_t q = *p;
    q.motor_r_ohm = r->value[AGV_IDV_R];
    q.motor_l_h = r->value[AGV_IDV_L];
    q.motor_ke_v_s_rad = r->value[AGV_IDV_KE];
    q.motor_kt_nm_a = r->value[AGV_IDV_KT];
    q.motor_j_kg_m2 = r->value[AGV_IDV_J] - iw;
    q.motor_b_nm_s_rad = r->value[AGV_IDV_B];
    if (agv_params_validate(&q, NULL) != 0) {
        return -EINVAL;
    }
    *p = q;
    return 0;
}

/* Stage 0: the common rows from the mean, and the polarity bits. */
static int stage_common(agv_params_t *p, const agv_ident_result_t r[AGV_WHEEL_COUNT],
                        uint8_t motor_mask, float iw)
{
    agv_ident_result_t mean;
    if (agv_ident_combine(r, motor_mask, &mean) == 0u) {
        return -EINVAL;
    }
    const int rc = stage_model(p, &mean, iw);
    uint32_t flip = 0u;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        if (r[k].valid && (r[k].flags & AGV_IDENT_F_REVERSED) != 0u) {
            flip |= 1u << (unsigned)k;
        }
    }
    const uint32_t mask = (uint32_t)p->motor_polarity_mask ^ flip;
    p->motor_polarity_mask = (float)mask;
    return rc;
}

/* Stage 1 + k: wheel k's rows from its own result (a wheel without one
 * keeps its rows). The model is designed in a copy's common rows, then
 * moved to the wheel's: the common rows keep the mean. */
static int stage_wheel(agv_params_t *p, const agv_ident_result_t *r, bool in_mask, int k,
                       float iw)
{
    if (!in_mask || !r->valid) {
        return 0;
    }
    agv_params_t q = *p;
    if (stage_model(&q, r, iw) != 0) {
        return -EINVAL;
    }
    agv_params_t out = *p;
    for (int w = 0; w < (int)AGV_WP_COUNT; w++) {
        const agv_wheel_param_t which = (agv_wheel_param_t)w;
        const bool gain = which == AGV_WP_PID_KP || which == AGV_WP_PID_KI ||
                          which == AGV_WP_FF_HORIZON;
        if (!gain || q.tune_bw_rad_s > 0.0f) {
            *agv_param_wheel_row(&out, which, k) = *agv_param_wheel_row(&q, which, -1);
        }
    }
    if (agv_params_validate(&out, NULL) != 0) {
        return -EINVAL;
    }
    *p = out;
    return 0;
}

int agv_ident_stage(agv_params_t *p, const agv_ident_result_t r[AGV_WHEEL_COUNT],
                    uint8_t motor_mask, float wheel_inertia_kg_m2, unsigned stage)
{
    if (p == NULL || r == NULL || stage > (unsigned)AGV_WHEEL_COUNT) {
        return -EINVAL;
    }
    if (stage == 0u) {
        return stage_common(p, r, motor_mask, wheel_inertia_kg_m2);
    }
    const int k = (int)stage - 1;
    const bool in_mask = (((unsigned)motor_mask >> (unsigned)k) & 1u) != 0u;
    return stage_wheel(p, &r[k], in_mask, k, wheel_inertia_kg_m2);
}
