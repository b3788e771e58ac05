/*
 * The CiA 402 drive state machine and who owns the motion, at the stack's
 * interface: controlword commands and statusword masks from CiA 402 (the
 * table in docs/canopen.md), quick stop option codes, fault reaction,
 * abort connection (0x6007), fault reset on the rising edge of bit 7, halt,
 * and the command the stack hands the node. Master: co_fixture.c.
 */
#include "support/test_support.h"

#include <string.h>

#include "support/co_fixture.h"

#define DRIVE1 COF_DRIVE(1)

static int state_of(uint8_t wheel) { return cof_state_of(cof_statusword(wheel)); }

static void cw(uint8_t wheel, uint16_t value)
{
    cof_write_ok((uint8_t)COF_DRIVE(wheel), 0x6040, 0, value, 2);
}

static void test_power_state_machine(void **state)
{
    (void)state;
    cof_init();
    /* Transitions 0 and 1 happen by themselves. */
    assert_int_equal(state_of(1), AGV_CO_402_SWITCH_ON_DISABLED);
    assert_true((cof_statusword(1) & 0x0200) != 0); /* remote */
    cw(1, 0x0007); /* switch on: not allowed from switch on disabled */
    assert_int_equal(state_of(1), AGV_CO_402_SWITCH_ON_DISABLED);
    cw(1, 0x0006); /* 2 */
    assert_int_equal(state_of(1), AGV_CO_402_READY_TO_SWITCH_ON);
    cw(1, 0x0007); /* 3 */
    assert_int_equal(state_of(1), AGV_CO_402_SWITCHED_ON);
    cw(1, 0x0006); /* 6 */
    assert_int_equal(state_of(1), AGV_CO_402_READY_TO_SWITCH_ON);
    cw(1, 0x0000); /* 7: disable voltage */
    assert_int_equal(state_of(1), AGV_CO_402_SWITCH_ON_DISABLED);
    cw(1, 0x0006);
    cw(1, 0x0002); /* 7: quick stop */
    assert_int_equal(state_of(1), AGV_CO_402_SWITCH_ON_DISABLED);
    cw(1, 0x0006);
    cw(1, 0x000F); /* 3 + 4 at once */
    assert_int_equal(state_of(1), AGV_CO_402_OPERATION_ENABLED);
    cw(1, 0x0007); /* 5 */
    assert_int_equal(state_of(1), AGV_CO_402_SWITCHED_ON);
    cw(1, 0x000F); /* 4 */
    cw(1, 0x0006); /* 8 */
    assert_int_equal(state_of(1), AGV_CO_402_READY_TO_SWITCH_ON);
    cw(1, 0x000F);
    cw(1, 0x0000); /* 9 */
    assert_int_equal(state_of(1), AGV_CO_402_SWITCH_ON_DISABLED);
    cw(1, 0x0006);
    cw(1, 0x0007);
    cw(1, 0x0000); /* 10 */
    assert_int_equal(state_of(1), AGV_CO_402_SWITCH_ON_DISABLED);
    /* Bit 7 set: no device control command. */
    cw(1, 0x0086);
    assert_int_equal(state_of(1), AGV_CO_402_SWITCH_ON_DISABLED);
}

static void enable_all(void)
{
    for (uint8_t w = 1; w <= 4; w++) {
        cof_enable_drive(w);
    }
    cof_step();
}

static void test_all_four_enable_the_base(void **state)
{
    (void)state;
    cof_init();
    cof_enable_drive(1);
    cof_enable_drive(2);
    cof_enable_drive(3);
    cof_step();
    assert_int_equal(cof.view.owner, AGV_CO_OWNER_NONE); /* three are not enough */
    /* An enabled drive that does not move the base says so (bit 11). */
    assert_true((cof_statusword(1) & 0x0800) != 0);
    cof_enable_drive(4);
    assert_int_equal(cof.view.owner, AGV_CO_OWNER_DRIVES);
    assert_int_equal(cof.co.owner, AGV_CO_OWNER_DRIVES);
    /* A target moves the wheel once written after the enable. */
    cof_write_ok(DRIVE1, 0x60FF, 0, 2000, 4);
    assert_true(cof.motion.command);
    assert_int_equal(cof.motion.kind, AGV_CMD_WHEELS);
    assert_near(cof.motion.wheels_rad_s[0], 2.0, 1e-6);
    assert_false(cof.motion.fresh); /* the other three have not been written */
    for (uint8_t w = 2; w <= 4; w++) {
        cof_write_ok((uint8_t)COF_DRIVE(w), 0x60FF, 0, 0, 4);
    }
    assert_true(cof.motion.fresh);
    /* 0x607F limits it, halt stops it. */
    cof_write_ok(DRIVE1, 0x607F, 0, 1500, 4);
    assert_near(cof.motion.wheels_rad_s[0], 1.5, 1e-6);
    assert_true((cof_statusword(1) & 0x0800) != 0);
    cw(1, 0x010F);
    assert_near(cof.motion.wheels_rad_s[0], 0.0, 1e-9);
    assert_int_equal(state_of(1), AGV_CO_402_OPERATION_ENABLED);
    cw(1, 0x000F);
    assert_near(cof.motion.wheels_rad_s[0], 1.5, 1e-6);
    /* One drive leaving operation enabled gives the base up; the others
     * stay enabled (bit 11: limited, nothing moves). */
    cw(2, 0x0007);
    cof_step();
    assert_int_equal(cof.view.owner, AGV_CO_OWNER_NONE);
    assert_int_equal(state_of(1), AGV_CO_402_OPERATION_ENABLED);
    assert_true((cof_statusword(1) & 0x0800) != 0);
    cw(2, 0x000F);
    assert_int_equal(cof.view.owner, AGV_CO_OWNER_DRIVES);
}

