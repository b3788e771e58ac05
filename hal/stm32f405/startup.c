/*
 * Reset entry, vector table and memory initialisation for the STM32F405.
 * Every interrupt the chip defines has an entry; the ones the HAL does not
 * implement are weak aliases of Default_Handler, which records the event like
 * a fault and resets (an unexpected interrupt is a defect, not noise).
 */
#include <stdint.h>

#include "hal_internal.h"

/* Linker-script symbols (stm32f405.ld): only their addresses mean
 * something. Arrays, so that a region is walked by indexing one object, its
 * length the difference of two addresses (no comparison of pointers into
 * different objects). */
extern uint32_t _sidata[], _sdata[], _edata[], _sbss[], _ebss[];
extern uint32_t __stack_bottom[], __stack_top[];

static size_t words_between(const uint32_t *lo, const uint32_t *hi)
{
    return (size_t)(((uintptr_t)hi - (uintptr_t)lo) / sizeof(uint32_t));
}

int main(void);
void Reset_Handler(void);
void Default_Handler(void);
#define STACK_PAINT 0xA5A5A5A5u

#define WEAK_DEFAULT __attribute__((weak, alias("Default_Handler")))
void NMI_Handler(void) WEAK_DEFAULT;
void HardFault_Handler(void) WEAK_DEFAULT;
void MemManage_Handler(void) WEAK_DEFAULT;
void BusFault_Handler(void) WEAK_DEFAULT;
void UsageFault_Handler(void) WEAK_DEFAULT;
void SVC_Handler(void) WEAK_DEFAULT;
void DebugMon_Handler(void) WEAK_DEFAULT;
void PendSV_Handler(void) WEAK_DEFAULT;
void SysTick_Handler(void) WEAK_DEFAULT;
void WWDG_IRQHandler(void) WEAK_DEFAULT;
void PVD_IRQHandler(void) WEAK_DEFAULT;
void TAMP_STAMP_IRQHandler(void) WEAK_DEFAULT;
void RTC_WKUP_IRQHandler(void) WEAK_DEFAULT;
void FLASH_IRQHandler(void) WEAK_DEFAULT;
void RCC_IRQHandler(void) WEAK_DEFAULT;
void EXTI0_IRQHandler(void) WEAK_DEFAULT;
void EXTI1_IRQHandler(void) WEAK_DEFAULT;
void EXTI2_IRQHandler(void) WEAK_DEFAULT;
void EXTI3_IRQHandler(void) WEAK_DEFAULT;
void EXTI4_IRQHandler(void) WEAK_DEFAULT;
void DMA1_Stream0_IRQHandler(void) WEAK_DEFAULT;
void DMA1_Stream1_IRQHandler(void) WEAK_DEFAULT;
void DMA1_Stream2_IRQHandler(void) WEAK_DEFAULT;
void DMA1_Stream3_IRQHandler(void) WEAK_DEFAULT;
void DMA1_Stream4_IRQHandler(void) WEAK_DEFAULT;
void DMA1_Stream5_IRQHandler(void) WEAK_DEFAULT;
void DMA1_Stream6_IRQHandler(void) WEAK_DEFAULT;
void ADC_IRQHandler(void) WEAK_DEFAULT;
void CAN1_TX_IRQHandler(void) WEAK_DEFAULT;
void CAN1_RX0_IRQHandler(void) WEAK_DEFAULT;
void CAN1_RX1_IRQHandler(void) WEAK_DEFAULT;
void CAN1_SCE_IRQHandler(void) WEAK_DEFAULT;
void EXTI9_5_IRQHandler(void) WEAK_DEFAULT;
void TIM1_BRK_TIM9_IRQHandler(void) WEAK_DEFAULT;
void TIM1_UP_TIM10_IRQHandler(void) WEAK_DEFAULT;
void TIM1_TRG_COM_TIM11_IRQHandler(void) WEAK_DEFAULT;
void TIM1_CC_IRQHandler(void) WEAK_DEFAULT;
void TIM2_IRQHandler(void) WEAK_DEFAULT;
void TIM3_IRQHandler(void) WEAK_DEFAULT;
void TIM4_IRQHandler(void) WEAK_DEFAULT;
void I2C1_EV_IRQHandler(void) WEAK_DEFAULT;
void I2C1_ER_IRQHandler(void) WEAK_DEFAULT;
void I2C2_EV_IRQHandler(void) WEAK_DEFAULT;
void I2C2_ER_IRQHandler(void) WEAK_DEFAULT;
void SPI1_IRQHandler(void) WEAK_DEFAULT;
void SPI2_IRQHandler(void) WEAK_DEFAULT;
void USART1_IRQHandler(void) WEAK_DEFAULT;
void USART2_IRQHandler(void) WEAK_DEFAULT;
void USART3_IRQHandler(void) WEAK_DEFAULT;
void EXTI15_10_IRQHandler(void) WEAK_DEFAULT;
void RTC_Alarm_IRQHandler(void) WEAK_DEFAULT;
void OTG_FS_WKUP_IRQHandler(void) WEAK_DEFAULT;
void TIM8_BRK_TIM12_IRQHandler(void) WEAK_DEFAULT;
void TIM8_UP_TIM13_IRQHandler(void) WEAK_DEFAULT;
void TIM8_TRG_COM_TIM14_IRQHandler(void) WEAK_DEFAULT;
void TIM8_CC_IRQHandler(void) WEAK_DEFAULT;
void DMA1_Stream7_IRQHandler(void) WEAK_DEFAULT;
void FSMC_IRQHandler(void) WEAK_DEFAULT;
void SDIO_IRQHandler(void) WEAK_DEFAULT;
void TIM5_IRQHandler(void) WEAK_DEFAULT;
void SPI3_IRQHandler(void) WEAK_DEFAULT;
void UART4_IRQHandler(void) WEAK_DEFAULT;
void UART5_IRQHandler(void) WEAK_DEFAULT;
void TIM6_DAC_IRQHandler(void) WEAK_DEFAULT;
void TIM7_IRQHandler(void) WEAK_DEFAULT;
void DMA2_Stream0_IRQHandler(void) WEAK_DEFAULT;
void DMA2_Stream1_IRQHandler(void) WEAK_DEFAULT;
void DMA2_Stream2_IRQHandler(void) WEAK_DEFAULT;
void DMA2_Stream3_IRQHandler(void) WEAK_DEFAULT;
void DMA2_Stream4_IRQHandler(void) WEAK_DEFAULT;
void ETH_IRQHandler(void) WEAK_DEFAULT;
void ETH_WKUP_IRQHandler(void) WEAK_DEFAULT;
void CAN2_TX_IRQHandler(void) WEAK_DEFAULT;
void CAN2_RX0_IRQHandler(void) WEAK_DEFAULT;
void CAN2_RX1_IRQHandler(void) WEAK_DEFAULT;
void CAN2_SCE_IRQHandler(void) WEAK_DEFAULT;
void OTG_FS_IRQHandler(void) WEAK_DEFAULT;
void DMA2_Stream5_IRQHandler(void) WEAK_DEFAULT;
void DMA2_Stream6_IRQHandler(void) WEAK_DEFAULT;
void DMA2_Stream7_IRQHandler(void) WEAK_DEFAULT;
void USART6_IRQHandler(void) WEAK_DEFAULT;
void I2C3_EV_IRQHandler(void) WEAK_DEFAULT;
void I2C3_ER_IRQHandler(void) WEAK_DEFAULT;
void OTG_HS_EP1_OUT_IRQHandler(void) WEAK_DEFAULT;
void OTG_HS_EP1_IN_IRQHandler(void) WEAK_DEFAULT;
void OTG_HS_WKUP_IRQHandler(void) WEAK_DEFAULT;
void OTG_HS_IRQHandler(void) WEAK_DEFAULT;
void DCMI_IRQHandler(void) WEAK_DEFAULT;
void CRYP_IRQHandler(void) WEAK_DEFAULT;
void HASH_RNG_IRQHandler(void) WEAK_DEFAULT;
void FPU_IRQHandler(void) WEAK_DEFAULT;

