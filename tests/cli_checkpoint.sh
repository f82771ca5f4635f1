#!/usr/bin/env bash
# Checkpoint and restart (docs/usage.md "Checkpoint and restart"): a coupled scene (membrane +
# mechanics, snapshots on) stopped part-way and resumed, twice in a row, gives the same output
# file as the uninterrupted run (h5diff: every dataset and attribute; the XDMF byte for byte);
# the same after a real SIGINT and after a SIGKILL (from the last periodic checkpoint);
# electrical-only, mechanics-only and membrane-layer-past-yield variants; bad checkpoints are refused with a message
# naming the file and what is wrong and write nothing; a checkpoint blocks a fresh run unless
# --force; a numerical fault keeps the last good checkpoint; an interrupted sweep resumes.
set -u
NS=$(realpath "${1:-build/nervesim}")
PY=${PYTHON:-/usr/bin/python3}
ROOT=$(pwd)
T=$(mktemp -d /tmp/ns_ckpt_XXXXXX)
trap 'rm -rf "$T"' EXIT
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
# outputs record their creation time (root attribute created_utc): a fixed SOURCE_DATE_EPOCH
# makes the resumed and the uninterrupted outputs comparable whole
export SOURCE_DATE_EPOCH=1700000000
pass=0; fail=0
ok() { echo "[       OK ] $1"; pass=$((pass + 1)); }
bad() { echo "[  FAILED  ] $1: $2"; fail=$((fail + 1)); }
# same A B NAME: the two output files agree (h5diff exit 0) and so do their XDMF sidecars
same() {
  if h5diff "$1" "$2" >"$T/diff" 2>&1 && cmp -s "${1%.h5}.xdmf" "${2%.h5}.xdmf"; then ok "$3"
  else bad "$3" "$(head -5 "$T/diff")"; fi
}
# The resume command printed on stderr after "resume with:", run as printed.
resume_cmd() { sed -n 's/^nervesim: resume with: //p' "$1" | tail -1; }

S="$ROOT/scenes/bundle_coupled_rest.ini"
C=(--set scene.t_end_ms=2.5 --set stimulus.start_ms=1 --set load.on_ms=0.5 --set load.type=stretch
   --set load.stretch_percent=2 --set grid.cells_per_diameter=6 --set grid.hz_um=1
   --set bundle.length_um=10 --set output.snapshot_interval_ms=0.5 --quiet)
mkdir -p "$T"/{a,b,c,k,e,m,x}
"$NS" run "$S" "${C[@]}" -o "$T/a/r.h5" || bad reference_run "exit $?"

# (1) stopped at step 130, resumed and stopped again at 190 (the run overwrites its own
# checkpoint), resumed to the end with the printed command.
NERVESIM_STOP_AFTER_STEPS=130 "$NS" run "$S" "${C[@]}" -o "$T/b/r.h5" --checkpoint-every-ms 0.5 2>"$T/b/err1"; rc=$?
if [ $rc -eq 130 ] && [ -f "$T/b/r.ckpt.h5" ] && [ ! -e "$T/b/r.h5" ] && [ ! -e "$T/b/r.h5.tmp" ] \
   && grep -q "stopped by SIGINT at t = 0.65 ms (step 130 of 500)" "$T/b/err1" && [ -n "$(resume_cmd "$T/b/err1")" ]; then
  ok stop_saves_checkpoint_no_output; else bad stop_saves_checkpoint_no_output "rc=$rc $(cat "$T/b/err1")"; fi
(cd "$ROOT" && NERVESIM_STOP_AFTER_STEPS=190 eval "$(resume_cmd "$T/b/err1")" --quiet) 2>"$T/b/err2"; rc=$?
[ $rc -eq 130 ] && grep -q "step 190 of 500" "$T/b/err2" && ok resumed_run_stops_again \
  || bad resumed_run_stops_again "rc=$rc $(cat "$T/b/err2")"
(cd "$ROOT" && eval "$(resume_cmd "$T/b/err2")" --quiet) 2>"$T/b/err3" || bad resume_to_end "$(cat "$T/b/err3")"
same "$T/a/r.h5" "$T/b/r.h5" coupled_resume_bit_identical
[ ! -e "$T/b/r.ckpt.h5" ] && ok completed_run_removes_checkpoint || bad completed_run_removes_checkpoint "left"

