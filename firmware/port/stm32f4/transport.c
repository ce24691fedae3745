/* The host link (hal_transport.h): USB bulk when the host uses it, else USART1. The link that
 * last delivered bytes is the one answers go to, so a host may use either; losing the active
 * USB link (bus reset, unplug, deconfiguration) is reported to the core as a link down. */
#include "hal/hal.h"
#include "port/stm32f4/board.h"

static volatile int active_link = BOARD_LINK_USART;

void transport_on_rx(int link, const uint8_t *data, size_t len) {
    if (link != active_link) {
        active_link = link;
    }
    board_events_posted = 1;
    core_isr_rx(data, len);
}

void transport_on_link_down(int link) {
    if (link == active_link && link == BOARD_LINK_USB) {
        active_link = BOARD_LINK_USART;
        board_events_posted = 1;
        core_isr_link_down();
    }
}

void transport_on_tx_ready(int link) {
    if (link == active_link) {
        board_events_posted = 1;
        core_isr_tx_ready();
    }
}

size_t hal_transport_write(const uint8_t *data, size_t len) {
#if BOARD_HAS_USB
    if (active_link == BOARD_LINK_USB) {
        if (!usb_port_configured())
            return len; /* no host attached: dropped */
        return usb_port_write(data, len);
    }
#endif
    return usart_write(data, len);
}

int transport_active_link(void) {
    return active_link;
}
