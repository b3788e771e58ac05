/* agvctl get | set | save | restore-defaults | params: the parameter service. */
#include <math.h>
#include <string.h>

#include "agv/params.h"
#include "agvctl/agvctl.h"

static bool param_is_integer(const agv_param_desc_t *d)
{
    return d != NULL && d->type != AGV_PT_F32;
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

/* ---- one request, one answer ------------------------------------------------------ */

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

/* Pumps the bus until w->got or timeout_ms. */
static int wait_param_rsp(bus_t *b, param_wait_t *w, int timeout_ms)
{
    const uint64_t deadline = mono_ns() + (uint64_t)timeout_ms * 1000000ull;
    while (!w->got) {
        const uint64_t now = mono_ns();
        if (now >= deadline || g_stop) {
            break;
        }
        const int left_ms = (int)((deadline - now + 999999ull) / 1000000ull);
        const int e = bus_pump(b, left_ms, on_param_rsp, w);
        if (e != EX_OK) {
            return e;
        }
    }
    return EX_OK;
}

/* Sends PARAM_REQ and waits for the matching PARAM_RSP. */
static int param_transaction(bus_t *b, agv_can_param_op_t op, uint16_t param, float value,
                             int timeout_ms, const char *what, agv_msg_param_t *rsp)
{
    const uint16_t rsp_id = agv_can_id(b->node, AGV_MSG_PARAM_RSP);
    /* filter before sending: the answer cannot be missed; anything queued
     * before is older than the request and dropped */
    int e = bus_filter_id(b, rsp_id);
    if (e != EX_OK) {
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
    if ((e = wait_param_rsp(b, &w, timeout_ms)) != EX_OK) {
        return e;
    }
    if (!w.got) {
        errmsg("%s: no PARAM_RSP from node %u on %s within %d ms (is the controller running, "
               "on this bus, with node id %u?)", what, b->node, b->iface, timeout_ms, b->node);
        return EX_TIMEOUT;
    }
    *rsp = w.rsp;
    if (w.rsp.status != AGV_CAN_PST_OK) {
        errmsg("%s: node %u refused: status %u (%s)", what, b->node, (unsigned)w.rsp.status,
               param_status_name((unsigned)w.rsp.status));
        return EX_REFUSED;
    }
    return EX_OK;
}

/* A read by name for other commands (identify); 0 and *value, else an EX_ code. */
int param_read(bus_t *b, const char *name, float *value)
{
    const agv_param_desc_t *d = agv_param_find_name(name);
    if (d == NULL) {
        errmsg("internal: no parameter %s", name);
        return EX_USAGE;
    }
    agv_msg_param_t rsp;
    const int e = param_transaction(b, AGV_CAN_OP_READ, d->id, 0.0f, GET_TIMEOUT_MS, name, &rsp);
    if (e == EX_OK) {
        *value = rsp.value;
    }
    return e;
}

/* ---- get, set ------------------------------------------------------------------------ */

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

/* set's VALUE: a number, within the table's range unless --force. */
static int parse_set_value(const opts_t *o, const agv_param_desc_t *d, float *value)
{
    double v;
    const bool force = (o->given & O_FORCE) != 0u;
    if (!parse_double(o->pos[1], &v) || (!force && !isfinite(v))) {
        errmsg("set %s: '%s' is not a finite number", o->pos[0], o->pos[1]);
        return EX_USAGE;
    }
    *value = (float)v;
    if (d != NULL && !force) {
        if (!(*value >= d->min && *value <= d->max)) {
            errmsg("set %s: %s is outside the range [%g, %g] %s (--force sends it anyway)",
                   d->name, o->pos[1], (double)d->min, (double)d->max, d->unit);
            return EX_USAGE;
        }
        if (param_is_integer(d) && *value != floorf(*value)) {
            errmsg("set %s: %s must be an integer (--force sends it anyway)", d->name,
                   o->pos[1]);
            return EX_USAGE;
        }
    }
    return EX_OK;
}

static int cmd_get_set(const opts_t *o, bool set)
{
    int e = EX_OK;
    uint16_t id;
    const agv_param_desc_t *d;
    if ((e = resolve_param(o->pos[0], &id, &d)) != EX_OK) {
        return e;
    }
    float value = 0.0f;
    if (set && (e = parse_set_value(o, d, &value)) != EX_OK) {
        return e;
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
    bus_close(&b);
    return e;
}

int cmd_get(const opts_t *o, const agvctl_cmd_t *c)
{
    (void)c;
    return cmd_get_set(o, false);
}

int cmd_set(const opts_t *o, const agvctl_cmd_t *c)
{
    (void)c;
    return cmd_get_set(o, true);
}

/* ---- save, restore-defaults (c->arg: the agv_can_param_op_t) ------------------------- */

int cmd_store(const opts_t *o, const agvctl_cmd_t *c)
{
    int e = EX_OK;
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    install_signals();
    agv_msg_param_t rsp;
    e = param_transaction(&b, (agv_can_param_op_t)c->arg, 0u, 0.0f,
                          (o->given & O_TIMEOUT) != 0u ? o->timeout_ms : STORE_TIMEOUT_MS, o->cmd,
                          &rsp);
    if (e == EX_OK) {
        printf("node %u: %s ok\n", b.node, o->cmd);
    }
    bus_close(&b);
    return e;
}

/* ---- params: the table, no bus ----------------------------------------------------------- */

int cmd_params(const opts_t *o, const agvctl_cmd_t *c)
{
    (void)o;
    (void)c;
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
