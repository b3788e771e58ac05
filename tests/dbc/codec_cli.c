/*
 * Host command-line front end of the C codec, for the DBC agreement test and
 * for people at a terminal. Everything it knows about the protocol comes
 * from the core library's tables and codec (nothing is restated here).
 *
 *   codec_cli list                        every message and signal
 *   codec_cli facts                       the status tables (agv/status_bits.h) as
 *                                         JSON: fault, warning and limited_by bits,
 *                                         controller and bus states
 *   codec_cli encode [node=N] MSG sig=value ...   ->  ID#HEXDATA (cansend form)
 *   codec_cli decode ID#HEXDATA           ->  MSG node=N sig=value ...
 *   codec_cli batch                       one encode/decode command per stdin
 *                                         line, one answer line each
 *
 * Signals left out of an encode are 0. The CRC of E2E messages is always
 * computed (a crc= argument is refused). Saturated signals are named on
 * stderr. Errors print "error <reason>" and exit with status 1.
 */
#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "agv/can_protocol.h"
#include "agv/status_bits.h"

#define MAX_ARGS 24
#define STRUCT_BUF 64

typedef union {
    max_align_t align;
    unsigned char bytes[STRUCT_BUF];
} msg_buf_t;

static const char *errno_name(int e)
{
    switch (e) {
    case -EINVAL: return "EINVAL";
    case -ERANGE: return "ERANGE";
    case -EBADMSG: return "EBADMSG";
    case -ENOMSG: return "ENOMSG";
    default: return "error";
    }
}

static const agv_can_msg_desc_t *find_by_name(const char *name)
{
    for (size_t i = 0; i < agv_can_msg_count(); i++) {
        const agv_can_msg_desc_t *d = agv_can_msg_at(i);
        if (strcmp(d->name, name) == 0) {
            return d;
        }
    }
    return NULL;
}

static const agv_can_signal_t *find_signal(const agv_can_msg_desc_t *d, const char *name)
{
    for (uint8_t i = 0; i < d->n_signals; i++) {
        if (strcmp(d->signals[i].name, name) == 0) {
            return &d->signals[i];
        }
    }
    return NULL;
}

static const char *encoding_name(uint8_t e)
{
    return e == AGV_SIG_SIGNED ? "signed" : (e == AGV_SIG_FLOAT32 ? "float32" : "unsigned");
}

static const char *role_name(uint8_t r)
{
    return r == AGV_SIG_COUNTER ? "counter" : (r == AGV_SIG_CRC ? "crc" : "value");
}

static const char *field_name(uint8_t k)
{
    return k == AGV_FIELD_FLOAT ? "float" : (k == AGV_FIELD_UINT ? "uint" : "none");
}

/* field=<kind><bytes>: what encode accepts for the signal (uint4 up to 2^32-1). */
static void cmd_list(void)
{
    for (size_t i = 0; i < agv_can_msg_count(); i++) {
        const agv_can_msg_desc_t *d = agv_can_msg_at(i);
        printf("MSG %s code=0x%02X id=0x%03X dlc=%u from_host=%d e2e=%d\n", d->name,
               (unsigned)d->code, (unsigned)agv_can_id(AGV_CAN_NODE_DEFAULT, d->code),
               (unsigned)d->dlc, (d->flags & AGV_CAN_MSG_FROM_HOST) != 0u,
               (d->flags & AGV_CAN_MSG_E2E) != 0u);
        for (uint8_t k = 0; k < d->n_signals; k++) {
            const agv_can_signal_t *s = &d->signals[k];
            const double factor = s->raw_per_unit == 0u ? 1.0 : 1.0 / (double)s->raw_per_unit;
            printf("SIG %s %s start=%u len=%u enc=%s factor=%.10g role=%s values=%u field=%s%u "
                   "unit=%s\n",
                   d->name, s->name, (unsigned)s->start_bit, (unsigned)s->length_bit,
                   encoding_name(s->encoding), factor, role_name(s->role),
                   (unsigned)s->n_values, field_name(s->field_kind), (unsigned)s->field_size,
                   s->unit);
        }
    }
}

