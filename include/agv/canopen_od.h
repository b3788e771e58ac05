/*
 * The CANopen object dictionary: data types, access codes and the const
 * tables that describe every object of the two node types (CiA 301 vehicle
 * node, CiA 402 wheel drive).
 *
 * The tables in src/canopen_od.c are the firmware's side of the single
 * source of truth; docs/canopen/vehicle.eds and docs/canopen/drive.eds are
 * the integrator's side, and tests/canopen/test_eds.py checks that both
 * describe the same objects (index, sub-index, object type, data type,
 * access, PDO mapping, default and limits), in both directions.
 *
 * One row describes one sub-object, or a run of sub-objects (n_sub
 * consecutive sub-indices) and of objects (n_index consecutive indices,
 * the four PDO parameter sets) that share their attributes. PDO-mappable
 * rows are always single sub-objects: a PDO mapping entry is stored as the
 * row number (agv_co_map_code_t).
 */
#ifndef AGV_CANOPEN_OD_H
#define AGV_CANOPEN_OD_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* CiA 301 data types (the EDS DataType codes). */
typedef enum {
    AGV_CO_BOOLEAN = 0x01,
    AGV_CO_INTEGER8 = 0x02,
    AGV_CO_INTEGER16 = 0x03,
    AGV_CO_INTEGER32 = 0x04,
    AGV_CO_UNSIGNED8 = 0x05,
    AGV_CO_UNSIGNED16 = 0x06,
    AGV_CO_UNSIGNED32 = 0x07,
    AGV_CO_VISIBLE_STRING = 0x09
} agv_co_type_t;

/* EDS ObjectType codes. */
typedef enum {
    AGV_CO_OBJ_VAR = 0x7,
    AGV_CO_OBJ_ARRAY = 0x8,
    AGV_CO_OBJ_RECORD = 0x9
} agv_co_objtype_t;

/* Row attributes (agv_co_od_row_t.attr). */
#define AGV_CO_ACCESS_MASK 0x03u
#define AGV_CO_RO          0x00u /* read only, may change (measured, state) */
#define AGV_CO_WO          0x01u
#define AGV_CO_RW          0x02u
#define AGV_CO_CONST       0x03u /* read only, never changes */
#define AGV_CO_PDO         0x04u /* mappable: readable ones into TPDOs, writable ones into RPDOs */
#define AGV_CO_NODEID      0x08u /* default = $NODEID + def */
#define AGV_CO_STORE       0x10u /* saved by 0x1010, reloaded at reset and boot */
#define AGV_CO_EVENT       0x20u /* a change triggers event-driven TPDOs that map it */
#define AGV_CO_LIMITS      0x40u /* low..high apply (EDS LowLimit / HighLimit) */

/* The two kinds of logical node. */
typedef enum {
    AGV_CO_KIND_VEHICLE = 0,
    AGV_CO_KIND_DRIVE = 1
} agv_co_kind_t;

typedef struct {
    uint16_t index;
    uint8_t sub;     /* first sub-index */
    uint8_t n_sub;   /* consecutive sub-indices sharing the row (>= 1) */
    uint8_t n_index; /* consecutive indices sharing the row (>= 1) */
    uint8_t otype;   /* agv_co_objtype_t of the object */
    uint8_t type;    /* agv_co_type_t */
    uint8_t attr;    /* AGV_CO_* */
    uint8_t var;     /* where the value lives (src/canopen_internal.h) */
    uint8_t high;    /* with AGV_CO_LIMITS the value range is 0..high */
    uint8_t field;   /* byte offset of a plain RAM object in its struct */
    uint32_t def;    /* default (bits); families compute theirs (agv_co_od_default) */
} agv_co_od_row_t;

/* A PDO mapping entry as stored: 0 none, 1.. = row number + 1 (rows of the
 * common table first, then the node type's), AGV_CO_MAP_DUMMY + data type
 * for a dummy entry (RPDOs only). */
typedef uint8_t agv_co_map_code_t;
#define AGV_CO_MAP_DUMMY 0xF0u

/* Rows of a node kind: the common communication rows, then the kind's
 * own; row numbers run over both. */
size_t agv_co_od_rows(agv_co_kind_t kind);
const agv_co_od_row_t *agv_co_od_row(agv_co_kind_t kind, size_t row);

/* Finds (index, sub). Returns the row number, or -1 with *abort set to
 * 0x06020000 (no such object) or 0x06090011 (no such sub-index). *i_off
 * and *s_off give the position inside a family row. Outputs may be NULL. */
int agv_co_od_find(agv_co_kind_t kind, uint16_t index, uint8_t sub, uint8_t *i_off,
                   uint8_t *s_off, uint32_t *abort);

/* Size in bytes of a row's values (strings: their length, see
 * agv_co_od_string). */
uint8_t agv_co_type_size(uint8_t type);

/* The default of one concrete sub-object, without the node-id (add it when
 * AGV_CO_NODEID is set). */
uint32_t agv_co_od_default(agv_co_kind_t kind, size_t row, uint8_t i_off, uint8_t s_off);

/* The const strings (0x1008, 0x1009, 0x100A) of a node kind; NULL if the
 * row is not a string. */
const char *agv_co_od_string(agv_co_kind_t kind, size_t row);

/* Every concrete sub-object of a kind, in table order, for dumps and
 * tests: k = 0, 1, ... until it returns false. */
typedef struct {
    uint16_t index;
    uint8_t sub;
    uint8_t otype;
    uint8_t type;
    uint8_t attr;
    uint32_t def;       /* without node-id */
    uint32_t low;  /* valid when attr has AGV_CO_LIMITS */
    uint32_t high;
    uint16_t row;
} agv_co_od_entry_t;

bool agv_co_od_entry_at(agv_co_kind_t kind, size_t k, agv_co_od_entry_t *e);

#endif /* AGV_CANOPEN_OD_H */
