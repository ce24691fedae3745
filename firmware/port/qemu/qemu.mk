# QEMU build: the same core and board port for netduinoplus2 (STM32F405) under
# qemu-system-arm 7.2, protocol on USART1: build/firmware/qemu/fringe-trigger.elf.
# What differs (FRINGE_BOARD_QEMU, firmware/port/stm32f4/board.h): no USB (OTG_FS is not
# modelled), no ROM bootloader, settings in RAM, and timers from firmware/port/qemu/ (QEMU's
# timer model has no compare/capture hardware). The RCC reads as zero: the clock code's
# timeouts take the HSI path there, as on a board whose crystal fails.
# `make test` boots it and runs the firmware conformance client against it (tests/qemu/).

QEMU_OUT       := $(BUILD)/firmware/qemu
QEMU_PORT_SRCS := $(filter-out $(STM32_DIR)/timer.c $(STM32_DIR)/usb_otg.c,$(wildcard $(STM32_DIR)/*.c)) \
                  $(wildcard firmware/port/qemu/*.c)
QEMU_OBJS      := $(patsubst %.c,$(BUILD)/obj/fw-qemu/%.o,$(QEMU_PORT_SRCS))
QEMU_ELF       := $(QEMU_OUT)/fringe-trigger.elf

$(BUILD)/obj/fw-qemu/%.o: %.c $(FW_BUILD_HDR)
	@mkdir -p $(@D)
	$(ARM_CC) $(STM32_CFLAGS) -DFRINGE_BOARD_QEMU=1 -include $(FW_BUILD_HDR) -c $< -o $@

$(QEMU_ELF): $(QEMU_OBJS) $(STM32_LD) $(FW_CORE_ARM_LIB) $(COMMON_ARM_LIB)
	@mkdir -p $(@D)
	$(ARM_CC) $(STM32_LDFLAGS) -T $(STM32_LD) -Wl,-Map,$(QEMU_OUT)/fringe-trigger.map \
	  -o $@ $(QEMU_OBJS) $(STM32_LIBS)
	$(ARM_SIZE) $@ | tee $(QEMU_OUT)/size.txt

QEMU_BOOT_CHECK := $(BUILD)/tests/qemu/qemu_boot_check
$(QEMU_BOOT_CHECK): tests/qemu/qemu_boot_check.c $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CC) -std=gnu11 -Wall -Wextra -Werror -g -O1 -Icommon/include -o $@ $< $(COMMON_HOST_LIB)

FIRMWARE_TARGETS += $(QEMU_ELF)
TEST_DEPS        += $(QEMU_ELF) $(QEMU_BOOT_CHECK)
TEST_BINS        += tests/qemu/run_qemu_conformance.sh
# The wrapper finds the build folder through $BUILD.
export BUILD

-include $(QEMU_OBJS:.o=.d)
