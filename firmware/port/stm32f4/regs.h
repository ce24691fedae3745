/* STM32F405/407 register map used by the board port: addresses, offsets and bit positions taken
 * from the reference manual (RM0090) and the Cortex-M4 architecture. Only what the port touches.
 * Every access goes through the REG32 / REG8 accessors so the port has one place for volatile
 * access (and host tests can replace it with a fake register file). */
#ifndef FRINGE_STM32F4_REGS_H
#define FRINGE_STM32F4_REGS_H

#include <stdint.h>

#ifdef FRINGE_REGS_FAKE
/* Host unit tests of the port: every register access goes to a fake register file. */
volatile uint32_t *fake_reg32(uint32_t addr);
volatile uint8_t *fake_reg8(uint32_t addr);
#define REG32(addr) (*fake_reg32((uint32_t)(addr)))
#define REG8(addr) (*fake_reg8((uint32_t)(addr)))
#else
#define REG32(addr) (*(volatile uint32_t *)(uintptr_t)(addr))
#define REG8(addr) (*(volatile uint8_t *)(uintptr_t)(addr))
#endif

/* ---- Memory map ---------------------------------------------------------------------------- */
#define FLASH_MEM_BASE 0x08000000u
#define SYSTEM_MEMORY_BASE 0x1FFF0000u /* ROM bootloader (USB DFU, USART) */
#define UID_BASE 0x1FFF7A10u           /* 96-bit unique device id */
#define FLASH_SIZE_KB_ADDR 0x1FFF7A22u /* 16-bit flash size in KiB */
#define SRAM_BASE 0x20000000u

#define TIM2_BASE 0x40000000u
#define TIM3_BASE 0x40000400u
#define TIM4_BASE 0x40000800u
#define TIM5_BASE 0x40000C00u
#define IWDG_BASE 0x40003000u
#define USART2_BASE 0x40004400u
#define PWR_BASE 0x40007000u
#define USART1_BASE 0x40011000u
#define GPIOA_BASE 0x40020000u
#define GPIOB_BASE 0x40020400u
#define GPIOC_BASE 0x40020800u
#define GPIO_PORT_STRIDE 0x400u
#define RCC_BASE 0x40023800u
#define FLASH_IF_BASE 0x40023C00u
#define OTG_FS_BASE 0x50000000u

/* ---- RCC ----------------------------------------------------------------------------------- */
#define RCC_CR REG32(RCC_BASE + 0x00u)
#define RCC_PLLCFGR REG32(RCC_BASE + 0x04u)
#define RCC_CFGR REG32(RCC_BASE + 0x08u)
#define RCC_CIR REG32(RCC_BASE + 0x0Cu)
#define RCC_AHB1ENR REG32(RCC_BASE + 0x30u)
#define RCC_AHB2ENR REG32(RCC_BASE + 0x34u)
#define RCC_APB1ENR REG32(RCC_BASE + 0x40u)
#define RCC_APB2ENR REG32(RCC_BASE + 0x44u)
#define RCC_CSR REG32(RCC_BASE + 0x74u)

#define RCC_CR_HSION (1u << 0)
#define RCC_CR_HSIRDY (1u << 1)
#define RCC_CR_HSEON (1u << 16)
#define RCC_CR_HSERDY (1u << 17)
#define RCC_CR_HSEBYP (1u << 18)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)

#define RCC_PLLCFGR_PLLM_SHIFT 0u  /* [5:0]  input divider, 2..63 */
#define RCC_PLLCFGR_PLLN_SHIFT 6u  /* [14:6] VCO multiplier, 50..432 */
#define RCC_PLLCFGR_PLLP_SHIFT 16u /* [17:16] 0 = /2, 1 = /4, 2 = /6, 3 = /8 */
#define RCC_PLLCFGR_PLLSRC_HSE (1u << 22)
#define RCC_PLLCFGR_PLLQ_SHIFT 24u /* [27:24] USB/SDIO divider, 2..15 */

