/*
 * CAN protocol v1 end-to-end protection: CRC-8/SAE-J1850, the E2E fields of a
 * command frame, and the receiver's counter check and re-sync
 * (agv/can_protocol.h).
 */
#include "agv/can_protocol.h"

#include <errno.h>
#include <stddef.h>

#include "agv/can_codec.h"
#include "can_internal.h"

/* ---- CRC-8/SAE-J1850 ---------------------------------------------------------
 * Table-driven, one lookup per byte (the CRC of every command frame is on
 * the control tick's path). k_crc8[i] is the CRC register after shifting
 * the byte i through the generator with no input following: start with
 * c = i, then 8 times c = (c & 0x80) ? ((c << 1) ^ 0x1D) & 0xFF : (c << 1) & 0xFF
 * (poly 0x1D, MSB first, no reflection). Generated offline with exactly
 * that loop; tests/unit/test_can_protocol.c checks the CRC against an
 * independent bitwise polynomial division. */

#define CRC8_INIT 0xFFu
#define CRC8_XOROUT 0xFFu

static const uint8_t k_crc8[256] = {
    0x00u, 0x1Du, 0x3Au, 0x27u, 0x74u, 0x69u, 0x4Eu, 0x53u,
    0xE8u, 0xF5u, 0xD2u, 0xCFu, 0x9Cu, 0x81u, 0xA6u, 0xBBu,
    0xCDu, 0xD0u, 0xF7u, 0xEAu, 0xB9u, 0xA4u, 0x83u, 0x9Eu,
    0x25u, 0x38u, 0x1Fu, 0x02u, 0x51u, 0x4Cu, 0x6Bu, 0x76u,
    0x87u, 0x9Au, 0xBDu, 0xA0u, 0xF3u, 0xEEu, 0xC9u, 0xD4u,
    0x6Fu, 0x72u, 0x55u, 0x48u, 0x1Bu, 0x06u, 0x21u, 0x3Cu,
    0x4Au, 0x57u, 0x70u, 0x6Du, 0x3Eu, 0x23u, 0x04u, 0x19u,
    0xA2u, 0xBFu, 0x98u, 0x85u, 0xD6u, 0xCBu, 0xECu, 0xF1u,
    0x13u, 0x0Eu, 0x29u, 0x34u, 0x67u, 0x7Au, 0x5Du, 0x40u,
    0xFBu, 0xE6u, 0xC1u, 0xDCu, 0x8Fu, 0x92u, 0xB5u, 0xA8u,
    0xDEu, 0xC3u, 0xE4u, 0xF9u, 0xAAu, 0xB7u, 0x90u, 0x8Du,
    0x36u, 0x2Bu, 0x0Cu, 0x11u, 0x42u, 0x5Fu, 0x78u, 0x65u,
    0x94u, 0x89u, 0xAEu, 0xB3u, 0xE0u, 0xFDu, 0xDAu, 0xC7u,
    0x7Cu, 0x61u, 0x46u, 0x5Bu, 0x08u, 0x15u, 0x32u, 0x2Fu,
    0x59u, 0x44u, 0x63u, 0x7Eu, 0x2Du, 0x30u, 0x17u, 0x0Au,
    0xB1u, 0xACu, 0x8Bu, 0x96u, 0xC5u, 0xD8u, 0xFFu, 0xE2u,
    0x26u, 0x3Bu, 0x1Cu, 0x01u, 0x52u, 0x4Fu, 0x68u, 0x75u,
    0xCEu, 0xD3u, 0xF4u, 0xE9u, 0xBAu, 0xA7u, 0x80u, 0x9Du,
    0xEBu, 0xF6u, 0xD1u, 0xCCu, 0x9Fu, 0x82u, 0xA5u, 0xB8u,
    0x03u, 0x1Eu, 0x39u, 0x24u, 0x77u, 0x6Au, 0x4Du, 0x50u,
    0xA1u, 0xBCu, 0x9Bu, 0x86u, 0xD5u, 0xC8u, 0xEFu, 0xF2u,
    0x49u, 0x54u, 0x73u, 0x6Eu, 0x3Du, 0x20u, 0x07u, 0x1Au,
    0x6Cu, 0x71u, 0x56u, 0x4Bu, 0x18u, 0x05u, 0x22u, 0x3Fu,
    0x84u, 0x99u, 0xBEu, 0xA3u, 0xF0u, 0xEDu, 0xCAu, 0xD7u,
    0x35u, 0x28u, 0x0Fu, 0x12u, 0x41u, 0x5Cu, 0x7Bu, 0x66u,
    0xDDu, 0xC0u, 0xE7u, 0xFAu, 0xA9u, 0xB4u, 0x93u, 0x8Eu,
    0xF8u, 0xE5u, 0xC2u, 0xDFu, 0x8Cu, 0x91u, 0xB6u, 0xABu,
    0x10u, 0x0Du, 0x2Au, 0x37u, 0x64u, 0x79u, 0x5Eu, 0x43u,
    0xB2u, 0xAFu, 0x88u, 0x95u, 0xC6u, 0xDBu, 0xFCu, 0xE1u,
    0x5Au, 0x47u, 0x60u, 0x7Du, 0x2Eu, 0x33u, 0x14u, 0x09u,
    0x7Fu, 0x62u, 0x45u, 0x58u, 0x0Bu, 0x16u, 0x31u, 0x2Cu,
    0x97u, 0x8Au, 0xADu, 0xB0u, 0xE3u, 0xFEu, 0xD9u, 0xC4u,
};

