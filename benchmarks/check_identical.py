"""Check that a refactor left ``mesh_torus`` bit-for-bit unchanged (faces and (u, v)).

Run it once with the old code on ``PYTHONPATH`` (``save``), once with the new (``save`` to a
second file), then ``compare`` the two files; it exits 1 when any array differs.

    git archive <old-commit> | tar -x -C old/
    PYTHONPATH=old python benchmarks/check_identical.py save before.npz
    PYTHONPATH=.   python benchmarks/check_identical.py save after.npz
    python benchmarks/check_identical.py compare before.npz after.npz

Clouds: 10^3 points (three kinds, both triangulations, one with fold repair, one that fails), 10^4 points (exact and fast cycle
stage) and 10^5 points (fast path); ``--quick`` leaves out the 10^5 cloud.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

SCALES_1E4 = [1.0, 1.0, 1.0, 1e4, 1e4, 1e4]


def cases(quick):
    """(name, points generator, mesh_torus keyword arguments)."""
    from torus_core.datasets import clifford_torus, flat_torus, standard_torus

    out = [
        ("clifford_1e3", lambda: clifford_torus(1000, seed=1), {}),
        ("standard_1e3", lambda: standard_torus(1000, sampling="angle", seed=1), {}),
        ("flat6_1e3", lambda: flat_torus(1000, dim=6, scale=SCALES_1E4, seed=1),
         {"scale": "standardize"}),
        ("clifford_1e3_patch", lambda: clifford_torus(1000, seed=2), {"triangulation": "patch"}),
        # a cloud on which the fold repair moves 8 vertices, and one that fails
        ("noisy_standard_1e3", lambda: standard_torus(1000, noise=0.002, seed=5), {}),
        ("failing_clifford_1e3", lambda: clifford_torus(1000, noise=0.005, seed=0), {}),
        ("flat6_1e4_exact", lambda: flat_torus(10_000, dim=6, seed=1), {"cycles": "exact"}),
        ("clifford_1e4_fast", lambda: clifford_torus(10_000, seed=1), {"cycles": "fast"}),
    ]
    if not quick:
        out.append(("flat6_1e5_fast", lambda: flat_torus(100_000, dim=6, seed=1), {}))
    return out


def save(path, quick):
    from torus_core import TorusMeshError, mesh_torus

    arrays = {}
    for name, gen, kw in cases(quick):
        pts, _, cols = gen()
        t0 = time.perf_counter()
        try:
            mesh = mesh_torus(pts, columns=cols, **kw)
        except TorusMeshError as e:  # the refactor must fail the same way
            print(f"{name}: {type(e).__name__}", flush=True)
            arrays[name + ".error"] = np.array(f"{type(e).__name__}: {e}")
            continue
        d = mesh.diagnostics
        print(f"{name}: {time.perf_counter() - t0:.1f} s, F={len(mesh.faces)}, fold repair moved "
              f"{d.get('fold_repair_vertices_moved')}", flush=True)
        arrays[name + ".faces"] = mesh.faces
        arrays[name + ".uv"] = mesh.uv
        arrays[name + ".toroidal"] = np.asarray(mesh.toroidal_cycle)
        arrays[name + ".poloidal"] = np.asarray(mesh.poloidal_cycle)
    np.savez(path, **arrays)


def compare(a_path, b_path):
    a, b = np.load(a_path), np.load(b_path)
    bad = 0
    for key in sorted(set(a.files) | set(b.files)):
        if key not in a.files or key not in b.files:
            print(f"{key}: only in one file")
            bad += 1
            continue
        same = a[key].shape == b[key].shape and a[key].dtype == b[key].dtype and np.array_equal(
            a[key], b[key])
        print(f"{key}: {'identical' if same else 'DIFFERENT'} {a[key].shape} {a[key].dtype}")
        bad += not same
    print("all identical" if not bad else f"{bad} array(s) differ")
    return 1 if bad else 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("save")
    s.add_argument("out")
    s.add_argument("--quick", action="store_true")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    args = ap.parse_args(argv)
    if args.cmd == "save":
        save(args.out, args.quick)
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
