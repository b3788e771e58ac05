/*
 * Shared by the CAN protocol files (src/can_id.c, can_messages.c,
 * can_codec.c, can_e2e.c); not a public header. The frame word helpers are
 * inlined at every use: the codec and the E2E receiver are on the tick path.
 */
#ifndef AGV_CAN_INTERNAL_H
#define AGV_CAN_INTERNAL_H

#include <errno.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "agv/can_protocol.h"
#include "agv/inline_util.h"

/* Positions in agv_can_message_table: the order of AGV_CAN_MESSAGES, which
 * is code order. */
enum {
#define AGV_CAN_INDEX(CODE, name, type) AGV_MSG_INDEX_##CODE,
    AGV_CAN_MESSAGES(AGV_CAN_INDEX)
#undef AGV_CAN_INDEX
    AGV_MSG_INDEX_COUNT
};

/* The message descriptors (src/can_messages.c), AGV_MSG_INDEX_COUNT of them,
 * indexed by AGV_MSG_INDEX_*. */
extern const agv_can_msg_desc_t agv_can_message_table[AGV_MSG_INDEX_COUNT];

/* ---- identifiers ------------------------------------------------------------
 * id = ((code & 0x0F) << 7) | 0x70 | ((code >> 4) << 3) | node
 * (agv/can_protocol.h). agv_can_id() is this; the per-tick codec paths
 * inline it. */
#define CAN_ID_LOW_BITS   0x70u /* bits 4..6 of every protocol id */
#define CAN_ID_NODE_MASK  0x07u /* bits 0..2 */
#define CAN_ID_PAGE_SHIFT 3     /* bit 3: the code's bit 4 */
#define CAN_ID_CODE_SHIFT 7     /* bits 7..10: the code's low nibble */
#define CAN_CODE_NIBBLE   0x0Fu
#define CAN_CODE_RESERVED 0x0Fu /* low nibble 0x0F: the CANopen-restricted 0x7F0..0x7FF */
#define CAN_CODE_MAX      0x1Eu

/* The id of node 0 for a valid code (the node's id is this | node). */
#define CAN_ID_BASE(code)                                                            \
    ((uint16_t)((((unsigned)(code) & CAN_CODE_NIBBLE) << CAN_ID_CODE_SHIFT) |        \
                CAN_ID_LOW_BITS | (((unsigned)(code) >> 4) << CAN_ID_PAGE_SHIFT)))

AGV_ALWAYS_INLINE uint16_t can_id_of(uint8_t node, agv_msg_code_t code)
{
    const unsigned c = (unsigned)code;
    uint16_t id = 0u;
    if ((node <= AGV_CAN_NODE_MAX) && (c <= CAN_CODE_MAX) &&
        ((c & CAN_CODE_NIBBLE) != CAN_CODE_RESERVED)) {
        id = (uint16_t)(CAN_ID_BASE(c) | node);
    }
    return id;
}

/* ---- bit packer -----------------------------------------------------------
 * The frame as one 64-bit little-endian word (Intel bit n is word bit n),
 * kept as two 32-bit halves: lo = bytes 0..3, hi = bytes 4..7. The
 * Cortex-M4 has no 64-bit shifts, and a signal lies in one half or
 * straddles the middle once. The codec assembles the word from the bytes
 * once per frame, not once per signal; the byte-wise form is portable and
 * compilers turn it into one load or store on little-endian targets. */

typedef struct {
    uint32_t lo; /* Intel bits 0..31 */
    uint32_t hi; /* Intel bits 32..63 */
} frame_word_t;

AGV_ALWAYS_INLINE uint32_t load_le32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

AGV_ALWAYS_INLINE void store_le32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

/* The frame word's eight bytes in data order. On a little-endian target
 * the two halves are the bytes as they are in memory, and the copy is two
 * word stores (the Cortex-M4 stores unaligned words; GCC does not merge
 * the byte-wise form into them, for the data field at offset 3 of the
 * frame). */
#if defined(__BYTE_ORDER__) && (__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__)
#define CAN_WORD_STORE_LE 1
typedef union {
    uint32_t half[2];
    uint8_t byte[8];
} frame_bytes_t;
#else
#define CAN_WORD_STORE_LE 0
#endif

AGV_ALWAYS_INLINE frame_word_t load_word(const uint8_t data[8])
{
    const frame_word_t w = { load_le32(data), load_le32(data + 4) };
    return w;
}

AGV_ALWAYS_INLINE void store_word(uint8_t data[8], frame_word_t w)
{
#if CAN_WORD_STORE_LE
    frame_bytes_t b;
    b.half[0] = w.lo;
    b.half[1] = w.hi;
    (void)memcpy(data, b.byte, sizeof b.byte);
#else
    store_le32(data, w.lo);
    store_le32(data + 4, w.hi);
#endif
}


/* The low `length` bits set, length 1..32. */
AGV_ALWAYS_INLINE uint32_t low_mask(unsigned length)
{
    return 0xFFFFFFFFu >> (32u - length);
}

