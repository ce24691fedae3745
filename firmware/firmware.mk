# Firmware: the hardware-independent core (firmware/core), the HAL contract (firmware/hal) and
# the host simulation port (firmware/port/sim). The board ports (stm32f4.mk, qemu.mk) compile
# FW_CORE_SRCS with their own flags, or link $(FW_CORE_ARM_LIB).
#
#   $(BUILD)/bin/fringe-trigger-sim           the core as a Linux process
#   $(BUILD)/lib/arm/libfringe_core.a         the core for Cortex-M4 (no port)
#   $(BUILD)/tests/firmware/test_*            cmocka units on a fake HAL (plain and ASan+UBSan)
#   $(BUILD)/tests/firmware/fw_conformance    protocol conformance client (--connect PATH)

FW_INC          := -Ifirmware -Icommon/include
FW_CFLAGS       := -std=c11 $(C_WARN) $(OPT) -MMD -MP $(FW_INC)
FW_CORE_SRCS    := $(wildcard firmware/core/*.c)
FW_SIM_SRCS     := $(wildcard firmware/port/sim/*.c)

FW_CORE_OBJS    := $(patsubst firmware/%.c,$(BUILD)/obj/fw/%.o,$(FW_CORE_SRCS))
FW_CORE_SAN_OBJS:= $(patsubst firmware/%.c,$(BUILD)/obj/fw-san/%.o,$(FW_CORE_SRCS))
FW_CORE_ARM_OBJS:= $(patsubst firmware/%.c,$(BUILD)/obj/fw-arm/%.o,$(FW_CORE_SRCS))
FW_SIM_OBJS     := $(patsubst firmware/%.c,$(BUILD)/obj/fw/%.o,$(FW_SIM_SRCS))
FW_CORE_LIB     := $(BUILD)/lib/libfringe_core.a
FW_CORE_SAN_LIB := $(BUILD)/lib/libfringe_core_san.a
FW_CORE_ARM_LIB := $(BUILD)/lib/arm/libfringe_core.a
FW_SIM_BIN      := $(BUILD)/bin/fringe-trigger-sim

$(BUILD)/obj/fw/%.o: firmware/%.c
	@mkdir -p $(@D)
	$(CC) $(FW_CFLAGS) -c $< -o $@
$(BUILD)/obj/fw-san/%.o: firmware/%.c
	@mkdir -p $(@D)
	$(CC) $(FW_CFLAGS) -O1 $(SAN_FLAGS) -c $< -o $@
$(BUILD)/obj/fw-arm/%.o: firmware/%.c
	@mkdir -p $(@D)
	$(ARM_CC) -std=c11 $(C_WARN) -MMD -MP $(FW_INC) $(ARM_COMMON_FLAGS) -c $< -o $@

# The sim port is POSIX code: it needs _GNU_SOURCE facilities (pty, accept4).
$(BUILD)/obj/fw/port/sim/%.o: firmware/port/sim/%.c
	@mkdir -p $(@D)
	$(CC) -std=gnu11 $(C_WARN) $(OPT) -MMD -MP $(FW_INC) -c $< -o $@

$(FW_CORE_LIB): $(FW_CORE_OBJS)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^
$(FW_CORE_SAN_LIB): $(FW_CORE_SAN_OBJS)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^
$(FW_CORE_ARM_LIB): $(FW_CORE_ARM_OBJS)
	@mkdir -p $(@D)
	rm -f $@ && arm-none-eabi-ar rcs $@ $^

$(FW_SIM_BIN): $(FW_SIM_OBJS) $(FW_CORE_LIB) $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CC) -o $@ $(FW_SIM_OBJS) $(FW_CORE_LIB) $(COMMON_HOST_LIB) -lutil

ALL_TARGETS += $(FW_SIM_BIN) $(FW_CORE_ARM_LIB)

# ---- tests ----
# Unit tests on the fake HAL: tests/firmware/test_*.c (the board port's test_usb*/test_flash*
# have their own rules), each built plain and with ASan+UBSan.
FW_TEST_SRCS    := $(filter-out tests/firmware/test_usb% tests/firmware/test_flash%,\
                     $(wildcard tests/firmware/test_*.c))
FW_TEST_BINS    := $(patsubst tests/firmware/%.c,$(BUILD)/tests/firmware/%,$(FW_TEST_SRCS))
FW_TEST_SAN     := $(patsubst tests/firmware/%.c,$(BUILD)/tests/firmware-san/%_san,$(FW_TEST_SRCS))
FW_TEST_CFLAGS  := -std=c11 -Wall -Wextra -Werror -Wshadow -g $(FW_INC) -Itests
FW_FAKE_SRCS    := tests/firmware/fake_hal.c
FW_CLIENT_SRCS  := tests/firmware/fw_client.c

$(BUILD)/tests/firmware/test_%: tests/firmware/test_%.c $(FW_FAKE_SRCS) tests/firmware/fake_hal.h \
                                $(FW_CORE_LIB) $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CC) $(FW_TEST_CFLAGS) -O1 -o $@ $< $(FW_FAKE_SRCS) $(FW_CORE_LIB) $(COMMON_HOST_LIB) -lcmocka
