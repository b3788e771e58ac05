/*
 * The stored parameter image: a header, (id, value) pairs and a CRC-32.
 *
 * Values are matched by id on load, so an image written by an older
 * firmware still loads (missing ids keep their defaults, unknown ids are
 * skipped) and every value is range-checked before use. Two copies live in
 * two storage slots; the valid one with the highest sequence number wins,
 * so a power loss while one slot is written leaves the other usable.
 */
#ifndef AGV_PARAM_STORE_H
#define AGV_PARAM_STORE_H

#include <stddef.h>
#include <stdint.h>

#include "agv/params.h"

#define AGV_PARAM_STORE_MAGIC 0x50564741u /* "AGVP" */
#define AGV_PARAM_STORE_VERSION 1u
/* The board's image buffer (src/app/app.c): the whole parameter table
 * (agv_param_store_size(), 1072 bytes for 132 parameters) and room for 58
 * changed CANopen sub-objects of 8 bytes (docs/canopen.md, "Store and
 * restore"; tests/unit/test_params.c checks the table fits with room). */
#define AGV_PARAM_STORE_CAPACITY 1536u

/* Bytes needed for the current table. */
size_t agv_param_store_size(void);

/* Writes the image; returns its length or -ENOSPC. */
int agv_param_store_encode(const agv_params_t *p, uint32_t sequence, uint8_t *buf,
                           size_t capacity);

/*
 * Reads an image over `base` (normally the default preset): returns 0 and
 * the sequence number, or -EBADMSG (bad magic, version, length or CRC). A
 * value that fails its range check keeps the base value and is counted in
 * *rejected (may be NULL).
 */
int agv_param_store_decode(const uint8_t *buf, size_t len, agv_params_t *base,
                           uint32_t *sequence, uint16_t *rejected);

/*
 * Extension entries: ids from AGV_PARAM_STORE_EXT_MIN on are not parameters
 * of the table but other stored objects (the CANopen objects, agv/canopen.h),
 * with a 16-bit `aux` in the reserved field and 32 raw bits. A firmware
 * that does not know them skips them like any unknown id.
 *
 * Writing: agv_param_store_begin (the table's entries), agv_param_store_add
 * per extension entry, agv_param_store_end (count and CRC); each returns
 * the length so far or -ENOSPC, and takes the previous length (negative
 * lengths pass through, so the calls chain without checks in between).
 * Reading: agv_param_store_entries checks the image, agv_param_store_entry
 * reads entry i.
 */
#define AGV_PARAM_STORE_EXT_MIN 0x8000u

int agv_param_store_begin(const agv_params_t *p, uint32_t sequence, uint8_t *buf,
                          size_t capacity);
int agv_param_store_add(uint8_t *buf, int len, size_t capacity, uint16_t id, uint16_t aux,
                        uint32_t bits);
int agv_param_store_end(uint8_t *buf, int len, size_t capacity);

/* The entry count of a valid image, or -EBADMSG (bad magic, version,
 * length or CRC). */
int agv_param_store_entries(const uint8_t *buf, size_t len);
/* Entry i (< the count) of a checked image. */
void agv_param_store_entry(const uint8_t *buf, size_t i, uint16_t *id, uint16_t *aux,
                           uint32_t *bits);

/* CRC-32 (IEEE 802.3, reflected, init and final xor 0xFFFFFFFF). */
uint32_t agv_crc32(const uint8_t *data, size_t len);

#endif /* AGV_PARAM_STORE_H */
