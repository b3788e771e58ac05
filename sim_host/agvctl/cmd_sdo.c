/*
 * agvctl sdo read|write NODE INDEX SUB [VALUE]: one CANopen SDO transfer
 * (CiA 301) with the node's SDO server, for integrators. Reads are
 * expedited or segmented (strings); writes are expedited, with the size
 * the firmware's dictionary gives the object (agv/canopen_od.h), or 4
 * bytes for an object this agvctl does not know. Prints
 * "0xIIII.SS = VALUE" (hex and decimal, or the string) or the abort code
 * with its meaning (exit status 1).
 */
#include <stdlib.h>
#include <string.h>

#include "agv/canopen_od.h"
#include "agvctl/agvctl.h"

typedef struct {
    uint16_t rsp_id;
    bool got;
    agv_can_frame_t rsp;
} sdo_wait_t;

static int on_sdo(void *ctx, const agv_can_frame_t *f, uint64_t ts)
{
    sdo_wait_t *w = ctx;
    (void)ts;
    if (f->id == w->rsp_id && f->dlc == 8) {
        w->rsp = *f;
        w->got = true;
    }
    return 0;
}

/* Sends the request, waits for the server's answer. */
static int exchange(bus_t *b, uint8_t node, const uint8_t req[8], int timeout_ms,
                    agv_can_frame_t *rsp)
{
    agv_can_frame_t f = {.id = (uint16_t)(0x600u + node), .dlc = 8};
    memcpy(f.data, req, 8);
    int e = bus_send(b, &f, "the SDO request");
    sdo_wait_t w = {.rsp_id = (uint16_t)(0x580u + node)};
    const uint64_t deadline = mono_ns() + (uint64_t)timeout_ms * 1000000ull;
    while (e == EX_OK && !w.got && !g_stop && mono_ns() < deadline) {
        e = bus_pump(b, 10, on_sdo, &w);
    }
    if (e == EX_OK && !w.got) {
        errmsg("sdo: no answer from node 0x%02X within %d ms (is CANopen on, is the node "
               "operational or pre-operational?)", node, timeout_ms);
        return EX_TIMEOUT;
    }
    *rsp = w.rsp;
    return e;
}

static uint32_t le32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static const char *abort_text(uint32_t code)
{
    static const struct {
        uint32_t code;
        const char *text;
    } k[] = {
        {0x05030000u, "toggle bit not alternated"}, {0x05040000u, "SDO protocol timed out"},
        {0x05040001u, "command specifier not valid"}, {0x06010000u, "unsupported access"},
        {0x06010001u, "read of a write-only object"}, {0x06010002u, "write of a read-only object"},
        {0x06020000u, "object does not exist"}, {0x06040041u, "object cannot be mapped"},
        {0x06040042u, "mapped objects exceed the PDO length"},
        {0x06040043u, "general parameter incompatibility"},
        {0x06070010u, "data type / length does not match"}, {0x06070012u, "length too high"},
        {0x06070013u, "length too low"}, {0x06090011u, "sub-index does not exist"},
        {0x06090030u, "invalid value"}, {0x06090031u, "value too high"},
        {0x06090032u, "value too low"}, {0x08000000u, "general error"},
        {0x08000020u, "cannot be stored"}, {0x08000022u, "not in the present device state"},
    };
    for (size_t i = 0; i < sizeof k / sizeof k[0]; i++) {
        if (k[i].code == code) {
            return k[i].text;
        }
    }
    return "?";
}

static int refused(const agv_can_frame_t *r, uint16_t index, uint8_t sub)
{
    const uint32_t code = le32(r->data + 4);
    errmsg("sdo: 0x%04X.%02X: abort 0x%08X (%s)", index, sub, code, abort_text(code));
    return EX_REFUSED;
}

/* The rest of a segmented upload (a string). */
static int upload_segments(bus_t *b, uint8_t node, uint16_t index, uint8_t sub, int timeout_ms)
{
    char text[256];
    size_t len = 0;
    for (uint8_t toggle = 0;; toggle ^= 1u) {
        const uint8_t req[8] = {(uint8_t)(0x60u | toggle << 4)};
        agv_can_frame_t r;
        const int e = exchange(b, node, req, timeout_ms, &r);
        if (e != EX_OK) {
            return e;
        }
        if (r.data[0] == 0x80u) {
            return refused(&r, index, sub);
        }
        const size_t n = 7u - ((r.data[0] >> 1) & 7u);
        if (((r.data[0] >> 4) & 1u) != toggle || len + n >= sizeof text) {
            errmsg("sdo: 0x%04X.%02X: bad segment (toggle or length)", index, sub);
            return EX_REFUSED;
        }
        memcpy(text + len, r.data + 1, n);
        len += n;
        if ((r.data[0] & 1u) != 0u) {
            break;
        }
    }
    text[len] = '\0';
    printf("0x%04X.%02X = \"%s\"\n", index, sub, text);
    return EX_OK;
}

