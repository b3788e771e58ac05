/*
 * Unit tests for the CAN node (src/node.c), driven through agv_node_step()
 * with synthetic inputs, the way the application layer drives it.
 *
 * Frames are built with the codec (agv_encode_*) the way a host builds them:
 * an alive counter that increments per message type and the E2E CRC; the
 * node's replies are decoded with the codec. Inputs default to a healthy
 * base at standstill: supply 24 V, currents 0, encoder counts constant,
 * bus error-active. Where wheel motion is needed (so that the stall
 * supervision does not mistake a commanded but frozen base for a locked
 * rotor), an ideal plant moves the encoder counts at exactly the node's
 * wheel reference of the previous tick.
 *
 * Truth: the protocol spec (docs/can-protocol.md, briefs), the header
 * comments of node.h, counts of frames against the configured periods, and
 * the parameter table's own defaults.
 */
#include "support/test_support.h"

#include <errno.h>
#include <string.h>

#include "agv/can_protocol.h"
#include "agv/node.h"
#include "agv/params.h"

#define NODE 1u
#define OTHER_NODE 2u
#define TICK_S 1e-3

#define P_E2E_ENABLE 0x0703u
#define P_E2E_WINDOW 0x0704u
#define P_TIMEOUT_MS 0x0705u
#define P_TIMEOUT_LATCHES 0x0706u
#define P_KP 0x0401u
#define P_WHEEL_RADIUS 0x0101u
#define P_CONTROL_PERIOD 0x0409u

/* ---- fixture ---------------------------------------------------------------- */

typedef struct {
    agv_node_t node;
    agv_node_input_t in;
    agv_node_output_t out;
    agv_can_frame_t rx[32];
    uint8_t rx_n;
    /* host side alive counters */
    uint8_t ctr_mode, ctr_twist, ctr_wheel;
    /* ideal plant: encoder counts follow the wheel reference */
    bool ideal_plant;
    double enc_pos[AGV_WHEEL_COUNT];
    double rad_per_count;
    /* from the last step */
    bool hb_valid;
    agv_msg_heartbeat_t hb; /* last HEARTBEAT seen (any step) */
    unsigned hb_count;
    unsigned rsp_in_step;
    agv_msg_param_t rsp; /* last PARAM_RSP seen */
    unsigned steps;
} fx_t;

static fx_t g;

static void fx_start(const agv_params_t *p, bool from_storage, uint16_t boot_warnings,
                     int can_rc)
{
    memset(&g, 0, sizeof g);
    agv_node_init(&g.node, p, from_storage, AGV_PRESET_DEFAULT, boot_warnings, can_rc);
    g.in.supply_v = 24.0f;
    g.rad_per_count = 2.0 * M_PI / ((double)p->enc_counts_per_rev * (double)p->gear_ratio);
}

/* The node's rules on a plain vector ramp (test_support.h); the reference
 * generator between command and speed loops is tested in test_reference.c
 * and test_control.c. */
static void fx_init_with(const agv_params_t *p, bool from_storage, uint16_t boot_warnings,
                         int can_rc)
{
    agv_params_t pinned = *p;
    test_pin_plain_ramp(&pinned);
    fx_start(&pinned, from_storage, boot_warnings, can_rc);
}

static void fx_init(void)
{
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    fx_init_with(&p, true, 0u, 0);
}

static void queue(agv_can_frame_t f)
{
    assert_true(g.rx_n < sizeof g.rx / sizeof g.rx[0]);
    g.rx[g.rx_n++] = f;
}

static void step(void)
{
    if (g.ideal_plant) {
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            g.enc_pos[k] += (double)g.node.last.wheel_ref_rad_s[k] * TICK_S / g.rad_per_count;
            g.in.encoder_counts[k] = (uint32_t)((uint64_t)(int64_t)floor(g.enc_pos[k]) & 0xFFFFu);
        }
    }
    g.in.rx = g.rx;
    g.in.rx_count = g.rx_n;
    agv_node_step(&g.node, &g.in, &g.out);
    g.rx_n = 0;
    g.steps++;
    assert_true(g.out.tx_count <= AGV_NODE_TX_MAX);
    /* Outputs never drive unless ENABLED. */
    if (g.node.state != AGV_CAN_STATE_ENABLED) {
        assert_false(g.out.drive);
        for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
            assert_true(g.out.duty[k] == 0.0f);
        }
    } else {
        assert_true(g.out.drive);
    }
    g.rsp_in_step = 0;
    for (uint8_t k = 0; k < g.out.tx_count; k++) {
        const agv_can_frame_t *f = &g.out.tx[k];
        uint8_t node = 0xFF;
        agv_msg_code_t code;
        if (agv_can_parse_id(f->id, &node, &code) != 0) {
            continue; /* CANopen's frames: tests/unit/test_canopen_node.c */
        }
        assert_int_equal(node, NODE);
        if (code == AGV_MSG_HEARTBEAT) {
            assert_int_equal(agv_decode_heartbeat(f, &g.hb), 0);
            g.hb_valid = true;
            g.hb_count++;
        } else if (code == AGV_MSG_PARAM_RSP) {
            assert_int_equal(agv_decode_param_rsp(f, &g.rsp), 0);
            g.rsp_in_step++;
        }
    }
}

static void steps(unsigned n)
{
    for (unsigned k = 0; k < n; k++) {
        step();
    }
}

/* Steps until the next HEARTBEAT (at most one period plus one). */
static const agv_msg_heartbeat_t *next_heartbeat(void)
{
    const unsigned before = g.hb_count;
    for (unsigned k = 0; k < 1100u && g.hb_count == before; k++) {
        step();
    }
    assert_true(g.hb_count > before);
    return &g.hb;
}

/* ---- host-side frame builders -------------------------------------------------- */

static agv_can_frame_t mode_frame_c(agv_can_mode_t mode, uint8_t counter)
{
    const agv_msg_mode_cmd_t m = {.mode = mode, .counter = counter};
    agv_can_frame_t f;
    assert_true(agv_encode_mode_cmd(&m, NODE, &f) >= 0);
    return f;
}

static agv_can_frame_t mode_frame(agv_can_mode_t mode) { return mode_frame_c(mode, g.ctr_mode++); }

static agv_can_frame_t twist_frame_c(float vx, float vy, float wz, bool world, uint8_t counter)
{
    const agv_msg_twist_cmd_t m = {.vx_m_s = vx, .vy_m_s = vy, .wz_rad_s = wz,
                                   .counter = counter, .world_frame = world};
    agv_can_frame_t f;
    assert_true(agv_encode_twist_cmd(&m, NODE, &f) >= 0);
    return f;
}

static agv_can_frame_t twist_frame(float vx, float vy, float wz)
{
    return twist_frame_c(vx, vy, wz, false, g.ctr_twist++);
}

static agv_can_frame_t wheel_frame(const float w[AGV_WHEEL_COUNT])
{
    agv_msg_wheel_cmd_t m = {.counter = g.ctr_wheel++};
    memcpy(m.w_rad_s, w, sizeof m.w_rad_s);
    agv_can_frame_t f;
    assert_true(agv_encode_wheel_cmd(&m, NODE, &f) >= 0);
    return f;
}

static agv_can_frame_t param_frame(unsigned op, uint16_t id, float value)
{
    const agv_msg_param_t m = {.op = (agv_can_param_op_t)op, .param = id, .value = value};
    agv_can_frame_t f;
    assert_true(agv_encode_param_req(&m, NODE, &f) >= 0);
    return f;
}

/* Sends one PARAM_REQ and returns the reply of that step. */
static agv_msg_param_t param_call(unsigned op, uint16_t id, float value)
{
    queue(param_frame(op, id, value));
    step();
    assert_int_equal(g.rsp_in_step, 1);
    assert_int_equal(g.rsp.op, op);
    assert_int_equal(g.rsp.param, id);
    return g.rsp;
}

static void enable(void)
{
    queue(mode_frame(AGV_CAN_MODE_ENABLE));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
}

static uint32_t float_bits(float v)
{
    uint32_t b;
    memcpy(&b, &v, sizeof b);
    return b;
}

static bool twist_ref_is_zero(void)
{
    return g.node.last.twist_ref.vx_m_s == 0.0f && g.node.last.twist_ref.vy_m_s == 0.0f &&
           g.node.last.twist_ref.wz_rad_s == 0.0f;
}

/* ---- state machine ------------------------------------------------------------------ */

static void test_boot_to_idle(void **state)
{
    (void)state;
    fx_init();
    assert_int_equal(g.node.state, AGV_CAN_STATE_BOOT);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    assert_true(g.out.state_changed);
    assert_int_equal(g.node.faults, 0);
    step();
    assert_false(g.out.state_changed);
    const agv_msg_heartbeat_t *hb = next_heartbeat();
    assert_int_equal(hb->state, AGV_CAN_STATE_IDLE);
    assert_int_equal(hb->faults, 0);
    assert_int_equal(hb->protocol_version, AGV_CAN_PROTOCOL_VERSION);
    assert_int_equal(hb->warnings & AGV_WARN_NV_DEFAULTS, 0);
}

static void test_boot_warnings_reported(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    fx_init_with(&p, false, AGV_WARN_CLOCK_FALLBACK | AGV_WARN_RESET_CAUSE, 0);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE); /* warnings do not stop it */
    const agv_msg_heartbeat_t *hb = next_heartbeat();
    assert_true((hb->warnings & AGV_WARN_NV_DEFAULTS) != 0u);
    assert_true((hb->warnings & AGV_WARN_CLOCK_FALLBACK) != 0u);
    assert_true((hb->warnings & AGV_WARN_RESET_CAUSE) != 0u);
}

static void test_can_init_fault_is_persistent(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    fx_init_with(&p, true, 0u, -ETIMEDOUT);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_true((g.node.faults & AGV_FAULT_CAN_INIT) != 0u);
    for (int k = 0; k < 300; k++) {
        if (k % 10 == 0) {
            queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
            queue(mode_frame(AGV_CAN_MODE_ENABLE));
            queue(twist_frame(0.3f, 0.0f, 0.0f));
        }
        step(); /* step() asserts no drive outside ENABLED */
        assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
        assert_true((g.node.faults & AGV_FAULT_CAN_INIT) != 0u);
    }
    assert_true(g.node.intake.rejects.state >= 30u); /* enable and twist refused */
    const agv_msg_heartbeat_t *hb = next_heartbeat();
    assert_int_equal(hb->state, AGV_CAN_STATE_FAULT);
    assert_true((hb->faults & AGV_FAULT_CAN_INIT) != 0u);
}

