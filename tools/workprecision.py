#!/usr/bin/python3
"""Work-precision study of the electrical time-stepping knobs (tracker issue 6 item 3).

Runs scenes/bundle_electrical.ini (and a strained and an AC = 1 variant) over a plan of
numerics.dt_us x numerics.gate_scheme x cable.method x numerics.current_coupling
(x numerics.fast_kernels) cases, compares the fibre #3 probe potential with a reference of the
same scene (the Richardson extrapolation (4 V(0.625 us) - V(1.25 us)) / 3 of rl / Crank-Nicolson
with the linearised current, which is second order, measured; the default scene also runs the
previous reference, 2 V(0.25 us) - V(0.5 us) of the first-order rl / cn with the explicit
current, as an independent check), and writes

  OUT/workprecision.csv       one row per case: errors, wall time (median of the repeats), orders
  OUT/wp_<scene>.png          log-log wall time vs L-infinity error, one curve per scheme/method
  MD_OUT/work-precision.md    the table, the observed orders and the recommendation
(OUT: --out, default perf/results; MD_OUT: --md-out, default docs/studies; the report links
the plots relative to itself).

usage: workprecision.py [--bin build/nervesim] [--work build/wp] [--out perf/results]
                        [--md-out docs/studies]
                        [--repeats 3] [--single-above 10] [--scene NAME]... [--plan] [--no-run]
                        [--legacy-from perf/results/workprecision_20261212.csv]

The plan has two parts per scene: FOCUS (the default's and the previous default's dt ladders, the linearised
coupling, the references) is always run; LEGACY (the other knobs of the first study: fe, rl2,
RKL2, strict kernels, rl / cn at small dt) is run too unless --legacy-from names the CSV of an
earlier study, whose rows for those cases are then carried over as they are (errors against
that study's reference, wall times and relative costs from its session; marked "carried" in
the tables, dashed in the plots). `make workprecision` runs everything.

Resumable: each case keeps its output build/wp/<scene>/<case>.h5 and a <case>.json with the
wall times measured so far; a rerun only does what is missing (delete the JSON to redo one, the whole directory after a
change to the code: the runs are not tied to a build).
Repeats are done in passes (every case once, then the second time, ...) so that load from
other users of the machine spreads over the cases instead of hitting one case three times.
Cases expected to take longer than --single-above seconds (estimated from the step count,
not measured, so that the choice does not depend on the load) are timed once (their relative
noise is smaller and they dominate the cost); the CSV column n_timed says how many repeats a
median is made of. --quiet-load L makes each timing repeat wait (up to --max-wait s) for the
1-minute load average to fall below L.

Metrics, all on the fibre #3 probe (output.probe_interval_ms = 0.01, or every step where the
step is longer: 0.02 at 20 us, 0.04 at 40 us; nervesim refuses an interval that is not a whole
number of steps):
  linf_mV      max over t of |V(t) - V_ref(t)| on the case's own probe times, the reference
               interpolated there (exact when they are common: every dt here divides 10 us
               except 20 and 40 us, whose samples are every step, a subset of the reference's)
  peak_err_mV  max over spikes of |peak V - reference peak V| (peaks refined by a parabola
               through the three samples around the sampled maximum)
  spike_err_ms max over spikes of |t - t_ref| of the 0 mV upward crossings (linear
               interpolation between samples); when the counts differ (a spike gained or lost
               near the end) the shorter train is aligned with the best-fitting consecutive
               run of the longer one and the note names the unmatched spikes
  wall_s       wall clock of the whole `nervesim run` process (setup and output included),
               median of the repeats; cpu_s the median user + system CPU time of the same
               runs (insensitive to other users' load on a shared machine, for comparison)
Orders: p = log(E(dt1)/E(dt2)) / log(dt1/dt2) for consecutive dt of one series (against the
reference), and the reference-free three-point estimate
  p3 = log2(||V_4h - V_2h||_inf / ||V_2h - V_h||_inf) for every triple of halving dt.
The report also gets the cheapest case meeting L-inf <= 0.5 mV and the spike time within
0.05 ms per scene and across the scenes, and --md-tail (default
MD_OUT/work-precision-discussion.md) appended.
"""
import argparse
import csv
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import time

import numpy as np

from wp_lib import load_json, probe_interval_ms, require_bin  # the coupled study's shared helpers (tools/wp_lib.py)

SCENE_INI = "scenes/bundle_electrical.ini"
SCENES = {  # name -> (extra --set overrides, description)
    "default": ([], "bundle_electrical.ini as is (mechanics off, intact membrane)"),
    "strained": (["membrane.prescribed_strain=0.2", "membrane.prescribed_plastic_strain=0.1"],
                 "prescribed membrane strain 0.2, plastic strain 0.1"),
    # trauma_strain = 0: the AC fraction acts from the start (since membrane.trauma_strain
    # exists, AC alone waits for a strain the unloaded scene never reaches)
    "ac1": (["membrane.AC=1", "membrane.trauma_strain=0"],
            "AC = 1 from the start: every Na channel left-shifted by LS = 10 mV"),
}
COMMON = ["output.xdmf=false"]  # and the probe interval of sets_of
FIBRE = 3
LEVEL_MV = 0.0  # spike-time level
TOL_LINF_MV, TOL_SPIKE_MS = 0.5, 0.05
DEFAULT_CASE = dict(gate="rl", method="trbdf2", dt=5.0, fast=True, stages=0, lin=True)
# (the default until 2026-12-12, rl / implicit / explicit current, first order: its ladder
# stays in the plan for comparison)
# Reference: Richardson extrapolation V(h) + (V(h) - V(2h)) / (2^p - 1) of the finest pair of
# a series of order p (measured: the reference-free p3 column). rl / cn with the linearised
# current is second order (Hines), so (4 V(h) - V(2h)) / 3 at h = 0.625 us leaves a third (or
# fourth) order remainder; the previous reference (the first-order rl / cn, 2 V(0.25) - V(0.5))
# is kept in the default scene as an independent check (ALT_REF).
REF = dict(gate="rl", method="cn", dt=0.625, fast=True, stages=0, lin=True)
REF_CHECK = dict(gate="rl", method="cn", dt=1.25, fast=True, stages=0, lin=True)
REF_ORDER = 2
ALT_REF = (dict(gate="rl", method="cn", dt=0.25, fast=True, stages=0, lin=False),
           dict(gate="rl", method="cn", dt=0.5, fast=True, stages=0, lin=False), 1)
