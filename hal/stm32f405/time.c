/*
 * Time: SysTick is the control tick and, with a tick counter, the
 * microsecond clock. TIM7 is the second, independent time source: a one-shot
 * armed for two periods in hal_wait_tick(), so a dead SysTick is reported as
 * -ETIMEDOUT instead of a hang.
 */
#include <errno.h>

#include "hal_internal.h"

#define TICK_MIN_US 250u
#define TICK_MAX_US 10000u
/* hal_wait_tick() gives up after this many wake-ups even if neither time
 * source fired (both dead while other interrupts keep waking the core);
 * far above the interrupt count of two periods at the highest rates. */
#define WAIT_WAKE_LIMIT 65536u

static volatile uint32_t s_base_us;       /* time at the most recent tick */
static volatile uint32_t s_tick_seq;      /* ticks since boot */
static volatile uint32_t s_period_us = 1000u;
static volatile uint32_t s_cycles_per_us = BOARD_HSI_HZ / 1000000u;
static volatile uint32_t s_timeout_fired; /* TIM7 one-shot expired */
static uint32_t s_seen_seq;               /* last tick handed to the application */
static uint32_t s_overruns;               /* ticks the application missed */

void SysTick_Handler(void);
void TIM7_IRQHandler(void);

void SysTick_Handler(void)
{
    s_base_us += s_period_us;
    s_tick_seq++;
    led_tick(s_period_us);
}

void TIM7_IRQHandler(void)
{
    TIM_SR(TIM7_BASE) = 0u;
    s_timeout_fired = 1u;
}

static void systick_program(uint32_t period_us, uint32_t cycles_per_us)
{
    SYST_CSR = 0u;
    SYST_RVR = period_us * cycles_per_us - 1u;
    SYST_CVR = 0u;
    SCB_ICSR = SCB_ICSR_PENDSTCLR;
    SYST_CSR = SYST_CSR_CLKSOURCE | SYST_CSR_TICKINT | SYST_CSR_ENABLE;
}

static void tim7_program(void)
{
    /* 1 MHz count: TIM7 runs on the APB1 timer clock. */
    TIM_CR1(TIM7_BASE) = 0u;
    TIM_PSC(TIM7_BASE) = g_clk.tim_apb1_hz / 1000000u - 1u;
    TIM_ARR(TIM7_BASE) = 0xFFFFu;
    TIM_CR1(TIM7_BASE) = TIM_CR1_URS; /* UG below must not raise the flag */
    TIM_EGR(TIM7_BASE) = TIM_EGR_UG;  /* load PSC now */
    TIM_SR(TIM7_BASE) = 0u;
    TIM_DIER(TIM7_BASE) = TIM_DIER_UIE;
}

void tick_start(uint32_t period_us)
{
    s_cycles_per_us = g_clk.hclk_hz / 1000000u;
    s_period_us = period_us;
    s_base_us = 0u;
    SCB_SHPR_SYSTICK = (uint8_t)(PRIO_TICK << (8u - NVIC_PRIO_BITS));
    systick_program(period_us, s_cycles_per_us);

    RCC_APB1ENR |= RCC_APB1ENR_TIM7EN;
    (void)RCC_APB1ENR; /* the enable takes effect before the first access */
    tim7_program();
    nvic_enable(IRQ_TIM7, PRIO_TICK);
}

/* Elapsed cycles in the current SysTick period. The counter runs LOAD..0 and
 * the tick is the 1 -> 0 step, so 0 means "period just completed". */
static uint32_t cycles_into_period(uint32_t val, uint32_t load)
{
    return (val == 0u) ? 0u : (load + 1u - val);
}

uint32_t hal_time_us(void)
{
    uint32_t pm = irq_save();
    uint32_t base = s_base_us;
    uint32_t val = SYST_CVR;
    if ((SCB_ICSR & SCB_ICSR_PENDSTSET) != 0u) {
        /* Wrapped but the interrupt has not run yet (we hold it off): count
         * that tick here and re-read the counter, now certainly past it. */
        val = SYST_CVR;
        base += s_period_us;
    }
    uint32_t load = SYST_RVR;
    irq_restore(pm);
    return base + cycles_into_period(val, load) / s_cycles_per_us;
}

