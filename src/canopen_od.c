/* The CANopen object dictionaries: one const table of communication
 * objects every node has, one per node kind (see agv/canopen_od.h). The
 * EDS files in docs/canopen/ describe the same objects; test_eds.py checks
 * them against agv_co_od_entry_at(). Units of every object:
 * docs/canopen.md. */
#include "agv/canopen_od.h"

#include <stddef.h>

#include "canopen_internal.h"

#define U8 AGV_CO_UNSIGNED8
#define U16 AGV_CO_UNSIGNED16
#define U32 AGV_CO_UNSIGNED32
#define I8 AGV_CO_INTEGER8
#define I16 AGV_CO_INTEGER16
#define I32 AGV_CO_INTEGER32
#define STR AGV_CO_VISIBLE_STRING
#define RO AGV_CO_RO
#define RW AGV_CO_RW
#define CONST AGV_CO_CONST
#define PDO AGV_CO_PDO
#define STORE AGV_CO_STORE
#define EVENT AGV_CO_EVENT
#define LIM AGV_CO_LIMITS
#define ARR AGV_CO_OBJ_ARRAY
#define REC AGV_CO_OBJ_RECORD

/* A row: index, first sub, subs, indices, object type, data type, access
 * and flags, value, default, limits. */
#define ROW(idx, sub, nsub, nidx, ot, ty, at, var, def, lo, hi) \
    {(idx), (sub), (nsub), (nidx), (ot), (ty), (at), (var), (hi), 0, (def)}
/* A plain RAM object: a field of agv_co_node_t (NODE) or agv_co_drive_t (DRIVE). */
#define NODE_FIELD(idx, sub, ot, ty, at, f, def, hi) \
    {(idx), (sub), 1, 1, (ot), (ty), (at), CO_V_NODE_FIELD, (hi), offsetof(agv_co_node_t, f), (def)}
/* A measured value: a float of agv_control_output_t times 10^p10. */
#define CTL(idx, sub, ot, ty, var, member, p10) \
    {(idx), (sub), 1, 1, (ot), (ty), RO | PDO, (var), (p10), \
     offsetof(agv_control_output_t, member), 0}
#define DRIVE_FIELD(idx, ty, at, f, def, hi) \
    {(idx), 0, 1, 1, AGV_CO_OBJ_VAR, (ty), (at), CO_V_DRIVE_FIELD, (hi), \
     offsetof(agv_co_drive_t, f), (def)}
#define VAR(idx, ty, at, var, def) ROW(idx, 0, 1, 1, AGV_CO_OBJ_VAR, ty, at, var, def, 0, 0)
#define VARL(idx, ty, at, var, def, lo, hi) \
    ROW(idx, 0, 1, 1, AGV_CO_OBJ_VAR, ty, (at) | LIM, var, def, lo, hi)
/* Sub-index 0 of an ARRAY or RECORD: the highest sub-index supported. */
#define SUB0(idx, ot, n, nidx) ROW(idx, 0, 1, nidx, ot, U8, CONST, CO_V_CONST, n, 0, 0)
#define SUB(idx, sub, ot, ty, at, var, def) ROW(idx, sub, 1, 1, ot, ty, at, var, def, 0, 0)

