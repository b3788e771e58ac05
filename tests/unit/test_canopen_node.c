/*
 * CANopen in the node (src/node_canopen.c), through agv_node_step() as the
 * application drives it: the drives' and the vehicle node's commands go
 * through the node's intake (the same watchdog, saturation and ramps as
 * protocol v1), who owns the motion against protocol v1, faults, store and
 * restore through the node's save path, and the per-protocol transmit
 * budgets. Frames are built by hand from CiA 301 / 402 and protocol v1's
 * codec; an ideal plant moves the encoders at the wheel reference.
 *
 * Truths: the ramp limits of the parameter table (1 m/s^2 at the rim =
 * 13.12 rad/s^2 with r = 0.0762 m; the stop ramp 1.5 m/s^2), the command
 * timeout (100 ms), the budgets of agv/node.h, docs/canopen.md.
 */
#include "support/test_support.h"

#include <errno.h>
#include <string.h>

#include "agv/can_protocol.h"
#include "agv/node.h"
#include "agv/param_store.h"
#include "agv/params.h"

#define NODE 1u
#define BASE 0x20u
#define TICK_S 1e-3
#define R_M 0.0762
#define ACCEL_RAD_S2 (1.0 / R_M)
#define STOP_RAD_S2 (1.5 / R_M)

typedef struct {
    agv_node_t node;
    agv_node_input_t in;
    agv_node_output_t out;
    agv_can_frame_t rx[32];
    uint8_t rx_n;
    double enc[AGV_WHEEL_COUNT];
    double rad_per_count;
    uint8_t ctr_mode, ctr_twist;
    agv_can_frame_t log[512]; /* frames sent since clear() */
    unsigned log_n;
    unsigned v1_max, co_max;  /* most frames of each protocol in one tick */
    bool saved;
    uint8_t image[AGV_PARAM_STORE_CAPACITY];
    int image_len;
    const uint8_t *stored; /* offered when the node asks for the stored image */
    unsigned v1_count[0x20];
} fx_t;

static fx_t g;

static void step(void)
{
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        /* Driven wheels follow the reference; coasting ones stand still. */
        const double w =
            (double)(g.node.state == AGV_CAN_STATE_ENABLED ? g.node.last.wheel_ref_rad_s[k] : 0.0f);
        g.enc[k] += w * TICK_S / g.rad_per_count;
        g.in.encoder_counts[k] = (uint32_t)((uint64_t)(int64_t)floor(g.enc[k]) & 0xFFFFu);
    }
    g.in.rx = g.rx;
    g.in.rx_count = g.rx_n;
    agv_node_step(&g.node, &g.in, &g.out);
    g.rx_n = 0;
    assert_true(g.out.tx_count <= AGV_NODE_TX_MAX);
    unsigned v1 = 0;
    unsigned co = 0;
    for (uint8_t k = 0; k < g.out.tx_count; k++) {
        const bool is_v1 = agv_can_parse_id(g.out.tx[k].id, NULL, NULL) == 0;
        v1 += is_v1;
        co += !is_v1;
        /* v1 first, then CANopen: the order of the two budgets */
        if (is_v1) {
            assert_int_equal(co, 0);
        }
        if (g.log_n < sizeof g.log / sizeof g.log[0]) {
            g.log[g.log_n++] = g.out.tx[k];
        }
    }
    assert_true(v1 <= AGV_NODE_TX_V1_MAX && co <= AGV_NODE_TX_CO_MAX);
    g.v1_max = v1 > g.v1_max ? v1 : g.v1_max;
    g.co_max = co > g.co_max ? co : g.co_max;
    if (g.out.save_params) {
        g.image_len = agv_node_store_encode(&g.node, 1u, g.image, sizeof g.image);
        g.saved = true;
        agv_node_storage_done(&g.node, g.image_len > 0 ? 0 : -ENOSPC);
    }
    if (g.out.load_stored) {
        agv_node_load_stored(&g.node, g.stored, g.stored != NULL ? sizeof g.image : 0u);
    }
    for (uint8_t k = 0; k < g.out.tx_count; k++) {
        agv_msg_code_t code;
        if (agv_can_parse_id(g.out.tx[k].id, NULL, &code) == 0 && (unsigned)code < 0x20u) {
            g.v1_count[code]++;
        }
    }
}

