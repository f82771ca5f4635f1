#!/usr/bin/python3
"""Fit scene parameters the paper leaves open to the paper's own numbers (least squares).

A calibration spec (calibration/*.ini) names the paper scenes to run, the rows of
docs/paper-values.csv to match (by scene and a quantity pattern), overrides that make a cheap
surrogate of each scene, and the parameters to fit with their start and bounds:

    [calibrate]
    name       = pressure_ecm
    scenes     = small_un_p25_ac0 small_my_p25_ac0
    quantities = ^displacement peak during loading$
    check_scenes = big_un_p25_ac0     # held out: run at the start and at the fit only
    expr_map   = A=B                  # optional: read the rows' column A as column B
    overrides  = grid.hz_um=1 scene.t_end_ms=30
    [param ecm_E]
    key = material.ecm_E_GPa
    x0 = 0.0052
    lo = 1e-4
    hi = 1
    log = true
    [param ecm_nu]
    key = material.ecm_nu
    x0 = 0.45
    lo = 0.3
    hi = 0.4999
    gap_to = 0.5      # fit ln(0.5 - nu)

Each residual is (nervesim - paper) / (0.25 |paper| + abs_floor): |r| <= 1 is the verdict
`agrees` of tools/paper_numbers.py. The fit is scipy.optimize.least_squares (trust region
reflective, bounds) with a Jacobian of forward differences of absolute step `diff_step` in the
scaled parameter z: ln x for log parameters, ln(gap_to - x) for gap parameters, x otherwise. Every run is cached in --work by the hash of its scene and settings
(a rerun resumes), and runs of one evaluation go in parallel (-j).

Writes NAME.md and NAME.csv in --out-dir: the fitted set, each row's residual at the start and
at the fit, the sensitivities d(value)/d(ln x) at the fit (finite differences of the last
Jacobian), the evaluation count and the CPU time. Nothing is written when a run fails at the
start point or the spec is invalid.
"""
import argparse
import configparser
import csv
import hashlib
import io
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy.optimize import least_squares

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
from paper_numbers import evaluate, num, write_atomic  # noqa: E402

PENALTY = 10.0  # residual of a row whose run failed or whose value is not a number


def die(msg):
    sys.exit(f"calibrate.py: {msg}; nothing written")


class Param:
    def __init__(self, name, sec):
        self.name = name
        try:
            self.key = sec["key"]
            self.x0, self.lo, self.hi = (float(sec[k]) for k in ("x0", "lo", "hi"))
        except KeyError as e:
            die(f"[param {name}] needs key, x0, lo and hi (missing {e})")
        except ValueError as e:
            die(f"[param {name}]: x0, lo and hi must be numbers ({e})")
        self.log = sec.get("log", "false").strip().lower() in ("1", "true", "yes", "on")
        # gap_to = c: fit z = ln(c - x) (a Poisson ratio near 0.5 acts through 1 - 2 nu)
        self.gap = float(sec["gap_to"]) if "gap_to" in sec else None
        if self.gap is not None and (self.log or not self.hi < self.gap):
            die(f"[param {name}]: gap_to needs log = false and hi < gap_to")
        if not self.lo < self.hi or not self.lo <= self.x0 <= self.hi:
            die(f"[param {name}]: want lo < hi and lo <= x0 <= hi (got {self.lo}, {self.hi}, {self.x0})")
        if self.log and self.lo <= 0:
            die(f"[param {name}]: a log parameter needs lo > 0 (got {self.lo})")
        if "." not in self.key:
            die(f"[param {name}]: key '{self.key}' is not section.key")

    def to_z(self, x):
        if self.gap is not None:
            return math.log(self.gap - x)
        return math.log(x) if self.log else x

    def to_x(self, z):
        if self.gap is not None:
            return self.gap - math.exp(z)
        return math.exp(z) if self.log else z

    def bounds_z(self):
        a, b = self.to_z(self.lo), self.to_z(self.hi)
        return min(a, b), max(a, b)


