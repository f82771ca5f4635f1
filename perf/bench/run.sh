#!/usr/bin/env bash
# make bench: runs every perf/bench/bench_* program (bench_machine first: the others read the
# machine's figures from perf/results/machine.txt), then every other perf/bench/*.sh script
# (whole-scene figures), keeps each full log in $BUILD/perf-logs, and collects the CSV rows
# they print (a header line starting with "kernel," then data rows) into
# perf/results/results.csv and perf/RESULTS.md.
set -u
BUILD=${BUILD:-build}
PY=${PYTHON:-/usr/bin/python3}
logs="$BUILD/perf-logs"; mkdir -p "$logs"
export OMP_PROC_BIND=${OMP_PROC_BIND:-close} OMP_PLACES=${OMP_PLACES:-cores} OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-passive}
export NS_MACHINE_TXT=${NS_MACHINE_TXT:-perf/results/machine.txt} BUILD
echo "OMP_PROC_BIND=$OMP_PROC_BIND OMP_PLACES=$OMP_PLACES OMP_WAIT_POLICY=$OMP_WAIT_POLICY"
rc=0
ordered=()
for b in "$@"; do [ "$(basename "$b")" = bench_machine ] && ordered+=("$b"); done
for b in "$@"; do [ "$(basename "$b")" = bench_machine ] || ordered+=("$b"); done
for b in "${ordered[@]}"; do
  echo "== $(basename "$b")"
  "$b" | tee "$logs/$(basename "$b").log"
  r=${PIPESTATUS[0]}; [ "$r" -eq 0 ] || { echo "== $(basename "$b"): exit $r"; rc=1; }
done
for s in perf/bench/*.sh; do
  [ "$s" = perf/bench/run.sh ] && continue
  n=$(basename "$s" .sh)
  echo "== $n"
  bash "$s" | tee "$logs/$n.log"
  r=${PIPESTATUS[0]}; [ "$r" -eq 0 ] || { echo "== $n: exit $r"; rc=1; }
done
"$PY" tools/perf_collect.py "$logs" perf/results/results.csv perf/RESULTS.md --machine "$NS_MACHINE_TXT" || rc=1
exit $rc
