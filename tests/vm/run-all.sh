#!/usr/bin/env bash
# `make test-vm`: every real-kernel test, one boot each, summary last.
# Each line: name | modules to load in the guest | program and arguments.
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT"
BUILD=${BUILD:-build}
RUN=tests/vm/vm-run.sh
TESTS=(
  "v4l2-vivid|vivid:n_devs=1,node_types=0x1|$BUILD/tests/vm/test_vm_v4l2"
  "usb-vhci|vhci-hcd|tests/vm/usb-vhci.sh"
)
pass=0 fail=0 failed=()
start=$(date +%s)
for t in "${TESTS[@]}"; do
  IFS='|' read -r name mods prog <<<"$t"
  echo "=== vm: $name"
  if "$RUN" --name "$name" --timeout "${FRINGE_VM_TIMEOUT:-600}" --modules "$mods" -- $prog; then
    pass=$((pass + 1))
  else
    fail=$((fail + 1)); failed+=("$name")
  fi
done
echo "test-vm: $pass passed, $fail failed ($(( $(date +%s) - start )) s)${failed:+: ${failed[*]}}"
[ "$fail" -eq 0 ]
