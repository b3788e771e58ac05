/*
 * Faults, reset cause and the independent watchdog.
 *
 * Every fault (HardFault, MemManage, BusFault, UsageFault, NMI) and every
 * unexpected interrupt enters fault_entry() on the fault stack: the bridges
 * are switched off first, then CFSR/HFSR/MMFAR/BFAR and the stacked PC/LR/xPSR
 * go into a record in .noinit (not zeroed at start-up) with a magic word and
 * a check word, and the MCU resets. hal_init() of the next boot prints the
 * record on the log and reports AGV_HAL_BOOT_HARDFAULT_SEEN.
 */
#include "hal_internal.h"

#define FAULT_MAGIC 0xFA17C0DEu

/* IWDG: LSI (~32 kHz, 17..47 kHz over temperature and parts) / 4, reload 599:
 * 75 ms nominal, 51..141 ms worst case. */
#define IWDG_PRESCALER_DIV4 0u
#define IWDG_RELOAD 599u
#define IWDG_UPDATE_TIMEOUT_US 2000u

typedef struct {
    uint32_t magic;
    uint32_t kind;       /* exception number (IPSR) or FAULT_KIND_* */
    uint32_t cfsr;
    uint32_t hfsr;
    uint32_t mmfar;
    uint32_t bfar;
    uint32_t pc; /* pc, lr, psr: from the stacked frame (0 if the frame was unusable) */
    uint32_t lr;
    uint32_t psr;
    uint32_t sp;          /* where the frame was */
    uint32_t exc_return;
    uint32_t check;
} fault_record_t;

__attribute__((section(".noinit"))) static fault_record_t s_record;

static uint32_t record_check(const fault_record_t *r)
{
    const uint32_t *w = (const uint32_t *)(const void *)r;
    uint32_t c = 0x5A5A5A5Au;
    for (size_t i = 0u; i < offsetof(fault_record_t, check) / 4u; i++) {
        c = ((c << 5) | (c >> 27)) ^ w[i];
    }
    return c;
}

static bool frame_usable(const uint32_t *frame)
{
    uintptr_t a = (uintptr_t)frame;
    return (a & 3u) == 0u && a >= 0x20000000u && a <= 0x20020000u - 32u;
}

/* Outputs off with the fewest possible register accesses: main output
 * enable off (pins fall to their idle level = coast) and drivers asleep. */
static void outputs_off_now(void)
{
    TIM_BDTR(TIM1_BASE) &= ~TIM_BDTR_MOE;
    TIM_BDTR(TIM8_BASE) &= ~TIM_BDTR_MOE;
    gpio_write(PIN_DRV_EN, false);
}

__attribute__((noreturn)) static void reset_now(void)
{
    __asm__ volatile("dsb" ::: "memory");
    SCB_AIRCR = SCB_AIRCR_VECTKEY | SCB_AIRCR_SYSRESETREQ;
    __asm__ volatile("dsb" ::: "memory");
    for (;;) {
        /* The reset takes a few cycles; the IWDG is the backstop. */
    }
}

void fault_entry(const uint32_t *frame, uint32_t exc_return)
{
    outputs_off_now();
    uint32_t ipsr;
    __asm__ volatile("mrs %0, ipsr" : "=r"(ipsr));
    s_record.magic = FAULT_MAGIC;
    s_record.kind = ipsr & 0x1FFu;
    s_record.cfsr = SCB_CFSR;
    s_record.hfsr = SCB_HFSR;
    s_record.mmfar = SCB_MMFAR;
    s_record.bfar = SCB_BFAR;
    s_record.sp = (uint32_t)(uintptr_t)frame;
    s_record.exc_return = exc_return;
    if (frame_usable(frame)) {
        s_record.lr = frame[5];
        s_record.pc = frame[6];
        s_record.psr = frame[7];
    } else {
        s_record.lr = 0u;
        s_record.pc = 0u;
        s_record.psr = 0u;
    }
    s_record.check = record_check(&s_record);
    reset_now();
}

