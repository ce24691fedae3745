#!/usr/bin/env bash
# embed-cl.sh IN.cl OUT.cpp: the OpenCL C source as `extern const char fringe_cl_<name>[]`.
set -euo pipefail
in=$1; out=$2
name=$(basename "$in" .cl | tr -c 'A-Za-z0-9_\n' '_')
{
  echo "// Generated from $in by tools/embed-cl.sh. Do not edit."
  echo "extern const char fringe_cl_${name}[];"
  echo "const char fringe_cl_${name}[] = {"
  od -An -v -tx1 "$in" | sed -E 's/ ([0-9a-f]{2})/0x\1,/g'
  echo "0x00};"
} >"$out"
