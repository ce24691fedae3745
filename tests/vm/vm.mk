# Real kernels in the loop (tests/vm/README.md): each tests/vm/test_vm_*.cpp is built like a host
# test and run inside Debian's own kernel under QEMU by tests/vm/vm-run.sh; `make test-vm` runs
# the whole set with its helper programs (tests/vm/run-all.sh); `make test` runs it last.
VM_TEST_SRCS := $(wildcard tests/vm/test_vm_*.cpp) tests/vm/usb_relay.cpp
VM_TEST_BINS := $(patsubst tests/vm/%.cpp,$(BUILD)/tests/vm/%,$(VM_TEST_SRCS))

$(BUILD)/tests/vm/%: tests/vm/%.cpp $(HOST_LIB) $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CXX) $(HOST_CXXFLAGS) -Itests -o $@ $< $(HOST_LIB) $(COMMON_HOST_LIB) $(HOST_LIBS)

.PHONY: test-vm vm-tests
vm-tests: $(VM_TEST_BINS)
test-vm: deps
	@$(MAKE) --no-print-directory -j$(JOBS) vm-tests $(HOST_PROGRAMS) $(BUILD)/bin/fringe-trigger-sim \
	  $(BUILD)/tests/firmware/fw_conformance
	@BUILD=$(BUILD) tests/vm/run-all.sh

# The controller's USB device core (firmware/usb/usbd.c and the ring it queues bulk IN in) built for Linux and served over
# USB/IP to the guest's vhci_hcd.
$(BUILD)/tests/vm/usbip_device: tests/vm/usbip_device.c firmware/usb/usbd.c firmware/usb/usbd.h \
  firmware/usb/usb_std.h firmware/core/ring.c firmware/core/ring.h
	@mkdir -p $(@D)
	$(CC) -std=c11 -O2 -g -Wall -Wextra -Werror -Ifirmware -o $@ tests/vm/usbip_device.c \
	  firmware/usb/usbd.c firmware/core/ring.c
VM_TEST_BINS += $(BUILD)/tests/vm/usbip_device

# Part of `make test` (1.5-2.5 minutes: one boot per line of run-all.sh).
TEST_DEPS += $(VM_TEST_BINS)
TEST_BINS += tests/vm/run-all.sh
