/*
 * The CANopen SDO server and the identity objects, against CiA 301: frame
 * layouts and abort codes from the standard (docs/canopen.md), values
 * from the EDS files in docs/canopen/. The master is tests/unit/support/
 * co_fixture.c; expected frames are written out byte by byte here.
 */
#include "support/test_support.h"

#include <string.h>

#include "support/co_fixture.h"

#define DRIVE1 COF_DRIVE(1)

/* Sends one SDO request (8 bytes) and returns the answer. */
static const agv_can_frame_t *exchange(uint8_t node, const uint8_t req[8])
{
    cof_clear();
    cof_send(0x600u + node, 8, req);
    cof_step();
    const agv_can_frame_t *rsp = cof_last(0x580u + node);
    assert_non_null(rsp);
    return rsp;
}

static uint32_t abort_code(const agv_can_frame_t *f)
{
    assert_int_equal(f->data[0], 0x80);
    return (uint32_t)f->data[4] | (uint32_t)f->data[5] << 8 | (uint32_t)f->data[6] << 16 |
           (uint32_t)f->data[7] << 24;
}

static void test_boot_up_of_every_node(void **state)
{
    (void)state;
    memset(&cof, 0, sizeof cof);
    agv_co_init(&cof.co, true, COF_BASE);
    cof.view = (agv_co_view_t){.cmd_timeout_us = 100000u, .v1_state = 1, .supply_ok = true,
                               .ctl = &cof.ctl, .current_a = cof.current_a};
    cof_step(); /* asks for the stored image; nobody offers one */
    assert_int_equal(cof.tx_n, 0);
    cof_step(); /* completes with the defaults */
    for (unsigned k = 0; k < AGV_CO_NODES; k++) {
        const agv_can_frame_t *f = cof_last((uint16_t)(0x700u + COF_BASE + k));
        assert_non_null(f);
        assert_int_equal(f->dlc, 1);
        assert_int_equal(f->data[0], 0x00); /* boot-up */
        assert_int_equal(cof.co.node[k].nmt, AGV_CO_NMT_PRE_OPERATIONAL);
    }
}

static void test_identity_and_device_type(void **state)
{
    (void)state;
    cof_init();
    /* Upload 0x1000 of drive 1: the exact response frame. */
    const uint8_t req[8] = {0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0};
    const agv_can_frame_t *f = exchange(DRIVE1, req);
    const uint8_t want[8] = {0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x00, 0x00};
    assert_int_equal(f->id, 0x580 + DRIVE1);
    assert_memory_equal(f->data, want, 8);
    cof_expect(COF_VEHICLE, 0x1000, 0, 0x00000000);
    cof_expect(COF_VEHICLE, 0x1018, 0, 4);
    cof_expect(COF_VEHICLE, 0x1018, 2, 0x301);
    cof_expect(DRIVE1, 0x1018, 2, 0x402);
    cof_expect(DRIVE1, 0x1018, 3, 0x00010000);
    cof_expect(COF_DRIVE(4), 0x1014, 0, 0x80u + COF_DRIVE(4));
    cof_expect(DRIVE1, 0x1005, 0, 0x80);
    cof_expect(DRIVE1, 0x6502, 0, 0x4); /* profile velocity */
    /* A one-byte object answers with 0x4F. */
    const uint8_t req8[8] = {0x40, 0x01, 0x10, 0x00, 0, 0, 0, 0};
    f = exchange(DRIVE1, req8);
    assert_int_equal(f->data[0], 0x4F);
}

/* Segmented upload of the device name: initiate, then segments of 7
 * bytes with alternating toggle, the last one flagged. */
static void test_segmented_upload_of_the_device_name(void **state)
{
    (void)state;
    cof_init();
    const uint8_t init[8] = {0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0};
    const agv_can_frame_t *f = exchange(DRIVE1, init);
    assert_int_equal(f->data[0], 0x41); /* segmented, size indicated */
    const unsigned size = f->data[4];
    assert_true(size > 4u);
    char name[64] = {0};
    unsigned got = 0;
    for (uint8_t toggle = 0;; toggle ^= 1u) {
        const uint8_t seg[8] = {(uint8_t)(0x60 | toggle << 4), 0, 0, 0, 0, 0, 0, 0};
        f = exchange(DRIVE1, seg);
        assert_int_equal((f->data[0] >> 5) & 7, 0); /* scs 0: upload segment */
        assert_int_equal((f->data[0] >> 4) & 1, toggle);
        const unsigned n = 7u - ((f->data[0] >> 1) & 7u);
        memcpy(name + got, f->data + 1, n);
        got += n;
        if (f->data[0] & 1u) {
            break;
        }
        assert_true(got < size);
    }
    assert_int_equal(got, size);
    assert_string_equal(name, "MHeLFAGV wheel drive");
}

