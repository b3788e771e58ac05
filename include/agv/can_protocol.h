/*
 * CAN protocol v1: identifiers, message codec and E2E protection.
 *
 * docs/agv_can.dbc is the single source of truth for the layout;
 * tests/dbc/test_dbc_agree.py checks that the tables here agree with it.
 * docs/can-protocol.md is the prose description.
 *
 * Classic CAN 2.0A, 11-bit ids. Every signal is little-endian (Intel),
 * physical value = raw * factor. Each message is a const table of signal
 * descriptors; one generic encoder and one generic decoder walk the table
 * and move values between the frame and a per-message struct in SI units.
 *
 * Pure code: no HAL, no globals (the tables are const), no allocation.
 * Errors are negative errno values.
 *
 * Implemented in src/can_id.c (identifiers), src/can_messages.c (the message
 * tables and lookups), src/can_codec.c (bit packer, encode/decode) and
 * src/can_e2e.c (CRC-8 and the E2E receiver).
 */
#ifndef AGV_CAN_PROTOCOL_H
#define AGV_CAN_PROTOCOL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "agv/can_frame.h"
#include "agv/status_bits.h"
#include "agv/wheels.h"

#define AGV_CAN_PROTOCOL_VERSION 2u /* 2: TWIST_CMD at 0.1 mm/s, 0.1 mrad/s */
#define AGV_CAN_NODE_DEFAULT     1u
#define AGV_CAN_NODE_MAX         7u
#define AGV_E2E_WINDOW_DEFAULT   3u
#define AGV_E2E_WINDOW_MAX       14u

/* ---- identifiers -----------------------------------------------------------
 * id = ((code & 0x0F) << 7) | 0x70 | ((code >> 4) << 3) | node
 * The low 7 bits are always 0x70..0x7F, which CANopen reserves for nodes
 * 112..127; CANopen devices with node-ids 1..111 never react to these ids.
 * Low nibble 0x0F is never a code (ids 0x7F0..0x7FF are CANopen-restricted).
 * Priority: the low nibble of the code dominates, then the page bit, then
 * the node; MODE_CMD of any node wins over every other message. */
typedef enum {
    AGV_MSG_MODE_CMD = 0x00,
    AGV_MSG_TWIST_CMD = 0x01,
    AGV_MSG_WHEEL_CMD = 0x02,
    AGV_MSG_HEARTBEAT = 0x03,
    AGV_MSG_PARAM_REQ = 0x04,
    AGV_MSG_PARAM_RSP = 0x05,
    AGV_MSG_WHEEL_REF = 0x06,
    AGV_MSG_WHEEL_SPEED = 0x07,
    AGV_MSG_WHEEL_TORQUE = 0x08,
    AGV_MSG_MOTOR_VOLTAGE = 0x09,
    AGV_MSG_MOTOR_CURRENT = 0x0A,
    AGV_MSG_BODY_TWIST = 0x0B,
    AGV_MSG_BODY_FORCE = 0x0C,
    AGV_MSG_ODOM_POSE = 0x0D,
    AGV_MSG_BUS_STATUS = 0x0E,
    AGV_MSG_DIAG = 0x10,
    AGV_MSG_IDENT_STATUS = 0x11,
    AGV_MSG_IDENT_RESULT = 0x12,
    AGV_MSG_TRACTION = 0x1A,
    AGV_MSG_TRACTION_MARGIN = 0x1B,
    AGV_MSG_PAYLOAD = 0x1C
} agv_msg_code_t;

/* The id of `code` for `node`, or 0 when node > 7 or code is outside
 * 0x00..0x1E or has low nibble 0x0F (0 is never a protocol id: bits 4..6 of
 * every protocol id are set). Codes without a message are still mapped. */
uint16_t agv_can_id(uint8_t node, agv_msg_code_t code);

/* Splits an id. Returns 0, or -EINVAL when the id is not of this protocol
 * (more than 11 bits, low 7 bits not 0x70..0x7F, or low code nibble 0x0F):
 * such frames belong to other devices and are ignored silently. A valid
 * layout whose code has no message (agv_can_msg_find() == NULL) is an
 * "unknown code for this node". Outputs may be NULL. */
