/*
 * libFuzzer harness: the CAN codec (src/can_codec.c, the tables of
 * src/can_messages.c) against docs/agv_can.dbc.
 *
 * The layout (start bit, length, sign, factor, range, value tables, float
 * signals, DLC, id, sender) comes from the DBC through
 * tests/fuzz/dbc_layout.py; bits are packed and CRCs computed here again
 * (fuzz_util.h); the rules are those of docs/can-protocol.md, "Encoding
 * and decoding rules". From the codec the harness takes only where each
 * signal's struct field is (agv_can_signal_find).
 *
 * Decode: any id, DLC and payload. Wrong message -> -ENOMSG, wrong DLC ->
 * -EBADMSG, reserved bits or an enumeration outside its value table (op
 * excepted: it travels verbatim) -> -EINVAL; otherwise every field is the
 * float nearest raw x factor (integers and float32 exact).
 * Encode: any struct contents. Enumerations out of range -> -EINVAL,
 * non-finite scaled values in a host command -> -ERANGE; otherwise every
 * raw field is round-half-away(value / factor) saturated to its range (NaN
 * telemetry 0, counters modulo 16, integer telemetry saturated), reserved
 * bits 0, the CRC right, the returned mask names the saturated signals, and
 * decode(encode(x)) gives x within half a step (or the range end).
 */
#include <errno.h>
#include <float.h>
#include <math.h>

#include "agv/can_protocol.h"
#include "dbc_layout.h"
#include "fuzz_util.h"

static const agv_can_msg_desc_t *codec_msg(const dbc_msg_t *m)
{
    for (size_t i = 0; i < agv_can_msg_count(); i++) {
        const agv_can_msg_desc_t *d = agv_can_msg_at(i);
        if (strcmp(d->name, m->name) == 0) {
            return d;
        }
    }
    fz_fail(0, "the codec has no message %s (the DBC has)", m->name);
}

static bool is_e2e(const dbc_msg_t *m)
{
    for (unsigned k = 0; k < m->n; k++) {
        if (strcmp(m->sigs[k].name, "crc") == 0) {
            return true;
        }
    }
    return false;
}

static bool enum_checked(const dbc_sig_t *s)
{
    return s->n_values > 0u && strcmp(s->name, "op") != 0; /* docs: op travels verbatim */
}

static int64_t raw_lo(const dbc_sig_t *s) { return s->is_signed ? -(1ll << (s->len - 1u)) : 0; }
static int64_t raw_hi(const dbc_sig_t *s)
{
    return s->is_signed ? (1ll << (s->len - 1u)) - 1 : (int64_t)((1ull << s->len) - 1u);
}
static double raw_per_unit(const dbc_sig_t *s) { return round(1.0 / s->factor); }
static bool scaled(const dbc_sig_t *s) { return !s->is_float && s->factor != 1.0; }

/* Struct field access through the codec's descriptor (location only). */
typedef struct {
    unsigned kind, size, offset;
} field_t;

static field_t field_of(const agv_can_msg_desc_t *d, const dbc_sig_t *s)
{
    const agv_can_signal_t *cs = agv_can_signal_find(d, s->name);
    if (cs == NULL) {
        fz_fail(0, "%s.%s: in the DBC, not in the codec", d->name, s->name);
    }
    return (field_t){cs->field_kind, cs->field_size, cs->field_offset};
}

static uint64_t get_uint(const uint8_t *st, field_t f)
{
    switch (f.size) {
    case 1: return st[f.offset];
    case 2: { uint16_t v; memcpy(&v, st + f.offset, 2); return v; }
    case 4: { uint32_t v; memcpy(&v, st + f.offset, 4); return v; }
    default: fz_fail(0, "field size %u", f.size);
    }
}

static void put_uint(uint8_t *st, field_t f, uint64_t v)
{
    switch (f.size) {
    case 1: st[f.offset] = (uint8_t)v; break;
    case 2: { const uint16_t x = (uint16_t)v; memcpy(st + f.offset, &x, 2); break; }
    case 4: { const uint32_t x = (uint32_t)v; memcpy(st + f.offset, &x, 4); break; }
    default: fz_fail(0, "field size %u", f.size);
    }
}

static float get_float(const uint8_t *st, field_t f)
{
    float v;
    memcpy(&v, st + f.offset, sizeof v);
    return v;
}

