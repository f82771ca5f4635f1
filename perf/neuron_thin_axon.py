#!/usr/bin/python3
"""The thin axon in NEURON and nervesim side by side, in one run (issue 15).

The axon of scenes/perf/thin_axon.ini: 5 mm unmyelinated, 1 um, HH at 18.5 C (E_L -54.387 mV,
the scene's), R_i 35.4 ohm cm, C_m 1 uF/cm^2, 500 segments of 10 um (the scene's nodes), 1 nA
for 0.2 ms at the near end at 20 and 100 ms, 140 ms. V at mid-axon (segment 250, the scene's
probe at probe_z_fraction 0.5) every 25 us. Timed, each --repeat times (medians), one thread:
  NEURON CVODE atol 1e-3, NEURON Crank-Nicolson (secondorder = 2) dt 25 us,
  nervesim (the scene as it is; and each --set variant given), the whole process;
and the L-inf error of each V trace against NEURON CVODE atol 1e-7 (the reference); with
--floor-dt-us also nervesim's at a fine step: the part of its error that is the model's
(geometry: nervesim's membrane sits at the mid-surface radius), not the step's.
Exit 77 (skipped) when NEURON's Python module is not installed (Debian: python3-neuron).
"""
import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

L_UM, DIAM_UM, NSEG, T_END, DT_REC = 5000.0, 1.0, 500, 140.0, 0.025
PULSES_MS, AMP_NA, DUR_MS = (20.0, 100.0), 1.0, 0.2


def neuron_model(h):
    sec = h.Section(name="axon")
    sec.L, sec.diam, sec.nseg, sec.Ra, sec.cm = L_UM, DIAM_UM, NSEG, 35.4, 1.0
    sec.insert("hh")
    for seg in sec:
        seg.hh.gnabar, seg.hh.gkbar, seg.hh.gl, seg.hh.el = 0.12, 0.036, 0.0003, -54.387
        seg.ena, seg.ek = 50.0, -77.0
    h.celsius = 18.5
    stims = []
    for t0 in PULSES_MS:
        s = h.IClamp(sec(0.5 / NSEG))  # the first segment, as the scene's point at z = 0
        s.delay, s.dur, s.amp = t0, DUR_MS, AMP_NA
        stims.append(s)
    return sec, stims


def neuron_run(h, sec, mode, tol):
    """One NEURON run: wall seconds (init + integration) and the mid-axon V samples."""
    cv = h.CVode()
    v = h.Vector()
    # at these times exactly (record with an interval Dt under CVODE dropped a few samples
    # after a run at another tolerance); segment 250 (centre 2505 um)
    tvec = h.Vector([i * DT_REC for i in range(int(round(T_END / DT_REC)) + 1)])
    v.record(sec(0.5 + 0.5 / NSEG)._ref_v, tvec)
    t0 = time.perf_counter()
    if mode == "cvode":
        cv.active(1)
        cv.atol(tol)
    else:
        cv.active(0)
        h.secondorder = 2
        h.dt = tol
    h.finitialize(-65.0)
    if mode == "cvode":
        cv.solve(T_END)  # continuerun under CVODE could stop a few samples short of T_END
    else:
        h.continuerun(T_END)
    wall = time.perf_counter() - t0
    cv.active(0)
    h.secondorder = 0
    return wall, list(v)


def nervesim_run(exe, scene, sets, threads):
    """One nervesim process: wall seconds and the mid-axon V samples of /probes/f1."""
    import h5py

    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "o.h5")
        cmd = [exe, "run", scene, "--threads", str(threads), "--quiet", "-o", out, "--force"]
        for s in sets:
            cmd += ["--set", s]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                           env=dict(os.environ, OMP_NUM_THREADS=str(threads)))
        wall = time.perf_counter() - t0
        if r.returncode:
            sys.exit(f"neuron_thin_axon: {' '.join(cmd)} failed: {r.stderr.strip()}")
        with h5py.File(out, "r") as f:
            return wall, list(f["/probes/f1/V_mV"][()])


def linf(a, b):
    n = min(len(a), len(b))
    if abs(len(a) - len(b)) > 1:
        sys.exit(f"neuron_thin_axon: traces of {len(a)} and {len(b)} samples")
    return max(abs(x - y) for x, y in zip(a[:n], b[:n]))


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nervesim", default=os.path.join(ROOT, "build", "nervesim"),
                    help="the binary (default build/nervesim)")
    ap.add_argument("--old", help="a second binary timed the same way (e.g. the previous one)")
    ap.add_argument("--scene", default=os.path.join(ROOT, "scenes", "perf", "thin_axon.ini"))
    ap.add_argument("--variant", action="append", default=[], metavar="KEY=V[,KEY=V]",
                    help="also run the binary with these --set values (repeatable)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case, median (default 3)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--floor-dt-us", type=float, default=0, metavar="DT",
                    help="also run nervesim once at this step (e.g. 1) and print its L-inf: the "
                    "model difference left when the step error is gone (untimed)")
    a = ap.parse_args()
    try:
        from neuron import h
    except ImportError:
        print("neuron_thin_axon: NEURON's Python module is not installed (python3-neuron): "
              "skipped", file=sys.stderr)
        return 77
    if not os.access(a.nervesim, os.X_OK) or not os.path.isfile(a.scene):
        sys.exit(f"neuron_thin_axon: no binary {a.nervesim} or no scene {a.scene}")
    h.load_file("stdrun.hoc")
    sec, _stims = neuron_model(h)
    _, ref = neuron_run(h, sec, "cvode", 1e-7)
    cases = [("NEURON CVODE atol 1e-3", lambda: neuron_run(h, sec, "cvode", 1e-3)),
             ("NEURON Crank-Nicolson dt 25 us", lambda: neuron_run(h, sec, "cn", 0.025))]
    cases.append(("nervesim", lambda: nervesim_run(a.nervesim, a.scene, [], a.threads)))
    for var in a.variant:  # the variants on the new binary only (their keys may be new)
        sets = [s for s in var.split(",") if s]
        cases.append((f"nervesim {var}",
                      lambda sets=sets: nervesim_run(a.nervesim, a.scene, sets, a.threads)))
    if a.old:
        cases.append(("nervesim (old binary)", lambda: nervesim_run(a.old, a.scene, [], a.threads)))
    rows = []
    for name, fn in cases:  # interleaved repeats: the load on the other core hits all alike
        rows.append([name, [], None])
    for _ in range(a.repeat):
        for row, (_, fn) in zip(rows, cases):
            w, v = fn()
            row[1].append(w)
            row[2] = v
    base = statistics.median(rows[0][1])
    print(f"thin axon 5 mm, 1 um, 140 ms; {a.threads} thread(s); medians of {a.repeat}; "
          f"L-inf of V at mid-axon against NEURON CVODE atol 1e-7")
    print(f"{'case':<48} {'wall s':>8} {'x CVODE':>8} {'L-inf mV':>9}")
    for name, walls, v in rows:
        m = statistics.median(walls)
        print(f"{name:<48} {m:8.3f} {m / base:8.2f} {linf(v, ref):9.3f}")
    if a.floor_dt_us > 0:
        _, v = nervesim_run(a.nervesim, a.scene, [f"numerics.dt_us={a.floor_dt_us:g}"], a.threads)
        print(f"{'nervesim dt ' + format(a.floor_dt_us, 'g') + ' us (model difference)':<48} "
              f"{'':>8} {'':>8} {linf(v, ref):9.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
