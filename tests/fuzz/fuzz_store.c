/*
 * libFuzzer harness: the stored parameter image (src/param_store.c) and the
 * two-slot save and load of the application (src/app/app.c), with torn
 * writes.
 *
 * Part 1 (the first input byte odd): the bytes are an image. An
 * independent reader written from the documented layout (docs/can-protocol.md
 * "Storage", src/param_store.c's header: u32 magic, u16 version, u16 count,
 * u32 sequence, count x {u16 id, u16 reserved, f32 value}, u32 CRC-32 of
 * everything before it) says whether it must load and what each value must
 * become; the decoder must agree, value for value.
 *
 * Part 2: a script of saves, power losses and reboots against the
 * application's own save_params()/load_params(), on a flash model: an erase
 * sets a slot to 0xFF, programming writes bytes in order, and a power loss
 * can stop either part at any byte (or a write can fail and return -EIO with
 * the power on). After every reboot the parameters loaded must be those of
 * the newest image that is still complete in a slot -- with torn writes
 * only, the last save of which at least one copy completed -- or, when no
 * slot holds a complete image, the defaults with from_storage false; never
 * a mix. Without bit rot, the newest save with a write that completed
 * (reported as done, or cut off by the power before the application could
 * hear of it) must always still be in a slot: the point of writing the
 * older slot first. The model knows each image by the bytes of the write that
 * completed, not by decoding.
 *
 * app.c is included into this file so that its static functions and state
 * are reachable, and the HAL it calls is a fake below.
 */
#include <errno.h>
#include <math.h>

#include "agv/param_store.h"
#include "agv/params.h"
#include "agv_hal.h"
#include "fuzz_util.h"

/* ---- the fake HAL ------------------------------------------------------------------ */

#define SLOT_BYTES 2048u

static uint8_t g_flash[AGV_HAL_NV_SLOTS][SLOT_BYTES];
static struct {
    int armed;         /* tear the write with this number (1-based, 0: none) */
    int writes;        /* writes since armed */
    bool during_erase; /* the tear hits the erase, else the programming */
    size_t at;         /* bytes erased / programmed before it stops */
    bool power_lost;   /* the tear cuts the power (else: -EIO, power stays) */
    bool dead;         /* power gone: nothing more happens until the reboot */
} g_tear;

/* Complete writes, in order: what each slot may hold. */
#define MAX_IMAGES 64
static struct {
    uint8_t bytes[AGV_PARAM_STORE_CAPACITY];
    size_t len;
    agv_params_t params;
    unsigned order; /* which save */
    bool promised;  /* the HAL said 0, or the power went before the application heard */
} g_images[MAX_IMAGES];
static int g_nimages;
static unsigned g_save_no;
static bool g_bit_rot; /* the script damaged a slot itself */

int hal_init(void) { return 0; }
uint32_t hal_boot_status(void) { return 0u; }
int hal_tick_configure(uint32_t period_us) { return (void)period_us, 0; }
int hal_wait_tick(void) { return -ECANCELED; }
void hal_motor_output(agv_bridge_mode_t mode, const float duty[AGV_WHEEL_COUNT])
{
    (void)mode, (void)duty;
}
void hal_encoder_read(uint32_t counts[AGV_WHEEL_COUNT]) { memset(counts, 0, 16); }
int hal_analog_read(float current_a[AGV_WHEEL_COUNT], float *supply_v)
{
    memset(current_a, 0, 16);
    *supply_v = 24.0f;
    return 0;
}
bool hal_estop_active(void) { return false; }
int hal_can_start(uint32_t bitrate_bps) { return (void)bitrate_bps, 0; }
int hal_can_set_filters(const agv_can_filter_t *filters, size_t count)
{
    return (void)filters, (void)count, 0;
}
int hal_can_send(const agv_can_frame_t *frame) { return (void)frame, 0; }
int hal_can_receive(agv_can_frame_t *frame) { return (void)frame, -EAGAIN; }
void hal_can_status(agv_can_status_t *status) { memset(status, 0, sizeof *status); }
int hal_can_recover(void) { return -EALREADY; }
void hal_watchdog_kick(void) {}
void hal_led_set(agv_led_pattern_t pattern) { (void)pattern; }
void hal_log(const char *line) { (void)line; }
size_t hal_nv_slot_size(void) { return SLOT_BYTES; }

