/*
 * The board HAL's bounded waits, built for the host against a model of the
 * registers they poll: hal/stm32f405/nv.c (the flash busy-wait that runs
 * with interrupts masked) and hal/stm32f405/can.c (bus-off recovery).
 *
 * Both files are compiled into this translation unit with REG32 mapped
 * onto fake_reg(), which models the few registers they touch:
 *   FLASH_SR.BSY   set from the start of an erase (FLASH_CR.STRT) for a
 *                  chosen number of reads, or forever (a controller that
 *                  hangs)
 *   SYST_CSR       COUNTFLAG every N reads (a running SysTick; reads cost
 *                  time), or never (a dead time base)
 *   IWDG_KR        every write is a watchdog feed
 *   CAN_MSR.INAK   follows CAN_MCR.INRQ, or is stuck set or clear
 * The expectations come from the reference manual and hal/agv_hal.h, not
 * from the code: a wait that may hang must end by itself within its time
 * bound, and must not feed the watchdog unless time is seen to pass
 * (otherwise the IWDG can never end it); hal_can_recover returns each code
 * agv_hal.h lists.
 *
 * Prints one PASS/FAIL line per check; exit status 1 on any FAIL.
 */
#include <errno.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define HAL_HOST_TEST 1
static volatile uint32_t *fake_reg(uint32_t addr);
#define REG32(addr) (*fake_reg((uint32_t)(addr)))
#define REG8(addr) (*(volatile uint8_t *)fake_reg((uint32_t)(addr)))

#include "hal_internal.h"

/* ---- the register model --------------------------------------------------- */

#define NREG 512
static struct {
    uint32_t addr;
    uint32_t value;
} regs[NREG];
static size_t nregs;

typedef enum { INAK_FOLLOWS = 0, INAK_NEVER_SET, INAK_NEVER_CLEARS } inak_mode_t;

static struct {
    uint32_t flash_busy_reads;  /* reads of FLASH_SR with BSY after a start */
    uint32_t busy_left;         /* of the current operation */
    bool flash_started;
    uint32_t systick_every;     /* COUNTFLAG on every Nth read; 0: dead */
    uint32_t systick_reads;
    uint32_t wraps_seen;        /* COUNTFLAG reads that returned 1 */
    uint32_t kicks;             /* IWDG_KR writes */
    uint32_t kicks_unearned;    /* kicks with no wrap seen since the previous one */
    bool wrap_since_kick;
    uint32_t sr_reads;          /* FLASH_SR reads during the operation: passes */
    uint32_t sr_read_limit;     /* the model gives up (FAIL) beyond this */
    inak_mode_t inak;
    uint64_t now_us;            /* the fake clock of hal_poll_reg */
    uint32_t key_before;        /* FLASH_KEYR: the key written before the last one */
} m;

static volatile uint32_t *cell(uint32_t addr)
{
    for (size_t i = 0; i < nregs; i++) {
        if (regs[i].addr == addr) {
            return &regs[i].value;
        }
    }
    if (nregs == NREG) {
        fprintf(stderr, "hal_waits: register model full\n");
        exit(2);
    }
    regs[nregs].addr = addr;
    regs[nregs].value = 0u;
    return &regs[nregs++].value;
}

static void model_reset(void)
{
    memset(regs, 0, sizeof regs);
    nregs = 0;
    memset(&m, 0, sizeof m);
    m.sr_read_limit = UINT32_MAX;
    *cell(0x40023C10u) = FLASH_CR_LOCK; /* FLASH_CR after reset */
}

/* Called for every register access (a read, a write or both): brings the
 * modelled bits up to date before the access. */
