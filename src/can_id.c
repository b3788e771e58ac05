/* CAN protocol v1 identifiers: the id scheme of agv/can_protocol.h. */
#include "agv/can_protocol.h"

#include <errno.h>
#include <stddef.h>

/* id = ((code & 0x0F) << 7) | 0x70 | ((code >> 4) << 3) | node */
#define ID_MAX        0x7FFu /* 11 bits */
#define ID_LOW_BITS   0x70u /* bits 4..6 of every protocol id */
#define ID_NODE_MASK  0x07u /* bits 0..2 */
#define ID_PAGE_SHIFT 3     /* bit 3: the code's bit 4 */
#define ID_CODE_SHIFT 7     /* bits 7..10: the code's low nibble */
#define CODE_NIBBLE   0x0Fu
#define CODE_RESERVED 0x0Fu /* low nibble 0x0F: the CANopen-restricted 0x7F0..0x7FF */
#define CODE_MAX      0x1Eu

uint16_t agv_can_id(uint8_t node, agv_msg_code_t code)
{
    const unsigned c = (unsigned)code;
    if (node > AGV_CAN_NODE_MAX || c > CODE_MAX || (c & CODE_NIBBLE) == CODE_RESERVED) {
        return 0u;
    }
    return (uint16_t)(((c & CODE_NIBBLE) << ID_CODE_SHIFT) | ID_LOW_BITS |
                      ((c >> 4) << ID_PAGE_SHIFT) | node);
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
