/*
 * CANopen PDOs and SYNC against CiA 301 and the default connection set of
 * docs/canopen.md: default COB-IDs and mappings, synchronous RPDOs taking
 * effect at the next SYNC, TPDOs on every n-th SYNC, event-driven TPDOs
 * with event timer and inhibit time, the remapping procedure and its
 * aborts, RPDO length errors (EMCY 0x8210 / 0x8220) and the RPDO deadline
 * (EMCY 0x8250). Master: tests/unit/support/co_fixture.c.
 */
#include "support/test_support.h"

#include <string.h>

#include "support/co_fixture.h"

#define DRIVE1 COF_DRIVE(1)

static uint16_t emcy_code(const agv_can_frame_t *f) { return (uint16_t)(f->data[0] | f->data[1] << 8); }

static void test_default_connection_set(void **state)
{
    (void)state;
    cof_init();
    cof_expect(DRIVE1, 0x1400, 0, 5);
    cof_expect(DRIVE1, 0x1400, 1, 0x200u + DRIVE1);
    cof_expect(DRIVE1, 0x1400, 2, 1);
    cof_expect(DRIVE1, 0x1401, 1, 0x80000300u + DRIVE1);
    cof_expect(DRIVE1, 0x1600, 0, 2);
    cof_expect(DRIVE1, 0x1600, 1, 0x60400010);
    cof_expect(DRIVE1, 0x1600, 2, 0x60FF0020);
    cof_expect(DRIVE1, 0x1800, 1, 0x40000180u + DRIVE1);
    cof_expect(DRIVE1, 0x1800, 2, 1);
    cof_expect(DRIVE1, 0x1A00, 0, 2);
    cof_expect(DRIVE1, 0x1A00, 1, 0x60410010);
    cof_expect(DRIVE1, 0x1A00, 2, 0x606C0020);
    cof_expect(DRIVE1, 0x1801, 1, 0xC0000280u + DRIVE1);
    cof_expect(COF_VEHICLE, 0x1600, 4, 0x20000408);
    cof_expect(COF_VEHICLE, 0x1400, 2, 255);
    cof_expect(COF_VEHICLE, 0x1803, 1, 0x40000480u + COF_VEHICLE);
    cof_expect(COF_VEHICLE, 0x1A03, 4, 0x20040410);
}

/* RPDO1 of drive 1 (controlword, target) in operational: held until SYNC. */
static void test_sync_rpdo_takes_effect_at_sync(void **state)
{
    (void)state;
    cof_init();
    cof_send8(0x200 + DRIVE1, 6, 0x06, 0x00, 0xE8, 0x03, 0, 0, 0, 0);
    cof_step();
    cof_sync();
    cof_expect(DRIVE1, 0x6040, 0, 0); /* pre-operational: no PDO */
    cof_nmt(0x01, 0);
    cof_send8(0x200 + DRIVE1, 6, 0x06, 0x00, 0xE8, 0x03, 0, 0, 0, 0); /* shutdown, 1000 */
    cof_step();
    cof_expect(DRIVE1, 0x6040, 0, 0);
    cof_expect(DRIVE1, 0x60FF, 0, 0);
    cof_sync();
    cof_expect(DRIVE1, 0x6040, 0, 6);
    cof_expect(DRIVE1, 0x60FF, 0, 1000);
    assert_int_equal(cof_state_of(cof_statusword(1)), AGV_CO_402_READY_TO_SWITCH_ON);
}

static void test_rpdo_length_errors(void **state)
{
    (void)state;
    cof_init();
    cof_nmt(0x01, 0);
    cof_clear();
    cof_send8(0x200 + DRIVE1, 5, 0x06, 0x00, 0xE8, 0x03, 0, 0, 0, 0);
    cof_step();
    cof_sync();
    assert_non_null(cof_last(0x80 + DRIVE1));
    assert_int_equal(emcy_code(cof_last(0x80 + DRIVE1)), 0x8210);
    cof_expect(DRIVE1, 0x6040, 0, 0);
    cof_clear();
    cof_send8(0x200 + DRIVE1, 8, 0x06, 0x00, 0xE8, 0x03, 0, 0, 0, 0);
    cof_step();
    cof_sync();
    assert_non_null(cof_last(0x80 + DRIVE1));
    assert_int_equal(emcy_code(cof_last(0x80 + DRIVE1)), 0x8220);
    cof_expect(DRIVE1, 0x6040, 0, 0);
    assert_int_equal(cof.co.rejects.pdo, 2);
    /* A good one clears both: error reset. */
    cof_clear();
    cof_send8(0x200 + DRIVE1, 6, 0x06, 0x00, 0, 0, 0, 0, 0, 0);
    cof_step();
    assert_int_equal(emcy_code(cof_last(0x80 + DRIVE1)), 0x0000);
    /* A vehicle twist with an out-of-range frame selector: never applied. */
    cof_send8(0x200 + COF_VEHICLE, 7, 0x64, 0, 0, 0, 0, 0, 7, 0);
    cof_step();
    cof_expect(COF_VEHICLE, 0x2000, 1, 0);
    assert_int_equal(cof.co.rejects.pdo, 3);
}

