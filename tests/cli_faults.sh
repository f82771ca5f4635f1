#!/usr/bin/env bash
# Numerical faults (docs/usage.md "Faults"), one small scene each, provoked on purpose: the run stops
# where the fault arises with the fault's exit code, the message gives the simulated time, the
# place, the likely cause and the remedy, the last good checkpoint stays (its time is the one
# named), and nothing that looks like an output is left (no OUT.h5, OUT.h5.tmp or OUT.xdmf).
set -u
NS=$(realpath "${1:-build/nervesim}")
ROOT=$(pwd)
T=$(mktemp -d /tmp/ns_faults_XXXXXX)
trap 'rm -rf "$T"' EXIT
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
pass=0; fail=0
ok() { echo "[       OK ] $1"; pass=$((pass + 1)); }
bad() { echo "[  FAILED  ] $1: $2"; fail=$((fail + 1)); }

# fault NAME RC CKPT_MS EVERY_MS 'text1|text2|...' -- run arguments
# CKPT_MS: the time of the checkpoint that must be kept and named ('-': none expected).
fault() {
  local name=$1 want_rc=$2 ck_t=$3 every=$4 texts=$5; shift 6
  local d="$T/$name" msg rc t_ck why=""
  mkdir -p "$d"
  # a time limit: a fault that is not caught shows as exit 124, not as a run that grinds on
  msg=$(timeout 300 "$NS" run "$@" --quiet --checkpoint-every-ms "$every" -o "$d/r.h5" 2>&1); rc=$?
  echo "  $name: $msg"
  [ $rc -eq "$want_rc" ] || why="exit $rc, expected $want_rc"
  local IFS='|'
  for t in $texts; do grep -qF -- "$t" <<<"$msg" || why="$why; no '$t'"; done
  unset IFS
  [ -e "$d/r.h5" ] || [ -e "$d/r.h5.tmp" ] || [ -e "$d/r.xdmf" ] && why="$why; output left"
  if [ "$ck_t" != - ]; then
    t_ck=$(h5dump -a /checkpoint/time_ms "$d/r.ckpt.h5" 2>/dev/null | sed -n 's/.*(0): //p')
    grep -qF "the last good checkpoint (t = $ck_t ms) is kept in $d/r.ckpt.h5" <<<"$msg" \
      || why="$why; last good checkpoint not named"
    [ "$t_ck" = "$ck_t" ] || why="$why; checkpoint holds t = '$t_ck'"
  fi
  if [ -z "$why" ]; then ok "$name"; else bad "$name" "$why"; fi
}

# (a) energy growth, dynamic mode: the automatic step at the full element estimate
# (dt_safety = 1) is not stable on this bar; the energy balance catches it at 1.25 ns, after the
# checkpoint of 1 ns, and names the step, the limit, the fastest node and the remedy.
W=("$ROOT/scenes/mech/wave_bar.ini" --set grid.hz_um=1)
fault energy_growth 4 1e-06 1e-6 "dynamic: energy growth: balance error|of the energy scale|\
at t = 1.25297e-06 ms|step 0.02495 ns vs element stable limit 0.02792 ns|fastest node 2353 \
(i,j,k) = (0,12,13)|remedy: a smaller [mechanics] dt_safety (now 1)" -- "${W[@]}" \
  --set mechanics.dt_safety=1

# (b) inverted elements. Quasistatic: 2 GPa of lateral pressure on an elastic, nu = 0 bundle in
# one increment inverts the corner cell; the relaxation's restarts cannot undo it.
Q=("$ROOT/scenes/mech/bundle_compress.ini" --set scene.t_end_ms=2 --set load.on_ms=1
   --set load.off_ms=1.5 --set grid.cells_per_diameter=6 --set grid.hz_um=2 --set bundle.length_um=10
   --set output.probe_interval_ms=0.5)
# the fault cases keep the homogeneous solid they were written for (ECM = fibre material)
UNI=(--set material.ecm_law=j2 --set material.ecm_E_GPa=1 --set material.mixing=centre)
fault inverted_quasistatic 4 0.5 0.5 "mechanics: inverted element (J = -0.0426 <= 0) at t = 1 \
ms|load factor 0 -> 1|cell 0 (i,j,k) = (0,0,0)|remedy: smaller increments ([mechanics] \
max_increment = 1|that cell is ECM" -- "${Q[@]}" --set material.hardening=elastic \
  --set material.nu=0 --set material.ecm_nu=0 "${UNI[@]}" --set load.pressure_kPa=2e6 --set mechanics.max_increment=1 \
  --set mechanics.elastic_strain=1
# Dynamic: a 10 GPa pressure step at 2 ns crushes the surface cells. With linear bulk
# viscosity 0.06 and no step floor, an element inverts at 2.3 ns.
CRUSH=("${W[@]}" --set load.type=pressure --set load.stretch_percent=0 --set load.ramp_ms=0
       --set load.on_ms=2e-6 --set scene.t_end_ms=5e-6 --set load.pressure_kPa=1e7)
