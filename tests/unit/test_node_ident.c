/*
 * The node's identification mode (src/node_ident.c) through agv_node_step(),
 * the way the application drives it: frames in (built with the codec, with
 * alive counters and CRCs as a host sends them), sensor readings of four
 * test drives (tests/unit/support/drive_sim.h) in, bridge commands out,
 * telemetry decoded with the codec.
 *
 * Truth: the protocol as docs/can-protocol.md states it (IDENTIFY only from
 * IDLE, kept alive by repeated MODE identify, ended by any other MODE_CMD,
 * e-stop, a fault or the keep-alive's expiry; bridges driven only while the
 * run drives them; results into the live parameters, not stored), the
 * drives' own values, and the design rule by hand.
 */
#include "support/test_support.h"

#include <string.h>

#include "agv/motor_ident.h"
#include "agv/node.h"
#include "support/drive_sim.h"

#define NODE 1u
#define DT 1e-3

typedef struct {
    agv_node_t node;
    agv_node_input_t in;
    agv_node_output_t out;
    agv_can_frame_t rx[8];
    uint8_t rx_n;
    uint8_t ctr_mode;
    drive_rig_t rig;
    agv_params_t params;
    /* telemetry seen */
    agv_msg_ident_status_t status;
    unsigned status_count;
    bool result_seen[AGV_WHEEL_COUNT][AGV_IDV_COUNT];
    agv_msg_ident_result_t result[AGV_WHEEL_COUNT][AGV_IDV_COUNT];
    agv_msg_heartbeat_t hb;
    bool save_asked;
    bool drove_outside;             /* bridges driven while not ENABLED/IDENTIFY */
    double peak_i;
} fx_t;

static fx_t g;

static void fx_init(void)
{
    memset(&g, 0, sizeof g);
    agv_params_load_preset(&g.params, AGV_PRESET_DEFAULT);
    agv_node_init(&g.node, &g.params, true, AGV_PRESET_DEFAULT, 0u, 0);
    drive_rig_init(&g.rig, &g.params);
    g.in.supply_v = 24.0f;
}

static void queue_mode(agv_can_mode_t mode, uint8_t motors)
{
    const agv_msg_mode_cmd_t m = {.mode = mode, .counter = g.ctr_mode++, .motors = motors};
    assert_true(agv_encode_mode_cmd(&m, NODE, &g.rx[g.rx_n]) >= 0);
    g.rx_n++;
}

static void step(void)
{
    drive_rig_read(&g.rig, g.in.encoder_counts, g.in.current_a);
    g.in.rx = g.rx;
    g.in.rx_count = g.rx_n;
    agv_node_step(&g.node, &g.in, &g.out);
    g.rx_n = 0;
    const bool may_drive = g.node.state == AGV_CAN_STATE_ENABLED ||
                           g.node.state == AGV_CAN_STATE_IDENTIFY;
    g.drove_outside = g.drove_outside || (g.out.drive && !may_drive);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        drive_rig_apply(&g.rig, k, g.out.drive, g.out.duty[k], DT);
        g.peak_i = fmax(g.peak_i, fabs(g.rig.d[k].i));
    }
    g.save_asked = g.save_asked || g.out.save_params;
    for (uint8_t k = 0; k < g.out.tx_count; k++) {
        const agv_can_frame_t *f = &g.out.tx[k];
        agv_msg_code_t code;
        uint8_t node;
        if (agv_can_parse_id(f->id, &node, &code) != 0) {
            continue; /* CANopen's (heartbeat, boot-up): not protocol v1 */
        }
        if (code == AGV_MSG_IDENT_STATUS) {
            assert_int_equal(agv_decode_ident_status(f, &g.status), 0);
            g.status_count++;
        } else if (code == AGV_MSG_IDENT_RESULT) {
            agv_msg_ident_result_t r;
            assert_int_equal(agv_decode_ident_result(f, &r), 0);
            g.result[r.motor][r.item] = r;
            g.result_seen[r.motor][r.item] = true;
        } else if (code == AGV_MSG_HEARTBEAT) {
            assert_int_equal(agv_decode_heartbeat(f, &g.hb), 0);
        }
    }
}

/* Steps n ticks, the host repeating MODE identify every 50 ms. */
static void run_keepalive(unsigned n)
{
    for (unsigned t = 0; t < n; t++) {
        if (t % 50u == 49u) {
            queue_mode(AGV_CAN_MODE_IDENTIFY, 0u);
        }
        step();
    }
}

