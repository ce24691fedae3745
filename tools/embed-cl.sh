#!/usr/bin/env bash
# embed-cl.sh IN.cl OUT.cpp: the OpenCL C source as `extern const char fringe_cl_<name>[]`.
# A line `#include "module/file.h"` is replaced by that file of host/src (one level: the header
# itself includes nothing of the tree), so that the embedded program is self-contained and a
# header shared with the C++ (e.g. decode/decode_shared.h) is compiled by both from one text.
set -euo pipefail
in=$1; out=$2
src=$(cd "$(dirname "$0")/../host/src" && pwd)
name=$(basename "$in" .cl | tr -c 'A-Za-z0-9_\n' '_')
expanded=$(mktemp)
trap 'rm -f "$expanded"' EXIT
while IFS= read -r line || [ -n "$line" ]; do
  if [[ $line =~ ^[[:space:]]*#[[:space:]]*include[[:space:]]+\"([^\"]+)\" ]]; then
    inc=${BASH_REMATCH[1]}
    if [ ! -f "$src/$inc" ]; then
      echo "embed-cl.sh: $in: included file host/src/$inc not found" >&2
      exit 1
    fi
    echo "// ---- $inc (inlined by tools/embed-cl.sh)"
    cat "$src/$inc"
    echo "// ---- end of $inc"
  else
    printf '%s\n' "$line"
  fi
done <"$in" >"$expanded"
{
  echo "// Generated from $in by tools/embed-cl.sh. Do not edit."
  echo "extern const char fringe_cl_${name}[];"
  echo "const char fringe_cl_${name}[] = {"
  od -An -v -tx1 "$expanded" | sed -E 's/ ([0-9a-f]{2})/0x\1,/g'
  echo "0x00};"
} >"$out"
