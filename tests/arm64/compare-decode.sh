#!/usr/bin/env bash
# Offline decode on the arm64 build under emulation, compared with the native build.
#
#   tests/arm64/compare-decode.sh [--size WxH] [--opencl yes|no] [--work DIR]
#
# With the native build (build/bin/fringe): write the standard rig resampled to a WxH camera
# (default 160x120), the default psp pattern set, and a render of the sphere-on-plane scene. Then
# decode those frames natively and with build/arm64/bin/fringe under qemu-aarch64
# (tests/arm64/qemu-run.sh), with --device cpu-ref, and (--opencl yes, the default) with
# --device opencl through PoCL on both sides, and compare each emulated cloud with the native one
# point by point (tests/arm64/compare_ply.py): point counts within 0.1 %, at most 0.1 % of the
# points unmatched, max |dz| < 1e-3 mm and max 3D distance < 1e-2 mm.
# FRINGE_NATIVE and FRINGE_ARM64 name other builds of the two programs.
# Exits 0 when every comparison passes; prints one line per comparison.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
size=160x120
opencl=yes
work=$repo/build/arm64/compare
while [ $# -gt 0 ]; do
    case $1 in
    --size) size=${2:?--size needs WxH} && shift 2 ;;
    --opencl) opencl=${2:?--opencl needs yes or no} && shift 2 ;;
    --work) work=${2:?--work needs a directory} && shift 2 ;;
    *)
        echo "compare-decode: unknown argument '$1' (see the header of $0)" >&2
        exit 2
        ;;
    esac
done
case $opencl in yes | no) ;; *)
    echo "compare-decode: --opencl: expected yes or no, got '$opencl'" >&2
    exit 2
    ;;
esac
native=${FRINGE_NATIVE:-$repo/build/bin/fringe}
cross=${FRINGE_ARM64:-$repo/build/arm64/bin/fringe}
for b in "$native" "$cross"; do
    [ -x "$b" ] || {
        echo "compare-decode: $b missing (make build/bin/fringe; make ARCH=arm64 host)" >&2
        exit 2
    }
done

rm -rf "$work"
mkdir -p "$work"
cd "$work"
step() {
    local name=$1
    shift
    local t0=$SECONDS
    if ! "$@" >"$name.log" 2>&1; then
        echo "compare-decode: $name failed: $(tail -n1 "$name.log") (log: $work/$name.log)" >&2
        exit 1
    fi
    echo "compare-decode: $name: $((SECONDS - t0)) s"
}
step rig "$native" render --write-rig rig.yml
step calib python3 "$here/scale_calib.py" rig.yml calib.yml "$size"
proj=$(sed -n -e 's/^projector_width: *//p' rig.yml)x$(sed -n -e 's/^projector_height: *//p' rig.yml)
step patterns "$native" patterns --method psp --projector "$proj" --out patterns
step render "$native" render --scene sphere-on-plane --calib calib.yml --patterns patterns --out frames

devices=(cpu-ref)
[ "$opencl" = yes ] && devices+=(opencl)
status=0
for dev in "${devices[@]}"; do
    step "decode-native-$dev" "$native" decode --patterns patterns --frames frames --calib calib.yml \
        --out "native-$dev" --device "$dev"
    step "decode-arm64-$dev" "$here/qemu-run.sh" "$cross" decode --patterns patterns --frames frames \
        --calib calib.yml --out "arm64-$dev" --device "$dev"
    echo -n "compare-decode: $dev ($size): "
    python3 "$here/compare_ply.py" "native-$dev/cloud.ply" "arm64-$dev/cloud.ply" || status=1
done
exit $status
