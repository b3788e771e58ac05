/*
 * The CAN node: everything the firmware decides, as one pure step function.
 *
 * Per tick the application layer (src/app/app.c, the only HAL caller)
 * collects the received frames and sensor readings into agv_node_input_t,
 * calls agv_node_step(), and applies agv_node_output_t: bridge mode and
 * duties, frames to send, storage and bus-recovery requests, LED. The node
 * owns the state machine, the command watchdog, E2E checking, the parameter
 * service, the control step and the telemetry schedule. No HAL, no clock:
 * time enters only as the tick count, so host tests drive it directly.
 *
 * State machine:  BOOT -> IDLE (outputs off) <-> ENABLED;  IDLE <-> IDENTIFY
 * (motor identification, agv/motor_ident.h);  any -> FAULT (latched,
 * outputs off) -> IDLE on clear_faults once no fault condition remains. See
 * docs/can-protocol.md for the behaviour on every input.
 *
 * Implemented in src/node.c (init, the step, the state machine),
 * src/node_commands.c (command intake), src/node_params.c (parameter
 * service), src/node_supervision.c (faults, bus, watchdog, warnings),
 * src/node_telemetry.c (schedule and messages) and src/node_ident.c (the
 * identification mode).
 */
#ifndef AGV_NODE_H
#define AGV_NODE_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/can_frame.h"
#include "agv/can_protocol.h"
#include "agv/canopen.h"
#include "agv/control.h"
#include "agv/motor_ident.h"
#include "agv/params.h"
#include "agv/status_bits.h"

/* AGV_FAULT_* and AGV_WARN_* come from the tables in agv/status_bits.h. */

#define AGV_NODE_RX_MAX 16 /* frames handled per tick; the rest wait */
#define AGV_NODE_PARAM_QUEUE 8 /* PARAM_REQ waiting to be served, one per tick */

typedef struct {
    uint32_t crc;
    uint32_t counter;   /* repeated or jumped alive counter */
    uint32_t dlc;
    uint32_t range;     /* bad enum, reserved bits, NaN marker, non-finite param */
    uint32_t unknown;   /* our node id, but no such message (or one we send) */
    uint32_t state;     /* valid command refused in this state */
    uint32_t clamped;   /* command accepted but limited (wheel-speed saturation) */
} agv_node_rejects_t;

/* The E2E-protected commands, one receiver state each. */
typedef enum {
    AGV_NODE_E2E_MODE = 0,  /* MODE_CMD */
    AGV_NODE_E2E_TWIST = 1, /* TWIST_CMD */
    AGV_NODE_E2E_WHEEL = 2, /* WHEEL_CMD */
    AGV_NODE_E2E_COUNT
} agv_node_e2e_slot_t;

/* Entries of the telemetry schedule (the table in src/node_telemetry.c,
 * which asserts the count). */
#define AGV_NODE_TELEMETRY_COUNT 14
/* Frames the node may emit per tick, one budget per protocol so that
 * neither can starve the other. Protocol v1 first: every telemetry message
 * (each goes out at most once per tick: its period may not be shorter than
 * the tick) plus one PARAM_RSP and the identification's IDENT_STATUS and
 * IDENT_RESULT (at most one each per tick, src/node_ident.c), so nothing
 * enabled is ever dropped for want of room; then CANopen (what does not fit
 * waits for the next tick). Together they fit the board's transmit queue
 * (hal/stm32f405/can.c). */
#define AGV_NODE_IDENT_TX 2
#define AGV_NODE_TX_V1_MAX (AGV_NODE_TELEMETRY_COUNT + 1 + AGV_NODE_IDENT_TX)
#define AGV_NODE_TX_CO_MAX 8
#define AGV_NODE_TX_MAX (AGV_NODE_TX_V1_MAX + AGV_NODE_TX_CO_MAX)

/* Command intake (src/node_commands.c): the E2E receivers, the command in
 * force and its freshness, and the frames refused. */
