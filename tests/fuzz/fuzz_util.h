/*
 * Shared by the fuzz harnesses (tests/fuzz/): reading the fuzzer's bytes,
 * reporting a finding, and the protocol facts the harnesses need written
 * again from docs/can-protocol.md (bit extraction, CRC-8, identifiers), so
 * that no oracle leans on the code it checks.
 */
#ifndef FUZZ_UTIL_H
#define FUZZ_UTIL_H

#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- the input --------------------------------------------------------------- */

typedef struct {
    const uint8_t *p;
    size_t n;
} fz_in_t;

static inline bool fz_more(const fz_in_t *in) { return in->n > 0u; }

static inline uint8_t fz_u8(fz_in_t *in)
{
    if (in->n == 0u) {
        return 0u;
    }
    in->n--;
    return *in->p++;
}

static inline uint16_t fz_u16(fz_in_t *in)
{
    const uint16_t lo = fz_u8(in);
    return (uint16_t)(lo | (uint16_t)(fz_u8(in) << 8));
}

static inline uint32_t fz_u32(fz_in_t *in)
{
    const uint32_t lo = fz_u16(in);
    return lo | ((uint32_t)fz_u16(in) << 16);
}

static inline float fz_f32_bits(fz_in_t *in)
{
    const uint32_t b = fz_u32(in);
    float f;
    memcpy(&f, &b, sizeof f);
    return f;
}

/* ---- findings ------------------------------------------------------------------ */

/* Known-bug classes that are tolerated (AGV_FUZZ_KNOWN="1,3,..." from
 * tests/fuzz/known_failures.txt, issue 14's item numbers): a check tied to a
 * listed item stays quiet in the bounded runs of make test. Replaying a
 * regression input runs without it, so every check is armed. */
static inline bool fz_known(int item)
{
    static int parsed = 0;
    static unsigned mask = 0u;
    if (!parsed) {
        parsed = 1;
        const char *e = getenv("AGV_FUZZ_KNOWN");
        while (e != NULL && *e != '\0') {
            char *end = NULL;
            const long v = strtol(e, &end, 10);
            if (end == e) {
                e++;
                continue;
            }
            if (v > 0 && v < 32) {
                mask |= 1u << v;
            }
            e = end;
        }
    }
    return item > 0 && item < 32 && (mask & (1u << item)) != 0u;
}

/* A finding: one line naming the class (and the issue item it belongs to,
 * 0 for none), then abort() so that libFuzzer stores the input. */
__attribute__((noreturn, format(printf, 2, 3))) static inline void fz_fail(int item,
                                                                           const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "\nFUZZ FINDING [item %d]: ", item);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    abort();
}

/* ---- protocol facts (docs/can-protocol.md) --------------------------------------- */

/* Intel bit numbering: byte i holds bits 8i..8i+7, the LSB at `start`. */
static inline uint64_t fz_get_bits(const uint8_t d[8], unsigned start, unsigned len)
{
    uint64_t v = 0u;
    for (unsigned i = 0; i < len; i++) {
        const unsigned b = start + i;
        v |= (uint64_t)((d[b / 8u] >> (b % 8u)) & 1u) << i;
    }
    return v;
}

static inline int64_t fz_get_signed(const uint8_t d[8], unsigned start, unsigned len)
{
    const uint64_t v = fz_get_bits(d, start, len);
    const uint64_t sign = 1ull << (len - 1u);
    return (int64_t)(v ^ sign) - (int64_t)sign;
}

static inline void fz_set_bits(uint8_t d[8], unsigned start, unsigned len, uint64_t v)
{
    for (unsigned i = 0; i < len; i++) {
        const unsigned b = start + i;
        d[b / 8u] = (uint8_t)((d[b / 8u] & ~(1u << (b % 8u))) | (((v >> i) & 1u) << (b % 8u)));
    }
}

/* CRC-8/SAE-J1850 by bitwise division: poly 0x1D, init 0xFF, final xor 0xFF. */
static inline uint8_t fz_crc8_update(uint8_t crc, uint8_t byte)
{
    crc ^= byte;
    for (int k = 0; k < 8; k++) {
        crc = (uint8_t)((crc & 0x80u) != 0u ? (crc << 1) ^ 0x1Du : crc << 1);
    }
    return crc;
}

/* The E2E CRC: over id & 0xFF, id >> 8, then the payload except the CRC byte. */
static inline uint8_t fz_e2e_crc(uint16_t id, const uint8_t *data, unsigned dlc, unsigned crc_at)
{
    uint8_t c = 0xFFu;
    c = fz_crc8_update(c, (uint8_t)(id & 0xFFu));
    c = fz_crc8_update(c, (uint8_t)(id >> 8));
    for (unsigned i = 0; i < dlc && i < 8u; i++) {
        if (i != crc_at) {
            c = fz_crc8_update(c, data[i]);
        }
    }
    return (uint8_t)(c ^ 0xFFu);
}

/* id = ((code & 0x0F) << 7) | 0x70 | ((code >> 4) << 3) | node */
static inline uint16_t fz_id(unsigned code, unsigned node)
{
    return (uint16_t)(((code & 0x0Fu) << 7) | 0x70u | ((code >> 4) << 3) | (node & 7u));
}

/* The inverse: false when the id is not of this protocol (more than 11 bits,
 * low 7 bits not 0x70..0x7F, code low nibble 0x0F). */
static inline bool fz_parse_id(unsigned id, unsigned *code, unsigned *node)
{
    if (id > 0x7FFu || (id & 0x70u) != 0x70u || ((id >> 7) & 0x0Fu) == 0x0Fu) {
        return false;
    }
    *code = ((id >> 7) & 0x0Fu) | (((id >> 3) & 1u) << 4);
    *node = id & 7u;
    return true;
}

#endif /* FUZZ_UTIL_H */
