/*
 * CANopen NMT, heartbeat producer and consumer, error behaviour (0x1029)
 * and EMCY (0x1001, 0x1003, 0x1014, 0x1015), against CiA 301: NMT commands
 * [cs, node-id], heartbeat states 0x00/0x04/0x05/0x7F, EMCY frames
 * [code LE, error register, manufacturer bytes], error codes 0x8130,
 * 0x0000 (error reset). Master: tests/unit/support/co_fixture.c.
 */
#include "support/test_support.h"

#include <string.h>

#include "support/co_fixture.h"

#define DRIVE1 COF_DRIVE(1)
#define MASTER 0x01u

static uint16_t hb_id(uint8_t node) { return (uint16_t)(0x700u + node); }

static void test_nmt_states_in_the_heartbeat(void **state)
{
    (void)state;
    cof_init();
    cof_write_ok(DRIVE1, 0x1017, 0, 10, 2); /* heartbeat every 10 ms */
    cof_clear();
    cof_steps(20);
    assert_int_equal(cof_last(hb_id(DRIVE1))->data[0], 0x7F);
    cof_nmt(0x01, DRIVE1); /* start */
    cof_clear();
    cof_steps(20);
    assert_int_equal(cof_last(hb_id(DRIVE1))->data[0], 0x05);
    cof_nmt(0x02, 0); /* stop all */
    cof_clear();
    cof_steps(20);
    assert_int_equal(cof_last(hb_id(DRIVE1))->data[0], 0x04);
    for (unsigned k = 0; k < AGV_CO_NODES; k++) {
        assert_int_equal(cof.co.node[k].nmt, AGV_CO_NMT_STOPPED);
    }
    cof_nmt(0x80, DRIVE1); /* pre-operational */
    cof_clear();
    cof_steps(20);
    assert_int_equal(cof_last(hb_id(DRIVE1))->data[0], 0x7F);
    /* Another node's command changes nothing here. */
    cof_nmt(0x01, 0x05);
    assert_int_equal(cof.co.node[1].nmt, AGV_CO_NMT_PRE_OPERATIONAL);
    /* Malformed: wrong length, unknown command. */
    const uint32_t before = cof.co.rejects.nmt;
    cof_send8(0x000, 1, 0x01, 0, 0, 0, 0, 0, 0, 0);
    cof_send8(0x000, 2, 0x03, DRIVE1, 0, 0, 0, 0, 0, 0);
    cof_step();
    assert_int_equal(cof.co.rejects.nmt, before + 2u);
    assert_int_equal(cof.co.node[1].nmt, AGV_CO_NMT_PRE_OPERATIONAL);
}

static void test_heartbeat_period(void **state)
{
    (void)state;
    cof_init();
    cof_write_ok(COF_VEHICLE, 0x1017, 0, 100, 2);
    cof_steps(5);
    cof_clear();
    cof_steps(1000);
    assert_int_equal(cof_count(hb_id(COF_VEHICLE)), 10);
    /* The other nodes keep their default of 1000 ms. */
    assert_int_equal(cof_count(hb_id(DRIVE1)), 1);
    cof_write_ok(COF_VEHICLE, 0x1017, 0, 0, 2); /* off */
    cof_clear();
    cof_steps(500);
    assert_int_equal(cof_count(hb_id(COF_VEHICLE)), 0);
}

static void heartbeat_from_master(void) { cof_send8(hb_id(MASTER), 1, 0x05, 0, 0, 0, 0, 0, 0, 0); }

static void test_heartbeat_consumer_and_emcy(void **state)
{
    (void)state;
    cof_init();
    cof_nmt(0x01, 0);
    cof_write_ok(DRIVE1, 0x1016, 1, MASTER << 16 | 100u, 4);
    cof_expect(DRIVE1, 0x1016, 0, 2);
    cof_expect(DRIVE1, 0x1016, 1, MASTER << 16 | 100u);
    /* Monitoring starts with the first heartbeat. */
    cof_clear();
    cof_steps(300);
    assert_int_equal(cof_count(0x80 + DRIVE1), 0);
    for (unsigned k = 0; k < 5; k++) {
        heartbeat_from_master();
        cof_steps(50);
    }
    assert_int_equal(cof_count(0x80 + DRIVE1), 0);
    heartbeat_from_master(); /* the last one, taken at this tick */
    cof_step();
    cof_clear();
    cof_steps(99);
    assert_int_equal(cof_count(0x80 + DRIVE1), 0);
    cof_steps(1); /* 100 ms after it */
    const agv_can_frame_t *e = cof_last(0x80 + DRIVE1);
    assert_non_null(e);
    assert_int_equal(e->dlc, 8);
    assert_int_equal(e->data[0] | e->data[1] << 8, 0x8130);
    assert_int_equal(e->data[2], 0x11); /* generic + communication */
    cof_expect(DRIVE1, 0x1001, 0, 0x11);
    cof_expect(DRIVE1, 0x1003, 0, 1);
    cof_expect(DRIVE1, 0x1003, 1, 0x8130);
    /* Error behaviour 0: operational -> pre-operational. */
    assert_int_equal(cof.co.node[1].nmt, AGV_CO_NMT_PRE_OPERATIONAL);
    assert_int_equal(cof.co.node[2].nmt, AGV_CO_NMT_OPERATIONAL); /* not consuming */
    /* The heartbeat comes back: error reset. */
    cof_clear();
    heartbeat_from_master();
    cof_step();
    e = cof_last(0x80 + DRIVE1);
    assert_non_null(e);
    assert_int_equal(e->data[0] | e->data[1] << 8, 0x0000);
    assert_int_equal(e->data[2], 0x00);
    cof_expect(DRIVE1, 0x1001, 0, 0);
    /* Clearing the history: only 0 may be written. */
    cof_write_ok(DRIVE1, 0x1003, 0, 0, 1);
    cof_expect(DRIVE1, 0x1003, 0, 0);
}