static volatile uint32_t *fake_reg(uint32_t addr)
{
    volatile uint32_t *c = cell(addr);
    if (addr == 0x40023C0Cu) { /* FLASH_SR */
        volatile uint32_t *cr = cell(0x40023C10u);
        if ((*cr & FLASH_CR_STRT) != 0u) {
            *cr &= ~FLASH_CR_STRT; /* the controller takes the start */
            m.flash_started = true;
            m.busy_left = m.flash_busy_reads;
        }
        if (m.flash_started) {
            if (++m.sr_reads > m.sr_read_limit) {
                printf("  FAIL the wait polled FLASH_SR more than %u times (its bound)\n",
                       (unsigned)m.sr_read_limit);
                exit(1);
            }
        }
        bool busy = m.flash_started && m.busy_left > 0u;
        if (busy && m.busy_left != UINT32_MAX) {
            m.busy_left--;
        }
        *c = busy ? FLASH_SR_BSY : 0u; /* no error flags: writes of 1 clear them */
    } else if (addr == 0x40023C04u) { /* FLASH_KEYR: the cell holds the last key written */
        m.key_before = *c;
    } else if (addr == 0x40023C10u) { /* FLASH_CR: unlocked by KEY1 then KEY2 */
        volatile uint32_t *keyr = cell(0x40023C04u);
        if (m.key_before == FLASH_KEY1 && *keyr == FLASH_KEY2) {
            *c &= ~FLASH_CR_LOCK;
            *keyr = 0u;
            m.key_before = 0u;
        }
    } else if (addr == 0xE000E010u) { /* SYST_CSR */
        m.systick_reads++;
        const bool flag = m.systick_every != 0u && m.systick_reads % m.systick_every == 0u;
        if (flag) {
            m.wraps_seen++;
            m.wrap_since_kick = true;
        }
        *c = SYST_CSR_ENABLE | (flag ? SYST_CSR_COUNTFLAG : 0u);
    } else if (addr == 0x40003000u) { /* IWDG_KR: the code only writes it */
        m.kicks++;
        if (!m.wrap_since_kick) {
            m.kicks_unearned++;
        }
        m.wrap_since_kick = false;
    } else if (addr == 0x40006404u) { /* CAN_MSR */
        const bool inrq = (*cell(0x40006400u) & CAN_MCR_INRQ) != 0u;
        const bool inak = m.inak == INAK_FOLLOWS ? inrq : (m.inak == INAK_NEVER_CLEARS);
        *c = inak ? CAN_MSR_INAK : 0u;
    }
    return c;
}

/* ---- what hal_internal.h promises, for these two files ------------------------- */

hal_clocks_t g_clk = {.hclk_hz = 168000000u, .pclk1_hz = 42000000u};
static uint32_t missed_periods;
static uint32_t boot_flags;

uint32_t irq_save(void) { return 0u; }
void irq_restore(uint32_t primask) { (void)primask; }
void data_sync_barrier(void) {}
void mem_barrier(void) {}
uint32_t tick_period_us(void) { return 1000u; }
void tick_account_missed(uint32_t periods) { missed_periods += periods; }
void motor_safe_off(void) {}
void hal_boot_flag(uint32_t flag) { boot_flags |= flag; }
void nvic_enable(uint32_t irq, uint32_t prio) { (void)irq; (void)prio; }
void nvic_disable(uint32_t irq) { (void)irq; }
void gpio_config(uint32_t port, uint32_t pin, uint32_t mode, uint32_t pull, uint32_t af)
{
    (void)port, (void)pin, (void)mode, (void)pull, (void)af;
}
void gpio_write(uint32_t port, uint32_t pin, bool high) { (void)port, (void)pin, (void)high; }
bool gpio_read(uint32_t port, uint32_t pin) { return (void)port, (void)pin, false; }
void ll_init(logline_t *l, const char *prefix) { (void)l, (void)prefix; }
void ll_str(logline_t *l, const char *s) { (void)l, (void)s; }
void ll_u32(logline_t *l, uint32_t v) { (void)l, (void)v; }
void ll_errno(logline_t *l, int err) { (void)l, (void)err; }
void ll_emit(logline_t *l) { (void)l; }

/* The contract of hal_poll_reg (hal_internal.h) on the fake clock: each pass
 * costs 1 us; at most the timeout. */
bool hal_poll_reg(const volatile uint32_t *reg, uint32_t mask, uint32_t want, uint32_t timeout_us)
{
    /* reg points into the model: re-run the model for each read. */
    uint32_t addr = 0u;
    for (size_t i = 0; i < nregs; i++) {
        if (&regs[i].value == reg) {
            addr = regs[i].addr;
        }
    }
    for (uint32_t t = 0; t <= timeout_us; t++, m.now_us++) {
        if ((*fake_reg(addr) & mask) == want) {
            return true;
        }
    }
    return false;
}

#include "can.c"
#include "nv.c"

/* ---- checks ----------------------------------------------------------------- */

static int failures;

static void check(bool ok, const char *what, const char *seen)
{
    printf("  %s %s: %s\n", ok ? "PASS" : "FAIL", what, seen);
    failures += ok ? 0 : 1;
}

