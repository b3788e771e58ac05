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
 * This file: the command table (name, handler, options, arguments, help),
 * the usage text generated from it, and the dispatch. agvctl.h lists the
 * other files.
 */
#include <string.h>

#include "agvctl/agvctl.h"

#define R AGVCTL_STR /* quote a default in the help text */

static const agvctl_cmd_t k_commands[] = {
    { "enable", cmd_mode, AGV_CAN_MODE_ENABLE, 0u, 0, 0, NULL,
      "MODE_CMD enable (sent once)", NULL, NULL },
    { "disable", cmd_mode, AGV_CAN_MODE_DISABLE, 0u, 0, 0, NULL,
      "MODE_CMD disable (sent once)", NULL, NULL },
    { "estop", cmd_mode, AGV_CAN_MODE_ESTOP, 0u, 0, 0, NULL,
      "MODE_CMD estop (sent once)", NULL, NULL },
    { "clear", cmd_mode, AGV_CAN_MODE_CLEAR_FAULTS, 0u, 0, 0, NULL,
      "MODE_CMD clear_faults (sent once)", NULL, NULL },
    { "twist", cmd_twist, 0, O_WORLD | O_RATE | O_DURATION, 3, 3, "VX VY WZ",
      "TWIST_CMD vx, vy [m/s], wz [rad/s], each |value| <= %g", twist_cmd_limit,
      "body frame, or world frame (field-oriented) with --world.\n"
      "Once, or at HZ (default " R(DEFAULT_RATE_HZ) ") for S seconds (--rate alone: until\n"
      "Ctrl-C), then one zero twist" },
    { "wheels", cmd_wheels, 0, O_RATE | O_DURATION, 4, 4, "W1 W2 W3 W4",
      "WHEEL_CMD wheel speeds [rad/s], each |w| <= %g; like twist", wheel_cmd_limit, NULL },
    { "get", cmd_get, 0, O_TIMEOUT, 1, 1, "PARAM",
      "read a parameter (name or id, e.g. cmd_timeout_ms or 0x0705)", NULL,
      "waits MS (default " R(GET_TIMEOUT_MS) ") for PARAM_RSP; prints 'name = value unit'" },
    { "set", cmd_set, 0, O_TIMEOUT | O_FORCE, 2, 2, "PARAM VALUE",
      "write a parameter; VALUE is checked against the table's range", NULL,
      "first unless --force (which also allows nan)" },
    { "save", cmd_store, AGV_CAN_OP_SAVE, O_TIMEOUT, 0, 0, NULL,
      "store the parameters in flash (default timeout " R(STORE_TIMEOUT_MS) " ms)", NULL, NULL },
    { "restore-defaults", cmd_store, AGV_CAN_OP_RESTORE_DEFAULTS, O_TIMEOUT, 0, 0, NULL,
      "restore the defaults (default timeout " R(STORE_TIMEOUT_MS) " ms)", NULL, NULL },
    { "params", cmd_params, 0, 0u, 0, 0, NULL,
      "list the parameter table; needs no bus", NULL,
      "(id, name, unit, range, default, live flag)" },
    { "monitor", cmd_monitor, 0, O_DURATION | O_CSV | O_ALL_NODES | O_QUIET, 0, 0, NULL,
      "print the node's decoded protocol frames until S s or Ctrl-C", NULL,
      "(all nodes with --all-nodes). --csv writes a column t_s (s\n"
      "since start) and one column MSG.signal per signal of the\n"
      "protocol (DBC units); one row per 10 ms interval in which\n"
      "frames arrived, t_s = arrival of the last frame in it, each\n"
      "cell the latest value of its signal (held; empty until first\n"
      "seen). --quiet: no frame lines" },
    { "drive", cmd_drive, 0, O_RATE, 1, 1, "SCENARIO",
      "MODE enable, then the scenario's TWIST_CMD at HZ (default " R(DEFAULT_RATE_HZ) ")", NULL,
      "for its duration, then zero twist and MODE disable; prints a\n"
      "summary. Aborts (zero twist, disable) if the controller\n"
      "reports FAULT or does not enable within 1 s. SCENARIO:\n"
      "  turning[:left|right,fixed|follow,v0=M_S,angle=DEG,duration=S]\n"
      "  step[:vx=,vy=,wz=,t0=,duration=,world|body]\n"
      "e.g. turning  turning:right,follow  step:vx=0.3,t0=0.5" },
    { "wait-rest", cmd_wait_rest, 0, O_TIMEOUT, 0, 0, NULL,
      "wait until WHEEL_SPEED shows every |w| <= %g rad/s", rest_w_limit,
      "for " R(REST_HOLD_MS) " ms (after drive, the disabled base coasts to\n"
      "rest); gives up after MS (default " R(REST_TIMEOUT_MS) ") with exit status 5" },
    { "identify", cmd_identify, 0, O_TIMEOUT, 0, 1, "[WHEELS]",
      "identify the motors (WHEELS e.g. 13, default 1234): wheels off the ground!", NULL,
      "MODE identify, kept alive every " R(IDENT_KEEPALIVE_MS) " ms until the controller is\n"
      "done (about 2.2 s), then MODE disable; prints per value the old\n"
      "parameter, each wheel's identified value with its quality and the\n"
      "new live value (not stored: 'agvctl save'). Gives up after MS\n"
      "(default " R(IDENT_TIMEOUT_MS) "); exit 1 if the run was aborted or a wheel\n"
      "reported a fault" },
    { "sdo", cmd_sdo, 0, O_TIMEOUT, 4, 5, "read|write NODE INDEX SUB [VALUE]",
      "CANopen SDO upload / download (NODE is the CANopen node-id)", NULL,
      "e.g. 'sdo read 0x21 0x6041 0', 'sdo write 0x21 0x1017 0 100'.\n"
      "Prints '0xIIII.SS = value' or the abort code and its meaning\n"
      "(exit 1); waits MS (default " R(GET_TIMEOUT_MS) ") per answer. Vehicle node\n"
      "canopen_node_id (0x20), drives W1..W4 at +1..+4 (docs/canopen.md)" },
    { "send-raw", cmd_send_raw, 0, 0u, 1, 1, "ID#HEX",
      "send one frame verbatim (e.g. 0F1#F401000000000000)", NULL,
      "- no counter, no CRC: for fault tests" },
};

