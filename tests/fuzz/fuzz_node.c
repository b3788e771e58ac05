/*
 * libFuzzer harness: the CAN node (agv_node_step) against an independent
 * model of its frame intake and a set of safety invariants.
 *
 * The input is a script: a header (preset, tick period, clock offset near
 * either 32-bit wrap, node id, ...) and then operations: frames of every
 * kind (valid and corrupted E2E, repeated and jumping counters, wrong DLC,
 * reserved bits, other nodes and devices, parameter requests at the edges
 * of every range, NaN, infinities), sensor values (NaN and extremes), the
 * e-stop and tick-late inputs, the CAN controller's status, encoder
 * glitches, command streams and long silent stretches.
 *
 * The model is written from docs/can-protocol.md, not from src/: which
 * frames are accepted, rejected or refused and how each is counted, the E2E
 * receivers, the watchdog, the parameter service and its answers, the state
 * machine and the latched faults, the telemetry schedule. Where the doc
 * leaves a choice open (the order of checks for a write that breaks two
 * rules, the physics-based faults STALL and TRACKING, a write undone as
 * inconsistent) the model accepts every documented outcome and then
 * follows the node's.
 *
 * The identification (docs: "Identification") is in the model as far as
 * the doc states it: MODE identify from IDLE (bits 12..15 its motor mask),
 * the keep-alive and each way out of IDENTIFY, its parameter rules, when
 * IDENT_STATUS and IDENT_RESULT may go out and their fields' ranges. What
 * the run itself does on the harness's sensors (its phases, its findings,
 * when it is done) is the node's: the model follows the parameters the
 * results are documented to write, and only those.
 *
 * Invariants on every tick: outputs off unless ENABLED (or IDENTIFY, then
 * within the max_duty the run began with), |duty| <= max_duty;
 * no NaN or infinity in any output or telemetry value; while ENABLED no
 * wheel reference beyond wheel_limit_rad_s (unless it is coming down from
 * beyond it) and no reference change faster than the active acceleration
 * or stop limits allow; every enabled telemetry message at its period;
 * HEARTBEAT, BUS_STATUS and DIAG carry what the model says.
 *
 * A time-shift is part of the set-up: all of the node's time stamps are
 * moved by an offset right after init (the node only uses differences, so
 * this is a node that has been running for that long).
 *
 * Known bugs (issue 14, items 1-6) each have a class; AGV_FUZZ_KNOWN lists
 * the ones tolerated in the bounded runs (see fuzz_util.h).
 */
#include <float.h>
#include <math.h>

#include "agv/node.h"
#include "agv/params.h"
#include "fuzz_util.h"

/* ---- protocol facts, from docs/can-protocol.md ------------------------------ */

enum { ST_BOOT = 0, ST_IDLE = 1, ST_ENABLED = 2, ST_FAULT = 3, ST_IDENT = 4 };

#define F_ESTOP_CMD (1u << 0)
#define F_ESTOP_INPUT (1u << 1)
#define F_CMD_TIMEOUT (1u << 2)
#define F_UNDERVOLTAGE (1u << 3)
#define F_OVERVOLTAGE (1u << 4)
#define F_OVERCURRENT (1u << 5)
#define F_STALL (1u << 6)
#define F_SENSOR (1u << 7)
#define F_TICK (1u << 8)
#define F_CAN_INIT (1u << 9)
#define F_CONFIG (1u << 10)
#define F_TRACKING (1u << 11)

#define W_CMD_TIMEOUT (1u << 0)
#define W_CAN_PASSIVE (1u << 3)
#define W_BUS_OFF_SEEN (1u << 4)
#define W_NV_DEFAULTS (1u << 5)
#define W_CMD_REJECTED (1u << 8)

enum {
    C_MODE = 0x00, C_TWIST = 0x01, C_WHEEL = 0x02, C_HEARTBEAT = 0x03, C_PARAM_REQ = 0x04,
    C_PARAM_RSP = 0x05, C_BUS_STATUS = 0x0E, C_DIAG = 0x10, C_IDENT_STATUS = 0x11,
    C_IDENT_RESULT = 0x12
};

/* docs/can-protocol.md, "Identification": MODE identify (4) from IDLE,
 * IDENT_STATUS every 50 ms in IDENTIFY and for 1 s after it, IDENT_RESULT
 * only in IDENTIFY; the parameters the results go into (the motor model,
 * the tuned loop, motor_polarity_mask). */
#define MODE_IDENTIFY 4u
#define IDENT_STATUS_PERIOD_US 50000u
#define IDENT_REPORT_AFTER_US 1000000u
static const uint16_t k_ident_writes[] = {0x0109, 0x0201, 0x0202, 0x0203, 0x0204, 0x0205,
                                          0x0206, 0x0304, 0x0401, 0x0402, 0x0403, 0x0408,
                                          0x040B};

/* The telemetry messages and their period parameters. */
#define NTLM 14
static const struct {
    unsigned code;
    uint16_t param;
} k_tlm[NTLM] = {
    {0x03, 0x0901}, {0x06, 0x0902}, {0x07, 0x0903}, {0x08, 0x0904}, {0x09, 0x0905}, {0x0A, 0x0906},
    {0x0B, 0x0907}, {0x0C, 0x0908}, {0x0D, 0x0909}, {0x0E, 0x090A}, {0x10, 0x090B},
    {0x1A, 0x090C}, {0x1B, 0x090D}, {0x1C, 0x090E}, /* TRACTION, TRACTION_MARGIN, PAYLOAD */
};
#define PHASE_MAX_US 10000u /* "each message has its own phase (one per millisecond)" */

/* Parameter ids the model reads. */
enum {
    P_WHEEL_RADIUS = 0x0101, P_HALF_WHEELBASE = 0x0102, P_HALF_TRACK = 0x0103,
    P_POLARITY = 0x0108, P_ENC_CPR = 0x0301, P_GEAR = 0x0302, P_ENC_BITS = 0x0303,
    P_WHEEL_LIMIT = 0x0501, P_ACCEL_X = 0x0502, P_ACCEL_Y = 0x0503, P_ACCEL_WZ = 0x0504,
    P_STOP_M = 0x0505, P_STOP_RAD = 0x0506, P_MAX_DUTY = 0x0508, P_DECEL_X = 0x0509,
    P_DECEL_Y = 0x050A, P_DECEL_WZ = 0x050B, P_WHEEL_ACCEL = 0x050F, P_WHEEL_DECEL = 0x0510,
    P_NODE_ID = 0x0701,
    P_E2E_ENABLE = 0x0703, P_CANOPEN_ENABLE = 0x0A01, P_E2E_WINDOW = 0x0704, P_CMD_TIMEOUT = 0x0705, P_LATCHES = 0x0706,
    P_UNDERVOLTAGE = 0x0801, P_OVERVOLTAGE = 0x0802, P_OVERCURRENT = 0x0803, P_PERIOD_US = 0x0409
};

/* Findings that are not in issue 14 get classes from 21 on. */
#define NEW_ESTOP_AFTER_CLEAR 21

#define ABSURD 1000.0f /* beyond every parameter range: item 5 when not plausibility-checked */
/* Ticks per input: enough for 2^31 us at 6 ms; AGV_FUZZ_MAX_TICKS lowers it
 * (the bounded runs of make test, where a slow input must not look like a
 * hang on a loaded machine). */
#define MAX_TICKS_DEFAULT 400000u
static uint32_t g_max_ticks = MAX_TICKS_DEFAULT;
#define MAX_TICKS g_max_ticks

/* ---- the model --------------------------------------------------------------- */

typedef struct {
    bool synced;
    bool have_last; /* a frame was accepted since boot */
    uint8_t last;
    bool guard;     /* unsynced, but the last accepted counter is refused */
    bool guard_from_enable; /* ... because ENABLED was entered (item 6) */
    uint64_t last_ok_us;
} e2e_m_t;

typedef struct {
    uint8_t op;
    uint16_t param;
    uint8_t status_mask; /* allowed statuses (bits) */
    bool check_value;
    float value;
    bool adopt_write;    /* a write whose status the node chooses (0 or 2) */
    float written;
    size_t pindex;
} rsp_exp_t;

typedef struct {
    uint32_t period_ms;
    bool has_deadline;
    uint64_t deadline_us;
    bool tx_was_full;   /* item 2 */
    bool long_off;      /* item 4 */
    uint64_t off_since_us;
} tlm_m_t;