static void start_identify(uint8_t motors)
{
    step(); /* BOOT -> IDLE */
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    queue_mode(AGV_CAN_MODE_IDENTIFY, motors);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDENTIFY);
}

/* ---- entering ---------------------------------------------------------------------- */

static void test_only_from_idle(void **state)
{
    (void)state;
    fx_init();
    step();
    queue_mode(AGV_CAN_MODE_ENABLE, 0u);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    const uint32_t refused = g.node.intake.rejects.state;
    queue_mode(AGV_CAN_MODE_IDENTIFY, 0u);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED); /* refused while enabled */
    assert_int_equal(g.node.intake.rejects.state, refused + 1u);
    queue_mode(AGV_CAN_MODE_ESTOP, 0u);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT);
    queue_mode(AGV_CAN_MODE_IDENTIFY, 0u);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_FAULT); /* and in FAULT */
    assert_int_equal(g.node.intake.rejects.state, refused + 2u);
    assert_false(g.drove_outside);
}

/* ---- a whole run ---------------------------------------------------------------------- */

static void test_full_run_applies(void **state)
{
    (void)state;
    fx_init();
    start_identify(0u);
    assert_int_equal(g.node.ident.cfg.motor_mask, 0x0Fu);
    run_keepalive(3000u);
    assert_int_equal(g.node.ident.run.status, AGV_IDENT_DONE);
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDENTIFY); /* until the host lets go */
    assert_int_equal(g.hb.state, AGV_CAN_STATE_IDENTIFY);
    assert_false(g.out.drive);
    assert_true(g.peak_i < (double)g.params.ident_current_a);
    assert_true(g.status_count > 40u);
    assert_int_equal(g.status.status, AGV_IDENT_DONE);
    assert_int_equal(g.status.progress_pct, 100u);
    assert_int_equal(g.status.applied, 1u);
    assert_int_equal(g.status.flags[1], AGV_IDENT_F_REVERSED);
    assert_int_equal(g.status.motors, 0x0Fu);
    /* Every value of every motor was reported, against the drives. */
    double mean_r = 0.0, mean_ke = 0.0, mean_j = 0.0, mean_b = 0.0, mean_l = 0.0;
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const drive_t *d = &g.rig.d[k];
        for (int v = 0; v < AGV_IDV_COUNT; v++) {
            assert_true(g.result_seen[k][v]);
            assert_int_equal(g.result[k][v].valid, 1u);
            assert_true(g.result[k][v].quality_pct < 5.0f);
        }
        assert_near(g.result[k][AGV_IDV_R].value, d->r, 0.005 * d->r);
        assert_near(g.result[k][AGV_IDV_J].value, d->j, 0.005 * d->j);
        mean_r += d->r / 4.0;
        mean_l += d->l / 4.0;
        mean_ke += d->ke / 4.0;
        mean_j += d->j / 4.0;
        mean_b += d->b / 4.0;
    }
    /* The live parameters: the mean model, the loop of the design rule,
     * W2's motor bit; nothing stored. */
    const agv_params_t *p = &g.node.params;
    const double iw = 0.5 * 2.0 * 0.0762 * 0.0762;
    assert_near(p->motor_r_ohm, mean_r, 0.005 * mean_r);
    assert_near(p->motor_l_h, mean_l, 0.01 * mean_l);
    assert_near(p->motor_ke_v_s_rad, mean_ke, 0.001 * mean_ke);
    assert_near(p->motor_j_kg_m2, mean_j - iw, 0.006 * mean_j);
    assert_near(p->motor_b_nm_s_rad, mean_b, 0.01 * mean_b);
    const double kt = (double)p->motor_kt_nm_a;
    const double a0 = (double)p->motor_ke_v_s_rad + (double)p->motor_r_ohm * (double)p->motor_b_nm_s_rad / kt;
    const double a1 = (((double)p->motor_j_kg_m2 + iw) * (double)p->motor_r_ohm +
                       (double)p->motor_b_nm_s_rad * (double)p->motor_l_h) / kt;
    assert_near(p->pid_kp, 100.0 * a1, 1e-4 * 100.0 * a1);
    assert_near(p->pid_ki, 100.0 * a0, 1e-4 * 100.0 * a0);
    assert_near(p->pid_feedforward, 3.0, 0.0);
    assert_near(p->motor_polarity_mask, 2.0, 0.0);
    assert_near(g.node.control_cfg.motor_polarity[1], -1.0, 0.0);
    /* Each wheel's own rows: its drive's model and the loop designed for it,
     * in that wheel's control configuration only. */
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        const drive_t *d = &g.rig.d[k];
        const double rk = (double)agv_param_wheel(p, AGV_WP_MOTOR_R, k);
        const double jk = (double)agv_param_wheel(p, AGV_WP_MOTOR_J, k);
        const double kek = (double)agv_param_wheel(p, AGV_WP_MOTOR_KE, k);
        const double ktk = (double)agv_param_wheel(p, AGV_WP_MOTOR_KT, k);
        const double bk = (double)agv_param_wheel(p, AGV_WP_MOTOR_B, k);
        const double lk = (double)agv_param_wheel(p, AGV_WP_MOTOR_L, k);
        assert_true(*agv_param_wheel_row((agv_params_t *)(uintptr_t)p, AGV_WP_MOTOR_R, k) != 0.0f);
        assert_near(rk, d->r, 0.005 * d->r);
        assert_near(jk, d->j - iw, 0.006 * d->j);
        assert_near(kek, d->ke, 0.001 * d->ke);
        const double a0k = kek + rk * bk / ktk;
        const double a1k = ((jk + iw) * rk + bk * lk) / ktk;
        assert_near(agv_param_wheel(p, AGV_WP_PID_KP, k), 100.0 * a1k, 1e-4 * 100.0 * a1k);
        assert_near(agv_param_wheel(p, AGV_WP_PID_KI, k), 100.0 * a0k, 1e-4 * 100.0 * a0k);
        assert_true(g.node.control_cfg.wheel_motor[k].resistance_ohm == (float)rk);
        assert_true(g.node.control_cfg.pid[k].kp_v_s_rad == agv_param_wheel(p, AGV_WP_PID_KP, k));
    }
    assert_false(g.save_asked);
    /* Disable: back to IDLE, bridges open. */
    queue_mode(AGV_CAN_MODE_DISABLE, 0u);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_IDLE);
    assert_false(g.out.drive);
    assert_false(g.drove_outside);
}