static void test_tpdo_on_sync(void **state)
{
    (void)state;
    cof_init();
    cof_nmt(0x01, 0);
    cof.ctl.wheel_rad_s[0] = 1.234f;
    cof_clear();
    cof_sync();
    const agv_can_frame_t *t = cof_last(0x180 + DRIVE1);
    assert_non_null(t);
    assert_int_equal(t->dlc, 6);
    const uint16_t sw = (uint16_t)(t->data[0] | t->data[1] << 8);
    assert_int_equal(cof_state_of(sw), AGV_CO_402_SWITCH_ON_DISABLED);
    const int32_t v = (int32_t)((uint32_t)t->data[2] | (uint32_t)t->data[3] << 8 |
                                (uint32_t)t->data[4] << 16 | (uint32_t)t->data[5] << 24);
    assert_int_equal(v, 1234); /* mrad/s */
    /* Every drive and the four vehicle TPDOs on the same SYNC, within the
     * tick's budget of 8 frames. */
    for (unsigned w = 1; w <= 4; w++) {
        assert_int_equal(cof_count((uint16_t)(0x180 + COF_DRIVE(w))), 1);
    }
    for (unsigned p = 0; p < 4; p++) {
        assert_int_equal(cof_count((uint16_t)(0x180 + 0x100 * p + COF_VEHICLE)), 1);
    }
    /* Transmission type 3: every third SYNC. */
    cof_write_ok(DRIVE1, 0x1800, 2, 3, 1);
    cof_clear();
    for (unsigned k = 0; k < 9; k++) {
        cof_sync();
    }
    assert_int_equal(cof_count(0x180 + DRIVE1), 3);
    /* Stopped: no PDO at all. */
    cof_nmt(0x02, 0);
    cof_clear();
    cof_sync();
    cof_sync();
    assert_int_equal(cof_count(0x180 + COF_DRIVE(2)), 0);
}

/* The remapping procedure of CiA 301, and every rule it must enforce. */
static void test_remap_tpdo2(void **state)
{
    (void)state;
    cof_init();
    const uint8_t id = DRIVE1;
    /* The PDO is valid? (no: TPDO2 is off by default) Make it valid first. */
    cof_write_ok(id, 0x1801, 1, 0x00000280u + id, 4);
    assert_int_equal(cof_sdo_write(id, 0x1A01, 0, 0, 1), 0x06090030);      /* valid */
    assert_int_equal(cof_sdo_write(id, 0x1801, 1, 0x290u + id, 4), 0x06090030); /* id */
    assert_int_equal(cof_sdo_write(id, 0x1801, 3, 10, 2), 0x06090030);     /* inhibit */
    cof_write_ok(id, 0x1801, 1, 0x80000280u + id, 4); /* invalid */
    assert_int_equal(cof_sdo_write(id, 0x1A01, 1, 0x60410010, 4), 0x06090030); /* sub0 != 0 */
    cof_write_ok(id, 0x1A01, 0, 0, 1);
    assert_int_equal(cof_sdo_write(id, 0x1A01, 1, 0x2FFF0010, 4), 0x06020000); /* no object */
    assert_int_equal(cof_sdo_write(id, 0x1A01, 1, 0x10000020, 4), 0x06040041); /* not mappable */
    assert_int_equal(cof_sdo_write(id, 0x1A01, 1, 0x60410020, 4), 0x06040041); /* length */
    assert_int_equal(cof_sdo_write(id, 0x1A01, 1, 0x00070020, 4), 0x06040041); /* dummy in TPDO */
    cof_write_ok(id, 0x1A01, 1, 0x60410010, 4); /* statusword */
    cof_write_ok(id, 0x1A01, 2, 0x606B0020, 4); /* velocity demand */
    cof_write_ok(id, 0x1A01, 3, 0x606C0020, 4); /* velocity actual */
    assert_int_equal(cof_sdo_write(id, 0x1A01, 0, 3, 1), 0x06040042);     /* 80 bits */
    assert_int_equal(cof_sdo_write(id, 0x1A01, 0, 9, 1), 0x06090031);     /* > 8 */
    cof_write_ok(id, 0x1A01, 3, 0x60770010, 4); /* torque actual instead */
    cof_write_ok(id, 0x1A01, 0, 3, 1);
    cof_write_ok(id, 0x1801, 2, 1, 1);
    /* Restricted and protocol-v1 COB-IDs are refused. */
    assert_int_equal(cof_sdo_write(id, 0x1801, 1, 0x00000701u, 4), 0x06090030);
    assert_int_equal(cof_sdo_write(id, 0x1801, 1, 0x000000F1u, 4), 0x06090030);
    assert_int_equal(cof_sdo_write(id, 0x1801, 1, 0x20000280u + id, 4), 0x06090030); /* 29 bit */
    cof_write_ok(id, 0x1801, 1, 0x00000381u + 0x10u, 4); /* a free id, valid */
    cof_expect(id, 0x1801, 1, 0x40000391u);              /* no RTR: bit 30 */
    cof_nmt(0x01, 0);
    cof.ctl.torques.tau_d_nm[0] = -2.5f;
    cof_clear();
    cof_sync();
    cof_step(); /* the ninth TPDO of this SYNC waits a tick for the budget of 8 */
    const agv_can_frame_t *t = cof_last(0x391);
    assert_non_null(t);
    assert_int_equal(t->dlc, 8);
    assert_int_equal((int16_t)(t->data[6] | t->data[7] << 8), -25); /* 0.1 N m */
}