typedef struct {
    uint64_t now;
    uint32_t period_us;
    int state;
    uint16_t faults;
    uint16_t persistent;
    uint32_t rej_crc, rej_counter, rej_dlc, rej_range, rej_unknown, rej_state, cmd_timeouts;
    bool any_reject;
    uint64_t last_reject_us;
    e2e_m_t e2e[3];
    int kind; /* 0 stop, 1 twist body, 2 twist world, 3 wheels */
    bool timed_out;
    uint64_t last_feed_us;
    unsigned oc_ticks;
    unsigned uv_ticks; /* consecutive ticks with the supply below undervoltage_v */
    agv_can_frame_t q[AGV_NODE_PARAM_QUEUE];
    int qlen;
    bool save_answer_due;
    uint16_t save_param;
    int save_result;
    tlm_m_t tl[NTLM];
    uint8_t hb_counter;
    bool hb_started;    /* the first HEARTBEAT sets the counter's phase */
    bool bus_off_seen;
    bool from_storage;
    /* identification */
    bool id_started;
    uint64_t id_keepalive_us;
    uint64_t id_left_us;
    uint32_t id_left_tick;
    uint64_t id_status_deadline_us;
    unsigned id_mask;
    float id_max_duty; /* the largest max_duty since the run began (it takes its own at start) */
    float p[sizeof(agv_params_t) / sizeof(float)]; /* one per parameter */
} model_t;

static size_t g_nparam;

static uint8_t g_pmap[0x1000]; /* id -> index + 1 (ids are below 0x1000) */

static void pmap_init(void)
{
    g_nparam = agv_param_count();
    memset(g_pmap, 0, sizeof g_pmap);
    for (size_t i = 0; i < g_nparam && i < 255u; i++) {
        const uint16_t id = agv_param_desc_at(i)->id;
        if (id < 0x1000u) {
            g_pmap[id] = (uint8_t)(i + 1u);
        }
    }
}

static size_t pidx(uint16_t id)
{
    if (id < 0x1000u && g_pmap[id] != 0u) {
        return g_pmap[id] - 1u;
    }
    for (size_t i = 0; i < g_nparam; i++) {
        if (agv_param_desc_at(i)->id == id) {
            return i;
        }
    }
    return SIZE_MAX;
}
static float mp(const model_t *m, uint16_t id) { return m->p[pidx(id)]; }

/* ---- the harness state ---------------------------------------------------------- */

typedef struct {
    agv_node_t node;
    model_t m;
    agv_can_frame_t pending[AGV_NODE_RX_MAX];
    int npending;
    agv_node_input_t in;
    uint8_t node_id;
    uint32_t offset;
    uint8_t tx_ctr[3];
    double enc[AGV_WHEEL_COUNT];
    bool save_fails;
    bool absurd_seen;     /* item 5 */
    bool prev_enabled;
    float prev_ref[AGV_WHEEL_COUNT];
    int prev_path;        /* 0 twist, 1 wheels */
    uint32_t ticks;
    bool boot_semantics_code; /* item 3 tolerated: BOOT refuses enable */
    bool reenable_full_reset; /* item 6 tolerated: entering ENABLED drops the replay guard */
    bool boot_enable;         /* an enable was taken in the BOOT tick (item 3) */
    bool replay_refused;      /* this tick: a repeat refused only by the re-enable guard (item 6) */
} harness_t;

static harness_t H;

/* ---- model: frames ------------------------------------------------------------------ */

static void note_reject(model_t *m, uint32_t *counter)
{
    (*counter)++;
    m->any_reject = true;
    m->last_reject_us = m->now;
}

/* IDENTIFY ends (docs: any other MODE, the keep-alive's lapse, a fault). */
static void leave_ident(harness_t *h)
{
    model_t *m = &h->m;
    m->id_left_us = m->now;
    m->id_left_tick = h->ticks;
}

static void enter_ident(harness_t *h, unsigned motors)
{
    model_t *m = &h->m;
    m->state = ST_IDENT;
    m->id_started = true;
    m->id_keepalive_us = m->now;
    m->id_status_deadline_us = m->now; /* the first IDENT_STATUS in the entering tick */
    m->id_mask = motors == 0u ? 15u : motors;
    m->id_max_duty = mp(m, P_MAX_DUTY);
}

static void enter_enabled(harness_t *h)
{
    model_t *m = &h->m;
    m->state = ST_ENABLED;
    for (int k = 0; k < 3; k++) {
        e2e_m_t *s = &m->e2e[k];
        s->synced = false;
        /* docs: "Entering ENABLED re-synchronises all three types" and "a
         * stuck transmitter that repeats one frame is rejected as repeated
         * and times out": re-synchronised, but never to the frame accepted
         * last. */
        s->guard = h->reenable_full_reset ? false : s->have_last;
        s->guard_from_enable = s->guard;
    }
    m->kind = 0;
    m->timed_out = false;
    m->last_feed_us = m->now;
}

typedef struct {
    bool clear;      /* a clear_faults in FAULT this tick */
    uint16_t events; /* fault events since the clear */
    uint16_t after_clear; /* events after a clear (NEW_ESTOP_AFTER_CLEAR) */
} tick_ctx_t;

static void take_command(harness_t *h, tick_ctx_t *t, const agv_can_frame_t *f, unsigned code)
{
    model_t *m = &h->m;
    const unsigned want_dlc = code == C_MODE ? 3u : 8u;
    if (f->dlc != want_dlc) {
        note_reject(m, &m->rej_dlc);
        return;
    }
    const unsigned slot = code;
    const unsigned crc_at = code == C_MODE ? 2u : 7u;
    const unsigned ctr_bit = code == C_MODE ? 8u : code == C_TWIST ? 48u : 52u;
    const uint8_t c = (uint8_t)fz_get_bits(f->data, ctr_bit, 4);
    e2e_m_t *s = &m->e2e[slot];
    if (mp(m, P_E2E_ENABLE) != 0.0f) {
        const uint64_t timeout_us = (uint64_t)mp(m, P_CMD_TIMEOUT) * 1000u;
        if (s->synced && m->now - s->last_ok_us > timeout_us) {
            s->synced = false; /* "silent for longer than cmd_timeout_ms" */
            s->guard = true;
            s->guard_from_enable = false;
        }
        if (fz_e2e_crc(f->id, f->data, f->dlc, crc_at) != f->data[crc_at]) {
            note_reject(m, &m->rej_crc);
            return;
        }
        const unsigned window = (unsigned)mp(m, P_E2E_WINDOW);
        if (s->synced) {
            const unsigned delta = (unsigned)(c - s->last) & 15u;
            if (delta == 0u) {
                note_reject(m, &m->rej_counter);
                return;
            }
            if (delta > window) {
                if (delta <= 8u) {
                    s->last = c; /* frames were lost: follow */
                }
                note_reject(m, &m->rej_counter);
                return;
            }
        } else if (s->guard && c == s->last) {
            h->replay_refused |= s->guard_from_enable;
            note_reject(m, &m->rej_counter);
            return;
        }
        s->last = c;
        s->have_last = true;
        s->synced = true;
        s->guard = false;
        s->guard_from_enable = false;
    } else {
        s->synced = false;
        s->guard = false;
        s->guard_from_enable = false;
    }
    s->last_ok_us = m->now;
    /* Decode: reserved bits and enumerations. */
    if (code == C_MODE) {
        const unsigned mode = f->data[0];
        /* bits 12..15 are the identify mode's motor mask (ignored with the
         * other modes) */
        if (mode > MODE_IDENTIFY) {
            note_reject(m, &m->rej_range);
            return;
        }
        /* docs: any MODE but identify ends an identification (estop through
         * its fault); enable is refused as well */
        const bool identifying = m->state == ST_IDENT;
        if (identifying && mode != MODE_IDENTIFY && mode != 2u) {
            m->state = ST_IDLE;
            leave_ident(h);
        }
        const bool boot = m->state == ST_BOOT;
        const int as = boot ? ST_IDLE : m->state; /* "frames in BOOT are handled as in IDLE" */
        switch (mode) {
        case 0:
            if (as == ST_ENABLED) {
                m->state = ST_IDLE;
            }
            break;
        case 1:
            h->boot_enable |= boot;
            if (identifying) {
                note_reject(m, &m->rej_state);
            } else if (as == ST_IDLE && !(boot && h->boot_semantics_code)) {
                enter_enabled(h);
            } else if (as != ST_ENABLED) {
                note_reject(m, &m->rej_state);
            }
            break;
        case 2:
            t->events |= F_ESTOP_CMD;
            if (t->clear) {
                t->after_clear |= F_ESTOP_CMD;
            }
            break;
        case MODE_IDENTIFY:
            if (as == ST_IDLE) {
                enter_ident(h, (unsigned)fz_get_bits(f->data, 12, 4));
            } else if (m->state == ST_IDENT) {
                m->id_keepalive_us = m->now; /* the keep-alive */
            } else {
                note_reject(m, &m->rej_state);
            }
            break;
        default:
            if (m->state == ST_FAULT) {
                t->clear = true;
                /* the clear drops what came before it, except an estop:
                 * docs, an estop in the same tick stands in either order */
                t->events &= (uint16_t)F_ESTOP_CMD;
            }
            break;
        }
        return;
    }
    if (code == C_TWIST && fz_get_bits(f->data, 53, 3) != 0u) {
        note_reject(m, &m->rej_range);
        return;
    }
    if (m->state != ST_ENABLED) {
        note_reject(m, &m->rej_state);
        return;
    }
    m->kind = code == C_WHEEL ? 3 : (fz_get_bits(f->data, 52, 1) != 0u ? 2 : 1);
    m->last_feed_us = m->now;
    m->timed_out = false;
}

