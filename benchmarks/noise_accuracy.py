"""How accurately are noisy points placed along the surface? (issue 11, the noise cells)

The robustness grid's noise cells: a standard torus (R = 2, r = 1, 2,000 points) plus
Gaussian noise of sigma x the median nearest-neighbour spacing; the truth of a noisy point is
its closest point on the torus. A triangle folds against those angles when two points closer
along the surface than our *tangential* error swap order, so this script measures that error
(in spacings) for the denoised positions (``torus_core.denoise.denoised_points``), on which
the pipeline computes everything (on noisy clouds the harmonic (u, v) orders close pairs as
their denoised positions do; its own residual against the truth, 0.013 spacings median, is
the same on clean clouds and folds nothing):

* ``normal error``: per point more than 0.15 spacings off the surface, the tangential error
  of its denoised position (closest-point angles of the foot against the noisy point's, as
  surface lengths) over that offset: the error of the normal it was projected along;
* ``pairs``: over the pairs closer than 0.25 spacings in the true angles, the error of their
  difference |e_i - e_j| and how many have it above 0.5 / 1 times their distance (their
  order is then at risk), with the worst ratio per seed;
* ``folds``: triangles of ``mesh_torus(points)`` folded against the true angles, or the
  refusal.

``--quadrics-only`` measures the quadric fits alone (``denoised_points(..., wide=0)``, the
code before the wide fits) for the denoised positions and the mesh.

Usage: ``python benchmarks/noise_accuracy.py --sigma 0.3 --seeds 0-19 [--quadrics-only]
[--no-mesh]``.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

R_MAJOR, R_MINOR = 2.0, 1.0
#: pairs closer than this many spacings along the surface are "close"
CLOSE_PAIR = 0.25
#: points closer than this many spacings to the surface have no measurable normal error
MIN_OFFSET = 0.15


def closest_angles(p):
    """(N, 2) closest-point angles (phi, theta) on the standard torus of points p (N, 3)."""
    return np.column_stack([np.arctan2(p[:, 1], p[:, 0]),
                            np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]) - R_MAJOR)])


def surface_offsets(angles, a, b):
    """(P, 2) surface-length offsets of angles[b] from angles[a] (a local isometry)."""
    d = angles[b] - angles[a]
    d = d - 2 * np.pi * np.round(d / (2 * np.pi))
    return np.column_stack([(R_MAJOR + R_MINOR * np.cos(angles[a, 1])) * d[:, 0],
                            R_MINOR * d[:, 1]])


def measure(points, angles, denoised, spacing):
    """Per seed: (normal errors (M,), pair errors (P,), pair error / distance (P,))."""
    idx = np.arange(len(points))
    # the tangential error of each denoised point, in spacings
    e = surface_offsets(np.r_[angles, closest_angles(denoised)], idx, idx + len(idx)) / spacing
    ring = np.hypot(np.hypot(points[:, 0], points[:, 1]) - R_MAJOR, points[:, 2])
    offset = np.abs(ring - R_MINOR) / spacing
    far = offset > MIN_OFFSET
    normal = np.linalg.norm(e[far], axis=1) / offset[far]
    flat = np.column_stack([R_MAJOR * angles[:, 0], R_MINOR * angles[:, 1]])
    pairs = cKDTree(flat).query_pairs(1.5 * CLOSE_PAIR * spacing, output_type="ndarray")
    dist = np.linalg.norm(surface_offsets(angles, pairs[:, 0], pairs[:, 1]), axis=1) / spacing
    close = dist < CLOSE_PAIR
    pairs, dist = pairs[close], dist[close]
    err = np.linalg.norm(e[pairs[:, 1]] - e[pairs[:, 0]], axis=1)
    return normal, err, err / dist


def _parse_seeds(text):
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sigma", type=float, default=0.3)
    ap.add_argument("--seeds", default="0-5", help="e.g. 0-19 or 2,11")
    ap.add_argument("--quadrics-only", action="store_true",
                    help="the quadric fits alone (the code before the wide fits)")
    ap.add_argument("--no-mesh", action="store_true", help="only the denoised positions")
    args = ap.parse_args(argv)

    import torus_core
    from torus_core import denoise
    from torus_core.datasets.robustness import make_cloud, robustness_grid
    from torus_core.errors import TorusMeshError
    from torus_core.validation import count_parameter_folds

    if args.quadrics_only:  # the pipeline and validate() call it through the module
        full = denoise.denoised_points
        denoise.denoised_points = lambda p, **kw: full(p, **dict(kw, wide=0))
    cell = next(c for c in robustness_grid("full")
                if c.family == "noise" and abs(c.p["sigma"] - args.sigma) < 1e-9)
    normals, errs, at_risk = [], [], []
    for seed in _parse_seeds(args.seeds):
        cloud = make_cloud(cell, seed)
        pts, ang = cloud.points, cloud.angles
        spacing = float(np.median(cKDTree(pts).query(pts, 2)[0][:, 1]))
        t0 = time.perf_counter()
        den = denoise.denoised_points(pts)
        t_den = time.perf_counter() - t0
        normal, err, ratio = measure(pts, ang, den, spacing)
        normals.append(normal)
        errs.append(err)
        at_risk.append(ratio)
        folds, secs = "-", 0.0
        if not args.no_mesh:
            t0 = time.perf_counter()
            try:
                mesh = torus_core.mesh_torus(pts)
                folds = (f"{count_parameter_folds(mesh.faces, ang[mesh.input_index])} "
                         f"({len(mesh.diagnostics['attempts'])} attempt(s))")
            except TorusMeshError as e:
                folds = f"refused ({type(e).__name__})"
            secs = time.perf_counter() - t0
        print(f"seed {seed:2d} | normal error median {np.median(normal):.4f} p99 "
              f"{np.quantile(normal, 0.99):.4f} | {len(err)} close pairs, error/distance "
              f"max {ratio.max():.2f} | denoise {t_den:.2f} s, mesh {secs:.2f} s, folds {folds}",
              flush=True)
    normal, err, ratio = (np.concatenate(v) for v in (normals, errs, at_risk))
    print(f"ALL normal error: median {np.median(normal):.4f}  p90 {np.quantile(normal, 0.9):.4f}"
          f"  p99 {np.quantile(normal, 0.99):.4f}")
    print(f"ALL close-pair error (spacings): median {np.median(err):.4f}  p99 "
          f"{np.quantile(err, 0.99):.4f}; pairs with error/distance > 0.5: "
          f"{int((ratio > 0.5).sum())}, > 1: {int((ratio > 1).sum())} (of {len(ratio)})")


if __name__ == "__main__":
    main()
