/* Critical sections, watchdog (IWDG), reset cause, reset and ROM bootloader entry, board identity
 * (hal_critical.h, hal_watchdog.h, hal_system.h). */
#include <string.h>

#include "fringe/image_header.h"
#include "fringe/proto.h"
#include "hal/hal.h"
#include "port/stm32f4/board.h"
#include "port/stm32f4/regs.h"

#define SOFT_RESET_MAGIC 0x50F7BE5Eu
/* Fastest LSI of the datasheet (47 kHz): timeouts computed with it are never shorter. */
#define LSI_MAX_HZ 47000u
#define IWDG_WAIT_LOOPS 100000u

__attribute__((section(".noinit"))) static volatile uint32_t soft_reset_marker;
static hal_reset_cause_t reset_cause;

extern const fw_image_header_t board_image_header;

hal_irq_state_t hal_critical_enter(void) {
    uint32_t primask;
    __asm__ volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask)::"memory");
    return primask;
}

void hal_critical_exit(hal_irq_state_t state) {
    __asm__ volatile("msr primask, %0" ::"r"(state) : "memory");
}

void system_read_reset_cause(void) {
    uint32_t f = board_reset_flags;
    if (f & (RCC_CSR_IWDGRSTF | RCC_CSR_WWDGRSTF))
        reset_cause = HAL_RESET_WATCHDOG;
    else if ((f & RCC_CSR_SFTRSTF) || soft_reset_marker == SOFT_RESET_MAGIC)
        reset_cause = HAL_RESET_SOFTWARE;
    else if (f & (RCC_CSR_PORRSTF | RCC_CSR_BORRSTF))
        reset_cause = HAL_RESET_POWER_ON;
    else if (f & RCC_CSR_PINRSTF)
        reset_cause = HAL_RESET_PIN;
    else
        reset_cause = HAL_RESET_POWER_ON;
    soft_reset_marker = 0;
}

hal_reset_cause_t hal_system_reset_cause(void) {
    return reset_cause;
}

void hal_watchdog_start(uint32_t timeout_ms) {
    uint32_t pr = 0, reload = 0;
    for (pr = 0; pr <= 6u; pr++) {
        uint64_t ticks = ((uint64_t)timeout_ms * LSI_MAX_HZ + (4000ull << pr) - 1u) /
                         (4000ull << pr); /* ceil(ms * f / (4 << pr) / 1000) */
        if (ticks <= 4096u) {
            reload = ticks == 0 ? 0u : (uint32_t)ticks - 1u;
            break;
        }
    }
    if (pr > 6u) {
        pr = 6u;
        reload = 0xFFFu; /* longest the hardware offers (about 22 s) */
    }
    IWDG_KR = IWDG_KEY_START;
    IWDG_KR = IWDG_KEY_ACCESS;
    IWDG_PR = pr;
    IWDG_RLR = reload;
    for (uint32_t n = 0; n < IWDG_WAIT_LOOPS && (IWDG_SR & (IWDG_SR_PVU | IWDG_SR_RVU)); n++) {
    }
    IWDG_KR = IWDG_KEY_RELOAD;
}

void hal_watchdog_kick(void) {
    IWDG_KR = IWDG_KEY_RELOAD;
}

static void flush_links(void) {
    usart_flush();
#if BOARD_HAS_USB
    usb_port_flush();
#endif
}

__attribute__((noreturn)) static void reset_now(void) {
    __asm__ volatile("dsb" ::: "memory");
    SCB_AIRCR = SCB_AIRCR_VECTKEY | SCB_AIRCR_SYSRESETREQ;
    __asm__ volatile("dsb" ::: "memory");
    for (;;) {
    }
}

void hal_system_reset(void) {
    flush_links();
    hal_critical_enter();
    hal_gpio_all_idle();
    soft_reset_marker = SOFT_RESET_MAGIC;
    reset_now();
}

void hal_system_enter_bootloader(void) {
    flush_links();
    hal_critical_enter();
    hal_gpio_all_idle();
    soft_reset_marker = SOFT_RESET_MAGIC;
    /* The reset handler sees the request and jumps to the ROM with the chip freshly reset.
     * Without a ROM bootloader (QEMU) this is a plain reset. */
    board_boot_request = BOARD_BOOT_REQUEST_MAGIC;
    reset_now();
}

void board_uid(uint32_t out[3]) {
#ifdef FRINGE_BOARD_QEMU
    /* QEMU maps no system memory: a fixed id marks the emulator. */
    out[0] = 0x51454D55u; /* "QEMU" */
    out[1] = 0;
    out[2] = 1;
#else
    for (unsigned k = 0; k < 3; k++)
        out[k] = REG32(UID_BASE + 4u * k);
#endif
}

void hal_system_info(hal_board_info_t *info) {
    memset(info, 0, sizeof(*info));
    strncpy(info->board, BOARD_NAME, sizeof(info->board) - 1u);
    info->capabilities = PROTO_CAP_UART;
#if BOARD_HAS_USB
    info->capabilities |= PROTO_CAP_USB;
#endif
#if BOARD_HAS_ROM_BOOTLOADER
    info->capabilities |= PROTO_CAP_BOOTLOADER;
#endif
#ifdef FRINGE_BOARD_QEMU
    info->capabilities |= PROTO_CAP_EMULATED;
#endif
    if (!board_clock.hse_ok)
        info->capabilities |= PROTO_CAP_CLOCK_FALLBACK;
    uint32_t uid[3];
    board_uid(uid);
    for (unsigned k = 0; k < 12; k++)
        info->uid[k] = (uint8_t)(uid[k / 4u] >> (8u * (k % 4u)));
    info->build_id = FRINGE_BUILD_ID;
}

/* Outputs idle at once, then a restart (reported as a software reset). */
void board_fault(void) {
    hal_critical_enter();
    hal_gpio_all_idle();
    soft_reset_marker = SOFT_RESET_MAGIC;
    reset_now();
}
