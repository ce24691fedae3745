/* OTG_FS device driver (RM0090 chapter 34, slave mode, internal full-speed PHY on PA11/PA12):
 * the register side of the USB core in firmware/usb/. Everything runs in the OTG_FS interrupt;
 * usb_port_write() (task context) masks interrupts around the core call.
 * FIFO RAM (320 words): RX 128 words, TX0 64 words, TX1 64 words. VBUS sensing is off (the
 * board is bus powered, so VBUS is present whenever the MCU runs). */
#include "core/core.h"
#include "hal/hal.h"
#include "port/stm32f4/board.h"
#include "port/stm32f4/pins.h"
#include "port/stm32f4/regs.h"
#include "usb/usbd.h"

#if BOARD_HAS_USB

#define OTG(off) REG32(OTG_FS_BASE + (off))
#define GAHBCFG OTG(0x008u)
#define GUSBCFG OTG(0x00Cu)
#define GRSTCTL OTG(0x010u)
#define GINTSTS OTG(0x014u)
#define GINTMSK OTG(0x018u)
#define GRXSTSP OTG(0x020u)
#define GRXFSIZ OTG(0x024u)
#define DIEPTXF0 OTG(0x028u)
#define GCCFG OTG(0x038u)
#define DIEPTXF(n) OTG(0x104u + 4u * ((n)-1u))
#define DCFG OTG(0x800u)
#define DCTL OTG(0x804u)
#define DIEPMSK OTG(0x810u)
#define DOEPMSK OTG(0x814u)
#define DAINT OTG(0x818u)
#define DAINTMSK OTG(0x81Cu)
#define DIEPCTL(n) OTG(0x900u + 0x20u * (n))
#define DIEPINT(n) OTG(0x908u + 0x20u * (n))
#define DIEPTSIZ(n) OTG(0x910u + 0x20u * (n))
#define DTXFSTS(n) OTG(0x918u + 0x20u * (n))
#define DOEPCTL(n) OTG(0xB00u + 0x20u * (n))
#define DOEPINT(n) OTG(0xB08u + 0x20u * (n))
#define DOEPTSIZ(n) OTG(0xB10u + 0x20u * (n))
#define PCGCCTL OTG(0xE00u)
#define FIFO(n) OTG(0x1000u * ((n) + 1u))

#define GAHBCFG_GINTMSK (1u << 0)
#define GUSBCFG_PHYSEL (1u << 6)
#define GUSBCFG_TRDT_SHIFT 10u
#define GUSBCFG_FDMOD (1u << 30)
#define GRSTCTL_CSRST (1u << 0)
#define GRSTCTL_RXFFLSH (1u << 4)
#define GRSTCTL_TXFFLSH (1u << 5)
#define GRSTCTL_TXFNUM_ALL (0x10u << 6)
#define GRSTCTL_AHBIDL (1u << 31)
#define GINT_RXFLVL (1u << 4)
#define GINT_USBSUSP (1u << 11)
#define GINT_USBRST (1u << 12)
#define GINT_ENUMDNE (1u << 13)
#define GINT_IEPINT (1u << 18)
#define GINT_OEPINT (1u << 19)
#define GINT_WKUPINT (1u << 31)
#define GCCFG_PWRDWN (1u << 16)
#define GCCFG_NOVBUSSENS (1u << 21)
#define DCFG_DSPD_FS 0x3u
#define DCFG_DAD_SHIFT 4u
#define DCTL_SDIS (1u << 1)
#define DCTL_CGINAK (1u << 8)
#define EPCTL_USBAEP (1u << 15)
#define EPCTL_EPTYP_SHIFT 18u
#define EPCTL_STALL (1u << 21)
#define EPCTL_TXFNUM_SHIFT 22u
#define EPCTL_CNAK (1u << 26)
#define EPCTL_SNAK (1u << 27)
#define EPCTL_SD0PID (1u << 28)
#define EPCTL_EPDIS (1u << 30)
#define EPCTL_EPENA (1u << 31)
#define EPINT_XFRC (1u << 0)
#define EPINT_STUP (1u << 3)
#define TSIZ_PKTCNT1 (1u << 19)
#define DOEPTSIZ0_STUPCNT3 (3u << 29)
#define RXSTS_OUT_DATA 0x2u
#define RXSTS_SETUP_DATA 0x6u

#define RX_FIFO_WORDS 128u
#define TX_FIFO_WORDS 64u
#define RESET_LOOPS 200000u

static usbd_device_t usb;
static uint8_t setup_pkt[8];
static uint8_t out_buf[2][USBD_BULK_SIZE];
static uint16_t out_len[2];
volatile uint32_t usb_fifo_timeouts;

static bool wait_clear(volatile uint32_t *reg, uint32_t mask) {
    for (uint32_t n = 0; n < RESET_LOOPS; n++)
        if (!(*reg & mask))
            return true;
    return false;
}

