/*
 * STM32F405RG (1 MiB flash, 128 KiB SRAM, 64 KiB CCM) for the wheel-controller
 * image. Budgets: 128 KiB of flash, 24 KiB of static RAM (.stack + .data +
 * .bss + .noinit + .fault_stack, everything the image reserves in SRAM).
 *
 * Flash sectors 2 and 3 (0x08008000, 2 x 16 KiB) hold the two parameter slots
 * (hal_nv_*), so the image is split around them: sectors 0-1 (FLASH_LO,
 * 32 KiB) take the vector table, the HAL and the library code; sectors 4-5
 * (FLASH_HI, from 0x08010000, 64 + 128 KiB) take the control core, the
 * CANopen stack and the application.
 * The split is by input file because ld cannot spill sections between
 * regions reliably (--enable-non-contiguous-regions breaks on merged string
 * sections). The 128 KiB budget is for both parts together (it was 64 KiB
 * until CANopen came; the chip has 1 MiB).
 */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH_LO (rx)  : ORIGIN = 0x08000000, LENGTH = 32K  /* sectors 0-1 */
    NV_SLOTS (r)   : ORIGIN = 0x08008000, LENGTH = 32K  /* sectors 2-3, never linked */
    FLASH_HI (rx)  : ORIGIN = 0x08010000, LENGTH = 192K /* sectors 4-5 */
    RAM (rwx)      : ORIGIN = 0x20000000, LENGTH = 128K /* SRAM1 112 KiB + SRAM2 16 KiB */
    CCM (rw)       : ORIGIN = 0x10000000, LENGTH = 64K  /* core-coupled RAM, unused */
}

AGV_MAIN_STACK = DEFINED(AGV_MAIN_STACK) ? AGV_MAIN_STACK : 4096;
AGV_FAULT_STACK = 512;
AGV_RAM_BUDGET = 24K;
AGV_FLASH_BUDGET = 128K;

SECTIONS
{
    .isr_vector :
    {
        KEEP(*(.isr_vector))
    } > FLASH_LO

    /* The main stack sits at the bottom of SRAM: an overflow runs off the
     * start of RAM into unmapped space and faults at once instead of
     * silently overwriting data. */
    .stack (NOLOAD) :
    {
        . = ALIGN(8);
        __stack_bottom = .;
        . = . + AGV_MAIN_STACK;
        . = ALIGN(8);
        __stack_top = .;
    } > RAM

    /* Initialised data, with the flash routines that must run from RAM. */
    .data :
    {
        . = ALIGN(4);
        _sdata = .;
        *(.ramfunc .ramfunc.*)
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > FLASH_LO
    _sidata = LOADADDR(.data);

    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM

    /* Survives a reset (not zeroed): the fault record. */
    .noinit (NOLOAD) :
    {
        . = ALIGN(4);
        *(.noinit .noinit.*)
        . = ALIGN(4);
    } > RAM

    /* The fault handler's own stack (the main one may be what failed). */
    .fault_stack (NOLOAD) :
    {
        . = ALIGN(8);
        __fault_stack_bottom = .;
        . = . + AGV_FAULT_STACK;
        __fault_stack_top = .;
    } > RAM
    __static_ram_end = .;

    /* Sectors 0-1: HAL (with start-up) and library members. */
    .text :
    {
        . = ALIGN(4);
        *hal/stm32f405/*.o(.text .text.* .rodata .rodata.*)
        *libm.a:*(.text .text.* .rodata .rodata.*)
        *libc_nano.a:*(.text .text.* .rodata .rodata.*)
        *libgcc.a:*(.text .text.* .rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH_LO

    /* Sector 4: everything else (control core, application). */
    .text_hi :
    {
        . = ALIGN(4);
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH_HI

    .ARM.exidx :
    {
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    } > FLASH_LO

    /* Nothing runs constructors: there must be none. */
    .init_array :
    {
        KEEP(*(.init_array* .preinit_array* .fini_array*))
    } > FLASH_LO

    /DISCARD/ :
    {
        *(.ARM.extab* .gnu.linkonce.armextab.*)
    }
}

ASSERT(__stack_bottom == ORIGIN(RAM), "the main stack must start SRAM (overflow detection)")
ASSERT(__static_ram_end - ORIGIN(RAM) <= AGV_RAM_BUDGET,
       "static RAM (stack + data + bss + noinit + fault stack) exceeds 24 KiB")
ASSERT(SIZEOF(.isr_vector) + SIZEOF(.data) + SIZEOF(.text) + SIZEOF(.text_hi) +
       SIZEOF(.ARM.exidx) + SIZEOF(.init_array) <= AGV_FLASH_BUDGET,
       "flash image exceeds 128 KiB")
ASSERT(SIZEOF(.init_array) == 0, "constructors are not supported")