static void erase_case(const char *name, uint32_t hclk_hz, uint32_t systick_every,
                       uint32_t busy_reads)
{
    model_reset();
    g_clk.hclk_hz = hclk_hz;
    missed_periods = 0;
    m.systick_every = systick_every;
    m.flash_busy_reads = busy_reads;
    /* The erase timeout (2 s) at one pass per core cycle, plus slack: a
     * wait beyond this is not bounded by time. */
    const uint32_t pass_bound = 2000000u * (hclk_hz / 1000000u) + 16u;
    m.sr_read_limit = pass_bound;
    (void)nv_init();
    const uint8_t data[8] = {1, 2, 3, 4, 5, 6, 7, 8};
    const int rc = hal_nv_write(0, data, 0u); /* erase only: no flash addresses on the host */
    char seen[200];
    printf("%s\n", name);
    if (busy_reads == UINT32_MAX) {
        snprintf(seen, sizeof seen, "rc %d after %u polls", rc, (unsigned)m.sr_reads);
        check(rc == -EIO, "hal_nv_write gives up: -EIO", seen);
    } else {
        snprintf(seen, sizeof seen, "rc %d, BSY cleared after %u polls", rc,
                 (unsigned)m.sr_reads);
        check(rc == 0, "the erase completes: 0", seen);
    }
    snprintf(seen, sizeof seen, "%u kicks, %u SysTick wraps seen, %u kicks without a wrap",
             (unsigned)m.kicks, (unsigned)m.wraps_seen, (unsigned)m.kicks_unearned);
    check(m.kicks_unearned == 0u,
          "the watchdog is fed only after a SysTick wrap (time passing)", seen);
    if (systick_every != 0u && busy_reads == UINT32_MAX) {
        /* 2 s at 1 ms ticks: 2001 periods, then the wait ends. */
        const uint32_t periods = m.wraps_seen;
        snprintf(seen, sizeof seen, "%u wraps seen, %u accounted to the time base",
                 (unsigned)periods, (unsigned)missed_periods);
        check(periods >= 2001u && periods <= 2003u && missed_periods == periods - 1u,
              "ends after the 2 s timeout in SysTick periods, time base corrected", seen);
    }
    if (systick_every == 0u && busy_reads == UINT32_MAX) {
        snprintf(seen, sizeof seen, "%u polls, bound %u", (unsigned)m.sr_reads,
                 (unsigned)pass_bound);
        check(m.sr_reads <= pass_bound && m.kicks == 0u,
              "dead SysTick: ends within 2 s worth of core cycles, watchdog never fed", seen);
    }
}

static void recover_case(const char *name, bool start, bool bus_off, inak_mode_t inak, int want)
{
    model_reset();
    g_clk.hclk_hz = 168000000u;
    s_started = false;
    can_early_init();
    if (start) {
        m.inak = INAK_FOLLOWS;
        const int rc = hal_can_start(500000u);
        if (rc != 0) {
            printf("  FAIL hal_can_start on a healthy model: %d\n", rc);
            failures++;
            return;
        }
    }
    if (bus_off) {
        *cell(0x40006418u) = CAN_ESR_BOFF | (255u << CAN_ESR_TEC_Pos); /* CAN_ESR */
    }
    m.inak = inak;
    const uint64_t t0 = m.now_us;
    const int rc = hal_can_recover();
    const uint64_t waited = m.now_us - t0;
    char seen[120];
    snprintf(seen, sizeof seen, "rc %d after %llu us of polling", rc, (unsigned long long)waited);
    char what[160];
    snprintf(what, sizeof what, "%s -> %d, within 5 ms", name, want);
    check(rc == want && waited <= 5000u, what, seen);
}

int main(void)
{
    printf("flash busy-wait (hal/stm32f405/nv.c on a register model)\n");
    erase_case(" erase never ends, SysTick running (168 MHz)", 168000000u, 50u, UINT32_MAX);
    erase_case(" erase never ends, SysTick dead (16 MHz HSI)", 16000000u, 0u, UINT32_MAX);
    erase_case(" erase ends after 5000 polls, SysTick running", 168000000u, 50u, 5000u);

    printf("bus-off recovery (hal/stm32f405/can.c on a register model)\n");
    recover_case(" never started", false, false, INAK_FOLLOWS, -ENETDOWN);
    recover_case(" started, not bus-off", true, false, INAK_FOLLOWS, -EALREADY);
    recover_case(" bus-off, controller answers", true, true, INAK_FOLLOWS, 0);
    recover_case(" bus-off, INAK never set (no init mode)", true, true, INAK_NEVER_SET,
                 -ETIMEDOUT);
    recover_case(" bus-off, INAK never clears (bus held dominant)", true, true,
                 INAK_NEVER_CLEARS, -ETIMEDOUT);

    printf("hal_waits: %s\n", failures == 0 ? "all checks passed" : "FAILED");
    return failures == 0 ? 0 : 1;
}
