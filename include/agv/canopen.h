/*
 * CANopen next to protocol v1: five logical CANopen nodes on one board.
 *
 *   canopen_node_id       the vehicle node (CiA 301, manufacturer objects:
 *                         body twist command, pose, twist, wrench, wheel
 *                         torques, state)
 *   canopen_node_id + k   the CiA 402 drive of wheel Wk (k = 1..4), profile
 *                         velocity mode
 *
 * Every node has its own NMT state, heartbeat producer and consumers, EMCY
 * producer with error register and history, SDO server (expedited,
 * segmented, abort), four RPDOs and four TPDOs with communication and
 * mapping parameters. The SYNC consumer is shared. docs/canopen.md is the
 * integrator's page; docs/canopen/vehicle.eds and drive.eds describe the dictionaries.
 *
 * Pure core code like the rest: no HAL, no globals, no allocation. The
 * node (src/node_canopen.c) hands it every received frame that is not a
 * protocol v1 identifier, calls agv_co_step() once per tick with a view of
 * the node (agv_co_view_t), applies what it asks (agv_co_motion_t) through
 * the node's own command intake, and lets it emit at most
 * AGV_NODE_TX_CO_MAX frames per tick.
 *
 * Implemented in src/canopen.c (init, frame dispatch, step, emission,
 * filters), canopen_od.c (dictionary), canopen_access.c (object values),
 * canopen_sdo.c, canopen_nmt.c (NMT, heartbeat, error behaviour),
 * canopen_pdo.c (PDOs, SYNC), canopen_emcy.c, canopen_402.c (drive state
 * machine), canopen_motion.c (who owns the motion) and canopen_store.c
 * (store / restore of the parameters).
 */
#ifndef AGV_CANOPEN_H
#define AGV_CANOPEN_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "agv/can_frame.h"
#include "agv/canopen_od.h"
#include "agv/control.h"
#include "agv/wheels.h"

#define AGV_CO_NODES 5           /* vehicle + four drives */
#define AGV_CO_VEHICLE 0         /* logical node 0; drives are 1..4 (= wheel) */
#define AGV_CO_DRIVES AGV_WHEEL_COUNT
#define AGV_CO_NODE_ID_DEFAULT 0x20u
#define AGV_CO_NODE_ID_MAX 0x6Bu /* base + 4 <= 0x6F: below protocol v1's 0x70.. */
#define AGV_CO_RPDOS 4
#define AGV_CO_TPDOS 4
#define AGV_CO_MAP_MAX 8         /* mapping entries per PDO */
#define AGV_CO_HB_CONSUMERS 2    /* 0x1016 sub 1..2 */
#define AGV_CO_ERR_HISTORY 4     /* 0x1003 sub 1..4 */
#define AGV_CO_FILTERS_MAX 7     /* agv_co_filters() */
#define AGV_CO_SDO_TIMEOUT_US 1000000u /* segmented transfer: next segment within */

/* NMT states (the heartbeat byte). */
typedef enum {
    AGV_CO_NMT_INITIALISING = 0x00,
    AGV_CO_NMT_STOPPED = 0x04,
    AGV_CO_NMT_OPERATIONAL = 0x05,
    AGV_CO_NMT_PRE_OPERATIONAL = 0x7F
} agv_co_nmt_t;

/* CiA 402 power states. */
typedef enum {
    AGV_CO_402_NOT_READY = 0,
    AGV_CO_402_SWITCH_ON_DISABLED = 1,
    AGV_CO_402_READY_TO_SWITCH_ON = 2,
    AGV_CO_402_SWITCHED_ON = 3,
    AGV_CO_402_OPERATION_ENABLED = 4,
    AGV_CO_402_QUICK_STOP_ACTIVE = 5,
    AGV_CO_402_FAULT_REACTION_ACTIVE = 6,
    AGV_CO_402_FAULT = 7
} agv_co_402_state_t;

/* Who owns the motion (vehicle node 0x2005 sub5). */
typedef enum {
    AGV_CO_OWNER_NONE = 0,
    AGV_CO_OWNER_V1 = 1,      /* protocol v1 enabled the base */
    AGV_CO_OWNER_DRIVES = 2,  /* the four drives' target velocities */
    AGV_CO_OWNER_VEHICLE = 3  /* the vehicle node's twist command */
} agv_co_owner_t;

/* ---- state ------------------------------------------------------------------ */

typedef struct {
    uint32_t cob_id;    /* sub1 */
    uint16_t event_ms;  /* sub5: TPDO period / RPDO deadline */
    uint16_t inhibit;   /* sub3 (TPDO), 100 us */
    uint8_t type;       /* sub2: transmission type */
    uint8_t map_n;      /* mapping sub0 */
    agv_co_map_code_t map[AGV_CO_MAP_MAX];
} agv_co_pdo_cfg_t;

typedef struct {
    agv_co_pdo_cfg_t cfg;
    uint32_t last_rx_us;
    uint8_t data[8];    /* synchronous RPDO: applied at the next SYNC */
    uint8_t flags;      /* AGV_CO_RPDO_* (src/canopen_internal.h) */
} agv_co_rpdo_t;

