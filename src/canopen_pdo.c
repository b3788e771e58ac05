/* CANopen PDOs: default connection set, communication and mapping
 * parameters with the CiA 301 rules for changing them, reception (length
 * check, synchronous data held until SYNC, deadline monitoring), SYNC and
 * transmission (synchronous, acyclic synchronous, event-driven with
 * inhibit and event timers). */
#include <string.h>

#include "canopen_internal.h"

/* Default mapping words (index << 16 | sub << 8 | bits), at most 4 per PDO. */
static const uint32_t k_drive_rx_map[AGV_CO_RPDOS][4] = {{0x60400010u, 0x60FF0020u}};
static const uint32_t k_drive_tx_map[AGV_CO_TPDOS][4] = {
    {0x60410010u, 0x606C0020u},
    {0x60770010u, 0x60780010u, 0x606B0020u},
};
static const uint32_t k_vehicle_rx_map[AGV_CO_RPDOS][4] = {
    {0x20000110u, 0x20000210u, 0x20000310u, 0x20000408u}};
static const uint32_t k_vehicle_tx_map[AGV_CO_TPDOS][4] = {
    {0x20020110u, 0x20020210u, 0x20020310u, 0x20050210u}, /* twist, faults */
    {0x20010120u, 0x20010220u},                           /* pose x, y */
    {0x20010310u, 0x20030110u, 0x20030210u, 0x20030310u}, /* theta, wrench */
    {0x20040110u, 0x20040210u, 0x20040310u, 0x20040410u}, /* wheel torques */
};

#define COBID_MASK 0x7FFu
#define PDO_BYTES 8u

static agv_co_map_code_t code_of(agv_co_kind_t kind, uint32_t word)
{
    const int row = agv_co_od_find(kind, (uint16_t)(word >> 16), (uint8_t)(word >> 8), NULL,
                                   NULL, NULL);
    return row < 0 ? 0u : (agv_co_map_code_t)(row + 1);
}

void co_pdo_default_cfg(uint8_t k, bool rx, uint8_t p, agv_co_pdo_cfg_t *cfg)
{
    const bool drive = co_is_drive(k);
    const uint32_t(*map)[4] = drive ? (rx ? k_drive_rx_map : k_drive_tx_map)
                                    : (rx ? k_vehicle_rx_map : k_vehicle_tx_map);
    /* Valid by default: RPDO1 and TPDO1 of a drive; RPDO1 and every TPDO
     * of the vehicle node. */
    const bool valid = p == 0u || (!drive && !rx);
    memset(cfg, 0, sizeof *cfg);
    const uint32_t base = rx ? 0x200u : (0x180u | CO_COBID_NO_RTR);
    cfg->cob_id = base + 0x100u * (uint32_t)p;
    cfg->cob_id |= valid ? 0u : CO_COBID_INVALID;
    /* Drives and the vehicle's TPDOs run on SYNC; the twist command
     * applies on reception. */
    cfg->type = (p == 0u && drive) || (!drive && !rx) ? 1u : 255u;
    for (uint8_t i = 0; i < 4u && map[p][i] != 0u; i++) {
        cfg->map[i] = code_of(drive ? AGV_CO_KIND_DRIVE : AGV_CO_KIND_VEHICLE, map[p][i]);
        cfg->map_n = (uint8_t)(i + 1u);
    }
}

uint32_t co_pdo_map_word(agv_co_kind_t kind, agv_co_map_code_t code)
{
    if (code == 0u) {
        return 0u;
    }
    if (code > AGV_CO_MAP_DUMMY) {
        const uint8_t type = (uint8_t)(code - AGV_CO_MAP_DUMMY);
        return (uint32_t)type << 16 | (uint32_t)agv_co_type_size(type) * 8u;
    }
    const agv_co_od_row_t *e = agv_co_od_row(kind, (size_t)code - 1u);
    return (uint32_t)e->index << 16 | (uint32_t)e->sub << 8 |
           (uint32_t)agv_co_type_size(e->type) * 8u;
}

uint32_t co_pdo_cfg_value(uint8_t k, bool rx, const agv_co_pdo_cfg_t *cfg, uint8_t var,
                          uint8_t s_off)
{
    (void)rx;
    switch (var) {
    case CO_V_RPDO_COBID:
    case CO_V_TPDO_COBID: return cfg->cob_id;
    case CO_V_RPDO_TYPE:
    case CO_V_TPDO_TYPE: return cfg->type;
    case CO_V_RPDO_EVENT:
    case CO_V_TPDO_EVENT: return cfg->event_ms;
    case CO_V_TPDO_INHIBIT: return cfg->inhibit;
    case CO_V_RPDO_MAP_N:
    case CO_V_TPDO_MAP_N: return cfg->map_n;
    default: return co_pdo_map_word(co_kind(k), cfg->map[s_off & (AGV_CO_MAP_MAX - 1u)]);
    }
}

