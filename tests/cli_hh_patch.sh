#!/usr/bin/env bash
# The space-clamped patch mode on the command line (docs/hh-patch.md) and the probe-interval
# rule: scenes/hh_patch.ini runs and `report --trace f1` shows V, the gates and the currents;
# the voltage clamp runs; the mode's refusals name the keys; a stopped patch run resumes bit
# for bit; a probe interval below the step or off its grid is refused with the nearest valid
# values, unless output.probe_off_grid. Prints cmocka-style totals.
set -u
# outputs record their creation time (created_utc): fixed, so that the resumed and the
# uninterrupted outputs compare whole (the runs may straddle a second)
export SOURCE_DATE_EPOCH=1700000000
NS=$(realpath "${1:-build/nervesim}")
T=$(mktemp -d /tmp/ns_patch_XXXXXX)
trap 'rm -rf "$T"' EXIT
pass=0; fail=0
ok() { echo "[       OK ] $1"; pass=$((pass + 1)); }
bad() { echo "[  FAILED  ] $1: $2"; fail=$((fail + 1)); }
P=(scenes/hh_patch.ini --quiet --force)

# (1) the scene: one action potential, the trace in the normal layout
msg=$("$NS" run "${P[@]}" -o "$T/p.h5" 2>&1); rc=$?
tr=$("$NS" report "$T/p.h5" --trace f1 --csv 2>&1)
if [ $rc -eq 0 ] && [ -z "$msg" ] && head -1 <<<"$tr" | grep -q "^time_ms,V_mV,m,h,n,theta_mV,E_Na_mV,E_K_mV,I_K_uA_cm2,I_L_uA_cm2,I_Na_uA_cm2,I_ion_uA_cm2,I_stim_uA_cm2$" \
   && [ "$(wc -l <<<"$tr")" -eq 1202 ]; then ok patch_scene_runs_and_reports; else bad patch_scene_runs_and_reports "rc=$rc $msg $(head -2 <<<"$tr")"; fi
sum=$("$NS" report "$T/p.h5" 2>&1)
grep -q "^spikes  *1$" <<<"$sum" && grep -q "^peak_V_mV  *40.50" <<<"$sum" \
  && ok patch_fires_once_at_40_5_mV || bad patch_fires_once_at_40_5_mV "$sum"
"$NS" info scenes/hh_patch.ini 2>&1 | grep -q "^electrical: one space-clamped membrane patch (no cable), gates Strang RL2" \
  && ok patch_info_line || bad patch_info_line "$("$NS" info scenes/hh_patch.ini 2>&1 | grep electrical)"

# (2) voltage clamp: V is the clamp, I_Na peaks inward after the step
msg=$("$NS" run "${P[@]}" --set clamp.mode=voltage --set stimulus.enabled=false -o "$T/v.h5" 2>&1); rc=$?
pk=$("$NS" report "$T/v.h5" --trace f1 --csv | awk -F, 'NR > 1 && $11 < m { m = $11; t = $1; v = $2 } END { printf "%.3f %.1f %.0f", t, m, v }')
[ $rc -eq 0 ] && [ "$pk" = "1.620 -1456.8 0" ] && ok voltage_clamp_peak_INa || bad voltage_clamp_peak_INa "rc=$rc $msg $pk"

# (3) what a patch cannot be: refused before any output, naming the keys
refused() {  # NAME EXPECTED-TEXT run args...
  local name=$1 want=$2; shift 2
  rm -f "$T/x.h5"
  msg=$("$NS" run "${P[@]}" "$@" -o "$T/x.h5" 2>&1); rc=$?
  if [ $rc -eq 2 ] && grep -qF -- "$want" <<<"$msg" && [ ! -e "$T/x.h5" ]; then ok "$name"; else bad "$name" "rc=$rc $msg"; fi
}
refused patch_refuses_mechanics "[electrical] model = patch is a space-clamped membrane without a solid: set [mechanics] enabled = false" --set mechanics.enabled=true
refused patch_refuses_bundle "the bundle must have one fibre (it has 2;" --set bundle.centres_um=10,10,30,10
refused patch_refuses_point_stimulus "set [stimulus] kind = gaussian" --set stimulus.kind=point
refused vclamp_refuses_stimulus "[clamp] mode = voltage imposes V: a stimulus cannot act" --set clamp.mode=voltage
refused vclamp_needs_patch "[clamp] mode = voltage clamps a patch: it needs [electrical] model = patch" \
  --set electrical.model=cable --set clamp.mode=voltage --set stimulus.enabled=false
