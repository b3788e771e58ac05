/*
 * Unit tests for the parameter table (src/params.c) and the stored
 * parameter image (src/param_store.c).
 *
 * Truth used: the table's own declared ranges (every preset value must pass
 * them), the formulas of docs/model.md (Table 1) for the datasheet-consistent motor,
 * recomputed here in double, the paper's Table 1 values and textbook gains,
 * the published CRC-32 check value (0xCBF43926 for "123456789"), an
 * independent table-driven CRC-32 written in this file, and a hand-written
 * image builder that follows the layout documented in param_store.c
 * (u32 magic, u16 version, u16 count, u32 sequence, count x {u16 id,
 * u16 0, f32 value}, u32 CRC-32, all little-endian).
 */
#include "support/test_support.h"

#include <errno.h>
#include <float.h>
#include <string.h>

#include "agv/param_store.h"
#include "agv/params.h"

#define ID_KP 0x0401u
#define ID_KI 0x0402u
#define ID_KD 0x0403u
#define ID_COUNTS 0x0301u
#define ID_COUNTER_BITS 0x0303u
#define ID_BITRATE 0x0702u
#define ID_UNKNOWN 0x7777u

/* ---- helpers ---------------------------------------------------------------- */

static uint32_t float_bits(float v)
{
    uint32_t b;
    memcpy(&b, &v, sizeof b);
    return b;
}

static bool same_float(float a, float b) { return float_bits(a) == float_bits(b); }

/* Writes a field directly (bypassing the checks), to build invalid sets. */
static void poke(agv_params_t *p, const agv_param_desc_t *d, float v)
{
    memcpy((unsigned char *)p + d->offset, &v, sizeof v);
}

static const agv_param_desc_t *must_find(uint16_t id)
{
    const agv_param_desc_t *d = agv_param_find(id);
    assert_non_null(d);
    return d;
}

static bool is_integral(float v) { return (double)v == floor((double)v); }

/* Independent CRC-32 (IEEE 802.3, reflected): byte-wise table, built here. */
static uint32_t ref_crc32(const uint8_t *data, size_t len)
{
    uint32_t table[256];
    for (uint32_t n = 0; n < 256u; n++) {
        uint32_t c = n;
        for (int k = 0; k < 8; k++) {
            c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
        }
        table[n] = c;
    }
    uint32_t crc = 0xFFFFFFFFu;
    for (size_t i = 0; i < len; i++) {
        crc = table[(crc ^ data[i]) & 0xFFu] ^ (crc >> 8);
    }
    return ~crc;
}

static void le16(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
}

static void le32(uint8_t *p, uint32_t v)
{
    le16(p, v & 0xFFFFu);
    le16(p + 2, v >> 16);
}

static uint32_t rd32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

typedef struct {
    uint16_t id;
    float value;
} entry_t;

/* Builds an image by the documented layout; returns its length. */
static size_t build_image(uint8_t *buf, size_t cap, uint32_t magic, uint16_t version,
                          uint32_t sequence, const entry_t *e, size_t n)
{
    const size_t len = 12u + 8u * n + 4u;
    assert_true(len <= cap);
    le32(buf, magic);
    le16(buf + 4, version);
    le16(buf + 6, (uint32_t)n);
    le32(buf + 8, sequence);
    for (size_t i = 0; i < n; i++) {
        uint8_t *p = buf + 12u + 8u * i;
        le16(p, e[i].id);
        le16(p + 2, 0u);
        le32(p + 4, float_bits(e[i].value));
    }
    le32(buf + len - 4u, ref_crc32(buf, len - 4u));
    return len;
}

/* ---- descriptor table ------------------------------------------------------- */

