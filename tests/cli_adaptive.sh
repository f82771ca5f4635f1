#!/usr/bin/env bash
# Adaptive membrane steps (numerics.dt_control = adaptive) and checkpoints: the step length is
# state, so a run stopped part-way and resumed gives the same output file as the
# uninterrupted run (h5diff) -- electrical-only, and coupled with a load (stopped at a step
# boundary and in mid-solve); probe samples land exactly on the probe grid; a scene the
# estimate cannot serve (cable.method = cn) is refused naming the key.
set -u
NS=$(realpath "${1:-build/nervesim}")
ROOT=$(pwd)
T=$(mktemp -d /tmp/ns_adapt_XXXXXX)
trap 'rm -rf "$T"' EXIT
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
export SOURCE_DATE_EPOCH=1700000000
pass=0; fail=0
ok() { echo "[       OK ] $1"; pass=$((pass + 1)); }
bad() { echo "[  FAILED  ] $1: $2"; fail=$((fail + 1)); }
resume_cmd() { sed -n 's/^nervesim: resume with: //p' "$1" | tail -1; }
A=(--set numerics.dt_control=adaptive --set numerics.dt_atol_mV=0.01 --quiet)

# (1) electrical only: the small thin axon, one spike and a quiet stretch
E=(--set scene.t_end_ms=8 --set bundle.length_um=1000 --set grid.hz_um=20 --set stimulus.start_ms=0.5
   --set output.probe_interval_ms=0.1 "${A[@]}")
S="$ROOT/scenes/thin_axon.ini"
mkdir -p "$T"/{a,b,c,d,e}
"$NS" run "$S" "${E[@]}" -o "$T/a/r.h5" || bad elec_reference "exit $?"
NERVESIM_STOP_AFTER_STEPS=37 "$NS" run "$S" "${E[@]}" -o "$T/b/r.h5" --checkpoint-every-ms 2 2>"$T/b/err"; rc=$?
[ $rc -eq 130 ] && [ -f "$T/b/r.ckpt.h5" ] && ok elec_stop_saves_checkpoint || bad elec_stop_saves_checkpoint "rc=$rc $(cat "$T/b/err")"
(cd "$ROOT" && eval "$(resume_cmd "$T/b/err")" --quiet) 2>"$T/b/err2" || bad elec_resume "$(cat "$T/b/err2")"
h5diff "$T/a/r.h5" "$T/b/r.h5" >"$T/diff" 2>&1 && ok elec_adaptive_resume_bit_identical \
  || bad elec_adaptive_resume_bit_identical "$(head -5 "$T/diff")"
# every probe time is k * 0.1 ms to round-off (landed on, not the next step after; 0.7 is also
# the stimulus end 0.5 + 0.2, one ulp below 7 * 0.1)
"${PYTHON:-/usr/bin/python3}" -c '
import sys, h5py
t = h5py.File(sys.argv[1], "r")["/probes/f1/time_ms"][:]
sys.exit(not (len(t) == 81 and all(abs(x - k * 0.1) <= 1e-12 for k, x in enumerate(t))))' "$T/a/r.h5" \
  && ok probe_times_on_grid || bad probe_times_on_grid "not exactly k * 0.1 ms"

# (2) coupled, a load on at 0.5 ms and a spike: stopped at a step boundary, and in mid-solve
S="$ROOT/scenes/bundle_coupled_rest.ini"
C=(--set scene.t_end_ms=2.5 --set stimulus.start_ms=1 --set load.on_ms=0.5 --set load.type=stretch
   --set load.stretch_percent=2 --set grid.cells_per_diameter=6 --set grid.hz_um=1
   --set bundle.length_um=10 --set output.snapshot_interval_ms=0.5 "${A[@]}")
"$NS" run "$S" "${C[@]}" -o "$T/c/r.h5" || bad coupled_reference "exit $?"
NERVESIM_STOP_AFTER_STEPS=25 "$NS" run "$S" "${C[@]}" -o "$T/d/r.h5" --checkpoint-every-ms 0.5 2>"$T/d/err"; rc=$?
[ $rc -eq 130 ] || bad coupled_stop "rc=$rc $(cat "$T/d/err")"
(cd "$ROOT" && eval "$(resume_cmd "$T/d/err")" --quiet) 2>"$T/d/err2" || bad coupled_resume "$(cat "$T/d/err2")"
h5diff "$T/c/r.h5" "$T/d/r.h5" >"$T/diff" 2>&1 && ok coupled_adaptive_resume_bit_identical \
  || bad coupled_adaptive_resume_bit_identical "$(head -5 "$T/diff")"
NERVESIM_STOP_AFTER_EVALS=40 "$NS" run "$S" "${C[@]}" -o "$T/e/r.h5" --checkpoint-every-ms 0.5 2>"$T/e/err"; rc=$?
[ $rc -eq 143 ] && grep -q "(step [0-9]*);" "$T/e/err" || bad coupled_stop_mid_solve "rc=$rc $(cat "$T/e/err")"
(cd "$ROOT" && eval "$(resume_cmd "$T/e/err")" --quiet) 2>"$T/e/err2" || bad coupled_resume_mid_solve "$(cat "$T/e/err2")"
h5diff "$T/c/r.h5" "$T/e/r.h5" >"$T/diff" 2>&1 && ok coupled_adaptive_mid_solve_resume_bit_identical \
  || bad coupled_adaptive_mid_solve_resume_bit_identical "$(head -5 "$T/diff")"

# (3) refused: the estimate is TR-BDF2's
out=$("$NS" run "$ROOT/scenes/thin_axon.ini" --set cable.method=cn "${A[@]}" -o "$T/x.h5" 2>&1); rc=$?
[ $rc -ne 0 ] && echo "$out" | grep -q "dt_control = adaptive needs" && ok refuses_non_trbdf2 \
  || bad refuses_non_trbdf2 "rc=$rc $out"

echo "[  PASSED  ] $pass tests"
[ "$fail" -eq 0 ] || echo "[  FAILED  ] $fail tests"
[ "$fail" -eq 0 ]
