/* USB device core (firmware/usb/usbd.c) against a recording fake driver: a recorded enumeration,
 * every standard request, stalls on bad requests, the descriptors byte by byte and the bulk
 * stream (packetising, ZLP, flow control, halt). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "usb/usb_std.h"
#include "usb/usbd.h"

/* ---- fake driver: records what the core asks for ----------------------------------------- */

typedef struct {
    uint8_t ep;
    uint16_t len;
    uint8_t data[64];
} packet_t;

typedef struct {
    uint8_t address;
    int set_address_calls;
    bool open_in, open_out;
    bool stall_ep0_in, stall_ep0_out, stall_in, stall_out;
    int out_armed_bulk, out_armed_ep0;
    packet_t pk[64];
    int npk;
    /* events */
    uint8_t rx[512];
    size_t nrx;
    int tx_ready;
    int link_up, link_down;
} fake_t;

static fake_t F;

static void f_set_address(void *ctx, uint8_t a) {
    (void)ctx;
    F.address = a;
    F.set_address_calls++;
}
static void f_ep_open(void *ctx, uint8_t ep, uint8_t type, uint16_t mps) {
    (void)ctx;
    assert_int_equal(type, USB_EP_TYPE_BULK);
    assert_int_equal(mps, 64);
    if (ep == 0x81)
        F.open_in = true;
    else if (ep == 0x01)
        F.open_out = true;
    else
        fail_msg("open of unexpected endpoint 0x%02x", ep);
}
static void f_ep_close(void *ctx, uint8_t ep) {
    (void)ctx;
    if (ep == 0x81)
        F.open_in = false;
    if (ep == 0x01)
        F.open_out = false;
}
static void f_ep_stall(void *ctx, uint8_t ep, bool s) {
    (void)ctx;
    switch (ep) {
        case 0x80:
            F.stall_ep0_in = s;
            break;
        case 0x00:
            F.stall_ep0_out = s;
            break;
        case 0x81:
            F.stall_in = s;
            break;
        case 0x01:
            F.stall_out = s;
            break;
        default:
            fail_msg("stall of unexpected endpoint 0x%02x", ep);
    }
}
static void f_ep_write(void *ctx, uint8_t ep, const uint8_t *d, uint16_t len) {
    (void)ctx;
    assert_true(len <= 64);
    assert_true(F.npk < 64);
    packet_t *p = &F.pk[F.npk++];
    p->ep = ep;
    p->len = len;
    if (len)
        memcpy(p->data, d, len);
}
static void f_ep_arm_out(void *ctx, uint8_t ep, uint16_t max) {
    (void)ctx;
    if (ep == 0x01) {
        assert_int_equal(max, 64);
        F.out_armed_bulk++;
    } else {
        assert_int_equal(ep, 0x00);
        F.out_armed_ep0++;
    }
}
static void e_rx(void *ctx, const uint8_t *d, size_t n) {
    (void)ctx;
    memcpy(F.rx + F.nrx, d, n);
    F.nrx += n;
}
static void e_tx_ready(void *ctx) {
    (void)ctx;
    F.tx_ready++;
}
static void e_link(void *ctx, bool up) {
    (void)ctx;
    if (up)
        F.link_up++;
    else
        F.link_down++;
}

static const usbd_driver_t drv = {NULL,       f_set_address, f_ep_open,   f_ep_close,
                                  f_ep_stall, f_ep_write,    f_ep_arm_out};
static const usbd_events_t evs = {NULL, e_rx, e_tx_ready, e_link};
static usbd_device_t dev;

/* 31 characters: its string descriptor is exactly 64 bytes (one full packet). */
#define PRODUCT_31 "fringe trigger controller 64B.."

static void new_device(const char *product) {
    memset(&F, 0, sizeof(F));
    usbd_config_t cfg = {
        0x1209, 0x0001, 0x0102, "fringe", product, "0123456789ABCDEF01234567", "fringe protocol"};
    usbd_init(&dev, &drv, &cfg, &evs);
}

