/*
 * libFuzzer harness: agvctl's command line (sim_host/agvctl/args.c), under
 * ASan and UBSan.
 *
 * The input, split at NUL bytes, is argv[1..]. When parse_args accepts it,
 * the options must be within the ranges agvctl's help and agvctl.h state
 * (node 0..7, counter 0..15 or from the clock, rate in (0, 1000] Hz,
 * duration in (0, 3600] s, timeout 1..60000 ms, non-empty interface and
 * CSV names, at most MAX_POS arguments, each one a word of argv), and a
 * command line written back from them (--name value for each option, then
 * "--" and the words; written here) must parse to the same options. The
 * number parsers and check_cmd get the same words.
 */
#include <fcntl.h>
#include <math.h>
#include <unistd.h>

#include "agvctl/agvctl.h"
#include "fuzz_util.h"

#define MAX_ARGS 24

static int g_null_fd = -1;
static int g_saved_fd = -1;

/* agvctl's messages go to stderr: keep them out of the fuzzer's log. */
static void quiet(bool on)
{
    fflush(stderr);
    if (g_null_fd < 0) {
        g_null_fd = open("/dev/null", O_WRONLY);
        g_saved_fd = dup(2);
    }
    (void)dup2(on ? g_null_fd : g_saved_fd, 2);
}

static bool is_word(char **argv, int argc, const char *p)
{
    for (int i = 1; i < argc; i++) {
        if (argv[i] == p) {
            return true;
        }
    }
    return false;
}

static void check_opts(const opts_t *o, char **argv, int argc)
{
    const char *bad = NULL;
    if (o->iface == NULL || o->iface[0] == '\0') {
        bad = "iface";
    } else if (o->node > AGV_CAN_NODE_MAX) {
        bad = "node";
    } else if (o->counter_start < -1 || o->counter_start > 15) {
        bad = "counter";
    } else if ((o->given & O_RATE) && !(o->rate_hz > 0.0 && o->rate_hz <= MAX_RATE_HZ)) {
        bad = "rate";
    } else if ((o->given & O_DURATION) &&
               !(o->duration_s > 0.0 && o->duration_s <= MAX_DURATION_S)) {
        bad = "duration";
    } else if ((o->given & O_TIMEOUT) && (o->timeout_ms < 1 || o->timeout_ms > 60000)) {
        bad = "timeout";
    } else if ((o->given & O_CSV) && (o->csv == NULL || o->csv[0] == '\0')) {
        bad = "csv";
    } else if (o->npos < 0 || o->npos > MAX_POS || (o->npos > 0 && o->cmd == NULL)) {
        bad = "positional count";
    } else if (o->cmd != NULL && !is_word(argv, argc, o->cmd)) {
        bad = "command word";
    }
    for (int i = 0; i < o->npos && bad == NULL; i++) {
        if (!is_word(argv, argc, o->pos[i])) {
            bad = "positional word";
        }
    }
    if (bad != NULL) {
        fz_fail(0, "parse_args accepted a line with a bad %s", bad);
    }
}