def read_spec(path):
    cp = configparser.ConfigParser(interpolation=None)
    if not cp.read(path):
        die(f"cannot read spec {path}")
    if "calibrate" not in cp:
        die(f"{path}: no [calibrate] section")
    c = cp["calibrate"]
    for k in ("name", "scenes", "quantities"):
        if not c.get(k, "").strip():
            die(f"{path}: [calibrate] {k} is empty or missing")
    params = [Param(s.split(None, 1)[1], cp[s]) for s in cp.sections() if s.startswith("param ")]
    if not params:
        die(f"{path}: no [param NAME] section")
    for m in c.get("expr_map", "").split():
        if "=" not in m:
            die(f"{path}: expr_map entry '{m}' is not COLUMN=COLUMN")
    overrides = c.get("overrides", "").split()
    for o in overrides:
        if "=" not in o or "." not in o.split("=", 1)[0]:
            die(f"{path}: override '{o}' is not section.key=value")
    return {"name": c["name"].strip(), "scenes": c["scenes"].split(),
            "check_scenes": c.get("check_scenes", "").split(),
            "expr_map": dict(m.split("=", 1) for m in c.get("expr_map", "").split()),
            "quantities": re.compile(c["quantities"].strip()), "overrides": overrides,
            "scenes_dir": c.get("scenes_dir", "scenes/paper"),
            "diff_step": float(c.get("diff_step", "0.1")),
            "max_evals": int(c.get("max_evals", "30")), "params": params}


def select_rows(values_path, spec, scenes):
    with open(values_path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["scene"] in scenes
                and spec["quantities"].search(r["quantity"]) and r["relation"] in ("=", "~")]
    if not rows and scenes:
        die(f"no row of {values_path} matches the scenes {' '.join(scenes)} and the spec's quantities")
    for r in rows:  # another reading of the same number (expr_map = OLD=NEW)
        for old, new in spec["expr_map"].items():
            r["expr"] = re.sub(rf"\b{re.escape(old)}\b", new, r["expr"])
    return rows


class Runner:
    def __init__(self, a, spec):
        self.bin, self.work, self.jobs, self.spec = os.path.abspath(a.bin), a.work, a.jobs, spec
        os.makedirs(self.work, exist_ok=True)
        self.version = subprocess.run([self.bin, "--version"], capture_output=True,
                                      text=True).stdout.strip()
        self.runs = 0

    def sets(self, x):
        return self.spec["overrides"] + [f"{p.key}={v:.10g}" for p, v in zip(self.spec["params"], x)]

    def one(self, scene, sets):
        ini = os.path.join(ROOT, self.spec["scenes_dir"], scene + ".ini")
        h = hashlib.sha1("\n".join([self.version, scene] + sets).encode()).hexdigest()[:16]
        csv_path = os.path.join(self.work, f"{scene}-{h}.csv")
        if os.path.isfile(csv_path):
            with open(csv_path, newline="") as f:
                return {r["fibre"].split(".")[0]: r for r in csv.DictReader(f)}
        if os.path.isfile(csv_path + ".fail"):  # a failed run fails again: not repeated
            return None
        h5 = csv_path[:-4] + ".h5"
        cmd = [self.bin, "run", ini, "--threads", "1", "--quiet", "-o", h5, "--force"]
        for s in sets:
            cmd += ["--set", s]
        r = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
        self.runs += 1
        if r.returncode != 0:
            print(f"  run failed ({scene}, {' '.join(sets)}): {r.stderr.strip()[:300]}", file=sys.stderr)
            write_atomic(csv_path + ".fail", r.stderr)
            return None
        rep = subprocess.run([self.bin, "report", "--csv", h5], capture_output=True, text=True)
        os.remove(h5)
        if rep.returncode != 0:
            return None
        write_atomic(csv_path, rep.stdout)
        return {r["fibre"].split(".")[0]: r for r in csv.DictReader(io.StringIO(rep.stdout))}

    def values(self, x, rows):
        sets = self.sets(x)
        scenes = sorted({r["scene"] for r in rows})
        with ThreadPoolExecutor(self.jobs) as ex:
            res = dict(zip(scenes, ex.map(lambda s: self.one(s, sets), scenes)))
        out = []
        for r in rows:
            run = res.get(r["scene"])
            out.append(evaluate(r["expr"], run[r["fibre"]]) if run and r["fibre"] in run else math.nan)
        return np.array(out)


def child_cpu_s():
    t = os.times()
    return t.children_user + t.children_system


def band(r):
    """The row's agreement band: 25 % of the paper's value plus its absolute floor."""
    return 0.25 * abs(float(r["paper"])) + (num(r["abs_floor"]) if r["abs_floor"] else 0.0)


def residuals(vals, rows):
    return np.array([PENALTY if math.isnan(v) else (v - float(r["paper"])) / band(r)
                     for v, r in zip(vals, rows)])


