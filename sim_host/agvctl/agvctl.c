/*
 * agvctl: command-line tool for people, talking CAN protocol v1 to a wheel
 * controller over SocketCAN (real CAN or vcan with the host simulation).
 *
 * It fills in alive counters and CRCs. Every invocation is a new process
 * with no memory of the previous one, so each command message type starts
 * its alive counter at a value derived from the clock, (CLOCK_REALTIME in
 * ms) & 15, unless --counter gives one. The controller re-synchronises a
 * sender that was silent for longer than its command timeout (default
 * 100 ms). A quick `agvctl enable; agvctl twist ...` is fine because MODE_CMD
 * and TWIST_CMD have separate counters; two invocations sending the SAME
 * message type less than the command timeout apart may be rejected as
 * "repeated" or "counter jump" - use --rate/--duration or drive instead.
 *
 * Only sim_host/board/socketcan.c talks to the kernel; this file sees frames.
 */
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "agv/can_protocol.h"
#include "agv/node.h"
#include "agv/params.h"
#include "scenario/scenario.h"
#include "board/socketcan.h"

/* ---- exit codes (also in usage()) ----------------------------------------- */
enum {
    EX_OK = 0,
    EX_REFUSED = 1, /* controller answered with an error / reported a fault */
    EX_USAGE = 2,   /* bad command, option or argument */
    EX_IFACE = 3,   /* the CAN interface cannot be used */
    EX_BUS = 4,     /* bus failure while running: bus-off, tx stuck, interface down */
    EX_TIMEOUT = 5, /* no answer from the controller */
    EX_FILE = 6,    /* cannot write the CSV file */
    EX_INTR = 130   /* interrupted (SIGINT/SIGTERM) after the safe stop */
};

#define DEFAULT_IFACE       "vcan0"
#define GET_TIMEOUT_MS      200
#define STORE_TIMEOUT_MS    1000 /* save / restore-defaults write flash */
#define DEFAULT_RATE_HZ     50.0
#define MAX_RATE_HZ         1000.0
#define MAX_DURATION_S      3600.0
#define SEND_RETRY_MS       100 /* give up on a full transmit queue after this */
#define DRIVE_SETTLE_MS     20  /* after MODE enable, before the first twist */
#define DRIVE_ENABLE_WAIT_S 1.0 /* heartbeats seen but never ENABLED by then: abort */
#define CSV_BIN_NS          10000000ull /* CSV rows aggregate 10 ms */
#define WHEEL_CMD_MAX       20.475 /* 13-bit raw 4095 x 0.005 rad/s */
#define TWIST_CMD_MAX       32.767 /* 16-bit raw 32767 x 0.001 */

static const char *g_prog = "agvctl";
static volatile sig_atomic_t g_stop = 0;

static void on_signal(int sig)
{
    (void)sig;
    g_stop = 1;
}

static void install_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = 0; /* no SA_RESTART: poll returns EINTR and we look at g_stop */
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
}

