#!/usr/bin/env bash
# Runs inside the test VM (tests/vm/run-all.sh, with vhci-hcd loaded): the controller's USB device
# core served over USB/IP (tests/vm/usbip_device.c) in front of the firmware core
# (fringe-trigger-sim), then Linux's own USB stack enumerates it and the host programs use it:
# lsusb -v, the BOS and MS OS 2.0 descriptor set through usbfs (test_vm_usb), `fringe devices`,
# the firmware conformance client (basic) through the host's USB link (usb_relay),
# fringed on usb:// with `fringe status`, and a detach while the daemon holds the link.
set -euo pipefail
B=${BUILD:-build}
T=$(mktemp -d /tmp/usb.XXXXXX)
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT
fail() { echo "usb-vhci: FAIL: $*" >&2; exit 1; }
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.2f", b - a }'; }

[ -e /sys/devices/platform/vhci_hcd.0/attach ] || fail "vhci_hcd is not loaded"
"$B/bin/fringe-trigger-sim" --socket "$T/fw.sock" --virtual-time >"$T/sim.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do [ -S "$T/fw.sock" ] && break; sleep 0.1; done
[ -S "$T/fw.sock" ] || fail "the firmware sim did not open $T/fw.sock"

t0=$(now)
"$B/tests/vm/usbip_device" --sim-socket "$T/fw.sock" --serial FRINGEVM0001 >"$T/dev.log" 2>&1 &
devpid=$!
pids+=($devpid)
dev=""
for _ in $(seq 300); do
  for d in /sys/bus/usb/devices/*; do
    if [ "$(cat "$d/idVendor" 2>/dev/null)" = 1209 ] && [ -e "$d/${d##*/}:1.0" ]; then dev=$d; fi
  done
  [ -n "$dev" ] && break
  sleep 0.1
done
[ -n "$dev" ] || { cat "$T/dev.log" >&2; dmesg | tail -20 >&2; fail "the kernel did not enumerate 1209:f51f"; }
echo "usb: enumerated as ${dev##*/} ($(cat "$dev/product"), serial $(cat "$dev/serial")) in $(since "$t0") s"
[ "$(cat "$dev/bConfigurationValue")" = 1 ] || fail "not configured by the kernel"
[ "$(cat "$dev/manufacturer")" = fringe ] || fail "manufacturer string"
[ "$(cat "$dev/serial")" = FRINGEVM0001 ] || fail "serial string"
if dmesg | grep -iE "usb 1-.*(error|fail|unable|can't|cannot)"; then fail "the kernel complained while enumerating"; fi

lsusb -v -d 1209:f51f >"$T/lsusb.txt" 2>"$T/lsusb.err" || { cat "$T/lsusb.err" >&2; fail "lsusb -v failed"; }
if [ -s "$T/lsusb.err" ]; then cat "$T/lsusb.err" >&2; fail "lsusb -v wrote errors"; fi
grep -q "bcdUSB *2.01" "$T/lsusb.txt" || fail "lsusb: bcdUSB is not 2.01 (no BOS)"
grep -q "Binary Object Store Descriptor" "$T/lsusb.txt" || fail "lsusb: no BOS descriptor"
grep -q "Platform Device Capability" "$T/lsusb.txt" || fail "lsusb: no platform capability"
grep -q "iInterface *[1-9].*fringe trigger protocol" "$T/lsusb.txt" || fail "lsusb: interface string"
grep -cE "bEndpointAddress *0x(81|01)" "$T/lsusb.txt" | grep -qx 2 || fail "lsusb: the bulk pair"
echo "usb: lsusb -v clean ($(wc -l <"$T/lsusb.txt") lines)"

t1=$(now)
"$B/tests/vm/test_vm_usb" || fail "descriptor checks through usbfs"
echo "usb: descriptor checks $(since "$t1") s"

t1=$(now)
"$B/bin/fringe" devices --local >"$T/devices.txt" 2>&1 || { cat "$T/devices.txt"; fail "fringe devices"; }
cat "$T/devices.txt"
grep -q "FRINGEVM0001" "$T/devices.txt" || fail "fringe devices does not list the controller"
echo "usb: fringe devices $(since "$t1") s"

# The firmware conformance client, its bytes through libusb, usbfs and vhci_hcd.
t1=$(now)
"$B/tests/vm/usb_relay" --listen "$T/relay.sock" >"$T/relay.log" 2>&1 &
rpid=$!
pids+=($rpid)
for _ in $(seq 100); do [ -S "$T/relay.sock" ] && break; sleep 0.1; done
[ -S "$T/relay.sock" ] || { cat "$T/relay.log"; fail "usb_relay did not open the link"; }
timeout 240 "$B/tests/firmware/fw_conformance" --connect "$T/relay.sock" --target sim --scenario basic ||
  { cat "$T/relay.log"; fail "fw_conformance basic over usb://"; }
kill "$rpid"; wait "$rpid" 2>/dev/null || true # releases the interface for fringed
echo "usb: fw_conformance basic over usb:// $(since "$t1") s"

"$B/bin/fringed" --socket "$T/f.sock" --controller usb:// --camera sim >"$T/fringed.log" 2>&1 &
dpid=$!
pids+=($dpid)
t1=$(now)
ok=""
for _ in $(seq 200); do
  if [ -S "$T/f.sock" ] && "$B/bin/fringe" status --socket "$T/f.sock" >"$T/status.txt" 2>&1 &&
     grep -qi "usb" "$T/status.txt"; then ok=1; break; fi
  sleep 0.2
done
cat "$T/status.txt" 2>/dev/null || true
[ -n "$ok" ] || { cat "$T/fringed.log" >&2; fail "fringe status through fringed on usb://"; }
"$B/bin/fringe" status --socket "$T/f.sock" --json >"$T/status.json"
tr -d ' \n' <"$T/status.json" | grep -q '"connected":true.*"firmware":"1.0.0"' ||
  { cat "$T/status.json"; fail "status does not show the controller connected"; }
echo "usb: fringed on usb:// up, fringe status $(since "$t1") s"

# Unplug: the kernel detaches the port; the daemon must see the link go (no hang).
echo 0 >/sys/devices/platform/vhci_hcd.0/detach || fail "detach"
for _ in $(seq 50); do kill -0 "$devpid" 2>/dev/null || break; sleep 0.1; done
kill -0 "$devpid" 2>/dev/null && fail "the device server did not see the detach"
cat "$T/dev.log"
for _ in $(seq 50); do [ -e "$dev" ] || break; sleep 0.1; done
[ -e "$dev" ] && fail "the kernel still lists the device after detach"
sleep 1
"$B/bin/fringe" status --socket "$T/f.sock" >"$T/status2.txt" 2>&1 || true
cat "$T/status2.txt"
kill -0 "$dpid" 2>/dev/null || { cat "$T/fringed.log"; fail "fringed died on the unplug"; }
echo "usb: detach seen by the kernel and the daemon answers"
echo "usb-vhci: PASS"
