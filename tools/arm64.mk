# Cross build of the host for a Raspberry-Pi-class arm64 box (Pi 4/5, Debian 12 / Raspberry Pi OS).
# Included by the top Makefile when ARCH=arm64, before every fragment, so the fragments see the
# cross compilers, the sysroot's pkg-config and the separate build tree:
#
#   make ARCH=arm64 host          build/arm64/bin/{fringe,fringed} and build/arm64/tests/host/*
#
# The sysroot (Debian 12 arm64 -dev packages unpacked by tools/arm64-sysroot.sh) and the cross tools
# are prepared by `make sysroot-arm64` (tools/arm64-targets.mk); the native-side targets such as
# `make test-arm64` do that first. Warnings and flags are the native build's own (the fragments'
# C_WARN / CXX_WARN / OPT), only the compilers and the libraries they see change.

ARM64_BUILD   := build/arm64
ARM64_SYSROOT := $(CURDIR)/$(ARM64_BUILD)/sysroot
ARM64_CROSS   := aarch64-linux-gnu-
ARM64_MULTI   := aarch64-linux-gnu

BUILD := $(ARM64_BUILD)
CC    := $(ARM64_CROSS)gcc --sysroot=$(ARM64_SYSROOT)
CXX   := $(ARM64_CROSS)g++ --sysroot=$(ARM64_SYSROOT)
# pkg-config sees only the sysroot's .pc files and prefixes their -I/-L paths with the sysroot.
# (Passed inline: make 4.3 does not export variables to $(shell ...).)
PKG_CONFIG := PKG_CONFIG_SYSROOT_DIR=$(ARM64_SYSROOT) \
              PKG_CONFIG_LIBDIR=$(ARM64_SYSROOT)/usr/lib/$(ARM64_MULTI)/pkgconfig:$(ARM64_SYSROOT)/usr/share/pkgconfig \
              PKG_CONFIG_PATH= pkg-config

# A cross build without its sysroot or compilers would fail later with a confusing missing-header
# error; say what to run instead. (Only for goals that compile; `clean` and friends need neither.)
ARM64_NO_CHECK_GOALS := clean format format-check toolchain-arm64 sysroot-arm64 host-arm64 \
                        native-cli-arm64 test-arm64 package-arm64 bench-arm64 clean-arm64
ifneq ($(filter-out $(ARM64_NO_CHECK_GOALS),$(or $(MAKECMDGOALS),all)),)
ifeq ($(wildcard $(ARM64_SYSROOT)/.fringe-sysroot-stamp),)
$(error ARCH=arm64: no sysroot at $(ARM64_SYSROOT); run `make sysroot-arm64` first)
endif
ifeq ($(shell command -v $(ARM64_CROSS)g++ 2>/dev/null),)
$(error ARCH=arm64: $(ARM64_CROSS)g++ not found; run `make sysroot-arm64` (installs g++-aarch64-linux-gnu))
endif
endif