static void test_config_fault(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    p.wheel_radius_m = NAN; /* a corrupt set reaching init */
    fx_init_with(&p, true, 0u, 0);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_true((g.node.faults & AGV_FAULT_CONFIG) != 0u);
    /* The factory preset runs instead (telemetry stays meaningful). */
    assert_true(agv_node_params(&g.node)->wheel_radius_m == 0.0762f);
    queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    queue(mode_frame(AGV_CAN_MODE_ENABLE));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
}

static void test_mode_transitions(void **state)
{
    (void)state;
    fx_init();
    step();
    enable();
    assert_true(g.out.drive);
    assert_true(g.out.state_changed);
    /* enable while enabled: stays */
    queue(mode_frame(AGV_CAN_MODE_ENABLE));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    queue(mode_frame(AGV_CAN_MODE_DISABLE));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    assert_false(g.out.drive);
    enable();
    /* estop */
    queue(mode_frame(AGV_CAN_MODE_ESTOP));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_false(g.out.drive);
    assert_true((g.node.faults & AGV_FAULT_ESTOP_CMD) != 0u);
    const agv_msg_heartbeat_t *hb = next_heartbeat();
    assert_int_equal(hb->state, AGV_CAN_STATE_FAULT);
    assert_true((hb->faults & AGV_FAULT_ESTOP_CMD) != 0u);
    /* motion and enable refused in FAULT */
    const uint32_t rs = g.node.intake.rejects.state;
    queue(twist_frame(0.3f, 0.0f, 0.0f));
    step();
    assert_int_equal(g.node.intake.rejects.state, rs + 1u);
    const float w[AGV_WHEEL_COUNT] = {1.0f, 1.0f, -1.0f, -1.0f};
    queue(wheel_frame(w));
    step();
    assert_int_equal(g.node.intake.rejects.state, rs + 2u);
    queue(mode_frame(AGV_CAN_MODE_ENABLE));
    step();
    assert_int_equal(g.node.intake.rejects.state, rs + 3u);
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    /* disable in FAULT changes nothing */
    queue(mode_frame(AGV_CAN_MODE_DISABLE));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    /* clear -> IDLE (not ENABLED) */
    queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    assert_int_equal(g.node.faults, 0);
    hb = next_heartbeat();
    assert_int_equal(hb->state, AGV_CAN_STATE_IDLE);
    assert_int_equal(hb->faults, 0);
    /* estop from IDLE as well */
    queue(mode_frame(AGV_CAN_MODE_ESTOP));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
}

static void test_estop_input(void **state)
{
    (void)state;
    fx_init();
    step();
    enable();
    g.in.estop_input = true;
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_true((g.node.faults & AGV_FAULT_ESTOP_INPUT) != 0u);
    for (int k = 0; k < 5; k++) {
        queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
        step();
        assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT); /* still asserted */
        assert_true((g.node.faults & AGV_FAULT_ESTOP_INPUT) != 0u);
    }
    g.in.estop_input = false;
    steps(10);
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT); /* latched until cleared */
    queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    assert_int_equal(g.node.faults, 0);
}

/* ---- E2E ------------------------------------------------------------------------------ */

static void test_e2e_bad_crc(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    enable();
    queue(twist_frame(0.3f, 0.0f, 0.0f));
    step();
    assert_int_equal(g.node.intake.kind, AGV_CMD_TWIST_BODY);
    /* Corrupted frames every 10 ms: CRC byte wrong, or a payload bit
     * flipped under the original CRC. Counted, not acted on, and they do not
     * feed the watchdog. */
    unsigned sent = 0;
    for (unsigned k = 1; k <= 150; k++) {
        if (k % 10 == 0) {
            agv_can_frame_t f = twist_frame(0.9f, 0.0f, 0.0f);
            if ((k / 10) % 2 == 0) {
                f.data[7] ^= 0x5Au;
            } else {
                f.data[0] ^= 0x01u;
            }
            queue(f);
            sent++;
        }
        step();
        /* Never the corrupted 0.9: the valid 0.3 until the timeout, then
         * nothing (a timed-out command is forgotten). */
        assert_near(g.node.intake.twist.vx_m_s, g.node.intake.timed_out ? 0.0 : 0.3, 1e-7);
        if (k < 100) {
            assert_false(g.node.intake.timed_out);
        }
    }
    assert_int_equal(g.node.intake.rejects.crc, sent);
    assert_true(g.node.intake.timed_out);
    assert_int_equal(g.node.sup.cmd_timeouts, 1);
    const agv_msg_heartbeat_t *hb = next_heartbeat();
    assert_true((hb->warnings & AGV_WARN_CMD_TIMEOUT) != 0u);
    assert_true((hb->warnings & AGV_WARN_CMD_REJECTED) != 0u);
    /* A corrupted estop is not acted on either. */
    agv_can_frame_t f = mode_frame(AGV_CAN_MODE_ESTOP);
    f.data[2] ^= 0x01u;
    queue(f);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    assert_int_equal(g.node.intake.rejects.crc, sent + 1u);
    /* The E2E counter also appears in BUS_STATUS (rej_crc). */
    bool seen = false;
    for (unsigned k = 0; k < 200u && !seen; k++) {
        step();
        for (uint8_t j = 0; j < g.out.tx_count; j++) {
            agv_msg_bus_status_t bs;
            if (agv_decode_bus_status(&g.out.tx[j], &bs) == 0) {
                assert_int_equal(bs.rej_crc, sent + 1u);
                seen = true;
            }
        }
    }
    assert_true(seen);
}

static void test_e2e_counter(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    enable();
    /* vx encodes which frame got applied. */
    queue(twist_frame_c(0.005f, 0, 0, false, 5)); /* first after enable: any counter */
    step();
    assert_near(g.node.intake.twist.vx_m_s, 0.005, 1e-7);
    queue(twist_frame_c(0.105f, 0, 0, false, 5)); /* repeated */
    step();
    assert_int_equal(g.node.intake.rejects.counter, 1);
    assert_near(g.node.intake.twist.vx_m_s, 0.005, 1e-7);
    queue(twist_frame_c(0.009f, 0, 0, false, 9)); /* delta 4 > window 3: lost frames */
    step();
    assert_int_equal(g.node.intake.rejects.counter, 2);
    assert_near(g.node.intake.twist.vx_m_s, 0.005, 1e-7);
    queue(twist_frame_c(0.008f, 0, 0, false, 8)); /* from the past now */
    step();
    assert_int_equal(g.node.intake.rejects.counter, 3);
    assert_near(g.node.intake.twist.vx_m_s, 0.005, 1e-7);
    for (uint8_t c = 10; c <= 15; c++) { /* the sender's next frames after the loss */
        queue(twist_frame_c(0.001f * c, 0, 0, false, c));
        step();
        assert_near(g.node.intake.twist.vx_m_s, 0.001 * c, 1e-7); /* decode: raw / 1000 */
    }
    queue(twist_frame_c(0.016f, 0, 0, false, 0)); /* wrap 15 -> 0 */
    step();
    assert_near(g.node.intake.twist.vx_m_s, 0.016, 1e-7);
    queue(twist_frame_c(0.017f, 0, 0, false, 1));
    step();
    assert_near(g.node.intake.twist.vx_m_s, 0.017, 1e-7);
    queue(twist_frame_c(0.099f, 0, 0, false, 15)); /* going back: delta 14 */
    step();
    assert_int_equal(g.node.intake.rejects.counter, 4);
    assert_int_equal(g.node.intake.rejects.crc, 0);
    /* Window 1: only the very next counter. */
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, P_E2E_WINDOW, 1.0f).status, AGV_CAN_PST_OK);
    queue(twist_frame_c(0.002f, 0, 0, false, 2));
    step();
    assert_near(g.node.intake.twist.vx_m_s, 0.002, 1e-7);
    queue(twist_frame_c(0.099f, 0, 0, false, 4)); /* delta 2 */
    step();
    assert_int_equal(g.node.intake.rejects.counter, 5);
    queue(twist_frame_c(0.005f, 0, 0, false, 5)); /* followed the jump */
    step();
    assert_near(g.node.intake.twist.vx_m_s, 0.005, 1e-7);
    /* The three message types keep separate counters: a WHEEL_CMD and a
     * MODE_CMD with counter 2 are not "repeated". */
    const float w[AGV_WHEEL_COUNT] = {0.5f, 0.5f, -0.5f, -0.5f};
    agv_msg_wheel_cmd_t wm = {.counter = 2};
    memcpy(wm.w_rad_s, w, sizeof w);
    agv_can_frame_t f;
    assert_true(agv_encode_wheel_cmd(&wm, NODE, &f) >= 0);
    queue(f);
    step();
    assert_int_equal(g.node.intake.kind, AGV_CMD_WHEELS);
    assert_int_equal(g.node.intake.rejects.counter, 5);
}

/* After more than cmd_timeout_ms without an accepted frame of a type, the
 * next good frame re-synchronises (a restarted host). Within the timeout a
 * jump is still refused. */
static void test_e2e_resync_after_silence(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    enable();
    queue(twist_frame_c(0.01f, 0, 0, false, 3));
    step();
    steps(50);
    queue(twist_frame_c(0.02f, 0, 0, false, 12)); /* from the past within the timeout */
    step();
    assert_int_equal(g.node.intake.rejects.counter, 1);
    steps(60); /* 111 ms since the accepted frame */
    queue(twist_frame_c(0.03f, 0, 0, false, 12));
    step();
    assert_int_equal(g.node.intake.rejects.counter, 1);
    assert_near(g.node.intake.twist.vx_m_s, 0.03, 1e-7);
    /* ...but after the silence the frame accepted last is still a repeat. */
    steps(120);
    queue(twist_frame_c(0.04f, 0, 0, false, 12));
    step();
    assert_int_equal(g.node.intake.rejects.counter, 2);
    assert_near(g.node.intake.twist.vx_m_s, 0.0, 1e-7); /* timed out meanwhile */
}