static void test_rpdo_remap_with_dummy(void **state)
{
    (void)state;
    cof_init();
    const uint8_t id = DRIVE1;
    cof_write_ok(id, 0x1401, 1, 0x80000300u + id, 4);
    cof_write_ok(id, 0x1601, 0, 0, 1);
    cof_write_ok(id, 0x1601, 1, 0x00050008, 4); /* one byte skipped */
    cof_write_ok(id, 0x1601, 2, 0x60FF0020, 4);
    assert_int_equal(cof_sdo_write(id, 0x1601, 3, 0x60410010, 4), 0x06040041); /* read only */
    cof_write_ok(id, 0x1601, 0, 2, 1);
    cof_write_ok(id, 0x1401, 2, 255, 1);
    /* RPDO ids must keep the node-id: the acceptance filters are fixed. */
    assert_int_equal(cof_sdo_write(id, 0x1401, 1, 0x300u + 0x30u, 4), 0x06090030);
    cof_write_ok(id, 0x1401, 1, 0x300u + id, 4);
    cof_nmt(0x01, 0);
    cof_send8(0x300 + id, 5, 0xAA, 0x10, 0x27, 0x00, 0x00, 0, 0, 0); /* event: now */
    cof_step();
    cof_expect(id, 0x60FF, 0, 10000);
}

static void test_event_driven_tpdo(void **state)
{
    (void)state;
    cof_init();
    const uint8_t id = COF_DRIVE(2);
    cof_write_ok(id, 0x1800, 1, 0x80000180u + id, 4);
    cof_write_ok(id, 0x1800, 2, 255, 1);
    cof_write_ok(id, 0x1800, 5, 50, 2); /* every 50 ms */
    cof_write_ok(id, 0x1800, 1, 0x00000180u + id, 4);
    cof_nmt(0x01, 0);
    cof_clear();
    cof_steps(1000);
    const unsigned n = cof_count(0x180 + id);
    assert_true(n >= 20 && n <= 21); /* 20 periods, plus the one on entering operational */
    /* A change of the statusword sends at once, but not within the
     * inhibit time (10 ms). */
    cof_nmt(0x80, 0);
    cof_write_ok(id, 0x1800, 1, 0x80000180u + id, 4);
    cof_write_ok(id, 0x1800, 3, 100, 2);
    cof_write_ok(id, 0x1800, 5, 0, 2);
    cof_write_ok(id, 0x1800, 1, 0x00000180u + id, 4);
    cof_nmt(0x01, 0);
    cof_steps(20);
    cof_clear();
    cof_steps(50);
    assert_int_equal(cof_count(0x180 + id), 0); /* nothing changes */
    cof_write_ok(id, 0x6040, 0, 0x0006, 2);     /* shutdown: statusword changes */
    const agv_can_frame_t *t = cof_last(0x180 + id);
    assert_non_null(t);
    assert_int_equal(cof_state_of((uint16_t)(t->data[0] | t->data[1] << 8)),
                     AGV_CO_402_READY_TO_SWITCH_ON);
    cof_write_ok(id, 0x6040, 0, 0x0007, 2); /* within 10 ms: held back */
    unsigned before = cof_count(0x180 + id);
    cof_steps(12);
    assert_int_equal(cof_count(0x180 + id), before + 1u);
    t = cof_last(0x180 + id);
    assert_int_equal(cof_state_of((uint16_t)(t->data[0] | t->data[1] << 8)),
                     AGV_CO_402_SWITCHED_ON);
}