/* ---- aborts ---------------------------------------------------------------------------- */

typedef enum {
    END_DISABLE, END_ENABLE, END_CLEAR, END_ESTOP_CMD, END_ESTOP_INPUT, END_SUPPLY, END_TICK,
    END_SILENCE
} end_t;

static void abort_case(end_t how, agv_can_ctrl_state_t state_after, agv_ident_abort_t why)
{
    fx_init();
    start_identify(0x05u);
    assert_int_equal(g.node.ident.cfg.motor_mask, 0x05u);
    run_keepalive(900u); /* into the levels */
    assert_int_equal(g.node.ident.run.status, AGV_IDENT_RUNNING);
    assert_true(g.out.drive);
    const double w_before = fabs(g.rig.d[0].w);
    switch (how) {
    case END_DISABLE:
        queue_mode(AGV_CAN_MODE_DISABLE, 0u);
        break;
    case END_ENABLE:
        queue_mode(AGV_CAN_MODE_ENABLE, 0u);
        break;
    case END_CLEAR:
        queue_mode(AGV_CAN_MODE_CLEAR_FAULTS, 0u);
        break;
    case END_ESTOP_CMD:
        queue_mode(AGV_CAN_MODE_ESTOP, 0u);
        break;
    case END_ESTOP_INPUT:
        g.in.estop_input = true;
        break;
    case END_SUPPLY:
        g.in.supply_v = 15.0f;
        g.rig.supply_v = 15.0;
        break;
    case END_TICK:
        g.in.tick_late = true;
        g.in.ticks_missed = 2u; /* two at once: FAULT TICK */
        break;
    case END_SILENCE:
    default:
        break;
    }
    /* cmd_timeout_ms = 100; UNDERVOLTAGE needs 5 ticks below the threshold
     * (docs/can-protocol.md, the fault table) */
    const unsigned n = how == END_SILENCE ? 101u : how == END_SUPPLY ? 5u : 1u;
    for (unsigned t = 0; t < n; t++) {
        step();
        g.in.tick_late = false;
        g.in.ticks_missed = 0u;
    }
    assert_int_equal(g.node.state, state_after);
    assert_int_equal(g.node.ident.run.status, AGV_IDENT_ABORTED);
    assert_int_equal(g.node.ident.run.abort, why);
    assert_false(g.out.drive);
    assert_false(g.node.ident.applied);
    for (unsigned t = 0; t < 60u; t++) {
        step();
        assert_false(g.out.drive);
    }
    assert_int_equal(g.status.status, AGV_IDENT_ABORTED);
    assert_int_equal(g.status.abort_reason, why);
    assert_true(w_before > 0.5);
    assert_false(g.drove_outside);
    /* Reported for a second, then quiet. */
    const unsigned count = g.status_count;
    for (unsigned t = 0; t < 1100u; t++) {
        step();
    }
    assert_true(g.status_count <= count + 19u);
    const unsigned later = g.status_count;
    for (unsigned t = 0; t < 200u; t++) {
        step();
    }
    assert_int_equal(g.status_count, later);
}