static void test_e2e_disabled_by_parameter(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    /* e2e_enable is not LIVE: refused while enabled, taken in IDLE. */
    enable();
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, P_E2E_ENABLE, 0.0f).status,
                     AGV_CAN_PST_READ_ONLY_WHILE_ENABLED);
    queue(mode_frame(AGV_CAN_MODE_DISABLE));
    step();
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, P_E2E_ENABLE, 0.0f).status, AGV_CAN_PST_OK);
    assert_true(g.rsp.value == 0.0f);
    /* Any counter and any CRC now. */
    agv_can_frame_t f = mode_frame_c(AGV_CAN_MODE_ENABLE, 0);
    f.data[2] = 0x00u;
    queue(f);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    for (int k = 0; k < 10; k++) {
        agv_can_frame_t t = twist_frame_c(0.01f * (float)(k + 1), 0, 0, false, 7);
        t.data[7] = (uint8_t)(0x11u * (unsigned)k); /* arbitrary CRC byte */
        queue(t);
        step();
        assert_near(g.node.intake.twist.vx_m_s, 0.01 * (k + 1), 1e-7);
    }
    assert_int_equal(g.node.intake.rejects.crc, 0);
    assert_int_equal(g.node.intake.rejects.counter, 0);
    /* Re-enabled: checks apply again. */
    queue(mode_frame_c(AGV_CAN_MODE_DISABLE, 9));
    step();
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, P_E2E_ENABLE, 1.0f).status, AGV_CAN_PST_OK);
    f = mode_frame_c(AGV_CAN_MODE_ENABLE, 4);
    f.data[2] ^= 0xFFu;
    queue(f);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    assert_int_equal(g.node.intake.rejects.crc, 1);
}

/* ---- frame filtering ----------------------------------------------------------------- */

static void test_dlc_unknown_and_foreign(void **state)
{
    (void)state;
    fx_init();
    step();
    enable();
    /* Wrong DLC: counted as such (not as CRC). */
    agv_can_frame_t f = twist_frame(0.3f, 0.0f, 0.0f);
    f.dlc = 7;
    queue(f);
    f = mode_frame(AGV_CAN_MODE_DISABLE);
    f.dlc = 8;
    queue(f);
    f = param_frame(AGV_CAN_OP_READ, P_KP, 0.0f);
    f.dlc = 4;
    queue(f);
    step();
    assert_int_equal(g.node.intake.rejects.dlc, 3);
    assert_int_equal(g.node.intake.rejects.crc, 0);
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    assert_int_equal(g.rsp_in_step, 0);

    /* Our node id but a code we only send, or no message at all. */
    agv_can_frame_t u = {.id = agv_can_id(NODE, AGV_MSG_BODY_TWIST), .dlc = 8};
    queue(u);
    u.id = agv_can_id(NODE, AGV_MSG_HEARTBEAT);
    queue(u);
    u.id = agv_can_id(NODE, (agv_msg_code_t)0x11);
    assert_true(u.id != 0u);
    queue(u);
    step();
    assert_int_equal(g.node.intake.rejects.unknown, 3);

    /* Reserved bits set under a valid CRC: a range reject. */
    f = twist_frame(0.2f, 0.0f, 0.0f);
    f.data[6] |= 0x80u; /* bit 55: reserved u3 @53 */
    f.data[7] = agv_e2e_crc(f.id, f.data, f.dlc, 7);
    queue(f);
    step();
    assert_int_equal(g.node.intake.rejects.range, 1);
    assert_true(g.node.intake.twist.vx_m_s != 0.2f);

    /* Another controller's commands and other devices' traffic: ignored
     * and not counted. */
    const agv_node_rejects_t before = g.node.intake.rejects;
    const agv_msg_mode_cmd_t m = {.mode = AGV_CAN_MODE_ESTOP, .counter = 1};
    assert_true(agv_encode_mode_cmd(&m, OTHER_NODE, &f) >= 0);
    queue(f);
    const agv_msg_twist_cmd_t t = {.vx_m_s = 0.5f, .counter = 1};
    assert_true(agv_encode_twist_cmd(&t, OTHER_NODE, &f) >= 0);
    queue(f);
    f.id = agv_can_id(OTHER_NODE, AGV_MSG_BODY_TWIST);
    queue(f);
    const uint16_t foreign[] = {0x181u, 0x701u, 0x000u, 0x080u, 0x601u, 0x7E5u,
                                0x7F1u /* code nibble 0x0F */, 0x7FFu, 0x0171u | 0x800u};
    for (size_t k = 0; k < sizeof foreign / sizeof foreign[0]; k++) {
        agv_can_frame_t x = {.id = foreign[k], .dlc = 8};
        queue(x);
    }
    step();
    assert_memory_equal(&g.node.intake.rejects, &before, sizeof before);
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    /* Every twist of this test was refused: nothing is commanded. */
    assert_int_equal(g.node.intake.kind, AGV_CMD_STOP);
    assert_true(twist_ref_is_zero());
}

static void test_rx_max_per_tick(void **state)
{
    (void)state;
    fx_init();
    step();
    for (int k = 0; k < 20; k++) {
        agv_can_frame_t f = twist_frame(0.1f, 0.0f, 0.0f);
        f.data[7] ^= 0xFFu;
        queue(f);
    }
    step();
    assert_int_equal(g.node.intake.rejects.crc, AGV_NODE_RX_MAX);
}

static void test_can_filter(void **state)
{
    (void)state;
    uint16_t match = 0;
    uint16_t mask = 0;
    agv_node_can_filter(NODE, &match, &mask);
    for (unsigned code = 0; code <= 0x1Eu; code++) {
        if ((code & 0x0Fu) == 0x0Fu) {
            continue;
        }
        const uint16_t ours = agv_can_id(NODE, (agv_msg_code_t)code);
        const uint16_t theirs = agv_can_id(OTHER_NODE, (agv_msg_code_t)code);
        assert_true((ours & mask) == match);
        assert_false((theirs & mask) == match);
    }
    assert_false((0x181u & mask) == match); /* CANopen TPDO1 of node 1 */
    assert_false((0x701u & mask) == match); /* CANopen heartbeat of node 1 */
    assert_false((0x601u & mask) == match); /* CANopen SDO of node 1 */
}

/* ---- watchdog --------------------------------------------------------------------------- */

static void test_watchdog_timeout_and_resume(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    enable();
    queue(twist_frame(0.3f, 0.0f, 0.0f));
    step(); /* the command arrives at t0 */
    for (unsigned k = 1; k < 100; k++) {
        step();
        assert_false(g.node.intake.timed_out);
        assert_true((g.node.last.limited_by & AGV_LIMIT_STOPPING) == 0u);
    }
    /* Ramping at 1 m/s^2 for 0.1 s: 0.1 m/s (float ramp accumulation). */
    assert_near(g.node.last.twist_ref.vx_m_s, 0.1, 2e-3);
    steps(2); /* > 100 ms without a command */
    assert_true(g.node.intake.timed_out);
    assert_int_equal(g.node.sup.cmd_timeouts, 1);
    assert_true((g.node.last.limited_by & AGV_LIMIT_STOPPING) != 0u);
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED); /* not latched by default */
    /* Down at stop_decel 1.5 m/s^2: 0.1 m/s in about 67 ms. */
    double prev = (double)g.node.last.twist_ref.vx_m_s;
    unsigned to_zero = 0;
    for (unsigned k = 0; k < 100; k++) {
        step();
        const double vx = (double)g.node.last.twist_ref.vx_m_s;
        assert_true(vx <= prev && prev - vx <= 1.5e-3 + 1e-6);
        if (vx == 0.0 && to_zero == 0) {
            to_zero = k + 1;
        }
        prev = vx;
    }
    assert_in_range(to_zero, 60, 70);
    assert_true(twist_ref_is_zero());
    const agv_msg_heartbeat_t *hb = next_heartbeat();
    assert_true((hb->warnings & AGV_WARN_CMD_TIMEOUT) != 0u);
    assert_true((hb->limited_by & AGV_LIMIT_STOPPING) != 0u);
    assert_int_equal(g.node.sup.cmd_timeouts, 1); /* counted once per timeout */
    /* A fresh command resumes. */
    queue(twist_frame(0.3f, 0.0f, 0.0f));
    step();
    assert_false(g.node.intake.timed_out);
    steps(50);
    assert_true(g.node.last.twist_ref.vx_m_s > 0.04f);
    hb = next_heartbeat();
    assert_int_equal(hb->warnings & AGV_WARN_CMD_TIMEOUT, 0);
    /* DIAG carries cmd_timeouts. */
    bool seen = false;
    for (unsigned k = 0; k < 200u && !seen; k++) {
        if (k % 20 == 0) {
            queue(twist_frame(0.3f, 0.0f, 0.0f));
        }
        step();
        for (uint8_t j = 0; j < g.out.tx_count; j++) {
            agv_msg_diag_t dg;
            if (agv_decode_diag(&g.out.tx[j], &dg) == 0) {
                assert_int_equal(dg.cmd_timeouts, 1);
                assert_near(dg.supply_v, 24.0, 0.005);
                seen = true;
            }
        }
    }
    assert_true(seen);
    /* Commands every 20 ms never time out. */
    for (unsigned k = 0; k < 1000; k++) {
        if (k % 20 == 0) {
            queue(twist_frame(0.3f, 0.0f, 0.0f));
        }
        step();
        assert_false(g.node.intake.timed_out);
    }
    assert_int_equal(g.node.sup.cmd_timeouts, 1);
}

static void test_watchdog_timeout_parameter_and_latch(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, P_TIMEOUT_MS, 50.0f).status, AGV_CAN_PST_OK);
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, P_TIMEOUT_LATCHES, 1.0f).status,
                     AGV_CAN_PST_OK);
    enable();
    queue(twist_frame(0.3f, 0.0f, 0.0f));
    step();
    steps(48);
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    steps(3);
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_true((g.node.faults & AGV_FAULT_CMD_TIMEOUT) != 0u);
    assert_false(g.out.drive);
    queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
}

