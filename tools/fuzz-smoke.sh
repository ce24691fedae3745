#!/usr/bin/env bash
# Short libFuzzer run of every target (FUZZ_SMOKE_SECONDS each, default 10) seeded with the
# wire vectors; fails on any crash or sanitizer report. `make fuzz` runs longer.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${FUZZ_SMOKE_SECONDS:-10}
build=${BUILD:-build}
seeds=$(mktemp -d)
trap 'rm -rf "$seeds"' EXIT
# Seeds: every vector frame and raw payload as a file.
i=0
while read -r name v t s f payload frame; do
  [[ "$name" == \#* || -z "$name" ]] && continue
  printf '%s' "$frame" | xxd -r -p >"$seeds/frame_$i"
  [ "$payload" != "-" ] && printf '%02x%s' "$t" "$payload" | xxd -r -p >"$seeds/msg_$i"
  i=$((i + 1))
done < tests/vectors/frames.txt
ran=0
for f in "$build"/fuzz/fuzz_*; do
  [ -x "$f" ] || continue
  work=$(mktemp -d)
  cp "$seeds"/* "$work"/
  echo "fuzz-smoke: $(basename "$f") for ${secs}s"
  if ! "$f" -max_total_time="$secs" -print_final_stats=0 -artifact_prefix="$build/fuzz/" "$work" >"$build/fuzz/$(basename "$f").log" 2>&1; then
    tail -40 "$build/fuzz/$(basename "$f").log"
    echo "fuzz-smoke: $(basename "$f") FAILED" >&2
    rm -rf "$work"
    exit 1
  fi
  grep -E '^Done|#[0-9]+.*DONE' "$build/fuzz/$(basename "$f").log" | tail -1 || true
  rm -rf "$work"
  ran=$((ran + 1))
done
[ $ran -gt 0 ] || { echo "fuzz-smoke: no fuzz targets built" >&2; exit 1; }
echo "fuzz-smoke: $ran targets clean"
