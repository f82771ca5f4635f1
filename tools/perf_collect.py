#!/usr/bin/python3
"""Collect the CSV rows printed by the perf/bench/bench_* programs and perf/bench/*.sh scripts
into one results table (perf/results/results.csv) and the report perf/RESULTS.md.
Each log holds a header line starting with 'kernel,' followed by data rows; columns are
matched by name, missing ones are left empty; extra columns (bytes_per_item, bound, wall_s,
modules, ...) are not written to the CSV but feed the report.

usage: perf_collect.py LOGDIR results.csv RESULTS.md [--machine perf/results/machine.txt]

RESULTS.md sections: machine (perf/results/machine.txt), kernels, whole scenes (rows named scene_*),
the default coupled scene against the sum of its kernels' roofline times, and the figures
against the goals of issue 6 item 5. When several logs hold the same kernel and thread count
(a partial re-run of one bench next to older logs), the most recently written log's row is
used."""
import argparse
import csv
import datetime
import os
import platform
import re
import sys

COLUMNS = ["kernel", "threads", "items_per_s", "ns_per_item", "roofline_fraction", "verified"]
NOT_MEASURED = "not measured"


def rows_of(path):
    header, out = None, []
    for line in open(path, encoding="utf-8", errors="replace"):
        line = line.strip()
        if line.startswith("kernel,"):
            header = line.split(",")
        elif header and line.count(",") == len(header) - 1 and not line.startswith("#"):
            out.append(dict(zip(header, line.split(","))))
    return out


def read_machine(path):
    m = {}
    if path and os.path.exists(path):
        for line in open(path, encoding="utf-8", errors="replace"):
            if "=" in line and not line.lstrip().startswith("#"):
                k, v = line.split("=", 1)
                m[k.strip()] = v.strip()
    return m


