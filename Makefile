# fringe: one entry point for everything.
#   make            build host binaries, the firmware sim and the ARM firmware images
#   make test       install what is missing, build, run every test (the CI command)
#   make demo       install, build, run the end-to-end demo on the sim bench
#   make bench      benchmarks (numbers, never pass/fail timing)
#   make firmware   the STM32F4 and QEMU images
#   make fuzz       run the libFuzzer targets for FUZZ_SECONDS each
#   make clean
#
# Each part owns a fragment (common/common.mk, firmware/firmware.mk, host/host.mk, ...)
# that appends to the target lists below; this file only wires them together.

SHELL := bash
.DEFAULT_GOAL := all
.SUFFIXES:
MAKEFLAGS += --no-builtin-rules

BUILD ?= build
ARCH  ?= native
JOBS  ?= $(shell nproc 2>/dev/null || echo 2)
FUZZ_SECONDS ?= 60
FUZZ_SMOKE_SECONDS ?= 10

CC      ?= cc
CXX     ?= c++
ifeq ($(origin CC),default)
CC := gcc
endif
ifeq ($(origin CXX),default)
CXX := g++
endif
PKG_CONFIG ?= pkg-config
ARM_CC  ?= arm-none-eabi-gcc
ARM_OBJCOPY ?= arm-none-eabi-objcopy
ARM_SIZE ?= arm-none-eabi-size

# Warnings: errors in firmware and common, clean in the host.
C_WARN   := -Wall -Wextra -Werror -Wshadow -Wundef -Wstrict-prototypes -Wmissing-prototypes \
            -Wpointer-arith -Wcast-align -Wconversion -Wno-sign-conversion
CXX_WARN := -Wall -Wextra -Werror=return-type
OPT      ?= -O2 -g

# Lists the fragments append to.
ALL_TARGETS      :=
TEST_DEPS        :=
BENCH_TARGETS    :=
FIRMWARE_TARGETS :=
FUZZ_TARGETS     :=
DEMO_TARGETS     :=
# Test binaries run by tools/run-tests.sh (in this order), and those run under sanitizers.
TEST_BINS        :=

# Cross builds of the host for the Pi-class box: `make ARCH=arm64 ...` (see tools/arm64.mk).
ifeq ($(ARCH),arm64)
include tools/arm64.mk
endif

-include common/common.mk
-include firmware/firmware.mk
-include firmware/port/stm32f4/stm32f4.mk
-include firmware/port/qemu/qemu.mk
-include host/host.mk
-include tests/tests.mk

-include tools/arm64-targets.mk

.PHONY: all test demo bench firmware fuzz clean deps format format-check run-tests
all: $(ALL_TARGETS) $(FIRMWARE_TARGETS)

deps:
	@tools/deps.sh

firmware: $(FIRMWARE_TARGETS)

# `make test`: install, build everything, run every test, summary last.
# The sub-make keeps deps first even under -j.
test: deps
	@$(MAKE) --no-print-directory -j$(JOBS) format-check all $(TEST_DEPS)
	@$(MAKE) --no-print-directory run-tests

run-tests: $(TEST_DEPS)
	@tools/run-tests.sh $(BUILD)/test-results $(TEST_BINS)

demo: deps
	@$(MAKE) --no-print-directory -j$(JOBS) all
	@$(MAKE) --no-print-directory $(DEMO_TARGETS)

bench: deps
	@$(MAKE) --no-print-directory -j$(JOBS) all
	@$(MAKE) --no-print-directory $(BENCH_TARGETS)

fuzz: $(FUZZ_TARGETS)

FORMAT_FILES = $(shell git ls-files -co --exclude-standard -- '*.c' '*.h' '*.cpp' '*.hpp' '*.cl' 2>/dev/null)
format:
	@clang-format -i $(FORMAT_FILES)
format-check:
	@tools/format-check.sh $(FORMAT_FILES)

clean:
	rm -rf $(BUILD) out
