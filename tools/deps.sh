#!/usr/bin/env bash
# Installs, from Debian 12's archive, whatever fringe needs to build and test.
# Idempotent: when every package is present it only runs dpkg-query and exits.
set -euo pipefail

PKGS=(
  build-essential pkg-config make cmake
  gcc-arm-none-eabi libnewlib-arm-none-eabi binutils-arm-none-eabi
  qemu-system-arm qemu-system-x86 busybox-static v4l-utils usbip usbutils
  libcmocka-dev
  ocl-icd-opencl-dev opencl-headers opencl-c-headers opencl-clhpp-headers pocl-opencl-icd clinfo
  libopencv-dev libopencv-contrib-dev
  libeigen3-dev nlohmann-json3-dev
  libusb-1.0-0-dev
  libgpiod-dev
  libcamera-dev
  libv4l-dev
  clang libclang-rt-14-dev llvm
  clang-format
  python3 xxd
)

missing=()
for p in "${PKGS[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "deps: all ${#PKGS[@]} packages present"
  exit 0
fi

echo "deps: installing ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq || { echo "deps: apt-get update failed" >&2; exit 1; }
if ! $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/tmp/fringe-deps.log 2>&1; then
  # Name the package that cannot be had, one line each.
  for p in "${missing[@]}"; do
    if ! apt-cache show "$p" >/dev/null 2>&1; then
      echo "deps: missing package not available from apt: $p" >&2
    fi
  done
  echo "deps: apt-get install failed, see /tmp/fringe-deps.log" >&2
  exit 1
fi
echo "deps: done"
