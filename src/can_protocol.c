/*
 * CAN protocol v1 codec: signal tables, generic Intel bit packer, CRC-8/J1850
 * and the E2E receiver check. See include/agv/can_protocol.h.
 */
#include "agv/can_protocol.h"

#include <errno.h>
#include <math.h>
#include <string.h>

/* ---- identifiers --------------------------------------------------------- */

#define ID_LOW_BITS   0x70u /* bits 4..6 of every protocol id */
#define CODE_NIBBLE   0x0Fu
#define CODE_RESERVED 0x0Fu /* low nibble 0x0F: the CANopen-restricted 0x7F0..0x7FF */
#define CODE_MAX      0x1Eu

uint16_t agv_can_id(uint8_t node, agv_msg_code_t code)
{
    const unsigned c = (unsigned)code;
    if (node > AGV_CAN_NODE_MAX || c > CODE_MAX || (c & CODE_NIBBLE) == CODE_RESERVED) {
        return 0u;
    }
    return (uint16_t)(((c & CODE_NIBBLE) << 7) | ID_LOW_BITS | ((c >> 4) << 3) | node);
}

int agv_can_parse_id(uint16_t id, uint8_t *node, agv_msg_code_t *code)
{
    if (id > 0x7FFu || (id & ID_LOW_BITS) != ID_LOW_BITS) {
        return -EINVAL;
    }
    const unsigned c = (((unsigned)id >> 3) & 1u) << 4 | ((unsigned)id >> 7);
    if ((c & CODE_NIBBLE) == CODE_RESERVED) {
        return -EINVAL;
    }
    if (node != NULL) {
        *node = (uint8_t)(id & 0x07u);
    }
    if (code != NULL) {
        *code = (agv_msg_code_t)c;
    }
    return 0;
}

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
    SIG_UINT("mode", 0u, 8u, 4u, agv_msg_mode_cmd_t, mode),
    SIG_COUNTER(8u, agv_msg_mode_cmd_t),
    SIG_CRC(16u),
};

static const agv_can_signal_t k_twist_cmd[] = {
    SIG_I16("vx", "m/s", 0u, 1000u, agv_msg_twist_cmd_t, vx_m_s),
    SIG_I16("vy", "m/s", 16u, 1000u, agv_msg_twist_cmd_t, vy_m_s),
    SIG_I16("wz", "rad/s", 32u, 1000u, agv_msg_twist_cmd_t, wz_rad_s),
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
    SIG_UINT("state", 0u, 8u, 4u, agv_msg_heartbeat_t, state),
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
    SIG_UINT("bus_state", 16u, 2u, 4u, agv_msg_bus_status_t, bus_state),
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
};

#define N_OF(a) ((uint8_t)(sizeof(a) / sizeof((a)[0])))

/* Positions in k_messages: the order of AGV_CAN_MESSAGES, which is code order. */
enum {
#define AGV_CAN_INDEX(CODE, name, type) AGV_MSG_INDEX_##CODE,
    AGV_CAN_MESSAGES(AGV_CAN_INDEX)
#undef AGV_CAN_INDEX
    AGV_MSG_INDEX_COUNT
};

#define MSG(CODE, dlc, flags, sigs, type)                                          \
    [AGV_MSG_INDEX_##CODE] = { #CODE, AGV_MSG_##CODE, dlc, flags, N_OF(sigs),       \
                               (uint16_t)sizeof(type), sigs }
#define CMD_E2E (AGV_CAN_MSG_FROM_HOST | AGV_CAN_MSG_E2E)

static const agv_can_msg_desc_t k_messages[] = {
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
};

#define N_MESSAGES (sizeof(k_messages) / sizeof(k_messages[0]))
_Static_assert(N_MESSAGES == AGV_MSG_INDEX_COUNT, "a message of AGV_CAN_MESSAGES has no descriptor");

size_t agv_can_msg_count(void)
{
    return N_MESSAGES;
}

const agv_can_msg_desc_t *agv_can_msg_at(size_t index)
{
    return index < N_MESSAGES ? &k_messages[index] : NULL;
}

const agv_can_msg_desc_t *agv_can_msg_find(agv_msg_code_t code)
{
    for (size_t i = 0; i < N_MESSAGES; i++) {
        if (k_messages[i].code == code) {
            return &k_messages[i];
        }
    }
    return NULL;
}

/* ---- bit packer -----------------------------------------------------------
 * The frame as one 64-bit little-endian word: Intel bit n is word bit n. */

static uint64_t load_word(const uint8_t data[8])
{
    uint64_t w = 0u;
    for (unsigned i = 0; i < 8u; i++) {
        w |= (uint64_t)data[i] << (8u * i);
    }
    return w;
}

