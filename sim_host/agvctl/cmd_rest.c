/* agvctl wait-rest: waits until the node's wheels stand still (WHEEL_SPEED). */
#include <math.h>

#include "agvctl/agvctl.h"
#include "common/telemetry.h"

#define REST_HOLD_NS (REST_HOLD_MS * 1000000ull)

typedef struct {
    sim_telemetry_t tlm;
    bool have_still;    /* the last WHEEL_SPEED frames were all still */
    uint64_t still_since; /* receive time of the first of them */
    bool at_rest;
    double max_w;       /* largest |w| of the last WHEEL_SPEED */
} rest_t;

static int on_rest_frame(void *ctx, const agv_can_frame_t *f, uint64_t ts)
{
    rest_t *r = ctx;
    if (sim_telemetry_feed(&r->tlm, f) != (int)AGV_MSG_WHEEL_SPEED) {
        return 0;
    }
    r->max_w = 0.0;
    for (int k = 0; k < 4; k++) {
        r->max_w = fmax(r->max_w, fabs(r->tlm.w[k]));
    }
    if (r->max_w > REST_W_RAD_S) {
        r->have_still = false;
    } else if (!r->have_still) {
        r->have_still = true;
        r->still_since = ts;
    } else if (ts >= r->still_since + REST_HOLD_NS) {
        r->at_rest = true;
    }
    return 0;
}

static int wait_rest(bus_t *b, rest_t *r, int timeout_ms)
{
    const uint64_t start = mono_ns();
    const uint64_t deadline = start + (uint64_t)timeout_ms * 1000000ull;
    while (!r->at_rest && !g_stop) {
        const uint64_t now = mono_ns();
        if (now >= deadline) {
            break;
        }
        const int left_ms = (int)((deadline - now + 999999ull) / 1000000ull);
        const int e = bus_pump(b, left_ms > 100 ? 100 : left_ms, on_rest_frame, r);
        if (e != EX_OK) {
            return e;
        }
    }
    if (r->at_rest) {
        printf("node %u: at rest after %.2f s (every |w| <= %g rad/s for %d ms)\n", b->node,
               (double)(mono_ns() - start) / 1e9, REST_W_RAD_S, REST_HOLD_MS);
        return EX_OK;
    }
    if (g_stop) {
        errmsg("wait-rest interrupted");
        return EX_INTR;
    }
    if (!sim_telemetry_seen(&r->tlm, AGV_MSG_WHEEL_SPEED)) {
        errmsg("wait-rest: no WHEEL_SPEED from node %u on %s within %d ms (is the controller "
               "running, on this bus, with node id %u?)", b->node, b->iface, timeout_ms, b->node);
    } else {
        errmsg("wait-rest: node %u still moving after %d ms (largest |w| %.3f rad/s)", b->node,
               timeout_ms, r->max_w);
    }
    return EX_TIMEOUT;
}

double rest_w_limit(void)
{
    return REST_W_RAD_S;
}

int cmd_wait_rest(const opts_t *o, const agvctl_cmd_t *c)
{
    (void)c;
    int e = EX_OK;
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    if ((e = bus_filter_node(&b, false)) == EX_OK) {
        install_signals();
        rest_t r = { .have_still = false };
        sim_telemetry_init(&r.tlm, b.node);
        e = wait_rest(&b, &r, (o->given & O_TIMEOUT) != 0u ? o->timeout_ms : REST_TIMEOUT_MS);
    }
    bus_close(&b);
    return e;
}