def num(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def ok_of(v):
    return {"1": "yes", "yes": "yes", "0": "no", "no": "no"}.get((v or "").strip(), v or "")


def find(rows, kernel, threads):
    for r in rows:
        if r.get("kernel") == kernel and r.get("threads") == str(threads):
            return r
    return None


def table(f, head, body):
    f.write("| " + " | ".join(head) + " |\n|" + "---|" * len(head) + "\n")
    for b in body:
        f.write("| " + " | ".join(str(x) for x in b) + " |\n")
    f.write("\n")


def machine_section(f, m):
    f.write("## Machine\n\n")
    if not m:
        f.write("perf/results/machine.txt missing (bench_machine did not run): " + NOT_MEASURED
                + ".\n\n")
        return
    f.write(f"CPU: {m.get('cpu', '?')}, {m.get('logical_cpus', '?')} logical CPUs; measured "
            f"{m.get('date', '?')} by bench_machine in this run, load average then "
            f"{m.get('loadavg', '?')} (1, 5, 15 min; other users' work). Pinning and wait policy fixed by "
            f"perf/bench/run.sh: OMP_PROC_BIND={m.get('omp_proc_bind', '')}, "
            f"OMP_PLACES={m.get('omp_places', '')}, OMP_WAIT_POLICY={m.get('omp_wait_policy', '')}."
            "\n\n")
    g = lambda k: m.get(k, NOT_MEASURED)  # noqa: E731
    table(f, ["figure", "1 thread", "2 threads", "how"], [
        ["STREAM triad, best (GB/s)", g("triad_GBs_1t"), g("triad_GBs_2t"),
         f"a = b + s c, 3 x {g('triad_array_MB')} MB, 24 B/element, best of "
         f"{g('triad_repeats')} (the roofline bound)"],
        ["STREAM triad, median (GB/s)", g("triad_median_GBs_1t"), g("triad_median_GBs_2t"),
         "same runs, median (shared machine: the spread is load from other users)"],
        ["triad with write-allocate, best (GB/s)", g("triad_wa_GBs_1t"), g("triad_wa_GBs_2t"),
         "32 B/element: what the bus carries"],
        ["triad cache-resident, best (GB/s)", g("triad_llc_GBs_1t"), g("triad_llc_GBs_2t"),
         "3 x 8 MB: for working sets that stay in cache"],
        ["peak DP, best (GFLOP/s)", g("peak_gflops_1t"), g("peak_gflops_2t"),
         f"{g('fma_chains')} independent FMA chains x {g('fma_lanes')} lanes, 2 flops per FMA"],
        ["peak DP, median (GFLOP/s)", g("peak_median_gflops_1t"), g("peak_median_gflops_2t"),
         "same runs, median"],
    ])


def kernel_section(f, rows):
    f.write("## Kernels\n\nMedians over repeats; items per kernel as the bench states it (patch-, "
            "node-, element-steps; machine_* rows: bytes/s or flop/s). roofline_fraction = "
            "achieved / min(bandwidth bound, flop bound); bench_cable and bench_mech compare "
            "with a triad they measure just before each case (bandwidth only). verified: the "
            "run was checked against the reference kernel.\n\n")
    body = [[r.get(c, "") if c != "verified" else ok_of(r.get(c)) for c in COLUMNS]
            + [r.get("bound", ""), r["source"]]
            for r in rows if not r.get("kernel", "").startswith("scene_")]
    table(f, COLUMNS + ["bound", "source"], body)


def scene_section(f, rows):
    f.write("## Whole scenes\n\n")
    sc = [r for r in rows if r.get("kernel", "").startswith("scene_")]
    if not sc:
        f.write(NOT_MEASURED + " (perf/bench/bench_scenes.sh wrote no rows).\n\n")
        return
    f.write("`nervesim run --profile`, wall time of the process, median of the runs (the "
            "machine is shared: see the log for the spread); module seconds from the median "
            "run's --profile table; max RSS = getrusage high-water mark. default_electric is "
            "the default bundle without mechanics; default_coupled is scenes/bundle_coupled_rest.ini (both "
            "couplings, 31 x 31 x 80 grid); study_s30_ac1 a plastic study scene that fires "
            "repetitively; 140 ms each.\n\n")
    body = []
    for r in sc:
        w, ps = num(r.get("wall_s")), num(r.get("patch_steps"))
        mods = dict(kv.split("=", 1) for kv in (r.get("modules") or "").split(";") if "=" in kv)
        msum = sum(num(v) or 0 for v in mods.values())
        modtxt = ", ".join(f"{k} {float(v):.2f}" for k, v in mods.items() if (num(v) or 0) >= 0.005)
        if w:
            modtxt += f", other {max(w - msum, 0):.2f}"
        body.append([r["kernel"].replace("scene_", ""), r.get("threads", ""), r.get("wall_s", ""),
                     f"{num(r.get('items_per_s')):.3g}" if num(r.get("items_per_s")) else "",
                     r.get("steps", ""), r.get("ns_per_item", ""),
                     f"{ps / w / 1e6:.1f}" if ps and w else "", r.get("max_rss_MiB", ""),
                     modtxt, ok_of(r.get("verified"))])
    table(f, ["scene", "threads", "wall s", "sim ms / wall s", "steps", "wall ns / step",
              "M patch-steps/s (whole run)", "max RSS MiB", "seconds per module", "verified"],
          body)


# Bytes and flops per item for logs written before the benches printed them (bytes_per_item,
# flops_per_item columns): the figures their sources state (perf/bench/bench_mech.c BYTES_SWEEP
# and FLOPS_*, perf/bench/bench_cable.c's header). A row's own columns take precedence.
STATED = {"mech_sweep_elastic": (329, 795), "mech_sweep_plastic": (329, 855),
          "mech_hex8_elastic": (152, 720), "mech_hex8_plastic": (152, 780),
          "cable_implicit_4x80": (80, None), "cable_cn_4x80": (80, None)}
# The coupling has no bench; counted from kernels/couple.c and src/sim.c advance(): every step
# gathers each patch's potential (fibre and slice index 4 + 4 B, v 8 B, write v_patch 8 B) and
# compares it with the piezo reference (v_patch, vref 16 B): 40 B and ~2 flops per
# patch-step; a piezo re-solve zeroes the cut cells' eigenstrain (4 + 48 B), accumulates
# it (cell, nx, ny, area, weight, V, Vrest, cell volume 60 B, 3 components read + written 48 B)
# and copies vref (16 B): 176 B and ~20 flops per patch and re-solve.
COUPLING_CHECK = (40, 2)
COUPLING_PIEZO = (176, 20)
# The default scene's kernels (scenes/bundle_coupled_rest.ini: unmyelinated, AC = 0, Rush-Larsen fast
# kernel; backward-Euler cable on 4 x 80 nodes; load type none, so every solve is a piezo
# re-solve, elastic about the state (coupling.piezo_plastic = false): no plastic evaluation).
DEFAULT_SCENE = "scene_default_coupled"
DEFAULT_KERNELS = {"mechanics": "mech_sweep_elastic", "membrane": "rl_fast_hh",
                   "cable": "cable_implicit_4x80"}


def per_item(rows, m, kernel, threads, stated=None):
    """Roofline seconds per item of a kernel at a thread count: max(bytes / triad best,
    flops / peak best) from perf/results/machine.txt; returns (seconds, bytes, flops, bound)
    or None."""
    r = find(rows, kernel, threads)
    b, fl = num(r.get("bytes_per_item")) if r else None, num(r.get("flops_per_item")) if r else None
    sb, sf = stated or STATED.get(kernel, (None, None))
    b, fl = b if b is not None else sb, fl if fl is not None else sf
    bw, pk = num(m.get(f"triad_GBs_{threads}t")), num(m.get(f"peak_gflops_{threads}t"))
    if b is None or not bw:
        return None
    tb, tf = b / (bw * 1e9), (fl / (pk * 1e9) if fl and pk else 0.0)
    return (max(tb, tf), b, fl, "bandwidth" if tb >= tf else "flops")


def default_scene_rooflines(rows, m):
    """Per thread count with a default-scene row that has the item counts: the modules'
    items, roofline and measured seconds. Returns {threads: dict}."""
    out = {}
    for r in rows:
        if r.get("kernel") != DEFAULT_SCENE or not num(r.get("force_evals")):
            continue
        th = int(r["threads"])
        mods = {k: num(v) or 0.0 for k, v in (kv.split("=", 1) for kv in
                                               (r.get("modules") or "").split(";") if "=" in kv)}
        steps, patches = num(r.get("steps")), num(r.get("patches"))
        items = {"mechanics": num(r.get("force_evals")) * num(r.get("cells")),
                 "membrane": num(r.get("patch_steps")), "cable": num(r.get("cable_updates")),
                 "coupling check": steps * patches,
                 "coupling piezo": num(r.get("piezo_solves")) * patches}
        lines, ok = [], True
        for mod, n in items.items():
            if mod.startswith("coupling"):
                k = "(no bench: counted, see tools/perf_collect.py)"
                pi = per_item(rows, m, None, th, COUPLING_CHECK if mod.endswith("check")
                              else COUPLING_PIEZO)
            else:
                k = DEFAULT_KERNELS[mod]
                pi = per_item(rows, m, k, th)
            ok &= pi is not None and n is not None
            lines.append((mod, k, n, pi))
        if not ok:
            continue
        wall, cpu = num(r.get("wall_s")), num(r.get("cpu_s"))
        out[th] = {"lines": lines, "mods": mods, "wall": wall, "cpu": cpu,
                   "roof": sum(n * pi[0] for _, _, n, pi in lines),
                   "kernel_s": sum(mods.get(k, 0.0) for k in ("mechanics", "membrane", "cable",
                                                               "coupling")),
                   "mod_sum": sum(mods.values())}
    return out


def default_scene_section(f, rows, m):
    f.write("## Default coupled scene against its kernels' rooflines (issue 6 item 5)\n\n")
    rl = default_scene_rooflines(rows, m)
    if not rl:
        f.write(NOT_MEASURED + " (needs a scene_default_coupled row with the item counts from "
                "perf/bench/bench_scenes.sh, and perf/results/machine.txt).\n\n")
        return
    f.write("Items each kernel processed in the median run of scenes/bundle_coupled_rest.ini (its describe "
            "lines and run line: force evaluations x cells, patch-steps, cable node-steps, "
            "patch checks per step and patch updates per piezo re-solve), times the kernel's "
            "roofline time per item: max(bytes / STREAM triad best, flops / FMA peak best) at "
            "the same thread count, perf/results/machine.txt; bytes and flops as the bench states "
            "them (the coupling's are counted in tools/perf_collect.py). Mechanics is charged as one "
            "bench_mech sweep (force kernel + one node-update pass) per force evaluation: every "
            "evaluation here is elastic (no load; the piezo re-solves are elastic about the "
            "state); the CG solver's own vector passes (preconditioner, coarse restriction and "
            "prolongation, dot products, updates) move more than one update pass, so this "
            "bound is optimistic for CG. The membrane kernel also writes G (linearised current "
            "coupling): +8 B per patch-step not counted. Other modules (setup, probes, output, "
            "geometry, untimed) have no kernel roofline: measured only. bench ns/item: what "
            "the kernel's own bench measured; scene ns/item: the module's time in the scene "
            "over its items.\n\n")
    body = []
    for th, d in sorted(rl.items()):
        roofs = {mod: n * pi[0] for mod, _, n, pi in d["lines"]}
        for mod, k, n, pi in d["lines"]:
            bf = f"{pi[1]:.0f} B" + (f", {pi[2]:.0f} flop" if pi[2] else "")
            if mod == "coupling piezo":  # the coupling timer covers both passes: ratio above
                meas, ratio = "(in the row above)", ""
            else:
                ms = d["mods"].get(mod.split()[0])
                rf = roofs[mod] + (roofs["coupling piezo"] if mod == "coupling check" else 0.0)
                meas = f"{ms:.3g}" if ms is not None else NOT_MEASURED
                ratio = f"{ms / rf:.1f}x" if ms else ""
                if mod == "coupling check" and ms:
                    ratio += " (check + piezo)"
            br = find(rows, k, th)
            ms_item = d["mods"].get(mod) if mod in DEFAULT_KERNELS else None
            body.append([th, mod, k, f"{n:.4g}", bf, pi[3], f"{pi[0] * 1e9:.3g}",
                         br.get("ns_per_item", "") if br else "",
                         f"{ms_item / n * 1e9:.3g}" if ms_item else "",
                         f"{roofs[mod]:.3g}", meas, ratio])
        rest = d["wall"] - d["kernel_s"]
        body.append([th, "sum of the kernels", "", "", "", "", "", "", "", f"{d['roof']:.3g}",
                     f"{d['kernel_s']:.3g}", f"{d['kernel_s'] / d['roof']:.1f}x"])
        body.append([th, "other modules", ", ".join(f"{k} {v:.2f}" for k, v in d["mods"].items()
                                                    if k not in ("mechanics", "membrane", "cable",
                                                                 "coupling") and v >= 0.005)
                     + f", untimed {max(d['wall'] - d['mod_sum'], 0):.2f}", "", "", "", "", "",
                     "", "", f"{rest:.3g}", ""])
        body.append([th, "whole run (wall)", f"CPU {d['cpu']:.3g} s (user + sys)" if d["cpu"]
                     else "", "", "", "", "", "", "", f"{d['roof']:.3g}", f"{d['wall']:.3g}",
                     f"{d['wall'] / d['roof']:.1f}x"])
    for th, d in sorted(rl.items()):
        if d["cpu"] and d["cpu"] < 0.9 * th * d["wall"]:
            f.write(f"{th} thread(s): the run's CPU time was {100 * d['cpu'] / d['wall']:.0f} % "
                    "of its wall time: it shared its core(s) with other work, and the module "
                    "timers (wall clock) include that wait; CPU time / roofline = "
                    f"{d['cpu'] / d['roof']:.1f}x.\n\n")
    table(f, ["threads", "module", "kernel (bench row)", "items", "per item", "bound",
              "roofline ns/item", "bench ns/item", "scene ns/item", "roofline s", "measured s",
              "measured / roofline"], body)


def goals_section(f, rows, m=None):
    f.write("## Figures against the goals (issue 6 item 5)\n\n")
    body = []

    def rate(r):
        return num(r.get("items_per_s")) if r else None

    # membrane: >= 200 M patch-steps/s at 2 threads (production: the fast RL kernel)
    for k in ("rl_fast_hh", "rl_fast_cls"):
        r = find(rows, k, 2)
        v = rate(r)
        bound = (f"{r.get('bound', '?')} ({r.get('bytes_per_item', '?')} B, "
                 f"{r.get('flops_per_item', '?')} flop per patch-step; roofline fraction "
                 f"{r.get('roofline_fraction', '?')})") if r else ""
        body.append([f"membrane {k}, 2 threads", ">= 200 M patch-steps/s",
                     f"{v / 1e6:.1f} M/s" if v else NOT_MEASURED,
                     ("met" if v >= 200e6 else "not met") if v else NOT_MEASURED, bound])
    # cable: >= 40 % of triad (DRAM-sized case; the explicit update and an RKL2 stage)
    for k, b in (("cable_fe_4x2e6", 40), ("cable_rkl2_stage_4x2e6", 64)):
        r = find(rows, k, 2)
        fr = num(r.get("roofline_fraction")) if r else None
        body.append([f"cable {k}, 2 threads", ">= 40 % of triad",
                     f"{100 * fr:.0f} % of triad" if fr is not None else NOT_MEASURED,
                     ("met" if fr >= 0.4 else "not met") if fr is not None else NOT_MEASURED,
                     f"bandwidth ({b} B per node-step, vs the triad measured just before)" if r
                     else ""])
    # mechanics: element-steps = one relaxation sweep (hex8 forces + stress update + update)
    for kind, goal in (("elastic", 20e6), ("plastic", 10e6)):
        r = find(rows, f"mech_sweep_{kind}", 2)
        v = rate(r)
        body.append([f"mechanics {kind} sweep, 2 threads", f">= {goal / 1e6:.0f} M element-steps/s",
                     f"{v / 1e6:.1f} M/s" if v else NOT_MEASURED,
                     ("met" if v >= goal else "not met") if v else NOT_MEASURED,
                     f"bandwidth (bench_mech bytes; roofline fraction {r.get('roofline_fraction')})"
                     if r else ""])
    for kind in ("elastic", "plastic"):
        r1, r2 = find(rows, f"mech_sweep_{kind}", 1), find(rows, f"mech_sweep_{kind}", 2)
        s = rate(r2) / rate(r1) if rate(r1) and rate(r2) else None
        body.append([f"mechanics {kind} 2-thread speed-up", ">= 1.8x",
                     f"{s:.2f}x" if s else NOT_MEASURED,
                     ("met" if s >= 1.8 else "not met") if s else NOT_MEASURED,
                     "2 threads / 1 thread, mech_sweep rows" if s else ""])
    rl = default_scene_rooflines(rows, m or {})
    if rl:
        th = 1 if 1 in rl else min(rl)
        d = rl[th]
        ratio = d["wall"] / d["roof"]
        top = max(d["lines"], key=lambda x: x[2] * x[3][0])
        cpu = d["cpu"]
        body.append([f"default coupled scene, {th} thread{'s' if th > 1 else ''}",
                     "within 2x of its kernels' roofline times",
                     f"wall {d['wall']:.1f} s = {ratio:.1f}x the kernels' {d['roof']:.2f} s"
                     + (f", CPU {cpu:.1f} s = {cpu / d['roof']:.1f}x" if cpu else "") +
                     f" (module timers of the kernels {d['kernel_s']:.1f} s = "
                     f"{d['kernel_s'] / d['roof']:.1f}x)",
                     "met" if ratio <= 2 or (cpu and cpu <= 2 * d["roof"]) else "not met",
                     f"sum of rooflines; {top[0]} dominates ({top[3][3]}: {top[2]:.3g} items x "
                     f"{top[3][1]:.0f} B at the triad = {top[2] * top[3][0]:.2f} s)"])
    else:
        body.append(["default coupled scene", "within 2x of its kernels' roofline times",
                     NOT_MEASURED, NOT_MEASURED, "needs the item counts of a default-scene run "
                     "(perf/bench/bench_scenes.sh) and perf/results/machine.txt"])
    f.write("Rates are medians of the latest `make bench` on a shared 2-core machine; the bound "
            "is the roofline limit that applies (bandwidth or flops).\n\n")
    table(f, ["goal", "target", "measured", "status", "bound"], body)


# The accuracy studies next to the speed figures (issue 6 items 3, 4, 6): each is regenerated by
# its own tool (hours of runs, not part of make bench); here they are listed with their plots.
STUDIES = [
    ("work-precision.md", "electrical knobs: membrane step, gate scheme, cable method, current "
     "coupling, RKL2 stages, fast kernels (three scenes)", "make workprecision"),
    ("wp-myelinated.md", "cable method on myelinated fibres, every slice", "make workprecision"),
    ("adaptive-step.md", "adaptive membrane step against the fixed step (thin axon, bundle)",
     "tools/wp_adapt.py --plot perf/results/wp_adapt.png"),
    ("wp-coupling.md", "coupled scenes: grid spacing, Poisson's ratio, tol_force, piezo_tol, "
     "membrane step, mass scaling", "make wp-coupling"),
    ("wp-tolforce.md", "mechanics.tol_force on compression and elastic scenes",
     "tools/wp_tolforce.py"),
    ("fas.md", "FAS multigrid: cycles against grid size", "tests/test_mech_mg.c"),
    ("piezo-resolve.md", "cost of the piezo re-solves", "see the file"),
    ("hard-cases.md", "numerical stability on hard cases", "see the file"),
    ("patch-groups.md", "patch groups: each distinct membrane integrated once, bit-identical; "
     "the thin axon against NEURON", "perf/neuron_thin_axon.py"),
]


STUDY_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs",
                         "studies")


