/* CANopen store / restore (0x1010 / 0x1011): the stored objects that
 * differ from their defaults become entries of the parameter image, and
 * are loaded back through the same checks as an SDO write (see
 * agv/canopen.h). */
#include "canopen_internal.h"

#define ID_NODE_SHIFT 8

/* The k-th concrete sub-object with AGV_CO_STORE of node `node`. */
static bool stored_at(uint8_t node, size_t k, agv_co_od_entry_t *e, uint8_t *i_off,
                      uint8_t *s_off)
{
    const agv_co_kind_t kind = co_kind(node);
    for (size_t at = 0; agv_co_od_entry_at(kind, at, e); at++) {
        if ((e->attr & AGV_CO_STORE) == 0u) {
            continue;
        }
        if (k-- == 0u) {
            const agv_co_od_row_t *r = agv_co_od_row(kind, e->row);
            *i_off = (uint8_t)(e->index - r->index);
            *s_off = (uint8_t)(e->sub - r->sub);
            return true;
        }
    }
    return false;
}

bool agv_co_store_entry(const agv_co_t *co, size_t k, uint16_t *id, uint16_t *aux,
                        uint32_t *value)
{
    if (!co->enabled || co->restore_defaults) {
        return false;
    }
    const agv_co_view_t none = {0};
    for (uint8_t node = 0; node < AGV_CO_NODES; node++) {
        agv_co_od_entry_t e;
        uint8_t i_off = 0;
        uint8_t s_off = 0;
        for (size_t j = 0; stored_at(node, j, &e, &i_off, &s_off); j++) {
            uint32_t now = 0;
            /* Stored objects are configuration: reading them needs no view. */
            (void)co_read(co, node, e.row, i_off, s_off, &none, &now);
            const uint32_t def = co_extend(e.type, e.def + ((e.attr & AGV_CO_NODEID) != 0u
                                                                ? co_node_id(co, node)
                                                                : 0u));
            if (now == def) {
                continue;
            }
            if (k-- == 0u) {
                *id = (uint16_t)(AGV_CO_STORE_ID_BASE | (uint32_t)node << ID_NODE_SHIFT | e.sub);
                *aux = e.index;
                *value = now;
                return true;
            }
        }
    }
    return false;
}

uint32_t agv_co_store_load(agv_co_t *co, uint16_t id, uint16_t aux, uint32_t value,
                           const uint8_t scope[AGV_CO_NODES])
{
    const uint8_t node = (uint8_t)((id >> ID_NODE_SHIFT) & 0x3Fu);
    const uint8_t sub = (uint8_t)id;
    if ((id & 0xC000u) != AGV_CO_STORE_ID_BASE || node >= AGV_CO_NODES) {
        return CO_ABORT_NO_OBJECT;
    }
    const uint8_t need = aux < 0x2000u ? AGV_CO_RESET_COMM : AGV_CO_RESET_APP;
    if ((scope[node] & need) == 0u) {
        return 0u; /* outside this reset */
    }
    uint8_t i_off = 0;
    uint8_t s_off = 0;
    uint32_t abort = 0;
    const int row = agv_co_od_find(co_kind(node), aux, sub, &i_off, &s_off, &abort);
    if (row < 0) {
        return abort;
    }
    if ((agv_co_od_row(co_kind(node), (size_t)row)->attr & AGV_CO_STORE) == 0u) {
        return CO_ABORT_UNSUPPORTED;
    }
    const agv_co_view_t none = {.enable_blocked = true};
    return co_write(co, node, (size_t)row, i_off, s_off, value, &none, CO_SET_LOAD);
}