/* Bits start..start+length-1 of the word (lo, hi); (start, length) must be
 * bits_valid. */
AGV_ALWAYS_INLINE uint32_t word_get(uint32_t lo, uint32_t hi, unsigned start, unsigned length)
{
    uint32_t v;
    if (start >= 32u) {
        v = hi >> (start - 32u);
    } else if (start == 0u) {
        v = lo; /* a shift by 32 would be undefined */
    } else {
        v = (lo >> start) | (hi << (32u - start));
    }
    return v & low_mask(length);
}

/* Replaces bits start..start+length-1 of *w by the low bits of raw;
 * (start, length) must be bits_valid. */
AGV_ALWAYS_INLINE void word_set(frame_word_t *w, unsigned start, unsigned length, uint32_t raw)
{
    const uint32_t m = low_mask(length);
    const uint32_t v = raw & m;
    if (start >= 32u) {
        const unsigned s = start - 32u;
        w->hi = (w->hi & ~(m << s)) | (v << s);
        return;
    }
    w->lo = (w->lo & ~(m << start)) | (v << start);
    if (start + length > 32u) {
        /* straddles the middle (start >= 1 here): the upper part goes to hi */
        const unsigned s = 32u - start;
        w->hi = (w->hi & ~(m >> s)) | (v >> s);
    }
}

/* Two's complement of the low `length` bits of u (length 1..32), without
 * implementation-defined conversions or shifts. */
AGV_ALWAYS_INLINE int32_t sign_extend(uint32_t u, unsigned length)
{
    const uint32_t sign = (uint32_t)1u << (length - 1u);
    const uint32_t x = (u & low_mask(length)) ^ sign; /* value + sign, in [0, 2 sign) */
    if (x >= sign) {
        return (int32_t)(x - sign);
    }
    return -(int32_t)(sign - 1u - x) - 1; /* sign - 1 - x in [0, sign - 1] */
}

/* ---- TWIST_CMD ------------------------------------------------------------
 * vx, vy, wz signed 16 bit at 0/16/32 (0.1 mm/s, 0.1 mrad/s), counter 4
 * bits at 48, frame 1 bit at 52, bits 53..55 unused, CRC at 56 (checked
 * against the table by tests/unit/test_can_fast.c). */
#define CAN_TWIST_RAW_PER_UNIT 10000.0f
#define CAN_TWIST_UNUSED_HI    0x00E00000u /* bits 53..55 of the frame, in hi */
#define CAN_TWIST_ID(node)     ((uint16_t)(CAN_ID_BASE(AGV_MSG_TWIST_CMD) | (node)))

/* The signals of a TWIST_CMD frame of the right id and length (word w) into
 * m: 0, or -EINVAL when one of the
 * unused bits is set (m untouched). The struct comes out as the table decoder leaves it
 * (padding bytes 0), each word with one store: the three floats, then
 * counter, frame and padding as one word (so no byte of it is left as it
 * was). The layout vx 0, vy 4, wz 8,
 * counter 12, world_frame 13, size 16 is checked by test_can_fast.c
 * (test_twist_layout). */
AGV_ALWAYS_INLINE int twist_cmd_from_word(frame_word_t w, agv_msg_twist_cmd_t *m)
{
    int rc = -EINVAL;
    if ((w.hi & CAN_TWIST_UNUSED_HI) == 0u) {
        const float vx = (float)sign_extend(w.lo, 16u) / CAN_TWIST_RAW_PER_UNIT;
        const float vy = (float)sign_extend(w.lo >> 16, 16u) / CAN_TWIST_RAW_PER_UNIT;
        const float wz = (float)sign_extend(w.hi, 16u) / CAN_TWIST_RAW_PER_UNIT;
#if CAN_WORD_STORE_LE
        /* counter (byte 12), world_frame (byte 13), padding: one register */
        const uint32_t tail = ((w.hi >> 16) & 0x0Fu) | (((w.hi >> 20) & 0x01u) << 8);
#else
        const uint8_t tail[4] = { (uint8_t)((w.hi >> 16) & 0x0Fu), /* counter */
                                  (uint8_t)((w.hi >> 20) & 0x01u), /* world_frame */
                                  0u, 0u };
#endif
        m->vx_m_s = vx; /* each a store from the FPU register */
        m->vy_m_s = vy;
        m->wz_rad_s = wz;
        unsigned char *const bytes = (unsigned char *)m;
        (void)memcpy(&bytes[offsetof(agv_msg_twist_cmd_t, counter)], &tail, sizeof tail);
        rc = 0;
    }
    return rc;
}

/* Largest raw value of a signal (length 1..32). */
static inline uint32_t raw_max(const agv_can_signal_t *s)
{
    return s->encoding == AGV_SIG_SIGNED ? ((uint32_t)1u << (s->length_bit - 1u)) - 1u
                                         : low_mask(s->length_bit);
}

#endif /* AGV_CAN_INTERNAL_H */
