/*
 * CAN protocol v1 message tables: one const descriptor per message, its
 * signals, and the lookups over them (agv/can_protocol.h).
 * docs/agv_can.dbc is the source of the layout; tests/dbc/ checks these
 * tables against it.
 */
#include "agv/can_protocol.h"

#include <errno.h>
#include <float.h>
#include <stddef.h>
#include <string.h>

#include "can_internal.h"

/* ---- signal tables --------------------------------------------------------
 * One line per signal. The struct field is named by offset and size so that
 * one generic encoder/decoder serves every message. */

#define FIELD(type, member) sizeof(((type *)0)->member), offsetof(type, member)

/* scaled signed/unsigned value in a float field */
#define SIG_SCALED(nm, unit, start, len, enc, per_unit, type, member) \
    { nm, unit, start, len, enc, AGV_SIG_VALUE, per_unit, 0u, AGV_FIELD_FLOAT, FIELD(type, member) }
#define SIG_I16(nm, unit, start, per_unit, type, member) \
    SIG_SCALED(nm, unit, start, 16u, AGV_SIG_SIGNED, per_unit, type, member)
/* plain unsigned integer (n_values > 0: enumeration) */
#define SIG_UINT(nm, start, len, n_values, type, member) \
    { nm, "", start, len, AGV_SIG_UNSIGNED, AGV_SIG_VALUE, 1u, n_values, AGV_FIELD_UINT, FIELD(type, member) }
#define SIG_FLOAT32(nm, start, type, member) \
    { nm, "", start, 32u, AGV_SIG_FLOAT32, AGV_SIG_VALUE, 0u, 0u, AGV_FIELD_FLOAT, FIELD(type, member) }
#define SIG_COUNTER(start, type) \
    { "counter", "", start, 4u, AGV_SIG_UNSIGNED, AGV_SIG_COUNTER, 1u, 0u, AGV_FIELD_UINT, FIELD(type, counter) }
#define SIG_CRC(start) \
    { "crc", "", start, 8u, AGV_SIG_UNSIGNED, AGV_SIG_CRC, 1u, 0u, AGV_FIELD_NONE, 0u, 0u }

/* Four signed 16-bit per-wheel signals "<p>1".."<p>4" at bits 0, 16, 32, 48. */
#define SIG_WHEEL4_I16(p, unit, per_unit, type, member)       \
    SIG_I16(p "1", unit, 0u, per_unit, type, member[0]),      \
        SIG_I16(p "2", unit, 16u, per_unit, type, member[1]), \
        SIG_I16(p "3", unit, 32u, per_unit, type, member[2]), \
        SIG_I16(p "4", unit, 48u, per_unit, type, member[3])

static const agv_can_signal_t k_mode_cmd[] = {
    SIG_UINT("mode", 0u, 8u, 5u, agv_msg_mode_cmd_t, mode),
    SIG_COUNTER(8u, agv_msg_mode_cmd_t),
    SIG_UINT("motors", 12u, 4u, 0u, agv_msg_mode_cmd_t, motors),
    SIG_CRC(16u),
};

static const agv_can_signal_t k_twist_cmd[] = {
    /* 0.1 mm/s: the 1 mm/s of protocol 1 showed as acceleration noise in the
     * interpolated reference (+-3.27 m/s still covers any wheel limit of
     * this base: 12.5 rad/s x 0.0762 m = 0.95 m/s). */
    SIG_I16("vx", "m/s", 0u, 10000u, agv_msg_twist_cmd_t, vx_m_s),
    SIG_I16("vy", "m/s", 16u, 10000u, agv_msg_twist_cmd_t, vy_m_s),
    SIG_I16("wz", "rad/s", 32u, 10000u, agv_msg_twist_cmd_t, wz_rad_s),
    SIG_COUNTER(48u, agv_msg_twist_cmd_t),
    SIG_UINT("frame", 52u, 1u, 2u, agv_msg_twist_cmd_t, world_frame),
    SIG_CRC(56u),
};