def report(spec, rows, x0, v0, x, v, jac, runner, nfev, status, wall_s, spec_path, check_rows, checks):
    p = spec["params"]
    r0, r1 = residuals(v0, rows), residuals(v, rows)
    agree0, agree1 = int(np.sum(np.abs(r0) <= 1)), int(np.sum(np.abs(r1) <= 1))
    md = [f"# Calibration `{spec['name']}`", "",
          f"Generated by `tools/calibrate.py {os.path.relpath(spec_path, ROOT)}` with "
          f"`{runner.version}`; do not edit by hand.", "",
          f"Scenes: {', '.join(spec['scenes'])}; surrogate overrides: "
          f"`{' '.join(spec['overrides']) or '(none)'}`.", "",
          f"{nfev} evaluations, {runner.runs} new runs (the rest from the cache), {wall_s:.0f} s wall, "
          f"{child_cpu_s():.0f} s CPU in runs; optimiser: {status}.", "",
          f"Rows within 25 % (|r| <= 1): {agree0} of {len(rows)} at the start, "
          f"{agree1} of {len(rows)} at the fit; sum r^2 {np.sum(r0**2):.4g} -> {np.sum(r1**2):.4g}.", "",
          "## Parameters", "", "| parameter | key | start | fitted | bounds |", "|---|---|---|---|---|"]
    for q, a0, a1 in zip(p, x0, x):
        md.append(f"| {q.name} | `{q.key}` | {a0:.4g} | {a1:.4g} | [{q.lo:.4g}, {q.hi:.4g}]"
                  f"{' (log)' if q.log else ''} |")
    md += ["", "## Rows", "", "| scene | quantity | paper | start | r | fitted | r |",
           "|---|---|---|---|---|---|---|"]
    for r, a0, e0, a1, e1 in zip(rows, v0, r0, v, r1):
        md.append(f"| {r['scene']} | {r['quantity']} | {r['paper']} {r['unit']} | {a0:.4g} | "
                  f"{e0:+.2f} | {a1:.4g} | {e1:+.2f} |")
    if check_rows:
        c0, c1 = residuals(checks[0], check_rows), residuals(checks[1], check_rows)
        md += ["", "## Held-out rows (not fitted; run at the start and at the fitted set)", "",
               f"Within 25 %: {int(np.sum(np.abs(c0) <= 1))} of {len(check_rows)} at the start, "
               f"{int(np.sum(np.abs(c1) <= 1))} at the fit.", "",
               "| scene | quantity | paper | start | r | fitted | r |", "|---|---|---|---|---|---|---|"]
        for r, a0, e0, a1, e1 in zip(check_rows, checks[0], c0, checks[1], c1):
            md.append(f"| {r['scene']} | {r['quantity']} | {r['paper']} {r['unit']} | {a0:.4g} | "
                      f"{e0:+.2f} | {a1:.4g} | {e1:+.2f} |")
    md += ["", "## Sensitivities at the fit", "",
           "d(value)/d(ln x) for a log parameter, d(value)/dx otherwise, from the last Jacobian "
           "(forward differences; a `gap_to` parameter: per ln(gap_to - x)).", "",
           "| scene | quantity | " + " | ".join(q.name for q in p) + " |",
           "|---|---|" + "---|" * len(p)]
    sens = []
    for i, r in enumerate(rows):
        scale = band(r)
        row = [jac[i, j] * scale for j in range(len(p))]
        sens.append(row)
        md.append(f"| {r['scene']} | {r['quantity']} | " + " | ".join(f"{s:.3g}" for s in row) + " |")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["kind", "name", "scene", "quantity", "unit", "paper", "start", "fitted",
                "r_start", "r_fitted"] + [f"d_{q.name}" for q in p])
    for q, a0, a1 in zip(p, x0, x):
        w.writerow(["param", q.name, "", q.key, "", "", f"{a0:.6g}", f"{a1:.6g}", "", ""] + [""] * len(p))
    for r, a0, e0, a1, e1, s in zip(rows, v0, r0, v, r1, sens):
        w.writerow(["row", "", r["scene"], r["quantity"], r["unit"], r["paper"], f"{a0:.6g}",
                    f"{a1:.6g}", f"{e0:.4f}", f"{e1:.4f}"] + [f"{x:.4g}" for x in s])
    if check_rows:
        for r, a0, e0, a1, e1 in zip(check_rows, checks[0], c0, checks[1], c1):
            w.writerow(["check", "", r["scene"], r["quantity"], r["unit"], r["paper"], f"{a0:.6g}",
                        f"{a1:.6g}", f"{e0:.4f}", f"{e1:.4f}"] + [""] * len(p))
    return "\n".join(md) + "\n", buf.getvalue()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("spec", help="calibration spec (calibration/*.ini)")
    ap.add_argument("--bin", default=os.path.join(ROOT, "build/nervesim"), help="nervesim binary")
    ap.add_argument("--values", default=os.path.join(ROOT, "docs/paper-values.csv"))
    ap.add_argument("--work", default=os.path.join(ROOT, "build/calib"), help="run cache")
    ap.add_argument("--out-dir", default=os.path.join(ROOT, "docs/calibration"))
    ap.add_argument("-j", "--jobs", type=int, default=2, help="parallel runs")
    ap.add_argument("--max-evals", type=int, help="override the spec's max_evals")
    ap.add_argument("--start-only", action="store_true",
                    help="evaluate the start point and print its residuals; write nothing")
    a = ap.parse_args()
    if not os.path.isfile(a.spec):
        die(f"no spec at {a.spec}")
    if not os.access(a.bin, os.X_OK):
        die(f"no nervesim binary at {a.bin} (make)")
    spec = read_spec(a.spec)
    for s in spec["scenes"] + spec["check_scenes"]:
        if not os.path.isfile(os.path.join(ROOT, spec["scenes_dir"], s + ".ini")):
            die(f"spec scene {s}: no {spec['scenes_dir']}/{s}.ini")
    rows = select_rows(a.values, spec, spec["scenes"])
    check_rows = select_rows(a.values, spec, spec["check_scenes"])
    runner = Runner(a, spec)
    p = spec["params"]
    x0 = np.array([q.x0 for q in p])
    t0 = time.time()
    v0 = runner.values(x0, rows)
    if np.any(np.isnan(v0)):
        die("the start point gives no value for some rows (a run failed; see above)")
    print(f"calibrate.py: {len(rows)} rows, {len(p)} parameters; start sum r^2 = "
          f"{np.sum(residuals(v0, rows)**2):.4g}")
    if a.start_only:
        for r, v, e in zip(rows, v0, residuals(v0, rows)):
            print(f"  {r['scene']:<20} {r['quantity']:<40} paper {r['paper']:>8} ns {v:10.4g} r {e:+.2f}")
        return
    cache = {}

    def fun(z):
        x = np.array([q.to_x(zi) for q, zi in zip(p, z)])
        k = tuple(np.round(z, 12))
        if k in cache:
            return residuals(cache[k], rows)
        cache[k] = runner.values(x, rows)
        r = residuals(cache[k], rows)
        print(f"  eval {len(cache):3d}: " + " ".join(f"{q.name}={xi:.4g}" for q, xi in zip(p, x)) +
              f"  sum r^2 = {np.sum(r**2):.4g}", flush=True)
        return r

    z0 = np.array([q.to_z(q.x0) for q in p])
    lo, hi = np.array([q.bounds_z()[0] for q in p]), np.array([q.bounds_z()[1] for q in p])
    h = spec["diff_step"]

    def jac(z):  # forward differences of absolute step h in z, backward at an upper bound
        r0 = fun(z)
        J = np.empty((len(r0), len(z)))
        for j in range(len(z)):
            dz = h if z[j] + h <= hi[j] else -h
            zj = z.copy()
            zj[j] += dz
            J[:, j] = (fun(zj) - r0) / dz
        return J

    res = least_squares(fun, z0, jac=jac, bounds=(lo, hi), method="trf", x_scale=1.0,
                        max_nfev=max(1, (a.max_evals or spec["max_evals"]) // (len(p) + 1)))
    x = np.array([q.to_x(zi) for q, zi in zip(p, res.x)])
    v = runner.values(x, rows)
    checks = (runner.values(x0, check_rows), runner.values(x, check_rows)) if check_rows else None
    md, csv_text = report(spec, rows, x0, v0, x, v, res.jac, runner, res.nfev, res.message,
                          time.time() - t0, os.path.abspath(a.spec), check_rows, checks)
    os.makedirs(a.out_dir, exist_ok=True)
    write_atomic(os.path.join(a.out_dir, spec["name"] + ".md"), md)
    write_atomic(os.path.join(a.out_dir, spec["name"] + ".csv"), csv_text)
    print(f"calibrate.py: fitted " + ", ".join(f"{q.name} = {xi:.4g}" for q, xi in zip(p, x)) +
          f"; wrote {a.out_dir}/{spec['name']}.md and .csv")


if __name__ == "__main__":
    main()