/* ---- model: the parameter service ----------------------------------------------------- */

static bool is_integral(float v) { return v == floorf(v); }

/* The individual checks of a write (docs, "Parameters", op 1): the statuses
 * the rules allow, as a bit mask; adopt = the node may still undo it. */
static uint8_t write_statuses(const model_t *m, const agv_param_desc_t *d, float v, bool *adopt)
{
    uint8_t s = 0u;
    *adopt = false;
    /* docs: IDENTIFY takes PARAM writes only to live parameters, no save/restore */
    const bool enabled = m->state == ST_ENABLED || m->state == ST_IDENT;
    const bool not_live = enabled && (d->flags & AGV_PF_LIVE) == 0u;
    if (!isfinite(v)) {
        s |= 1u << 6;
    }
    /* docs: a per-wheel row (AGV_PF_UNSET0) takes 0 besides its range */
    bool range_ok = isfinite(v) && ((v >= d->min && v <= d->max) ||
                                    (v == 0.0f && (d->flags & AGV_PF_UNSET0) != 0u));
    if (range_ok && d->type != AGV_PT_F32 && !is_integral(v)) {
        range_ok = false;
    }
    if (range_ok && d->id == P_ENC_BITS && v != 16.0f && v != 32.0f) {
        range_ok = false;
    }
    if (range_ok && d->id == 0x0702 && v != 125.0f && v != 250.0f && v != 500.0f &&
        v != 1000.0f) {
        range_ok = false;
    }
    if (isfinite(v) && !range_ok) {
        s |= 1u << 2;
    }
    if (not_live) {
        s |= 1u << 3;
    }
    if (s == 0u) {
        *adopt = true;
        s = (1u << 0) | (1u << 2); /* applied, or undone as inconsistent */
    }
    return s;
}

static void set_param(harness_t *h, size_t i, float v);

static void serve_params(harness_t *h, rsp_exp_t *exp, int *nexp, bool *expect_save)
{
    model_t *m = &h->m;
    if (m->save_answer_due) {
        m->save_answer_due = false;
        exp[*nexp] = (rsp_exp_t){.op = 2, .param = m->save_param,
                                 .status_mask = (uint8_t)(1u << (m->save_result == 0 ? 0 : 5))};
        (*nexp)++;
    }
    if (m->qlen == 0) {
        return;
    }
    const agv_can_frame_t f = m->q[0];
    m->qlen--;
    memmove(&m->q[0], &m->q[1], (size_t)m->qlen * sizeof m->q[0]);
    if (f.dlc != 8u) {
        note_reject(m, &m->rej_dlc);
        return;
    }
    if (f.data[3] != 0u) { /* PARAM_REQ reserved byte */
        note_reject(m, &m->rej_range);
        return;
    }
    const uint8_t op = f.data[0];
    const uint16_t id = (uint16_t)(f.data[1] | (f.data[2] << 8));
    float v;
    memcpy(&v, &f.data[4], sizeof v);
    const size_t i = pidx(id);
    const agv_param_desc_t *d = i != SIZE_MAX ? agv_param_desc_at(i) : NULL;
    const bool enabled = m->state == ST_ENABLED || m->state == ST_IDENT;
    rsp_exp_t e = {.op = op, .param = id};
    switch (op) {
    case 0:
        e.status_mask = (uint8_t)(1u << (d != NULL ? 0 : 1));
        break;
    case 1:
        if (d == NULL) {
            e.status_mask = 1u << 1;
        } else {
            bool adopt = false;
            e.status_mask = write_statuses(m, d, v, &adopt);
            e.adopt_write = adopt;
            e.written = v;
            e.pindex = i;
        }
        break;
    case 2:
        if (!enabled) {
            *expect_save = true;
            m->save_param = id;
            return; /* answered when stored */
        }
        e.status_mask = 1u << 3;
        break;
    case 3:
        if (enabled) {
            e.status_mask = 1u << 3;
        } else {
            e.status_mask = 1u << 0;
            for (size_t k = 0; k < g_nparam; k++) {
                set_param(h, k, agv_param_desc_at(k)->default_value);
            }
        }
        break;
    default:
        e.status_mask = 1u << 4;
        break;
    }
    /* "the value now in force" for reads and writes (a write's value is
     * filled in once the node's choice is known) */
    if (e.status_mask == (1u << 6)) {
        note_reject(m, &m->rej_range); /* "value NaN or infinite: status 6, rej_range" */
    }
    e.check_value = d != NULL && (op == 0 || op == 1);
    e.value = d != NULL ? m->p[i] : 0.0f;
    exp[*nexp] = e;
    (*nexp)++;
}

/* ---- model: telemetry periods ------------------------------------------------------------- */

static int tlm_of_param(uint16_t id)
{
    for (int k = 0; k < NTLM; k++) {
        if (k_tlm[k].param == id) {
            return k;
        }
    }
    return -1;
}

static uint64_t u64max(uint64_t a, uint64_t b) { return a > b ? a : b; }

static void period_changed(harness_t *h, int k, uint32_t p_new_ms)
{
    model_t *m = &h->m;
    tlm_m_t *t = &m->tl[k];
    const uint32_t p_old_ms = t->period_ms;
    t->period_ms = p_new_ms;
    const uint64_t tick = m->period_us;
    if (p_new_ms == 0u) {
        if (p_old_ms != 0u) {
            t->has_deadline = false;
            t->off_since_us = m->now;
        }
        return;
    }
    const uint64_t p = (uint64_t)p_new_ms * 1000u;
    if (p_old_ms == 0u) {
        t->has_deadline = true;
        t->deadline_us = m->now + u64max(p, tick) + 2u * tick;
        t->long_off = m->now - t->off_since_us >= (1ull << 31) - 2u * tick;
        t->tx_was_full = false;
    } else if (p_new_ms != p_old_ms) {
        t->deadline_us = u64max(t->deadline_us, m->now + u64max(p, tick) + 2u * tick);
    }
}

static void set_param(harness_t *h, size_t i, float v)
{
    model_t *m = &h->m;
    m->p[i] = v;
    const int k = tlm_of_param(agv_param_desc_at(i)->id);
    if (k >= 0) {
        period_changed(h, k, (uint32_t)v);
    }
}

/* ---- checks -------------------------------------------------------------------------------- */

static bool finite_all(const float *v, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(v[i])) {
            return false;
        }
    }
    return true;
}

static void check_finite(harness_t *h, const agv_node_output_t *out)
{
    const agv_node_t *n = &h->node;
    const agv_control_output_t *c = &n->last;
    const char *bad = NULL;
    if (!finite_all(out->duty, AGV_WHEEL_COUNT)) {
        bad = "duty";
    } else if (!finite_all(c->wheel_ref_rad_s, AGV_WHEEL_COUNT)) {
        bad = "wheel references";
    } else if (!finite_all(c->wheel_rad_s, AGV_WHEEL_COUNT)) {
        bad = "wheel speeds";
    } else if (!finite_all(c->voltage_v, AGV_WHEEL_COUNT)) {
        bad = "motor voltages";
    } else if (!finite_all(c->torques.tau_d_nm, AGV_WHEEL_COUNT)) {
        bad = "wheel torques";
    } else if (!isfinite(c->force.fx_n) || !isfinite(c->force.fy_n) || !isfinite(c->force.mz_nm)) {
        bad = "body force";
    } else if (!isfinite(c->twist_ref.vx_m_s) || !isfinite(c->twist_ref.vy_m_s) ||
               !isfinite(c->twist_ref.wz_rad_s)) {
        bad = "twist reference";
    } else if (!isfinite(c->twist_meas.vx_m_s) || !isfinite(c->twist_meas.vy_m_s) ||
               !isfinite(c->twist_meas.wz_rad_s) || !isfinite(c->slip_residual_rad_s)) {
        bad = "measured twist";
    } else if (!isfinite(c->pose.x_m) || !isfinite(c->pose.y_m) || !isfinite(c->pose.theta_rad)) {
        bad = "pose";
    } else if (!finite_all(n->tlm.tau_sum_nm, AGV_WHEEL_COUNT) ||
               !finite_all(n->tlm.force_sum, 3)) {
        bad = "WHEEL_TORQUE / BODY_FORCE means";
    }
    if (bad != NULL) {
        const int item = h->absurd_seen ? 5 : 0;
        if (!fz_known(item) || item == 0) {
            fz_fail(item, "non-finite %s at tick %u%s", bad, h->ticks,
                    h->absurd_seen ? " (after a finite but absurd sensor value)" : "");
        }
    }
}