static int setup_fn(void **state) {
    (void)state;
    new_device("fringe trigger controller");
    return 0;
}

/* ---- helpers: run a control transfer like a host would -------------------------------------- */

/* Result of a control read: bytes received, or -1 on STALL. */
static int control_in(uint8_t bm, uint8_t req, uint16_t wvalue, uint16_t windex, uint16_t wlength,
                      uint8_t *out) {
    uint8_t s[8] = {bm,
                    req,
                    (uint8_t)wvalue,
                    (uint8_t)(wvalue >> 8),
                    (uint8_t)windex,
                    (uint8_t)(windex >> 8),
                    (uint8_t)wlength,
                    (uint8_t)(wlength >> 8)};
    F.npk = 0;
    F.stall_ep0_in = F.stall_ep0_out = false; /* the driver clears them on SETUP */
    int armed0 = F.out_armed_ep0;
    usbd_setup(&dev, s);
    int total = 0;
    int idx = 0;
    for (;;) {
        if (F.stall_ep0_in) {
            assert_true(F.stall_ep0_out);
            return -1;
        }
        if (idx >= F.npk)
            break;
        packet_t *p = &F.pk[idx++];
        assert_int_equal(p->ep, 0x80);
        if (wlength == 0) { /* no data stage: this is the status ZLP */
            assert_int_equal(p->len, 0);
            usbd_in_done(&dev, 0x80);
            assert_int_equal(dev.ctrl_stage, USBD_CTRL_IDLE);
            return 0;
        }
        assert_true(total + p->len <= wlength);
        memcpy(out + total, p->data, p->len);
        total += p->len;
        usbd_in_done(&dev, 0x80);
        if (p->len < 64)
            break; /* short packet ends the data stage */
        if (total == wlength)
            break;
    }
    /* Status stage: the core armed EP0 OUT for the host's ZLP. */
    assert_int_equal(idx, F.npk);
    assert_int_equal(F.out_armed_ep0, armed0 + 1);
    assert_int_equal(dev.ctrl_stage, USBD_CTRL_STATUS_OUT);
    usbd_out(&dev, 0x00, NULL, 0);
    assert_int_equal(dev.ctrl_stage, USBD_CTRL_IDLE);
    return total;
}

/* Control write with no data stage: 0 when the device sent its status ZLP, -1 on STALL. */
static int control_out(uint8_t bm, uint8_t req, uint16_t wvalue, uint16_t windex,
                       uint16_t wlength) {
    uint8_t s[8] = {bm,
                    req,
                    (uint8_t)wvalue,
                    (uint8_t)(wvalue >> 8),
                    (uint8_t)windex,
                    (uint8_t)(windex >> 8),
                    (uint8_t)wlength,
                    (uint8_t)(wlength >> 8)};
    F.npk = 0;
    F.stall_ep0_in = F.stall_ep0_out = false;
    usbd_setup(&dev, s);
    if (F.stall_ep0_in)
        return -1;
    assert_int_equal(F.npk, 1);
    assert_int_equal(F.pk[0].ep, 0x80);
    assert_int_equal(F.pk[0].len, 0);
    usbd_in_done(&dev, 0x80);
    assert_int_equal(dev.ctrl_stage, USBD_CTRL_IDLE);
    return 0;
}

static void enumerate(void) {
    uint8_t buf[256];
    usbd_bus_reset(&dev);
    assert_int_equal(control_out(0x00, USB_REQ_SET_ADDRESS, 7, 0, 0), 0);
    assert_int_equal(control_out(0x00, USB_REQ_SET_CONFIGURATION, 1, 0, 0), 0);
    (void)buf;
}

/* ---- tests ----------------------------------------------------------------------------------- */

/* The sequence a Linux host sends on plug-in (as recorded with usbmon), then Windows' extra
 * BOS and MS OS 2.0 requests. */