/* Stores a parsed value into the struct field of signal s. */
static int set_field(unsigned char *buf, const agv_can_signal_t *s, const char *text)
{
    char *end;
    const double v = strtod(text, &end);
    if (end == text || *end != '\0') {
        return -EINVAL;
    }
    if (s->field_kind == AGV_FIELD_FLOAT) {
        const float f = (float)v;
        memcpy(buf + s->field_offset, &f, sizeof f);
        return 0;
    }
    if (s->field_kind != AGV_FIELD_UINT || !(v >= 0.0) || v != floor(v) ||
        v >= ldexp(1.0, 8 * s->field_size)) {
        return -EINVAL; /* not an integer the field can hold */
    }
    const unsigned long u = (unsigned long)v;
    if (s->field_size == 1) {
        const uint8_t x = (uint8_t)u;
        memcpy(buf + s->field_offset, &x, sizeof x);
    } else if (s->field_size == 2) {
        const uint16_t x = (uint16_t)u;
        memcpy(buf + s->field_offset, &x, sizeof x);
    } else {
        const uint32_t x = (uint32_t)u;
        memcpy(buf + s->field_offset, &x, sizeof x);
    }
    return 0;
}

static unsigned long get_field_uint(const unsigned char *buf, const agv_can_signal_t *s)
{
    if (s->field_size == 1) {
        uint8_t x;
        memcpy(&x, buf + s->field_offset, sizeof x);
        return x;
    }
    if (s->field_size == 2) {
        uint16_t x;
        memcpy(&x, buf + s->field_offset, sizeof x);
        return x;
    }
    uint32_t x;
    memcpy(&x, buf + s->field_offset, sizeof x);
    return x;
}

static int cmd_encode(int argc, char **argv)
{
    uint8_t node = AGV_CAN_NODE_DEFAULT;
    int i = 0;
    if (i < argc && strncmp(argv[i], "node=", 5) == 0) {
        node = (uint8_t)strtoul(argv[i] + 5, NULL, 0);
        i++;
    }
    if (i >= argc) {
        printf("error usage\n");
        return 1;
    }
    const agv_can_msg_desc_t *d = find_by_name(argv[i++]);
    if (d == NULL) {
        printf("error unknown message\n");
        return 1;
    }
    msg_buf_t buf;
    memset(&buf, 0, sizeof buf);
    if (d->struct_size > sizeof buf) {
        printf("error struct too large\n");
        return 1;
    }
    for (; i < argc; i++) {
        char *eq = strchr(argv[i], '=');
        if (eq == NULL) {
            printf("error bad argument %s\n", argv[i]);
            return 1;
        }
        *eq = '\0';
        const agv_can_signal_t *s = find_signal(d, argv[i]);
        if (s == NULL || s->field_kind == AGV_FIELD_NONE || set_field(buf.bytes, s, eq + 1) != 0) {
            printf("error bad signal or value %s=%s\n", argv[i], eq + 1);
            return 1;
        }
    }
    agv_can_frame_t f;
    const int r = agv_can_encode(d, buf.bytes, node, &f);
    if (r < 0) {
        printf("error %s\n", errno_name(r));
        return 1;
    }
    for (uint8_t k = 0; k < d->n_signals; k++) {
        if (((unsigned)r >> k) & 1u) {
            fprintf(stderr, "codec_cli: %s.%s saturated\n", d->name, d->signals[k].name);
        }
    }
    printf("%03X#", (unsigned)f.id);
    for (uint8_t k = 0; k < f.dlc; k++) {
        printf("%02X", f.data[k]);
    }
    printf("\n");
    return 0;
}

static int parse_frame(const char *text, agv_can_frame_t *f)
{
    char *end;
    const unsigned long id = strtoul(text, &end, 16);
    if (end == text || *end != '#' || id > 0x7FFu) {
        return -EINVAL;
    }
    const char *hex = end + 1;
    const size_t n = strlen(hex);
    if (n % 2u != 0u || n > 16u) {
        return -EINVAL;
    }
    memset(f, 0, sizeof *f);
    f->id = (uint16_t)id;
    f->dlc = (uint8_t)(n / 2u);
    for (size_t k = 0; k < f->dlc; k++) {
        char pair[3] = { hex[2 * k], hex[2 * k + 1], '\0' };
        f->data[k] = (uint8_t)strtoul(pair, &end, 16);
        if (*end != '\0') {
            return -EINVAL;
        }
    }
    return 0;
}

