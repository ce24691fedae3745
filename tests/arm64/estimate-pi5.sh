#!/usr/bin/env bash
# Pi 5 decode throughput estimate (`make bench-arm64`). Emulation time says nothing about a Pi, so
# this counts the aarch64 instructions the arm64 build executes and applies a Cortex-A76 model.
#
#   tests/arm64/estimate-pi5.sh [--size WxH] [--ipc X] [--ghz F] [--bw GBPS] [--work DIR]
#
# 1. With the native build: the standard rig resampled to a WxH camera (default 1280x1024), the
#    default psp pattern set, and a render of sphere-on-plane (--supersample 1: the frames only
#    have to be realistic, not perfect); the native --device cpu-ref decode is the reference.
# 2. The arm64 `fringe decode --device cpu-ref` of the same frames under qemu-aarch64 with the
#    instruction-counting plugin tests/arm64/insn_count.c: a correctness run (its cloud is
#    compared with the native one) and the instruction count N of the whole process. A second
#    count at 160x120 separates the fixed cost (process start, library loading, projector-side
#    tables) from the per-pixel cost.
# 3. Model: compute time = N / (IPC x f) on one core, with f = 2.4 GHz (Pi 5) and IPC = 1.5
#    (a middle value for a 4-wide out-of-order core on scalar and NEON image code with many
#    libm calls; 1.0 .. 2.0 is the plausible range and is printed too). Memory time = traffic /
#    bandwidth, the traffic taken as 4 x the decode's peak memory (every buffer written once and
#    read a few times), the bandwidth 8 GB/s (sustained, of the Pi 5's LPDDR4X-4267 32-bit bus,
#    17 GB/s peak). The estimate is the larger of the two (they overlap on an out-of-order core);
#    the decoder's parallel loops (triangulation) can only make the real time shorter on 4 cores.
# Exits non-zero when an emulated cloud differs from the native one (the estimate is still printed).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
size=1280x1024
ipc=1.5
ghz=2.4
bw=8
work=$repo/build/arm64/bench
while [ $# -gt 0 ]; do
    case $1 in
    --size) size=${2:?} && shift 2 ;;
    --ipc) ipc=${2:?} && shift 2 ;;
    --ghz) ghz=${2:?} && shift 2 ;;
    --bw) bw=${2:?} && shift 2 ;;
    --work) work=${2:?} && shift 2 ;;
    *)
        echo "estimate-pi5: unknown argument '$1' (see the header of $0)" >&2
        exit 2
        ;;
    esac
done
for v in "$ipc" "$ghz" "$bw"; do
    [[ $v =~ ^[0-9]+(\.[0-9]+)?$ ]] && [ "$v" != 0 ] || {
        echo "estimate-pi5: '$v' is not a positive number" >&2
        exit 2
    }
done
native=${FRINGE_NATIVE:-$repo/build/bin/fringe}
cross=${FRINGE_ARM64:-$repo/build/arm64/bin/fringe}
for b in "$native" "$cross"; do
    [ -x "$b" ] || {
        echo "estimate-pi5: $b missing (make build/bin/fringe; make ARCH=arm64 host)" >&2
        exit 2
    }
done
rm -rf "$work"
mkdir -p "$work"
plugin=$work/insn_count.so
gcc -std=c11 -O2 -shared -fPIC -o "$plugin" "$here/insn_count.c" || {
    echo "estimate-pi5: cannot build the qemu plugin $here/insn_count.c" >&2
    exit 1
}
cd "$work"
step() {
    local name=$1
    shift
    local t0=$SECONDS
    if ! "$@" >"$name.log" 2>&1; then
        echo "estimate-pi5: $name failed: $(tail -n1 "$name.log") (log: $work/$name.log)" >&2
        exit 1
    fi
    echo "estimate-pi5: $name: $((SECONDS - t0)) s"
}
# Instruction count of an emulated arm64 decode: count SIZE
count() {
    local sz=$1 d=$work/$1
    mkdir -p "$d"
    python3 "$here/scale_calib.py" rig.yml "$d/calib.yml" "$sz"
    step "render-$sz" "$native" render --scene sphere-on-plane --calib "$d/calib.yml" \
        --patterns patterns --out "$d/frames" --supersample 1
    step "decode-native-$sz" "$native" decode --patterns patterns --frames "$d/frames" \
        --calib "$d/calib.yml" --out "$d/native" --device cpu-ref
    FRINGE_QEMU_PLUGIN="$plugin,out=$d/insns.txt" step "decode-arm64-$sz" "$here/qemu-run.sh" \
        "$cross" decode --patterns patterns --frames "$d/frames" --calib "$d/calib.yml" \
        --out "$d/arm64" --device cpu-ref
    [ -s "$d/insns.txt" ] || {
        echo "estimate-pi5: the qemu plugin wrote no count ($d/insns.txt)" >&2
        exit 1
    }
    echo -n "estimate-pi5: correctness at $sz: "
    python3 "$here/compare_ply.py" "$d/native/cloud.ply" "$d/arm64/cloud.ply" || status=1
}
status=0
step rig "$native" render --write-rig rig.yml
proj=$(sed -n -e 's/^projector_width: *//p' rig.yml)x$(sed -n -e 's/^projector_height: *//p' rig.yml)
step patterns "$native" patterns --method psp --projector "$proj" --out patterns
count 160x120
count "$size"

python3 - "$work" "$size" "$ipc" "$ghz" "$bw" <<'EOF'
import json, sys
work, size, ipc, ghz, bw = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5])
def load(sz):
    n = int(open(f"{work}/{sz}/insns.txt").read().split()[1])
    rep = json.load(open(f"{work}/{sz}/native/report.json"))
    w, h = (int(v) for v in sz.split("x"))
    return n, w * h, rep
n_s, px_s, _ = load("160x120")
n, px, rep = load(size)
per_px = (n - n_s) / (px - px_s)
fixed = n - per_px * px
peak = rep.get("peak_memory_kib", 0) * 1024.0
t_cpu = n / (ipc * ghz * 1e9)
t_mem = 4 * peak / (bw * 1e9)
t = max(t_cpu, t_mem)
print(f"estimate-pi5: psp default, {size}, cpu-ref, {rep.get('frames', '?')} frames, "
      f"{rep.get('point_count', '?')} points")
print(f"estimate-pi5: aarch64 instructions {n / 1e9:.2f} G "
      f"(fixed {fixed / 1e9:.2f} G + {per_px:.0f} per pixel)")
print(f"estimate-pi5: model Cortex-A76 {ghz} GHz, IPC {ipc}: compute {t_cpu * 1e3:.0f} ms; "
      f"memory {4 * peak / 1e6:.0f} MB at {bw} GB/s: {t_mem * 1e3:.0f} ms")
lo, hi = n / (2.0 * ghz * 1e9), n / (1.0 * ghz * 1e9)
print(f"estimate-pi5: Pi 5 decode ~{t * 1e3:.0f} ms per scan (IPC 2.0..1.0: "
      f"{max(lo, t_mem) * 1e3:.0f}..{max(hi, t_mem) * 1e3:.0f} ms), "
      f"~{1 / t:.1f} scans/s, {px / t / 1e6:.1f} Mpixel/s; "
      f"steady state without the fixed part: {per_px * px / (ipc * ghz * 1e9) * 1e3:.0f} ms")
native_ms = rep.get("total_ms")
if native_ms:
    print(f"estimate-pi5: (native decode on this machine: {native_ms:.0f} ms wall, for reference)")
EOF
if [ $status -ne 0 ]; then
    echo "estimate-pi5: the arm64 decode differs from the native one (see above)" >&2
fi
exit $status
