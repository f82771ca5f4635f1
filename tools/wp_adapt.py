#!/usr/bin/python3
"""Work-precision of the adaptive membrane step (numerics.dt_control = adaptive) against the
fixed step, on electrical scenes: every run's L-infinity error in V (every slice of every
fibre, at every probe time) against a fine fixed-step reference of the same scene (same
grid: the error is the time discretisation's alone; Richardson-extrapolated from two fixed
steps), its step count and CPU time.

  tools/wp_adapt.py [--bin build/nervesim] [--out build/wp_adapt] [--scene INI ...]
                    [--ref-dt-us 1.25] [--quick]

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


def plot(curves, path):
    """Error against steps and CPU time, fixed and adaptive, one panel pair per scene."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(len(curves), 2, figsize=(9, 3.4 * len(curves)), squeeze=False)
    for i, (name, rows) in enumerate(curves):
        for j, (col, label) in enumerate(((2, "steps"), (3, "CPU s (1 thread)"))):
            for c, mk in (("fixed", "s-"), ("adaptive", "o-")):
                pts = [(r[col], r[4]) for r in rows if r[0] == c]
                ax[i][j].loglog([p[0] for p in pts], [p[1] for p in pts], mk, label=c)
            ax[i][j].set_xlabel(label)
            ax[i][j].set_ylabel("L∞ error V (mV)")
            ax[i][j].set_title(name)
            ax[i][j].grid(True, which="both", alpha=0.3)
            ax[i][j].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def study(binary, ini, out, ref_dt_us, fixed, atols):
    name = os.path.splitext(os.path.basename(ini))[0]
    d = os.path.join(out, name)
    # the reference: Richardson extrapolation of fixed steps h and 2h (second order), so that
    # its own error (estimated by the correction) stays below the tightest adaptive runs'
    pair = []
    for h in (ref_dt_us, 2 * ref_dt_us):
        h5 = os.path.join(d, f"ref_{h:g}us.h5")
        rec = run_cached(binary, ini, {"numerics.dt_us": h, "numerics.allow_coarse_dt": "true"}, h5)
        if rec["status"] != "ok":
            raise SystemExit(f"reference failed: {rec.get('log_tail', '')}")
        pair.append(profiles(h5))
    (t, v1), (_, v2) = pair
    ref = (t, {k: v1[k] + (v1[k] - v2[k]) / 3 for k in v1})
    ref_err = max(float(np.max(np.abs(v1[k] - v2[k]))) / 3 for k in v1)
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
    print(f"\n### {name} (reference: Richardson of fixed dt {ref_dt_us:g} and {2 * ref_dt_us:g} us; "
          f"the {ref_dt_us:g} us run's own error, estimated by the correction: {ref_err:.2g} mV)\n")
    print("| control | setting | steps | CPU s | L∞ error V (mV) |")
    print("|---|---|---:|---:|---:|")
    for c, s, n, cpu, e in rows:
        print(f"| {c} | {s} | {n} | {cpu:.3f} | {e:.3g} |")
    if len(ad) >= 2:
        t, e, n = (np.log10([p[i] for p in ad]) for i in range(3))
        print(f"\nadaptive: error ~ atol^{np.polyfit(t, e, 1)[0]:.2f}, steps ~ "
              f"atol^{np.polyfit(t, n, 1)[0]:.2f} over atol {ad[0][0]:g}..{ad[-1][0]:g} mV")
    return name, rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default="build/nervesim")
    ap.add_argument("--out", default="build/wp_adapt")
    ap.add_argument("--scene", action="append")
    ap.add_argument("--ref-dt-us", type=float, default=1.25)
    ap.add_argument("--quick", action="store_true", help="three fixed steps, three tolerances")
    ap.add_argument("--plot", help="write the work-precision curves to this PNG")
    a = ap.parse_args()
    require_bin(a.bin, "wp_adapt")
    scenes = a.scene or ["scenes/perf/thin_axon_adapt.ini", "scenes/bundle_electrical.ini"]
    fixed, atols = (FIXED_US[:3], ATOLS_MV[1::2]) if a.quick else (FIXED_US, ATOLS_MV)
    curves = [study(a.bin, ini, a.out, a.ref_dt_us, fixed, atols) for ini in scenes]
    if a.plot:
        plot(curves, a.plot)


if __name__ == "__main__":
    main()