static void check_references(harness_t *h, bool enabled_now)
{
    const agv_node_t *n = &h->node;
    const model_t *m = &h->m;
    const int path = m->kind == 3 ? 1 : 0;
    if (enabled_now && h->prev_enabled) {
        const bool path_changed = path != h->prev_path;
        const float r = mp(m, P_WHEEL_RADIUS);
        const float lever = mp(m, P_HALF_WHEELBASE) + mp(m, P_HALF_TRACK);
        const float dt = (float)m->period_us * 1e-6f;
        /* docs/speed-loop.md, "The reference generator": per coordinate the
         * acceleration limit while |v| grows, the deceleration limit while
         * it falls (0 = off, so a coordinate with either off is unbounded
         * here); twists in (vx, vy, wz, slip) with the slip at the wheel
         * limits, wheel commands per wheel, the timeout stop at the stop
         * deceleration (slip: stop_decel_m_s2 / r). With W = (1/r) A nu +
         * n slip, |n_i| <= 1: |dW_i| <= (|dvx| + |dvy| + (a + b)|dwz|) / r +
         * |dslip| per tick. */
#define BOTH_ON(a_, d_) ((a_) > 0.0f && (d_) > 0.0f ? fmaxf((a_), (d_)) : INFINITY)
        const float lx = BOTH_ON(mp(m, P_ACCEL_X), mp(m, P_DECEL_X));
        const float ly = BOTH_ON(mp(m, P_ACCEL_Y), mp(m, P_DECEL_Y));
        const float lw = BOTH_ON(mp(m, P_ACCEL_WZ), mp(m, P_DECEL_WZ));
        const float lwheel = BOTH_ON(mp(m, P_WHEEL_ACCEL), mp(m, P_WHEEL_DECEL));
#undef BOTH_ON
        const float sm = mp(m, P_STOP_M), sr = mp(m, P_STOP_RAD);
        float bound = INFINITY;
        if (m->timed_out) {
            bound = dt / r * (2.0f * sm + lever * sr) + dt * sm / r;
        } else if (m->kind == 3) {
            bound = dt * lwheel;
        } else {
            bound = dt / r * (lx + ly + lever * lw) + dt * lwheel;
        }
        const float limit = mp(m, P_WHEEL_LIMIT);
        const bool tolerate = path_changed && fz_known(1);
        for (int i = 0; i < AGV_WHEEL_COUNT && !tolerate; i++) {
            const float w = n->last.wheel_ref_rad_s[i];
            const float w0 = h->prev_ref[i];
            const float step = fabsf(w - w0);
            if (step > bound * 1.001f + 1e-4f) {
                fz_fail(path_changed ? 1 : 0,
                        "tick %u: wheel %d reference %g -> %g rad/s, %g in one tick, the limits "
                        "allow %g%s", h->ticks, i + 1, (double)w0, (double)w, (double)step,
                        (double)bound, path_changed ? " (command path changed)" : "");
            }
            if (fabsf(w) > limit * 1.0001f + 1e-4f && fabsf(w) > fabsf(w0) + 1e-4f) {
                fz_fail(path_changed ? 1 : 0,
                        "tick %u: wheel %d reference %g rad/s beyond wheel_limit_rad_s %g "
                        "(and rising from %g)%s", h->ticks, i + 1, (double)w, (double)limit,
                        (double)w0, path_changed ? " (command path changed)" : "");
            }
        }
    }
    h->prev_enabled = enabled_now;
    h->prev_path = path;
    memcpy(h->prev_ref, n->last.wheel_ref_rad_s, sizeof h->prev_ref);
}

static bool rsp_matches(const rsp_exp_t *e, const agv_can_frame_t *f, uint8_t *status, float *value)
{
    *status = f->data[3];
    memcpy(value, &f->data[4], sizeof *value);
    return f->data[0] == e->op && (uint16_t)(f->data[1] | (f->data[2] << 8)) == e->param;
}

/* The answers of the parameter service, in the order the model expects
 * them; a write's outcome (applied or undone) is taken from its answer. */
static void check_rsps(harness_t *h, const agv_node_output_t *out, rsp_exp_t *exp, int nexp)
{
    model_t *m = &h->m;
    const bool tx_full = out->tx_count == AGV_NODE_TX_MAX;
    int rsp_seen = 0;
    for (unsigned k = 0; k < out->tx_count; k++) {
        const agv_can_frame_t *f = &out->tx[k];
        unsigned code = 0;
        unsigned node = 0;
        if (!fz_parse_id(f->id, &code, &node) || code != C_PARAM_RSP) {
            continue;
        }
        if (rsp_seen >= nexp) {
            fz_fail(0, "tick %u: an unexpected PARAM_RSP %02X %04X status %u", h->ticks,
                    f->data[0], f->data[1] | (f->data[2] << 8), f->data[3]);
        }
        rsp_exp_t *e = &exp[rsp_seen++];
        uint8_t st = 0;
        float v = 0.0f;
        if (!rsp_matches(e, f, &st, &v) || st > 7u || ((e->status_mask >> st) & 1u) == 0u) {
            fz_fail(0, "tick %u: PARAM_RSP op %u param 0x%04X status %u; the model expected "
                    "op %u param 0x%04X with a status in mask 0x%02X", h->ticks, f->data[0],
                    f->data[1] | (f->data[2] << 8), st, e->op, e->param, e->status_mask);
        }
        if (st == 6u && e->status_mask != (1u << 6)) {
            note_reject(m, &m->rej_range); /* the node chose "not a number" */
        }
        if (e->adopt_write && st == 0u) {
            set_param(h, e->pindex, e->written); /* applied */
            e->value = e->written;
        }
        if (e->check_value && memcmp(&v, &e->value, sizeof v) != 0) {
            fz_fail(0, "tick %u: PARAM_RSP op %u 0x%04X status %u value %.9g, the model "
                    "holds %.9g", h->ticks, e->op, e->param, st, (double)v, (double)e->value);
        }
    }
    for (int k = rsp_seen; k < nexp; k++) {
        const int item = tx_full ? 2 : 0;
        if (item == 0 || !fz_known(item)) {
            fz_fail(item, "tick %u: PARAM_RSP op %u param 0x%04X missing%s", h->ticks, exp[k].op,
                    exp[k].param, tx_full ? " (the node's transmit buffer was full)" : "");
        }
        if (exp[k].adopt_write) { /* tolerated: learn the outcome from the node */
            const float now = agv_param_get(&h->node.params, agv_param_desc_at(exp[k].pindex));
            if (memcmp(&now, &exp[k].written, sizeof now) == 0) {
                set_param(h, exp[k].pindex, exp[k].written);
            }
        }
    }
}

/* IDENT_STATUS and IDENT_RESULT (docs/can-protocol.md, their tables and
 * "Identification"): when they may be sent and that every field is in its
 * range with the reserved bits 0. */
static void check_ident_frame(harness_t *h, const agv_can_frame_t *f, unsigned code, bool *status_sent)
{
    model_t *m = &h->m;
    const uint8_t *d = f->data;
    const bool ident = m->state == ST_IDENT;
    if (code == C_IDENT_STATUS) {
        const bool after = m->id_started && !ident &&
                           m->now - m->id_left_us <= IDENT_REPORT_AFTER_US + m->period_us;
        const unsigned status = (unsigned)fz_get_bits(d, 0, 2);
        const unsigned phase = (unsigned)fz_get_bits(d, 2, 3);
        const unsigned abort = (unsigned)fz_get_bits(d, 8, 4);
        const unsigned step = (unsigned)fz_get_bits(d, 12, 4);
        const unsigned motors = (unsigned)fz_get_bits(d, 56, 4);
        const unsigned applied = (unsigned)fz_get_bits(d, 60, 1);
        bool ok = (ident || after) && !*status_sent;
        ok = ok && phase <= 6u && fz_get_bits(d, 5, 3) == 0u && abort <= 12u && step <= 9u &&
             d[2] <= 100u && fz_get_bits(d, 61, 3) == 0u;
        ok = ok && (abort != 0u) == (status == 3u) && (status != 1u || ident) &&
             (applied == 0u || status == 2u) && motors == m->id_mask;
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            ok = ok && (d[3 + k] & 0x80u) == 0u; /* flags: bits 0..6 */
        }
        if (!ok) {
            fz_fail(0, "tick %u: IDENT_STATUS %02X%02X%02X%02X%02X%02X%02X%02X in state %d (left "
                    "%llu us ago, motors 0x%X, %s this tick)", h->ticks, d[0], d[1], d[2], d[3],
                    d[4], d[5], d[6], d[7], m->state,
                    m->id_started ? (unsigned long long)(m->now - m->id_left_us) : 0ull,
                    m->id_mask, *status_sent ? "already sent" : "first");
        }
        *status_sent = true;
        m->id_status_deadline_us = m->now + IDENT_STATUS_PERIOD_US + m->period_us;
        return;
    }
    float v;
    memcpy(&v, &d[4], sizeof v);
    const unsigned valid = (unsigned)fz_get_bits(d, 5, 1);
    const bool ok = ident && fz_get_bits(d, 2, 3) <= 6u && fz_get_bits(d, 6, 2) == 0u &&
                    d[3] == 0u && isfinite(v) &&
                    (valid == 0u || ((m->id_mask >> fz_get_bits(d, 0, 2)) & 1u) != 0u);
    if (!ok) {
        fz_fail(0, "tick %u: IDENT_RESULT %02X%02X%02X%02X%02X%02X%02X%02X in state %d (motors 0x%X)",
                h->ticks, d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], m->state, m->id_mask);
    }
}