static void test_recorded_enumeration(void **state) {
    (void)state;
    uint8_t b[512];
    assert_int_equal(dev.state, USBD_STATE_POWERED);
    /* Requests before the first bus reset are refused. */
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0100, 0, 64, b), -1);
    usbd_bus_reset(&dev);
    assert_int_equal(dev.state, USBD_STATE_DEFAULT);
    assert_int_equal(F.address, 0);
    /* GET_DESCRIPTOR(device, 64) at address 0: the whole 18 bytes in one short packet. */
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0100, 0, 64, b), 18);
    static const uint8_t want_dev[18] = {18,   1,    0x01, 0x02, 0, 0, 0, 64, 0x09,
                                         0x12, 0x01, 0x00, 0x02, 1, 1, 2, 3,  1};
    assert_memory_equal(b, want_dev, 18);
    usbd_bus_reset(&dev);
    assert_int_equal(control_out(0x00, USB_REQ_SET_ADDRESS, 0x2A, 0, 0), 0);
    assert_int_equal(F.address, 0x2A);
    assert_int_equal(dev.state, USBD_STATE_ADDRESS);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0100, 0, 18, b), 18);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0F00, 0, 5, b), 5);
    assert_int_equal(b[0], 5);
    assert_int_equal(b[1], USB_DT_BOS);
    assert_int_equal(b[2] | (b[3] << 8), 33);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0F00, 0, 33, b), 33);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0200, 0, 9, b), 9);
    assert_int_equal(b[2] | (b[3] << 8), 32);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0200, 0, 32, b), 32);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0300, 0, 255, b), 4);
    assert_int_equal(b[2] | (b[3] << 8), 0x0409);
    int n = control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0302, 0x0409, 255, b);
    assert_int_equal(n, 2 + 2 * (int)strlen("fringe trigger controller"));
    assert_int_equal(b[0], n);
    assert_int_equal(b[1], USB_DT_STRING);
    assert_int_equal(b[2], 'f');
    assert_int_equal(b[3], 0);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0301, 0x0409, 255, b), 14);
    n = control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0303, 0x0409, 255, b);
    assert_int_equal(n, 2 + 48);
    for (int k = 0; k < 24; k++)
        assert_int_equal(b[2 + 2 * k], "0123456789ABCDEF01234567"[k]);
    /* Windows: MS OS 2.0 descriptor set via the vendor code of the BOS platform capability. */
    assert_int_equal(control_in(0xC0, USBD_MS_VENDOR_CODE, 0, MS_OS_20_DESCRIPTOR_INDEX, 162, b),
                     162);
    assert_int_equal(control_out(0x00, USB_REQ_SET_CONFIGURATION, 1, 0, 0), 0);
    assert_int_equal(dev.state, USBD_STATE_CONFIGURED);
    assert_true(F.open_in && F.open_out);
    assert_int_equal(F.out_armed_bulk, 1);
    assert_int_equal(F.link_up, 1);
    assert_int_equal(control_in(0x80, USB_REQ_GET_CONFIGURATION, 0, 0, 1, b), 1);
    assert_int_equal(b[0], 1);
    assert_int_equal(control_in(0x81, USB_REQ_GET_DESCRIPTOR, 0x0200, 0, 9, b), -1); /* class */
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0304, 0x0409, 255, b), 32);
}

static void test_configuration_descriptor_bytes(void **state) {
    (void)state;
    uint8_t b[64];
    usbd_bus_reset(&dev);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0200, 0, 64, b), 32);
    static const uint8_t want[32] = {
        9, 2, 32,   0, 1,  1,    0, 0x80, 50, /* configuration */
        9, 4, 0,    0, 2,  0xFF, 0, 0,    4,  /* vendor interface, 2 endpoints */
        7, 5, 0x81, 2, 64, 0,    0,           /* bulk IN 64 */
        7, 5, 0x01, 2, 64, 0,    0};          /* bulk OUT 64 */
    assert_memory_equal(b, want, 32);
}

