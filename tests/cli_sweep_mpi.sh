#!/usr/bin/env bash
# sweep under MPI (docs/sweeps.md): `mpirun -n 2 nervesim sweep` gives the serial summary.csv
# byte for byte; a scene that fails on rank 1 is reported with its rank and exit code and the
# sweep's exit code says so; the re-run skips the finished scene and resumes the failed one
# from its checkpoint; a nervesim built without MPI refuses to be one of several ranks.
# Skipped (with a message) when mpirun is missing or nervesim was built without MPI, unless
# NS_REQUIRE_MPI=1 (make verify), which makes that a failure. Prints cmocka-style totals.
set -u
NS=$(realpath "${1:-build/nervesim}")
ROOT=$(pwd)
T=$(mktemp -d /tmp/ns_sweep_mpi_XXXXXX)
pids_to_reap=()
cleanup() { for p in "${pids_to_reap[@]}"; do kill -KILL "$p" 2>/dev/null; done; rm -rf "$T"; }
trap cleanup EXIT
pass=0; fail=0
ok() { echo "[       OK ] $1"; pass=$((pass + 1)); }
bad() { echo "[  FAILED  ] $1: $2"; fail=$((fail + 1)); }
totals() {
  echo "[==========] $((pass + fail)) test(s) run."
  echo "[  PASSED  ] $pass test(s)."
  [ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
  [ $fail -eq 0 ]
}
E=(stimulus.start_ms=0.5 grid.cells_per_diameter=6 grid.hz_um=1 bundle.length_um=10)
sweep_file() {  # file out_dir t_end_ms axis-lines
  printf '[sweep]\nbase = %s\nout_dir = %s\nset = %s scene.t_end_ms=%s\n%s' \
    "$ROOT/scenes/bundle_electrical.ini" "$2" "${E[*]}" "$3" "$4" >"$1"
}
TINY='[axis ac]
a0 = membrane.AC=0
a1 = membrane.AC=1
[axis st]
s1 = stimulus.amplitude_uA_cm2=100
s2 = stimulus.amplitude_uA_cm2=200
'

# built without MPI: launched as one of two ranks it says so and runs nothing (no mpirun needed)
if ! ldd "$NS" | grep -q libmpi; then
  sweep_file "$T/s.ini" "$T/s" 2 "$TINY"
  msg=$(OMPI_COMM_WORLD_SIZE=2 OMPI_COMM_WORLD_RANK=0 "$NS" sweep "$T/s.ini" 2>&1); rc=$?
  if [ $rc -eq 1 ] && grep -q "built without MPI" <<<"$msg" && [ ! -e "$T/s" ]; then ok sweep_stub_refuses_ranks
  else bad sweep_stub_refuses_ranks "rc=$rc $msg"; fi
  if [ "${NS_REQUIRE_MPI:-0}" = 1 ]; then bad sweep_mpi "$NS was built without MPI (install libopenmpi-dev, then make)"
  else echo "SKIP: $NS was built without MPI (libopenmpi-dev missing at build time, or MPI=0): MPI sweep tests skipped"; fi
  totals; exit
fi
if ! command -v mpirun >/dev/null; then
  if [ "${NS_REQUIRE_MPI:-0}" = 1 ]; then bad sweep_mpi "mpirun not found (apt-get install openmpi-bin)"
  else echo "SKIP: mpirun not found (apt-get install openmpi-bin): MPI sweep tests skipped"; fi
  totals; exit
fi
# Under make SANITIZE=1: OpenMPI's own allocations at MPI_Init are not reported as leaks
# (tests/lsan_mpi.supp; full stacks so that they name its libraries); harmless otherwise.
export LSAN_OPTIONS="suppressions=$ROOT/tests/lsan_mpi.supp:print_suppressions=0${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
export ASAN_OPTIONS="fast_unwind_on_malloc=0${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
MPIRUN=(timeout 300 mpirun --allow-run-as-root --oversubscribe -n 2)

# (1) 2 ranks, 4 scenes: the serial summary.csv byte for byte; both ranks ran scenes; the
# scenes' own runs never start MPI (the children are plain `nervesim run`)
sweep_file "$T/ser.ini" "$T/ser" 2 "$TINY"
sweep_file "$T/par.ini" "$T/par" 2 "$TINY"
t0=$(date +%s.%N)
"$NS" sweep "$T/ser.ini" --threads 1 >"$T/ser.out" 2>&1; rc_s=$?
t1=$(date +%s.%N)
"${MPIRUN[@]}" "$NS" sweep "$T/par.ini" --threads 1 >"$T/par.out" 2>&1; rc_p=$?
t2=$(date +%s.%N)
echo "tiny sweep (4 scenes): serial $(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.2f", b-a}') s, 2 ranks $(awk -v a="$t1" -v b="$t2" 'BEGIN{printf "%.2f", b-a}') s (mpirun start included)"
if [ $rc_s -eq 0 ] && [ $rc_p -eq 0 ] && cmp "$T/ser/summary.csv" "$T/par/summary.csv" \
   && [ "$(grep -c ': ok (' "$T/par.out")" -eq 4 ] && [ "$(grep -c '^wrote .*summary.csv' "$T/par.out")" -eq 1 ]; then
  ok sweep_mpi_summary_equals_serial