static void test_twist_in_idle_not_applied(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    queue(twist_frame(0.3f, 0.0f, 0.0f));
    step();
    assert_int_equal(g.node.intake.rejects.state, 1);
    const float w[AGV_WHEEL_COUNT] = {1.0f, 1.0f, -1.0f, -1.0f};
    queue(wheel_frame(w));
    step();
    assert_int_equal(g.node.intake.rejects.state, 2);
    enable();
    for (unsigned k = 0; k < 300; k++) {
        if (k % 50 == 0) {
            queue(mode_frame(AGV_CAN_MODE_ENABLE)); /* repeated enables: no motion */
        }
        step();
        assert_int_equal(g.node.intake.kind, AGV_CMD_STOP);
        assert_true(twist_ref_is_zero());
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            assert_true(g.node.last.wheel_ref_rad_s[i] == 0.0f);
        }
    }
    /* A twist while enabled is applied. */
    queue(twist_frame(0.3f, 0.0f, 0.0f));
    step();
    assert_int_equal(g.node.intake.kind, AGV_CMD_TWIST_BODY);
    assert_true(g.node.last.twist_ref.vx_m_s > 0.0f);
}

/* The watchdog guards the motion stream: MODE frames neither feed it nor
 * bring back a command that timed out. */
static void test_mode_frames_do_not_revive_a_stale_twist(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    enable();
    queue(twist_frame(0.5f, 0.0f, 0.0f));
    step();
    /* Only enables (every 50 ms) from now on: the twist stream is dead. */
    for (unsigned k = 1; k <= 1000; k++) {
        if (k % 50 == 0) {
            queue(mode_frame(k % 100 == 0 ? AGV_CAN_MODE_ENABLE : AGV_CAN_MODE_CLEAR_FAULTS));
        }
        step();
    }
    assert_true(g.node.intake.timed_out);
    assert_int_equal(g.node.sup.cmd_timeouts, 1);
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    assert_int_equal(g.node.intake.kind, AGV_CMD_STOP);
    assert_true(twist_ref_is_zero());
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        assert_true(g.node.last.wheel_ref_rad_s[i] == 0.0f);
    }
    /* A fresh twist moves it again. */
    queue(twist_frame(0.2f, 0.0f, 0.0f));
    step();
    assert_false(g.node.intake.timed_out);
    assert_true(g.node.last.twist_ref.vx_m_s > 0.0f);
}

/* 71.6 minutes of uptime: the microsecond clock wraps. Telemetry keeps
 * its rate and the watchdog its timeout across the wrap. The node is
 * fast-forwarded by shifting every time stamp it holds by the same amount,
 * as if it had run that long (running 4.3e9 us of ticks would take minutes
 * under the sanitizers and QEMU). */
static void test_clock_wrap(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    enable();
    const uint32_t shift = UINT32_MAX - 500000u - g.node.now_us;
    g.node.now_us += shift;
    g.node.intake.last_cmd_us += shift;
    for (unsigned k = 0; k < AGV_NODE_TELEMETRY_COUNT; k++) {
        g.node.tlm.next_due_us[k] += shift;
    }
    for (unsigned k = 0; k < AGV_NODE_E2E_COUNT; k++) {
        g.node.intake.e2e_last_us[k] += shift;
    }
    const unsigned hb0 = g.hb_count;
    for (unsigned k = 0; k < 2000u; k++) {
        if (k % 20u == 0u) {
            queue(twist_frame(0.2f, 0.0f, 0.0f));
        }
        step();
        assert_false(g.node.intake.timed_out);
    }
    assert_true(g.node.now_us < 2000000u); /* it did wrap */
    const unsigned heartbeats = g.hb_count - hb0;
    print_message("heartbeats over the 2 s across the wrap: %u\n", heartbeats);
    assert_true(heartbeats >= 19u && heartbeats <= 21u);
    assert_true(g.node.last.twist_ref.vx_m_s > 0.19f);
    /* Silence after the wrap still times out after 100 ms (the last twist
     * went in 19 ticks before the loop ended). */
    steps(80);
    assert_false(g.node.intake.timed_out);
    steps(2);
    assert_true(g.node.intake.timed_out);
}

/* A stuck sender replaying one frame slower than the command timeout: the
 * re-synchronisation after silence must not take the same frame again. */
static void test_slow_replay_is_rejected(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    enable();
    const agv_can_frame_t f = twist_frame_c(0.5f, 0.0f, 0.0f, false, 7u);
    queue(f);
    step();
    assert_int_equal(g.node.intake.kind, AGV_CMD_TWIST_BODY);
    for (unsigned n = 0; n < 20u; n++) {
        steps(149);
        queue(f);
        step();
    }
    assert_int_equal(g.node.intake.rejects.counter, 20u);
    assert_int_equal(g.node.intake.kind, AGV_CMD_STOP);
    assert_true(twist_ref_is_zero());
    /* A restarted sender with another counter is taken after the silence. */
    steps(150);
    queue(twist_frame_c(0.2f, 0.0f, 0.0f, false, 3u));
    step();
    assert_int_equal(g.node.intake.kind, AGV_CMD_TWIST_BODY);
}

static void test_wheel_cmd_and_clamp(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    enable();
    const float w[AGV_WHEEL_COUNT] = {2.0f, -1.0f, 3.0f, 0.5f};
    for (unsigned k = 0; k < 600; k++) {
        if (k % 20 == 0) {
            queue(wheel_frame(w));
        }
        step();
    }
    assert_int_equal(g.node.intake.kind, AGV_CMD_WHEELS);
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        assert_near(g.node.last.wheel_ref_rad_s[i], w[i], 1e-5);
    }
    assert_int_equal(g.node.intake.rejects.clamped, 0);
    /* Beyond the 12.5 rad/s limit: accepted, counted as clamped, saturated. */
    const float big[AGV_WHEEL_COUNT] = {20.0f, -10.0f, 5.0f, 0.0f};
    queue(wheel_frame(big));
    step();
    assert_int_equal(g.node.intake.rejects.clamped, 1);
    assert_true((g.node.last.limited_by & AGV_LIMIT_WHEEL_SPEED) != 0u);
    /* A twist beyond the limit too: vx = 2 m/s needs 26 rad/s. */
    queue(twist_frame(2.0f, 0.0f, 0.0f));
    step();
    assert_int_equal(g.node.intake.rejects.clamped, 2);
    assert_int_equal(g.node.intake.kind, AGV_CMD_TWIST_BODY);
}

/* ---- parameter service ------------------------------------------------------------------- */

static void test_param_read_every_entry(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    fx_start(&p, true, 0u, 0); /* the defaults as they are */
    step();
    for (size_t i = 0; i < agv_param_count(); i++) {
        const agv_param_desc_t *d = agv_param_desc_at(i);
        const agv_msg_param_t r = param_call(AGV_CAN_OP_READ, d->id, 0.0f);
        assert_int_equal(r.status, AGV_CAN_PST_OK);
        assert_int_equal(float_bits(r.value), float_bits(d->default_value));
    }
    /* Also while enabled (reads are always allowed). */
    enable();
    const agv_msg_param_t r = param_call(AGV_CAN_OP_READ, P_WHEEL_RADIUS, 0.0f);
    assert_int_equal(r.status, AGV_CAN_PST_OK);
    assert_true(r.value == 0.0762f);
}

static void test_param_write_statuses(void **state)
{
    (void)state;
    fx_init();
    step();
    agv_msg_param_t r = param_call(AGV_CAN_OP_WRITE, P_KP, 2.5f);
    assert_int_equal(r.status, AGV_CAN_PST_OK);
    assert_true(r.value == 2.5f);
    assert_true(g.node.control_cfg.pid[0].kp_v_s_rad == 2.5f); /* applied */
    r = param_call(AGV_CAN_OP_READ, P_KP, 0.0f);
    assert_true(r.value == 2.5f);

    r = param_call(AGV_CAN_OP_WRITE, P_KP, 2000.0f); /* max 1000 */
    assert_int_equal(r.status, AGV_CAN_PST_OUT_OF_RANGE);
    assert_true(r.value == 2.5f); /* reply carries the value in force */
    r = param_call(AGV_CAN_OP_WRITE, P_KP, -1.0f);
    assert_int_equal(r.status, AGV_CAN_PST_OUT_OF_RANGE);

    const uint32_t range_before = g.node.intake.rejects.range;
    r = param_call(AGV_CAN_OP_WRITE, P_KP, NAN);
    assert_int_equal(r.status, AGV_CAN_PST_NOT_A_NUMBER);
    assert_int_equal(g.node.intake.rejects.range, range_before + 1u);
    assert_true(r.value == 2.5f);
    r = param_call(AGV_CAN_OP_WRITE, P_KP, INFINITY);
    assert_int_equal(r.status, AGV_CAN_PST_NOT_A_NUMBER);

    r = param_call(AGV_CAN_OP_WRITE, 0x0403u, 0.5f); /* kd: fine */
    assert_int_equal(r.status, AGV_CAN_PST_OK);
    r = param_call(AGV_CAN_OP_WRITE, 0x0303u, 24.0f); /* counter bits 16/32 only */
    assert_int_equal(r.status, AGV_CAN_PST_OUT_OF_RANGE);
    r = param_call(AGV_CAN_OP_WRITE, 0x0301u, 4096.5f); /* U32 not integral */
    assert_int_equal(r.status, AGV_CAN_PST_OUT_OF_RANGE);

    r = param_call(AGV_CAN_OP_READ, 0x9999u, 0.0f);
    assert_int_equal(r.status, AGV_CAN_PST_UNKNOWN_PARAM);
    r = param_call(AGV_CAN_OP_WRITE, 0x9999u, 1.0f);
    assert_int_equal(r.status, AGV_CAN_PST_UNKNOWN_PARAM);
    r = param_call(7u, P_KP, 1.0f);
    assert_int_equal(r.status, AGV_CAN_PST_BAD_OP);
    r = param_call(0xFFu, P_KP, 1.0f);
    assert_int_equal(r.status, AGV_CAN_PST_BAD_OP);
    assert_true(agv_node_params(&g.node)->pid_kp == 2.5f);

    /* Enabled: LIVE parameters yes, others 3. */
    enable();
    r = param_call(AGV_CAN_OP_WRITE, P_WHEEL_RADIUS, 0.08f);
    assert_int_equal(r.status, AGV_CAN_PST_READ_ONLY_WHILE_ENABLED);
    assert_true(r.value == 0.0762f);
    r = param_call(AGV_CAN_OP_WRITE, 0x0201u, 0.2f); /* motor R */
    assert_int_equal(r.status, AGV_CAN_PST_READ_ONLY_WHILE_ENABLED);
    r = param_call(AGV_CAN_OP_WRITE, P_KP, 3.0f);
    assert_int_equal(r.status, AGV_CAN_PST_OK);
    assert_true(g.node.control_cfg.pid[0].kp_v_s_rad == 3.0f);
    r = param_call(AGV_CAN_OP_SAVE, 0u, 0.0f);
    assert_int_equal(r.status, AGV_CAN_PST_READ_ONLY_WHILE_ENABLED);
    assert_false(g.out.save_params);
    r = param_call(AGV_CAN_OP_RESTORE_DEFAULTS, 0u, 0.0f);
    assert_int_equal(r.status, AGV_CAN_PST_READ_ONLY_WHILE_ENABLED);
    assert_true(agv_node_params(&g.node)->pid_kp == 3.0f);
}