static void test_bos_and_msos20_bytes(void **state) {
    (void)state;
    uint8_t b[256];
    usbd_bus_reset(&dev);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0F00, 0, 255, b), 33);
    static const uint8_t want_bos[33] = {5,    15,   33,   0,    1,    28,   16,   5,    0,
                                         0xDF, 0x60, 0xDD, 0xD8, 0x89, 0x45, 0xC7, 0x4C, 0x9C,
                                         0xD2, 0x65, 0x9D, 0x9E, 0x64, 0x8A, 0x9F, 0x00, 0x00,
                                         0x03, 0x06, 162,  0,    0x20, 0};
    assert_memory_equal(b, want_bos, 33);
    assert_int_equal(control_in(0xC0, 0x20, 0, 7, 255, b), 162);
    /* set header */
    assert_int_equal(b[0] | (b[1] << 8), 10);
    assert_int_equal(b[2] | (b[3] << 8), MS_OS_20_SET_HEADER_DESCRIPTOR);
    assert_int_equal(b[8] | (b[9] << 8), 162);
    /* compatible id */
    assert_int_equal(b[10] | (b[11] << 8), 20);
    assert_int_equal(b[12] | (b[13] << 8), MS_OS_20_FEATURE_COMPATIBLE_ID);
    assert_memory_equal(b + 14, "WINUSB\0\0\0\0\0\0\0\0\0\0", 16);
    /* registry property */
    const uint8_t *r = b + 30;
    assert_int_equal(r[0] | (r[1] << 8), 132);
    assert_int_equal(r[2] | (r[3] << 8), MS_OS_20_FEATURE_REG_PROPERTY);
    assert_int_equal(r[4] | (r[5] << 8), MS_OS_20_REG_MULTI_SZ);
    assert_int_equal(r[6] | (r[7] << 8), 42);
    const char *name = "DeviceInterfaceGUIDs";
    for (size_t k = 0; k <= strlen(name); k++) {
        assert_int_equal(r[8 + 2 * k], (uint8_t)name[k]);
        assert_int_equal(r[9 + 2 * k], 0);
    }
    assert_int_equal(r[50] | (r[51] << 8), 80);
    assert_int_equal(r[52], '{');
    assert_int_equal(r[52 + 2 * 37], '}');
    assert_int_equal(r[52 + 2 * 38] | r[53 + 2 * 38] | r[52 + 2 * 39] | r[53 + 2 * 39], 0);
    assert_int_equal(30 + 132, 162);
    /* Truncation to wLength, and the other MS OS 2.0 index is refused. */
    assert_int_equal(control_in(0xC0, 0x20, 0, 7, 10, b), 10);
    assert_int_equal(control_in(0xC0, 0x20, 0, MS_OS_20_SET_ALT_ENUMERATION, 0, b), -1);
    assert_int_equal(control_in(0xC0, 0x21, 0, 7, 162, b), -1);
    assert_int_equal(control_in(0xC1, 0x20, 0, 7, 162, b), -1);
}

/* A data stage that ends on a full packet and is shorter than wLength needs a ZLP. */
static void test_zlp_after_full_packet(void **state) {
    (void)state;
    uint8_t b[256];
    new_device(PRODUCT_31);
    usbd_bus_reset(&dev);
    uint8_t s[8] = {0x80, USB_REQ_GET_DESCRIPTOR, 2, 3, 0x09, 0x04, 255, 0};
    F.npk = 0;
    usbd_setup(&dev, s);
    assert_int_equal(F.npk, 1);
    assert_int_equal(F.pk[0].len, 64);
    usbd_in_done(&dev, 0x80);
    assert_int_equal(F.npk, 2);
    assert_int_equal(F.pk[1].len, 0); /* the ZLP */
    usbd_in_done(&dev, 0x80);
    assert_int_equal(dev.ctrl_stage, USBD_CTRL_STATUS_OUT);
    usbd_out(&dev, 0, NULL, 0);
    /* Exactly wLength = 64: no ZLP. */
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0302, 0x0409, 64, b), 64);
    assert_int_equal(F.npk, 1);
    /* Multi-packet transfer: the MS OS 2.0 set (162 = 64 + 64 + 34). */
    assert_int_equal(control_in(0xC0, 0x20, 0, 7, 255, b), 162);
    assert_int_equal(F.npk, 3);
    assert_int_equal(F.pk[2].len, 34);
}