static void fifo_write(unsigned ep, const uint8_t *data, uint16_t len) {
    uint32_t words = (len + 3u) / 4u;
    for (uint32_t n = 0; n < RESET_LOOPS && (DTXFSTS(ep) & 0xFFFFu) < words; n++) {
    }
    if ((DTXFSTS(ep) & 0xFFFFu) < words) {
        usb_fifo_timeouts++;
        return;
    }
    for (uint32_t w = 0; w < words; w++) {
        uint32_t v = 0;
        for (unsigned b = 0; b < 4; b++) {
            uint32_t i = 4u * w + b;
            if (i < len)
                v |= (uint32_t)data[i] << (8u * b);
        }
        FIFO(ep) = v;
    }
}

static void fifo_read(uint8_t *dst, uint16_t len, uint16_t cap) {
    uint32_t words = (len + 3u) / 4u;
    for (uint32_t w = 0; w < words; w++) {
        uint32_t v = FIFO(0);
        for (unsigned b = 0; b < 4; b++) {
            uint32_t i = 4u * w + b;
            if (i < len && i < cap)
                dst[i] = (uint8_t)(v >> (8u * b));
        }
    }
}

/* ---- driver operations for the USB core ----------------------------------------------------- */

static void d_set_address(void *ctx, uint8_t address) {
    (void)ctx;
    DCFG = (DCFG & ~(0x7Fu << DCFG_DAD_SHIFT)) | ((uint32_t)address << DCFG_DAD_SHIFT);
}

static void d_ep_open(void *ctx, uint8_t ep, uint8_t type, uint16_t mps) {
    (void)ctx;
    unsigned n = ep & 0x7Fu;
    uint32_t common = mps | ((uint32_t)type << EPCTL_EPTYP_SHIFT) | EPCTL_SD0PID | EPCTL_USBAEP;
    if (ep & 0x80u) {
        DIEPCTL(n) = common | ((uint32_t)n << EPCTL_TXFNUM_SHIFT) | EPCTL_SNAK;
        DAINTMSK |= 1u << n;
    } else {
        DOEPCTL(n) = common | EPCTL_SNAK;
        DAINTMSK |= 1u << (16u + n);
    }
}

static void d_ep_close(void *ctx, uint8_t ep) {
    (void)ctx;
    unsigned n = ep & 0x7Fu;
    volatile uint32_t *ctl = (ep & 0x80u) ? &DIEPCTL(n) : &DOEPCTL(n);
    if (*ctl & EPCTL_EPENA)
        *ctl |= EPCTL_EPDIS | EPCTL_SNAK;
    *ctl &= ~EPCTL_USBAEP;
    DAINTMSK &= ~(1u << ((ep & 0x80u) ? n : 16u + n));
    if (ep & 0x80u) {
        GRSTCTL = GRSTCTL_TXFFLSH | (n << 6);
        (void)wait_clear(&GRSTCTL, GRSTCTL_TXFFLSH);
    }
}

static void d_ep_stall(void *ctx, uint8_t ep, bool stall) {
    (void)ctx;
    unsigned n = ep & 0x7Fu;
    volatile uint32_t *ctl = (ep & 0x80u) ? &DIEPCTL(n) : &DOEPCTL(n);
    if (stall) {
        if ((ep & 0x80u) && (*ctl & EPCTL_EPENA))
            *ctl |= EPCTL_EPDIS;
        *ctl |= EPCTL_STALL;
    } else {
        *ctl = (*ctl & ~EPCTL_STALL) | (n != 0 ? EPCTL_SD0PID : 0u);
    }
}

static void d_ep_write(void *ctx, uint8_t ep, const uint8_t *data, uint16_t len) {
    (void)ctx;
    unsigned n = ep & 0x7Fu;
    DIEPTSIZ(n) = TSIZ_PKTCNT1 | len;
    DIEPCTL(n) |= EPCTL_EPENA | EPCTL_CNAK;
    if (len > 0)
        fifo_write(n, data, len);
}

static void d_ep_arm_out(void *ctx, uint8_t ep, uint16_t max_len) {
    (void)ctx;
    unsigned n = ep & 0x7Fu;
    if (n == 0) {
        DOEPTSIZ(0) = DOEPTSIZ0_STUPCNT3 | TSIZ_PKTCNT1 | USBD_EP0_SIZE;
    } else {
        DOEPTSIZ(n) = TSIZ_PKTCNT1 | (max_len ? max_len : USBD_BULK_SIZE);
    }
    DOEPCTL(n) |= EPCTL_EPENA | EPCTL_CNAK;
}

static const usbd_driver_t otg_driver = {NULL,       d_set_address, d_ep_open,   d_ep_close,
                                         d_ep_stall, d_ep_write,    d_ep_arm_out};