static void test_param_save_and_restore(void **state)
{
    (void)state;
    fx_init();
    step();
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, P_KP, 2.5f).status, AGV_CAN_PST_OK);
    /* save: request to the application, no reply yet */
    queue(param_frame(AGV_CAN_OP_SAVE, 0u, 0.0f));
    step();
    assert_true(g.out.save_params);
    assert_int_equal(g.rsp_in_step, 0);
    assert_true(agv_node_params(&g.node)->pid_kp == 2.5f); /* what gets stored */
    step();
    assert_false(g.out.save_params);
    assert_int_equal(g.rsp_in_step, 0);
    agv_node_storage_done(&g.node, 0);
    step();
    assert_int_equal(g.rsp_in_step, 1);
    assert_int_equal(g.rsp.op, AGV_CAN_OP_SAVE);
    assert_int_equal(g.rsp.status, AGV_CAN_PST_OK);
    step();
    assert_int_equal(g.rsp_in_step, 0); /* answered once */

    /* storage error */
    queue(param_frame(AGV_CAN_OP_SAVE, 0u, 0.0f));
    step();
    assert_true(g.out.save_params);
    agv_node_storage_done(&g.node, -EIO);
    step();
    assert_int_equal(g.rsp_in_step, 1);
    assert_int_equal(g.rsp.op, AGV_CAN_OP_SAVE);
    assert_int_equal(g.rsp.status, AGV_CAN_PST_STORAGE_ERROR);

    /* A completion nobody asked for is ignored. */
    agv_node_storage_done(&g.node, 0);
    step();
    assert_int_equal(g.rsp_in_step, 0);

    /* restore_defaults */
    agv_msg_param_t r = param_call(AGV_CAN_OP_RESTORE_DEFAULTS, 0u, 0.0f);
    assert_int_equal(r.status, AGV_CAN_PST_OK);
    r = param_call(AGV_CAN_OP_READ, P_KP, 0.0f);
    assert_true(r.value == 1.0f);
    assert_true(g.node.control_cfg.pid[0].kp_v_s_rad == 1.0f);
}

/* control_period_us is the tick the application configured at boot
 * (hal_tick_configure); writing it must not desynchronise the control
 * step's dt from the real tick. Truth: with counts advancing 61 per 1 ms
 * tick the measured speed is 61 * rad_per_count / 1 ms = 3.899 rad/s. */
static void test_control_period_write_keeps_tick(void **state)
{
    (void)state;
    fx_init();
    step();
    const double rpc = g.rad_per_count;
    const double want = 61.0 * rpc / TICK_S;
    for (unsigned k = 0; k < 300; k++) {
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            g.in.encoder_counts[i] += 61u;
        }
        step();
    }
    assert_near(g.node.last.wheel_rad_s[0], want, 1e-3 * want);
    const agv_msg_param_t r = param_call(AGV_CAN_OP_WRITE, P_CONTROL_PERIOD, 2000.0f);
    assert_int_equal(r.status, AGV_CAN_PST_OK); /* stored, applies after reboot */
    for (unsigned k = 0; k < 300; k++) {
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            g.in.encoder_counts[i] += 61u;
        }
        step();
    }
    assert_near(g.node.last.wheel_rad_s[0], want, 1e-3 * want);
    assert_near(g.node.control_cfg.dt_s, 1e-3, 1e-9);
}

/* ---- telemetry ------------------------------------------------------------------------------- */

typedef struct {
    unsigned count[0x20];
    unsigned max_per_tick;
    unsigned max_same_code_per_tick;
} tally_t;

static tally_t run_tally(unsigned n)
{
    tally_t t;
    memset(&t, 0, sizeof t);
    for (unsigned k = 0; k < n; k++) {
        step();
        unsigned here[0x20] = {0};
        for (uint8_t j = 0; j < g.out.tx_count; j++) {
            const agv_can_frame_t *f = &g.out.tx[j];
            agv_msg_code_t code;
            if (agv_can_parse_id(f->id, NULL, &code) != 0) {
                continue; /* CANopen's, within its own budget */
            }
            assert_true((unsigned)code < 0x20u);
            const agv_can_msg_desc_t *d = agv_can_msg_find(code);
            assert_non_null(d);
            assert_int_equal(f->dlc, d->dlc);
            t.count[code]++;
            here[code]++;
            if (here[code] > t.max_same_code_per_tick) {
                t.max_same_code_per_tick = here[code];
            }
        }
        if (g.out.tx_count > t.max_per_tick) {
            t.max_per_tick = g.out.tx_count;
        }
    }
    return t;
}

static const agv_msg_code_t ten_ms_codes[] = {
    AGV_MSG_WHEEL_REF,     AGV_MSG_WHEEL_SPEED, AGV_MSG_WHEEL_TORQUE, AGV_MSG_MOTOR_VOLTAGE,
    AGV_MSG_MOTOR_CURRENT, AGV_MSG_BODY_TWIST,  AGV_MSG_BODY_FORCE,   AGV_MSG_ODOM_POSE,
};

static void test_telemetry_schedule(void **state)
{
    (void)state;
    fx_init();
    steps(3);
    /* Any 1000 consecutive 1 ms ticks: the configured rates exactly. */
    tally_t t = run_tally(1000);
    assert_int_equal(t.count[AGV_MSG_HEARTBEAT], 10);
    for (size_t k = 0; k < sizeof ten_ms_codes / sizeof ten_ms_codes[0]; k++) {
        assert_int_equal(t.count[ten_ms_codes[k]], 100);
    }
    assert_int_equal(t.count[AGV_MSG_BUS_STATUS], 10);
    assert_int_equal(t.count[AGV_MSG_DIAG], 10);
    assert_int_equal(t.count[AGV_MSG_TRACTION], 10);
    assert_int_equal(t.count[AGV_MSG_TRACTION_MARGIN], 10);
    assert_int_equal(t.count[AGV_MSG_PAYLOAD], 10);
    assert_int_equal(t.count[AGV_MSG_PARAM_RSP], 0);
    unsigned total = 0;
    for (unsigned c = 0; c < 0x20u; c++) {
        total += t.count[c];
    }
    assert_int_equal(total, 10 + 800 + 10 + 10 + 30);
    assert_true(t.max_per_tick <= AGV_NODE_TX_MAX);
    print_message("telemetry: at most %u frames per tick\n", t.max_per_tick);
    assert_int_equal(g.node.tlm.tx_dropped, 0);
    /* A burst of 16 requests in one tick: they are served one per tick
     * (a write rebuilds the configuration); the queue holds 8, the rest are
     * refused and counted. */
    const uint32_t refused0 = g.node.intake.rejects.state;
    for (int k = 0; k < AGV_NODE_RX_MAX; k++) {
        queue(param_frame(AGV_CAN_OP_READ, P_KP, 0.0f));
    }
    unsigned answered = 0;
    for (int k = 0; k < 20; k++) {
        step();
        assert_true(g.rsp_in_step <= 1u);
        answered += g.rsp_in_step;
    }
    assert_int_equal(answered, AGV_NODE_PARAM_QUEUE);
    assert_int_equal(g.node.intake.rejects.state - refused0, AGV_NODE_RX_MAX - AGV_NODE_PARAM_QUEUE);
    assert_int_equal(g.node.tlm.tx_dropped, 0);
    /* The same in ENABLED and in FAULT. */
    enable();
    t = run_tally(1000);
    assert_int_equal(t.count[AGV_MSG_HEARTBEAT], 10);
    assert_int_equal(t.count[AGV_MSG_WHEEL_SPEED], 100);
    queue(mode_frame(AGV_CAN_MODE_ESTOP));
    t = run_tally(1000);
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_int_equal(t.count[AGV_MSG_HEARTBEAT], 10);
    assert_int_equal(t.count[AGV_MSG_ODOM_POSE], 100);
}

static void test_telemetry_period_change(void **state)
{
    (void)state;
    fx_init();
    step();
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, 0x0902u, 20.0f).status, AGV_CAN_PST_OK);
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, 0x0909u, 0.0f).status, AGV_CAN_PST_OK);
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, 0x0901u, 50.0f).status, AGV_CAN_PST_OK);
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, 0x090Au, 1000.0f).status, AGV_CAN_PST_OK);
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, 0x090Bu, 0.0f).status, AGV_CAN_PST_OK);
    /* heartbeat cannot be switched off (min 10 ms) */
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, 0x0901u, 0.0f).status,
                     AGV_CAN_PST_OUT_OF_RANGE);
    steps(1000); /* let the old schedule run out */
    tally_t t = run_tally(1000);
    assert_int_equal(t.count[AGV_MSG_WHEEL_REF], 50);
    assert_int_equal(t.count[AGV_MSG_ODOM_POSE], 0);
    assert_int_equal(t.count[AGV_MSG_HEARTBEAT], 20);
    assert_int_equal(t.count[AGV_MSG_BUS_STATUS], 1);
    assert_int_equal(t.count[AGV_MSG_DIAG], 0);
    assert_int_equal(t.count[AGV_MSG_WHEEL_SPEED], 100);
    /* Back on after a long pause: no burst of the missed frames. */
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, 0x0909u, 10.0f).status, AGV_CAN_PST_OK);
    t = run_tally(1000);
    assert_true(t.max_same_code_per_tick <= 1u);
    assert_in_range(t.count[AGV_MSG_ODOM_POSE], 99, 101);
    t = run_tally(1000);
    assert_int_equal(t.count[AGV_MSG_ODOM_POSE], 100);
}

