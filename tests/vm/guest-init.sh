#!/bin/sh
# PID 1 of the test VM (busybox): mounts the host's root read-only over virtio-9p, loads the
# modules the run asked for, runs the program in a chroot of the host root, records its status on
# the shared folder and powers off. Written into the initramfs by tests/vm/vm-run.sh.
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
KVER=$(uname -r)

fail() {
  echo "$*" >/out/setup-error 2>/dev/null || echo "vm setup: $*"
  sync
  reboot -f
}

for m in virtio_pci 9pnet_virtio 9p; do
  modprobe "$m" || { echo "vm setup: module $m will not load"; reboot -f; }
done
mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144 vmout /out ||
  { echo "vm setup: cannot mount the shared output folder"; reboot -f; }
mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=262144,cache=loose hostroot /host ||
  fail "cannot mount the host root over virtio-9p"

# The full module tree of the guest kernel, from the cached package on the host.
MODDIR=$(cat /out/moddir)
mount --bind "/host$MODDIR" /lib/modules/$KVER || fail "cannot bind the module tree $MODDIR"
for spec in $(cat /out/modules); do
  m=${spec%%:*}
  args=""
  [ "$m" != "$spec" ] && args=$(echo "${spec#*:}" | sed 's/,/ /g')
  # shellcheck disable=SC2086
  modprobe "$m" $args 2>/out/modprobe.err || fail "module $m will not load: $(head -1 /out/modprobe.err)"
done

# The chroot: the host root, with the guest's own /dev, /proc, /sys, /tmp, /run.
mount -t devtmpfs dev /host/dev
mkdir -p /host/dev/pts 2>/dev/null
mount -t devpts devpts /host/dev/pts 2>/dev/null
mount -t proc proc /host/proc
mount -t sysfs sys /host/sys
mount -t tmpfs tmp /host/tmp
mount -t tmpfs run /host/run
mkdir -p /host/tmp/vm-out
mount --bind /out /host/tmp/vm-out
cp /bin/busybox /host/tmp/vm-busybox
ip link set lo up 2>/dev/null
cut -d' ' -f1 /proc/uptime >/out/boot-s

echo "vm: $(cut -d' ' -f1 /proc/uptime) s: running the program" >/dev/console
chroot /host /bin/sh /tmp/vm-out/cmd.sh >/out/output 2>&1 </dev/null
echo $? >/out/rc
echo "vm: $(cut -d' ' -f1 /proc/uptime) s: program ended, status $(cat /out/rc)" >/dev/console
sync
umount /host/tmp/vm-out 2>/dev/null
umount /out 2>/dev/null
reboot -f
