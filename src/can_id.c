/* CAN protocol v1 identifiers: the id scheme of agv/can_protocol.h. */
#include "agv/can_protocol.h"

#include <errno.h>
#include <stddef.h>

#include "can_internal.h"

/* The id layout: src/can_internal.h (CAN_ID_*). */
#define ID_MAX        0x7FFu /* 11 bits */
#define ID_LOW_BITS   CAN_ID_LOW_BITS
#define ID_NODE_MASK  CAN_ID_NODE_MASK
#define ID_PAGE_SHIFT CAN_ID_PAGE_SHIFT
#define ID_CODE_SHIFT CAN_ID_CODE_SHIFT
#define CODE_NIBBLE   CAN_CODE_NIBBLE
#define CODE_RESERVED CAN_CODE_RESERVED

uint16_t agv_can_id(uint8_t node, agv_msg_code_t code)
{
    return can_id_of(node, code);
}

int agv_can_parse_id(uint16_t id, uint8_t *node, agv_msg_code_t *code)
{
    if (id > ID_MAX || (id & ID_LOW_BITS) != ID_LOW_BITS) {
        return -EINVAL;
    }
    const unsigned page = ((unsigned)id >> ID_PAGE_SHIFT) & 1u;
    const unsigned c = page << 4 | ((unsigned)id >> ID_CODE_SHIFT);
    if ((c & CODE_NIBBLE) == CODE_RESERVED) {
        return -EINVAL;
    }
    if (node != NULL) {
        *node = (uint8_t)(id & ID_NODE_MASK);
    }
    if (code != NULL) {
        *code = (agv_msg_code_t)c;
    }
    return 0;
}
