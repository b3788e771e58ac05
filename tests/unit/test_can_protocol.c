/*
 * CAN protocol v1 codec (include/agv/can_protocol.h).
 *
 * Truth: the spec's id formula re-derived here and checked exhaustively over
 * all 2048 ids; frames whose bytes were worked out by hand from the signal
 * layout (two's complement, Intel bit order; derivations in the comments);
 * published CRC-8/SAE-J1850 check values (the "123456789" check value and
 * the AUTOSAR CRC library examples) plus a second CRC implementation here
 * that does polynomial long division bit by bit; E2E counter arithmetic done
 * by hand.
 */
#include "support/test_support.h"

#include <errno.h>
#include <string.h>

#include "agv/can_protocol.h"

/* ---- helpers ------------------------------------------------------------- */

static agv_can_frame_t frame_of(uint16_t id, uint8_t dlc, const uint8_t *bytes)
{
    agv_can_frame_t f = { .id = id, .dlc = dlc, .data = { 0 } };
    memcpy(f.data, bytes, dlc);
    return f;
}

static void assert_frame(const agv_can_frame_t *f, uint16_t id, uint8_t dlc, const uint8_t *bytes)
{
    assert_int_equal(f->id, id);
    assert_int_equal(f->dlc, dlc);
    assert_memory_equal(f->data, bytes, dlc);
}

static float get_float(const void *msg, const agv_can_signal_t *s)
{
    float v;
    memcpy(&v, (const unsigned char *)msg + s->field_offset, sizeof v);
    return v;
}

static void put_float(void *msg, const agv_can_signal_t *s, float v)
{
    memcpy((unsigned char *)msg + s->field_offset, &v, sizeof v);
}