static int cmd_decode(const char *text)
{
    agv_can_frame_t f;
    uint8_t node;
    agv_msg_code_t code;
    if (parse_frame(text, &f) != 0) {
        printf("error bad frame text\n");
        return 1;
    }
    if (agv_can_parse_id(f.id, &node, &code) != 0) {
        printf("error not a protocol id\n");
        return 1;
    }
    const agv_can_msg_desc_t *d = agv_can_msg_find(code);
    if (d == NULL) {
        printf("error unknown code\n");
        return 1;
    }
    msg_buf_t buf;
    memset(&buf, 0, sizeof buf);
    const int r = agv_can_decode(d, &f, buf.bytes);
    if (r != 0) {
        printf("error %s\n", errno_name(r));
        return 1;
    }
    printf("%s node=%u", d->name, (unsigned)node);
    for (uint8_t k = 0; k < d->n_signals; k++) {
        const agv_can_signal_t *s = &d->signals[k];
        if (s->field_kind == AGV_FIELD_FLOAT) {
            float v;
            memcpy(&v, buf.bytes + s->field_offset, sizeof v);
            printf(" %s=%.9g", s->name, (double)v);
        } else if (s->field_kind == AGV_FIELD_UINT) {
            printf(" %s=%lu", s->name, get_field_uint(buf.bytes, s));
        } else {
            /* the CRC has no struct field: report the byte as received */
            printf(" %s=%u", s->name, (unsigned)f.data[s->start_bit / 8u]);
        }
    }
    printf("\n");
    return 0;
}

/* A JSON string literal (the texts hold backslashes and backticks). */
static void json_string(const char *s)
{
    putchar('"');
    for (; *s != '\0'; s++) {
        const unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\') {
            printf("\\%c", c);
        } else if (c < 0x20u) {
            printf("\\u%04x", (unsigned)c);
        } else {
            putchar(c);
        }
    }
    putchar('"');
}

/* One table: "key": {"all": mask or "count": n, "entries": [...]}. Bit
 * fields are probed over 32 bits, states over the 8-bit HEARTBEAT field. */
static void facts_table(const char *key, agv_status_field_t field, const char *total_key,
                        unsigned long total, unsigned probe, bool last)
{
    printf("  \"%s\": {\"%s\": %lu, \"entries\": [", key, total_key, total);
    bool first = true;
    for (unsigned i = 0; i < probe; i++) {
        const char *name = agv_status_name(field, i);
        if (name == NULL) {
            continue;
        }
        printf("%s\n    {\"index\": %u, \"name\": ", first ? "" : ",", i);
        json_string(name);
        printf(", \"text\": ");
        json_string(agv_status_text(field, i));
        printf("}");
        first = false;
    }
    printf("\n  ]}%s\n", last ? "" : ",");
}

/* What the program knows about its status bits: the names and texts from
 * agv_status_name/agv_status_text, the masks and counts from the macros
 * (the DBC and doc checks compare them with each other and with the DBC). */
static void cmd_facts(void)
{
    printf("{\n");
    facts_table("faults", AGV_STATUS_FAULT, "all", AGV_FAULT_ALL, 32u, false);
    facts_table("warnings", AGV_STATUS_WARNING, "all", AGV_WARN_ALL, 32u, false);
    facts_table("limited_by", AGV_STATUS_LIMIT, "all", AGV_LIMIT_ALL, 32u, false);
    facts_table("states", AGV_STATUS_STATE, "count", AGV_STATE_COUNT, 256u, false);
    facts_table("bus_states", AGV_STATUS_BUS_STATE, "count", AGV_BUS_STATE_COUNT, 256u, true);
    printf("}\n");
}

static int run(int argc, char **argv);

static int cmd_batch(void)
{
    char line[512];
    int status = 0;
    while (fgets(line, sizeof line, stdin) != NULL) {
        char *args[MAX_ARGS];
        int n = 0;
        for (char *tok = strtok(line, " \t\r\n"); tok != NULL && n < MAX_ARGS;
             tok = strtok(NULL, " \t\r\n")) {
            args[n++] = tok;
        }
        if (n == 0 || strcmp(args[0], "batch") == 0 || strcmp(args[0], "list") == 0 ||
            strcmp(args[0], "facts") == 0) {
            printf("error usage\n");
            status = 1;
            continue;
        }
        status |= run(n, args);
        fflush(stdout);
    }
    return status;
}

static int run(int argc, char **argv)
{
    if (argc >= 1 && strcmp(argv[0], "list") == 0) {
        cmd_list();
        return 0;
    }
    if (argc == 1 && strcmp(argv[0], "facts") == 0) {
        cmd_facts();
        return 0;
    }
    if (argc >= 1 && strcmp(argv[0], "batch") == 0) {
        return cmd_batch();
    }
    if (argc >= 2 && strcmp(argv[0], "encode") == 0) {
        return cmd_encode(argc - 1, argv + 1);
    }
    if (argc == 2 && strcmp(argv[0], "decode") == 0) {
        return cmd_decode(argv[1]);
    }
    printf("error usage: codec_cli list | facts | encode [node=N] MSG sig=value ... | "
           "decode ID#HEX | batch\n");
    return 1;
}

int main(int argc, char **argv)
{
    return run(argc - 1, argv + 1);
}
