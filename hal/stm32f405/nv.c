/*
 * Parameter storage: two slots, flash sectors 2 and 3 (16 KiB each at
 * 0x08008000 and 0x0800C000; the linker script keeps code out of them).
 * Image CRC and the choice between the copies belong to the application.
 *
 * The STM32F405 has a single flash bank: while a sector is erased (up to
 * 0.5 s) or a word programmed (up to 0.1 ms) every flash read stalls the
 * bus, including instruction fetches and vector reads. The start of each
 * operation and the busy-wait therefore run from RAM (.ramfunc) with
 * interrupts masked. The wait is bounded by time twice over: by SysTick
 * wraps (COUNTFLAG, which counts with interrupts masked) and by an
 * iteration count worth the same time at one pass per core cycle (each pass
 * takes several), for a SysTick that does not count. It feeds the watchdog
 * only when a SysTick wrap shows that time advances within the bound, never
 * per pass: with a dead time base the IWDG (51..141 ms) ends a wait that
 * could otherwise spin for seconds. The wraps it saw correct the time base
 * afterwards. The bridges are set to coast before an erase: the control
 * loop stands still meanwhile.
 */
#include <errno.h>
#include <string.h>

#include "hal_internal.h"

#define NV_SLOT_BYTES 16384u
#define ERASE_TIMEOUT_US 2000000u  /* 16 KiB sector at x32: 500 ms max */
#define BUSY_TIMEOUT_US 10000u

static const uint32_t k_slot_addr[AGV_HAL_NV_SLOTS] = {0x08008000u, 0x0800C000u};
static const uint32_t k_slot_sector[AGV_HAL_NV_SLOTS] = {2u, 3u};
static bool s_nv_failed;

/* Starts the operation by storing value at target (FLASH_CR with STRT, or
 * a data word into flash), then waits while BSY, at most max_periods
 * SysTick wraps and at most max_passes passes. Kicks the watchdog once per
 * wrap seen, never otherwise. Must not call anything that lives in flash.
 * Returns FLASH_SR; *periods = SysTick wraps seen. */
HAL_RAMFUNC static uint32_t flash_run_ram(volatile uint32_t *target, uint32_t value,
                                          uint32_t max_periods, uint32_t max_passes,
                                          uint32_t *periods)
{
    uint32_t n = 0u;
    (void)SYST_CSR; /* clears COUNTFLAG */
    *target = value;
    data_sync_barrier();
    bool done = false;
    for (uint32_t i = 0u; (i < max_passes) && !done; i++) {
        if ((FLASH_SR & FLASH_SR_BSY) == 0u) {
            done = true; /* the operation ended */
        } else if ((SYST_CSR & SYST_CSR_COUNTFLAG) != 0u) {
            n++;
            if (n > max_periods) {
                done = true; /* timeout */
            } else {
                IWDG_KR = IWDG_KEY_RELOAD; /* one period passed, still within the bound */
            }
        } else {
            /* busy, and no SysTick wrap since the last pass */
        }
    }
    *periods = n;
    return FLASH_SR;
}

static uint32_t run_masked(volatile uint32_t *target, uint32_t value, uint32_t timeout_us)
{
    const uint32_t max_periods = timeout_us / tick_period_us() + 1u;
    /* A pass reads two peripheral registers and takes several core cycles:
     * max_passes passes last at least timeout_us, whatever SysTick does. */
    const uint32_t cycles_per_us = g_clk.hclk_hz / 1000000u;
    const uint32_t max_passes = (timeout_us > UINT32_MAX / cycles_per_us)
                                    ? UINT32_MAX
                                    : timeout_us * cycles_per_us;
    uint32_t periods = 0u;
    uint32_t pm = irq_save();
    uint32_t sr = flash_run_ram(target, value, max_periods, max_passes, &periods);
    irq_restore(pm);
    /* The pending SysTick accounts for one period; add the others. */
    if (periods > 1u) {
        tick_account_missed(periods - 1u);
    }
    return sr;
}