# (2) a real SIGINT once the first periodic checkpoint exists (job control: the background run
# gets SIGINT's default disposition instead of the ignored one). A shell started with SIGINT
# ignored (nohup, a background CI job) cannot give it back to its children: then SIGTERM.
sig=INT code=130
ign=$(awk '/^SigIgn/ {print $2}' /proc/$$/status 2>/dev/null)
if [ -n "$ign" ] && (( (16#$ign & 2) != 0 )); then sig=TERM code=143; fi
set -m
"$NS" run "$S" "${C[@]}" -o "$T/c/r.h5" --checkpoint-every-ms 0.25 2>"$T/c/err" &
pid=$!
for _ in $(seq 400); do [ -f "$T/c/r.ckpt.h5" ] && break; sleep 0.025; done
kill -$sig $pid; wait $pid; rc=$?
set +m
if [ $rc -eq $code ] && grep -q "stopped by SIG$sig" "$T/c/err"; then
  (cd "$ROOT" && eval "$(resume_cmd "$T/c/err")" --quiet) 2>>"$T/c/err"
  same "$T/a/r.h5" "$T/c/r.h5" sigint_resume_bit_identical
else bad sigint_resume_bit_identical "rc=$rc $(cat "$T/c/err")"; fi

# (3) SIGKILL (a crash): the last periodic checkpoint is intact and resumes.
"$NS" run "$S" "${C[@]}" -o "$T/k/r.h5" --checkpoint-every-ms 0.25 2>/dev/null &
pid=$!
for _ in $(seq 400); do [ -f "$T/k/r.ckpt.h5" ] && break; sleep 0.025; done
kill -KILL $pid; wait $pid 2>/dev/null
if [ -f "$T/k/r.ckpt.h5" ] && [ ! -e "$T/k/r.h5" ] && "$NS" run --resume "$T/k/r.ckpt.h5" --quiet 2>"$T/k/err"; then
  same "$T/a/r.h5" "$T/k/r.h5" sigkill_periodic_checkpoint_resumes
else bad sigkill_periodic_checkpoint_resumes "$(cat "$T/k/err" 2>/dev/null)"; fi

# (4) electrical only and mechanics only.
E=("$ROOT/scenes/bundle_electrical.ini" --set scene.t_end_ms=3 --set stimulus.start_ms=1
   --set grid.cells_per_diameter=6 --set grid.hz_um=1 --set bundle.length_um=10 --quiet)
M=("$ROOT/scenes/mech/bundle_stretch.ini" --set scene.t_end_ms=4 --set load.on_ms=1 --set load.off_ms=3
   --set load.stretch_percent=2 --set output.probe_interval_ms=0.5 --set grid.cells_per_diameter=6
   --set grid.hz_um=1 --set bundle.length_um=10 --set output.snapshot_interval_ms=1 --quiet)
# l: the membrane layer's own plastic history (membrane.layer_strain): a 30 % stretch yields
# it, the stop falls during the held load and the release after it unloads the resumed layer
Y=("$ROOT/scenes/mech/bundle_stretch.ini" --set scene.t_end_ms=4 --set load.on_ms=1 --set load.off_ms=3
   --set load.stretch_percent=30 --set output.probe_interval_ms=0.5 --set grid.cells_per_diameter=6
   --set grid.hz_um=1 --set bundle.length_um=10 --set output.snapshot_interval_ms=1 --quiet)
mkdir -p "$T/l"
for v in e m l; do
  case $v in e) args=("${E[@]}"); stop=170 ;; m) args=("${M[@]}"); stop=4 ;; l) args=("${Y[@]}"); stop=3 ;; esac
  "$NS" run "${args[@]}" -o "$T/$v/a.h5" && NERVESIM_STOP_AFTER_STEPS=$stop "$NS" run "${args[@]}" -o "$T/$v/r.h5" 2>/dev/null
  rc=$?
  if [ $rc -eq 130 ] && "$NS" run "${args[@]}" --resume "$T/$v/r.ckpt.h5" -o "$T/$v/r.h5" 2>"$T/$v/err"; then
    sed -i 's/r\.h5:/a.h5:/' "$T/$v/r.xdmf"
    case $v in e) name=electrical ;; m) name=mechanics ;; l) name=layer_yield ;; esac
    same "$T/$v/a.h5" "$T/$v/r.h5" "resume_bit_identical_$name"
  else bad "resume_$v" "rc=$rc $(cat "$T/$v/err" 2>/dev/null)"; fi
done

# (5) bad checkpoints: refused, exit 2, a message naming the file and the trouble, no output.
NERVESIM_STOP_AFTER_STEPS=50 "$NS" run "$S" "${C[@]}" -o "$T/x/r.h5" 2>/dev/null
refused() {  # NAME EXPECTED-TEXT CKPT [extra run args...]
  local name=$1 want=$2 ck=$3; shift 3
  msg=$("$NS" run "$@" --resume "$ck" -o "$T/x/out.h5" --quiet 2>&1); rc=$?
  if [ $rc -eq 2 ] && grep -qF -- "$want" <<<"$msg" && grep -qF -- "$ck" <<<"$msg" \
     && [ ! -e "$T/x/out.h5" ] && [ ! -e "$T/x/out.h5.tmp" ]; then ok "$name"; else bad "$name" "rc=$rc $msg"; fi
}
head -c 200000 "$T/x/r.ckpt.h5" >"$T/x/trunc.ckpt.h5"
refused refuses_truncated "truncated" "$T/x/trunc.ckpt.h5"
cp "$T/x/r.ckpt.h5" "$T/x/flip.ckpt.h5"
"$PY" - "$T/x/flip.ckpt.h5" <<'PYEOF'
import sys, h5py
with h5py.File(sys.argv[1], "r") as f: off = f["/state/mech/u"].id.get_offset()
with open(sys.argv[1], "r+b") as f:
    f.seek(off + 8 * 700 + 2); b = f.read(1); f.seek(-1, 1); f.write(bytes([b[0] ^ 0x20]))