static void test_abort_disable(void **state)
{
    (void)state;
    abort_case(END_DISABLE, AGV_CAN_STATE_IDLE, AGV_IDENT_ABORT_REQUEST);
}

static void test_abort_enable(void **state)
{
    (void)state;
    abort_case(END_ENABLE, AGV_CAN_STATE_IDLE, AGV_IDENT_ABORT_REQUEST);
    assert_int_equal(g.node.intake.rejects.state, 1u); /* stopped, not enabled */
}

static void test_abort_clear(void **state)
{
    (void)state;
    abort_case(END_CLEAR, AGV_CAN_STATE_IDLE, AGV_IDENT_ABORT_REQUEST);
}

static void test_abort_estop_cmd(void **state)
{
    (void)state;
    abort_case(END_ESTOP_CMD, AGV_CAN_STATE_FAULT, AGV_IDENT_ABORT_ESTOP);
    assert_true((g.node.faults & AGV_FAULT_ESTOP_CMD) != 0u);
}

static void test_abort_estop_input(void **state)
{
    (void)state;
    abort_case(END_ESTOP_INPUT, AGV_CAN_STATE_FAULT, AGV_IDENT_ABORT_ESTOP);
    assert_true((g.node.faults & AGV_FAULT_ESTOP_INPUT) != 0u);
}

/* A node fault the identification cannot see itself (two ticks missed). */
static void test_abort_fault(void **state)
{
    (void)state;
    abort_case(END_TICK, AGV_CAN_STATE_FAULT, AGV_IDENT_ABORT_FAULT);
    assert_true((g.node.faults & AGV_FAULT_TICK) != 0u);
}

/* The supply falls below the identification's minimum: the run stops at
 * once on its own check, and the node latches UNDERVOLTAGE after its
 * debounce. */
static void test_abort_supply(void **state)
{
    (void)state;
    abort_case(END_SUPPLY, AGV_CAN_STATE_FAULT, AGV_IDENT_ABORT_SUPPLY);
    assert_true((g.node.faults & AGV_FAULT_UNDERVOLTAGE) != 0u);
}

static void test_abort_watchdog(void **state)
{
    (void)state;
    abort_case(END_SILENCE, AGV_CAN_STATE_IDLE, AGV_IDENT_ABORT_WATCHDOG);
    assert_int_equal(g.node.sup.cmd_timeouts, 1u);
}

/* Disable and enable in one tick while identifying (a fuzz_node finding):
 * the run ends, the node is ENABLED and its speed loops own that tick's
 * bridges (the aborted run must not switch them off). */
static void test_disable_enable_one_tick(void **state)
{
    (void)state;
    fx_init();
    start_identify(0u);
    run_keepalive(900u);
    assert_int_equal(g.node.ident.run.status, AGV_IDENT_RUNNING);
    queue_mode(AGV_CAN_MODE_DISABLE, 0u);
    queue_mode(AGV_CAN_MODE_ENABLE, 0u);
    step();
    assert_int_equal(g.node.state, AGV_CAN_STATE_ENABLED);
    assert_int_equal(g.node.ident.run.status, AGV_IDENT_ABORTED);
    assert_int_equal(g.node.ident.run.abort, AGV_IDENT_ABORT_REQUEST);
    assert_true(g.out.drive);
    for (int k = 0; k < AGV_WHEEL_COUNT; k++) {
        assert_true(g.out.duty[k] == g.node.last.duty[k]);
    }
    assert_false(g.drove_outside);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_only_from_idle),  cmocka_unit_test(test_full_run_applies),
        cmocka_unit_test(test_abort_disable),   cmocka_unit_test(test_abort_enable),
        cmocka_unit_test(test_abort_clear),     cmocka_unit_test(test_abort_estop_cmd),
        cmocka_unit_test(test_abort_estop_input), cmocka_unit_test(test_abort_fault),
        cmocka_unit_test(test_abort_supply),
        cmocka_unit_test(test_abort_watchdog), cmocka_unit_test(test_disable_enable_one_tick),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