static void check_outputs(harness_t *h, const agv_node_output_t *out)
{
    model_t *m = &h->m;
    const bool enabled = m->state == ST_ENABLED;
    /* IDENTIFY: the identification's test voltages drive the bridges (or
     * not, once it is done), within the max_duty the run began with */
    const bool ident = m->state == ST_IDENT;
    if (out->drive != enabled && !ident) {
        fz_fail(0, "tick %u: drive %d in state %d", h->ticks, out->drive, m->state);
    }
    const float max_duty = ident ? fmaxf(mp(m, P_MAX_DUTY), m->id_max_duty) : mp(m, P_MAX_DUTY);
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        if ((!out->drive && out->duty[i] != 0.0f) || fabsf(out->duty[i]) > max_duty + 1e-6f) {
            fz_fail(0, "tick %u: duty %d = %g in state %d (max_duty %g)", h->ticks, i + 1,
                    (double)out->duty[i], m->state, (double)max_duty);
        }
    }
    if (out->tx_count > AGV_NODE_TX_MAX) {
        fz_fail(0, "tick %u: tx_count %u", h->ticks, out->tx_count);
    }
    const bool tx_full = out->tx_count == AGV_NODE_TX_MAX;
    bool sent[NTLM] = {false};
    bool ident_status_sent = false;
    for (unsigned k = 0; k < out->tx_count; k++) {
        const agv_can_frame_t *f = &out->tx[k];
        unsigned code = 0;
        unsigned node = 0;
        if (!fz_parse_id(f->id, &code, &node) || node != h->node_id || f->dlc != 8u) {
            fz_fail(0, "tick %u: sent id 0x%03X dlc %u: not one of ours", h->ticks, f->id, f->dlc);
        }
        if (code == C_PARAM_RSP) {
            continue; /* check_rsps */
        }
        if (code == C_IDENT_STATUS || code == C_IDENT_RESULT) {
            check_ident_frame(h, f, code, &ident_status_sent);
            continue;
        }
        int t = -1;
        for (int j = 0; j < NTLM; j++) {
            if (k_tlm[j].code == code) {
                t = j;
            }
        }
        if (t < 0) {
            fz_fail(0, "tick %u: sent code 0x%02X, not telemetry", h->ticks, code);
        }
        if (sent[t]) {
            fz_fail(0, "tick %u: code 0x%02X sent twice in one tick", h->ticks, code);
        }
        sent[t] = true;
        if (m->tl[t].period_ms == 0u) {
            fz_fail(0, "tick %u: code 0x%02X sent while its period is 0 (off)", h->ticks, code);
        }
        const uint8_t *d = f->data;
        if (code == C_HEARTBEAT) {
            if (!m->hb_started) {
                m->hb_started = true;
                m->hb_counter = (uint8_t)fz_get_bits(d, 52, 4);
            }
            const unsigned w = (unsigned)fz_get_bits(d, 24, 16);
            const uint64_t since = m->now - m->last_reject_us;
            bool ok = d[0] == m->state && fz_get_bits(d, 8, 16) == m->faults &&
                      fz_get_bits(d, 48, 4) == 2u && fz_get_bits(d, 52, 4) == (m->hb_counter & 15u) &&
                      d[7] == 0u;
            ok = ok && ((w & W_CMD_TIMEOUT) != 0u) == (enabled && m->timed_out);
            ok = ok && ((w & W_CAN_PASSIVE) != 0u) == (h->in.bus_state >= 2u);
            ok = ok && ((w & W_BUS_OFF_SEEN) != 0u) == m->bus_off_seen;
            ok = ok && ((w & W_NV_DEFAULTS) != 0u) == !m->from_storage;
            if (m->any_reject && since + m->period_us < 1000000u) {
                ok = ok && (w & W_CMD_REJECTED) != 0u;
            } else if (!m->any_reject || since > 1000000u + m->period_us) {
                ok = ok && (w & W_CMD_REJECTED) == 0u;
            }
            if (!ok) {
                fz_fail(0, "tick %u: HEARTBEAT %02X%02X%02X%02X%02X%02X%02X%02X; the model: "
                        "state %d faults 0x%04X counter %u timed_out %d bus_state %u "
                        "bus_off_seen %d from_storage %d last reject %llu us ago", h->ticks,
                        d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], m->state, m->faults,
                        m->hb_counter & 15u, m->timed_out, h->in.bus_state, m->bus_off_seen,
                        m->from_storage, m->any_reject ? (unsigned long long)since : 0ull);
            }
            m->hb_counter++;
        } else if (code == C_BUS_STATUS) {
#define SAT(v) ((v) > 255u ? 255u : (v))
            const bool ok = d[0] == h->in.tec && d[1] == h->in.rec &&
                            fz_get_bits(d, 16, 2) == h->in.bus_state &&
                            fz_get_bits(d, 18, 6) == 0u && d[3] == SAT(h->in.bus_off_count) &&
                            d[4] == SAT(m->rej_crc) && d[5] == SAT(m->rej_counter) &&
                            d[6] == SAT(m->rej_dlc) && d[7] == SAT(m->rej_range);
            if (!ok) {
                fz_fail(0, "tick %u: BUS_STATUS crc %u counter %u dlc %u range %u; the model "
                        "%u %u %u %u", h->ticks, d[4], d[5], d[6], d[7], m->rej_crc,
                        m->rej_counter, m->rej_dlc, m->rej_range);
            }
        } else if (code == C_DIAG) {
            const float sv = h->in.supply_v;
            const double want = isnan(sv) ? 0.0 : fmin(fmax((double)sv * 100.0, 0.0), 65535.0);
            const double got = (double)fz_get_bits(d, 0, 16);
            const bool ok = fabs(got - want) <= 1.0 && d[2] == SAT(m->rej_unknown) &&
                            d[3] == SAT(m->rej_state) && d[4] == SAT(m->cmd_timeouts) &&
                            d[5] >= SAT(h->in.tx_dropped) && d[6] == SAT(h->in.rx_overflow) &&
                            d[7] == 0u;
            if (!ok) {
                fz_fail(0, "tick %u: DIAG supply raw %.0f (want %.0f) unknown %u state %u "
                        "timeouts %u; the model %u %u %u", h->ticks, got, want, d[2], d[3], d[4],
                        m->rej_unknown, m->rej_state, m->cmd_timeouts);
            }
#undef SAT
        }
    }
    if (ident && !ident_status_sent && m->now > m->id_status_deadline_us) {
        fz_fail(0, "tick %u: no IDENT_STATUS for %llu us in IDENTIFY (every %u us)", h->ticks,
                (unsigned long long)(m->now - m->id_status_deadline_us + IDENT_STATUS_PERIOD_US),
                IDENT_STATUS_PERIOD_US);
    }
    /* The schedule: every enabled message at its period. */
    for (int t = 0; t < NTLM; t++) {
        tlm_m_t *tl = &m->tl[t];
        if (tx_full && !sent[t]) {
            tl->tx_was_full = true;
        }
        if (sent[t]) {
            const uint64_t p = (uint64_t)tl->period_ms * 1000u;
            tl->has_deadline = true;
            tl->deadline_us = m->now + u64max(p, m->period_us) + m->period_us;
            tl->tx_was_full = false;
            tl->long_off = false;
        } else if (tl->period_ms != 0u && tl->has_deadline && m->now > tl->deadline_us) {
            const int item = tl->long_off ? 4 : tl->tx_was_full ? 2 : 0;
            if (item == 0 || !fz_known(item)) {
                fz_fail(item, "tick %u: telemetry code 0x%02X (period %u ms) not sent by its "
                        "deadline (%llu us late)%s%s", h->ticks, k_tlm[t].code, tl->period_ms,
                        (unsigned long long)(m->now - tl->deadline_us),
                        tl->tx_was_full ? "; the transmit buffer was full" : "",
                        tl->long_off ? "; re-enabled after more than 2^31 us off" : "");
            }
            tl->has_deadline = false; /* reported (or tolerated) once */
        }
    }
}