static void test_standard_requests_device(void **state) {
    (void)state;
    uint8_t b[16];
    enumerate();
    assert_int_equal(control_in(0x80, USB_REQ_GET_STATUS, 0, 0, 2, b), 2);
    assert_int_equal(b[0] | b[1], 0);
    assert_int_equal(control_in(0x80, USB_REQ_GET_STATUS, 0, 0, 1, b), -1); /* bad wLength */
    assert_int_equal(control_in(0x80, USB_REQ_GET_STATUS, 1, 0, 2, b), -1); /* bad wValue */
    assert_int_equal(control_out(0x00, USB_REQ_SET_FEATURE, USB_FEATURE_DEVICE_REMOTE_WAKEUP, 0, 0),
                     -1);
    assert_int_equal(
        control_out(0x00, USB_REQ_CLEAR_FEATURE, USB_FEATURE_DEVICE_REMOTE_WAKEUP, 0, 0), -1);
    assert_int_equal(control_out(0x00, USB_REQ_SET_FEATURE, USB_FEATURE_TEST_MODE, 0x0100, 0), -1);
    assert_int_equal(control_out(0x00, USB_REQ_SET_DESCRIPTOR, 0x0100, 0, 0), -1);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0600, 0, 10, b), -1); /* qualif. */
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0700, 0, 9, b), -1);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0305, 0x0409, 255, b), -1);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0302, 0x0407, 255, b), -1);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0101, 0, 18, b), -1);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0201, 0, 9, b), -1);
    assert_int_equal(control_in(0x80, 0x42, 0, 0, 2, b), -1); /* unknown */
    assert_int_equal(control_in(0xA0, 0x01, 0, 0, 2, b), -1); /* class */
    assert_int_equal(control_out(0x00, USB_REQ_SET_CONFIGURATION, 2, 0, 0), -1);
    assert_int_equal(control_out(0x00, USB_REQ_SET_ADDRESS, 9, 0, 0), -1);       /* configured */
    assert_int_equal(control_out(0x00, USB_REQ_SET_CONFIGURATION, 1, 0, 4), -1); /* OUT data */
    assert_int_equal(control_in(0x80, USB_REQ_GET_CONFIGURATION, 0, 0, 1, b), 1);
    assert_int_equal(b[0], 1);
    /* GET_DESCRIPTOR with wLength 0: no data stage, status at once. */
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0100, 0, 0, b), 0);
    /* Deconfigure: back to ADDRESS, endpoints closed, link down. */
    assert_int_equal(control_out(0x00, USB_REQ_SET_CONFIGURATION, 0, 0, 0), 0);
    assert_int_equal(dev.state, USBD_STATE_ADDRESS);
    assert_false(F.open_in || F.open_out);
    assert_int_equal(F.link_down, 1);
    assert_int_equal(control_in(0x80, USB_REQ_GET_CONFIGURATION, 0, 0, 1, b), 1);
    assert_int_equal(b[0], 0);
    /* SET_ADDRESS: out of range, then a valid change in ADDRESS state. */
    assert_int_equal(control_out(0x00, USB_REQ_SET_ADDRESS, 128, 0, 0), -1);
    assert_int_equal(control_out(0x00, USB_REQ_SET_ADDRESS, 12, 0, 0), 0);
    assert_int_equal(F.address, 12);
    assert_int_equal(control_out(0x00, USB_REQ_SET_ADDRESS, 0, 0, 0), 0);
    assert_int_equal(dev.state, USBD_STATE_DEFAULT);
    /* In DEFAULT state, SET_CONFIGURATION and GET_CONFIGURATION are errors. */
    assert_int_equal(control_out(0x00, USB_REQ_SET_CONFIGURATION, 1, 0, 0), -1);
    assert_int_equal(control_in(0x80, USB_REQ_GET_CONFIGURATION, 0, 0, 1, b), -1);
    assert_true(dev.stats.stalls > 10);
}