static void test_descriptors_well_formed(void **state)
{
    (void)state;
    const size_t n = agv_param_count();
    assert_true(n > 0u);
    /* Every field of the all-float struct is described exactly once. */
    assert_int_equal(n * sizeof(float), sizeof(agv_params_t));
    bool offset_seen[sizeof(agv_params_t) / sizeof(float)] = {false};
    for (size_t i = 0; i < n; i++) {
        const agv_param_desc_t *d = agv_param_desc_at(i);
        assert_non_null(d);
        assert_non_null(d->name);
        assert_true(strlen(d->name) > 0u);
        assert_non_null(d->unit);
        assert_non_null(d->description);
        assert_true(strlen(d->description) > 0u);
        assert_true(d->type == AGV_PT_F32 || d->type == AGV_PT_U32 || d->type == AGV_PT_BOOL ||
                    d->type == AGV_PT_ENUM);
        assert_true((d->flags & ~(AGV_PF_LIVE | AGV_PF_UNSET0)) == 0u);
        assert_int_equal(d->offset % sizeof(float), 0);
        assert_true(d->offset < sizeof(agv_params_t));
        assert_false(offset_seen[d->offset / sizeof(float)]);
        offset_seen[d->offset / sizeof(float)] = true;

        assert_true(isfinite(d->min) && isfinite(d->max));
        assert_true(d->min < d->max);
        /* a per-wheel row (AGV_PF_UNSET0) is 0, "not set", in both presets */
        const bool unset = (d->flags & AGV_PF_UNSET0) != 0u;
        assert_true(!unset || (d->default_value == 0.0f && d->paper_value == 0.0f));
        assert_true(unset || (d->default_value >= d->min && d->default_value <= d->max));
        assert_true(unset || (d->paper_value >= d->min && d->paper_value <= d->max));
        if (d->type != AGV_PT_F32) {
            assert_true(is_integral(d->default_value));
            assert_true(is_integral(d->paper_value));
            assert_true(is_integral(d->min) && is_integral(d->max));
            /* Integers travel as float32: exact up to 2^24. */
            assert_true(d->max <= 16777216.0f);
        }
        if (d->type == AGV_PT_BOOL) {
            assert_true(d->min == 0.0f && d->max == 1.0f);
        }
    }
    assert_null(agv_param_desc_at(n));
    assert_null(agv_param_desc_at((size_t)-1));
}

static void test_ids_and_names_unique(void **state)
{
    (void)state;
    const size_t n = agv_param_count();
    for (size_t i = 0; i < n; i++) {
        const agv_param_desc_t *a = agv_param_desc_at(i);
        assert_true(a->id != 0u);
        for (size_t j = i + 1u; j < n; j++) {
            const agv_param_desc_t *b = agv_param_desc_at(j);
            assert_true(a->id != b->id);
            assert_true(strcmp(a->name, b->name) != 0);
        }
    }
}

static void test_find_and_find_name(void **state)
{
    (void)state;
    for (size_t i = 0; i < agv_param_count(); i++) {
        const agv_param_desc_t *d = agv_param_desc_at(i);
        assert_ptr_equal(agv_param_find(d->id), d);
        assert_ptr_equal(agv_param_find_name(d->name), d);
    }
    assert_null(agv_param_find(0x0000u));
    assert_null(agv_param_find(0xFFFFu));
    assert_null(agv_param_find(ID_UNKNOWN));
    assert_null(agv_param_find_name(NULL));
    assert_null(agv_param_find_name(""));
    assert_null(agv_param_find_name("wheel_radius"));    /* prefix of a name */
    assert_null(agv_param_find_name("wheel_radius_mm")); /* extension of a name */
    assert_null(agv_param_find_name("WHEEL_RADIUS_M"));  /* case matters */
    /* Spot checks of the documented ids. */
    assert_string_equal(must_find(0x0101u)->name, "wheel_radius_m");
    assert_string_equal(must_find(ID_KP)->name, "pid_kp");
    assert_string_equal(must_find(0x0703u)->name, "e2e_enable");
    assert_string_equal(must_find(0x0705u)->name, "cmd_timeout_ms");
}

/* ---- presets ------------------------------------------------------------------ */

static void test_presets_load_table_values_and_validate(void **state)
{
    (void)state;
    for (int preset = 0; preset < 2; preset++) {
        agv_params_t p;
        memset(&p, 0xA5, sizeof p); /* garbage that load must overwrite */
        agv_params_load_preset(&p, (agv_preset_t)preset);
        for (size_t i = 0; i < agv_param_count(); i++) {
            const agv_param_desc_t *d = agv_param_desc_at(i);
            const float want = preset == AGV_PRESET_PAPER ? d->paper_value : d->default_value;
            assert_true(same_float(agv_param_get(&p, d), want));
        }
        uint16_t bad = 0xBEEFu;
        assert_int_equal(agv_params_validate(&p, &bad), 0);
        assert_int_equal(bad, 0xBEEFu); /* untouched on success */
        assert_int_equal(agv_params_validate(&p, NULL), 0);
    }
}

