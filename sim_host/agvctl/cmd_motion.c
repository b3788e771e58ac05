/* agvctl twist | wheels: TWIST_CMD / WHEEL_CMD once or streamed; the
 * streaming loop (drive uses it too). */
#include <math.h>
#include <string.h>

#include "agvctl/agvctl.h"

/* ---- limits from the message tables ------------------------------------------ */

/* The largest |value| signal `name` of message `code` carries in both
 * directions, at the signal's resolution (the float range 32.767f is the
 * decimal 32.767 = 32767 / 1000). */
static double signal_limit(agv_msg_code_t code, const char *name)
{
    const agv_can_signal_t *s = agv_can_signal_find(agv_can_msg_find(code), name);
    float lo;
    float hi;
    if (agv_can_signal_range(s, &lo, &hi) != 0) {
        return 0.0;
    }
    const double per_unit = s->raw_per_unit > 1u ? (double)s->raw_per_unit : 1.0;
    return fmin(fabs(round((double)lo * per_unit)), round((double)hi * per_unit)) / per_unit;
}

double twist_cmd_limit(void)
{
    return signal_limit(AGV_MSG_TWIST_CMD, "vx");
}

double wheel_cmd_limit(void)
{
    return signal_limit(AGV_MSG_WHEEL_CMD, "w1");
}

/* ---- frames -------------------------------------------------------------------- */

int make_twist(bus_t *b, double vx, double vy, double wz, bool world, agv_can_frame_t *f)
{
    const agv_msg_twist_cmd_t m = { .vx_m_s = (float)vx,
                                    .vy_m_s = (float)vy,
                                    .wz_rad_s = (float)wz,
                                    .counter = b->ctr_twist++,
                                    .world_frame = world };
    const int r = agv_encode_twist_cmd(&m, b->node, f);
    if (r != 0) { /* < 0 error, > 0 saturated: both refused */
        errmsg("twist (%g, %g, %g) cannot be encoded (|value| <= %g)", vx, vy, wz,
               twist_cmd_limit());
        return EX_USAGE;
    }
    return EX_OK;
}

/* ---- streaming ------------------------------------------------------------------- */

/* Waits for the deadline, handling received frames with rx. EX_OK, EX_INTR
 * or the pump's error. */
static int wait_deadline(bus_t *b, uint64_t deadline, rx_fn rx, void *rx_ctx)
{
    while (!g_stop) {
        const uint64_t now = mono_ns();
        if (now >= deadline) {
            break;
        }
        const uint64_t rem_ms = (deadline - now) / 1000000ull;
        if (rem_ms >= 2u) {
            const int p = bus_pump(b, (int)(rem_ms - 1u), rx, rx_ctx);
            if (p != EX_OK) {
                return p;
            }
        } else {
            sleep_until_mono(deadline);
        }
    }
    return g_stop ? EX_INTR : EX_OK;
}

/* Builds and sends the frame for time t_s, due at `deadline`. */
static int send_next(bus_t *b, double t_s, uint64_t deadline, make_fn make, void *ctx,
                     const char *what, stream_stats_t *st)
{
    agv_can_frame_t f;
    const int m = make(ctx, b, t_s, false, &f);
    if (m == 1) {
        st->aborted = true;
        return EX_REFUSED;
    }
    if (m != 0) {
        return m;
    }
    const double late_ms = (double)(mono_ns() - deadline) / 1e6;
    if (late_ms > st->max_late_ms) {
        st->max_late_ms = late_ms;
    }
    const int s = bus_send(b, &f, what);
    if (s == EX_OK) {
        st->frames++;
    }
    return s;
}

int stream(bus_t *b, double rate_hz, double duration_s, make_fn make, void *ctx, rx_fn rx,
           void *rx_ctx, const char *what, stream_stats_t *st)
{
    memset(st, 0, sizeof *st);
    const uint64_t n_frames = duration_s < 0.0 ? UINT64_MAX
                                               : (uint64_t)ceil(duration_s * rate_hz - 1e-9);
    const uint64_t start = mono_ns();
    int result = EX_OK;
    uint64_t k = 0;
    while (k < n_frames) {
        const uint64_t deadline = start + (uint64_t)llround((double)k * 1e9 / rate_hz);
        result = wait_deadline(b, deadline, rx, rx_ctx);
        if (result == EX_OK) {
            result = send_next(b, (double)k / rate_hz, deadline, make, ctx, what, st);
        }
        if (result != EX_OK) {
            break;
        }
        k++;
    }
    if (result == EX_OK) {
        /* regular end: the stop frame one period after the last one */
        sleep_until_mono(start + (uint64_t)llround((double)k * 1e9 / rate_hz));
        if (g_stop) {
            result = EX_INTR;
        }
    }
    agv_can_frame_t z;
    if (!b->bus_off && make(ctx, b, (double)k / rate_hz, true, &z) == 0) {
        if (bus_send(b, &z, what) == EX_OK) {
            st->frames++;
        } else if (result == EX_OK) {
            result = EX_BUS;
        }
    }
    st->elapsed_s = (double)(mono_ns() - start) / 1e9;
    return result;
}

