/* CANopen SDO server of one node: expedited and segmented download and
 * upload, abort in both directions, the server's timeout of a segmented
 * transfer. Block transfer is not supported (answered with an abort). */
#include <string.h>

#include "canopen_internal.h"

#define SDO_IDLE 0u
#define SDO_DOWNLOAD 1u
#define SDO_UPLOAD 2u

#define CCS_DOWNLOAD_SEGMENT 0u
#define CCS_INITIATE_DOWNLOAD 1u
#define CCS_INITIATE_UPLOAD 2u
#define CCS_UPLOAD_SEGMENT 3u
#define CCS_ABORT 4u

#define SEGMENT_BYTES 7u

static void respond(agv_co_t *co, uint8_t k, const uint8_t data[8])
{
    agv_co_sdo_t *s = &co->node[k].sdo;
    s->rsp.id = (uint16_t)(0x580u + co_node_id(co, k));
    s->rsp.dlc = 8;
    memcpy(s->rsp.data, data, 8);
    s->rsp_pending = true;
}

static void sdo_abort(agv_co_t *co, uint8_t k, uint16_t index, uint8_t sub, uint32_t code)
{
    uint8_t d[8] = {0x80u, (uint8_t)index, (uint8_t)(index >> 8), sub, 0, 0, 0, 0};
    co_put_u32(d + 4, code);
    respond(co, k, d);
    co->node[k].sdo.state = SDO_IDLE;
    co->rejects.sdo = co_sat_inc(co->rejects.sdo);
}

/* [cmd, index, sub, bytes 4..7]. */
static void reply(agv_co_t *co, uint8_t k, uint8_t cmd, uint16_t index, uint8_t sub,
                  uint32_t data)
{
    uint8_t d[8] = {cmd, (uint8_t)index, (uint8_t)(index >> 8), sub, 0, 0, 0, 0};
    co_put_u32(d + 4, data);
    respond(co, k, d);
}

/* Writes the collected value; answers the download or aborts. */
static void finish_download(agv_co_t *co, uint8_t k, size_t row, uint8_t i_off, uint8_t s_off,
                            uint32_t value, const agv_co_view_t *v, uint8_t cmd)
{
    agv_co_sdo_t *s = &co->node[k].sdo;
    const uint32_t abort = co_write(co, k, row, i_off, s_off, value, v, 0u);
    if (abort != 0u) {
        sdo_abort(co, k, s->index, s->sub, abort);
        return;
    }
    const agv_co_od_row_t *e = agv_co_od_row(co_kind(k), row);
    if (e->var == CO_V_STORE || e->var == CO_V_RESTORE) {
        s->storage_wait = true; /* answered by agv_co_storage_done */
        s->rsp.data[0] = cmd;
        return;
    }
    reply(co, k, cmd, cmd == 0x60u ? s->index : 0u, cmd == 0x60u ? s->sub : 0u, 0u);
}

/* Looks the request's object up; aborts when it is missing. */
static int lookup(agv_co_t *co, uint8_t k, uint8_t *i_off, uint8_t *s_off)
{
    agv_co_sdo_t *s = &co->node[k].sdo;
    uint32_t abort = 0;
    const int row = agv_co_od_find(co_kind(k), s->index, s->sub, i_off, s_off, &abort);
    if (row < 0) {
        sdo_abort(co, k, s->index, s->sub, abort);
    }
    return row;
}

static void initiate_download(agv_co_t *co, uint8_t k, const uint8_t *d, const agv_co_view_t *v)
{
    agv_co_sdo_t *s = &co->node[k].sdo;
    uint8_t i_off = 0;
    uint8_t s_off = 0;
    const int row = lookup(co, k, &i_off, &s_off);
    if (row < 0) {
        return;
    }
    const agv_co_od_row_t *e = agv_co_od_row(co_kind(k), (size_t)row);
    const uint8_t access = e->attr & AGV_CO_ACCESS_MASK;
    if (access == AGV_CO_RO || access == AGV_CO_CONST) {
        sdo_abort(co, k, s->index, s->sub, CO_ABORT_READ_ONLY);
        return;
    }
    const uint8_t size = agv_co_type_size(e->type);
    const bool expedited = (d[0] & 0x02u) != 0u;
    const bool sized = (d[0] & 0x01u) != 0u;
    const uint32_t len = expedited ? (sized ? 4u - ((d[0] >> 2) & 3u) : size)
                                   : (sized ? co_get_u32(d + 4) : size);
    if (len != size) {
        sdo_abort(co, k, s->index, s->sub, len > size ? CO_ABORT_TOO_LONG : CO_ABORT_TOO_SHORT);
        return;
    }
    if (expedited) {
        uint8_t raw[4] = {0, 0, 0, 0};
        memcpy(raw, d + 4, size);
        finish_download(co, k, (size_t)row, i_off, s_off, co_get_u32(raw), v, 0x60u);
        return;
    }
    s->state = SDO_DOWNLOAD;
    s->toggle = 0;
    s->len = 0;
    s->size = size;
    s->since_us = co->now_us;
    reply(co, k, 0x60u, s->index, s->sub, 0u);
}