/* 13-bit wheel speeds, 0.005 rad/s: +-20.48 rad/s fits four in 52 bits. */
static const agv_can_signal_t k_wheel_cmd[] = {
    SIG_SCALED("w1", "rad/s", 0u, 13u, AGV_SIG_SIGNED, 200u, agv_msg_wheel_cmd_t, w_rad_s[0]),
    SIG_SCALED("w2", "rad/s", 13u, 13u, AGV_SIG_SIGNED, 200u, agv_msg_wheel_cmd_t, w_rad_s[1]),
    SIG_SCALED("w3", "rad/s", 26u, 13u, AGV_SIG_SIGNED, 200u, agv_msg_wheel_cmd_t, w_rad_s[2]),
    SIG_SCALED("w4", "rad/s", 39u, 13u, AGV_SIG_SIGNED, 200u, agv_msg_wheel_cmd_t, w_rad_s[3]),
    SIG_COUNTER(52u, agv_msg_wheel_cmd_t),
    SIG_CRC(56u),
};

static const agv_can_signal_t k_heartbeat[] = {
    SIG_UINT("state", 0u, 8u, AGV_STATE_COUNT, agv_msg_heartbeat_t, state),
    SIG_UINT("faults", 8u, 16u, 0u, agv_msg_heartbeat_t, faults),
    SIG_UINT("warnings", 24u, 16u, 0u, agv_msg_heartbeat_t, warnings),
    SIG_UINT("limited_by", 40u, 8u, 0u, agv_msg_heartbeat_t, limited_by),
    SIG_UINT("protocol_version", 48u, 4u, 0u, agv_msg_heartbeat_t, protocol_version),
    /* a heartbeat counter wraps like an alive counter, it does not saturate */
    SIG_COUNTER(52u, agv_msg_heartbeat_t),
};

/* op is not an enumeration here: a bad op must reach the parameter service,
 * which answers AGV_CAN_PST_BAD_OP. */
static const agv_can_signal_t k_param_req[] = {
    SIG_UINT("op", 0u, 8u, 0u, agv_msg_param_t, op),
    SIG_UINT("param", 8u, 16u, 0u, agv_msg_param_t, param),
    SIG_FLOAT32("value", 32u, agv_msg_param_t, value),
};

static const agv_can_signal_t k_param_rsp[] = {
    SIG_UINT("op", 0u, 8u, 0u, agv_msg_param_t, op),
    SIG_UINT("param", 8u, 16u, 0u, agv_msg_param_t, param),
    SIG_UINT("status", 24u, 8u, 7u, agv_msg_param_t, status),
    SIG_FLOAT32("value", 32u, agv_msg_param_t, value),
};

static const agv_can_signal_t k_wheel_speeds[] = {
    SIG_WHEEL4_I16("w", "rad/s", 1000u, agv_msg_wheel_speeds_t, w_rad_s),
};
static const agv_can_signal_t k_wheel_torque[] = {
    SIG_WHEEL4_I16("tau", "N.m", 100u, agv_msg_wheel_torque_t, tau_nm),
};
static const agv_can_signal_t k_motor_voltage[] = {
    SIG_WHEEL4_I16("v", "V", 100u, agv_msg_motor_voltage_t, v_v),
};
static const agv_can_signal_t k_motor_current[] = {
    SIG_WHEEL4_I16("i", "A", 100u, agv_msg_motor_current_t, i_a),
};

static const agv_can_signal_t k_body_twist[] = {
    SIG_I16("vx", "m/s", 0u, 1000u, agv_msg_body_twist_t, vx_m_s),
    SIG_I16("vy", "m/s", 16u, 1000u, agv_msg_body_twist_t, vy_m_s),
    SIG_I16("wz", "rad/s", 32u, 1000u, agv_msg_body_twist_t, wz_rad_s),
    SIG_I16("slip", "rad/s", 48u, 1000u, agv_msg_body_twist_t, slip_rad_s),
};