DTS = [20.0, 10.0, 5.0, 2.5, 1.25]
LIN_DTS = [40.0, 20.0, 10.0, 5.0, 2.5]


def series(gate, method, dts=DTS, fast=True, stages=0, lin=False):
    return [dict(gate=gate, method=method, dt=d, fast=fast, stages=stages, lin=lin) for d in dts]


# The plan. FOCUS: the default's ladder (rl / TR-BDF2, linearised current; second order,
# L-stable), the previous default's (rl / implicit, explicit current), the linearised coupling
# with Crank-Nicolson (second order; down to 40 us) and with backward Euler, the reference pair; on the default scene also rl / cn with the explicit current (the
# same cable method without the linearisation), fe and rl2 gates with cn + linearised, and
# the previous reference pair as a check of the new one.
FOCUS = {
    "default": (series("rl", "trbdf2", LIN_DTS, lin=True) + series("rl", "implicit") + series("rl", "cn", DTS[:3])
                + series("rl", "cn", LIN_DTS, lin=True) + series("rl", "implicit", LIN_DTS[1:], lin=True)
                + series("fe", "cn", DTS[:3], lin=True) + series("rl2", "cn", [10.0], lin=True)
                + [dict(REF_CHECK), dict(ALT_REF[0]), dict(ALT_REF[1])]),
    "strained": (series("rl", "trbdf2", LIN_DTS, lin=True) + series("rl", "implicit") + series("rl", "cn", LIN_DTS, lin=True)
                 + series("rl", "implicit", LIN_DTS[1:], lin=True) + [dict(REF_CHECK)]),
    "ac1": (series("rl", "trbdf2", LIN_DTS, lin=True) + series("rl", "implicit") + series("rl", "cn", LIN_DTS, lin=True)
            + series("rl", "implicit", LIN_DTS[1:], lin=True) + [dict(REF_CHECK)]),
}
# LEGACY: the first study's other knobs (explicit current). The cable method barely matters
# on this bundle (its 20 um cables are far shorter than the length constant), so the full dt
# ladder is run for every gate scheme with the implicit cable and for rl2 with Crank-Nicolson;
# rl with RKL2 on the three coarsest dt (enough for an order); strict kernels (5x slower) only
# at two dt to show they change nothing but the cost. rl2 gives rl's potential to round-off
# (measured on the default scene, see the discussion), so the other scenes run it at one dt.
LEGACY = {
    "default": (series("fe", "implicit") + series("rl2", "implicit") + series("rl2", "cn")
                + series("rl", "rkl2", DTS[:3])
                + series("rl", "implicit", [20.0, 10.0], fast=False)
                + [dict(gate="rl", method="rkl2", dt=10.0, fast=True, stages=500, lin=False)]
                + series("rl2", "cn", [0.5, 0.25])),
    "strained": (series("fe", "implicit") + series("rl", "cn") + series("rl2", "implicit", [10.0])
                 + series("rl", "cn", [0.5, 0.25])),
    "ac1": (series("fe", "implicit") + series("rl", "cn") + series("rl2", "implicit", [10.0])
            + series("rl", "cn", [0.5, 0.25])),
}
CARRIED = {}  # scene -> {case id: CSV row of the earlier study} (--legacy-from)
LEGACY_CSV = [""]  # its path
MD_NAME, MD_TAIL_NAME = "work-precision.md", "work-precision-discussion.md"  # in --md-out
EXTRA = {}  # scene -> list of extra cases (filled from --extra)
# Timed the full number of repeats although long: the first study's recommended candidate.
RETIME = {"rl_implicit_dt1.25"}


def case_id(c):
    s = f"{c['gate']}_{c['method']}_dt{c['dt']:g}"
    if not c["fast"]:
        s += "_strict"
    if c["stages"]:
        s += f"_s{c['stages']}"
    if c.get("lin"):
        s += "_lin"
    return s


def label(c):
    s = f"{c['gate']}/{c['method']}"
    if c.get("lin"):
        s += " lin"
    if not c["fast"]:
        s += " strict"
    if c["stages"]:
        s += f" {c['stages']} stages"
    return s


def sets_of(scene, c):
    s = SCENES[scene][0] + COMMON + [
        f"output.probe_interval_ms={probe_interval_ms(c['dt'])}", f"numerics.dt_us={c['dt']:g}", f"numerics.gate_scheme={c['gate']}",
        f"cable.method={c['method']}", f"numerics.fast_kernels={'true' if c['fast'] else 'false'}",
        f"cable.rkl2_stages={c['stages']}",
        f"numerics.current_coupling={'linearized' if c.get('lin') else 'explicit'}"]
    out = []
    for x in s:
        out += ["--set", x]
    return out


def paths(work, scene, c):
    d = os.path.join(work, scene)
    return os.path.join(d, case_id(c) + ".h5"), os.path.join(d, case_id(c) + ".json")


