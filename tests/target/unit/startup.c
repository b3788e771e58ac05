/*
 * Start-up code of the bare-metal test and bench images for
 * qemu-system-arm -M netduinoplus2 (STM32F405: flash 0x08000000, aliased at
 * 0 at reset; 128 KiB SRAM at 0x20000000). Linked with -nostartfiles and
 * newlib's semihosting library (rdimon): printf goes to the host through
 * semihosting, and exit(status) ends QEMU with that status.
 *
 * Reset: enable the FPU (the images are built hard-float, and any FP
 * instruction before CPACR grants access faults), copy .data, zero .bss,
 * bound the heap below the stack reserve, open the semihosting handles,
 * run constructors, then exit(main()).
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

int main(void);
void initialise_monitor_handles(void);
void __libc_init_array(void);
void Reset_Handler(void);
void reset_c(void);
void fault_handler(void);
void _init(void);
void _fini(void);

/* Linker-script symbols (target_image.ld). */
extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack, _heap_limit;
/* rdimon's _sbrk refuses to grow the heap past this address. */
extern char *__heap_limit;

/* Constructors are run through __libc_init_array, which calls _init first;
 * crti.o (left out with -nostartfiles) normally provides it. */
void _init(void)
{
}

void _fini(void)
{
}

/* Semihosting call (ARMv7-M: BKPT 0xAB, operation in r0, argument in r1). */
static uint32_t semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

#define SYS_WRITE0 0x04u
#define SYS_EXIT 0x18u
#define ADP_STOPPED_RUNTIME_ERROR_UNKNOWN 0x20023u

/* Any fault or unexpected interrupt: say so and stop QEMU with a failure,
 * without touching stdio (its state may be what broke). */
void fault_handler(void)
{
    semihost(SYS_WRITE0, "\n[  FATAL   ] --- CPU fault or unexpected interrupt\n");
    for (;;) {
        semihost(SYS_EXIT, (const void *)ADP_STOPPED_RUNTIME_ERROR_UNKNOWN);
    }
}

void reset_c(void)
{
    uint32_t *dst = &_sdata;
    const uint32_t *src = &_sidata;
    while (dst < &_edata) {
        *dst++ = *src++;
    }
    for (dst = &_sbss; dst < &_ebss; dst++) {
        *dst = 0u;
    }
    __heap_limit = (char *)&_heap_limit;
    initialise_monitor_handles();
    __libc_init_array();
    exit(main());
}

/* Naked so that nothing runs before the FPU is enabled: CPACR
 * (0xE000ED88) bits 20-23 give full access to CP10 and CP11. */
__attribute__((naked)) void Reset_Handler(void)
{
    __asm__ volatile("ldr r0, =0xE000ED88\n"
                     "ldr r1, [r0]\n"
                     "orr r1, r1, #(0xF << 20)\n"
                     "str r1, [r0]\n"
                     "dsb\n"
                     "isb\n"
                     "ldr sp, =_estack\n"
                     "b reset_c\n"
                     ".ltorg\n");
}

/* Cortex-M vector table: initial stack pointer, reset, 14 system
 * exceptions; no peripheral interrupt is enabled by the images. */
typedef void (*vector_t)(void);
__attribute__((section(".isr_vector"), used)) static const vector_t vector_table[16] = {
    (vector_t)(uintptr_t)&_estack,
    Reset_Handler,
    fault_handler, /* NMI */
    fault_handler, /* HardFault */
    fault_handler, /* MemManage */
    fault_handler, /* BusFault */
    fault_handler, /* UsageFault */
    0, 0, 0, 0,
    fault_handler, /* SVCall */
    fault_handler, /* DebugMonitor */
    0,
    fault_handler, /* PendSV */
    fault_handler, /* SysTick */
};
