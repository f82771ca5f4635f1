#!/usr/bin/env bash
# Runs every test program given as arguments, then the CLI tests (tests/cli_*.sh).
# Prints one line per program and a closing "N passed, N failed" over all test cases.
set -u
BUILD=${BUILD:-build}
passed=0; failed=0; bad_progs=()
log_dir="$BUILD/test-logs"; mkdir -p "$log_dir"
run_one() {  # name, command...
  local name=$1; shift
  local log="$log_dir/$name.log" t0 t1 rc p f
  t0=$(date +%s.%N)
  "$@" >"$log" 2>&1; rc=$?
  t1=$(date +%s.%N)
  p=$(grep -Eo '^\[  PASSED  \] [0-9]+' "$log" | grep -Eo '[0-9]+$' | awk '{s+=$1} END {print s+0}')
  f=$(grep -Eo '^\[  FAILED  \] [0-9]+' "$log" | grep -Eo '[0-9]+$' | awk '{s+=$1} END {print s+0}')
  if [ "$rc" -ne 0 ] && [ "$f" -eq 0 ]; then f=1; fi
  passed=$((passed + p)); failed=$((failed + f))
  printf '%-4s %-28s %3d passed %2d failed  %6.2fs\n' "$([ "$rc" -eq 0 ] && echo ok || echo FAIL)" \
    "$name" "$p" "$f" "$(awk -v a="$t0" -v b="$t1" 'BEGIN{print b-a}')"
  if [ "$rc" -ne 0 ]; then bad_progs+=("$name"); sed -n '1,200p' "$log" | grep -E 'FAIL|Error|error|assert|expected|ERROR' | head -20; fi
}
for t in "$@"; do run_one "$(basename "$t")" "$t"; done
for s in tests/cli_*.sh; do [ -f "$s" ] && run_one "$(basename "$s" .sh)" bash "$s" "$BUILD/nervesim"; done
echo
[ ${#bad_progs[@]} -gt 0 ] && echo "failing: ${bad_progs[*]} (logs in $log_dir)"
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