static void test_standard_requests_interface(void **state) {
    (void)state;
    uint8_t b[4];
    usbd_bus_reset(&dev);
    control_out(0x00, USB_REQ_SET_ADDRESS, 3, 0, 0);
    /* Not configured: interface requests are errors. */
    assert_int_equal(control_in(0x81, USB_REQ_GET_INTERFACE, 0, 0, 1, b), -1);
    assert_int_equal(control_in(0x81, USB_REQ_GET_STATUS, 0, 0, 2, b), -1);
    control_out(0x00, USB_REQ_SET_CONFIGURATION, 1, 0, 0);
    assert_int_equal(control_in(0x81, USB_REQ_GET_STATUS, 0, 0, 2, b), 2);
    assert_int_equal(b[0] | b[1], 0);
    assert_int_equal(control_in(0x81, USB_REQ_GET_INTERFACE, 0, 0, 1, b), 1);
    assert_int_equal(b[0], 0);
    assert_int_equal(control_in(0x81, USB_REQ_GET_INTERFACE, 0, 1, 1, b), -1); /* no intf 1 */
    assert_int_equal(control_out(0x01, USB_REQ_SET_INTERFACE, 0, 0, 0), 0);
    assert_int_equal(control_out(0x01, USB_REQ_SET_INTERFACE, 1, 0, 0), -1); /* no alt 1 */
    assert_int_equal(control_out(0x01, USB_REQ_SET_FEATURE, 0, 0, 0), -1);
    assert_int_equal(control_out(0x01, USB_REQ_CLEAR_FEATURE, 0, 0, 0), -1);
}

static void test_standard_requests_endpoint(void **state) {
    (void)state;
    uint8_t b[4];
    usbd_bus_reset(&dev);
    control_out(0x00, USB_REQ_SET_ADDRESS, 3, 0, 0);
    /* EP0 status is valid in ADDRESS state; the bulk endpoints are not (yet). */
    assert_int_equal(control_in(0x82, USB_REQ_GET_STATUS, 0, 0x00, 2, b), 2);
    assert_int_equal(control_in(0x82, USB_REQ_GET_STATUS, 0, 0x81, 2, b), -1);
    control_out(0x00, USB_REQ_SET_CONFIGURATION, 1, 0, 0);
    assert_int_equal(control_in(0x82, USB_REQ_GET_STATUS, 0, 0x81, 2, b), 2);
    assert_int_equal(b[0], 0);
    assert_int_equal(control_out(0x02, USB_REQ_SET_FEATURE, USB_FEATURE_ENDPOINT_HALT, 0x81, 0), 0);
    assert_true(F.stall_in);
    assert_int_equal(control_in(0x82, USB_REQ_GET_STATUS, 0, 0x81, 2, b), 2);
    assert_int_equal(b[0], 1);
    assert_int_equal(control_out(0x02, USB_REQ_SET_FEATURE, USB_FEATURE_ENDPOINT_HALT, 0x01, 0), 0);
    assert_true(F.stall_out);
    int armed = F.out_armed_bulk;
    assert_int_equal(control_out(0x02, USB_REQ_CLEAR_FEATURE, USB_FEATURE_ENDPOINT_HALT, 0x01, 0),
                     0);
    assert_false(F.stall_out);
    assert_int_equal(F.out_armed_bulk, armed + 1);
    assert_int_equal(control_out(0x02, USB_REQ_CLEAR_FEATURE, USB_FEATURE_ENDPOINT_HALT, 0x81, 0),
                     0);
    assert_false(F.stall_in);
    assert_int_equal(control_in(0x82, USB_REQ_GET_STATUS, 0, 0x81, 2, b), 2);
    assert_int_equal(b[0], 0);
    /* Bad endpoint numbers, bad feature, SYNCH_FRAME. */
    assert_int_equal(control_in(0x82, USB_REQ_GET_STATUS, 0, 0x82, 2, b), -1);
    assert_int_equal(control_in(0x82, USB_REQ_GET_STATUS, 0, 0x02, 2, b), -1);
    assert_int_equal(control_in(0x82, USB_REQ_GET_STATUS, 0, 0x0181, 2, b), -1);
    assert_int_equal(control_out(0x02, USB_REQ_SET_FEATURE, 5, 0x81, 0), -1);
    assert_int_equal(control_in(0x82, USB_REQ_SYNCH_FRAME, 0, 0x81, 2, b), -1);
    /* Halt on EP0 is accepted (and has nothing to do). */
    assert_int_equal(control_out(0x02, USB_REQ_CLEAR_FEATURE, USB_FEATURE_ENDPOINT_HALT, 0x00, 0),
                     0);
}