/* ---- one tick --------------------------------------------------------------------------------- */

static uint32_t mask_bits(double counts, float bits)
{
    const double wrapped = fmod(floor(counts), 4294967296.0);
    uint32_t c = (uint32_t)(int64_t)(wrapped < 0.0 ? wrapped + 4294967296.0 : wrapped);
    return bits >= 32.0f ? c : (c & 0xFFFFu);
}

static void tick(harness_t *h)
{
    agv_node_t *n = &h->node;
    model_t *m = &h->m;
    agv_node_input_t *in = &h->in;

    /* Sensors: the wheels follow their references (one tick late). */
    const float cpr = mp(m, P_ENC_CPR) * mp(m, P_GEAR) / (2.0f * (float)M_PI);
    const uint32_t pol = (uint32_t)mp(m, P_POLARITY);
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        const double sign = ((pol >> i) & 1u) != 0u ? -1.0 : 1.0;
        h->enc[i] += sign * (double)n->last.wheel_ref_rad_s[i] * (double)m->period_us * 1e-6 *
                     (double)cpr;
        if (!isfinite(h->enc[i]) || fabs(h->enc[i]) > 1e15) {
            h->enc[i] = 0.0;
        }
        in->encoder_counts[i] = mask_bits(h->enc[i], mp(m, P_ENC_BITS));
    }
    in->rx = h->pending;
    in->rx_count = (uint8_t)h->npending;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        if (isfinite(in->current_a[i]) && fabsf(in->current_a[i]) > ABSURD) {
            h->absurd_seen = true;
        }
    }
    if (isfinite(in->supply_v) && fabsf(in->supply_v) > ABSURD) {
        h->absurd_seen = true;
    }

    agv_node_output_t out;
    agv_node_step(n, in, &out);
    h->ticks++;

    /* The model's tick: frames, one parameter request, watchdog, faults. */
    m->now += m->period_us;
    h->replay_refused = false;
    tick_ctx_t t = {false, 0u, 0u};
    for (int k = 0; k < h->npending; k++) {
        const agv_can_frame_t *f = &h->pending[k];
        unsigned code = 0;
        unsigned node = 0;
        if (!fz_parse_id(f->id, &code, &node) || node != h->node_id) {
            continue;
        }
        if (code == C_MODE || code == C_TWIST || code == C_WHEEL) {
            take_command(h, &t, f, code);
        } else if (code == C_PARAM_REQ) {
            if (m->qlen < AGV_NODE_PARAM_QUEUE) {
                m->q[m->qlen++] = *f;
            } else {
                note_reject(m, &m->rej_state);
            }
        } else {
            note_reject(m, &m->rej_unknown);
        }
    }
    h->npending = 0;
    rsp_exp_t exp[2];
    int nexp = 0;
    bool expect_save = false;
    serve_params(h, exp, &nexp, &expect_save);
    check_rsps(h, &out, exp, nexp);
    if (m->state == ST_ENABLED && !m->timed_out &&
        m->now - m->last_feed_us >= (uint64_t)mp(m, P_CMD_TIMEOUT) * 1000u) {
        m->timed_out = true;
        m->cmd_timeouts++;
        m->kind = 0;
        if (mp(m, P_LATCHES) != 0.0f) {
            t.events |= F_CMD_TIMEOUT;
        }
    }
    /* docs: the identification's keep-alive lapses after cmd_timeout_ms:
     * aborted (counted as a timeout), back to IDLE, no fault */
    if (m->state == ST_IDENT &&
        m->now - m->id_keepalive_us >= (uint64_t)mp(m, P_CMD_TIMEOUT) * 1000u) {
        m->cmd_timeouts++;
        m->state = ST_IDLE;
        leave_ident(h);
    }
    if (in->bus_off_count > 0u) {
        m->bus_off_seen = true;
    }
    /* Fault conditions of this tick (docs: HEARTBEAT faults). */
    uint16_t must = m->persistent | t.events;
    uint16_t may = F_STALL | F_TRACKING;
    if (in->estop_input) {
        must |= F_ESTOP_INPUT;
    }
    if (in->tick_late) {
        must |= F_TICK;
    }
    bool under_or_over = false;
    /* docs: UNDERVOLTAGE once the supply is below in 5 consecutive ticks */
    const bool below = isfinite(in->supply_v) && in->supply_v < mp(m, P_UNDERVOLTAGE);
    m->uv_ticks = below ? m->uv_ticks + 1u : 0u;
    if (!isfinite(in->supply_v)) {
        must |= F_SENSOR;
    } else {
        const bool under = below && m->uv_ticks >= 5u;
        const bool over = in->supply_v > mp(m, P_OVERVOLTAGE);
        if (under && over) {
            may |= F_UNDERVOLTAGE | F_OVERVOLTAGE; /* at least one of them */
            under_or_over = true;
        } else if (under) {
            must |= F_UNDERVOLTAGE;
        } else if (over) {
            must |= F_OVERVOLTAGE;
        }
    }
    bool over_i = false;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        /* docs: NaN, infinite or beyond 10 x overcurrent_a is not a current */
        if (!(fabsf(in->current_a[i]) <= 10.0f * mp(m, P_OVERCURRENT))) {
            must |= F_SENSOR;
        } else if (fabsf(in->current_a[i]) > mp(m, P_OVERCURRENT)) {
            over_i = true;
        }
    }
    m->oc_ticks = over_i ? m->oc_ticks + 1u : 0u;
    if (m->oc_ticks >= 2u) {
        must |= F_OVERCURRENT;
    }
    const bool clearing = t.clear && m->state == ST_FAULT;
    if (!clearing) {
        must |= m->faults & (uint16_t)~(F_STALL | F_TRACKING);
        may |= m->faults & (F_STALL | F_TRACKING);
    }
    const uint16_t nf = n->faults;
    if ((nf & must) != must || (nf & (uint16_t)~(must | may)) != 0u ||
        (under_or_over && (nf & (F_UNDERVOLTAGE | F_OVERVOLTAGE)) == 0u)) {
        /* Not in issue 14: an estop after a clear_faults in the same tick */
        const uint16_t missing = must & (uint16_t)~nf;
        const bool extra = (nf & (uint16_t)~(must | may)) != 0u;
        const int item = clearing && !extra && missing != 0u &&
                                 (missing & (uint16_t)~t.after_clear) == 0u
                             ? NEW_ESTOP_AFTER_CLEAR
                             : 0;
        if (item == 0 || !fz_known(item)) {
            fz_fail(item, "tick %u: faults 0x%04X, the model requires 0x%04X and allows 0x%04X%s",
                    h->ticks, nf, must, (uint16_t)(must | may),
                    item != 0 ? " (an estop after clear_faults in the same tick is lost)"
                    : clearing ? " (clear_faults this tick)" : "");
        }
    }
    m->faults = nf; /* (adopted also when a tolerated finding differs) */
    if (m->state == ST_BOOT) {
        m->state = m->faults != 0u ? ST_FAULT : ST_IDLE;
    } else if (m->faults != 0u) {
        if (m->state == ST_IDENT) {
            leave_ident(h);
        }
        m->state = ST_FAULT;
    } else if (m->state == ST_FAULT && clearing) {
        m->state = ST_IDLE;
    }
    if (m->state != ST_ENABLED) {
        m->kind = 0;
        m->timed_out = false;
    }

    /* Compare. */
    const int item_state = h->boot_enable && h->ticks == 1u ? 3 : h->replay_refused ? 6 : 0;
    if ((int)n->state != m->state) {
        fz_fail(item_state, "tick %u: state %d, the model says %d%s", h->ticks, n->state, m->state,
                item_state == 3 ? " (enable in the BOOT tick)" : "");
    }
    if (out.save_params != expect_save) {
        fz_fail(0, "tick %u: save_params %d, the model expected %d", h->ticks, out.save_params,
                expect_save);
    }
    check_outputs(h, &out);
    const agv_node_rejects_t *r = &n->intake.rejects;
    if (r->crc != m->rej_crc || r->counter != m->rej_counter || r->dlc != m->rej_dlc ||
        r->range != m->rej_range || r->unknown != m->rej_unknown || r->state != m->rej_state ||
        n->sup.cmd_timeouts != m->cmd_timeouts) {
        fz_fail(item_state, "tick %u: rejects crc %u counter %u dlc %u range %u unknown %u state %u "
                "timeouts %u; the model %u %u %u %u %u %u %u", h->ticks, r->crc, r->counter,
                r->dlc, r->range, r->unknown, r->state, n->sup.cmd_timeouts, m->rej_crc,
                m->rej_counter, m->rej_dlc, m->rej_range, m->rej_unknown, m->rej_state,
                m->cmd_timeouts);
    }
    check_finite(h, &out);
    check_references(h, m->state == ST_ENABLED);

    /* docs: once a run is done its results go into the live parameters
     * (the tuning takes two ticks, so also just after IDENTIFY ends): the
     * model follows the node's values of the parameters the results may
     * write, and of those only */
    if (m->id_started && (m->state == ST_IDENT || h->ticks - m->id_left_tick <= 3u)) {
        for (size_t k = 0; k < sizeof k_ident_writes / sizeof k_ident_writes[0]; k++) {
            const size_t i = pidx(k_ident_writes[k]);
            set_param(h, i, agv_param_get(&n->params, agv_param_desc_at(i)));
        }
    }

    if (out.save_params) {
        const int rc = h->save_fails ? -5 : 0;
        agv_node_storage_done(n, rc);
        m->save_answer_due = true;
        m->save_result = rc;
    }
}

