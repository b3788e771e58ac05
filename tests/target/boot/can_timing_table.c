/* Prints the bxCAN bit timing the HAL picks for the clocks it can run at
 * (42 MHz APB1 with either PLL, 16 MHz on plain HSI) and a rate with no
 * exact divider; test_boot.py compares it with the hand-computed table. */
#include <stdio.h>

#include "can_timing.h"

int main(void)
{
    static const unsigned long pclk[] = {42000000ul, 16000000ul};
    static const unsigned long rate[] = {125000ul, 250000ul, 500000ul, 1000000ul, 800000ul};
    for (size_t i = 0; i < sizeof pclk / sizeof pclk[0]; i++) {
        for (size_t j = 0; j < sizeof rate / sizeof rate[0]; j++) {
            can_timing_t t = {0u, 0u, 0u, 0u, 0u};
            int rc = can_timing((uint32_t)pclk[i], (uint32_t)rate[j], &t);
            printf("%lu %lu %d %u %u %u %u %u\n", pclk[i], rate[j], rc, (unsigned)t.brp,
                   (unsigned)t.ts1, (unsigned)t.ts2, (unsigned)t.sjw, (unsigned)t.sp_permille);
        }
    }
    return 0;
}
