/* USART1 transport on PB6 (TX) / PB7 (RX), 8N1 (the fallback link when USB is not used).
 * Reception: RXNE interrupt -> transport. Transmission: a ring drained by the TXE interrupt and,
 * where the interrupt does not exist (QEMU's model), by usart_poll() from the main loop. */
#include "core/ring.h"
#include "hal/hal.h"
#include "port/stm32f4/board.h"
#include "port/stm32f4/pins.h"
#include "port/stm32f4/regs.h"

#define TX_RING 1024u

_Static_assert(RING_POW2(TX_RING), "transmit ring size");
static uint8_t tx_buf[TX_RING];
static ring_t tx; /* producer: usart_write(); consumer: tx_pump(), both with interrupts masked */
static volatile bool tx_refused;
volatile uint32_t usart_rx_errors;

static void pin_af(unsigned pin) {
    uint32_t b = BOARD_USART_PORT;
    GPIO_MODER(b) = (GPIO_MODER(b) & ~(0x3u << (2u * pin))) | (GPIO_MODE_AF << (2u * pin));
    GPIO_PUPDR(b) = (GPIO_PUPDR(b) & ~(0x3u << (2u * pin))) | (GPIO_PULL_UP << (2u * pin));
    GPIO_AFRL(b) = (GPIO_AFRL(b) & ~(0xFu << (4u * pin))) | (BOARD_USART_AF << (4u * pin));
}

void usart_init(uint32_t pclk_hz, uint32_t baud) {
    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOBEN;
    RCC_APB2ENR |= RCC_APB2ENR_USART1EN;
    (void)RCC_APB2ENR;
    pin_af(BOARD_USART_TX_PIN);
    pin_af(BOARD_USART_RX_PIN);
    USART_CR1(USART1_BASE) = 0;
    /* Oversampling by 16: BRR = f_pclk / baud, mantissa and fraction in one rounded value. */
    USART_BRR(USART1_BASE) = (pclk_hz + baud / 2u) / baud;
    USART_CR2(USART1_BASE) = 0;
    USART_CR3(USART1_BASE) = 0;
    ring_init(&tx, tx_buf, TX_RING, 1);
    USART_CR1(USART1_BASE) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_IPR_BYTE(IRQ_USART1) = BOARD_IRQ_PRIORITY;
    NVIC_ISER(IRQ_USART1 / 32u) = 1u << (IRQ_USART1 % 32u);
}

/* Moves bytes from the ring to the data register while it is empty. Interrupts masked. */
static void tx_pump(void) {
    const uint8_t *at;
    /* The ring first: an empty ring costs no register read (under QEMU each read takes the
     * emulator's global lock, which the USART's input needs too). */
    while (ring_peek(&tx, &at) > 0 && (USART_SR(USART1_BASE) & USART_SR_TXE)) {
        USART_DR(USART1_BASE) = *at;
        ring_skip(&tx, 1);
    }
    if (ring_empty(&tx))
        USART_CR1(USART1_BASE) &= ~USART_CR1_TXEIE;
    else
        USART_CR1(USART1_BASE) |= USART_CR1_TXEIE;
    if (tx_refused && ring_used(&tx) < TX_RING / 2u) {
        tx_refused = false;
        transport_on_tx_ready(BOARD_LINK_USART);
    }
}

size_t usart_write(const uint8_t *data, size_t len) {
    hal_irq_state_t s = hal_critical_enter();
    size_t n = ring_put(&tx, data, len < TX_RING ? (uint32_t)len : TX_RING);
    if (n < len)
        tx_refused = true;
    tx_pump();
    hal_critical_exit(s);
    return n;
}

void usart_poll(void) {
    hal_irq_state_t s = hal_critical_enter();
    tx_pump();
    hal_critical_exit(s);
}

void usart_flush(void) {
    const uint8_t *at;
    for (uint32_t guard = 0; !ring_empty(&tx) && guard < 2000000u; guard++) {
        if ((USART_SR(USART1_BASE) & USART_SR_TXE) && ring_peek(&tx, &at) > 0) {
            USART_DR(USART1_BASE) = *at;
            ring_skip(&tx, 1);
        }
    }
    for (uint32_t guard = 0; guard < 200000u && !(USART_SR(USART1_BASE) & USART_SR_TC); guard++) {
    }
}

void USART1_IRQHandler(void);
void USART1_IRQHandler(void) {
    uint32_t sr = USART_SR(USART1_BASE);
    if (sr & (USART_SR_RXNE | USART_SR_ORE | USART_SR_FE | USART_SR_NF | USART_SR_PE)) {
        uint8_t b = (uint8_t)USART_DR(USART1_BASE); /* SR then DR read clears the errors */
        if (sr & (USART_SR_ORE | USART_SR_FE | USART_SR_NF | USART_SR_PE))
            usart_rx_errors++;
        if (sr & USART_SR_RXNE)
            transport_on_rx(BOARD_LINK_USART, &b, 1);
    }
    if (USART_CR1(USART1_BASE) & USART_CR1_TXEIE)
        tx_pump();
}