int hal_nv_read(unsigned slot, void *buf, size_t len)
{
    if (slot >= AGV_HAL_NV_SLOTS || len > SLOT_BYTES) {
        return -EINVAL;
    }
    memcpy(buf, g_flash[slot], len);
    return 0;
}

static const agv_params_t *g_saving; /* the parameters of the save in progress */

int hal_nv_write(unsigned slot, const void *buf, size_t len)
{
    if (slot >= AGV_HAL_NV_SLOTS || len > SLOT_BYTES) {
        return -EINVAL;
    }
    if (g_tear.dead) {
        return -EIO;
    }
    g_tear.writes++;
    const bool torn = g_tear.armed == g_tear.writes;
    if (torn && g_tear.during_erase) {
        memset(g_flash[slot], 0xFF, g_tear.at < SLOT_BYTES ? g_tear.at : SLOT_BYTES);
    } else {
        memset(g_flash[slot], 0xFF, SLOT_BYTES);
        memcpy(g_flash[slot], buf, torn && g_tear.at < len ? g_tear.at : len);
    }
    if (torn) {
        g_tear.dead = g_tear.power_lost;
        if (g_tear.during_erase || g_tear.at < len) {
            return -EIO;
        }
    }
    /* Complete: remember the image. */
    if (g_nimages < MAX_IMAGES && len <= sizeof g_images[0].bytes && g_saving != NULL) {
        memcpy(g_images[g_nimages].bytes, buf, len);
        g_images[g_nimages].len = len;
        g_images[g_nimages].params = *g_saving;
        g_images[g_nimages].order = g_save_no;
        g_images[g_nimages].promised = !torn || g_tear.dead;
        g_nimages++;
    }
    return torn ? -EIO : 0;
}

/* The application, unchanged. */
#include "../../src/app/app.c"

/* ---- part 1: an image against an independent reader ------------------------------------ */

static uint32_t crc32_bitwise(const uint8_t *d, size_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; i++) {
        c ^= d[i];
        for (int k = 0; k < 8; k++) {
            c = (c & 1u) != 0u ? (c >> 1) ^ 0xEDB88320u : c >> 1;
        }
    }
    return ~c;
}

static uint32_t le16(const uint8_t *p) { return (uint32_t)p[0] | ((uint32_t)p[1] << 8); }
static uint32_t le32(const uint8_t *p) { return le16(p) | (le16(p + 2) << 16); }

/* What a stored value must pass (docs: write rules, without the live flag). */
static bool value_ok(const agv_param_desc_t *d, float v)
{
    if (!isfinite(v) || v < d->min || v > d->max) {
        return false;
    }
    if (d->type != AGV_PT_F32 && v != floorf(v)) {
        return false;
    }
    if (d->id == 0x0303u && v != 16.0f && v != 32.0f) {
        return false;
    }
    if (d->id == 0x0702u && v != 125.0f && v != 250.0f && v != 500.0f && v != 1000.0f) {
        return false;
    }
    return true;
}