static void test_upload_toggle_error_and_timeout(void **state)
{
    (void)state;
    cof_init();
    const uint8_t init[8] = {0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0};
    (void)exchange(DRIVE1, init);
    const uint8_t wrong[8] = {0x70, 0, 0, 0, 0, 0, 0, 0}; /* toggle 1 first */
    assert_int_equal(abort_code(exchange(DRIVE1, wrong)), 0x05030000);
    /* A segment with no transfer: command specifier not valid. */
    const uint8_t seg[8] = {0x60, 0, 0, 0, 0, 0, 0, 0};
    assert_int_equal(abort_code(exchange(DRIVE1, seg)), 0x05040001);
    /* The server gives up on a transfer silent for 1 s. */
    (void)exchange(DRIVE1, init);
    cof_clear();
    cof_steps(999);
    assert_null(cof_last(0x580 + DRIVE1));
    cof_steps(2);
    const agv_can_frame_t *f = cof_last(0x580 + DRIVE1);
    assert_non_null(f);
    assert_int_equal(abort_code(f), 0x05040000);
    assert_int_equal(f->data[1] | f->data[2] << 8, 0x1008);
}

static void test_expedited_download_and_read_back(void **state)
{
    (void)state;
    cof_init();
    const uint8_t req[8] = {0x2B, 0x17, 0x10, 0x00, 0x64, 0x00, 0, 0}; /* 0x1017 = 100 */
    const agv_can_frame_t *f = exchange(COF_VEHICLE, req);
    const uint8_t want[8] = {0x60, 0x17, 0x10, 0x00, 0, 0, 0, 0};
    assert_memory_equal(f->data, want, 8);
    cof_expect(COF_VEHICLE, 0x1017, 0, 100);
    /* Expedited without size: the object's own size. */
    const uint8_t unsized[8] = {0x22, 0x17, 0x10, 0x00, 0xC8, 0x00, 0, 0};
    assert_int_equal(exchange(COF_VEHICLE, unsized)->data[0], 0x60);
    cof_expect(COF_VEHICLE, 0x1017, 0, 200);
}

static void test_abort_codes(void **state)
{
    (void)state;
    cof_init();
    uint32_t v = 0;
    assert_int_equal(cof_sdo_write(DRIVE1, 0x1000, 0, 1, 4), 0x06010002);   /* read only */
    assert_int_equal(cof_sdo_write(DRIVE1, 0x1018, 1, 1, 4), 0x06010002);   /* const */
    assert_int_equal(cof_sdo_read(DRIVE1, 0x2FFF, 0, &v), 0x06020000);      /* no object */
    assert_int_equal(cof_sdo_read(DRIVE1, 0x2000, 1, &v), 0x06020000);      /* vehicle's */
    assert_int_equal(cof_sdo_read(COF_VEHICLE, 0x6040, 0, &v), 0x06020000); /* drive's */
    assert_int_equal(cof_sdo_read(DRIVE1, 0x1018, 5, &v), 0x06090011);      /* no sub */
    assert_int_equal(cof_sdo_read(DRIVE1, 0x1800, 4, &v), 0x06090011);      /* reserved sub */
    assert_int_equal(cof_sdo_write(DRIVE1, 0x1017, 0, 1, 4), 0x06070012);   /* too long */
    assert_int_equal(cof_sdo_write(DRIVE1, 0x1017, 0, 1, 1), 0x06070013);   /* too short */
    assert_int_equal(cof_sdo_write(DRIVE1, 0x1029, 1, 3, 1), 0x06090031);   /* too high */
    assert_int_equal(cof_sdo_write(DRIVE1, 0x6007, 0, 0xFFFF, 2), 0x06090032); /* -1 */
    assert_int_equal(cof_sdo_write(DRIVE1, 0x6060, 0, 1, 1), 0x06090030);   /* mode */
    assert_int_equal(cof_sdo_write(DRIVE1, 0x605A, 0, 3, 2), 0x06090030);   /* option */
    assert_int_equal(cof_sdo_write(DRIVE1, 0x1003, 0, 1, 1), 0x06090030);   /* only 0 */
    assert_int_equal(cof_sdo_write(DRIVE1, 0x1010, 1, 0x12345678u, 4), 0x08000020);
    /* None of them changed anything. */
    cof_expect(DRIVE1, 0x1017, 0, 1000);
    cof_expect(DRIVE1, 0x1029, 1, 0);
    cof_expect(DRIVE1, 0x6060, 0, 3);
    assert_true(cof.co.rejects.sdo >= 14u);
}