static void steps(unsigned n)
{
    for (unsigned k = 0; k < n; k++) {
        step();
    }
}

static void clear(void) { g.log_n = 0; }

static const agv_can_frame_t *last(uint16_t id)
{
    for (unsigned k = g.log_n; k-- > 0;) {
        if (g.log[k].id == id) {
            return &g.log[k];
        }
    }
    return NULL;
}

static void queue(uint16_t id, uint8_t dlc, const uint8_t *d)
{
    assert_true(g.rx_n < 32);
    agv_can_frame_t *f = &g.rx[g.rx_n++];
    memset(f, 0, sizeof *f);
    f->id = id;
    f->dlc = dlc;
    if (dlc > 0u) {
        memcpy(f->data, d, dlc);
    }
}

static void init_with(const agv_params_t *p)
{
    memset(&g, 0, sizeof g);
    agv_node_init(&g.node, p, true, AGV_PRESET_DEFAULT, 0u, 0);
    g.in.supply_v = 24.0f;
    g.rad_per_count = 2.0 * M_PI / ((double)p->enc_counts_per_rev * (double)p->gear_ratio);
    steps(3); /* boot, CANopen's power-on reset (no stored image), boot-ups */
}

/* On a plain vector ramp (test_support.h), as the node tests: the
 * reference generator is tested on its own (test_reference.c). */
static void init(void)
{
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    test_pin_plain_ramp(&p);
    init_with(&p);
}

/* ---- a CANopen master --------------------------------------------------------- */

static uint32_t sdo(uint8_t node, uint8_t cmd, uint16_t index, uint8_t sub, uint32_t value,
                    uint32_t *read)
{
    const uint8_t d[8] = {cmd, (uint8_t)index, (uint8_t)(index >> 8), sub, (uint8_t)value,
                          (uint8_t)(value >> 8), (uint8_t)(value >> 16), (uint8_t)(value >> 24)};
    clear();
    queue(0x600u + node, 8, d);
    step();
    const agv_can_frame_t *r = last(0x580u + node);
    for (unsigned k = 0; k < 5 && r == NULL; k++) { /* a store answers when done */
        step();
        r = last(0x580u + node);
    }
    assert_non_null(r);
    const uint32_t v = (uint32_t)r->data[4] | (uint32_t)r->data[5] << 8 |
                       (uint32_t)r->data[6] << 16 | (uint32_t)r->data[7] << 24;
    if (r->data[0] == 0x80) {
        return v;
    }
    if (read != NULL) {
        *read = v;
    }
    return 0;
}

static void write_ok(uint8_t node, uint16_t index, uint8_t sub, uint32_t value, uint8_t size)
{
    static const uint8_t cmd[5] = {0, 0x2F, 0x2B, 0x27, 0x23};
    assert_int_equal(sdo(node, cmd[size], index, sub, value, NULL), 0);
}

static uint32_t read_ok(uint8_t node, uint16_t index, uint8_t sub)
{
    uint32_t v = 0;
    assert_int_equal(sdo(node, 0x40, index, sub, 0, &v), 0);
    return v;
}

static void nmt(uint8_t cs)
{
    const uint8_t d[2] = {cs, 0};
    queue(0x000, 2, d);
    step();
}

static void rpdo(uint8_t wheel, uint16_t controlword, int32_t target)
{
    const uint32_t t = (uint32_t)target;
    const uint8_t d[6] = {(uint8_t)controlword, (uint8_t)(controlword >> 8), (uint8_t)t,
                          (uint8_t)(t >> 8), (uint8_t)(t >> 16), (uint8_t)(t >> 24)};
    queue((uint16_t)(0x200u + BASE + wheel), 6, d);
}

static void sync_frame(void) { queue(0x080, 0, NULL); }

/* One cycle of a master on SYNC: four RPDOs, then SYNC, every period_ms. */
static void cycle(uint16_t cw, const int32_t target[4], unsigned period_ms)
{
    for (uint8_t w = 1; w <= 4; w++) {
        rpdo(w, cw, target[w - 1]);
    }
    sync_frame();
    steps(period_ms);
}

static void enable_all_by_pdo(void)
{
    const int32_t zero[4] = {0, 0, 0, 0};
    nmt(0x01);
    cycle(0x0006, zero, 10);
    cycle(0x0007, zero, 10);
    cycle(0x000F, zero, 10);
}

