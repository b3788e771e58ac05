/*
 * The latest decoded values of one node's CAN traffic, for host programs
 * that listen to the bus (agvctl monitor, drive and wait-rest; agv_sim's
 * CSV log).
 *
 * Feed it every frame seen on the bus, one at a time, in either direction:
 * telemetry the controller sent and commands it received have distinct
 * message codes. Each frame goes through the core codec (agv_can_parse_id,
 * agv_can_msg_find, agv_decode_<message>); a frame of another node, of no
 * protocol message, or one the codec refuses (wrong dlc, reserved bits,
 * enumeration out of range) leaves every value as it was. Values start at
 * 0 until their message arrives (`seen` tells which did).
 *
 * Two views of the same decode:
 *   - named fields in SI units (doubles), for programs that know what they
 *     want (sim_log.c: wheel speeds, forces, pose, heartbeat fields...);
 *   - sim_telemetry_signal(), any value signal of any message by its
 *     descriptor, for programs that walk the message tables (agvctl
 *     monitor's CSV: one column per signal).
 * The CRC and alive counters are not values (see agv_sig_role_t).
 */
#ifndef SIM_TELEMETRY_H
#define SIM_TELEMETRY_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/can_frame.h"
#include "agv/can_protocol.h"

/* The decoded message structs, one member per message of the protocol
 * (generated from AGV_CAN_MESSAGES: mode_cmd, twist_cmd, ..., diag). */
typedef struct {
#define SIM_TELEMETRY_MEMBER(CODE, name, type) type name;
    AGV_CAN_MESSAGES(SIM_TELEMETRY_MEMBER)
#undef SIM_TELEMETRY_MEMBER
} sim_telemetry_msgs_t;

typedef struct {
    uint8_t node;         /* whose frames are decoded (sim_telemetry_init) */
    uint32_t seen;        /* bit `code` set: a valid frame of that message arrived */
    unsigned long frames; /* valid frames decoded */

    /* commands to the node, as last seen on the bus */
    int mode;              /* MODE_CMD mode (agv_can_mode_t) */
    double cmd_twist[3];   /* TWIST_CMD vx, vy [m/s], wz [rad/s] */
    bool cmd_world;        /* TWIST_CMD frame: true = world frame */
    double cmd_wheels[4];  /* WHEEL_CMD [rad/s] */

    /* HEARTBEAT */
    int state;             /* agv_can_ctrl_state_t */
    unsigned faults;       /* AGV_FAULT_* bits (agv/status_bits.h) */
    unsigned warnings;     /* AGV_WARN_* bits */
    unsigned limited_by;   /* AGV_LIMIT_* bits */
    unsigned protocol_version;
    unsigned heartbeat_counter;

    /* per wheel, index 0..3 = wheel 1..4 */
    double w_ref[4];       /* WHEEL_REF [rad/s] */
    double w[4];           /* WHEEL_SPEED [rad/s] */
    double tau[4];         /* WHEEL_TORQUE [N m] */
    double v[4];           /* MOTOR_VOLTAGE [V] */
    double i[4];           /* MOTOR_CURRENT [A] */

    double twist[3];       /* BODY_TWIST vx, vy [m/s], wz [rad/s] */
    double slip;           /* BODY_TWIST slip [rad/s] (forward-kinematics residual) */
    double force[3];       /* BODY_FORCE fx, fy [N], mz [N m] */
    unsigned overdrive;    /* BODY_FORCE overdrive bits (bit i: wheel i+1) */
    double pose[3];        /* ODOM_POSE x, y [m], theta [rad] */
    double traction[4];    /* TRACTION per-wheel traction force [N] (W sign) */
    double margin[4];      /* TRACTION_MARGIN per wheel */
    double mass;           /* PAYLOAD moving mass [kg] */
    double mass_sigma;     /* PAYLOAD its 1-sigma [kg] */
    double yaw_inertia;    /* PAYLOAD [kg m^2] */
    double yaw_sigma;      /* PAYLOAD its 1-sigma [kg m^2] */
    unsigned payload_flags;/* PAYLOAD flags (AGV_PAYLOAD_*) */

    /* BUS_STATUS */
    unsigned tec, rec;
    unsigned bus_state;    /* AGV_BUS_STATE_TABLE value */
    unsigned long bus_off_count, rej_crc, rej_counter, rej_dlc, rej_range;

    /* DIAG */
    double supply_v;       /* [V] */
    unsigned long rej_unknown, rej_state, cmd_timeouts, tx_dropped, rx_overflow;

    /* every message as the codec decoded it last (PARAM_REQ/RSP included) */
    sim_telemetry_msgs_t msg;
} sim_telemetry_t;

/* Clears everything; frames of `node` will be decoded. */
void sim_telemetry_init(sim_telemetry_t *t, uint8_t node);

/* Decodes one frame into t. Returns the message code it updated (>= 0, an
 * agv_msg_code_t), or, with t unchanged: -ENOENT not a protocol frame of
 * t's node, or no message has its code; -EBADMSG wrong dlc; -EINVAL
 * reserved bits set or an enumeration out of range. */
int sim_telemetry_feed(sim_telemetry_t *t, const agv_can_frame_t *frame);

/* True when a valid frame of message `code` arrived. */
bool sim_telemetry_seen(const sim_telemetry_t *t, agv_msg_code_t code);

/* The latest physical value of signal `s` of message `d` (DBC units, as
 * the codec decoded it: raw * factor, float32 bit-exact, integers and
 * enumerations as numbers). Returns 0, -ENOENT when the message has not
 * arrived yet, or -EINVAL for a NULL argument, a signal that is not a value
 * (counter, CRC) or does not belong to d. */
int sim_telemetry_signal(const sim_telemetry_t *t, const agv_can_msg_desc_t *d,
                         const agv_can_signal_t *s, double *value);

#endif /* SIM_TELEMETRY_H */