typedef struct {
    agv_e2e_rx_state_t e2e[AGV_NODE_E2E_COUNT];
    uint32_t e2e_last_us[AGV_NODE_E2E_COUNT]; /* time of the last accepted frame */
    agv_cmd_kind_t kind;
    agv_twist_t twist;
    float wheels[AGV_WHEEL_COUNT];
    uint32_t last_cmd_us;             /* time of the last valid, fresh command */
    bool fresh;                       /* a motion command was taken this tick */
    bool timed_out;                   /* the watchdog expired since then */
    bool stop_requested;              /* CANopen quick stop / fault reaction: stop ramp */
    agv_wheel_limits_t limits;        /* per-wheel profile limits of the command */
    agv_node_rejects_t rejects;
    uint32_t last_reject_us;
    bool any_reject;
} agv_node_intake_t;

/* Parameter service (src/node_params.c). */
typedef struct {
    agv_can_frame_t queue[AGV_NODE_PARAM_QUEUE];
    uint8_t queue_len;
    bool save_pending;                /* waiting for the application to store */
    agv_msg_param_t pending_rsp;      /* PARAM_RSP of a save, sent when done */
    bool rsp_pending;
} agv_node_param_service_t;

/* Supervision (src/node_supervision.c): fault debouncing, bus, watchdog. */
typedef struct {
    uint16_t overcurrent_ticks;
    uint16_t undervoltage_ticks;
    uint16_t stall_ticks;
    uint16_t tracking_ticks;
    uint16_t tick_debt;               /* missed ticks, leaky (node_supervision.c) */
    uint32_t bus_off_since_us;
    bool bus_off;
    uint32_t cmd_timeouts;            /* watchdog expiries */
} agv_node_supervision_t;

/* Telemetry (src/node_telemetry.c): the schedule and what only telemetry
 * reports. WHEEL_TORQUE, BODY_FORCE and TRACTION report means over their
 * period, TRACTION_MARGIN the least margin of it. */
typedef struct {
    uint32_t next_due_us[AGV_NODE_TELEMETRY_COUNT]; /* by schedule index */
    uint8_t heartbeat_counter;
    uint32_t tx_dropped;
    float tau_sum_nm[AGV_WHEEL_COUNT];
    float force_sum[3];               /* fx, fy, mz */
    uint16_t tau_ticks;
    uint16_t force_ticks;
    uint8_t overdrive_seen;
    float traction_sum_n[AGV_WHEEL_COUNT]; /* TRACTION: mean over its period */
    uint16_t traction_ticks;
    float margin_min[AGV_WHEEL_COUNT];     /* TRACTION_MARGIN: least over its period */
    bool margin_open;                      /* margin_min holds a value */
    float supply_v;
    float current_a[AGV_WHEEL_COUNT];
} agv_node_telemetry_t;

/* The identification mode (src/node_ident.c): the run, its keep-alive, the
 * results' application and reports. */
typedef struct {
    agv_ident_state_t run;
    agv_ident_config_t cfg;
    uint32_t keepalive_us;            /* last MODE identify while identifying */
    uint32_t left_us;                 /* when the node left IDENTIFY */
    uint32_t status_due_us;           /* next IDENT_STATUS */
    uint8_t abort_request;            /* agv_ident_abort_t for the run this tick */
    uint8_t result_next;              /* IDENT_RESULT round robin over motor x value */
    bool started;                     /* a run has been started since boot */
    uint8_t apply_stage;              /* done: 1 common rows, 2..5 wheel 1..4's, 6 apply */
    bool applied;                     /* the results are in the live parameters */
    agv_params_t staged;              /* the tuned parameters between the two */
} agv_node_ident_t;

/* The node: what every part reads (parameters, control, state, faults,
 * time), then one sub-struct per part. */
typedef struct {
    agv_params_t params;
    agv_control_config_t control_cfg;
    agv_control_state_t control;
    agv_control_output_t last;        /* last control output (telemetry source) */
    agv_can_ctrl_state_t state;
    uint16_t faults;                  /* AGV_FAULT_* (agv/status_bits.h) */
    uint16_t persistent_faults;       /* conditions clear_faults cannot clear */
    uint16_t warnings_sticky;         /* boot findings, bus-off seen */
    agv_preset_t factory;             /* what restore_defaults loads */
    uint32_t period_us;               /* control tick */
    uint32_t now_us;                  /* time since init, from the tick count */
    uint32_t tick;
    bool clear_requested;
    bool estop_requested;             /* a MODE estop this tick: wins over a clear */
    uint8_t node_id;
    uint8_t enabled_by;               /* agv_co_owner_t: V1 or DRIVES (CANopen) while ENABLED */

    agv_node_intake_t intake;
    agv_node_param_service_t params_svc;
    agv_node_supervision_t sup;
    agv_node_telemetry_t tlm;
    agv_node_ident_t ident;
    agv_co_t co;                      /* CANopen (src/node_canopen.c) */
} agv_node_t;

