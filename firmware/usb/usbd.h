/*
 * USB full-speed device core, hardware independent: the chapter 9 state machine, control
 * transfers on endpoint 0, the standard requests, the descriptors (device, configuration,
 * strings, BOS with the Microsoft OS 2.0 platform capability, the MS OS 2.0 descriptor set with
 * the WINUSB compatible id) and one vendor-specific interface with a bulk IN/OUT pair carrying a
 * byte stream.
 *
 * The register driver (port) implements usbd_driver_t and reports bus events by calling
 * usbd_bus_reset(), usbd_setup(), usbd_out() and usbd_in_done(); all calls into one usbd_device_t
 * (events and usbd_write()) must come from one context or be serialised by the caller.
 */
#ifndef FRINGE_USBD_H
#define FRINGE_USBD_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/ring.h"

#ifdef __cplusplus
extern "C" {
#endif

#define USBD_EP0_SIZE 64u
#define USBD_BULK_SIZE 64u
#define USBD_EP_BULK_IN 0x81u
#define USBD_EP_BULK_OUT 0x01u
#define USBD_TX_RING 1024u
_Static_assert(RING_POW2(USBD_TX_RING), "bulk IN ring size");
/* bRequest of the vendor request that returns the MS OS 2.0 descriptor set. */
#define USBD_MS_VENDOR_CODE 0x20u
/* Longest ASCII string of a usbd_config_t field, in characters. */
#define USBD_STRING_MAX 62u

/** What the register driver does for the core. Endpoint numbers carry the direction bit 0x80. */
typedef struct {
    void *ctx;
    /** Sets the device address (called when SET_ADDRESS arrives, before its status stage). */
    void (*set_address)(void *ctx, uint8_t address);
    /** Activates a non-control endpoint (DATA0 toggle). */
    void (*ep_open)(void *ctx, uint8_t ep, uint8_t type, uint16_t max_packet);
    /** Deactivates a non-control endpoint, dropping any pending packet. */
    void (*ep_close)(void *ctx, uint8_t ep);
    /** Sets or clears STALL; clearing also resets the data toggle to DATA0. For endpoint 0 the
     *  driver clears the stall by itself when the next SETUP arrives. */
    void (*ep_stall)(void *ctx, uint8_t ep, bool stall);
    /** Sends one packet (len <= max packet, 0 = ZLP) on an IN endpoint; usbd_in_done() follows. */
    void (*ep_write)(void *ctx, uint8_t ep, const uint8_t *data, uint16_t len);
    /** Accepts one packet on an OUT endpoint; usbd_out() follows. */
    void (*ep_arm_out)(void *ctx, uint8_t ep, uint16_t max_len);
} usbd_driver_t;

/** What the device reports to its owner (the port). Any may be NULL. */
typedef struct {
    void *ctx;
    /** Bytes received on the bulk OUT endpoint. */
    void (*on_rx)(void *ctx, const uint8_t *data, size_t len);
    /** usbd_write() refused bytes earlier and there is room again. */
    void (*on_tx_ready)(void *ctx);
    /** Configured (true) or left the configured state: reset, SET_CONFIGURATION 0 (false). */
    void (*on_link)(void *ctx, bool up);
} usbd_events_t;

/** Identity of the device. Strings are ASCII, at most USBD_STRING_MAX characters. */
typedef struct {
    uint16_t vendor_id;
    uint16_t product_id;
    uint16_t bcd_device;
    const char *manufacturer;
    const char *product;
    const char *serial;
    const char *interface_name;
} usbd_config_t;

typedef enum {
    USBD_STATE_POWERED = 0, /**< attached, no bus reset seen yet */
    USBD_STATE_DEFAULT,     /**< after a bus reset, address 0 */
    USBD_STATE_ADDRESS,     /**< address assigned, not configured */
    USBD_STATE_CONFIGURED,  /**< configuration 1 selected: bulk endpoints active */
} usbd_state_t;

typedef enum {
    USBD_CTRL_IDLE = 0,
    USBD_CTRL_DATA_IN,    /**< sending the data stage */
    USBD_CTRL_STATUS_OUT, /**< waiting for the host's zero-length status packet */
    USBD_CTRL_STATUS_IN,  /**< sending our zero-length status packet */
    USBD_CTRL_STALLED,    /**< request refused; waiting for the next SETUP */
} usbd_ctrl_stage_t;

/** Counters for diagnostics. */
typedef struct {
    uint32_t resets;
    uint32_t setups;
    uint32_t stalls; /**< control requests answered with STALL */
    uint32_t rx_bytes;
    uint32_t tx_bytes;
} usbd_stats_t;

typedef struct {
    const usbd_driver_t *drv;
    usbd_events_t ev;
    usbd_config_t cfg;
    usbd_state_t state;
    uint8_t address;
    uint8_t configuration;
    bool halt_in;
    bool halt_out;
    /* control transfer */
    usbd_ctrl_stage_t ctrl_stage;
    const uint8_t *ctrl_data;
    uint16_t ctrl_left;
    bool ctrl_zlp;
    uint8_t ctrl_buf[2u + 2u * USBD_STRING_MAX];
    /* descriptors built at init */
    uint8_t dev_desc[18];
    uint8_t cfg_desc[32];
    uint8_t bos_desc[33];
    uint8_t msos_desc[162];
    /* bulk IN stream */
    uint8_t tx_buf[USBD_TX_RING];
    ring_t tx;
    bool in_busy;
    uint16_t last_in_len;
    bool tx_refused;
    uint8_t in_pkt[USBD_BULK_SIZE];
    usbd_stats_t stats;
} usbd_device_t;

/** Initialises the device (state POWERED). Strings longer than USBD_STRING_MAX are cut. */
void usbd_init(usbd_device_t *dev, const usbd_driver_t *drv, const usbd_config_t *cfg,
               const usbd_events_t *ev);

/** Bus reset: back to DEFAULT, address 0, bulk endpoints closed, queued IN bytes dropped. */
void usbd_bus_reset(usbd_device_t *dev);
/** An 8-byte SETUP packet arrived on endpoint 0 (ends any control transfer in progress). */
void usbd_setup(usbd_device_t *dev, const uint8_t setup[8]);
/** A packet arrived on OUT endpoint `ep` (the endpoint is not armed again until the core does). */
void usbd_out(usbd_device_t *dev, uint8_t ep, const uint8_t *data, uint16_t len);
/** The packet queued with ep_write() on IN endpoint `ep` was sent. */
void usbd_in_done(usbd_device_t *dev, uint8_t ep);

/**
 * Queues bytes for the bulk IN endpoint; returns how many were taken (a prefix; 0 when not
 * configured or the ring is full). When bytes were refused, on_tx_ready() follows once room
 * frees up. A ZLP ends a stream burst whose last packet was full-sized.
 */
size_t usbd_write(usbd_device_t *dev, const uint8_t *data, size_t len);

/** True in the CONFIGURED state. */
bool usbd_configured(const usbd_device_t *dev);

/** Writes the 24-hex-digit serial number of a 96-bit unique id (3 words) into `out` (25 bytes). */
void usbd_serial_from_uid(const uint32_t uid[3], char out[25]);

#ifdef __cplusplus
}
#endif

#endif
