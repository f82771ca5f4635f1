#!/usr/bin/env bash
# tools/paper_numbers.py: verdicts by the stated rule on a hand-made summary (agrees within 25 %
# + the row's absolute floor; '<' rows by the bound; a scene not run is 'missing'; an
# 'impossible' pointer wins), the refusals (no summary, a summary without any paper scene)
# writing nothing, and the shipped docs/paper-values.csv: every row names a scene of
# scenes/paper/ and a column the summary has.
set -u
NS=$(realpath "${1:-build/nervesim}")
ROOT=$(pwd)
PY=${PYTHON:-/usr/bin/python3}
T=$(mktemp -d /tmp/ns_pn_XXXXXX)
trap 'rm -rf "$T"' EXIT
pass=0; fail=0
ok() { echo "[       OK ] $1"; pass=$((pass + 1)); }
bad() { echo "[  FAILED  ] $1: $2"; fail=$((fail + 1)); }
cat >"$T/summary.csv" <<'CSV'
scene,fibre,paper_urad_load_nm,max_PE,PE_maxuz
a,3,-1.30,0.004,0.3
b,3,-1.00,0,0.2
CSV
cat >"$T/values.csv" <<'CSV'
source,quantity,scene,fibre,unit,relation,paper,abs_floor,expr,note,impossible
T,d,a,3,nm,=,-1.67,0.1,paper_urad_load_nm,,
T,d,b,3,nm,=,-1.67,0.1,paper_urad_load_nm,,
T,pe,a,3,%,=,0.5,0,100*max_PE,,
T,pe0,b,3,%,=,0,0.125,100*max_PE,,
T,bound,a,3,%,<,25,0,100*PE_maxuz,,
T,bound,b,3,%,<,25,0,100*PE_maxuz,,
T,x,c,3,%,=,1,0,100*max_PE,,
T,imp,a,3,%,=,99,0,100*max_PE,,g3
CSV
"$PY" "$ROOT/tools/paper_numbers.py" --summary "$T/summary.csv" --values "$T/values.csv" \
  --out "$T/out.csv" --md "$T/out.md" >"$T/log" 2>&1
got=$(cut -d, -f9 "$T/out.csv" | tail -n +2 | tr '\n' ' ')
# a: |-1.30 + 1.67| = 0.37 <= 0.25 x 1.67 + 0.1 = 0.5175; b: 0.67 is not; pe: 0.4 vs 0.5;
# pe0: 0 within the floor; bounds: 30 and 20 against < 25
want="agrees disagrees agrees agrees disagrees agrees missing impossible "
[ "$got" = "$want" ] && ok "verdicts" || bad "verdicts" "got '$got' want '$want'"
head -1 "$T/out.csv" | grep -q '^source,quantity,scene,fibre,unit,paper,nervesim,rel_error,verdict' \
  && ok "columns" || bad "columns" "$(head -1 "$T/out.csv")"
grep -q ',+0.222,' "$T/out.csv" && grep -q 'agrees 4, disagrees 2, impossible 1, missing 1' "$T/out.md" && ok "markdown counts" \
  || bad "markdown counts" "$(head -5 "$T/out.md")"
rm -f "$T/out.csv" "$T/out.md"
"$PY" "$ROOT/tools/paper_numbers.py" --summary "$T/none.csv" --values "$T/values.csv" \
  --out "$T/out.csv" --md "$T/out.md" 2>"$T/err"; rc=$?
[ $rc -ne 0 ] && grep -q "no study summary" "$T/err" && [ ! -e "$T/out.csv" ] && [ ! -e "$T/out.md" ] \
  && ok "missing summary refused" || bad "missing summary refused" "rc $rc"
printf 'scene,fibre,max_PE\nzz,3,0\n' >"$T/other.csv"
"$PY" "$ROOT/tools/paper_numbers.py" --summary "$T/other.csv" --values "$T/values.csv" \
  --out "$T/out.csv" --md "$T/out.md" 2>"$T/err"; rc=$?
