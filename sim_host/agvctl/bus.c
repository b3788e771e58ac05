/* agvctl: the CAN socket (over sim_host/board/socketcan.h). */
#include <errno.h>
#include <string.h>

#include "agvctl/agvctl.h"
#include "board/socketcan.h"

#define SEND_RETRY_MS 100 /* give up on a full transmit queue after this */

static void open_error(const char *iface, int r)
{
    switch (r) {
    case -ENODEV:
        errmsg("no such network interface '%s' (real CAN: check the adapter and 'ip link'; "
               "virtual: sim_host/vcan/with-vcan, or 'ip link add dev %s type vcan')",
               iface, iface);
        break;
    case -EMEDIUMTYPE:
        errmsg("'%s' is not a CAN interface", iface);
        break;
    case -ENETDOWN:
        errmsg("CAN interface '%s' is down (ip link set %s up; a real one needs "
               "'type can bitrate 500000')", iface, iface);
        break;
    case -EAFNOSUPPORT:
        errmsg("this kernel has no SocketCAN (CAN_RAW) support; run under sim_host/vcan/with-vcan "
               "or load the can and can_raw modules");
        break;
    case -EACCES:
    case -EPERM:
        errmsg("not permitted to open a CAN socket on '%s'", iface);
        break;
    case -EINVAL:
        errmsg("bad interface name '%s' (1..15 characters)", iface);
        break;
    default:
        errmsg("cannot open CAN interface '%s': %s", iface, strerror(-r));
        break;
    }
}

int bus_open(bus_t *b, const opts_t *o)
{
    memset(b, 0, sizeof *b);
    b->fd = -1;
    b->iface = o->iface;
    b->node = o->node;
    const uint8_t c0 = o->counter_start >= 0 ? (uint8_t)o->counter_start
                                             : (uint8_t)((real_ns() / 1000000ull) & 15u);
    b->ctr_mode = c0;
    b->ctr_twist = c0;
    b->ctr_wheel = c0;
    const int r = socketcan_open(o->iface, &b->fd);
    if (r == 0) {
        return EX_OK;
    }
    open_error(o->iface, r);
    return EX_IFACE;
}

void bus_close(bus_t *b)
{
    socketcan_close(b->fd);
    b->fd = -1;
}

static void bus_event(bus_t *b, const socketcan_event_t *ev)
{
    b->n_events++;
    if ((ev->flags & SOCKETCAN_EV_BUS_OFF) != 0u) {
        b->bus_off = true;
    }
    if (ev->flags != b->last_ev_flags) { /* report changes, not floods */
        char buf[160];
        errmsg("CAN controller of %s reports: %s", b->iface, socketcan_event_str(ev, buf, sizeof buf));
        b->last_ev_flags = ev->flags;
    }
}

static void bus_off_message(const bus_t *b)
{
    errmsg("%s is bus-off: this node stopped transmitting after too many errors (check "
           "wiring, termination and bit rate; automatic restart: ip link set %s type can "
           "restart-ms 100)", b->iface, b->iface);
}

/* Handles every pending frame (bounded): EX_OK, EX_BUS or the callback's value. */
static int handle_pending(bus_t *b, rx_fn cb, void *ctx)
{
    for (int n = 0; n < 4096; n++) {
        agv_can_frame_t f;
        socketcan_event_t ev;
        uint64_t ts = 0u;
        const int r = socketcan_recv(b->fd, &f, &ev, &ts);
        if (r == -EAGAIN) {
            break;
        }
        if (r == -ENETDOWN) {
            errmsg("CAN interface %s went down", b->iface);
            return EX_BUS;
        }
        if (r < 0) {
            errmsg("receiving on %s: %s", b->iface, strerror(-r));
            return EX_BUS;
        }
        if (r == SOCKETCAN_RX_EVENT) {
            bus_event(b, &ev);
        } else if (r == SOCKETCAN_RX_DATA && cb != NULL) {
            const int c = cb(ctx, &f, ts);
            if (c != 0) {
                return c;
            }
        }
    }
    return EX_OK;
}

int bus_pump(bus_t *b, int timeout_ms, rx_fn cb, void *ctx)
{
    const int w = socketcan_wait(b->fd, timeout_ms);
    if (w == -EINTR || w == 0) {
        return EX_OK;
    }
    if (w < 0) {
        errmsg("waiting on %s: %s", b->iface, strerror(-w));
        return EX_BUS;
    }
    const int e = handle_pending(b, cb, ctx);
    if (e != EX_OK) {
        return e;
    }
    if (b->bus_off) {
        bus_off_message(b);
        return EX_BUS;
    }
    return EX_OK;
}

int bus_send(bus_t *b, const agv_can_frame_t *f, const char *what)
{
    const uint64_t give_up = mono_ns() + SEND_RETRY_MS * 1000000ull;
    for (;;) {
        const int r = socketcan_send(b->fd, f);
        if (r == 0) {
            return EX_OK;
        }
        if (r == -EAGAIN && mono_ns() < give_up) {
            b->send_retries++;
            const int p = bus_pump(b, 1, NULL, NULL); /* 1 ms, and catch a bus-off */
            if (p != EX_OK) {
                return p;
            }
            continue;
        }
        if (r == -EAGAIN) {
            errmsg("sending %s on %s: transmit queue full for %d ms - no other node "
                   "acknowledges (controller off or not connected? bus-off? wrong bit rate?)",
                   what, b->iface, SEND_RETRY_MS);
        } else if (r == -ENETDOWN) {
            errmsg("sending %s on %s: interface is down (or bus-off without restart)", what,
                   b->iface);
        } else {
            errmsg("sending %s on %s: %s", what, b->iface, strerror(-r));
        }
        return EX_BUS;
    }
}

/* Drops what the socket queued under the previous filters, keeping any
 * error event it held. */
int bus_drain(bus_t *b)
{
    socketcan_event_t ev = { 0u, 0u, 0u };
    const int r = socketcan_drain(b->fd, &ev);
    if (r < 0) {
        errmsg("reading %s: %s", b->iface, r == -ENETDOWN ? "interface went down" : strerror(-r));
        return EX_BUS;
    }
    if (ev.flags != 0u) {
        bus_event(b, &ev);
        if (b->bus_off) {
            bus_off_message(b);
            return EX_BUS;
        }
    }
    return EX_OK;
}

void bus_filter_none(bus_t *b)
{
    (void)socketcan_set_filters(b->fd, NULL, NULL, 0u);
    (void)bus_drain(b);
}

static int set_filter(bus_t *b, uint16_t match, uint16_t mask)
{
    const int r = socketcan_set_filters(b->fd, &match, &mask, 1u);
    if (r < 0) {
        errmsg("setting receive filters on %s: %s", b->iface, strerror(-r));
        return EX_BUS;
    }
    return bus_drain(b);
}

int bus_filter_node(bus_t *b, bool all_nodes)
{
    const uint16_t match = (uint16_t)(all_nodes ? 0x070u : (0x070u | b->node));
    const uint16_t mask = (uint16_t)(all_nodes ? 0x070u : 0x077u);
    return set_filter(b, match, mask);
}

int bus_filter_id(bus_t *b, uint16_t id)
{
    return set_filter(b, id, 0x7FFu);
}
