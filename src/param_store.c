/* Stored parameter image (see agv/param_store.h). Layout, little-endian:
 *   u32 magic, u16 version, u16 count, u32 sequence,
 *   count x { u16 id, u16 reserved (0), f32 value },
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

int agv_param_store_encode(const agv_params_t *p, uint32_t sequence, uint8_t *buf,
                           size_t capacity)
{
    const size_t count = agv_param_count();
    const size_t size = agv_param_store_size();
    if (capacity < size) {
        return -ENOSPC;
    }
    put_u32(buf, AGV_PARAM_STORE_MAGIC);
    put_u16(buf + 4, AGV_PARAM_STORE_VERSION);
    put_u16(buf + 6, (uint16_t)count);
    put_u32(buf + 8, sequence);
    for (size_t i = 0; i < count; i++) {
        const agv_param_desc_t *d = agv_param_desc_at(i);
        uint8_t *e = buf + HEADER_BYTES + i * ENTRY_BYTES;
        const float v = agv_param_get(p, d);
        uint32_t bits;
        memcpy(&bits, &v, sizeof bits);
        put_u16(e, d->id);
        put_u16(e + 2, 0);
        put_u32(e + 4, bits);
    }
    put_u32(buf + size - CRC_BYTES, agv_crc32(buf, size - CRC_BYTES));
    return (int)size;
}

int agv_param_store_decode(const uint8_t *buf, size_t len, agv_params_t *base,
                           uint32_t *sequence, uint16_t *rejected)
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
    uint16_t bad = 0;
    for (size_t i = 0; i < count; i++) {
        const uint8_t *e = buf + HEADER_BYTES + i * ENTRY_BYTES;
        const uint32_t bits = get_u32(e + 4);
        float v;
        memcpy(&v, &bits, sizeof v);
        const agv_param_desc_t *d = agv_param_find(get_u16(e));
        if (d == NULL) {
            continue; /* written by a firmware that knew more parameters */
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
