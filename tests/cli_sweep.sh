#!/usr/bin/env bash
# sweep robustness: the sweep file gets the scene files' input checks; a SIGKILLed sweep leaves
# no scene running; a second sweep over a directory whose scenes are running reports them as
# running elsewhere (not FAILED) and overwrites no log; stale locks are taken over and said;
# every attempt keeps its own log; the exit code says what failed; the Slurm job array and its
# collect step give the serial summary.csv. Prints cmocka-style totals.
set -u
NS=$(realpath "${1:-build/nervesim}")
ROOT=$(pwd)
T=$(mktemp -d /tmp/ns_sweep_XXXXXX)
pids_to_reap=()
cleanup() { for p in "${pids_to_reap[@]}"; do kill -KILL "$p" 2>/dev/null; done; rm -rf "$T"; }
trap cleanup EXIT
pass=0; fail=0
ok() { echo "[       OK ] $1"; pass=$((pass + 1)); }
bad() { echo "[  FAILED  ] $1: $2"; fail=$((fail + 1)); }
# expect NAME RC TEXT -- command...: the exit code and a message fragment
expect() {
  local name=$1 want=$2 text=$3; shift 4
  local msg rc
  msg=$(timeout 20 "$@" 2>&1); rc=$?
  if [ $rc -eq "$want" ] && grep -qF -- "$text" <<<"$msg"; then ok "$name"; else bad "$name" "rc=$rc (want $want), no '$text' in: $msg"; fi
}
E=(scene.t_end_ms=2 stimulus.start_ms=0.5 grid.cells_per_diameter=6 grid.hz_um=1 bundle.length_um=10)
sweep_file() {  # file out_dir t_end_ms [extra axis line]
  printf '[sweep]\nbase = %s\nout_dir = %s\nset = %s scene.t_end_ms=%s\n[axis ac]\na0 = membrane.AC=0\na1 = membrane.AC=1\n%s' \
    "$ROOT/scenes/bundle_electrical.ini" "$2" "${E[*]}" "$3" "${4:-}" >"$1"
}

# (1) input checks shared with scene files
expect sweep_dev_zero_refused 2 "/dev/zero: not a regular file" -- "$NS" sweep /dev/zero
truncate -s 100M "$T/nul.ini"
expect sweep_100MB_nul_refused 2 "larger than 64 MiB" -- "$NS" sweep "$T/nul.ini"
printf '[sweep]\nbase = x.ini\0\n' >"$T/nul2.ini"
expect sweep_nul_byte_refused 2 "binary data (NUL byte" -- "$NS" sweep "$T/nul2.ini"
: >"$T/empty.ini"
expect sweep_empty_refused 2 "empty.ini: the sweep file has no keys" -- "$NS" sweep "$T/empty.ini"
printf '; nothing\n[sweep]\n' >"$T/comment.ini"
expect sweep_comment_only_refused 2 "has no keys" -- "$NS" sweep "$T/comment.ini"
printf '[sweep]\rbase = %s\rout_dir = %s\r[axis x]\ra = bundle.rows=1\rb = bundle.rows=2\r' \
  "$ROOT/scenes/bundle_coupled_rest.ini" "$T/cr" >"$T/cr.ini"