static void test_malformed_requests(void **state)
{
    (void)state;
    cof_init();
    /* Block download (ccs 6) and an unknown specifier (7). */
    const uint8_t block[8] = {0xC6, 0x17, 0x10, 0x00, 0x02, 0, 0, 0};
    const agv_can_frame_t *f = exchange(DRIVE1, block);
    assert_int_equal(abort_code(f), 0x05040001);
    assert_int_equal(f->data[1] | f->data[2] << 8, 0x1017);
    const uint8_t seven[8] = {0xE0, 0x17, 0x10, 0x00, 0, 0, 0, 0};
    assert_int_equal(abort_code(exchange(DRIVE1, seven)), 0x05040001);
    /* Short frame: answered with an abort, never applied. */
    cof_clear();
    cof_send8(0x600 + DRIVE1, 6, 0x2B, 0x17, 0x10, 0x00, 0x05, 0x00, 0, 0);
    cof_step();
    assert_int_equal(abort_code(cof_last(0x580 + DRIVE1)), 0x05040001);
    cof_expect(DRIVE1, 0x1017, 0, 1000);
    /* A client abort ends a transfer silently. */
    const uint8_t init[8] = {0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0};
    (void)exchange(DRIVE1, init);
    cof_clear();
    cof_send8(0x600 + DRIVE1, 8, 0x80, 0x08, 0x10, 0x00, 0x00, 0x00, 0x04, 0x05);
    cof_step();
    assert_null(cof_last(0x580 + DRIVE1));
    const uint8_t seg[8] = {0x60, 0, 0, 0, 0, 0, 0, 0};
    assert_int_equal(abort_code(exchange(DRIVE1, seg)), 0x05040001);
}

/* Segmented download of a 2-byte object: initiate with size, one segment. */
static void test_segmented_download(void **state)
{
    (void)state;
    cof_init();
    const uint8_t init[8] = {0x21, 0x17, 0x10, 0x00, 0x02, 0, 0, 0};
    const agv_can_frame_t *f = exchange(DRIVE1, init);
    const uint8_t want[8] = {0x60, 0x17, 0x10, 0x00, 0, 0, 0, 0};
    assert_memory_equal(f->data, want, 8);
    /* toggle 0, n = 5 bytes unused, last */
    const uint8_t seg[8] = {0x0B, 0xF4, 0x01, 0, 0, 0, 0, 0};
    f = exchange(DRIVE1, seg);
    assert_int_equal(f->data[0], 0x20);
    cof_expect(DRIVE1, 0x1017, 0, 500);
    /* Two segments of one byte each: the toggle alternates. */
    const uint8_t init2[8] = {0x21, 0x17, 0x10, 0x00, 0x02, 0, 0, 0};
    (void)exchange(DRIVE1, init2);
    const uint8_t s1[8] = {0x0C, 0x2C, 0, 0, 0, 0, 0, 0}; /* n = 6, not last */
    assert_int_equal(exchange(DRIVE1, s1)->data[0], 0x20);
    const uint8_t s2[8] = {0x1D, 0x01, 0, 0, 0, 0, 0, 0}; /* toggle 1, n = 6, last */
    assert_int_equal(exchange(DRIVE1, s2)->data[0], 0x30);
    cof_expect(DRIVE1, 0x1017, 0, 300);
    /* Toggle not alternated; too long; size indicated wrong. */
    (void)exchange(DRIVE1, init2);
    assert_int_equal(abort_code(exchange(DRIVE1, s2)), 0x05030000);
    (void)exchange(DRIVE1, init2);
    const uint8_t big[8] = {0x05, 1, 2, 3, 0, 0, 0, 0}; /* 3 bytes into 2 */
    assert_int_equal(abort_code(exchange(DRIVE1, big)), 0x06070012);
    const uint8_t init4[8] = {0x21, 0x17, 0x10, 0x00, 0x04, 0, 0, 0};
    assert_int_equal(abort_code(exchange(DRIVE1, init4)), 0x06070012);
    cof_expect(DRIVE1, 0x1017, 0, 300);
}

static void test_no_sdo_when_stopped(void **state)
{
    (void)state;
    cof_init();
    cof_nmt(0x02, DRIVE1); /* stop */
    cof_clear();
    cof_send8(0x600 + DRIVE1, 8, 0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0);
    cof_step();
    assert_null(cof_last(0x580 + DRIVE1));
    cof_nmt(0x80, DRIVE1); /* pre-operational: SDO again */
    cof_expect(DRIVE1, 0x1000, 0, 0x192);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_boot_up_of_every_node),
        cmocka_unit_test(test_identity_and_device_type),
        cmocka_unit_test(test_segmented_upload_of_the_device_name),
        cmocka_unit_test(test_upload_toggle_error_and_timeout),
        cmocka_unit_test(test_expedited_download_and_read_back),
        cmocka_unit_test(test_abort_codes),
        cmocka_unit_test(test_malformed_requests),
        cmocka_unit_test(test_segmented_download),
        cmocka_unit_test(test_no_sdo_when_stopped),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