/* ---- frames the script sends ---------------------------------------------------------------------- */

static void push(harness_t *h, const agv_can_frame_t *f)
{
    if (h->npending == AGV_NODE_RX_MAX) {
        tick(h);
    }
    h->pending[h->npending++] = *f;
}

/* An E2E command with counter policy and corruption chosen by the input. */
static void push_command(harness_t *h, fz_in_t *in, unsigned code, const uint8_t payload[8])
{
    const uint8_t policy = fz_u8(in);
    const uint8_t corrupt = fz_u8(in);
    agv_can_frame_t f = {fz_id(code, h->node_id), code == C_MODE ? 3u : 8u, {0}};
    memcpy(f.data, payload, 8);
    const unsigned slot = code;
    const unsigned ctr_bit = code == C_MODE ? 8u : code == C_TWIST ? 48u : 52u;
    const unsigned crc_at = code == C_MODE ? 2u : 7u;
    switch (policy % 8u) {
    case 5: /* repeat */
        break;
    case 6:
        h->tx_ctr[slot] = (uint8_t)(h->tx_ctr[slot] + 2u + (policy >> 3) % 14u);
        break;
    case 7:
        h->tx_ctr[slot] = (uint8_t)(policy >> 3);
        break;
    default:
        h->tx_ctr[slot]++;
        break;
    }
    fz_set_bits(f.data, ctr_bit, 4, h->tx_ctr[slot] & 15u);
    if (code == C_MODE) {
        f.data[3] = f.data[4] = f.data[5] = f.data[6] = f.data[7] = 0u;
    }
    switch (corrupt % 16u) {
    case 9: /* reserved bits, good CRC */
        if (code == C_MODE) {
            fz_set_bits(f.data, 12, 4, 1u + (corrupt >> 4) % 15u);
        } else if (code == C_TWIST) {
            fz_set_bits(f.data, 53, 3, 1u + (corrupt >> 4) % 7u);
        }
        break;
    default:
        break;
    }
    f.data[crc_at] = fz_e2e_crc(f.id, f.data, f.dlc, crc_at);
    switch (corrupt % 16u) {
    case 10: /* one payload bit flipped after the CRC */
        f.data[(corrupt >> 4) % f.dlc] ^= (uint8_t)(1u << ((corrupt >> 1) % 8u));
        break;
    case 11:
        f.data[crc_at] ^= (uint8_t)(1u + (corrupt >> 4));
        break;
    case 12: /* wrong DLC */
        f.dlc = (uint8_t)((f.dlc + 1u + (corrupt >> 4)) % 16u);
        break;
    case 13: /* another node */
        f.id = fz_id(code, (h->node_id + 1u + (corrupt >> 4)) % 8u);
        if ((f.id & 7u) == h->node_id) {
            f.id ^= 1u;
        }
        break;
    case 14: /* another node's id under our CRC: replayed */
        f.id = fz_id(code, h->node_id ^ 1u);
        f.data[crc_at] = fz_e2e_crc(fz_id(code, h->node_id), f.data, f.dlc, crc_at);
        break;
    default:
        break;
    }
    push(h, &f);
}

static void push_mode(harness_t *h, fz_in_t *in, uint8_t mode)
{
    const uint8_t p[8] = {mode, 0, 0, 0, 0, 0, 0, 0};
    push_command(h, in, C_MODE, p);
}

static void twist_payload(uint8_t p[8], uint16_t vx, uint16_t vy, uint16_t wz, bool world)
{
    memset(p, 0, 8);
    fz_set_bits(p, 0, 16, vx);
    fz_set_bits(p, 16, 16, vy);
    fz_set_bits(p, 32, 16, wz);
    fz_set_bits(p, 52, 1, world ? 1u : 0u);
}

static void wheel_payload(uint8_t p[8], const uint16_t w[4])
{
    memset(p, 0, 8);
    for (int i = 0; i < 4; i++) {
        fz_set_bits(p, 13u * (unsigned)i, 13, w[i] & 0x1FFFu);
    }
}

static float pick_value(fz_in_t *in, const agv_param_desc_t *d)
{
    const uint8_t s = fz_u8(in);
    const float lo = d != NULL ? d->min : 0.0f;
    const float hi = d != NULL ? d->max : 1.0f;
    switch (s % 16u) {
    case 0: return lo;
    case 1: return hi;
    case 2: return nextafterf(lo, -INFINITY);
    case 3: return nextafterf(hi, INFINITY);
    case 4: return d != NULL ? d->default_value : 0.0f;
    case 5: return NAN;
    case 6: return INFINITY;
    case 7: return -INFINITY;
    case 8: return lo + (hi - lo) * (float)(s >> 4) / 15.0f;
    case 9: return lo + 0.5f;
    case 10: return fz_f32_bits(in);
    case 11: return 0.0f;
    case 12: return -0.0f;
    case 13: return (float)(fz_u16(in) % 2048u);
    case 14: return nextafterf(lo, INFINITY);
    default: return d != NULL ? floorf(lo + (hi - lo) * (float)fz_u8(in) / 255.0f) : 1.0f;
    }
}

static void push_param(harness_t *h, fz_in_t *in)
{
    const uint8_t ops = fz_u8(in);
    const uint8_t op = ops < 240u ? (uint8_t)(ops % 4u) : ops;
    const uint8_t sel = fz_u8(in);
    uint16_t id;
    if (sel < 250u) {
        id = agv_param_desc_at(sel % g_nparam)->id;
    } else {
        id = fz_u16(in);
    }
    const agv_param_desc_t *d = agv_param_find(id);
    const float v = op == 1u ? pick_value(in, d) : 0.0f;
    agv_can_frame_t f = {fz_id(C_PARAM_REQ, h->node_id), 8u, {0}};
    f.data[0] = op;
    f.data[1] = (uint8_t)id;
    f.data[2] = (uint8_t)(id >> 8);
    memcpy(&f.data[4], &v, sizeof v);
    const uint8_t corrupt = fz_u8(in);
    if (corrupt == 0xFEu) {
        f.data[3] = 1u; /* reserved */
    } else if (corrupt == 0xFFu) {
        f.dlc = 7u;
    }
    push(h, &f);
}

static float pick_sensor(fz_in_t *in, float nominal)
{
    const uint8_t s = fz_u8(in);
    switch (s % 12u) {
    case 0: return nominal;
    case 1: return NAN;
    case 2: return 5e36f;
    case 3: return -FLT_MAX;
    case 4: return FLT_MAX;
    case 5: return -0.0f;
    case 6: return FLT_MIN / 4.0f;
    case 7: {
        const float f = fz_f32_bits(in);
        return isinf(f) ? nominal : f;
    }
    case 8: return nominal + (float)(int8_t)fz_u8(in);
    case 9: return (float)fz_u16(in) / 100.0f;
    case 10: return -(float)fz_u16(in) / 100.0f;
    default: return nominal * (float)(s >> 4) / 8.0f;
    }
}

/* ---- set-up and the script ------------------------------------------------------------------------------ */

static const uint32_t k_periods[] = {1000u, 250u, 500u, 2000u, 5000u, 6000u, 7000u, 10000u};

