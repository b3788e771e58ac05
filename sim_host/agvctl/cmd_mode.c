/* agvctl enable | disable | estop | clear: one MODE_CMD. */
#include "agvctl/agvctl.h"

int make_mode(bus_t *b, agv_can_mode_t mode, agv_can_frame_t *f)
{
    const agv_msg_mode_cmd_t m = { .mode = mode, .counter = b->ctr_mode++ };
    return agv_encode_mode_cmd(&m, b->node, f) < 0 ? EX_USAGE : EX_OK;
}

int make_identify(bus_t *b, uint8_t motors, agv_can_frame_t *f)
{
    const agv_msg_mode_cmd_t m = { .mode = AGV_CAN_MODE_IDENTIFY, .counter = b->ctr_mode++,
                                   .motors = motors };
    return agv_encode_mode_cmd(&m, b->node, f) < 0 ? EX_USAGE : EX_OK;
}

int send_mode(bus_t *b, agv_can_mode_t mode, const char *what)
{
    agv_can_frame_t f;
    const int e = make_mode(b, mode, &f);
    return e != EX_OK ? e : bus_send(b, &f, what);
}

/* c->arg: the agv_can_mode_t. */
int cmd_mode(const opts_t *o, const agvctl_cmd_t *c)
{
    const agv_can_mode_t mode = (agv_can_mode_t)c->arg;
    int e = EX_OK;
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    bus_filter_none(&b);
    agv_can_frame_t f;
    if ((e = make_mode(&b, mode, &f)) == EX_OK && (e = bus_send(&b, &f, "MODE_CMD")) == EX_OK) {
        e = bus_pump(&b, 5, NULL, NULL); /* an immediate bus-off shows up here */
    }
    if (e == EX_OK) {
        printf("node %u: MODE_CMD %s sent (id 0x%03X)\n", b.node, mode_name((unsigned)mode), f.id);
    }
    bus_close(&b);
    return e;
}
