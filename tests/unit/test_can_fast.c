/*
 * The specialised codec paths of the per-tick messages (src/can_codec.c,
 * src/can_e2e.c) against the table-driven paths (agv/can_codec.h).
 *
 * Truth: the table path, which test_can_protocol.c checks against hand-made
 * frames and test-dbc checks against docs/agv_can.dbc. First the layout each
 * fast path assumes is checked against the tables; then both paths must
 * give identical return codes, frames and structs (byte for byte, padding
 * included, and an untouched struct on every error) for random values:
 * uniformly random bit patterns (NaN, infinities, huge values), values near
 * the raw range, exact ties of the rounding, random ids, lengths and
 * payloads.
 */
#include "support/test_support.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "agv/can_codec.h"
#include "agv/can_protocol.h"

#define N_RANDOM 20000

static uint32_t g_rng = 0x12345678u;

static uint32_t rnd(void)
{
    /* xorshift32 */
    g_rng ^= g_rng << 13;
    g_rng ^= g_rng >> 17;
    g_rng ^= g_rng << 5;
    return g_rng;
}

static float bits_to_float(uint32_t u)
{
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

/* A value for a signal of raw_per_unit k: any bit pattern, a value around
 * the 16-bit range, an exact half step (a rounding tie) or a special. */
static float random_value(float k)
{
    const uint32_t kind = rnd() % 6u;
    const int32_t n = (int32_t)(rnd() % 80000u) - 40000;
    switch (kind) {
    case 0:
        return bits_to_float(rnd());
    case 1:
        return (float)n / k;
    case 2:
        return ((float)n + 0.5f) / k;
    case 3:
        return (float)n * bits_to_float(0x3F800000u + (rnd() & 0xFFFFu)) / k;
    case 4: {
        static const float special[] = { 0.0f, -0.0f, INFINITY, -INFINITY, NAN,
                                         32767.0f, -32768.0f, 32767.5f, -32768.5f,
                                         1e30f, -1e30f };
        const float s = special[rnd() % (sizeof special / sizeof special[0])];
        return (rnd() & 1u) != 0u ? s / k : s;
    }
    default:
        return (float)(int32_t)(rnd() % 65536u - 32768u) / k;
    }
}

/* Signal i of a fast-path layout: a signed 16-bit value at bit 16 i into
 * the float field at field_offset. */
static void assert_signed16_float(const agv_can_signal_t *s, unsigned i, size_t field_offset)
{
    assert_int_equal(s->start_bit, 16u * i);
    assert_int_equal(s->length_bit, 16);
    assert_int_equal(s->encoding, AGV_SIG_SIGNED);
    assert_int_equal(s->role, AGV_SIG_VALUE);
    assert_int_equal(s->n_values, 0);
    assert_int_equal(s->field_kind, AGV_FIELD_FLOAT);
    assert_int_equal(s->field_offset, field_offset);
}

static const agv_msg_code_t k_wheel4[] = { AGV_MSG_WHEEL_REF, AGV_MSG_WHEEL_SPEED,
                                           AGV_MSG_WHEEL_TORQUE, AGV_MSG_MOTOR_VOLTAGE,
                                           AGV_MSG_MOTOR_CURRENT };
#define N_WHEEL4 (sizeof k_wheel4 / sizeof k_wheel4[0])

/* The layout encode_wheel4_i16 assumes. */
static void test_wheel4_layout(void **state)
{
    (void)state;
    for (size_t m = 0; m < N_WHEEL4; m++) {
        const agv_can_msg_desc_t *d = agv_can_msg_find(k_wheel4[m]);
        assert_non_null(d);
        assert_int_equal(d->dlc, 8);
        assert_int_equal(d->flags, 0); /* telemetry, no E2E */
        assert_int_equal(d->n_signals, 4);
        assert_int_equal(d->struct_size, 16);
        for (unsigned i = 0; i < 4u; i++) {
            const agv_can_signal_t *s = &d->signals[i];
            assert_signed16_float(s, i, 4u * i);
            assert_int_equal(s->field_size, 4);
            assert_true(s->raw_per_unit >= 1u);
        }
    }
}

/* The layout decode_twist_cmd_fast and the E2E fast path assume. */
static void test_twist_layout(void **state)
{
    (void)state;
    const agv_can_msg_desc_t *d = agv_can_msg_find(AGV_MSG_TWIST_CMD);
    assert_non_null(d);
    assert_int_equal(d->dlc, 8);
    assert_int_equal(d->flags, AGV_CAN_MSG_FROM_HOST | AGV_CAN_MSG_E2E);
    assert_int_equal(d->n_signals, 6);
    assert_int_equal(d->struct_size, sizeof(agv_msg_twist_cmd_t));
    /* the staging of decode_twist_cmd_fast */
    assert_int_equal(sizeof(agv_msg_twist_cmd_t), 16);
    assert_int_equal(offsetof(agv_msg_twist_cmd_t, vx_m_s), 0);
    assert_int_equal(offsetof(agv_msg_twist_cmd_t, vy_m_s), 4);
    assert_int_equal(offsetof(agv_msg_twist_cmd_t, wz_rad_s), 8);
    assert_int_equal(offsetof(agv_msg_twist_cmd_t, counter), 12);
    assert_int_equal(offsetof(agv_msg_twist_cmd_t, world_frame), 13);
    static const size_t off[3] = { offsetof(agv_msg_twist_cmd_t, vx_m_s),
                                   offsetof(agv_msg_twist_cmd_t, vy_m_s),
                                   offsetof(agv_msg_twist_cmd_t, wz_rad_s) };
    for (unsigned i = 0; i < 3u; i++) {
        const agv_can_signal_t *s = &d->signals[i];
        assert_signed16_float(s, i, off[i]);
        assert_int_equal(s->raw_per_unit, 10000);
    }
    const agv_can_signal_t *c = &d->signals[3];
    assert_int_equal(c->role, AGV_SIG_COUNTER);
    assert_int_equal(c->start_bit, 48);
    assert_int_equal(c->length_bit, 4);
    assert_int_equal(c->field_kind, AGV_FIELD_UINT);
    assert_int_equal(c->field_size, 1);
    assert_int_equal(c->field_offset, offsetof(agv_msg_twist_cmd_t, counter));
    const agv_can_signal_t *fr = &d->signals[4];
    assert_int_equal(fr->role, AGV_SIG_VALUE);
    assert_int_equal(fr->start_bit, 52);
    assert_int_equal(fr->length_bit, 1);
    assert_int_equal(fr->encoding, AGV_SIG_UNSIGNED);
    assert_int_equal(fr->field_kind, AGV_FIELD_UINT);
    assert_int_equal(fr->field_size, 1);
    assert_int_equal(fr->field_offset, offsetof(agv_msg_twist_cmd_t, world_frame));
    const agv_can_signal_t *crc = &d->signals[5];
    assert_int_equal(crc->role, AGV_SIG_CRC);
    assert_int_equal(crc->start_bit, 56);
    assert_int_equal(crc->length_bit, 8);
}

static void assert_same_frame(const agv_can_frame_t *a, const agv_can_frame_t *b)
{
    assert_int_equal(a->id, b->id);
    assert_int_equal(a->dlc, b->dlc);
    assert_memory_equal(a->data, b->data, sizeof a->data);
}

static void test_wheel4_encode_random(void **state)
{
    (void)state;
    unsigned n_saturated = 0u;
    for (int k = 0; k < N_RANDOM; k++) {
        const agv_can_msg_desc_t *d = agv_can_msg_find(k_wheel4[rnd() % N_WHEEL4]);
        float msg[4];
        for (unsigned i = 0; i < 4u; i++) {
            msg[i] = random_value((float)d->signals[i].raw_per_unit);
        }
        /* mostly valid nodes, sometimes one the id formula refuses */
        const uint8_t node = (rnd() % 8u) == 0u ? (uint8_t)rnd() : (uint8_t)(1u + rnd() % 15u);
        agv_can_frame_t fa;
        agv_can_frame_t fb;
        memset(&fa, 0xA5, sizeof fa);
        memset(&fb, 0xA5, sizeof fb);
        const int ra = agv_can_encode(d, msg, node, &fa);
        const int rb = agv_can_encode_table(d, msg, node, &fb);
        assert_int_equal(ra, rb);
        assert_same_frame(&fa, &fb);
        n_saturated += ra > 0 ? 1u : 0u;
    }
    assert_true(n_saturated > N_RANDOM / 10); /* the saturation paths were exercised */
}

static void random_frame(agv_can_frame_t *f)
{
    memset(f, 0, sizeof *f);
    const uint32_t r = rnd();
    const uint8_t node = (uint8_t)(1u + rnd() % 15u);
    f->id = (r % 8u) == 0u ? (uint16_t)(rnd() & 0x7FFu)
                           : agv_can_id(node, (r % 16u) == 1u ? AGV_MSG_WHEEL_CMD
                                                               : AGV_MSG_TWIST_CMD);
    f->dlc = (r >> 8) % 8u == 0u ? (uint8_t)(rnd() % 10u) : 8u;
    const uint32_t lo = rnd();
    uint32_t hi = rnd();
    if ((r >> 12) % 4u != 0u) {
        hi &= ~0x00E00000u; /* mostly frames with the unused bits clear */
    }
    for (unsigned i = 0; i < 4u; i++) {
        f->data[i] = (uint8_t)(lo >> (8u * i));
        f->data[4u + i] = (uint8_t)(hi >> (8u * i));
    }
}

static void test_twist_decode_random(void **state)
{
    (void)state;
    const agv_can_msg_desc_t *d = agv_can_msg_find(AGV_MSG_TWIST_CMD);
    unsigned n_ok = 0u;
    for (int k = 0; k < N_RANDOM; k++) {
        agv_can_frame_t f;
        random_frame(&f);
        agv_msg_twist_cmd_t a;
        agv_msg_twist_cmd_t b;
        memset(&a, 0x5A, sizeof a);
        memset(&b, 0x5A, sizeof b);
        const int ra = agv_can_decode(d, &f, &a);
        const int rb = agv_can_decode_table(d, &f, &b);
        assert_int_equal(ra, rb);
        assert_memory_equal(&a, &b, sizeof a); /* written alike, or untouched alike */
        agv_msg_twist_cmd_t t;
        memset(&t, 0x5A, sizeof t);
        assert_int_equal(agv_decode_twist_cmd(&f, &t), rb);
        assert_memory_equal(&t, &b, sizeof t);
        n_ok += ra == 0 ? 1u : 0u;
    }
    assert_true(n_ok > N_RANDOM / 4 && n_ok < N_RANDOM); /* both outcomes exercised */
}

static void test_twist_e2e_fields_random(void **state)
{
    (void)state;
    const agv_can_msg_desc_t *d = agv_can_msg_find(AGV_MSG_TWIST_CMD);
    for (int k = 0; k < N_RANDOM; k++) {
        agv_can_frame_t f;
        random_frame(&f);
        uint8_t ka = 0xEEu;
        uint8_t ca = 0xEEu;
        uint8_t kb = 0xEEu;
        uint8_t cb = 0xEEu;
        assert_int_equal(agv_can_e2e_fields(d, &f, &ka, &ca),
                         agv_can_e2e_fields_table(d, &f, &kb, &cb));
        assert_int_equal(ka, kb);
        assert_int_equal(ca, cb);
        /* either output may be omitted */
        assert_int_equal(agv_can_e2e_fields(d, &f, NULL, &ca), agv_can_e2e_fields_table(d, &f, NULL, &cb));
        assert_int_equal(ca, cb);
        assert_int_equal(agv_can_e2e_fields(d, &f, &ka, NULL), agv_can_e2e_fields_table(d, &f, &kb, NULL));
        assert_int_equal(ka, kb);
    }
}

/* The NULL arguments take the table path's answers. */
static void test_null_arguments(void **state)
{
    (void)state;
    const agv_can_msg_desc_t *tw = agv_can_msg_find(AGV_MSG_TWIST_CMD);
    const agv_can_msg_desc_t *ws = agv_can_msg_find(AGV_MSG_WHEEL_SPEED);
    agv_can_frame_t f;
    random_frame(&f);
    agv_msg_twist_cmd_t m;
    const float w[4] = { 0.0f, 1.0f, 2.0f, 3.0f };
    assert_int_equal(agv_can_decode(tw, NULL, &m), -EINVAL);
    assert_int_equal(agv_can_decode(tw, &f, NULL), -EINVAL);
    assert_int_equal(agv_can_encode(ws, NULL, 1, &f), -EINVAL);
    assert_int_equal(agv_can_encode(ws, w, 1, NULL), -EINVAL);
    assert_int_equal(agv_can_e2e_fields(tw, NULL, NULL, NULL), -EINVAL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_wheel4_layout),
        cmocka_unit_test(test_twist_layout),
        cmocka_unit_test(test_wheel4_encode_random),
        cmocka_unit_test(test_twist_decode_random),
        cmocka_unit_test(test_twist_e2e_fields_random),
        cmocka_unit_test(test_null_arguments),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
