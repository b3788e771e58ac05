/*
 * Board glue: GPIO and NVIC helpers, status LED, e-stop input, watchdog kick.
 */
#include "hal_internal.h"

void gpio_config(uint32_t port, uint32_t pin, uint32_t mode, uint32_t pull, uint32_t af)
{
    uint32_t shift2 = 2u * pin;
    if (mode == GPIO_MODE_AF) {
        volatile uint32_t *afr = (pin < 8u) ? &GPIO_AFRL(port) : &GPIO_AFRH(port);
        uint32_t shift4 = 4u * (pin & 7u);
        *afr = (*afr & ~(0xFu << shift4)) | (af << shift4);
    }
    GPIO_OTYPER(port) &= ~(1u << pin);
    GPIO_OSPEEDR(port) = (GPIO_OSPEEDR(port) & ~(3u << shift2)) | (2u << shift2);
    GPIO_PUPDR(port) = (GPIO_PUPDR(port) & ~(3u << shift2)) | (pull << shift2);
    GPIO_MODER(port) = (GPIO_MODER(port) & ~(3u << shift2)) | (mode << shift2);
}

void gpio_write(uint32_t port, uint32_t pin, bool high)
{
    GPIO_BSRR(port) = high ? (1u << pin) : (1u << (pin + 16u));
}

bool gpio_read(uint32_t port, uint32_t pin)
{
    return (GPIO_IDR(port) & (1u << pin)) != 0u;
}

void nvic_enable(uint32_t irq, uint32_t prio)
{
    NVIC_IPR(irq) = (uint8_t)(prio << (8u - NVIC_PRIO_BITS));
    NVIC_ICPR(irq / 32u) = 1u << (irq % 32u);
    NVIC_ISER(irq / 32u) = 1u << (irq % 32u);
}

void nvic_disable(uint32_t irq)
{
    NVIC_ICER(irq / 32u) = 1u << (irq % 32u);
    __asm__ volatile("dsb\n isb" ::: "memory");
}

/* ---- LED ------------------------------------------------------------------ */

static volatile agv_led_pattern_t s_led = AGV_LED_OFF;
static uint32_t s_led_phase_us;

void hal_led_set(agv_led_pattern_t pattern)
{
    s_led = pattern;
}

void led_tick(uint32_t period_us)
{
    uint32_t half_us;
    switch (s_led) {
    case AGV_LED_IDLE:
        half_us = 500000u; /* 1 Hz */
        break;
    case AGV_LED_FAULT:
        half_us = 100000u; /* 5 Hz */
        break;
    case AGV_LED_ENABLED:
        gpio_write(PIN_LED, true);
        return;
    case AGV_LED_OFF:
    default:
        gpio_write(PIN_LED, false);
        return;
    }
    s_led_phase_us = (s_led_phase_us + period_us) % (2u * half_us);
    gpio_write(PIN_LED, s_led_phase_us < half_us);
}

/* ---- e-stop, watchdog --------------------------------------------------------- */

/* Clears a timer's break flag; true if it was set. The flag is rc_w0:
 * writing 1 to the other bits leaves them alone. */
static bool take_break_flag(uint32_t tim)
{
    if ((TIM_SR(tim) & TIM_SR_BIF) == 0u) {
        return false;
    }
    TIM_SR(tim) = ~TIM_SR_BIF;
    return true;
}

bool hal_estop_active(void)
{
    /* The chain feeds both break inputs; either one open means stop. The
     * break flags also catch an opening shorter than a tick, which the
     * hardware has already acted on (bridges coasted): it is reported once,
     * so that the node latches ESTOP_INPUT instead of driving on. */
    const bool pulse1 = take_break_flag(TIM1_BASE);
    const bool pulse8 = take_break_flag(TIM8_BASE);
    return pulse1 || pulse8 || gpio_read(PIN_ESTOP_BK1) || gpio_read(PIN_ESTOP_BK8);
}

void hal_watchdog_kick(void)
{
    IWDG_KR = IWDG_KEY_RELOAD;
}