static void test_rpdo_deadline(void **state)
{
    (void)state;
    cof_init();
    cof_write_ok(DRIVE1, 0x1400, 5, 100, 2); /* RPDO1 deadline 100 ms */
    cof_nmt(0x01, 0);
    cof_clear();
    cof_steps(300);
    assert_int_equal(cof_count(0x80 + DRIVE1), 0); /* not before the first one */
    cof_send8(0x200 + DRIVE1, 6, 0x00, 0x00, 0, 0, 0, 0, 0, 0);
    cof_step();
    cof_clear();
    cof_steps(99);
    assert_int_equal(cof_count(0x80 + DRIVE1), 0);
    cof_steps(1);
    assert_int_equal(emcy_code(cof_last(0x80 + DRIVE1)), 0x8250);
    cof_expect(DRIVE1, 0x1001, 0, 0x11);
    /* The next RPDO clears it. */
    cof_clear();
    cof_send8(0x200 + DRIVE1, 6, 0x00, 0x00, 0, 0, 0, 0, 0, 0);
    cof_step();
    assert_int_equal(emcy_code(cof_last(0x80 + DRIVE1)), 0x0000);
}

static void test_sync_length(void **state)
{
    (void)state;
    cof_init();
    cof_nmt(0x01, 0);
    cof_clear();
    cof_send8(0x080, 2, 1, 2, 0, 0, 0, 0, 0, 0);
    cof_step();
    assert_int_equal(cof_count(0x180 + DRIVE1), 0);
    assert_int_equal(emcy_code(cof_last(0x80 + DRIVE1)), 0x8240);
    cof_send8(0x080, 1, 7, 0, 0, 0, 0, 0, 0, 0); /* with a counter: fine */
    cof_step();
    cof_step(); /* five "error reset" EMCYs went first: some TPDOs wait a tick */
    assert_int_equal(cof_count(0x180 + DRIVE1), 1);
    assert_true(cof.tx_max_per_tick <= 8u);
    assert_int_equal(cof.co.rejects.sync, 1);
}

/* A SYNC every tick fills the budget with TPDOs; SDO answers and
 * heartbeats still go out in their own tick. */
static void test_tpdos_do_not_starve_sdo_and_heartbeat(void **state)
{
    (void)state;
    cof_init();
    cof_write_ok(DRIVE1, 0x1017, 0, 10, 2);
    cof_nmt(0x01, 0);
    unsigned heartbeats = 0;
    unsigned tpdos = 0;
    for (unsigned k = 0; k < 100; k++) {
        cof_clear();
        cof_send8(0x080, 0, 0, 0, 0, 0, 0, 0, 0, 0);
        if (k % 10 == 5) {
            cof_send8(0x600 + DRIVE1, 8, 0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0);
        }
        cof_step();
        if (k % 10 == 5) {
            assert_int_equal(cof_count(0x580 + DRIVE1), 1); /* in this tick */
        }
        heartbeats += cof_count(0x700 + DRIVE1);
        tpdos += cof_count(0x180 + DRIVE1);
    }
    assert_true(heartbeats >= 9u);
    assert_true(tpdos >= 80u); /* TPDOs still in most ticks */
    assert_true(cof.tx_max_per_tick <= 8u);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_default_connection_set),
        cmocka_unit_test(test_sync_rpdo_takes_effect_at_sync),
        cmocka_unit_test(test_rpdo_length_errors),
        cmocka_unit_test(test_tpdo_on_sync),
        cmocka_unit_test(test_remap_tpdo2),
        cmocka_unit_test(test_rpdo_remap_with_dummy),
        cmocka_unit_test(test_event_driven_tpdo),
        cmocka_unit_test(test_rpdo_deadline),
        cmocka_unit_test(test_sync_length),
        cmocka_unit_test(test_tpdos_do_not_starve_sdo_and_heartbeat),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