/* ---- twist and wheels -------------------------------------------------------------- */

typedef struct {
    double v[4];
    bool world;
} const_cmd_t;

static int make_const_twist(void *ctx, bus_t *b, double t_s, bool stop, agv_can_frame_t *f)
{
    const const_cmd_t *c = ctx;
    (void)t_s;
    return make_twist(b, stop ? 0.0 : c->v[0], stop ? 0.0 : c->v[1], stop ? 0.0 : c->v[2],
                      c->world, f);
}

static int make_const_wheels(void *ctx, bus_t *b, double t_s, bool stop, agv_can_frame_t *f)
{
    const const_cmd_t *c = ctx;
    (void)t_s;
    agv_msg_wheel_cmd_t m = { .counter = b->ctr_wheel++ };
    for (int i = 0; i < 4; i++) {
        m.w_rad_s[i] = stop ? 0.0f : (float)c->v[i];
    }
    return agv_encode_wheel_cmd(&m, b->node, f) != 0 ? EX_USAGE : 0;
}

/* The numbers of the command line, each within its signal's range. */
static int parse_values(const opts_t *o, bool wheels, const_cmd_t *c)
{
    static const char *const k_twist_args[] = { "VX", "VY", "WZ" };
    static const char *const k_twist_signals[] = { "vx", "vy", "wz" };
    static const char *const k_wheel_signals[] = { "w1", "w2", "w3", "w4" };
    const int n = wheels ? 4 : 3;
    for (int i = 0; i < n; i++) {
        const double lim = wheels ? signal_limit(AGV_MSG_WHEEL_CMD, k_wheel_signals[i])
                                  : signal_limit(AGV_MSG_TWIST_CMD, k_twist_signals[i]);
        if (!parse_finite(o->pos[i], &c->v[i]) || fabs(c->v[i]) > lim) {
            char nm[4] = { 'W', (char)('1' + i), '\0', '\0' };
            errmsg("%s: %s '%s' is not a number within +-%g %s", o->cmd,
                   wheels ? nm : k_twist_args[i], o->pos[i], lim,
                   wheels || i == 2 ? "rad/s" : "m/s");
            return EX_USAGE;
        }
    }
    return EX_OK;
}

static int send_constant(const opts_t *o, bus_t *b, const_cmd_t *c, bool wheels)
{
    const make_fn make = wheels ? make_const_wheels : make_const_twist;
    const char *what = wheels ? "WHEEL_CMD" : "TWIST_CMD";
    int e;
    if ((o->given & (O_RATE | O_DURATION)) == 0u) {
        agv_can_frame_t f;
        if ((e = make(c, b, 0.0, false, &f)) == EX_OK && (e = bus_send(b, &f, what)) == EX_OK) {
            e = bus_pump(b, 5, NULL, NULL);
        }
        if (e == EX_OK) {
            printf("node %u: %s sent once (id 0x%03X)\n", b->node, what, f.id);
        }
        return e;
    }
    install_signals();
    const double rate = (o->given & O_RATE) != 0u ? o->rate_hz : (double)DEFAULT_RATE_HZ;
    const double dur = (o->given & O_DURATION) != 0u ? o->duration_s : -1.0;
    stream_stats_t st;
    e = stream(b, rate, dur, make, c, NULL, NULL, what, &st);
    printf("node %u: %u %s frames at %g Hz over %.2f s (zero command last)%s\n", b->node,
           st.frames, what, rate, st.elapsed_s, e == EX_INTR ? ", interrupted" : "");
    return e;
}

static int cmd_constant(const opts_t *o, bool wheels)
{
    int e = EX_OK;
    const_cmd_t c = { .world = (o->given & O_WORLD) != 0u };
    if ((e = parse_values(o, wheels, &c)) != EX_OK) {
        return e;
    }
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    bus_filter_none(&b);
    e = send_constant(o, &b, &c, wheels);
    bus_close(&b);
    return e;
}

int cmd_twist(const opts_t *o, const agvctl_cmd_t *c)
{
    (void)c;
    return cmd_constant(o, false);
}

int cmd_wheels(const opts_t *o, const agvctl_cmd_t *c)
{
    (void)c;
    return cmd_constant(o, true);
}