static bool bit_covered(const dbc_msg_t *m, unsigned bit)
{
    for (unsigned k = 0; k < m->n; k++) {
        if (bit >= m->sigs[k].start && bit < m->sigs[k].start + m->sigs[k].len) {
            return true;
        }
    }
    return false;
}

/* ---- decode ------------------------------------------------------------------------ */

/* The one-call TWIST_CMD receiver (agv_can_rx_twist_cmd) against the steps
 * it replaces, called in the node's order: agv_can_parse_id and the node,
 * agv_can_e2e_fields, agv_e2e_resync, agv_e2e_check, agv_decode_twist_cmd.
 * The same result, the same receiver state, the same struct bytes. */
static void twist_rx_case(const agv_can_msg_desc_t *d, agv_can_frame_t f, fz_in_t *in)
{
    const uint8_t how = fz_u8(in);
    const agv_twist_rx_opts_t opts = {
        .node = (how & 1u) != 0u ? fz_u8(in) : (uint8_t)(f.id & 7u),
        .window = (how & 2u) != 0u ? fz_u8(in) : (uint8_t)AGV_E2E_WINDOW_DEFAULT,
        .e2e_enabled = (how & 4u) == 0u,
        .resync = (how & 8u) != 0u,
    };
    if ((how & 16u) == 0u) { /* mostly a good CRC */
        f.data[7] = fz_e2e_crc(f.id, f.data, f.dlc, 7u);
    }
    agv_e2e_rx_state_t s0;
    s0.last_counter = fz_u8(in) & 0x0Fu;
    s0.synced = (how & 32u) != 0u;
    s0.guard_last = (how & 64u) != 0u;
    agv_e2e_rx_state_t sa = s0;
    agv_e2e_rx_state_t sb = s0;
    agv_msg_twist_cmd_t ma;
    agv_msg_twist_cmd_t mb;
    memset(&ma, 0x5A, sizeof ma);
    memset(&mb, 0x5A, sizeof mb);
    const agv_twist_rx_result_t got = agv_can_rx_twist_cmd(&f, &sa, opts, &ma);
    agv_twist_rx_result_t want = AGV_TWIST_RX_OTHER;
    uint8_t node = 0;
    agv_msg_code_t code = AGV_MSG_MODE_CMD;
    uint8_t crc_at = 0;
    uint8_t counter = 0;
    if (agv_can_parse_id(f.id, &node, &code) != 0 || code != AGV_MSG_TWIST_CMD ||
        node != opts.node) {
        want = AGV_TWIST_RX_OTHER;
    } else if (agv_can_e2e_fields(d, &f, &crc_at, &counter) != 0) {
        want = AGV_TWIST_RX_BAD_LENGTH;
    } else {
        if (opts.resync) {
            agv_e2e_resync(&sb);
        }
        switch (agv_e2e_check(&sb, &f, crc_at, counter, opts.window, opts.e2e_enabled)) {
        case AGV_E2E_OK:
            want = agv_decode_twist_cmd(&f, &mb) == 0 ? AGV_TWIST_RX_TAKEN : AGV_TWIST_RX_RANGE;
            break;
        case AGV_E2E_BAD_CRC:
            want = AGV_TWIST_RX_BAD_CRC;
            break;
        case AGV_E2E_REPEATED:
            want = AGV_TWIST_RX_REPEATED;
            break;
        default:
            want = AGV_TWIST_RX_JUMP;
            break;
        }
    }
    if (got != want || sa.last_counter != sb.last_counter || sa.synced != sb.synced ||
        sa.guard_last != sb.guard_last || memcmp(&ma, &mb, sizeof ma) != 0) {
        fz_fail(0, "agv_can_rx_twist_cmd(%03X#%u, node %u, window %u, e2e %d, resync %d): %d, "
                "the separate steps give %d (state %u/%d/%d, they %u/%d/%d; struct %s)",
                f.id, f.dlc, opts.node, opts.window, opts.e2e_enabled, opts.resync, (int)got,
                (int)want, sa.last_counter, sa.synced, sa.guard_last, sb.last_counter, sb.synced,
                sb.guard_last, memcmp(&ma, &mb, sizeof ma) == 0 ? "alike" : "differs");
    }
}