static void download_segment(agv_co_t *co, uint8_t k, const uint8_t *d, const agv_co_view_t *v)
{
    agv_co_sdo_t *s = &co->node[k].sdo;
    const uint8_t toggle = (uint8_t)((d[0] >> 4) & 1u);
    const uint8_t bytes = (uint8_t)(SEGMENT_BYTES - ((d[0] >> 1) & 7u));
    if (s->state != SDO_DOWNLOAD) {
        sdo_abort(co, k, 0, 0, CO_ABORT_COMMAND);
        return;
    }
    if (toggle != s->toggle) {
        sdo_abort(co, k, s->index, s->sub, CO_ABORT_TOGGLE);
        return;
    }
    if (s->len + bytes > s->size) {
        sdo_abort(co, k, s->index, s->sub, CO_ABORT_TOO_LONG);
        return;
    }
    memcpy(s->buf + s->len, d + 1, bytes);
    s->len = (uint8_t)(s->len + bytes);
    s->toggle ^= 1u;
    s->since_us = co->now_us;
    const uint8_t cmd = (uint8_t)(0x20u | toggle << 4);
    if ((d[0] & 0x01u) == 0u) {
        reply(co, k, cmd, 0u, 0u, 0u);
        return;
    }
    s->state = SDO_IDLE;
    if (s->len < s->size) {
        sdo_abort(co, k, s->index, s->sub, CO_ABORT_TOO_SHORT);
        return;
    }
    uint8_t i_off = 0;
    uint8_t s_off = 0;
    const int row = lookup(co, k, &i_off, &s_off);
    if (row >= 0) {
        uint8_t raw[4] = {0, 0, 0, 0};
        memcpy(raw, s->buf, s->size);
        finish_download(co, k, (size_t)row, i_off, s_off, co_get_u32(raw), v, cmd);
    }
}

static void initiate_upload(agv_co_t *co, uint8_t k, const agv_co_view_t *v)
{
    agv_co_sdo_t *s = &co->node[k].sdo;
    uint8_t i_off = 0;
    uint8_t s_off = 0;
    const int row = lookup(co, k, &i_off, &s_off);
    if (row < 0) {
        return;
    }
    const char *str = agv_co_od_string(co_kind(k), (size_t)row);
    if (str != NULL) {
        const size_t n = strlen(str);
        if (n <= 4u) {
            uint8_t raw[4] = {0, 0, 0, 0};
            memcpy(raw, str, n);
            reply(co, k, (uint8_t)(0x43u | (4u - n) << 2), s->index, s->sub, co_get_u32(raw));
            return;
        }
        s->state = SDO_UPLOAD;
        s->toggle = 0;
        s->len = 0;
        s->size = (uint8_t)n;
        s->since_us = co->now_us;
        reply(co, k, 0x41u, s->index, s->sub, (uint32_t)n);
        return;
    }
    uint32_t value = 0;
    const uint32_t abort = co_read(co, k, (size_t)row, i_off, s_off, v, &value);
    if (abort != 0u) {
        sdo_abort(co, k, s->index, s->sub, abort);
        return;
    }
    const uint8_t size = agv_co_type_size(agv_co_od_row(co_kind(k), (size_t)row)->type);
    reply(co, k, (uint8_t)(0x43u | (4u - size) << 2), s->index, s->sub, value);
}

