#!/usr/bin/env bash
# Assembles a Debian 12 arm64 sysroot for cross-building the fringe host, without touching the
# machine's own (amd64) package state, and installs the cross tools when they are missing.
#
#   tools/arm64-sysroot.sh toolchain          install g++-aarch64-linux-gnu and qemu-aarch64 (apt-get,
#                                             only what is missing)
#   tools/arm64-sysroot.sh sysroot [DIR]      build the sysroot in DIR (default build/arm64/sysroot)
#
# FRINGE_APT_SOURCES names the deb822 sources file to download from (default: the machine's
# /etc/apt/sources.list.d/debian.sources).
#
# The sysroot is made by a private apt (its own lists, cache and an empty dpkg status, with
# APT::Architecture=arm64) that only downloads the -dev packages and their dependencies; every .deb
# is then unpacked with `dpkg -x`, and absolute symlinks are rewritten to point inside the sysroot.
# A stamp file (DIR/.fringe-sysroot-stamp, holding the package list) makes a second run instant.
# Every failure ends with one line on stderr saying what went wrong.
set -euo pipefail

die() {
    echo "arm64-sysroot: $*" >&2
    exit 1
}

# What the host build needs (host/host.mk's pkg-config modules, cmocka, the C and C++ runtimes).
SYSROOT_PKGS=(
    libopencv-dev libopencv-contrib-dev libeigen3-dev libusb-1.0-0-dev libgpiod-dev libcamera-dev
    ocl-icd-opencl-dev opencl-headers opencl-clhpp-headers pocl-opencl-icd libcmocka-dev libv4l-dev
    nlohmann-json3-dev libc6-dev libstdc++-12-dev
)
# The cross tools, as (command, Debian package) pairs.
TOOLS=(
    aarch64-linux-gnu-gcc:gcc-aarch64-linux-gnu
    aarch64-linux-gnu-g++:g++-aarch64-linux-gnu
    qemu-aarch64:qemu-user
)

