/* A classic CAN 2.0A frame as the firmware sees it (HAL and codec share it). */
#ifndef AGV_CAN_FRAME_H
#define AGV_CAN_FRAME_H

#include <stdint.h>

typedef struct {
    uint16_t id;     /* 11-bit identifier */
    uint8_t dlc;     /* 0..8 */
    uint8_t data[8];
} agv_can_frame_t;

#endif /* AGV_CAN_FRAME_H */