typedef struct {
    const agv_can_frame_t *rx;        /* frames received since the last tick */
    uint8_t rx_count;                 /* at most AGV_NODE_RX_MAX are read */
    uint32_t encoder_counts[AGV_WHEEL_COUNT];
    float current_a[AGV_WHEEL_COUNT]; /* NaN when the conversion failed */
    float supply_v;
    bool estop_input;
    bool tick_late;                   /* the tick source missed a period */
    uint32_t ticks_missed;            /* ticks that passed unseen before this one
                                         (the application ran late) */
    /* CAN controller status (as the HAL reports it) */
    uint8_t bus_state;                /* agv_bus_state_t (agv/status_bits.h) */
    uint8_t tec;
    uint8_t rec;
    uint32_t bus_off_count;
    uint32_t tx_dropped;              /* frames the HAL could not queue */
    uint32_t rx_overflow;             /* frames the HAL lost */
} agv_node_input_t;

typedef struct {
    bool drive;                          /* false: bridges off (coast) */
    float duty[AGV_WHEEL_COUNT];         /* signed, hardware polarity */
    agv_can_frame_t tx[AGV_NODE_TX_MAX];
    uint8_t tx_count;
    bool can_recover;                    /* ask the HAL to leave bus-off */
    bool save_params;                    /* store agv_node_store_encode() in both
                                            slots, then call agv_node_storage_done() */
    bool load_stored;                    /* pass the newest stored image to
                                            agv_node_load_stored() (CANopen reset) */
    bool state_changed;                  /* for a log line */
} agv_node_output_t;

/*
 * Initialises the node with the parameters to run (normally loaded from
 * storage by the application; `from_storage` false raises
 * AGV_WARN_NV_DEFAULTS), the preset restore_defaults returns to, the boot
 * findings as AGV_WARN_* bits (the application maps the HAL's) and the CAN
 * start result (0 or -errno). The node starts in BOOT and leaves it on the first step: to FAULT
 * if CAN did not start or the parameters do not form a valid configuration
 * (then the default preset runs the estimator and telemetry), else to IDLE.
 */
void agv_node_init(agv_node_t *node, const agv_params_t *params, bool from_storage,
                   agv_preset_t factory, uint16_t boot_warnings, int can_start_result);

void agv_node_step(agv_node_t *node, const agv_node_input_t *in, agv_node_output_t *out);

/* Result of a storage request (0 or -errno); answers the pending PARAM_RSP. */
void agv_node_storage_done(agv_node_t *node, int result);

/* The parameter image to store (valid after a save request). */
const agv_params_t *agv_node_params(const agv_node_t *node);

/* Acceptance filters for this node's commands: (id & mask) == match. */
void agv_node_can_filter(uint8_t node_id, uint16_t *match, uint16_t *mask);

/* Every acceptance filter the node needs with these parameters: protocol
 * v1's and, with canopen_enable, CANopen's. Returns the count
 * (<= AGV_NODE_FILTERS_MAX). */
#define AGV_NODE_FILTERS_MAX (1 + AGV_CO_FILTERS_MAX)
size_t agv_node_can_filters(const agv_params_t *p, uint16_t *match, uint16_t *mask,
                            size_t cap);

/* The image to store on save_params: the parameter table and the CANopen
 * objects that differ from their defaults. Returns the length or -ENOSPC. */
int agv_node_store_encode(const agv_node_t *node, uint32_t sequence, uint8_t *buf, size_t cap);

/* The newest valid stored image (NULL / 0 when there is none), after
 * init and when load_stored asks: completes CANopen's power-on and NMT
 * resets with the stored objects. */
void agv_node_load_stored(agv_node_t *node, const uint8_t *buf, size_t len);

#endif /* AGV_NODE_H */