static void print_value(uint16_t index, uint8_t sub, uint32_t v, unsigned bytes)
{
    const int digits = (int)bytes * 2;
    printf("0x%04X.%02X = 0x%0*X (%lu)\n", index, sub, digits, (unsigned)v, (unsigned long)v);
}

static int sdo_read(bus_t *b, uint8_t node, uint16_t index, uint8_t sub, int timeout_ms)
{
    const uint8_t req[8] = {0x40, (uint8_t)index, (uint8_t)(index >> 8), sub};
    agv_can_frame_t r;
    const int e = exchange(b, node, req, timeout_ms, &r);
    if (e != EX_OK) {
        return e;
    }
    if (r.data[0] == 0x80u) {
        return refused(&r, index, sub);
    }
    if ((r.data[0] & 0xE3u) == 0x41u) {
        return upload_segments(b, node, index, sub, timeout_ms);
    }
    const unsigned bytes = (r.data[0] & 1u) != 0u ? 4u - ((r.data[0] >> 2) & 3u) : 4u;
    uint8_t raw[4] = {0, 0, 0, 0};
    memcpy(raw, r.data + 4, bytes);
    print_value(index, sub, le32(raw), bytes);
    return EX_OK;
}

/* The object's size from this agvctl's dictionary (drive or vehicle). */
static uint8_t object_size(uint16_t index, uint8_t sub)
{
    for (int kind = 0; kind < 2; kind++) {
        const int row = agv_co_od_find((agv_co_kind_t)kind, index, sub, NULL, NULL, NULL);
        if (row >= 0) {
            const uint8_t n = agv_co_type_size(agv_co_od_row((agv_co_kind_t)kind, (size_t)row)->type);
            return n != 0u ? n : 4u;
        }
    }
    return 4u;
}

static int sdo_write(bus_t *b, uint8_t node, uint16_t index, uint8_t sub, uint32_t value,
                     int timeout_ms)
{
    static const uint8_t cmd_of_size[5] = {0x23, 0x2F, 0x2B, 0x27, 0x23};
    const uint8_t size = object_size(index, sub);
    const uint8_t req[8] = {cmd_of_size[size], (uint8_t)index, (uint8_t)(index >> 8), sub,
                            (uint8_t)value, (uint8_t)(value >> 8), (uint8_t)(value >> 16),
                            (uint8_t)(value >> 24)};
    agv_can_frame_t r;
    const int e = exchange(b, node, req, timeout_ms, &r);
    if (e != EX_OK) {
        return e;
    }
    if (r.data[0] != 0x60u) {
        return r.data[0] == 0x80u ? refused(&r, index, sub) : EX_REFUSED;
    }
    print_value(index, sub, value, size);
    return EX_OK;
}

int cmd_sdo(const opts_t *o, const agvctl_cmd_t *c)
{
    (void)c;
    const bool write = strcmp(o->pos[0], "write") == 0;
    long node = 0;
    long index = 0;
    long sub = 0;
    long value = 0;
    if ((!write && strcmp(o->pos[0], "read") != 0) || write != (o->npos == 5)) {
        errmsg("sdo: 'read NODE INDEX SUB' or 'write NODE INDEX SUB VALUE'");
        return EX_USAGE;
    }
    if (!parse_long(o->pos[1], 1, 127, &node) || !parse_long(o->pos[2], 0, 0xFFFF, &index) ||
        !parse_long(o->pos[3], 0, 0xFF, &sub) ||
        (write && !parse_long(o->pos[4], -2147483648L, 4294967295L, &value))) {
        errmsg("sdo: NODE 1..127, INDEX 0..0xFFFF, SUB 0..255, VALUE a 32-bit integer");
        return EX_USAGE;
    }
    const int timeout_ms = (o->given & O_TIMEOUT) != 0u ? o->timeout_ms : GET_TIMEOUT_MS;
    bus_t b;
    int e = bus_open(&b, o);
    if (e != EX_OK) {
        return e;
    }
    if ((e = bus_filter_id(&b, (uint16_t)(0x580 + node))) == EX_OK) {
        e = write ? sdo_write(&b, (uint8_t)node, (uint16_t)index, (uint8_t)sub,
                              (uint32_t)value, timeout_ms)
                  : sdo_read(&b, (uint8_t)node, (uint16_t)index, (uint8_t)sub, timeout_ms);
    }
    bus_close(&b);
    return e;
}