static void upload_segment(agv_co_t *co, uint8_t k, const uint8_t *d)
{
    agv_co_sdo_t *s = &co->node[k].sdo;
    const uint8_t toggle = (uint8_t)((d[0] >> 4) & 1u);
    if (s->state != SDO_UPLOAD) {
        sdo_abort(co, k, 0, 0, CO_ABORT_COMMAND);
        return;
    }
    if (toggle != s->toggle) {
        sdo_abort(co, k, s->index, s->sub, CO_ABORT_TOGGLE);
        return;
    }
    uint8_t i_off = 0;
    uint8_t s_off = 0;
    const int row = lookup(co, k, &i_off, &s_off);
    if (row < 0) {
        return;
    }
    const char *str = agv_co_od_string(co_kind(k), (size_t)row);
    const uint8_t left = (uint8_t)(s->size - s->len);
    const uint8_t n = left < SEGMENT_BYTES ? left : (uint8_t)SEGMENT_BYTES;
    const bool last = left <= SEGMENT_BYTES;
    uint8_t out[8] = {(uint8_t)(toggle << 4 | (SEGMENT_BYTES - n) << 1 | (last ? 1u : 0u))};
    memcpy(out + 1, str + s->len, n);
    s->len = (uint8_t)(s->len + n);
    s->toggle ^= 1u;
    s->since_us = co->now_us;
    s->state = last ? SDO_IDLE : SDO_UPLOAD;
    respond(co, k, out);
}

void co_sdo_rx(agv_co_t *co, uint8_t k, const agv_can_frame_t *f, const agv_co_view_t *v)
{
    agv_co_node_t *n = &co->node[k];
    agv_co_sdo_t *s = &n->sdo;
    if (n->nmt != AGV_CO_NMT_PRE_OPERATIONAL && n->nmt != AGV_CO_NMT_OPERATIONAL) {
        return; /* no SDO in stopped or while resetting */
    }
    const uint8_t *d = f->data;
    const uint8_t ccs = (uint8_t)(d[0] >> 5);
    if (ccs == CCS_ABORT) {
        s->state = SDO_IDLE; /* the client gave up: no answer */
        return;
    }
    if (s->storage_wait) {
        return; /* one request at a time: the store is still running */
    }
    if (f->dlc != 8u) {
        sdo_abort(co, k, f->dlc >= 3u ? (uint16_t)(d[1] | d[2] << 8) : 0u,
                  f->dlc >= 4u ? d[3] : 0u, CO_ABORT_COMMAND);
        return;
    }
    if (ccs == CCS_INITIATE_DOWNLOAD || ccs == CCS_INITIATE_UPLOAD) {
        s->state = SDO_IDLE; /* a new request ends an unfinished transfer */
        s->index = (uint16_t)(d[1] | d[2] << 8);
        s->sub = d[3];
    }
    switch (ccs) {
    case CCS_INITIATE_DOWNLOAD: initiate_download(co, k, d, v); break;
    case CCS_DOWNLOAD_SEGMENT: download_segment(co, k, d, v); break;
    case CCS_INITIATE_UPLOAD: initiate_upload(co, k, v); break;
    case CCS_UPLOAD_SEGMENT: upload_segment(co, k, d); break;
    default: sdo_abort(co, k, (uint16_t)(d[1] | d[2] << 8), d[3], CO_ABORT_COMMAND); break;
    }
}

void co_sdo_timers(agv_co_t *co, uint8_t k)
{
    agv_co_sdo_t *s = &co->node[k].sdo;
    if (s->state != SDO_IDLE && co_elapsed(co->now_us, s->since_us, AGV_CO_SDO_TIMEOUT_US)) {
        sdo_abort(co, k, s->index, s->sub, CO_ABORT_TIMEOUT);
    }
}

void agv_co_storage_done(agv_co_t *co, int result)
{
    co->storage_busy = false;
    co->restore_defaults = false; /* the next save stores the objects again */
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        agv_co_sdo_t *s = &co->node[k].sdo;
        if (!s->storage_wait) {
            continue;
        }
        s->storage_wait = false;
        if (result != 0) {
            sdo_abort(co, k, s->index, s->sub, CO_ABORT_STORE);
        } else {
            const uint8_t cmd = s->rsp.data[0];
            reply(co, k, cmd, cmd == 0x60u ? s->index : 0u, cmd == 0x60u ? s->sub : 0u, 0u);
        }
    }
}