static void test_paper_preset_is_table1(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_PAPER);
    /* Table 1: L = 0.5 H, K = 0.01 (Kt = Ke), J = 0.01, b = 0.1, R = 1, 24 V. */
    assert_true(p.motor_r_ohm == 1.0f);
    assert_true(p.motor_l_h == 0.5f);
    assert_true(p.motor_kt_nm_a == 0.01f);
    assert_true(p.motor_ke_v_s_rad == 0.01f);
    assert_true(p.motor_j_kg_m2 == 0.01f);
    assert_true(p.motor_b_nm_s_rad == 0.1f);
    assert_true(p.supply_nominal_v == 24.0f);
    assert_true(p.wheel_no_load_rad_s == 13.09f);
    /* Textbook gains, derivative on error, clamping anti-windup, 1 kHz. */
    assert_true(p.pid_kp == 100.0f);
    assert_true(p.pid_ki == 200.0f);
    assert_true(p.pid_kd == 10.0f);
    assert_true(p.pid_d_on_error == 1.0f);
    assert_true(p.pid_d_tau_s == 0.0f);
    assert_true(p.pid_antiwindup == 1.0f);
    assert_true(p.control_period_us == 1000.0f);
    assert_true(p.est_variant == 0.0f); /* paper Eq 4-8 as printed */
    /* docs/model.md: the Table 1 motor's DC gain is 0.0999 rad/s per volt and
     * it reaches only 2.3976 rad/s at 24 V. Computed in double from the
     * stored floats; 1e-6 relative covers the float inputs. */
    const double kt = (double)p.motor_kt_nm_a;
    const double ke = (double)p.motor_ke_v_s_rad;
    const double gain = kt / ((double)p.motor_b_nm_s_rad * (double)p.motor_r_ohm + kt * ke);
    assert_near(gain, 0.0999001, 1e-6);
    assert_near(24.0 * gain, 2.3976, 1e-4);
    /* The wheel limit of the paper preset stays below what the motor can do. */
    assert_true((double)p.wheel_limit_rad_s < 24.0 * gain);
}

static void test_default_motor_matches_datasheet_model(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    /* Datasheet rows: 24 V, no load 13.09 rad/s at 1.68 A, stall 136.6 A and
     * 174.3 N m, at the wheel shaft. */
    const double vs = 24.0;
    const double w0 = 13.09;
    const double i0 = 1.68;
    const double i_stall = 136.6;
    const double t_stall = 174.3;
    const double r = vs / i_stall;
    const double kt = t_stall / i_stall;
    const double ke = (vs - r * i0) / w0;
    const double b = kt * i0 / w0;
    /* The table stores 7-8 significant digits; 5e-7 relative covers that
     * rounding plus the float representation (6e-8). */
    assert_near(p.motor_r_ohm, r, 5e-7 * r);
    assert_near(p.motor_kt_nm_a, kt, 5e-7 * kt);
    assert_near(p.motor_ke_v_s_rad, ke, 5e-7 * ke);
    assert_near(p.motor_b_nm_s_rad, b, 5e-7 * b);
    /* The values docs/model.md prints (Table 1), to their printed digits. */
    assert_near(r, 0.175695, 1e-6);
    assert_near(kt, 1.27599, 1e-5);
    assert_near(ke, 1.81091, 1e-5);
    assert_near(b, 0.163763, 1e-6);
    assert_near(kt / ke, 0.7046, 1e-4);
    /* Assumed values (docs/model.md, Parameters). */
    assert_true(p.motor_l_h == 0.5e-3f);
    assert_true(p.motor_j_kg_m2 == 0.0576f);
    assert_true(p.supply_nominal_v == 24.0f);
    assert_true(p.wheel_no_load_rad_s == 13.09f);
    /* Assumed vehicle (docs/model.md, Parameters). */
    assert_true(p.wheel_radius_m == 0.0762f);
    assert_true(p.half_wheelbase_m == 0.30f);
    assert_true(p.half_track_m == 0.25f);
    assert_true(p.body_mass_kg == 100.0f);
    assert_true(p.wheel_mass_kg == 2.0f);
    assert_true(p.rolling_mu == 0.05f);

    /* Physical invariants of the stored (float) motor, in double: it
     * reproduces the datasheet no-load and stall points. Tolerances: 1e-6
     * relative of float storage, times the condition of each formula (< 10). */
    const double R = (double)p.motor_r_ohm;
    const double Kt = (double)p.motor_kt_nm_a;
    const double Ke = (double)p.motor_ke_v_s_rad;
    const double B = (double)p.motor_b_nm_s_rad;
    const double w_nl = Kt * vs / (B * R + Kt * Ke);
    assert_near(w_nl, w0, 1e-5 * w0);
    assert_near(B * w_nl / Kt, i0, 1e-5 * i0);
    assert_near(vs / R, i_stall, 1e-5 * i_stall);
    assert_near(Kt * vs / R, t_stall, 1e-5 * t_stall);
    /* DC gain equals Wmax / Vs, so Eq 22 is the exact static inverse. */
    assert_near(Kt / (B * R + Kt * Ke), w0 / vs, 1e-5 * w0 / vs);
}

/* ---- checked writes ------------------------------------------------------------ */

