#!/usr/bin/env bash
# Fails, naming the files, when any source file differs from .clang-format's layout.
set -u
[ $# -eq 0 ] && { echo "format-check: no files"; exit 0; }
bad=()
for f in "$@"; do
  [ -f "$f" ] || continue
  if ! clang-format --dry-run --Werror "$f" >/dev/null 2>&1; then bad+=("$f"); fi
done
if [ ${#bad[@]} -gt 0 ]; then
  echo "format-check: ${#bad[@]} file(s) need 'make format':" >&2
  printf '  %s\n' "${bad[@]}" >&2
  exit 1
fi
echo "format-check: $# files clean"