as_root() {
    if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

cmd_toolchain() {
    local missing=() t
    for t in "${TOOLS[@]}"; do
        command -v "${t%%:*}" >/dev/null 2>&1 || missing+=("${t#*:}")
    done
    if [ ${#missing[@]} -eq 0 ]; then
        return 0
    fi
    echo "arm64-sysroot: installing ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    local log=/tmp/fringe-arm64-toolchain.log
    as_root apt-get update -qq >"$log" 2>&1 || die "apt-get update failed (see $log)"
    as_root apt-get install -y -qq --no-install-recommends "${missing[@]}" >>"$log" 2>&1 ||
        die "apt-get install ${missing[*]} failed (see $log)"
    for t in "${TOOLS[@]}"; do
        command -v "${t%%:*}" >/dev/null 2>&1 ||
            die "${t%%:*} still missing after installing ${t#*:}"
    done
}

# Rewrites every absolute symlink under $1 to a relative one pointing at the same path inside $1.
fix_symlinks() {
    local root=$1 link target dir rel n=0
    while IFS= read -r -d '' link; do
        target=$(readlink "$link")
        case $target in
        /*) ;;
        *) continue ;;
        esac
        dir=$(dirname "${link#"$root"}")
        rel=$(realpath -m --relative-to="$dir" "$target")
        ln -sfn "$rel" "$link"
        n=$((n + 1))
    done < <(find "$root" -type l -print0)
    echo "arm64-sysroot: rewrote $n absolute symlinks"
}

# dpkg -x does not run maintainer scripts, so the links update-alternatives would make (libblas.so.3,
# liblapack.so.3, ...) are missing; make each one that a package's postinst installs and that is
# not there yet, pointing inside the sysroot. $1: sysroot, rest: the .deb files.
make_alternatives() {
    local root=$1 deb line n=0
    shift
    for deb in "$@"; do
        while IFS= read -r line; do
            # "update-alternatives --install LINK NAME PATH PRIO [--slave LINK NAME PATH]..."
            set -- $line
            while [ $# -gt 0 ] && [ "$1" != --install ]; do shift; done
            [ $# -ge 4 ] || continue
            local pairs=("$2" "$4")
            shift 5 2>/dev/null || shift $#
            while [ $# -ge 4 ] && [ "$1" = --slave ]; do
                pairs+=("$2" "$4")
                shift 4
            done
            local i link target
            for ((i = 0; i < ${#pairs[@]}; i += 2)); do
                link=${pairs[i]//\"/}
                target=${pairs[i + 1]//\"/}
                case $link$target in *'$'*) continue ;; esac # built from shell variables: skip
                [ -e "$root$target" ] || continue
                [ -e "$root$link" ] || [ -L "$root$link" ] && continue
                mkdir -p "$(dirname "$root$link")"
                ln -s "$(realpath -m --relative-to="$(dirname "$link")" "$target")" "$root$link"
                n=$((n + 1))
            done
        done < <(dpkg-deb -I "$deb" postinst 2>/dev/null | sed -e ':a' -e '/\\$/N; s/\\\n//; ta' |
            grep -E 'update-alternatives[[:space:]].*--install' || true)
    done
    echo "arm64-sysroot: made $n update-alternatives links"
}

cmd_sysroot() {
    local root=${1:-build/arm64/sysroot}
    mkdir -p "$root" || die "cannot create $root"
    root=$(cd "$root" && pwd)
    local stamp="$root/.fringe-sysroot-stamp"
    local want="${SYSROOT_PKGS[*]}"
    if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
        echo "arm64-sysroot: $root is up to date"
        return 0
    fi
    command -v apt-get >/dev/null || die "apt-get not found (a Debian host is needed)"
    command -v dpkg >/dev/null || die "dpkg not found (a Debian host is needed)"
    local sources=${FRINGE_APT_SOURCES:-/etc/apt/sources.list.d/debian.sources}
    [ -r "$sources" ] || die "$sources not readable: it names the Debian archive to download from"

    local start=$SECONDS
    # The private apt state lives beside the sysroot, so a clean of build/arm64 removes both.
    local apt
    apt="$(dirname "$root")/sysroot-apt"
    rm -rf "$apt/etc"
    mkdir -p "$apt/etc/sources.list.d" "$apt/etc/preferences.d" "$apt/state/lists/partial" \
        "$apt/cache/archives/partial"
    cp "$sources" "$apt/etc/sources.list.d/debian.sources"
    : >"$apt/etc/sources.list"
    : >"$apt/status"
    local opts=(
        -o "Dir::State=$apt/state"
        -o "Dir::State::status=$apt/status"
        -o "Dir::Cache=$apt/cache"
        -o "Dir::Etc::SourceList=$apt/etc/sources.list"
        -o "Dir::Etc::SourceParts=$apt/etc/sources.list.d"
        -o "Dir::Etc::PreferencesParts=$apt/etc/preferences.d"
        -o "APT::Architecture=arm64"
        -o "APT::Architectures=arm64"
        -o "APT::Install-Recommends=false"
        -o "Debug::NoLocking=true"
    )
    # apt downloads as the _apt user, who cannot write into a root-owned build tree.
    if [ "$(id -u)" -eq 0 ]; then opts+=(-o "APT::Sandbox::User=root"); fi
    local log="$apt/apt.log"
    echo "arm64-sysroot: downloading arm64 package lists"
    apt-get "${opts[@]}" update >"$log" 2>&1 ||
        die "apt-get update (arm64 lists) failed: $(grep -m1 -E '^(E|Err):' "$log" || tail -n1 "$log")"
    # apt-get update succeeds even when no mirror answered: check that lists arrived.
    if ! compgen -G "$apt/state/lists/*_Packages*" >/dev/null; then
        die "no arm64 package lists downloaded from $sources:" \
            "$(grep -m1 -E '^(E|Err|W):' "$log" || echo 'no error from apt-get')"
    fi
    echo "arm64-sysroot: downloading ${#SYSROOT_PKGS[@]} packages and their dependencies"
    apt-get "${opts[@]}" install -y -q --download-only --no-install-recommends "${SYSROOT_PKGS[@]}" \
        >>"$log" 2>&1 ||
        die "apt-get install --download-only failed: $(grep -m1 -E '^E:' "$log" || tail -n1 "$log")"

    local debs=("$apt"/cache/archives/*.deb)
    [ -e "${debs[0]}" ] || die "no .deb downloaded into $apt/cache/archives (see $log)"
    echo "arm64-sysroot: unpacking ${#debs[@]} packages into $root"
    rm -f "$stamp"
    local deb
    for deb in "${debs[@]}"; do
        dpkg -x "$deb" "$root" || die "dpkg -x $deb failed"
    done
    fix_symlinks "$root"
    make_alternatives "$root" "${debs[@]}"

    # Sanity: the pieces the cross build and qemu-aarch64 -L need.
    local f
    for f in lib/ld-linux-aarch64.so.1 usr/include/stdio.h usr/lib/aarch64-linux-gnu/crt1.o \
        usr/lib/aarch64-linux-gnu/libblas.so.3 usr/lib/aarch64-linux-gnu/liblapack.so.3 \
        usr/lib/aarch64-linux-gnu/pkgconfig/opencv4.pc usr/include/cmocka.h; do
        [ -e "$root/$f" ] || die "sysroot incomplete: $root/$f missing after unpacking"
    done
    echo "$want" >"$stamp"
    local size
    size=$(du -sh "$root" | cut -f1)
    echo "arm64-sysroot: ready in $((SECONDS - start)) s: $root ($size, ${#debs[@]} packages;" \
        "downloads $(du -sh "$apt/cache/archives" | cut -f1))"
}

case ${1:-} in
toolchain) cmd_toolchain ;;
sysroot)
    shift
    cmd_sysroot "$@"
    ;;
*) die "usage: $0 toolchain | sysroot [DIR]" ;;
esac
