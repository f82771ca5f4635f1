#!/usr/bin/python3
"""The file-level call graph of each module is acyclic.

Reads the objects of one module (default: each of BUILD/src/mech/*.o and BUILD/src/electric/*.o
in turn) with nm: an object that has an
undefined symbol (U) which another object of the set defines (T, D, R or B: functions and
data such as the solver tables) depends on it. A cycle in that graph (two files calling each
other, directly or around a loop) fails the check and is printed file by file.
usage: tools/check_module_calls.py [BUILD_DIR | OBJECT...]   (exit 1 on a cycle, 2 on bad input)
"""
import glob
import os
import subprocess
import sys


def symbols(obj):
    out = subprocess.run(["nm", obj], check=True, capture_output=True, text=True).stdout
    defined, undefined = set(), set()
    for line in out.splitlines():
        f = line.split()
        if len(f) == 2 and f[0] == "U":
            undefined.add(f[1])
        elif len(f) == 3 and f[1] in "TDRB":
            defined.add(f[2])
    return defined, undefined


def find_cycle(graph):
    """A cycle as a list of nodes (first == last), or None. Iterative DFS, sorted order."""
    state = {n: 0 for n in graph}  # 0 new, 1 on the stack, 2 done
    for root in sorted(graph):
        if state[root]:
            continue
        stack, path = [(root, iter(sorted(graph[root])))], [root]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state[nxt] == 1:
                return path[path.index(nxt):] + [nxt]
            elif state[nxt] == 0:
                state[nxt] = 1
                stack.append((nxt, iter(sorted(graph[nxt]))))
                path.append(nxt)
    return None


MODULES = ("mech", "electric")


def main(argv):
    args = argv[1:] or ["build"]
    if any(a in ("-h", "--help") for a in args):
        print(__doc__.strip())
        return 0
    missing = [a for a in args if not os.path.exists(a)]
    if missing:
        print("module calls: no such file or directory: " + " ".join(missing))
        return 2
    if len(args) == 1 and os.path.isdir(args[0]):
        rc = 0
        for m in MODULES:
            objs = sorted(glob.glob(os.path.join(args[0], "src", m, "*.o")))
            rc = max(rc, check(m, objs))
        return rc
    return check("objects", args)


def check(label, objs):
    if not objs:
        print(f"{label} calls: no objects (build first)")
        return 2
    syms = {os.path.basename(o)[:-2]: symbols(o) for o in objs}
    owner = {}
    for name, (defined, _) in syms.items():
        for s in defined:
            owner[s] = name
    graph = {name: set() for name in syms}
    for name, (_, undefined) in syms.items():
        for s in undefined:
            if s in owner and owner[s] != name:
                graph[name].add(owner[s])
    cyc = find_cycle(graph)
    if cyc:
        print(f"{label} calls: cycle: " + " -> ".join(cyc))
        for a, b in zip(cyc, cyc[1:]):
            via = sorted(s for s in syms[a][1] if owner.get(s) == b)
            print(f"  {a} calls {b}: {', '.join(via)}")
        return 1
    # a topological order, lowest layer first, for the record
    order, done = [], set()
    def visit(n):
        if n in done:
            return
        done.add(n)
        for m in sorted(graph[n]):
            visit(m)
        order.append(n)
    for n in sorted(graph):
        visit(n)
    edges = sum(len(v) for v in graph.values())
    print(f"{label} calls: ok, acyclic ({len(objs)} objects, {edges} file-level calls)")
    print("  layers, lowest first: " + " ".join(order))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
