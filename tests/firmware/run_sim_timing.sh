#!/usr/bin/env bash
# Timing properties on virtual-time VCD traces: runs the timing scenarios of fw_conformance on
# fringe-trigger-sim --vcd, stops the sim (which completes the trace) and checks the trace with
# fw_vcd_check, to the tick. A trace with one exposure made a tick longer must be rejected.
set -u
cd "$(dirname "$0")/../.."
. tests/firmware/sim_lib.sh
CHECK=${CHECK:-$BUILD/tests/firmware/fw_vcd_check}

timing_case() {
  local name=$1 scenario=$2 mode=$3 low=$4; shift 4
  sim_start "$name" --virtual-time --vcd "$WORK/$name.vcd" "$@" || return
  if ! timeout --kill-after=5 60 "$CONF" --connect "$SOCK" --target sim --scenario "$scenario"; then
    echo "FAIL $name: scenario $scenario"; fails=$((fails + 1))
  fi
  sim_stop "$name"
  local args=(--vcd "$WORK/$name.vcd" --mode "$mode")
  [ -n "$low" ] && args+=(--active-low "$low")
  if timeout 60 "$CHECK" "${args[@]}"; then echo "ok   $name"; else
    echo "FAIL $name: trace check"; fails=$((fails + 1)); fi
}

timing_case master timing-master master ""
timing_case master-inverted timing-master-inverted master "CAM_TRIG,PAT_LATCH"
timing_case slave timing-slave slave "" --vsync-period-us 500 --vsync-latency-us 0

# The checker must see a one-tick error: move the first CAM_TRIG fall one tick later.
if [ -f "$WORK/master.vcd" ]; then
  cam=$(sed -n 's/^\$var wire 1 \(.\) CAM_TRIG \$end$/\1/p' "$WORK/master.vcd")
  awk -v id="$cam" '
    BEGIN { done = 0; held = 0 }
    /^#/ { if (held) { t = substr($0, 2) + 0; if (t > ht + 1) { print "#" (ht + 1); print "0" id }
                       else { print "#" ht; print "0" id } held = 0; done = 1 }
           cur = substr($0, 2) + 0 }
    { if (!done && !held && $0 == "0" id && cur > 0) { held = 1; ht = cur; next } print }
  ' "$WORK/master.vcd" >"$WORK/broken.vcd"
  if "$CHECK" --vcd "$WORK/broken.vcd" --mode master >"$WORK/broken.log" 2>&1; then
    echo "FAIL checker: a CAM_TRIG one tick too long was accepted"; fails=$((fails + 1))
  elif grep -q "width" "$WORK/broken.log"; then
    echo "ok   checker rejects a one-tick error"
  else
    echo "FAIL checker: unexpected complaint:"; cat "$WORK/broken.log"; fails=$((fails + 1))
  fi
fi

echo "sim timing: $fails failure(s)"
[ $fails -eq 0 ]
