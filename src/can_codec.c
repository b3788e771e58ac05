/*
 * CAN protocol v1 codec: the Intel bit packer, the generic table-driven
 * encoder and decoder, and the typed wrappers (agv/can_protocol.h).
 */
#include "agv/can_protocol.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "agv/can_codec.h"
#include "can_internal.h"

/* ---- bit packer -------------------------------------------------------------
 * On the frame word of can_internal.h. */

static bool bits_valid(uint8_t start_bit, uint8_t length)
{
    return length >= 1u && length <= 32u && (unsigned)start_bit + length <= 64u;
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

/* roundf(x) (nearest, ties away from zero) for |x| <= 2^24, as an integer.
 * u = trunc(2 x) is exact there (2 x is), and for x >= 0
 * round(x) = floor((2 x + 1) / 2) = floor((u + 1) / 2) = (u + 1) / 2: the
 * floor of (y + 1) / 2 changes only where y is an odd integer, where
 * floor(y) = y. For x < 0 the same by symmetry (u = -trunc(-2 x)), so
 * round(x) = (u + 1) / 2 or (u - 1) / 2 with C's division towards zero. */
AGV_ALWAYS_INLINE int32_t round_to_int(float x)
{
    const float twice = x + x;
    const int32_t u = (int32_t)twice;
    const int32_t neg = (int32_t)((uint32_t)u >> 31); /* u < 0 */
    return ((u + 1) - (2 * neg)) / 2;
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
        if (isnan(v) != 0) {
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
    } else {
        /* within the raw range: not clamped */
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

int agv_can_encode_table(const agv_can_msg_desc_t *d, const void *msg, uint8_t node,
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
    unsigned saturated = 0u;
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
        if (r != 0) {
            saturated |= 1u << i;
        }
        word_set(&w, s->start_bit, s->length_bit, raw); /* tables: bits_valid */
    }
    store_word(f.data, w);
    if ((d->flags & AGV_CAN_MSG_E2E) != 0u) {
        const uint8_t k = crc_byte_of(d);
        f.data[k] = agv_e2e_crc(id, f.data, f.dlc, k);
    }
    *out = f;
    return (int)saturated;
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

int agv_can_decode_table(const agv_can_msg_desc_t *d, const agv_can_frame_t *in, void *msg)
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
        } else {
            /* AGV_FIELD_NONE (the CRC): no field */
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

/* ---- specialised paths for the per-tick messages ----------------------------
 * The table walk above costs about 90 instructions per signal; the messages
 * sent or received on every control tick take a straight-line path instead.
 * Each one assumes its table's layout (start bits, lengths, factors, field
 * offsets); tests/unit/test_can_fast.c checks those assumptions against the
 * tables (which test-dbc checks against docs/agv_can.dbc) and that both paths
 * give identical frames, structs and return codes for many random values. */

/* The telemetry messages of four signed 16-bit signals at bits 0/16/32/48,
 * one float field each at offsets 0/4/8/12, no E2E (SIG_WHEEL4_I16 in
 * can_messages.c). */
/* The five wheel4 messages WHEEL_REF .. MOTOR_CURRENT: neighbours in the
 * table with neighbouring codes (the table's entry at AGV_MSG_INDEX_X has
 * the code AGV_MSG_X), all below 0x0F, so that code i of them has the id
 * CAN_ID_BASE(WHEEL_REF) + (i << 7) | node. */
#define WHEEL4_COUNT 5u
_Static_assert(((unsigned)AGV_MSG_INDEX_MOTOR_CURRENT - (unsigned)AGV_MSG_INDEX_WHEEL_REF) ==
                   (WHEEL4_COUNT - 1u),
               "the wheel4 messages are five neighbours in the table");
_Static_assert((((unsigned)AGV_MSG_WHEEL_SPEED - (unsigned)AGV_MSG_WHEEL_REF) == 1u) &&
                   (((unsigned)AGV_MSG_WHEEL_TORQUE - (unsigned)AGV_MSG_WHEEL_REF) == 2u) &&
                   (((unsigned)AGV_MSG_MOTOR_VOLTAGE - (unsigned)AGV_MSG_WHEEL_REF) == 3u) &&
                   (((unsigned)AGV_MSG_MOTOR_CURRENT - (unsigned)AGV_MSG_WHEEL_REF) == 4u) &&
                   ((unsigned)AGV_MSG_MOTOR_CURRENT < CAN_CODE_RESERVED),
               "the wheel4 messages have neighbouring codes of the first page");

/* Which of the five d is (0..4), or WHEEL4_COUNT when none: the
 * descriptor its code would have among them must be d itself. */
static unsigned wheel4_index(const agv_can_msg_desc_t *d)
{
    const unsigned i = (unsigned)d->code - (unsigned)AGV_MSG_WHEEL_REF; /* wraps below */
    unsigned r = WHEEL4_COUNT;
    if ((i < WHEEL4_COUNT) && (d == &agv_can_message_table[(unsigned)AGV_MSG_INDEX_WHEEL_REF + i])) {
        r = i;
    }
    return r;
}

/* scaled_to_raw for a signed 16-bit telemetry signal (not a command):
 * NaN gives 0, beyond the range the limit, both flagged as saturated. */
AGV_ALWAYS_INLINE uint32_t i16_to_raw(float v, float raw_per_unit, unsigned bit,
                                      unsigned *saturated)
{
    const float x = v * raw_per_unit;
    uint32_t raw;
    /* |x| <= 32767 (the common case) on x's bits with one integer
     * comparison: the magnitude's bits shifted out of the sign order as
     * the magnitude does, NaN above every finite value. The ends of the
     * range (up to 32767.5 and from -32768.5 on) take the general test:
     * x in [-32768, 32767] with one comparison: x + 0.5 is exact near
     * both ends (a multiple of x's ulp there), elsewhere its rounding does
     * not cross 32767.5; NaN fails. */
    if (((agv_float_bits(x) << 1) <= (0x46FFFE00u << 1)) || (fabsf(x + 0.5f) <= 32767.5f)) {
        /* round_to_int(x) & 0xFFFF: with u = trunc(2 x) and neg = (u < 0),
         * round_to_int(x) = floor((u + 1 - neg) / 2) (for u >= 0 that is
         * (u + 1) / 2; for u < 0, (u - 1) / 2 towards zero is floor(u / 2)),
         * and the low 16 bits of floor(v / 2) are bits 1..16 of v in two's
         * complement. */
        const float twice = x + x;
        const int32_t t = (int32_t)twice;
        const uint32_t u = (uint32_t)t;
        raw = ((u + 1u - (u >> 31)) >> 1) & 0xFFFFu;
    } else {
        *saturated |= bit;
        if (x > 0.0f) {
            raw = 0x7FFFu;
        } else if (x < 0.0f) {
            raw = 0x8000u;
        } else {
            raw = 0u; /* NaN */
        }
    }
    return raw;
}

/* v: the message struct, four floats at 0/4/8/12 (checked by the tests). */
/* d: the neighbour i (wheel4_index). */
AGV_ALWAYS_INLINE int encode_wheel4_i16(const agv_can_msg_desc_t *d, unsigned i, const float *v,
                                         uint8_t node, agv_can_frame_t *out)
{
    int rc = -EINVAL;
    if (node <= AGV_CAN_NODE_MAX) { /* can_id_of(node, d->code) != 0 */
        const uint16_t id =
            (uint16_t)((CAN_ID_BASE(AGV_MSG_WHEEL_REF) + (i << CAN_ID_CODE_SHIFT)) |
                       node);
        /* The four signals share one factor (SIG_WHEEL4_I16). */
        const float k = (float)d->signals[0].raw_per_unit;
        unsigned saturated = 0u;
        /* Written out: -Os keeps a loop of four. */
        const uint32_t r0 = i16_to_raw(v[0], k, 1u, &saturated);
        const uint32_t r1 = i16_to_raw(v[1], k, 2u, &saturated);
        const uint32_t r2 = i16_to_raw(v[2], k, 4u, &saturated);
        const uint32_t r3 = i16_to_raw(v[3], k, 8u, &saturated);
        const frame_word_t w = { r0 | (r1 << 16), r2 | (r3 << 16) };
        /* The frame field by field (v is read above: out may alias it). */
        out->id = id;
        out->dlc = d->dlc;
        store_word(out->data, w);
        rc = (int)saturated;
    }
    return rc;
}

/* TWIST_CMD (layout: can_internal.h). */
static int decode_twist_cmd_fast(const agv_can_frame_t *in, void *msg)
{
    int rc;
    /* agv_can_parse_id(id) gives TWIST_CMD exactly for these ids: any
     * other id is not a protocol id (above 11 bits, bits 4..6 not set, a
     * reserved code) or has another code. */
    if ((in->id & ~CAN_ID_NODE_MASK) != CAN_ID_BASE(AGV_MSG_TWIST_CMD)) {
        rc = -ENOMSG;
    } else if (in->dlc != 8u) {
        rc = -EBADMSG;
    } else {
        agv_msg_twist_cmd_t *const m = msg;
        rc = twist_cmd_from_word(load_word(in->data), m);
    }
    return rc;
}

int agv_can_encode(const agv_can_msg_desc_t *d, const void *msg, uint8_t node,
                   agv_can_frame_t *out)
{
    int rc;
    const unsigned i =
        ((d != NULL) && (msg != NULL) && (out != NULL)) ? wheel4_index(d) : WHEEL4_COUNT;
    if (i < WHEEL4_COUNT) {
        rc = encode_wheel4_i16(d, i, msg, node, out);
    } else {
        rc = agv_can_encode_table(d, msg, node, out);
    }
    return rc;
}

int agv_can_decode(const agv_can_msg_desc_t *d, const agv_can_frame_t *in, void *msg)
{
    int rc;
    if ((in != NULL) && (msg != NULL) &&
        (d == &agv_can_message_table[AGV_MSG_INDEX_TWIST_CMD])) {
        rc = decode_twist_cmd_fast(in, msg);
    } else {
        rc = agv_can_decode_table(d, in, msg);
    }
    return rc;
}

#define AGV_CAN_DEFINE_CODEC(CODE, name, type)                                      \
    int agv_encode_##name(const type *msg, uint8_t node, agv_can_frame_t *out)      \
    {                                                                               \
        return agv_can_encode(&agv_can_message_table[AGV_MSG_INDEX_##CODE], msg, node, out);   \
    }                                                                               \
    int agv_decode_##name(const agv_can_frame_t *in, type *msg)                     \
    {                                                                               \
        return agv_can_decode(&agv_can_message_table[AGV_MSG_INDEX_##CODE], in, msg);          \
    }

AGV_CAN_MESSAGES(AGV_CAN_DEFINE_CODEC)
#undef AGV_CAN_DEFINE_CODEC

