# Native-side targets of the arm64 (Raspberry-Pi-class) build; included in every build. Each one
# prepares what it needs (cross tools, sysroot, the native CLI) and calls `$(MAKE) ARCH=arm64 ...`.
#
#   make sysroot-arm64   install g++-aarch64-linux-gnu and qemu-user when missing, assemble
#                        build/arm64/sysroot (tools/arm64-sysroot.sh; quick once done)
#   make host-arm64      cross-build build/arm64/bin/{fringe,fringed} and build/arm64/tests/host/*
#   make test-arm64      run the arm64 host unit tests under qemu-aarch64, then decode a small render
#                        under emulation (cpu-ref and OpenCL/PoCL) and compare with the native decode
#   make package-arm64   build/arm64/fringe_<version>_arm64.deb (tools/package-arm64.sh)
#   make bench-arm64     Pi 5 decode throughput estimate from native instruction counts
#   make clean-arm64     remove the arm64 build outputs, keeping the sysroot
#
# ARM64_OPENCL=no leaves the OpenCL decode out of test-arm64 (PoCL compiles its kernels under
# emulation, about a minute when its cache is cold).

ARM64_DIR        := build/arm64
ARM64_OPENCL     ?= yes
ARM64_SUBMAKE    := $(MAKE) --no-print-directory
# Native programs test-arm64 needs: the CLI renders the test scene and gives the reference decode;
# the daemon and the firmware sim are what the host tests test_daemon / test_scan start (by their
# native paths: qemu-user cannot start an arm64 child program, so those arm64 tests drive the
# native daemon and sim).
ARM64_NATIVE_BINS := build/bin/fringe \
                     $(if $(wildcard host/app/fringed/*.cpp),build/bin/fringed) \
                     $(if $(wildcard firmware/port/sim/*.c),build/bin/fringe-trigger-sim)

.PHONY: toolchain-arm64 sysroot-arm64 host-arm64 native-cli-arm64 test-arm64 package-arm64 \
        bench-arm64 clean-arm64

toolchain-arm64:
	@tools/arm64-sysroot.sh toolchain

sysroot-arm64: toolchain-arm64
	@tools/arm64-sysroot.sh sysroot $(ARM64_DIR)/sysroot

host-arm64: sysroot-arm64
	@$(ARM64_SUBMAKE) ARCH=arm64 -j$(JOBS) host

native-cli-arm64:
	@tools/deps.sh
	@$(ARM64_SUBMAKE) ARCH=native -j$(JOBS) $(ARM64_NATIVE_BINS)

# The sub-makes keep the order (sysroot, builds, then the runs) even under -j.
test-arm64:
	@$(ARM64_SUBMAKE) host-arm64
	@$(ARM64_SUBMAKE) native-cli-arm64
	@tests/arm64/run-unit.sh
	@tests/arm64/compare-decode.sh --opencl $(ARM64_OPENCL)

package-arm64:
	@$(ARM64_SUBMAKE) host-arm64
	@tools/package-arm64.sh

bench-arm64:
	@$(ARM64_SUBMAKE) host-arm64
	@$(ARM64_SUBMAKE) native-cli-arm64
	@tests/arm64/estimate-pi5.sh

clean-arm64:
	rm -rf $(filter-out $(ARM64_DIR)/sysroot $(ARM64_DIR)/sysroot-apt,$(wildcard $(ARM64_DIR)/*))
