#!/usr/bin/env bash
# Builds the Debian package of the host for a Raspberry-Pi-class arm64 box:
#
#   tools/package-arm64.sh          -> build/arm64/fringe_<version>_arm64.deb
#
# Contents: /usr/bin/fringe and /usr/bin/fringed (the cross build, debug info stripped), the
# systemd unit /lib/systemd/system/fringed.service (from tools/fringed.service) and the default
# configuration /etc/fringe/fringed.conf (from tools/fringed.conf, a conffile: an edited copy
# survives upgrades). Depends: the Debian packages of the shared libraries the two programs load,
# found through the sysroot's .debs. Version: FRINGE_VERSION, else 0.1.0+g<commit>.
# FRINGE_UNIT and FRINGE_CONF name other unit and configuration files.
set -euo pipefail
die() {
    echo "package-arm64: $*" >&2
    exit 1
}
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
out=build/arm64
sysroot=$out/sysroot
debs=$out/sysroot-apt/cache/archives
unit=${FRINGE_UNIT:-tools/fringed.service}
conf=${FRINGE_CONF:-tools/fringed.conf}
for f in "$out/bin/fringe" "$out/bin/fringed"; do
    [ -x "$f" ] || die "$f missing (run 'make ARCH=arm64 host')"
done
[ -f "$unit" ] || die "$unit missing: the systemd unit of fringed is needed for the package"
[ -f "$conf" ] || die "$conf missing: the default fringed configuration is needed for the package"
[ -e "$sysroot/.fringe-sysroot-stamp" ] || die "no sysroot at $sysroot (run 'make sysroot-arm64')"
for t in dpkg-deb aarch64-linux-gnu-strip aarch64-linux-gnu-readelf; do
    command -v "$t" >/dev/null || die "$t not found (run 'make sysroot-arm64')"
done
grep -q '^ExecStart=.*fringed' "$unit" || die "$unit: no ExecStart= line that starts fringed"

if [ -n "${FRINGE_VERSION:-}" ]; then
    version=$FRINGE_VERSION
else
    version="0.1.0+g$(git rev-parse --short=8 HEAD 2>/dev/null || echo 0)"
fi
[[ $version =~ ^[0-9][A-Za-z0-9.+~-]*$ ]] || die "version '$version' is not a Debian version"

stage=$out/package/fringe
rm -rf "$out/package"
mkdir -p "$stage/DEBIAN" "$stage/usr/bin" "$stage/lib/systemd/system" "$stage/etc/fringe" \
    "$stage/usr/share/doc/fringe"
for b in fringe fringed; do
    aarch64-linux-gnu-strip --strip-debug -o "$stage/usr/bin/$b" "$out/bin/$b"
    chmod 0755 "$stage/usr/bin/$b"
done
install -m 0644 "$unit" "$stage/lib/systemd/system/fringed.service"
install -m 0644 "$conf" "$stage/etc/fringe/fringed.conf"
[ -f tools/README-pi.md ] && install -m 0644 tools/README-pi.md "$stage/usr/share/doc/fringe/README-pi.md"
[ -f LICENSE ] && install -m 0644 LICENSE "$stage/usr/share/doc/fringe/copyright"

# Depends: the package of every shared library the programs need (DT_NEEDED), found in the
# file lists of the .debs the sysroot was unpacked from.
needed=$(for b in fringe fringed; do
    aarch64-linux-gnu-readelf -d "$stage/usr/bin/$b" | sed -n 's/.*Shared library: \[\(.*\)\]/\1/p'
done | sort -u)
[ -n "$needed" ] || die "no shared libraries found in the programs (not dynamic ELF files?)"
index=$out/package/lib-index
for d in "$debs"/*.deb; do
    pkg=$(dpkg-deb -f "$d" Package)
    ver=$(dpkg-deb -f "$d" Version)
    dpkg-deb -c "$d" | awk -v p="$pkg" -v v="$ver" '{ n = split($6, a, "/"); print a[n], p, v }'
done >"$index"
deps=()
for lib in $needed; do
    line=$(awk -v l="$lib" '$1 == l { print $2 " (>= " $3 ")"; exit }' "$index")
    [ -n "$line" ] || die "no sysroot package provides $lib (needed by fringe/fringed)"
    deps+=("$line")
done
depends=$(printf '%s\n' "${deps[@]}" | sort -u | paste -sd, - | sed 's/,/, /g')
size=$(du -sk "$stage" | cut -f1)

cat >"$stage/DEBIAN/control" <<EOF
Package: fringe
Version: $version
Architecture: arm64
Maintainer: fringe maintainers <maintainers@fringe.invalid>
Installed-Size: $size
Depends: $depends
Recommends: pocl-opencl-icd
Section: science
Priority: optional
Description: structured-light 3D scanner host (CLI and daemon)
 fringe drives a trigger controller, a projector and a camera, decodes the
 captured fringe patterns (OpenCL or the CPU reference) and writes point clouds.
 This package holds the fringe CLI, the fringed daemon, its systemd unit and
 the default configuration /etc/fringe/fringed.conf.
EOF
echo /etc/fringe/fringed.conf >"$stage/DEBIAN/conffiles"
cat >"$stage/DEBIAN/postinst" <<'EOF'
#!/bin/sh
set -e
if [ "$1" = configure ] && [ -d /run/systemd/system ]; then
    systemctl daemon-reload || true
fi
exit 0
EOF
cat >"$stage/DEBIAN/prerm" <<'EOF'
#!/bin/sh
set -e
if [ "$1" = remove ] && [ -d /run/systemd/system ]; then
    systemctl stop fringed.service || true
fi
exit 0
EOF
cat >"$stage/DEBIAN/postrm" <<'EOF'
#!/bin/sh
set -e
if [ -d /run/systemd/system ]; then
    systemctl daemon-reload || true
fi
exit 0
EOF
chmod 0755 "$stage/DEBIAN/postinst" "$stage/DEBIAN/prerm" "$stage/DEBIAN/postrm"
deb=$out/fringe_${version}_arm64.deb
dpkg-deb --root-owner-group -Zxz --build "$stage" "$deb" >/dev/null || die "dpkg-deb --build failed"
echo "package-arm64: $deb ($(du -h "$deb" | cut -f1)); Depends: $depends"
