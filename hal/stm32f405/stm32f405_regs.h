/*
 * STM32F405 and Cortex-M4 register definitions used by this HAL: base
 * addresses, offsets and bit positions as documented in ST RM0090 (STM32F405
 * reference manual) and the ARMv7-M / Cortex-M4 documentation. Only what the
 * HAL touches is defined, with a few neighbouring fields that explain the
 * used ones (docs/misra.md, rule 2.5). No vendor header is used.
 */
#ifndef STM32F405_REGS_H
#define STM32F405_REGS_H

#include <stdint.h>

/* A host test may map the registers onto a model of its own
 * (tests/target/boot/hal_waits.c). */
#ifndef REG32
#define REG32(addr) (*(volatile uint32_t *)(uintptr_t)(addr))
#define REG8(addr)  (*(volatile uint8_t *)(uintptr_t)(addr))
#endif

/* ======================= Cortex-M4 system control ======================= */

#define SYST_CSR   REG32(0xE000E010u) /* SysTick control and status */
#define SYST_RVR   REG32(0xE000E014u) /* SysTick reload value (24 bit) */
#define SYST_CVR   REG32(0xE000E018u) /* SysTick current value; any write clears */
#define SYST_CSR_ENABLE    (1u << 0)  /* counter enable */
#define SYST_CSR_TICKINT   (1u << 1)  /* exception request at 1 -> 0 */
#define SYST_CSR_CLKSOURCE (1u << 2)  /* 1: processor clock, 0: external reference */
#define SYST_CSR_COUNTFLAG (1u << 16) /* counted to 0 since last read (clears on read) */
#define SYST_RVR_MAX       0x00FFFFFFu /* reload field width */

#define NVIC_ISER(n) REG32(0xE000E100u + 4u * (n)) /* interrupt set-enable */
#define NVIC_ICER(n) REG32(0xE000E180u + 4u * (n)) /* interrupt clear-enable */
#define NVIC_ICPR(n) REG32(0xE000E280u + 4u * (n)) /* interrupt clear-pending */
#define NVIC_IPR(irq) REG8(0xE000E400u + (irq))    /* priority byte per interrupt */

#define SCB_ICSR   REG32(0xE000ED04u) /* interrupt control and state */
#define SCB_ICSR_PENDSTSET (1u << 26) /* SysTick exception pending */
#define SCB_ICSR_PENDSTCLR (1u << 25) /* write 1: clear SysTick pending */
#define SCB_VTOR   REG32(0xE000ED08u) /* vector table offset */
#define SCB_AIRCR  REG32(0xE000ED0Cu) /* application interrupt and reset control */
#define SCB_AIRCR_VECTKEY     (0x05FAu << 16) /* write key */
#define SCB_AIRCR_SYSRESETREQ (1u << 2)       /* request a system reset */
#define SCB_CCR    REG32(0xE000ED14u) /* configuration and control */
#define SCB_CCR_DIV_0_TRP  (1u << 4)  /* trap integer divide by zero */
#define SCB_CCR_STKALIGN   (1u << 9)  /* 8-byte stack alignment on exception entry */
#define SCB_SHPR_MEMMANAGE REG8(0xE000ED18u) /* MemManage priority byte */
#define SCB_SHPR_BUSFAULT  REG8(0xE000ED19u) /* BusFault priority byte */
#define SCB_SHPR_USAGE     REG8(0xE000ED1Au) /* UsageFault priority byte */
#define SCB_SHPR_SYSTICK   REG8(0xE000ED23u) /* SysTick priority byte */
#define SCB_SHCSR  REG32(0xE000ED24u) /* system handler control and state */
#define SCB_SHCSR_MEMFAULTENA (1u << 16) /* enable MemManage handler */
#define SCB_SHCSR_BUSFAULTENA (1u << 17) /* enable BusFault handler */
#define SCB_SHCSR_USGFAULTENA (1u << 18) /* enable UsageFault handler */
#define SCB_CFSR   REG32(0xE000ED28u) /* configurable fault status (MMFSR|BFSR|UFSR) */
#define SCB_HFSR   REG32(0xE000ED2Cu) /* HardFault status */
#define SCB_MMFAR  REG32(0xE000ED34u) /* MemManage fault address */
#define SCB_BFAR   REG32(0xE000ED38u) /* BusFault address */
#define SCB_CPACR  REG32(0xE000ED88u) /* coprocessor access control */
#define SCB_CPACR_CP10_CP11_FULL (0xFu << 20) /* full access to the FPU (CP10, CP11) */