static void setup(harness_t *h, fz_in_t *in)
{
    memset(h, 0, sizeof *h);
    if (g_nparam == 0u) {
        pmap_init();
        const char *e = getenv("AGV_FUZZ_MAX_TICKS");
        if (e != NULL && atol(e) > 0) {
            g_max_ticks = (uint32_t)atol(e);
        }
    }
    const uint8_t flags = fz_u8(in);
    const uint8_t per = fz_u8(in);
    const uint16_t fine = fz_u16(in);
    const uint8_t node = fz_u8(in);
    const agv_preset_t preset = (flags & 1u) != 0u ? AGV_PRESET_PAPER : AGV_PRESET_DEFAULT;
    agv_params_t p;
    agv_params_load_preset(&p, preset);
    const uint32_t period_us = k_periods[per % 8u];
    (void)agv_param_set(&p, P_PERIOD_US, (float)period_us, false);
    (void)agv_param_set(&p, P_NODE_ID, (float)(node % 8u), false);
    if ((flags & 0x40u) != 0u) {
        (void)agv_param_set(&p, P_LATCHES, 1.0f, false);
    }
    if ((flags & 0x80u) != 0u) {
        (void)agv_param_set(&p, P_E2E_ENABLE, 0.0f, false);
    }
    /* The model is the proprietary protocol's (docs/can-protocol.md); the
     * CANopen interface (on by default) is off here: its frames are not in
     * the model, and a write of canopen_enable only applies after a reboot. */
    (void)agv_param_set(&p, P_CANOPEN_ENABLE, 0.0f, false);
    const bool from_storage = (flags & 2u) != 0u;
    const int can_rc = (flags & 0x0Cu) == 0x0Cu ? -110 : 0;
    agv_node_init(&h->node, &p, from_storage, AGV_PRESET_DEFAULT, 0u, can_rc);

    const uint32_t node_tick = h->node.period_us;
    switch ((flags >> 4) & 3u) {
    case 1: h->offset = 0x80000000u - (uint32_t)fine * node_tick; break;
    case 2: h->offset = 0u - (uint32_t)fine * node_tick; break;
    case 3: h->offset = (uint32_t)fine * 65537u; break;
    default: h->offset = 0u; break;
    }
    agv_node_t *n = &h->node;
    n->now_us += h->offset;
    for (int k = 0; k < AGV_NODE_TELEMETRY_COUNT; k++) {
        n->tlm.next_due_us[k] += h->offset;
    }
    for (int k = 0; k < AGV_NODE_E2E_COUNT; k++) {
        n->intake.e2e_last_us[k] += h->offset;
    }
    n->intake.last_cmd_us += h->offset;
    n->intake.last_reject_us += h->offset;
    n->sup.bus_off_since_us += h->offset;

    /* A configuration that fails runs on the factory values (docs: CONFIG),
     * including their tick and node id: the application sets the board up
     * with what the node runs. */
    const uint32_t tick_us = n->period_us;
    model_t *m = &h->m;
    for (size_t i = 0; i < g_nparam; i++) {
        const agv_param_desc_t *d = agv_param_desc_at(i);
        m->p[i] = agv_param_get(&n->params, d); /* what init runs (factory values on CONFIG) */
    }
    m->period_us = tick_us;
    m->state = ST_BOOT;
    m->persistent = (can_rc != 0 ? F_CAN_INIT : 0u) | (n->persistent_faults & F_CONFIG);
    m->faults = m->persistent;
    m->from_storage = from_storage;
    for (int k = 0; k < NTLM; k++) {
        tlm_m_t *t = &m->tl[k];
        t->period_ms = (uint32_t)mp(m, k_tlm[k].param);
        t->has_deadline = t->period_ms != 0u;
        t->deadline_us = PHASE_MAX_US + u64max((uint64_t)t->period_ms * 1000u, tick_us) +
                         2u * tick_us;
    }
    h->node_id = n->node_id;
    h->in.supply_v = 24.0f;
    h->boot_semantics_code = fz_known(3);
    h->reenable_full_reset = fz_known(6);
}

static void run_script(harness_t *h, fz_in_t *in)
{
    while (fz_more(in) && h->ticks < MAX_TICKS) {
        const uint8_t op = fz_u8(in);
        switch (op % 20u) {
        case 0:
        case 1:
            tick(h);
            break;
        case 2: {
            const unsigned k = 1u + fz_u8(in);
            for (unsigned i = 0; i < k; i++) {
                tick(h);
            }
            break;
        }
        case 3:
            push_mode(h, in, op >= 200u ? fz_u8(in) : (uint8_t)((op / 20u) % 5u)); /* 0..4 */
            break;
        case 4:
        case 5: {
            uint8_t p[8];
            const uint16_t vx = fz_u16(in);
            const uint16_t vy = fz_u16(in);
            const uint16_t wz = fz_u16(in);
            twist_payload(p, vx, vy, wz, (op & 0x80u) != 0u);
            push_command(h, in, C_TWIST, p);
            break;
        }
        case 6: {
            uint8_t p[8];
            const uint16_t w[4] = {fz_u16(in), fz_u16(in), fz_u16(in), fz_u16(in)};
            wheel_payload(p, w);
            push_command(h, in, C_WHEEL, p);
            break;
        }
        case 7:
        case 8:
            push_param(h, in);
            break;
        case 9: {
            agv_can_frame_t f = {(uint16_t)(fz_u16(in) & ((op & 0x80u) != 0u ? 0xFFFFu : 0x7FFu)),
                                 (uint8_t)(fz_u8(in) % 16u), {0}};
            for (int i = 0; i < 8; i++) {
                f.data[i] = fz_u8(in);
            }
            push(h, &f);
            break;
        }
        case 10: {
            const unsigned code = fz_u8(in) % 31u;
            agv_can_frame_t f = {fz_id(code, h->node_id), 8u, {0}};
            if ((code & 0x0Fu) == 0x0Fu) {
                break;
            }
            for (int i = 0; i < 8; i++) {
                f.data[i] = fz_u8(in);
            }
            push(h, &f);
            break;
        }
        case 11: {
            const unsigned w = fz_u8(in) % 4u;
            h->in.current_a[w] = pick_sensor(in, 0.0f);
            break;
        }
        case 12:
            h->in.supply_v = pick_sensor(in, 24.0f);
            break;
        case 13:
            h->in.estop_input = !h->in.estop_input;
            break;
        case 14:
            h->in.tick_late = true;
            tick(h);
            h->in.tick_late = false;
            break;
        case 15: {
            const uint8_t b = fz_u8(in);
            h->in.bus_state = b % 4u;
            h->in.tec = fz_u8(in);
            h->in.rec = fz_u8(in);
            if ((b & 0x10u) != 0u) {
                h->in.bus_off_count += 1u + (b >> 5);
            }
            if ((b & 0x08u) != 0u) {
                h->in.tx_dropped += fz_u8(in);
                h->in.rx_overflow += fz_u8(in);
            }
            break;
        }
        case 16: {
            const unsigned w = fz_u8(in) % 4u;
            h->enc[w] += (double)(int16_t)fz_u16(in);
            break;
        }
        case 17: { /* a valid stream of one command */
            const uint8_t kind = fz_u8(in);
            uint8_t p[8];
            if ((kind & 1u) != 0u) {
                const uint16_t w[4] = {fz_u16(in), fz_u16(in), fz_u16(in), fz_u16(in)};
                wheel_payload(p, w);
            } else {
                const uint16_t vx = fz_u16(in);
                const uint16_t vy = fz_u16(in);
                const uint16_t wz = fz_u16(in);
                twist_payload(p, vx, vy, wz, (kind & 2u) != 0u);
            }
            const unsigned every = 1u + (kind >> 2) % 50u;
            const unsigned count = op >= 200u ? 1u + fz_u16(in) % 8192u : 1u + 4u * fz_u8(in);
            const unsigned code = (kind & 1u) != 0u ? C_WHEEL : C_TWIST;
            const uint8_t script[2] = {0, 0}; /* next counter, no corruption */
            for (unsigned i = 0; i < count && h->ticks < MAX_TICKS; i++) {
                if (i % every == 0u) {
                    fz_in_t s = {script, sizeof script};
                    push_command(h, &s, code, p);
                }
                tick(h);
            }
            break;
        }
        case 18: { /* a silence: up to 4096 ticks, or 262144 (beyond 2^31 us at 10 ms) */
            const unsigned k = op >= 200u ? 4u * (1u + fz_u16(in)) : 16u * (1u + fz_u8(in));
            for (unsigned i = 0; i < k && h->ticks < MAX_TICKS; i++) {
                tick(h);
            }
            break;
        }
        default:
            if ((op & 0x80u) != 0u) {
                h->save_fails = !h->save_fails;
            } else {
                const uint8_t script[2] = {0, 0};
                fz_in_t s = {script, sizeof script};
                push_mode(h, &s, 1u); /* enable */
            }
            break;
        }
    }
    tick(h);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_in_t in = {data, size};
    setup(&H, &in);
    run_script(&H, &in);
    return 0;
}