/* Every unexpected exception and every fault lands here (the fault
 * handlers are aliases too): hand the stacked frame and EXC_RETURN to
 * fault_entry() on a stack of its own, since the main stack may be the
 * thing that failed. fault_entry() reads the exception number from IPSR. */
__attribute__((naked)) void Default_Handler(void)
{
    __asm__ volatile(
        "mov r1, lr\n"
        "tst lr, #4\n"
        "ite eq\n"
        "mrseq r0, msp\n"
        "mrsne r0, psp\n"
        "movw r2, #:lower16:__fault_stack_top\n"
        "movt r2, #:upper16:__fault_stack_top\n"
        "mov sp, r2\n"
        "b fault_entry\n");
}

typedef void (*handler_t)(void);

/* The initial stack pointer is an object address, the rest are functions:
 * a struct keeps both without a pointer cast. */
typedef struct {
    uint32_t *initial_sp;
    handler_t system[15];
    handler_t irq[IRQ_COUNT];
} vector_table_t;

extern const vector_table_t g_vector_table; /* read by the core at reset, not by code */
__attribute__((section(".isr_vector"), used))
const vector_table_t g_vector_table = {
    .initial_sp = __stack_top,
    .system = {
        Reset_Handler, NMI_Handler, HardFault_Handler, MemManage_Handler,
        BusFault_Handler, UsageFault_Handler, 0, 0, 0, 0,
        SVC_Handler, DebugMon_Handler, 0, PendSV_Handler, SysTick_Handler,
    },
    .irq = {
        WWDG_IRQHandler, PVD_IRQHandler, TAMP_STAMP_IRQHandler,          /* 0 */
        RTC_WKUP_IRQHandler, FLASH_IRQHandler, RCC_IRQHandler,
        EXTI0_IRQHandler, EXTI1_IRQHandler, EXTI2_IRQHandler,            /* 6 */
        EXTI3_IRQHandler, EXTI4_IRQHandler, DMA1_Stream0_IRQHandler,
        DMA1_Stream1_IRQHandler, DMA1_Stream2_IRQHandler,                /* 12 */
        DMA1_Stream3_IRQHandler, DMA1_Stream4_IRQHandler,
        DMA1_Stream5_IRQHandler, DMA1_Stream6_IRQHandler,
        ADC_IRQHandler, CAN1_TX_IRQHandler, CAN1_RX0_IRQHandler,         /* 18 */
        CAN1_RX1_IRQHandler, CAN1_SCE_IRQHandler, EXTI9_5_IRQHandler,
        TIM1_BRK_TIM9_IRQHandler, TIM1_UP_TIM10_IRQHandler,              /* 24 */
        TIM1_TRG_COM_TIM11_IRQHandler, TIM1_CC_IRQHandler,
        TIM2_IRQHandler, TIM3_IRQHandler, TIM4_IRQHandler,               /* 28 */
        I2C1_EV_IRQHandler, I2C1_ER_IRQHandler, I2C2_EV_IRQHandler,      /* 31 */
        I2C2_ER_IRQHandler, SPI1_IRQHandler, SPI2_IRQHandler,
        USART1_IRQHandler, USART2_IRQHandler, USART3_IRQHandler,         /* 37 */
        EXTI15_10_IRQHandler, RTC_Alarm_IRQHandler, OTG_FS_WKUP_IRQHandler,
        TIM8_BRK_TIM12_IRQHandler, TIM8_UP_TIM13_IRQHandler,             /* 43 */
        TIM8_TRG_COM_TIM14_IRQHandler, TIM8_CC_IRQHandler,
        DMA1_Stream7_IRQHandler, FSMC_IRQHandler, SDIO_IRQHandler,       /* 47 */
        TIM5_IRQHandler, SPI3_IRQHandler, UART4_IRQHandler,              /* 50 */
        UART5_IRQHandler, TIM6_DAC_IRQHandler, TIM7_IRQHandler,          /* 53 */
        DMA2_Stream0_IRQHandler, DMA2_Stream1_IRQHandler,                /* 56 */
        DMA2_Stream2_IRQHandler, DMA2_Stream3_IRQHandler,
        DMA2_Stream4_IRQHandler, ETH_IRQHandler, ETH_WKUP_IRQHandler,    /* 60 */
        CAN2_TX_IRQHandler, CAN2_RX0_IRQHandler, CAN2_RX1_IRQHandler,    /* 63 */
        CAN2_SCE_IRQHandler, OTG_FS_IRQHandler, DMA2_Stream5_IRQHandler,
        DMA2_Stream6_IRQHandler, DMA2_Stream7_IRQHandler,                /* 69 */
        USART6_IRQHandler, I2C3_EV_IRQHandler, I2C3_ER_IRQHandler,       /* 71 */
        OTG_HS_EP1_OUT_IRQHandler, OTG_HS_EP1_IN_IRQHandler,             /* 74 */
        OTG_HS_WKUP_IRQHandler, OTG_HS_IRQHandler, DCMI_IRQHandler,
        CRYP_IRQHandler, HASH_RNG_IRQHandler, FPU_IRQHandler,            /* 79 */
    },
};