#define RCC_CFGR_SW_MASK 0x3u
#define RCC_CFGR_SW_HSI 0x0u
#define RCC_CFGR_SW_HSE 0x1u
#define RCC_CFGR_SW_PLL 0x2u
#define RCC_CFGR_SWS_SHIFT 2u
#define RCC_CFGR_HPRE_SHIFT 4u   /* [7:4]   AHB prescaler, 0 = /1 */
#define RCC_CFGR_PPRE1_SHIFT 10u /* [12:10] APB1 prescaler, 5 = /4 */
#define RCC_CFGR_PPRE2_SHIFT 13u /* [15:13] APB2 prescaler, 4 = /2 */
#define RCC_CFGR_PPRE_DIV2 0x4u
#define RCC_CFGR_PPRE_DIV4 0x5u

#define RCC_AHB1ENR_GPIOAEN (1u << 0)
#define RCC_AHB1ENR_GPIOBEN (1u << 1)
#define RCC_AHB1ENR_GPIOCEN (1u << 2)
#define RCC_AHB2ENR_OTGFSEN (1u << 7)
#define RCC_APB1ENR_TIM2EN (1u << 0)
#define RCC_APB1ENR_TIM3EN (1u << 1)
#define RCC_APB1ENR_TIM5EN (1u << 3)
#define RCC_APB1ENR_PWREN (1u << 28)
#define RCC_APB2ENR_USART1EN (1u << 4)
#define RCC_APB2ENR_SYSCFGEN (1u << 14)

#define RCC_CSR_LSION (1u << 0)
#define RCC_CSR_LSIRDY (1u << 1)
#define RCC_CSR_RMVF (1u << 24)
#define RCC_CSR_BORRSTF (1u << 25)
#define RCC_CSR_PINRSTF (1u << 26)
#define RCC_CSR_PORRSTF (1u << 27)
#define RCC_CSR_SFTRSTF (1u << 28)
#define RCC_CSR_IWDGRSTF (1u << 29)
#define RCC_CSR_WWDGRSTF (1u << 30)

/* ---- PWR / FLASH interface ----------------------------------------------------------------- */
#define PWR_CR REG32(PWR_BASE + 0x00u)
#define PWR_CR_VOS (1u << 14) /* regulator scale 1: needed above 144 MHz */

#define FLASH_ACR REG32(FLASH_IF_BASE + 0x00u)
#define FLASH_ACR_LATENCY_MASK 0x7u
#define FLASH_ACR_PRFTEN (1u << 8)
#define FLASH_ACR_ICEN (1u << 9)
#define FLASH_ACR_DCEN (1u << 10)
#define FLASH_ACR_ICRST (1u << 11) /* write only while ICEN = 0 */
#define FLASH_ACR_DCRST (1u << 12) /* write only while DCEN = 0 */

/* ---- GPIO ---------------------------------------------------------------------------------- */
#define GPIO_MODER(base) REG32((base) + 0x00u)
#define GPIO_OTYPER(base) REG32((base) + 0x04u)
#define GPIO_OSPEEDR(base) REG32((base) + 0x08u)
#define GPIO_PUPDR(base) REG32((base) + 0x0Cu)
#define GPIO_IDR(base) REG32((base) + 0x10u)
#define GPIO_ODR(base) REG32((base) + 0x14u)
#define GPIO_BSRR(base) REG32((base) + 0x18u)
#define GPIO_AFRL(base) REG32((base) + 0x20u)
#define GPIO_AFRH(base) REG32((base) + 0x24u)

#define GPIO_MODE_INPUT 0x0u
#define GPIO_MODE_OUTPUT 0x1u
#define GPIO_MODE_AF 0x2u
#define GPIO_MODE_ANALOG 0x3u
#define GPIO_PULL_NONE 0x0u
#define GPIO_PULL_UP 0x1u
#define GPIO_PULL_DOWN 0x2u
#define GPIO_SPEED_HIGH 0x2u