static uint8_t crc8_update(uint8_t crc, uint8_t byte)
{
    return k_crc8[(uint8_t)(crc ^ byte)];
}

uint8_t agv_crc8_j1850(const uint8_t *data, size_t len)
{
    uint8_t crc = CRC8_INIT;
    for (size_t i = 0; i < len; i++) {
        crc = crc8_update(crc, data[i]);
    }
    return (uint8_t)(crc ^ CRC8_XOROUT);
}

/* agv_e2e_crc, inlined into agv_e2e_check (the receiver of every command
 * frame). */
AGV_ALWAYS_INLINE uint8_t e2e_crc(uint16_t id, const uint8_t *payload, uint8_t dlc,
                                  uint8_t crc_byte_index)
{
    const unsigned n = (dlc < 8u) ? (unsigned)dlc : 8u; /* (this form: cppcheck 2.10 misreads "dlc > 8u ? 8u : dlc") */
    const unsigned skip = crc_byte_index < n ? crc_byte_index : n;
    unsigned crc = k_crc8[CRC8_INIT ^ (id & 0xFFu)];
    crc = k_crc8[crc ^ ((unsigned)id >> 8)];
    if ((n == 8u) && (skip == 7u)) {
        /* The per-tick commands (TWIST_CMD, WHEEL_CMD): CRC in the last of
         * eight bytes, the seven before it written out (no loop overhead). */
        crc = k_crc8[crc ^ payload[0]];
        crc = k_crc8[crc ^ payload[1]];
        crc = k_crc8[crc ^ payload[2]];
        crc = k_crc8[crc ^ payload[3]];
        crc = k_crc8[crc ^ payload[4]];
        crc = k_crc8[crc ^ payload[5]];
        crc = k_crc8[crc ^ payload[6]];
    } else {
        /* the bytes before and after the CRC byte */
        for (unsigned i = 0; i < skip; i++) {
            crc = k_crc8[crc ^ payload[i]];
        }
        for (unsigned i = skip + 1u; i < n; i++) {
            crc = k_crc8[crc ^ payload[i]];
        }
    }
    return (uint8_t)(crc ^ CRC8_XOROUT);
}

uint8_t agv_e2e_crc(uint16_t id, const uint8_t *payload, uint8_t dlc, uint8_t crc_byte_index)
{
    return e2e_crc(id, payload, dlc, crc_byte_index);
}

int agv_can_e2e_fields_table(const agv_can_msg_desc_t *d, const agv_can_frame_t *in,
                             uint8_t *crc_byte_index, uint8_t *counter)
{
    if (d == NULL || in == NULL || (d->flags & AGV_CAN_MSG_E2E) == 0u) {
        return -EINVAL;
    }
    if (in->dlc != d->dlc) {
        return -EBADMSG;
    }
    /* One pass: the counter, and the first CRC signal as crc_byte_of. */
    const frame_word_t w = load_word(in->data);
    uint8_t crc_index = 0u;
    bool crc_found = false;
    /* n and the table in locals: the stores below may alias *d */
    const agv_can_signal_t *const sig = d->signals;
    const unsigned n = d->n_signals;
    for (unsigned i = 0; i < n; i++) {
        const agv_can_signal_t *s = &sig[i];
        if (s->role == AGV_SIG_COUNTER) {
            if (counter != NULL) {
                *counter = (uint8_t)word_get(w.lo, w.hi, s->start_bit, s->length_bit);
            }
        } else if (s->role == AGV_SIG_CRC && !crc_found) {
            crc_index = (uint8_t)(s->start_bit / 8u);
            crc_found = true;
        } else {
            /* a value signal: not E2E */
        }
    }
    if (crc_byte_index != NULL) {
        *crc_byte_index = crc_index;
    }
    return 0;
}

/* TWIST_CMD, received every tick, without the table walk: counter at bits
 * 48..51, CRC in byte 7 (checked against the table by test_can_fast.c). */
int agv_can_e2e_fields(const agv_can_msg_desc_t *d, const agv_can_frame_t *in,
                       uint8_t *crc_byte_index, uint8_t *counter)
{
    int rc = 0;
    if ((in != NULL) && (d == &agv_can_message_table[AGV_MSG_INDEX_TWIST_CMD])) {
        if (in->dlc != 8u) {
            rc = -EBADMSG;
        } else {
            if (counter != NULL) {
                *counter = (uint8_t)(in->data[6] & 0x0Fu);
            }
            if (crc_byte_index != NULL) {
                *crc_byte_index = 7u;
            }
        }
    } else {
        rc = agv_can_e2e_fields_table(d, in, crc_byte_index, counter);
    }
    return rc;
}

