/* The unit tests' CANopen master (co_fixture.h). */
#include "support/co_fixture.h"

#include <string.h>

#include "support/test_support.h"

#define COF_TX_CAP 8 /* the node's CANopen budget per tick */

cof_t cof;

void cof_init(void)
{
    memset(&cof, 0, sizeof cof);
    agv_co_init(&cof.co, true, COF_BASE);
    cof.view = (agv_co_view_t){.cmd_timeout_us = 100000u, .v1_state = 1 /* IDLE */,
                               .supply_ok = true, .ctl = &cof.ctl,
                               .current_a = cof.current_a};
    cof_step();
    uint8_t scope[AGV_CO_NODES];
    agv_co_reset_begin(&cof.co, scope);
    cof_step();
}

void cof_send(uint16_t id, uint8_t dlc, const uint8_t *data)
{
    assert_true(cof.rx_n < sizeof cof.rx / sizeof cof.rx[0]);
    agv_can_frame_t *f = &cof.rx[cof.rx_n++];
    memset(f, 0, sizeof *f);
    f->id = id;
    f->dlc = dlc;
    memcpy(f->data, data, dlc);
}

void cof_send8(uint16_t id, uint8_t dlc, uint8_t b0, uint8_t b1, uint8_t b2, uint8_t b3,
               uint8_t b4, uint8_t b5, uint8_t b6, uint8_t b7)
{
    const uint8_t d[8] = {b0, b1, b2, b3, b4, b5, b6, b7};
    cof_send(id, dlc, d);
}

void cof_step(void)
{
    cof.view.now_us += 1000u;
    for (unsigned k = 0; k < cof.rx_n; k++) {
        (void)agv_co_rx(&cof.co, &cof.rx[k], &cof.view);
    }
    cof.rx_n = 0;
    agv_co_step(&cof.co, &cof.view, &cof.motion);
    /* The node, as far as the stack sees it: enabled for CANopen on request. */
    if (cof.motion.request == AGV_CO_REQ_ENABLE && cof.view.v1_state == 1u) {
        cof.view.v1_state = 2u;
        cof.view.owner = AGV_CO_OWNER_DRIVES;
    } else if (cof.motion.request == AGV_CO_REQ_DISABLE &&
               cof.view.owner == AGV_CO_OWNER_DRIVES) {
        cof.view.v1_state = 1u;
        cof.view.owner = AGV_CO_OWNER_NONE;
    }
    agv_co_follow_node(&cof.co, &cof.view);
    agv_can_frame_t out[COF_TX_CAP];
    const uint8_t n = agv_co_emit(&cof.co, &cof.view, out, COF_TX_CAP);
    assert_true(n <= COF_TX_CAP);
    if (n > cof.tx_max_per_tick) {
        cof.tx_max_per_tick = n;
    }
    for (uint8_t k = 0; k < n && cof.tx_n < COF_TX_LOG; k++) {
        cof.tx[cof.tx_n++] = out[k];
    }
}

void cof_steps(unsigned n)
{
    for (unsigned k = 0; k < n; k++) {
        cof_step();
    }
}

void cof_clear(void) { cof.tx_n = 0; }

const agv_can_frame_t *cof_last(uint16_t id)
{
    for (unsigned k = cof.tx_n; k-- > 0;) {
        if (cof.tx[k].id == id) {
            return &cof.tx[k];
        }
    }
    return NULL;
}

unsigned cof_count(uint16_t id)
{
    unsigned n = 0;
    for (unsigned k = 0; k < cof.tx_n; k++) {
        n += cof.tx[k].id == id;
    }
    return n;
}

void cof_nmt(uint8_t cs, uint8_t node)
{
    cof_send8(0x000, 2, cs, node, 0, 0, 0, 0, 0, 0);
    cof_step();
}

void cof_sync(void)
{
    cof_send8(0x080, 0, 0, 0, 0, 0, 0, 0, 0, 0);
    cof_step();
}

static uint32_t le32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

/* Sends an SDO request and returns the server's answer (asserts one came). */
static const agv_can_frame_t *sdo_exchange(uint8_t node, const uint8_t req[8])
{
    cof_clear();
    cof_send(0x600u + node, 8, req);
    cof_step();
    const agv_can_frame_t *rsp = cof_last(0x580u + node);
    assert_non_null(rsp);
    assert_int_equal(rsp->dlc, 8);
    return rsp;
}

