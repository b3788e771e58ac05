/* Bit timing search; see can_timing.h. */
#include "can_timing.h"

#include <errno.h>
#include <stdbool.h>
#include <stddef.h>

int can_timing(uint32_t pclk_hz, uint32_t bitrate, can_timing_t *out)
{
    bool found = false;
    uint32_t best_err = 0u;
    if (bitrate == 0u || out == NULL) {
        return -EINVAL;
    }
    for (uint32_t ntq = 8u; ntq <= 25u; ntq++) {
        uint32_t per_bit = bitrate * ntq;
        if (pclk_hz % per_bit != 0u) {
            continue;
        }
        uint32_t brp = pclk_hz / per_bit;
        if (brp < 1u || brp > 1024u) {
            continue;
        }
        uint32_t ts2 = (ntq + 4u) / 8u; /* round(ntq * 12.5 %) */
        if (ts2 < 2u) {
            ts2 = 2u;
        }
        uint32_t ts1 = ntq - 1u - ts2;
        if (ts1 > 16u) {
            ts1 = 16u;
            ts2 = ntq - 1u - ts1;
        }
        if (ts2 > 8u) {
            continue;
        }
        uint32_t sp = 1000u * (ntq - ts2) / ntq;
        uint32_t err = (sp > 875u) ? sp - 875u : 875u - sp;
        if (!found || err < best_err) {
            found = true;
            best_err = err;
            out->brp = brp;
            out->ts1 = ts1;
            out->ts2 = ts2;
            out->sjw = (ts2 < 4u) ? ts2 : 4u;
            out->sp_permille = sp;
        }
    }
    return found ? 0 : -EINVAL;
}