static const agv_can_signal_t k_body_force[] = {
    SIG_I16("fx", "N", 0u, 10u, agv_msg_body_force_t, fx_n),
    SIG_I16("fy", "N", 16u, 10u, agv_msg_body_force_t, fy_n),
    SIG_I16("mz", "N.m", 32u, 10u, agv_msg_body_force_t, mz_nm),
    SIG_UINT("overdrive", 48u, 4u, 0u, agv_msg_body_force_t, overdrive),
};

/* 24-bit positions at 0.1 mm: +-838 m. */
static const agv_can_signal_t k_odom_pose[] = {
    SIG_SCALED("x", "m", 0u, 24u, AGV_SIG_SIGNED, 10000u, agv_msg_odom_pose_t, x_m),
    SIG_SCALED("y", "m", 24u, 24u, AGV_SIG_SIGNED, 10000u, agv_msg_odom_pose_t, y_m),
    SIG_I16("theta", "rad", 48u, 10000u, agv_msg_odom_pose_t, theta_rad),
};

static const agv_can_signal_t k_bus_status[] = {
    SIG_UINT("tec", 0u, 8u, 0u, agv_msg_bus_status_t, tec),
    SIG_UINT("rec", 8u, 8u, 0u, agv_msg_bus_status_t, rec),
    SIG_UINT("bus_state", 16u, 2u, AGV_BUS_STATE_COUNT, agv_msg_bus_status_t, bus_state),
    SIG_UINT("bus_off_count", 24u, 8u, 0u, agv_msg_bus_status_t, bus_off_count),
    SIG_UINT("rej_crc", 32u, 8u, 0u, agv_msg_bus_status_t, rej_crc),
    SIG_UINT("rej_counter", 40u, 8u, 0u, agv_msg_bus_status_t, rej_counter),
    SIG_UINT("rej_dlc", 48u, 8u, 0u, agv_msg_bus_status_t, rej_dlc),
    SIG_UINT("rej_range", 56u, 8u, 0u, agv_msg_bus_status_t, rej_range),
};

static const agv_can_signal_t k_diag[] = {
    SIG_SCALED("supply_v", "V", 0u, 16u, AGV_SIG_UNSIGNED, 100u, agv_msg_diag_t, supply_v),
    SIG_UINT("rej_unknown", 16u, 8u, 0u, agv_msg_diag_t, rej_unknown),
    SIG_UINT("rej_state", 24u, 8u, 0u, agv_msg_diag_t, rej_state),
    SIG_UINT("cmd_timeouts", 32u, 8u, 0u, agv_msg_diag_t, cmd_timeouts),
    SIG_UINT("tx_dropped", 40u, 8u, 0u, agv_msg_diag_t, tx_dropped),
    SIG_UINT("rx_overflow", 48u, 8u, 0u, agv_msg_diag_t, rx_overflow),
};

/* Enumerations of agv/motor_ident.h (the DBC's value tables name them). */
static const agv_can_signal_t k_ident_status[] = {
    SIG_UINT("status", 0u, 2u, 4u, agv_msg_ident_status_t, status),
    SIG_UINT("phase", 2u, 3u, 7u, agv_msg_ident_status_t, phase),
    SIG_UINT("abort", 8u, 4u, 13u, agv_msg_ident_status_t, abort_reason),
    SIG_UINT("step", 12u, 4u, 0u, agv_msg_ident_status_t, step),
    SIG_UINT("progress", 16u, 8u, 0u, agv_msg_ident_status_t, progress_pct),
    SIG_UINT("flags1", 24u, 8u, 0u, agv_msg_ident_status_t, flags[0]),
    SIG_UINT("flags2", 32u, 8u, 0u, agv_msg_ident_status_t, flags[1]),
    SIG_UINT("flags3", 40u, 8u, 0u, agv_msg_ident_status_t, flags[2]),
    SIG_UINT("flags4", 48u, 8u, 0u, agv_msg_ident_status_t, flags[3]),
    SIG_UINT("motors", 56u, 4u, 0u, agv_msg_ident_status_t, motors),
    SIG_UINT("applied", 60u, 1u, 2u, agv_msg_ident_status_t, applied),
};