static void test_error_behaviour_stopped_and_no_change(void **state)
{
    (void)state;
    cof_init();
    cof_nmt(0x01, 0);
    cof_write_ok(DRIVE1, 0x1016, 1, MASTER << 16 | 50u, 4);
    cof_write_ok(DRIVE1, 0x1029, 1, 2, 1); /* to stopped */
    cof_write_ok(COF_DRIVE(2), 0x1016, 1, MASTER << 16 | 50u, 4);
    cof_write_ok(COF_DRIVE(2), 0x1029, 1, 1, 1); /* no change */
    heartbeat_from_master();
    cof_steps(60);
    assert_int_equal(cof.co.node[1].nmt, AGV_CO_NMT_STOPPED);
    assert_int_equal(cof.co.node[2].nmt, AGV_CO_NMT_OPERATIONAL);
    /* EMCY is not sent in stopped, but the error is recorded. */
    assert_int_equal(cof.co.node[1].errors & (1u << 16), 1u << 16);
}

static void test_consumer_entry_rules(void **state)
{
    (void)state;
    cof_init();
    cof_write_ok(DRIVE1, 0x1016, 1, 0x00050064u, 4);
    assert_int_equal(cof_sdo_write(DRIVE1, 0x1016, 2, 0x00050032u, 4), 0x06040043); /* dup */
    assert_int_equal(cof_sdo_write(DRIVE1, 0x1016, 2, 0x01060032u, 4), 0x06090030);
    cof_write_ok(DRIVE1, 0x1016, 2, 0x00060032u, 4);
    cof_write_ok(DRIVE1, 0x1016, 1, 0, 4);
    cof_write_ok(DRIVE1, 0x1016, 2, 0x00050032u, 4); /* the other one is free again */
}

static void test_emcy_inhibit_time(void **state)
{
    (void)state;
    cof_init();
    cof_nmt(0x01, 0);
    cof_write_ok(DRIVE1, 0x1015, 0, 500, 2); /* 50 ms */
    cof_clear();
    /* Two errors at once: the second EMCY waits for the inhibit time. */
    cof.view.faults = 0x0018; /* under- and over-voltage bits */
    cof_step();
    assert_int_equal(cof_count(0x80 + DRIVE1), 1);
    assert_int_equal(cof_last(0x80 + DRIVE1)->data[0] | cof_last(0x80 + DRIVE1)->data[1] << 8,
                     0x3220);
    cof_steps(48);
    assert_int_equal(cof_count(0x80 + DRIVE1), 1);
    cof_steps(3);
    assert_int_equal(cof_count(0x80 + DRIVE1), 2);
    const agv_can_frame_t *e = cof_last(0x80 + DRIVE1);
    assert_int_equal(e->data[0] | e->data[1] << 8, 0x3210);
    assert_int_equal(e->data[2], 0x05); /* generic + voltage */
    assert_int_equal(e->data[3] | e->data[4] << 8, 0x0018);
    cof_expect(DRIVE1, 0x1003, 0, 2);
    cof_expect(DRIVE1, 0x1003, 1, 0x3210); /* newest first */
    cof_expect(DRIVE1, 0x1003, 2, 0x3220);
}

static void test_reset_communication_and_node(void **state)
{
    (void)state;
    cof_init();
    cof_write_ok(DRIVE1, 0x1017, 0, 77, 2);
    cof_write_ok(DRIVE1, 0x6007, 0, 3, 2);
    cof_write_ok(COF_DRIVE(2), 0x1017, 0, 88, 2);
    cof_clear();
    cof_nmt(0x82, DRIVE1); /* reset communication */
    cof_step();            /* completes without a stored image */
    const agv_can_frame_t *b = cof_last(hb_id(DRIVE1));
    assert_non_null(b);
    assert_int_equal(b->data[0], 0x00);
    assert_null(cof_last(hb_id(COF_DRIVE(2))));
    cof_expect(DRIVE1, 0x1017, 0, 1000);
    cof_expect(DRIVE1, 0x6007, 0, 3); /* application objects stay */
    cof_expect(COF_DRIVE(2), 0x1017, 0, 88);
    cof_nmt(0x81, DRIVE1); /* reset node */
    cof_step();
    cof_expect(DRIVE1, 0x6007, 0, 1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_nmt_states_in_the_heartbeat),
        cmocka_unit_test(test_heartbeat_period),
        cmocka_unit_test(test_heartbeat_consumer_and_emcy),
        cmocka_unit_test(test_error_behaviour_stopped_and_no_change),
        cmocka_unit_test(test_consumer_entry_rules),
        cmocka_unit_test(test_emcy_inhibit_time),
        cmocka_unit_test(test_reset_communication_and_node),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