static void test_heartbeat_counter_and_content(void **state)
{
    (void)state;
    fx_init();
    step();
    const agv_msg_heartbeat_t *hb = next_heartbeat();
    uint8_t prev = hb->counter;
    for (int k = 0; k < 40; k++) {
        hb = next_heartbeat();
        assert_int_equal(hb->counter, (uint8_t)((prev + 1u) & 0x0Fu));
        assert_int_equal(hb->state, g.node.state);
        assert_int_equal(hb->protocol_version, 2); /* TWIST_CMD at 0.1 mm/s */
        prev = hb->counter;
    }
}

/* Telemetry content follows the control step (decoded with the codec;
 * tolerance = one LSB of each signal). */
static void test_telemetry_content(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    enable();
    for (unsigned k = 0; k < 800; k++) {
        if (k % 20 == 0) {
            queue(twist_frame(0.3f, 0.0f, 0.0f));
        }
        step();
    }
    bool ref_seen = false;
    bool odom_seen = false;
    for (unsigned k = 0; k < 20; k++) {
        step();
        for (uint8_t j = 0; j < g.out.tx_count; j++) {
            agv_msg_wheel_speeds_t ws;
            agv_msg_odom_pose_t op;
            if (agv_can_parse_id(g.out.tx[j].id, NULL, NULL) != 0) {
                continue;
            }
            if (g.out.tx[j].id == agv_can_id(NODE, AGV_MSG_WHEEL_REF)) {
                assert_int_equal(agv_decode_wheel_ref(&g.out.tx[j], &ws), 0);
                const double w = 0.3 / 0.0762;
                assert_near(ws.w_rad_s[0], w, 0.001);
                assert_near(ws.w_rad_s[1], w, 0.001);
                assert_near(ws.w_rad_s[2], -w, 0.001);
                assert_near(ws.w_rad_s[3], -w, 0.001);
                ref_seen = true;
            } else if (g.out.tx[j].id == agv_can_id(NODE, AGV_MSG_ODOM_POSE)) {
                assert_int_equal(agv_decode_odom_pose(&g.out.tx[j], &op), 0);
                assert_near(op.x_m, g.node.last.pose.x_m, 1e-4);
                assert_true(op.x_m > 0.1f);
                odom_seen = true;
            }
        }
    }
    assert_true(ref_seen && odom_seen);
}

/* ---- supervision ------------------------------------------------------------------------------ */

static void expect_fault_then_clear(uint16_t bit)
{
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_true((g.node.faults & bit) != 0u);
}

/* Missed ticks (the application came back late): the node counts time in
 * ticks, so the spec (docs/can-protocol.md, TICK) faults when the tick did
 * not come within two periods (two missed at once) or ticks are missed
 * more often than one in 16; a single late tick now and then is not a
 * fault, and the boot tick is not judged. */
static unsigned steps_until_fault(unsigned missed, unsigned every, unsigned limit)
{
    for (unsigned k = 1; k <= limit; k++) {
        g.in.ticks_missed = (k % every) == 0u ? missed : 0u;
        step();
        if (g.node.state == AGV_CAN_STATE_FAULT) {
            g.in.ticks_missed = 0u;
            assert_int_equal(g.node.faults, AGV_FAULT_TICK);
            assert_false(g.out.drive);
            return k;
        }
    }
    g.in.ticks_missed = 0u;
    return 0u;
}

static void test_missed_ticks(void **state)
{
    (void)state;
    fx_init();
    g.in.ticks_missed = 500u; /* boot took half a second */
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    g.in.ticks_missed = 0u;
    enable();
    /* one missed tick in 16 (or fewer), for 10 s: within the margin */
    assert_int_equal(steps_until_fault(1u, 16u, 10000u), 0u);
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    /* two at once: the tick did not come within two periods */
    assert_int_equal(steps_until_fault(2u, 1u, 1u), 1u);
    queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE); /* the condition is gone */
    steps(100);
    /* one missed tick in each of three ticks in a row (ticks of 2 ms at a
     * 1 ms period): the third trips */
    assert_int_equal(steps_until_fault(1u, 1u, 10u), 3u);
    queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
    step();
    steps(100);
    /* one in 8, sustained: more than one in 16 on average */
    const unsigned k = steps_until_fault(1u, 8u, 1000u);
    assert_true(k > 16u && k <= 64u);
    queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
}

/* UNDERVOLTAGE (docs/can-protocol.md): the supply below undervoltage_v in 5
 * consecutive ticks. A bus just above the threshold read with noise (here
 * up to four low samples in a row, between good ones, for 2 s) never trips;
 * a sag trips in its fifth tick with the bridges off in that tick. */
static void test_undervoltage_debounced(void **state)
{
    (void)state;
    fx_init();
    step();
    enable();
    uint32_t lcg = 12345u;
    for (unsigned k = 0; k < 2000u; k++) {
        const unsigned run = k % 5u; /* 0 above, then 1..4 below */
        lcg = lcg * 1664525u + 1013904223u;
        const float below = 0.001f + 0.5f * (float)(lcg >> 8) / 16777216.0f;
        g.in.supply_v = run == 0u ? 18.05f : 18.0f - below;
        step();
        assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
        assert_int_equal(g.node.faults, 0);
    }
    g.in.supply_v = 24.0f;
    step();
    for (unsigned k = 1u; k <= 5u; k++) {
        g.in.supply_v = 17.99f;
        step();
        if (k < 5u) {
            assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
            assert_true(g.out.drive);
        }
    }
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_int_equal(g.node.faults, AGV_FAULT_UNDERVOLTAGE);
    assert_false(g.out.drive);
}

static void test_supply_and_sensor_faults(void **state)
{
    (void)state;
    struct {
        float supply;
        float current;
        bool tick_late;
        uint16_t fault;
        unsigned ticks; /* of the condition until it trips (the spec's debounce) */
    } cases[] = {
        {17.0f, 0.0f, false, AGV_FAULT_UNDERVOLTAGE, 5u},
        {31.0f, 0.0f, false, AGV_FAULT_OVERVOLTAGE, 1u},
        {NAN, 0.0f, false, AGV_FAULT_SENSOR, 1u},
        {24.0f, NAN, false, AGV_FAULT_SENSOR, 1u},
        {24.0f, 0.0f, true, AGV_FAULT_TICK, 1u},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        for (int from_enabled = 0; from_enabled < 2; from_enabled++) {
            fx_init();
            step();
            if (from_enabled) {
                enable();
            }
            g.in.supply_v = cases[c].supply;
            g.in.current_a[2] = cases[c].current;
            g.in.tick_late = cases[c].tick_late;
            for (unsigned k = 1u; k < cases[c].ticks; k++) {
                step();
                assert_int_not_equal(g.node.state, AGV_CAN_STATE_FAULT);
            }
            expect_fault_then_clear(cases[c].fault);
            assert_false(g.out.drive); /* in that very tick */
            /* clear refused while the condition lasts */
            queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
            step();
            assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
            /* condition gone: still latched, then cleared */
            g.in.supply_v = 24.0f;
            g.in.current_a[2] = 0.0f;
            g.in.tick_late = false;
            steps(5);
            assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
            queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
            step();
            assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
        }
    }
    /* Limits are the parameters' (18 V / 30 V): just inside is fine. */
    fx_init();
    step();
    g.in.supply_v = 18.0f;
    steps(5);
    g.in.supply_v = 30.0f;
    steps(5);
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
}

static void test_overcurrent_debounce(void **state)
{
    (void)state;
    fx_init();
    step();
    enable();
    for (int k = 0; k < 5; k++) {
        g.in.current_a[1] = (k % 2 == 0) ? 121.0f : -121.0f; /* one sample */
        step();
        g.in.current_a[1] = 0.0f;
        step();
        assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    }
    g.in.current_a[1] = 120.0f; /* at the limit is not above it */
    steps(5);
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    g.in.current_a[3] = -121.0f;
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_true((g.node.faults & AGV_FAULT_OVERCURRENT) != 0u);
}

/* Enabled, twist commanded, encoder counts frozen: a locked rotor or dead
 * encoder. The loop drives the wheel as hard as its window allows (with
 * the default 60 A current limit at standstill that is R I_max = 10.5 V,
 * duty 0.44) and the node must trip STALL after 0.5 s of it. */
static void test_stall(void **state)
{
    (void)state;
    agv_params_t p0;
    agv_params_load_preset(&p0, AGV_PRESET_DEFAULT);
    p0.tracking_fault_rad_s = 0.0f; /* STALL alone (TRACKING would see it too) */
    fx_init_with(&p0, true, 0u, 0);
    step();
    enable();
    unsigned k = 0;
    for (; k < 2000 && g.node.state == AGV_CAN_STATE_ENABLED; k++) {
        if (k % 20 == 0) {
            queue(twist_frame(0.5f, 0.0f, 0.0f));
        }
        step();
    }
    print_message("stall: FAULT after %u ms\n", k);
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_true((g.node.faults & AGV_FAULT_STALL) != 0u);
    assert_in_range(k, 500, 700);
    /* Same with the current limit off (the supply window): duty 1. */
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    p.current_limit_a = 0.0f;
    p.tracking_fault_rad_s = 0.0f;
    fx_init_with(&p, true, 0u, 0);
    step();
    enable();
    for (k = 0; k < 2000 && g.node.state == AGV_CAN_STATE_ENABLED; k++) {
        if (k % 20 == 0) {
            queue(twist_frame(0.5f, 0.0f, 0.0f));
        }
        step();
    }
    print_message("stall without current limit: FAULT after %u ms\n", k);
    assert_true((g.node.faults & AGV_FAULT_STALL) != 0u);
    assert_in_range(k, 500, 700);
}