PYEOF
refused refuses_corrupt "checksum mismatch" "$T/x/flip.ckpt.h5"
refused refuses_other_scene "hz_um = 0.5" "$T/x/r.ckpt.h5" "$S" "${C[@]}" --set grid.hz_um=0.5
refused refuses_changed_key "stretch_percent = 3" "$T/x/r.ckpt.h5" --set load.stretch_percent=3
refused refuses_plain_output "not a checkpoint" "$T/a/r.h5"
"$NS" run "$S" "${C[@]}" --resume "$T/x/r.ckpt.h5" -o "$T/x/same.h5" --quiet 2>/dev/null \
  && [ -f "$T/x/same.h5" ] && ok resume_with_matching_scene_file || bad resume_with_matching_scene_file "refused"

# (6) a checkpoint belongs to an unfinished run: a fresh run beside it is refused unless --force.
cp "$T/x/r.ckpt.h5" "$T/x/keep.ckpt.h5"; sum0=$(md5sum <"$T/x/keep.ckpt.h5")
msg=$("$NS" run "$S" "${C[@]}" -o "$T/x/keep.h5" 2>&1); rc=$?
[ $rc -ne 0 ] && grep -q -- "--resume" <<<"$msg" && grep -q -- "--force" <<<"$msg" && [ ! -e "$T/x/keep.h5" ] \
  && [ "$(md5sum <"$T/x/keep.ckpt.h5")" = "$sum0" ] && ok existing_checkpoint_not_replaced \
  || bad existing_checkpoint_not_replaced "rc=$rc $msg"

# (7) a numerical fault (forward-Euler gates at 100 us with the frozen-current cable step blow
# up in the action potential at 2.8 ms): exit 4, the last good checkpoint (2.5 ms) is kept and named, no output.
F=("$ROOT/scenes/bundle_electrical.ini" --set scene.t_end_ms=3 --set stimulus.start_ms=1
   --set numerics.gate_scheme=fe --set numerics.dt_us=100 --set grid.cells_per_diameter=6
   --set grid.hz_um=1 --set bundle.length_um=10 --set cable.method=implicit
   --set numerics.current_coupling=explicit --set output.probe_interval_ms=0.1 --quiet)
msg=$("$NS" run "${F[@]}" --checkpoint-every-ms 0.5 -o "$T/x/fault.h5" 2>&1); rc=$?
t_ck=$(h5dump -a /checkpoint/time_ms "$T/x/fault.ckpt.h5" 2>/dev/null | sed -n 's/.*(0): //p')
if [ $rc -eq 4 ] && grep -q "last good checkpoint (t = 2.5 ms) is kept in $T/x/fault.ckpt.h5" <<<"$msg" \
   && [ "$t_ck" = "2.5" ] && [ ! -e "$T/x/fault.h5" ]; then ok fault_keeps_last_good_checkpoint
else bad fault_keeps_last_good_checkpoint "rc=$rc t_ck=$t_ck $msg"; fi

# (8) sweep: interrupted scenes leave checkpoints, not outputs, and are resumed by the rerun.
for d in sw ref; do cat >"$T/$d.ini" <<SWEEP
[sweep]
base = $ROOT/scenes/bundle_electrical.ini
out_dir = $T/$d
set = scene.t_end_ms=2 stimulus.start_ms=0.5 grid.cells_per_diameter=6 grid.hz_um=1 bundle.length_um=10
[axis ac]
a0 = membrane.AC=0
a1 = membrane.AC=1
SWEEP
done
"$NS" sweep "$T/ref.ini" >"$T/ref.log" 2>&1
NERVESIM_STOP_AFTER_STEPS=80 "$NS" sweep "$T/sw.ini" >"$T/sw1.log" 2>&1; rc=$?
[ $rc -ne 0 ] && [ "$(grep -c interrupted "$T/sw1.log")" -ge 2 ] && [ -z "$(ls "$T"/sw/a?.h5 2>/dev/null)" ] \
  && [ -f "$T/sw/a0.ckpt.h5" ] && [ -f "$T/sw/a1.ckpt.h5" ] && ok sweep_interrupted_leaves_no_output \
  || bad sweep_interrupted_leaves_no_output "rc=$rc $(cat "$T/sw1.log")"
"$NS" sweep "$T/sw.ini" >"$T/sw2.log" 2>&1; rc=$?
if [ $rc -eq 0 ] && [ "$(grep -c "resuming from" "$T/sw2.log")" -eq 2 ] && ! grep -q "complete, skipped" "$T/sw2.log"; then
  for n in a0 a1; do same "$T/ref/$n.h5" "$T/sw/$n.h5" "sweep_resumed_${n}_identical"; done
else bad sweep_resumes_checkpoints "rc=$rc $(cat "$T/sw2.log")"; fi

echo "[==========] $((pass + fail)) test(s) run."
echo "[  PASSED  ] $pass test(s)."
[ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
[ $fail -eq 0 ]