static const agv_can_signal_t k_ident_result[] = {
    SIG_UINT("motor", 0u, 2u, 0u, agv_msg_ident_result_t, motor),
    SIG_UINT("item", 2u, 3u, 7u, agv_msg_ident_result_t, item),
    SIG_UINT("valid", 5u, 1u, 2u, agv_msg_ident_result_t, valid),
    SIG_SCALED("quality", "%", 8u, 16u, AGV_SIG_UNSIGNED, 1000u, agv_msg_ident_result_t,
               quality_pct),
    SIG_FLOAT32("value", 32u, agv_msg_ident_result_t, value),
};

/* 0.1 N at each contact: +-3276 N covers mu N of any load the base carries. */
static const agv_can_signal_t k_traction[] = {
    SIG_WHEEL4_I16("f", "N", 10u, agv_msg_traction_t, f_n),
};
/* 0.001: the margin is at most 1; over-drive down to -32.768 (saturated). */
static const agv_can_signal_t k_traction_margin[] = {
    SIG_WHEEL4_I16("margin", "", 1000u, agv_msg_traction_margin_t, margin),
};
static const agv_can_signal_t k_payload[] = {
    SIG_SCALED("mass", "kg", 0u, 16u, AGV_SIG_UNSIGNED, 10u, agv_msg_payload_t, mass_kg),
    SIG_SCALED("mass_sigma", "kg", 16u, 16u, AGV_SIG_UNSIGNED, 10u, agv_msg_payload_t,
               mass_sigma_kg),
    SIG_SCALED("yaw_inertia", "kg.m2", 32u, 16u, AGV_SIG_UNSIGNED, 100u, agv_msg_payload_t,
               yaw_inertia_kg_m2),
    SIG_SCALED("yaw_sigma", "kg.m2", 48u, 12u, AGV_SIG_UNSIGNED, 10u, agv_msg_payload_t,
               yaw_sigma_kg_m2),
    SIG_UINT("flags", 60u, 4u, 0u, agv_msg_payload_t, flags),
};

#define N_OF(a) ((uint8_t)(sizeof(a) / sizeof((a)[0])))

#define MSG(CODE, dlc, flags, sigs, type)                                          \
    [AGV_MSG_INDEX_##CODE] = { #CODE, AGV_MSG_##CODE, dlc, flags, N_OF(sigs),       \
                               (uint16_t)sizeof(type), sigs }
#define CMD_E2E (AGV_CAN_MSG_FROM_HOST | AGV_CAN_MSG_E2E)