/* The options back as a command line. */
static int write_back(const opts_t *o, char store[][64], char **argv)
{
    int n = 0;
    argv[n++] = "agvctl";
    argv[n++] = "--iface";
    argv[n++] = (char *)o->iface;
    snprintf(store[0], 64, "%u", o->node);
    argv[n++] = "--node";
    argv[n++] = store[0];
    if (o->counter_start >= 0) {
        snprintf(store[1], 64, "%d", o->counter_start);
        argv[n++] = "--counter";
        argv[n++] = store[1];
    }
    static const struct {
        unsigned bit;
        const char *name;
    } flags[] = {{O_WORLD, "--world"}, {O_FORCE, "--force"}, {O_ALL_NODES, "--all-nodes"},
                 {O_QUIET, "--quiet"}};
    for (size_t k = 0; k < sizeof flags / sizeof flags[0]; k++) {
        if (o->given & flags[k].bit) {
            argv[n++] = (char *)flags[k].name;
        }
    }
    if (o->given & O_RATE) {
        snprintf(store[2], 64, "--rate=%.17g", o->rate_hz);
        argv[n++] = store[2];
    }
    if (o->given & O_DURATION) {
        snprintf(store[3], 64, "--duration=%.17g", o->duration_s);
        argv[n++] = store[3];
    }
    if (o->given & O_TIMEOUT) {
        snprintf(store[4], 64, "%d", o->timeout_ms);
        argv[n++] = "--timeout";
        argv[n++] = store[4];
    }
    if (o->given & O_CSV) {
        argv[n++] = "--csv";
        argv[n++] = (char *)o->csv;
    }
    if (o->cmd != NULL) {
        argv[n++] = "--";
        argv[n++] = (char *)o->cmd;
        for (int i = 0; i < o->npos; i++) {
            argv[n++] = (char *)o->pos[i];
        }
    }
    argv[n] = NULL;
    return n;
}

static bool same(const char *a, const char *b)
{
    return (a == NULL && b == NULL) || (a != NULL && b != NULL && strcmp(a, b) == 0);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static char buf[4096];
    const size_t n = size < sizeof buf - 1u ? size : sizeof buf - 1u;
    memcpy(buf, data, n);
    buf[n] = '\0';
    char *argv[MAX_ARGS + 2];
    int argc = 0;
    argv[argc++] = "agvctl";
    for (size_t i = 0; i <= n && argc < MAX_ARGS + 1;) {
        argv[argc++] = &buf[i];
        i += strlen(&buf[i]) + 1u;
    }
    argv[argc] = NULL;

    quiet(true);
    opts_t o;
    const int rc = parse_args(argc, argv, &o);
    for (int i = 1; i < argc; i++) {
        double d;
        long l;
        if (parse_finite(argv[i], &d) && !isfinite(d)) {
            quiet(false);
            fz_fail(0, "parse_finite('%s') gave %g", argv[i], d);
        }
        if (parse_long(argv[i], -5, 60000, &l) && (l < -5 || l > 60000)) {
            quiet(false);
            fz_fail(0, "parse_long('%s', -5, 60000) gave %ld", argv[i], l);
        }
    }
    if (rc == EX_OK) {
        (void)check_cmd(&o, (unsigned)(data[0 % (size ? size : 1)] & 0xFFu), 0, size % 4u,
                        "synopsis");
        char syn[512] = "cmd";
        append_option_synopsis(~0u, syn, sizeof syn);
    }
    quiet(false);
    if (rc != EX_OK) {
        if (rc != EX_USAGE && rc != ARGS_HELP) {
            fz_fail(0, "parse_args returned %d", rc);
        }
        return 0;
    }
    check_opts(&o, argv, argc);
    char store[5][64];
    char *again[40];
    const int argc2 = write_back(&o, store, again);
    opts_t p;
    quiet(true);
    const int rc2 = parse_args(argc2, again, &p);
    quiet(false);
    if (rc2 != EX_OK) {
        fz_fail(0, "the options written back do not parse (%d)", rc2);
    }
    bool eq = same(p.iface, o.iface) && p.node == o.node && p.counter_start == o.counter_start &&
              p.given == o.given && same(p.cmd, o.cmd) && p.npos == o.npos &&
              (!(o.given & O_RATE) || p.rate_hz == o.rate_hz) &&
              (!(o.given & O_DURATION) || p.duration_s == o.duration_s) &&
              (!(o.given & O_TIMEOUT) || p.timeout_ms == o.timeout_ms) &&
              (!(o.given & O_CSV) || same(p.csv, o.csv));
    for (int i = 0; i < o.npos && eq; i++) {
        eq = same(p.pos[i], o.pos[i]);
    }
    if (!eq) {
        fz_fail(0, "the options written back parse to other options");
    }
    return 0;
}
