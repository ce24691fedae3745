#!/usr/bin/env bash
# `make demo`: the scanner end to end with no hardware.
#  1. starts fringed on the sim bench (the sim trigger firmware, a sim projector and the sim
#     camera wired as on a real bench) and scans an opaque sphere on a plane with `psp`;
#  2. scans a translucent sphere with `fsi-local` on the virtual scanner (and, for contrast,
#     with `psp`, which subsurface scattering biases);
#  3. writes everything under out/demo/ with a depth map and a rendered view of each cloud,
#     prints the accuracy against the scene's truth, and stops everything it started.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BUILD:-build}/bin
OUT=out/demo
F=$BIN/fringe
for b in fringe fringed fringe-trigger-sim; do
  [ -x "$BIN/$b" ] || { echo "demo: $BIN/$b is missing (run make first)" >&2; exit 1; }
done
rm -rf "$OUT"
mkdir -p "$OUT"
start=$(date +%s)
daemon_pid=
cleanup() {
  if [ -n "$daemon_pid" ] && kill -0 "$daemon_pid" 2>/dev/null; then
    kill -TERM "$daemon_pid" 2>/dev/null || true
    for _ in $(seq 50); do kill -0 "$daemon_pid" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$daemon_pid" 2>/dev/null || true
  fi
}
trap cleanup EXIT INT TERM

W=640 H=480
SOCK=$PWD/$OUT/fringed.sock
echo "demo: starting fringed on the sim bench (${W}x${H} sim camera)"
"$BIN/fringed" --socket "$SOCK" --output-dir "$PWD/$OUT" --controller sim --camera sim \
  --set sim_width=$W --set sim_height=$H --set log_level=4 >"$OUT/fringed.log" 2>&1 &
daemon_pid=$!
for _ in $(seq 100); do
  [ -S "$SOCK" ] && "$F" status --socket "$SOCK" >/dev/null 2>&1 && break
  kill -0 "$daemon_pid" 2>/dev/null || { cat "$OUT/fringed.log" >&2; echo "demo: fringed exited" >&2; exit 1; }
  sleep 0.1
done
"$F" status --socket "$SOCK" | head -5 || true

echo
echo "== 1. opaque sphere on a plane, psp, through the daemon"
"$F" scan --socket "$SOCK" --method psp --out "$PWD/$OUT/sphere-psp" --quiet
"$F" view --cloud "$OUT/sphere-psp/cloud.ply" --out "$OUT/sphere-psp/view.png"
"$F" evaluate --cloud "$OUT/sphere-psp/cloud.ply" --scene sphere-on-plane --bench-rig ${W}x${H} \
  --json "$OUT/sphere-psp/accuracy.json" | tee "$OUT/sphere-psp/accuracy.txt"
cleanup
daemon_pid=

echo
echo "== 2. translucent sphere (subsurface scattering), virtual scanner"
T=$OUT/translucent
mkdir -p "$T"
"$F" render --write-rig "$T/calib.yml" >/dev/null
scene=tests/scenes/translucent_sphere.json
for m in fsi-local psp; do
  "$F" patterns --method $m --projector 1280x720 --out "$T/$m-patterns" >/dev/null
  "$F" render --scene $scene --calib "$T/calib.yml" --patterns "$T/$m-patterns" \
    --out "$T/$m-frames" >/dev/null
  "$F" decode --patterns "$T/$m-patterns" --frames "$T/$m-frames" --calib "$T/calib.yml" \
    --out "$T/$m" >/dev/null
  "$F" view --cloud "$T/$m/cloud.ply" --out "$T/$m/view.png"
  echo "-- $m ($(ls "$T/$m-frames"/frame_*.png | wc -l) frames)"
  "$F" evaluate --cloud "$T/$m/cloud.ply" --truth "$T/$m-frames/truth.json" \
    --calib "$T/calib.yml" --json "$T/$m/accuracy.json" | tee "$T/$m/accuracy.txt"
  rm -rf "$T/$m-frames"/frame_*.png
done

echo
echo "demo: done in $(( $(date +%s) - start )) s. Results:"
for d in "$OUT/sphere-psp" "$T/fsi-local" "$T/psp"; do
  echo "  $d/{cloud.ply,depth.png,view.png,report.json,accuracy.txt}"
done
