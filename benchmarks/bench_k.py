"""The cost in k: ``mesh_torus(points, k=K)`` for several K on one cloud, in one process.

Each repeat runs every K once, in turn, so a change of machine load hits all of them; the
table gives the median wall seconds, the cycle stage's median, and the ratio to the first K.

    python benchmarks/bench_k.py                        # 2,000 Clifford points, k = 10 and 50
    python benchmarks/bench_k.py --n 1500 --k 10,30,50 --cloud flat6 --repeat 5
"""
from __future__ import annotations

import argparse
import statistics
import time


def _cloud(name, n, seed):
    from torus_core.datasets import clifford_torus, flat_torus

    if name == "clifford":
        return clifford_torus(n, seed=seed)[0]
    if name == "flat6":
        return flat_torus(n, dim=6, seed=seed)[0]
    raise SystemExit(f"unknown cloud {name!r}; choose clifford or flat6")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--k", default="10,50", help="comma-separated k values (default 10,50)")
    ap.add_argument("--cloud", default="clifford", choices=["clifford", "flat6"])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    from torus_core import mesh_torus

    ks = [int(k) for k in args.k.split(",")]
    points = _cloud(args.cloud, args.n, args.seed)
    mesh_torus(points[:300])  # imports and first-call set-up outside the clock
    wall = {k: [] for k in ks}
    cyc = {k: [] for k in ks}
    modes = {}
    for _ in range(args.repeat):
        for k in ks:
            t0 = time.perf_counter()
            mesh = mesh_torus(points, k=k)
            wall[k].append(time.perf_counter() - t0)
            cyc[k].append(mesh.diagnostics["stage_seconds"]["cycles"])
            modes[k] = mesh.diagnostics["cycles"]
    base = statistics.median(wall[ks[0]])
    print(f"{args.cloud}, {args.n:,} points, medians of {args.repeat}, one process")
    print(f"| k | mesh_torus s | cycle stage s | path | / k = {ks[0]} |")
    print("|---:|---:|---:|:---|---:|")
    for k in ks:
        m = statistics.median(wall[k])
        print(f"| {k} | {m:.3g} | {statistics.median(cyc[k]):.3g} | {modes[k]} | {m / base:.2f} |")


if __name__ == "__main__":
    main()