static void errmsg(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void errmsg(const char *fmt, ...)
{
    va_list ap;
    fflush(stdout); /* keep the order of output and messages */
    va_start(ap, fmt);
    fprintf(stderr, "%s: ", g_prog);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static uint64_t clock_ns(clockid_t c)
{
    struct timespec ts;
    clock_gettime(c, &ts);
    return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}
static uint64_t mono_ns(void) { return clock_ns(CLOCK_MONOTONIC); }
static uint64_t real_ns(void) { return clock_ns(CLOCK_REALTIME); }

static void sleep_until_mono(uint64_t t_ns)
{
    struct timespec ts = { .tv_sec = (time_t)(t_ns / 1000000000ull),
                           .tv_nsec = (long)(t_ns % 1000000000ull) };
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR && !g_stop) {
    }
}

/* ---- usage ------------------------------------------------------------------ */

static void usage(FILE *out)
{
    fprintf(out,
"usage: agvctl [--iface IF] [--node N] [--counter C] COMMAND [ARGS] [OPTIONS]\n"
"\n"
"Talks CAN protocol v1 to the wheel controller over SocketCAN.\n"
"\n"
"Global options (anywhere on the line):\n"
"  --iface IF     CAN interface (default " DEFAULT_IFACE ")\n"
"  --node N       controller node id 0..7 (default 1)\n"
"  --counter C    first alive counter 0..15 of each command type (default:\n"
"                 derived from the clock, (ms since epoch) & 15)\n"
"  -h, --help     this text\n"
"\n"
"Commands:\n"
"  enable | disable | estop | clear\n"
"                 MODE_CMD enable, disable, estop, clear_faults (sent once)\n"
"  twist VX VY WZ [--world] [--rate HZ] [--duration S]\n"
"                 TWIST_CMD vx, vy [m/s], wz [rad/s] (|value| <= 32.767); body\n"
"                 frame, or world frame (field-oriented) with --world. Once, or\n"
"                 at HZ (default 50) for S seconds (--rate alone: until Ctrl-C),\n"
"                 then one zero twist\n"
"  wheels W1 W2 W3 W4 [--rate HZ] [--duration S]\n"
"                 WHEEL_CMD wheel speeds [rad/s] (|w| <= 20.475), like twist\n"
"  get PARAM [--timeout MS]\n"
"                 read a parameter (name or id, e.g. cmd_timeout_ms or 0x0705);\n"
"                 waits MS (default 200) for PARAM_RSP; prints 'name = value unit'\n"
"  set PARAM VALUE [--timeout MS] [--force]\n"
"                 write a parameter; VALUE is checked against the table's range\n"
"                 first unless --force (which also allows nan)\n"
"  save | restore-defaults [--timeout MS]\n"
"                 store the parameters in flash / restore the defaults\n"
"                 (default timeout 1000 ms)\n"
"  params         list the parameter table (id, name, unit, range, default,\n"
"                 live flag); needs no bus\n"
"  monitor [--duration S] [--csv FILE] [--all-nodes] [--quiet]\n"
"                 print decoded protocol frames of the node (all nodes with\n"
"                 --all-nodes) until S seconds or Ctrl-C. --csv writes a column\n"
"                 t_s (s since start) and one column MSG.signal per signal of\n"
"                 the protocol (DBC units); one row per 10 ms interval in which\n"
"                 frames arrived, t_s = arrival of the last frame in it, each\n"
"                 cell the latest value of its signal (held; empty until first\n"
"                 seen). --quiet: no frame lines\n"
"  drive SCENARIO [--rate HZ]\n"
"                 MODE enable, then the scenario's TWIST_CMD at HZ (default 50)\n"
"                 for its duration, then zero twist and MODE disable; prints a\n"
"                 summary. Aborts (zero twist, disable) if the controller\n"
"                 reports FAULT or does not enable within 1 s. SCENARIO:\n"
"                   turning[:left|right,fixed|follow,v0=M_S,angle=DEG,duration=S]\n"
"                   step[:vx=,vy=,wz=,t0=,duration=,world|body]\n"
"                 e.g. turning  turning:right,follow  step:vx=0.3,t0=0.5\n"
"  send-raw ID#HEX\n"
"                 send one frame verbatim (e.g. 0F1#F401000000000000): no\n"
"                 counter, no CRC - for fault tests\n"
"\n"
"Alive counters: each invocation is a new process, so each command type\n"
"starts at the clock-derived value (or --counter). The controller re-syncs\n"
"a sender silent for longer than cmd_timeout_ms (default 100 ms); sending\n"
"the same message type from two invocations closer together than that may\n"
"be rejected (repeated / counter jump). MODE and TWIST have separate\n"
"counters, so 'agvctl enable; agvctl twist ...' is fine.\n"
"\n"
"Exit status:\n"
"  0    success\n"
"  1    the controller refused: PARAM_RSP status != 0, FAULT or no enable in drive\n"
"  2    bad command, option or argument\n"
"  3    the CAN interface cannot be used (no such interface, not CAN, down,\n"
"       no SocketCAN in the kernel, permission)\n"
"  4    bus failure while running (bus-off, transmit queue stuck, interface\n"
"       went down)\n"
"  5    timeout: no answer from the controller\n"
"  6    cannot write the CSV file\n"
"  130  interrupted by SIGINT/SIGTERM (after sending zero twist / disable)\n");
}

/* ---- command line --------------------------------------------------------------- */

enum {
    O_WORLD = 1 << 0,
    O_RATE = 1 << 1,
    O_DURATION = 1 << 2,
    O_TIMEOUT = 1 << 3,
    O_FORCE = 1 << 4,
    O_CSV = 1 << 5,
    O_ALL_NODES = 1 << 6,
    O_QUIET = 1 << 7
};

#define MAX_POS 8

typedef struct {
    const char *iface;
    uint8_t node;
    int counter_start; /* -1: from the clock */
    unsigned given;    /* O_* */
    double rate_hz;
    double duration_s;
    int timeout_ms;
    const char *csv;
    const char *cmd;
    const char *pos[MAX_POS];
    int npos;
} opts_t;

static const struct {
    const char *name;
    unsigned bit; /* 0: global */
    bool has_arg;
} k_options[] = {
    { "iface", 0u, true },         { "node", 0u, true },           { "counter", 0u, true },
    { "world", O_WORLD, false },   { "rate", O_RATE, true },       { "duration", O_DURATION, true },
    { "timeout", O_TIMEOUT, true }, { "force", O_FORCE, false },   { "csv", O_CSV, true },
    { "all-nodes", O_ALL_NODES, false }, { "quiet", O_QUIET, false },
};

static bool parse_double(const char *s, double *out)
{
    if (s == NULL || *s == '\0') {
        return false;
    }
    char *end = NULL;
    errno = 0;
    const double v = strtod(s, &end);
    if (end == s || *end != '\0' || errno == ERANGE) {
        return false;
    }
    *out = v;
    return true;
}

static bool parse_finite(const char *s, double *out)
{
    return parse_double(s, out) && isfinite(*out);
}

static bool parse_long(const char *s, long lo, long hi, long *out)
{
    if (s == NULL || *s == '\0') {
        return false;
    }
    char *end = NULL;
    errno = 0;
    const long v = strtol(s, &end, 0);
    if (end == s || *end != '\0' || errno == ERANGE || v < lo || v > hi) {
        return false;
    }
    *out = v;
    return true;
}

/* "-0.5" and "-.5" are numbers, not options. */
static bool looks_like_option(const char *a)
{
    if (a[0] != '-' || a[1] == '\0') {
        return false;
    }
    return !(a[1] == '.' || (a[1] >= '0' && a[1] <= '9'));
}

static int parse_args(int argc, char **argv, opts_t *o)
{
    memset(o, 0, sizeof *o);
    o->iface = DEFAULT_IFACE;
    o->node = (uint8_t)AGV_CAN_NODE_DEFAULT;
    o->counter_start = -1;
    bool only_pos = false;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!only_pos && strcmp(a, "--") == 0) {
            only_pos = true;
            continue;
        }
        if (!only_pos && (strcmp(a, "-h") == 0 || strcmp(a, "--help") == 0)) {
            usage(stdout);
            exit(EX_OK);
        }
        if (only_pos || !looks_like_option(a)) {
            if (o->cmd == NULL) {
                o->cmd = a;
            } else if (o->npos < MAX_POS) {
                o->pos[o->npos++] = a;
            } else {
                errmsg("too many arguments (at '%s')", a);
                return EX_USAGE;
            }
            continue;
        }
        if (a[1] != '-') {
            errmsg("unknown option '%s' (options are spelled --name; see --help)", a);
            return EX_USAGE;
        }
        const char *name = a + 2;
        const char *eq = strchr(name, '=');
        const size_t len = eq != NULL ? (size_t)(eq - name) : strlen(name);
        size_t k = 0;
        while (k < sizeof k_options / sizeof k_options[0] &&
               !(strlen(k_options[k].name) == len && strncmp(k_options[k].name, name, len) == 0)) {
            k++;
        }
        if (k == sizeof k_options / sizeof k_options[0]) {
            errmsg("unknown option '%s' (see --help)", a);
            return EX_USAGE;
        }
        const char *val = NULL;
        if (k_options[k].has_arg) {
            if (eq != NULL) {
                val = eq + 1;
            } else if (i + 1 < argc) {
                val = argv[++i];
            } else {
                errmsg("option --%s needs a value", k_options[k].name);
                return EX_USAGE;
            }
        } else if (eq != NULL) {
            errmsg("option --%s takes no value", k_options[k].name);
            return EX_USAGE;
        }
        if ((o->given & k_options[k].bit) != 0u) {
            errmsg("option --%s given twice", k_options[k].name);
            return EX_USAGE;
        }
        o->given |= k_options[k].bit;
        long n;
        double d;
        switch (k) {
        case 0:
            if (*val == '\0') {
                errmsg("--iface needs an interface name");
                return EX_USAGE;
            }
            o->iface = val;
            break;
        case 1:
            if (!parse_long(val, 0, (long)AGV_CAN_NODE_MAX, &n)) {
                errmsg("--node '%s': want an integer 0..%u", val, AGV_CAN_NODE_MAX);
                return EX_USAGE;
            }
            o->node = (uint8_t)n;
            break;
        case 2:
            if (!parse_long(val, 0, 15, &n)) {
                errmsg("--counter '%s': want an integer 0..15", val);
                return EX_USAGE;
            }
            o->counter_start = (int)n;
            break;
        case 4:
            if (!parse_finite(val, &d) || !(d > 0.0 && d <= MAX_RATE_HZ)) {
                errmsg("--rate '%s': want a rate in (0, %g] Hz", val, MAX_RATE_HZ);
                return EX_USAGE;
            }
            o->rate_hz = d;
            break;
        case 5:
            if (!parse_finite(val, &d) || !(d > 0.0 && d <= MAX_DURATION_S)) {
                errmsg("--duration '%s': want seconds in (0, %g]", val, MAX_DURATION_S);
                return EX_USAGE;
            }
            o->duration_s = d;
            break;
        case 6:
            if (!parse_long(val, 1, 60000, &n)) {
                errmsg("--timeout '%s': want milliseconds 1..60000", val);
                return EX_USAGE;
            }
            o->timeout_ms = (int)n;
            break;
        case 8:
            if (*val == '\0') {
                errmsg("--csv needs a file name");
                return EX_USAGE;
            }
            o->csv = val;
            break;
        default:
            break; /* flags */
        }
    }
    return EX_OK;
}

/* Every option given must be in `allowed`; `npos` positionals exactly
 * (or npos_min..npos_max). */
