#!/usr/bin/env bash
# Boots Debian 12's own kernel under QEMU (TCG) and runs one program inside it, in a chroot of this
# machine's root file system (mounted read-only over virtio-9p, so the build tree is there at the
# same path). Prints the program's output, exits with its exit status, always powers the guest off.
#
#   tests/vm/vm-run.sh [--timeout S] [--modules "MOD[:ARGS] ..."] [--name N] -- PROGRAM [ARGS...]
#
# The kernel package (linux-image-6.1.0-NN-amd64, the version linux-image-amd64 depends on) is
# fetched with `apt-get download` once and kept under build/vm/ (never installed); the initramfs is
# busybox-static plus the 9p/virtio modules. --modules are loaded (busybox modprobe, ARGS are the
# module parameters, commas for spaces) before the program starts. Inside the guest the program runs
# as root with cwd = the repository root, /tmp a tmpfs, FRINGE_VM=1, FRINGE_VM_OUT a writable folder
# shared with this machine, FRINGE_VM_BUSYBOX the guest's busybox. Modules are loaded by the
# guest's init before the program starts (the host root has no tree for the guest's kernel).
#
# Exit status: the program's; 124 when the hard timeout ended QEMU (with the guest console's tail);
# 125 when the VM could not be set up (one line says why). Nothing is left behind: the QEMU process
# is killed and the temporary folder removed on every exit path.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
BUILD=${BUILD:-build}
case "$BUILD" in /*) ;; *) BUILD="$ROOT/$BUILD" ;; esac
VMDIR="$BUILD/vm"
TIMEOUT=${FRINGE_VM_TIMEOUT:-300}
MEM=${FRINGE_VM_MEM:-1024}
MODULES=""
NAME=""

die() { echo "vm: $*" >&2; exit 125; }

while [ $# -gt 0 ]; do
  case "$1" in
    --timeout) TIMEOUT=$2; shift 2 ;;
    --modules) MODULES="$MODULES $2"; shift 2 ;;
    --name) NAME=$2; shift 2 ;;
    --) shift; break ;;
    -*) die "unknown option $1 (see the head of $0)" ;;
    *) break ;;
  esac
done
[ $# -gt 0 ] || die "no program given (usage: $0 [--timeout S] [--modules M] -- PROGRAM [ARGS])"
[ -n "$NAME" ] || NAME=$(basename "$1")
case "$TIMEOUT" in ''|*[!0-9]*) die "--timeout '$TIMEOUT' is not a number of seconds" ;; esac

command -v qemu-system-x86_64 >/dev/null || die "qemu-system-x86_64 not found (make deps installs qemu-system-x86)"
BUSYBOX=/bin/busybox # busybox-static: the initramfs has no libraries
[ -x "$BUSYBOX" ] || die "$BUSYBOX not found (make deps installs busybox-static)"

# --- the kernel package, cached ---------------------------------------------------------------
mkdir -p "$VMDIR"
KPKG=${FRINGE_VM_KERNEL:-}
if [ -z "$KPKG" ]; then
  KPKG=$(apt-cache depends linux-image-amd64 2>/dev/null |
         sed -n 's/^ *Depends: \(linux-image-[0-9][^ ]*-amd64\)$/\1/p' | head -1 || true)
fi
if [ -z "$KPKG" ]; then
  # No apt lists: take the newest cached kernel if there is one.
  KPKG=$(ls -1d "$VMDIR"/kernel/linux-image-* 2>/dev/null | sort -V | tail -1 | xargs -r basename || true)
  [ -n "$KPKG" ] || die "cannot resolve the kernel package: apt-cache knows no linux-image-amd64 (run apt-get update)"
fi
KVER=${KPKG#linux-image-}
KDIR="$VMDIR/kernel/$KPKG"

TMP=""
QPID=""
cleanup() {
  local rc=$?
  if [ -n "$QPID" ] && kill -0 "$QPID" 2>/dev/null; then
    kill -KILL "$QPID" 2>/dev/null || true
    wait "$QPID" 2>/dev/null || true
  fi
  [ -n "$TMP" ] && rm -rf "$TMP"
  exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM HUP

# One fetch and one initramfs build at a time (parallel runs share the cache).
exec 9>"$VMDIR/.lock"
flock 9 || die "cannot lock $VMDIR/.lock"
if [ ! -f "$KDIR/.complete" ]; then
  TMP=$(mktemp -d "$VMDIR/tmp.XXXXXX")
  # apt drops privileges to _apt for downloads; a folder it can write avoids a warning.
  chmod 0777 "$TMP"
  if ! (cd "$TMP" && apt-get download -q "$KPKG" >"$TMP/apt.log" 2>&1); then
    die "cannot fetch kernel package $KPKG: $(grep -E '^(E|W):' "$TMP/apt.log" | head -1 | cut -c1-200)"
  fi
  deb=$(ls "$TMP"/*.deb 2>/dev/null | head -1)
  [ -n "$deb" ] || die "apt-get download $KPKG left no .deb"
  rm -rf "$KDIR" && mkdir -p "$KDIR"
  dpkg -x "$deb" "$KDIR" || die "dpkg -x of $deb failed"
  [ -f "$KDIR/boot/vmlinuz-$KVER" ] || die "$KPKG holds no boot/vmlinuz-$KVER"
  "$BUSYBOX" depmod -b "$KDIR" "$KVER" || die "depmod of $KPKG failed"
  touch "$KDIR/.complete"
  rm -rf "$TMP"; TMP=""
fi
MODDIR="$KDIR/lib/modules/$KVER"

# --- the initramfs: busybox + the modules needed to reach the host's root ---------------------
INITRD="$VMDIR/initramfs-$KVER.cpio.gz"
INIT_SRC="$ROOT/tests/vm/guest-init.sh"
if [ ! -f "$INITRD" ] || [ "$INIT_SRC" -nt "$INITRD" ] || [ "$0" -nt "$INITRD" ]; then
  TMP=$(mktemp -d "$VMDIR/tmp.XXXXXX")
  R="$TMP/root"
  mkdir -p "$R"/{bin,dev,proc,sys,host,out,tmp,etc} "$R/lib/modules/$KVER"
  cp "$BUSYBOX" "$R/bin/busybox"
  for a in sh mount umount mkdir insmod modprobe ln cat echo sleep reboot poweroff chroot sync \
           mknod ip grep sed cp; do
    ln -s busybox "$R/bin/$a"
  done
  cp "$MODDIR"/modules.{dep,alias,builtin,order,symbols} "$R/lib/modules/$KVER/" 2>/dev/null || true
  need="virtio_pci 9pnet_virtio 9p"
  for m in $need; do
    line=$(grep -E "(^|/)${m}\.ko(\.[a-z]+)?:" "$MODDIR/modules.dep" | head -1) ||
      die "module $m is not in $KPKG"
    for f in ${line%%:*} ${line#*:}; do
      mkdir -p "$R/lib/modules/$KVER/$(dirname "$f")"
      cp "$MODDIR/$f" "$R/lib/modules/$KVER/$f"
    done
  done
  cp "$INIT_SRC" "$R/init"
  chmod +x "$R/init"
  (cd "$R" && find . | "$BUSYBOX" cpio -o -H newc 2>/dev/null | gzip -1) >"$TMP/initrd" ||
    die "building the initramfs failed"
  mv "$TMP/initrd" "$INITRD"
  rm -rf "$TMP"; TMP=""
fi

flock -u 9
exec 9>&-

# --- one boot -----------------------------------------------------------------------------------
TMP=$(mktemp -d "$VMDIR/run-$NAME.XXXXXX")
OUT="$TMP/out"
mkdir -p "$OUT"
{
  printf 'cd %q\n' "$ROOT"
  printf 'export FRINGE_VM=1 FRINGE_VM_OUT=/tmp/vm-out FRINGE_VM_BUSYBOX=/tmp/vm-busybox BUILD=%q\n' "$BUILD"
  printf 'export HOME=/tmp PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin\n'
  printf 'exec'
  printf ' %q' "$@"
  printf '\n'
} >"$OUT/cmd.sh"
printf '%s\n' "$KVER" >"$OUT/kver"
printf '%s\n' "$MODDIR" >"$OUT/moddir"
printf '%s\n' $MODULES >"$OUT/modules"

start=$(date +%s.%N)
qemu-system-x86_64 -nodefaults -no-user-config -machine pc,accel=tcg -cpu max -smp 1 -m "$MEM" \
  -display none -no-reboot \
  -kernel "$KDIR/boot/vmlinuz-$KVER" -initrd "$INITRD" \
  -append "console=ttyS0 panic=-1 quiet loglevel=4 rdinit=/init" \
  -serial "file:$TMP/console.log" \
  -fsdev local,id=hostroot,path=/,security_model=none,readonly=on \
  -device virtio-9p-pci,fsdev=hostroot,mount_tag=hostroot \
  -fsdev local,id=vmout,path="$OUT",security_model=none \
  -device virtio-9p-pci,fsdev=vmout,mount_tag=vmout \
  </dev/null >"$TMP/qemu.log" 2>&1 &
QPID=$!

deadline=$(( $(date +%s) + TIMEOUT ))
while kill -0 "$QPID" 2>/dev/null; do
  if [ "$(date +%s)" -ge "$deadline" ]; then
    kill -KILL "$QPID" 2>/dev/null || true
    wait "$QPID" 2>/dev/null || true
    QPID=""
    [ -f "$OUT/output" ] && cat "$OUT/output"
    echo "vm: $NAME: guest still running after ${TIMEOUT} s, QEMU ended; console tail:" >&2
    if [ -s "$TMP/console.log" ]; then
      tail -n 25 "$TMP/console.log" | sed 's/^/vm console: /' >&2
    else
      echo "vm console: (empty: the kernel did not start)" >&2
    fi
    exit 124
  fi
  sleep 0.5
done
qrc=0
wait "$QPID" || qrc=$?
QPID=""
end=$(date +%s.%N)

[ -f "$OUT/output" ] && cat "$OUT/output"
if [ -f "$OUT/setup-error" ]; then
  echo "vm: $NAME: $(head -1 "$OUT/setup-error")" >&2
  tail -n 15 "$TMP/console.log" | sed 's/^/vm console: /' >&2
  exit 125
fi
if [ ! -f "$OUT/rc" ]; then
  echo "vm: $NAME: the guest stopped before the program finished (qemu status $qrc); console tail:" >&2
  tail -n 25 "$TMP/console.log" "$TMP/qemu.log" 2>/dev/null | sed 's/^/vm console: /' >&2
  exit 125
fi
rc=$(cat "$OUT/rc")
boot=$(cat "$OUT/boot-s" 2>/dev/null || echo "?")
printf 'vm: %s: exit %s, %.1f s wall (guest boot to program start %s s uptime)\n' \
  "$NAME" "$rc" "$(awk -v a="$start" -v b="$end" 'BEGIN { print b - a }')" "$boot" >&2
if [ -n "${FRINGE_VM_KEEP:-}" ]; then
  mkdir -p "$FRINGE_VM_KEEP" && cp -r "$OUT"/. "$TMP/console.log" "$FRINGE_VM_KEEP/"
fi
exit "$rc"
