/*
 * agvctl's private interface: what the command files share.
 *
 *   main.c          the command table, the usage text generated from it, dispatch
 *   args.c          the option table and the command-line parser
 *   util.c          messages, clocks, signals, number formatting, display names
 *   bus.c           the CAN socket: open, pump, send, drain, filters
 *   cmd_mode.c      enable, disable, estop, clear
 *   cmd_motion.c    twist, wheels; the streaming loop drive uses too
 *   cmd_param.c     get, set, save, restore-defaults, params
 *   cmd_monitor.c   monitor (frame lines, CSV)
 *   cmd_drive.c     drive
 *   cmd_rest.c      wait-rest
 *   cmd_raw.c       send-raw
 *   cmd_identify.c  identify
 *   cmd_sdo.c       sdo (CANopen SDO read / write)
 *
 * Only sim_host/board/socketcan.c talks to the kernel; agvctl sees frames.
 * Values decoded from the bus go through sim_host/common/telemetry.h.
 */
#ifndef AGVCTL_H
#define AGVCTL_H

#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "agv/can_frame.h"
#include "agv/can_protocol.h"
#include "agv/status_bits.h"

/* ---- exit codes (also in the usage text) ----------------------------------- */
enum {
    EX_OK = 0,
    EX_REFUSED = 1, /* controller answered with an error / reported a fault */
    EX_USAGE = 2,   /* bad command, option or argument */
    EX_IFACE = 3,   /* the CAN interface cannot be used */
    EX_BUS = 4,     /* bus failure while running: bus-off, tx stuck, interface down */
    EX_TIMEOUT = 5, /* no answer from the controller (wait-rest: still moving) */
    EX_FILE = 6,    /* cannot write the CSV file */
    EX_INTR = 130   /* interrupted (SIGINT/SIGTERM) after the safe stop */
};

/* Defaults and limits; integers so that the usage text can quote them
 * (AGVCTL_STR). */
#define DEFAULT_IFACE    "vcan0"
#define DEFAULT_RATE_HZ  50
#define MAX_RATE_HZ      1000
#define MAX_DURATION_S   3600
#define GET_TIMEOUT_MS   200   /* get, set */
#define STORE_TIMEOUT_MS 1000  /* save, restore-defaults write flash */
#define REST_TIMEOUT_MS  10000 /* wait-rest */
#define REST_HOLD_MS     100   /* wait-rest: still for this long */
#define REST_W_RAD_S     0.05  /* wait-rest: still = every |w| at or below this */
#define IDENT_TIMEOUT_MS 15000 /* identify: the whole run */
#define IDENT_KEEPALIVE_MS 40  /* identify: MODE identify repeated this often */

#define AGVCTL_STR_(x) #x
#define AGVCTL_STR(x)  AGVCTL_STR_(x)

/* ---- command line (args.c) ------------------------------------------------- */

/* Options a command may take (bits of opts_t.given). The global options
 * (--iface, --node, --counter) have no bit: every command takes them. */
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

/* parse_args result besides EX_OK / EX_USAGE: -h or --help was given. */
#define ARGS_HELP (-1)

int parse_args(int argc, char **argv, opts_t *o);

/* Every option given must be in `allowed`; npos_min..npos_max positionals.
 * Messages name the command's synopsis. Returns EX_OK or EX_USAGE. */
int check_cmd(const opts_t *o, unsigned allowed, int npos_min, int npos_max,
              const char *synopsis);

/* Appends " [--name METAVAR]" for every option in `allowed` (option-table
 * order) to buf. */
void append_option_synopsis(unsigned allowed, char *buf, size_t n);

/* The option lines of the usage text. */
void print_option_help(FILE *out);

bool parse_double(const char *s, double *out);
bool parse_finite(const char *s, double *out);
bool parse_long(const char *s, long lo, long hi, long *out);

/* ---- commands (main.c) ------------------------------------------------------ */

typedef struct agvctl_cmd agvctl_cmd_t;
typedef int (*cmd_fn)(const opts_t *o, const agvctl_cmd_t *c);

struct agvctl_cmd {
    const char *name;
    cmd_fn run;
    int arg;            /* for the handler: mode, parameter op, ... */
    unsigned options;   /* O_* it takes */
    int npos_min, npos_max;
    const char *args;   /* positional arguments in the synopsis ("VX VY WZ") */
    const char *help;   /* one line; may contain one %g for help_value */
    double (*help_value)(void);
    const char *details; /* further lines of help, '\n'-separated, or NULL */
};

/* check_cmd against c's table entry. */
int check_cmd_entry(const opts_t *o, const agvctl_cmd_t *c);
/* "name ARGS [--opt X]..." of a command. */
void cmd_synopsis(const agvctl_cmd_t *c, char *buf, size_t n);

