/* The parameter table and its checked accessors (see agv/params.h). */
#include "agv/params.h"

#include <errno.h>
#include <math.h>
#include <string.h>

static const agv_param_desc_t param_table[] = {
#define AGV_PARAM_DESC(id_, field, type_, unit_, min_, max_, def, paper, flags_, desc)        \
    {.id = (id_), .type = AGV_PT_##type_, .flags = (flags_), .min = (min_), .max = (max_),    \
     .default_value = (def), .paper_value = (paper),                                          \
     .offset = (uint16_t)offsetof(agv_params_t, field), .name = #field, .unit = (unit_),      \
     .description = (desc)},
    AGV_PARAM_TABLE(AGV_PARAM_DESC)
#undef AGV_PARAM_DESC
};

#define PARAM_COUNT (sizeof param_table / sizeof param_table[0])

size_t agv_param_count(void) { return PARAM_COUNT; }

const agv_param_desc_t *agv_param_desc_at(size_t index)
{
    return index < PARAM_COUNT ? &param_table[index] : NULL;
}

const agv_param_desc_t *agv_param_find(uint16_t id)
{
    for (size_t i = 0; i < PARAM_COUNT; i++) {
        if (param_table[i].id == id) {
            return &param_table[i];
        }
    }
    return NULL;
}

const agv_param_desc_t *agv_param_find_name(const char *name)
{
    if (name == NULL) {
        return NULL;
    }
    for (size_t i = 0; i < PARAM_COUNT; i++) {
        if (strcmp(param_table[i].name, name) == 0) {
            return &param_table[i];
        }
    }
    return NULL;
}

/* The struct is all floats, so a field is addressed by its byte offset. */
static float *field_ptr(agv_params_t *p, const agv_param_desc_t *d)
{
    return (float *)(void *)((unsigned char *)p + d->offset);
}

float agv_param_get(const agv_params_t *p, const agv_param_desc_t *d)
{
    float v;
    memcpy(&v, (const unsigned char *)p + d->offset, sizeof v);
    return v;
}

void agv_params_load_preset(agv_params_t *p, agv_preset_t preset)
{
    for (size_t i = 0; i < PARAM_COUNT; i++) {
        const agv_param_desc_t *d = &param_table[i];
        *field_ptr(p, d) = preset == AGV_PRESET_PAPER ? d->paper_value : d->default_value;
    }
}

static agv_param_status_t check_value(const agv_param_desc_t *d, float value)
{
    if (!isfinite(value)) {
        return AGV_PARAM_NOT_A_NUMBER;
    }
    const bool unset = value == 0.0f && (d->flags & AGV_PF_UNSET0) != 0u;
    if (!unset && (value < d->min || value > d->max)) {
        return AGV_PARAM_OUT_OF_RANGE;
    }
    if (d->type != AGV_PT_F32 && value != floorf(value)) {
        return AGV_PARAM_OUT_OF_RANGE;
    }
    /* Enumerations whose codes are not contiguous. */
    if (d->offset == offsetof(agv_params_t, enc_counter_bits) && value != 16.0f &&
        value != 32.0f) {
        return AGV_PARAM_OUT_OF_RANGE;
    }
    if (d->offset == offsetof(agv_params_t, can_bitrate_kbps) && value != 125.0f &&
        value != 250.0f && value != 500.0f && value != 1000.0f) {
        return AGV_PARAM_OUT_OF_RANGE;
    }
    return AGV_PARAM_OK;
}

agv_param_status_t agv_param_set(agv_params_t *p, uint16_t id, float value,
                                 bool motors_enabled)
{
    const agv_param_desc_t *d = agv_param_find(id);
    if (d == NULL) {
        return AGV_PARAM_UNKNOWN;
    }
    agv_param_status_t st = check_value(d, value);
    if (st != AGV_PARAM_OK) {
        return st;
    }
    if (motors_enabled && (d->flags & AGV_PF_LIVE) == 0u) {
        return AGV_PARAM_NOT_LIVE;
    }
    *field_ptr(p, d) = value;
    return AGV_PARAM_OK;
}

int agv_params_validate(const agv_params_t *p, uint16_t *bad_id)
{
    for (size_t i = 0; i < PARAM_COUNT; i++) {
        const agv_param_desc_t *d = &param_table[i];
        if (check_value(d, agv_param_get(p, d)) != AGV_PARAM_OK) {
            if (bad_id != NULL) {
                *bad_id = d->id;
            }
            return -EINVAL;
        }
    }
    return 0;
}

_Static_assert(AGV_WHEEL_COUNT == 4, "wheel_rows lists four wheels");