/* ---- events from the core to the port ------------------------------------------------------- */

static void e_rx(void *ctx, const uint8_t *data, size_t len) {
    (void)ctx;
    transport_on_rx(BOARD_LINK_USB, data, len);
}
static void e_tx_ready(void *ctx) {
    (void)ctx;
    transport_on_tx_ready(BOARD_LINK_USB);
}
static void e_link(void *ctx, bool up) {
    (void)ctx;
    if (!up)
        transport_on_link_down(BOARD_LINK_USB);
}

/* ---- bring-up ----------------------------------------------------------------------------- */

static char serial[25];

void usb_port_init(void) {
    uint32_t uid[3];
    board_uid(uid);
    usbd_serial_from_uid(uid, serial);
    const usbd_config_t cfg = {
        FRINGE_USB_VID,
        FRINGE_USB_PID,
        (uint16_t)((CORE_FW_MAJOR << 8) | (CORE_FW_MINOR << 4) | (CORE_FW_PATCH & 0xFu)),
        "fringe",
        "fringe trigger controller",
        serial,
        "fringe trigger protocol"};
    const usbd_events_t ev = {NULL, e_rx, e_tx_ready, e_link};
    usbd_init(&usb, &otg_driver, &cfg, &ev);

    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOAEN;
    RCC_AHB2ENR |= RCC_AHB2ENR_OTGFSEN;
    (void)RCC_AHB2ENR;
    const unsigned usb_pins[2] = {BOARD_USB_DM_PIN, BOARD_USB_DP_PIN}; /* both >= 8: AFRH */
    for (unsigned k = 0; k < 2; k++) {
        const uint32_t b = BOARD_USB_PORT;
        const unsigned pin = usb_pins[k];
        GPIO_MODER(b) = (GPIO_MODER(b) & ~(0x3u << (2u * pin))) | (GPIO_MODE_AF << (2u * pin));
        GPIO_OSPEEDR(b) |= 0x3u << (2u * pin);
        GPIO_AFRH(b) =
            (GPIO_AFRH(b) & ~(0xFu << (4u * (pin - 8u)))) | (BOARD_USB_AF << (4u * (pin - 8u)));
    }
    GUSBCFG |= GUSBCFG_PHYSEL;
    for (uint32_t n = 0; n < RESET_LOOPS && !(GRSTCTL & GRSTCTL_AHBIDL); n++) {
    }
    GRSTCTL |= GRSTCTL_CSRST;
    (void)wait_clear(&GRSTCTL, GRSTCTL_CSRST);
    GUSBCFG = GUSBCFG_PHYSEL | GUSBCFG_FDMOD | (6u << GUSBCFG_TRDT_SHIFT);
    for (volatile uint32_t n = 0; n < 500000u; n++) { /* forced mode takes up to 25 ms */
    }
    GCCFG = GCCFG_PWRDWN | GCCFG_NOVBUSSENS;
    PCGCCTL = 0;
    DCFG = DCFG_DSPD_FS;
    GRXFSIZ = RX_FIFO_WORDS;
    DIEPTXF0 = (TX_FIFO_WORDS << 16) | RX_FIFO_WORDS;
    DIEPTXF(1) = (TX_FIFO_WORDS << 16) | (RX_FIFO_WORDS + TX_FIFO_WORDS);
    GRSTCTL = GRSTCTL_TXFFLSH | GRSTCTL_TXFNUM_ALL;
    (void)wait_clear(&GRSTCTL, GRSTCTL_TXFFLSH);
    GRSTCTL = GRSTCTL_RXFFLSH;
    (void)wait_clear(&GRSTCTL, GRSTCTL_RXFFLSH);
    DIEPMSK = 0;
    DOEPMSK = 0;
    DAINTMSK = 0;
    for (unsigned n = 0; n < 4; n++) {
        DIEPCTL(n) = (DIEPCTL(n) & EPCTL_EPENA) ? (EPCTL_EPDIS | EPCTL_SNAK) : 0u;
        DOEPCTL(n) = (DOEPCTL(n) & EPCTL_EPENA) ? (EPCTL_EPDIS | EPCTL_SNAK) : 0u;
        DIEPTSIZ(n) = 0;
        DOEPTSIZ(n) = 0;
        DIEPINT(n) = 0xFFu;
        DOEPINT(n) = 0xFFu;
    }
    GINTSTS = 0xFFFFFFFFu;
    GINTMSK = GINT_USBRST | GINT_ENUMDNE | GINT_RXFLVL | GINT_IEPINT | GINT_OEPINT | GINT_USBSUSP |
              GINT_WKUPINT;
    DCTL &= ~DCTL_SDIS; /* connect: DP pull-up on */
    GAHBCFG = GAHBCFG_GINTMSK;
    NVIC_IPR_BYTE(IRQ_OTG_FS) = BOARD_IRQ_PRIORITY;
    NVIC_ISER(IRQ_OTG_FS / 32u) = 1u << (IRQ_OTG_FS % 32u);
}