/* ---- General-purpose timers (TIM2..TIM5) --------------------------------------------------- */
#define TIM_CR1(base) REG32((base) + 0x00u)
#define TIM_CR2(base) REG32((base) + 0x04u)
#define TIM_SMCR(base) REG32((base) + 0x08u)
#define TIM_DIER(base) REG32((base) + 0x0Cu)
#define TIM_SR(base) REG32((base) + 0x10u)
#define TIM_EGR(base) REG32((base) + 0x14u)
#define TIM_CCMR1(base) REG32((base) + 0x18u)
#define TIM_CCMR2(base) REG32((base) + 0x1Cu)
#define TIM_CCER(base) REG32((base) + 0x20u)
#define TIM_CNT(base) REG32((base) + 0x24u)
#define TIM_PSC(base) REG32((base) + 0x28u)
#define TIM_ARR(base) REG32((base) + 0x2Cu)
#define TIM_CCR1(base) REG32((base) + 0x34u)
#define TIM_CCR2(base) REG32((base) + 0x38u)
#define TIM_CCR3(base) REG32((base) + 0x3Cu)
#define TIM_CCR4(base) REG32((base) + 0x40u)
#define TIM_CCR(base, ch) REG32((base) + 0x34u + 4u * ((ch)-1u)) /* channel 1..4 */

#define TIM_CR1_CEN (1u << 0)
#define TIM_CR1_UDIS (1u << 1)
#define TIM_CR1_URS (1u << 2)
#define TIM_CR1_OPM (1u << 3)
#define TIM_CR1_ARPE (1u << 7)
#define TIM_DIER_UIE (1u << 0)
#define TIM_DIER_CCIE(ch) (1u << (ch)) /* channel 1..4 */
#define TIM_SR_UIF (1u << 0)
#define TIM_SR_CCIF(ch) (1u << (ch))        /* compare match / capture, channel 1..4 */
#define TIM_SR_CCOF(ch) (1u << ((ch) + 8u)) /* capture overrun, channel 1..4 */
#define TIM_EGR_UG (1u << 0)
#define TIM_EGR_CCG(ch) (1u << (ch)) /* software compare / capture event, channel 1..4 */
/* CCMR1 channel 1 in [7:0], channel 2 in [15:8]; same layout for CCMR2 (channels 3, 4). */
#define TIM_CCMR_CH_SHIFT(ch) (((ch)-1u) % 2u * 8u) /* the channel's byte in its CCMR */
#define TIM_CCMR_CCS_OUTPUT 0x0u
#define TIM_CCMR_CCS_TI_SAME 0x1u /* input capture from the channel's own pin */
#define TIM_CCMR_OCM_SHIFT 4u
#define TIM_CCMR_OCM_MASK 0x7u
#define TIM_CCMR_OCM_FROZEN 0x0u
#define TIM_CCMR_OCM_SET_ACTIVE 0x1u   /* on match */
#define TIM_CCMR_OCM_SET_INACTIVE 0x2u /* on match */
#define TIM_CCMR_OCM_FORCE_INACTIVE 0x4u
#define TIM_CCMR_OCM_FORCE_ACTIVE 0x5u
#define TIM_CCMR_OCM_PWM1 0x6u
#define TIM_CCMR_OCM_PWM2 0x7u
#define TIM_CCMR_ICF_SHIFT 4u
#define TIM_CCMR_ICF_CK_INT_N8 0x3u /* input filter: 8 samples at f_CK_INT */
/* CCER: 4 bits per channel: CCxE (enable), CCxP (polarity), -, CCxNP. */
#define TIM_CCER_CCE(ch) (1u << (4u * ((ch)-1u)))
#define TIM_CCER_CCP(ch) (1u << (4u * ((ch)-1u) + 1u))
#define TIM_CCER_CCNP(ch) (1u << (4u * ((ch)-1u) + 3u))