else bad sweep_mpi_summary_equals_serial "rc=$rc_s/$rc_p $(cat "$T/par.out")"; fi
if grep -q 'ok (.*\[rank 0 on' "$T/par.out" && grep -q 'ok (.*\[rank 1 on' "$T/par.out"; then ok sweep_mpi_both_ranks_ran_scenes
else bad sweep_mpi_both_ranks_ran_scenes "$(cat "$T/par.out")"; fi
# re-run: every scene complete, skipped, the same summary
"${MPIRUN[@]}" "$NS" sweep "$T/par.ini" --threads 1 >"$T/par2.out" 2>&1; rc=$?
if [ $rc -eq 0 ] && [ "$(grep -c 'complete, skipped' "$T/par2.out")" -eq 4 ] && cmp -s "$T/ser/summary.csv" "$T/par/summary.csv"; then
  ok sweep_mpi_rerun_skips_complete
else bad sweep_mpi_rerun_skips_complete "rc=$rc $(cat "$T/par2.out")"; fi
# a dry run lists every scene once (rank 0 alone)
sweep_file "$T/dry.ini" "$T/dry" 2 "$TINY"
msg=$("${MPIRUN[@]}" "$NS" sweep "$T/dry.ini" --dry-run 2>&1); rc=$?
if [ $rc -eq 0 ] && [ "$(grep -c -- " run .*-o $T/dry/" <<<"$msg")" -eq 4 ] && grep -q "sweep: 4 run" <<<"$msg" && [ ! -e "$T/dry" ]; then ok sweep_mpi_dry_run
else bad sweep_mpi_dry_run "rc=$rc $msg"; fi
# a bad sweep file: one message (rank 0's), exit 2, nothing run
printf '[sweep]\nbase =\n' >"$T/bad.ini"
msg=$("${MPIRUN[@]}" "$NS" sweep "$T/bad.ini" 2>&1); rc=$?
if [ $rc -eq 2 ] && [ "$(grep -c "base is empty" <<<"$msg")" -eq 1 ]; then ok sweep_mpi_bad_file_one_message
else bad sweep_mpi_bad_file_one_message "rc=$rc $msg"; fi