/* Byte offsets of each per-wheel quantity: the common row, then wheels 1..4. */
static const uint16_t wheel_rows[AGV_WP_COUNT][1 + 4] = {
    {(uint16_t)offsetof(agv_params_t, motor_r_ohm), (uint16_t)offsetof(agv_params_t, w1_motor_r_ohm), (uint16_t)offsetof(agv_params_t, w2_motor_r_ohm), (uint16_t)offsetof(agv_params_t, w3_motor_r_ohm), (uint16_t)offsetof(agv_params_t, w4_motor_r_ohm)},
    {(uint16_t)offsetof(agv_params_t, motor_l_h), (uint16_t)offsetof(agv_params_t, w1_motor_l_h), (uint16_t)offsetof(agv_params_t, w2_motor_l_h), (uint16_t)offsetof(agv_params_t, w3_motor_l_h), (uint16_t)offsetof(agv_params_t, w4_motor_l_h)},
    {(uint16_t)offsetof(agv_params_t, motor_kt_nm_a), (uint16_t)offsetof(agv_params_t, w1_motor_kt_nm_a), (uint16_t)offsetof(agv_params_t, w2_motor_kt_nm_a), (uint16_t)offsetof(agv_params_t, w3_motor_kt_nm_a), (uint16_t)offsetof(agv_params_t, w4_motor_kt_nm_a)},
    {(uint16_t)offsetof(agv_params_t, motor_ke_v_s_rad), (uint16_t)offsetof(agv_params_t, w1_motor_ke_v_s_rad), (uint16_t)offsetof(agv_params_t, w2_motor_ke_v_s_rad), (uint16_t)offsetof(agv_params_t, w3_motor_ke_v_s_rad), (uint16_t)offsetof(agv_params_t, w4_motor_ke_v_s_rad)},
    {(uint16_t)offsetof(agv_params_t, motor_j_kg_m2), (uint16_t)offsetof(agv_params_t, w1_motor_j_kg_m2), (uint16_t)offsetof(agv_params_t, w2_motor_j_kg_m2), (uint16_t)offsetof(agv_params_t, w3_motor_j_kg_m2), (uint16_t)offsetof(agv_params_t, w4_motor_j_kg_m2)},
    {(uint16_t)offsetof(agv_params_t, motor_b_nm_s_rad), (uint16_t)offsetof(agv_params_t, w1_motor_b_nm_s_rad), (uint16_t)offsetof(agv_params_t, w2_motor_b_nm_s_rad), (uint16_t)offsetof(agv_params_t, w3_motor_b_nm_s_rad), (uint16_t)offsetof(agv_params_t, w4_motor_b_nm_s_rad)},
    {(uint16_t)offsetof(agv_params_t, pid_kp), (uint16_t)offsetof(agv_params_t, w1_pid_kp), (uint16_t)offsetof(agv_params_t, w2_pid_kp), (uint16_t)offsetof(agv_params_t, w3_pid_kp), (uint16_t)offsetof(agv_params_t, w4_pid_kp)},
    {(uint16_t)offsetof(agv_params_t, pid_ki), (uint16_t)offsetof(agv_params_t, w1_pid_ki), (uint16_t)offsetof(agv_params_t, w2_pid_ki), (uint16_t)offsetof(agv_params_t, w3_pid_ki), (uint16_t)offsetof(agv_params_t, w4_pid_ki)},
    {(uint16_t)offsetof(agv_params_t, ff_horizon_s), (uint16_t)offsetof(agv_params_t, w1_ff_horizon_s), (uint16_t)offsetof(agv_params_t, w2_ff_horizon_s), (uint16_t)offsetof(agv_params_t, w3_ff_horizon_s), (uint16_t)offsetof(agv_params_t, w4_ff_horizon_s)},
};

static bool wheel_row_valid(agv_wheel_param_t q, int wheel)
{
    return (unsigned)q < (unsigned)AGV_WP_COUNT && wheel >= -1 && wheel < AGV_WHEEL_COUNT;
}

float *agv_param_wheel_row(agv_params_t *p, agv_wheel_param_t q, int wheel)
{
    if (!wheel_row_valid(q, wheel)) {
        return NULL;
    }
    return (float *)(void *)((unsigned char *)p + wheel_rows[q][wheel + 1]);
}

static float row_value(const agv_params_t *p, uint16_t offset)
{
    float v;
    memcpy(&v, (const unsigned char *)p + offset, sizeof v);
    return v;
}

float agv_param_wheel(const agv_params_t *p, agv_wheel_param_t q, int wheel)
{
    if (!wheel_row_valid(q, wheel)) {
        return NAN;
    }
    const float own = row_value(p, wheel_rows[q][wheel + 1]);
    return own != 0.0f ? own : row_value(p, wheel_rows[q][0]);
}
