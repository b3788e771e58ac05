/*
 * What the parts of the CANopen stack share (src/canopen*.c); not a public
 * header. Logical node k: 0 = vehicle, 1..4 = drive of wheel Wk (drive
 * state in co->drive[k - 1]).
 */
#ifndef AGV_CANOPEN_INTERNAL_H
#define AGV_CANOPEN_INTERNAL_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/canopen.h"

/* ---- where an object's value lives (agv_co_od_row_t.var) --------------------- */
enum {
    CO_V_CONST = 0,
    CO_V_STRING,
    CO_V_NODE_FIELD,  /* plain field of agv_co_node_t (row.field) */
    CO_V_DRIVE_FIELD, /* plain field of agv_co_drive_t (row.field) */
    CO_V_ERROR_REGISTER,
    CO_V_ERR_COUNT,
    CO_V_ERR_FIELD,
    CO_V_STORE,
    CO_V_RESTORE,
    CO_V_HB_CONSUMER,
    CO_V_HB_PRODUCER,
    CO_V_RPDO_COBID,
    CO_V_RPDO_TYPE,
    CO_V_RPDO_EVENT,
    CO_V_RPDO_MAP_N,
    CO_V_RPDO_MAP,
    CO_V_TPDO_COBID,
    CO_V_TPDO_TYPE,
    CO_V_TPDO_INHIBIT,
    CO_V_TPDO_EVENT,
    CO_V_TPDO_MAP_N,
    CO_V_TPDO_MAP,
    /* measured: a float of the control output (row.field = its offset,
     * row.high = the power of ten of the scale), saturated to the type */
    CO_V_CTL,
    CO_V_CTL_WHEEL,   /* the same, the drive's wheel element of an array */
    /* drive (besides its plain fields) */
    CO_V_CONTROLWORD,
    CO_V_STATUSWORD,
    CO_V_VEL_DEMAND,
    CO_V_CURRENT_ACTUAL,
    CO_V_TARGET,
    /* vehicle (the sub-index selects the field) */
    CO_V_TWIST_CMD,
    CO_V_STATE
};

/* ---- abort codes (CiA 301) ---------------------------------------------------- */
#define CO_ABORT_TOGGLE        0x05030000u
#define CO_ABORT_TIMEOUT       0x05040000u
#define CO_ABORT_COMMAND       0x05040001u
#define CO_ABORT_UNSUPPORTED   0x06010000u
#define CO_ABORT_WRITE_ONLY    0x06010001u
#define CO_ABORT_READ_ONLY     0x06010002u
#define CO_ABORT_NO_OBJECT     0x06020000u
#define CO_ABORT_NOT_MAPPABLE  0x06040041u
#define CO_ABORT_PDO_LENGTH    0x06040042u
#define CO_ABORT_INCOMPATIBLE  0x06040043u
#define CO_ABORT_TYPE_LENGTH   0x06070010u
#define CO_ABORT_TOO_LONG      0x06070012u
#define CO_ABORT_TOO_SHORT     0x06070013u
#define CO_ABORT_NO_SUB        0x06090011u
#define CO_ABORT_INVALID       0x06090030u
#define CO_ABORT_TOO_HIGH      0x06090031u
#define CO_ABORT_TOO_LOW       0x06090032u
#define CO_ABORT_GENERAL       0x08000000u
#define CO_ABORT_STORE         0x08000020u
#define CO_ABORT_STATE         0x08000022u

/* ---- flags ------------------------------------------------------------------------ */
#define AGV_CO_PEND_BOOTUP    0x01u /* boot-up message to send */
#define AGV_CO_PEND_HEARTBEAT 0x02u

#define AGV_CO_RPDO_PENDING   0x01u /* synchronous data waiting for SYNC */
#define AGV_CO_RPDO_SEEN      0x02u /* deadline monitoring runs */

#define AGV_CO_TPDO_QUEUED    0x01u /* to send in this tick (or the next) */
#define AGV_CO_TPDO_EVENT     0x02u /* acyclic synchronous: an event since the last SYNC */

