#!/usr/bin/env python3
"""Collect the CSV rows printed by the perf/bench_* programs and perf/*.sh scripts into one
results table (perf/results.csv) and the report perf/RESULTS.md.
Each log holds a header line starting with 'kernel,' followed by data rows; columns are
matched by name, missing ones are left empty; extra columns (bytes_per_item, bound, wall_s,
modules, ...) are not written to the CSV but feed the report.

usage: perf_collect.py LOGDIR results.csv RESULTS.md [--machine perf/machine.txt]

RESULTS.md sections: machine (perf/machine.txt), kernels, whole scenes (rows named scene_*),
and the figures against the goals of issue 6 item 5."""
import csv
import datetime
import os
import platform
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
        f.write("perf/machine.txt missing (bench_machine did not run): " + NOT_MEASURED + ".\n\n")
        return
    f.write(f"CPU: {m.get('cpu', '?')}, {m.get('logical_cpus', '?')} logical CPUs; measured "
            f"{m.get('date', '?')} by bench_machine in this run, load average then "
            f"{m.get('loadavg', '?')} (1, 5, 15 min; other users' work). Pinning and wait policy fixed by "
            f"perf/run.sh: OMP_PROC_BIND={m.get('omp_proc_bind', '')}, "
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
        f.write(NOT_MEASURED + " (perf/bench_scenes.sh wrote no rows).\n\n")
        return
    f.write("`nervesim run --profile`, wall time of the process, median of the runs (the "
            "machine is shared: see the log for the spread); module seconds from the median "
            "run's --profile table; max RSS = getrusage high-water mark. default_electric is "
            "the default bundle without mechanics; default_coupled is scenes/default.ini (both "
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


def goals_section(f, rows):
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
    body.append(["default coupled scene", "within 2x of its kernels' roofline times",
                 NOT_MEASURED, NOT_MEASURED, "needs the mechanics in the scene"])
    f.write("Rates are medians of the latest `make bench` on a shared 2-core machine; the bound "
            "is the roofline limit that applies (bandwidth or flops).\n\n")
    table(f, ["goal", "target", "measured", "status", "bound"], body)


def main():
    args = sys.argv[1:]
    machine = None
    if "--machine" in args:
        i = args.index("--machine")
        machine = args[i + 1]
        del args[i:i + 2]
    logs, csv_out, md_out = args[:3]
    rows = []
    for name in sorted(os.listdir(logs)):
        for r in rows_of(os.path.join(logs, name)):
            r["source"] = name.replace(".log", "")
            rows.append(r)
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
        machine_section(f, m)
        kernel_section(f, rows)
        scene_section(f, rows)
        goals_section(f, rows)
    os.replace(md_out + ".tmp", md_out)
    print(f"wrote {csv_out} and {md_out} ({len(rows)} rows)")


if __name__ == "__main__":
    main()