static uint32_t get_uint(const void *msg, const agv_can_signal_t *s)
{
    const unsigned char *p = (const unsigned char *)msg + s->field_offset;
    uint8_t b[4] = { 0 };
    memcpy(b, p, s->field_size);
    /* little-endian host (x86-64 here); the target build does not run this */
    return (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24;
}

static void put_uint(void *msg, const agv_can_signal_t *s, uint32_t v)
{
    const uint8_t b[4] = { (uint8_t)v, (uint8_t)(v >> 8), (uint8_t)(v >> 16), (uint8_t)(v >> 24) };
    memcpy((unsigned char *)msg + s->field_offset, b, s->field_size);
}

/*
 * Field-by-field comparison of two message structs of descriptor d.
 * Scaled floats: within half an LSB (the rounding of the encoder) plus
 * 2e-7 relative (float's own resolution of value and product), so a value
 * that is not a multiple of the LSB still passes. float32: bit-identical.
 * Integers: equal, counters modulo 16.
 */
static void assert_same_msg(const agv_can_msg_desc_t *d, const void *got, const void *want)
{
    for (uint8_t i = 0; i < d->n_signals; i++) {
        const agv_can_signal_t *s = &d->signals[i];
        if (s->field_kind == AGV_FIELD_FLOAT && s->encoding == AGV_SIG_FLOAT32) {
            const float a = get_float(got, s), b = get_float(want, s);
            assert_memory_equal(&a, &b, sizeof a);
        } else if (s->field_kind == AGV_FIELD_FLOAT) {
            const double w = (double)get_float(want, s);
            assert_near(get_float(got, s), w, 0.5 / s->raw_per_unit + 2e-7 * fabs(w));
        } else if (s->field_kind == AGV_FIELD_UINT) {
            const uint32_t m = s->role == AGV_SIG_COUNTER ? 0x0Fu : 0xFFFFFFFFu;
            assert_int_equal(get_uint(got, s), get_uint(want, s) & m);
        }
    }
}

/* Second CRC implementation: polynomial long division of the augmented
 * message, one bit at a time over a bit array; init 0xFF is the same as
 * inverting the first 8 message bits. */
static uint8_t crc8_by_division(const uint8_t *data, size_t len)
{
    uint8_t bits[8 * 40 + 8];
    const size_t n = 8u * len;
    assert_true(len <= 40u);
    for (size_t i = 0; i < n; i++) {
        bits[i] = (uint8_t)((data[i / 8u] >> (7u - i % 8u)) & 1u);
        if (i < 8u) {
            bits[i] ^= 1u;
        }
    }
    memset(bits + n, 0, 8); /* multiply by x^8 */
    const uint8_t poly[9] = { 1, 0, 0, 0, 1, 1, 1, 0, 1 }; /* x^8+x^4+x^3+x^2+1 = 0x11D */
    for (size_t i = 0; i < n; i++) {
        if (bits[i]) {
            for (size_t k = 0; k < 9u; k++) {
                bits[i + k] ^= poly[k];
            }
        }
    }
    if (len == 0u) {
        return 0x00u; /* register = init = 0xFF, xor 0xFF */
    }
    uint8_t r = 0;
    for (size_t k = 0; k < 8u; k++) {
        r = (uint8_t)(r << 1 | bits[n + k]);
    }
    return (uint8_t)(r ^ 0xFFu);
}

static uint32_t lcg(uint32_t *s)
{
    *s = *s * 1664525u + 1013904223u;
    return *s >> 8;
}

/* ---- identifiers -------------------------------------------------------- */

static void test_id_hand_values(void **state)
{
    (void)state;
    assert_int_equal(agv_can_id(1, AGV_MSG_MODE_CMD), 0x071);
    assert_int_equal(agv_can_id(1, AGV_MSG_TWIST_CMD), 0x0F1);
    assert_int_equal(agv_can_id(1, AGV_MSG_WHEEL_CMD), 0x171);
    assert_int_equal(agv_can_id(1, AGV_MSG_BUS_STATUS), 0x771); /* 14 << 7 = 0x700 */
    assert_int_equal(agv_can_id(1, AGV_MSG_DIAG), 0x079);       /* page bit = 0x08 */
    assert_int_equal(agv_can_id(0, AGV_MSG_MODE_CMD), 0x070);
    assert_int_equal(agv_can_id(7, AGV_MSG_MODE_CMD), 0x077);
    assert_int_equal(agv_can_id(0, AGV_MSG_DIAG), 0x078);
    assert_int_equal(agv_can_id(7, (agv_msg_code_t)0x1E), 0x77F);
    /* invalid: node 8, low nibble 0x0F (CANopen-restricted 0x7F0..), beyond 0x1E */
    assert_int_equal(agv_can_id(8, AGV_MSG_MODE_CMD), 0);
    assert_int_equal(agv_can_id(1, (agv_msg_code_t)0x0F), 0);
    assert_int_equal(agv_can_id(1, (agv_msg_code_t)0x1F), 0);
    assert_int_equal(agv_can_id(1, (agv_msg_code_t)0x20), 0);
}

/* Every code and node against the spec formula written with arithmetic
 * instead of shifts; ids unique; low 7 bits 0x70..0x7F; parse inverts. */
static void test_id_all_codes_nodes(void **state)
{
    (void)state;
    uint8_t seen[0x800] = { 0 };
    for (unsigned code = 0; code <= 0x1Eu; code++) {
        if (code % 16u == 15u) {
            continue;
        }
        for (unsigned node = 0; node <= 7u; node++) {
            const unsigned want = (code % 16u) * 128u + 112u + (code / 16u) * 8u + node;
            const uint16_t id = agv_can_id((uint8_t)node, (agv_msg_code_t)code);
            assert_int_equal(id, want);
            assert_true((id & 0x7Fu) >= 0x70u);
            assert_int_equal(seen[id], 0);
            seen[id] = 1;
            uint8_t n = 99;
            agv_msg_code_t c = (agv_msg_code_t)99;
            assert_int_equal(agv_can_parse_id(id, &n, &c), 0);
            assert_int_equal(n, node);
            assert_int_equal(c, code);
        }
    }
}

/* Exhaustive over the 11-bit space: accepted exactly when the low 7 bits are
 * 0x70..0x7F and the id is not in 0x7F0..0x7FF. So every CANopen COB-ID of a
 * node 1..111 (function << 7 | node) is ignored. */
static void test_parse_id_rejects(void **state)
{
    (void)state;
    unsigned accepted = 0;
    for (unsigned id = 0; id < 0x800u; id++) {
        const bool ours = (id % 128u) >= 112u && id < 0x7F0u;
        const int r = agv_can_parse_id((uint16_t)id, NULL, NULL);
        assert_int_equal(r, ours ? 0 : -EINVAL);
        accepted += ours;
    }
    assert_int_equal(accepted, 15u * 16u); /* 15 low nibbles x (2 pages x 8 nodes) */
    for (unsigned fn = 0; fn < 16u; fn++) {
        for (unsigned node = 1; node <= 111u; node++) {
            assert_int_equal(agv_can_parse_id((uint16_t)(fn << 7 | node), NULL, NULL), -EINVAL);
        }
    }
    assert_int_equal(agv_can_parse_id(0x800, NULL, NULL), -EINVAL);
    assert_int_equal(agv_can_parse_id(0xFFFF, NULL, NULL), -EINVAL);
}

/* MODE_CMD of any node has a lower id (wins arbitration) than every other
 * message of any node. */
static void test_mode_cmd_priority(void **state)
{
    (void)state;
    for (unsigned n1 = 0; n1 <= 7u; n1++) {
        const uint16_t mode = agv_can_id((uint8_t)n1, AGV_MSG_MODE_CMD);
        for (size_t i = 1; i < agv_can_msg_count(); i++) {
            for (unsigned n2 = 0; n2 <= 7u; n2++) {
                assert_true(mode < agv_can_id((uint8_t)n2, agv_can_msg_at(i)->code));
            }
        }
    }
}

/* ---- tables --------------------------------------------------------------- */

static void test_tables_consistent(void **state)
{
    (void)state;
    static const struct {
        agv_msg_code_t code;
        const char *name;
        uint8_t dlc;
    } spec[] = {
        { AGV_MSG_MODE_CMD, "MODE_CMD", 3 },           { AGV_MSG_TWIST_CMD, "TWIST_CMD", 8 },
        { AGV_MSG_WHEEL_CMD, "WHEEL_CMD", 8 },         { AGV_MSG_HEARTBEAT, "HEARTBEAT", 8 },
        { AGV_MSG_PARAM_REQ, "PARAM_REQ", 8 },         { AGV_MSG_PARAM_RSP, "PARAM_RSP", 8 },
        { AGV_MSG_WHEEL_REF, "WHEEL_REF", 8 },         { AGV_MSG_WHEEL_SPEED, "WHEEL_SPEED", 8 },
        { AGV_MSG_WHEEL_TORQUE, "WHEEL_TORQUE", 8 },   { AGV_MSG_MOTOR_VOLTAGE, "MOTOR_VOLTAGE", 8 },
        { AGV_MSG_MOTOR_CURRENT, "MOTOR_CURRENT", 8 }, { AGV_MSG_BODY_TWIST, "BODY_TWIST", 8 },
        { AGV_MSG_BODY_FORCE, "BODY_FORCE", 8 },       { AGV_MSG_ODOM_POSE, "ODOM_POSE", 8 },
        { AGV_MSG_BUS_STATUS, "BUS_STATUS", 8 },       { AGV_MSG_DIAG, "DIAG", 8 },
        { AGV_MSG_IDENT_STATUS, "IDENT_STATUS", 8 },   { AGV_MSG_IDENT_RESULT, "IDENT_RESULT", 8 },
        { AGV_MSG_TRACTION, "TRACTION", 8 },
        { AGV_MSG_TRACTION_MARGIN, "TRACTION_MARGIN", 8 },
        { AGV_MSG_PAYLOAD, "PAYLOAD", 8 },
    };
    assert_int_equal(agv_can_msg_count(), sizeof spec / sizeof spec[0]);
    assert_null(agv_can_msg_at(agv_can_msg_count()));
    assert_null(agv_can_msg_find((agv_msg_code_t)0x0F));
    assert_null(agv_can_msg_find((agv_msg_code_t)0x13));
    for (size_t m = 0; m < agv_can_msg_count(); m++) {
        const agv_can_msg_desc_t *d = agv_can_msg_at(m);
        assert_int_equal(d->code, spec[m].code);
        assert_string_equal(d->name, spec[m].name);
        assert_int_equal(d->dlc, spec[m].dlc);
        assert_ptr_equal(agv_can_msg_find(d->code), d);
        const bool e2e = d->code <= AGV_MSG_WHEEL_CMD;
        assert_int_equal((d->flags & AGV_CAN_MSG_E2E) != 0u, e2e);
        uint64_t used = 0;
        unsigned counters = 0, crcs = 0;
        for (uint8_t i = 0; i < d->n_signals; i++) {
            const agv_can_signal_t *s = &d->signals[i];
            assert_true(s->length_bit >= 1u && s->length_bit <= 32u);
            assert_true(s->start_bit + s->length_bit <= 8u * d->dlc);
            const uint64_t mask = (((uint64_t)1 << s->length_bit) - 1u) << s->start_bit;
            assert_int_equal(used & mask, 0); /* no overlap */
            used |= mask;
            for (uint8_t k = 0; k < i; k++) {
                assert_string_not_equal(d->signals[k].name, s->name);
            }
            if (s->field_kind == AGV_FIELD_FLOAT) {
                assert_int_equal(s->field_size, sizeof(float));
                if (s->encoding == AGV_SIG_FLOAT32) {
                    assert_int_equal(s->length_bit, 32);
                } else {
                    assert_true(s->raw_per_unit > 0u);
                    assert_true(s->length_bit <= 24u); /* raw exact in float */
                }
            } else if (s->field_kind == AGV_FIELD_UINT) {
                assert_int_equal(s->encoding, AGV_SIG_UNSIGNED);
                assert_true(8u * s->field_size >= s->length_bit);
            }
            if (s->field_kind != AGV_FIELD_NONE) {
                assert_true(s->field_offset + s->field_size <= d->struct_size);
            }
            if (s->role == AGV_SIG_COUNTER) {
                counters++;
                assert_int_equal(s->length_bit, 4);
            }
            if (s->role == AGV_SIG_CRC) {
                crcs++;
                assert_int_equal(s->length_bit, 8);
                assert_int_equal(s->start_bit % 8u, 0);
                assert_int_equal(s->field_kind, AGV_FIELD_NONE);
            }
        }
        assert_int_equal(crcs, e2e ? 1u : 0u);
        assert_true(counters == (e2e ? 1u : 0u) || d->code == AGV_MSG_HEARTBEAT);
    }
}

/* ---- bit packer ----------------------------------------------------------- */

static void test_bit_packer(void **state)
{
    (void)state;
    uint8_t d[8] = { 0 };
    /* 0xAB at bit 4: low nibble B in the high half of byte 0, A in byte 1 */
    agv_can_set_bits(d, 4, 8, 0xAB);
    assert_int_equal(d[0], 0xB0);
    assert_int_equal(d[1], 0x0A);
    assert_int_equal(agv_can_get_bits(d, 4, 8), 0xAB);
    /* only the low `length` bits are written, neighbours kept */
    agv_can_set_bits(d, 0, 4, 0xFFFFFFF5u);
    assert_int_equal(d[0], 0xB5);
    assert_int_equal(d[1], 0x0A);
    /* 13-bit -4096 = 0x1000 straddling bytes 4..6 at bit 39 */
    memset(d, 0, sizeof d);
    agv_can_set_bits(d, 39, 13, 0x1000);
    assert_int_equal(d[6], 0x08); /* bit 51 = byte 6 bit 3 */
    assert_int_equal(agv_can_get_bits_signed(d, 39, 13), -4096);
    assert_int_equal(agv_can_get_bits(d, 39, 13), 4096);
    /* 32 bits at the top, and sign of a full 32-bit field */
    memset(d, 0, sizeof d);
    agv_can_set_bits(d, 32, 32, 0x80000001u);
    assert_int_equal(d[4], 0x01);
    assert_int_equal(d[7], 0x80);
    assert_int_equal(agv_can_get_bits(d, 32, 32), 0x80000001u);
    assert_int_equal(agv_can_get_bits_signed(d, 32, 32), INT32_MIN + 1);
    /* 1-bit signed field: 1 means -1 */
    assert_int_equal(agv_can_get_bits_signed(d, 32, 1), -1);
    /* invalid geometry: ignored / 0 */
    uint8_t before[8];
    memcpy(before, d, sizeof d);
    agv_can_set_bits(d, 60, 8, 0xFF);
    agv_can_set_bits(d, 0, 0, 0xFF);
    agv_can_set_bits(d, 0, 33, 0xFF);
    assert_memory_equal(d, before, sizeof d);
    assert_int_equal(agv_can_get_bits(d, 60, 8), 0);
    assert_int_equal(agv_can_get_bits(d, 0, 0), 0);
    assert_int_equal(agv_can_get_bits_signed(d, 0, 0), 0);
}

/* Every (start, length) the packer accepts, on random frames, against a
 * reference that treats the frame as one 64-bit little-endian integer
 * assembled here byte by byte (the codec works on two 32-bit halves).
 * Exact integer results: no tolerance. */
static uint64_t ref_word(const uint8_t d[8])
{
    uint64_t w = 0u;
    for (unsigned i = 0; i < 8u; i++) {
        w |= (uint64_t)d[i] << (8u * i);
    }
    return w;
}

static void test_bit_packer_exhaustive(void **state)
{
    (void)state;
    uint32_t seed = 4242u;
    for (int trial = 0; trial < 6; trial++) {
        uint8_t d[8];
        for (unsigned i = 0; i < 8u; i++) {
            d[i] = (uint8_t)lcg(&seed);
        }
        if (trial == 0) {
            memset(d, 0xFF, sizeof d); /* all ones: sign bits everywhere */
        }
        const uint64_t w = ref_word(d);
        for (unsigned len = 1u; len <= 32u; len++) {
            const uint64_t m = ((uint64_t)1u << len) - 1u;
            for (unsigned start = 0u; start + len <= 64u; start++) {
                const uint64_t u = (w >> start) & m;
                assert_int_equal(agv_can_get_bits(d, (uint8_t)start, (uint8_t)len), (uint32_t)u);
                const int64_t sv = (u >> (len - 1u)) != 0u ? (int64_t)u - ((int64_t)1 << len)
                                                           : (int64_t)u;
                assert_int_equal(agv_can_get_bits_signed(d, (uint8_t)start, (uint8_t)len),
                                 (int32_t)sv);
                const uint32_t raw = lcg(&seed) ^ (lcg(&seed) << 16);
                uint8_t e[8];
                memcpy(e, d, sizeof e);
                agv_can_set_bits(e, (uint8_t)start, (uint8_t)len, raw);
                const uint64_t want = (w & ~(m << start)) | (((uint64_t)raw & m) << start);
                assert_true(ref_word(e) == want);
            }
        }
    }
}

/* ---- hand-built frames --------------------------------------------------- */

typedef union {
    agv_msg_mode_cmd_t mode;
    agv_msg_twist_cmd_t twist;
    agv_msg_wheel_cmd_t wheel;
    agv_msg_heartbeat_t hb;
    agv_msg_param_t param;
    agv_msg_wheel_speeds_t speeds;
    agv_msg_wheel_torque_t torque;
    agv_msg_motor_voltage_t volt;
    agv_msg_motor_current_t cur;
    agv_msg_body_twist_t btw;
    agv_msg_body_force_t bf;
    agv_msg_odom_pose_t pose;
    agv_msg_bus_status_t bus;
    agv_msg_diag_t diag;
    agv_msg_ident_status_t istat;
    agv_msg_ident_result_t ires;
    agv_msg_traction_t trac;
    agv_msg_traction_margin_t marg;
    agv_msg_payload_t pay;
} any_msg_t;

typedef struct {
    agv_msg_code_t code;
    any_msg_t msg;
    uint16_t id; /* node 1 */
    uint8_t dlc;
    uint8_t bytes[8];
} vector_t;

/*
 * Bytes worked out by hand. Signed raw in two's complement, little-endian.
 * CRC bytes: CRC-8/J1850 of (id lo, id hi, payload without the crc byte),
 * cross-checked with crc8_by_division in test_vectors_crc.
 */
static const vector_t k_vectors[] = {
    /* mode 1, counter 5 -> 01 05 crc */
    { AGV_MSG_MODE_CMD, { .mode = { AGV_CAN_MODE_ENABLE, 5, 0 } }, 0x071, 3, { 0x01, 0x05, 0x1A } },
    /* mode 2, counter 15 */
    { AGV_MSG_MODE_CMD, { .mode = { AGV_CAN_MODE_ESTOP, 15, 0 } }, 0x071, 3, { 0x02, 0x0F, 0x1C } },
    /* 0.1 mm/s, 0.1 mrad/s (protocol 2): vx 5000 = 0x1388, vy -2500 = 0xF63C,
     * wz 10000 = 0x2710, byte 6 = counter 7 | frame 1 << 4 */
    { AGV_MSG_TWIST_CMD,
      { .twist = { 0.5f, -0.25f, 1.0f, 7, true } },
      0x0F1,
      8,
      { 0x88, 0x13, 0x3C, 0xF6, 0x10, 0x27, 0x17, 0x5E } },
    /* the worked example of docs/can-protocol.md */
    { AGV_MSG_TWIST_CMD,
      { .twist = { 0.5f, 0.0f, 0.0f, 1, false } },
      0x0F1,
      8,
      { 0x88, 0x13, 0x00, 0x00, 0x00, 0x00, 0x01, 0x03 } },
    /* 13-bit raw 200, -200 = 0x1F38, 4095, -4096 = 0x1000, counter 3 at bit 52:
     * word = 0xC8 | 0x1F38 << 13 | 0xFFF << 26 | 0x1000 << 39 | 3 << 52
     *      = 0x0038'003F'FFE7'00C8 */
    { AGV_MSG_WHEEL_CMD,
      { .wheel = { { 1.0f, -1.0f, 20.475f, -20.48f }, 3 } },
      0x171,
      8,
      { 0xC8, 0x00, 0xE7, 0xFF, 0x3F, 0x00, 0x38, 0x6D } },
    /* state 2, faults 0x1234, warnings 0xABCD, limited 5, byte 6 = version 1 | counter 9 << 4 */
    { AGV_MSG_HEARTBEAT,
      { .hb = { AGV_CAN_STATE_ENABLED, 0x1234, 0xABCD, 0x05, 1, 9 } },
      0x1F1,
      8,
      { 0x02, 0x34, 0x12, 0xCD, 0xAB, 0x05, 0x91, 0x00 } },
    /* op 1, param 0x0101, value 1.5f = 0x3FC00000 */
    { AGV_MSG_PARAM_REQ,
      { .param = { AGV_CAN_OP_WRITE, 0x0101, AGV_CAN_PST_OK, 1.5f } },
      0x271,
      8,
      { 0x01, 0x01, 0x01, 0x00, 0x00, 0x00, 0xC0, 0x3F } },
    /* op 0, param 0x0702, status 3, value 500.0f = 0x43FA0000 */
    { AGV_MSG_PARAM_RSP,
      { .param = { AGV_CAN_OP_READ, 0x0702, AGV_CAN_PST_READ_ONLY_WHILE_ENABLED, 500.0f } },
      0x2F1,
      8,
      { 0x00, 0x02, 0x07, 0x03, 0x00, 0x00, 0xFA, 0x43 } },
    /* 1500 = 0x05DC, -1500 = 0xFA24, 32767, -32768 */
    { AGV_MSG_WHEEL_REF,
      { .speeds = { { 1.5f, -1.5f, 32.767f, -32.768f } } },
      0x371,
      8,
      { 0xDC, 0x05, 0x24, 0xFA, 0xFF, 0x7F, 0x00, 0x80 } },
    { AGV_MSG_WHEEL_SPEED,
      { .speeds = { { 1.5f, -1.5f, 32.767f, -32.768f } } },
      0x3F1,
      8,
      { 0xDC, 0x05, 0x24, 0xFA, 0xFF, 0x7F, 0x00, 0x80 } },
    /* 1, -1, 250, -32768 */
    { AGV_MSG_WHEEL_TORQUE,
      { .torque = { { 0.01f, -0.01f, 2.5f, -327.68f } } },
      0x471,
      8,
      { 0x01, 0x00, 0xFF, 0xFF, 0xFA, 0x00, 0x00, 0x80 } },
    /* 1200 = 0x04B0, -2400 = 0xF6A0, 0, 5 */
    { AGV_MSG_MOTOR_VOLTAGE,
      { .volt = { { 12.0f, -24.0f, 0.0f, 0.05f } } },
      0x4F1,
      8,
      { 0xB0, 0x04, 0xA0, 0xF6, 0x00, 0x00, 0x05, 0x00 } },
    /* 123, -456 = 0xFE38, 10000 = 0x2710, -1 */
    { AGV_MSG_MOTOR_CURRENT,
      { .cur = { { 1.23f, -4.56f, 100.0f, -0.01f } } },
      0x571,
      8,
      { 0x7B, 0x00, 0x38, 0xFE, 0x10, 0x27, 0xFF, 0xFF } },
    /* 300 = 0x012C, -100 = 0xFF9C, 785.4 -> 785 = 0x0311, 2 */
    { AGV_MSG_BODY_TWIST,
      { .btw = { 0.3f, -0.1f, 0.7854f, 0.002f } },
      0x5F1,
      8,
      { 0x2C, 0x01, 0x9C, 0xFF, 0x11, 0x03, 0x02, 0x00 } },
    /* 1000 = 0x03E8, -505 = 0xFE07, 123, overdrive 0b1010 */
    { AGV_MSG_BODY_FORCE,
      { .bf = { 100.0f, -50.5f, 12.3f, 0x0A } },
      0x671,
      8,
      { 0xE8, 0x03, 0x07, 0xFE, 0x7B, 0x00, 0x0A, 0x00 } },
    /* x 12345 = 0x003039, y -25000 = 0xFF9E58 (24 bit), theta 31416 = 0x7AB8 */
    { AGV_MSG_ODOM_POSE,
      { .pose = { 1.2345f, -2.5f, 3.1416f } },
      0x6F1,
      8,
      { 0x39, 0x30, 0x00, 0x58, 0x9E, 0xFF, 0xB8, 0x7A } },
    /* tec 96, rec 5, bus_state 1, then one byte per counter */
    { AGV_MSG_BUS_STATUS,
      { .bus = { 96, 5, 1, 2, 3, 4, 5, 6 } },
      0x771,
      8,
      { 0x60, 0x05, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06 } },
    /* supply 2400 = 0x0960 (24.00 V) */
    { AGV_MSG_DIAG,
      { .diag = { 24.0f, 1, 2, 3, 4, 5 } },
      0x079,
      8,
      { 0x60, 0x09, 0x01, 0x02, 0x03, 0x04, 0x05, 0x00 } },
    /* identify, counter 3, motors 0b0101 -> 04 (3 | 5 << 4 = 53) crc; the
     * CRC-8/J1850 of 71 00 04 53 is 0xEB (tests/support/crc8_j1850.py) */
    { AGV_MSG_MODE_CMD, { .mode = { AGV_CAN_MODE_IDENTIFY, 3, 5 } }, 0x071, 3, { 0x04, 0x53, 0xEB } },
    /* running (1) | levels (4) << 2 = 0x11; abort 0 | step 3 << 4 = 0x30; 46 %;
     * flags 00 40 00 04; motors 0xF, applied 0 */
    { AGV_MSG_IDENT_STATUS,
      { .istat = { 1, 4, 0, 3, 46, { 0x00, 0x40, 0x00, 0x04 }, 0x0F, 0 } },
      0x0F9,
      8,
      { 0x11, 0x30, 0x2E, 0x00, 0x40, 0x00, 0x04, 0x0F } },
    /* motor 2 | J (4) << 2 | valid << 5 = 0x32; quality 1.234 % = 1234 = 0x04D2;
     * value 0.0634f = 0x3D81D7DC */
    { AGV_MSG_IDENT_RESULT,
      { .ires = { 2, 4, 1, 1.234f, 0.0634f } },
      0x179,
      8,
      { 0x32, 0xD2, 0x04, 0x00, 0xDC, 0xD7, 0x81, 0x3D } },
    /* code 0x1A: id (0xA << 7) | 0x70 | 0x08 | 1 = 0x579; x10: 123 = 0x007B,
     * -45 = 0xFFD3, 1, -3000 = 0xF448 */
    { AGV_MSG_TRACTION,
      { .trac = { { 12.3f, -4.5f, 0.1f, -300.0f } } },
      0x579,
      8,
      { 0x7B, 0x00, 0xD3, 0xFF, 0x01, 0x00, 0x48, 0xF4 } },
    /* code 0x1B: 0x5F9; x1000: 1000 = 0x03E8, 500 = 0x01F4, -250 = 0xFF06,
     * -2000 = 0xF830 */
    { AGV_MSG_TRACTION_MARGIN,
      { .marg = { { 1.0f, 0.5f, -0.25f, -2.0f } } },
      0x5F9,
      8,
      { 0xE8, 0x03, 0xF4, 0x01, 0x06, 0xFF, 0x30, 0xF8 } },
    /* code 0x1C: 0x679; mass 3085 = 0x0C0D, sigma 123 = 0x007B, yaw 2174 =
     * 0x087E, yaw sigma 55 = 0x037 in bits 48..59, flags 9 in bits 60..63:
     * byte 6 = 0x37, byte 7 = 0x0 | 9 << 4 = 0x90 */
    { AGV_MSG_PAYLOAD,
      { .pay = { 308.5f, 12.3f, 21.74f, 5.5f, 0x9 } },
      0x679,
      8,
      { 0x0D, 0x0C, 0x7B, 0x00, 0x7E, 0x08, 0x37, 0x90 } },
};

#define N_VECTORS (sizeof k_vectors / sizeof k_vectors[0])

static void test_vectors_encode(void **state)
{
    (void)state;
    bool covered[0x20] = { false };
    for (size_t i = 0; i < N_VECTORS; i++) {
        const vector_t *v = &k_vectors[i];
        const agv_can_msg_desc_t *d = agv_can_msg_find(v->code);
        assert_non_null(d);
        agv_can_frame_t f;
        memset(&f, 0xEE, sizeof f);
        assert_int_equal(agv_can_encode(d, &v->msg, 1, &f), 0); /* nothing saturated */
        assert_frame(&f, v->id, v->dlc, v->bytes);
        covered[v->code] = true;
    }
    for (size_t m = 0; m < agv_can_msg_count(); m++) {
        assert_true(covered[agv_can_msg_at(m)->code]); /* a vector for every message */
    }
}

static void test_vectors_decode(void **state)
{
    (void)state;
    for (size_t i = 0; i < N_VECTORS; i++) {
        const vector_t *v = &k_vectors[i];
        const agv_can_msg_desc_t *d = agv_can_msg_find(v->code);
        const agv_can_frame_t f = frame_of(v->id, v->dlc, v->bytes);
        any_msg_t got;
        memset(&got, 0x5A, sizeof got);
        assert_int_equal(agv_can_decode(d, &f, &got), 0);
        assert_same_msg(d, &got, &v->msg);
    }
}

/* Decoded values are the float nearest raw * factor, spelled out for a few. */
static void test_decode_exact_values(void **state)
{
    (void)state;
    agv_msg_twist_cmd_t t;
    const agv_can_frame_t ft = frame_of(0x0F1, 8, k_vectors[2].bytes);
    assert_int_equal(agv_decode_twist_cmd(&ft, &t), 0);
    assert_true(t.vx_m_s == 0.5f && t.vy_m_s == -0.25f && t.wz_rad_s == 1.0f);
    assert_int_equal(t.counter, 7);
    assert_true(t.world_frame);

    agv_msg_odom_pose_t p;
    const agv_can_frame_t fp = frame_of(0x6F1, 8, k_vectors[15].bytes);
    assert_int_equal(agv_decode_odom_pose(&fp, &p), 0);
    assert_true(p.x_m == (float)(12345 / 10000.0));
    assert_true(p.y_m == -2.5f);
    assert_true(p.theta_rad == (float)(31416 / 10000.0));

    agv_msg_wheel_cmd_t w;
    const agv_can_frame_t fw = frame_of(0x171, 8, k_vectors[4].bytes);
    assert_int_equal(agv_decode_wheel_cmd(&fw, &w), 0);
    assert_true(w.w_rad_s[0] == 1.0f && w.w_rad_s[1] == -1.0f);
    assert_true(w.w_rad_s[2] == (float)(4095 / 200.0) && w.w_rad_s[3] == -20.48f);
    assert_int_equal(w.counter, 3);

    agv_msg_param_t q;
    const agv_can_frame_t fq = frame_of(0x2F1, 8, k_vectors[7].bytes);
    assert_int_equal(agv_decode_param_rsp(&fq, &q), 0);
    assert_int_equal(q.op, AGV_CAN_OP_READ);
    assert_int_equal(q.param, 0x0702);
    assert_int_equal(q.status, AGV_CAN_PST_READ_ONLY_WHILE_ENABLED);
    assert_true(q.value == 500.0f);
}

/* CRC bytes of the E2E vectors agree with the division implementation. */
static void test_vectors_crc(void **state)
{
    (void)state;
    for (size_t i = 0; i < N_VECTORS; i++) {
        const vector_t *v = &k_vectors[i];
        if (v->code > AGV_MSG_WHEEL_CMD) {
            continue;
        }
        uint8_t buf[10] = { (uint8_t)(v->id & 0xFF), (uint8_t)(v->id >> 8) };
        memcpy(buf + 2, v->bytes, (size_t)v->dlc - 1u); /* crc is the last byte in v1 */
        assert_int_equal(crc8_by_division(buf, (size_t)v->dlc + 1u), v->bytes[v->dlc - 1]);
    }
}

/* Each typed wrapper is bound to its own message. */
static void test_typed_wrappers(void **state)
{
    (void)state;
    agv_can_frame_t f;
    const agv_can_frame_t alien = frame_of(0x7F1, 8, (const uint8_t[8]){ 0 }); /* not ours */
#define CHECK_WRAPPER(CODE, name, type)                                            \
    {                                                                             \
        type m;                                                                   \
        memset(&m, 0, sizeof m);                                                  \
        assert_true(agv_encode_##name(&m, 3, &f) >= 0);                           \
        assert_int_equal(f.id, agv_can_id(3, AGV_MSG_##CODE));                    \
        assert_int_equal(f.dlc, agv_can_msg_find(AGV_MSG_##CODE)->dlc);           \
        assert_int_equal(agv_decode_##name(&f, &m), 0);                           \
        assert_int_equal(agv_decode_##name(&alien, &m), -ENOMSG);                 \
    }
    AGV_CAN_MESSAGES(CHECK_WRAPPER)
#undef CHECK_WRAPPER
}

/* ---- round trip ------------------------------------------------------------- */

/* Random in-range values for every signal of every message survive
 * encode -> decode within half an LSB (see assert_same_msg). */
static void test_round_trip_random(void **state)
{
    (void)state;
    uint32_t seed = 12345u;
    for (size_t m = 0; m < agv_can_msg_count(); m++) {
        const agv_can_msg_desc_t *d = agv_can_msg_at(m);
        for (int trial = 0; trial < 500; trial++) {
            any_msg_t in, out;
            memset(&in, 0, sizeof in);
            for (uint8_t i = 0; i < d->n_signals; i++) {
                const agv_can_signal_t *s = &d->signals[i];
                const uint32_t r = lcg(&seed);
                if (s->field_kind == AGV_FIELD_FLOAT && s->encoding == AGV_SIG_FLOAT32) {
                    float v = (float)((double)(int32_t)(r - 0x800000u) * 1e-3);
                    put_float(&in, s, v);
                } else if (s->field_kind == AGV_FIELD_FLOAT) {
                    /* uniform over the raw range, not on LSB multiples */
                    const double span = ldexp(1.0, s->length_bit);
                    const double lo = s->encoding == AGV_SIG_SIGNED ? -span / 2.0 : 0.0;
                    /* one LSB clear of each end, so float rounding never saturates */
                    const double raw = lo + 1.0 + (span - 3.0) * (double)r / 16777216.0;
                    put_float(&in, s, (float)(raw / s->raw_per_unit));
                } else if (s->field_kind == AGV_FIELD_UINT) {
                    const uint32_t n = s->n_values != 0u ? s->n_values : (1u << s->length_bit);
                    put_uint(&in, s, r % n);
                }
            }
            agv_can_frame_t f;
            assert_int_equal(agv_can_encode(d, &in, 1, &f), 0);
            assert_int_equal(agv_can_decode(d, &f, &out), 0);
            assert_same_msg(d, &out, &in);
        }
    }
}

/* ---- rounding and saturation ------------------------------------------------ */

static void test_rounding(void **state)
{
    (void)state;
    agv_can_frame_t f;
    /* 0.25 N * 10 = 2.5 exactly: ties round away from zero -> 3 and -3 */
    agv_msg_body_force_t bf = { 0.25f, -0.25f, 0.04f, 0 };
    assert_int_equal(agv_encode_body_force(&bf, 1, &f), 0);
    assert_int_equal(f.data[0], 3);
    assert_int_equal(f.data[1], 0);
    assert_int_equal(f.data[2], 0xFD); /* -3 */
    assert_int_equal(f.data[3], 0xFF);
    assert_int_equal(f.data[4], 0); /* 0.4 LSB -> 0 */
    /* 0.0006 m/s = 0.6 LSB -> 1; -0.0006 -> -1; 0.0004 -> 0 */
    agv_msg_body_twist_t bt = { 0.0006f, -0.0006f, 0.0004f, -0.0004f };
    assert_int_equal(agv_encode_body_twist(&bt, 1, &f), 0);
    const uint8_t want[8] = { 0x01, 0x00, 0xFF, 0xFF, 0x00, 0x00, 0x00, 0x00 };
    assert_memory_equal(f.data, want, 8);
}

/* Telemetry saturates to the raw range (never wraps), NaN encodes as 0; the
 * return value flags each such signal (bit = index in the signal table). */
static void test_telemetry_saturation(void **state)
{
    (void)state;
    agv_can_frame_t f;
    const float nan = nanf("");
    agv_msg_body_twist_t bt = { 100.0f, -100.0f, nan, INFINITY };
    assert_int_equal(agv_encode_body_twist(&bt, 1, &f), 0x0F);
    const uint8_t want_bt[8] = { 0xFF, 0x7F, 0x00, 0x80, 0x00, 0x00, 0xFF, 0x7F };
    assert_memory_equal(f.data, want_bt, 8);

    agv_msg_odom_pose_t p = { 900.0f, -INFINITY, 3.0f };
    assert_int_equal(agv_encode_odom_pose(&p, 1, &f), 0x03);
    /* x = +2^23 - 1 = 0x7FFFFF, y = -2^23 = 0x800000, theta 30000 = 0x7530 */
    const uint8_t want_p[8] = { 0xFF, 0xFF, 0x7F, 0x00, 0x00, 0x80, 0x30, 0x75 };
    assert_memory_equal(f.data, want_p, 8);

    /* unsigned scaled: negative supply -> 0, 700 V -> 65535 */
    agv_msg_diag_t dg = { -5.0f, 300, 255, 1000000, 0, 70000 };
    assert_int_equal(agv_encode_diag(&dg, 1, &f), 0x01 | 0x02 | 0x08 | 0x20);
    const uint8_t want_dg[8] = { 0x00, 0x00, 0xFF, 0xFF, 0xFF, 0x00, 0xFF, 0x00 };
    assert_memory_equal(f.data, want_dg, 8);
    dg.supply_v = 700.0f;
    assert_int_equal(agv_encode_diag(&dg, 1, &f), 0x01 | 0x02 | 0x08 | 0x20);
    assert_int_equal(f.data[0], 0xFF);
    assert_int_equal(f.data[1], 0xFF);

    /* counters saturate at 255; tec 300 -> 255 */
    agv_msg_bus_status_t bs = { 300, 10, 3, 256, 0, 70000, 255, 1 };
    assert_int_equal(agv_encode_bus_status(&bs, 1, &f), 0x01 | 0x08 | 0x20);
    const uint8_t want_bs[8] = { 0xFF, 0x0A, 0x03, 0xFF, 0x00, 0xFF, 0xFF, 0x01 };
    assert_memory_equal(f.data, want_bs, 8);

    /* overdrive (4 bits) 0x1F -> 0x0F */
    agv_msg_body_force_t bf = { 0.0f, 0.0f, 0.0f, 0x1F };
    assert_int_equal(agv_encode_body_force(&bf, 1, &f), 0x08);
    assert_int_equal(f.data[6], 0x0F);

    /* the heartbeat counter wraps (an alive counter), it does not saturate */
    agv_msg_heartbeat_t hb = { AGV_CAN_STATE_IDLE, 0, 0, 0, 1, 17 };
    assert_int_equal(agv_encode_heartbeat(&hb, 1, &f), 0);
    assert_int_equal(f.data[6], 0x11);
}

static void test_command_encode_errors(void **state)
{
    (void)state;
    agv_can_frame_t f, before;
    memset(&f, 0xEE, sizeof f);
    memcpy(&before, &f, sizeof f);
    agv_msg_twist_cmd_t t = { nanf(""), 0.0f, 0.0f, 0, false };
    assert_int_equal(agv_encode_twist_cmd(&t, 1, &f), -ERANGE);
    t.vx_m_s = 0.0f;
    t.wz_rad_s = -INFINITY;
    assert_int_equal(agv_encode_twist_cmd(&t, 1, &f), -ERANGE);
    agv_msg_wheel_cmd_t w = { { 0.0f, 0.0f, 0.0f, INFINITY }, 0 };
    assert_int_equal(agv_encode_wheel_cmd(&w, 1, &f), -ERANGE);
    agv_msg_mode_cmd_t m = { (agv_can_mode_t)5, 0, 0 };
    assert_int_equal(agv_encode_mode_cmd(&m, 1, &f), -EINVAL);
    m.mode = AGV_CAN_MODE_ENABLE;
    assert_int_equal(agv_encode_mode_cmd(&m, 8, &f), -EINVAL); /* node 8 */
    assert_int_equal(agv_encode_mode_cmd(NULL, 1, &f), -EINVAL);
    assert_int_equal(agv_encode_mode_cmd(&m, 1, NULL), -EINVAL);
    assert_memory_equal(&f, &before, sizeof f); /* untouched on error */

    /* a finite command out of range saturates like telemetry, and says so:
     * 40 m/s -> 32767; 25 rad/s on a 13-bit wheel -> 4095 */
    t.wz_rad_s = 0.0f;
    t.vx_m_s = 40.0f;
    t.counter = 18; /* sent as 18 & 15 = 2 */
    assert_int_equal(agv_encode_twist_cmd(&t, 1, &f), 0x01);
    assert_int_equal(f.data[0], 0xFF);
    assert_int_equal(f.data[1], 0x7F);
    assert_int_equal(f.data[6], 0x02);
    w.w_rad_s[3] = 0.0f;
    w.w_rad_s[0] = 25.0f;
    assert_int_equal(agv_encode_wheel_cmd(&w, 1, &f), 0x01);
    assert_int_equal(agv_can_get_bits_signed(f.data, 0, 13), 4095);

    /* float32 travels bit-exact, NaN included (answered by status 6) */
    agv_msg_param_t q = { AGV_CAN_OP_WRITE, 0x0104, AGV_CAN_PST_OK, nanf("") };
    assert_int_equal(agv_encode_param_req(&q, 1, &f), 0);
    uint32_t bits;
    memcpy(&bits, &q.value, sizeof bits);
    assert_int_equal(agv_can_get_bits(f.data, 32, 32), bits);
    agv_msg_param_t back;
    assert_int_equal(agv_decode_param_req(&f, &back), 0);
    assert_true(isnan(back.value));
    /* a bad op is carried so that the controller can answer "bad op" */
    q.op = (agv_can_param_op_t)9;
    assert_int_equal(agv_encode_param_req(&q, 1, &f), 0);
    assert_int_equal(f.data[0], 9);
    assert_int_equal(agv_decode_param_req(&f, &back), 0);
    assert_int_equal(back.op, 9);
    /* an integer wider than its signal: refused in a command, saturated
     * (and flagged, bit 0 = op) in telemetry */
    if (sizeof q.op > 1) { /* arm-none-eabi uses 1-byte enums: 300 does not fit there */
        q.op = (agv_can_param_op_t)300;
        assert_int_equal(agv_encode_param_req(&q, 1, &f), -EINVAL);
        assert_int_equal(agv_encode_param_rsp(&q, 1, &f), 0x01);
        assert_int_equal(f.data[0], 0xFF);
    }
    /* PARAM_RSP status is an enumeration */
    q.status = (agv_can_param_status_t)7;
    assert_int_equal(agv_encode_param_rsp(&q, 1, &f), -EINVAL);
}

/* ---- decode rejections ------------------------------------------------------ */

static void expect_decode(const agv_can_frame_t *f, agv_msg_code_t code, int want)
{
    any_msg_t m, before;
    memset(&m, 0x5A, sizeof m);
    memcpy(&before, &m, sizeof m);
    assert_int_equal(agv_can_decode(agv_can_msg_find(code), f, &m), want);
    if (want != 0) {
        assert_memory_equal(&m, &before, sizeof m); /* untouched on error */
    }
}

static void test_decode_rejects(void **state)
{
    (void)state;
    agv_can_frame_t f;
    /* wrong dlc: one byte short, one long */
    f = frame_of(0x0F1, 7, k_vectors[2].bytes);
    expect_decode(&f, AGV_MSG_TWIST_CMD, -EBADMSG);
    f = frame_of(0x071, 4, (const uint8_t[4]){ 0x01, 0x05, 0x1A, 0x00 });
    expect_decode(&f, AGV_MSG_MODE_CMD, -EBADMSG);
    f = frame_of(0x079, 0, k_vectors[0].bytes);
    expect_decode(&f, AGV_MSG_DIAG, -EBADMSG);
    /* bytes past dlc are not looked at */
    f = frame_of(0x071, 3, k_vectors[0].bytes);
    f.data[5] = 0xFF;
    expect_decode(&f, AGV_MSG_MODE_CMD, 0);

    /* reserved bits, one per message that has some */
    static const struct {
        agv_msg_code_t code;
        uint16_t id;
        uint8_t dlc;
        uint8_t byte, bit;
    } reserved[] = {
        { AGV_MSG_TWIST_CMD, 0x0F1, 8, 6, 5 },  /* bits 53..55 */
        { AGV_MSG_TWIST_CMD, 0x0F1, 8, 6, 7 },
        { AGV_MSG_HEARTBEAT, 0x1F1, 8, 7, 0 },  /* bits 56..63 */
        { AGV_MSG_PARAM_REQ, 0x271, 8, 3, 2 },  /* bits 24..31 */
        { AGV_MSG_BODY_FORCE, 0x671, 8, 6, 4 }, /* bits 52..63 */
        { AGV_MSG_BODY_FORCE, 0x671, 8, 7, 7 },
        { AGV_MSG_BUS_STATUS, 0x771, 8, 2, 2 }, /* bits 18..23 */
        { AGV_MSG_DIAG, 0x079, 8, 7, 0 },       /* bits 56..63 */
        { AGV_MSG_DIAG, 0x079, 8, 7, 7 },
        { AGV_MSG_IDENT_STATUS, 0x0F9, 8, 0, 5 }, /* bits 5..7 */
        { AGV_MSG_IDENT_STATUS, 0x0F9, 8, 7, 5 }, /* bits 61..63 */
        { AGV_MSG_IDENT_RESULT, 0x179, 8, 0, 6 }, /* bits 6..7 */
        { AGV_MSG_IDENT_RESULT, 0x179, 8, 3, 0 }, /* bits 24..31 */
    };
    for (size_t i = 0; i < sizeof reserved / sizeof reserved[0]; i++) {
        f = frame_of(reserved[i].id, reserved[i].dlc, (const uint8_t[8]){ 0 });
        expect_decode(&f, reserved[i].code, 0);
        f.data[reserved[i].byte] = (uint8_t)(1u << reserved[i].bit);
        expect_decode(&f, reserved[i].code, -EINVAL);
    }

    /* enumerations out of range */
    f = frame_of(0x071, 3, (const uint8_t[3]){ 0x05, 0x00, 0x00 });
    expect_decode(&f, AGV_MSG_MODE_CMD, -EINVAL);
    f = frame_of(0x1F1, 8, (const uint8_t[8]){ 0x05 });
    expect_decode(&f, AGV_MSG_HEARTBEAT, -EINVAL);
    f = frame_of(0x0F9, 8, (const uint8_t[8]){ 0x1C }); /* phase 7 */
    expect_decode(&f, AGV_MSG_IDENT_STATUS, -EINVAL);
    f = frame_of(0x0F9, 8, (const uint8_t[8]){ 0x00, 0x0D }); /* abort 13 */
    expect_decode(&f, AGV_MSG_IDENT_STATUS, -EINVAL);
    f = frame_of(0x179, 8, (const uint8_t[8]){ 0x1C }); /* item 7 */
    expect_decode(&f, AGV_MSG_IDENT_RESULT, -EINVAL);
    f = frame_of(0x2F1, 8, (const uint8_t[8]){ 0x00, 0x00, 0x00, 0x07 });
    expect_decode(&f, AGV_MSG_PARAM_RSP, -EINVAL);
    f.data[3] = 0x06;
    expect_decode(&f, AGV_MSG_PARAM_RSP, 0);

    /* not this message: another code, a foreign id; any node is fine */
    f = frame_of(0x071, 3, k_vectors[0].bytes);
    expect_decode(&f, AGV_MSG_TWIST_CMD, -ENOMSG);
    f = frame_of(0x181, 8, (const uint8_t[8]){ 0 }); /* CANopen TPDO1 of node 1 */
    expect_decode(&f, AGV_MSG_TWIST_CMD, -ENOMSG);
    f = frame_of(0x0F5, 8, k_vectors[3].bytes); /* node 5 */
    expect_decode(&f, AGV_MSG_TWIST_CMD, 0);

    any_msg_t m;
    assert_int_equal(agv_can_decode(NULL, &f, &m), -EINVAL);
    assert_int_equal(agv_can_decode(agv_can_msg_find(AGV_MSG_TWIST_CMD), NULL, &m), -EINVAL);
    assert_int_equal(agv_can_decode(agv_can_msg_find(AGV_MSG_TWIST_CMD), &f, NULL), -EINVAL);
}

/* ---- CRC -------------------------------------------------------------------- */

static void test_crc_known_values(void **state)
{
    (void)state;
    const uint8_t check[] = "123456789";
    assert_int_equal(agv_crc8_j1850(check, 9), 0x4B);
    /* AUTOSAR CRC library examples for the SAE J1850 CRC-8 */
    static const struct {
        uint8_t len;
        uint8_t data[9];
        uint8_t crc;
    } v[] = {
        { 4, { 0x00, 0x00, 0x00, 0x00 }, 0x59 },
        { 3, { 0xF2, 0x01, 0x83 }, 0x37 },
        { 4, { 0x0F, 0xAA, 0x00, 0x55 }, 0x79 },
        { 4, { 0x00, 0xFF, 0x55, 0x11 }, 0xB8 },
        { 9, { 0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF }, 0xCB },
        { 3, { 0x92, 0x6B, 0x55 }, 0x8C },
        { 4, { 0xFF, 0xFF, 0xFF, 0xFF }, 0x74 },
    };
    for (size_t i = 0; i < sizeof v / sizeof v[0]; i++) {
        assert_int_equal(agv_crc8_j1850(v[i].data, v[i].len), v[i].crc);
        assert_int_equal(crc8_by_division(v[i].data, v[i].len), v[i].crc);
    }
    assert_int_equal(crc8_by_division(check, 9), 0x4B);
    assert_int_equal(agv_crc8_j1850(NULL, 0), 0x00); /* init 0xFF xor 0xFF */
}

/* The CRC is table-driven: every table entry (all 256 one-byte messages)
 * and every pair of bytes against the bitwise division above. */
static void test_crc_table_every_byte(void **state)
{
    (void)state;
    for (unsigned a = 0; a < 256u; a++) {
        uint8_t buf[2] = { (uint8_t)a, 0u };
        assert_int_equal(agv_crc8_j1850(buf, 1), crc8_by_division(buf, 1));
        for (unsigned b = 0; b < 256u; b++) {
            buf[1] = (uint8_t)b;
            assert_int_equal(agv_crc8_j1850(buf, 2), crc8_by_division(buf, 2));
        }
    }
}

static void test_crc_against_division(void **state)
{
    (void)state;
    uint32_t seed = 777u;
    uint8_t buf[40];
    for (size_t len = 0; len <= sizeof buf; len++) {
        for (int trial = 0; trial < 20; trial++) {
            for (size_t i = 0; i < len; i++) {
                buf[i] = (uint8_t)lcg(&seed);
            }
            assert_int_equal(agv_crc8_j1850(buf, len), crc8_by_division(buf, len));
        }
    }
}

/* agv_e2e_crc = CRC over id lo, id hi, payload minus the crc byte, for any
 * crc position; the id is covered, so another node's id changes the CRC. */
static void test_e2e_crc_definition(void **state)
{
    (void)state;
    uint32_t seed = 99u;
    for (int trial = 0; trial < 300; trial++) {
        const uint16_t id = (uint16_t)(lcg(&seed) & 0x7FFu);
        const uint8_t dlc = (uint8_t)(1u + lcg(&seed) % 8u);
        const uint8_t k = (uint8_t)(lcg(&seed) % dlc);
        uint8_t payload[8], buf[10];
        size_t n = 0;
        buf[n++] = (uint8_t)(id & 0xFFu);
        buf[n++] = (uint8_t)(id >> 8);
        for (uint8_t i = 0; i < dlc; i++) {
            payload[i] = (uint8_t)lcg(&seed);
            if (i != k) {
                buf[n++] = payload[i];
            }
        }
        assert_int_equal(agv_e2e_crc(id, payload, dlc, k), crc8_by_division(buf, n));
    }
    /* Edges of the contract: a crc index outside the payload skips no
     * byte, a dlc above 8 counts as 8, dlc 0 covers the id only, and both
     * id bytes count (also a 16-bit id). */
    for (int trial = 0; trial < 100; trial++) {
        const uint16_t id = (uint16_t)lcg(&seed);
        uint8_t payload[8], buf[10];
        buf[0] = (uint8_t)(id & 0xFFu);
        buf[1] = (uint8_t)(id >> 8);
        for (unsigned i = 0; i < 8u; i++) {
            payload[i] = (uint8_t)lcg(&seed);
            buf[2u + i] = payload[i];
        }
        const uint8_t dlc = (uint8_t)(lcg(&seed) % 9u);
        assert_int_equal(agv_e2e_crc(id, payload, dlc, dlc), crc8_by_division(buf, 2u + dlc));
        assert_int_equal(agv_e2e_crc(id, payload, dlc, 200), crc8_by_division(buf, 2u + dlc));
        assert_int_equal(agv_e2e_crc(id, payload, 15, 8), crc8_by_division(buf, 10));
        assert_int_equal(agv_e2e_crc(id, payload, 0, 0), crc8_by_division(buf, 2));
    }
    const uint8_t *p = k_vectors[3].bytes;
    assert_int_equal(agv_e2e_crc(0x0F1, p, 8, 7), 0x03);
    assert_int_not_equal(agv_e2e_crc(0x0F2, p, 8, 7), 0x03);
}

/* ---- E2E receiver -------------------------------------------------------------- */

static agv_can_frame_t twist_frame(uint8_t counter)
{
    agv_msg_twist_cmd_t t = { 0.5f, 0.0f, 0.0f, counter, false };
    agv_can_frame_t f;
    assert_int_equal(agv_encode_twist_cmd(&t, 1, &f), 0);
    return f;
}

static agv_e2e_result_t check_twist(agv_e2e_rx_state_t *s, const agv_can_frame_t *f,
                                    uint8_t window, bool enabled)
{
    uint8_t k = 0, counter = 0;
    assert_int_equal(agv_can_e2e_fields(agv_can_msg_find(AGV_MSG_TWIST_CMD), f, &k, &counter), 0);
    assert_int_equal(k, 7);
    return agv_e2e_check(s, f, k, counter, window, enabled);
}

static void test_e2e_good_sequence_and_wrap(void **state)
{
    (void)state;
    agv_e2e_rx_state_t s;
    agv_e2e_reset(&s);
    assert_false(s.synced);
    /* first frame re-syncs with any counter */
    agv_can_frame_t f = twist_frame(13);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_OK);
    assert_true(s.synced);
    assert_int_equal(s.last_counter, 13);
    /* 13 -> 14 -> 15 -> 0 (delta (0 - 15) mod 16 = 1) -> 3 (delta 3 = window) */
    static const uint8_t seq[] = { 14, 15, 0, 3 };
    for (size_t i = 0; i < sizeof seq; i++) {
        f = twist_frame(seq[i]);
        assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_OK);
        assert_int_equal(s.last_counter, seq[i]);
    }
    /* 14 -> 1 across the wrap is delta 3: accepted */
    s.last_counter = 14;
    f = twist_frame(1);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_OK);
}

static void test_e2e_rejects_keep_state(void **state)
{
    (void)state;
    agv_e2e_rx_state_t s;
    agv_e2e_reset(&s);
    agv_can_frame_t f = twist_frame(2);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_OK);
    const agv_e2e_rx_state_t synced = s;

    /* repeated counter */
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_REPEATED);
    assert_memory_equal(&s, &synced, sizeof s);
    /* jump: 2 -> 6 is delta 4 > 3: rejected, and the receiver follows the
     * sender's counter, so 7 is accepted next */
    f = twist_frame(6);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_JUMP);
    assert_true(s.synced);
    assert_int_equal(s.last_counter, 6);
    f = twist_frame(7);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_OK);
    s = synced;
    /* 2 -> 1 is delta 15 (a frame from the past): rejected, state kept */
    f = twist_frame(1);
    assert_int_equal(check_twist(&s, &f, 14, true), AGV_E2E_JUMP);
    assert_memory_equal(&s, &synced, sizeof s);
    /* 2 -> 11 is delta 9: also from the past for window 3 */
    f = twist_frame(11);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_JUMP);
    assert_memory_equal(&s, &synced, sizeof s);
    /* bad crc: one payload bit flipped, or the crc byte itself */
    f = twist_frame(3);
    f.data[0] ^= 0x01;
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_BAD_CRC);
    f = twist_frame(3);
    f.data[7] ^= 0x80;
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_BAD_CRC);
    /* a good frame of node 1 replayed under node 2's id */
    f = twist_frame(3);
    f.id = agv_can_id(2, AGV_MSG_TWIST_CMD);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_BAD_CRC);
    /* crc byte outside the frame */
    f = twist_frame(3);
    assert_int_equal(agv_e2e_check(&s, &f, 8, 3, 3, true), AGV_E2E_BAD_CRC);
    assert_memory_equal(&s, &synced, sizeof s);
    /* after all that, the next counter is still accepted */
    f = twist_frame(3);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_OK);
    assert_int_equal(s.last_counter, 3);
}