static void test_vehicle_twist_owns_when_no_drive_has_a_target(void **state)
{
    (void)state;
    cof_init();
    enable_all();
    /* Twist: vx 0.2 m/s, vy -0.1 m/s, wz 0.3 rad/s, body frame. */
    cof_write_ok(COF_VEHICLE, 0x2000, 1, 200, 2);
    cof_write_ok(COF_VEHICLE, 0x2000, 2, (uint16_t)-100, 2);
    cof_write_ok(COF_VEHICLE, 0x2000, 3, 300, 2);
    assert_int_equal(cof.co.owner, AGV_CO_OWNER_VEHICLE);
    assert_int_equal(cof.motion.kind, AGV_CMD_TWIST_BODY);
    assert_near(cof.motion.twist.vx_m_s, 0.2, 1e-6);
    assert_near(cof.motion.twist.vy_m_s, -0.1, 1e-6);
    assert_near(cof.motion.twist.wz_rad_s, 0.3, 1e-6);
    assert_true(cof.motion.fresh);
    cof_write_ok(COF_VEHICLE, 0x2000, 4, 1, 1);
    assert_int_equal(cof.motion.kind, AGV_CMD_TWIST_WORLD);
    cof_expect(COF_VEHICLE, 0x2005, 5, AGV_CO_OWNER_VEHICLE);
    /* A drive with a target of its own takes the motion back. */
    cof_write_ok(COF_DRIVE(3), 0x60FF, 0, (uint32_t)-500, 4);
    assert_int_equal(cof.co.owner, AGV_CO_OWNER_DRIVES);
    assert_int_equal(cof.motion.kind, AGV_CMD_WHEELS);
    assert_near(cof.motion.wheels_rad_s[2], -0.5, 1e-6);
    cof_write_ok(COF_DRIVE(3), 0x60FF, 0, 0, 4);
    cof_write_ok(COF_VEHICLE, 0x2000, 1, 100, 2);
    assert_int_equal(cof.co.owner, AGV_CO_OWNER_VEHICLE);
    /* A stale twist (older than the command timeout) owns nothing. */
    cof_steps(101);
    assert_int_equal(cof.co.owner, AGV_CO_OWNER_DRIVES);
}

static void test_v1_owns_the_base(void **state)
{
    (void)state;
    cof_init();
    cof.view.v1_state = 2; /* protocol v1 enabled it */
    cof.view.owner = AGV_CO_OWNER_V1;
    cof.view.enable_blocked = true;
    cw(1, 0x0006);
    cw(1, 0x000F);
    assert_int_equal(state_of(1), AGV_CO_402_SWITCHED_ON); /* refused */
    assert_true((cof_statusword(1) & 0x0080) != 0);        /* warning */
    cof_expect(COF_VEHICLE, 0x2005, 5, AGV_CO_OWNER_V1);
    /* Protocol v1 lets go: enabling works. */
    cof.view.v1_state = 1;
    cof.view.owner = AGV_CO_OWNER_NONE;
    cof.view.enable_blocked = false;
    cw(1, 0x000F);
    assert_int_equal(state_of(1), AGV_CO_402_OPERATION_ENABLED);
    assert_false((cof_statusword(1) & 0x0080) != 0);
    /* v1 takes the base while a drive is enabled: the drive is disabled. */
    cof.view.v1_state = 2;
    cof.view.owner = AGV_CO_OWNER_V1;
    cof_step();
    assert_int_equal(state_of(1), AGV_CO_402_SWITCH_ON_DISABLED);
}

