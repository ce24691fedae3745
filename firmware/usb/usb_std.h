/* USB 2.0 chapter 9 constants (requests, descriptor types, features) plus the BOS and Microsoft
 * OS 2.0 descriptor constants the device core uses. Facts only, no code. */
#ifndef FRINGE_USB_STD_H
#define FRINGE_USB_STD_H

/* bmRequestType */
#define USB_REQ_DIR_IN 0x80u
#define USB_REQ_TYPE_MASK 0x60u
#define USB_REQ_TYPE_STANDARD 0x00u
#define USB_REQ_TYPE_CLASS 0x20u
#define USB_REQ_TYPE_VENDOR 0x40u
#define USB_REQ_RECIP_MASK 0x1Fu
#define USB_REQ_RECIP_DEVICE 0x00u
#define USB_REQ_RECIP_INTERFACE 0x01u
#define USB_REQ_RECIP_ENDPOINT 0x02u

/* bRequest (standard) */
#define USB_REQ_GET_STATUS 0x00u
#define USB_REQ_CLEAR_FEATURE 0x01u
#define USB_REQ_SET_FEATURE 0x03u
#define USB_REQ_SET_ADDRESS 0x05u
#define USB_REQ_GET_DESCRIPTOR 0x06u
#define USB_REQ_SET_DESCRIPTOR 0x07u
#define USB_REQ_GET_CONFIGURATION 0x08u
#define USB_REQ_SET_CONFIGURATION 0x09u
#define USB_REQ_GET_INTERFACE 0x0Au
#define USB_REQ_SET_INTERFACE 0x0Bu
#define USB_REQ_SYNCH_FRAME 0x0Cu

/* Descriptor types */
#define USB_DT_DEVICE 0x01u
#define USB_DT_CONFIGURATION 0x02u
#define USB_DT_STRING 0x03u
#define USB_DT_INTERFACE 0x04u
#define USB_DT_ENDPOINT 0x05u
#define USB_DT_DEVICE_QUALIFIER 0x06u
#define USB_DT_OTHER_SPEED_CONFIGURATION 0x07u
#define USB_DT_BOS 0x0Fu
#define USB_DT_DEVICE_CAPABILITY 0x10u

/* Feature selectors */
#define USB_FEATURE_ENDPOINT_HALT 0x00u
#define USB_FEATURE_DEVICE_REMOTE_WAKEUP 0x01u
#define USB_FEATURE_TEST_MODE 0x02u

/* Endpoint attributes */
#define USB_EP_TYPE_CONTROL 0x00u
#define USB_EP_TYPE_BULK 0x02u

/* Device capability types (BOS) */
#define USB_DC_PLATFORM 0x05u

/* Microsoft OS 2.0 descriptors (Microsoft OS 2.0 Descriptors Specification) */
#define MS_OS_20_DESCRIPTOR_INDEX 0x07u /* wIndex of the descriptor set request */
#define MS_OS_20_SET_ALT_ENUMERATION 0x08u
#define MS_OS_20_SET_HEADER_DESCRIPTOR 0x00u
#define MS_OS_20_FEATURE_COMPATIBLE_ID 0x03u
#define MS_OS_20_FEATURE_REG_PROPERTY 0x04u
#define MS_OS_20_REG_MULTI_SZ 0x07u
#define MS_OS_20_WINDOWS_8_1 0x06030000u

#endif