static void test_set_range_edges_every_param(void **state)
{
    (void)state;
    for (size_t i = 0; i < agv_param_count(); i++) {
        const agv_param_desc_t *d = agv_param_desc_at(i);
        agv_params_t p;
        agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
        const float before = agv_param_get(&p, d);

        const float below = nextafterf(d->min, -INFINITY);
        const float above = nextafterf(d->max, INFINITY);
        assert_int_equal(agv_param_set(&p, d->id, below, false), AGV_PARAM_OUT_OF_RANGE);
        assert_int_equal(agv_param_set(&p, d->id, above, false), AGV_PARAM_OUT_OF_RANGE);
        assert_int_equal(agv_param_set(&p, d->id, -1e30f, false), AGV_PARAM_OUT_OF_RANGE);
        assert_int_equal(agv_param_set(&p, d->id, 1e30f, false), AGV_PARAM_OUT_OF_RANGE);
        assert_int_equal(agv_param_set(&p, d->id, NAN, false), AGV_PARAM_NOT_A_NUMBER);
        assert_int_equal(agv_param_set(&p, d->id, INFINITY, false), AGV_PARAM_NOT_A_NUMBER);
        assert_int_equal(agv_param_set(&p, d->id, -INFINITY, false), AGV_PARAM_NOT_A_NUMBER);
        /* A rejected write changes nothing. */
        assert_true(same_float(agv_param_get(&p, d), before));

        /* The range ends are accepted (both are valid codes for the two
         * non-contiguous enumerations too: 16/32 bits, 125/1000 kbit/s). */
        assert_int_equal(agv_param_set(&p, d->id, d->min, false), AGV_PARAM_OK);
        assert_true(same_float(agv_param_get(&p, d), d->min));
        assert_int_equal(agv_param_set(&p, d->id, d->max, false), AGV_PARAM_OK);
        assert_true(same_float(agv_param_get(&p, d), d->max));
        assert_int_equal(agv_param_set(&p, d->id, d->default_value, false), AGV_PARAM_OK);
        assert_true(same_float(agv_param_get(&p, d), d->default_value));

        if (d->type != AGV_PT_F32) {
            /* Non-integers inside the range are refused. */
            const float half = d->min + 0.5f;
            assert_int_equal(agv_param_set(&p, d->id, half, false), AGV_PARAM_OUT_OF_RANGE);
            const float almost = nextafterf(d->max, -INFINITY);
            assert_int_equal(agv_param_set(&p, d->id, almost, false), AGV_PARAM_OUT_OF_RANGE);
            assert_true(same_float(agv_param_get(&p, d), d->default_value));
        }
        /* Only this field may have changed. */
        agv_params_t ref;
        agv_params_load_preset(&ref, AGV_PRESET_DEFAULT);
        assert_memory_equal(&p, &ref, sizeof p);
    }
}

static void test_set_non_contiguous_enums(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    for (int bits = 16; bits <= 32; bits++) {
        const agv_param_status_t want =
            (bits == 16 || bits == 32) ? AGV_PARAM_OK : AGV_PARAM_OUT_OF_RANGE;
        assert_int_equal(agv_param_set(&p, ID_COUNTER_BITS, (float)bits, false), want);
    }
    int accepted = 0;
    for (int kbps = 125; kbps <= 1000; kbps++) {
        const bool valid = kbps == 125 || kbps == 250 || kbps == 500 || kbps == 1000;
        const agv_param_status_t st = agv_param_set(&p, ID_BITRATE, (float)kbps, false);
        assert_int_equal(st, valid ? AGV_PARAM_OK : AGV_PARAM_OUT_OF_RANGE);
        accepted += st == AGV_PARAM_OK;
        if (!valid) {
            assert_true(p.can_bitrate_kbps == 1000.0f || p.can_bitrate_kbps == 500.0f ||
                        p.can_bitrate_kbps == 250.0f || p.can_bitrate_kbps == 125.0f);
        }
    }
    assert_int_equal(accepted, 4);
}

static void test_set_live_flag_and_unknown(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    int live = 0;
    int not_live = 0;
    for (size_t i = 0; i < agv_param_count(); i++) {
        const agv_param_desc_t *d = agv_param_desc_at(i);
        const float current = agv_param_get(&p, d);
        /* A valid value different from the current one. */
        const float other = current != d->min ? d->min : d->max;
        const agv_param_status_t st = agv_param_set(&p, d->id, other, true);
        if ((d->flags & AGV_PF_LIVE) != 0u) {
            assert_int_equal(st, AGV_PARAM_OK);
            assert_true(same_float(agv_param_get(&p, d), other));
            live++;
        } else {
            assert_int_equal(st, AGV_PARAM_NOT_LIVE);
            assert_true(same_float(agv_param_get(&p, d), current));
            /* Allowed when the motors are off. */
            assert_int_equal(agv_param_set(&p, d->id, other, false), AGV_PARAM_OK);
            not_live++;
        }
    }
    assert_true(live > 0 && not_live > 0);
    /* Geometry and motor model never change under a running controller;
     * gains and limits may. */
    assert_true((must_find(0x0101u)->flags & AGV_PF_LIVE) == 0u);
    assert_true((must_find(0x0201u)->flags & AGV_PF_LIVE) == 0u);
    assert_true((must_find(0x0703u)->flags & AGV_PF_LIVE) == 0u);
    assert_true((must_find(ID_KP)->flags & AGV_PF_LIVE) != 0u);
    assert_true((must_find(0x0705u)->flags & AGV_PF_LIVE) != 0u);

    agv_params_t ref = p;
    assert_int_equal(agv_param_set(&p, ID_UNKNOWN, 1.0f, false), AGV_PARAM_UNKNOWN);
    assert_int_equal(agv_param_set(&p, 0x0000u, 1.0f, true), AGV_PARAM_UNKNOWN);
    assert_memory_equal(&p, &ref, sizeof p);
}