typedef struct {
    agv_co_pdo_cfg_t cfg;
    uint32_t last_tx_us;
    uint32_t next_event_us;
    uint8_t last[8];    /* last payload sent (change of the event objects) */
    uint8_t sync_count;
    uint8_t flags;      /* AGV_CO_TPDO_* */
} agv_co_tpdo_t;

typedef struct {
    uint8_t state;      /* idle, segmented download, segmented upload */
    uint8_t toggle;
    uint16_t index;
    uint8_t sub;
    uint8_t len;        /* bytes moved so far */
    uint8_t size;       /* bytes of the transfer */
    uint8_t buf[4];
    uint32_t since_us;  /* last frame of a segmented transfer */
    agv_can_frame_t rsp;
    bool rsp_pending;
    bool storage_wait;  /* 0x1010 / 0x1011 download answered when stored */
} agv_co_sdo_t;

typedef struct {
    uint32_t entry;     /* 0x1016 sub: node-id << 16 | time ms */
    uint32_t last_us;
    bool active;        /* monitoring runs (a heartbeat was received) */
    bool lost;          /* timed out, not back yet */
} agv_co_hb_consumer_t;

typedef struct {
    uint8_t nmt;              /* agv_co_nmt_t */
    uint8_t pending;          /* AGV_CO_PEND_* */
    uint8_t error_behaviour;  /* 0x1029 sub1 */
    uint8_t err_n;            /* 0x1003 sub0 */
    uint16_t hb_producer_ms;  /* 0x1017 */
    uint16_t emcy_inhibit;    /* 0x1015, 100 us */
    uint32_t hb_next_us;
    uint32_t errors;          /* active error sources (AGV_CO_ERR_*) */
    uint32_t reported;        /* of those, sent as EMCY */
    uint32_t emcy_last_us;
    uint32_t err_field[AGV_CO_ERR_HISTORY];
    agv_co_hb_consumer_t hb[AGV_CO_HB_CONSUMERS];
    agv_co_sdo_t sdo;
    agv_co_rpdo_t rpdo[AGV_CO_RPDOS];
    agv_co_tpdo_t tpdo[AGV_CO_TPDOS];
} agv_co_node_t;

typedef struct {
    uint8_t state;            /* agv_co_402_state_t */
    uint8_t flags;            /* AGV_CO_DRV_* */
    uint16_t controlword;     /* 0x6040 */
    uint16_t error_code;      /* 0x603F */
    uint16_t vel_window;      /* 0x606D, mrad/s */
    uint16_t vel_threshold;   /* 0x606F, mrad/s */
    int16_t abort_option;     /* 0x6007 */
    int16_t qs_option;        /* 0x605A */
    int16_t fault_reaction;   /* 0x605E */
    int8_t mode;              /* 0x6060 */
    int32_t target;           /* 0x60FF, mrad/s */
    uint32_t max_vel;         /* 0x607F, mrad/s */
    uint32_t accel;           /* 0x6083, mrad/s^2 */
    uint32_t decel;           /* 0x6084 */
    uint32_t qs_decel;        /* 0x6085 */
    uint32_t target_us;       /* last write of 0x60FF */
} agv_co_drive_t;

typedef struct {
    int16_t vx;               /* 0x2000 sub1: mm/s */
    int16_t vy;               /* 0x2000 sub2: mm/s */
    int16_t wz;               /* 0x2000 sub3: mrad/s */
    uint8_t frame;            /* 0x2000 sub4: 0 body, 1 world */
    bool written;             /* written since the base was enabled */
    uint32_t written_us;
} agv_co_vehicle_t;

/* Frames refused, by reason (never applied). */
typedef struct {
    uint32_t nmt;        /* bad NMT frame (length, command) */
    uint32_t sdo;        /* SDO requests answered with an abort */
    uint32_t pdo;        /* RPDO of the wrong length or with a value out of range */
    uint32_t sync;       /* SYNC of a wrong length */
    uint32_t tx_deferred; /* frames that waited a tick for the budget */
} agv_co_counters_t;

typedef struct {
    bool enabled;             /* parameter canopen_enable */
    uint8_t base_id;          /* parameter canopen_node_id */
    uint8_t emit_next;        /* round robin over the nodes */
    uint8_t owner;            /* agv_co_owner_t, as last decided */
    uint8_t reset[AGV_CO_NODES]; /* NMT reset waiting for the stored image (AGV_CO_RESET_*) */
    bool save_request;        /* 0x1010 / 0x1011 written: the node stores */
    bool restore_defaults;    /* the save drops the CANopen objects (0x1011) */
    bool storage_busy;
    uint8_t bus_state;        /* as last seen (bus-off is a communication error) */
    uint32_t now_us;
    agv_co_node_t node[AGV_CO_NODES];
    agv_co_drive_t drive[AGV_CO_DRIVES];
    agv_co_vehicle_t vehicle;
    agv_co_counters_t rejects;
} agv_co_t;

/* ---- what the node tells the stack, and what the stack asks of it --------- */

