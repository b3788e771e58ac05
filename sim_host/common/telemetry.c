/* Latest decoded values of one node's CAN traffic (see telemetry.h). */
#include "common/telemetry.h"

#include <errno.h>
#include <string.h>

void sim_telemetry_init(sim_telemetry_t *t, uint8_t node)
{
    memset(t, 0, sizeof *t);
    t->node = node;
}

/* The decoded struct of message `code` inside t->msg, or NULL. */
static const void *msg_slot(const sim_telemetry_msgs_t *m, agv_msg_code_t code)
{
    switch (code) {
#define SLOT(CODE, name, type) \
    case AGV_MSG_##CODE:       \
        return &m->name;
        AGV_CAN_MESSAGES(SLOT)
#undef SLOT
    default:
        return NULL;
    }
}

/* Decodes `f` as message `code` into its slot (left as it was on error). */
static int decode(sim_telemetry_msgs_t *m, agv_msg_code_t code, const agv_can_frame_t *f)
{
    switch (code) {
#define DECODE(CODE, name, type) \
    case AGV_MSG_##CODE:         \
        return agv_decode_##name(f, &m->name);
        AGV_CAN_MESSAGES(DECODE)
#undef DECODE
    default:
        return -ENOENT;
    }
}

static void copy4(double dst[4], const float src[4])
{
    for (int k = 0; k < 4; k++) {
        dst[k] = (double)src[k];
    }
}

static void copy3(double dst[3], float a, float b, float c)
{
    dst[0] = (double)a;
    dst[1] = (double)b;
    dst[2] = (double)c;
}

/* Commands and the heartbeat: the named fields from the decoded structs. */
static void update_commands_and_heartbeat(sim_telemetry_t *t, agv_msg_code_t code)
{
    const sim_telemetry_msgs_t *m = &t->msg;
    switch (code) {
    case AGV_MSG_MODE_CMD:
        t->mode = (int)m->mode_cmd.mode;
        break;
    case AGV_MSG_TWIST_CMD:
        copy3(t->cmd_twist, m->twist_cmd.vx_m_s, m->twist_cmd.vy_m_s, m->twist_cmd.wz_rad_s);
        t->cmd_world = m->twist_cmd.world_frame;
        break;
    case AGV_MSG_WHEEL_CMD:
        copy4(t->cmd_wheels, m->wheel_cmd.w_rad_s);
        break;
    case AGV_MSG_HEARTBEAT:
        t->state = (int)m->heartbeat.state;
        t->faults = m->heartbeat.faults;
        t->warnings = m->heartbeat.warnings;
        t->limited_by = m->heartbeat.limited_by;
        t->protocol_version = m->heartbeat.protocol_version;
        t->heartbeat_counter = m->heartbeat.counter;
        break;
    default:
        break;
    }
}

static void update_bus_and_diag(sim_telemetry_t *t, agv_msg_code_t code)
{
    const agv_msg_bus_status_t *b = &t->msg.bus_status;
    const agv_msg_diag_t *d = &t->msg.diag;
    if (code == AGV_MSG_BUS_STATUS) {
        t->tec = b->tec;
        t->rec = b->rec;
        t->bus_state = b->bus_state;
        t->bus_off_count = b->bus_off_count;
        t->rej_crc = b->rej_crc;
        t->rej_counter = b->rej_counter;
        t->rej_dlc = b->rej_dlc;
        t->rej_range = b->rej_range;
    } else if (code == AGV_MSG_DIAG) {
        t->supply_v = (double)d->supply_v;
        t->rej_unknown = d->rej_unknown;
        t->rej_state = d->rej_state;
        t->cmd_timeouts = d->cmd_timeouts;
        t->tx_dropped = d->tx_dropped;
        t->rx_overflow = d->rx_overflow;
    }
}