/* ---- parameter writes ------------------------------------------------------------ */

/* CiA 301 restricted COB-IDs, and protocol v1's (low 7 bits 0x70..0x7F). */
static bool cobid_restricted(uint32_t id)
{
    return id <= 0x07Fu || (id >= 0x101u && id <= 0x180u) || (id >= 0x581u && id <= 0x5FFu) ||
           (id >= 0x601u && id <= 0x67Fu) || (id >= 0x6E0u && id <= 0x6FFu) || id >= 0x701u ||
           (id & 0x70u) == 0x70u;
}

static agv_co_pdo_cfg_t *cfg_of(agv_co_t *co, uint8_t k, bool rx, uint8_t p)
{
    return rx ? &co->node[k].rpdo[p].cfg : &co->node[k].tpdo[p].cfg;
}

static void restart(agv_co_t *co, uint8_t k, bool rx, uint8_t p)
{
    if (rx) {
        agv_co_rpdo_t *r = &co->node[k].rpdo[p];
        r->flags = 0;
    } else {
        agv_co_tpdo_t *t = &co->node[k].tpdo[p];
        t->flags = 0;
        t->sync_count = 0;
        t->next_event_us = co->now_us + (uint32_t)t->cfg.event_ms * 1000u;
        t->last_tx_us = co->now_us - 0x40000000u; /* inhibit time long past */
    }
}

static uint32_t check_cobid(const agv_co_t *co, bool rx, const agv_co_pdo_cfg_t *c, uint32_t v,
                            bool load)
{
    const uint32_t id = v & COBID_MASK;
    const bool valid = (c->cob_id & CO_COBID_INVALID) == 0u;
    if ((v & CO_COBID_FRAME) != 0u || (v & 0x1FFFF800u) != 0u) {
        return CO_ABORT_INVALID; /* 29-bit identifiers: not supported */
    }
    if ((v & CO_COBID_INVALID) != 0u) {
        return 0u;
    }
    if (!load && valid && id != (c->cob_id & COBID_MASK)) {
        return CO_ABORT_INVALID; /* change the id only while the PDO is invalid */
    }
    /* Receive ids must pass the acceptance filters installed at boot: the
     * low 7 bits are one of the five node-ids. */
    const uint32_t node = id & 0x7Fu;
    if (cobid_restricted(id) ||
        (rx && (node < co->base_id || node >= co->base_id + (uint32_t)AGV_CO_NODES))) {
        return CO_ABORT_INVALID;
    }
    return 0u;
}

uint32_t co_pdo_write_comm(agv_co_t *co, uint8_t k, bool rx, uint8_t p, uint8_t sub,
                           uint32_t value, uint8_t how)
{
    agv_co_pdo_cfg_t *c = cfg_of(co, k, rx, p);
    const bool load = (how & CO_SET_LOAD) != 0u;
    const bool valid = (c->cob_id & CO_COBID_INVALID) == 0u;
    uint32_t abort = 0u;
    if (sub == 1u) {
        abort = check_cobid(co, rx, c, value, load);
    } else if (sub == 2u) {
        abort = (value > 240u && value < 254u) ? CO_ABORT_INVALID : 0u; /* reserved, RTR */
    } else if (sub == 3u && !load && valid && value != c->inhibit) {
        abort = CO_ABORT_INVALID; /* inhibit time: only while invalid */
    }
    if (abort != 0u || (how & CO_SET_CHECK) != 0u) {
        return abort;
    }
    switch (sub) {
    case 1: c->cob_id = rx ? value : value | CO_COBID_NO_RTR; break;
    case 2: c->type = (uint8_t)value; break;
    case 3: c->inhibit = (uint16_t)value; break;
    default: c->event_ms = (uint16_t)value; break;
    }
    restart(co, k, rx, p);
    return 0u;
}