$(BUILD)/tests/firmware-san/test_%_san: tests/firmware/test_%.c $(FW_FAKE_SRCS) tests/firmware/fake_hal.h \
                                        $(FW_CORE_SAN_LIB) $(COMMON_SAN_LIB)
	@mkdir -p $(@D)
	$(CC) $(FW_TEST_CFLAGS) -O1 $(SAN_FLAGS) -o $@ $< $(FW_FAKE_SRCS) $(FW_CORE_SAN_LIB) \
	  $(COMMON_SAN_LIB) -lcmocka

FW_CONFORMANCE  := $(BUILD)/tests/firmware/fw_conformance
FW_VCD_CHECK    := $(BUILD)/tests/firmware/fw_vcd_check
$(FW_CONFORMANCE): tests/firmware/fw_conformance.c $(FW_CLIENT_SRCS) tests/firmware/fw_client.h tests/firmware/fw_scenarios.h \
                   $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CC) -std=gnu11 -Wall -Wextra -Werror -g -O1 $(FW_INC) -Itests -o $@ $< $(FW_CLIENT_SRCS) \
	  $(COMMON_HOST_LIB) -lpthread
$(FW_VCD_CHECK): tests/firmware/fw_vcd_check.c tests/firmware/fw_scenarios.h
	@mkdir -p $(@D)
	$(CC) -std=gnu11 -Wall -Wextra -Werror -g -O1 -Itests/firmware -o $@ $<

FW_TEST_SCRIPTS := $(wildcard tests/firmware/run_sim_*.sh)
TEST_DEPS += $(FW_TEST_BINS) $(FW_TEST_SAN) $(FW_SIM_BIN) \
             $(if $(wildcard tests/firmware/fw_conformance.c),$(FW_CONFORMANCE)) \
             $(if $(wildcard tests/firmware/fw_vcd_check.c),$(FW_VCD_CHECK))
TEST_BINS += $(FW_TEST_BINS) $(FW_TEST_SAN) $(FW_TEST_SCRIPTS)

# ---- bench ----
FW_BENCH_BIN := $(BUILD)/bench/bench_fw_throughput
$(FW_BENCH_BIN): tests/bench/bench_fw_throughput.c $(FW_CLIENT_SRCS) tests/firmware/fw_client.h \
                 $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CC) -std=gnu11 -Wall -Wextra -Werror -O2 $(FW_INC) -Itests -o $@ $< $(FW_CLIENT_SRCS) \
	  $(COMMON_HOST_LIB)
.PHONY: bench-fw
bench-fw: $(FW_BENCH_BIN) $(FW_SIM_BIN)
	@echo "=== $(FW_BENCH_BIN)"
	@$(FW_BENCH_BIN) --sim $(FW_SIM_BIN)
ifneq ($(wildcard tests/bench/bench_fw_throughput.c),)
BENCH_TARGETS += bench-fw
endif

-include $(FW_CORE_OBJS:.o=.d) $(FW_CORE_SAN_OBJS:.o=.d) $(FW_CORE_ARM_OBJS:.o=.d) $(FW_SIM_OBJS:.o=.d)