int nv_init(void)
{
    /* After reset the control register is locked; one that does not lock
     * is not a flash controller we can trust. */
    if ((FLASH_CR & FLASH_CR_LOCK) == 0u) {
        FLASH_CR = FLASH_CR_LOCK;
    }
    if ((FLASH_CR & FLASH_CR_LOCK) == 0u) {
        s_nv_failed = true;
        hal_boot_flag(AGV_HAL_BOOT_NV_FAILED);
        return -EIO;
    }
    return 0;
}

size_t hal_nv_slot_size(void)
{
    return NV_SLOT_BYTES;
}

int hal_nv_read(unsigned slot, void *buf, size_t len)
{
    if (slot >= AGV_HAL_NV_SLOTS || len > NV_SLOT_BYTES || (buf == NULL && len > 0u)) {
        return -EINVAL;
    }
    if (s_nv_failed) {
        return -EIO;
    }
    if (len > 0u) {
        memcpy(buf, (const void *)(uintptr_t)k_slot_addr[slot], len);
    }
    return 0;
}

static void dcache_reset(void)
{
    /* The data cache may hold the old contents of the rewritten sector. */
    FLASH_ACR &= ~FLASH_ACR_DCEN;
    FLASH_ACR |= FLASH_ACR_DCRST;
    FLASH_ACR &= ~FLASH_ACR_DCRST;
    FLASH_ACR |= FLASH_ACR_DCEN;
}

static int nv_fail(void)
{
    FLASH_CR = FLASH_CR_LOCK; /* drop SER/PG, relock */
    return -EIO;
}

int hal_nv_write(unsigned slot, const void *buf, size_t len)
{
    if (slot >= AGV_HAL_NV_SLOTS || len > NV_SLOT_BYTES || (buf == NULL && len > 0u)) {
        return -EINVAL;
    }
    if (s_nv_failed) {
        return -EIO;
    }
    motor_safe_off();

    if ((FLASH_CR & FLASH_CR_LOCK) != 0u) {
        FLASH_KEYR = FLASH_KEY1;
        FLASH_KEYR = FLASH_KEY2;
    }
    if ((FLASH_CR & FLASH_CR_LOCK) != 0u ||
        !hal_poll_reg(&FLASH_SR, FLASH_SR_BSY, 0u, BUSY_TIMEOUT_US)) {
        return nv_fail();
    }
    FLASH_SR = FLASH_SR_ERRORS | FLASH_SR_EOP; /* write 1 to clear */

    uint32_t cr = FLASH_CR_PSIZE_X32 | FLASH_CR_SER | (k_slot_sector[slot] << FLASH_CR_SNB_Pos);
    FLASH_CR = cr;
    uint32_t sr = run_masked(&FLASH_CR, cr | FLASH_CR_STRT, ERASE_TIMEOUT_US);
    if ((sr & (FLASH_SR_BSY | FLASH_SR_ERRORS)) != 0u) {
        return nv_fail();
    }

    FLASH_CR = FLASH_CR_PSIZE_X32 | FLASH_CR_PG;
    const uint8_t *src = (const uint8_t *)buf;
    for (size_t off = 0u; off < len; off += 4u) {
        uint32_t w = 0u;
        for (size_t i = 0u; i < 4u; i++) {
            uint32_t byte = (off + i < len) ? src[off + i] : 0xFFu; /* erased value */
            w |= byte << (8u * i);
        }
        volatile uint32_t *dst = (volatile uint32_t *)(uintptr_t)(k_slot_addr[slot] + off);
        sr = run_masked(dst, w, 2u * tick_period_us());
        if ((sr & (FLASH_SR_BSY | FLASH_SR_ERRORS)) != 0u) {
            return nv_fail();
        }
        /* This word is done (the loop ends at the first one that is not):
         * progress, so the watchdog may be fed. */
        IWDG_KR = IWDG_KEY_RELOAD;
    }
    FLASH_CR = FLASH_CR_LOCK;
    dcache_reset();

    /* Read back: a write that did not take (or a controller that only
     * pretends) is an error, not a silent loss. */
    if (len > 0u && memcmp((const void *)(uintptr_t)k_slot_addr[slot], buf, len) != 0) {
        return -EIO;
    }
    return 0;
}