/* The code of a mapping word, or the abort. */
static uint32_t map_code(const agv_co_t *co, uint8_t k, bool rx, uint32_t word,
                         agv_co_map_code_t *code)
{
    (void)co;
    const uint16_t index = (uint16_t)(word >> 16);
    const uint8_t sub = (uint8_t)(word >> 8);
    const uint8_t bits = (uint8_t)word;
    if (index >= AGV_CO_INTEGER8 && index <= AGV_CO_UNSIGNED32 && sub == 0u) {
        if (!rx || bits != agv_co_type_size((uint8_t)index) * 8u) {
            return CO_ABORT_NOT_MAPPABLE; /* dummies: RPDOs only, whole types */
        }
        *code = (agv_co_map_code_t)(AGV_CO_MAP_DUMMY + index);
        return 0u;
    }
    const agv_co_kind_t kind = co_kind(k);
    uint32_t abort = 0u;
    const int row = agv_co_od_find(kind, index, sub, NULL, NULL, &abort);
    if (row < 0) {
        return abort;
    }
    const agv_co_od_row_t *e = agv_co_od_row(kind, (size_t)row);
    const uint8_t access = e->attr & AGV_CO_ACCESS_MASK;
    const bool direction_ok = rx ? (access == AGV_CO_RW || access == AGV_CO_WO)
                                 : access != AGV_CO_WO;
    if ((e->attr & AGV_CO_PDO) == 0u || !direction_ok || e->n_sub != 1u ||
        e->n_index != 1u || bits != agv_co_type_size(e->type) * 8u) {
        return CO_ABORT_NOT_MAPPABLE;
    }
    *code = (agv_co_map_code_t)(row + 1);
    return 0u;
}

static uint8_t code_bytes(agv_co_kind_t kind, agv_co_map_code_t code)
{
    return (uint8_t)((co_pdo_map_word(kind, code) & 0xFFu) / 8u);
}

uint32_t co_pdo_write_map(agv_co_t *co, uint8_t k, bool rx, uint8_t p, uint8_t sub,
                          uint32_t value, uint8_t how)
{
    agv_co_pdo_cfg_t *c = cfg_of(co, k, rx, p);
    const bool load = (how & CO_SET_LOAD) != 0u;
    const bool valid = (c->cob_id & CO_COBID_INVALID) == 0u;
    if (!load && (valid || (sub != 0u && c->map_n != 0u))) {
        return CO_ABORT_INVALID; /* CiA 301: invalidate, sub0 = 0, entries, sub0, validate */
    }
    if (sub == 0u) {
        unsigned bytes = 0;
        for (uint8_t i = 0; i < value; i++) {
            if (c->map[i] == 0u) {
                return CO_ABORT_INVALID;
            }
            bytes += code_bytes(co_kind(k), c->map[i]);
        }
        if (bytes > PDO_BYTES) {
            return CO_ABORT_PDO_LENGTH;
        }
        if ((how & CO_SET_CHECK) == 0u) {
            c->map_n = (uint8_t)value;
        }
        return 0u;
    }
    agv_co_map_code_t code = 0;
    const uint32_t abort = value == 0u ? 0u : map_code(co, k, rx, value, &code);
    if (abort == 0u && (how & CO_SET_CHECK) == 0u) {
        c->map[sub - 1u] = code;
    }
    return abort;
}

/* ---- data ---------------------------------------------------------------------------- */

static uint8_t mapped_bytes(agv_co_kind_t kind, const agv_co_pdo_cfg_t *c)
{
    uint8_t n = 0;
    for (uint8_t i = 0; i < c->map_n; i++) {
        n = (uint8_t)(n + code_bytes(kind, c->map[i]));
    }
    return n;
}

/* Checks (how = CO_SET_CHECK) or applies the data of an RPDO. */
static uint32_t rpdo_data(agv_co_t *co, uint8_t k, const agv_co_pdo_cfg_t *c,
                          const uint8_t *data, const agv_co_view_t *v, uint8_t how)
{
    const agv_co_kind_t kind = co_kind(k);
    uint8_t at = 0;
    for (uint8_t i = 0; i < c->map_n; i++) {
        const uint8_t size = code_bytes(kind, c->map[i]);
        uint8_t raw[4] = {0, 0, 0, 0};
        memcpy(raw, data + at, size);
        at = (uint8_t)(at + size);
        if (c->map[i] > AGV_CO_MAP_DUMMY) {
            continue;
        }
        const uint32_t abort = co_write(co, k, (size_t)c->map[i] - 1u, 0, 0, co_get_u32(raw), v,
                                        (uint8_t)(how | CO_SET_PDO));
        if (abort != 0u) {
            return abort;
        }
    }
    return 0u;
}

