#!/usr/bin/python3
"""Work-precision of the adaptive membrane step (numerics.dt_control = adaptive) against the
fixed step, on electrical scenes: every run's L-infinity error in V (every slice of every
fibre, at every probe time) against a fine fixed-step reference of the same scene (same
grid: the error is the time discretisation's alone), its step count and wall/CPU time.

  tools/wp_adapt.py [--bin build/nervesim] [--out perf/results/wp_adapt] [--scene INI ...]
                    [--ref-dt-us 2.5] [--quick]

Prints one table per scene (markdown rows, as in docs/studies/adaptive-step.md). Runs are
cached in the output directory (delete it to rerun). One thread, nice 10."""
import argparse
import os
import re
import sys

import h5py
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from wp_lib import require_bin, run_cached  # noqa: E402

FIXED_US = (50, 25, 10, 5)
ATOLS_MV = (1.0, 0.3, 0.1, 0.03, 0.01, 0.003, 0.001)


def profiles(path):
    """{fibre: slice x sample V}, the sample times."""
    with h5py.File(path, "r") as f:
        t = f["/profiles/time_ms"][:]
        v = {k: f[f"/profiles/{k}/V_mV"][:] for k in f["/profiles"] if k.startswith("f")}
    return t, v


def linf(ref, run):
    tr, vr = ref
    t, v = run
    if len(t) != len(tr) or np.max(np.abs(t - tr)) > 1e-9:
        raise SystemExit("probe times differ from the reference's")
    return max(float(np.max(np.abs(v[k] - vr[k]))) for k in vr)


def steps_of(report):
    m = re.match(r"(\d+) (adaptive )?steps", report)
    return int(m.group(1)) if m else -1


def study(binary, ini, out, ref_dt_us, fixed, atols):
    name = os.path.splitext(os.path.basename(ini))[0]
    d = os.path.join(out, name)
    ref_h5 = os.path.join(d, f"ref_{ref_dt_us:g}us.h5")
    rec = run_cached(binary, ini, {"numerics.dt_us": ref_dt_us, "numerics.allow_coarse_dt": "true"},
                     ref_h5)
    if rec["status"] != "ok":
        raise SystemExit(f"reference failed: {rec.get('log_tail', '')}")
    ref = profiles(ref_h5)
    rows, ad = [], []
    for dt in fixed:
        h5 = os.path.join(d, f"fixed_{dt:g}us.h5")
        r = run_cached(binary, ini, {"numerics.dt_us": dt, "numerics.allow_coarse_dt": "true"}, h5)
        if r["status"] == "ok":
            rows.append(("fixed", f"dt {dt:g} us", steps_of(r["report"]), r["cpu_s"],
                         linf(ref, profiles(h5))))
    for tol in atols:
        h5 = os.path.join(d, f"adapt_{tol:g}mV.h5")
        r = run_cached(binary, ini, {"numerics.dt_control": "adaptive", "numerics.dt_atol_mV": tol,
                                     "numerics.allow_coarse_dt": "true"}, h5)
        if r["status"] == "ok":
            m = re.search(r"\((\d+) rejected", r["report"])
            rows.append(("adaptive", f"atol {tol:g} mV" + (f" ({m.group(1)} rej.)" if m else ""),
                         steps_of(r["report"]), r["cpu_s"], linf(ref, profiles(h5))))
            ad.append((tol, rows[-1][4], rows[-1][2]))
    print(f"\n### {name} (reference: fixed dt {ref_dt_us:g} us, {rec['cpu_s']:.2f} s CPU)\n")
    print("| control | setting | steps | CPU s | L∞ error V (mV) |")
    print("|---|---|---:|---:|---:|")
    for c, s, n, cpu, e in rows:
        print(f"| {c} | {s} | {n} | {cpu:.3f} | {e:.3g} |")
    if len(ad) >= 2:
        t, e, n = (np.log10([p[i] for p in ad]) for i in range(3))
        print(f"\nadaptive: error ~ atol^{np.polyfit(t, e, 1)[0]:.2f}, steps ~ "
              f"atol^{np.polyfit(t, n, 1)[0]:.2f} over atol {ad[0][0]:g}..{ad[-1][0]:g} mV")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default="build/nervesim")
    ap.add_argument("--out", default="perf/results/wp_adapt")
    ap.add_argument("--scene", action="append")
    ap.add_argument("--ref-dt-us", type=float, default=2.5)
    ap.add_argument("--quick", action="store_true", help="three fixed steps, three tolerances")
    a = ap.parse_args()
    require_bin(a.bin, "wp_adapt")
    scenes = a.scene or ["scenes/perf/thin_axon_adapt.ini", "scenes/bundle_electrical.ini"]
    fixed, atols = (FIXED_US[:3], ATOLS_MV[1::2]) if a.quick else (FIXED_US, ATOLS_MV)
    for ini in scenes:
        study(a.bin, ini, a.out, a.ref_dt_us, fixed, atols)


if __name__ == "__main__":
    main()