bool usb_port_configured(void) {
    return usbd_configured(&usb);
}

size_t usb_port_write(const uint8_t *data, size_t len) {
    hal_irq_state_t s = hal_critical_enter();
    size_t n = usbd_write(&usb, data, len);
    hal_critical_exit(s);
    return n;
}

void usb_port_flush(void) {
    /* Give queued IN data up to ~50 ms to leave before a reset. */
    for (uint32_t n = 0; n < 2000000u && !ring_empty(&usb.tx) && usbd_configured(&usb); n++) {
    }
}

/* ---- interrupt ------------------------------------------------------------------------------ */

static void on_bus_reset(void) {
    GRSTCTL = GRSTCTL_TXFFLSH | GRSTCTL_TXFNUM_ALL;
    (void)wait_clear(&GRSTCTL, GRSTCTL_TXFFLSH);
    for (unsigned n = 0; n < 4; n++) {
        DOEPCTL(n) |= EPCTL_SNAK;
        DIEPINT(n) = 0xFFu;
        DOEPINT(n) = 0xFFu;
    }
    DAINTMSK = (1u << 0) | (1u << 16);
    DOEPMSK = EPINT_STUP | EPINT_XFRC;
    DIEPMSK = EPINT_XFRC;
    usbd_bus_reset(&usb); /* sets address 0 */
    d_ep_arm_out(NULL, 0x00, USBD_EP0_SIZE);
}

static void on_rx_level(void) {
    uint32_t st = GRXSTSP;
    unsigned ep = st & 0xFu;
    uint16_t len = (uint16_t)((st >> 4) & 0x7FFu);
    unsigned kind = (st >> 17) & 0xFu;
    if (kind == RXSTS_SETUP_DATA) {
        fifo_read(setup_pkt, len, sizeof(setup_pkt));
    } else if (kind == RXSTS_OUT_DATA && len > 0) {
        unsigned slot = ep == 0 ? 0u : 1u;
        fifo_read(out_buf[slot], len, USBD_BULK_SIZE);
        out_len[slot] = len > USBD_BULK_SIZE ? USBD_BULK_SIZE : len;
    } else if (kind == RXSTS_OUT_DATA) {
        out_len[ep == 0 ? 0u : 1u] = 0;
    }
}

static void on_out_ep(void) {
    uint32_t daint = DAINT >> 16;
    for (unsigned n = 0; n < 2; n++) {
        if (!(daint & (1u << n)))
            continue;
        uint32_t fl = DOEPINT(n) & DOEPMSK;
        DOEPINT(n) = fl;
        if (fl & EPINT_XFRC) {
            unsigned slot = n == 0 ? 0u : 1u;
            usbd_out(&usb, (uint8_t)n, out_buf[slot], out_len[slot]);
            out_len[slot] = 0;
            if (n == 0)
                d_ep_arm_out(NULL, 0x00, USBD_EP0_SIZE);
        }
        if (fl & EPINT_STUP) {
            usbd_setup(&usb, setup_pkt);
            d_ep_arm_out(NULL, 0x00, USBD_EP0_SIZE);
        }
    }
}

static void on_in_ep(void) {
    uint32_t daint = DAINT & 0xFFFFu;
    for (unsigned n = 0; n < 2; n++) {
        if (!(daint & (1u << n)))
            continue;
        uint32_t fl = DIEPINT(n) & DIEPMSK;
        DIEPINT(n) = fl;
        if (fl & EPINT_XFRC)
            usbd_in_done(&usb, (uint8_t)(0x80u | n));
    }
}

void OTG_FS_IRQHandler(void);
void OTG_FS_IRQHandler(void) {
    uint32_t st = GINTSTS & GINTMSK;
    if (st & GINT_USBRST) {
        GINTSTS = GINT_USBRST;
        on_bus_reset();
    }
    if (st & GINT_ENUMDNE) {
        GINTSTS = GINT_ENUMDNE;
        DIEPCTL(0) &= ~0x3u; /* EP0 max packet 64 */
        DCTL |= DCTL_CGINAK;
    }
    if (st & GINT_RXFLVL) {
        GINTMSK &= ~GINT_RXFLVL;
        on_rx_level();
        GINTMSK |= GINT_RXFLVL;
    }
    if (st & GINT_OEPINT)
        on_out_ep();
    if (st & GINT_IEPINT)
        on_in_ep();
    if (st & (GINT_USBSUSP | GINT_WKUPINT))
        GINTSTS = st & (GINT_USBSUSP | GINT_WKUPINT);
}

#endif
