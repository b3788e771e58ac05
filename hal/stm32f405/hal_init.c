/*
 * hal_init(): brings the board up with every output off, in an order where
 * each step can rely on the ones before (time base before any timeout, clock
 * before baud rates, ADC before the PWM that triggers it), and prints the
 * boot lines: banner, reset cause, clock tree, any fault record, peripheral
 * results. Also the periodic "hal: alive" line (every HAL_STATUS_PERIOD_US
 * of hal_time_us()) from hal_wait_tick(): the board's heartbeat on the log.
 */
#include <errno.h>

#include "hal_internal.h"

#ifndef HAL_STATUS_PERIOD_US
#define HAL_STATUS_PERIOD_US 5000000u
#endif
#define BOOT_TICK_US 1000u

static volatile uint32_t s_boot_status;
static bool s_init_done;
static bool s_analog_ok;
static uint32_t s_next_status_us;

void hal_boot_flag(uint32_t flag)
{
    s_boot_status |= flag;
}

uint32_t hal_boot_status(void)
{
    return s_boot_status;
}

static void log_reset_cause(uint32_t csr)
{
    static const struct {
        uint32_t bit;
        const char *name;
    } causes[] = {
        {RCC_CSR_LPWRRSTF, " low-power"}, {RCC_CSR_WWDGRSTF, " window-watchdog"},
        {RCC_CSR_IWDGRSTF, " WATCHDOG"},  {RCC_CSR_SFTRSTF, " software"},
        {RCC_CSR_PORRSTF, " power-on"},   {RCC_CSR_PINRSTF, " pin"},
        {RCC_CSR_BORRSTF, " brown-out"},
    };
    logline_t l;
    ll_init(&l, "hal: reset cause:");
    bool any = false;
    for (size_t i = 0u; i < sizeof causes / sizeof causes[0]; i++) {
        if ((csr & causes[i].bit) != 0u) {
            ll_str(&l, causes[i].name);
            any = true;
        }
    }
    if (!any) {
        ll_str(&l, " none reported (RCC_CSR = 0)");
    }
    ll_emit(&l);
}

static void log_clock(void)
{
    static const char *const names[] = {"HSE 8 MHz + PLL", "HSI 16 MHz + PLL", "HSI"};
    logline_t l;
    ll_init(&l, "hal: clock: ");
    ll_str(&l, names[g_clk.source]);
    ll_str(&l, ", core ");
    ll_u32(&l, g_clk.hclk_hz / 1000000u);
    ll_str(&l, " MHz, APB1 ");
    ll_u32(&l, g_clk.pclk1_hz / 1000000u);
    ll_str(&l, " MHz, APB2 ");
    ll_u32(&l, g_clk.pclk2_hz / 1000000u);
    ll_str(&l, " MHz");
    if (g_clk.source != CLK_SRC_HSE_PLL) {
        ll_str(&l, " (FALLBACK:");
        if (g_clk.hse_timeout) {
            ll_str(&l, " HSE timeout");
        }
        if (g_clk.pll_timeout) {
            ll_str(&l, " PLL timeout");
        }
        if (g_clk.flash_ws_failed) {
            ll_str(&l, " flash wait states");
        }
        if (g_clk.switch_timeout) {
            ll_str(&l, " switch timeout");
        }
        ll_str(&l, ")");
    }
    ll_emit(&l);
}

static void log_result(const char *what, int rc)
{
    logline_t l;
    ll_init(&l, "hal: ");
    ll_str(&l, what);
    ll_str(&l, ": ");
    ll_errno(&l, rc);
    ll_emit(&l);
}

int hal_init(void)
{
    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOAEN | RCC_AHB1ENR_GPIOBEN | RCC_AHB1ENR_GPIOCEN |
                   RCC_AHB1ENR_GPIOHEN;
    (void)RCC_AHB1ENR;
    gpio_write(PIN_LED, false);
    gpio_config(PIN_LED, GPIO_MODE_OUT, GPIO_PULL_NONE, 0u);
    gpio_write(PIN_DRV_EN, false);
    gpio_config(PIN_DRV_EN, GPIO_MODE_OUT, GPIO_PULL_NONE, 0u);

    fault_init();
    uint32_t csr = reset_cause_read_and_clear();
    tick_start(BOOT_TICK_US);
    watchdog_start();
    clock_init();
    log_init();

    hal_log("");
    hal_log("MHeLFAGV wheel controller firmware " AGV_FW_VERSION
            " (STM32F405RG, HAL stm32f405)");
    log_reset_cause(csr);
    log_clock();
    (void)fault_report_previous();

    can_early_init();
    int nv_rc = nv_init();
    if (nv_rc != 0) {
        log_result("parameter flash (controller did not lock)", nv_rc);
    }
    encoder_init();
    analog_init();
    motor_init();
    int an_rc = analog_calibrate();
    s_analog_ok = (an_rc == 0 || an_rc == -ERANGE);
    log_result("analog (current offsets, 64 samples)", an_rc);

    logline_t l;
    ll_init(&l, "hal: init done, boot status ");
    ll_hex(&l, s_boot_status);
    ll_str(&l, ", main stack ");
    ll_u32(&l, stack_free_bytes());
    ll_str(&l, " B unused");
    ll_emit(&l);

    s_init_done = true;
    s_next_status_us = hal_time_us() + HAL_STATUS_PERIOD_US;
    tick_sync();
    return (nv_rc != 0 || !s_analog_ok) ? -EIO : 0;
}

void hal_status_maybe_log(void)
{
    if (!s_init_done || HAL_STATUS_PERIOD_US == 0u) {
        return;
    }
    uint32_t now = hal_time_us();
    if ((int32_t)(now - s_next_status_us) < 0) {
        return;
    }
    s_next_status_us = now + HAL_STATUS_PERIOD_US;

    static const char *const bus[] = {"active", "warning", "passive", "off"};
    static const char *const bridge[] = {"coast", "brake", "drive"};
    agv_can_status_t cs;
    hal_can_status(&cs);
    logline_t l;
    ll_init(&l, "hal: alive t=");
    ll_u32(&l, now / 1000u);
    ll_str(&l, " ms ticks=");
    ll_u32(&l, tick_count());
    ll_str(&l, " late=");
    ll_u32(&l, tick_overruns());
    ll_str(&l, " bridges=");
    ll_str(&l, bridge[motor_last_mode()]);
    ll_str(&l, " estop=");
    ll_u32(&l, hal_estop_active() ? 1u : 0u);
    ll_str(&l, " can=");
    ll_str(&l, bus[cs.state & 3u]);
    ll_str(&l, " tec=");
    ll_u32(&l, cs.tec);
    ll_str(&l, " rec=");
    ll_u32(&l, cs.rec);
    ll_str(&l, " lec=");
    ll_u32(&l, can_last_error_code());
    ll_str(&l, " boot=");
    ll_hex(&l, s_boot_status);
    ll_str(&l, " stack_free=");
    ll_u32(&l, stack_free_bytes());
    ll_str(&l, " log_drop=");
    ll_u32(&l, log_dropped());
    ll_emit(&l);
}