/* Wheel, body and pose telemetry. */
static void update_motion(sim_telemetry_t *t, agv_msg_code_t code)
{
    const sim_telemetry_msgs_t *m = &t->msg;
    switch (code) {
    case AGV_MSG_WHEEL_REF:
        copy4(t->w_ref, m->wheel_ref.w_rad_s);
        break;
    case AGV_MSG_WHEEL_SPEED:
        copy4(t->w, m->wheel_speed.w_rad_s);
        break;
    case AGV_MSG_WHEEL_TORQUE:
        copy4(t->tau, m->wheel_torque.tau_nm);
        break;
    case AGV_MSG_MOTOR_VOLTAGE:
        copy4(t->v, m->motor_voltage.v_v);
        break;
    case AGV_MSG_MOTOR_CURRENT:
        copy4(t->i, m->motor_current.i_a);
        break;
    case AGV_MSG_BODY_TWIST:
        copy3(t->twist, m->body_twist.vx_m_s, m->body_twist.vy_m_s, m->body_twist.wz_rad_s);
        t->slip = (double)m->body_twist.slip_rad_s;
        break;
    case AGV_MSG_BODY_FORCE:
        copy3(t->force, m->body_force.fx_n, m->body_force.fy_n, m->body_force.mz_nm);
        t->overdrive = m->body_force.overdrive;
        break;
    case AGV_MSG_ODOM_POSE:
        copy3(t->pose, m->odom_pose.x_m, m->odom_pose.y_m, m->odom_pose.theta_rad);
        break;
    case AGV_MSG_TRACTION:
        copy4(t->traction, m->traction.f_n);
        break;
    case AGV_MSG_TRACTION_MARGIN:
        copy4(t->margin, m->traction_margin.margin);
        break;
    case AGV_MSG_PAYLOAD:
        t->mass = (double)m->payload.mass_kg;
        t->mass_sigma = (double)m->payload.mass_sigma_kg;
        t->yaw_inertia = (double)m->payload.yaw_inertia_kg_m2;
        t->yaw_sigma = (double)m->payload.yaw_sigma_kg_m2;
        t->payload_flags = m->payload.flags;
        break;
    default:
        break;
    }
}

int sim_telemetry_feed(sim_telemetry_t *t, const agv_can_frame_t *frame)
{
    uint8_t node = 0;
    agv_msg_code_t code;
    if (agv_can_parse_id(frame->id, &node, &code) != 0 || node != t->node ||
        agv_can_msg_find(code) == NULL) {
        return -ENOENT;
    }
    const int r = decode(&t->msg, code, frame);
    if (r != 0) {
        return r;
    }
    t->seen |= 1u << (unsigned)code;
    t->frames++;
    update_commands_and_heartbeat(t, code);
    update_motion(t, code);
    update_bus_and_diag(t, code);
    return (int)code;
}

bool sim_telemetry_seen(const sim_telemetry_t *t, agv_msg_code_t code)
{
    return (unsigned)code < 32u && (t->seen & (1u << (unsigned)code)) != 0u;
}

/* The struct field of signal s (float, or an unsigned integer, bool or
 * enumeration of field_size bytes) as a double. */
static double field_value(const unsigned char *base, const agv_can_signal_t *s)
{
    const unsigned char *p = base + s->field_offset;
    if (s->field_kind == AGV_FIELD_FLOAT) {
        float f;
        memcpy(&f, p, sizeof f);
        return (double)f;
    }
    if (s->field_size == 1u) {
        uint8_t v;
        memcpy(&v, p, sizeof v);
        return (double)v;
    }
    if (s->field_size == 2u) {
        uint16_t v;
        memcpy(&v, p, sizeof v);
        return (double)v;
    }
    uint32_t v;
    memcpy(&v, p, sizeof v);
    return (double)v;
}

static bool belongs(const agv_can_msg_desc_t *d, const agv_can_signal_t *s)
{
    for (uint8_t k = 0; k < d->n_signals; k++) {
        if (&d->signals[k] == s) {
            return true;
        }
    }
    return false;
}

int sim_telemetry_signal(const sim_telemetry_t *t, const agv_can_msg_desc_t *d,
                         const agv_can_signal_t *s, double *value)
{
    if (t == NULL || d == NULL || s == NULL || value == NULL || !belongs(d, s) ||
        s->role != AGV_SIG_VALUE || s->field_kind == AGV_FIELD_NONE) {
        return -EINVAL;
    }
    if (!sim_telemetry_seen(t, d->code)) {
        return -ENOENT;
    }
    const void *slot = msg_slot(&t->msg, d->code);
    if (slot == NULL) {
        return -EINVAL;
    }
    *value = field_value(slot, s);
    return 0;
}
