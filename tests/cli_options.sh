#!/usr/bin/env bash
# Command-line habits (docs/cli.md): getopt_long forms (--opt=value, --opt value, -oFILE, -j2,
# options after the operand, -- before an operand that starts with '-'), -q, errors naming
# the option, keys --help, suggestions for a truncated and a misspelt key, --version with the
# commit, the resolved scene only with --verbose, baseline_load_mV NaN without a load, the
# heartbeat on a non-terminal, and info's run-time estimate against a run (within 2x).
# Prints cmocka-style totals.
set -u
NS=$(realpath "${1:-build/nervesim}")
ROOT=$(pwd)
T=$(mktemp -d /tmp/ns_opts_XXXXXX)
trap 'rm -rf "$T"' EXIT
pass=0; fail=0
ok() { echo "[       OK ] $1"; pass=$((pass + 1)); }
bad() { echo "[  FAILED  ] $1: $2"; fail=$((fail + 1)); }
# a tiny electrical scene (milliseconds to run)
cat >"$T/s.ini" <<'EOF'
[scene]
name = s
t_end_ms = 0.05
[bundle]
layout = list
centres_um = 0.7, 0.7
diameters_um = 0.7
length_um = 4
[grid]
cells_per_diameter = 6
hz_um = 1
[stimulus]
start_ms = 0.01
fibre = 1
[output]
probe_interval_ms = 0.01
xdmf = false
[mechanics]
enabled = false
EOF
cd "$T"

# --- the getopt forms: each writes the output it names and is quiet with -q
i=0
for form in "--threads=1 -o a0.h5" "--threads 1 --output=a1.h5" "-t1 -oa2.h5" "-qf --output a3.h5" \
            "--set=scene.t_end_ms=0.03 -o a4.h5" "-s scene.t_end_ms=0.03 -o a5.h5"; do
  out=$(echo "$form" | grep -Eo 'a[0-9]\.h5')
  # shellcheck disable=SC2086
  msg=$("$NS" run s.ini $form -q 2>&1); rc=$?
  [ $rc -eq 0 ] && [ -f "$out" ] && [ -z "$msg" ] && ok "form_${i}" || bad "form_${i} ($form)" "rc=$rc $msg"
  i=$((i + 1))
done
# options after the operand, and the operand after --, even when it starts with '-'
cp s.ini ./-dash.ini
"$NS" run -q -o b.h5 -- -dash.ini && [ -f b.h5 ] && ok double_dash_operand || bad double_dash_operand "no b.h5"
"$NS" run s.ini -o c.h5 --quiet --force && [ -f c.h5 ] && ok options_after_operand || bad options_after_operand "no c.h5"
# sweep -j2 and -j 2 (dry run: plans and prints, runs nothing)
cat >sw.ini <<'EOF'
[sweep]
base = s.ini
out_dir = sw
[axis ac]
a0 = membrane.AC=0
a1 = membrane.AC=1
EOF
for j in "-j2" "-j 2" "--jobs=2" "--jobs 2"; do
  # shellcheck disable=SC2086
  msg=$("$NS" sweep $j --dry-run sw.ini 2>&1)
  grep -q "2 at a time" <<<"$msg" && ok "sweep_jobs_${j// /_}" || bad "sweep_jobs_${j// /_}" "$msg"
done

# --- errors name the option and exit 1
expect_err() { # name, text expected in stderr, command...
  local name=$1 want=$2; shift 2
  local msg rc
  msg=$("$@" 2>&1 >/dev/null); rc=$?
  [ $rc -eq 1 ] && grep -qF -- "$want" <<<"$msg" && ok "$name" || bad "$name" "rc=$rc $msg"
}
expect_err unknown_long "unknown option '--frobnicate'" "$NS" run --frobnicate s.ini
expect_err unknown_short "unknown option '-Z'" "$NS" run -Z s.ini
expect_err unknown_in_info "unknown option '--xml'" "$NS" info s.ini --xml
expect_err unknown_in_sweep "unknown option '--nope'" "$NS" sweep --nope sw.ini
expect_err unknown_in_report "unknown option '--tsv'" "$NS" report a0.h5 --tsv
expect_err missing_value "option '-o' needs a value" "$NS" run s.ini -o
expect_err missing_value_long "option '--trace' needs a value" "$NS" report a0.h5 --trace
expect_err value_not_taken "option '--json' takes no value" "$NS" info s.ini --json=yes
expect_err two_operands "unexpected argument 'x.ini'" "$NS" run s.ini x.ini
expect_err bad_threads "'1.5'" "$NS" run s.ini --threads=1.5
expect_err keys_operand "unexpected argument 'x'" "$NS" keys x

# --- keys --help is the help, not the table
msg=$("$NS" keys --help); rc=$?
[ $rc -eq 0 ] && grep -q "^usage: nervesim keys" <<<"$msg" && ! grep -q "^|" <<<"$msg" \
  && ok keys_help || bad keys_help "rc=$rc $(head -3 <<<"$msg")"

