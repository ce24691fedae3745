# STM32F405/407 board port: build/firmware/stm32f4/fringe-trigger.{elf,bin,hex} (+ size report),
# the post-link image patcher, and the host unit tests of the port (USB core, timebase wraps).
#
#   link -> fringe-trigger.raw.bin -> fw_patch (length + CRC-32C into the image header)
#        -> fringe-trigger.bin; the patched header goes back into the .elf, the .hex is made
#           from that, so all three carry the same header.

STM32_DIR      := firmware/port/stm32f4
STM32_OUT      := $(BUILD)/firmware/stm32f4
STM32_PORT_SRCS:= $(wildcard $(STM32_DIR)/*.c) firmware/usb/usbd.c
STM32_LD       := $(STM32_DIR)/stm32f4.ld
STM32_CFLAGS   := -std=c11 $(C_WARN) -MMD -MP -Ifirmware -Icommon/include -I$(BUILD)/gen/fw \
                  $(ARM_COMMON_FLAGS)
STM32_LDFLAGS  := $(ARM_CPU_FLAGS) -nostartfiles -nostdlib -Wl,--gc-sections \
                  -Wl,--no-warn-rwx-segments
STM32_LIBS     := -Wl,--start-group $(FW_CORE_ARM_LIB) $(COMMON_ARM_LIB) -lc_nano -lgcc -Wl,--end-group
FW_PATCH       := $(BUILD)/bin/fw_patch
FW_BUILD_HDR   := $(BUILD)/gen/fw/fw_build.h

# Build identity: FRINGE_BUILD_ID (first 8 hex digits of the commit) and FRINGE_BUILD_STRING;
# the header is rewritten only when they change.
FW_GIT_ID      := $(shell git rev-parse --short=8 HEAD 2>/dev/null || echo 00000000)
FW_GIT_DIRTY   := $(shell git diff --quiet HEAD -- firmware common 2>/dev/null || echo +)
.PHONY: fw-build-id-force
$(FW_BUILD_HDR): fw-build-id-force
	@mkdir -p $(@D)
	@printf '#define FRINGE_BUILD_ID 0x%su\n#define FRINGE_BUILD_STRING "fringe-trigger %s%s"\n' \
	  '$(FW_GIT_ID)' '$(FW_GIT_ID)' '$(FW_GIT_DIRTY)' > $@.tmp
	@cmp -s $@.tmp $@ && rm -f $@.tmp || mv $@.tmp $@

STM32_OBJS     := $(patsubst %.c,$(BUILD)/obj/fw-stm32f4/%.o,$(STM32_PORT_SRCS))
$(BUILD)/obj/fw-stm32f4/%.o: %.c $(FW_BUILD_HDR)
	@mkdir -p $(@D)
	$(ARM_CC) $(STM32_CFLAGS) -include $(FW_BUILD_HDR) -c $< -o $@

$(FW_PATCH): $(STM32_DIR)/tools/fw_patch.c $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CC) -std=c99 -Wall -Wextra -Werror -O2 -Icommon/include -o $@ $< $(COMMON_HOST_LIB)

$(STM32_OUT)/fringe-trigger.elf $(STM32_OUT)/fringe-trigger.bin $(STM32_OUT)/fringe-trigger.hex &: \
		$(STM32_OBJS) $(STM32_LD) $(FW_CORE_ARM_LIB) $(COMMON_ARM_LIB) $(FW_PATCH)
	@mkdir -p $(STM32_OUT)
	$(ARM_CC) $(STM32_LDFLAGS) -T $(STM32_LD) -Wl,-Map,$(STM32_OUT)/fringe-trigger.map \
	  -o $(STM32_OUT)/fringe-trigger.unpatched.elf $(STM32_OBJS) $(STM32_LIBS)
	$(ARM_OBJCOPY) -O binary $(STM32_OUT)/fringe-trigger.unpatched.elf $(STM32_OUT)/fringe-trigger.raw.bin
	$(FW_PATCH) $(STM32_OUT)/fringe-trigger.raw.bin $(STM32_OUT)/fringe-trigger.bin --target stm32f4
	dd if=$(STM32_OUT)/fringe-trigger.bin of=$(STM32_OUT)/image_header.bin bs=64 skip=8 count=1 status=none
	$(ARM_OBJCOPY) --update-section .image_header=$(STM32_OUT)/image_header.bin \
	  $(STM32_OUT)/fringe-trigger.unpatched.elf $(STM32_OUT)/fringe-trigger.elf
	$(ARM_OBJCOPY) -O ihex $(STM32_OUT)/fringe-trigger.elf $(STM32_OUT)/fringe-trigger.hex
	$(ARM_SIZE) $(STM32_OUT)/fringe-trigger.elf | tee $(STM32_OUT)/size.txt

FIRMWARE_TARGETS += $(STM32_OUT)/fringe-trigger.elf $(STM32_OUT)/fringe-trigger.bin \
                    $(STM32_OUT)/fringe-trigger.hex

# ---- host unit tests of the port (plain and ASan+UBSan) ----
PORT_TEST_CFLAGS := -std=c11 -Wall -Wextra -Werror -Wshadow -g -O1 -Ifirmware -Itests
PORT_TESTS       := $(BUILD)/tests/port/test_usb_core $(BUILD)/tests/port/test_usb_core_san \
                    $(BUILD)/tests/port/test_timebase $(BUILD)/tests/port/test_timer
USB_CORE_SRCS    := firmware/usb/usbd.c firmware/core/ring.c
USB_CORE_HDRS    := firmware/usb/usbd.h firmware/usb/usb_std.h firmware/core/ring.h
$(BUILD)/tests/port/test_usb_core: tests/firmware/test_usb_core.c $(USB_CORE_SRCS) $(USB_CORE_HDRS)
	@mkdir -p $(@D)
	$(CC) $(PORT_TEST_CFLAGS) -o $@ tests/firmware/test_usb_core.c $(USB_CORE_SRCS) -lcmocka
$(BUILD)/tests/port/test_usb_core_san: tests/firmware/test_usb_core.c $(USB_CORE_SRCS) $(USB_CORE_HDRS)
	@mkdir -p $(@D)
	$(CC) $(PORT_TEST_CFLAGS) $(SAN_FLAGS) -o $@ tests/firmware/test_usb_core.c $(USB_CORE_SRCS) -lcmocka
# timer.c on a fake register file (FRINGE_REGS_FAKE routes REG32 / REG8 to the test), ASan+UBSan.
$(BUILD)/tests/port/test_timer: $(STM32_DIR)/tests/test_timer.c $(STM32_DIR)/timer.c $(STM32_DIR)/pins.h \
		$(STM32_DIR)/regs.h $(STM32_DIR)/board.h $(STM32_DIR)/timebase.h
	@mkdir -p $(@D)
	$(CC) $(PORT_TEST_CFLAGS) $(SAN_FLAGS) -DFRINGE_REGS_FAKE -o $@ $< $(STM32_DIR)/timer.c -lcmocka
$(BUILD)/tests/port/test_timebase: $(STM32_DIR)/tests/test_timebase.c $(STM32_DIR)/timebase.h
	@mkdir -p $(@D)
	$(CC) $(PORT_TEST_CFLAGS) $(SAN_FLAGS) -o $@ $< -lcmocka

TEST_DEPS += $(PORT_TESTS) $(FW_PATCH)
TEST_BINS += $(PORT_TESTS)

-include $(STM32_OBJS:.o=.d)
