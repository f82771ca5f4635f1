#!/usr/bin/python3
"""Helpers of the work-precision tools (tools/wp_coupling.py): one nervesim run with its CPU
and wall time, resumable run records, fibre probe profiles read from an output file, their
comparison against a reference (interpolated along z when the slices differ) and observed
orders."""
import json
import math
import os
import time

import h5py
import numpy as np

QUANTITIES = ("V_mV", "ur_nm", "uz_nm", "Etot", "PE")


def load_json(path):
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def run_timed(cmd, log_path):
    """Run cmd (nice 10, one OpenMP thread) with its output in log_path; returns (exit code,
    wall s, CPU s = user + sys of that child alone: os.wait4, so parallel runs do not mix)."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    t0 = time.perf_counter()
    with open(log_path, "w", encoding="utf-8") as log:
        pid = os.posix_spawnp(cmd[0], cmd, env, file_actions=[
            (os.POSIX_SPAWN_DUP2, log.fileno(), 1), (os.POSIX_SPAWN_DUP2, log.fileno(), 2)])
        _, status, ru = os.wait4(pid, 0)
    return os.waitstatus_to_exitcode(status), time.perf_counter() - t0, ru.ru_utime + ru.ru_stime


def run_cached(binary, ini, sets, h5, extra=()):
    """Run one scene unless h5 and its record h5 + '.json' exist (resumable); returns the
    record {cmd, sets, cpu_s, wall_s, report, status}."""
    js = h5 + ".json"
    rec = load_json(js)
    if rec and rec.get("status") == "ok" and os.path.exists(h5):
        return rec
    os.makedirs(os.path.dirname(h5), exist_ok=True)
    cmd = ["nice", "-n", "10", binary, "run", ini]
    for k, v in sets.items():
        cmd += ["--set", f"{k}={v}"]
    cmd += ["-o", h5, "--threads", "1", "--quiet", "--profile", "--force", *extra]
    rc, wall, cpu = run_timed(cmd, h5 + ".log")
    with open(h5 + ".log", encoding="utf-8", errors="replace") as f:
        log = f.read()
    rep = [ln[4:].strip() for ln in log.splitlines() if ln.startswith("run:")]
    rec = {"cmd": " ".join(cmd), "sets": sets, "cpu_s": cpu, "wall_s": wall,
           "report": rep[0] if rep else "", "status": "ok" if rc == 0 else "failed", "rc": rc}
    if rc:
        rec["log_tail"] = log[-2000:]
    try:
        rec["load"] = os.getloadavg()[0]
    except OSError:
        pass
    with open(js, "w", encoding="utf-8") as f:
        json.dump(rec, f, indent=1)
    return rec


def read_fibre(path, fibre=3):
    """Probe profiles of one fibre: z slice centres (um), times (ms), {quantity: slice x
    sample}, spike onsets (ms), and the mid-fibre probe's areal (membrane) strain trace."""
    with h5py.File(path, "r") as f:
        zn = f["/grid/zn"][:] * 1e6
        d = {"z": 0.5 * (zn[1:] + zn[:-1]), "t": f["/profiles/time_ms"][:],
             "spikes": f[f"/spikes/f{fibre}/onset_ms"][:],
             "areal": f[f"/probes/f{fibre}/areal_strain"][:]}
        for q in QUANTITIES:
            d[q] = f[f"/profiles/f{fibre}/{q}"][:]
    return d


def on_slices(d, z):
    """d's profiles linearly interpolated along z to the slice centres z (identity when equal;
    the ends are held: np.interp clamps)."""
    if len(d["z"]) == len(z) and np.allclose(d["z"], z):
        return d
    out = dict(d, z=z)
    for q in QUANTITIES:
        a = d[q]
        out[q] = np.stack([np.interp(z, d["z"], a[:, j]) for j in range(a.shape[1])], axis=1)
    return out