/* ---- validate --------------------------------------------------------------------- */

static void test_validate_names_first_offender(void **state)
{
    (void)state;
    agv_params_t good;
    agv_params_load_preset(&good, AGV_PRESET_DEFAULT);
    for (size_t i = 0; i < agv_param_count(); i++) {
        const agv_param_desc_t *d = agv_param_desc_at(i);
        const float bad_values[] = {NAN, INFINITY, nextafterf(d->max, INFINITY),
                                    nextafterf(d->min, -INFINITY)};
        for (size_t k = 0; k < sizeof bad_values / sizeof bad_values[0]; k++) {
            agv_params_t p = good;
            poke(&p, d, bad_values[k]);
            uint16_t bad = 0;
            assert_int_equal(agv_params_validate(&p, &bad), -EINVAL);
            assert_int_equal(bad, d->id);
            assert_int_equal(agv_params_validate(&p, NULL), -EINVAL);
        }
    }
    /* Two offenders: the first in table order is named. */
    const size_t n = agv_param_count();
    for (size_t i = 0; i + 1u < n; i += 7u) {
        agv_params_t p = good;
        const agv_param_desc_t *a = agv_param_desc_at(i);
        const agv_param_desc_t *b = agv_param_desc_at(i + 1u + (n - 2u - i) / 2u); /* later */
        poke(&p, b, NAN);
        poke(&p, a, NAN);
        uint16_t bad = 0;
        assert_int_equal(agv_params_validate(&p, &bad), -EINVAL);
        assert_int_equal(bad, a->id);
    }
    /* Integrality and the non-contiguous codes count too. */
    agv_params_t p = good;
    p.enc_counts_per_rev = 4096.5f;
    uint16_t bad = 0;
    assert_int_equal(agv_params_validate(&p, &bad), -EINVAL);
    assert_int_equal(bad, ID_COUNTS);
    p = good;
    p.enc_counter_bits = 24.0f;
    assert_int_equal(agv_params_validate(&p, &bad), -EINVAL);
    assert_int_equal(bad, ID_COUNTER_BITS);
    p = good;
    p.can_bitrate_kbps = 300.0f;
    assert_int_equal(agv_params_validate(&p, &bad), -EINVAL);
    assert_int_equal(bad, ID_BITRATE);
}

/* ---- CRC-32 --------------------------------------------------------------------------- */

static void test_crc32_check_value(void **state)
{
    (void)state;
    const uint8_t check[] = "123456789";
    assert_int_equal(agv_crc32(check, 9u), 0xCBF43926u);
    assert_int_equal(ref_crc32(check, 9u), 0xCBF43926u);
    assert_int_equal(agv_crc32(check, 0u), 0x00000000u);
    /* Against the independent table-driven CRC on deterministic data. */
    uint8_t buf[300];
    uint32_t x = 0x12345678u;
    for (size_t i = 0; i < sizeof buf; i++) {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        buf[i] = (uint8_t)(x >> 24);
    }
    for (size_t len = 0; len <= sizeof buf; len++) {
        assert_int_equal(agv_crc32(buf, len), ref_crc32(buf, len));
    }
}

/* ---- stored image ------------------------------------------------------------------------ */

