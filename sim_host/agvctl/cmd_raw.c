/* agvctl send-raw ID#HEX: one frame verbatim (no counter, no CRC). */
#include <string.h>

#include "agvctl/agvctl.h"

static int hexval(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    if (c >= 'A' && c <= 'F') {
        return c - 'A' + 10;
    }
    return -1;
}

/* "0F1#F401000000000000", '.' allowed between byte pairs. */
static bool parse_raw_frame(const char *s, agv_can_frame_t *f)
{
    memset(f, 0, sizeof *f);
    const char *hash = strchr(s, '#');
    if (hash == NULL || hash == s || hash - s > 3) {
        return false;
    }
    unsigned id = 0u;
    for (const char *p = s; p < hash; p++) {
        const int h = hexval(*p);
        if (h < 0) {
            return false;
        }
        id = id * 16u + (unsigned)h;
    }
    if (id > 0x7FFu) {
        return false;
    }
    f->id = (uint16_t)id;
    const char *p = hash + 1;
    while (*p != '\0') {
        if (*p == '.') {
            p++;
            continue;
        }
        const int hi = hexval(p[0]);
        const int lo = hi >= 0 ? hexval(p[1]) : -1;
        if (lo < 0 || f->dlc >= 8u) {
            return false;
        }
        f->data[f->dlc++] = (uint8_t)(hi * 16 + lo);
        p += 2;
    }
    return true;
}

int cmd_send_raw(const opts_t *o, const agvctl_cmd_t *c)
{
    (void)c;
    int e = EX_OK;
    agv_can_frame_t f;
    if (!parse_raw_frame(o->pos[0], &f)) {
        errmsg("send-raw: '%s' is not ID#HEX (3 hex digits <= 7FF, '#', 0..8 bytes as hex "
               "pairs, '.' allowed between them; e.g. 0F1#F401000000000000)", o->pos[0]);
        return EX_USAGE;
    }
    bus_t b;
    if ((e = bus_open(&b, o)) != EX_OK) {
        return e;
    }
    bus_filter_none(&b);
    if ((e = bus_send(&b, &f, "the raw frame")) == EX_OK) {
        e = bus_pump(&b, 5, NULL, NULL);
    }
    if (e == EX_OK) {
        printf("sent %03X#", f.id);
        for (uint8_t i = 0; i < f.dlc; i++) {
            printf("%02X", f.data[i]);
        }
        putchar('\n');
    }
    bus_close(&b);
    return e;
}