static agv_can_frame_t twist_v1(float vx)
{
    const agv_msg_twist_cmd_t m = {.vx_m_s = vx, .counter = g.ctr_twist++};
    agv_can_frame_t f;
    assert_true(agv_encode_twist_cmd(&m, NODE, &f) >= 0);
    return f;
}

static agv_can_frame_t mode_v1(agv_can_mode_t mode)
{
    const agv_msg_mode_cmd_t m = {.mode = mode, .counter = g.ctr_mode++};
    agv_can_frame_t f;
    assert_true(agv_encode_mode_cmd(&m, NODE, &f) >= 0);
    return f;
}

/* ---- tests ------------------------------------------------------------------------ */

static void test_pdo_on_sync_drives_the_wheels(void **state)
{
    (void)state;
    init();
    enable_all_by_pdo();
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    assert_int_equal(g.node.enabled_by, AGV_CO_OWNER_DRIVES);
    /* 2 rad/s on W1, -1 on W2, 0.5 on W3, 3 on W4, every 10 ms. */
    const int32_t target[4] = {2000, -1000, 500, 3000};
    for (unsigned k = 0; k < 40; k++) {
        cycle(0x000F, target, 10);
    }
    for (int i = 0; i < 4; i++) {
        assert_near(g.node.last.wheel_ref_rad_s[i], target[i] * 1e-3, 1e-4);
    }
    /* The ramp: the largest change (3 rad/s) at 13.12 rad/s^2 takes 229 ms;
     * the ratios of the change are kept. */
    assert_false(g.node.intake.timed_out);
    /* TPDO1 of W4: statusword (operation enabled) and velocity actual. */
    clear();
    cycle(0x000F, target, 2);
    const agv_can_frame_t *t = last(0x180 + BASE + 4);
    assert_non_null(t);
    assert_int_equal(t->data[0] & 0x6F, 0x27);
    const int32_t v = (int32_t)((uint32_t)t->data[2] | (uint32_t)t->data[3] << 8 |
                                (uint32_t)t->data[4] << 16 | (uint32_t)t->data[5] << 24);
    assert_true(v > 2900 && v < 3100);
}

static void test_all_wheels_take_the_same_sync(void **state)
{
    (void)state;
    init();
    enable_all_by_pdo();
    /* Targets arrive one tick apart; nothing moves until the SYNC. */
    const int32_t target[4] = {1000, 1000, 1000, 1000};
    for (uint8_t w = 1; w <= 4; w++) {
        rpdo(w, 0x000F, target[w - 1]);
        step();
    }
    for (int i = 0; i < 4; i++) {
        assert_near(g.node.last.wheel_ref_rad_s[i], 0.0, 1e-9);
    }
    sync_frame();
    step();
    const float w0 = g.node.last.wheel_ref_rad_s[0];
    assert_true(w0 > 0.0f);
    for (int i = 1; i < 4; i++) {
        assert_true(g.node.last.wheel_ref_rad_s[i] == w0);
    }
}

static void test_watchdog_stops_a_silent_master(void **state)
{
    (void)state;
    init();
    enable_all_by_pdo();
    const int32_t target[4] = {2000, 2000, 2000, 2000};
    for (unsigned k = 0; k < 30; k++) {
        cycle(0x000F, target, 10);
    }
    assert_near(g.node.last.wheel_ref_rad_s[0], 2.0, 1e-4);
    /* The master stops sending: 100 ms after the last fresh command the
     * stop ramp (19.7 rad/s^2) brings 2 rad/s to 0 in about 102 ms. */
    steps(90);
    assert_near(g.node.last.wheel_ref_rad_s[0], 2.0, 1e-4);
    steps(15);
    assert_true(g.node.intake.timed_out);
    assert_true(g.node.last.wheel_ref_rad_s[0] < 2.0f);
    steps(110);
    assert_near(g.node.last.wheel_ref_rad_s[0], 0.0, 1e-6);
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    /* A fresh cycle resumes. */
    for (unsigned k = 0; k < 30; k++) {
        cycle(0x000F, target, 10);
    }
    assert_near(g.node.last.wheel_ref_rad_s[0], 2.0, 1e-4);
    /* Controlword-only writes are not motion commands: they do not keep
     * the base alive. */
    for (unsigned k = 0; k < 30; k++) {
        write_ok(BASE + 1, 0x6040, 0, 0x000F, 2);
        steps(9);
    }
    assert_true(g.node.intake.timed_out);
}

