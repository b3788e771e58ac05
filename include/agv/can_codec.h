/*
 * The table-driven reference paths of the CAN codec (src/can_codec.c,
 * src/can_e2e.c).
 *
 * agv_can_encode, agv_can_decode and agv_can_e2e_fields (agv/can_protocol.h)
 * take a specialised straight-line path for the messages of every control
 * tick (TWIST_CMD in, the four-wheel telemetry out) and these functions for
 * all others. Same contracts as the public functions; exported so that the
 * unit tests can compare the two paths.
 */
#ifndef AGV_CAN_CODEC_H
#define AGV_CAN_CODEC_H

#include <stdint.h>

#include "agv/can_protocol.h"

int agv_can_encode_table(const agv_can_msg_desc_t *d, const void *msg, uint8_t node,
                         agv_can_frame_t *out);
int agv_can_decode_table(const agv_can_msg_desc_t *d, const agv_can_frame_t *in, void *msg);
int agv_can_e2e_fields_table(const agv_can_msg_desc_t *d, const agv_can_frame_t *in,
                             uint8_t *crc_byte_index, uint8_t *counter);

#endif /* AGV_CAN_CODEC_H */