# Side-by-side measurements made by hand (old against new binary in one run, against NEURON:
# issue 15), kept in their own file so that a `make bench` keeps them.
SIDE_BY_SIDE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "perf",
                            "results", "side_by_side.md")


def side_by_side_section(f):
    if os.path.exists(SIDE_BY_SIDE):
        with open(SIDE_BY_SIDE) as g:
            f.write(g.read().rstrip() + "\n\n")


def studies_section(f, md_dir):
    """The studies (and defaults.md) are read from STUDY_DIR; they and the plots they show
    (linked relative to each study) are linked relative to the page."""
    link = lambda p: os.path.relpath(p, md_dir)  # noqa: E731
    f.write("## Accuracy studies and chosen defaults (issue 6 items 3, 4, 6)\n\n")
    dfl = os.path.join(STUDY_DIR, "defaults.md")
    if os.path.exists(dfl):
        with open(dfl) as g:
            f.write(g.read().rstrip() + "\n\n")
    table(f, ["study", "what", "regenerated by"],
          [[f"[{n}]({link(os.path.join(STUDY_DIR, n))})", what, f"`{how}`"]
           for n, what, how in STUDIES if os.path.exists(os.path.join(STUDY_DIR, n))])
    f.write("\n")
    for n, what, _ in STUDIES:
        path = os.path.join(STUDY_DIR, n)
        if not os.path.exists(path):
            continue
        with open(path) as g:
            pngs = set(re.findall(r"\(([\w./-]+\.png)\)", g.read()))
        pngs = sorted((os.path.normpath(os.path.join(STUDY_DIR, p)) for p in pngs),
                      key=os.path.basename)
        pngs = [p for p in pngs if os.path.exists(p)]
        if pngs:
            f.write(f"{n} ({what}):\n\n" + "\n".join(
                f"![{os.path.basename(p)}]({link(p)})" for p in pngs) + "\n\n")


