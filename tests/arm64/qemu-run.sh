#!/usr/bin/env bash
# Runs a program of the arm64 cross build under qemu-aarch64, the sysroot standing in for the board's
# root file system:  tests/arm64/qemu-run.sh PROGRAM [ARGS...]
#
# FRINGE_ARM64_SYSROOT (default build/arm64/sysroot) is the sysroot. For OpenCL through PoCL two
# things of the emulation are worked around:
#  - qemu-user redirects open() into the -L root but not faccessat(), with which PoCL checks that its
#    kernel library exists; so the guest loads its libraries from the sysroot's real (host) path,
#    and PoCL, which finds its data relative to libpocl.so, then looks where the files really are;
#  - PoCL links each compiled kernel with an external `ld`: tests/arm64/pocl-bin/ld, the host's
#    aarch64 cross linker pointed at the sysroot.
# PoCL's kernel cache goes to POCL_CACHE_DIR (default build/arm64/pocl-cache).
# qemu-user cannot start an arm64 child program, so tests that run the CLI (test_decode,
# test_render_io) get the native one through FRINGE_BIN, as the daemon tests use the native
# daemon; the arm64 CLI itself is run by compare-decode.sh.
# FRINGE_TEST_TIME_SCALE (default 5) stretches the wall-clock budgets of tests that have them.
# FRINGE_QEMU_PLUGIN, when set, is passed to qemu as -plugin (e.g. the instruction counter
# tests/arm64/insn_count.c, see estimate-pi5.sh).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
[ $# -ge 1 ] || {
    echo "qemu-run: usage: $0 PROGRAM [ARGS...]" >&2
    exit 2
}
sysroot=${FRINGE_ARM64_SYSROOT:-$repo/build/arm64/sysroot}
[ -e "$sysroot/.fringe-sysroot-stamp" ] || {
    echo "qemu-run: no arm64 sysroot at $sysroot (run 'make sysroot-arm64')" >&2
    exit 2
}
sysroot=$(cd "$sysroot" && pwd)
command -v qemu-aarch64 >/dev/null || {
    echo "qemu-run: qemu-aarch64 not found (run 'make sysroot-arm64', which installs qemu-user)" >&2
    exit 2
}
[ -f "$1" ] || {
    echo "qemu-run: $1: no such program (run 'make ARCH=arm64 host')" >&2
    exit 2
}
# Native programs that emulated tests start get the host's environment back (the PATH below
# would hand the native PoCL the aarch64 linker).
native=$repo/build/arm64/native
mkdir -p "$native"
for p in fringe fringed; do
    printf '#!/bin/sh\nexec env -u LD_LIBRARY_PATH -u POCL_CACHE_DIR -u FRINGE_ARM64_SYSROOT PATH=/usr/local/bin:/usr/bin:/bin %s "$@"\n' \
        "$repo/build/bin/$p" >"$native/$p.tmp"
    chmod +x "$native/$p.tmp"
    mv "$native/$p.tmp" "$native/$p"
done
cache=${POCL_CACHE_DIR:-$repo/build/arm64/pocl-cache}
mkdir -p "$cache"
plugin=()
[ -n "${FRINGE_QEMU_PLUGIN:-}" ] && plugin=(-plugin "$FRINGE_QEMU_PLUGIN")
exec qemu-aarch64 "${plugin[@]+"${plugin[@]}"}" -L "$sysroot" \
    -E "LD_LIBRARY_PATH=$sysroot/usr/lib/aarch64-linux-gnu:$sysroot/lib/aarch64-linux-gnu" \
    -E "PATH=$here/pocl-bin:/usr/bin:/bin" \
    -E "FRINGE_ARM64_SYSROOT=$sysroot" \
    -E "FRINGE_BIN=${FRINGE_BIN:-$native/fringe}" \
    -E "FRINGE_DAEMON=${FRINGE_DAEMON:-$native/fringed}" \
    -E "FRINGE_TEST_TIME_SCALE=${FRINGE_TEST_TIME_SCALE:-5}" \
    -E "POCL_CACHE_DIR=$cache" \
    "$@"
