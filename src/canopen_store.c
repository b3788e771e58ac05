/* CANopen store / restore (0x1010 / 0x1011): the stored objects that
 * differ from their defaults become entries of the parameter image, and
 * are loaded back through the same checks as an SDO write (see
 * agv/canopen.h). */
#include "canopen_internal.h"

#define ID_NODE_SHIFT 8

/* Advances the cursor by one concrete sub-object; false past the end. */
static bool advance(agv_co_store_cursor_t *c)
{
    const agv_co_od_row_t *e = agv_co_od_row(co_kind(c->node), c->row);
    if (++c->s_off < e->n_sub) {
        return true;
    }
    c->s_off = 0;
    if (++c->i_off < e->n_index) {
        return true;
    }
    c->i_off = 0;
    if (++c->row < agv_co_od_rows(co_kind(c->node))) {
        return true;
    }
    c->row = 0;
    return ++c->node < AGV_CO_NODES;
}

bool agv_co_store_next(const agv_co_t *co, agv_co_store_cursor_t *c, uint16_t *id,
                       uint16_t *aux, uint32_t *value)
{
    if (!co->enabled || co->restore_defaults) {
        return false;
    }
    const agv_co_view_t none = {0};
    /* One pass over the five dictionaries: about 800 sub-objects. */
    while (c->node < AGV_CO_NODES) {
        const agv_co_kind_t kind = co_kind(c->node);
        const agv_co_od_row_t *e = agv_co_od_row(kind, c->row);
        const uint8_t node = c->node;
        const size_t row = c->row;
        const uint8_t i_off = c->i_off;
        const uint8_t s_off = c->s_off;
        (void)advance(c);
        if ((e->attr & AGV_CO_STORE) == 0u) {
            continue;
        }
        uint32_t now = 0;
        /* Stored objects are configuration: reading them needs no view. */
        (void)co_read(co, node, row, i_off, s_off, &none, &now);
        const uint32_t def = co_extend(e->type, agv_co_od_default(kind, row, i_off, s_off) +
                                                    ((e->attr & AGV_CO_NODEID) != 0u
                                                         ? co_node_id(co, node)
                                                         : 0u));
        if (now != def) {
            *id = (uint16_t)(AGV_CO_STORE_ID_BASE | (uint32_t)node << ID_NODE_SHIFT |
                             (uint32_t)(e->sub + s_off));
            *aux = (uint16_t)(e->index + i_off);
            *value = now;
            return true;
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