def main():
    ap = argparse.ArgumentParser(description="Collect the bench logs (make bench) into "
                                 "perf/results/results.csv and perf/RESULTS.md.")
    ap.add_argument("logs", help="directory of the bench logs (BUILD/perf-logs)")
    ap.add_argument("csv_out", help="the results table to write (perf/results/results.csv)")
    ap.add_argument("md_out", help="the report to write (perf/RESULTS.md)")
    ap.add_argument("--machine", help="machine figures (perf/results/machine.txt)")
    a = ap.parse_args()
    logs, csv_out, md_out, machine = a.logs, a.csv_out, a.md_out, a.machine
    if not os.path.isdir(logs):
        sys.exit(f"perf_collect: {logs}: no such directory (run make bench); nothing written")
    # A kernel and thread count measured by several logs (a partial re-run next to a full
    # make bench's logs) keeps the row of the most recently written log.
    rows, newest = [], {}
    names = sorted(os.listdir(logs))
    mtime = {n: os.path.getmtime(os.path.join(logs, n)) for n in names}
    for name in names:
        for r in rows_of(os.path.join(logs, name)):
            r["source"], r["_log"] = name.replace(".log", ""), name
            key = (r.get("kernel"), r.get("threads"))
            if key not in newest or mtime[name] >= mtime[newest[key]]:
                newest[key] = name
            rows.append(r)
    dropped = [r for r in rows if newest[(r.get("kernel"), r.get("threads"))] != r["_log"]]
    for r in dropped:
        print(f"{r['kernel']} {r['threads']} thread(s): the row of {r['source']} is replaced by "
              f"the later {newest[(r['kernel'], r['threads'])]}")
    rows = [r for r in rows if not any(r is x for x in dropped)]
    if not rows:
        sys.exit(f"perf_collect: no bench rows in {logs}; nothing written")
    with open(csv_out + ".tmp", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS + ["source"])
        for r in rows:
            w.writerow([r.get(c, "") for c in COLUMNS] + [r["source"]])
    os.replace(csv_out + ".tmp", csv_out)
    m = read_machine(machine)
    with open(md_out + ".tmp", "w") as f:
        f.write("# nervesim benchmarks\n\n")
        f.write(f"Regenerated by `make bench` on {datetime.date.today()} ({platform.machine()}, "
                f"{os.cpu_count()} logical CPUs). Medians over repeats; full logs in the build's "
                "perf-logs directory.\n\n")
        if dropped:
            f.write("Partial re-runs: " + "; ".join(
                f"{r['kernel']} on {r['threads']} thread(s) from "
                f"{newest[(r['kernel'], r['threads'])].replace('.log', '')} (replacing "
                f"{r['source']}'s row)" for r in dropped) + ". The other rows are from the "
                "full run.\n\n")
        machine_section(f, m)
        kernel_section(f, rows)
        scene_section(f, rows)
        default_scene_section(f, rows, m)
        goals_section(f, rows, m)
        side_by_side_section(f)
        studies_section(f, os.path.dirname(os.path.abspath(md_out)))
    os.replace(md_out + ".tmp", md_out)
    print(f"wrote {csv_out} and {md_out} ({len(rows)} rows)")


if __name__ == "__main__":
    main()