static void store_word(uint8_t data[8], uint64_t w)
{
    for (unsigned i = 0; i < 8u; i++) {
        data[i] = (uint8_t)(w >> (8u * i));
    }
}

static bool bits_valid(uint8_t start_bit, uint8_t length)
{
    return length >= 1u && length <= 32u && (unsigned)start_bit + length <= 64u;
}

static uint64_t bit_mask(uint8_t length)
{
    return ((uint64_t)1u << length) - 1u;
}

uint32_t agv_can_get_bits(const uint8_t data[8], uint8_t start_bit, uint8_t length)
{
    if (!bits_valid(start_bit, length)) {
        return 0u;
    }
    return (uint32_t)((load_word(data) >> start_bit) & bit_mask(length));
}

int32_t agv_can_get_bits_signed(const uint8_t data[8], uint8_t start_bit, uint8_t length)
{
    if (!bits_valid(start_bit, length)) {
        return 0;
    }
    const uint32_t u = agv_can_get_bits(data, start_bit, length);
    const uint32_t sign = (uint32_t)1u << (length - 1u);
    /* (u ^ sign) - sign sign-extends without implementation-defined shifts */
    return (int32_t)((int64_t)(u ^ sign) - (int64_t)sign);
}

void agv_can_set_bits(uint8_t data[8], uint8_t start_bit, uint8_t length, uint32_t raw)
{
    if (!bits_valid(start_bit, length)) {
        return;
    }
    const uint64_t m = bit_mask(length) << start_bit;
    const uint64_t w = (load_word(data) & ~m) | (((uint64_t)raw << start_bit) & m);
    store_word(data, w);
}

/* ---- generic codec ---------------------------------------------------------- */

static uint32_t read_uint_field(const unsigned char *base, const agv_can_signal_t *s)
{
    const unsigned char *p = base + s->field_offset;
    switch (s->field_size) {
    case 1: {
        uint8_t v;
        memcpy(&v, p, sizeof v);
        return v;
    }
    case 2: {
        uint16_t v;
        memcpy(&v, p, sizeof v);
        return v;
    }
    default: {
        uint32_t v;
        memcpy(&v, p, sizeof v);
        return v;
    }
    }
}

static void write_uint_field(unsigned char *base, const agv_can_signal_t *s, uint32_t value)
{
    unsigned char *p = base + s->field_offset;
    /* the tables guarantee that the field is as wide as the signal */
    switch (s->field_size) {
    case 1: {
        const uint8_t v = (uint8_t)value;
        memcpy(p, &v, sizeof v);
        break;
    }
    case 2: {
        const uint16_t v = (uint16_t)value;
        memcpy(p, &v, sizeof v);
        break;
    }
    default:
        memcpy(p, &value, sizeof value);
        break;
    }
}

static int64_t raw_min(const agv_can_signal_t *s)
{
    return s->encoding == AGV_SIG_SIGNED ? -((int64_t)1 << (s->length_bit - 1u)) : 0;
}

static int64_t raw_max(const agv_can_signal_t *s)
{
    return s->encoding == AGV_SIG_SIGNED ? ((int64_t)1 << (s->length_bit - 1u)) - 1
                                         : (int64_t)bit_mask(s->length_bit);
}

/* Physical float -> raw: round to nearest, saturate. Returns 1 when the
 * value was clamped or NaN-zeroed, else 0; -ERANGE for a non-finite command
 * value. */
static int scaled_to_raw(float v, const agv_can_signal_t *s, bool command, uint32_t *raw)
{
    if (!isfinite(v) && command) {
        return -ERANGE;
    }
    if (isnan(v)) {
        *raw = 0u;
        return 1;
    }
    /* scaled signals are at most 24 bits wide: the bounds are exact floats */
    const float lo = (float)(int32_t)raw_min(s);
    const float hi = (float)(int32_t)raw_max(s);
    float x = v * (float)s->raw_per_unit;
    int clamped = 0;
    if (x < lo) {
        x = lo;
        clamped = 1;
    } else if (x > hi) {
        x = hi;
        clamped = 1;
    }
    /* two's complement in the low bits; set_bits masks to the length */
    *raw = (uint32_t)(int32_t)roundf(x);
    return clamped;
}

/* One signal, struct -> raw. Returns 0/1 (saturated) or a negative errno. */
static int signal_to_raw(const agv_can_signal_t *s, const unsigned char *msg, bool command,
                         uint32_t *raw)
{
    *raw = 0u;
    if (s->field_kind == AGV_FIELD_NONE) {
        return 0;
    }
    if (s->field_kind == AGV_FIELD_FLOAT) {
        float v;
        memcpy(&v, msg + s->field_offset, sizeof v);
        if (s->encoding == AGV_SIG_FLOAT32) {
            memcpy(raw, &v, sizeof v);
            return 0;
        }
        return scaled_to_raw(v, s, command, raw);
    }
    uint32_t u = read_uint_field(msg, s);
    const uint32_t max = (uint32_t)raw_max(s);
    if (s->role == AGV_SIG_COUNTER) {
        *raw = u & max;
        return 0;
    }
    if (s->n_values != 0u && u >= s->n_values) {
        return -EINVAL;
    }
    if (u > max) {
        if (command) {
            return -EINVAL;
        }
        *raw = max;
        return 1;
    }
    *raw = u;
    return 0;
}