const agv_can_msg_desc_t agv_can_message_table[AGV_MSG_INDEX_COUNT] = {
    MSG(MODE_CMD, 3u, CMD_E2E, k_mode_cmd, agv_msg_mode_cmd_t),
    MSG(TWIST_CMD, 8u, CMD_E2E, k_twist_cmd, agv_msg_twist_cmd_t),
    MSG(WHEEL_CMD, 8u, CMD_E2E, k_wheel_cmd, agv_msg_wheel_cmd_t),
    MSG(HEARTBEAT, 8u, 0u, k_heartbeat, agv_msg_heartbeat_t),
    MSG(PARAM_REQ, 8u, AGV_CAN_MSG_FROM_HOST, k_param_req, agv_msg_param_t),
    MSG(PARAM_RSP, 8u, 0u, k_param_rsp, agv_msg_param_t),
    MSG(WHEEL_REF, 8u, 0u, k_wheel_speeds, agv_msg_wheel_speeds_t),
    MSG(WHEEL_SPEED, 8u, 0u, k_wheel_speeds, agv_msg_wheel_speeds_t),
    MSG(WHEEL_TORQUE, 8u, 0u, k_wheel_torque, agv_msg_wheel_torque_t),
    MSG(MOTOR_VOLTAGE, 8u, 0u, k_motor_voltage, agv_msg_motor_voltage_t),
    MSG(MOTOR_CURRENT, 8u, 0u, k_motor_current, agv_msg_motor_current_t),
    MSG(BODY_TWIST, 8u, 0u, k_body_twist, agv_msg_body_twist_t),
    MSG(BODY_FORCE, 8u, 0u, k_body_force, agv_msg_body_force_t),
    MSG(ODOM_POSE, 8u, 0u, k_odom_pose, agv_msg_odom_pose_t),
    MSG(BUS_STATUS, 8u, 0u, k_bus_status, agv_msg_bus_status_t),
    MSG(DIAG, 8u, 0u, k_diag, agv_msg_diag_t),
    MSG(IDENT_STATUS, 8u, 0u, k_ident_status, agv_msg_ident_status_t),
    MSG(IDENT_RESULT, 8u, 0u, k_ident_result, agv_msg_ident_result_t),
    MSG(TRACTION, 8u, 0u, k_traction, agv_msg_traction_t),
    MSG(TRACTION_MARGIN, 8u, 0u, k_traction_margin, agv_msg_traction_margin_t),
    MSG(PAYLOAD, 8u, 0u, k_payload, agv_msg_payload_t),
};

#define N_MESSAGES (sizeof(agv_can_message_table) / sizeof(agv_can_message_table[0]))
_Static_assert(N_MESSAGES == AGV_MSG_INDEX_COUNT, "a message of AGV_CAN_MESSAGES has no descriptor");

size_t agv_can_msg_count(void)
{
    return N_MESSAGES;
}

const agv_can_msg_desc_t *agv_can_msg_at(size_t index)
{
    return index < N_MESSAGES ? &agv_can_message_table[index] : NULL;
}

const agv_can_msg_desc_t *agv_can_msg_find(agv_msg_code_t code)
{
    /* The codes 0x00..0x0E are the first fifteen entries (the table is in
     * code order, without gaps there): the commands and the per-tick
     * telemetry are found at their index without the search. */
    const agv_can_msg_desc_t *found = NULL;
    const size_t at = (size_t)code;
    if ((at < N_MESSAGES) && (agv_can_message_table[at].code == code)) {
        found = &agv_can_message_table[at];
    }
    bool searching = found == NULL;
    for (size_t i = 0; searching && (i < N_MESSAGES); i++) {
        if (agv_can_message_table[i].code == code) {
            found = &agv_can_message_table[i];
            searching = false;
        }
    }
    return found;
}

const agv_can_signal_t *agv_can_signal_find(const agv_can_msg_desc_t *d, const char *name)
{
    if (d == NULL || name == NULL) {
        return NULL;
    }
    for (uint8_t k = 0; k < d->n_signals; k++) {
        if (strcmp(d->signals[k].name, name) == 0) {
            return &d->signals[k];
        }
    }
    return NULL;
}

/* Physical range of a value signal (see agv/can_protocol.h). */
int agv_can_signal_range(const agv_can_signal_t *s, float *min, float *max)
{
    if (s == NULL || min == NULL || max == NULL || s->role != AGV_SIG_VALUE) {
        return -EINVAL;
    }
    if (s->encoding == AGV_SIG_FLOAT32) {
        *min = -FLT_MAX;
        *max = FLT_MAX;
        return 0;
    }
    const float per_unit = (float)s->raw_per_unit;
    *max = (float)raw_max(s) / per_unit;
    *min = s->encoding == AGV_SIG_SIGNED ? -(float)raw_max(s) / per_unit - 1.0f / per_unit : 0.0f;
    return 0;
}

