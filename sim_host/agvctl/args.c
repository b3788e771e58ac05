/* agvctl: the option table and the command-line parser. */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "agvctl/agvctl.h"

bool parse_double(const char *s, double *out)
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

bool parse_finite(const char *s, double *out)
{
    return parse_double(s, out) && isfinite(*out);
}

bool parse_long(const char *s, long lo, long hi, long *out)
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

/* ---- option setters: check the value, store it; EX_OK or EX_USAGE ---------- */

static int set_iface(opts_t *o, const char *val)
{
    if (*val == '\0') {
        errmsg("--iface needs an interface name");
        return EX_USAGE;
    }
    o->iface = val;
    return EX_OK;
}

static int set_node(opts_t *o, const char *val)
{
    long n;
    if (!parse_long(val, 0, (long)AGV_CAN_NODE_MAX, &n)) {
        errmsg("--node '%s': want an integer 0..%u", val, AGV_CAN_NODE_MAX);
        return EX_USAGE;
    }
    o->node = (uint8_t)n;
    return EX_OK;
}

static int set_counter(opts_t *o, const char *val)
{
    long n;
    if (!parse_long(val, 0, 15, &n)) {
        errmsg("--counter '%s': want an integer 0..15", val);
        return EX_USAGE;
    }
    o->counter_start = (int)n;
    return EX_OK;
}

static int set_rate(opts_t *o, const char *val)
{
    double d;
    if (!parse_finite(val, &d) || !(d > 0.0 && d <= (double)MAX_RATE_HZ)) {
        errmsg("--rate '%s': want a rate in (0, %g] Hz", val, (double)MAX_RATE_HZ);
        return EX_USAGE;
    }
    o->rate_hz = d;
    return EX_OK;
}

static int set_duration(opts_t *o, const char *val)
{
    double d;
    if (!parse_finite(val, &d) || !(d > 0.0 && d <= (double)MAX_DURATION_S)) {
        errmsg("--duration '%s': want seconds in (0, %g]", val, (double)MAX_DURATION_S);
        return EX_USAGE;
    }
    o->duration_s = d;
    return EX_OK;
}

static int set_timeout(opts_t *o, const char *val)
{
    long n;
    if (!parse_long(val, 1, 60000, &n)) {
        errmsg("--timeout '%s': want milliseconds 1..60000", val);
        return EX_USAGE;
    }
    o->timeout_ms = (int)n;
    return EX_OK;
}

static int set_csv(opts_t *o, const char *val)
{
    if (*val == '\0') {
        errmsg("--csv needs a file name");
        return EX_USAGE;
    }
    o->csv = val;
    return EX_OK;
}

/* ---- the option table ---------------------------------------------------------- */

typedef struct {
    const char *name;
    unsigned bit;        /* O_*; 0: global (any command, may repeat: the last wins) */
    const char *metavar; /* NULL: a flag without value */
    int (*set)(opts_t *o, const char *val);
} option_t;

static const option_t k_options[] = {
    { "iface", 0u, "IF", set_iface },
    { "node", 0u, "N", set_node },
    { "counter", 0u, "C", set_counter },
    { "world", O_WORLD, NULL, NULL },
    { "rate", O_RATE, "HZ", set_rate },
    { "duration", O_DURATION, "S", set_duration },
    { "timeout", O_TIMEOUT, "MS", set_timeout },
    { "force", O_FORCE, NULL, NULL },
    { "csv", O_CSV, "FILE", set_csv },
    { "all-nodes", O_ALL_NODES, NULL, NULL },
    { "quiet", O_QUIET, NULL, NULL },
};

#define N_OPTIONS (sizeof k_options / sizeof k_options[0])

void print_option_help(FILE *out)
{
    fprintf(out,
            "Global options (anywhere on the line):\n"
            "  --iface IF     CAN interface (default " DEFAULT_IFACE ")\n"
            "  --node N       controller node id 0..%u (default %u)\n"
            "  --counter C    first alive counter 0..15 of each command type (default:\n"
            "                 derived from the clock, (ms since epoch) & 15)\n"
            "  -h, --help     this text\n",
            AGV_CAN_NODE_MAX, AGV_CAN_NODE_DEFAULT);
}