/* A wheel whose encoder runs backwards (wiring): the speed loop drives it
 * away from its reference; TRACKING stops the base. With tracking off, the
 * same wheel would run away (nothing else notices: it is turning). */
static void test_tracking_fault(void **state)
{
    (void)state;
    fx_init();
    step();
    enable();
    double pos[AGV_WHEEL_COUNT] = {0};
    double w_true[AGV_WHEEL_COUNT] = {0};
    unsigned k = 0;
    for (; k < 3000 && g.node.state == AGV_CAN_STATE_ENABLED; k++) {
        if (k % 20 == 0) {
            queue(twist_frame(0.3f, 0.0f, 0.0f));
        }
        /* crude wheel: speed follows the applied voltage's static speed;
         * wheel 1's encoder is wired reversed */
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            const double w_static = (double)g.node.last.voltage_v[i] * 0.545417;
            w_true[i] += (w_static - w_true[i]) * 0.02;
            pos[i] += (i == 0 ? -1.0 : 1.0) * w_true[i] * TICK_S / g.rad_per_count;
            g.in.encoder_counts[i] = (uint32_t)((uint64_t)(int64_t)floor(pos[i]) & 0xFFFFu);
        }
        step();
    }
    print_message("reversed encoder: FAULT after %u ms, wheel 1 at %.2f rad/s\n", k, w_true[0]);
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_true((g.node.faults & AGV_FAULT_TRACKING) != 0u);
    assert_in_range(k, 500, 1200);
}

/* A moving base at the same command never trips STALL. */
static void test_no_stall_when_moving(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    enable();
    for (unsigned k = 0; k < 3000; k++) {
        if (k % 20 == 0) {
            queue(twist_frame(0.5f, 0.0f, 0.0f));
        }
        step();
        assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    }
}

static void test_bus_off_recovery(void **state)
{
    (void)state;
    fx_init();
    steps(10);
    const agv_msg_heartbeat_t *hb = next_heartbeat();
    assert_int_equal(hb->warnings & (AGV_WARN_BUS_OFF_SEEN | AGV_WARN_CAN_PASSIVE), 0);
    g.in.bus_state = 3;
    g.in.bus_off_count = 1;
    unsigned recovers[8];
    unsigned n_rec = 0;
    unsigned hb_passive = 0;
    const unsigned hb0 = g.hb_count;
    for (unsigned k = 0; k < 450; k++) {
        step();
        if (g.out.can_recover) {
            assert_true(n_rec < 8u);
            recovers[n_rec++] = k;
        }
        if (g.hb_count > hb0 && (g.hb.warnings & AGV_WARN_CAN_PASSIVE) != 0u) {
            hb_passive++;
        }
    }
    /* First request 100 ms after bus-off, then every 100 ms. */
    assert_int_equal(n_rec, 4);
    for (unsigned j = 0; j < n_rec; j++) {
        assert_int_equal(recovers[j], 100u * (j + 1u));
    }
    assert_true(hb_passive > 0u);
    assert_true((g.hb.warnings & AGV_WARN_BUS_OFF_SEEN) != 0u);
    /* Recovered: no more requests; BUS_OFF_SEEN stays, CAN_PASSIVE goes. */
    g.in.bus_state = 0;
    for (unsigned k = 0; k < 300; k++) {
        step();
        assert_false(g.out.can_recover);
    }
    hb = next_heartbeat();
    assert_true((hb->warnings & AGV_WARN_BUS_OFF_SEEN) != 0u);
    assert_int_equal(hb->warnings & AGV_WARN_CAN_PASSIVE, 0);
    /* Bus-off does not stop the base by itself (the watchdog does). */
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
}

/* ---- findings of an independent fuzz campaign and review (each failed
 * before its fix) ------------------------------------------------------------ */

/* The limiter's coordinates of a wheel reference: (vx, vy, wz, slip). */
static void ref_coords(const float w[AGV_WHEEL_COUNT], double y[4])
{
    const agv_kinematics_t *kin = &g.node.control_cfg.kin;
    const agv_twist_t t = agv_kin_forward(kin, w);
    y[0] = t.vx_m_s;
    y[1] = t.vy_m_s;
    y[2] = t.wz_rad_s;
    y[3] = agv_kin_slip_residual(kin, w);
}

typedef struct {
    double worst_ref;       /* largest |W_ref| seen [rad/s] */
    double worst_rate_ratio; /* largest |rate| / its limit, any coordinate */
} ref_watch_t;

/* One tick of the invariants: no wheel reference beyond the wheel limit,
 * and no change faster than the limits of the space the tick ran in: per
 * wheel for a wheel command, per (vx, vy, wz, slip) coordinate otherwise
 * (the larger of acceleration and deceleration; the stop's own limits
 * while stopping). */
static void watch_ref(ref_watch_t *wt, const float prev[AGV_WHEEL_COUNT])
{
    const agv_params_t *p = &g.node.params;
    const float *w = g.node.last.wheel_ref_rad_s;
    for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
        wt->worst_ref = fmax(wt->worst_ref, fabs((double)w[i]));
    }
    double lim[4];
    double d[4];
    if ((g.node.last.limited_by & AGV_LIMIT_STOPPING) != 0u) {
        const double stop[4] = {p->stop_decel_m_s2, p->stop_decel_m_s2, p->stop_decel_rad_s2,
                                p->stop_decel_m_s2 / p->wheel_radius_m};
        memcpy(lim, stop, sizeof lim);
    } else if (g.node.intake.kind == AGV_CMD_WHEELS) {
        for (int i = 0; i < 4; i++) {
            lim[i] = fmax(p->wheel_accel_rad_s2, p->wheel_decel_rad_s2);
        }
    } else {
        const double tw[4] = {fmax(p->accel_x_m_s2, p->decel_x_m_s2),
                              fmax(p->accel_y_m_s2, p->decel_y_m_s2),
                              fmax(p->accel_wz_rad_s2, p->decel_wz_rad_s2),
                              fmax(p->wheel_accel_rad_s2, p->wheel_decel_rad_s2)};
        memcpy(lim, tw, sizeof lim);
    }
    if (g.node.intake.kind == AGV_CMD_WHEELS && (g.node.last.limited_by & AGV_LIMIT_STOPPING) == 0u) {
        for (int i = 0; i < 4; i++) {
            d[i] = (double)w[i] - (double)prev[i];
        }
    } else {
        double y0[4];
        double y1[4];
        ref_coords(prev, y0);
        ref_coords(w, y1);
        for (int i = 0; i < 4; i++) {
            d[i] = y1[i] - y0[i];
        }
    }
    for (int i = 0; i < 4; i++) {
        wt->worst_rate_ratio = fmax(wt->worst_rate_ratio, fabs(d[i]) / TICK_S / lim[i]);
    }
}

/* Finding 1: a wheel command that is not a rigid motion, (12, -12, -12,
 * -12) rad/s, then the watchdog stop, or then a twist: the switch of
 * paths used to drop the slip component in one tick (W3 -12 -> -17.9). */
static void test_kind_change_keeps_reference_within_limits(void **state)
{
    (void)state;
    for (int then_twist = 0; then_twist < 2; then_twist++) {
        agv_params_t p;
        agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
        fx_start(&p, true, 0u, 0); /* the shipped generator, not a plain ramp */
        g.ideal_plant = true;
        step();
        enable();
        const float w_cmd[AGV_WHEEL_COUNT] = {12.0f, -12.0f, -12.0f, -12.0f};
        ref_watch_t wt = {0.0, 0.0};
        float prev[AGV_WHEEL_COUNT] = {0};
        for (unsigned k = 0; k < 4000; k++) {
            if (k < 1500 && k % 20 == 0) {
                queue(wheel_frame(w_cmd));
            } else if (then_twist && k >= 1500 && k % 20 == 0) {
                queue(twist_frame(0.5f, 0.0f, 0.0f));
            }
            memcpy(prev, g.node.last.wheel_ref_rad_s, sizeof prev);
            step();
            assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
            watch_ref(&wt, prev);
        }
        print_message("wheel command (12,-12,-12,-12) then %s: largest |W_ref| %.3f rad/s, "
                      "largest rate %.3f of its limit\n",
                      then_twist ? "twist 0.5 m/s" : "watchdog stop", wt.worst_ref,
                      wt.worst_rate_ratio);
        assert_true(wt.worst_ref <= (double)p.wheel_limit_rad_s * (1.0 + 1e-6));
        assert_true(wt.worst_rate_ratio <= 1.02);
        /* and it got there: the twist's wheels, or standstill */
        const float *w = g.node.last.wheel_ref_rad_s;
        float w_twist[AGV_WHEEL_COUNT];
        agv_kin_inverse(&g.node.control_cfg.kin, (agv_twist_t){0.5f, 0.0f, 0.0f}, w_twist);
        for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
            assert_float_equal(w[i], then_twist ? w_twist[i] : 0.0f, 1e-3);
            assert_float_equal(fabsf(w_twist[i]), 0.5f / p.wheel_radius_m, 1e-4);
        }
    }
}

/* Finding 2: at the slowest legal tick (10 ms) all eleven messages fall
 * due in one tick; every one must go out at its period. */