/* ---- USART --------------------------------------------------------------------------------- */
#define USART_SR(base) REG32((base) + 0x00u)
#define USART_DR(base) REG32((base) + 0x04u)
#define USART_BRR(base) REG32((base) + 0x08u)
#define USART_CR1(base) REG32((base) + 0x0Cu)
#define USART_CR2(base) REG32((base) + 0x10u)
#define USART_CR3(base) REG32((base) + 0x14u)
#define USART_SR_PE (1u << 0)
#define USART_SR_FE (1u << 1)
#define USART_SR_NF (1u << 2)
#define USART_SR_ORE (1u << 3)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TC (1u << 6)
#define USART_SR_TXE (1u << 7)
#define USART_CR1_RE (1u << 2)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TXEIE (1u << 7)
#define USART_CR1_UE (1u << 13)

/* ---- Flash interface: programming and erase ---------------------------------------------- */
#define FLASH_KEYR REG32(FLASH_IF_BASE + 0x04u)
#define FLASH_SR REG32(FLASH_IF_BASE + 0x0Cu)
#define FLASH_CR REG32(FLASH_IF_BASE + 0x10u)
#define FLASH_KEY1 0x45670123u
#define FLASH_KEY2 0xCDEF89ABu
#define FLASH_SR_BSY (1u << 16)
#define FLASH_SR_ERRORS 0xF2u /* PGSERR PGPERR PGAERR WRPERR OPERR */
#define FLASH_CR_PG (1u << 0)
#define FLASH_CR_SER (1u << 1)
#define FLASH_CR_SNB_SHIFT 3u
#define FLASH_CR_PSIZE_X32 (2u << 8)
#define FLASH_CR_STRT (1u << 16)
#define FLASH_CR_LOCK (1u << 31)

/* ---- SYSCFG -------------------------------------------------------------------------------- */
#define SYSCFG_BASE 0x40013800u
#define SYSCFG_MEMRMP REG32(SYSCFG_BASE + 0x00u)
#define SYSCFG_MEMRMP_SYSTEM_FLASH 0x1u /* MEM_MODE: system memory (the ROM) at 0 */

/* ---- IWDG ---------------------------------------------------------------------------------- */
#define IWDG_KR REG32(IWDG_BASE + 0x00u)
#define IWDG_PR REG32(IWDG_BASE + 0x04u)
#define IWDG_RLR REG32(IWDG_BASE + 0x08u)
#define IWDG_SR REG32(IWDG_BASE + 0x0Cu)
#define IWDG_KEY_RELOAD 0xAAAAu
#define IWDG_KEY_ACCESS 0x5555u
#define IWDG_KEY_START 0xCCCCu
#define IWDG_SR_PVU (1u << 0)
#define IWDG_SR_RVU (1u << 1)

/* ---- Cortex-M4 system ---------------------------------------------------------------------- */
#define SYST_CSR REG32(0xE000E010u)
#define SYST_RVR REG32(0xE000E014u)
#define SYST_CVR REG32(0xE000E018u)
#define SYST_CSR_ENABLE (1u << 0)
#define SYST_CSR_TICKINT (1u << 1)
#define SYST_CSR_CLKSOURCE (1u << 2) /* 1 = processor clock */
#define NVIC_ISER(n) REG32(0xE000E100u + 4u * (n))
#define NVIC_ICER(n) REG32(0xE000E180u + 4u * (n))
#define NVIC_ICPR(n) REG32(0xE000E280u + 4u * (n))
#define NVIC_IPR_BYTE(irq) REG8(0xE000E400u + (irq))
#define SCB_VTOR REG32(0xE000ED08u)
#define SCB_AIRCR REG32(0xE000ED0Cu)
#define SCB_AIRCR_VECTKEY (0x05FAu << 16)
#define SCB_AIRCR_SYSRESETREQ (1u << 2)
#define SCB_CPACR REG32(0xE000ED88u)

/* Interrupt numbers (position in the vector table after the 16 system entries). */
#define IRQ_TIM2 28u
#define IRQ_TIM3 29u
#define IRQ_USART1 37u
#define IRQ_TIM5 50u
#define IRQ_OTG_FS 67u
#define IRQ_COUNT 82u

#endif
