/* USB device core: state machine, endpoint 0 control transfers, standard requests, the
 * vendor-specific bulk interface and the Microsoft OS 2.0 descriptors (usbd.h). */
#include "usb/usbd.h"

#include "usb/usb_std.h"

#include <string.h>

#define CFG_DESC_LEN 32u
#define BOS_DESC_LEN 33u
#define MSOS_DESC_LEN 162u
#define STR_MANUFACTURER 1u
#define STR_PRODUCT 2u
#define STR_SERIAL 3u
#define STR_INTERFACE 4u
#define LANG_EN_US 0x0409u

/* {D8DD60DF-4589-4CC7-9CD2-659D9E648A9F}: the MS OS 2.0 platform capability, in wire order. */
static const uint8_t msos20_platform_uuid[16] = {0xDF, 0x60, 0xDD, 0xD8, 0x89, 0x45, 0xC7, 0x4C,
                                                 0x9C, 0xD2, 0x65, 0x9D, 0x9E, 0x64, 0x8A, 0x9F};
/* Device interface GUID Windows registers for the WinUSB interface. */
static const char fringe_interface_guid[] = "{6E45736B-8B1E-4F2A-9D3C-5A17F0C2B8E4}";

static void put16(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static void put32(uint8_t *p, uint32_t v) {
    put16(p, (uint16_t)v);
    put16(p + 2, (uint16_t)(v >> 16));
}

/* Writes ASCII `s` as UTF-16LE, plus `nuls` UTF-16 NULs; returns bytes written. */
static size_t put_utf16(uint8_t *p, const char *s, size_t nuls) {
    size_t n = 0;
    for (; *s; s++, n += 2)
        put16(p + n, (uint16_t)(unsigned char)*s);
    for (size_t i = 0; i < nuls; i++, n += 2)
        put16(p + n, 0);
    return n;
}

static void build_descriptors(usbd_device_t *dev) {
    uint8_t *d = dev->dev_desc;
    d[0] = 18;
    d[1] = USB_DT_DEVICE;
    put16(d + 2, 0x0201); /* 2.01: the host may ask for the BOS descriptor */
    d[4] = 0x00;          /* class per interface */
    d[5] = 0x00;
    d[6] = 0x00;
    d[7] = USBD_EP0_SIZE;
    put16(d + 8, dev->cfg.vendor_id);
    put16(d + 10, dev->cfg.product_id);
    put16(d + 12, dev->cfg.bcd_device);
    d[14] = STR_MANUFACTURER;
    d[15] = STR_PRODUCT;
    d[16] = STR_SERIAL;
    d[17] = 1; /* configurations */

    uint8_t *c = dev->cfg_desc;
    c[0] = 9;
    c[1] = USB_DT_CONFIGURATION;
    put16(c + 2, CFG_DESC_LEN);
    c[4] = 1;    /* interfaces */
    c[5] = 1;    /* bConfigurationValue */
    c[6] = 0;    /* no string */
    c[7] = 0x80; /* bus powered, no remote wakeup */
    c[8] = 50;   /* 100 mA */
    uint8_t *i = c + 9;
    i[0] = 9;
    i[1] = USB_DT_INTERFACE;
    i[2] = 0; /* interface number */
    i[3] = 0; /* alternate setting */
    i[4] = 2; /* endpoints */
    i[5] = 0xFF;
    i[6] = 0x00;
    i[7] = 0x00;
    i[8] = STR_INTERFACE;
    uint8_t *e = i + 9;
    const uint8_t eps[2] = {USBD_EP_BULK_IN, USBD_EP_BULK_OUT};
    for (unsigned k = 0; k < 2; k++, e += 7) {
        e[0] = 7;
        e[1] = USB_DT_ENDPOINT;
        e[2] = eps[k];
        e[3] = USB_EP_TYPE_BULK;
        put16(e + 4, USBD_BULK_SIZE);
        e[6] = 0;
    }

    uint8_t *b = dev->bos_desc;
    b[0] = 5;
    b[1] = USB_DT_BOS;
    put16(b + 2, BOS_DESC_LEN);
    b[4] = 1; /* capabilities */
    uint8_t *p = b + 5;
    p[0] = 28;
    p[1] = USB_DT_DEVICE_CAPABILITY;
    p[2] = USB_DC_PLATFORM;
    p[3] = 0;
    memcpy(p + 4, msos20_platform_uuid, 16);
    put32(p + 20, MS_OS_20_WINDOWS_8_1);
    put16(p + 24, MSOS_DESC_LEN);
    p[26] = USBD_MS_VENDOR_CODE;
    p[27] = 0; /* no alternate enumeration */

    uint8_t *m = dev->msos_desc;
    put16(m + 0, 10); /* set header */
    put16(m + 2, MS_OS_20_SET_HEADER_DESCRIPTOR);
    put32(m + 4, MS_OS_20_WINDOWS_8_1);
    put16(m + 8, MSOS_DESC_LEN);
    uint8_t *cid = m + 10; /* compatible id: WINUSB */
    put16(cid + 0, 20);
    put16(cid + 2, MS_OS_20_FEATURE_COMPATIBLE_ID);
    memset(cid + 4, 0, 16);
    memcpy(cid + 4, "WINUSB", 6);
    uint8_t *rp = cid + 20; /* registry property DeviceInterfaceGUIDs (REG_MULTI_SZ) */
    put16(rp + 0, 132);
    put16(rp + 2, MS_OS_20_FEATURE_REG_PROPERTY);
    put16(rp + 4, MS_OS_20_REG_MULTI_SZ);
    put16(rp + 6, 42);
    size_t n = put_utf16(rp + 8, "DeviceInterfaceGUIDs", 1);
    put16(rp + 8 + n, 80);
    put_utf16(rp + 10 + n, fringe_interface_guid, 2);
}

void usbd_init(usbd_device_t *dev, const usbd_driver_t *drv, const usbd_config_t *cfg,
               const usbd_events_t *ev) {
    memset(dev, 0, sizeof(*dev));
    ring_init(&dev->tx, dev->tx_buf, USBD_TX_RING, 1);
    dev->drv = drv;
    dev->cfg = *cfg;
    if (ev != NULL)
        dev->ev = *ev;
    dev->state = USBD_STATE_POWERED;
    build_descriptors(dev);
}

bool usbd_configured(const usbd_device_t *dev) {
    return dev->state == USBD_STATE_CONFIGURED;
}

void usbd_serial_from_uid(const uint32_t uid[3], char out[25]) {
    static const char hex[] = "0123456789ABCDEF";
    for (unsigned w = 0; w < 3; w++)
        for (unsigned k = 0; k < 8; k++)
            out[w * 8u + k] = hex[(uid[w] >> (28u - 4u * k)) & 0xFu];
    out[24] = 0;
}

/* ---- bulk stream ------------------------------------------------------------------------- */

static void tx_kick(usbd_device_t *dev) {
    if (dev->in_busy || dev->state != USBD_STATE_CONFIGURED || dev->halt_in)
        return;
    if (ring_empty(&dev->tx)) {
        if (dev->last_in_len == USBD_BULK_SIZE) { /* end the burst with a short packet */
            dev->last_in_len = 0;
            dev->in_busy = true;
            dev->drv->ep_write(dev->drv->ctx, USBD_EP_BULK_IN, dev->in_pkt, 0);
        }
        return;
    }
    uint16_t n = (uint16_t)ring_get(&dev->tx, dev->in_pkt, USBD_BULK_SIZE);
    dev->last_in_len = n;
    dev->in_busy = true;
    dev->stats.tx_bytes += n;
    dev->drv->ep_write(dev->drv->ctx, USBD_EP_BULK_IN, dev->in_pkt, n);
}

size_t usbd_write(usbd_device_t *dev, const uint8_t *data, size_t len) {
    if (dev->state != USBD_STATE_CONFIGURED)
        return 0;
    size_t n = ring_put(&dev->tx, data, len < USBD_TX_RING ? (uint32_t)len : USBD_TX_RING);
    if (n < len)
        dev->tx_refused = true;
    tx_kick(dev);
    return n;
}

static void bulk_reset(usbd_device_t *dev) {
    ring_clear(&dev->tx);
    dev->in_busy = false;
    dev->last_in_len = 0;
    dev->halt_in = false;
    dev->halt_out = false;
}

static void close_bulk(usbd_device_t *dev) {
    bool was_up = dev->state == USBD_STATE_CONFIGURED;
    if (was_up) {
        dev->drv->ep_close(dev->drv->ctx, USBD_EP_BULK_IN);
        dev->drv->ep_close(dev->drv->ctx, USBD_EP_BULK_OUT);
    }
    bulk_reset(dev);
    dev->configuration = 0;
    if (was_up && dev->ev.on_link)
        dev->ev.on_link(dev->ev.ctx, false);
}

static void open_bulk(usbd_device_t *dev) {
    bulk_reset(dev);
    dev->drv->ep_open(dev->drv->ctx, USBD_EP_BULK_IN, USB_EP_TYPE_BULK, USBD_BULK_SIZE);
    dev->drv->ep_open(dev->drv->ctx, USBD_EP_BULK_OUT, USB_EP_TYPE_BULK, USBD_BULK_SIZE);
    dev->drv->ep_arm_out(dev->drv->ctx, USBD_EP_BULK_OUT, USBD_BULK_SIZE);
}

void usbd_bus_reset(usbd_device_t *dev) {
    close_bulk(dev);
    dev->state = USBD_STATE_DEFAULT;
    dev->address = 0;
    dev->ctrl_stage = USBD_CTRL_IDLE;
    dev->ctrl_left = 0;
    dev->stats.resets++;
    dev->drv->set_address(dev->drv->ctx, 0);
}

/* ---- control transfers ------------------------------------------------------------------- */

static void ctrl_stall(usbd_device_t *dev) {
    dev->ctrl_stage = USBD_CTRL_STALLED;
    dev->stats.stalls++;
    dev->drv->ep_stall(dev->drv->ctx, 0x80, true);
    dev->drv->ep_stall(dev->drv->ctx, 0x00, true);
}

static void ctrl_send_next(usbd_device_t *dev) {
    uint16_t n = dev->ctrl_left < USBD_EP0_SIZE ? dev->ctrl_left : (uint16_t)USBD_EP0_SIZE;
    const uint8_t *p = dev->ctrl_data;
    dev->ctrl_data += n;
    dev->ctrl_left = (uint16_t)(dev->ctrl_left - n);
    dev->drv->ep_write(dev->drv->ctx, 0x80, p, n);
}

/* Starts an IN data stage with `len` bytes, cut to the host's wLength. */
static void ctrl_status_in(usbd_device_t *dev);
static void ctrl_reply(usbd_device_t *dev, const uint8_t *data, uint16_t len, uint16_t wlength) {
    if (wlength == 0) { /* no data stage: the status stage follows at once */
        ctrl_status_in(dev);
        return;
    }
    if (len > wlength)
        len = wlength;
    dev->ctrl_data = data;
    dev->ctrl_left = len;
    /* A data stage shorter than wLength that ends on a full packet needs a ZLP to end it. */
    dev->ctrl_zlp = len < wlength && len % USBD_EP0_SIZE == 0;
    dev->ctrl_stage = USBD_CTRL_DATA_IN;
    ctrl_send_next(dev);
}

static void ctrl_status_in(usbd_device_t *dev) {
    dev->ctrl_stage = USBD_CTRL_STATUS_IN;
    dev->drv->ep_write(dev->drv->ctx, 0x80, NULL, 0);
}

static uint16_t string_desc(usbd_device_t *dev, uint8_t index) {
    const char *s;
    switch (index) {
        case 0:
            dev->ctrl_buf[0] = 4;
            dev->ctrl_buf[1] = USB_DT_STRING;
            put16(dev->ctrl_buf + 2, LANG_EN_US);
            return 4;
        case STR_MANUFACTURER:
            s = dev->cfg.manufacturer;
            break;
        case STR_PRODUCT:
            s = dev->cfg.product;
            break;
        case STR_SERIAL:
            s = dev->cfg.serial;
            break;
        case STR_INTERFACE:
            s = dev->cfg.interface_name;
            break;
        default:
            return 0;
    }
    if (s == NULL)
        return 0;
    size_t n = 0;
    while (s[n] && n < USBD_STRING_MAX) {
        put16(dev->ctrl_buf + 2 + 2 * n, (uint16_t)(unsigned char)s[n]);
        n++;
    }
    dev->ctrl_buf[0] = (uint8_t)(2u + 2u * n);
    dev->ctrl_buf[1] = USB_DT_STRING;
    return (uint16_t)(2u + 2u * n);
}

static bool get_descriptor(usbd_device_t *dev, uint16_t wvalue, uint16_t windex, uint16_t wlength) {
    uint8_t type = (uint8_t)(wvalue >> 8);
    uint8_t index = (uint8_t)wvalue;
    switch (type) {
        case USB_DT_DEVICE:
            if (index != 0)
                return false;
            ctrl_reply(dev, dev->dev_desc, sizeof(dev->dev_desc), wlength);
            return true;
        case USB_DT_CONFIGURATION:
            if (index != 0)
                return false;
            ctrl_reply(dev, dev->cfg_desc, CFG_DESC_LEN, wlength);
            return true;
        case USB_DT_BOS:
            if (index != 0)
                return false;
            ctrl_reply(dev, dev->bos_desc, BOS_DESC_LEN, wlength);
            return true;
        case USB_DT_STRING: {
            /* Index 0 lists the languages; other strings exist in US English only. */
            if (index != 0 && windex != LANG_EN_US)
                return false;
            uint16_t n = string_desc(dev, index);
            if (n == 0)
                return false;
            ctrl_reply(dev, dev->ctrl_buf, n, wlength);
            return true;
        }
        default:
            /* DEVICE_QUALIFIER and OTHER_SPEED: a full-speed-only device answers with STALL. */
            return false;
    }
}

static bool ep_valid(const usbd_device_t *dev, uint8_t ep) {
    if ((ep & 0x7Fu) == 0)
        return true;
    return dev->state == USBD_STATE_CONFIGURED && (ep == USBD_EP_BULK_IN || ep == USBD_EP_BULK_OUT);
}

static void set_halt(usbd_device_t *dev, uint8_t ep, bool halt) {
    if (ep == USBD_EP_BULK_IN) {
        dev->halt_in = halt;
        if (!halt) { /* a halted IN endpoint drops its packet; resend from the ring */
            dev->in_busy = false;
        }
    } else {
        dev->halt_out = halt;
    }
    dev->drv->ep_stall(dev->drv->ctx, ep, halt);
    if (!halt && ep == USBD_EP_BULK_OUT)
        dev->drv->ep_arm_out(dev->drv->ctx, USBD_EP_BULK_OUT, USBD_BULK_SIZE);
    if (!halt && ep == USBD_EP_BULK_IN)
        tx_kick(dev);
}

static bool standard_request(usbd_device_t *dev, uint8_t bm, uint8_t req, uint16_t wvalue,
                             uint16_t windex, uint16_t wlength) {
    uint8_t recip = bm & USB_REQ_RECIP_MASK;
    bool in = (bm & USB_REQ_DIR_IN) != 0;
    bool configured = dev->state == USBD_STATE_CONFIGURED;
    bool addressed = dev->state == USBD_STATE_ADDRESS || configured;

    /* No standard request of ours takes an OUT data stage. */
    if (!in && wlength != 0)
        return false;

    if (recip == USB_REQ_RECIP_DEVICE) {
        switch (req) {
            case USB_REQ_GET_STATUS:
                if (!in || wvalue != 0 || windex != 0 || wlength != 2 ||
                    dev->state == USBD_STATE_POWERED)
                    return false;
                dev->ctrl_buf[0] = 0; /* bus powered, remote wakeup disabled */
                dev->ctrl_buf[1] = 0;
                ctrl_reply(dev, dev->ctrl_buf, 2, wlength);
                return true;
            case USB_REQ_CLEAR_FEATURE:
            case USB_REQ_SET_FEATURE:
                /* Neither remote wakeup (not in bmAttributes) nor test mode (high speed). */
                return false;
            case USB_REQ_SET_ADDRESS:
                if (in || wvalue > 127 || windex != 0 || configured ||
                    dev->state == USBD_STATE_POWERED)
                    return false;
                dev->address = (uint8_t)wvalue;
                dev->state = wvalue ? USBD_STATE_ADDRESS : USBD_STATE_DEFAULT;
                dev->drv->set_address(dev->drv->ctx, dev->address);
                ctrl_status_in(dev);
                return true;
            case USB_REQ_GET_DESCRIPTOR:
                if (!in || dev->state == USBD_STATE_POWERED)
                    return false;
                return get_descriptor(dev, wvalue, windex, wlength);
            case USB_REQ_GET_CONFIGURATION:
                if (!in || wvalue != 0 || windex != 0 || wlength != 1 || !addressed)
                    return false;
                dev->ctrl_buf[0] = dev->configuration;
                ctrl_reply(dev, dev->ctrl_buf, 1, wlength);
                return true;
            case USB_REQ_SET_CONFIGURATION:
                if (in || windex != 0 || !addressed || (wvalue != 0 && wvalue != 1))
                    return false;
                if (wvalue == 0) {
                    close_bulk(dev);
                    dev->state = USBD_STATE_ADDRESS;
                } else {
                    /* Selecting the configuration again resets the endpoints, too. */
                    close_bulk(dev);
                    dev->configuration = 1;
                    dev->state = USBD_STATE_CONFIGURED;
                    open_bulk(dev);
                    if (dev->ev.on_link)
                        dev->ev.on_link(dev->ev.ctx, true);
                }
                ctrl_status_in(dev);
                return true;
            default: /* SET_DESCRIPTOR (optional) and anything unknown */
                return false;
        }
    }

    if (recip == USB_REQ_RECIP_INTERFACE) {
        if (!configured || windex != 0)
            return false;
        switch (req) {
            case USB_REQ_GET_STATUS:
                if (!in || wvalue != 0 || wlength != 2)
                    return false;
                dev->ctrl_buf[0] = 0;
                dev->ctrl_buf[1] = 0;
                ctrl_reply(dev, dev->ctrl_buf, 2, wlength);
                return true;
            case USB_REQ_GET_INTERFACE:
                if (!in || wvalue != 0 || wlength != 1)
                    return false;
                dev->ctrl_buf[0] = 0;
                ctrl_reply(dev, dev->ctrl_buf, 1, wlength);
                return true;
            case USB_REQ_SET_INTERFACE:
                if (in || wvalue != 0)
                    return false;
                /* The only alternate setting: reset the endpoints' toggles and halts. */
                dev->drv->ep_stall(dev->drv->ctx, USBD_EP_BULK_IN, false);
                dev->drv->ep_stall(dev->drv->ctx, USBD_EP_BULK_OUT, false);
                dev->halt_in = dev->halt_out = false;
                ctrl_status_in(dev);
                return true;
            default: /* no interface features */
                return false;
        }
    }

    if (recip == USB_REQ_RECIP_ENDPOINT) {
        uint8_t ep = (uint8_t)windex;
        if ((windex & 0xFF70u) != 0 || !addressed || !ep_valid(dev, ep))
            return false;
        switch (req) {
            case USB_REQ_GET_STATUS: {
                if (!in || wvalue != 0 || wlength != 2)
                    return false;
                bool halted = (ep == USBD_EP_BULK_IN && dev->halt_in) ||
                              (ep == USBD_EP_BULK_OUT && dev->halt_out);
                dev->ctrl_buf[0] = halted ? 1 : 0;
                dev->ctrl_buf[1] = 0;
                ctrl_reply(dev, dev->ctrl_buf, 2, wlength);
                return true;
            }
            case USB_REQ_CLEAR_FEATURE:
            case USB_REQ_SET_FEATURE:
                if (in || wvalue != USB_FEATURE_ENDPOINT_HALT)
                    return false;
                if ((ep & 0x7Fu) != 0)
                    set_halt(dev, ep, req == USB_REQ_SET_FEATURE);
                ctrl_status_in(dev);
                return true;
            default: /* SYNCH_FRAME: isochronous only */
                return false;
        }
    }
    return false;
}

static bool vendor_request(usbd_device_t *dev, uint8_t bm, uint8_t req, uint16_t wvalue,
                           uint16_t windex, uint16_t wlength) {
    (void)wvalue;
    if (bm != (USB_REQ_DIR_IN | USB_REQ_TYPE_VENDOR | USB_REQ_RECIP_DEVICE) ||
        req != USBD_MS_VENDOR_CODE || dev->state == USBD_STATE_POWERED)
        return false;
    if (windex != MS_OS_20_DESCRIPTOR_INDEX)
        return false; /* MS_OS_20_SET_ALT_ENUMERATION: no alternate enumeration */
    ctrl_reply(dev, dev->msos_desc, MSOS_DESC_LEN, wlength);
    return true;
}

void usbd_setup(usbd_device_t *dev, const uint8_t setup[8]) {
    uint8_t bm = setup[0];
    uint8_t req = setup[1];
    uint16_t wvalue = (uint16_t)(setup[2] | (setup[3] << 8));
    uint16_t windex = (uint16_t)(setup[4] | (setup[5] << 8));
    uint16_t wlength = (uint16_t)(setup[6] | (setup[7] << 8));
    dev->stats.setups++;
    dev->ctrl_stage = USBD_CTRL_IDLE;
    dev->ctrl_left = 0;
    dev->ctrl_zlp = false;
    bool ok = false;
    switch (bm & USB_REQ_TYPE_MASK) {
        case USB_REQ_TYPE_STANDARD:
            ok = standard_request(dev, bm, req, wvalue, windex, wlength);
            break;
        case USB_REQ_TYPE_VENDOR:
            ok = vendor_request(dev, bm, req, wvalue, windex, wlength);
            break;
        default: /* no class requests */
            break;
    }
    if (!ok)
        ctrl_stall(dev);
}

void usbd_in_done(usbd_device_t *dev, uint8_t ep) {
    if (ep == 0x80) {
        switch (dev->ctrl_stage) {
            case USBD_CTRL_DATA_IN:
                if (dev->ctrl_left > 0) {
                    ctrl_send_next(dev);
                } else if (dev->ctrl_zlp) {
                    dev->ctrl_zlp = false;
                    dev->drv->ep_write(dev->drv->ctx, 0x80, NULL, 0);
                } else {
                    dev->ctrl_stage = USBD_CTRL_STATUS_OUT;
                    dev->drv->ep_arm_out(dev->drv->ctx, 0x00, 0);
                }
                break;
            case USBD_CTRL_STATUS_IN:
                dev->ctrl_stage = USBD_CTRL_IDLE;
                break;
            default:
                break;
        }
        return;
    }
    if (ep == USBD_EP_BULK_IN && dev->state == USBD_STATE_CONFIGURED) {
        dev->in_busy = false;
        bool refused = dev->tx_refused;
        tx_kick(dev);
        if (refused && ring_space(&dev->tx) > 0) {
            dev->tx_refused = false;
            if (dev->ev.on_tx_ready)
                dev->ev.on_tx_ready(dev->ev.ctx);
        }
    }
}

void usbd_out(usbd_device_t *dev, uint8_t ep, const uint8_t *data, uint16_t len) {
    if (ep == 0x00) {
        /* Only the status stage of an IN transfer is expected here (no OUT data requests). */
        if (dev->ctrl_stage == USBD_CTRL_STATUS_OUT)
            dev->ctrl_stage = USBD_CTRL_IDLE;
        return;
    }
    if (ep != USBD_EP_BULK_OUT || dev->state != USBD_STATE_CONFIGURED || dev->halt_out)
        return;
    dev->stats.rx_bytes += len;
    if (len > 0 && dev->ev.on_rx)
        dev->ev.on_rx(dev->ev.ctx, data, len);
    dev->drv->ep_arm_out(dev->drv->ctx, USBD_EP_BULK_OUT, USBD_BULK_SIZE);
}
