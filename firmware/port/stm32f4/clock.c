/* System clock: 8 MHz HSE -> PLL (M 8, N 336, P 2, Q 7) -> 168 MHz SYSCLK, 48 MHz for USB,
 * AHB 168 MHz, APB1 42 MHz (timers 84 MHz), APB2 84 MHz. Every ready flag is awaited with a
 * bounded loop; when the crystal or the PLL does not come up the chip stays on (or returns to)
 * the internal 16 MHz HSI and the caller reports the fallback. The same code runs under QEMU,
 * where the RCC reads as zero: every wait times out and the HSI path is taken. */
#include "port/stm32f4/board.h"
#include "port/stm32f4/regs.h"

/* Loop bounds: one iteration is a few cycles at 16 MHz, so 100000 is several milliseconds,
 * well above the HSE start-up (2 ms) and PLL lock (0.1 ms) times of the datasheet. */
#define WAIT_LOOPS 100000u
#define HSI_HZ 16000000u
#define HSE_HZ 8000000u

board_clock_t board_clock;

static bool wait_set(volatile uint32_t *reg, uint32_t mask, uint32_t want) {
    for (uint32_t n = 0; n < WAIT_LOOPS; n++) {
        if ((*reg & mask) == want)
            return true;
    }
    return false;
}

static void run_on_hsi(board_clock_t *out) {
    RCC_CFGR = (RCC_CFGR & ~RCC_CFGR_SW_MASK) | RCC_CFGR_SW_HSI;
    (void)wait_set(&RCC_CFGR, 0x3u << RCC_CFGR_SWS_SHIFT, RCC_CFGR_SW_HSI << RCC_CFGR_SWS_SHIFT);
    /* All buses at 16 MHz; flash needs no wait state. */
    RCC_CFGR &= ~((0xFu << RCC_CFGR_HPRE_SHIFT) | (0x7u << RCC_CFGR_PPRE1_SHIFT) |
                  (0x7u << RCC_CFGR_PPRE2_SHIFT));
    RCC_CR &= ~(RCC_CR_PLLON | RCC_CR_HSEON);
    out->sysclk_hz = HSI_HZ;
    out->apb1_timer_hz = HSI_HZ;
    out->apb2_hz = HSI_HZ;
}

void clock_init(board_clock_t *out) {
    out->hse_ok = false;
    out->pll_ok = false;
    RCC_CR |= RCC_CR_HSION;
    (void)wait_set(&RCC_CR, RCC_CR_HSIRDY, RCC_CR_HSIRDY);

    RCC_CR |= RCC_CR_HSEON;
    out->hse_ok = wait_set(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY);
    if (!out->hse_ok) {
        run_on_hsi(out);
        return;
    }
    /* Regulator scale 1 and 5 flash wait states before raising the clock (RM0090 3.5.1). */
    RCC_APB1ENR |= RCC_APB1ENR_PWREN;
    (void)RCC_APB1ENR;
    PWR_CR |= PWR_CR_VOS;
    FLASH_ACR = FLASH_ACR_PRFTEN | FLASH_ACR_ICEN | FLASH_ACR_DCEN | 5u;
    if ((FLASH_ACR & FLASH_ACR_LATENCY_MASK) != 5u) {
        run_on_hsi(out);
        out->hse_ok = false;
        return;
    }
    RCC_CR &= ~RCC_CR_PLLON;
    RCC_PLLCFGR = (8u << RCC_PLLCFGR_PLLM_SHIFT) | (336u << RCC_PLLCFGR_PLLN_SHIFT) |
                  (0u << RCC_PLLCFGR_PLLP_SHIFT) | RCC_PLLCFGR_PLLSRC_HSE |
                  (7u << RCC_PLLCFGR_PLLQ_SHIFT);
    RCC_CR |= RCC_CR_PLLON;
    out->pll_ok = wait_set(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY);
    if (!out->pll_ok) {
        run_on_hsi(out);
        out->hse_ok = false;
        return;
    }
    RCC_CFGR = (0u << RCC_CFGR_HPRE_SHIFT) | (RCC_CFGR_PPRE_DIV4 << RCC_CFGR_PPRE1_SHIFT) |
               (RCC_CFGR_PPRE_DIV2 << RCC_CFGR_PPRE2_SHIFT) | RCC_CFGR_SW_PLL;
    if (!wait_set(&RCC_CFGR, 0x3u << RCC_CFGR_SWS_SHIFT, RCC_CFGR_SW_PLL << RCC_CFGR_SWS_SHIFT)) {
        run_on_hsi(out);
        out->hse_ok = false;
        out->pll_ok = false;
        return;
    }
    (void)HSE_HZ;
    out->sysclk_hz = 168000000u;
    out->apb1_timer_hz = 84000000u; /* APB1 42 MHz, timers x2 */
    out->apb2_hz = 84000000u;
}