/* NVIC priority bits implemented on the STM32F4: the upper 4 of 8. */
#define NVIC_PRIO_BITS 4u

#define DBGMCU_APB1_FZ REG32(0xE0042008u) /* peripherals frozen while the core is halted */
#define DBGMCU_APB2_FZ REG32(0xE004200Cu)
#define DBGMCU_APB1_FZ_TIM7  (1u << 5)    /* TIM7 stops when halted */
#define DBGMCU_APB1_FZ_IWDG  (1u << 12)   /* IWDG stops when halted */
#define DBGMCU_APB1_FZ_CAN1  (1u << 25)   /* CAN1 receive registers frozen when halted */
#define DBGMCU_APB2_FZ_TIM1  (1u << 0)    /* TIM1 stops, outputs disabled, when halted */
#define DBGMCU_APB2_FZ_TIM8  (1u << 1)    /* TIM8 stops, outputs disabled, when halted */

/* ============================ interrupt numbers ========================= */

#define IRQ_ADC       18u /* ADC1, ADC2, ADC3 global */
#define IRQ_CAN1_TX   19u
#define IRQ_CAN1_RX0  20u
#define IRQ_CAN1_RX1  21u
#define IRQ_CAN1_SCE  22u /* status change and error */
#define IRQ_USART2    38u
#define IRQ_TIM7      55u
#define IRQ_COUNT     82u /* STM32F405/407 vector count after the 16 system entries */

/* =============================== RCC ==================================== */

#define RCC_BASE 0x40023800u
#define RCC_CR       REG32(RCC_BASE + 0x00u) /* clock control */
#define RCC_PLLCFGR  REG32(RCC_BASE + 0x04u) /* main PLL configuration */
#define RCC_CFGR     REG32(RCC_BASE + 0x08u) /* clock configuration */
#define RCC_CIR      REG32(RCC_BASE + 0x0Cu) /* clock interrupt */
#define RCC_AHB1RSTR REG32(RCC_BASE + 0x10u) /* AHB1 peripheral reset */
#define RCC_APB1RSTR REG32(RCC_BASE + 0x20u) /* APB1 peripheral reset */
#define RCC_APB2RSTR REG32(RCC_BASE + 0x24u) /* APB2 peripheral reset */
#define RCC_AHB1ENR  REG32(RCC_BASE + 0x30u) /* AHB1 peripheral clock enable */
#define RCC_APB1ENR  REG32(RCC_BASE + 0x40u) /* APB1 peripheral clock enable */
#define RCC_APB2ENR  REG32(RCC_BASE + 0x44u) /* APB2 peripheral clock enable */
#define RCC_CSR      REG32(RCC_BASE + 0x74u) /* control/status: LSI and reset flags */

#define RCC_CR_HSION   (1u << 0)  /* HSI 16 MHz oscillator on */
#define RCC_CR_HSIRDY  (1u << 1)  /* HSI ready */
#define RCC_CR_HSEON   (1u << 16) /* HSE oscillator on */
#define RCC_CR_HSERDY  (1u << 17) /* HSE ready */
#define RCC_CR_HSEBYP  (1u << 18) /* HSE bypass (external clock, not crystal) */
#define RCC_CR_CSSON   (1u << 19) /* clock security system on */
#define RCC_CR_PLLON   (1u << 24) /* main PLL on */
#define RCC_CR_PLLRDY  (1u << 25) /* main PLL locked */

#define RCC_PLLCFGR_PLLM_Pos   0u  /* VCO input divider, 2..63 */
#define RCC_PLLCFGR_PLLN_Pos   6u  /* VCO multiplier, 50..432 */
#define RCC_PLLCFGR_PLLP_Pos   16u /* system clock divider: 0=/2 1=/4 2=/6 3=/8 */
#define RCC_PLLCFGR_PLLSRC_HSE (1u << 22) /* PLL input: 1 = HSE, 0 = HSI */
#define RCC_PLLCFGR_PLLQ_Pos   24u /* USB/SDIO divider, 2..15 */

