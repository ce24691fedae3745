#!/usr/bin/env bash
# Runs fw_conformance against fringe-trigger-sim: the target-agnostic basic suite in virtual and
# in real time, then each sim-only scenario with the fault option it needs. Every sim is stopped
# (SIGTERM, or SIGINT once) and checked for a clean exit; nothing is left running.
set -u
cd "$(dirname "$0")/../.."
. tests/firmware/sim_lib.sh

run_case basic-virtual basic --virtual-time
run_case basic-realtime basic
run_case strobe-drop strobe-drop --virtual-time --drop-strobe-every 4
run_case loss loss --virtual-time --link-bytes-per-s 20000
run_case watchdog watchdog --virtual-time --stall-at-ms 50 --stall-ms 800
run_case slave slave --virtual-time --vsync-period-us 500 --vsync-latency-us 0
run_case corrupt corrupt --virtual-time --corrupt-rx-every 97
run_case corrupt-tx corrupt --virtual-time --corrupt-tx-every 101
run_case link-delay basic --virtual-time --link-delay-us 300
run_case persist-set persist-set --virtual-time --settings "$WORK/settings.bin"
run_case persist-check persist-check --virtual-time --settings "$WORK/settings.bin"

# The bench stream tells a simulated camera which pattern each exposure saw.
if sim_start bench --virtual-time --bench-socket "$WORK/bench-line.sock"; then
  if timeout --kill-after=5 60 "$CONF" --connect "$SOCK" --target sim --scenario bench \
       --bench-socket "$WORK/bench-line.sock"; then echo "ok   bench"; else
    echo "FAIL bench"; fails=$((fails + 1)); fi
  sim_stop bench
  if [ -e "$WORK/bench-line.sock" ]; then
    echo "FAIL bench: bench socket left behind"; fails=$((fails + 1)); fi
fi

# SIGINT is a clean stop too; bad options are refused with a message.
if sim_start sigint --virtual-time; then sim_stop sigint INT && echo "ok   sigint"; fi
if out=$("$SIM" --socket "$WORK/x.sock" --tick-hz 123 2>&1); then
  echo "FAIL options: --tick-hz 123 accepted"; fails=$((fails + 1))
elif ! grep -q -- "--tick-hz" <<<"$out"; then
  echo "FAIL options: no message naming --tick-hz: $out"; fails=$((fails + 1))
else
  echo "ok   options"
fi
# The pty transport opens and is announced.
if sim_start pty --virtual-time --pty; then
  for _ in $(seq 40); do grep -q '^pty: ' "$WORK/pty.log" && break; sleep 0.05; done
  pty=$(sed -n 's/^pty: //p' "$WORK/pty.log")
  if [ -n "$pty" ] && [ -e "$pty" ]; then echo "ok   pty ($pty)"; else
    echo "FAIL pty: no pty announced"; fails=$((fails + 1)); fi
  sim_stop pty
fi

echo "sim conformance: $fails failure(s)"
[ $fails -eq 0 ]
