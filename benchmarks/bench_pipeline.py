"""Per-stage time and peak memory of ``mesh_torus`` (issue 2).

Each size runs in a fresh process (so the peak resident memory is that run's own) on a random
flat torus in R^6 (``flat_torus(n, dim=6)``), with the exact minimum cycle basis (``--cycles``). Prints one table
row per size: per-stage seconds (median over --repeat runs), total, peak RSS in MiB.

    python benchmarks/bench_pipeline.py                 # n = 1000, 3000, 10000
    python benchmarks/bench_pipeline.py 2000 5000 --repeat 3 --kind clifford
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys

from torus_core.pipeline import STAGES


CHILD = r"""
import json, resource, sys, time
import numpy as np
from torus_core import mesh_torus
from torus_core.datasets import clifford_torus, flat_torus, standard_torus
kind, n, k, cycles = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
gen = {"flat6": lambda: flat_torus(n, dim=6, seed=1), "clifford": lambda: clifford_torus(n, seed=1),
       "standard": lambda: standard_torus(n, seed=1)}[kind]
pts, _, cols = gen()
t0 = time.perf_counter()
mesh = mesh_torus(pts, columns=cols, k=None if k == "default" else int(k), cycles=cycles)
total = time.perf_counter() - t0
print(json.dumps({"stages": mesh.diagnostics["stage_seconds"], "total": total,
                  "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "faces": int(len(mesh.faces)), "is_torus": mesh.validate().is_torus}))
"""


def run(kind, n, k, cycles):
    out = subprocess.run([sys.executable, "-c", CHILD, kind, str(n), str(k), cycles], capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sizes", nargs="*", type=int, default=[1000, 3000, 10000])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--kind", default="flat6", choices=["flat6", "clifford", "standard"])
    ap.add_argument("--k", default="default")
    ap.add_argument("--cycles", default="exact", choices=["exact", "fast", "auto"])
    args = ap.parse_args(argv)
    head = f"{'n':>7} " + " ".join(f"{s[:9]:>9}" for s in STAGES) + f" {'total s':>8} {'peak MiB':>9} torus"
    print(f"kind={args.kind} k={args.k} cycles={args.cycles} repeat={args.repeat} (median of runs)")
    print(head)
    for n in args.sizes:
        runs = [run(args.kind, n, args.k, args.cycles) for _ in range(args.repeat)]
        row = [median([r["stages"].get(s, 0.0) for r in runs]) for s in STAGES]
        print(f"{n:>7} " + " ".join(f"{t:>9.2f}" for t in row) +
              f" {median([r['total'] for r in runs]):>8.2f} {max(r['peak_mib'] for r in runs):>9.0f}"
              f" {all(r['is_torus'] for r in runs)}", flush=True)


if __name__ == "__main__":
    main()