static void test_stall_then_next_setup_works(void **state) {
    (void)state;
    uint8_t b[32];
    usbd_bus_reset(&dev);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0900, 0, 9, b), -1);
    assert_int_equal(dev.ctrl_stage, USBD_CTRL_STALLED);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0100, 0, 18, b), 18);
    /* A new SETUP in the middle of a data stage aborts the old transfer. */
    uint8_t s[8] = {0xC0, 0x20, 0, 0, 7, 0, 162, 0};
    usbd_setup(&dev, s);
    assert_int_equal(dev.ctrl_stage, USBD_CTRL_DATA_IN);
    assert_int_equal(control_in(0x80, USB_REQ_GET_DESCRIPTOR, 0x0100, 0, 8, b), 8);
    assert_int_equal(b[7], 64);
}

static void test_bulk_stream(void **state) {
    (void)state;
    uint8_t data[200];
    for (int k = 0; k < 200; k++)
        data[k] = (uint8_t)k;
    /* Not configured: nothing is taken. */
    usbd_bus_reset(&dev);
    assert_int_equal(usbd_write(&dev, data, 10), 0);
    enumerate();
    F.npk = 0;
    assert_int_equal(usbd_write(&dev, data, 100), 100);
    assert_int_equal(F.npk, 1);
    assert_int_equal(F.pk[0].ep, 0x81);
    assert_int_equal(F.pk[0].len, 64);
    assert_memory_equal(F.pk[0].data, data, 64);
    usbd_in_done(&dev, 0x81);
    assert_int_equal(F.npk, 2);
    assert_int_equal(F.pk[1].len, 36);
    assert_memory_equal(F.pk[1].data, data + 64, 36);
    usbd_in_done(&dev, 0x81);
    assert_int_equal(F.npk, 2); /* short packet ended the burst */
    /* Exactly one full packet: a ZLP follows. */
    assert_int_equal(usbd_write(&dev, data, 64), 64);
    usbd_in_done(&dev, 0x81);
    assert_int_equal(F.npk, 4);
    assert_int_equal(F.pk[3].len, 0);
    usbd_in_done(&dev, 0x81);
    assert_int_equal(F.npk, 4);
    /* OUT: bytes go to on_rx and the endpoint is armed again. */
    int armed = F.out_armed_bulk;
    usbd_out(&dev, 0x01, data + 5, 7);
    assert_int_equal(F.nrx, 7);
    assert_memory_equal(F.rx, data + 5, 7);
    assert_int_equal(F.out_armed_bulk, armed + 1);
    /* Stray OUT on another endpoint is ignored. */
    usbd_out(&dev, 0x02, data, 3);
    assert_int_equal(F.nrx, 7);
    assert_int_equal(dev.stats.rx_bytes, 7);
}