static void test_store_layout(void **state)
{
    (void)state;
    const size_t n = agv_param_count();
    assert_int_equal(agv_param_store_size(), 12u + 8u * n + 4u);
    uint8_t buf[AGV_PARAM_STORE_CAPACITY];
    assert_true(agv_param_store_size() <= sizeof buf);
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    const size_t size = agv_param_store_size();
    assert_int_equal(agv_param_store_encode(&p, 7u, buf, size - 1u), -ENOSPC);
    assert_int_equal(agv_param_store_encode(&p, 7u, buf, 0u), -ENOSPC);
    assert_int_equal(agv_param_store_encode(&p, 0x01020304u, buf, size), (int)size);
    /* Header: "AGVP", version 1, count, sequence; little-endian. */
    assert_memory_equal(buf, "AGVP", 4);
    assert_int_equal(buf[4] | (buf[5] << 8), AGV_PARAM_STORE_VERSION);
    assert_int_equal(buf[6] | (buf[7] << 8), n);
    assert_int_equal(rd32(buf + 8), 0x01020304u);
    for (size_t i = 0; i < n; i++) {
        const agv_param_desc_t *d = agv_param_desc_at(i);
        const uint8_t *e = buf + 12u + 8u * i;
        assert_int_equal(e[0] | (e[1] << 8), d->id);
        assert_int_equal(e[2] | (e[3] << 8), 0);
        assert_int_equal(rd32(e + 4), float_bits(d->default_value));
    }
    assert_int_equal(rd32(buf + size - 4u), ref_crc32(buf, size - 4u));
}

static void test_store_round_trip_bit_exact(void **state)
{
    (void)state;
    uint8_t buf[AGV_PARAM_STORE_CAPACITY];
    const size_t size = agv_param_store_size();
    for (int preset = 0; preset < 3; preset++) {
        agv_params_t p;
        if (preset < 2) {
            agv_params_load_preset(&p, (agv_preset_t)preset);
        } else {
            /* Every field at its minimum: values the presets never hold. */
            for (size_t i = 0; i < agv_param_count(); i++) {
                const agv_param_desc_t *d = agv_param_desc_at(i);
                assert_int_equal(agv_param_set(&p, d->id, d->min, false), AGV_PARAM_OK);
            }
        }
        const uint32_t seq = 0xDEADBEEFu + (uint32_t)preset;
        assert_int_equal(agv_param_store_encode(&p, seq, buf, sizeof buf), (int)size);
        /* Decode over the other preset, so every value must come from the image. */
        agv_params_t q;
        agv_params_load_preset(&q, preset == 1 ? AGV_PRESET_DEFAULT : AGV_PRESET_PAPER);
        uint32_t seq_out = 0;
        uint16_t rejected = 0xFFFFu;
        assert_int_equal(agv_param_store_decode(buf, size, &q, &seq_out, &rejected), 0);
        assert_memory_equal(&p, &q, sizeof p);
        assert_int_equal(seq_out, seq);
        assert_int_equal(rejected, 0);
        /* NULL outputs are allowed. */
        agv_params_t r;
        agv_params_load_preset(&r, AGV_PRESET_PAPER);
        assert_int_equal(agv_param_store_decode(buf, size, &r, NULL, NULL), 0);
        assert_memory_equal(&p, &r, sizeof p);
    }
}

static void test_store_detects_every_corruption(void **state)
{
    (void)state;
    uint8_t buf[AGV_PARAM_STORE_CAPACITY];
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_PAPER);
    const size_t size = (size_t)agv_param_store_encode(&p, 42u, buf, sizeof buf);
    agv_params_t base;
    agv_params_load_preset(&base, AGV_PRESET_DEFAULT);
    const agv_params_t snapshot = base;
    /* Every single-bit flip anywhere (header, entries, CRC), and a whole
     * byte replaced by its complement. */
    for (size_t i = 0; i < size; i++) {
        for (int bit = 0; bit <= 8; bit++) {
            const uint8_t mask = bit < 8 ? (uint8_t)(1u << bit) : 0xFFu;
            buf[i] ^= mask;
            uint32_t seq = 0;
            assert_int_equal(agv_param_store_decode(buf, size, &base, &seq, NULL), -EBADMSG);
            buf[i] ^= mask;
        }
        /* A corrupt image never touches the base. */
        assert_memory_equal(&base, &snapshot, sizeof base);
    }
    assert_int_equal(agv_param_store_decode(buf, size, &base, NULL, NULL), 0);
}

static void test_store_truncated(void **state)
{
    (void)state;
    uint8_t buf[AGV_PARAM_STORE_CAPACITY];
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    const size_t size = (size_t)agv_param_store_encode(&p, 1u, buf, sizeof buf);
    agv_params_t base;
    agv_params_load_preset(&base, AGV_PRESET_PAPER);
    const agv_params_t snapshot = base;
    for (size_t len = 0; len < size; len++) {
        assert_int_equal(agv_param_store_decode(buf, len, &base, NULL, NULL), -EBADMSG);
    }
    assert_int_equal(agv_param_store_decode(NULL, size, &base, NULL, NULL), -EBADMSG);
    assert_memory_equal(&base, &snapshot, sizeof base);
    /* A storage slot larger than the image (erased flash after it) loads:
     * the length comes from the header. */
    memset(buf + size, 0xFF, sizeof buf - size);
    assert_int_equal(agv_param_store_decode(buf, sizeof buf, &base, NULL, NULL), 0);
    assert_memory_equal(&base, &p, sizeof base);
}

