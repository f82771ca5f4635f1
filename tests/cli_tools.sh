#!/usr/bin/env bash
# The tools in tools/: each one answers --help (exit 0) and runs on the system interpreter
# (#!/usr/bin/python3, where Debian's h5py and matplotlib are); the ones that write files
# refuse missing or empty inputs with a non-zero exit and write nothing (paper_figures.py once
# overwrote the committed figures with empty axes when no study was there); plot_trace.py
# draws a PNG from a real output.
# usage: tests/cli_tools.sh BUILD/nervesim
set -u
ROOT=$(cd "$(dirname "$0")/.." && pwd)
NS=$(realpath "${1:-$ROOT/build/nervesim}")
pass=0; fail=0
ok() { echo "ok   $1"; pass=$((pass + 1)); }
no() { echo "FAIL $1"; fail=$((fail + 1)); }
T=$(mktemp -d); trap 'rm -rf "$T"' EXIT
cd "$T" || exit 1   # a tool that writes beside the working directory writes here

for t in "$ROOT"/tools/*.py "$ROOT"/tools/*.sh; do
  n=$(basename "$t")
  case $n in
    *.py) want='#!/usr/bin/python3' ;;
    *.sh) want='#!/usr/bin/env bash' ;;
  esac
  if [ "$(head -1 "$t")" = "$want" ] && [ -x "$t" ]; then ok "$n: executable, $want"
  else no "$n: first line '$(head -1 "$t")', want '$want' and the executable bit"; fi
  out=$(timeout 60 "$t" --help 2>&1); rc=$?
  if [ $rc -eq 0 ] && [ -n "$out" ] && [ -z "$(ls -A "$T")" ]; then ok "$n --help"
  else no "$n --help: exit $rc, wrote: $(ls -A "$T" | head -3) $(head -3 <<<"$out")"; rm -rf "${T:?}"/*; fi
done

# paper_figures.py without a study: refused, nothing written (neither --out nor docs/figures)
figs_before=$(cd "$ROOT" && git status --porcelain docs/figures 2>/dev/null; ls -l --time-style=+%s.%N docs/figures)
out=$("$ROOT/tools/paper_figures.py" "$T/no_study" --out "$T/figs" 2>&1); rc=$?
if [ $rc -ne 0 ] && [ ! -e "$T/figs" ] && grep -q "nothing written" <<<"$out"; then
  ok "paper_figures.py: a missing study is refused"
else no "paper_figures.py missing study: exit $rc, $out"; fi
mkdir -p "$T/empty_study"
out=$("$ROOT/tools/paper_figures.py" "$T/empty_study" --out "$T/figs" 2>&1); rc=$?
if [ $rc -ne 0 ] && [ ! -e "$T/figs" ]; then ok "paper_figures.py: an empty study is refused"
else no "paper_figures.py empty study: exit $rc, $out"; fi
out=$(cd "$ROOT" && tools/paper_figures.py "$T/empty_study" 2>&1); rc=$?   # default --out
figs_after=$(cd "$ROOT" && git status --porcelain docs/figures 2>/dev/null; ls -l --time-style=+%s.%N docs/figures)
if [ $rc -ne 0 ] && [ "$figs_before" = "$figs_after" ]; then ok "paper_figures.py: docs/figures untouched"
else no "paper_figures.py touched docs/figures: exit $rc, $out"; fi

# plot_trace.py: refuses what is not an output, draws a real one
out=$("$ROOT/tools/plot_trace.py" "$T/none.h5" --out "$T/a.png" 2>&1); rc=$?
[ $rc -ne 0 ] && [ ! -e "$T/a.png" ] && ok "plot_trace.py: a missing output is refused" \
  || no "plot_trace.py missing output: exit $rc, $out"
: >"$T/empty.h5"
out=$("$ROOT/tools/plot_trace.py" "$T/empty.h5" --out "$T/a.png" 2>&1); rc=$?
[ $rc -ne 0 ] && [ ! -e "$T/a.png" ] && ok "plot_trace.py: an empty file is refused" \
  || no "plot_trace.py empty file: exit $rc, $out"
if "$NS" run "$ROOT/scenes/bundle_electrical.ini" --set scene.t_end_ms=5 --threads 1 --quiet \
     -o "$T/e.h5" >"$T/run.log" 2>&1; then
  out=$("$ROOT/tools/plot_trace.py" "$T/e.h5" --probe f9 --out "$T/a.png" 2>&1); rc=$?
  [ $rc -ne 0 ] && [ ! -e "$T/a.png" ] && grep -q "f3" <<<"$out" \
    && ok "plot_trace.py: an unknown probe is refused, naming the probes there" \
    || no "plot_trace.py unknown probe: exit $rc, $out"
  out=$("$ROOT/tools/plot_trace.py" "$T/e.h5" --out "$T/f3.png" 2>&1); rc=$?
  magic=$(head -c 8 "$T/f3.png" 2>/dev/null | od -An -tx1 | tr -d ' \n')
  if [ $rc -eq 0 ] && [ "$magic" = 89504e470d0a1a0a ] && [ "$(stat -c %s "$T/f3.png")" -gt 10000 ] \
     && [ ! -e "$T/f3.png.tmp.png" ]; then ok "plot_trace.py: a PNG of probe f3"
  else no "plot_trace.py: exit $rc, magic '$magic', $out"; fi
  out=$("$ROOT/tools/plot_trace.py" "$T/e.h5" --probe f1 2>&1); rc=$?   # default --out
  [ $rc -eq 0 ] && [ -s "$T/e_f1.png" ] && ok "plot_trace.py: default output name OUT_probe.png" \
    || no "plot_trace.py default --out: exit $rc, $out"
else
  no "the electrical run for plot_trace.py failed: $(tail -3 "$T/run.log")"
fi

# keys_doc.py: a missing document is refused, nothing written
out=$("$ROOT/tools/keys_doc.py" "$T/keys.md" "$NS" 2>&1); rc=$?
[ $rc -ne 0 ] && [ ! -e "$T/keys.md" ] && ok "keys_doc.py: a missing document is refused" \
  || no "keys_doc.py missing document: exit $rc, $out"

# calibrate.py: refuses a missing or empty spec, writing nothing; recovers a known parameter
# (the HH patch's g_Na, from the peak voltage of a direct run at g_Na = 100 mS/cm^2)
out=$("$ROOT/tools/calibrate.py" "$T/none.ini" --out-dir "$T/cal" 2>&1); rc=$?
[ $rc -ne 0 ] && [ ! -e "$T/cal" ] && grep -q "nothing written" <<<"$out" \
  && ok "calibrate.py: a missing spec is refused" || no "calibrate.py missing spec: exit $rc, $out"
printf '[calibrate]\nname = x\nscenes = hh_patch\nquantities = peak\nscenes_dir = scenes\n' >"$T/np.ini"
out=$("$ROOT/tools/calibrate.py" "$T/np.ini" --bin "$NS" --out-dir "$T/cal" --work "$T/w" 2>&1); rc=$?
[ $rc -ne 0 ] && [ ! -e "$T/cal" ] && grep -q "no \[param NAME\]" <<<"$out" \
  && ok "calibrate.py: a spec without parameters is refused" || no "calibrate.py no params: exit $rc, $out"
rm -rf "$T/w" "$T/np.ini"
if "$NS" run "$ROOT/scenes/hh_patch.ini" --set membrane.gNa_mS_cm2=100 --threads 1 --quiet \
     -o "$T/g.h5" >"$T/run.log" 2>&1; then
  want=$("$NS" report --csv "$T/g.h5" | awk -F, 'NR==1{for(i=1;i<=NF;i++)h[$i]=i} NR==2{print $h["peak_V_mV"]}')
  rm -f "$T/g.h5"
  printf 'source,quantity,scene,fibre,unit,relation,paper,abs_floor,expr,note\nt,peak,hh_patch,1,mV,=,%s,0,peak_V_mV,\n' "$want" >"$T/v.csv"
  printf '[calibrate]\nname = gna\nscenes = hh_patch\nquantities = ^peak$\nscenes_dir = scenes\nmax_evals = 20\ndiff_step = 0.02\n[param gNa]\nkey = membrane.gNa_mS_cm2\nx0 = 120\nlo = 60\nhi = 200\nlog = true\n' >"$T/g.ini"
  out=$("$ROOT/tools/calibrate.py" "$T/g.ini" --bin "$NS" --values "$T/v.csv" --work "$T/w" --out-dir "$T/cal" -j 1 2>&1); rc=$?
  got=$(awk -F, '$1=="param"{print $8}' "$T/cal/gna.csv" 2>/dev/null)
  if [ $rc -eq 0 ] && [ -s "$T/cal/gna.md" ] && awk -v g="$got" 'BEGIN{exit !(g > 99 && g < 101)}'; then
    ok "calibrate.py: recovers g_Na = 100 from its peak voltage (fitted $got)"
  else no "calibrate.py recovery: exit $rc, fitted '$got', $(tail -3 <<<"$out")"; fi
  rm -rf "$T/w" "$T/cal" "$T/g.ini" "$T/v.csv"
else
  no "the HH patch run for calibrate.py failed: $(tail -3 "$T/run.log")"
fi

echo "[==========] $((pass + fail)) test(s) run."
echo "[  PASSED  ] $pass test(s)."
[ $fail -gt 0 ] && echo "[  FAILED  ] $fail test(s), listed above."
[ $fail -eq 0 ]