uint32_t cof_sdo_read(uint8_t node, uint16_t index, uint8_t sub, uint32_t *value)
{
    const uint8_t req[8] = {0x40, (uint8_t)index, (uint8_t)(index >> 8), sub, 0, 0, 0, 0};
    const agv_can_frame_t *rsp = sdo_exchange(node, req);
    assert_int_equal(rsp->data[1] | rsp->data[2] << 8, index);
    assert_int_equal(rsp->data[3], sub);
    if (rsp->data[0] == 0x80) {
        return le32(rsp->data + 4);
    }
    /* expedited, size indicated: 0x43, 0x47, 0x4B, 0x4F */
    assert_int_equal(rsp->data[0] & 0xF3, 0x43);
    const unsigned bytes = 4u - ((rsp->data[0] >> 2) & 3u);
    uint32_t v = 0;
    for (unsigned i = 0; i < bytes; i++) {
        v |= (uint32_t)rsp->data[4 + i] << (8 * i);
    }
    *value = v;
    return 0;
}

uint32_t cof_sdo_write(uint8_t node, uint16_t index, uint8_t sub, uint32_t value, uint8_t size)
{
    static const uint8_t cmd_of_size[5] = {0, 0x2F, 0x2B, 0x27, 0x23};
    const uint8_t req[8] = {cmd_of_size[size & 7u], (uint8_t)index, (uint8_t)(index >> 8), sub,
                            (uint8_t)value, (uint8_t)(value >> 8), (uint8_t)(value >> 16),
                            (uint8_t)(value >> 24)};
    const agv_can_frame_t *rsp = sdo_exchange(node, req);
    assert_int_equal(rsp->data[1] | rsp->data[2] << 8, index);
    assert_int_equal(rsp->data[3], sub);
    if (rsp->data[0] == 0x80) {
        return le32(rsp->data + 4);
    }
    assert_int_equal(rsp->data[0], 0x60);
    return 0;
}

void cof_expect(uint8_t node, uint16_t index, uint8_t sub, uint32_t want)
{
    uint32_t v = 0xDEADBEEFu;
    const uint32_t abort = cof_sdo_read(node, index, sub, &v);
    if (abort != 0u || v != want) {
        print_error("node 0x%02X object 0x%04X sub %u: abort 0x%08X value 0x%08X, want 0x%08X\n",
                    node, index, sub, (unsigned)abort, (unsigned)v, (unsigned)want);
        fail();
    }
}

void cof_write_ok(uint8_t node, uint16_t index, uint8_t sub, uint32_t value, uint8_t size)
{
    const uint32_t abort = cof_sdo_write(node, index, sub, value, size);
    if (abort != 0u) {
        print_error("write node 0x%02X 0x%04X sub %u = 0x%X: abort 0x%08X\n", node, index, sub,
                    (unsigned)value, (unsigned)abort);
        fail();
    }
}

int cof_state_of(uint16_t sw)
{
    /* CiA 402: (mask, value) of each state. */
    if ((sw & 0x4F) == 0x00) return AGV_CO_402_NOT_READY;
    if ((sw & 0x4F) == 0x40) return AGV_CO_402_SWITCH_ON_DISABLED;
    if ((sw & 0x6F) == 0x21) return AGV_CO_402_READY_TO_SWITCH_ON;
    if ((sw & 0x6F) == 0x23) return AGV_CO_402_SWITCHED_ON;
    if ((sw & 0x6F) == 0x27) return AGV_CO_402_OPERATION_ENABLED;
    if ((sw & 0x6F) == 0x07) return AGV_CO_402_QUICK_STOP_ACTIVE;
    if ((sw & 0x4F) == 0x0F) return AGV_CO_402_FAULT_REACTION_ACTIVE;
    if ((sw & 0x4F) == 0x08) return AGV_CO_402_FAULT;
    return -1;
}

uint16_t cof_statusword(uint8_t wheel)
{
    uint32_t v = 0;
    assert_int_equal(cof_sdo_read((uint8_t)COF_DRIVE(wheel), 0x6041, 0, &v), 0);
    return (uint16_t)v;
}

void cof_enable_drive(uint8_t wheel)
{
    const uint8_t id = (uint8_t)COF_DRIVE(wheel);
    cof_write_ok(id, 0x6040, 0, 0x0006, 2); /* shutdown */
    cof_write_ok(id, 0x6040, 0, 0x0007, 2); /* switch on */
    cof_write_ok(id, 0x6040, 0, 0x000F, 2); /* enable operation */
}
