/*
 * A CANopen master for the unit tests, written from CiA 301 / 402 (the
 * frame layouts of docs/canopen.md and the standard, not the stack's own
 * code): NMT, SYNC, expedited SDO upload and download, PDO frames. It
 * drives the stack (agv/canopen.h) directly, one 1 ms tick per step, with
 * a control output the test sets (measured wheel speeds, references).
 */
#ifndef AGV_CO_FIXTURE_H
#define AGV_CO_FIXTURE_H

#include <stdbool.h>
#include <stdint.h>

#include "agv/canopen.h"

#define COF_BASE 0x20u     /* canopen_node_id */
#define COF_VEHICLE COF_BASE
#define COF_DRIVE(w) (COF_BASE + (w)) /* wheel 1..4 */
#define COF_TX_LOG 256

typedef struct {
    agv_co_t co;
    agv_control_output_t ctl;
    float current_a[4];
    agv_co_view_t view;       /* the node as the test wants it; now_us advances */
    agv_co_motion_t motion;   /* of the last step */
    agv_can_frame_t rx[32];
    unsigned rx_n;
    agv_can_frame_t tx[COF_TX_LOG]; /* everything the stack sent since cof_clear() */
    unsigned tx_n;
    unsigned tx_max_per_tick;
} cof_t;

extern cof_t cof;

/* Fresh stack (base COF_BASE), booted: one step, the resets completed
 * without a stored image, boot-ups sent. */
void cof_init(void);
/* Queues a frame for the next step. */
void cof_send(uint16_t id, uint8_t dlc, const uint8_t *data);
void cof_send8(uint16_t id, uint8_t dlc, uint8_t b0, uint8_t b1, uint8_t b2, uint8_t b3,
               uint8_t b4, uint8_t b5, uint8_t b6, uint8_t b7);
/* One 1 ms tick: frames in, step, follow, emit (into the log). */
void cof_step(void);
void cof_steps(unsigned n);
void cof_clear(void);
/* The last logged frame with this id (NULL if none); count of them. */
const agv_can_frame_t *cof_last(uint16_t id);
unsigned cof_count(uint16_t id);

void cof_nmt(uint8_t cs, uint8_t node);
void cof_sync(void);
/* Expedited SDO: returns 0 and the value, or the abort code. */
uint32_t cof_sdo_read(uint8_t node, uint16_t index, uint8_t sub, uint32_t *value);
/* Expedited SDO download of `size` bytes: 0 or the abort code. */
uint32_t cof_sdo_write(uint8_t node, uint16_t index, uint8_t sub, uint32_t value, uint8_t size);
/* Reads and asserts the value. */
void cof_expect(uint8_t node, uint16_t index, uint8_t sub, uint32_t want);
/* Writes and asserts success. */
void cof_write_ok(uint8_t node, uint16_t index, uint8_t sub, uint32_t value, uint8_t size);

/* The 402 state by the standard's statusword masks (agv_co_402_state_t
 * values), or -1 when the statusword matches none. */
int cof_state_of(uint16_t statusword);
uint16_t cof_statusword(uint8_t wheel);
/* Walks a drive to operation enabled with the standard's commands. */
void cof_enable_drive(uint8_t wheel);

#endif
