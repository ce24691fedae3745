# Host (C++17): library of every module under host/src/<module>/, the two programs, their tests.
# Conventions (no edits needed when adding files):
#   host/src/<module>/*.cpp      -> $(BUILD)/lib/libfringe_host.a
#   host/src/<module>/*.cl       -> embedded: `extern const char fringe_cl_<file>[];`, built by ocl::Runtime
#                                   (its `#include "module/x.h"` lines inlined: tools/embed-cl.sh)
#   host/app/fringe/*.cpp        -> $(BUILD)/bin/fringe   (subcommands register themselves)
#   host/app/fringed/*.cpp       -> $(BUILD)/bin/fringed
#   tests/support/*.cpp          -> $(BUILD)/lib/libfringe_testsupport.a: test doubles (the fake
#                                   trigger controller, simulated ROM bootloaders); tests only
#   tests/host/test_*.cpp        -> $(BUILD)/tests/host/test_*  (cmocka), run by `make test`
#   tests/bench/bench_*.cpp      -> $(BUILD)/bench/bench_*      run by `make bench`

HOST_PKGS      := opencv4 eigen3 libusb-1.0 libgpiod OpenCL libv4l2
HOST_OPT_PKGS  := libcamera
HOST_CXXFLAGS  := -std=c++17 $(OPT) $(CXX_WARN) -MMD -MP -Ihost/src -Icommon/include -I$(BUILD)/gen \
                  -DCL_TARGET_OPENCL_VERSION=120 -DCL_HPP_TARGET_OPENCL_VERSION=120 -DCL_HPP_MINIMUM_OPENCL_VERSION=120 \
                  $(shell $(PKG_CONFIG) --cflags $(HOST_PKGS) 2>/dev/null)
HOST_LIBS      := $(shell $(PKG_CONFIG) --libs $(HOST_PKGS) 2>/dev/null) -lcmocka -lpthread
ifneq ($(shell $(PKG_CONFIG) --exists libcamera 2>/dev/null && echo yes),)
HOST_CXXFLAGS  += -DFRINGE_HAVE_LIBCAMERA=1 $(shell $(PKG_CONFIG) --cflags libcamera)
HOST_LIBS      += $(shell $(PKG_CONFIG) --libs libcamera)
endif

HOST_SRCS      := $(wildcard host/src/*/*.cpp)
HOST_CL        := $(wildcard host/src/*/*.cl)
HOST_CL_GEN    := $(patsubst host/src/%.cl,$(BUILD)/gen/cl/%.cl.cpp,$(HOST_CL))
HOST_OBJS      := $(patsubst host/src/%.cpp,$(BUILD)/obj/host/%.o,$(HOST_SRCS)) \
                  $(patsubst $(BUILD)/gen/cl/%.cl.cpp,$(BUILD)/obj/host/cl/%.cl.o,$(HOST_CL_GEN))
HOST_LIB       := $(BUILD)/lib/libfringe_host.a

FRINGE_SRCS    := $(wildcard host/app/fringe/*.cpp)
FRINGED_SRCS   := $(wildcard host/app/fringed/*.cpp)
FRINGE_OBJS    := $(patsubst host/%.cpp,$(BUILD)/obj/host/%.o,$(FRINGE_SRCS))
FRINGED_OBJS   := $(patsubst host/%.cpp,$(BUILD)/obj/host/%.o,$(FRINGED_SRCS))

TEST_SUPPORT_SRCS := $(wildcard tests/support/*.cpp)
TEST_SUPPORT_OBJS := $(patsubst tests/support/%.cpp,$(BUILD)/obj/tests/support/%.o,$(TEST_SUPPORT_SRCS))
TEST_SUPPORT_LIB  := $(BUILD)/lib/libfringe_testsupport.a

HOST_TEST_SRCS := $(wildcard tests/host/test_*.cpp)
HOST_TEST_BINS := $(patsubst tests/host/%.cpp,$(BUILD)/tests/host/%,$(HOST_TEST_SRCS))
HOST_BENCH_SRCS:= $(wildcard tests/bench/bench_*.cpp)
HOST_BENCH_BINS:= $(patsubst tests/bench/%.cpp,$(BUILD)/bench/%,$(HOST_BENCH_SRCS))

$(BUILD)/obj/host/%.o: host/%.cpp
	@mkdir -p $(@D)
	$(CXX) $(HOST_CXXFLAGS) -c $< -o $@
$(BUILD)/obj/host/%.o: host/src/%.cpp
	@mkdir -p $(@D)
	$(CXX) $(HOST_CXXFLAGS) -c $< -o $@
# OpenCL C sources become a char array named after the file: foo_bar.cl -> fringe_cl_foo_bar
HOST_CL_HEADERS := $(wildcard host/src/*/*.h)
$(BUILD)/gen/cl/%.cl.cpp: host/src/%.cl tools/embed-cl.sh $(HOST_CL_HEADERS)
	@mkdir -p $(@D)
	tools/embed-cl.sh $< $@
