/*
 * Clock tree. Nominal: HSE 8 MHz -> PLL (M=8, N=336, P=2, Q=7) -> 168 MHz,
 * AHB 168, APB1 42, APB2 84 MHz, 5 flash wait states, regulator scale 1.
 * Every step waits with a timeout. If the crystal does not start, the PLL is
 * fed from HSI instead (M=8, N=168, P=4 -> 84 MHz, APB1 42, APB2 84, so the
 * CAN and USART clocks stay the same); if the PLL does not lock or the switch
 * does not happen, the core stays on HSI 16 MHz with all buses at /1.
 * Anything but the nominal tree sets AGV_HAL_BOOT_CLOCK_FALLBACK.
 */
#include "hal_internal.h"

#define HSE_START_TIMEOUT_US 5000u  /* crystal start-up is ~2 ms typical */
#define PLL_LOCK_TIMEOUT_US  2000u  /* lock takes ~0.1 ms */
#define SWITCH_TIMEOUT_US    1000u

hal_clocks_t g_clk = {
    .source = CLK_SRC_HSI,
    .hclk_hz = BOARD_HSI_HZ,
    .pclk1_hz = BOARD_HSI_HZ,
    .pclk2_hz = BOARD_HSI_HZ,
    .tim_apb1_hz = BOARD_HSI_HZ,
    .tim_apb2_hz = BOARD_HSI_HZ,
};

typedef struct {
    uint32_t pllcfgr;
    uint32_t latency;   /* flash wait states at 3.3 V */
    uint32_t cfgr_pre;  /* AHB/APB prescalers */
    uint32_t hclk_hz;
    uint32_t pclk1_hz;
    uint32_t pclk2_hz;
} pll_plan_t;

#define PLLCFGR(m, n, p_code, q, src) \
    (((m) << RCC_PLLCFGR_PLLM_Pos) | ((n) << RCC_PLLCFGR_PLLN_Pos) | \
     ((p_code) << RCC_PLLCFGR_PLLP_Pos) | ((q) << RCC_PLLCFGR_PLLQ_Pos) | (src))

/* 8 MHz / 8 = 1 MHz VCO input, x336 = 336 MHz VCO, /2 = 168 MHz, /7 = 48 MHz. */
static const pll_plan_t k_hse_plan = {
    .pllcfgr = PLLCFGR(8u, 336u, 0u, 7u, RCC_PLLCFGR_PLLSRC_HSE),
    .latency = 5u,
    .cfgr_pre = RCC_CFGR_PPRE1_DIV4 | RCC_CFGR_PPRE2_DIV2,
    .hclk_hz = 168000000u, .pclk1_hz = 42000000u, .pclk2_hz = 84000000u,
};
/* 16 MHz / 8 = 2 MHz, x168 = 336 MHz VCO, /4 = 84 MHz, /7 = 48 MHz. */
static const pll_plan_t k_hsi_plan = {
    .pllcfgr = PLLCFGR(8u, 168u, 1u, 7u, 0u),
    .latency = 2u,
    .cfgr_pre = RCC_CFGR_PPRE1_DIV2 | RCC_CFGR_PPRE2_DIV1,
    .hclk_hz = 84000000u, .pclk1_hz = 42000000u, .pclk2_hz = 84000000u,
};

/* Runs on HSI with the PLL off. Returns true when the PLL drives SYSCLK. */
static bool switch_to_pll(const pll_plan_t *plan)
{
    RCC_CR &= ~RCC_CR_PLLON;
    RCC_PLLCFGR = plan->pllcfgr;
    RCC_CR |= RCC_CR_PLLON;
    if (!hal_poll_reg(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY, PLL_LOCK_TIMEOUT_US)) {
        g_clk.pll_timeout = true;
        RCC_CR &= ~RCC_CR_PLLON;
        return false;
    }

    /* Wait states before the clock goes up, checked by reading back. */
    FLASH_ACR = plan->latency | FLASH_ACR_PRFTEN | FLASH_ACR_ICEN | FLASH_ACR_DCEN;
    if ((FLASH_ACR & FLASH_ACR_LATENCY_Msk) != plan->latency) {
        g_clk.flash_ws_failed = true;
        RCC_CR &= ~RCC_CR_PLLON;
        return false;
    }

    /* Bus prescalers first, so no bus ever runs above its limit. */
    RCC_CFGR = (RCC_CFGR & ~(RCC_CFGR_HPRE_Msk | RCC_CFGR_PPRE1_Msk | RCC_CFGR_PPRE2_Msk)) |
               plan->cfgr_pre;
    RCC_CFGR = (RCC_CFGR & ~RCC_CFGR_SW_Msk) | RCC_CFGR_SW_PLL;
    if (!hal_poll_reg(&RCC_CFGR, RCC_CFGR_SWS_Msk, RCC_CFGR_SWS_PLL, SWITCH_TIMEOUT_US)) {
        g_clk.switch_timeout = true;
        RCC_CFGR &= ~(RCC_CFGR_SW_Msk | RCC_CFGR_HPRE_Msk | RCC_CFGR_PPRE1_Msk |
                      RCC_CFGR_PPRE2_Msk);
        RCC_CR &= ~RCC_CR_PLLON;
        return false;
    }

    g_clk.hclk_hz = plan->hclk_hz;
    g_clk.pclk1_hz = plan->pclk1_hz;
    g_clk.pclk2_hz = plan->pclk2_hz;
    /* Timer kernel clocks are twice the bus clock when the bus is divided. */
    g_clk.tim_apb1_hz = (plan->pclk1_hz == plan->hclk_hz) ? plan->pclk1_hz : 2u * plan->pclk1_hz;
    g_clk.tim_apb2_hz = (plan->pclk2_hz == plan->hclk_hz) ? plan->pclk2_hz : 2u * plan->pclk2_hz;
    return true;
}

void clock_init(void)
{
    /* Regulator scale 1 is required above 144 MHz. */
    RCC_APB1ENR |= RCC_APB1ENR_PWREN;
    (void)RCC_APB1ENR;
    PWR_CR |= PWR_CR_VOS;

    RCC_CR |= RCC_CR_HSEON;
    bool hse_ok = hal_poll_reg(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY, HSE_START_TIMEOUT_US);
    bool on_pll = false;
    if (hse_ok) {
        on_pll = switch_to_pll(&k_hse_plan);
        if (on_pll) {
            g_clk.source = CLK_SRC_HSE_PLL;
            RCC_CR |= RCC_CR_CSSON; /* a crystal lost later raises NMI -> reset */
        }
    } else {
        g_clk.hse_timeout = true;
    }
    if (!on_pll) {
        RCC_CR &= ~RCC_CR_HSEON;
        on_pll = switch_to_pll(&k_hsi_plan);
        if (on_pll) {
            g_clk.source = CLK_SRC_HSI_PLL;
        }
    }
    if (!on_pll) {
        g_clk.source = CLK_SRC_HSI;
        g_clk.hclk_hz = BOARD_HSI_HZ;
        g_clk.pclk1_hz = BOARD_HSI_HZ;
        g_clk.pclk2_hz = BOARD_HSI_HZ;
        g_clk.tim_apb1_hz = BOARD_HSI_HZ;
        g_clk.tim_apb2_hz = BOARD_HSI_HZ;
    }
    if (g_clk.source != CLK_SRC_HSE_PLL) {
        hal_boot_flag(AGV_HAL_BOOT_CLOCK_FALLBACK);
    }
    tick_rebase_after_clock_change();
}