typedef struct {
    uint32_t now_us;
    uint32_t cmd_timeout_us;
    uint8_t v1_state;         /* agv_can_ctrl_state_t */
    uint8_t owner;            /* AGV_CO_OWNER_V1 / _DRIVES / _VEHICLE while ENABLED, else NONE */
    uint16_t faults;          /* AGV_FAULT_* latched */
    uint16_t warnings;
    uint8_t bus_state;        /* agv_bus_state_t */
    bool cmd_timed_out;       /* the command watchdog expired */
    bool supply_ok;           /* supply within the voltage limits */
    bool enable_blocked;      /* the node cannot enable now (FAULT, v1 owns) */
    const agv_control_output_t *ctl; /* last control output */
    const float *current_a;   /* last measured currents, AGV_WHEEL_COUNT */
} agv_co_view_t;

typedef enum {
    AGV_CO_REQ_NONE = 0,
    AGV_CO_REQ_ENABLE = 1,    /* all four drives reached operation enabled */
    AGV_CO_REQ_DISABLE = 2    /* CANopen gives the base up: bridges off */
} agv_co_request_t;

typedef struct {
    uint8_t request;          /* agv_co_request_t */
    bool command;             /* kind/twist/wheels below are CANopen's command now */
    bool fresh;               /* it was written in this tick: feed the watchdog */
    bool stop;                /* ramp to standstill (quick stop, fault reaction) */
    bool clear_faults;        /* a drive's fault reset: clear the latched faults */
    agv_cmd_kind_t kind;
    agv_twist_t twist;
    float wheels_rad_s[AGV_WHEEL_COUNT];
    agv_wheel_limits_t limits;
} agv_co_motion_t;

/* ---- API -------------------------------------------------------------------- */

/* Everything to its default, NMT initialising: boot-up follows on the
 * first step. base_id outside 1..AGV_CO_NODE_ID_MAX disables the stack. */
void agv_co_init(agv_co_t *co, bool enabled, uint8_t base_id);

/* One received frame. Returns true when it was CANopen's (NMT, SYNC, or a
 * COB-ID of one of the five nodes or of a consumed heartbeat). */
bool agv_co_rx(agv_co_t *co, const agv_can_frame_t *f, const agv_co_view_t *v);

/* Once per tick after the frames: timers, supervision, the drive state
 * machines, and the command to apply. */
void agv_co_step(agv_co_t *co, const agv_co_view_t *v, agv_co_motion_t *m);

/* After the node's state update: the drives follow a node that faulted or
 * was disabled by protocol v1. */
void agv_co_follow_node(agv_co_t *co, const agv_co_view_t *v);

/* Writes at most cap frames; what does not fit waits for the next tick.
 * Returns the count. */
uint8_t agv_co_emit(agv_co_t *co, const agv_co_view_t *v, agv_can_frame_t *out, uint8_t cap);

/* Acceptance filters the stack needs with these settings: (id & mask) ==
 * match. Returns the count (AGV_CO_FILTERS_MAX; 0 when disabled). */
size_t agv_co_filters(bool enabled, uint8_t base_id, uint16_t *match, uint16_t *mask,
                      size_t cap);

/* The result of a storage request (0 or -errno): answers 0x1010 / 0x1011. */
void agv_co_storage_done(agv_co_t *co, int result);

/* ---- stored objects (canopen_store.c) ----------------------------------------
 * The objects with AGV_CO_STORE that differ from their defaults, as
 * entries of the parameter image (agv/param_store.h): id = 0xC000 |
 * logical node << 8 | sub-index, aux = index, value = the bits. */
#define AGV_CO_STORE_ID_BASE 0xC000u

/* Walks the stored entries: start with a zeroed cursor, each call yields
 * the next one; false at the end (at once with co->restore_defaults). */
typedef struct {
    uint8_t node;
    uint8_t i_off;
    uint8_t s_off;
    uint16_t row;
} agv_co_store_cursor_t;
bool agv_co_store_next(const agv_co_t *co, agv_co_store_cursor_t *c, uint16_t *id,
                       uint16_t *aux, uint32_t *value);

/* Loads one stored entry (through the same checks as an SDO write);
 * `scope` limits it (AGV_CO_RESET_* bits per node, AGV_CO_SCOPE_ALL at boot).
 * Returns 0 or the abort code. */
#define AGV_CO_RESET_COMM 0x01u /* 0x1000..0x1FFF */
#define AGV_CO_RESET_APP  0x02u /* 0x2000..0x9FFF */
uint32_t agv_co_store_load(agv_co_t *co, uint16_t id, uint16_t aux, uint32_t value,
                           const uint8_t scope[AGV_CO_NODES]);

/* True while an NMT reset waits for the stored image: the node asks the
 * application (agv_node_output_t.load_stored). */
bool agv_co_reset_pending(const agv_co_t *co);
/* Completes the pending resets: objects of their scope to defaults (the
 * caller then loads the stored entries with agv_co_store_load and the
 * scopes it got here), boot-up follows. Fills scope and clears the
 * requests. */
void agv_co_reset_begin(agv_co_t *co, uint8_t scope[AGV_CO_NODES]);

#endif /* AGV_CANOPEN_H */