/* After a sender's silence: any counter but the one accepted last. */
static void test_e2e_resync_guards_the_last_frame(void **state)
{
    (void)state;
    agv_e2e_rx_state_t s;
    agv_e2e_reset(&s);
    agv_e2e_resync(&s); /* never synced: stays plain unsynced */
    agv_can_frame_t f = twist_frame(9);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_OK);
    agv_e2e_resync(&s);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_REPEATED);
    agv_e2e_resync(&s); /* again: still guarded */
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_REPEATED);
    f = twist_frame(2); /* delta 9: would be "from the past" if synced */
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_OK);
    assert_true(s.synced);
    assert_int_equal(s.last_counter, 2);
}

static void test_e2e_window_bounds(void **state)
{
    (void)state;
    agv_e2e_rx_state_t s;
    agv_can_frame_t f;
    /* window 0 behaves as 1 */
    agv_e2e_reset(&s);
    f = twist_frame(0);
    assert_int_equal(check_twist(&s, &f, 0, true), AGV_E2E_OK);
    f = twist_frame(2);
    assert_int_equal(check_twist(&s, &f, 0, true), AGV_E2E_JUMP);
    f = twist_frame(3);
    assert_int_equal(check_twist(&s, &f, 0, true), AGV_E2E_OK);
    /* window 14 accepts delta 14; 200 behaves as 14, so delta 15 is a jump */
    f = twist_frame(15);
    assert_int_equal(check_twist(&s, &f, 14, true), AGV_E2E_OK);
    f = twist_frame(14);
    assert_int_equal(check_twist(&s, &f, 200, true), AGV_E2E_JUMP);
}