static void test_v1_and_canopen_refuse_each_other(void **state)
{
    (void)state;
    init();
    enable_all_by_pdo();
    /* CANopen owns: v1 motion refused (counted), v1 disable still works. */
    const uint32_t before = g.node.intake.rejects.state;
    agv_can_frame_t f = twist_v1(0.3f);
    queue(f.id, f.dlc, f.data);
    step();
    assert_int_equal(g.node.intake.rejects.state, before + 1u);
    f = mode_v1(AGV_CAN_MODE_DISABLE);
    queue(f.id, f.dlc, f.data);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    /* The drives were taken out of operation enabled (local control). */
    assert_int_equal(read_ok(BASE + 1, 0x6041, 0) & 0x4F, 0x40);
    /* v1 owns: a drive's enable operation is refused. */
    f = mode_v1(AGV_CAN_MODE_ENABLE);
    queue(f.id, f.dlc, f.data);
    step();
    assert_int_equal(g.node.enabled_by, AGV_CO_OWNER_V1);
    write_ok(BASE + 1, 0x6040, 0, 0x0006, 2);
    write_ok(BASE + 1, 0x6040, 0, 0x000F, 2);
    const uint32_t sw = read_ok(BASE + 1, 0x6041, 0);
    assert_int_equal(sw & 0x6F, 0x23); /* switched on */
    assert_true((sw & 0x0080) != 0);   /* warning */
    assert_int_equal(read_ok(BASE, 0x2005, 5), AGV_CO_OWNER_V1);
    /* Saving is refused while the motors run. */
    assert_int_equal(sdo(BASE, 0x23, 0x1010, 1, 0x65766173u, NULL), 0x08000022u);
}

static void test_vehicle_twist_through_the_intake(void **state)
{
    (void)state;
    init();
    enable_all_by_pdo();
    /* RPDO1 of the vehicle node: vx 0.3 m/s, body frame, every 10 ms. */
    for (unsigned k = 0; k < 50; k++) {
        const uint8_t d[7] = {0x2C, 0x01, 0, 0, 0, 0, 0};
        queue(0x200 + BASE, 7, d);
        steps(10);
    }
    assert_int_equal(g.node.intake.kind, AGV_CMD_TWIST_BODY);
    assert_near(g.node.last.twist_ref.vx_m_s, 0.3, 1e-4);
    assert_int_equal(read_ok(BASE, 0x2005, 5), AGV_CO_OWNER_VEHICLE);
    /* 0x2002 sub1: the measured vx in mm/s. */
    const int16_t vx = (int16_t)read_ok(BASE, 0x2002, 1);
    assert_true(vx > 290 && vx < 310);
}

static void test_quick_stop_and_heartbeat_loss(void **state)
{
    (void)state;
    init();
    enable_all_by_pdo();
    const int32_t target[4] = {2000, 2000, 2000, 2000};
    for (unsigned k = 0; k < 30; k++) {
        cycle(0x000F, target, 10);
    }
    /* Quick stop on W2: the whole base ramps down (stop ramp), then the
     * drive is switch on disabled and the node gives the base up. */
    rpdo(2, 0x000B, 2000);
    sync_frame();
    step();
    assert_true(g.node.intake.stop_requested);
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    steps(60);
    assert_true(g.node.last.wheel_ref_rad_s[0] < 2.0f - (float)(0.05 * STOP_RAD_S2));
    /* At rest after about 102 ms (reference 0, wheels below 0.05 rad/s). */
    steps(100);
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    assert_near(g.node.last.wheel_ref_rad_s[0], 0.0, 1e-3);
    assert_int_equal(read_ok(BASE + 2, 0x6041, 0) & 0x4F, 0x40);
    /* Heartbeat loss with the default 0x6007 = 1: fault, EMCY 0x8130. */
    for (uint8_t w = 1; w <= 4; w++) {
        write_ok(BASE + w, 0x1016, 1, 0x00010000u | 100u, 4);
    }
    const uint8_t hb[1] = {0x05};
    queue(0x701, 1, hb);
    enable_all_by_pdo();
    for (unsigned k = 0; k < 30; k++) {
        queue(0x701, 1, hb);
        cycle(0x000F, target, 10);
    }
    assert_near(g.node.last.wheel_ref_rad_s[0], 2.0, 1e-4);
    clear();
    for (unsigned k = 0; k < 20; k++) {
        cycle(0x000F, target, 10); /* PDOs still come, the heartbeat does not */
    }
    const agv_can_frame_t *e = last(0x080 + BASE + 1);
    assert_non_null(e);
    assert_int_equal(e->data[0] | e->data[1] << 8, 0x8130);
    steps(200);
    assert_near(g.node.last.wheel_ref_rad_s[0], 0.0, 1e-3);
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    assert_int_equal(read_ok(BASE + 1, 0x6041, 0) & 0x4F, 0x08); /* fault */
    assert_int_equal(read_ok(BASE + 1, 0x603F, 0), 0x8130);
}