static void image_case(const uint8_t *data, size_t size)
{
    uint8_t buf[1024];
    size_t len = size < sizeof buf ? size : sizeof buf;
    memcpy(buf, data, len);
    /* Mostly a valid header and CRC around fuzzed entries, so that the
     * reader gets past the CRC; the first byte says what to keep. */
    const uint8_t how = len > 0u ? buf[0] : 0u;
    if ((how & 2u) != 0u && len >= 16u) {
        const size_t count = (len - 16u) / 8u;
        const uint32_t magic = AGV_PARAM_STORE_MAGIC;
        buf[0] = (uint8_t)magic, buf[1] = (uint8_t)(magic >> 8);
        buf[2] = (uint8_t)(magic >> 16), buf[3] = (uint8_t)(magic >> 24);
        buf[4] = 1u, buf[5] = 0u;
        if ((how & 4u) == 0u) {
            buf[6] = (uint8_t)count, buf[7] = (uint8_t)(count >> 8);
        }
        const size_t n = 12u + count * 8u;
        if ((how & 8u) == 0u && n + 4u <= len) {
            const uint32_t c = crc32_bitwise(buf, n);
            buf[n] = (uint8_t)c, buf[n + 1] = (uint8_t)(c >> 8);
            buf[n + 2] = (uint8_t)(c >> 16), buf[n + 3] = (uint8_t)(c >> 24);
        }
    }
    /* The reader. */
    bool must_load = false;
    agv_params_t want;
    agv_params_load_preset(&want, AGV_PRESET_DEFAULT);
    uint16_t want_rejected = 0;
    uint32_t want_seq = 0;
    if (len >= 16u && le32(buf) == AGV_PARAM_STORE_MAGIC && le16(buf + 4) == 1u) {
        const size_t count = le16(buf + 6);
        const size_t n = 12u + count * 8u;
        if (n + 4u <= len && le32(buf + n) == crc32_bitwise(buf, n)) {
            must_load = true;
            want_seq = le32(buf + 8);
            for (size_t i = 0; i < count; i++) {
                const uint8_t *e = buf + 12u + i * 8u;
                const agv_param_desc_t *d = agv_param_find((uint16_t)le16(e));
                const uint32_t bits = le32(e + 4);
                float v;
                memcpy(&v, &bits, sizeof v);
                if (d == NULL) {
                    continue;
                }
                if (value_ok(d, v)) {
                    memcpy((uint8_t *)&want + d->offset, &v, sizeof v);
                } else {
                    want_rejected++;
                }
            }
        }
    }
    agv_params_t got;
    agv_params_load_preset(&got, AGV_PRESET_DEFAULT);
    uint32_t seq = 0xDEADBEEFu;
    uint16_t rejected = 0xBEEFu;
    const int rc = agv_param_store_decode(buf, len, &got, &seq, &rejected);
    if ((rc == 0) != must_load) {
        fz_fail(0, "image of %zu bytes: decode %d, the layout says %s", len, rc,
                must_load ? "valid" : "invalid");
    }
    if (rc == 0 && (seq != want_seq || rejected != want_rejected ||
                    memcmp(&got, &want, sizeof got) != 0)) {
        fz_fail(0, "image of %zu bytes: decoded sequence %u rejected %u, expected %u %u, or "
                "a value differs", len, seq, rejected, want_seq, want_rejected);
    }
}

/* ---- part 2: saves, power losses, reboots ------------------------------------------------ */

static void reboot_and_check(void)
{
    /* A reset: the application's state is gone, the flash stays. */
    memset(&app_node, 0, sizeof app_node);
    memset(nv_image, 0, sizeof nv_image);
    nv_sequence = 0u;
    nv_newest_slot = 0u;
    g_tear.dead = false;
    g_tear.armed = 0;

    /* The newest image that is complete in a slot. */
    int best = -1;
    for (unsigned s = 0; s < AGV_HAL_NV_SLOTS; s++) {
        for (int k = 0; k < g_nimages; k++) {
            if (memcmp(g_flash[s], g_images[k].bytes, g_images[k].len) == 0 &&
                (best < 0 || g_images[k].order > g_images[best].order)) {
                best = k;
            }
        }
    }
    /* The two-slot promise (docs/can-protocol.md, "Storage"): whatever the
     * moment of the power loss, the newest save of which a write completed
     * is still in a slot (unless the script rotted the bits itself). */
    unsigned newest = 0u;
    for (int k = 0; k < g_nimages; k++) {
        if (g_images[k].promised && g_images[k].order > newest) {
            newest = g_images[k].order;
        }
    }
    if (!g_bit_rot && newest > 0u && (best < 0 || g_images[best].order < newest)) {
        fz_fail(0, "reboot: save %u completed a write, but no slot holds it any more (newest "
                "complete image in flash: %s %u)", newest, best < 0 ? "none" : "save",
                best < 0 ? 0u : g_images[best].order);
    }
    agv_params_t got;
    memset(&got, 0x5A, sizeof got);
    const bool from_storage = load_params(&got);
    if (best < 0) {
        if (from_storage) {
            fz_fail(0, "reboot: no slot holds a complete image, yet load_params found one");
        }
        return;
    }
    if (!from_storage) {
        fz_fail(0, "reboot: save %u is complete in a slot, load_params found nothing",
                g_images[best].order);
    }
    if (memcmp(&got, &g_images[best].params, sizeof got) != 0) {
        for (size_t i = 0; i < agv_param_count(); i++) {
            const agv_param_desc_t *d = agv_param_desc_at(i);
            const float a = agv_param_get(&got, d);
            const float b = agv_param_get(&g_images[best].params, d);
            if (memcmp(&a, &b, sizeof a) != 0) {
                fz_fail(0, "reboot: %s = %g loaded, save %u (the newest complete) has %g", d->name,
                        (double)a, g_images[best].order, (double)b);
            }
        }
    }
}