int agv_can_parse_id(uint16_t id, uint8_t *node, agv_msg_code_t *code);

/* ---- enumerations carried in signals -------------------------------------- */
typedef enum {
    AGV_CAN_MODE_DISABLE = 0,
    AGV_CAN_MODE_ENABLE = 1,
    AGV_CAN_MODE_ESTOP = 2,
    AGV_CAN_MODE_CLEAR_FAULTS = 3,
    AGV_CAN_MODE_IDENTIFY = 4 /* from IDLE: motor identification (wheels off the ground) */
} agv_can_mode_t;

typedef enum {
    AGV_CAN_OP_READ = 0,
    AGV_CAN_OP_WRITE = 1,
    AGV_CAN_OP_SAVE = 2,
    AGV_CAN_OP_RESTORE_DEFAULTS = 3
} agv_can_param_op_t;

typedef enum {
    AGV_CAN_PST_OK = 0,
    AGV_CAN_PST_UNKNOWN_PARAM = 1,
    AGV_CAN_PST_OUT_OF_RANGE = 2,
    AGV_CAN_PST_READ_ONLY_WHILE_ENABLED = 3,
    AGV_CAN_PST_BAD_OP = 4,
    AGV_CAN_PST_STORAGE_ERROR = 5,
    AGV_CAN_PST_NOT_A_NUMBER = 6
} agv_can_param_status_t;

/* Controller states AGV_CAN_STATE_BOOT .. _FAULT, from AGV_STATE_TABLE
 * (agv/status_bits.h). */
#define AGV_CAN_STATE_DEFINE(value, NAME, text) AGV_CAN_STATE_##NAME = (value),
typedef enum { AGV_STATE_TABLE(AGV_CAN_STATE_DEFINE) } agv_can_ctrl_state_t;
#undef AGV_CAN_STATE_DEFINE

/* ---- per-message structs (SI units) ----------------------------------------
 * Counters: the encoder sends counter & 0x0F, so a sender may simply
 * increment a uint8_t. Enumerations are checked on encode and decode, except
 * PARAM op, which travels verbatim so that the controller can answer
 * AGV_CAN_PST_BAD_OP. Integer telemetry wider than its signal (event
 * counters) saturates on encode. */

typedef struct {
    agv_can_mode_t mode;
    uint8_t counter;
    uint8_t motors; /* identify: bit i = wheel i+1, 0 = all four; 0 otherwise */
} agv_msg_mode_cmd_t;

typedef struct {
    float vx_m_s;
    float vy_m_s;
    float wz_rad_s;
    uint8_t counter;
    bool world_frame; /* true: vx, vy in the world frame (odometry heading) */
} agv_msg_twist_cmd_t;

typedef struct {
    float w_rad_s[AGV_WHEEL_COUNT];
    uint8_t counter;
} agv_msg_wheel_cmd_t;

typedef struct {
    agv_can_ctrl_state_t state;
    uint16_t faults;          /* AGV_FAULT_* bits (agv/status_bits.h) */
    uint16_t warnings;        /* AGV_WARN_* bits (agv/status_bits.h) */
    uint8_t limited_by;       /* AGV_LIMIT_* bits (agv/status_bits.h) */
    uint8_t protocol_version; /* AGV_CAN_PROTOCOL_VERSION */
    uint8_t counter;          /* +1 per heartbeat */
} agv_msg_heartbeat_t;

/* PARAM_REQ and PARAM_RSP; `status` is unused (and not sent) in PARAM_REQ.
 * `value` travels as IEEE-754 bits, NaN included: the controller answers a
 * NaN write with AGV_CAN_PST_NOT_A_NUMBER. */
typedef struct {
    agv_can_param_op_t op;
    uint16_t param;
    agv_can_param_status_t status;
    float value;
} agv_msg_param_t;

/* WHEEL_REF and WHEEL_SPEED. */
typedef struct {
    float w_rad_s[AGV_WHEEL_COUNT];
} agv_msg_wheel_speeds_t;