#define RCC_CFGR_SW_Msk     (3u << 0)  /* system clock switch */
#define RCC_CFGR_SW_HSI     (0u << 0)
#define RCC_CFGR_SW_HSE     (1u << 0)
#define RCC_CFGR_SW_PLL     (2u << 0)
#define RCC_CFGR_SWS_Msk    (3u << 2)  /* system clock switch status */
#define RCC_CFGR_SWS_HSI    (0u << 2)
#define RCC_CFGR_SWS_PLL    (2u << 2)
#define RCC_CFGR_HPRE_Msk   (0xFu << 4) /* AHB prescaler (0xxx = /1) */
#define RCC_CFGR_PPRE1_Msk  (7u << 10)  /* APB1 prescaler */
#define RCC_CFGR_PPRE1_DIV1 (0u << 10)
#define RCC_CFGR_PPRE1_DIV2 (4u << 10)
#define RCC_CFGR_PPRE1_DIV4 (5u << 10)
#define RCC_CFGR_PPRE2_Msk  (7u << 13)  /* APB2 prescaler */
#define RCC_CFGR_PPRE2_DIV1 (0u << 13)
#define RCC_CFGR_PPRE2_DIV2 (4u << 13)

#define RCC_CIR_CSSF  (1u << 7)  /* clock security system interrupt flag */
#define RCC_CIR_CSSC  (1u << 23) /* write 1: clear CSSF */

#define RCC_AHB1ENR_GPIOAEN (1u << 0) /* GPIOA clock */
#define RCC_AHB1ENR_GPIOBEN (1u << 1) /* GPIOB clock */
#define RCC_AHB1ENR_GPIOCEN (1u << 2) /* GPIOC clock */
#define RCC_AHB1ENR_GPIOHEN (1u << 7) /* GPIOH clock (OSC pins) */

#define RCC_APB1ENR_TIM2EN   (1u << 0)  /* TIM2 clock */
#define RCC_APB1ENR_TIM3EN   (1u << 1)  /* TIM3 clock */
#define RCC_APB1ENR_TIM4EN   (1u << 2)  /* TIM4 clock */
#define RCC_APB1ENR_TIM5EN   (1u << 3)  /* TIM5 clock */
#define RCC_APB1ENR_TIM7EN   (1u << 5)  /* TIM7 clock */
#define RCC_APB1ENR_USART2EN (1u << 17) /* USART2 clock */
#define RCC_APB1ENR_CAN1EN   (1u << 25) /* CAN1 clock */
#define RCC_APB1ENR_PWREN    (1u << 28) /* power interface clock */
#define RCC_APB1RSTR_CAN1RST (1u << 25) /* CAN1 reset */

#define RCC_APB2ENR_TIM1EN  (1u << 0)  /* TIM1 clock */
#define RCC_APB2ENR_TIM8EN  (1u << 1)  /* TIM8 clock */
#define RCC_APB2ENR_ADC1EN  (1u << 8)  /* ADC1 clock */
#define RCC_APB2ENR_ADC2EN  (1u << 9)  /* ADC2 clock */

#define RCC_CSR_LSION    (1u << 0)  /* LSI 32 kHz oscillator on */
#define RCC_CSR_RMVF     (1u << 24) /* write 1: clear the reset flags */
#define RCC_CSR_BORRSTF  (1u << 25) /* brown-out reset */
#define RCC_CSR_PINRSTF  (1u << 26) /* NRST pin reset */
#define RCC_CSR_PORRSTF  (1u << 27) /* power-on/power-down reset */
#define RCC_CSR_SFTRSTF  (1u << 28) /* software reset (SYSRESETREQ) */
#define RCC_CSR_IWDGRSTF (1u << 29) /* independent watchdog reset */
#define RCC_CSR_WWDGRSTF (1u << 30) /* window watchdog reset */
#define RCC_CSR_LPWRRSTF (1u << 31) /* low-power management reset */

/* =============================== PWR ==================================== */

#define PWR_CR REG32(0x40007000u)   /* power control */
#define PWR_CR_VOS (1u << 14)       /* regulator scale 1 (needed above 144 MHz) */

/* ========================== FLASH interface ============================= */