void append_option_synopsis(unsigned allowed, char *buf, size_t n)
{
    for (size_t k = 0; k < N_OPTIONS; k++) {
        const option_t *op = &k_options[k];
        if (op->bit == 0u || (allowed & op->bit) == 0u) {
            continue;
        }
        const size_t used = strlen(buf);
        if (op->metavar != NULL) {
            snprintf(buf + used, n - used, " [--%s %s]", op->name, op->metavar);
        } else {
            snprintf(buf + used, n - used, " [--%s]", op->name);
        }
    }
}

/* "-0.5" and "-.5" are numbers, not options. */
static bool looks_like_option(const char *a)
{
    if (a[0] != '-' || a[1] == '\0') {
        return false;
    }
    return !(a[1] == '.' || (a[1] >= '0' && a[1] <= '9'));
}

static const option_t *find_option(const char *name, size_t len)
{
    for (size_t k = 0; k < N_OPTIONS; k++) {
        if (strlen(k_options[k].name) == len && strncmp(k_options[k].name, name, len) == 0) {
            return &k_options[k];
        }
    }
    return NULL;
}

/* argv[*i] is "--name" or "--name=value"; a value may be the next word. */
static int parse_option(int argc, char **argv, int *i, opts_t *o)
{
    const char *a = argv[*i];
    if (a[1] != '-') {
        errmsg("unknown option '%s' (options are spelled --name; see --help)", a);
        return EX_USAGE;
    }
    const char *name = a + 2;
    const char *eq = strchr(name, '=');
    const option_t *op = find_option(name, eq != NULL ? (size_t)(eq - name) : strlen(name));
    if (op == NULL) {
        errmsg("unknown option '%s' (see --help)", a);
        return EX_USAGE;
    }
    const char *val = NULL;
    if (op->metavar != NULL) {
        if (eq != NULL) {
            val = eq + 1;
        } else if (*i + 1 < argc) {
            val = argv[++*i];
        } else {
            errmsg("option --%s needs a value", op->name);
            return EX_USAGE;
        }
    } else if (eq != NULL) {
        errmsg("option --%s takes no value", op->name);
        return EX_USAGE;
    }
    if ((o->given & op->bit) != 0u) {
        errmsg("option --%s given twice", op->name);
        return EX_USAGE;
    }
    o->given |= op->bit;
    return op->set != NULL ? op->set(o, val) : EX_OK;
}

static int add_positional(opts_t *o, const char *a)
{
    if (o->cmd == NULL) {
        o->cmd = a;
    } else if (o->npos < MAX_POS) {
        o->pos[o->npos++] = a;
    } else {
        errmsg("too many arguments (at '%s')", a);
        return EX_USAGE;
    }
    return EX_OK;
}

int parse_args(int argc, char **argv, opts_t *o)
{
    memset(o, 0, sizeof *o);
    o->iface = DEFAULT_IFACE;
    o->node = (uint8_t)AGV_CAN_NODE_DEFAULT;
    o->counter_start = -1;
    bool only_pos = false;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        int e;
        if (!only_pos && strcmp(a, "--") == 0) {
            only_pos = true;
            continue;
        }
        if (!only_pos && (strcmp(a, "-h") == 0 || strcmp(a, "--help") == 0)) {
            return ARGS_HELP;
        }
        if (only_pos || !looks_like_option(a)) {
            e = add_positional(o, a);
        } else {
            e = parse_option(argc, argv, &i, o);
        }
        if (e != EX_OK) {
            return e;
        }
    }
    return EX_OK;
}

int check_cmd(const opts_t *o, unsigned allowed, int npos_min, int npos_max,
              const char *synopsis)
{
    const unsigned extra = o->given & ~allowed;
    for (size_t k = 0; k < N_OPTIONS && extra != 0u; k++) {
        if ((extra & k_options[k].bit) != 0u) {
            errmsg("option --%s does not apply to '%s' (usage: %s)", k_options[k].name, o->cmd,
                   synopsis);
            return EX_USAGE;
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
