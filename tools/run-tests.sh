#!/usr/bin/env bash
# Runs each test program given, one after another, with a time limit each; prints its output,
# keeps a log per program under RESULTS_DIR, and ends with one summary line
#   "tests: N passed, N failed"
# counting cmocka test cases (and one case for a program that is not a cmocka suite).
# Exit status is non-zero when any test failed or any program failed.
set -u
results=$1; shift
mkdir -p "$results"
limit=${TEST_TIMEOUT:-900}
passed=0; failed=0; bad_programs=()
for prog in "$@"; do
  name=$(basename "$prog")
  log="$results/$name.log"
  echo "=== $name"
  start=$(date +%s)
  timeout --kill-after=10 "$limit" "$prog" >"$log" 2>&1
  rc=$?
  cat "$log"
  secs=$(( $(date +%s) - start ))
  p=$(grep -oaE '\[  PASSED  \] [0-9]+ test' "$log" | awk '{s+=$4} END {print s+0}')
  f=$(grep -oaE '\[  FAILED  \] [0-9]+ test' "$log" | awk '{s+=$4} END {print s+0}')
  if [ "$p" -eq 0 ] && [ "$f" -eq 0 ]; then
    if [ $rc -eq 0 ]; then p=1; else f=1; fi
  elif [ $rc -ne 0 ] && [ "$f" -eq 0 ]; then
    f=1   # a suite that crashed or leaked after its summary
  fi
  passed=$((passed + p)); failed=$((failed + f))
  if [ $rc -ne 0 ]; then
    [ $rc -eq 124 ] && echo "!!! $name timed out after ${limit}s"
    bad_programs+=("$name(rc=$rc)")
  fi
  echo "--- $name: rc=$rc, ${secs}s"
done
if [ ${#bad_programs[@]} -gt 0 ]; then
  echo "failing programs: ${bad_programs[*]}"
fi
echo "tests: $passed passed, $failed failed"
[ $failed -eq 0 ] && [ ${#bad_programs[@]} -eq 0 ]