_Static_assert(sizeof(vector_table_t) == 4u * (16u + IRQ_COUNT), "vector table size");

/* Paints the unused part of the main stack so that stack_free_bytes() can
 * report the high-water mark. Runs on that stack: stops below the caller's
 * frame. */
static void paint_stack(void)
{
    uint32_t sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    const uint32_t bottom = (uint32_t)(uintptr_t)__stack_bottom;
    const size_t n = (sp > bottom + 64u) ? (size_t)((sp - 64u - bottom) / 4u) : 0u;
    for (size_t i = 0u; i < n; i++) {
        __stack_bottom[i] = STACK_PAINT;
    }
}

uint32_t stack_free_bytes(void)
{
    const size_t n = words_between(__stack_bottom, __stack_top);
    size_t i = 0u;
    while (i < n && __stack_bottom[i] == STACK_PAINT) {
        i++;
    }
    return (uint32_t)(i * sizeof(uint32_t));
}

void Reset_Handler(void)
{
    /* The FPU first: everything after this line may use float. */
    SCB_CPACR |= SCB_CPACR_CP10_CP11_FULL;
    __asm__ volatile("dsb\n isb" ::: "memory");

    /* .data (with the RAM-resident flash routines) from its load image. */
    const size_t n_data = words_between(_sdata, _edata);
    for (size_t i = 0u; i < n_data; i++) {
        _sdata[i] = _sidata[i];
    }
    const size_t n_bss = words_between(_sbss, _ebss);
    for (size_t i = 0u; i < n_bss; i++) {
        _sbss[i] = 0u;
    }
    paint_stack();

    /* The table is also visible at address 0 (boot alias); use the real one. */
    SCB_VTOR = (uint32_t)(uintptr_t)&g_vector_table;
    SCB_CCR |= SCB_CCR_STKALIGN | SCB_CCR_DIV_0_TRP;
    __asm__ volatile("dsb\n isb" ::: "memory");

    (void)main();
    fault_reset(FAULT_KIND_APP_RETURNED);
}