static void script_case(const uint8_t *data, size_t size)
{
    fz_in_t in = {data + 1, size - 1u};
    memset(g_flash, 0xFF, sizeof g_flash);
    memset(&g_tear, 0, sizeof g_tear);
    g_nimages = 0;
    g_save_no = 0;
    g_bit_rot = false;
    agv_params_t p;
    agv_params_load_preset(&p, AGV_PRESET_DEFAULT);
    reboot_and_check();
    while (fz_more(&in) && g_nimages < MAX_IMAGES - 2) {
        const uint8_t op = fz_u8(&in);
        switch (op % 4u) {
        case 0:
        case 1: { /* change a few values (valid ones), then save; maybe tear it */
            const unsigned k = 1u + (op >> 2) % 4u;
            for (unsigned j = 0; j < k; j++) {
                const agv_param_desc_t *d = agv_param_desc_at(fz_u8(&in) % agv_param_count());
                const float t = (float)fz_u8(&in) / 255.0f;
                float v = d->min + (d->max - d->min) * t;
                if (d->type != AGV_PT_F32) {
                    v = floorf(v);
                }
                (void)agv_param_set(&p, d->id, v, false); /* invalid ones are refused */
            }
            const uint8_t tear = fz_u8(&in);
            memset(&g_tear, 0, sizeof g_tear);
            if ((tear & 3u) != 0u) {
                g_tear.armed = 1 + (tear >> 2) % 2;
                g_tear.during_erase = (tear & 0x10u) != 0u;
                g_tear.at = fz_u16(&in) % (agv_param_store_size() + 8u);
                g_tear.power_lost = (tear & 3u) != 3u;
            }
            g_save_no++;
            /* The application saves its node: the parameters and the CANopen
             * objects that differ from their defaults (none here). A set that
             * forms no valid configuration leaves the node on the factory
             * preset (FAULT CONFIG), and that is what it saves: the model
             * takes the node's parameters, not the script's. */
            agv_node_init(&app_node, &p, true, AGV_PRESET_DEFAULT, 0u, 0);
            g_saving = agv_node_params(&app_node);
            (void)save_params(&app_node);
            g_saving = NULL;
            if (g_tear.dead) {
                reboot_and_check();
            }
            break;
        }
        case 2:
            reboot_and_check();
            break;
        default: { /* bit rot in one slot */
            const unsigned s = fz_u8(&in) % AGV_HAL_NV_SLOTS;
            const size_t at = fz_u16(&in) % agv_param_store_size();
            g_flash[s][at] ^= (uint8_t)(1u << (op >> 5));
            g_bit_rot = true;
            break;
        }
        }
    }
    reboot_and_check();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size == 0u) {
        return 0;
    }
    if ((data[0] & 1u) != 0u) {
        image_case(data, size);
    } else {
        script_case(data, size);
    }
    return 0;
}