void agv_e2e_reset(agv_e2e_rx_state_t *s)
{
    if (s != NULL) {
        s->last_counter = 0u;
        s->synced = false;
        s->guard_last = false;
    }
}

/* agv_e2e_resync for a state that is not NULL. */
AGV_ALWAYS_INLINE void e2e_resync(agv_e2e_rx_state_t *s)
{
    if (s->synced) {
        s->synced = false;
        s->guard_last = true;
    }
}

void agv_e2e_resync(agv_e2e_rx_state_t *s)
{
    if (s != NULL) {
        e2e_resync(s);
    }
}

/* agv_e2e_check for s and frame not NULL; inlined into agv_e2e_check and
 * into the TWIST_CMD receiver below. */
AGV_ALWAYS_INLINE agv_e2e_result_t e2e_check(agv_e2e_rx_state_t *s, const agv_can_frame_t *frame,
                                             uint8_t crc_byte_index, uint8_t counter,
                                             uint8_t window, bool enabled)
{
    if (!enabled) {
        s->synced = false;
        s->guard_last = false;
        return AGV_E2E_OK;
    }
    const uint8_t dlc = frame->dlc;
    bool crc_bad;
    if ((dlc == 8u) && (crc_byte_index == 7u)) {
        /* the per-tick commands: e2e_crc specialised for this case */
        crc_bad = e2e_crc(frame->id, frame->data, 8u, 7u) != frame->data[7];
    } else {
        crc_bad = (dlc > 8u) || (crc_byte_index >= dlc) ||
                  (e2e_crc(frame->id, frame->data, dlc, crc_byte_index) !=
                   frame->data[crc_byte_index]);
    }
    if (crc_bad) {
        return AGV_E2E_BAD_CRC;
    }
    const uint8_t c = counter & 0x0Fu;
    if (s->synced) {
        const uint8_t delta = (uint8_t)((c - s->last_counter) & 0x0Fu);
        if (delta == 0u) {
            return AGV_E2E_REPEATED;
        }
        const uint8_t w =
            window < 1u ? 1u : (window > AGV_E2E_WINDOW_MAX ? AGV_E2E_WINDOW_MAX : window);
        if (delta > w) {
            /* A forward jump (up to half the counter range) means frames
             * were lost; the CRC is good, so this one is genuine: reject it
             * but follow its counter, so that a burst of losses costs one
             * more frame instead of a whole counter cycle. A larger delta is
             * a frame from the past and leaves the state alone. */
            if (delta <= 8u) {
                s->last_counter = c;
            }
            return AGV_E2E_JUMP;
        }
    } else if (s->guard_last && c == s->last_counter) {
        return AGV_E2E_REPEATED;
    } else {
        /* not synced, no guard: re-sync to any counter */
    }
    s->last_counter = c;
    s->synced = true;
    s->guard_last = false;
    return AGV_E2E_OK;
}

agv_e2e_result_t agv_e2e_check(agv_e2e_rx_state_t *s, const agv_can_frame_t *frame,
                               uint8_t crc_byte_index, uint8_t counter, uint8_t window,
                               bool enabled)
{
    if (s == NULL || frame == NULL) {
        return AGV_E2E_BAD_CRC;
    }
    return e2e_check(s, frame, crc_byte_index, counter, window, enabled);
}

/* ---- the TWIST_CMD receiver -------------------------------------------------
 * agv_can_e2e_fields' fast path (counter at bits 48..51, CRC in byte 7),
 * e2e_check and the decoder's word conversion, for the one id. */
agv_twist_rx_result_t agv_can_rx_twist_cmd(const agv_can_frame_t *f, agv_e2e_rx_state_t *s,
                                           agv_twist_rx_opts_t opts, agv_msg_twist_cmd_t *msg)
{
    agv_twist_rx_result_t r = AGV_TWIST_RX_OTHER;
    if ((f != NULL) && (s != NULL) && (msg != NULL) && (opts.node <= CAN_ID_NODE_MASK) &&
        (f->id == CAN_TWIST_ID(opts.node))) {
        if (f->dlc != 8u) {
            r = AGV_TWIST_RX_BAD_LENGTH;
        } else {
            if (opts.resync) {
                e2e_resync(s);
            }
            const agv_e2e_result_t e2e = e2e_check(s, f, 7u, (uint8_t)(f->data[6] & 0x0Fu),
                                                   opts.window, opts.e2e_enabled);
            if (e2e == AGV_E2E_OK) {
                r = (twist_cmd_from_word(load_word(f->data), msg) == 0) ? AGV_TWIST_RX_TAKEN
                                                                        : AGV_TWIST_RX_RANGE;
            } else if (e2e == AGV_E2E_BAD_CRC) {
                r = AGV_TWIST_RX_BAD_CRC;
            } else if (e2e == AGV_E2E_REPEATED) {
                r = AGV_TWIST_RX_REPEATED;
            } else {
                r = AGV_TWIST_RX_JUMP;
            }
        }
    }
    return r;
}