#define FLASH_BASE_R 0x40023C00u
#define FLASH_ACR  REG32(FLASH_BASE_R + 0x00u) /* access control */
#define FLASH_KEYR REG32(FLASH_BASE_R + 0x04u) /* unlock key */
#define FLASH_SR   REG32(FLASH_BASE_R + 0x0Cu) /* status */
#define FLASH_CR   REG32(FLASH_BASE_R + 0x10u) /* control */

#define FLASH_ACR_LATENCY_Msk (7u << 0)  /* wait states */
#define FLASH_ACR_PRFTEN      (1u << 8)  /* prefetch enable */
#define FLASH_ACR_ICEN        (1u << 9)  /* instruction cache enable */
#define FLASH_ACR_DCEN        (1u << 10) /* data cache enable */
#define FLASH_ACR_DCRST       (1u << 12) /* data cache reset (only while DCEN = 0) */

#define FLASH_KEY1 0x45670123u /* first unlock key */
#define FLASH_KEY2 0xCDEF89ABu /* second unlock key */

#define FLASH_SR_EOP    (1u << 0)  /* end of operation */
#define FLASH_SR_OPERR  (1u << 1)  /* operation error */
#define FLASH_SR_WRPERR (1u << 4)  /* write protection error */
#define FLASH_SR_PGAERR (1u << 5)  /* programming alignment error */
#define FLASH_SR_PGPERR (1u << 6)  /* programming parallelism error */
#define FLASH_SR_PGSERR (1u << 7)  /* programming sequence error */
#define FLASH_SR_BSY    (1u << 16) /* operation in progress */
#define FLASH_SR_ERRORS (FLASH_SR_OPERR | FLASH_SR_WRPERR | FLASH_SR_PGAERR | \
                         FLASH_SR_PGPERR | FLASH_SR_PGSERR)

#define FLASH_CR_PG        (1u << 0)  /* programming */
#define FLASH_CR_SER       (1u << 1)  /* sector erase */
#define FLASH_CR_SNB_Pos   3u         /* sector number, 4 bits */
#define FLASH_CR_SNB_Msk   (0xFu << 3)
#define FLASH_CR_PSIZE_X32 (2u << 8)  /* program/erase parallelism x32 (2.7-3.6 V) */
#define FLASH_CR_STRT      (1u << 16) /* start erase */
#define FLASH_CR_LOCK      (1u << 31) /* CR locked until the key sequence */

/* =============================== GPIO =================================== */

#define GPIOA_BASE 0x40020000u
#define GPIOB_BASE 0x40020400u
#define GPIOC_BASE 0x40020800u
#define GPIO_MODER(p)   REG32((p) + 0x00u) /* 2 bits/pin: 00 in, 01 out, 10 AF, 11 analog */
#define GPIO_OTYPER(p)  REG32((p) + 0x04u) /* 1 bit/pin: 0 push-pull, 1 open-drain */
#define GPIO_OSPEEDR(p) REG32((p) + 0x08u) /* 2 bits/pin: 00 low .. 11 very high */
#define GPIO_PUPDR(p)   REG32((p) + 0x0Cu) /* 2 bits/pin: 00 none, 01 up, 10 down */
#define GPIO_IDR(p)     REG32((p) + 0x10u) /* input levels */
#define GPIO_BSRR(p)    REG32((p) + 0x18u) /* low half sets, high half resets */
#define GPIO_AFRL(p)    REG32((p) + 0x20u) /* 4 bits/pin, pins 0..7 */
#define GPIO_AFRH(p)    REG32((p) + 0x24u) /* 4 bits/pin, pins 8..15 */
#define GPIO_MODE_IN  0u
#define GPIO_MODE_OUT 1u
#define GPIO_MODE_AF  2u
#define GPIO_MODE_AN  3u
#define GPIO_PULL_NONE 0u
#define GPIO_PULL_UP   1u
#define GPIO_PULL_DOWN 2u

/* =============================== USART ================================== */

#define USART2_BASE 0x40004400u
#define USART_SR(u)  REG32((u) + 0x00u) /* status */
#define USART_DR(u)  REG32((u) + 0x04u) /* data */
#define USART_BRR(u) REG32((u) + 0x08u) /* baud rate: mantissa<<4 | fraction */
#define USART_CR1(u) REG32((u) + 0x0Cu) /* control 1 */
#define USART_CR2(u) REG32((u) + 0x10u) /* control 2 */
#define USART_CR3(u) REG32((u) + 0x14u) /* control 3 */
#define USART_SR_TXE    (1u << 7)  /* transmit data register empty */
#define USART_CR1_TE    (1u << 3)  /* transmitter enable */
#define USART_CR1_RE    (1u << 2)  /* receiver enable */
#define USART_CR1_TXEIE (1u << 7)  /* interrupt while TXE */
#define USART_CR1_UE    (1u << 13) /* USART enable */