static void test_device_fault_reaches_every_drive(void **state)
{
    (void)state;
    init();
    enable_all_by_pdo();
    clear();
    g.in.estop_input = true;
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_false(g.out.drive);
    step();
    for (uint8_t w = 1; w <= 4; w++) {
        const agv_can_frame_t *e = last((uint16_t)(0x080 + BASE + w));
        assert_non_null(e);
        assert_int_equal(e->data[0] | e->data[1] << 8, 0x9000);
    }
    assert_int_equal(read_ok(BASE + 3, 0x603F, 0), 0x9000);
    assert_int_equal(read_ok(BASE, 0x2005, 2), AGV_FAULT_ESTOP_INPUT);
    /* Released, then a drive's fault reset clears the node's latch. */
    g.in.estop_input = false;
    step();
    write_ok(BASE + 1, 0x6040, 0, 0x0080, 2);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    assert_int_equal(read_ok(BASE + 1, 0x6041, 0) & 0x4F, 0x40);
    assert_int_equal(read_ok(BASE + 2, 0x6041, 0) & 0x4F, 0x08); /* its own reset */
}

static void test_store_and_restore(void **state)
{
    (void)state;
    init();
    write_ok(BASE + 1, 0x1017, 0, 250, 2);
    write_ok(BASE + 2, 0x6083, 0, 4000, 4);
    write_ok(BASE + 1, 0x1A01, 0, 0, 1);
    write_ok(BASE + 1, 0x1A01, 1, 0x60410010, 4);
    write_ok(BASE + 1, 0x1A01, 0, 1, 1);
    write_ok(BASE + 1, 0x1801, 1, 0x00000280u + BASE + 1, 4);
    assert_int_equal(sdo(BASE + 1, 0x23, 0x1010, 1, 0x65766173u, NULL), 0);
    assert_true(g.saved);
    assert_true(g.image_len > (int)agv_param_store_size());
    /* A new node from the image: the objects come back. */
    uint8_t image[AGV_PARAM_STORE_CAPACITY];
    memcpy(image, g.image, sizeof image);
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    assert_int_equal(agv_param_store_decode(image, sizeof image, &p, NULL, NULL), 0);
    memset(&g.node, 0, sizeof g.node);
    agv_node_init(&g.node, &p, true, AGV_PRESET_DEFAULT, 0u, 0);
    g.stored = image;
    step();
    assert_true(g.out.load_stored);
    steps(2);
    assert_int_equal(read_ok(BASE + 1, 0x1017, 0), 250);
    assert_int_equal(read_ok(BASE + 2, 0x6083, 0), 4000);
    assert_int_equal(read_ok(BASE + 1, 0x1A01, 1), 0x60410010);
    assert_int_equal(read_ok(BASE + 1, 0x1801, 1), 0x40000280u + BASE + 1);
    assert_int_equal(read_ok(BASE + 3, 0x6083, 0), 0);
    /* 0x1011 "load": the next image has no CANopen objects; the running
     * values stay until a reset. */
    g.saved = false;
    assert_int_equal(sdo(BASE, 0x23, 0x1011, 1, 0x64616F6Cu, NULL), 0);
    assert_true(g.saved);
    assert_int_equal(g.image_len, (int)agv_param_store_size());
    assert_int_equal(read_ok(BASE + 1, 0x1017, 0), 250);
    memcpy(image, g.image, sizeof image); /* what 0x1011 stored */
    nmt(0x81); /* reset node, all: the defaults */
    steps(2);
    assert_int_equal(read_ok(BASE + 1, 0x1017, 0), 1000);
    assert_int_equal(read_ok(BASE + 2, 0x6083, 0), 0);
}