expect sweep_cr_line_ends_parsed 0 "2 scenes" -- "$NS" sweep "$T/cr.ini" --dry-run
printf '[sweep]\nbase = %s\nbase = %s\nout_dir = %s\n' "$ROOT/scenes/bundle_coupled_rest.ini" "$ROOT/scenes/bundle_coupled_rest.ini" "$T/o" >"$T/dup.ini"
expect sweep_duplicate_key_refused 2 "dup.ini:3: [sweep] base is given twice" -- "$NS" sweep "$T/dup.ini"
printf '[sweep]\nbase = %s\nout_dir = %s\n[axis x]\n.h = bundle.rows=1\n' "$ROOT/scenes/bundle_coupled_rest.ini" "$T/o" >"$T/label.ini"
expect sweep_bad_label_refused 2 "label.ini:5: [axis x] level label '.h' must be a file stem" -- "$NS" sweep "$T/label.ini"
printf '[sweep]\nbase = %s\nout_dir = %s\n[axis x]\na = bundle.rows=1\na = bundle.rows=2\n' "$ROOT/scenes/bundle_coupled_rest.ini" "$T/o" >"$T/lev.ini"
expect sweep_duplicate_level_refused 2 "level 'a' is given twice" -- "$NS" sweep "$T/lev.ini"
printf '[sweep]\nbase =\n' >"$T/nobase.ini"
expect sweep_empty_base_refused 2 "[sweep] base is empty" -- "$NS" sweep "$T/nobase.ini"

# The signal tests need scenes that outlast the signals' way: 400 ms on the strict kernel,
# without patch groups, about 4 s (groups and the vectorised kernel made 150 ms 0.2 s, and a
# scene finished before the signal reached it).
SLOW="400 numerics.patch_groups=off numerics.fast_kernels=false"
# (2) a SIGKILLed sweep: its scenes get SIGTERM, save checkpoints and stop; nothing runs on
sweep_file "$T/k.ini" "$T/k" "$SLOW"
"$NS" sweep "$T/k.ini" -j 2 --threads 1 >"$T/k1.out" 2>&1 &
sp=$!; pids_to_reap+=("$sp")
for i in $(seq 100); do [ -s "$T/k/a0.lock" ] && [ -s "$T/k/a1.lock" ] && break; sleep 0.1; done
sleep 0.5
kids=$(cat "$T/k/a0.lock" "$T/k/a1.lock" 2>/dev/null)
kill -KILL $sp; wait $sp 2>/dev/null
alive=1
for i in $(seq 100); do alive=0; for k in $kids; do kill -0 "$k" 2>/dev/null && alive=1; done; [ $alive -eq 0 ] && break; sleep 0.1; done
if [ -n "$kids" ] && [ $alive -eq 0 ] && [ -f "$T/k/a0.ckpt.h5" ] && [ -f "$T/k/a1.ckpt.h5" ]; then ok sweep_sigkill_stops_children
else bad sweep_sigkill_stops_children "children '$kids' alive=$alive; $(ls "$T/k")"; fi
# the rerun: stale locks taken over and said, checkpoints resumed, the first logs kept
sweep_file "$T/k.ini" "$T/k" "$SLOW"
msg=$("$NS" sweep "$T/k.ini" -j 2 --threads 1 2>&1); rc=$?
if [ $rc -eq 0 ] && [ "$(grep -c "stale lock" <<<"$msg")" -eq 2 ] && [ "$(grep -c "resuming from" <<<"$msg")" -eq 2 ] \
   && [ -s "$T/k/a0.log" ] && [ -s "$T/k/a0.1.log" ] && [ ! -e "$T/k/a0.lock" ]; then ok sweep_rerun_after_sigkill
else bad sweep_rerun_after_sigkill "rc=$rc $msg; $(ls "$T/k")"; fi

