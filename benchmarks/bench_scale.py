"""Scale benchmark of the fast path (issue 7): random flat tori in R^6, 10^4 .. 10^6 points.

For each size, in a fresh process per run (peak RSS is that run's own): end-to-end time of
``mesh_torus(points, cycles="fast")`` (wall, and CPU time of all its threads), per-stage
times, peak memory, folded triangles against the true angles, and the bare building blocks
measured in the same process on the same data: the cKDTree k-NN query alone, one sparse
solve of the kNN graph Laplacian alone (by ``solve_laplacian``: PARDISO if installed, else
multigrid CG from 10^5 unknowns, else SuperLU), and scipy's Delaunay of the tiled parameter
points alone (with the memory settings ``mesh_torus`` holds for a large cloud,
``torus_core._memory``). ``--no-pardiso`` hides PARDISO from both (the default install, without the
``fast`` extra).

    python benchmarks/bench_scale.py                    # 10^4 and 10^5, median of 3
    python benchmarks/bench_scale.py 10000 100000 1000000 --repeat 3
    python benchmarks/bench_scale.py 100000 --no-pardiso
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time
import numpy as np
from scipy.spatial import cKDTree, Delaunay
from torus_core import mesh_torus
from torus_core._memory import LARGE_ARRAY_POINTS, large_array_memory
from torus_core.datasets import flat_torus
from torus_core.graph import knn_graph
from torus_core.one_forms import graph_laplacian, solve_laplacian
from torus_core.parameterization import lattice_frame, parameter_metric
from torus_core.triangulation import MARGIN_SPACINGS
from torus_core.validation import count_parameter_folds
import torus_core.one_forms
n, seed = int(sys.argv[1]), int(sys.argv[2])
if sys.argv[3] == "no-pardiso":
    torus_core.one_forms._PARDISO[:] = [None]
pts, angles, cols = flat_torus(n, dim=6, seed=seed)
t0, c0 = time.perf_counter(), time.process_time()
mesh = mesh_torus(pts, columns=cols, cycles="fast", seed=seed)
total, cpu = time.perf_counter() - t0, time.process_time() - c0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
folds = count_parameter_folds(mesh.faces, angles)
rep = mesh.validate()
# building blocks, same data, with the memory settings mesh_torus holds for a large cloud
# (torus_core._memory), so that a ratio compares the stage with its block, not the settings
with large_array_memory(n >= LARGE_ARRAY_POINTS):
    t = time.perf_counter(); cKDTree(pts).query(pts, k=mesh.diagnostics["k"] + 1, workers=2)
    t_knn = time.perf_counter() - t
    edges, lengths = knn_graph(pts, mesh.diagnostics["k"])
    lap = graph_laplacian(n, edges, 1.0 / lengths)
    rhs = np.random.default_rng(0).normal(size=(n, 2)); rhs -= rhs.mean(axis=0)
    t = time.perf_counter(); solver = solve_laplacian(lap, rhs).solver; t_solve = time.perf_counter() - t
    du = mesh.uv[edges[:, 1]] - mesh.uv[edges[:, 0]]; du -= np.round(du)
    q, lattice, _ = lattice_frame(mesh.uv, parameter_metric(du, lengths))
    m = min(1.0, MARGIN_SPACINGS * np.sqrt(abs(np.linalg.det(lattice)) / n) / (abs(np.linalg.det(lattice)) / np.linalg.norm(lattice, axis=1).max()))
    tiles = [q + [i, j] for i in (-1, 0, 1) for j in (-1, 0, 1)]
    tiled = np.concatenate([s[np.all((s >= -m) & (s < 1 + m), axis=1)] for s in tiles]) @ lattice
    t = time.perf_counter(); Delaunay(tiled); t_delaunay = time.perf_counter() - t
print(json.dumps({"total": total, "cpu": cpu, "stages": mesh.diagnostics["stage_seconds"], "peak_mib": peak,
                  "folds": folds, "is_torus": rep.is_torus, "knn": t_knn, "solve": t_solve,
                  "delaunay": t_delaunay, "n_tiled": int(len(tiled)), "solver": solver}))
"""


STAGES = ("graph", "tangent_planes", "cycles", "one_forms", "parameterization", "triangulation",
          "orientation", "validation")
HEADS = ("graph", "tangent", "cycles", "1-forms", "param", "triang", "orient", "valid")


def median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sizes", nargs="*", type=int, default=[10_000, 100_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-pardiso", action="store_true", help="solve without PARDISO")
    ap.add_argument("--once-from", type=int, default=None, metavar="N",
                    help="one run (not --repeat) for sizes from N points on")
    args = ap.parse_args(argv)
    solver_arg = "no-pardiso" if args.no_pardiso else "default"
    rows = []
    print(f"{'n':>8} {'total s':>8} {'cpu s':>7} {'us/pt':>6} {'peak MiB':>9} {'folds':>5} torus | "
          + " ".join(f"{h:>7}" for h in HEADS) + f" | {'kNN':>5} {'solve':>6} {'Delaun':>6} | "
          f"graph/kNN 1form/solve tri/Delaunay")
    for n in args.sizes:
        runs = []
        repeat = 1 if args.once_from is not None and n >= args.once_from else args.repeat
        for r in range(repeat):
            out = subprocess.run([sys.executable, "-c", CHILD, str(n), str(r + 1), solver_arg],
                                 capture_output=True, text=True)
            if out.returncode:
                print(f"{n:>8} failed: {out.stderr.strip().splitlines()[-1]}", flush=True)
                break
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        if not runs:
            continue
        st = {k: median([r["stages"].get(k, 0.0) for r in runs]) for k in STAGES}
        tot = median([r["total"] for r in runs])
        cpu = median([r["cpu"] for r in runs])
        knn, solve, dela = (median([r[k] for r in runs]) for k in ("knn", "solve", "delaunay"))
        rows.append((n, tot))
        print(f"{n:>8} {tot:>8.2f} {cpu:>7.2f} {1e6 * tot / n:>6.1f} {max(r['peak_mib'] for r in runs):>9.0f} "
              f"{max(r['folds'] for r in runs):>5} {str(all(r['is_torus'] for r in runs)):>5} | "
              + " ".join(f"{st[k]:>7.2f}" for k in STAGES)
              + f" | {knn:>5.2f} {solve:>6.2f} {dela:>6.2f} | {st['graph'] / knn:>9.1f} "
                f"{st['one_forms'] / solve:>10.1f} {st['triangulation'] / dela:>12.1f}  "
                f"[{len(runs)} run(s), {runs[0]['solver']}]", flush=True)
    if len(rows) >= 2:
        (n0, t0), (n1, t1) = rows[0], rows[-1]
        print(f"growth exponent of total time, n = {n0} .. {n1}: "
              f"{math.log(t1 / t0) / math.log(n1 / n0):.2f} (1.00 = time per point flat)")


if __name__ == "__main__":
    main()