typedef struct {
    float tau_nm[AGV_WHEEL_COUNT];
} agv_msg_wheel_torque_t;

typedef struct {
    float v_v[AGV_WHEEL_COUNT];
} agv_msg_motor_voltage_t;

typedef struct {
    float i_a[AGV_WHEEL_COUNT];
} agv_msg_motor_current_t;

typedef struct {
    float vx_m_s;
    float vy_m_s;
    float wz_rad_s;
    float slip_rad_s; /* forward-kinematics residual */
} agv_msg_body_twist_t;

typedef struct {
    float fx_n;
    float fy_n;
    float mz_nm;
    uint8_t overdrive; /* bit i: wheel i+1 asks for more than traction allows */
} agv_msg_body_force_t;

typedef struct {
    float x_m;
    float y_m;
    float theta_rad;
} agv_msg_odom_pose_t;

typedef struct {
    uint16_t tec;
    uint16_t rec;
    uint8_t bus_state; /* agv_bus_state_t (agv/status_bits.h), as the HAL reports it */
    uint32_t bus_off_count;
    uint32_t rej_crc;
    uint32_t rej_counter;
    uint32_t rej_dlc;
    uint32_t rej_range;
} agv_msg_bus_status_t;

typedef struct {
    float supply_v;
    uint32_t rej_unknown;
    uint32_t rej_state;
    uint32_t cmd_timeouts;
    uint32_t tx_dropped;
    uint32_t rx_overflow; /* frames the receive queue lost */
} agv_msg_diag_t;

/* Motor identification (agv/motor_ident.h): the run's state, and one
 * identified value with its quality. */
typedef struct {
    uint8_t status;       /* agv_ident_status_t */
    uint8_t phase;        /* agv_ident_phase_t */
    uint8_t abort_reason; /* agv_ident_abort_t */
    uint8_t step;         /* steady window 0..9 of the levels */
    uint8_t progress_pct;
    uint8_t flags[AGV_WHEEL_COUNT]; /* AGV_IDENT_F_* per motor */
    uint8_t motors;       /* motors under identification (bit i = wheel i+1) */
    uint8_t applied;      /* the results are in the live parameters */
} agv_msg_ident_status_t;

typedef struct {
    uint8_t motor;        /* 0..3: wheel 1..4 */
    uint8_t item;         /* agv_ident_value_t: R, L, Ke, Kt, J, b, Tc */
    uint8_t valid;
    float quality_pct;    /* relative standard error [%] (saturates at 65.535) */
    float value;          /* SI (ohm, H, V s/rad, N m/A, kg m^2, N m s/rad, N m) */
} agv_msg_ident_result_t;
/* Estimated traction force at each wheel's contact [N], W_i sign (the
 * traction torque / r), period mean. */
typedef struct {
    float f_n[AGV_WHEEL_COUNT];
} agv_msg_traction_t;

/* Each wheel's margin to the available grip, 1 - |traction| / grip (< 0:
 * over-driven), the smallest over the period. */
typedef struct {
    float margin[AGV_WHEEL_COUNT];
} agv_msg_traction_margin_t;

/* The online payload estimate: moving mass and yaw inertia with their
 * 1-sigma, and how the last update went (AGV_PAYLOAD_* of agv/payload.h). */
typedef struct {
    float mass_kg;
    float mass_sigma_kg;
    float yaw_inertia_kg_m2;
    float yaw_sigma_kg_m2;
    uint8_t flags;
} agv_msg_payload_t;

/* ---- message descriptors ------------------------------------------------ */

typedef enum {
    AGV_SIG_UNSIGNED = 0,
    AGV_SIG_SIGNED = 1,
    AGV_SIG_FLOAT32 = 2 /* IEEE-754 single, bit-exact */
} agv_sig_encoding_t;

typedef enum {
    AGV_SIG_VALUE = 0,
    AGV_SIG_COUNTER = 1, /* E2E alive counter: sent modulo 2^length */
    AGV_SIG_CRC = 2      /* E2E CRC byte: computed by the encoder, no field */
} agv_sig_role_t;

