/* CANopen object values: reads, checked writes and defaults of the
 * objects the dictionary rows name (var). Measured values are computed
 * from the node's view when read; configuration lives in agv_co_t. */
#include <math.h>
#include <string.h>

#include "agv/can_protocol.h"
#include "canopen_internal.h"

uint32_t co_extend(uint8_t type, uint32_t v)
{
    switch (type) {
    case AGV_CO_INTEGER8:
        return (uint32_t)(int32_t)(int8_t)(uint8_t)v;
    case AGV_CO_INTEGER16:
        return (uint32_t)(int32_t)(int16_t)(uint16_t)v;
    case AGV_CO_BOOLEAN:
    case AGV_CO_UNSIGNED8:
        return v & 0xFFu;
    case AGV_CO_UNSIGNED16:
        return v & 0xFFFFu;
    default:
        return v;
    }
}

/* x * scale rounded to the nearest integer, saturated to +-limit; 0 for NaN. */
static uint32_t scaled(float x, float scale, float limit)
{
    float y = x * scale;
    if (!(y == y)) {
        return 0u;
    }
    y = y > limit ? limit : (y < -limit ? -limit : y);
    return (uint32_t)(int32_t)lrintf(y);
}

#define I16_LIMIT 32767.0f
#define I32_LIMIT 2.0e9f

static uint32_t vehicle_value(uint8_t var, uint8_t sub, const agv_co_t *co,
                              const agv_co_view_t *v)
{
    const agv_control_output_t *c = v->ctl;
    switch (var) {
    case CO_V_TWIST_CMD:
        return sub == 1 ? (uint32_t)(int32_t)co->vehicle.vx
               : sub == 2 ? (uint32_t)(int32_t)co->vehicle.vy
               : sub == 3 ? (uint32_t)(int32_t)co->vehicle.wz
                          : co->vehicle.frame;
    case CO_V_STATE:
    default:
        return sub == 1   ? v->v1_state
               : sub == 2 ? v->faults
               : sub == 3 ? v->warnings
               : sub == 4 ? c->limited_by
                          : co->owner;
    }
}

static uint32_t drive_value(const agv_co_t *co, uint8_t k, uint8_t var, const agv_co_view_t *v)
{
    const agv_co_drive_t *d = &co->drive[k - 1u];
    const uint8_t w = (uint8_t)(k - 1u);
    switch (var) {
    case CO_V_CONTROLWORD: return d->controlword;
    case CO_V_STATUSWORD: return co_402_statusword(co, k, v);
    case CO_V_VEL_DEMAND: return (uint32_t)co_402_demand(co, k, v);
    case CO_V_CURRENT_ACTUAL: return scaled(v->current_a[w], 10.0f, I16_LIMIT);
    case CO_V_TARGET:
    default: return (uint32_t)d->target;
    }
}

/* The struct a plain RAM object lives in. */
static const uint8_t *field_base(const agv_co_t *co, uint8_t k, uint8_t var)
{
    return var == CO_V_NODE_FIELD ? (const uint8_t *)&co->node[k]
                                  : (const uint8_t *)&co->drive[k - 1u];
}

/* The same, for a write. */
static uint8_t *field_base_rw(agv_co_t *co, uint8_t k, uint8_t var)
{
    return var == CO_V_NODE_FIELD ? (uint8_t *)&co->node[k] : (uint8_t *)&co->drive[k - 1u];
}

static uint32_t field_get(const uint8_t *p, uint8_t size)
{
    uint8_t v8 = 0;
    uint16_t v16 = 0;
    uint32_t v32 = 0;
    switch (size) {
    case 1: memcpy(&v8, p, 1); return v8;
    case 2: memcpy(&v16, p, 2); return v16;
    default: memcpy(&v32, p, 4); return v32;
    }
}

static void field_set(uint8_t *p, uint8_t size, uint32_t value)
{
    const uint8_t v8 = (uint8_t)value;
    const uint16_t v16 = (uint16_t)value;
    switch (size) {
    case 1: memcpy(p, &v8, 1); break;
    case 2: memcpy(p, &v16, 2); break;
    default: memcpy(p, &value, 4); break;
    }
}

static uint32_t comm_value(const agv_co_t *co, uint8_t k, uint8_t var, uint8_t i_off,
                           uint8_t s_off)
{
    const agv_co_node_t *n = &co->node[k];
    switch (var) {
    case CO_V_ERROR_REGISTER: return co_error_register(n);
    case CO_V_ERR_COUNT: return n->err_n;
    case CO_V_ERR_FIELD: return s_off < n->err_n ? n->err_field[s_off] : 0u;
    case CO_V_STORE:
    case CO_V_RESTORE: return 1u; /* on command */
    case CO_V_HB_CONSUMER: return n->hb[s_off].entry;
    case CO_V_HB_PRODUCER: return n->hb_producer_ms;
    default: break;
    }
    const bool rx = var <= CO_V_RPDO_MAP;
    const agv_co_pdo_cfg_t *cfg = rx ? &n->rpdo[i_off].cfg : &n->tpdo[i_off].cfg;
    return co_pdo_cfg_value(k, rx, cfg, var, s_off);
}