static void decode_case(const dbc_msg_t *m, const agv_can_msg_desc_t *d, fz_in_t *in)
{
    const uint8_t how = fz_u8(in);
    agv_can_frame_t f = {(uint16_t)((m->id & ~7u) | (fz_u8(in) & 7u)), (uint8_t)m->dlc, {0}};
    if ((how & 1u) != 0u) {
        f.dlc = fz_u8(in) % 16u;
    }
    if ((how & 2u) != 0u) {
        f.id = fz_u16(in) & 0x7FFu;
    }
    for (int i = 0; i < 8; i++) {
        f.data[i] = fz_u8(in);
    }
    if ((how & 4u) != 0u) { /* mostly valid: reserved bits clear */
        for (unsigned b = 0; b < 64u; b++) {
            if (!bit_covered(m, b)) {
                fz_set_bits(f.data, b, 1, 0u);
            }
        }
    }
    int want = 0;
    unsigned code = 0;
    unsigned node = 0;
    unsigned my_code = 0;
    unsigned my_node = 0;
    (void)fz_parse_id(m->id, &my_code, &my_node);
    if (!fz_parse_id(f.id, &code, &node) || code != my_code) {
        want = -ENOMSG;
    } else if (f.dlc != m->dlc) {
        want = -EBADMSG;
    } else {
        for (unsigned b = 0; b < 8u * m->dlc && want == 0; b++) {
            if (!bit_covered(m, b) && fz_get_bits(f.data, b, 1) != 0u) {
                want = -EINVAL;
            }
        }
        for (unsigned k = 0; k < m->n && want == 0; k++) {
            const dbc_sig_t *s = &m->sigs[k];
            if (enum_checked(s) && fz_get_bits(f.data, s->start, s->len) >= s->n_values) {
                want = -EINVAL;
            }
        }
    }
    _Alignas(8) uint8_t st[128];
    memset(st, 0xA5, sizeof st);
    const int rc = agv_can_decode(d, &f, st);
    if (d->code == AGV_MSG_TWIST_CMD) {
        twist_rx_case(d, f, in);
    }
    if (rc != want) {
        fz_fail(0, "decode %s from %03X#%u [%02X %02X %02X %02X %02X %02X %02X %02X]: %d, the "
                "DBC says %d", m->name, f.id, f.dlc, f.data[0], f.data[1], f.data[2], f.data[3],
                f.data[4], f.data[5], f.data[6], f.data[7], rc, want);
    }
    if (rc != 0) {
        return;
    }
    for (unsigned k = 0; k < m->n; k++) {
        const dbc_sig_t *s = &m->sigs[k];
        const field_t fl = field_of(d, s);
        if (fl.kind == AGV_FIELD_NONE) {
            continue;
        }
        const int64_t raw = s->is_signed ? fz_get_signed(f.data, s->start, s->len)
                                         : (int64_t)fz_get_bits(f.data, s->start, s->len);
        if (s->is_float) {
            const uint32_t bits = (uint32_t)raw;
            if (memcmp(st + fl.offset, &bits, 4) != 0) {
                fz_fail(0, "decode %s.%s: float32 not bit-exact", m->name, s->name);
            }
        } else if (fl.kind == AGV_FIELD_FLOAT) {
            const float want_v = (float)((double)raw / raw_per_unit(s));
            const float got = get_float(st, fl);
            if (got != want_v && fabsf(got - want_v) > 2.0f * FLT_EPSILON * fabsf(want_v)) {
                fz_fail(0, "decode %s.%s raw %lld: %.9g, the nearest float to raw x factor is "
                        "%.9g", m->name, s->name, (long long)raw, (double)got, (double)want_v);
            }
        } else if (get_uint(st, fl) != (uint64_t)raw) {
            fz_fail(0, "decode %s.%s raw %lld: %llu", m->name, s->name, (long long)raw,
                    (unsigned long long)get_uint(st, fl));
        }
    }
}

/* ---- encode -------------------------------------------------------------------------- */

static float pick_float(fz_in_t *in, const dbc_sig_t *s)
{
    const uint8_t sel = fz_u8(in);
    const double step = s->factor;
    switch (sel % 12u) {
    case 0: return NAN;
    case 1: return INFINITY;
    case 2: return -INFINITY;
    case 3: return (float)s->max;
    case 4: return (float)s->min;
    case 5: return (float)(s->max + step * (double)(fz_u8(in) % 4u)); /* at and beyond the end */
    case 6: return (float)(s->min - step * (double)(fz_u8(in) % 4u));
    case 7: return (float)(((double)(int16_t)fz_u16(in) + 0.5) * step); /* a tie */
    case 8: return FLT_MAX;
    case 9: return -0.0f;
    case 10: return (float)((double)(int32_t)fz_u32(in) * step / 65536.0);
    default: return fz_f32_bits(in);
    }
}

