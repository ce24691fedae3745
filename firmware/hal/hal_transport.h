/*
 * Transport: the byte stream to and from the host (USB bulk pipe, USART or a socket).
 * Received bytes arrive through core_isr_rx() (hal_port.h); the core frames them itself.
 */
#ifndef FRINGE_HAL_TRANSPORT_H
#define FRINGE_HAL_TRANSPORT_H

#include "hal/hal.h"

#ifdef __cplusplus
extern "C" {
#endif

/**
 * Offers `len` bytes for transmission, without blocking. Returns how many bytes (a prefix of
 * `data`, possibly 0) the port accepted; the core keeps the rest and offers it again later.
 * When the port frees space after having refused bytes it calls core_isr_tx_ready().
 * With no host attached the port may drop the bytes and return `len`.
 */
size_t hal_transport_write(const uint8_t *data, size_t len);

#ifdef __cplusplus
}
#endif

#endif