static void test_e2e_disabled_and_reset(void **state)
{
    (void)state;
    agv_e2e_rx_state_t s;
    agv_e2e_reset(&s);
    agv_can_frame_t f = twist_frame(5);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_OK);
    /* disabled: bad crc and a repeated counter are both fine */
    f.data[7] ^= 0xFF;
    assert_int_equal(check_twist(&s, &f, 3, false), AGV_E2E_OK);
    f = twist_frame(5);
    assert_int_equal(check_twist(&s, &f, 3, false), AGV_E2E_OK);
    assert_false(s.synced);
    /* re-enabled: re-syncs on any counter */
    f = twist_frame(12);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_OK);
    /* reset: the same */
    agv_e2e_reset(&s);
    f = twist_frame(4);
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_OK);
    /* still the crc is checked on the re-sync frame */
    agv_e2e_reset(&s);
    f.data[2] ^= 0x10;
    assert_int_equal(check_twist(&s, &f, 3, true), AGV_E2E_BAD_CRC);
    assert_false(s.synced);
    assert_int_equal(agv_e2e_check(NULL, &f, 7, 0, 3, true), AGV_E2E_BAD_CRC);
}

static void test_e2e_fields(void **state)
{
    (void)state;
    uint8_t k = 0, c = 0;
    const agv_can_frame_t m = frame_of(0x071, 3, k_vectors[1].bytes);
    assert_int_equal(agv_can_e2e_fields(agv_can_msg_find(AGV_MSG_MODE_CMD), &m, &k, &c), 0);
    assert_int_equal(k, 2);
    assert_int_equal(c, 15);
    const agv_can_frame_t w = frame_of(0x171, 8, k_vectors[4].bytes);
    assert_int_equal(agv_can_e2e_fields(agv_can_msg_find(AGV_MSG_WHEEL_CMD), &w, &k, &c), 0);
    assert_int_equal(k, 7);
    assert_int_equal(c, 3);
    assert_int_equal(agv_e2e_check(&(agv_e2e_rx_state_t){ 0 }, &w, k, c, 3, true), AGV_E2E_OK);
    const agv_can_frame_t short_w = frame_of(0x171, 7, k_vectors[4].bytes);
    assert_int_equal(agv_can_e2e_fields(agv_can_msg_find(AGV_MSG_WHEEL_CMD), &short_w, &k, &c),
                     -EBADMSG);
    assert_int_equal(agv_can_e2e_fields(agv_can_msg_find(AGV_MSG_HEARTBEAT), &w, &k, &c), -EINVAL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_id_hand_values),
        cmocka_unit_test(test_id_all_codes_nodes),
        cmocka_unit_test(test_parse_id_rejects),
        cmocka_unit_test(test_mode_cmd_priority),
        cmocka_unit_test(test_tables_consistent),
        cmocka_unit_test(test_bit_packer),
        cmocka_unit_test(test_vectors_encode),
        cmocka_unit_test(test_vectors_decode),
        cmocka_unit_test(test_decode_exact_values),
        cmocka_unit_test(test_vectors_crc),
        cmocka_unit_test(test_typed_wrappers),
        cmocka_unit_test(test_round_trip_random),
        cmocka_unit_test(test_rounding),
        cmocka_unit_test(test_telemetry_saturation),
        cmocka_unit_test(test_command_encode_errors),
        cmocka_unit_test(test_decode_rejects),
        cmocka_unit_test(test_crc_known_values),
        cmocka_unit_test(test_crc_against_division),
        cmocka_unit_test(test_crc_table_every_byte),
        cmocka_unit_test(test_bit_packer_exhaustive),
        cmocka_unit_test(test_e2e_crc_definition),
        cmocka_unit_test(test_e2e_good_sequence_and_wrap),
        cmocka_unit_test(test_e2e_rejects_keep_state),
        cmocka_unit_test(test_e2e_resync_guards_the_last_frame),
        cmocka_unit_test(test_e2e_window_bounds),
        cmocka_unit_test(test_e2e_disabled_and_reset),
        cmocka_unit_test(test_e2e_fields),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