static void test_telemetry_at_slow_ticks(void **state)
{
    (void)state;
    const uint32_t ticks_us[] = {7000u, 10000u};
    for (size_t c = 0; c < sizeof ticks_us / sizeof ticks_us[0]; c++) {
        agv_params_t p;
        agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
        p.control_period_us = (float)ticks_us[c];
        fx_init_with(&p, true, 0u, 0);
        assert_int_equal(g.node.faults, 0);
        steps(200);
        const unsigned n = 1000u;
        const tally_t t = run_tally(n);
        const double span_ms = n * ticks_us[c] / 1000.0;
        for (size_t k = 0; k < sizeof ten_ms_codes / sizeof ten_ms_codes[0]; k++) {
            assert_in_range(t.count[ten_ms_codes[k]], span_ms / 10.0 - 1.0, span_ms / 10.0 + 1.0);
        }
        assert_in_range(t.count[AGV_MSG_HEARTBEAT], span_ms / 100.0 - 1.0, span_ms / 100.0 + 1.0);
        assert_in_range(t.count[AGV_MSG_BUS_STATUS], span_ms / 100.0 - 1.0, span_ms / 100.0 + 1.0);
        assert_in_range(t.count[AGV_MSG_DIAG], span_ms / 100.0 - 1.0, span_ms / 100.0 + 1.0);
        assert_int_equal(g.node.tlm.tx_dropped, 0);
        print_message("tick %u us: at most %u frames per tick, none dropped\n",
                      (unsigned)ticks_us[c], t.max_per_tick);
        /* A PARAM_RSP in the fullest tick still fits. */
        assert_int_equal(param_call(AGV_CAN_OP_READ, P_KP, 0.0f).status, AGV_CAN_PST_OK);
        steps(50);
        assert_int_equal(g.node.tlm.tx_dropped, 0);
        /* A period shorter than the tick is refused, the old one kept. */
        const agv_msg_param_t r = param_call(AGV_CAN_OP_WRITE, 0x0902u, 5.0f);
        assert_int_equal(r.status, AGV_CAN_PST_OUT_OF_RANGE);
        assert_float_equal(r.value, 10.0f, 0.0f);
    }
    /* The stored tick counts too: 10 ms stored while 1 ms runs. */
    fx_init();
    step();
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, 0x0902u, 5.0f).status, AGV_CAN_PST_OK);
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, P_CONTROL_PERIOD, 10000.0f).status,
                     AGV_CAN_PST_OUT_OF_RANGE);
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, 0x0902u, 10.0f).status, AGV_CAN_PST_OK);
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, P_CONTROL_PERIOD, 10000.0f).status,
                     AGV_CAN_PST_OK);
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, 0x0902u, 5.0f).status,
                     AGV_CAN_PST_OUT_OF_RANGE);
    /* Stored values that break the rule: the node boots on factory values,
     * CONFIG. */
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    p.control_period_us = 10000.0f;
    p.period_wheel_ref_ms = 5.0f;
    fx_init_with(&p, true, 0u, 0);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_true((g.node.faults & AGV_FAULT_CONFIG) != 0u);
}

/* Finding 3: frames of the boot tick are handled as in IDLE. */
static void test_enable_in_boot_tick(void **state)
{
    (void)state;
    fx_init();
    assert_int_equal(g.node.state, AGV_CAN_STATE_BOOT);
    queue(mode_frame(AGV_CAN_MODE_ENABLE));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    assert_int_equal(g.node.intake.rejects.state, 0);
    /* with a fault present at boot it is FAULT, as from IDLE */
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    fx_init_with(&p, true, 0u, -EIO);
    queue(mode_frame(AGV_CAN_MODE_ENABLE));
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    assert_false(g.out.drive);
}

/* Finding 4: a message switched off for longer than half the clock's range
 * (35.8 min) comes back at once when switched on. */
static void test_telemetry_back_after_long_off(void **state)
{
    (void)state;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    p.control_period_us = 10000.0f; /* 36 minutes in 216 000 ticks */
    p.period_odom_ms = 0.0f;
    fx_init_with(&p, true, 0u, 0);
    const unsigned off_ticks = 2160000u / 10u; /* 2160 s > 2^31 us = 2147.5 s */
    for (unsigned k = 0; k < off_ticks; k++) {
        agv_node_step(&g.node, &g.in, &g.out);
    }
    assert_int_equal(param_call(AGV_CAN_OP_WRITE, 0x0909u, 10.0f).status, AGV_CAN_PST_OK);
    const tally_t t = run_tally(10);
    assert_in_range(t.count[AGV_MSG_ODOM_POSE], 9, 10);
}

/* Finding 5: a finite but absurd current is a sensor fault at once, and no
 * torque or force turns non-finite. */
static void test_absurd_current_is_a_sensor_fault(void **state)
{
    (void)state;
    const float readings[] = {5e36f, -5e36f, 3.0e4f};
    for (size_t c = 0; c < sizeof readings / sizeof readings[0]; c++) {
        fx_init();
        g.ideal_plant = true;
        step();
        enable();
        queue(twist_frame(0.3f, 0.0f, 0.0f));
        steps(100);
        g.in.current_a[1] = readings[c];
        step();
        assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
        assert_true((g.node.faults & AGV_FAULT_SENSOR) != 0u);
        assert_false(g.out.drive);
        for (unsigned k = 0; k < 30; k++) {
            const agv_control_output_t *o = &g.node.last;
            for (int i = 0; i < AGV_WHEEL_COUNT; i++) {
                assert_true(isfinite(o->torques.tau_d_nm[i]));
            }
            assert_true(isfinite(o->force.fx_n) && isfinite(o->force.fy_n) &&
                        isfinite(o->force.mz_nm));
            step();
        }
    }
    /* Beyond the over-current level but plausible: OVERCURRENT (debounced),
     * not SENSOR. */
    fx_init();
    step();
    g.in.current_a[1] = 9.0f * g.node.params.overcurrent_a;
    steps(3);
    assert_true((g.node.faults & AGV_FAULT_OVERCURRENT) != 0u);
    assert_int_equal(g.node.faults & AGV_FAULT_SENSOR, 0);
}

/* Finding 6: a transmitter stuck on one frame is not obeyed again after a
 * re-enable; any other counter is. */
static void test_no_replay_after_reenable(void **state)
{
    (void)state;
    fx_init();
    g.ideal_plant = true;
    step();
    enable();
    const agv_can_frame_t stuck = twist_frame_c(0.3f, 0.0f, 0.0f, false, 5u);
    queue(stuck);
    steps(50);
    assert_int_equal(g.node.intake.kind, AGV_CMD_TWIST_BODY);
    queue(mode_frame(AGV_CAN_MODE_DISABLE));
    steps(5);
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    enable();
    const uint32_t rej0 = g.node.intake.rejects.counter;
    for (unsigned k = 0; k < 300; k++) {
        if (k % 20 == 0) {
            queue(stuck);
        }
        step();
        assert_int_equal(g.node.intake.kind, AGV_CMD_STOP); /* never taken */
    }
    assert_int_equal(g.node.intake.rejects.counter - rej0, 15);
    assert_true(g.hb_valid && (g.hb.warnings & AGV_WARN_CMD_TIMEOUT) != 0u);
    /* A live sender (another counter) is obeyed. */
    queue(twist_frame_c(0.3f, 0.0f, 0.0f, false, 6u));
    steps(5);
    assert_int_equal(g.node.intake.kind, AGV_CMD_TWIST_BODY);
}

/* Finding 21 (the project's fuzzer): clear_faults and estop in one tick, in
 * either order: the estop stands. */
static void test_estop_wins_over_clear_in_one_tick(void **state)
{
    (void)state;
    for (int estop_first = 0; estop_first < 2; estop_first++) {
        fx_init();
        step();
        queue(mode_frame(AGV_CAN_MODE_ESTOP));
        step();
        assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
        if (estop_first) {
            queue(mode_frame(AGV_CAN_MODE_ESTOP));
            queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
        } else {
            queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
            queue(mode_frame(AGV_CAN_MODE_ESTOP));
        }
        step();
        assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
        assert_true((g.node.faults & AGV_FAULT_ESTOP_CMD) != 0u);
        /* a clear alone, later, clears it */
        queue(mode_frame(AGV_CAN_MODE_CLEAR_FAULTS));
        step();
        assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_boot_to_idle),
        cmocka_unit_test(test_boot_warnings_reported),
        cmocka_unit_test(test_can_init_fault_is_persistent),
        cmocka_unit_test(test_config_fault),
        cmocka_unit_test(test_mode_transitions),
        cmocka_unit_test(test_estop_input),
        cmocka_unit_test(test_e2e_bad_crc),
        cmocka_unit_test(test_e2e_counter),
        cmocka_unit_test(test_e2e_resync_after_silence),
        cmocka_unit_test(test_e2e_disabled_by_parameter),
        cmocka_unit_test(test_dlc_unknown_and_foreign),
        cmocka_unit_test(test_rx_max_per_tick),
        cmocka_unit_test(test_can_filter),
        cmocka_unit_test(test_watchdog_timeout_and_resume),
        cmocka_unit_test(test_watchdog_timeout_parameter_and_latch),
        cmocka_unit_test(test_twist_in_idle_not_applied),
        cmocka_unit_test(test_mode_frames_do_not_revive_a_stale_twist),
        cmocka_unit_test(test_clock_wrap),
        cmocka_unit_test(test_slow_replay_is_rejected),
        cmocka_unit_test(test_wheel_cmd_and_clamp),
        cmocka_unit_test(test_param_read_every_entry),
        cmocka_unit_test(test_param_write_statuses),
        cmocka_unit_test(test_param_save_and_restore),
        cmocka_unit_test(test_control_period_write_keeps_tick),
        cmocka_unit_test(test_telemetry_schedule),
        cmocka_unit_test(test_telemetry_period_change),
        cmocka_unit_test(test_heartbeat_counter_and_content),
        cmocka_unit_test(test_telemetry_content),
        cmocka_unit_test(test_supply_and_sensor_faults),
        cmocka_unit_test(test_undervoltage_debounced),
        cmocka_unit_test(test_overcurrent_debounce),
        cmocka_unit_test(test_stall),
        cmocka_unit_test(test_tracking_fault),
        cmocka_unit_test(test_no_stall_when_moving),
        cmocka_unit_test(test_bus_off_recovery),
        cmocka_unit_test(test_kind_change_keeps_reference_within_limits),
        cmocka_unit_test(test_telemetry_at_slow_ticks),
        cmocka_unit_test(test_enable_in_boot_tick),
        cmocka_unit_test(test_telemetry_back_after_long_off),
        cmocka_unit_test(test_absurd_current_is_a_sensor_fault),
        cmocka_unit_test(test_no_replay_after_reenable),
        cmocka_unit_test(test_missed_ticks),
        cmocka_unit_test(test_estop_wins_over_clear_in_one_tick),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