/* round half away from zero of v * rpu in double, and whether v sits so
 * close to a tie that float and double rounding may differ */
static int64_t expect_raw(const dbc_sig_t *s, float v, bool *near_tie)
{
    const double q = (double)v * raw_per_unit(s);
    const double fr = fabs(q) - floor(fabs(q));
    *near_tie = fabs(fr - 0.5) < 1e-6 * fmax(1.0, fabs(q));
    double r = q < 0.0 ? -floor(-q + 0.5) : floor(q + 0.5);
    if (r < (double)raw_lo(s)) {
        r = (double)raw_lo(s);
    }
    if (r > (double)raw_hi(s)) {
        r = (double)raw_hi(s);
    }
    return (int64_t)r;
}

static void encode_case(const dbc_msg_t *m, const agv_can_msg_desc_t *d, fz_in_t *in)
{
    _Alignas(8) uint8_t st[128];
    memset(st, 0, sizeof st);
    const uint8_t node = fz_u8(in) % 8u;
    bool err_range = false; /* -ERANGE applies */
    bool err_inval = false; /* -EINVAL applies */
    for (unsigned k = 0; k < m->n; k++) {
        const dbc_sig_t *s = &m->sigs[k];
        const field_t fl = field_of(d, s);
        if (fl.kind == AGV_FIELD_FLOAT) {
            const float v = s->is_float ? fz_f32_bits(in) : pick_float(in, s);
            memcpy(st + fl.offset, &v, sizeof v);
            err_range |= m->from_host && scaled(s) && !isfinite(v);
        } else if (fl.kind == AGV_FIELD_UINT) {
            const uint8_t sel = fz_u8(in);
            uint64_t v = sel < 128u ? sel % (s->n_values ? s->n_values + 1u : 256u) : fz_u32(in);
            if (strcmp(s->name, "frame") == 0) {
                v &= 1u; /* a bool field */
            }
            if (fl.size < 4u) {
                v &= (1ull << (8u * fl.size)) - 1u;
            }
            put_uint(st, fl, v);
            err_inval |= enum_checked(s) && v >= s->n_values;
            /* an integer command field wider than its signal */
            err_inval |= m->from_host && strcmp(s->name, "counter") != 0 && !enum_checked(s) &&
                         v > (uint64_t)raw_hi(s);
        }
    }
    agv_can_frame_t f;
    memset(&f, 0xCC, sizeof f);
    const int rc = agv_can_encode(d, st, node, &f);
    if (err_range || err_inval) {
        if (!((err_range && rc == -ERANGE) || (err_inval && rc == -EINVAL))) {
            fz_fail(0, "encode %s: %d, the rules say %s%s", m->name, rc,
                    err_range ? "-ERANGE " : "", err_inval ? "-EINVAL" : "");
        }
        return;
    }
    if (rc < 0) {
        fz_fail(0, "encode %s: %d for a valid struct", m->name, rc);
    }
    if (f.id != ((m->id & ~7u) | node) || f.dlc != m->dlc) {
        fz_fail(0, "encode %s node %u: id %03X dlc %u", m->name, node, f.id, f.dlc);
    }
    unsigned want_mask = 0u;
    unsigned dont_care = 0u;
    for (unsigned b = 0; b < 8u * m->dlc; b++) {
        if (!bit_covered(m, b) && fz_get_bits(f.data, b, 1) != 0u) {
            fz_fail(0, "encode %s: reserved bit %u set", m->name, b);
        }
    }
    for (unsigned k = 0; k < m->n; k++) {
        const dbc_sig_t *s = &m->sigs[k];
        const field_t fl = field_of(d, s);
        const int64_t raw = s->is_signed ? fz_get_signed(f.data, s->start, s->len)
                                         : (int64_t)fz_get_bits(f.data, s->start, s->len);
        if (fl.kind == AGV_FIELD_NONE) { /* the CRC */
            const uint8_t want = fz_e2e_crc(f.id, f.data, f.dlc, s->start / 8u);
            if (raw != want) {
                fz_fail(0, "encode %s: crc %02llX, expected %02X", m->name, (long long)raw, want);
            }
            continue;
        }
        if (s->is_float) {
            if (memcmp(st + fl.offset, &(uint32_t){(uint32_t)raw}, 4) != 0) {
                fz_fail(0, "encode %s.%s: float32 not bit-exact", m->name, s->name);
            }
            continue;
        }
        if (fl.kind == AGV_FIELD_FLOAT) {
            const float v = get_float(st, fl);
            bool near_tie = false;
            int64_t want = 0;
            if (isnan(v)) {
                want_mask |= 1u << k;
            } else {
                want = expect_raw(s, v, &near_tie);
                /* "saturated": outside the DBC range, not only rounding beyond it */
                const double q = (double)v * raw_per_unit(s);
                const double lo = (double)raw_lo(s);
                const double hi = (double)raw_hi(s);
                if (q < lo || q > hi) {
                    want_mask |= 1u << k;
                }
                if (fabs(q - lo) <= 1e-6 * fabs(lo) || fabs(q - hi) <= 1e-6 * fabs(hi)) {
                    dont_care |= 1u << k; /* float and double may disagree at the end */
                }
            }
            if (raw != want && !(near_tie && llabs(raw - want) <= 1)) {
                fz_fail(0, "encode %s.%s = %.9g: raw %lld, expected %lld", m->name, s->name,
                        (double)v, (long long)raw, (long long)want);
            }
            continue;
        }
        const uint64_t v = get_uint(st, fl);
        uint64_t want = v;
        if (strcmp(s->name, "counter") == 0) {
            want = v & ((1u << s->len) - 1u);
        } else if (v > (uint64_t)raw_hi(s)) {
            want = (uint64_t)raw_hi(s); /* integer telemetry saturates */
            want_mask |= 1u << k;
        }
        if ((uint64_t)raw != want) {
            fz_fail(0, "encode %s.%s = %llu: raw %lld, expected %llu", m->name, s->name,
                    (unsigned long long)v, (long long)raw, (unsigned long long)want);
        }
    }
    if (((unsigned)rc & ~dont_care) != (want_mask & ~dont_care)) {
        fz_fail(0, "encode %s: mask 0x%X, the saturated or zeroed signals are 0x%X", m->name, rc,
                want_mask);
    }
    /* decode(encode(x)) */
    _Alignas(8) uint8_t back[128];
    memset(back, 0, sizeof back);
    const int drc = agv_can_decode(d, &f, back);
    if (drc != 0) {
        fz_fail(0, "decode(encode(%s)) = %d", m->name, drc);
    }
    for (unsigned k = 0; k < m->n; k++) {
        const dbc_sig_t *s = &m->sigs[k];
        const field_t fl = field_of(d, s);
        if (fl.kind != AGV_FIELD_FLOAT || s->is_float) {
            continue;
        }
        const float x = get_float(st, fl);
        const double lo = (double)raw_lo(s) * s->factor;
        const double hi = (double)raw_hi(s) * s->factor;
        const double want = isnan(x) ? 0.0 : fmin(fmax((double)x, lo), hi);
        const double got = (double)get_float(back, fl);
        if (fabs(got - want) > 0.5 * s->factor * (1.0 + 1e-6) + 1e-7 * fabs(want)) {
            fz_fail(0, "decode(encode(%s.%s = %.9g)) = %.9g: more than half a step off", m->name,
                    s->name, (double)x, got);
        }
    }
    if (is_e2e(m) != ((d->flags & AGV_CAN_MSG_E2E) != 0u)) {
        fz_fail(0, "%s: E2E in the DBC %d, in the codec %d", m->name, is_e2e(m),
                (d->flags & AGV_CAN_MSG_E2E) != 0u);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_in_t in = {data, size};
    while (fz_more(&in)) {
        const uint8_t sel = fz_u8(&in);
        const dbc_msg_t *m = &dbc_msgs[(sel >> 1) % DBC_N_MSGS];
        const agv_can_msg_desc_t *d = codec_msg(m);
        if (d->dlc != m->dlc) {
            fz_fail(0, "%s: DLC %u in the codec, %u in the DBC", m->name, d->dlc, m->dlc);
        }
        if ((sel & 1u) != 0u) {
            decode_case(m, d, &in);
        } else {
            encode_case(m, d, &in);
        }
    }
    return 0;
}
