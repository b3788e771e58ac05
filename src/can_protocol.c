/*
 * CAN protocol v1 codec: signal tables, generic Intel bit packer, CRC-8/J1850
 * and the E2E receiver check. See include/agv/can_protocol.h.
 */
#include "agv/can_protocol.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <string.h>

#include "agv/inline_util.h"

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
    SIG_UINT("rx_overflow", 48u, 8u, 0u, agv_msg_diag_t, rx_overflow),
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

/* ---- bit packer -----------------------------------------------------------
 * The frame as one 64-bit little-endian word (Intel bit n is word bit n),
 * kept as two 32-bit halves: lo = bytes 0..3, hi = bytes 4..7. The
 * Cortex-M4 has no 64-bit shifts, and a signal lies in one half or
 * straddles the middle once. The codec assembles the word from the bytes
 * once per frame, not once per signal; the byte-wise form is portable and
 * compilers turn it into one load or store on little-endian targets. */

typedef struct {
    uint32_t lo; /* Intel bits 0..31 */
    uint32_t hi; /* Intel bits 32..63 */
} frame_word_t;

AGV_ALWAYS_INLINE uint32_t load_le32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

AGV_ALWAYS_INLINE void store_le32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

AGV_ALWAYS_INLINE frame_word_t load_word(const uint8_t data[8])
{
    const frame_word_t w = { load_le32(data), load_le32(data + 4) };
    return w;
}

AGV_ALWAYS_INLINE void store_word(uint8_t data[8], frame_word_t w)
{
    store_le32(data, w.lo);
    store_le32(data + 4, w.hi);
}

static bool bits_valid(uint8_t start_bit, uint8_t length)
{
    return length >= 1u && length <= 32u && (unsigned)start_bit + length <= 64u;
}

/* The low `length` bits set, length 1..32. */
AGV_ALWAYS_INLINE uint32_t low_mask(unsigned length)
{
    return 0xFFFFFFFFu >> (32u - length);
}

/* Bits start..start+length-1 of the word (lo, hi); (start, length) must be
 * bits_valid. */
AGV_ALWAYS_INLINE uint32_t word_get(uint32_t lo, uint32_t hi, unsigned start, unsigned length)
{
    uint32_t v;
    if (start >= 32u) {
        v = hi >> (start - 32u);
    } else if (start == 0u) {
        v = lo; /* a shift by 32 would be undefined */
    } else {
        v = (lo >> start) | (hi << (32u - start));
    }
    return v & low_mask(length);
}

/* Replaces bits start..start+length-1 of *w by the low bits of raw;
 * (start, length) must be bits_valid. */
AGV_ALWAYS_INLINE void word_set(frame_word_t *w, unsigned start, unsigned length, uint32_t raw)
{
    const uint32_t m = low_mask(length);
    const uint32_t v = raw & m;
    if (start >= 32u) {
        const unsigned s = start - 32u;
        w->hi = (w->hi & ~(m << s)) | (v << s);
        return;
    }
    w->lo = (w->lo & ~(m << start)) | (v << start);
    if (start + length > 32u) {
        /* straddles the middle (start >= 1 here): the upper part goes to hi */
        const unsigned s = 32u - start;
        w->hi = (w->hi & ~(m >> s)) | (v >> s);
    }
}

/* Two's complement of the low `length` bits of u (length 1..32), without
 * implementation-defined conversions or shifts. */
AGV_ALWAYS_INLINE int32_t sign_extend(uint32_t u, unsigned length)
{
    const uint32_t sign = (uint32_t)1u << (length - 1u);
    const uint32_t x = (u & low_mask(length)) ^ sign; /* value + sign, in [0, 2 sign) */
    if (x >= sign) {
        return (int32_t)(x - sign);
    }
    return -(int32_t)(sign - 1u - x) - 1; /* sign - 1 - x in [0, sign - 1] */
}

uint32_t agv_can_get_bits(const uint8_t data[8], uint8_t start_bit, uint8_t length)
{
    if (!bits_valid(start_bit, length)) {
        return 0u;
    }
    const frame_word_t w = load_word(data);
    return word_get(w.lo, w.hi, start_bit, length);
}

int32_t agv_can_get_bits_signed(const uint8_t data[8], uint8_t start_bit, uint8_t length)
{
    if (!bits_valid(start_bit, length)) {
        return 0;
    }
    const frame_word_t w = load_word(data);
    return sign_extend(word_get(w.lo, w.hi, start_bit, length), length);
}