static void test_bulk_flow_control(void **state) {
    (void)state;
    static uint8_t big[USBD_TX_RING + 300];
    for (size_t k = 0; k < sizeof(big); k++)
        big[k] = (uint8_t)(k * 7u);
    enumerate();
    F.npk = 0;
    /* The ring takes RING bytes; the first packet leaves at once, which frees 64 more. */
    size_t took = usbd_write(&dev, big, sizeof(big));
    assert_int_equal(took, USBD_TX_RING);
    assert_int_equal(F.npk, 1);
    took += usbd_write(&dev, big + took, 100);
    assert_int_equal(took, USBD_TX_RING + 64);
    assert_int_equal(usbd_write(&dev, big + took, 10), 0);
    assert_int_equal(F.tx_ready, 0);
    usbd_in_done(&dev, 0x81);
    assert_int_equal(F.tx_ready, 1);
    /* Drain and check the bytes arrive in order. */
    size_t got = 0;
    for (int k = 0; k < F.npk; k++)
        got += F.pk[k].len;
    while (F.npk < 64 && got < took) {
        usbd_in_done(&dev, 0x81);
        got += F.pk[F.npk - 1].len;
    }
    assert_int_equal(got, took);
    size_t off = 0;
    for (int k = 0; k < F.npk; k++) {
        assert_memory_equal(F.pk[k].data, big + off, F.pk[k].len);
        off += F.pk[k].len;
    }
}

static void test_bus_reset_drops_link(void **state) {
    (void)state;
    uint8_t data[10] = {1, 2, 3};
    enumerate();
    assert_int_equal(F.link_up, 1);
    assert_int_equal(usbd_write(&dev, data, 10), 10);
    usbd_bus_reset(&dev);
    assert_int_equal(F.link_down, 1);
    assert_false(F.open_in || F.open_out);
    assert_int_equal(dev.state, USBD_STATE_DEFAULT);
    assert_int_equal(F.address, 0);
    assert_int_equal(ring_used(&dev.tx), 0);
    /* An OUT packet after the reset is not delivered. */
    usbd_out(&dev, 0x01, data, 3);
    assert_int_equal(F.nrx, 0);
    /* Halt while configured, then SET_CONFIGURATION again clears it. */
    enumerate();
    control_out(0x02, USB_REQ_SET_FEATURE, USB_FEATURE_ENDPOINT_HALT, 0x81, 0);
    assert_true(dev.halt_in);
    F.npk = 0;
    assert_int_equal(usbd_write(&dev, data, 3), 3);
    assert_int_equal(F.npk, 0); /* halted: nothing sent */
    control_out(0x00, USB_REQ_SET_CONFIGURATION, 1, 0, 0);
    assert_false(dev.halt_in);
}

static void test_serial_from_uid(void **state) {
    (void)state;
    const uint32_t uid[3] = {0x00450031u, 0x3235510Au, 0xDEADBEEFu};
    char s[25];
    usbd_serial_from_uid(uid, s);
    assert_string_equal(s, "004500313235510ADEADBEEF");
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_recorded_enumeration, setup_fn),
        cmocka_unit_test_setup(test_configuration_descriptor_bytes, setup_fn),
        cmocka_unit_test_setup(test_bos_and_msos20_bytes, setup_fn),
        cmocka_unit_test_setup(test_zlp_after_full_packet, setup_fn),
        cmocka_unit_test_setup(test_standard_requests_device, setup_fn),
        cmocka_unit_test_setup(test_standard_requests_interface, setup_fn),
        cmocka_unit_test_setup(test_standard_requests_endpoint, setup_fn),
        cmocka_unit_test_setup(test_stall_then_next_setup_works, setup_fn),
        cmocka_unit_test_setup(test_bulk_stream, setup_fn),
        cmocka_unit_test_setup(test_bulk_flow_control, setup_fn),
        cmocka_unit_test_setup(test_bus_reset_drops_link, setup_fn),
        cmocka_unit_test(test_serial_from_uid),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