/* Handlers (cmd_*.c). */
int cmd_mode(const opts_t *o, const agvctl_cmd_t *c);
int cmd_twist(const opts_t *o, const agvctl_cmd_t *c);
int cmd_wheels(const opts_t *o, const agvctl_cmd_t *c);
int cmd_get(const opts_t *o, const agvctl_cmd_t *c);
int cmd_set(const opts_t *o, const agvctl_cmd_t *c);
int cmd_store(const opts_t *o, const agvctl_cmd_t *c);
int cmd_params(const opts_t *o, const agvctl_cmd_t *c);
int cmd_monitor(const opts_t *o, const agvctl_cmd_t *c);
int cmd_drive(const opts_t *o, const agvctl_cmd_t *c);
int cmd_wait_rest(const opts_t *o, const agvctl_cmd_t *c);
int cmd_send_raw(const opts_t *o, const agvctl_cmd_t *c);
int cmd_identify(const opts_t *o, const agvctl_cmd_t *c);

int cmd_sdo(const opts_t *o, const agvctl_cmd_t *c);

/* For the help text: |value| limits of TWIST_CMD vx and WHEEL_CMD w1 from
 * the message tables (cmd_motion.c); wait-rest's |w| threshold (cmd_rest.c). */
double twist_cmd_limit(void);
double wheel_cmd_limit(void);
double rest_w_limit(void);

/* ---- util.c ------------------------------------------------------------------ */

extern volatile sig_atomic_t g_stop; /* set by SIGINT/SIGTERM after install_signals */

void install_signals(void);
void errmsg(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
uint64_t mono_ns(void);
uint64_t real_ns(void);
void sleep_until_mono(uint64_t t_ns);

/* Shortest %g that reads back as the same float. */
void format_float(float v, char *buf, size_t n);

/* Display names of the enumerations agvctl prints. Status fields come from
 * agv/status_bits.h, lower-cased ("enabled", "estop_cmd"); the bus state in
 * agvctl's short form ("active", "passive", "bus-off"). "?" when unknown. */
const char *state_name(unsigned state, char *buf, size_t n);
const char *status_bit_name(agv_status_field_t field, unsigned bit, char *buf, size_t n);
const char *bus_state_name(unsigned bus_state, char *buf, size_t n);
/* Protocol enumerations that have no table in the core. */
const char *mode_name(unsigned mode);
const char *param_op_name(unsigned op);
const char *param_status_name(unsigned status);
const char *twist_frame_name(unsigned frame);

/* ---- bus.c ------------------------------------------------------------------- */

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

/* Called for each received data frame; a non-zero return stops bus_pump
 * and becomes its result. t_real_ns: kernel receive time (CLOCK_REALTIME). */
typedef int (*rx_fn)(void *ctx, const agv_can_frame_t *f, uint64_t t_real_ns);

/* Opens o->iface for node o->node; alive counters start at o->counter_start
 * or the clock. Returns EX_OK or EX_IFACE (message printed). */
int bus_open(bus_t *b, const opts_t *o);
void bus_close(bus_t *b);
/* Waits up to timeout_ms for the bus, then handles every pending frame
 * (bounded). Returns EX_OK (also when interrupted: look at g_stop), EX_BUS,
 * or the first non-zero value of the callback. */
int bus_pump(bus_t *b, int timeout_ms, rx_fn cb, void *ctx);
/* Sends, retrying a full transmit queue for a while. EX_OK or EX_BUS. */
int bus_send(bus_t *b, const agv_can_frame_t *f, const char *what);
/* Drops what the socket queued under the previous filters. */
int bus_drain(bus_t *b);
/* No data frames: only error events reach the socket. */
void bus_filter_none(bus_t *b);
/* Protocol frames of the node (any code), or of every node. */
int bus_filter_node(bus_t *b, bool all_nodes);
/* Exactly one id. */
int bus_filter_id(bus_t *b, uint16_t id);

/* ---- frames and streaming (cmd_mode.c, cmd_motion.c) ------------------------- */

int make_mode(bus_t *b, agv_can_mode_t mode, agv_can_frame_t *f);
/* MODE identify for the wheels in `motors` (bit i = wheel i+1, 0 = all). */
int make_identify(bus_t *b, uint8_t motors, agv_can_frame_t *f);
int param_read(bus_t *b, const char *name, float *value);
int send_mode(bus_t *b, agv_can_mode_t mode, const char *what);
int make_twist(bus_t *b, double vx, double vy, double wz, bool world, agv_can_frame_t *f);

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
int stream(bus_t *b, double rate_hz, double duration_s, make_fn make, void *ctx, rx_fn rx,
           void *rx_ctx, const char *what, stream_stats_t *st);

#endif /* AGVCTL_H */
