/*
 * Shared between the files of the STM32F405 HAL; not part of the HAL
 * interface (hal/agv_hal.h).
 */
#ifndef AGV_HAL_INTERNAL_H
#define AGV_HAL_INTERNAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "agv_hal.h"
#include "board.h"

#ifndef AGV_FW_VERSION
#define AGV_FW_VERSION "dev"
#endif

/* ---- clocks (clock.c) ---------------------------------------------------- */
typedef enum {
    CLK_SRC_HSE_PLL = 0, /* nominal: 8 MHz crystal, PLL to 168 MHz */
    CLK_SRC_HSI_PLL = 1, /* HSE failed: PLL from HSI to 84 MHz */
    CLK_SRC_HSI = 2      /* PLL failed too: HSI 16 MHz straight */
} clk_source_t;

typedef struct {
    clk_source_t source;
    uint32_t hclk_hz;     /* core, SysTick, AHB */
    uint32_t pclk1_hz;    /* APB1: CAN, USART2 */
    uint32_t pclk2_hz;    /* APB2: ADC */
    uint32_t tim_apb1_hz; /* TIM2-7 kernel clock */
    uint32_t tim_apb2_hz; /* TIM1/8 kernel clock */
    bool hse_timeout;     /* what the fallback reacted to */
    bool pll_timeout;
    bool switch_timeout;
    bool flash_ws_failed;
} hal_clocks_t;

extern hal_clocks_t g_clk;
void clock_init(void);

/* ---- time (time.c) ------------------------------------------------------- */
void tick_start(uint32_t period_us);
void tick_rebase_after_clock_change(void);
void tick_account_missed(uint32_t periods); /* flash stalls, see nv.c */
uint32_t tick_period_us(void);
uint32_t tick_count(void);
uint32_t tick_overruns(void);
void tick_sync(void); /* the next hal_wait_tick() waits for a fresh tick */
/* Polls (*reg & mask) == want until timeout_us (at most HAL_POLL_MAX_US,
 * below the watchdog's shortest timeout, 51 ms), bounded by the clock and by
 * a pass count worth the same time; kicks the watchdog while it waits,
 * which a wait bounded this way may do. Returns true when the condition
 * held. */
#define HAL_POLL_MAX_US 20000u
bool hal_poll_reg(const volatile uint32_t *reg, uint32_t mask, uint32_t want, uint32_t timeout_us);
void hal_delay_us(uint32_t us);

/* ---- interrupts ----------------------------------------------------------- */
#ifndef HAL_HOST_TEST
static inline uint32_t irq_save(void)
{
    uint32_t primask;
    __asm__ volatile("mrs %0, primask\n cpsid i" : "=r"(primask)::"memory");
    return primask;
}
static inline void irq_restore(uint32_t primask)
{
    __asm__ volatile("msr primask, %0" ::"r"(primask) : "memory");
}
/* Waits until every memory access before it has completed (a flash
 * operation's start must reach the controller before its status is read). */
static inline __attribute__((always_inline)) void data_sync_barrier(void)
{
    __asm__ volatile("dsb" ::: "memory");
}
/* Code that must run from RAM (the flash busy-waits, nv.c): the linker
 * script places .ramfunc in SRAM, copied at start-up. */
#define HAL_RAMFUNC __attribute__((section(".ramfunc"), noinline, long_call))
/* Orders plain memory accesses around a publish of an ISR-shared index. On
 * this single-core M4 the hardware keeps program order for normal memory, so
 * the compiler barrier is what matters; the DMB documents intent and costs a
 * few cycles. */
static inline void mem_barrier(void)
{
    __asm__ volatile("dmb" ::: "memory");
}
#else
/* The host build of tests/target/boot/hal_waits.c (fake registers, no core
 * to mask): the test defines these. */
uint32_t irq_save(void);
void irq_restore(uint32_t primask);
void data_sync_barrier(void);
void mem_barrier(void);
#define HAL_RAMFUNC __attribute__((noinline))
#endif
void nvic_enable(uint32_t irq, uint32_t prio);
void nvic_disable(uint32_t irq);

/* ---- GPIO (board.c) -------------------------------------------------------- */
void gpio_config(uint32_t port, uint32_t pin, uint32_t mode, uint32_t pull, uint32_t af);
void gpio_write(uint32_t port, uint32_t pin, bool high);
bool gpio_read(uint32_t port, uint32_t pin);
void led_tick(uint32_t period_us); /* from the tick interrupt */

/* ---- log (log.c) --------------------------------------------------------- */
void log_init(void);
void log_poll(void); /* bounded polled drain, once per tick */
uint32_t log_dropped(void);
/* A fixed-size line builder: no printf in the image. */
typedef struct {
    char buf[160];
    size_t len;
} logline_t;
void ll_init(logline_t *l, const char *prefix);
void ll_str(logline_t *l, const char *s);
void ll_u32(logline_t *l, uint32_t v);
void ll_i32(logline_t *l, int32_t v);
void ll_hex(logline_t *l, uint32_t v);
void ll_errno(logline_t *l, int err); /* "0", "-ETIMEDOUT", ... */
void ll_emit(logline_t *l);

/* ---- boot status and faults (fault.c, hal_init.c) -------------------------- */
void hal_boot_flag(uint32_t flag);
void fault_init(void);            /* enables fault handlers, sets priorities */
bool fault_report_previous(void); /* prints and clears a surviving record */
uint32_t reset_cause_read_and_clear(void); /* RCC_CSR flags as read */
void watchdog_start(void);
void hal_status_maybe_log(void);  /* periodic "hal: alive" line, main context */
/* Records a software-detected fatal condition like a fault, then resets. */
__attribute__((noreturn)) void fault_reset(uint32_t kind);
#define FAULT_KIND_APP_RETURNED 0x100u /* agv_app_main() came back */
/* Entered from Default_Handler (startup.c) on the fault stack. */
__attribute__((noreturn)) void fault_entry(const uint32_t *frame, uint32_t exc_return);

/* ---- peripherals ---------------------------------------------------------- */
void motor_init(void);
void motor_safe_off(void);        /* all bridges coast; callable anywhere */
agv_bridge_mode_t motor_last_mode(void);
void encoder_init(void);
void analog_init(void);           /* before motor_init: catches the first trigger */
int analog_calibrate(void);       /* 0, -EIO (no conversions) or -ERANGE (offset) */
void can_early_init(void);        /* pins and transceiver held passive */
uint32_t can_last_error_code(void); /* ESR.LEC: 0 none, 1 stuff .. 6 CRC, 7 set by software */
int nv_init(void);                /* 0 or -EIO (controller not answering) */
uint32_t stack_free_bytes(void);  /* unused main stack (painted at reset) */

#endif /* AGV_HAL_INTERNAL_H */