typedef enum {
    AGV_FIELD_NONE = 0,  /* no struct field (CRC) */
    AGV_FIELD_FLOAT = 1, /* float; scaled by raw_per_unit, or float32 bits */
    AGV_FIELD_UINT = 2   /* unsigned integer, bool or enum of field_size bytes */
} agv_field_kind_t;

typedef struct {
    const char *name;      /* DBC signal name */
    const char *unit;      /* DBC unit ("" for none) */
    uint8_t start_bit;     /* Intel: bit of the LSB, byte i holds bits 8i..8i+7 */
    uint8_t length_bit;
    uint8_t encoding;      /* agv_sig_encoding_t */
    uint8_t role;          /* agv_sig_role_t */
    uint16_t raw_per_unit; /* 1 / factor, exact integer; 1 for plain integers */
    uint8_t n_values;      /* enumeration: valid raw values 0..n_values-1; 0 any */
    uint8_t field_kind;    /* agv_field_kind_t */
    uint8_t field_size;    /* sizeof the struct field [bytes] */
    uint16_t field_offset; /* offsetof the struct field */
} agv_can_signal_t;

#define AGV_CAN_MSG_FROM_HOST 1u /* command: non-finite values refused */
#define AGV_CAN_MSG_E2E       2u /* carries counter and CRC */

typedef struct {
    const char *name; /* DBC message name */
    agv_msg_code_t code;
    uint8_t dlc;
    uint8_t flags; /* AGV_CAN_MSG_* */
    uint8_t n_signals;
    uint16_t struct_size; /* sizeof the message struct */
    const agv_can_signal_t *signals;
} agv_can_msg_desc_t;

/* Descriptor of `code`, or NULL when no message has that code. */
const agv_can_msg_desc_t *agv_can_msg_find(agv_msg_code_t code);
/* All messages in code order: index 0..agv_can_msg_count()-1, else NULL. */
size_t agv_can_msg_count(void);
const agv_can_msg_desc_t *agv_can_msg_at(size_t index);

/* The signal of message `d` named `name` (its DBC name), or NULL. */
const agv_can_signal_t *agv_can_signal_find(const agv_can_msg_desc_t *d, const char *name);

/* The physical range a value signal carries: raw range times the factor
 * (a 16-bit signed signal at 1000 raw per unit: -32.768 .. 32.767). Host
 * tools take their argument limits from here rather than typing them.
 * float32 signals give -FLT_MAX .. FLT_MAX. Returns 0, or -EINVAL for a
 * NULL argument or a counter/CRC signal. */
int agv_can_signal_range(const agv_can_signal_t *s, float *min, float *max);

/* ---- generic bit packer (Intel) ---------------------------------------------
 * length 1..32 and start_bit + length <= 64, else get returns 0 and set does
 * nothing. set writes the low `length` bits of raw and keeps the others. */
uint32_t agv_can_get_bits(const uint8_t data[8], uint8_t start_bit, uint8_t length);
int32_t agv_can_get_bits_signed(const uint8_t data[8], uint8_t start_bit, uint8_t length);
void agv_can_set_bits(uint8_t data[8], uint8_t start_bit, uint8_t length, uint32_t raw);

/* ---- generic codec ------------------------------------------------------------
 * agv_can_encode: builds the frame of message `d` for `node` from the struct
 * `msg` (of type d's struct). Physical -> raw is round-to-nearest (ties away
 * from zero) of value * raw_per_unit, saturated to the raw range; for
 * telemetry NaN encodes as 0. E2E messages get their CRC (always computed).
 * Returns >= 0 on success: a bit mask, bit i set when signal i was saturated
 * or NaN-zeroed (0 = every value within range). Errors (out untouched):
 * -EINVAL null pointer, node > 7, enumeration out of range, integer command
 * field wider than its signal; -ERANGE non-finite scaled value in a command.
 *
 * agv_can_decode: fills `msg` from `in` (raw * factor; float32 bit-exact).
 * Returns 0, or (msg untouched): -EINVAL null pointer, reserved bits set
 * (every bit below dlc * 8 no signal covers must be 0), enumeration out of
 * range; -ENOMSG the id is not this message (any node is accepted);
 * -EBADMSG dlc differs from the message's. Struct fields the message has no
 * signal for (PARAM_REQ status) are set to 0. It does not check E2E. */