/* ============================ timers ==================================== */

#define TIM1_BASE 0x40010000u
#define TIM8_BASE 0x40010400u
#define TIM2_BASE 0x40000000u
#define TIM3_BASE 0x40000400u
#define TIM4_BASE 0x40000800u
#define TIM5_BASE 0x40000C00u
#define TIM7_BASE 0x40001400u
#define TIM_CR1(t)   REG32((t) + 0x00u) /* control 1 */
#define TIM_CR2(t)   REG32((t) + 0x04u) /* control 2 */
#define TIM_SMCR(t)  REG32((t) + 0x08u) /* slave mode control */
#define TIM_DIER(t)  REG32((t) + 0x0Cu) /* DMA/interrupt enable */
#define TIM_SR(t)    REG32((t) + 0x10u) /* status (flags cleared by writing 0) */
#define TIM_EGR(t)   REG32((t) + 0x14u) /* event generation */
#define TIM_CCMR1(t) REG32((t) + 0x18u) /* capture/compare mode, channels 1-2 */
#define TIM_CCMR2(t) REG32((t) + 0x1Cu) /* capture/compare mode, channels 3-4 */
#define TIM_CCER(t)  REG32((t) + 0x20u) /* capture/compare enable and polarity */
#define TIM_CNT(t)   REG32((t) + 0x24u) /* counter */
#define TIM_PSC(t)   REG32((t) + 0x28u) /* prescaler: f_cnt = f_tim / (PSC + 1) */
#define TIM_ARR(t)   REG32((t) + 0x2Cu) /* auto-reload */
#define TIM_RCR(t)   REG32((t) + 0x30u) /* repetition counter (TIM1/8) */
#define TIM_CCR(t, n) REG32((t) + 0x34u + 4u * ((n) - 1u)) /* compare value, n = 1..4 */
#define TIM_BDTR(t)  REG32((t) + 0x44u) /* break and dead-time (TIM1/8) */

#define TIM_CR1_CEN      (1u << 0) /* counter enable */
#define TIM_CR1_UDIS     (1u << 1) /* update event disable */
#define TIM_CR1_URS      (1u << 2) /* only over/underflow raises the update flag */
#define TIM_CR1_OPM      (1u << 3) /* one-pulse: stop at the next update */
#define TIM_CR1_DIR      (1u << 4) /* 1: counting down (read-only in centre mode) */
#define TIM_CR1_CMS_CENTER1 (1u << 5) /* centre-aligned mode 1 */
#define TIM_CR1_ARPE     (1u << 7) /* ARR preload */
#define TIM_CR2_MMS_Msk    (7u << 4) /* master mode: what drives TRGO */
#define TIM_CR2_MMS_ENABLE (1u << 4) /* TRGO = counter enable */
#define TIM_CR2_MMS_UPDATE (2u << 4) /* TRGO = update event */
#define TIM_SMCR_SMS_ENC3    (3u << 0) /* encoder mode 3: count on both TI1 and TI2 edges */
#define TIM_SMCR_SMS_TRIGGER (6u << 0) /* trigger mode: TRGI starts the counter */
#define TIM_SMCR_TS_ITR0     (0u << 4) /* trigger input ITR0 (TIM8: TIM1 TRGO) */
#define TIM_DIER_UIE     (1u << 0) /* update interrupt */
#define TIM_SR_UIF       (1u << 0) /* update flag */
#define TIM_SR_BIF       (1u << 7) /* break flag: the break input was active (rc_w0) */
#define TIM_EGR_UG       (1u << 0) /* generate update: reload PSC/ARR/RCR, reset CNT */