# (3) a second sweep while the first runs: "running elsewhere", exit 7, no log overwritten
sweep_file "$T/b.ini" "$T/b" "$SLOW"
# SIGHUP at its default disposition: under nohup or a CI runner it is inherited as ignored,
# which nervesim honours (and the test below would then wait for the whole sweep)
env --default-signal=HUP "$NS" sweep "$T/b.ini" -j 2 --threads 1 >"$T/b1.out" 2>&1 &
sp=$!; pids_to_reap+=("$sp")
for i in $(seq 100); do [ -s "$T/b/a0.lock" ] && [ -s "$T/b/a1.lock" ] && break; sleep 0.1; done
sleep 0.3
before=$(md5sum "$T/b/a0.log" | cut -d' ' -f1)
msg=$("$NS" sweep "$T/b.ini" -j 2 --threads 1 2>&1); rc=$?
after=$(md5sum "$T/b/a0.log" | cut -d' ' -f1)
if [ $rc -eq 7 ] && [ "$(grep -c "running elsewhere (PID" <<<"$msg")" -eq 2 ] && ! grep -q FAILED <<<"$msg" \
   && [ "$before" = "$after" ] && [ ! -e "$T/b/a0.1.log" ]; then ok sweep_concurrent_rerun_reports_running
else bad sweep_concurrent_rerun_reports_running "rc=$rc $msg"; fi
kill -HUP $sp; wait $sp; rc=$?
if [ $rc -eq $((128 + 1)) ] && [ "$(grep -c interrupted "$T/b1.out")" -ge 2 ] && [ -f "$T/b/a0.ckpt.h5" ]; then ok sweep_sighup_checkpoints
else bad sweep_sighup_checkpoints "rc=$rc $(cat "$T/b1.out")"; fi

# (4) exit codes: a scene that cannot run (6), one that fails numerically (4), the lock error
sweep_file "$T/c.ini" "$T/c" 2 'a9 = stimulus.fibre=9
'
msg=$("$NS" sweep "$T/c.ini" 2>&1); rc=$?
if [ $rc -eq 6 ] && grep -q "a9: FAILED (could not run).*see .*/c/a9.log" <<<"$msg" && grep -q "a0: ok" <<<"$msg"; then ok sweep_exit_scene_could_not_run
else bad sweep_exit_scene_could_not_run "rc=$rc $msg"; fi
sweep_file "$T/n.ini" "$T/n" 2 'nan = numerics.gate_scheme=fe numerics.dt_us=100 cable.method=implicit numerics.current_coupling=explicit numerics.allow_coarse_dt=true stimulus.amplitude_uA_cm2=4000 output.probe_interval_ms=0.1
'
msg=$("$NS" sweep "$T/n.ini" 2>&1); rc=$?
if [ $rc -eq 4 ] && grep -q "nan: FAILED (numerical trouble)" <<<"$msg"; then ok sweep_exit_numerical
else bad sweep_exit_numerical "rc=$rc $msg"; fi
sweep_file "$T/l.ini" "$T/l" 2
mkdir -p "$T/l/a0.lock"
expect sweep_lock_error_names_lock 3 "cannot create the scene lock $T/l/a0.lock: Is a directory" -- "$NS" sweep "$T/l.ini"

# (5) Slurm: --emit-slurm writes a job-array script naming every scene; its array tasks run by
# hand (a shell loop setting SLURM_ARRAY_TASK_ID, as Slurm would) and its collect step give
# the serial sweep's summary.csv byte for byte; --only runs one scene, --collect says what is
# missing
S4='[axis ac]
a0 = membrane.AC=0
a1 = membrane.AC=1
[axis st]
s1 = stimulus.amplitude_uA_cm2=100
s2 = stimulus.amplitude_uA_cm2=200
'
printf '[sweep]\nbase = %s\nout_dir = %s\nset = %s\n%s' "$ROOT/scenes/bundle_electrical.ini" "$T/ser" "${E[*]}" "$S4" >"$T/ser.ini"
printf '[sweep]\nbase = %s\nout_dir = %s\nset = %s\n%s' "$ROOT/scenes/bundle_electrical.ini" "$T/sl" "${E[*]}" "$S4" >"$T/sl.ini"
"$NS" sweep "$T/ser.ini" --threads 1 >/dev/null 2>&1
msg=$("$NS" sweep "$T/sl.ini" --emit-slurm "$T/job.sh" --threads 2 2>&1); rc=$?
names=0; for n in a0_s1 a0_s2 a1_s1 a1_s2; do grep -q "^#   [0-3]: $n\$" "$T/job.sh" && names=$((names + 1)); done
if [ $rc -eq 0 ] && grep -q "^#SBATCH --array=0-3\$" "$T/job.sh" && grep -q "^#SBATCH --cpus-per-task=2\$" "$T/job.sh" \
   && [ $names -eq 4 ] && bash -n "$T/job.sh" && [ -x "$T/job.sh" ] && [ ! -e "$T/sl/summary.csv" ]; then ok sweep_emit_slurm_script
else bad sweep_emit_slurm_script "rc=$rc names=$names $msg $(cat "$T/job.sh")"; fi
mkdir -p "$T/bin"  # a stand-in sbatch: bash FILE submits the array, then the collect job after it
printf '#!/bin/sh\necho "$@" >>"%s/sbatch.log"\necho "4242;cluster"\n' "$T" >"$T/bin/sbatch"; chmod +x "$T/bin/sbatch"
msg=$(PATH="$T/bin:$PATH" bash "$T/job.sh" 2>&1); rc=$?
if [ $rc -eq 0 ] && [ "$(sed -n 1p "$T/sbatch.log")" = "--parsable $T/job.sh" ] \
   && grep -qx -- "--dependency=afterany:4242 .*--wrap=bash $T/job.sh collect" <(sed -n 2p "$T/sbatch.log"); then ok sweep_slurm_submits_array_then_collect
else bad sweep_slurm_submits_array_then_collect "rc=$rc $msg $(cat "$T/sbatch.log")"; fi
for i in 3 1 0 2; do (cd / && SLURM_ARRAY_TASK_ID=$i SLURM_CPUS_PER_TASK=1 bash "$T/job.sh" >"$T/task$i.out" 2>&1) || echo "task $i: rc=$?" >>"$T/tasks.err"; done
msg=$(cd / && bash "$T/job.sh" collect 2>&1); rc=$?
if [ $rc -eq 0 ] && [ ! -e "$T/tasks.err" ] && grep -q "4 of 4 scenes complete" <<<"$msg" && cmp "$T/ser/summary.csv" "$T/sl/summary.csv" \
   && grep -q "\[1/1\] a1_s2: ok" "$T/task3.out"; then ok sweep_slurm_tasks_then_collect_equal_serial
else bad sweep_slurm_tasks_then_collect_equal_serial "rc=$rc $msg $(cat "$T"/task*.out "$T/tasks.err" 2>/dev/null)"; fi
msg=$(SLURM_ARRAY_TASK_ID=1 bash "$T/job.sh" 2>&1); rc=$?
if [ $rc -eq 0 ] && grep -q "a0_s2: complete, skipped" <<<"$msg"; then ok sweep_slurm_task_rerun_skips
else bad sweep_slurm_task_rerun_skips "rc=$rc $msg"; fi
rm "$T/sl/a1_s1.h5"
msg=$("$NS" sweep "$T/sl.ini" --collect 2>&1); rc=$?
if [ $rc -eq 6 ] && grep -q "a1_s1: not complete" <<<"$msg" && grep -q "3 of 4 scenes complete" <<<"$msg" \
   && [ "$(grep -c '^a1_s1,' "$T/sl/summary.csv")" -eq 0 ] && [ "$(grep -c '^a0_s1,' "$T/sl/summary.csv")" -gt 0 ]; then ok sweep_collect_names_missing
else bad sweep_collect_names_missing "rc=$rc $msg"; fi
expect sweep_only_out_of_range 1 "--only 4: $T/sl.ini has 4 scenes (0 to 3)" -- "$NS" sweep "$T/sl.ini" --only 4
expect sweep_only_with_collect_refused 1 "exclude each other" -- "$NS" sweep "$T/sl.ini" --only 1 --collect
expect sweep_emit_slurm_unwritable 3 "cannot write $T/nodir/job.sh.tmp" -- "$NS" sweep "$T/sl.ini" --emit-slurm "$T/nodir/job.sh"

echo "[==========] $((pass + fail)) test(s) run."
echo "[  PASSED  ] $pass test(s)."
[ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
[ $fail -eq 0 ]