static void test_quick_stop_ramps_then_disables(void **state)
{
    (void)state;
    cof_init();
    enable_all();
    cof.ctl.wheel_ref_rad_s[0] = 2.0f; /* the base is moving */
    cof_write_ok(DRIVE1, 0x6085, 0, 5000, 4);
    cw(2, 0x000B); /* quick stop (option code 2: quick stop ramp, then disabled) */
    assert_int_equal(state_of(2), AGV_CO_402_QUICK_STOP_ACTIVE);
    assert_true(cof.motion.stop);
    assert_near(cof.motion.limits.stop_decel_rad_s2[0], 5.0, 1e-6);
    assert_int_equal(cof.view.owner, AGV_CO_OWNER_DRIVES); /* still powered: ramping */
    cof_steps(5);
    assert_int_equal(state_of(2), AGV_CO_402_QUICK_STOP_ACTIVE);
    cof.ctl.wheel_ref_rad_s[0] = 0.0f; /* at rest */
    cof_step();
    assert_int_equal(state_of(2), AGV_CO_402_SWITCH_ON_DISABLED);
    assert_int_equal(cof.view.owner, AGV_CO_OWNER_NONE);
    /* Option code 6: stays in quick stop active, enable operation returns. */
    cof_write_ok(COF_DRIVE(2), 0x605A, 0, 6, 2);
    cof_enable_drive(2);
    cof_step();
    assert_int_equal(cof.view.owner, AGV_CO_OWNER_DRIVES);
    cw(2, 0x0002);
    cof_steps(3);
    assert_int_equal(state_of(2), AGV_CO_402_QUICK_STOP_ACTIVE);
    assert_true((cof_statusword(2) & 0x0020) == 0); /* bit 5 = 0: quick stop active */
    cw(2, 0x000F); /* 16 */
    assert_int_equal(state_of(2), AGV_CO_402_OPERATION_ENABLED);
    /* Option code 0: disable drive function at once. */
    cof_write_ok(COF_DRIVE(2), 0x605A, 0, 0, 2);
    cw(2, 0x0002);
    assert_int_equal(state_of(2), AGV_CO_402_SWITCH_ON_DISABLED);
}

static void test_connection_lost_options(void **state)
{
    (void)state;
    cof_init();
    cof_nmt(0x01, 0);
    for (uint8_t w = 1; w <= 4; w++) {
        cof_write_ok((uint8_t)COF_DRIVE(w), 0x1016, 1, 0x00010000u | 50u, 4);
        cof_write_ok((uint8_t)COF_DRIVE(w), 0x1029, 1, 1, 1); /* stay operational */
    }
    cof_write_ok(COF_DRIVE(2), 0x6007, 0, 0, 2);
    cof_write_ok(COF_DRIVE(3), 0x6007, 0, 2, 2);
    cof_write_ok(COF_DRIVE(4), 0x6007, 0, 3, 2);
    enable_all();
    cof.ctl.wheel_ref_rad_s[0] = 1.0f;
    cof_send8(0x701, 1, 0x05, 0, 0, 0, 0, 0, 0, 0);
    cof_steps(51);
    assert_int_equal(state_of(1), AGV_CO_402_FAULT_REACTION_ACTIVE); /* 1: fault */
    assert_int_equal(state_of(2), AGV_CO_402_OPERATION_ENABLED);    /* 0: nothing */
    assert_int_equal(state_of(3), AGV_CO_402_SWITCH_ON_DISABLED);   /* 2: disable voltage */
    assert_int_equal(state_of(4), AGV_CO_402_QUICK_STOP_ACTIVE);    /* 3: quick stop */
    cof_expect(DRIVE1, 0x603F, 0, 0x8130);
    assert_true(cof.motion.stop);
    cof.ctl.wheel_ref_rad_s[0] = 0.0f;
    cof_step();
    assert_int_equal(state_of(1), AGV_CO_402_FAULT);
    assert_true((cof_statusword(1) & 0x0008) != 0);
    /* Fault reset: the rising edge of bit 7 only. */
    cw(1, 0x0080);
    assert_int_equal(state_of(1), AGV_CO_402_SWITCH_ON_DISABLED);
    cof_expect(DRIVE1, 0x603F, 0, 0);
}

static void test_device_fault_and_reset(void **state)
{
    (void)state;
    cof_init();
    enable_all();
    cof.view.faults = 1u << 1; /* e-stop input: the node latched FAULT */
    cof.view.v1_state = 3;
    cof.view.owner = AGV_CO_OWNER_NONE;
    cof.view.enable_blocked = true;
    cof_step();
    for (uint8_t w = 1; w <= 4; w++) {
        assert_int_equal(state_of(w), AGV_CO_402_FAULT);
        cof_expect((uint8_t)COF_DRIVE(w), 0x603F, 0, 0x9000);
    }
    /* Reset while the fault is still latched: asks the node to clear,
     * stays in FAULT. */
    cw(1, 0x0080);
    assert_true(cof.motion.clear_faults);
    cof_step();
    assert_int_equal(state_of(1), AGV_CO_402_FAULT);
    /* The node cleared it: a new rising edge resets the drive. */
    cof.view.faults = 0;
    cof.view.v1_state = 1;
    cof.view.enable_blocked = false;
    cw(1, 0x0000);
    cw(1, 0x0080);
    assert_int_equal(state_of(1), AGV_CO_402_SWITCH_ON_DISABLED);
    assert_int_equal(state_of(2), AGV_CO_402_FAULT); /* each drive resets on its own */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_power_state_machine),
        cmocka_unit_test(test_all_four_enable_the_base),
        cmocka_unit_test(test_vehicle_twist_owns_when_no_drive_has_a_target),
        cmocka_unit_test(test_v1_owns_the_base),
        cmocka_unit_test(test_quick_stop_ramps_then_disables),
        cmocka_unit_test(test_connection_lost_options),
        cmocka_unit_test(test_device_fault_and_reset),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
