// Inside the test VM (tests/vm/usb-vhci.sh): the controller's USB device core, served over
// USB/IP to vhci_hcd, read back through Linux's usbfs with libusb: the device and BOS
// descriptors, the Microsoft OS 2.0 descriptor set with the vendor request Windows sends, the
// strings, and a refused request (STALL) that leaves the device working.
#include <libusb-1.0/libusb.h>

#include <cstring>
#include <string>

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

namespace {

libusb_context *ctx;
libusb_device_handle *h;

int setup(void **) {
    if (libusb_init(&ctx) != 0)
        return -1;
    h = libusb_open_device_with_vid_pid(ctx, 0x1209, 0xF51F);
    if (!h)
        fail_msg("1209:f51f is not there (or cannot be opened through usbfs)");
    return 0;
}
int teardown(void **) {
    if (h)
        libusb_close(h);
    libusb_exit(ctx);
    return 0;
}

void test_device_descriptor(void **) {
    libusb_device_descriptor d{};
    assert_int_equal(libusb_get_device_descriptor(libusb_get_device(h), &d), 0);
    assert_int_equal(d.bcdUSB, 0x0201); // 2.01: has a BOS
    assert_int_equal(d.bMaxPacketSize0, 64);
    assert_int_equal(d.bNumConfigurations, 1);
    unsigned char s[128];
    assert_true(libusb_get_string_descriptor_ascii(h, d.iProduct, s, sizeof s) > 0);
    assert_string_equal(reinterpret_cast<char *>(s), "fringe trigger controller");
    libusb_config_descriptor *c = nullptr;
    assert_int_equal(libusb_get_active_config_descriptor(libusb_get_device(h), &c), 0);
    assert_int_equal(c->bNumInterfaces, 1);
    const auto &alt = c->interface[0].altsetting[0];
    assert_int_equal(alt.bInterfaceClass, 0xFF);
    assert_int_equal(alt.bNumEndpoints, 2);
    libusb_free_config_descriptor(c);
}

void test_msos20_descriptor_set(void **) {
    libusb_bos_descriptor *bos = nullptr;
    assert_int_equal(libusb_get_bos_descriptor(h, &bos), 0);
    static const unsigned char uuid[16] = {0xDF, 0x60, 0xDD, 0xD8, 0x89, 0x45, 0xC7, 0x4C,
                                           0x9C, 0xD2, 0x65, 0x9D, 0x9E, 0x64, 0x8A, 0x9F};
    int vendor_code = -1, total = 0;
    for (int i = 0; i < bos->bNumDeviceCaps; i++) {
        const libusb_bos_dev_capability_descriptor *cap = bos->dev_capability[i];
        if (cap->bDevCapabilityType != 0x05 || cap->bLength < 28) // platform capability
            continue;
        const unsigned char *p = cap->dev_capability_data; // bReserved, UUID, then the set info
        if (std::memcmp(p + 1, uuid, 16) != 0)
            continue;
        total = p[21] | (p[22] << 8);
        vendor_code = p[23];
    }
    libusb_free_bos_descriptor(bos);
    assert_int_equal(vendor_code, 0x20);
    assert_true(total > 10);
    // What Windows sends: bmRequestType 0xC0, bRequest = the vendor code, wIndex 7.
    unsigned char set[512];
    int n = libusb_control_transfer(h, 0xC0, static_cast<uint8_t>(vendor_code), 0, 7, set,
                                    static_cast<uint16_t>(total), 1000);
    assert_int_equal(n, total);
    assert_int_equal(set[0] | (set[1] << 8), 10);       // header length
    assert_int_equal(set[2] | (set[3] << 8), 0x0000);   // MS_OS_20_SET_HEADER_DESCRIPTOR
    assert_int_equal(set[8] | (set[9] << 8), total);    // wTotalLength
    assert_int_equal(set[12] | (set[13] << 8), 0x0003); // compatible id feature
    assert_memory_equal(set + 14, "WINUSB\0\0", 8);
}

void test_stall_then_works(void **) {
    unsigned char b[64];
    // An unknown vendor request is refused with STALL (LIBUSB_ERROR_PIPE) ...
    assert_int_equal(libusb_control_transfer(h, 0xC0, 0x55, 0, 0, b, sizeof b, 1000),
                     LIBUSB_ERROR_PIPE);
    // ... and the next request is answered normally.
    unsigned char s[128];
    libusb_device_descriptor d{};
    assert_int_equal(libusb_get_device_descriptor(libusb_get_device(h), &d), 0);
    assert_true(libusb_get_string_descriptor_ascii(h, d.iSerialNumber, s, sizeof s) > 0);
    assert_string_equal(reinterpret_cast<char *>(s), "FRINGEVM0001");
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_device_descriptor),
        cmocka_unit_test(test_msos20_descriptor_set),
        cmocka_unit_test(test_stall_then_works),
    };
    return cmocka_run_group_tests_name("vm_usb", tests, setup, teardown);
}