def errors(ref, run):
    """Errors of run against ref (read_fibre dicts) on run's slices: L-inf of V over slices and
    probe times (mV); displacement and strain traces as L-inf relative to the reference's largest
    magnitude; peak (over slices and times) Etot and PE as relative differences; the mid-fibre
    probe's areal strain (what the membrane sees) as L-inf relative to its largest; spike onsets
    as the largest shift of matched spikes (inf when the counts differ)."""
    if len(ref["t"]) != len(run["t"]) or not np.allclose(ref["t"], run["t"]):
        raise ValueError("probe times differ")
    r = on_slices(ref, run["z"])
    e = {}
    for q in QUANTITIES:
        d = float(np.max(np.abs(r[q] - run[q])))
        e[q] = d if q == "V_mV" else d / max(float(np.max(np.abs(r[q]))), 1e-300)
    for q in ("Etot", "PE"):
        pr, pn = float(np.max(ref[q])), float(np.max(run[q]))
        e[q + "_peak"] = abs(pn - pr) / max(abs(pr), 1e-300)
    e["strain"] = max(e["Etot_peak"], e["PE_peak"])
    e["areal"] = float(np.max(np.abs(ref["areal"] - run["areal"]))) / max(
        float(np.max(np.abs(ref["areal"]))), 1e-300)
    sa, sb = ref["spikes"], run["spikes"]
    e["spike_ms"] = float(np.max(np.abs(sa - sb), initial=0.0)) if len(sa) == len(sb) else math.inf
    e["spikes"] = len(sb)
    return e


def differences(a, b, z):
    """|a - b| of the headline measures on the slices z: L-inf V (mV), peak Etot and PE
    (absolute), for three-resolution orders."""
    a, b = on_slices(a, z), on_slices(b, z)
    return {"V_mV": float(np.max(np.abs(a["V_mV"] - b["V_mV"]))),
            "Etot_peak": abs(float(np.max(a["Etot"])) - float(np.max(b["Etot"]))),
            "PE_peak": abs(float(np.max(a["PE"])) - float(np.max(b["PE"])))}


def order3(h, d12, d23):
    """Observed order p from three resolutions h1 > h2 > h3 (any ratios) and the differences
    d12 = |f1 - f2|, d23 = |f2 - f3|: solves (h1^p - h2^p) / (h2^p - h3^p) = d12 / d23 by
    bisection on [0.05, 8]; None when the ratio is outside that range (not asymptotic)."""
    h1, h2, h3 = h
    if not (d12 > 0 and d23 > 0):
        return None
    target = d12 / d23

    def g(p):
        return (h1 ** p - h2 ** p) / (h2 ** p - h3 ** p)

    lo, hi = 0.05, 8.0
    if not g(lo) <= target <= g(hi):
        return None
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(mid) < target else (lo, mid)
    return 0.5 * (lo + hi)


def require_bin(path, tool):
    """Stop a study before it writes anything when its nervesim binary is missing (every run
    would fail and the study would report the failures as results)."""
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        raise SystemExit(f"{tool}: {path}: no nervesim binary (run make, or pass --bin); "
                         "nothing run or written")


def probe_interval_ms(dt_us, want_ms=0.01):
    """The shortest probe interval of at least want_ms that is a whole number of membrane steps
    dt_us (nervesim refuses any other: [output] probe_off_grid), as a --set value: every step
    when the step is longer than want_ms. The old rounding up gave the same samples."""
    n = max(1, math.ceil(want_ms * 1e3 / dt_us - 1e-9))
    return f"{n * dt_us / 1e3:.12g}"


def order2(h1, h2, e1, e2):
    """Order from two errors against a (finer) reference."""
    if e1 > 0 and e2 > 0 and h1 != h2 and math.isfinite(e1) and math.isfinite(e2):
        return math.log(e1 / e2) / math.log(h1 / h2)
    return None


if __name__ == "__main__":
    # a library of tools/wp_coupling.py and friends: it only answers --help
    import argparse
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    raise SystemExit("wp_lib.py is a library of the work-precision tools; run "
                     "tools/wp_coupling.py instead")