#define AGV_CO_DRV_RESET_REQ  0x01u /* fault reset asked (rising edge of bit 7) */
#define AGV_CO_DRV_REFUSED    0x02u /* the last enable operation was refused (warning) */
#define AGV_CO_DRV_FRESH      0x04u /* 0x60FF written since the base was enabled */
#define AGV_CO_DRV_COMM_FAULT 0x08u /* in FAULT because of a lost connection */
#define AGV_CO_DRV_SLOW_STOP  0x10u /* the stop ramp uses 0x6084 (option codes 1/5) */

#define CO_COBID_INVALID 0x80000000u
#define CO_COBID_NO_RTR  0x40000000u
#define CO_COBID_FRAME   0x20000000u

#define CO_SAVE_SIGNATURE 0x65766173u /* "save" */
#define CO_LOAD_SIGNATURE 0x64616F6Cu /* "load" */

/* ---- error sources (agv_co_node_t.errors): bit = source ------------------------- */
enum {
    CO_ERR_DEVICE_FIRST = 0, /* bits 0..11: the node's AGV_FAULT_* bits */
    CO_ERR_HEARTBEAT = 16,   /* a consumed heartbeat timed out */
    CO_ERR_RPDO_TIMEOUT = 17,
    CO_ERR_RPDO_SHORT = 18,  /* until an RPDO of the right length arrives */
    CO_ERR_RPDO_LONG = 19,
    CO_ERR_SYNC_LENGTH = 20, /* until a SYNC of the right length arrives */
    CO_ERR_CAN_PASSIVE = 21
};

static inline bool co_is_drive(uint8_t k) { return k >= 1u && k <= AGV_CO_DRIVES; }
static inline agv_co_kind_t co_kind(uint8_t k)
{
    return k == AGV_CO_VEHICLE ? AGV_CO_KIND_VEHICLE : AGV_CO_KIND_DRIVE;
}
static inline uint8_t co_node_id(const agv_co_t *co, uint8_t k)
{
    return (uint8_t)(co->base_id + k);
}
static inline bool co_elapsed(uint32_t now, uint32_t since, uint32_t span_us)
{
    return now - since >= span_us;
}

static inline void co_put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}
static inline uint32_t co_get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}
/* Sign- or zero-extends the low `size` bytes of v (as read from the bus). */
uint32_t co_extend(uint8_t type, uint32_t v);
static inline uint32_t co_sat_inc(uint32_t v) { return v == UINT32_MAX ? v : v + 1u; }

/* ---- object values (canopen_access.c) -------------------------------------------- */

/* Writes that are only checked (PDO data is checked as a whole before any
 * of it is applied). */
#define CO_SET_CHECK 0x01u
#define CO_SET_PDO   0x02u /* written by an RPDO (no SDO-only side effects) */

/* The current value of a concrete sub-object (not strings). Returns 0 or
 * the abort code. */
uint32_t co_read(const agv_co_t *co, uint8_t k, size_t row, uint8_t i_off, uint8_t s_off,
                 const agv_co_view_t *v, uint32_t *value);
/* Checks and writes (limits, then the object's own rules). Returns 0 or
 * the abort code. */
uint32_t co_write(agv_co_t *co, uint8_t k, size_t row, uint8_t i_off, uint8_t s_off,
                  uint32_t value, const agv_co_view_t *v, uint8_t how);
/* Sets every object of node k within `scope` (AGV_CO_RESET_*) to its
 * default. */
void co_defaults(agv_co_t *co, uint8_t k, uint8_t scope);

/* ---- PDO (canopen_pdo.c) ---------------------------------------------------------- */
#define CO_SET_LOAD  0x04u /* loaded from storage: the valid-bit order rules do not apply */

/* The mapping word (index << 16 | sub << 8 | bits) of a stored entry. */
uint32_t co_pdo_map_word(agv_co_kind_t kind, agv_co_map_code_t code);
/* The value of a PDO parameter (var CO_V_RPDO_* / CO_V_TPDO_*) in cfg. */
uint32_t co_pdo_cfg_value(uint8_t k, bool rx, const agv_co_pdo_cfg_t *cfg, uint8_t var,
                          uint8_t s_off);