#define TIM_CCMR_CC1S_TI1  (1u << 0)   /* channel 1 is input, mapped on TI1 */
#define TIM_CCMR_CC2S_TI2  (1u << 8)   /* channel 2 is input, mapped on TI2 */
#define TIM_CCMR_IC1F_Pos  4u          /* channel 1 input filter, 4 bits */
#define TIM_CCMR_IC2F_Pos  12u         /* channel 2 input filter, 4 bits */
#define TIM_CCMR_OC1PE     (1u << 3)   /* channel 1 (or 3) compare preload */
#define TIM_CCMR_OC1M_PWM1 (6u << 4)   /* channel 1 (or 3) PWM mode 1: active while CNT < CCR */
#define TIM_CCMR_OC2PE     (1u << 11)  /* channel 2 (or 4) compare preload */
#define TIM_CCMR_OC2M_PWM1 (6u << 12)  /* channel 2 (or 4) PWM mode 1 */

#define TIM_CCER_CC1E (1u << 0)  /* channel 1 output enable */
#define TIM_CCER_CC1P (1u << 1)  /* channel 1 polarity (input: inverted) */
#define TIM_CCER_CC2E (1u << 4)  /* channel 2 output enable */
#define TIM_CCER_CC2P (1u << 5)  /* channel 2 polarity */
#define TIM_CCER_CC3E (1u << 8)  /* channel 3 output enable */
#define TIM_CCER_CC4E (1u << 12) /* channel 4 output enable */

#define TIM_BDTR_LOCK_1 (1u << 8)  /* lock level 1: BKE/BKP/AOE/OIS frozen until reset */
#define TIM_BDTR_OSSR   (1u << 11) /* off-state selection, run mode */
#define TIM_BDTR_OSSI   (1u << 10) /* off-state selection, idle: drive idle level */
#define TIM_BDTR_BKE    (1u << 12) /* break input enable */
#define TIM_BDTR_BKP    (1u << 13) /* break polarity: 1 = active high */
#define TIM_BDTR_MOE    (1u << 15) /* main output enable (cleared by break) */

/* ================================ ADC =================================== */

#define ADC1_BASE 0x40012000u
#define ADC2_BASE 0x40012100u
#define ADC_COMMON_BASE 0x40012300u
#define ADC_SR(a)    REG32((a) + 0x00u) /* status (flags cleared by writing 0) */
#define ADC_CR1(a)   REG32((a) + 0x04u) /* control 1 */
#define ADC_CR2(a)   REG32((a) + 0x08u) /* control 2 */
#define ADC_SMPR1(a) REG32((a) + 0x0Cu) /* sample time, channels 10..18, 3 bits each */
#define ADC_SMPR2(a) REG32((a) + 0x10u) /* sample time, channels 0..9 */
#define ADC_JSQR(a)  REG32((a) + 0x38u) /* injected sequence */
#define ADC_JDR(a, n) REG32((a) + 0x3Cu + 4u * ((n) - 1u)) /* injected data, n = 1..4 */
#define ADC_CCR      REG32(ADC_COMMON_BASE + 0x04u) /* common control */

#define ADC_SR_JEOC      (1u << 2)   /* injected sequence complete */
#define ADC_CR1_JEOCIE   (1u << 7)   /* interrupt on JEOC */
#define ADC_CR1_SCAN     (1u << 8)   /* convert the whole sequence */
#define ADC_CR2_ADON     (1u << 0)   /* converter on */
#define ADC_CR2_JEXTSEL_TIM1_TRGO (1u << 16) /* injected trigger: TIM1 TRGO */
#define ADC_CR2_JEXTEN_RISING     (1u << 20) /* injected trigger on rising edge */
#define ADC_JSQR_JL_Pos  20u  /* injected length - 1; with n < 4 the sequence ends at JSQ4 */
#define ADC_JSQR_JSQ2_Pos 5u  /* 5-bit channel fields */
#define ADC_JSQR_JSQ3_Pos 10u
#define ADC_JSQR_JSQ4_Pos 15u
#define ADC_CCR_ADCPRE_DIV4 (1u << 16) /* ADC clock = PCLK2 / 4 */
#define ADC_SMP_15  1u  /* sample time code: 15 ADC cycles */
#define ADC_SMP_56  3u  /* sample time code: 56 ADC cycles */

/* =============================== bxCAN ================================== */