fault inverted_dynamic 4 2e-06 1e-6 "mechanics: dynamic: inverted element at t = 2.30546e-06 \
ms|J = -2.53e-16 at cell 153 (i,j,k) = (9,0,1)|element stable limit 0.02656 ns|remedy: a \
smaller load, a longer load.ramp_ms" -- "${CRUSH[@]}" --set mechanics.bulk_viscosity_linear=0.06 \
  --set mechanics.dt_min_fraction=0

# (b') the step floor (mechanics.dt_min_fraction, default 1e-3 of the element limit at the
# start). Linear bulk viscosity 0.01: the corner surface cell is squeezed to 0.14 % of its
# size 0.04 ns after the step (it used to grind on below 1e-17 ns for tens of minutes).
fault min_step_crushing 4 2e-06 1e-6 "mechanics: dynamic: stable step collapsed at t = \
2.04025e-06 ms|element stable limit 2.073e-05 ns, below [mechanics] dt_min_fraction = 0.001 of \
its value at the start, 0.02792 ns|cell 144 (i,j,k) = (0,0,1)|length scale 0.00139 of \
undeformed|likely cause: element crushing|bulk_viscosity_linear, now 0.01|that cell is ECM" \
  -- "${CRUSH[@]}" --set mechanics.bulk_viscosity_linear=0.01
# Linear 0.06: the same cell, still a quarter of its volume, where the quadratic term of the
# violent compression holds the step (viscosity factor 0.0018 against 0.94 at rest), just
# before the inversion above.
fault min_step_viscosity 4 2e-06 1e-6 "mechanics: dynamic: stable step collapsed at t = \
2.30537e-06 ms|element stable limit 2.313e-05 ns|cell 144 (i,j,k) = (0,0,1)|J = 0.251|likely \
cause: a compression so fast that the quadratic bulk viscosity (now 1.2)|viscosity factor \
0.00177, at rest 0.942" -- "${CRUSH[@]}" --set mechanics.bulk_viscosity_linear=0.06

# (c) a gate outside [0, 1]: forward-Euler gates at 100 us overshoot in the action potential
# (m = 1.0045 at 2.9 ms); the message names the gate, patch, fibre, slice and the Euler bound.
F=("$ROOT/scenes/bundle_electrical.ini" --set scene.t_end_ms=3 --set stimulus.start_ms=1
   --set numerics.gate_scheme=fe --set numerics.dt_us=100 --set grid.cells_per_diameter=6
   --set grid.hz_um=1 --set bundle.length_um=10 --set cable.method=implicit
   --set numerics.current_coupling=explicit --set output.probe_interval_ms=0.1)
fault gate_out_of_range 4 2.5 0.5 "membrane: gate m = 1.00454 outside [0, 1] in the step from \
t = 2.8 to 2.9 ms|patch 480 (fibre #3, slice 0|V = 114.849 mV|dt <= 1/(phi (alpha + beta)) = \
64.6 us|remedy: numerics.gate_scheme = rl (Rush-Larsen, unconditionally stable) or \
numerics.dt_us <= 64.6" -- "${F[@]}"

# (d) no convergence: 20 sweeps cannot equilibrate the coupled 5 % stretch of the paper's
# small bundle; the message has the time, the load factors, the residual and the remedy.
P=("$ROOT/scenes/paper/small_un_s5_ac0.ini" --set grid.hz_um=2 --set scene.t_end_ms=1.5
   --set load.on_ms=1)
fault no_convergence 4 0.5 0.5 "mechanics: no convergence at t = 1 ms in the increment of load \
factor 0 -> 0.38|relative residual 0.187 > tol_force 0.0001 after 20 relaxation sweeps \
([mechanics] max_iter = 20)|before them nonlinear CG|largest residual (|) at node|remedy: a \
larger max_iter" -- "${P[@]}" --set mechanics.max_iter=20 "${UNI[@]}"

# Not a fault: a pressure step applied after the start-up steps, at the default step. The
# trapezoid books none of a jump's work in its first step while the kinetic energy takes it,
# so the balance is 100 % off there and decays as the response grows; the check used to count
# its grace from the start of the run only and called this energy growth.
d="$T/step_load"; mkdir -p "$d"
if msg=$("$NS" run "${W[@]}" --set load.type=pressure --set load.stretch_percent=0 --set load.ramp_ms=0 \
     --set load.on_ms=2e-6 --set scene.t_end_ms=5e-6 --set load.pressure_kPa=1e3 --quiet \
     -o "$d/r.h5" 2>&1) && [ -f "$d/r.h5" ]; then ok late_step_load_is_not_energy_growth
else bad late_step_load_is_not_energy_growth "$msg"; fi

# A fixed dynamic step above the element limit is refused (bad input, exit 2) with the limit.
fault step_above_limit_refused 2 - 1e-6 "fixed step above the element stable limit, refused at \
t = 0 ms|step 0.2 ns vs element stable limit 0.02792 ns|dt_fixed_ns <= 0.02792" -- "${W[@]}" \
  --set mechanics.dt_fixed_ns=0.2

echo "[==========] $((pass + fail)) test(s) run."
echo "[  PASSED  ] $pass test(s)."
[ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
[ $fail -eq 0 ]