void tick_rebase_after_clock_change(void)
{
    uint32_t pm = irq_save();
    uint32_t now = hal_time_us();
    s_base_us = now;
    s_cycles_per_us = g_clk.hclk_hz / 1000000u;
    systick_program(s_period_us, s_cycles_per_us);
    tim7_program();
    irq_restore(pm);
}

void tick_account_missed(uint32_t periods)
{
    uint32_t pm = irq_save();
    s_base_us += periods * s_period_us;
    irq_restore(pm);
}

uint32_t tick_period_us(void)
{
    return s_period_us;
}

uint32_t tick_count(void)
{
    return s_tick_seq;
}

uint32_t tick_overruns(void)
{
    return s_overruns;
}

void tick_sync(void)
{
    s_seen_seq = s_tick_seq;
}

int hal_tick_configure(uint32_t period_us)
{
    if (period_us < TICK_MIN_US || period_us > TICK_MAX_US) {
        return -EINVAL;
    }
    uint32_t pm = irq_save();
    uint32_t now = hal_time_us();
    s_base_us = now;
    s_period_us = period_us;
    systick_program(period_us, s_cycles_per_us);
    s_seen_seq = s_tick_seq;
    irq_restore(pm);
    return 0;
}

int hal_wait_tick(void)
{
    hal_status_maybe_log();
    log_poll();
    uint32_t seen = s_seen_seq;
    uint32_t now_seq = s_tick_seq;
    if (now_seq != seen) {
        /* The tick came while the application was still busy. */
        s_overruns += now_seq - seen - 1u;
        s_seen_seq = now_seq;
        return 0;
    }

    TIM_CR1(TIM7_BASE) = TIM_CR1_URS;
    TIM_CNT(TIM7_BASE) = 0u;
    TIM_ARR(TIM7_BASE) = 2u * s_period_us;
    TIM_SR(TIM7_BASE) = 0u;
    s_timeout_fired = 0u;
    TIM_CR1(TIM7_BASE) = TIM_CR1_URS | TIM_CR1_OPM | TIM_CR1_CEN;

    int rc = -ETIMEDOUT;
    /* Check-then-sleep with interrupts masked: WFI still wakes on a pending
     * interrupt, so a tick between the check and the WFI is not lost. */
    __asm__ volatile("cpsid i" ::: "memory");
    for (uint32_t wakes = 0u; wakes < WAIT_WAKE_LIMIT; wakes++) {
        if (s_tick_seq != seen) {
            rc = 0;
            break;
        }
        if (s_timeout_fired != 0u) {
            break;
        }
        __asm__ volatile("wfi\n cpsie i\n isb\n cpsid i" ::: "memory");
    }
    __asm__ volatile("cpsie i" ::: "memory");

    TIM_CR1(TIM7_BASE) = TIM_CR1_URS;
    now_seq = s_tick_seq;
    if (rc == 0 && now_seq - seen > 1u) {
        s_overruns += now_seq - seen - 1u;
    }
    s_seen_seq = now_seq;
    return rc;
}

bool hal_poll_reg(const volatile uint32_t *reg, uint32_t mask, uint32_t want, uint32_t timeout_us)
{
    /* Two bounds: the clock, and an iteration count in case the clock
     * itself is dead (each pass takes well over one core cycle). Short
     * enough that kicking the watchdog here never hides a hang. */
    const uint32_t limit_us = (timeout_us > HAL_POLL_MAX_US) ? HAL_POLL_MAX_US : timeout_us;
    uint32_t t0 = hal_time_us();
    uint32_t max_iter = limit_us * s_cycles_per_us;
    for (uint32_t i = 0u; i < max_iter; i++) {
        if ((*reg & mask) == want) {
            return true;
        }
        if (hal_time_us() - t0 > limit_us) {
            break;
        }
        IWDG_KR = IWDG_KEY_RELOAD;
    }
    return (*reg & mask) == want;
}

void hal_delay_us(uint32_t us)
{
    uint32_t t0 = hal_time_us();
    uint32_t max_iter = us * s_cycles_per_us;
    for (uint32_t i = 0u; i < max_iter && hal_time_us() - t0 < us; i++) {
        IWDG_KR = IWDG_KEY_RELOAD;
    }
}