static int check_cmd(const opts_t *o, unsigned allowed, int npos_min, int npos_max,
                     const char *synopsis)
{
    const unsigned extra = o->given & ~allowed;
    if (extra != 0u) {
        for (size_t k = 0; k < sizeof k_options / sizeof k_options[0]; k++) {
            if ((extra & k_options[k].bit) != 0u) {
                errmsg("option --%s does not apply to '%s' (usage: %s)", k_options[k].name,
                       o->cmd, synopsis);
                return EX_USAGE;
            }
        }
    }
    if (o->npos < npos_min || o->npos > npos_max) {
        if (npos_min == npos_max) {
            errmsg("'%s' takes %d argument%s, got %d (usage: %s)", o->cmd, npos_min,
                   npos_min == 1 ? "" : "s", o->npos, synopsis);
        } else {
            errmsg("'%s' takes %d to %d arguments, got %d (usage: %s)", o->cmd, npos_min,
                   npos_max, o->npos, synopsis);
        }
        return EX_USAGE;
    }
    return EX_OK;
}

/* ---- bus ------------------------------------------------------------------------ */

typedef struct {
    int fd;
    const char *iface;
    uint8_t node;
    uint8_t ctr_mode;
    uint8_t ctr_twist;
    uint8_t ctr_wheel;
    unsigned send_retries;
    bool bus_off;
    uint32_t last_ev_flags;
    unsigned n_events;
} bus_t;

typedef int (*rx_fn)(void *ctx, const agv_can_frame_t *f, uint64_t t_real_ns);

static int bus_open(bus_t *b, const opts_t *o)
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
    switch (r) {
    case -ENODEV:
        errmsg("no such network interface '%s' (real CAN: check the adapter and 'ip link'; "
               "virtual: sim_host/vcan/with-vcan, or 'ip link add dev %s type vcan')",
               o->iface, o->iface);
        break;
    case -EMEDIUMTYPE:
        errmsg("'%s' is not a CAN interface", o->iface);
        break;
    case -ENETDOWN:
        errmsg("CAN interface '%s' is down (ip link set %s up; a real one needs "
               "'type can bitrate 500000')", o->iface, o->iface);
        break;
    case -EAFNOSUPPORT:
        errmsg("this kernel has no SocketCAN (CAN_RAW) support; run under sim_host/vcan/with-vcan "
               "or load the can and can_raw modules");
        break;
    case -EACCES:
    case -EPERM:
        errmsg("not permitted to open a CAN socket on '%s'", o->iface);
        break;
    case -EINVAL:
        errmsg("bad interface name '%s' (1..15 characters)", o->iface);
        break;
    default:
        errmsg("cannot open CAN interface '%s': %s", o->iface, strerror(-r));
        break;
    }
    return EX_IFACE;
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

/* Waits up to timeout_ms for the bus, then handles every pending frame
 * (bounded). Returns EX_OK (also when interrupted: look at g_stop), EX_BUS,
 * or the first non-zero value of the callback. */
static int bus_pump(bus_t *b, int timeout_ms, rx_fn cb, void *ctx)
{
    const int w = socketcan_wait(b->fd, timeout_ms);
    if (w == -EINTR || w == 0) {
        return EX_OK;
    }
    if (w < 0) {
        errmsg("waiting on %s: %s", b->iface, strerror(-w));
        return EX_BUS;
    }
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
    if (b->bus_off) {
        bus_off_message(b);
        return EX_BUS;
    }
    return EX_OK;
}

/* Sends, retrying a full transmit queue for SEND_RETRY_MS. */
static int bus_send(bus_t *b, const agv_can_frame_t *f, const char *what)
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
static int bus_drain(bus_t *b)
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

/* No data frames: only error events reach the socket. */
static void bus_filter_none(bus_t *b)
{
    (void)socketcan_set_filters(b->fd, NULL, NULL, 0u);
    (void)bus_drain(b);
}

/* Protocol frames of the node (any code), or of every node. */
static int bus_filter_node(bus_t *b, bool all_nodes)
{
    const uint16_t match = (uint16_t)(all_nodes ? 0x070u : (0x070u | b->node));
    const uint16_t mask = (uint16_t)(all_nodes ? 0x070u : 0x077u);
    const int r = socketcan_set_filters(b->fd, &match, &mask, 1u);
    if (r < 0) {
        errmsg("setting receive filters on %s: %s", b->iface, strerror(-r));
        return EX_BUS;
    }
    return bus_drain(b);
}

/* ---- frame building ------------------------------------------------------------- */

static int make_mode(bus_t *b, agv_can_mode_t mode, agv_can_frame_t *f)
{
    const agv_msg_mode_cmd_t m = { .mode = mode, .counter = b->ctr_mode++ };
    return agv_encode_mode_cmd(&m, b->node, f) < 0 ? EX_USAGE : EX_OK;
}

static int make_twist(bus_t *b, double vx, double vy, double wz, bool world, agv_can_frame_t *f)
{
    const agv_msg_twist_cmd_t m = { .vx_m_s = (float)vx,
                                    .vy_m_s = (float)vy,
                                    .wz_rad_s = (float)wz,
                                    .counter = b->ctr_twist++,
                                    .world_frame = world };
    const int r = agv_encode_twist_cmd(&m, b->node, f);
    if (r != 0) { /* < 0 error, > 0 saturated: both refused */
        errmsg("twist (%g, %g, %g) cannot be encoded (|value| <= %g)", vx, vy, wz,
               TWIST_CMD_MAX);
        return EX_USAGE;
    }
    return EX_OK;
}

static int send_mode(bus_t *b, agv_can_mode_t mode, const char *what)
{
    agv_can_frame_t f;
    const int e = make_mode(b, mode, &f);
    return e != EX_OK ? e : bus_send(b, &f, what);
}

static const char *k_mode_names[] = { "disable", "enable", "estop", "clear_faults" };
static const char *k_state_names[] = { "boot", "idle", "enabled", "fault" };
static const char *k_op_names[] = { "read", "write", "save", "restore_defaults" };
static const char *k_status_names[] = { "ok",     "unknown param", "out of range",
                                        "read-only while enabled", "bad op",
                                        "storage error", "not a number" };
static const char *k_bus_state_names[] = { "active", "warning", "passive", "bus-off" };
static const char *k_frame_names[] = { "body", "world" };

#define NAME_OF(tab, i) ((size_t)(i) < sizeof(tab) / sizeof((tab)[0]) ? (tab)[(i)] : "?")

/* ---- mode commands ------------------------------------------------------------------ */

static int cmd_mode(const opts_t *o, agv_can_mode_t mode)
{
    int e = check_cmd(o, 0u, 0, 0, o->cmd);
    if (e != EX_OK) {
        return e;
    }
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    bus_filter_none(&b);
    agv_can_frame_t f;
    if ((e = make_mode(&b, mode, &f)) == EX_OK && (e = bus_send(&b, &f, "MODE_CMD")) == EX_OK) {
        e = bus_pump(&b, 5, NULL, NULL); /* an immediate bus-off shows up here */
    }
    if (e == EX_OK) {
        printf("node %u: MODE_CMD %s sent (id 0x%03X)\n", b.node, NAME_OF(k_mode_names, mode),
               f.id);
    }
    socketcan_close(b.fd);
    return e;
}

/* ---- streaming (twist, wheels, drive) ------------------------------------------------ */

/* Builds the frame for scenario time t (stop: the final zero command).
 * Returns 0 to send, 1 to abort (stop frame follows), or an EX_ code. */
typedef int (*make_fn)(void *ctx, bus_t *b, double t_s, bool stop, agv_can_frame_t *f);

typedef struct {
    unsigned frames;    /* sent, the stop frame included */
    double max_late_ms; /* largest delay of a send behind its deadline */
    double elapsed_s;
    bool aborted;
} stream_stats_t;

