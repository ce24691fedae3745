/* Board bring-up and main loop, and the image header the host checks before flashing. */
#include "core/core.h"
#include "fringe/image_header.h"
#include "hal/hal.h"
#include "port/stm32f4/board.h"
#include "port/stm32f4/regs.h"

#ifndef FRINGE_BUILD_STRING
#define FRINGE_BUILD_STRING "unversioned"
#endif

#ifdef FRINGE_BOARD_QEMU
#define IMAGE_TARGET FW_IMAGE_TARGET_QEMU
#else
#define IMAGE_TARGET FW_IMAGE_TARGET_STM32F4
#endif

/* Length and CRC are patched into the .bin after linking (fw_patch). */
__attribute__((section(".image_header"), used)) const fw_image_header_t board_image_header = {
    FW_IMAGE_MAGIC,
    FW_IMAGE_HEADER_VERSION,
    FW_IMAGE_HEADER_SIZE,
    (CORE_FW_MAJOR << 16) | (CORE_FW_MINOR << 8) | CORE_FW_PATCH,
    IMAGE_TARGET,
    FLASH_MEM_BASE,
    0,
    0,
    FRINGE_BUILD_STRING,
    0};

volatile uint32_t board_events_posted;

void SysTick_Handler(void);
void SysTick_Handler(void) {
    /* Only wakes the main loop, which then runs core_task() (and so kicks the watchdog). */
}

void board_main(void) {
    system_read_reset_cause();
    clock_init(&board_clock);
    timer_init(BOARD_TIMER_CLOCK_HZ(board_clock));
    gpio_init();
    usart_init(board_clock.apb2_hz, BOARD_USART_BAUD);
    nv_init();
#if BOARD_HAS_USB
    usb_port_init();
#endif
    SYST_RVR = board_clock.sysclk_hz / BOARD_SYSTICK_HZ - 1u;
    SYST_CVR = 0;
    SYST_CSR = SYST_CSR_ENABLE | SYST_CSR_TICKINT | SYST_CSR_CLKSOURCE;
    core_init();
    for (;;) {
        board_events_posted = 0;
        usart_poll();
        board_idle_poll();
        if (core_task())
            continue;
#if BOARD_CAN_SLEEP
        /* Sleep unless an interrupt posted work after core_task() looked (WFI wakes on a
         * pending interrupt even with PRIMASK set). */
        __asm__ volatile("cpsid i" ::: "memory");
        if (!board_events_posted)
            __asm__ volatile("wfi");
        __asm__ volatile("cpsie i" ::: "memory");
#endif
    }
}