#undef R

#define N_COMMANDS (sizeof k_commands / sizeof k_commands[0])

void cmd_synopsis(const agvctl_cmd_t *c, char *buf, size_t n)
{
    snprintf(buf, n, "%s%s%s", c->name, c->args != NULL ? " " : "",
             c->args != NULL ? c->args : "");
    append_option_synopsis(c->options, buf, n);
}

int check_cmd_entry(const opts_t *o, const agvctl_cmd_t *c)
{
    char syn[160];
    cmd_synopsis(c, syn, sizeof syn);
    return check_cmd(o, c->options, c->npos_min, c->npos_max, syn);
}

/* Each line of text, indented to the help column. */
static void print_indented(FILE *out, const char *text)
{
    while (text != NULL && *text != '\0') {
        const char *nl = strchr(text, '\n');
        const int len = nl != NULL ? (int)(nl - text) : (int)strlen(text);
        fprintf(out, "%17s%.*s\n", "", len, text);
        text = nl != NULL ? nl + 1 : NULL;
    }
}

static void print_command_help(FILE *out, const agvctl_cmd_t *c)
{
    char syn[160];
    cmd_synopsis(c, syn, sizeof syn);
    char help[160];
    if (c->help_value != NULL) {
        snprintf(help, sizeof help, c->help, c->help_value());
    } else {
        snprintf(help, sizeof help, "%s", c->help);
    }
    if (strlen(syn) <= 14u) {
        fprintf(out, "  %-14s %s\n", syn, help);
    } else {
        fprintf(out, "  %s\n", syn);
        print_indented(out, help);
    }
    print_indented(out, c->details);
}

static void usage(FILE *out)
{
    fprintf(out, "usage: agvctl [--iface IF] [--node N] [--counter C] COMMAND [ARGS] [OPTIONS]\n"
                 "\n"
                 "Talks CAN protocol v1 to the wheel controller over SocketCAN.\n"
                 "\n");
    print_option_help(out);
    fprintf(out, "\nCommands:\n");
    for (size_t i = 0; i < N_COMMANDS; i++) {
        print_command_help(out, &k_commands[i]);
    }
    fprintf(out,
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
"  5    timeout: no answer from the controller (wait-rest: not at rest in time)\n"
"  6    cannot write the CSV file\n"
"  130  interrupted by SIGINT/SIGTERM (after sending zero twist / disable)\n");
}

static const agvctl_cmd_t *find_command(const char *name)
{
    for (size_t i = 0; i < N_COMMANDS; i++) {
        if (strcmp(k_commands[i].name, name) == 0) {
            return &k_commands[i];
        }
    }
    return NULL;
}

int main(int argc, char **argv)
{
    opts_t o;
    int e = parse_args(argc, argv, &o);
    if (e == ARGS_HELP) {
        usage(stdout);
        return EX_OK;
    }
    if (e != EX_OK) {
        return e;
    }
    if (o.cmd == NULL) {
        usage(stderr);
        return EX_USAGE;
    }
    const agvctl_cmd_t *c = find_command(o.cmd);
    if (c == NULL) {
        errmsg("unknown command '%s' (see agvctl --help)", o.cmd);
        e = EX_USAGE;
    } else if ((e = check_cmd_entry(&o, c)) == EX_OK) {
        e = c->run(&o, c); /* arguments and options already checked against c */
    }
    fflush(stdout);
    return e;
}