$(BUILD)/obj/host/cl/%.cl.o: $(BUILD)/gen/cl/%.cl.cpp
	@mkdir -p $(@D)
	$(CXX) $(HOST_CXXFLAGS) -c $< -o $@

$(HOST_LIB): $(HOST_OBJS)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

$(BUILD)/obj/tests/support/%.o: tests/support/%.cpp
	@mkdir -p $(@D)
	$(CXX) $(HOST_CXXFLAGS) -Itests -c $< -o $@
$(TEST_SUPPORT_LIB): $(TEST_SUPPORT_OBJS)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

$(BUILD)/bin/fringe: $(FRINGE_OBJS) $(HOST_LIB) $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CXX) -o $@ $(FRINGE_OBJS) $(HOST_LIB) $(COMMON_HOST_LIB) $(HOST_LIBS)
$(BUILD)/bin/fringed: $(FRINGED_OBJS) $(HOST_LIB) $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CXX) -o $@ $(FRINGED_OBJS) $(HOST_LIB) $(COMMON_HOST_LIB) $(HOST_LIBS)

$(BUILD)/tests/host/%: tests/host/%.cpp $(TEST_SUPPORT_LIB) $(HOST_LIB) $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CXX) $(HOST_CXXFLAGS) -Itests -o $@ $< $(TEST_SUPPORT_LIB) $(HOST_LIB) $(COMMON_HOST_LIB) \
	    $(HOST_LIBS)
$(BUILD)/bench/%: tests/bench/%.cpp $(HOST_LIB) $(COMMON_HOST_LIB)
	@mkdir -p $(@D)
	$(CXX) $(HOST_CXXFLAGS) -Itests -o $@ $< $(HOST_LIB) $(COMMON_HOST_LIB) $(HOST_LIBS)

HOST_PROGRAMS :=
ifneq ($(FRINGE_SRCS),)
HOST_PROGRAMS += $(BUILD)/bin/fringe
endif
ifneq ($(FRINGED_SRCS),)
HOST_PROGRAMS += $(BUILD)/bin/fringed
endif
ALL_TARGETS   += $(HOST_PROGRAMS)
TEST_DEPS     += $(HOST_TEST_BINS)
TEST_BINS     += $(HOST_TEST_BINS)

# Everything of the host alone (programs and test binaries): what a cross build makes.
.PHONY: host host-tests
host: $(HOST_PROGRAMS) $(HOST_TEST_BINS)
host-tests: $(HOST_TEST_BINS)
	@tools/run-tests.sh $(BUILD)/test-results $(HOST_TEST_BINS)

.PHONY: bench-host
bench-host: $(HOST_BENCH_BINS)
	@for b in $(HOST_BENCH_BINS); do echo "=== $$b"; $$b || exit 1; done
BENCH_TARGETS += bench-host

-include $(HOST_OBJS:.o=.d) $(FRINGE_OBJS:.o=.d) $(FRINGED_OBJS:.o=.d) $(TEST_SUPPORT_OBJS:.o=.d)
