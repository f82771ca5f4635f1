#!/usr/bin/env bash
# make bench: runs every perf/bench_* program, keeps its full log in $BUILD/perf-logs, and
# collects the CSV rows they print (a header line starting with "kernel," then data rows)
# into perf/results.csv and perf/RESULTS.md.
set -u
BUILD=${BUILD:-build}
PY=${PYTHON:-/usr/bin/python3}
logs="$BUILD/perf-logs"; mkdir -p "$logs"
export OMP_PROC_BIND=${OMP_PROC_BIND:-close} OMP_PLACES=${OMP_PLACES:-cores} OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-passive}
echo "OMP_PROC_BIND=$OMP_PROC_BIND OMP_PLACES=$OMP_PLACES OMP_WAIT_POLICY=$OMP_WAIT_POLICY"
for b in "$@"; do
  echo "== $(basename "$b")"
  "$b" | tee "$logs/$(basename "$b").log"
done
"$PY" tools/perf_collect.py "$logs" perf/results.csv perf/RESULTS.md