/* The CRC byte of an E2E message (the CRC signal is byte-aligned, 8 bits). */
static uint8_t crc_byte_of(const agv_can_msg_desc_t *d)
{
    for (uint8_t i = 0; i < d->n_signals; i++) {
        if (d->signals[i].role == AGV_SIG_CRC) {
            return (uint8_t)(d->signals[i].start_bit / 8u);
        }
    }
    return 0u; /* not reached for E2E messages (checked by the unit tests) */
}

int agv_can_encode(const agv_can_msg_desc_t *d, const void *msg, uint8_t node,
                   agv_can_frame_t *out)
{
    if (d == NULL || msg == NULL || out == NULL) {
        return -EINVAL;
    }
    const uint16_t id = agv_can_id(node, d->code);
    if (id == 0u) {
        return -EINVAL;
    }
    const bool command = (d->flags & AGV_CAN_MSG_FROM_HOST) != 0u;
    agv_can_frame_t f = { .id = id, .dlc = d->dlc, .data = { 0 } };
    int saturated = 0;
    for (uint8_t i = 0; i < d->n_signals; i++) {
        const agv_can_signal_t *s = &d->signals[i];
        uint32_t raw;
        const int r = signal_to_raw(s, msg, command, &raw);
        if (r < 0) {
            return r;
        }
        saturated |= r << i;
        agv_can_set_bits(f.data, s->start_bit, s->length_bit, raw);
    }
    if ((d->flags & AGV_CAN_MSG_E2E) != 0u) {
        const uint8_t k = crc_byte_of(d);
        f.data[k] = agv_e2e_crc(id, f.data, f.dlc, k);
    }
    *out = f;
    return saturated;
}

/* Bits of the first dlc bytes that no signal covers (must be zero). */
static uint64_t reserved_mask(const agv_can_msg_desc_t *d)
{
    uint64_t used = 0u;
    for (uint8_t i = 0; i < d->n_signals; i++) {
        used |= bit_mask(d->signals[i].length_bit) << d->signals[i].start_bit;
    }
    const uint64_t in_dlc = d->dlc >= 8u ? ~(uint64_t)0u : bit_mask((uint8_t)(8u * d->dlc));
    return in_dlc & ~used;
}

int agv_can_decode(const agv_can_msg_desc_t *d, const agv_can_frame_t *in, void *msg)
{
    if (d == NULL || in == NULL || msg == NULL) {
        return -EINVAL;
    }
    agv_msg_code_t code;
    if (agv_can_parse_id(in->id, NULL, &code) != 0 || code != d->code) {
        return -ENOMSG;
    }
    if (in->dlc != d->dlc) {
        return -EBADMSG;
    }
    if ((load_word(in->data) & reserved_mask(d)) != 0u) {
        return -EINVAL;
    }
    /* validate everything before writing, so msg stays untouched on error */
    for (uint8_t i = 0; i < d->n_signals; i++) {
        const agv_can_signal_t *s = &d->signals[i];
        if (s->n_values != 0u &&
            agv_can_get_bits(in->data, s->start_bit, s->length_bit) >= s->n_values) {
            return -EINVAL;
        }
    }
    unsigned char *base = msg;
    memset(base, 0, d->struct_size); /* fields without a signal read as 0 */
    for (uint8_t i = 0; i < d->n_signals; i++) {
        const agv_can_signal_t *s = &d->signals[i];
        const uint32_t u = agv_can_get_bits(in->data, s->start_bit, s->length_bit);
        if (s->field_kind == AGV_FIELD_UINT) {
            write_uint_field(base, s, u);
        } else if (s->field_kind == AGV_FIELD_FLOAT) {
            float v;
            if (s->encoding == AGV_SIG_FLOAT32) {
                memcpy(&v, &u, sizeof v);
            } else {
                const int32_t r = s->encoding == AGV_SIG_SIGNED
                                      ? agv_can_get_bits_signed(in->data, s->start_bit,
                                                                s->length_bit)
                                      : (int32_t)u;
                /* |raw| < 2^24 and raw_per_unit is exact: the quotient is the
                 * float nearest to raw * factor */
                v = (float)r / (float)s->raw_per_unit;
            }
            memcpy(base + s->field_offset, &v, sizeof v);
        }
    }
    return 0;
}