static void rpdo_take(agv_co_t *co, uint8_t k, uint8_t p, const agv_can_frame_t *f,
                      const agv_co_view_t *v)
{
    agv_co_rpdo_t *r = &co->node[k].rpdo[p];
    const uint8_t len = mapped_bytes(co_kind(k), &r->cfg);
    if (f->dlc != len) {
        /* Never applied: a short or long PDO is a sender's error. */
        co->rejects.pdo = co_sat_inc(co->rejects.pdo);
        co_error_set(co, k, f->dlc < len ? CO_ERR_RPDO_SHORT : CO_ERR_RPDO_LONG, true);
        return;
    }
    co_error_set(co, k, CO_ERR_RPDO_SHORT, false);
    co_error_set(co, k, CO_ERR_RPDO_LONG, false);
    if (rpdo_data(co, k, &r->cfg, f->data, v, CO_SET_CHECK) != 0u) {
        co->rejects.pdo = co_sat_inc(co->rejects.pdo);
        return;
    }
    r->last_rx_us = co->now_us;
    r->flags |= AGV_CO_RPDO_SEEN;
    co_error_set(co, k, CO_ERR_RPDO_TIMEOUT, false);
    if (r->cfg.type <= 240u) {
        memcpy(r->data, f->data, len);
        r->flags |= AGV_CO_RPDO_PENDING; /* takes effect at the next SYNC */
    } else {
        (void)rpdo_data(co, k, &r->cfg, f->data, v, 0u);
    }
}

bool co_pdo_rx(agv_co_t *co, const agv_can_frame_t *f, const agv_co_view_t *v)
{
    bool taken = false;
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        for (uint8_t p = 0; p < AGV_CO_RPDOS; p++) {
            const agv_co_pdo_cfg_t *c = &co->node[k].rpdo[p].cfg;
            if ((c->cob_id & CO_COBID_INVALID) != 0u || (c->cob_id & COBID_MASK) != f->id) {
                continue;
            }
            taken = true;
            if (co->node[k].nmt == AGV_CO_NMT_OPERATIONAL) {
                rpdo_take(co, k, p, f, v);
            }
        }
    }
    return taken;
}

void co_sync(agv_co_t *co, const agv_can_frame_t *f, const agv_co_view_t *v)
{
    const bool bad = f->dlc > 1u; /* no counter, or a one-byte counter */
    if (bad) {
        co->rejects.sync = co_sat_inc(co->rejects.sync);
    }
    for (uint8_t k = 0; k < AGV_CO_NODES; k++) {
        agv_co_node_t *n = &co->node[k];
        co_error_set(co, k, CO_ERR_SYNC_LENGTH, bad);
        if (bad || n->nmt != AGV_CO_NMT_OPERATIONAL) {
            continue;
        }
        for (uint8_t p = 0; p < AGV_CO_RPDOS; p++) {
            agv_co_rpdo_t *r = &n->rpdo[p];
            if ((r->flags & AGV_CO_RPDO_PENDING) != 0u) {
                r->flags &= (uint8_t)~AGV_CO_RPDO_PENDING;
                (void)rpdo_data(co, k, &r->cfg, r->data, v, 0u);
            }
        }
        for (uint8_t p = 0; p < AGV_CO_TPDOS; p++) {
            agv_co_tpdo_t *t = &n->tpdo[p];
            if ((t->cfg.cob_id & CO_COBID_INVALID) != 0u || t->cfg.type > 240u) {
                continue;
            }
            if (t->cfg.type == 0u) {
                if ((t->flags & AGV_CO_TPDO_EVENT) != 0u) {
                    t->flags = (uint8_t)((t->flags & ~AGV_CO_TPDO_EVENT) | AGV_CO_TPDO_QUEUED);
                }
            } else if (++t->sync_count >= t->cfg.type) {
                t->sync_count = 0;
                t->flags |= AGV_CO_TPDO_QUEUED;
            }
        }
    }
}

/* Packs a TPDO's current data; *event_mask gets the bytes of event objects. */
static uint8_t tpdo_pack(agv_co_t *co, uint8_t k, const agv_co_pdo_cfg_t *c,
                         const agv_co_view_t *v, uint8_t *data, uint8_t *event_mask)
{
    const agv_co_kind_t kind = co_kind(k);
    uint8_t at = 0;
    *event_mask = 0;
    for (uint8_t i = 0; i < c->map_n; i++) {
        const size_t row = (size_t)c->map[i] - 1u;
        const uint8_t size = code_bytes(kind, c->map[i]);
        uint32_t value = 0;
        (void)co_read(co, k, row, 0, 0, v, &value);
        uint8_t raw[4];
        co_put_u32(raw, value);
        memcpy(data + at, raw, size);
        if ((agv_co_od_row(kind, row)->attr & AGV_CO_EVENT) != 0u) {
            *event_mask = (uint8_t)(*event_mask | (((1u << size) - 1u) << at));
        }
        at = (uint8_t)(at + size);
    }
    return at;
}