/* Sends make(k / rate) at absolute deadlines start + k / rate for
 * k = 0 .. ceil(duration * rate) - 1 (duration < 0: until Ctrl-C), then the
 * stop frame one period later. Between deadlines it handles received frames
 * with rx (may be NULL). */
static int stream(bus_t *b, double rate_hz, double duration_s, make_fn make, void *ctx, rx_fn rx,
                  void *rx_ctx, const char *what, stream_stats_t *st)
{
    memset(st, 0, sizeof *st);
    const uint64_t n_frames = duration_s < 0.0 ? UINT64_MAX
                                               : (uint64_t)ceil(duration_s * rate_hz - 1e-9);
    const uint64_t start = mono_ns();
    int result = EX_OK;
    uint64_t k = 0;
    for (; k < n_frames; k++) {
        const uint64_t deadline = start + (uint64_t)llround((double)k * 1e9 / rate_hz);
        while (!g_stop) {
            const uint64_t now = mono_ns();
            if (now >= deadline) {
                break;
            }
            const uint64_t rem_ms = (deadline - now) / 1000000ull;
            if (rem_ms >= 2u) {
                const int p = bus_pump(b, (int)(rem_ms - 1u), rx, rx_ctx);
                if (p != EX_OK) {
                    result = p;
                    goto stop;
                }
            } else {
                sleep_until_mono(deadline);
            }
        }
        if (g_stop) {
            result = EX_INTR;
            goto stop;
        }
        agv_can_frame_t f;
        const int m = make(ctx, b, (double)k / rate_hz, false, &f);
        if (m == 1) {
            st->aborted = true;
            result = EX_REFUSED;
            goto stop;
        }
        if (m != 0) {
            result = m;
            goto stop;
        }
        const double late_ms = (double)(mono_ns() - deadline) / 1e6;
        if (late_ms > st->max_late_ms) {
            st->max_late_ms = late_ms;
        }
        const int s = bus_send(b, &f, what);
        if (s != EX_OK) {
            result = s;
            goto stop;
        }
        st->frames++;
    }
    /* regular end: the stop frame one period after the last one */
    sleep_until_mono(start + (uint64_t)llround((double)k * 1e9 / rate_hz));
    if (g_stop) {
        result = EX_INTR;
    }
stop:;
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

/* twist and wheels: parse the numbers, then once or streamed. */
static int cmd_constant(const opts_t *o, bool wheels)
{
    const char *syn = wheels ? "wheels W1 W2 W3 W4 [--rate HZ] [--duration S]"
                             : "twist VX VY WZ [--world] [--rate HZ] [--duration S]";
    const int n = wheels ? 4 : 3;
    int e = check_cmd(o, O_RATE | O_DURATION | (wheels ? 0u : O_WORLD), n, n, syn);
    if (e != EX_OK) {
        return e;
    }
    static const char *k_twist_names[] = { "VX", "VY", "WZ" };
    const double lim = wheels ? WHEEL_CMD_MAX : TWIST_CMD_MAX;
    const_cmd_t c = { .world = (o->given & O_WORLD) != 0u };
    for (int i = 0; i < n; i++) {
        if (!parse_finite(o->pos[i], &c.v[i]) || fabs(c.v[i]) > lim) {
            char nm[4] = { 'W', (char)('1' + i), '\0', '\0' };
            errmsg("%s: %s '%s' is not a number within +-%g %s", o->cmd,
                   wheels ? nm : k_twist_names[i], o->pos[i], lim,
                   wheels || i == 2 ? "rad/s" : "m/s");
            return EX_USAGE;
        }
    }
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    bus_filter_none(&b);
    const make_fn make = wheels ? make_const_wheels : make_const_twist;
    const char *what = wheels ? "WHEEL_CMD" : "TWIST_CMD";
    if ((o->given & (O_RATE | O_DURATION)) == 0u) {
        agv_can_frame_t f;
        if ((e = make(&c, &b, 0.0, false, &f)) == EX_OK && (e = bus_send(&b, &f, what)) == EX_OK) {
            e = bus_pump(&b, 5, NULL, NULL);
        }
        if (e == EX_OK) {
            printf("node %u: %s sent once (id 0x%03X)\n", b.node, what, f.id);
        }
    } else {
        install_signals();
        const double rate = (o->given & O_RATE) != 0u ? o->rate_hz : DEFAULT_RATE_HZ;
        const double dur = (o->given & O_DURATION) != 0u ? o->duration_s : -1.0;
        stream_stats_t st;
        e = stream(&b, rate, dur, make, &c, NULL, NULL, what, &st);
        printf("node %u: %u %s frames at %g Hz over %.2f s (zero command last)%s\n", b.node,
               st.frames, what, rate, st.elapsed_s, e == EX_INTR ? ", interrupted" : "");
    }
    socketcan_close(b.fd);
    return e;
}

/* ---- parameters ---------------------------------------------------------------------- */

static bool param_is_integer(const agv_param_desc_t *d)
{
    return d != NULL && d->type != AGV_PT_F32;
}

/* Shortest %g that reads back as the same float. */
static void format_float(float v, char *buf, size_t n)
{
    for (int prec = 6; prec <= 9; prec++) {
        snprintf(buf, n, "%.*g", prec, (double)v);
        if (strtof(buf, NULL) == v || isnan(v)) {
            return;
        }
    }
}

static void format_param_value(const agv_param_desc_t *d, float v, char *buf, size_t n)
{
    if (param_is_integer(d) && isfinite(v) && v == floorf(v)) {
        snprintf(buf, n, "%.0f", (double)v);
    } else {
        format_float(v, buf, n);
    }
}

/* Name or id ("cmd_timeout_ms", "0x0705", "1797"). *d is NULL for an id the
 * table does not know (sent anyway: the controller answers). */
static int resolve_param(const char *arg, uint16_t *id, const agv_param_desc_t **d)
{
    long n;
    if (arg[0] >= '0' && arg[0] <= '9') {
        if (!parse_long(arg, 0, 0xFFFF, &n)) {
            errmsg("parameter id '%s' is not an integer 0..0xFFFF", arg);
            return EX_USAGE;
        }
        *id = (uint16_t)n;
        *d = agv_param_find(*id);
        if (*d == NULL) {
            errmsg("warning: parameter id 0x%04X is not in this agvctl's table; asking anyway",
                   *id);
        }
        return EX_OK;
    }
    *d = agv_param_find_name(arg);
    if (*d == NULL) {
        errmsg("unknown parameter '%s' (list them with 'agvctl params')", arg);
        return EX_USAGE;
    }
    *id = (*d)->id;
    return EX_OK;
}

typedef struct {
    uint16_t rsp_id;
    uint8_t op;
    uint16_t param;
    bool match_param;
    bool got;
    agv_msg_param_t rsp;
} param_wait_t;

static int on_param_rsp(void *ctx, const agv_can_frame_t *f, uint64_t ts)
{
    param_wait_t *w = ctx;
    (void)ts;
    agv_msg_param_t m;
    if (f->id != w->rsp_id) {
        return 0;
    }
    if (agv_decode_param_rsp(f, &m) != 0) {
        errmsg("warning: ignoring a malformed PARAM_RSP (id 0x%03X, dlc %u)", f->id, f->dlc);
        return 0;
    }
    if ((uint8_t)m.op == w->op && (!w->match_param || m.param == w->param)) {
        w->rsp = m;
        w->got = true;
    }
    return 0;
}

/* Sends PARAM_REQ and waits for the matching PARAM_RSP. */
static int param_transaction(bus_t *b, agv_can_param_op_t op, uint16_t param, float value,
                             int timeout_ms, const char *what, agv_msg_param_t *rsp)
{
    const uint16_t rsp_id = agv_can_id(b->node, AGV_MSG_PARAM_RSP);
    const uint16_t mask = 0x7FFu;
    /* filter before sending: the answer cannot be missed; anything queued
     * before is older than the request and dropped */
    int e = socketcan_set_filters(b->fd, &rsp_id, &mask, 1u);
    if (e < 0) {
        errmsg("setting receive filters on %s: %s", b->iface, strerror(-e));
        return EX_BUS;
    }
    if ((e = bus_drain(b)) != EX_OK) {
        return e;
    }
    const agv_msg_param_t req = { .op = op, .param = param, .status = AGV_CAN_PST_OK,
                                  .value = value };
    agv_can_frame_t f;
    if (agv_encode_param_req(&req, b->node, &f) < 0) {
        errmsg("%s: cannot encode PARAM_REQ", what);
        return EX_USAGE;
    }
    if ((e = bus_send(b, &f, "PARAM_REQ")) != EX_OK) {
        return e;
    }
    param_wait_t w = { .rsp_id = rsp_id, .op = (uint8_t)op, .param = param,
                       .match_param = op == AGV_CAN_OP_READ || op == AGV_CAN_OP_WRITE };
    const uint64_t deadline = mono_ns() + (uint64_t)timeout_ms * 1000000ull;
    while (!w.got) {
        const uint64_t now = mono_ns();
        if (now >= deadline || g_stop) {
            break;
        }
        const int left_ms = (int)((deadline - now + 999999ull) / 1000000ull);
        if ((e = bus_pump(b, left_ms, on_param_rsp, &w)) != EX_OK) {
            return e;
        }
    }
    if (!w.got) {
        errmsg("%s: no PARAM_RSP from node %u on %s within %d ms (is the controller running, "
               "on this bus, with node id %u?)", what, b->node, b->iface, timeout_ms, b->node);
        return EX_TIMEOUT;
    }
    *rsp = w.rsp;
    if (w.rsp.status != AGV_CAN_PST_OK) {
        errmsg("%s: node %u refused: status %u (%s)", what, b->node, (unsigned)w.rsp.status,
               NAME_OF(k_status_names, w.rsp.status));
        return EX_REFUSED;
    }
    return EX_OK;
}

static void print_param(const agv_param_desc_t *d, uint16_t id, float v)
{
    char val[32];
    format_param_value(d, v, val, sizeof val);
    if (d == NULL) {
        printf("0x%04X = %s\n", id, val);
    } else if (strcmp(d->unit, "1") == 0 || d->unit[0] == '\0') {
        printf("%s = %s\n", d->name, val); /* dimensionless */
    } else {
        printf("%s = %s %s\n", d->name, val, d->unit);
    }
}

static int cmd_get_set(const opts_t *o, bool set)
{
    const char *syn = set ? "set PARAM VALUE [--timeout MS] [--force]" : "get PARAM [--timeout MS]";
    int e = check_cmd(o, O_TIMEOUT | (set ? O_FORCE : 0u), set ? 2 : 1, set ? 2 : 1, syn);
    if (e != EX_OK) {
        return e;
    }
    uint16_t id;
    const agv_param_desc_t *d;
    if ((e = resolve_param(o->pos[0], &id, &d)) != EX_OK) {
        return e;
    }
    float value = 0.0f;
    if (set) {
        double v;
        const bool force = (o->given & O_FORCE) != 0u;
        if (!parse_double(o->pos[1], &v) || (!force && !isfinite(v))) {
            errmsg("set %s: '%s' is not a finite number", o->pos[0], o->pos[1]);
            return EX_USAGE;
        }
        value = (float)v;
        if (d != NULL && !force) {
            if (!(value >= d->min && value <= d->max)) {
                errmsg("set %s: %s is outside the range [%g, %g] %s (--force sends it anyway)",
                       d->name, o->pos[1], (double)d->min, (double)d->max, d->unit);
                return EX_USAGE;
            }
            if (param_is_integer(d) && value != floorf(value)) {
                errmsg("set %s: %s must be an integer (--force sends it anyway)", d->name,
                       o->pos[1]);
                return EX_USAGE;
            }
        }
    }
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    install_signals();
    char what[96];
    snprintf(what, sizeof what, "%s %s", set ? "set" : "get", o->pos[0]);
    agv_msg_param_t rsp;
    e = param_transaction(&b, set ? AGV_CAN_OP_WRITE : AGV_CAN_OP_READ, id, value,
                          (o->given & O_TIMEOUT) != 0u ? o->timeout_ms : GET_TIMEOUT_MS, what,
                          &rsp);
    if (e == EX_OK) {
        print_param(d, id, rsp.value);
    }
    socketcan_close(b.fd);
    return e;
}

static int cmd_store(const opts_t *o, agv_can_param_op_t op)
{
    int e = check_cmd(o, O_TIMEOUT, 0, 0, op == AGV_CAN_OP_SAVE ? "save [--timeout MS]"
                                                                  : "restore-defaults [--timeout MS]");
    if (e != EX_OK) {
        return e;
    }
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    install_signals();
    agv_msg_param_t rsp;
    e = param_transaction(&b, op, 0u, 0.0f,
                          (o->given & O_TIMEOUT) != 0u ? o->timeout_ms : STORE_TIMEOUT_MS, o->cmd,
                          &rsp);
    if (e == EX_OK) {
        printf("node %u: %s ok\n", b.node, o->cmd);
    }
    socketcan_close(b.fd);
    return e;
}

static int cmd_params(const opts_t *o)
{
    const int e = check_cmd(o, 0u, 0, 0, "params");
    if (e != EX_OK) {
        return e;
    }
    printf("%-6s  %-24s %-10s %-22s %-10s %-4s %s\n", "id", "name", "unit", "range", "default",
           "live", "description");
    for (size_t i = 0; i < agv_param_count(); i++) {
        const agv_param_desc_t *d = agv_param_desc_at(i);
        char lo[24], hi[24], def[24], range[56];
        format_param_value(d, d->min, lo, sizeof lo);
        format_param_value(d, d->max, hi, sizeof hi);
        format_param_value(d, d->default_value, def, sizeof def);
        snprintf(range, sizeof range, "%s..%s", lo, hi);
        printf("0x%04X  %-24s %-10s %-22s %-10s %-4s %s\n", d->id, d->name, d->unit, range, def,
               (d->flags & AGV_PF_LIVE) != 0u ? "yes" : "no", d->description);
    }
    return EX_OK;
}

/* ---- generic signal access (monitor) --------------------------------------------------- */

static double signal_value(const agv_can_signal_t *s, const uint8_t data[8])
{
    if (s->encoding == AGV_SIG_FLOAT32) {
        const uint32_t bits = agv_can_get_bits(data, s->start_bit, 32u);
        float f;
        memcpy(&f, &bits, sizeof f);
        return (double)f;
    }
    const double raw = s->encoding == AGV_SIG_SIGNED
                           ? (double)agv_can_get_bits_signed(data, s->start_bit, s->length_bit)
                           : (double)agv_can_get_bits(data, s->start_bit, s->length_bit);
    return s->raw_per_unit > 1u ? raw / (double)s->raw_per_unit : raw;
}

/* Decimals that show one LSB: 1000 -> 3, 200 -> 3, 10 -> 1, 1 -> 0. */
static int signal_decimals(const agv_can_signal_t *s)
{
    int d = 0;
    for (unsigned p = 1u; p < s->raw_per_unit && d < 6; p *= 10u) {
        d++;
    }
    return d;
}

static bool is_bitfield(const agv_can_signal_t *s)
{
    return strcmp(s->name, "faults") == 0 || strcmp(s->name, "warnings") == 0 ||
           strcmp(s->name, "limited_by") == 0 || strcmp(s->name, "overdrive") == 0;
}

/* Name of an enumerated value, or NULL. */
static const char *enum_name(const agv_can_msg_desc_t *d, const agv_can_signal_t *s, unsigned v)
{
    if (strcmp(s->name, "mode") == 0) {
        return NAME_OF(k_mode_names, v);
    }
    if (strcmp(s->name, "state") == 0 && d->code == AGV_MSG_HEARTBEAT) {
        return NAME_OF(k_state_names, v);
    }
    if (strcmp(s->name, "op") == 0) {
        return NAME_OF(k_op_names, v);
    }
    if (strcmp(s->name, "status") == 0) {
        return NAME_OF(k_status_names, v);
    }
    if (strcmp(s->name, "bus_state") == 0) {
        return NAME_OF(k_bus_state_names, v);
    }
    if (strcmp(s->name, "frame") == 0 && d->code == AGV_MSG_TWIST_CMD) {
        return NAME_OF(k_frame_names, v);
    }
    return NULL;
}

static void format_signal(const agv_can_msg_desc_t *d, const agv_can_signal_t *s,
                          const uint8_t data[8], char *buf, size_t n)
{
    const double v = signal_value(s, data);
    if (s->encoding == AGV_SIG_FLOAT32) {
        format_float((float)v, buf, n);
    } else if (s->role == AGV_SIG_CRC || is_bitfield(s)) {
        snprintf(buf, n, "0x%0*X", (s->length_bit + 3) / 4, (unsigned)v);
    } else if (s->raw_per_unit <= 1u) {
        const char *en = enum_name(d, s, (unsigned)v);
        if (en != NULL) {
            snprintf(buf, n, "%s", en);
        } else if (strcmp(s->name, "param") == 0) {
            const agv_param_desc_t *p = agv_param_find((uint16_t)v);
            snprintf(buf, n, "0x%04X(%s)", (unsigned)v, p != NULL ? p->name : "?");
        } else {
            snprintf(buf, n, "%.0f", v);
        }
    } else {
        snprintf(buf, n, "%.*f%s", signal_decimals(s), v, s->unit);
    }
}

static void print_frame_line(uint64_t t_rel_ns, const agv_can_frame_t *f)
{
    printf("%11.6f %03X ", (double)t_rel_ns / 1e9, f->id);
    uint8_t node;
    agv_msg_code_t code;
    const agv_can_msg_desc_t *d = NULL;
    bool raw = true; /* bytes too, when the frame could not be decoded */
    if (agv_can_parse_id(f->id, &node, &code) != 0) {
        printf("(not a protocol id)");
    } else if ((d = agv_can_msg_find(code)) == NULL) {
        printf("n%u code 0x%02X (no such message)", node, (unsigned)code);
    } else {
        printf("n%u %-13s", node, d->name);
        union {
            max_align_t align;
            unsigned char bytes[64];
        } msg; /* any message struct */
        const int r = d->struct_size <= sizeof msg ? agv_can_decode(d, f, &msg) : -EINVAL;
        if (r == -EBADMSG) {
            printf(" (bad dlc %u, want %u)", f->dlc, d->dlc);
        } else {
            for (uint8_t i = 0; i < d->n_signals; i++) {
                char v[48];
                format_signal(d, &d->signals[i], f->data, v, sizeof v);
                printf(" %s=%s", d->signals[i].name, v);
            }
            if ((d->flags & AGV_CAN_MSG_E2E) != 0u) {
                uint8_t k;
                uint8_t ctr;
                if (agv_can_e2e_fields(d, f, &k, &ctr) == 0) {
                    printf(agv_e2e_crc(f->id, f->data, f->dlc, k) == f->data[k] ? " (crc ok)"
                                                                               : " (crc BAD)");
                }
            }
            if (r != 0) {
                printf(" (invalid: %s)", r == -EINVAL ? "reserved bits or enumeration" : "?");
            } else {
                raw = false;
            }
        }
    }
    if (raw) {
        printf(" [%u]", f->dlc);
        for (uint8_t i = 0; i < f->dlc && i < 8u; i++) {
            printf(" %02X", f->data[i]);
        }
    }
    putchar('\n');
}

/* ---- monitor ------------------------------------------------------------------------- */

#define MAX_COLS 128

typedef struct {
    uint64_t start_real;
    bool quiet;
    FILE *csv;
    const char *csv_name;
    int col_base[32]; /* first column of message i, -1: none */
    const agv_can_signal_t *col_sig[MAX_COLS];
    int n_cols;
    double val[MAX_COLS];
    bool have[MAX_COLS];
    bool pending;
    uint64_t bin;
    double last_t;
    unsigned long frames;
    unsigned long per_msg[32];
    int file_error;
} monitor_t;

static void csv_header(monitor_t *m)
{
    fprintf(m->csv, "t_s");
    for (size_t i = 0; i < agv_can_msg_count() && i < 32u; i++) {
        const agv_can_msg_desc_t *d = agv_can_msg_at(i);
        m->col_base[i] = m->n_cols;
        for (uint8_t k = 0; k < d->n_signals; k++) {
            if (d->signals[k].role == AGV_SIG_VALUE && m->n_cols < MAX_COLS) {
                m->col_sig[m->n_cols++] = &d->signals[k];
                fprintf(m->csv, ",%s.%s", d->name, d->signals[k].name);
            }
        }
    }
    fputc('\n', m->csv);
}

static void csv_row(monitor_t *m)
{
    fprintf(m->csv, "%.6f", m->last_t);
    for (int c = 0; c < m->n_cols; c++) {
        const agv_can_signal_t *s = m->col_sig[c];
        if (!m->have[c]) {
            fputc(',', m->csv);
        } else if (s->encoding == AGV_SIG_FLOAT32) {
            fprintf(m->csv, ",%.9g", m->val[c]);
        } else {
            fprintf(m->csv, ",%.*f", signal_decimals(s), m->val[c]);
        }
    }
    fputc('\n', m->csv);
    if (ferror(m->csv) && m->file_error == 0) {
        m->file_error = errno != 0 ? errno : EIO;
    }
}

static int on_monitor_frame(void *ctx, const agv_can_frame_t *f, uint64_t ts)
{
    monitor_t *m = ctx;
    const uint64_t rel = ts > m->start_real ? ts - m->start_real : 0u;
    m->frames++;
    if (!m->quiet) {
        print_frame_line(rel, f);
    }
    agv_msg_code_t code;
    if (agv_can_parse_id(f->id, NULL, &code) != 0) {
        return 0;
    }
    size_t mi = 0;
    while (mi < agv_can_msg_count() && agv_can_msg_at(mi)->code != code) {
        mi++;
    }
    if (mi >= agv_can_msg_count() || mi >= 32u) {
        return 0;
    }
    m->per_msg[mi]++;
    const agv_can_msg_desc_t *d = agv_can_msg_at(mi);
    if (m->csv == NULL || f->dlc != d->dlc) {
        return 0;
    }
    const uint64_t bin = rel / CSV_BIN_NS;
    if (m->pending && bin != m->bin) {
        csv_row(m);
    }
    int c = m->col_base[mi];
    for (uint8_t k = 0; k < d->n_signals; k++) {
        if (d->signals[k].role == AGV_SIG_VALUE && c < MAX_COLS) {
            m->val[c] = signal_value(&d->signals[k], f->data);
            m->have[c] = true;
            c++;
        }
    }
    m->bin = bin;
    m->last_t = (double)rel / 1e9;
    m->pending = true;
    return 0;
}

static int cmd_monitor(const opts_t *o)
{
    int e = check_cmd(o, O_DURATION | O_CSV | O_ALL_NODES | O_QUIET, 0, 0,
                      "monitor [--duration S] [--csv FILE] [--all-nodes] [--quiet]");
    if (e != EX_OK) {
        return e;
    }
    if ((o->given & O_CSV) != 0u && (o->given & O_ALL_NODES) != 0u) {
        errmsg("monitor: --csv records one node; drop --all-nodes or pick --node");
        return EX_USAGE;
    }
    static monitor_t m; /* large: keep it off the stack */
    memset(&m, 0, sizeof m);
    m.quiet = (o->given & O_QUIET) != 0u;
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    if ((e = bus_filter_node(&b, (o->given & O_ALL_NODES) != 0u)) != EX_OK) {
        socketcan_close(b.fd);
        return e;
    }
    if (o->csv != NULL) {
        m.csv_name = o->csv;
        m.csv = fopen(o->csv, "w");
        if (m.csv == NULL) {
            errmsg("monitor: cannot write '%s': %s", o->csv, strerror(errno));
            socketcan_close(b.fd);
            return EX_FILE;
        }
        csv_header(&m);
    }
    install_signals();
    m.start_real = real_ns();
    const uint64_t start = mono_ns();
    const bool timed = (o->given & O_DURATION) != 0u;
    const uint64_t end = start + (uint64_t)llround(o->duration_s * 1e9);
    while (!g_stop) {
        int wait_ms = 1000;
        if (timed) {
            const uint64_t now = mono_ns();
            if (now >= end) {
                break;
            }
            wait_ms = (int)((end - now + 999999ull) / 1000000ull);
            wait_ms = wait_ms > 1000 ? 1000 : wait_ms;
        }
        if ((e = bus_pump(&b, wait_ms, on_monitor_frame, &m)) != EX_OK) {
            break;
        }
        fflush(stdout);
    }
    if (m.csv != NULL) {
        if (m.pending) {
            csv_row(&m);
        }
        if (fclose(m.csv) != 0 && m.file_error == 0) {
            m.file_error = errno != 0 ? errno : EIO;
        }
        if (m.file_error != 0) {
            errmsg("monitor: writing '%s' failed: %s", m.csv_name, strerror(m.file_error));
            e = e == EX_OK ? EX_FILE : e;
        }
    }
    fprintf(stderr, "monitor: %lu frames in %.2f s", m.frames,
            (double)(mono_ns() - start) / 1e9);
    for (size_t i = 0; i < agv_can_msg_count() && i < 32u; i++) {
        if (m.per_msg[i] != 0u) {
            fprintf(stderr, ", %s %lu", agv_can_msg_at(i)->name, m.per_msg[i]);
        }
    }
    fprintf(stderr, "%s\n", b.n_events != 0u ? ", bus error events seen" : "");
    socketcan_close(b.fd);
    return e;
}

/* ---- drive ---------------------------------------------------------------------------- */

typedef struct {
    const sim_scenario_t *scn;
    uint8_t node;
    unsigned hb_count;
    uint8_t hb_state;
    uint16_t hb_faults;
    uint16_t hb_warnings;
    bool ever_enabled;
    bool fault;
    bool have_odom;
    agv_msg_odom_pose_t odom;
    double max_speed;
    const char *abort_reason;
} drive_t;

static int on_drive_frame(void *ctx, const agv_can_frame_t *f, uint64_t ts)
{
    drive_t *dr = ctx;
    (void)ts;
    agv_msg_code_t code;
    uint8_t node;
    if (agv_can_parse_id(f->id, &node, &code) != 0 || node != dr->node) {
        return 0;
    }
    if (code == AGV_MSG_HEARTBEAT) {
        agv_msg_heartbeat_t h;
        if (agv_decode_heartbeat(f, &h) == 0) {
            dr->hb_count++;
            dr->hb_state = (uint8_t)h.state;
            dr->hb_faults = h.faults;
            dr->hb_warnings = h.warnings;
            if (h.state == AGV_CAN_STATE_ENABLED) {
                dr->ever_enabled = true;
            } else if (h.state == AGV_CAN_STATE_FAULT) {
                dr->fault = true;
            }
        }
    } else if (code == AGV_MSG_ODOM_POSE) {
        if (agv_decode_odom_pose(f, &dr->odom) == 0) {
            dr->have_odom = true;
        }
    }
    return 0;
}

static int make_drive_twist(void *ctx, bus_t *b, double t_s, bool stop, agv_can_frame_t *f)
{
    drive_t *dr = ctx;
    if (!stop && dr->fault) {
        dr->abort_reason = "the controller reported FAULT";
        return 1;
    }
    if (!stop && dr->hb_count > 0u && !dr->ever_enabled && t_s >= DRIVE_ENABLE_WAIT_S) {
        dr->abort_reason = "the controller did not enable within 1 s";
        return 1;
    }
    double vx = 0.0;
    double vy = 0.0;
    double wz = 0.0;
    bool world = false;
    sim_scenario_twist(dr->scn, t_s, &vx, &vy, &wz, &world);
    if (stop) {
        vx = vy = wz = 0.0;
    }
    const double sp = hypot(vx, vy);
    dr->max_speed = sp > dr->max_speed ? sp : dr->max_speed;
    return make_twist(b, vx, vy, wz, world, f);
}

static void print_fault_names(uint16_t faults)
{
    static const struct {
        uint16_t bit;
        const char *name;
    } k_faults[] = {
        { AGV_FAULT_ESTOP_CMD, "estop_cmd" },       { AGV_FAULT_ESTOP_INPUT, "estop_input" },
        { AGV_FAULT_CMD_TIMEOUT, "cmd_timeout" },   { AGV_FAULT_UNDERVOLTAGE, "undervoltage" },
        { AGV_FAULT_OVERVOLTAGE, "overvoltage" },   { AGV_FAULT_OVERCURRENT, "overcurrent" },
        { AGV_FAULT_STALL, "stall" },               { AGV_FAULT_SENSOR, "sensor" },
        { AGV_FAULT_TICK, "tick" },                 { AGV_FAULT_CAN_INIT, "can_init" },
        { AGV_FAULT_CONFIG, "config" },
    };
    for (size_t i = 0; i < sizeof k_faults / sizeof k_faults[0]; i++) {
        if ((faults & k_faults[i].bit) != 0u) {
            printf(" %s", k_faults[i].name);
        }
    }
}

static int cmd_drive(const opts_t *o)
{
    int e = check_cmd(o, O_RATE, 1, 1, "drive SCENARIO [--rate HZ]");
    if (e != EX_OK) {
        return e;
    }
    sim_scenario_t scn;
    char why[160];
    if (sim_scenario_parse_ex(o->pos[0], &scn, why, sizeof why) != 0) {
        errmsg("drive: bad scenario '%s': %s", o->pos[0], why);
        return EX_USAGE;
    }
    const double rate = (o->given & O_RATE) != 0u ? o->rate_hz : DEFAULT_RATE_HZ;
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    if ((e = bus_filter_node(&b, false)) != EX_OK) {
        socketcan_close(b.fd);
        return e;
    }
    install_signals();
    drive_t dr = { .scn = &scn, .node = b.node };
    char desc[160];
    sim_scenario_describe(&scn, desc, sizeof desc);
    printf("drive %s: node %u on %s, %g Hz, %.2f s\n", desc, b.node, b.iface, rate,
           sim_scenario_duration(&scn));
    fflush(stdout);

    stream_stats_t st;
    memset(&st, 0, sizeof st);
    e = send_mode(&b, AGV_CAN_MODE_ENABLE, "MODE_CMD enable");
    if (e == EX_OK) {
        const uint64_t settle = mono_ns() + DRIVE_SETTLE_MS * 1000000ull;
        while (e == EX_OK && !g_stop && mono_ns() < settle) {
            e = bus_pump(&b, 1 + (int)((settle - mono_ns()) / 1000000ull), on_drive_frame, &dr);
        }
        if (g_stop) {
            e = EX_INTR;
        }
    }
    if (e == EX_OK) {
        e = stream(&b, rate, sim_scenario_duration(&scn), make_drive_twist, &dr, on_drive_frame,
                   &dr, "TWIST_CMD", &st);
    }
    /* always try to leave the controller disabled */
    const int d = b.bus_off ? EX_BUS : send_mode(&b, AGV_CAN_MODE_DISABLE, "MODE_CMD disable");
    if (e == EX_OK) {
        e = d;
    }
    (void)bus_pump(&b, 0, on_drive_frame, &dr);

    sim_scenario_sample_t ref;
    sim_scenario_sample(&scn, sim_scenario_duration(&scn), &ref);
    printf("  sent %u TWIST_CMD (%s frame, zero twist last) in %.2f s, max send lateness "
           "%.1f ms, %u queue-full retries; then MODE disable%s\n",
           st.frames, scn.kind == SIM_SCENARIO_TURNING || scn.step_world ? "world" : "body",
           st.elapsed_s, st.max_late_ms, b.send_retries, d == EX_OK ? "" : " FAILED");
    printf("  commanded: max speed %.3f m/s; reference end pose x=%.4f m y=%.4f m "
           "theta=%.4f rad\n", dr.max_speed, ref.x_m, ref.y_m, ref.theta_rad);
    if (dr.hb_count == 0u) {
        printf("  controller: no HEARTBEAT from node %u seen (is it running?)\n", b.node);
    } else {
        printf("  controller: %u heartbeats, last state %s, faults 0x%04X", dr.hb_count,
               NAME_OF(k_state_names, dr.hb_state), dr.hb_faults);
        print_fault_names(dr.hb_faults);
        printf(", warnings 0x%04X\n", dr.hb_warnings);
    }
    if (dr.have_odom) {
        printf("  odometry end pose: x=%.4f m y=%.4f m theta=%.4f rad\n", (double)dr.odom.x_m,
               (double)dr.odom.y_m, (double)dr.odom.theta_rad);
    }
    if (st.aborted) {
        errmsg("drive aborted: %s", dr.abort_reason != NULL ? dr.abort_reason : "?");
    } else if (e == EX_INTR) {
        errmsg("drive interrupted; zero twist and MODE disable sent");
    }
    socketcan_close(b.fd);
    return e;
}

/* ---- send-raw -------------------------------------------------------------------------- */

static int hexval(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    if (c >= 'A' && c <= 'F') {
        return c - 'A' + 10;
    }
    return -1;
}

static bool parse_raw_frame(const char *s, agv_can_frame_t *f)
{
    memset(f, 0, sizeof *f);
    const char *hash = strchr(s, '#');
    if (hash == NULL || hash == s || hash - s > 3) {
        return false;
    }
    unsigned id = 0u;
    for (const char *p = s; p < hash; p++) {
        const int h = hexval(*p);
        if (h < 0) {
            return false;
        }
        id = id * 16u + (unsigned)h;
    }
    if (id > 0x7FFu) {
        return false;
    }
    f->id = (uint16_t)id;
    const char *p = hash + 1;
    while (*p != '\0') {
        if (*p == '.') {
            p++;
            continue;
        }
        const int hi = hexval(p[0]);
        const int lo = hi >= 0 ? hexval(p[1]) : -1;
        if (lo < 0 || f->dlc >= 8u) {
            return false;
        }
        f->data[f->dlc++] = (uint8_t)(hi * 16 + lo);
        p += 2;
    }
    return true;
}

static int cmd_send_raw(const opts_t *o)
{
    int e = check_cmd(o, 0u, 1, 1, "send-raw ID#HEX");
    if (e != EX_OK) {
        return e;
    }
    agv_can_frame_t f;
    if (!parse_raw_frame(o->pos[0], &f)) {
        errmsg("send-raw: '%s' is not ID#HEX (3 hex digits <= 7FF, '#', 0..8 bytes as hex "
               "pairs, '.' allowed between them; e.g. 0F1#F401000000000000)", o->pos[0]);
        return EX_USAGE;
    }
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    bus_filter_none(&b);
    if ((e = bus_send(&b, &f, "the raw frame")) == EX_OK) {
        e = bus_pump(&b, 5, NULL, NULL);
    }
    if (e == EX_OK) {
        printf("sent %03X#", f.id);
        for (uint8_t i = 0; i < f.dlc; i++) {
            printf("%02X", f.data[i]);
        }
        putchar('\n');
    }
    socketcan_close(b.fd);
    return e;
}

/* ---- main ------------------------------------------------------------------------------ */

int main(int argc, char **argv)
{
    opts_t o;
    int e = parse_args(argc, argv, &o);
    if (e != EX_OK) {
        return e;
    }
    if (o.cmd == NULL) {
        usage(stderr);
        return EX_USAGE;
    }
    const char *c = o.cmd;
    if (strcmp(c, "enable") == 0) {
        e = cmd_mode(&o, AGV_CAN_MODE_ENABLE);
    } else if (strcmp(c, "disable") == 0) {
        e = cmd_mode(&o, AGV_CAN_MODE_DISABLE);
    } else if (strcmp(c, "estop") == 0) {
        e = cmd_mode(&o, AGV_CAN_MODE_ESTOP);
    } else if (strcmp(c, "clear") == 0) {
        e = cmd_mode(&o, AGV_CAN_MODE_CLEAR_FAULTS);
    } else if (strcmp(c, "twist") == 0) {
        e = cmd_constant(&o, false);
    } else if (strcmp(c, "wheels") == 0) {
        e = cmd_constant(&o, true);
    } else if (strcmp(c, "get") == 0) {
        e = cmd_get_set(&o, false);
    } else if (strcmp(c, "set") == 0) {
        e = cmd_get_set(&o, true);
    } else if (strcmp(c, "save") == 0) {
        e = cmd_store(&o, AGV_CAN_OP_SAVE);
    } else if (strcmp(c, "restore-defaults") == 0) {
        e = cmd_store(&o, AGV_CAN_OP_RESTORE_DEFAULTS);
    } else if (strcmp(c, "params") == 0) {
        e = cmd_params(&o);
    } else if (strcmp(c, "monitor") == 0) {
        e = cmd_monitor(&o);
    } else if (strcmp(c, "drive") == 0) {
        e = cmd_drive(&o);
    } else if (strcmp(c, "send-raw") == 0) {
        e = cmd_send_raw(&o);
    } else {
        errmsg("unknown command '%s' (see agvctl --help)", c);
        e = EX_USAGE;
    }
    fflush(stdout);
    return e;
}