def run_once(args, scene, c):
    h5, js = paths(args.work, scene, c)
    os.makedirs(os.path.dirname(h5), exist_ok=True)
    cmd = ["nice", "-n", "10", args.bin, "run", SCENE_INI] + sets_of(scene, c) + [
        "-o", h5, "--quiet", "--threads", "1", "--force"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    rec = load_json(js) or {"scene": scene, "case": c, "cmd": " ".join(cmd), "walls": []}
    if p.returncode != 0:
        rec.update(status="failed", rc=p.returncode, stderr=(p.stderr or p.stdout)[-2000:])
    else:
        rec["walls"].append(wall)
        rec.setdefault("cpus", []).append(cpu)
        rec["status"] = "ok"
        try:
            rec["load"] = os.getloadavg()[0]
        except OSError:
            pass
    with open(js, "w", encoding="utf-8") as f:
        json.dump(rec, f, indent=1)
    return rec, wall


def wanted(args, rec, c):
    """Runs still to do for case c: one if never run, else the missing timing repeats."""
    if rec is None:
        return 1
    if rec.get("status") == "failed":
        return 0
    n = 1 if estimate_s(c) > args.single_above and case_id(c) not in RETIME else args.repeats
    return max(0, n - len(rec.get("walls", [])))


def all_cases(scene, runnable=True):
    """The cases of a scene; runnable: without the ones carried over from --legacy-from."""
    cs = [dict(REF)] + FOCUS[scene] + EXTRA.get(scene, []) + LEGACY[scene]
    seen, out = set(), []
    for c in cs:
        k = case_id(c)
        if k not in seen and not (runnable and k in CARRIED.get(scene, {})):
            seen.add(k)
            out.append(c)
    return out


def estimate_s(c):
    """Rough single-run cost on this machine (fast kernels, 1 thread), for the plan."""
    per = {"rl": 0.11, "fe": 0.11, "rl2": 0.21}[c["gate"]] * (1.0 if c["fast"] else 5.0)
    cab = {"implicit": 0.01, "cn": 0.01, "trbdf2": 0.02, "rkl2": 0.0}[c["method"]] + (0.005 if c.get("lin") else 0)
    if c["method"] == "rkl2":
        s = c["stages"] or math.ceil(math.sqrt(4 * c["dt"] * 1e-3 / 6.4e-7))
        cab = 0.00028 * s
    steps = 140.0 / (c["dt"] * 1e-3)
    return 0.3 + steps * (per + cab) * 1e-3


def do_runs(args, scenes):
    todo_total = 0.0
    for sc in scenes:
        for c in all_cases(sc):
            rec = load_json(paths(args.work, sc, c)[1])
            n = wanted(args, rec, c) if rec else (1 if estimate_s(c) > args.single_above
                                                  and case_id(c) not in RETIME else args.repeats)
            todo_total += n * estimate_s(c)
    print(f"workprecision: about {todo_total / 60:.1f} min of runs to do", flush=True)
    if args.plan:
        for sc in scenes:
            for c in all_cases(sc):
                print(f"  {sc:9s} {case_id(c):28s} ~{estimate_s(c):6.1f} s")
        return
    for rep in range(args.repeats):
        for sc in scenes:
            for c in all_cases(sc):
                h5, js = paths(args.work, sc, c)
                rec = load_json(js)
                if rec is not None and not os.path.exists(h5) and rec.get("status") == "ok":
                    rec = None  # output lost: redo
                    os.remove(js)
                if wanted(args, rec, c) == 0 or (rec and len(rec.get("walls", [])) > rep):
                    continue
                if rep > 0 and args.quiet_load:  # timing repeats: wait for a quieter machine
                    t_wait = time.time()
                    while os.getloadavg()[0] > args.quiet_load and \
                            time.time() - t_wait < args.max_wait:
                        time.sleep(5)
                rec, wall = run_once(args, sc, c)
                st = rec["status"]
                print(f"  [{rep + 1}/{args.repeats}] {sc:9s} {case_id(c):28s} {wall:7.2f} s {st}",
                      flush=True)


# ---- analysis ------------------------------------------------------------------------------
def read_probe(h5):
    import h5py
    with h5py.File(h5, "r") as f:
        g = f[f"/probes/f{FIBRE}"]
        t, v = g["time_ms"][:], g["V_mV"][:]
        others = {}
        for name in f["/probes"]:
            vv = f[f"/probes/{name}/V_mV"][:]
            others[name] = len(spikes(f[f"/probes/{name}/time_ms"][:], vv)[0])
    return t, v, others


def spikes(t, v, level=LEVEL_MV):
    """0 mV upward crossings (interpolated) and the refined peak after each."""
    up = np.nonzero((v[:-1] < level) & (v[1:] >= level))[0]
    times, peaks = [], []
    for j, i in enumerate(up):
        w = (level - v[i]) / (v[i + 1] - v[i])
        times.append(t[i] + w * (t[i + 1] - t[i]))
        end = up[j + 1] if j + 1 < len(up) else len(v) - 1
        dn = np.nonzero(v[i + 1:end] < level)[0]
        end = i + 1 + dn[0] if len(dn) else end
        k = i + 1 + int(np.argmax(v[i + 1:end + 1]))
        p = v[k]
        if 0 < k < len(v) - 1:
            a, b, cc = v[k - 1], v[k], v[k + 1]
            den = a - 2 * b + cc
            if den < 0:
                p = b - 0.125 * (a - cc) ** 2 / den
        peaks.append(p)
    return np.array(times), np.array(peaks)


def compare(run, ref):
    t, v = run[0], run[1]
    tr, vr = ref[0], ref[1]
    m = (t >= tr[0]) & (t <= tr[-1])
    linf = float(np.max(np.abs(v[m] - np.interp(t[m], tr, vr))))
    st, sp = spikes(t, v)
    rt, rp = spikes(tr, vr)
    n = min(len(st), len(rt))
    if n == 0:
        return linf, math.nan, math.nan, "no spikes" if len(st) == len(rt) else \
            f"{len(st)} spikes vs {len(rt)} in the reference"
    if len(st) == len(rt):
        return linf, float(np.max(np.abs(sp - rp))), float(np.max(np.abs(st - rt))), ""
    # unequal counts (a spike gained or lost, e.g. at the end of the run): align the shorter
    # train with the consecutive run of the longer one that fits it best
    a, b = ((st, sp), (rt, rp)) if len(st) < len(rt) else ((rt, rp), (st, sp))
    best = min(range(len(b[0]) - n + 1), key=lambda k: np.max(np.abs(a[0] - b[0][k:k + n])))
    extra = [f"{x:.2f}" for i, x in enumerate(b[0]) if not best <= i < best + n]
    who = "reference" if b[0] is rt else "run"
    return (linf, float(np.max(np.abs(a[1] - b[1][best:best + n]))),
            float(np.max(np.abs(a[0] - b[0][best:best + n]))),
            f"{len(st)} spikes vs {len(rt)} in the reference; unmatched {who} spike(s) at "
            + ", ".join(extra) + " ms")


def diff_linf(a, b):
    """L-inf of a - b on a's sample times (b interpolated)."""
    return float(np.max(np.abs(a[1] - np.interp(a[0], b[0], b[1]))))


def order(e1, e2, d1, d2):
    if not (e1 > 0 and e2 > 0) or any(map(math.isnan, (e1, e2))):
        return math.nan
    return math.log(e1 / e2) / math.log(d1 / d2)


def analyse(args, scenes):
    rows, notes = [], {}
    for sc in scenes:
        refc = dict(REF)
        rh5, rjs = paths(args.work, sc, refc)
        rrec = load_json(rjs)
        if not (rrec and rrec.get("status") == "ok" and os.path.exists(rh5)):
            print(f"workprecision: no reference for {sc}, skipped", file=sys.stderr)
            continue
        fine = read_probe(rh5)
        ch5 = paths(args.work, sc, REF_CHECK)[0]
        if os.path.exists(ch5):
            coarse = read_probe(ch5)
            assert np.allclose(coarse[0], fine[0], atol=1e-9, rtol=0), "reference pair times"
            ref = (fine[0], fine[1] + (fine[1] - coarse[1]) / (2 ** REF_ORDER - 1), fine[2])
            ref_kind = "extrapolated"
        else:
            coarse, ref, ref_kind = None, fine, "plain"
        notes[sc] = {"ref_spikes": spikes(ref[0], ref[1]), "ref_other": ref[2],
                     "ref_kind": ref_kind}
        if coarse is not None:
            notes[sc]["ref_fine_err"] = diff_linf(fine, ref)
            notes[sc]["ref_pair_diff"] = diff_linf(coarse, fine)
        # the previous study's reference (another scheme, first order, extrapolated): an
        # independent check of this one where it was run
        a0, a1 = (paths(args.work, sc, ALT_REF[i])[0] for i in (0, 1))
        if os.path.exists(a0) and os.path.exists(a1):
            f0, f1 = read_probe(a0), read_probe(a1)
            alt = (f0[0], f0[1] + (f0[1] - np.interp(f0[0], f1[0], f1[1])) / (2 ** ALT_REF[2] - 1))
            notes[sc]["alt_ref"] = (diff_linf(alt, ref), diff_linf(f0, ref))
        data = {}
        for c in all_cases(sc, runnable=False):
            if case_id(c) in CARRIED.get(sc, {}):
                rows.append(carried_row(sc, c, CARRIED[sc][case_id(c)]))
                continue
            h5, js = paths(args.work, sc, c)
            rec = load_json(js)
            if rec is None:
                continue
            row = dict(scene=sc, case=case_id(c), gate=c["gate"], method=c["method"],
                       dt_us=c["dt"], fast_kernels=int(c["fast"]), rkl2_stages=c["stages"],
                       coupling="linearized" if c.get("lin") else "explicit", carried=0,
                       status=rec.get("status"),
                       reference=int(case_id(c) in (case_id(refc), case_id(REF_CHECK))))
            w = rec.get("walls", [])
            row["wall_s"] = statistics.median(w) if w else math.nan
            row["wall_min_s"] = min(w) if w else math.nan
            row["wall_max_s"] = max(w) if w else math.nan
            row["n_timed"] = len(w)
            cp = rec.get("cpus", [])
            row["cpu_s"] = statistics.median(cp) if cp else math.nan
            row["note"] = ""
            if rec.get("status") == "ok" and os.path.exists(h5):
                r = read_probe(h5)
                data[case_id(c)] = r
                linf, pe, se, note = compare(r, ref)
                row.update(linf_mV=linf, peak_err_mV=pe, spike_err_ms=se, note=note,
                           spikes_f3=len(spikes(r[0], r[1])[0]),
                           spikes_other=";".join(f"{k}:{n}" for k, n in sorted(r[2].items())
                                                 if k != f"f{FIBRE}"))
            else:
                msg = (rec.get("stderr") or "").strip().splitlines()
                row.update(linf_mV=math.nan, peak_err_mV=math.nan, spike_err_ms=math.nan,
                           note="run failed: " + (msg[-1] if msg else f"rc {rec.get('rc')}"))
            rows.append(row)
        # orders per series
        groups = {}
        for row in rows:
            if row["scene"] != sc or row["reference"]:
                continue
            key = (row["gate"], row["method"], row["fast_kernels"], row["rkl2_stages"],
                   row["coupling"])
            groups.setdefault(key, []).append(row)
        for key, g in groups.items():
            g.sort(key=lambda r: -r["dt_us"])
            for a, b in zip(g, g[1:]):
                b["order_linf"] = order(a["linf_mV"], b["linf_mV"], a["dt_us"], b["dt_us"])
                b["order_spike"] = order(a["spike_err_ms"], b["spike_err_ms"], a["dt_us"],
                                         b["dt_us"])
            ok = [r for r in g if r["case"] in data]
            for i in range(len(ok) - 2):
                h4, h2, h1 = ok[i:i + 3]
                if not (abs(h4["dt_us"] / h2["dt_us"] - 2) < 1e-9
                        and abs(h2["dt_us"] / h1["dt_us"] - 2) < 1e-9):
                    continue
                d1 = diff_linf(data[h4["case"]], data[h2["case"]])
                d2 = diff_linf(data[h2["case"]], data[h1["case"]])
                h1["order3_linf"] = math.log2(d1 / d2) if d1 > 0 and d2 > 0 else math.nan
        # rl2 against rl at the same dt, method and kernels: the potential should agree
        same = []
        for row in rows:
            if row["scene"] == sc and row["gate"] == "rl2" and row["case"] in data:
                twin = dict(gate="rl", method=row["method"], dt=row["dt_us"],
                            fast=bool(row["fast_kernels"]), stages=row["rkl2_stages"],
                            lin=row["coupling"] == "linearized")
                if case_id(twin) in data:
                    same.append((row["case"], diff_linf(data[row["case"]], data[case_id(twin)])))
        notes[sc]["rl2_vs_rl"] = same
        # cable method: V against the implicit cable at the same dt and gate scheme
        cm = []
        for row in rows:
            if row["scene"] == sc and row["method"] != "implicit" and row["case"] in data \
                    and row["coupling"] == "explicit":
                twin = dict(gate=row["gate"], method="implicit", dt=row["dt_us"],
                            fast=bool(row["fast_kernels"]), stages=0)
                if case_id(twin) in data:
                    cm.append((row["case"], diff_linf(data[row["case"]], data[case_id(twin)])))
        notes[sc]["method_vs_implicit"] = cm
        # linearised against explicit current, same gates, cable method and dt
        lx = []
        for row in rows:
            if row["scene"] == sc and row["coupling"] == "linearized" and row["case"] in data \
                    and not row["reference"]:
                twin = dict(gate=row["gate"], method=row["method"], dt=row["dt_us"],
                            fast=bool(row["fast_kernels"]), stages=0, lin=False)
                if case_id(twin) in data:
                    lx.append((row["case"], diff_linf(data[row["case"]], data[case_id(twin)])))
        notes[sc]["lin_vs_explicit"] = lx
        # quality of the extrapolated reference: the same extrapolation from the pair (2h, h)
        # of the reference series differs from it by R(2h) - R(h) = (2^q - 1) R(h) if the
        # remainder R is of order q, so the reference's own remainder is that / (2^q - 1):
        # q = REF_ORDER + 1 (odd terms present) is the pessimistic case
        if notes[sc]["ref_kind"] == "extrapolated":
            h = REF_CHECK["dt"]
            a = case_id(dict(REF, dt=2 * h))
            if a in data:
                fh = read_probe(ch5)
                ex = (fh[0], fh[1] + (fh[1] - np.interp(fh[0], *data[a][:2])) / (2 ** REF_ORDER - 1))
                x = diff_linf(ex, ref)
                q = REF_ORDER + 1
                notes[sc]["richardson_check"] = (label(REF), 2 * h, h, x, x / (2 ** q - 1), q)
    return rows, notes


def carried_row(sc, c, r):
    """A row of the earlier study (--legacy-from), numbers as they were written."""
    def num(k):
        try:
            return float(r.get(k, "nan") or "nan")
        except ValueError:
            return math.nan
    row = dict(scene=sc, case=case_id(c), gate=c["gate"], method=c["method"], dt_us=c["dt"],
               fast_kernels=int(c["fast"]), rkl2_stages=c["stages"], coupling="explicit",
               carried=1, status=r.get("status", "ok"), reference=0,
               n_timed=int(num("n_timed")) if not math.isnan(num("n_timed")) else 0,
               spikes_f3=r.get("spikes_f3", ""), spikes_other=r.get("spikes_other", ""),
               note="; ".join(x for x in ("carried from " + os.path.basename(LEGACY_CSV[0]),
                                          r.get("note", "")) if x))
    for k in ("linf_mV", "peak_err_mV", "spike_err_ms", "wall_s", "wall_min_s", "wall_max_s",
              "cpu_s", "rel_cost", "rel_cpu", "order3_linf"):
        row[k] = num(k)
    if math.isnan(row["order3_linf"]):
        del row["order3_linf"]
    return row


COLS = ["scene", "case", "gate", "method", "dt_us", "fast_kernels", "rkl2_stages", "coupling",
        "reference", "carried", "status", "linf_mV", "peak_err_mV", "spike_err_ms", "order_linf", "order_spike",
        "order3_linf", "wall_s", "wall_min_s", "wall_max_s", "n_timed", "cpu_s", "rel_cost", "rel_cpu", "spikes_f3",
        "spikes_other", "note"]


def fmt(x, f="{:.4g}"):
    if x is None or x == "":
        return ""
    if isinstance(x, float):
        return "nan" if math.isnan(x) else f.format(x)
    return str(x)


def write_csv(rows, path):
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(COLS)
        for r in rows:
            w.writerow([fmt(r.get(c)) for c in COLS])


def default_wall(rows, sc, key="wall_s"):
    for r in rows:
        if r["scene"] == sc and r["case"] == case_id(DEFAULT_CASE) and not r["carried"]:
            return r[key]
    return math.nan


def meets(r):
    return (r.get("status") == "ok" and not r["reference"] and r["linf_mV"] <= TOL_LINF_MV
            and (r["spike_err_ms"] <= TOL_SPIKE_MS))


def plot(rows, sc, path, nt):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(11, 6.8), dpi=100)
    groups = {}
    for r in rows:
        if r["scene"] == sc and not r["reference"] and r["status"] == "ok" \
                and r["linf_mV"] > 0 and not math.isnan(r["wall_s"]):
            groups.setdefault((r["label"], r["carried"]), []).append(r)
    style = {"rl/implicit": ("tab:green", "^"), "rl/cn": ("tab:orange", "s"),
             "rl/rkl2": ("tab:purple", "v"), "fe/implicit": ("tab:blue", "o"),
             "rl2/implicit": ("tab:gray", "p"), "rl2/cn": ("tab:pink", ">"),
             "rl/implicit strict": ("tab:red", "D"), "rl/rkl2 500 stages": ("tab:brown", "<"),
             "rl/cn lin": ("black", "*"), "rl/implicit lin": ("tab:olive", "X"),
             "rl/trbdf2 lin": ("tab:cyan", "h"),
             "fe/cn lin": ("tab:cyan", "d"), "rl2/cn lin": ("magenta", "h")}
    for i, ((lab, car), g) in enumerate(sorted(groups.items())):
        g.sort(key=lambda r: r["dt_us"])
        x = [r["linf_mV"] for r in g]
        y = [r["wall_s"] for r in g]
        # carried rows (an earlier session: other load, other reference): dashed and faint
        ls = ("--" if car else "-") if len(g) > 2 else ":"
        col, mk = style.get(lab, (None, "o*hx"[i % 4]))
        ax.plot(x, y, ls, color=col, marker=mk, label=lab + (" (carried)" if car else ""),
                ms=8 if mk == "*" else 6, lw=1.8 if "lin" in lab else 1.2,
                alpha=0.45 if car else 1.0)
        once = [r for r in g if r["n_timed"] < 2]  # timed once: hollow (load may inflate it)
        ax.plot([r["linf_mV"] for r in once], [r["wall_s"] for r in once], mk, ms=6,
                mfc="white", mec=col, lw=0)
        for r in g:
            ax.annotate(f"{r['dt_us']:g}", (r["linf_mV"], r["wall_s"]), textcoords="offset points",
                        xytext=(4, 3), fontsize=7, alpha=0.8)
    ax.axvline(TOL_LINF_MV, color="k", ls="--", lw=1)
    ax.text(TOL_LINF_MV, ax.get_ylim()[0] if False else 1.0, " 0.5 mV", fontsize=8,
            transform=ax.get_xaxis_transform(), va="top")
    d = [r for r in rows if r["scene"] == sc and r["case"] == case_id(DEFAULT_CASE)
         and r["status"] == "ok" and not r["carried"]]
    if d:
        ax.plot([d[0]["linf_mV"]], [d[0]["wall_s"]], "o", ms=14, mfc="none", mec="red", mew=1.5,
                label=f"default ({label(DEFAULT_CASE)}, {DEFAULT_CASE['dt']:g} us)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("L-inf error of fibre #3 V(t) against the reference (mV)")
    ax.set_ylabel("wall time per 140 ms run, median (s, 1 thread)")
    ax.set_title(f"work-precision, scene '{sc}': {SCENES[sc][1]}\n"
                 f"reference: Richardson from {label(REF)} at {REF['dt']:g} and {REF_CHECK['dt']:g} us;"
                 f" point labels: dt in us",
                 fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    r2 = max([d for _, d in nt.get("rl2_vs_rl", [])] or [math.nan])
    cm = max([d for _, d in nt.get("method_vs_implicit", [])] or [math.nan])
    txt = ("Curves with equal errors lie on top of each other" + (
        f": rl2 and rl differ in V by at most {r2:.1g} mV," if not math.isnan(r2) else ";")
        + (f"\nthe cable methods (explicit current) by at most {cm:.2g} mV (same dt)."
           if not math.isnan(cm) else "")
        + " 'lin': numerics.current_coupling = linearized. Wall times: a shared 2-core machine;"
        "\nfilled: median of 3 timings, hollow: timed once (long runs; other users' load may "
        "inflate them); dashed, faint: carried over\nfrom the earlier study (its session and "
        "reference).")
    fig.text(0.01, 0.01, txt, fontsize=7, va="bottom", alpha=0.85)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    fig.savefig(path)
    plt.close(fig)


def groups_of(rows, sc):
    groups = {}
    for r in rows:
        if r["scene"] == sc and not r["reference"]:
            groups.setdefault(r["label"], []).append(r)
    return groups


def series_orders(rows, sc):
    out = []
    for lab, g in sorted(groups_of(rows, sc).items()):
        g.sort(key=lambda r: -r["dt_us"])
        if len(g) < 3:
            continue
        po = " ".join(fmt(r.get("order_linf"), "{:.2f}") for r in g[1:])
        ps = " ".join(fmt(r.get("order_spike"), "{:.2f}") for r in g[1:])
        p3 = " ".join(fmt(r.get("order3_linf"), "{:.2f}") for r in g if "order3_linf" in r)
        dts = ", ".join(f"{r['dt_us']:g}" for r in g)
        out.append((lab + (" (carried)" if any(r["carried"] for r in g) else ""), dts, po, ps, p3))
    return out


def write_md(rows, notes, scenes, path, args):
    L = []
    L.append("# Work-precision study of the electrical knobs\n")
    L.append(f"Generated by `make workprecision` (tools/workprecision.py) on "
             f"{time.strftime('%Y-%m-%d')}; raw numbers in `{args.out}/workprecision.csv`, "
             f"plots `{args.out}/wp_<scene>.png`. Scene file `{SCENE_INI}` (4-fibre bundle, mechanics off, "
             f"fibre #3 stimulated at 20 and 100 ms, 140 ms simulated), every run with "
             f"`output.probe_interval_ms = 0.01` (every step at 20 and 40 µs), 1 thread, `nice -n 10`.\n")
    L.append("Scenes: " + "; ".join(f"**{s}**: {SCENES[s][1]}"
                                   + (f" (`--set {' '.join(SCENES[s][0])}`)" if SCENES[s][0] else "")
                                   for s in scenes) + ".\n")
    L.append(f"Reference per scene: Richardson extrapolation V(dt) + (V(dt) − V(2 dt)) / "
             f"{2 ** REF_ORDER - 1} (order {REF_ORDER}) of `gate_scheme = "
             f"{REF['gate']}`, `cable.method = {REF['method']}`, `numerics.current_coupling = "
             f"{'linearized' if REF['lin'] else 'explicit'}` at dt = {REF['dt']:g} and "
             f"{REF_CHECK['dt']:g} µs (both rows marked 'reference pair'); 'lin' in a case name: "
             f"`numerics.current_coupling = linearized`. Rows marked 'carried' are copied from "
             f"the earlier study ({os.path.basename(LEGACY_CSV[0]) or 'none'}: errors against "
             f"its reference, 2 V(0.25 µs) − V(0.5 µs) of rl/cn with the explicit current, and "
             f"wall times and relative costs from its session); they were not re-run. "
             f"Metrics on the fibre #3 probe: L∞ of V(t) over the whole run "
             f"(on the case's own probe times), peak-V error (max over spikes), spike-time error "
             f"(0 mV upward crossings, max over spikes). Wall time: the wall clock of the whole "
             f"`nervesim run` process, median of {args.repeats} repeats done in separate passes "
             f"(runs expected, from their step count, to take longer than {args.single_above:g} s "
             f"timed once, but for {', '.join(sorted(RETIME))}; `n` column; CPU time only "
             f"recorded for the repeats). Relative cost: against the default "
             f"({label(DEFAULT_CASE)} / {DEFAULT_CASE['dt']:g} µs) in the same scene. Tolerance: L∞ ≤ {TOL_LINF_MV} mV and "
             f"spike time within {TOL_SPIKE_MS} ms.\n")
    for sc in scenes:
        if sc not in notes:
            continue
        nt = notes[sc]
        rt, rp = nt["ref_spikes"]
        L.append(f"\n## Scene `{sc}`\n")
        png = os.path.relpath(os.path.join(args.out, f"wp_{sc}.png"), os.path.dirname(path))
        L.append(f"![work-precision {sc}]({png})\n")
        L.append(f"Reference: fibre #{FIBRE} fires {len(rt)} time(s) (0 mV crossings at "
                 + ", ".join(f"{x:.4f}" for x in rt) + " ms; peaks "
                 + ", ".join(f"{x:.2f}" for x in rp) + " mV). Other fibres' spike counts: "
                 + ", ".join(f"{k} {n}" for k, n in sorted(nt["ref_other"].items())
                             if k != f"f{FIBRE}") + ".")
        if nt.get("ref_kind") == "extrapolated":
            L.append(f" The reference is the Richardson extrapolation of {label(REF)} at "
                     f"{REF['dt']:g} and {REF_CHECK['dt']:g} µs; the two runs differ by "
                     f"{nt['ref_pair_diff']:.3g} mV L∞, so the plain {REF['dt']:g} µs run is "
                     f"about {nt['ref_pair_diff'] / (2 ** REF_ORDER - 1):.2g} mV off (order "
                     f"{REF_ORDER}; the extrapolation removes that).")
        if "richardson_check" in nt:
            g, h2, h1, x, rr, q = nt["richardson_check"]
            L.append(f" Check of the extrapolation: the same extrapolation from {g} at "
                     f"{h2:g} and {h1:g} µs differs from the reference by {x:.3g} mV L∞; were "
                     f"the remainder of order {q}, the reference's own would be {rr:.2g} mV "
                     f"(less if of higher order).")
        if "alt_ref" in nt:
            da, dp = nt["alt_ref"]
            L.append(f" Independent check: the earlier study's reference (2 V(0.25 µs) − V(0.5 µs)"
                     f" of rl/cn with the explicit, first-order current; another scheme) differs "
                     f"from this one by {da:.2g} mV L∞ (its plain 0.25 µs run by {dp:.3g} mV).")
        if nt.get("lin_vs_explicit"):
            L.append(" Linearised against the explicit current at the same gates, cable method and "
                     "dt, L∞ of the V difference: " + ", ".join(
                         f"{c} {d:.3g} mV" for c, d in nt["lin_vs_explicit"]) + ".")
        if nt.get("method_vs_implicit"):
            L.append(" Cable method against the implicit cable at the same dt and gates, L∞ of the "
                     "V difference: " + ", ".join(f"{c} {d:.2g} mV"
                                                  for c, d in nt["method_vs_implicit"]) + ".")
        if nt.get("rl2_vs_rl"):
            L.append(" rl2 against rl at the same dt and cable method, L∞ of the V difference: "
                     + ", ".join(f"{c} {d:.2g} mV" for c, d in nt["rl2_vs_rl"]) + ".")
        L.append("\n")
        L.append("| case | dt (µs) | L∞ (mV) | peak err (mV) | spike err (ms) | wall (s) | n "
                 "| CPU (s) | wall / default | CPU / default | meets | note |")
        L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
        sr = sorted([r for r in rows if r["scene"] == sc],
                    key=lambda r: (r["label"], -r["dt_us"]))
        for r in sr:
            L.append(f"| {r['label']}{' (reference pair)' if r['reference'] else ''}"
                     f"{' (carried)' if r['carried'] else ''} | {r['dt_us']:g} "
                     f"| {fmt(r['linf_mV'], '{:.3g}')} | {fmt(r['peak_err_mV'], '{:.3g}')} "
                     f"| {fmt(r['spike_err_ms'], '{:.3g}')} | {fmt(r['wall_s'], '{:.2f}')} "
                     f"| {r['n_timed']} | {fmt(r.get('cpu_s'), '{:.2f}')} "
                     f"| {fmt(r.get('rel_cost'), '{:.2f}')} | {fmt(r.get('rel_cpu'), '{:.2f}')} "
                     f"| {'yes' if meets(r) else ''} | {r['note']} |")
        L.append("\nObserved orders (L∞ against the reference, consecutive dt pairs from coarse to "
                 "fine; spike-time error likewise; reference-free three-point estimate "
                 "log2(‖V₄ₕ−V₂ₕ‖/‖V₂ₕ−Vₕ‖) for each fine end of a triple):\n")
        L.append("| series | dt (µs) | p(L∞) | p(spike time) | p3 (no reference) |")
        L.append("|---|---|---|---|---|")
        for lab, dts, po, ps, p3 in series_orders(rows, sc):
            L.append(f"| {lab} | {dts} | {po} | {ps} | {p3} |")
        L.append("\n(Series with carried rows: their orders come from the earlier study's errors.)")
        est = []
        for lab, g in sorted(groups_of(rows, sc).items()):
            f = [r for r in g if r["status"] == "ok" and r["linf_mV"] > 0]
            if len(f) < 3:
                continue
            r = min(f, key=lambda x: x["dt_us"])
            p = r.get("order_linf", math.nan)
            if not 0.8 <= p <= 2.3:
                continue
            d = r["dt_us"] * (TOL_LINF_MV / r["linf_mV"]) ** (1.0 / p)
            est.append(f"{lab} ≈ {d:.2g} µs (about {DEFAULT_CASE['dt'] / d:.2g} x the default's steps)")
        if est:
            L.append(f"\nExtrapolated with the observed order from the finest dt run, the largest "
                     f"step meeting L∞ ≤ {TOL_LINF_MV} mV: " + "; ".join(est) + ".\n")
        ok = [r for r in rows if r["scene"] == sc and meets(r)]
        if ok:  # by the cost relative to the default of the row's own session
            b = min(ok, key=lambda r: r["rel_cost"])
            L.append(f"\nCheapest case meeting the tolerance in `{sc}`: **{b['label']}, dt = "
                     f"{b['dt_us']:g} µs**: L∞ {b['linf_mV']:.3g} mV, spike {b['spike_err_ms']:.3g} "
                     f"ms, {b['wall_s']:.2f} s = {fmt(b.get('rel_cost'), '{:.2f}')} x the default.\n")
        else:
            L.append(f"\nNo case meets the tolerance in `{sc}`.\n")
    # settings meeting everywhere
    keys = {}
    for r in rows:
        if not r["reference"] and r["case"] != case_id(REF_CHECK):
            keys.setdefault(r["case"], {})[r["scene"]] = r
    every = [(k, v) for k, v in keys.items() if all(s in v for s in scenes)
             and all(meets(v[s]) for s in scenes)]
    L.append("\n## Across the scenes\n")
    if every:
        every.sort(key=lambda kv: sum(kv[1][s]["rel_cost"] for s in scenes))
        L.append("Cases run in every scene that meet the tolerance in all of them, cheapest first "
                 "(cost relative to the default, per scene):\n")
        L.append("| case | " + " | ".join(f"{s}: L∞ / spike / cost" for s in scenes) + " |")
        L.append("|---|" + "---|" * len(scenes))
        for k, v in every:
            L.append(f"| {v[scenes[0]]['label']} {v[scenes[0]]['dt_us']:g} µs | " + " | ".join(
                f"{v[s]['linf_mV']:.3g} mV / {v[s]['spike_err_ms']:.3g} ms / "
                f"{v[s]['rel_cost']:.2f}" for s in scenes) + " |")
    else:
        L.append("No case run in every scene meets the tolerance in all of them.\n")
    sp = [(k, v) for k, v in keys.items() if all(s in v for s in scenes)
          and all(v[s].get("spike_err_ms", math.nan) <= TOL_SPIKE_MS for s in scenes)]
    if sp:
        sp.sort(key=lambda kv: sum(kv[1][s]["rel_cost"] for s in scenes))
        L.append(f"\nCases meeting the spike-time tolerance alone ({TOL_SPIKE_MS} ms) in every "
                 "scene, cheapest first:\n")
        L.append("| case | " + " | ".join(f"{s}: L∞ / spike / cost" for s in scenes) + " |")
        L.append("|---|" + "---|" * len(scenes))
        for k, v in sp:
            L.append(f"| {v[scenes[0]]['label']} {v[scenes[0]]['dt_us']:g} µs | " + " | ".join(
                f"{v[s]['linf_mV']:.3g} mV / {v[s]['spike_err_ms']:.3g} ms / "
                f"{v[s]['rel_cost']:.2f}" for s in scenes) + " |")
    if args.md_tail and os.path.exists(args.md_tail):
        L.append("\n" + open(args.md_tail, encoding="utf-8").read())
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(L) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default="build/nervesim")
    ap.add_argument("--work", default="build/wp")
    ap.add_argument("--out", default="perf/results", help="CSV and plots")
    ap.add_argument("--md-out", default="docs/studies", help="the report, " + MD_NAME)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--single-above", type=float, default=10.0,
                    help="time runs longer than this (s) once")
    ap.add_argument("--scene", action="append", choices=list(SCENES),
                    help="only these scenes (repeatable; default all)")
    ap.add_argument("--extra", action="append", default=[],
                    help="extra case scene:gate:method:dt_us[:lin] (repeatable)")
    ap.add_argument("--legacy-from", default="",
                    help="CSV of an earlier study: carry its rows for the LEGACY cases instead "
                         "of running them")
    ap.add_argument("--quiet-load", type=float, default=0.0,
                    help="before a timing repeat wait (up to --max-wait s) for the 1-min load "
                         "average to drop below this (0 = never wait)")
    ap.add_argument("--max-wait", type=float, default=60.0)
    ap.add_argument("--plan", action="store_true", help="print the plan and estimated cost")
    ap.add_argument("--no-run", action="store_true", help="only analyse what is there")
    ap.add_argument("--md-tail", default=None,
                    help="hand-written discussion appended to the report if present (default "
                         "MD_OUT/" + MD_TAIL_NAME + ")")
    args = ap.parse_args()
    require_bin(args.bin, "workprecision")
    if args.md_tail is None:
        args.md_tail = os.path.join(args.md_out, MD_TAIL_NAME)
    scenes = args.scene or list(SCENES)
    for e in args.extra:
        sc, g, m, d, *lin = e.split(":")
        EXTRA.setdefault(sc, []).append(dict(gate=g, method=m, dt=float(d), fast=True, stages=0,
                                             lin=bool(lin and lin[0] == "lin")))
    if args.legacy_from:
        LEGACY_CSV[0] = args.legacy_from
        with open(args.legacy_from, newline="", encoding="utf-8") as f:
            old = {(r["scene"], r["case"]): r for r in csv.DictReader(f)}
        for sc in scenes:
            focus = {case_id(c) for c in FOCUS[sc] + [REF]}
            for c in LEGACY[sc]:
                k = case_id(c)
                if k not in focus and (sc, k) in old:
                    CARRIED.setdefault(sc, {})[k] = old[(sc, k)]
    if not args.no_run:
        do_runs(args, scenes)
        if args.plan:
            return 0
    rows, notes = analyse(args, scenes)
    for r in rows:
        r["label"] = label(dict(gate=r["gate"], method=r["method"], fast=bool(r["fast_kernels"]),
                                stages=r["rkl2_stages"], lin=r["coupling"] == "linearized"))
        if not r["carried"]:  # carried rows keep the cost relative to their own session
            r["rel_cost"] = r["wall_s"] / default_wall(rows, r["scene"])
            r["rel_cpu"] = r["cpu_s"] / default_wall(rows, r["scene"], "cpu_s")
    os.makedirs(args.out, exist_ok=True)
    write_csv(rows, os.path.join(args.out, "workprecision.csv"))
    for sc in scenes:
        if sc in notes:
            plot(rows, sc, os.path.join(args.out, f"wp_{sc}.png"), notes[sc])
    os.makedirs(args.md_out, exist_ok=True)
    md = os.path.join(args.md_out, MD_NAME)
    write_md(rows, notes, [s for s in scenes if s in notes], md, args)
    print(f"workprecision: wrote {args.out}/workprecision.csv, {md}, "
          + ", ".join(f"wp_{s}.png" for s in scenes if s in notes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