[ $rc -ne 0 ] && [ ! -e "$T/out.csv" ] && ok "foreign summary refused" || bad "foreign summary refused" "rc $rc"
# the shipped values: every scene exists, every name in expr is a summary column of a real run
"$NS" run "$ROOT/scenes/paper/small_un_s5_ac0.ini" --set scene.t_end_ms=2.5 --set load.on_ms=1 \
  --set stimulus.start_ms=1.2 --set grid.hz_um=2 --threads 1 --quiet -o "$T/r.h5" >/dev/null 2>&1
"$NS" report "$T/r.h5" --csv >"$T/r.csv" 2>/dev/null
missing=$("$PY" - "$ROOT" "$T/r.csv" <<'PYEOF'
import csv, os, re, sys
root, rcsv = sys.argv[1], sys.argv[2]
cols = set(next(csv.reader(open(rcsv))))
bad = []
for v in csv.DictReader(open(os.path.join(root, "docs/paper-values.csv"))):
    if not os.path.isfile(os.path.join(root, "scenes/paper", v["scene"] + ".ini")):
        bad.append("scene " + v["scene"])
    for name in re.findall(r"[A-Za-z_][A-Za-z_0-9]*", v["expr"]):
        if name not in cols:
            bad.append("column " + name)
print(" ".join(sorted(set(bad))))
PYEOF
)
[ -s "$T/r.csv" ] && [ -z "$missing" ] && ok "shipped values name real scenes and columns" \
  || bad "shipped values name real scenes and columns" "missing: $missing"
# paper_peakV_stim_maxuz_mV reads the maxuz node from the first stimulus inside the load: at
# 60 % stretch (eps_max 0.55) the load's onset fires the membrane by itself (peak ~ +12 mV),
# the stimulus at 4 ms finds it depolarised near -14 mV; both windows' maxima are taken here
# from the node's V profile (the report prints 10 digits); no stimulus in the load: NaN
"$NS" run "$ROOT/scenes/paper/small_un_s60_ac0.ini" --set scene.t_end_ms=5 --set load.on_ms=1 \
  --set stimulus.start_ms=4 --set membrane.eps_max=0.55 --set grid.hz_um=2 --threads 1 --quiet \
  -o "$T/q.h5" >/dev/null 2>&1
"$NS" report "$T/q.h5" --csv >"$T/q.csv" 2>/dev/null
"$NS" run "$ROOT/scenes/paper/small_un_s5_ac0.ini" --set scene.t_end_ms=2.5 --set load.on_ms=1 \
  --set stimulus.start_ms=0.5 --set grid.hz_um=2 --threads 1 --quiet -o "$T/r0.h5" >/dev/null 2>&1
"$NS" report "$T/r0.h5" --csv >"$T/r0.csv" 2>/dev/null
got=$("$PY" - "$T/q.h5" "$T/q.csv" "$T/r0.csv" <<'PYEOF'
import csv, math, sys
import h5py
h5, qcsv, r0csv = sys.argv[1:4]
f3 = lambda p: [r for r in csv.DictReader(open(p)) if r["fibre"].split(".")[0] == "3"][0]
row, row0 = f3(qcsv), f3(r0csv)
with h5py.File(h5) as f:
    k = int(f["/profiles/f3"].attrs["k_maxuz"])
    v, t = f["/profiles/f3/V_mV"][k], f["/probes/f3/time_ms"][:]
ws, wl = v[(t >= 4) & (t < 67)].max(), v[(t >= 1) & (t < 67)].max()
a, b = float(row["paper_peakV_stim_maxuz_mV"]), float(row["paper_peakV_load_maxuz_mV"])
close = lambda x, y: abs(x - y) <= 1e-8 * abs(y)
print("ok" if close(a, ws) and close(b, wl) and a < b - 10
      and math.isnan(float(row0["paper_peakV_stim_maxuz_mV"]))
      else f"stim {a} want {ws}, load {b} want {wl}, no-stim {row0['paper_peakV_stim_maxuz_mV']}")
PYEOF
)
[ "$got" = ok ] && ok "paper_peakV_stim_maxuz_mV: the stimulated window at maxuz, without the onset" \
  || bad "paper_peakV_stim_maxuz_mV" "$got"
echo "[  PASSED  ] $pass test(s)."
[ $fail -eq 0 ] || echo "[  FAILED  ] $fail test(s)."
[ $fail -eq 0 ]