static void test_budgets_keep_v1_telemetry(void **state)
{
    (void)state;
    init();
    nmt(0x01);
    /* A SYNC every tick: 8 TPDOs per tick, plus SDO traffic. */
    clear();
    memset(g.v1_count, 0, sizeof g.v1_count);
    for (unsigned k = 0; k < 1000; k++) {
        sync_frame();
        if (k % 3 == 0) {
            const uint8_t d[8] = {0x40, 0x41, 0x60, 0, 0, 0, 0, 0};
            queue(0x600 + BASE + 1 + (k % 4), 8, d);
        }
        step();
    }
    /* Protocol v1's telemetry at its configured rates, nothing dropped. */
    assert_int_equal(g.v1_count[AGV_MSG_HEARTBEAT], 10);
    assert_int_equal(g.v1_count[AGV_MSG_WHEEL_SPEED], 100);
    assert_int_equal(g.v1_count[AGV_MSG_ODOM_POSE], 100);
    assert_int_equal(g.v1_count[AGV_MSG_DIAG], 10);
    assert_int_equal(g.node.tlm.tx_dropped, 0);
    assert_true(g.co_max == AGV_NODE_TX_CO_MAX);
    assert_true(g.v1_max <= AGV_NODE_TX_V1_MAX);
    print_message("budgets: at most %u v1 + %u CANopen frames per tick, %u deferred ticks\n",
                  g.v1_max, g.co_max, (unsigned)g.node.co.rejects.tx_deferred);
}

static void test_canopen_off(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    p.canopen_enable = 0.0f;
    init_with(&p);
    clear();
    steps(2000);
    for (unsigned k = 0; k < g.log_n; k++) {
        assert_int_equal(agv_can_parse_id(g.log[k].id, NULL, NULL), 0);
    }
    uint16_t match[AGV_NODE_FILTERS_MAX];
    uint16_t mask[AGV_NODE_FILTERS_MAX];
    assert_int_equal(agv_node_can_filters(&p, match, mask, AGV_NODE_FILTERS_MAX), 1);
    p.canopen_enable = 1.0f;
    const size_t n = agv_node_can_filters(&p, match, mask, AGV_NODE_FILTERS_MAX);
    assert_int_equal(n, 1 + AGV_CO_FILTERS_MAX);
    /* Every id the stack takes passes a filter; protocol v1's of another
     * node and other CANopen nodes' SDO do not. */
    const uint16_t pass[] = {0x000, 0x080, 0x620, 0x624, 0x220, 0x524, 0x701, 0x77F, 0x071};
    const uint16_t block[] = {0x625, 0x61F, 0x225, 0x072, 0x100, 0x1A5};
    for (size_t i = 0; i < sizeof pass / sizeof pass[0]; i++) {
        bool ok = false;
        for (size_t k = 0; k < n; k++) {
            ok = ok || (pass[i] & mask[k]) == (match[k] & mask[k]);
        }
        assert_true(ok);
    }
    for (size_t i = 0; i < sizeof block / sizeof block[0]; i++) {
        for (size_t k = 0; k < n; k++) {
            assert_false((block[i] & mask[k]) == (match[k] & mask[k]));
        }
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_pdo_on_sync_drives_the_wheels),
        cmocka_unit_test(test_all_wheels_take_the_same_sync),
        cmocka_unit_test(test_watchdog_stops_a_silent_master),
        cmocka_unit_test(test_v1_and_canopen_refuse_each_other),
        cmocka_unit_test(test_vehicle_twist_through_the_intake),
        cmocka_unit_test(test_quick_stop_and_heartbeat_loss),
        cmocka_unit_test(test_device_fault_reaches_every_drive),
        cmocka_unit_test(test_store_and_restore),
        cmocka_unit_test(test_budgets_keep_v1_telemetry),
        cmocka_unit_test(test_canopen_off),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