void agv_can_set_bits(uint8_t data[8], uint8_t start_bit, uint8_t length, uint32_t raw)
{
    if (!bits_valid(start_bit, length)) {
        return;
    }
    frame_word_t w = load_word(data);
    word_set(&w, start_bit, length, raw);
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

/* Largest raw value of a signal (length 1..32). */
static uint32_t raw_max(const agv_can_signal_t *s)
{
    return s->encoding == AGV_SIG_SIGNED ? ((uint32_t)1u << (s->length_bit - 1u)) - 1u
                                         : low_mask(s->length_bit);
}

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

/* roundf(x) (nearest, ties away from zero) for |x| <= 2^24, as an integer:
 * t = trunc(x) is exact there, and so is x - t (|x - t| < 1, same sign). */
static int32_t round_to_int(float x)
{
    int32_t t = (int32_t)x;
    const float frac = x - (float)t;
    if (frac >= 0.5f) {
        t++;
    } else if (frac <= -0.5f) {
        t--;
    }
    return t;
}

/* Physical float -> raw: round to nearest, saturate. Returns 1 when the
 * value was clamped or NaN-zeroed, else 0; -ERANGE for a non-finite command
 * value. */
static int scaled_to_raw(float v, const agv_can_signal_t *s, bool command, uint32_t *raw)
{
    if (!isfinite(v)) {
        if (command) {
            return -ERANGE;
        }
        if (isnan(v)) {
            *raw = 0u;
            return 1;
        }
    }
    /* scaled signals are at most 24 bits wide (checked by the unit tests):
     * the bounds are exact floats */
    const float hi = (float)raw_max(s);
    const float lo = s->encoding == AGV_SIG_SIGNED ? -hi - 1.0f : 0.0f;
    float x = v * (float)s->raw_per_unit;
    int clamped = 0;
    if (x < lo) {
        x = lo;
        clamped = 1;
    } else if (x > hi) {
        x = hi;
        clamped = 1;
    }
    /* two's complement in the low bits; word_set masks to the length */
    *raw = (uint32_t)round_to_int(x);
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
    const uint32_t max = raw_max(s);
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
    const agv_can_signal_t *const sig = d->signals;
    const unsigned n = d->n_signals;
    for (unsigned i = 0; i < n; i++) {
        if (sig[i].role == AGV_SIG_CRC) {
            return (uint8_t)(sig[i].start_bit / 8u);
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
    frame_word_t w = { 0u, 0u };
    int saturated = 0;
    /* n and the table in locals: the stores below may alias *d */
    const agv_can_signal_t *const sig = d->signals;
    const unsigned n = d->n_signals;
    for (unsigned i = 0; i < n; i++) {
        const agv_can_signal_t *s = &sig[i];
        uint32_t raw;
        const int r = signal_to_raw(s, msg, command, &raw);
        if (r < 0) {
            return r;
        }
        saturated |= r << i;
        word_set(&w, s->start_bit, s->length_bit, raw); /* tables: bits_valid */
    }
    store_word(f.data, w);
    if ((d->flags & AGV_CAN_MSG_E2E) != 0u) {
        const uint8_t k = crc_byte_of(d);
        f.data[k] = agv_e2e_crc(id, f.data, f.dlc, k);
    }
    *out = f;
    return saturated;
}

/* The bits of the first dlc bytes (dlc <= 8). */
static frame_word_t dlc_mask(uint8_t dlc)
{
    frame_word_t m = { 0xFFFFFFFFu, 0xFFFFFFFFu };
    if (dlc < 8u) {
        m.hi = dlc > 4u ? low_mask(8u * (dlc - 4u)) : 0u;
        if (dlc < 4u) {
            m.lo = dlc > 0u ? low_mask(8u * dlc) : 0u;
        }
    }
    return m;
}

/* Decoding goes through a staging copy of the message struct, so that one
 * pass over the signals can both validate and convert, and msg is written
 * only when the whole frame is valid. */
#define STAGING_WORDS 8u
#define AGV_CAN_STAGING_CHECK(CODE, name, type)                                   \
    _Static_assert(sizeof(type) <= 4u * STAGING_WORDS,                           \
                   #type " does not fit the decode staging buffer");
AGV_CAN_MESSAGES(AGV_CAN_STAGING_CHECK)
#undef AGV_CAN_STAGING_CHECK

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
    const size_t size = d->struct_size;
    if (size > 4u * STAGING_WORDS) {
        return -EINVAL; /* not reached: every table's struct fits (asserted above) */
    }
    /* Zeroed word by word (an initializer would be a memset call): fields
     * without a signal read as 0. */
    uint32_t staging[STAGING_WORDS];
    const size_t n_words = (size + 3u) / 4u;
    for (size_t k = 0; k < n_words; k++) {
        staging[k] = 0u;
    }
    unsigned char *base = (unsigned char *)staging;
    const frame_word_t w = load_word(in->data); /* once per frame */
    /* The tables keep every signal bits_valid (checked by the unit tests). */
    frame_word_t used = { 0u, 0u };
    /* n and the table in locals: the stores below may alias *d */
    const agv_can_signal_t *const sig = d->signals;
    const unsigned n = d->n_signals;
    for (unsigned i = 0; i < n; i++) {
        const agv_can_signal_t *s = &sig[i];
        const uint32_t u = word_get(w.lo, w.hi, s->start_bit, s->length_bit);
        word_set(&used, s->start_bit, s->length_bit, 0xFFFFFFFFu);
        if (s->n_values != 0u && u >= s->n_values) {
            return -EINVAL; /* enumeration out of range */
        }
        if (s->field_kind == AGV_FIELD_UINT) {
            write_uint_field(base, s, u);
        } else if (s->field_kind == AGV_FIELD_FLOAT) {
            float v;
            if (s->encoding == AGV_SIG_FLOAT32) {
                memcpy(&v, &u, sizeof v);
            } else {
                const int32_t r =
                    s->encoding == AGV_SIG_SIGNED ? sign_extend(u, s->length_bit) : (int32_t)u;
                /* |raw| < 2^24 and raw_per_unit is exact: the quotient is the
                 * float nearest to raw * factor */
                v = (float)r / (float)s->raw_per_unit;
            }
            memcpy(base + s->field_offset, &v, sizeof v);
        }
    }
    /* Every bit of the first dlc bytes that no signal covers must be 0. */
    const frame_word_t in_dlc = dlc_mask(d->dlc);
    if (((w.lo & in_dlc.lo & ~used.lo) | (w.hi & in_dlc.hi & ~used.hi)) != 0u) {
        return -EINVAL;
    }
    unsigned char *out = msg;
    const size_t whole_words = size / 4u;
    for (size_t k = 0; k < whole_words; k++) {
        memcpy(out + 4u * k, &staging[k], 4u); /* one word store each */
    }
    for (size_t k = 4u * whole_words; k < size; k++) {
        out[k] = base[k];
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
 * Table-driven, one lookup per byte (the CRC of every command frame is on
 * the control tick's path). k_crc8[i] is the CRC register after shifting
 * the byte i through the generator with no input following: start with
 * c = i, then 8 times c = (c & 0x80) ? ((c << 1) ^ 0x1D) & 0xFF : (c << 1) & 0xFF
 * (poly 0x1D, MSB first, no reflection). Generated offline with exactly
 * that loop; tests/unit/test_can_protocol.c checks the CRC against an
 * independent bitwise polynomial division. */

#define CRC8_INIT 0xFFu
#define CRC8_XOROUT 0xFFu

static const uint8_t k_crc8[256] = {
    0x00u, 0x1Du, 0x3Au, 0x27u, 0x74u, 0x69u, 0x4Eu, 0x53u,
    0xE8u, 0xF5u, 0xD2u, 0xCFu, 0x9Cu, 0x81u, 0xA6u, 0xBBu,
    0xCDu, 0xD0u, 0xF7u, 0xEAu, 0xB9u, 0xA4u, 0x83u, 0x9Eu,
    0x25u, 0x38u, 0x1Fu, 0x02u, 0x51u, 0x4Cu, 0x6Bu, 0x76u,
    0x87u, 0x9Au, 0xBDu, 0xA0u, 0xF3u, 0xEEu, 0xC9u, 0xD4u,
    0x6Fu, 0x72u, 0x55u, 0x48u, 0x1Bu, 0x06u, 0x21u, 0x3Cu,
    0x4Au, 0x57u, 0x70u, 0x6Du, 0x3Eu, 0x23u, 0x04u, 0x19u,
    0xA2u, 0xBFu, 0x98u, 0x85u, 0xD6u, 0xCBu, 0xECu, 0xF1u,
    0x13u, 0x0Eu, 0x29u, 0x34u, 0x67u, 0x7Au, 0x5Du, 0x40u,
    0xFBu, 0xE6u, 0xC1u, 0xDCu, 0x8Fu, 0x92u, 0xB5u, 0xA8u,
    0xDEu, 0xC3u, 0xE4u, 0xF9u, 0xAAu, 0xB7u, 0x90u, 0x8Du,
    0x36u, 0x2Bu, 0x0Cu, 0x11u, 0x42u, 0x5Fu, 0x78u, 0x65u,
    0x94u, 0x89u, 0xAEu, 0xB3u, 0xE0u, 0xFDu, 0xDAu, 0xC7u,
    0x7Cu, 0x61u, 0x46u, 0x5Bu, 0x08u, 0x15u, 0x32u, 0x2Fu,
    0x59u, 0x44u, 0x63u, 0x7Eu, 0x2Du, 0x30u, 0x17u, 0x0Au,
    0xB1u, 0xACu, 0x8Bu, 0x96u, 0xC5u, 0xD8u, 0xFFu, 0xE2u,
    0x26u, 0x3Bu, 0x1Cu, 0x01u, 0x52u, 0x4Fu, 0x68u, 0x75u,
    0xCEu, 0xD3u, 0xF4u, 0xE9u, 0xBAu, 0xA7u, 0x80u, 0x9Du,
    0xEBu, 0xF6u, 0xD1u, 0xCCu, 0x9Fu, 0x82u, 0xA5u, 0xB8u,
    0x03u, 0x1Eu, 0x39u, 0x24u, 0x77u, 0x6Au, 0x4Du, 0x50u,
    0xA1u, 0xBCu, 0x9Bu, 0x86u, 0xD5u, 0xC8u, 0xEFu, 0xF2u,
    0x49u, 0x54u, 0x73u, 0x6Eu, 0x3Du, 0x20u, 0x07u, 0x1Au,
    0x6Cu, 0x71u, 0x56u, 0x4Bu, 0x18u, 0x05u, 0x22u, 0x3Fu,
    0x84u, 0x99u, 0xBEu, 0xA3u, 0xF0u, 0xEDu, 0xCAu, 0xD7u,
    0x35u, 0x28u, 0x0Fu, 0x12u, 0x41u, 0x5Cu, 0x7Bu, 0x66u,
    0xDDu, 0xC0u, 0xE7u, 0xFAu, 0xA9u, 0xB4u, 0x93u, 0x8Eu,
    0xF8u, 0xE5u, 0xC2u, 0xDFu, 0x8Cu, 0x91u, 0xB6u, 0xABu,
    0x10u, 0x0Du, 0x2Au, 0x37u, 0x64u, 0x79u, 0x5Eu, 0x43u,
    0xB2u, 0xAFu, 0x88u, 0x95u, 0xC6u, 0xDBu, 0xFCu, 0xE1u,
    0x5Au, 0x47u, 0x60u, 0x7Du, 0x2Eu, 0x33u, 0x14u, 0x09u,
    0x7Fu, 0x62u, 0x45u, 0x58u, 0x0Bu, 0x16u, 0x31u, 0x2Cu,
    0x97u, 0x8Au, 0xADu, 0xB0u, 0xE3u, 0xFEu, 0xD9u, 0xC4u,
};

static uint8_t crc8_update(uint8_t crc, uint8_t byte)
{
    return k_crc8[(uint8_t)(crc ^ byte)];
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
    const unsigned n = dlc > 8u ? 8u : dlc;
    const unsigned skip = crc_byte_index < n ? crc_byte_index : n;
    unsigned crc = k_crc8[CRC8_INIT ^ (id & 0xFFu)];
    crc = k_crc8[crc ^ ((unsigned)id >> 8)];
    /* the bytes before and after the CRC byte */
    for (unsigned i = 0; i < skip; i++) {
        crc = k_crc8[crc ^ payload[i]];
    }
    for (unsigned i = skip + 1u; i < n; i++) {
        crc = k_crc8[crc ^ payload[i]];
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
    /* One pass: the counter, and the first CRC signal as crc_byte_of. */
    const frame_word_t w = load_word(in->data);
    uint8_t crc_index = 0u;
    bool crc_found = false;
    /* n and the table in locals: the stores below may alias *d */
    const agv_can_signal_t *const sig = d->signals;
    const unsigned n = d->n_signals;
    for (unsigned i = 0; i < n; i++) {
        const agv_can_signal_t *s = &sig[i];
        if (s->role == AGV_SIG_COUNTER) {
            if (counter != NULL) {
                *counter = (uint8_t)word_get(w.lo, w.hi, s->start_bit, s->length_bit);
            }
        } else if (s->role == AGV_SIG_CRC && !crc_found) {
            crc_index = (uint8_t)(s->start_bit / 8u);
            crc_found = true;
        }
    }
    if (crc_byte_index != NULL) {
        *crc_byte_index = crc_index;
    }
    return 0;
}

void agv_e2e_reset(agv_e2e_rx_state_t *s)
{
    if (s != NULL) {
        s->last_counter = 0u;
        s->synced = false;
        s->guard_last = false;
    }
}

void agv_e2e_resync(agv_e2e_rx_state_t *s)
{
    if (s != NULL && s->synced) {
        s->synced = false;
        s->guard_last = true;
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
        s->guard_last = false;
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
            /* A forward jump (up to half the counter range) means frames
             * were lost; the CRC is good, so this one is genuine: reject it
             * but follow its counter, so that a burst of losses costs one
             * more frame instead of a whole counter cycle. A larger delta is
             * a frame from the past and leaves the state alone. */
            if (delta <= 8u) {
                s->last_counter = c;
            }
            return AGV_E2E_JUMP;
        }
    } else if (s->guard_last && c == s->last_counter) {
        return AGV_E2E_REPEATED;
    }
    s->last_counter = c;
    s->synced = true;
    s->guard_last = false;
    return AGV_E2E_OK;
}