int agv_can_encode(const agv_can_msg_desc_t *d, const void *msg, uint8_t node,
                   agv_can_frame_t *out);
int agv_can_decode(const agv_can_msg_desc_t *d, const agv_can_frame_t *in, void *msg);

/* Typed wrappers, one pair per message, same contract as above:
 *   int agv_encode_<name>(const <type> *msg, uint8_t node, agv_can_frame_t *out);
 *   int agv_decode_<name>(const agv_can_frame_t *in, <type> *msg);
 * X(CODE suffix, name, struct type) */
#define AGV_CAN_MESSAGES(X)                                  \
    X(MODE_CMD, mode_cmd, agv_msg_mode_cmd_t)                \
    X(TWIST_CMD, twist_cmd, agv_msg_twist_cmd_t)             \
    X(WHEEL_CMD, wheel_cmd, agv_msg_wheel_cmd_t)             \
    X(HEARTBEAT, heartbeat, agv_msg_heartbeat_t)             \
    X(PARAM_REQ, param_req, agv_msg_param_t)                 \
    X(PARAM_RSP, param_rsp, agv_msg_param_t)                 \
    X(WHEEL_REF, wheel_ref, agv_msg_wheel_speeds_t)          \
    X(WHEEL_SPEED, wheel_speed, agv_msg_wheel_speeds_t)      \
    X(WHEEL_TORQUE, wheel_torque, agv_msg_wheel_torque_t)    \
    X(MOTOR_VOLTAGE, motor_voltage, agv_msg_motor_voltage_t) \
    X(MOTOR_CURRENT, motor_current, agv_msg_motor_current_t) \
    X(BODY_TWIST, body_twist, agv_msg_body_twist_t)          \
    X(BODY_FORCE, body_force, agv_msg_body_force_t)          \
    X(ODOM_POSE, odom_pose, agv_msg_odom_pose_t)             \
    X(BUS_STATUS, bus_status, agv_msg_bus_status_t)          \
    X(DIAG, diag, agv_msg_diag_t)                            \
    X(IDENT_STATUS, ident_status, agv_msg_ident_status_t)    \
    X(IDENT_RESULT, ident_result, agv_msg_ident_result_t) \
    X(TRACTION, traction, agv_msg_traction_t)                \
    X(TRACTION_MARGIN, traction_margin, agv_msg_traction_margin_t) \
    X(PAYLOAD, payload, agv_msg_payload_t)

#define AGV_CAN_DECLARE_CODEC(CODE, name, type)                                  \
    int agv_encode_##name(const type *msg, uint8_t node, agv_can_frame_t *out); \
    int agv_decode_##name(const agv_can_frame_t *in, type *msg);
AGV_CAN_MESSAGES(AGV_CAN_DECLARE_CODEC)
#undef AGV_CAN_DECLARE_CODEC

/* ---- CRC and E2E ------------------------------------------------------------
 * CRC-8/SAE-J1850: poly 0x1D, init 0xFF, not reflected, final xor 0xFF
 * ("123456789" -> 0x4B). */
uint8_t agv_crc8_j1850(const uint8_t *data, size_t len);

/* CRC of an E2E frame: over (id & 0xFF), (id >> 8), then payload[0..dlc-1]
 * except payload[crc_byte_index]. dlc above 8 counts as 8. */
uint8_t agv_e2e_crc(uint16_t id, const uint8_t *payload, uint8_t dlc, uint8_t crc_byte_index);

/* Where an E2E frame of message `d` keeps its CRC and counter. Returns 0,
 * -EINVAL (null, or not an E2E message) or -EBADMSG (dlc wrong). Lets the
 * receiver run agv_e2e_check before agv_can_decode, so a corrupted frame
 * counts as a CRC error rather than as a range error. */
int agv_can_e2e_fields(const agv_can_msg_desc_t *d, const agv_can_frame_t *in,
                       uint8_t *crc_byte_index, uint8_t *counter);

