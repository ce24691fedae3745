# common/: the wire protocol (C99, no heap). Built three ways: host library, host library with
# sanitizers (for the unit tests), and Cortex-M4 objects (compiled unchanged for the firmware).
COMMON_SRCS      := $(wildcard common/src/*.c)
COMMON_INC       := -Icommon/include
COMMON_CFLAGS    := -std=c99 $(C_WARN) $(OPT) -MMD -MP $(COMMON_INC)
SAN_FLAGS        := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
ARM_CPU_FLAGS    := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
ARM_COMMON_FLAGS := $(ARM_CPU_FLAGS) -ffreestanding -ffunction-sections -fdata-sections -Os -g

COMMON_OBJS      := $(patsubst common/src/%.c,$(BUILD)/obj/common/%.o,$(COMMON_SRCS))
COMMON_SAN_OBJS  := $(patsubst common/src/%.c,$(BUILD)/obj/common-san/%.o,$(COMMON_SRCS))
COMMON_ARM_OBJS  := $(patsubst common/src/%.c,$(BUILD)/obj/common-arm/%.o,$(COMMON_SRCS))
COMMON_HOST_LIB  := $(BUILD)/lib/libfringe_common.a
COMMON_SAN_LIB   := $(BUILD)/lib/libfringe_common_san.a
COMMON_ARM_LIB   := $(BUILD)/lib/arm/libfringe_common.a

$(BUILD)/obj/common/%.o: common/src/%.c
	@mkdir -p $(@D)
	$(CC) $(COMMON_CFLAGS) -c $< -o $@
$(BUILD)/obj/common-san/%.o: common/src/%.c
	@mkdir -p $(@D)
	$(CC) $(COMMON_CFLAGS) -O1 $(SAN_FLAGS) -c $< -o $@
$(BUILD)/obj/common-arm/%.o: common/src/%.c
	@mkdir -p $(@D)
	$(ARM_CC) -std=c99 $(C_WARN) -MMD -MP $(COMMON_INC) $(ARM_COMMON_FLAGS) -c $< -o $@

$(COMMON_HOST_LIB): $(COMMON_OBJS)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^
$(COMMON_SAN_LIB): $(COMMON_SAN_OBJS)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^
$(COMMON_ARM_LIB): $(COMMON_ARM_OBJS)
	@mkdir -p $(@D)
	rm -f $@ && arm-none-eabi-ar rcs $@ $^

# Unit tests: tests/common/test_*.c, each built plain and with ASan+UBSan.
COMMON_TEST_SRCS := $(wildcard tests/common/test_*.c)
COMMON_TEST_BINS := $(patsubst tests/common/%.c,$(BUILD)/tests/common/%,$(COMMON_TEST_SRCS))
COMMON_TEST_SAN  := $(patsubst tests/common/%.c,$(BUILD)/tests/common-san/%_san,$(COMMON_TEST_SRCS))
COMMON_TEST_CFLAGS := -std=c11 -Wall -Wextra -Werror -Wshadow -g $(COMMON_INC) -Itests \
                      -DFRINGE_VECTOR_DIR=\"$(CURDIR)/tests/vectors\" \
                      -DFRINGE_SPEC_FILE=\"$(CURDIR)/common/PROTOCOL.md\"

$(BUILD)/tests/common/%: tests/common/%.c tests/common/vectors.h $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CC) $(COMMON_TEST_CFLAGS) -O1 -o $@ $< $(COMMON_HOST_LIB) -lcmocka
$(BUILD)/tests/common-san/%_san: tests/common/%.c tests/common/vectors.h $(COMMON_SAN_LIB)
	@mkdir -p $(@D)
	$(CC) $(COMMON_TEST_CFLAGS) -O1 $(SAN_FLAGS) -o $@ $< $(COMMON_SAN_LIB) -lcmocka

# libFuzzer targets: tests/fuzz/fuzz_*.c (clang). `make fuzz` runs each for FUZZ_SECONDS;
# `make test` runs a smoke of FUZZ_SMOKE_SECONDS each.
FUZZ_SRCS := $(wildcard tests/fuzz/fuzz_*.c)
FUZZ_BINS := $(patsubst tests/fuzz/%.c,$(BUILD)/fuzz/%,$(FUZZ_SRCS))
$(BUILD)/fuzz/%: tests/fuzz/%.c $(COMMON_SRCS) $(wildcard common/include/fringe/*.h)
	@mkdir -p $(@D)
	clang -std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	  $(COMMON_INC) -Icommon/src -o $@ $< $(COMMON_SRCS)

.PHONY: fuzz-common
fuzz-common: $(FUZZ_BINS)
	@for f in $(FUZZ_BINS); do \
	  mkdir -p $(BUILD)/fuzz/corpus-$$(basename $$f); \
	  echo "=== $$f for $(FUZZ_SECONDS)s"; \
	  $$f -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 $(BUILD)/fuzz/corpus-$$(basename $$f) tests/vectors || exit 1; \
	done

ALL_TARGETS  += $(COMMON_HOST_LIB) $(COMMON_ARM_LIB)
TEST_DEPS    += $(COMMON_TEST_BINS) $(COMMON_TEST_SAN) $(FUZZ_BINS)
TEST_BINS    += $(COMMON_TEST_BINS) $(COMMON_TEST_SAN) tools/fuzz-smoke.sh
FUZZ_TARGETS += fuzz-common

-include $(COMMON_OBJS:.o=.d) $(COMMON_SAN_OBJS:.o=.d) $(COMMON_ARM_OBJS:.o=.d)
