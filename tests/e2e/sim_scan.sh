#!/usr/bin/env bash
# End-to-end scan on the sim bench through the daemon, as `make demo` and people run it:
#   tests/e2e/sim_scan.sh [OUT_DIR] [METHOD] [-- extra fringed --set options]
# Starts build/bin/fringed (controller sim: the sim firmware, projector and camera) on a private
# socket, runs `fringe scan` through it, checks cloud.ply / depth.png / report.json, prints the
# one-line summary and `fringe status`, and stops the daemon with SIGTERM. Exit 0 on success.
# Every step has a hard time limit; the daemon never outlives the script.
set -u
BUILD=${BUILD:-build}
out=${1:-$(mktemp -d "${TMPDIR:-/tmp}/fringe-e2e-out.XXXXXX")/scan}
method=${2:-psp}
shift $(( $# >= 2 ? 2 : $# ))
[ "${1:-}" = "--" ] && shift
extra=()
for kv in "$@"; do extra+=(--set "$kv"); done

tmp=$(mktemp -d "${TMPDIR:-/tmp}/fringe-e2e.XXXXXX")
sock=$tmp/fringed.sock
dpid=""
cleanup() {
    if [ -n "$dpid" ] && kill -0 "$dpid" 2>/dev/null; then
        kill -TERM "$dpid" 2>/dev/null
        for _ in $(seq 1 50); do kill -0 "$dpid" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$dpid" 2>/dev/null
    fi
    [ -n "$dpid" ] && wait "$dpid" 2>/dev/null
    rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 130' INT TERM
fail() { echo "sim_scan: FAIL: $*" >&2; [ -s "$tmp/fringed.log" ] && tail -n 20 "$tmp/fringed.log" >&2; exit 1; }

for b in fringe fringed fringe-trigger-sim; do
    [ -x "$BUILD/bin/$b" ] || fail "$BUILD/bin/$b missing (run make)"
done
"$BUILD/bin/fringed" --socket "$sock" --output-dir "$tmp/scans" \
    --set "sim_binary=$BUILD/bin/fringe-trigger-sim" "${extra[@]}" 2>"$tmp/fringed.log" &
dpid=$!
for _ in $(seq 1 100); do [ -S "$sock" ] && break; sleep 0.1; done
[ -S "$sock" ] || fail "fringed did not open $sock within 10 s"

timeout --kill-after=5 120 "$BUILD/bin/fringe" scan --socket "$sock" --method "$method" \
    --out "$out" --overwrite || fail "fringe scan failed"
for f in cloud.ply depth.png report.json; do
    [ -s "$out/$f" ] || fail "$out/$f missing"
done
[ -e "$out.partial" ] && fail "$out.partial left behind"
timeout 20 "$BUILD/bin/fringe" status --socket "$sock" || fail "fringe status failed"
kill -TERM "$dpid"
for _ in $(seq 1 100); do kill -0 "$dpid" 2>/dev/null || break; sleep 0.1; done
kill -0 "$dpid" 2>/dev/null && fail "fringed did not stop within 10 s of SIGTERM"
wait "$dpid"; rc=$?
dpid=""
[ $rc -eq 0 ] || fail "fringed exited with status $rc"
echo "sim_scan: passed ($out)"