/* 0x1000 and 0x1018 sub 2 depend on the kind: agv_co_od_default(). */
static const agv_co_od_row_t k_common[] = {
    VAR(0x1000, U32, CONST, CO_V_CONST, 0),
    VAR(0x1001, U8, RO | PDO | EVENT, CO_V_ERROR_REGISTER, 0),
    ROW(0x1003, 0, 1, 1, ARR, U8, RW, CO_V_ERR_COUNT, 0, 0, 0),
    ROW(0x1003, 1, AGV_CO_ERR_HISTORY, 1, ARR, U32, RO, CO_V_ERR_FIELD, 0, 0, 0),
    VAR(0x1005, U32, CONST, CO_V_CONST, 0x80),
    VAR(0x1008, STR, CONST, CO_V_STRING, 0),
    VAR(0x1009, STR, CONST, CO_V_STRING, 0),
    VAR(0x100A, STR, CONST, CO_V_STRING, 0),
    SUB0(0x1010, ARR, 1, 1),
    SUB(0x1010, 1, ARR, U32, RW, CO_V_STORE, 1),
    SUB0(0x1011, ARR, 1, 1),
    SUB(0x1011, 1, ARR, U32, RW, CO_V_RESTORE, 1),
    VAR(0x1014, U32, CONST | AGV_CO_NODEID, CO_V_CONST, 0x80),
    NODE_FIELD(0x1015, 0, AGV_CO_OBJ_VAR, U16, RW | STORE, emcy_inhibit, 0, 0),
    SUB0(0x1016, ARR, AGV_CO_HB_CONSUMERS, 1),
    ROW(0x1016, 1, AGV_CO_HB_CONSUMERS, 1, ARR, U32, RW | STORE, CO_V_HB_CONSUMER, 0, 0, 0),
    VAR(0x1017, U16, RW | STORE, CO_V_HB_PRODUCER, 1000),
    SUB0(0x1018, REC, 4, 1),
    SUB(0x1018, 1, REC, U32, CONST, CO_V_CONST, 0),          /* vendor-id: none registered */
    SUB(0x1018, 2, REC, U32, CONST, CO_V_CONST, 0),          /* product code (by kind) */
    SUB(0x1018, 3, REC, U32, CONST, CO_V_CONST, 0x00010000), /* revision 1.0 */
    SUB(0x1018, 4, REC, U32, CONST, CO_V_CONST, 0),          /* serial number */
    SUB0(0x1029, ARR, 1, 1),
    NODE_FIELD(0x1029, 1, ARR, U8, RW | STORE | LIM, error_behaviour, 0, 2),
    /* RPDO 1..4 communication (0x1400..) and mapping (0x1600..) */
    SUB0(0x1400, REC, 5, AGV_CO_RPDOS),
    ROW(0x1400, 1, 1, AGV_CO_RPDOS, REC, U32, RW | STORE | AGV_CO_NODEID, CO_V_RPDO_COBID, 0, 0, 0),
    ROW(0x1400, 2, 1, AGV_CO_RPDOS, REC, U8, RW | STORE, CO_V_RPDO_TYPE, 0, 0, 0),
    ROW(0x1400, 5, 1, AGV_CO_RPDOS, REC, U16, RW | STORE, CO_V_RPDO_EVENT, 0, 0, 0),
    /* The entries before sub 0: stored images load them in table order. */
    ROW(0x1600, 1, AGV_CO_MAP_MAX, AGV_CO_RPDOS, REC, U32, RW | STORE, CO_V_RPDO_MAP, 0, 0, 0),
    ROW(0x1600, 0, 1, AGV_CO_RPDOS, REC, U8, RW | STORE | LIM, CO_V_RPDO_MAP_N, 0, 0,
        AGV_CO_MAP_MAX),
    /* TPDO 1..4 communication (0x1800..) and mapping (0x1A00..) */
    SUB0(0x1800, REC, 5, AGV_CO_TPDOS),
    ROW(0x1800, 1, 1, AGV_CO_TPDOS, REC, U32, RW | STORE | AGV_CO_NODEID, CO_V_TPDO_COBID, 0, 0, 0),
    ROW(0x1800, 2, 1, AGV_CO_TPDOS, REC, U8, RW | STORE, CO_V_TPDO_TYPE, 0, 0, 0),
    ROW(0x1800, 3, 1, AGV_CO_TPDOS, REC, U16, RW | STORE, CO_V_TPDO_INHIBIT, 0, 0, 0),
    ROW(0x1800, 5, 1, AGV_CO_TPDOS, REC, U16, RW | STORE, CO_V_TPDO_EVENT, 0, 0, 0),
    ROW(0x1A00, 1, AGV_CO_MAP_MAX, AGV_CO_TPDOS, REC, U32, RW | STORE, CO_V_TPDO_MAP, 0, 0, 0),
    ROW(0x1A00, 0, 1, AGV_CO_TPDOS, REC, U8, RW | STORE | LIM, CO_V_TPDO_MAP_N, 0, 0,
        AGV_CO_MAP_MAX),
};