uint32_t co_read(const agv_co_t *co, uint8_t k, size_t row, uint8_t i_off, uint8_t s_off,
                 const agv_co_view_t *v, uint32_t *value)
{
    const agv_co_kind_t kind = co_kind(k);
    const agv_co_od_row_t *e = agv_co_od_row(kind, row);
    if ((e->attr & AGV_CO_ACCESS_MASK) == AGV_CO_WO) {
        return CO_ABORT_WRITE_ONLY;
    }
    if (e->var == CO_V_CONST) {
        *value = agv_co_od_default(kind, row, i_off, s_off) +
                 ((e->attr & AGV_CO_NODEID) != 0u ? co_node_id(co, k) : 0u);
    } else if (e->var == CO_V_STRING) {
        return CO_ABORT_UNSUPPORTED; /* strings go through the SDO server */
    } else if (e->var == CO_V_NODE_FIELD || e->var == CO_V_DRIVE_FIELD) {
        *value = field_get(field_base(co, k, e->var) + e->field, agv_co_type_size(e->type));
    } else if (e->var == CO_V_CTL || e->var == CO_V_CTL_WHEEL) {
        static const float pow10[] = {1.0f, 10.0f, 100.0f, 1000.0f, 10000.0f};
        const size_t at = e->field + (e->var == CO_V_CTL_WHEEL ? 4u * (k - 1u) : 0u);
        float x;
        memcpy(&x, (const uint8_t *)v->ctl + at, sizeof x);
        *value = scaled(x, pow10[e->high % 5u],
                        agv_co_type_size(e->type) == 2u ? I16_LIMIT : I32_LIMIT);
    } else if (e->var >= CO_V_TWIST_CMD) {
        *value = vehicle_value(e->var, (uint8_t)(e->sub + s_off), co, v);
    } else if (e->var >= CO_V_CONTROLWORD) {
        *value = drive_value(co, k, e->var, v);
    } else {
        *value = comm_value(co, k, e->var, i_off, s_off);
    }
    *value = co_extend(e->type, *value);
    return 0u;
}

/* ---- writes ------------------------------------------------------------------- */

static uint32_t co_check_value(const agv_co_od_row_t *e, uint32_t value)
{
    const bool is_signed = e->type == AGV_CO_INTEGER8 || e->type == AGV_CO_INTEGER16 ||
                           e->type == AGV_CO_INTEGER32;
    if ((e->attr & AGV_CO_LIMITS) != 0u) {
        if (is_signed && (int32_t)value < 0) {
            return CO_ABORT_TOO_LOW;
        }
        if (value > e->high) {
            return CO_ABORT_TOO_HIGH;
        }
    }
    if (e->index == 0x6060 && value != 3u) {
        return CO_ABORT_INVALID; /* profile velocity is the only mode */
    }
    if (e->index == 0x605A && (value == 3u || value == 4u)) {
        return CO_ABORT_INVALID; /* current / voltage limit stops: not supported */
    }
    return 0u;
}

static uint32_t write_comm(agv_co_t *co, uint8_t k, uint8_t var, uint8_t i_off, uint8_t s_off,
                           uint32_t value, const agv_co_view_t *v, uint8_t how)
{
    agv_co_node_t *n = &co->node[k];
    const bool apply = (how & CO_SET_CHECK) == 0u;
    switch (var) {
    case CO_V_ERR_COUNT:
        if (value != 0u) {
            return CO_ABORT_INVALID;
        }
        n->err_n = apply ? 0u : n->err_n;
        return 0u;
    case CO_V_STORE:
    case CO_V_RESTORE:
        if (value != (var == CO_V_STORE ? CO_SAVE_SIGNATURE : CO_LOAD_SIGNATURE)) {
            return CO_ABORT_STORE;
        }
        /* A flash erase stalls the CPU: not while the motors run. */
        if (v->v1_state == AGV_CAN_STATE_ENABLED || co->storage_busy) {
            return CO_ABORT_STATE;
        }
        if (apply) {
            co->save_request = true;
            co->restore_defaults = var == CO_V_RESTORE;
        }
        return 0u;
    case CO_V_HB_CONSUMER:
        return co_hb_consumer_write(co, k, s_off, value, how);
    case CO_V_HB_PRODUCER:
        if (apply) {
            n->hb_producer_ms = (uint16_t)value;
            n->hb_next_us = co->now_us + value * 1000u;
        }
        return 0u;
    case CO_V_RPDO_MAP_N:
    case CO_V_RPDO_MAP:
    case CO_V_TPDO_MAP_N:
    case CO_V_TPDO_MAP:
        return co_pdo_write_map(co, k, var <= CO_V_RPDO_MAP, i_off,
                                (uint8_t)(var == CO_V_RPDO_MAP_N || var == CO_V_TPDO_MAP_N
                                              ? 0u
                                              : s_off + 1u),
                                value, how);
    default: {
        const uint8_t sub = var == CO_V_RPDO_COBID || var == CO_V_TPDO_COBID     ? 1u
                            : var == CO_V_RPDO_TYPE || var == CO_V_TPDO_TYPE     ? 2u
                            : var == CO_V_TPDO_INHIBIT                           ? 3u
                                                                                 : 5u;
        return co_pdo_write_comm(co, k, var <= CO_V_RPDO_MAP, i_off, sub, value, how);
    }
    }
}

