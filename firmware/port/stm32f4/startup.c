/* Reset handler and vector table of the STM32F405/407 (RM0090 table 61).
 * The reset handler first looks for a bootloader request left in RAM by
 * hal_system_enter_bootloader(): when present it jumps to the ROM bootloader with the chip in
 * its reset state. Otherwise it enables the FPU, sets up .data/.bss and runs the port. */
#include <stdint.h>

#include "port/stm32f4/board.h"
#include "port/stm32f4/regs.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;

/* Survives a software reset (not initialised by the startup code). */
__attribute__((section(".noinit"))) volatile uint32_t board_boot_request;
__attribute__((section(".noinit"))) volatile uint32_t board_reset_flags;

void Reset_Handler(void);
void Default_Handler(void);
void HardFault_Handler(void);

__attribute__((noreturn)) static void jump_to_system_memory(void) {
    /* Map system memory at 0 as the ROM expects, then take its stack pointer and entry. */
    RCC_APB2ENR |= RCC_APB2ENR_SYSCFGEN;
    (void)RCC_APB2ENR;
    SYSCFG_MEMRMP = SYSCFG_MEMRMP_SYSTEM_FLASH;
    uint32_t sp = REG32(SYSTEM_MEMORY_BASE);
    uint32_t entry = REG32(SYSTEM_MEMORY_BASE + 4u);
    __asm__ volatile("msr msp, %0\n\tbx %1" ::"r"(sp), "r"(entry) : "memory");
    __builtin_unreachable();
}

void Reset_Handler(void) {
    /* The reset flags are read (and cleared) once, before anything can reset again. */
    board_reset_flags = RCC_CSR;
    RCC_CSR |= RCC_CSR_RMVF;
    if (board_boot_request == BOARD_BOOT_REQUEST_MAGIC) {
        board_boot_request = 0;
        if (BOARD_HAS_ROM_BOOTLOADER)
            jump_to_system_memory();
    }
    board_boot_request = 0;
    SCB_CPACR |= 0xFu << 20; /* CP10, CP11: full access to the FPU */
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;)
        *dst++ = *src++;
    for (uint32_t *dst = &_sbss; dst < &_ebss;)
        *dst++ = 0;
    board_main();
}

/* A fault is a firmware bug: outputs go idle at once, then the controller restarts. */
void HardFault_Handler(void) {
    board_fault();
}

void Default_Handler(void) {
    board_fault();
}

#define WEAK_ALIAS __attribute__((weak, alias("Default_Handler")))
void NMI_Handler(void) WEAK_ALIAS;
void MemManage_Handler(void) WEAK_ALIAS;
void BusFault_Handler(void) WEAK_ALIAS;
void UsageFault_Handler(void) WEAK_ALIAS;
void SVC_Handler(void) WEAK_ALIAS;
void DebugMon_Handler(void) WEAK_ALIAS;
void PendSV_Handler(void) WEAK_ALIAS;
void SysTick_Handler(void) WEAK_ALIAS;
void TIM2_IRQHandler(void) WEAK_ALIAS;
void TIM3_IRQHandler(void) WEAK_ALIAS;
void USART1_IRQHandler(void) WEAK_ALIAS;
void TIM5_IRQHandler(void) WEAK_ALIAS;
void OTG_FS_IRQHandler(void) WEAK_ALIAS;

typedef void (*vector_t)(void);

/* Every slot defaults to Default_Handler; the used ones are named after it. */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Woverride-init"
__attribute__((section(".isr_vector"), used)) const vector_t board_vectors[16 + IRQ_COUNT] = {
    [2 ... 16 + IRQ_COUNT - 1] = Default_Handler,
    [0] = (vector_t)(uintptr_t)&_estack,
    [1] = Reset_Handler,
    [2] = NMI_Handler,
    [3] = HardFault_Handler,
    [4] = MemManage_Handler,
    [5] = BusFault_Handler,
    [6] = UsageFault_Handler,
    [11] = SVC_Handler,
    [12] = DebugMon_Handler,
    [14] = PendSV_Handler,
    [15] = SysTick_Handler,
    [16 + IRQ_TIM2] = TIM2_IRQHandler,
    [16 + IRQ_TIM3] = TIM3_IRQHandler,
    [16 + IRQ_USART1] = USART1_IRQHandler,
    [16 + IRQ_TIM5] = TIM5_IRQHandler,
    [16 + IRQ_OTG_FS] = OTG_FS_IRQHandler,
};
#pragma GCC diagnostic pop
