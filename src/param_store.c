/* Stored parameter image (see agv/param_store.h). Layout, little-endian:
 *   u32 magic, u16 version, u16 count, u32 sequence,
 *   count x { u16 id, u16 aux (0 for parameters), f32 value or 32 raw bits },
 *   u32 crc32 of everything before it. */
#include "agv/param_store.h"

#include <errno.h>
#include <string.h>

#define HEADER_BYTES 12u
#define ENTRY_BYTES 8u
#define CRC_BYTES 4u

uint32_t agv_crc32(const uint8_t *data, size_t len)
{
    uint32_t crc = 0xFFFFFFFFu;
    for (size_t i = 0; i < len; i++) {
        crc ^= data[i];
        for (int bit = 0; bit < 8; bit++) {
            crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
        }
    }
    return crc ^ 0xFFFFFFFFu;
}

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    put_u16(p, (uint16_t)v);
    put_u16(p + 2, (uint16_t)(v >> 16));
}

static uint16_t get_u16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)get_u16(p) | ((uint32_t)get_u16(p + 2) << 16);
}

size_t agv_param_store_size(void)
{
    return HEADER_BYTES + agv_param_count() * ENTRY_BYTES + CRC_BYTES;
}

static void put_entry(uint8_t *e, uint16_t id, uint16_t aux, uint32_t bits)
{
    put_u16(e, id);
    put_u16(e + 2, aux);
    put_u32(e + 4, bits);
}

int agv_param_store_begin(const agv_params_t *p, uint32_t sequence, uint8_t *buf,
                          size_t capacity)
{
    const size_t count = agv_param_count();
    if (capacity < agv_param_store_size()) {
        return -ENOSPC;
    }
    put_u32(buf, AGV_PARAM_STORE_MAGIC);
    put_u16(buf + 4, AGV_PARAM_STORE_VERSION);
    put_u32(buf + 8, sequence);
    for (size_t i = 0; i < count; i++) {
        const agv_param_desc_t *d = agv_param_desc_at(i);
        const float v = agv_param_get(p, d);
        uint32_t bits;
        memcpy(&bits, &v, sizeof bits);
        put_entry(buf + HEADER_BYTES + i * ENTRY_BYTES, d->id, 0, bits);
    }
    return (int)(HEADER_BYTES + count * ENTRY_BYTES);
}

int agv_param_store_add(uint8_t *buf, int len, size_t capacity, uint16_t id, uint16_t aux,
                        uint32_t bits)
{
    if (len < 0) {
        return len;
    }
    if ((size_t)len + ENTRY_BYTES + CRC_BYTES > capacity ||
        ((size_t)len - HEADER_BYTES) / ENTRY_BYTES >= UINT16_MAX) {
        return -ENOSPC;
    }
    put_entry(buf + len, id, aux, bits);
    return len + (int)ENTRY_BYTES;
}

int agv_param_store_end(uint8_t *buf, int len, size_t capacity)
{
    if (len < 0 || (size_t)len + CRC_BYTES > capacity) {
        return len < 0 ? len : -ENOSPC;
    }
    put_u16(buf + 6, (uint16_t)(((size_t)len - HEADER_BYTES) / ENTRY_BYTES));
    put_u32(buf + len, agv_crc32(buf, (size_t)len));
    return len + (int)CRC_BYTES;
}

int agv_param_store_encode(const agv_params_t *p, uint32_t sequence, uint8_t *buf,
                           size_t capacity)
{
    return agv_param_store_end(buf, agv_param_store_begin(p, sequence, buf, capacity), capacity);
}

int agv_param_store_entries(const uint8_t *buf, size_t len)
{
    if (buf == NULL || len < HEADER_BYTES + CRC_BYTES ||
        get_u32(buf) != AGV_PARAM_STORE_MAGIC || get_u16(buf + 4) != AGV_PARAM_STORE_VERSION) {
        return -EBADMSG;
    }
    const size_t count = get_u16(buf + 6);
    const size_t size = HEADER_BYTES + count * ENTRY_BYTES + CRC_BYTES;
    if (size > len || get_u32(buf + size - CRC_BYTES) != agv_crc32(buf, size - CRC_BYTES)) {
        return -EBADMSG;
    }
    return (int)count;
}

void agv_param_store_entry(const uint8_t *buf, size_t i, uint16_t *id, uint16_t *aux,
                           uint32_t *bits)
{
    const uint8_t *e = buf + HEADER_BYTES + i * ENTRY_BYTES;
    *id = get_u16(e);
    *aux = get_u16(e + 2);
    *bits = get_u32(e + 4);
}

int agv_param_store_decode(const uint8_t *buf, size_t len, agv_params_t *base,
                           uint32_t *sequence, uint16_t *rejected)
{
    const int n = agv_param_store_entries(buf, len);
    if (n < 0) {
        return n;
    }
    const size_t count = (size_t)n;
    uint16_t bad = 0;
    for (size_t i = 0; i < count; i++) {
        const uint8_t *e = buf + HEADER_BYTES + i * ENTRY_BYTES;
        const uint32_t bits = get_u32(e + 4);
        float v;
        memcpy(&v, &bits, sizeof v);
        const agv_param_desc_t *d = agv_param_find(get_u16(e));
        if (d == NULL) {
            continue; /* an extension entry, or a firmware that knew more parameters */
        }
        if (agv_param_set(base, d->id, v, false) != AGV_PARAM_OK) {
            bad++;
        }
    }
    if (sequence != NULL) {
        *sequence = get_u32(buf + 8);
    }
    if (rejected != NULL) {
        *rejected = bad;
    }
    return 0;
}
