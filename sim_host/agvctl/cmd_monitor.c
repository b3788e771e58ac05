/* agvctl monitor: decoded frame lines, and a CSV of the latest values
 * (sim_host/common/telemetry.h). */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "agv/params.h"
#include "agvctl/agvctl.h"
#include "common/telemetry.h"

#define CSV_BIN_NS 10000000ull /* CSV rows aggregate 10 ms */
#define MAX_MSGS   32
#define MAX_COLS   128

/* ---- one frame as a line ---------------------------------------------------------- */

/* The physical value of a signal straight from the frame's bits (also for
 * frames the codec refuses, whose bits the line shows anyway). */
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

/* Status bit fields print as hex (names: agvctl drive, agv/status_bits.h). */
static bool is_bitfield(const agv_can_signal_t *s)
{
    return strcmp(s->name, "faults") == 0 || strcmp(s->name, "warnings") == 0 ||
           strcmp(s->name, "limited_by") == 0 || strcmp(s->name, "overdrive") == 0;
}

/* Name of an enumerated value, or NULL. */
static const char *enum_name(const agv_can_msg_desc_t *d, const agv_can_signal_t *s, unsigned v,
                             char *buf, size_t n)
{
    if (strcmp(s->name, "mode") == 0) {
        return mode_name(v);
    }
    if (strcmp(s->name, "state") == 0 && d->code == AGV_MSG_HEARTBEAT) {
        return state_name(v, buf, n);
    }
    if (strcmp(s->name, "op") == 0) {
        return param_op_name(v);
    }
    if (strcmp(s->name, "status") == 0) {
        return param_status_name(v);
    }
    if (strcmp(s->name, "bus_state") == 0) {
        return bus_state_name(v, buf, n);
    }
    if (strcmp(s->name, "frame") == 0 && d->code == AGV_MSG_TWIST_CMD) {
        return twist_frame_name(v);
    }
    return NULL;
}

static void format_integer(const agv_can_msg_desc_t *d, const agv_can_signal_t *s, double v,
                           char *buf, size_t n)
{
    char name[32];
    const char *en = enum_name(d, s, (unsigned)v, name, sizeof name);
    if (en != NULL) {
        snprintf(buf, n, "%s", en);
    } else if (strcmp(s->name, "param") == 0) {
        const agv_param_desc_t *p = agv_param_find((uint16_t)v);
        snprintf(buf, n, "0x%04X(%s)", (unsigned)v, p != NULL ? p->name : "?");
    } else {
        snprintf(buf, n, "%.0f", v);
    }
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
        format_integer(d, s, v, buf, n);
    } else {
        snprintf(buf, n, "%.*f%s", signal_decimals(s), v, s->unit);
    }
}

/* The signals of a frame of message d; true when the codec accepted it. */
static bool print_signals(const agv_can_msg_desc_t *d, const agv_can_frame_t *f)
{
    _Alignas(max_align_t) unsigned char msg[64]; /* any message struct */
    const int r = d->struct_size <= sizeof msg ? agv_can_decode(d, f, msg) : -EINVAL;
    if (r == -EBADMSG) {
        printf(" (bad dlc %u, want %u)", f->dlc, d->dlc);
        return false;
    }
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
        return false;
    }
    return true;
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
        raw = !print_signals(d, f);
    }
    if (raw) {
        printf(" [%u]", f->dlc);
        for (uint8_t i = 0; i < f->dlc && i < 8u; i++) {
            printf(" %02X", f->data[i]);
        }
    }
    putchar('\n');
}

/* ---- the CSV: one column per value signal, cells from the telemetry decoder -------- */

typedef struct {
    uint64_t start_real;
    bool quiet;
    FILE *csv;
    const char *csv_name;
    const agv_can_msg_desc_t *col_msg[MAX_COLS];
    const agv_can_signal_t *col_sig[MAX_COLS];
    int n_cols;
    sim_telemetry_t tlm;
    bool pending;
    uint64_t bin;
    double last_t;
    unsigned long frames;
    unsigned long per_msg[MAX_MSGS];
    int file_error;
} monitor_t;