/* The CiA 402 drive of one wheel, profile velocity mode. Velocities in
 * mrad/s at the wheel, accelerations in mrad/s^2, torque and current in
 * per mille of 0x6076 / 0x6075. */
static const agv_co_od_row_t k_drive[] = {
    DRIVE_FIELD(0x6007, I16, RW | STORE | LIM, abort_option, 1, 3),
    DRIVE_FIELD(0x603F, U16, RO | PDO | EVENT, error_code, 0, 0),
    VAR(0x6040, U16, RW | PDO, CO_V_CONTROLWORD, 0),
    VAR(0x6041, U16, RO | PDO | EVENT, CO_V_STATUSWORD, 0),
    DRIVE_FIELD(0x605A, I16, RW | STORE | LIM, qs_option, 2, 6), /* 3, 4: refused */
    DRIVE_FIELD(0x605E, I16, RW | STORE | LIM, fault_reaction, 2, 2),
    DRIVE_FIELD(0x6060, I8, RW | PDO | STORE, mode, 3, 0),       /* 3 only */
    DRIVE_FIELD(0x6061, I8, RO | PDO | EVENT, mode, 3, 0),
    VAR(0x606B, I32, RO | PDO, CO_V_VEL_DEMAND, 0),
    CTL(0x606C, 0, AGV_CO_OBJ_VAR, I32, CO_V_CTL_WHEEL, wheel_rad_s, 3),
    DRIVE_FIELD(0x606D, U16, RW | STORE, vel_window, 100, 0),
    DRIVE_FIELD(0x606F, U16, RW | STORE, vel_threshold, 50, 0),
    VAR(0x6075, U32, CONST, CO_V_CONST, 100000), /* rated current: 100 A */
    VAR(0x6076, U32, CONST, CO_V_CONST, 100000), /* rated torque: 100 N m */
    CTL(0x6077, 0, AGV_CO_OBJ_VAR, I16, CO_V_CTL_WHEEL, torques.tau_d_nm, 1),
    VAR(0x6078, I16, RO | PDO, CO_V_CURRENT_ACTUAL, 0),
    DRIVE_FIELD(0x607F, U32, RW | PDO | STORE, max_vel, 20000, 0),
    DRIVE_FIELD(0x6083, U32, RW | PDO | STORE, accel, 0, 0),
    DRIVE_FIELD(0x6084, U32, RW | PDO | STORE, decel, 0, 0),
    DRIVE_FIELD(0x6085, U32, RW | PDO | STORE, qs_decel, 0, 0),
    VAR(0x60FF, I32, RW | PDO, CO_V_TARGET, 0),
    VAR(0x6502, U32, CONST, CO_V_CONST, 0x00000004), /* profile velocity only */
};

/* The vehicle node's manufacturer objects: lengths in mm, velocities in
 * mm/s and mrad/s, angles in 0.1 mrad, forces in 0.1 N, torques in
 * 0.1 N m (wrench) and 0.01 N m (wheels). */