static void test_store_header_checks(void **state)
{
    (void)state;
    uint8_t buf[256];
    const entry_t e[] = {{ID_KP, 5.0f}};
    agv_params_t base;
    agv_params_load_preset(&base, AGV_PRESET_DEFAULT);
    const agv_params_t snapshot = base;
    /* Correct CRC but wrong magic or version. */
    size_t len = build_image(buf, sizeof buf, 0x50564742u, 1u, 3u, e, 1u);
    assert_int_equal(agv_param_store_decode(buf, len, &base, NULL, NULL), -EBADMSG);
    len = build_image(buf, sizeof buf, AGV_PARAM_STORE_MAGIC, 2u, 3u, e, 1u);
    assert_int_equal(agv_param_store_decode(buf, len, &base, NULL, NULL), -EBADMSG);
    len = build_image(buf, sizeof buf, AGV_PARAM_STORE_MAGIC, 0u, 3u, e, 1u);
    assert_int_equal(agv_param_store_decode(buf, len, &base, NULL, NULL), -EBADMSG);
    assert_memory_equal(&base, &snapshot, sizeof base);
    /* The hand-built image with the right header loads. */
    len = build_image(buf, sizeof buf, AGV_PARAM_STORE_MAGIC, 1u, 3u, e, 1u);
    uint32_t seq = 0;
    assert_int_equal(agv_param_store_decode(buf, len, &base, &seq, NULL), 0);
    assert_int_equal(seq, 3u);
    assert_true(base.pid_kp == 5.0f);
    /* An empty image (count 0) is valid and changes nothing. */
    base = snapshot;
    len = build_image(buf, sizeof buf, AGV_PARAM_STORE_MAGIC, 1u, 9u, NULL, 0u);
    assert_int_equal(len, 16u);
    uint16_t rejected = 77u;
    assert_int_equal(agv_param_store_decode(buf, len, &base, &seq, &rejected), 0);
    assert_int_equal(seq, 9u);
    assert_int_equal(rejected, 0);
    assert_memory_equal(&base, &snapshot, sizeof base);
}

static void test_store_unknown_id_skipped(void **state)
{
    (void)state;
    uint8_t buf[256];
    /* An image from a firmware that knew one more parameter; and one that
     * knew fewer (everything missing keeps the base). */
    const entry_t e[] = {{ID_KP, 5.0f}, {ID_UNKNOWN, 1.0f}, {0x0000u, 2.0f}, {ID_KI, 7.0f}};
    const size_t len = build_image(buf, sizeof buf, AGV_PARAM_STORE_MAGIC, 1u, 11u, e, 4u);
    agv_params_t base;
    agv_params_load_preset(&base, AGV_PRESET_PAPER);
    agv_params_t want = base;
    want.pid_kp = 5.0f;
    want.pid_ki = 7.0f;
    uint32_t seq = 0;
    uint16_t rejected = 99u;
    assert_int_equal(agv_param_store_decode(buf, len, &base, &seq, &rejected), 0);
    assert_int_equal(seq, 11u);
    assert_int_equal(rejected, 0);
    assert_memory_equal(&base, &want, sizeof base);
}

static void test_store_out_of_range_keeps_base(void **state)
{
    (void)state;
    uint8_t buf[256];
    const entry_t e[] = {
        {ID_KP, 5000.0f},         /* above max 1000 */
        {ID_KI, 7.0f},            /* fine */
        {ID_KD, NAN},             /* not a number */
        {ID_COUNTS, 4096.5f},     /* U32 not integral */
        {ID_COUNTER_BITS, 24.0f}, /* not 16/32 */
        {ID_BITRATE, 300.0f},     /* not a CAN bit rate */
        {0x0705u, 250.0f},        /* cmd_timeout_ms: fine */
    };
    const size_t len = build_image(buf, sizeof buf, AGV_PARAM_STORE_MAGIC, 1u, 5u, e, 7u);
    agv_params_t base;
    agv_params_load_preset(&base, AGV_PRESET_DEFAULT);
    agv_params_t want = base;
    want.pid_ki = 7.0f;
    want.cmd_timeout_ms = 250.0f;
    uint16_t rejected = 0;
    assert_int_equal(agv_param_store_decode(buf, len, &base, NULL, &rejected), 0);
    assert_int_equal(rejected, 5);
    assert_memory_equal(&base, &want, sizeof base);
    assert_int_equal(agv_params_validate(&base, NULL), 0);
}

/* ---- per-wheel rows ---------------------------------------------------------------- */