/* Receiver state for one command message type. */
typedef struct {
    uint8_t last_counter;
    bool synced;     /* false after reset: the next good frame is accepted with any counter */
    bool guard_last; /* unsynced by agv_e2e_resync: ... except last_counter */
} agv_e2e_rx_state_t;

typedef enum {
    AGV_E2E_OK = 0,
    AGV_E2E_BAD_CRC = 1,  /* crc mismatch, or crc byte not inside dlc */
    AGV_E2E_REPEATED = 2, /* delta == 0: the same frame again (stale sender) */
    AGV_E2E_JUMP = 3      /* delta > window: frames lost or out of order */
} agv_e2e_result_t;

void agv_e2e_reset(agv_e2e_rx_state_t *s);

/* For a sender that was silent long enough to have restarted: its next good
 * frame is accepted with any counter except the one accepted last, so that a
 * stuck sender replaying one frame slowly stays "repeated". */
void agv_e2e_resync(agv_e2e_rx_state_t *s);

/* Accepts the frame when its CRC matches and delta = (counter - last) mod 16
 * is in 1..window (window clamped to 1..14); the first good frame after
 * agv_e2e_reset is accepted with any counter (re-sync), and after
 * agv_e2e_resync any counter but the last one accepted. The state advances
 * on AGV_E2E_OK, and on a forward AGV_E2E_JUMP (delta up to 8: frames were
 * lost) to the received counter: that frame is rejected, the next one in
 * sequence is accepted, so lost frames cost one more frame rather than a
 * counter cycle. A bad CRC, a repeat or a frame from the past (delta 9..15
 * beyond the window) leaves it unchanged.
 * With enabled == false crc and counter are ignored: the
 * result is OK and the state is left unsynced, so re-enabling re-syncs.
 * Call agv_e2e_reset when the controller enables. */
agv_e2e_result_t agv_e2e_check(agv_e2e_rx_state_t *s, const agv_can_frame_t *frame,
                               uint8_t crc_byte_index, uint8_t counter, uint8_t window,
                               bool enabled);

/* ---- the per-tick command receiver -----------------------------------------
 * A TWIST_CMD frame for one node through the receive path in one call: what
 * agv_can_parse_id (id and node), agv_can_e2e_fields, agv_e2e_resync,
 * agv_e2e_check and agv_decode_twist_cmd do in turn, with the same results
 * and the same state changes. */
typedef struct {
    uint8_t node;     /* the receiving node: the frame's id must be TWIST_CMD's for it */
    uint8_t window;   /* agv_e2e_check's window */
    bool e2e_enabled; /* agv_e2e_check's enabled */
    bool resync;      /* agv_e2e_resync the state first (once the length is right) */
} agv_twist_rx_opts_t;

typedef enum {
    AGV_TWIST_RX_TAKEN = 0,      /* E2E OK (the state advanced) and *msg decoded */
    AGV_TWIST_RX_OTHER = 1,      /* not TWIST_CMD for opts.node, or a NULL: nothing done */
    AGV_TWIST_RX_BAD_LENGTH = 2, /* dlc not 8 (agv_can_e2e_fields: -EBADMSG): nothing done */
    AGV_TWIST_RX_BAD_CRC = 3,    /* agv_e2e_check: AGV_E2E_BAD_CRC */
    AGV_TWIST_RX_REPEATED = 4,   /* agv_e2e_check: AGV_E2E_REPEATED */
    AGV_TWIST_RX_JUMP = 5,       /* agv_e2e_check: AGV_E2E_JUMP (the state as there) */
    AGV_TWIST_RX_RANGE = 6       /* E2E OK (the state advanced), but agv_decode_twist_cmd
                                  * refuses the frame (-EINVAL): *msg untouched */
} agv_twist_rx_result_t;

/* *msg is written only on AGV_TWIST_RX_TAKEN. */
agv_twist_rx_result_t agv_can_rx_twist_cmd(const agv_can_frame_t *f, agv_e2e_rx_state_t *s,
                                           agv_twist_rx_opts_t opts, agv_msg_twist_cmd_t *msg);

#endif /* AGV_CAN_PROTOCOL_H */
