#!/usr/bin/env bash
# Runs the arm64 host unit tests under qemu-aarch64 with tools/run-tests.sh (its summary and logs):
#
#   tests/arm64/run-unit.sh [TEST_BINARY...]     (default: every build/arm64/tests/host/test_*)
#
# Each test binary gets a one-line launcher in build/arm64/qemu-tests/ that runs it through
# tests/arm64/qemu-run.sh, so run-tests.sh sees ordinary programs; logs go to
# build/arm64/test-results/. Exit status: run-tests.sh's (non-zero when any test failed).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
cd "$repo"
if [ $# -eq 0 ]; then
    shopt -s nullglob
    set -- build/arm64/tests/host/test_*
    shopt -u nullglob
    bins=()
    for b in "$@"; do [[ $b == *.d ]] || bins+=("$b"); done
    set -- "${bins[@]+"${bins[@]}"}"
fi
[ $# -gt 0 ] || {
    echo "run-unit: no arm64 test binaries in build/arm64/tests/host (run 'make ARCH=arm64 host')" >&2
    exit 2
}
wrap=build/arm64/qemu-tests
rm -rf "$wrap"
mkdir -p "$wrap"
launchers=()
for b in "$@"; do
    [ -x "$b" ] || {
        echo "run-unit: $b is not an executable test binary" >&2
        exit 2
    }
    l="$wrap/$(basename "$b")"
    printf '#!/usr/bin/env bash\nexec %q %q "$@"\n' "$here/qemu-run.sh" "$repo/$b" >"$l"
    chmod +x "$l"
    launchers+=("$l")
done
exec tools/run-tests.sh build/arm64/test-results "${launchers[@]}"