# --- suggestions over full names: a truncated key and a misspelt one (transposed letters)
msg=$("$NS" info s.ini --set membrane.gNa=100 2>&1)
grep -q "did you mean membrane.gNa_mS_cm2?" <<<"$msg" && ok suggest_truncated || bad suggest_truncated "$msg"
msg=$("$NS" info s.ini --set scene.t_ned_ms=1 2>&1)
grep -q "did you mean scene.t_end_ms?" <<<"$msg" && ok suggest_typo || bad suggest_typo "$msg"
msg=$("$NS" info s.ini --set membran.gK_mS_cm2=1 2>&1)
grep -q "did you mean membrane.gK_mS_cm2?" <<<"$msg" && ok suggest_section_typo || bad suggest_section_typo "$msg"

# --- --version names the commit (hex from git describe in a checkout, else "unknown")
v=$("$NS" --version)
if git -C "$ROOT" rev-parse --git-dir >/dev/null 2>&1; then
  grep -Eq "^nervesim [0-9.]+ \(commit [0-9a-f]{7,}(-dirty)?\)$" <<<"$v" && ok version_commit || bad version_commit "$v"
else
  grep -Eq "^nervesim [0-9.]+ \(commit " <<<"$v" && ok version_commit || bad version_commit "$v"
fi

# --- the resolved scene only with --verbose (it is in the output's /scene either way)
out=$("$NS" run s.ini -o d.h5 -f 2>/dev/null)
! grep -q "resolved scene\|t_end_ms" <<<"$out" && [ "$(wc -l <<<"$out")" -lt 30 ] \
  && ok scene_not_echoed || bad scene_not_echoed "$(wc -l <<<"$out") lines"
out=$("$NS" run s.ini -o d.h5 -f --verbose 2>/dev/null)
grep -q "resolved scene" <<<"$out" && grep -q "t_end_ms" <<<"$out" && ok scene_echoed_verbose \
  || bad scene_echoed_verbose "$(head -3 <<<"$out")"

# --- no load: baseline_load_mV is not a number (NaN; a number only where there is a load)
"$NS" report d.h5 --csv >d.csv
col=$(head -1 d.csv | tr ',' '\n' | grep -n '^baseline_load_mV$' | cut -d: -f1)
vals=$(tail -n +2 d.csv | cut -d, -f"${col:-1}" | sort -u)
[ -n "$col" ] && [ "$vals" = "nan" ] && ok baseline_load_nan_without_load || bad baseline_load_nan_without_load "col=$col '$vals'"

# --- heartbeat on a non-terminal (stderr is a file here), at a test interval; none with -q
# (patch groups off: with them the run can end within one interval)
NERVESIM_HEARTBEAT_S=0.05 "$NS" run "$ROOT/scenes/bundle_electrical.ini" --set scene.t_end_ms=20 \
  --set numerics.patch_groups=off --set output.snapshot_interval_ms=0 -o e.h5 -f >/dev/null 2>hb.err
n=$(grep -c "ETA" hb.err)
[ "$n" -ge 2 ] && tail -1 hb.err | grep -q "100%" && ok heartbeat_non_terminal || bad heartbeat_non_terminal "$n lines: $(cat hb.err)"
NERVESIM_HEARTBEAT_S=0.05 "$NS" run "$ROOT/scenes/bundle_electrical.ini" --set scene.t_end_ms=1 \
  --set output.snapshot_interval_ms=0 -o e.h5 -f -q >hbq.out 2>hbq.err
[ ! -s hbq.err ] && [ ! -s hbq.out ] && ok quiet_is_silent || bad quiet_is_silent "$(cat hbq.out hbq.err)"

# --- info's run-time estimate (one thread) against a real coupled run's CPU time: within 2x.
# The small unmyelinated bundle, half length, stretched at 0.5 ms and stimulated at 6 ms:
# the mechanics cost sits at the load change and the action potentials (about 2 s).
C=("$ROOT/scenes/paper/small_un_s25_ac0.ini" --set bundle.length_um=10 --set scene.t_end_ms=10
   --set load.on_ms=0.5 --set stimulus.start_ms=6 --set coupling.piezo_tol_mV=5)
est=$("$NS" info "${C[@]}" | sed -n 's/^run-time estimate: \([0-9.e+]*\) s.*/\1/p')
TIMEFORMAT='%U %S'
cpu=$( { time OMP_NUM_THREADS=1 "$NS" run "${C[@]}" -o f.h5 -f -q --threads 1 >/dev/null 2>&1; } 2>&1 | awk '{print $1 + $2}')
if grep -q __asan_init "$NS"; then # make SANITIZE=1 check: -O1 + ASan, 8x the costs assumed
  [ -n "$est" ] && [ -f f.h5 ] && ok "info_estimate_runs (sanitizer build: not timed)" \
    || bad info_estimate_runs "estimate '$est', no output"
elif [ -n "$est" ] && awk -v e="$est" -v c="$cpu" 'BEGIN { exit !(e > 0 && c > 0 && e / c < 2 && c / e < 2) }'; then
  ok "info_estimate_within_2x (estimate $est s, run $cpu s CPU)"
else bad info_estimate_within_2x "estimate '$est' s, run $cpu s CPU"; fi

echo "[==========] $((pass + fail)) test(s) run."
echo "[  PASSED  ] $pass test(s)."
[ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
[ $fail -eq 0 ]