static const agv_co_od_row_t k_vehicle[] = {
    SUB0(0x2000, REC, 4, 1),
    SUB(0x2000, 1, REC, I16, RW | PDO, CO_V_TWIST_CMD, 0),
    SUB(0x2000, 2, REC, I16, RW | PDO, CO_V_TWIST_CMD, 0),
    SUB(0x2000, 3, REC, I16, RW | PDO, CO_V_TWIST_CMD, 0),
    ROW(0x2000, 4, 1, 1, REC, U8, RW | PDO | LIM, CO_V_TWIST_CMD, 0, 0, 1),
    SUB0(0x2001, REC, 3, 1),
    CTL(0x2001, 1, REC, I32, CO_V_CTL, pose.x_m, 3),
    CTL(0x2001, 2, REC, I32, CO_V_CTL, pose.y_m, 3),
    CTL(0x2001, 3, REC, I16, CO_V_CTL, pose.theta_rad, 4),
    SUB0(0x2002, REC, 4, 1),
    CTL(0x2002, 1, REC, I16, CO_V_CTL, twist_meas.vx_m_s, 3),
    CTL(0x2002, 2, REC, I16, CO_V_CTL, twist_meas.vy_m_s, 3),
    CTL(0x2002, 3, REC, I16, CO_V_CTL, twist_meas.wz_rad_s, 3),
    CTL(0x2002, 4, REC, I16, CO_V_CTL, slip_residual_rad_s, 3),
    SUB0(0x2003, REC, 3, 1),
    CTL(0x2003, 1, REC, I16, CO_V_CTL, force.fx_n, 1),
    CTL(0x2003, 2, REC, I16, CO_V_CTL, force.fy_n, 1),
    CTL(0x2003, 3, REC, I16, CO_V_CTL, force.mz_nm, 1),
    SUB0(0x2004, ARR, 4, 1),
    CTL(0x2004, 1, ARR, I16, CO_V_CTL, torques.tau_d_nm[0], 2),
    CTL(0x2004, 2, ARR, I16, CO_V_CTL, torques.tau_d_nm[1], 2),
    CTL(0x2004, 3, ARR, I16, CO_V_CTL, torques.tau_d_nm[2], 2),
    CTL(0x2004, 4, ARR, I16, CO_V_CTL, torques.tau_d_nm[3], 2),
    SUB0(0x2005, REC, 5, 1),
    SUB(0x2005, 1, REC, U8, RO | PDO | EVENT, CO_V_STATE, 0),
    SUB(0x2005, 2, REC, U16, RO | PDO | EVENT, CO_V_STATE, 0),
    SUB(0x2005, 3, REC, U16, RO | PDO | EVENT, CO_V_STATE, 0),
    SUB(0x2005, 4, REC, U8, RO | PDO, CO_V_STATE, 0),
    SUB(0x2005, 5, REC, U8, RO | PDO | EVENT, CO_V_STATE, 0),
};

#define N_OF(a) (sizeof(a) / sizeof((a)[0]))
#define N_COMMON N_OF(k_common)
_Static_assert(sizeof(agv_co_drive_t) < 256 && offsetof(agv_co_node_t, err_field) < 256 &&
                   sizeof(agv_control_output_t) < 256,
               "plain RAM objects need a byte offset");
_Static_assert(N_COMMON + N_OF(k_drive) < AGV_CO_MAP_DUMMY &&
                   N_COMMON + N_OF(k_vehicle) < AGV_CO_MAP_DUMMY,
               "row numbers must fit a mapping code below AGV_CO_MAP_DUMMY");

size_t agv_co_od_rows(agv_co_kind_t kind)
{
    return N_COMMON + (kind == AGV_CO_KIND_DRIVE ? N_OF(k_drive) : N_OF(k_vehicle));
}

const agv_co_od_row_t *agv_co_od_row(agv_co_kind_t kind, size_t row)
{
    if (row < N_COMMON) {
        return &k_common[row];
    }
    const size_t own = row - N_COMMON;
    if (kind == AGV_CO_KIND_DRIVE) {
        return own < N_OF(k_drive) ? &k_drive[own] : NULL;
    }
    return own < N_OF(k_vehicle) ? &k_vehicle[own] : NULL;
}

int agv_co_od_find(agv_co_kind_t kind, uint16_t index, uint8_t sub, uint8_t *i_off,
                   uint8_t *s_off, uint32_t *abort)
{
    const size_t n = agv_co_od_rows(kind);
    bool object = false;
    for (size_t r = 0; r < n; r++) {
        const agv_co_od_row_t *e = agv_co_od_row(kind, r);
        if (e == NULL) {
            break; /* r < rows: not reached */
        }
        if (index < e->index || index - e->index >= e->n_index) {
            continue;
        }
        object = true;
        if (sub >= e->sub && sub - e->sub < e->n_sub) {
            if (i_off != NULL) {
                *i_off = (uint8_t)(index - e->index);
            }
            if (s_off != NULL) {
                *s_off = (uint8_t)(sub - e->sub);
            }
            return (int)r;
        }
    }
    if (abort != NULL) {
        *abort = object ? CO_ABORT_NO_SUB : CO_ABORT_NO_OBJECT;
    }
    return -1;
}