void fault_reset(uint32_t kind)
{
    outputs_off_now();
    s_record.magic = FAULT_MAGIC;
    s_record.kind = kind;
    s_record.cfsr = SCB_CFSR;
    s_record.hfsr = SCB_HFSR;
    s_record.mmfar = 0u;
    s_record.bfar = 0u;
    s_record.pc = (uint32_t)(uintptr_t)__builtin_return_address(0);
    s_record.lr = 0u;
    s_record.psr = 0u;
    s_record.sp = 0u;
    s_record.exc_return = 0u;
    s_record.check = record_check(&s_record);
    reset_now();
}

void fault_init(void)
{
    SCB_SHPR_MEMMANAGE = (uint8_t)(PRIO_FAULTS << (8u - NVIC_PRIO_BITS));
    SCB_SHPR_BUSFAULT = (uint8_t)(PRIO_FAULTS << (8u - NVIC_PRIO_BITS));
    SCB_SHPR_USAGE = (uint8_t)(PRIO_FAULTS << (8u - NVIC_PRIO_BITS));
    /* Separate handlers instead of escalation to HardFault: a fault while
     * stacking (stack overflow) still reaches a handler that can run. */
    SCB_SHCSR |= SCB_SHCSR_MEMFAULTENA | SCB_SHCSR_BUSFAULTENA | SCB_SHCSR_USGFAULTENA;
}

static const char *kind_name(uint32_t kind)
{
    switch (kind) {
    case 2u: return "NMI (clock security: HSE lost)";
    case 3u: return "HardFault";
    case 4u: return "MemManage";
    case 5u: return "BusFault";
    case 6u: return "UsageFault";
    case FAULT_KIND_APP_RETURNED: return "application returned";
    default: return (kind >= 16u && kind < 16u + IRQ_COUNT) ? "unexpected IRQ" : "unknown";
    }
}

bool fault_report_previous(void)
{
    if (s_record.magic != FAULT_MAGIC || s_record.check != record_check(&s_record)) {
        return false;
    }
    hal_boot_flag(AGV_HAL_BOOT_HARDFAULT_SEEN);
    logline_t l;
    ll_init(&l, "hal: FAULT RECORD from previous run: ");
    ll_str(&l, kind_name(s_record.kind));
    ll_str(&l, " (exception ");
    ll_u32(&l, s_record.kind);
    ll_str(&l, ")");
    ll_emit(&l);
    ll_init(&l, "hal: fault cfsr=");
    ll_hex(&l, s_record.cfsr);
    ll_str(&l, " hfsr=");
    ll_hex(&l, s_record.hfsr);
    ll_str(&l, " mmfar=");
    ll_hex(&l, s_record.mmfar);
    ll_str(&l, " bfar=");
    ll_hex(&l, s_record.bfar);
    ll_emit(&l);
    ll_init(&l, "hal: fault pc=");
    ll_hex(&l, s_record.pc);
    ll_str(&l, " lr=");
    ll_hex(&l, s_record.lr);
    ll_str(&l, " psr=");
    ll_hex(&l, s_record.psr);
    ll_str(&l, " sp=");
    ll_hex(&l, s_record.sp);
    ll_emit(&l);
    s_record.magic = 0u; /* reported once */
    return true;
}

uint32_t reset_cause_read_and_clear(void)
{
    uint32_t csr = RCC_CSR;
    RCC_CSR |= RCC_CSR_RMVF;
    if ((csr & RCC_CSR_IWDGRSTF) != 0u) {
        hal_boot_flag(AGV_HAL_BOOT_WATCHDOG_RESET);
    }
    return csr;
}

void watchdog_start(void)
{
    DBGMCU_APB1_FZ |= DBGMCU_APB1_FZ_IWDG; /* a debugger halt must not reset */
    IWDG_KR = IWDG_KEY_START;               /* also starts the LSI */
    IWDG_KR = IWDG_KEY_ACCESS;
    IWDG_PR = IWDG_PRESCALER_DIV4;
    IWDG_RLR = IWDG_RELOAD;
    (void)hal_poll_reg(&IWDG_SR, IWDG_SR_PVU | IWDG_SR_RVU, 0u, IWDG_UPDATE_TIMEOUT_US);
    IWDG_KR = IWDG_KEY_RELOAD;
}
