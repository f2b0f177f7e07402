"""The Laplacian solve of the one-form stage: SuperLU's default (COLAMD ordering, partial
pivoting), SuperLU for SPD matrices (minimum degree on A + A^T, diagonal pivots: what
``torus_core.one_forms.solve_laplacian`` uses below PARDISO_MIN_UNKNOWNS) and PARDISO.

Kernel Laplacians of random Clifford tori (k = 10, weights 1 / length); median of 3 solves of
two right-hand sides each, in one process; the residual shows every solver is exact.

    python benchmarks/bench_solvers.py 2000 5000 20000
"""
from __future__ import annotations

import statistics
import sys
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu


def main(sizes):
    from torus_core.datasets import clifford_torus
    from torus_core.graph import knn_graph
    from torus_core.one_forms import spd_lu, graph_laplacian, pardiso_solver

    print("| n | SuperLU default s | SuperLU SPD s | PARDISO s | default / SPD |")
    print("|---:|---:|---:|---:|---:|")
    for n in sizes:
        pts = clifford_torus(n, seed=1)[0]
        edges, lengths = knn_graph(pts, 10)
        a = graph_laplacian(n, edges, 1.0 / lengths)[1:, 1:].tocsc()
        rhs = np.random.default_rng(0).normal(size=(n - 1, 2))
        solvers = {"default": lambda: splu(a).solve(rhs), "spd": lambda: spd_lu(a).solve(rhs)}
        pardiso = pardiso_solver()
        if pardiso is not None:
            solvers["pardiso"] = lambda: pardiso.solve(sp.csr_matrix(a), rhs)
        secs = {}
        for name, solve in solvers.items():
            times = []
            for _ in range(3):
                t0 = time.perf_counter()
                x = solve()
                times.append(time.perf_counter() - t0)
            assert np.abs(a @ x - rhs).max() < 1e-8, name
            secs[name] = statistics.median(times)
        p = f"{secs['pardiso']:.3g}" if "pardiso" in secs else "-"
        print(f"| {n:,} | {secs['default']:.3g} | {secs['spd']:.3g} | {p} | "
              f"{secs['default'] / secs['spd']:.1f} |", flush=True)


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1:]] or [2000, 5000, 20000])