bool co_tpdo_build(agv_co_t *co, uint8_t k, uint8_t p, const agv_co_view_t *v,
                   agv_can_frame_t *f)
{
    agv_co_tpdo_t *t = &co->node[k].tpdo[p];
    uint8_t mask = 0;
    memset(f, 0, sizeof *f);
    f->id = (uint16_t)(t->cfg.cob_id & COBID_MASK);
    f->dlc = tpdo_pack(co, k, &t->cfg, v, f->data, &mask);
    memcpy(t->last, f->data, sizeof t->last);
    t->last_tx_us = co->now_us;
    t->flags &= (uint8_t)~AGV_CO_TPDO_QUEUED;
    return true;
}

/* Did an event object of the TPDO change since it was last sent? */
static bool tpdo_changed(agv_co_t *co, uint8_t k, const agv_co_tpdo_t *t,
                         const agv_co_view_t *v)
{
    uint8_t data[PDO_BYTES] = {0};
    uint8_t mask = 0;
    (void)tpdo_pack(co, k, &t->cfg, v, data, &mask);
    for (uint8_t i = 0; i < PDO_BYTES; i++) {
        if ((mask & (1u << i)) != 0u && data[i] != t->last[i]) {
            return true;
        }
    }
    return false;
}

static void tpdo_timers(agv_co_t *co, uint8_t k, agv_co_tpdo_t *t, const agv_co_view_t *v)
{
    const uint32_t now = co->now_us;
    if (t->cfg.type == 0u) {
        if (tpdo_changed(co, k, t, v)) {
            t->flags |= AGV_CO_TPDO_EVENT;
        }
        return;
    }
    if (t->cfg.type < 254u || !co_elapsed(now, t->last_tx_us, (uint32_t)t->cfg.inhibit * 100u)) {
        return;
    }
    bool due = false;
    if (t->cfg.event_ms != 0u && (int32_t)(now - t->next_event_us) >= 0) {
        due = true;
        t->next_event_us += (uint32_t)t->cfg.event_ms * 1000u;
        if ((int32_t)(now - t->next_event_us) >= 0) {
            t->next_event_us = now + (uint32_t)t->cfg.event_ms * 1000u; /* no burst */
        }
    }
    if (due || tpdo_changed(co, k, t, v)) {
        t->flags |= AGV_CO_TPDO_QUEUED;
    }
}

void co_pdo_timers(agv_co_t *co, uint8_t k, const agv_co_view_t *v)
{
    agv_co_node_t *n = &co->node[k];
    if (n->nmt != AGV_CO_NMT_OPERATIONAL) {
        return;
    }
    for (uint8_t p = 0; p < AGV_CO_RPDOS; p++) {
        agv_co_rpdo_t *r = &n->rpdo[p];
        const uint32_t deadline_us = (uint32_t)r->cfg.event_ms * 1000u;
        if ((r->cfg.cob_id & CO_COBID_INVALID) == 0u && deadline_us != 0u &&
            (r->flags & AGV_CO_RPDO_SEEN) != 0u && co_elapsed(co->now_us, r->last_rx_us,
                                                                deadline_us)) {
            r->flags &= (uint8_t)~AGV_CO_RPDO_SEEN; /* monitoring restarts with the next one */
            co_error_set(co, k, CO_ERR_RPDO_TIMEOUT, true);
            if (co_is_drive(k)) {
                co_402_connection_lost(co, k, co_error_code(CO_ERR_RPDO_TIMEOUT));
            } else {
                co->vehicle.written = false; /* the twist is stale: stop */
            }
        }
    }
    for (uint8_t p = 0; p < AGV_CO_TPDOS; p++) {
        agv_co_tpdo_t *t = &n->tpdo[p];
        if ((t->cfg.cob_id & CO_COBID_INVALID) == 0u) {
            tpdo_timers(co, k, t, v);
        }
    }
}

void co_pdo_nmt_changed(agv_co_t *co, uint8_t k)
{
    agv_co_node_t *n = &co->node[k];
    for (uint8_t p = 0; p < AGV_CO_RPDOS; p++) {
        restart(co, k, true, p);
    }
    for (uint8_t p = 0; p < AGV_CO_TPDOS; p++) {
        restart(co, k, false, p);
        /* Event-driven TPDOs tell their state once on entering operational. */
        if (n->nmt == AGV_CO_NMT_OPERATIONAL && n->tpdo[p].cfg.type >= 254u &&
            (n->tpdo[p].cfg.cob_id & CO_COBID_INVALID) == 0u) {
            n->tpdo[p].flags |= AGV_CO_TPDO_QUEUED;
        }
    }
}