static void csv_header(monitor_t *m)
{
    fprintf(m->csv, "t_s");
    for (size_t i = 0; i < agv_can_msg_count() && i < MAX_MSGS; i++) {
        const agv_can_msg_desc_t *d = agv_can_msg_at(i);
        for (uint8_t k = 0; k < d->n_signals; k++) {
            if (d->signals[k].role == AGV_SIG_VALUE && m->n_cols < MAX_COLS) {
                m->col_msg[m->n_cols] = d;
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
        double v;
        if (sim_telemetry_signal(&m->tlm, m->col_msg[c], s, &v) != 0) {
            fputc(',', m->csv); /* not seen yet */
        } else if (s->encoding == AGV_SIG_FLOAT32) {
            fprintf(m->csv, ",%.9g", v);
        } else {
            fprintf(m->csv, ",%.*f", signal_decimals(s), v);
        }
    }
    fputc('\n', m->csv);
    if (ferror(m->csv) && m->file_error == 0) {
        m->file_error = errno != 0 ? errno : EIO;
    }
}

/* Counts the frame by message (any node, valid or not); its descriptor or NULL. */
static const agv_can_msg_desc_t *count_frame(monitor_t *m, const agv_can_frame_t *f)
{
    agv_msg_code_t code;
    if (agv_can_parse_id(f->id, NULL, &code) != 0) {
        return NULL;
    }
    for (size_t i = 0; i < agv_can_msg_count() && i < MAX_MSGS; i++) {
        if (agv_can_msg_at(i)->code == code) {
            m->per_msg[i]++;
            return agv_can_msg_at(i);
        }
    }
    return NULL;
}

static int on_monitor_frame(void *ctx, const agv_can_frame_t *f, uint64_t ts)
{
    monitor_t *m = ctx;
    const uint64_t rel = ts > m->start_real ? ts - m->start_real : 0u;
    m->frames++;
    if (!m->quiet) {
        print_frame_line(rel, f);
    }
    const agv_can_msg_desc_t *d = count_frame(m, f);
    if (m->csv == NULL || d == NULL || f->dlc != d->dlc) {
        return 0;
    }
    /* a frame of the next 10 ms bin closes the row of the previous one */
    const uint64_t bin = rel / CSV_BIN_NS;
    if (m->pending && bin != m->bin) {
        csv_row(m);
    }
    (void)sim_telemetry_feed(&m->tlm, f); /* a frame the codec refuses changes no cell */
    m->bin = bin;
    m->last_t = (double)rel / 1e9;
    m->pending = true;
    return 0;
}

/* ---- monitor ---------------------------------------------------------------------------- */

static int open_csv(monitor_t *m, const char *name)
{
    m->csv_name = name;
    m->csv = fopen(name, "w");
    if (m->csv == NULL) {
        errmsg("monitor: cannot write '%s': %s", name, strerror(errno));
        return EX_FILE;
    }
    csv_header(m);
    return EX_OK;
}

/* The last row, then close; EX_FILE when anything failed to reach the file. */
static int close_csv(monitor_t *m, int e)
{
    if (m->csv == NULL) {
        return e;
    }
    if (m->pending) {
        csv_row(m);
    }
    if (fclose(m->csv) != 0 && m->file_error == 0) {
        m->file_error = errno != 0 ? errno : EIO;
    }
    if (m->file_error != 0) {
        errmsg("monitor: writing '%s' failed: %s", m->csv_name, strerror(m->file_error));
        e = e == EX_OK ? EX_FILE : e;
    }
    return e;
}

/* Until --duration or a signal. What the socket holds when a signal stops
 * it (frames the kernel received before) is still recorded. */
static int monitor_loop(bus_t *b, monitor_t *m, bool timed, double duration_s, uint64_t start)
{
    const uint64_t end = start + (uint64_t)llround(duration_s * 1e9);
    int e = EX_OK;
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
        if ((e = bus_pump(b, wait_ms, on_monitor_frame, m)) != EX_OK) {
            return e;
        }
        fflush(stdout);
    }
    if (g_stop) {
        e = bus_pump(b, 0, on_monitor_frame, m);
        fflush(stdout);
    }
    return e;
}

static void print_counts(const monitor_t *m, const bus_t *b, uint64_t start)
{
    fprintf(stderr, "monitor: %lu frames in %.2f s", m->frames,
            (double)(mono_ns() - start) / 1e9);
    for (size_t i = 0; i < agv_can_msg_count() && i < MAX_MSGS; i++) {
        if (m->per_msg[i] != 0u) {
            fprintf(stderr, ", %s %lu", agv_can_msg_at(i)->name, m->per_msg[i]);
        }
    }
    fprintf(stderr, "%s\n", b->n_events != 0u ? ", bus error events seen" : "");
}

int cmd_monitor(const opts_t *o, const agvctl_cmd_t *c)
{
    (void)c; /* its arguments are checked by the dispatcher */
    int e = EX_OK;
    const bool all_nodes = (o->given & O_ALL_NODES) != 0u;
    if ((o->given & O_CSV) != 0u && all_nodes) {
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
    sim_telemetry_init(&m.tlm, b.node);
    if ((e = bus_filter_node(&b, all_nodes)) != EX_OK ||
        (o->csv != NULL && (e = open_csv(&m, o->csv)) != EX_OK)) {
        bus_close(&b);
        return e;
    }
    install_signals();
    m.start_real = real_ns();
    const uint64_t start = mono_ns();
    e = monitor_loop(&b, &m, (o->given & O_DURATION) != 0u, o->duration_s, start);
    e = close_csv(&m, e);
    print_counts(&m, &b, start);
    bus_close(&b);
    return e;
}