uint32_t co_pdo_write_comm(agv_co_t *co, uint8_t k, bool rx, uint8_t p, uint8_t sub,
                           uint32_t value, uint8_t how);
uint32_t co_pdo_write_map(agv_co_t *co, uint8_t k, bool rx, uint8_t p, uint8_t sub,
                          uint32_t value, uint8_t how);
void co_pdo_default_cfg(uint8_t k, bool rx, uint8_t p, agv_co_pdo_cfg_t *cfg);
bool co_pdo_rx(agv_co_t *co, const agv_can_frame_t *f, const agv_co_view_t *v);
void co_sync(agv_co_t *co, const agv_can_frame_t *f, const agv_co_view_t *v);
void co_pdo_timers(agv_co_t *co, uint8_t k, const agv_co_view_t *v);
bool co_tpdo_build(agv_co_t *co, uint8_t k, uint8_t p, const agv_co_view_t *v,
                   agv_can_frame_t *f);
void co_pdo_nmt_changed(agv_co_t *co, uint8_t k);

/* ---- SDO (canopen_sdo.c) ---------------------------------------------------------- */
void co_sdo_rx(agv_co_t *co, uint8_t k, const agv_can_frame_t *f, const agv_co_view_t *v);
void co_sdo_timers(agv_co_t *co, uint8_t k);

/* ---- NMT and heartbeat (canopen_nmt.c) -------------------------------------------- */
void co_nmt_rx(agv_co_t *co, const agv_can_frame_t *f);
bool co_heartbeat_rx(agv_co_t *co, const agv_can_frame_t *f);
void co_nmt_enter(agv_co_t *co, uint8_t k, uint8_t state);
void co_heartbeat_timers(agv_co_t *co, uint8_t k, const agv_co_view_t *v);
/* The error behaviour of 0x1029 after a communication error. */
void co_comm_error(agv_co_t *co, uint8_t k);
uint32_t co_hb_consumer_write(agv_co_t *co, uint8_t k, uint8_t s_off, uint32_t value,
                              uint8_t how);

/* ---- EMCY (canopen_emcy.c) -------------------------------------------------------- */
void co_error_set(agv_co_t *co, uint8_t k, uint8_t source, bool active);
uint8_t co_error_register(const agv_co_node_t *n);
uint16_t co_error_code(uint8_t source);
bool co_emcy_build(agv_co_t *co, uint8_t k, const agv_co_view_t *v, agv_can_frame_t *f);
void co_emcy_device(agv_co_t *co, uint16_t faults, uint8_t bus_state);

/* ---- CiA 402 (canopen_402.c) ------------------------------------------------------ */
void co_402_init(agv_co_drive_t *d);
void co_402_controlword(agv_co_t *co, uint8_t k, uint16_t cw, const agv_co_view_t *v);
uint16_t co_402_statusword(const agv_co_t *co, uint8_t k, const agv_co_view_t *v);
void co_402_connection_lost(agv_co_t *co, uint8_t k, uint16_t code);
void co_402_fault(agv_co_drive_t *d, uint16_t code);
void co_402_step(agv_co_t *co, uint8_t k, const agv_co_view_t *v, bool at_rest);
/* Protocol v1 took the base, or disabled it while CANopen had it: drives
 * that were moving it leave operation enabled. */
void co_402_follow_base(agv_co_t *co, const agv_co_view_t *v);
int32_t co_402_demand(const agv_co_t *co, uint8_t k, const agv_co_view_t *v);
/* The target the drive asks for [mrad/s]: 0x60FF within 0x607F, 0 when
 * halted or not in operation enabled. */
int32_t co_402_target(const agv_co_t *co, uint8_t k);

/* ---- motion (canopen_motion.c) ---------------------------------------------------- */
void co_motion(agv_co_t *co, const agv_co_view_t *v, agv_co_motion_t *m);
bool co_at_rest(const agv_co_view_t *v);

#endif /* AGV_CANOPEN_INTERNAL_H */