#define AGV_CAN_DEFINE_CODEC(CODE, name, type)                                      \
    int agv_encode_##name(const type *msg, uint8_t node, agv_can_frame_t *out)      \
    {                                                                               \
        return agv_can_encode(&k_messages[AGV_MSG_INDEX_##CODE], msg, node, out);   \
    }                                                                               \
    int agv_decode_##name(const agv_can_frame_t *in, type *msg)                     \
    {                                                                               \
        return agv_can_decode(&k_messages[AGV_MSG_INDEX_##CODE], in, msg);          \
    }

AGV_CAN_MESSAGES(AGV_CAN_DEFINE_CODEC)
#undef AGV_CAN_DEFINE_CODEC

/* ---- CRC-8/SAE-J1850 and E2E --------------------------------------------------
 * Bitwise, no table: 8 shift/xor steps per byte, about 10 bytes per command
 * frame, so a few hundred cycles per frame at command rates of at most 1 kHz;
 * not worth 256 bytes of flash and a table to keep right. */

#define CRC8_POLY 0x1Du
#define CRC8_INIT 0xFFu
#define CRC8_XOROUT 0xFFu

static uint8_t crc8_update(uint8_t crc, uint8_t byte)
{
    crc ^= byte;
    for (unsigned b = 0; b < 8u; b++) {
        crc = (crc & 0x80u) != 0u ? (uint8_t)((crc << 1) ^ CRC8_POLY) : (uint8_t)(crc << 1);
    }
    return crc;
}

uint8_t agv_crc8_j1850(const uint8_t *data, size_t len)
{
    uint8_t crc = CRC8_INIT;
    for (size_t i = 0; i < len; i++) {
        crc = crc8_update(crc, data[i]);
    }
    return (uint8_t)(crc ^ CRC8_XOROUT);
}

uint8_t agv_e2e_crc(uint16_t id, const uint8_t *payload, uint8_t dlc, uint8_t crc_byte_index)
{
    const uint8_t n = dlc > 8u ? 8u : dlc;
    uint8_t crc = crc8_update(CRC8_INIT, (uint8_t)(id & 0xFFu));
    crc = crc8_update(crc, (uint8_t)(id >> 8));
    for (uint8_t i = 0; i < n; i++) {
        if (i != crc_byte_index) {
            crc = crc8_update(crc, payload[i]);
        }
    }
    return (uint8_t)(crc ^ CRC8_XOROUT);
}

int agv_can_e2e_fields(const agv_can_msg_desc_t *d, const agv_can_frame_t *in,
                       uint8_t *crc_byte_index, uint8_t *counter)
{
    if (d == NULL || in == NULL || (d->flags & AGV_CAN_MSG_E2E) == 0u) {
        return -EINVAL;
    }
    if (in->dlc != d->dlc) {
        return -EBADMSG;
    }
    for (uint8_t i = 0; i < d->n_signals; i++) {
        const agv_can_signal_t *s = &d->signals[i];
        if (s->role == AGV_SIG_COUNTER && counter != NULL) {
            *counter = (uint8_t)agv_can_get_bits(in->data, s->start_bit, s->length_bit);
        }
    }
    if (crc_byte_index != NULL) {
        *crc_byte_index = crc_byte_of(d);
    }
    return 0;
}

void agv_e2e_reset(agv_e2e_rx_state_t *s)
{
    if (s != NULL) {
        s->last_counter = 0u;
        s->synced = false;
    }
}

agv_e2e_result_t agv_e2e_check(agv_e2e_rx_state_t *s, const agv_can_frame_t *frame,
                               uint8_t crc_byte_index, uint8_t counter, uint8_t window,
                               bool enabled)
{
    if (s == NULL || frame == NULL) {
        return AGV_E2E_BAD_CRC;
    }
    if (!enabled) {
        s->synced = false;
        return AGV_E2E_OK;
    }
    if (frame->dlc > 8u || crc_byte_index >= frame->dlc ||
        agv_e2e_crc(frame->id, frame->data, frame->dlc, crc_byte_index) !=
            frame->data[crc_byte_index]) {
        return AGV_E2E_BAD_CRC;
    }
    const uint8_t w = window < 1u ? 1u : (window > AGV_E2E_WINDOW_MAX ? AGV_E2E_WINDOW_MAX : window);
    const uint8_t c = counter & 0x0Fu;
    if (s->synced) {
        const uint8_t delta = (uint8_t)((c - s->last_counter) & 0x0Fu);
        if (delta == 0u) {
            return AGV_E2E_REPEATED;
        }
        if (delta > w) {
            return AGV_E2E_JUMP;
        }
    }
    s->last_counter = c;
    s->synced = true;
    return AGV_E2E_OK;
}