#define CAN1_BASE 0x40006400u
#define CAN_MCR   REG32(CAN1_BASE + 0x000u) /* master control */
#define CAN_MSR   REG32(CAN1_BASE + 0x004u) /* master status */
#define CAN_TSR   REG32(CAN1_BASE + 0x008u) /* transmit status */
#define CAN_RFR(f) REG32(CAN1_BASE + 0x00Cu + 4u * (f)) /* receive FIFO f (0/1) */
#define CAN_IER   REG32(CAN1_BASE + 0x014u) /* interrupt enable */
#define CAN_ESR   REG32(CAN1_BASE + 0x018u) /* error status */
#define CAN_BTR   REG32(CAN1_BASE + 0x01Cu) /* bit timing (writable in init mode) */
#define CAN_TIR(m)  REG32(CAN1_BASE + 0x180u + 0x10u * (m)) /* TX mailbox identifier */
#define CAN_TDTR(m) REG32(CAN1_BASE + 0x184u + 0x10u * (m)) /* TX mailbox length */
#define CAN_TDLR(m) REG32(CAN1_BASE + 0x188u + 0x10u * (m)) /* TX data bytes 0..3 */
#define CAN_TDHR(m) REG32(CAN1_BASE + 0x18Cu + 0x10u * (m)) /* TX data bytes 4..7 */
#define CAN_RIR(f)  REG32(CAN1_BASE + 0x1B0u + 0x10u * (f)) /* RX FIFO identifier */
#define CAN_RDTR(f) REG32(CAN1_BASE + 0x1B4u + 0x10u * (f)) /* RX FIFO length */
#define CAN_RDLR(f) REG32(CAN1_BASE + 0x1B8u + 0x10u * (f)) /* RX data bytes 0..3 */
#define CAN_RDHR(f) REG32(CAN1_BASE + 0x1BCu + 0x10u * (f)) /* RX data bytes 4..7 */
#define CAN_FMR   REG32(CAN1_BASE + 0x200u) /* filter master */
#define CAN_FM1R  REG32(CAN1_BASE + 0x204u) /* filter mode: 0 mask, 1 list */
#define CAN_FS1R  REG32(CAN1_BASE + 0x20Cu) /* filter scale: 0 dual 16-bit, 1 32-bit */
#define CAN_FFA1R REG32(CAN1_BASE + 0x214u) /* filter FIFO assignment */
#define CAN_FA1R  REG32(CAN1_BASE + 0x21Cu) /* filter activation */
#define CAN_FR1(b) REG32(CAN1_BASE + 0x240u + 8u * (b)) /* bank b, first register */
#define CAN_FR2(b) REG32(CAN1_BASE + 0x244u + 8u * (b)) /* bank b, second register */

#define CAN_MCR_INRQ  (1u << 0)  /* request initialisation mode */
#define CAN_MCR_SLEEP (1u << 1)  /* request sleep mode (set after reset) */
#define CAN_MCR_TXFP  (1u << 2)  /* TX priority by request order, not by id */
#define CAN_MCR_RFLM  (1u << 3)  /* FIFO locked on overrun (0: newest overwrites) */
#define CAN_MCR_NART  (1u << 4)  /* no automatic retransmission */
#define CAN_MCR_AWUM  (1u << 5)  /* automatic wake-up */
#define CAN_MCR_ABOM  (1u << 6)  /* automatic bus-off recovery */
#define CAN_MCR_DBF   (1u << 16) /* freeze during debug halt */

#define CAN_MSR_INAK  (1u << 0)  /* in initialisation mode */
#define CAN_MSR_SLAK  (1u << 1)  /* in sleep mode */
#define CAN_MSR_ERRI  (1u << 2)  /* error interrupt flag (write 1 clears) */

#define CAN_TSR_RQCP0 (1u << 0)  /* mailbox 0 request completed (write 1 clears) */
#define CAN_TSR_RQCP1 (1u << 8)
#define CAN_TSR_RQCP2 (1u << 16)
#define CAN_TSR_ABRQ0 (1u << 7)  /* abort mailbox 0 */
#define CAN_TSR_ABRQ1 (1u << 15)
#define CAN_TSR_ABRQ2 (1u << 23)
#define CAN_TSR_CODE_Pos 24u     /* next free mailbox number when one is free */
#define CAN_TSR_TME_Pos  26u     /* TME0..2: mailbox empty */
#define CAN_TSR_TME_Msk  (7u << 26)