# (2) a scene killed on rank 1 (rank 0 is busy with scene 0, so scene 1 goes to rank 1):
# reported with scene, rank and exit code, exit 6; the re-run skips scene 0 and resumes scene 1
# from its periodic checkpoint; the summary equals the serial sweep's
LONG='[axis ac]
a0 = membrane.AC=0
a1 = membrane.AC=1
'
# Long scenes run on the strict kernel without patch groups: the signal and kill tests need
# them to outlast the signals' way (groups and the vectorised kernel made 20 ms 0.03 s)
SLOW="numerics.patch_groups=off numerics.fast_kernels=false"
sweep_file "$T/k.ini" "$T/k" "60 $SLOW" "$LONG"
"${MPIRUN[@]}" "$NS" sweep "$T/k.ini" --threads 1 --checkpoint-every-ms 2 >"$T/k1.out" 2>&1 &
mp=$!; pids_to_reap+=("$mp")
for i in $(seq 300); do [ -s "$T/k/a1.lock" ] && [ -f "$T/k/a1.ckpt.h5" ] && break; sleep 0.1; done
kid=$(cat "$T/k/a1.lock" 2>/dev/null)
[ -n "$kid" ] && kill -KILL "$kid"
wait $mp; rc=$?
if [ $rc -eq 6 ] && grep -q "a1: FAILED (could not run) (.*killed by signal 9); see $T/k/a1.log \[rank 1 on" "$T/k1.out" \
   && grep -q "a0: ok (.*\[rank 0 on" "$T/k1.out" && grep -q "^  failed: a1: FAILED" "$T/k1.out"; then
  ok sweep_mpi_rank1_failure_reported
else bad sweep_mpi_rank1_failure_reported "rc=$rc kid=$kid $(cat "$T/k1.out")"; fi
"${MPIRUN[@]}" "$NS" sweep "$T/k.ini" --threads 1 --checkpoint-every-ms 2 >"$T/k2.out" 2>&1; rc=$?
sweep_file "$T/ks.ini" "$T/ks" "60 $SLOW" "$LONG"
"$NS" sweep "$T/ks.ini" --threads 1 >/dev/null 2>&1
if [ $rc -eq 0 ] && grep -q "a0: complete, skipped" "$T/k2.out" && grep -q "a1: resuming from $T/k/a1.ckpt.h5" "$T/k2.out" \
   && grep -q "a1: ok" "$T/k2.out" && [ -s "$T/k/a1.1.log" ] && cmp "$T/k/summary.csv" "$T/ks/summary.csv"; then
  ok sweep_mpi_rerun_resumes_failed
else bad sweep_mpi_rerun_resumes_failed "rc=$rc $(cat "$T/k2.out")"; fi

# (3) SIGTERM to rank 1's sweep process stops the whole sweep: both ranks' scenes checkpoint,
# every rank exits 143 (the scenes must outlast the signal's way: see SLOW)
sweep_file "$T/h.ini" "$T/h" "400 $SLOW" "$LONG"
"${MPIRUN[@]}" "$NS" sweep "$T/h.ini" --threads 1 >"$T/h1.out" 2>&1 &
mp=$!; pids_to_reap+=("$mp")
for i in $(seq 300); do [ -s "$T/h/a0.lock" ] && [ -s "$T/h/a1.lock" ] && break; sleep 0.1; done
sleep 0.5
kid=$(cat "$T/h/a1.lock" 2>/dev/null); rank1=$(ps -o ppid= -p "${kid:-0}" | tr -d ' ')
[ -n "$rank1" ] && kill -TERM "$rank1"
wait $mp; rc=$?
if [ $rc -eq 143 ] && [ "$(grep -c ": interrupted (" "$T/h1.out")" -eq 2 ] && [ -f "$T/h/a0.ckpt.h5" ] && [ -f "$T/h/a1.ckpt.h5" ]; then
  ok sweep_mpi_signal_on_rank1_stops_all
else bad sweep_mpi_signal_on_rank1_stops_all "rc=$rc rank1=$rank1 $(cat "$T/h1.out")"; fi

# (4) one rank's options that need a single process are refused under mpirun
msg=$("${MPIRUN[@]}" "$NS" sweep "$T/par.ini" --only 1 2>&1); rc=$?
if [ $rc -eq 1 ] && [ "$(grep -c "not under mpirun" <<<"$msg")" -eq 1 ]; then ok sweep_mpi_only_refused
else bad sweep_mpi_only_refused "rc=$rc $msg"; fi

totals
