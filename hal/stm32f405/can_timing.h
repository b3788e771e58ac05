/*
 * bxCAN bit timing from the APB1 clock: a pure function, shared by can.c and
 * the host check in tests/target/boot/.
 */
#ifndef AGV_CAN_TIMING_H
#define AGV_CAN_TIMING_H

#include <stdint.h>

typedef struct {
    uint32_t brp;         /* prescaler, 1..1024 */
    uint32_t ts1;         /* time segment 1 (prop + phase 1), 1..16 tq */
    uint32_t ts2;         /* phase segment 2, 2..8 tq */
    uint32_t sjw;         /* resynchronisation jump width, 1..4 tq, <= ts2 */
    uint32_t sp_permille; /* sample point, (1 + ts1) / (1 + ts1 + ts2) */
} can_timing_t;

/* Exact dividers only (no bit-rate error). Among 8..25 tq per bit, picks
 * the sample point nearest 87.5 % (ts2 >= 2), the first (fewest tq) on a
 * tie. Returns 0 or -EINVAL (no exact divider). */
int can_timing(uint32_t pclk_hz, uint32_t bitrate, can_timing_t *out);

#endif /* AGV_CAN_TIMING_H */
