#!/usr/bin/env bash
# Boots the QEMU firmware image (build/firmware/qemu/fringe-trigger.elf) in qemu-system-arm
# (netduinoplus2) with USART1 on a UNIX-socket chardev, then runs against it
#   1. qemu_boot_check  (HELLO/INFO of the emulated board, PING, the reboot path), then
#   2. fw_conformance --connect SOCKET --target qemu  (the firmware conformance client)
# on the same QEMU (so the board has already survived a host that went away), and then
#   3. fw_conformance again on QEMU_BOOTS - 1 fresh boots (default 3 boots in all): the first run
#      after a boot (cold translation caches, the first alarm, the first steps) must be as exact
#      as any later one, with no OVERRUN; LATE steps are counted and printed.
# Each step has a hard time limit. QEMU never outlives this script: it is killed on every exit
# path (TERM, then KILL). Exit status 0 only when every step passed.
#
# Virtual time: QEMU_ICOUNT (default "-icount shift=auto") ties the emulated clock to executed
# instructions, so the emulated timer is steadier than the host clock. "shift=auto" still follows
# the host's speed, so a 2-core CI machine that deschedules QEMU can show a few LATE steps in
# one boot of three (seen: 9 of 64): LATE is reported, not failed, with either clock
# (QEMU_LATE_STRICT=1 requires 0 LATE, for a quiet machine); OVERRUN fails always. The core's
# own timing of the first steps is checked deterministically in tests/firmware/test_core_run.c.
set -u
BUILD=${BUILD:-build}
elf=$BUILD/firmware/qemu/fringe-trigger.elf
boot_check=$BUILD/tests/qemu/qemu_boot_check
conformance=${FW_CONFORMANCE:-$BUILD/tests/firmware/fw_conformance}
step_limit=${QEMU_STEP_TIMEOUT:-180}
boots=${QEMU_BOOTS:-3}
icount=${QEMU_ICOUNT--icount shift=auto}
timing_opt=(--late-allowed)
[ "${QEMU_LATE_STRICT:-0}" = 1 ] && timing_opt=()

tmp=$(mktemp -d "${TMPDIR:-/tmp}/fringe-qemu.XXXXXX")
sock=$tmp/usart1.sock
qpid=""

stop_qemu() {
    if [ -n "$qpid" ]; then
        if kill -0 "$qpid" 2>/dev/null; then
            kill -TERM "$qpid" 2>/dev/null
            for _ in 1 2 3 4 5 6 7 8 9 10; do
                kill -0 "$qpid" 2>/dev/null || break
                sleep 0.2
            done
            kill -KILL "$qpid" 2>/dev/null
        fi
        wait "$qpid" 2>/dev/null
        qpid=""
    fi
}
cleanup() {
    stop_qemu
    rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

fail() {
    echo "run_qemu_conformance: FAIL: $*" >&2
    if [ -s "$tmp/qemu.log" ]; then
        echo "--- qemu log:" >&2
        tail -n 20 "$tmp/qemu.log" >&2
    fi
    exit 1
}

command -v qemu-system-arm >/dev/null || fail "qemu-system-arm not installed (tools/deps.sh)"
[ -f "$elf" ] || fail "$elf missing (make firmware)"
[ -x "$boot_check" ] || fail "$boot_check missing (make $boot_check)"
[ -x "$conformance" ] || fail "$conformance missing: the conformance client is not built"

start_qemu() {
    rm -f "$sock"
    # shellcheck disable=SC2086
    qemu-system-arm -M netduinoplus2 -display none -monitor none \
        -chardev "socket,id=c0,path=$sock,server=on,wait=off" -serial chardev:c0 \
        $icount -kernel "$elf" </dev/null >"$tmp/qemu.log" 2>&1 &
    qpid=$!
    for _ in $(seq 1 100); do
        [ -S "$sock" ] && return 0
        kill -0 "$qpid" 2>/dev/null || fail "qemu-system-arm exited at start"
        sleep 0.1
    done
    fail "qemu-system-arm did not open $sock within 10 s"
}

echo "--- boot check"
start_qemu
timeout --kill-after=5 "$step_limit" "$boot_check" --connect "$sock"
rc=$?
[ $rc -eq 124 ] && fail "boot check timed out after ${step_limit}s"
[ $rc -eq 0 ] || fail "boot check failed (rc=$rc)"
kill -0 "$qpid" 2>/dev/null || fail "QEMU died during the boot check"

# Same QEMU: the board has answered, rebooted, answered again and lost its host once.
conformance_run() {
    echo "--- fw_conformance --target qemu (boot $1 of $boots, ${icount:-host clock})"
    timeout --kill-after=5 "$step_limit" "$conformance" --connect "$sock" --target qemu \
        "${timing_opt[@]}"
    rc=$?
    [ $rc -eq 124 ] && fail "fw_conformance timed out after ${step_limit}s (boot $1)"
    [ $rc -eq 0 ] || fail "fw_conformance failed (rc=$rc, boot $1)"
    kill -0 "$qpid" 2>/dev/null || fail "QEMU died during the conformance run (boot $1)"
}
conformance_run 1
for b in $(seq 2 "$boots"); do
    stop_qemu
    start_qemu
    conformance_run "$b"
done
stop_qemu
echo "run_qemu_conformance: passed ($boots boots)"