refused vclamp_edges_on_grid "[clamp] on_ms = 1.002 is not a whole number of membrane steps ([numerics] dt_us = 5): the clamp switches between steps; use 1 or 1.005" \
  --set clamp.mode=voltage --set stimulus.enabled=false --set clamp.on_ms=1.002

# (4) a stopped patch run resumes to the same output
A=(scenes/hh_patch.ini --quiet)
"$NS" run "${A[@]}" -o "$T/a.h5" && NERVESIM_STOP_AFTER_STEPS=700 "$NS" run "${A[@]}" -o "$T/r.h5" 2>/dev/null
rc=$?
if [ $rc -eq 130 ] && "$NS" run "${A[@]}" --resume "$T/r.ckpt.h5" -o "$T/r.h5" 2>"$T/err" && h5diff "$T/a.h5" "$T/r.h5" >"$T/diff" 2>&1; then
  ok patch_resume_bit_identical; else bad patch_resume_bit_identical "rc=$rc $(cat "$T/err" "$T/diff" 2>/dev/null | head -5)"; fi

# (5) probe intervals against the membrane step (any scene with the membrane)
S=(scenes/bundle_electrical.ini --set scene.t_end_ms=1 --set stimulus.start_ms=0.2 --set grid.cells_per_diameter=6
   --set grid.hz_um=1 --set bundle.length_um=10 --quiet --force)
msg=$("$NS" run "${S[@]}" --set numerics.dt_us=25 --set numerics.allow_coarse_dt=true --set output.probe_interval_ms=0.01 -o "$T/b.h5" 2>&1); rc=$?
[ $rc -eq 2 ] && grep -qF "[output] probe_interval_ms = 0.01 is shorter than the membrane step ([numerics] dt_us = 25, 0.025 ms): there is at most one sample per step; use probe_interval_ms = 0.025 (every step) or a multiple of it" <<<"$msg" \
  && [ ! -e "$T/b.h5" ] && ok probe_below_step_refused || bad probe_below_step_refused "rc=$rc $msg"
msg=$("$NS" run "${S[@]}" --set numerics.dt_us=3 --set output.probe_interval_ms=0.25 -o "$T/c.h5" 2>&1); rc=$?
[ $rc -eq 2 ] && grep -qF "[output] probe_interval_ms = 0.25 is not a whole number of membrane steps ([numerics] dt_us = 3: 83.33 steps); use 0.249 or 0.252 (83 or 84 steps), or set [output] probe_off_grid = true" <<<"$msg" \
  && [ ! -e "$T/c.h5" ] && ok probe_off_grid_refused || bad probe_off_grid_refused "rc=$rc $msg"
msg=$("$NS" run "${S[@]}" --set numerics.dt_us=3 --set output.probe_interval_ms=0.25 --set output.probe_off_grid=true -o "$T/d.h5" 2>&1); rc=$?
n=$("$NS" report "$T/d.h5" --trace f1 --csv 2>/dev/null | wc -l)
[ $rc -eq 0 ] && [ "$n" -eq 6 ] && ok probe_off_grid_accepted || bad probe_off_grid_accepted "rc=$rc n=$n $msg"
msg=$("$NS" run "${S[@]}" --set numerics.dt_us=2.5 --set output.probe_interval_ms=0.0025 -o "$T/e.h5" 2>&1); rc=$?
n=$("$NS" report "$T/e.h5" --trace f1 --csv 2>/dev/null | wc -l)
[ $rc -eq 0 ] && [ "$n" -eq 402 ] && ok probe_every_step_accepted || bad probe_every_step_accepted "rc=$rc n=$n $msg"
echo "[==========] $((pass + fail)) test(s) run."
echo "[  PASSED  ] $pass test(s)."
[ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
[ $fail -eq 0 ]