static void test_wheel_rows_zero_is_common(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    /* every per-wheel row is 0 in both presets: the common row applies */
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_true(agv_param_wheel(&p, AGV_WP_MOTOR_R, k) == p.motor_r_ohm);
        assert_true(agv_param_wheel(&p, AGV_WP_MOTOR_B, k) == p.motor_b_nm_s_rad);
        assert_true(agv_param_wheel(&p, AGV_WP_PID_KP, k) == p.pid_kp);
        assert_true(agv_param_wheel(&p, AGV_WP_FF_HORIZON, k) == p.ff_horizon_s);
    }
    /* 0x0231 is wheel 3's R: set, it applies to wheel 3 only */
    assert_int_equal(agv_param_set(&p, 0x0231u, 0.25f, false), AGV_PARAM_OK);
    assert_true(p.w3_motor_r_ohm == 0.25f);
    assert_true(agv_param_wheel(&p, AGV_WP_MOTOR_R, 2) == 0.25f);
    assert_true(agv_param_wheel(&p, AGV_WP_MOTOR_R, 1) == p.motor_r_ohm);
    assert_true(agv_param_wheel_row(&p, AGV_WP_MOTOR_R, 2) == &p.w3_motor_r_ohm);
    assert_true(agv_param_wheel_row(&p, AGV_WP_MOTOR_R, -1) == &p.motor_r_ohm);
    assert_null(agv_param_wheel_row(&p, AGV_WP_MOTOR_R, 4));
    assert_null(agv_param_wheel_row(&p, AGV_WP_COUNT, 0));
    /* 0 is accepted (back to common), a value below the common row's min is not */
    assert_int_equal(agv_param_set(&p, 0x0231u, 0.0f, false), AGV_PARAM_OK);
    assert_int_equal(agv_param_set(&p, 0x0231u, 1e-4f, false), AGV_PARAM_OUT_OF_RANGE);
    assert_int_equal(agv_param_set(&p, 0x0231u, -1.0f, false), AGV_PARAM_OUT_OF_RANGE);
    assert_int_equal(agv_param_set(&p, 0x0201u, 0.0f, false), AGV_PARAM_OUT_OF_RANGE);
    /* 0x0443 is wheel 4's horizon (not live), 0x0441 its Kp (live) */
    assert_int_equal(agv_param_set(&p, 0x0443u, 0.004f, true), AGV_PARAM_NOT_LIVE);
    assert_int_equal(agv_param_set(&p, 0x0441u, 2.0f, true), AGV_PARAM_OK);
    assert_true(agv_param_wheel(&p, AGV_WP_PID_KP, 3) == 2.0f);
    assert_true(agv_param_wheel(&p, AGV_WP_PID_KP, 0) == p.pid_kp);
}

/* The board's image buffer holds a save of every parameter with room for
 * changed CANopen objects (docs/canopen.md, "Store and restore"). */
static void test_store_capacity_holds_table(void **state)
{
    (void)state;
    static uint8_t buf[AGV_PARAM_STORE_CAPACITY];
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    int len = agv_param_store_begin(&p, 1u, buf, sizeof buf);
    assert_int_equal(len, (int)(12u + 8u * agv_param_count()));
    int added = 0;
    while (agv_param_store_add(buf, len, sizeof buf, 0x8000u, (uint16_t)added, 0u) > 0) {
        len += 8;
        added++;
    }
    assert_true(added >= 48); /* 58 with 132 parameters */
    assert_int_equal(agv_param_store_end(buf, len, sizeof buf), len + 4);
    assert_true((size_t)len + 4u <= sizeof buf);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_descriptors_well_formed),
        cmocka_unit_test(test_ids_and_names_unique),
        cmocka_unit_test(test_find_and_find_name),
        cmocka_unit_test(test_presets_load_table_values_and_validate),
        cmocka_unit_test(test_paper_preset_is_table1),
        cmocka_unit_test(test_default_motor_matches_datasheet_model),
        cmocka_unit_test(test_set_range_edges_every_param),
        cmocka_unit_test(test_set_non_contiguous_enums),
        cmocka_unit_test(test_set_live_flag_and_unknown),
        cmocka_unit_test(test_validate_names_first_offender),
        cmocka_unit_test(test_crc32_check_value),
        cmocka_unit_test(test_store_layout),
        cmocka_unit_test(test_store_capacity_holds_table),
        cmocka_unit_test(test_wheel_rows_zero_is_common),
        cmocka_unit_test(test_store_round_trip_bit_exact),
        cmocka_unit_test(test_store_detects_every_corruption),
        cmocka_unit_test(test_store_truncated),
        cmocka_unit_test(test_store_header_checks),
        cmocka_unit_test(test_store_unknown_id_skipped),
        cmocka_unit_test(test_store_out_of_range_keeps_base),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