uint8_t agv_co_type_size(uint8_t type)
{
    switch (type) {
    case AGV_CO_BOOLEAN:
    case AGV_CO_INTEGER8:
    case AGV_CO_UNSIGNED8:
        return 1;
    case AGV_CO_INTEGER16:
    case AGV_CO_UNSIGNED16:
        return 2;
    case AGV_CO_INTEGER32:
    case AGV_CO_UNSIGNED32:
        return 4;
    default:
        return 0;
    }
}

const char *agv_co_od_string(agv_co_kind_t kind, size_t row)
{
    const agv_co_od_row_t *e = agv_co_od_row(kind, row);
    if (e == NULL || e->var != CO_V_STRING) {
        return NULL;
    }
    switch (e->index) {
    case 0x1008:
        return kind == AGV_CO_KIND_DRIVE ? "MHeLFAGV wheel drive" : "MHeLFAGV vehicle";
    case 0x1009:
        return "STM32F405 wheel controller";
    default:
        return "CANopen 1.0";
    }
}

uint32_t agv_co_od_default(agv_co_kind_t kind, size_t row, uint8_t i_off, uint8_t s_off)
{
    const agv_co_od_row_t *e = agv_co_od_row(kind, row);
    if (e == NULL) {
        return 0u;
    }
    const bool drive = kind == AGV_CO_KIND_DRIVE;
    const uint8_t k = drive ? 1u : AGV_CO_VEHICLE;
    agv_co_pdo_cfg_t cfg;
    switch (e->var) {
    case CO_V_RPDO_COBID:
    case CO_V_RPDO_TYPE:
    case CO_V_RPDO_EVENT:
    case CO_V_RPDO_MAP_N:
    case CO_V_RPDO_MAP:
    case CO_V_TPDO_COBID:
    case CO_V_TPDO_TYPE:
    case CO_V_TPDO_INHIBIT:
    case CO_V_TPDO_EVENT:
    case CO_V_TPDO_MAP_N:
    case CO_V_TPDO_MAP: {
        const bool rx = e->var <= CO_V_RPDO_MAP;
        co_pdo_default_cfg(k, rx, i_off, &cfg);
        return co_pdo_cfg_value(k, rx, &cfg, e->var, s_off);
    }
    default:
        break;
    }
    if (e->index == 0x1000) {
        return drive ? 0x00000192u : 0u; /* CiA 402 / no profile */
    }
    if (e->index == 0x1018 && e->sub == 2) {
        return drive ? 0x00000402u : 0x00000301u; /* product code */
    }
    return e->def;
}

bool agv_co_od_entry_at(agv_co_kind_t kind, size_t index, agv_co_od_entry_t *out)
{
    size_t k = index;
    const size_t n = agv_co_od_rows(kind);
    for (size_t r = 0; r < n; r++) {
        const agv_co_od_row_t *e = agv_co_od_row(kind, r);
        if (e == NULL) {
            break; /* r < rows: not reached */
        }
        const size_t count = (size_t)e->n_sub * e->n_index;
        if (k >= count) {
            k -= count;
            continue;
        }
        const uint8_t i_off = (uint8_t)(k / e->n_sub);
        const uint8_t s_off = (uint8_t)(k % e->n_sub);
        *out = (agv_co_od_entry_t){.index = (uint16_t)(e->index + i_off),
                                   .sub = (uint8_t)(e->sub + s_off),
                                   .otype = e->otype,
                                   .type = e->type,
                                   .attr = e->attr,
                                   .def = agv_co_od_default(kind, r, i_off, s_off),
                                   .low = 0,
                                   .high = e->high,
                                   .row = (uint16_t)r};
        return true;
    }
    return false;
}