#define CAN_RFR_FMP_Msk (3u << 0) /* frames pending in the FIFO */
#define CAN_RFR_FULL    (1u << 3) /* FIFO full (write 1 clears) */
#define CAN_RFR_FOVR    (1u << 4) /* FIFO overrun: a frame was lost (write 1 clears) */
#define CAN_RFR_RFOM    (1u << 5) /* release the output mailbox */

#define CAN_IER_TMEIE  (1u << 0)  /* on RQCPx */
#define CAN_IER_FMPIE0 (1u << 1)  /* FIFO0 message pending */
#define CAN_IER_FOVIE0 (1u << 3)  /* FIFO0 overrun */
#define CAN_IER_FMPIE1 (1u << 4)  /* FIFO1 message pending */
#define CAN_IER_FOVIE1 (1u << 6)  /* FIFO1 overrun */
#define CAN_IER_EWGIE  (1u << 8)  /* error warning sets ERRI */
#define CAN_IER_EPVIE  (1u << 9)  /* error passive sets ERRI */
#define CAN_IER_BOFIE  (1u << 10) /* bus-off sets ERRI */
#define CAN_IER_ERRIE  (1u << 15) /* ERRI raises the SCE interrupt */

#define CAN_ESR_EWGF    (1u << 0)  /* warning limit reached (TEC or REC >= 96) */
#define CAN_ESR_EPVF    (1u << 1)  /* error passive (TEC or REC > 127) */
#define CAN_ESR_BOFF    (1u << 2)  /* bus-off (TEC > 255) */
#define CAN_ESR_LEC_Pos 4u         /* last error code, 3 bits */
#define CAN_ESR_TEC_Pos 16u        /* transmit error counter, 8 bits */
#define CAN_ESR_REC_Pos 24u        /* receive error counter, 8 bits */

#define CAN_BTR_BRP_Pos 0u   /* prescaler - 1, 10 bits */
#define CAN_BTR_TS1_Pos 16u  /* time segment 1 - 1, 4 bits */
#define CAN_BTR_TS2_Pos 20u  /* time segment 2 - 1, 3 bits */
#define CAN_BTR_SJW_Pos 24u  /* resynchronisation jump width - 1, 2 bits */

#define CAN_TIR_TXRQ (1u << 0)   /* request transmission */
#define CAN_TIR_STID_Pos 21u     /* standard identifier, 11 bits */
#define CAN_RIR_RTR  (1u << 1)   /* remote frame */
#define CAN_RIR_IDE  (1u << 2)   /* extended identifier */
#define CAN_RIR_STID_Pos 21u
#define CAN_DLC_Msk  0xFu        /* TDTR/RDTR data length code */

#define CAN_FMR_FINIT (1u << 0)  /* filter initialisation mode */
#define CAN_FMR_CAN2SB_Pos 8u    /* first bank of CAN2, 6 bits */
#define CAN_FMR_CAN2SB_Msk (0x3Fu << 8)
#define CAN_FILTER_BANKS_CAN1 14u /* banks 0..13 with CAN2SB = 14 */
/* 16-bit filter word: STID[10:0] at 15:5, RTR at 4, IDE at 3, EXID[17:15] at 2:0. */
#define CAN_F16_STID_Pos 5u
#define CAN_F16_RTR (1u << 4)
#define CAN_F16_IDE (1u << 3)

/* =============================== IWDG =================================== */

#define IWDG_BASE 0x40003000u
#define IWDG_KR  REG32(IWDG_BASE + 0x00u) /* key */
#define IWDG_PR  REG32(IWDG_BASE + 0x04u) /* prescaler: 0=/4 1=/8 ... 6=/256 */
#define IWDG_RLR REG32(IWDG_BASE + 0x08u) /* reload, 12 bits */
#define IWDG_SR  REG32(IWDG_BASE + 0x0Cu) /* status */
#define IWDG_KEY_RELOAD 0xAAAAu /* reload the counter */
#define IWDG_KEY_ACCESS 0x5555u /* unlock PR and RLR */
#define IWDG_KEY_START  0xCCCCu /* start (also starts the LSI) */
#define IWDG_SR_PVU (1u << 0)   /* prescaler update in progress */
#define IWDG_SR_RVU (1u << 1)   /* reload update in progress */

#endif /* STM32F405_REGS_H */