static uint32_t write_drive(agv_co_t *co, uint8_t k, uint8_t var, uint32_t value,
                            const agv_co_view_t *v)
{
    agv_co_drive_t *d = &co->drive[k - 1u];
    if (var == CO_V_CONTROLWORD) {
        co_402_controlword(co, k, (uint16_t)value, v);
    } else {
        d->target = (int32_t)value;
        d->target_us = co->now_us;
        d->flags |= AGV_CO_DRV_FRESH;
    }
    return 0u;
}

static void write_twist(agv_co_t *co, uint8_t sub, uint32_t value)
{
    agv_co_vehicle_t *t = &co->vehicle;
    switch (sub) {
    case 1: t->vx = (int16_t)value; break;
    case 2: t->vy = (int16_t)value; break;
    case 3: t->wz = (int16_t)value; break;
    default: t->frame = (uint8_t)value; break;
    }
    t->written = true;
    t->written_us = co->now_us;
}

uint32_t co_write(agv_co_t *co, uint8_t k, size_t row, uint8_t i_off, uint8_t s_off,
                  uint32_t value, const agv_co_view_t *v, uint8_t how)
{
    const agv_co_od_row_t *e = agv_co_od_row(co_kind(k), row);
    const uint8_t access = e->attr & AGV_CO_ACCESS_MASK;
    if (access == AGV_CO_RO || access == AGV_CO_CONST) {
        return CO_ABORT_READ_ONLY;
    }
    const uint32_t extended = co_extend(e->type, value);
    const uint32_t abort = co_check_value(e, extended);
    const bool apply = (how & CO_SET_CHECK) == 0u;
    if (abort != 0u || (!apply && e->var >= CO_V_CONTROLWORD)) {
        return abort;
    }
    if (e->var == CO_V_NODE_FIELD || e->var == CO_V_DRIVE_FIELD) {
        if (apply) {
            field_set(field_base_rw(co, k, e->var) + e->field, agv_co_type_size(e->type),
                      extended);
        }
        return 0u;
    }
    if (e->var == CO_V_TWIST_CMD) {
        write_twist(co, (uint8_t)(e->sub + s_off), extended);
        return 0u;
    }
    if (e->var >= CO_V_CONTROLWORD) {
        return write_drive(co, k, e->var, extended, v);
    }
    return write_comm(co, k, e->var, i_off, s_off, extended, v, how);
}

/* ---- defaults -------------------------------------------------------------------- */

void co_defaults(agv_co_t *co, uint8_t k, uint8_t scope)
{
    agv_co_node_t *n = &co->node[k];
    if ((scope & AGV_CO_RESET_COMM) != 0u) {
        memset(n->hb, 0, sizeof n->hb);
        memset(n->rpdo, 0, sizeof n->rpdo);
        memset(n->tpdo, 0, sizeof n->tpdo);
    }
    if ((scope & AGV_CO_RESET_APP) != 0u) {
        if (co_is_drive(k)) {
            co_402_init(&co->drive[k - 1u]);
        } else {
            co->vehicle = (agv_co_vehicle_t){0};
        }
    }
    /* Every stored object of the scope to its default, through the checked
     * write (the table order loads mapping entries before their count). */
    const agv_co_kind_t kind = co_kind(k);
    const agv_co_view_t none = {.enable_blocked = true};
    for (size_t r = 0; r < agv_co_od_rows(kind); r++) {
        const agv_co_od_row_t *e = agv_co_od_row(kind, r);
        const uint8_t need = e->index < 0x2000u ? AGV_CO_RESET_COMM : AGV_CO_RESET_APP;
        if ((e->attr & AGV_CO_STORE) == 0u || (scope & need) == 0u) {
            continue;
        }
        for (uint8_t i = 0; i < e->n_index; i++) {
            for (uint8_t s = 0; s < e->n_sub; s++) {
                const uint32_t def = agv_co_od_default(kind, r, i, s) +
                                     ((e->attr & AGV_CO_NODEID) != 0u ? co_node_id(co, k) : 0u);
                (void)co_write(co, k, r, i, s, def, &none, CO_SET_LOAD);
            }
        }
    }
}
