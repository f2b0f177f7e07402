"""How well does the pipeline place noisy points along the surface? (issue 11, noise cells)

For the robustness grid's noise cells (standard torus R = 2, r = 1, 2,000 points, Gaussian
noise of sigma x the median nearest-neighbour spacing), the truth of a noisy point is the
closest point on the true torus. A fold against those angles needs two points whose
*tangential* order we get wrong, so this script measures the tangential error, in spacings:

* ``denoised``: the error of the denoised positions (``torus_core.denoise``) along the
  surface: the closest-point angles of the denoised point against those of the noisy point,
  as surface lengths, minus the quadratic trend of its 20 nearest neighbours (a smooth shift or
  stretch folds nothing);
* ``uv``: the final (u, v) of ``mesh_torus``: per vertex, the residual of the vertex under the
  quadratic map from (u, v) to the true angles (as surface lengths) fitted on its 20 nearest
  neighbours (itself excluded);
* ``folds``: triangles folded against the true angles (``count_parameter_folds``), or the
  refusal.

Usage: ``python benchmarks/noise_accuracy.py --sigma 0.3 --seeds 0-5 [--no-mesh]``.
Prints one line per seed and the medians / 99.9th percentiles over all of them.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

R_MAJOR, R_MINOR = 2.0, 1.0
#: pairs closer than this many spacings (in the true angles) are "close"
CLOSE_PAIR = 0.25


def _angles(p):
    """(N, 2) closest-point angles (phi, theta) on the standard torus of points p (N, 3)."""
    return np.column_stack([np.arctan2(p[:, 1], p[:, 0]),
                            np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]) - R_MAJOR)])


def _surface_offsets(angles, rows, cols):
    """(r, k, 2) surface-length offsets of angles[cols] from angles[rows] (local isometry)."""
    d = angles[cols] - angles[rows][:, None, :]
    d = d - 2 * np.pi * np.round(d / (2 * np.pi))
    theta = angles[rows][:, None, 1]
    return np.stack([(R_MAJOR + R_MINOR * np.cos(theta)) * d[..., 0], R_MINOR * d[..., 1]], -1)


def affine_residual(source, truth_angles, nb, period):
    """(N,) residual of each vertex under the affine map from our offsets to the true surface
    offsets, fitted on its neighbours nb (N, k) (itself excluded). ``period`` 1: ``source``
    is our (u, v) (N, 2); None: ``source`` (N, 2) are per-point errors along the surface
    (our offsets are the true ones plus e_j - e_i)."""
    n = len(truth_angles)
    t = _surface_offsets(truth_angles, np.arange(n), nb)  # (N, k, 2) true offsets
    if period is None:
        w = t + source[nb] - source[:, None, :]
    else:
        w = source[nb] - source[:, None, :]
        w = w - period * np.round(w / period)
    # quadratic, not affine: the harmonic (u, v) of a torus of revolution is a conformal
    # coordinate whose scale changes by ~20 % across 20 neighbours (a smooth change folds
    # nothing, but an affine fit would count it as error)
    scale = np.sqrt(np.mean(np.sum(w * w, axis=-1), axis=1))[:, None, None]
    w = w / scale
    a = np.concatenate([np.ones(w.shape[:-1] + (1,)), w, w[..., :1] ** 2, w[..., :1] * w[..., 1:],
                        w[..., 1:] ** 2], axis=-1)  # (N, k, 6)
    coef = np.linalg.solve(np.einsum("nka,nkb->nab", a, a), np.einsum("nka,nkc->nac", a, t))
    # the vertex's own offset is 0 in both frames: its residual is the fit's intercept
    return np.linalg.norm(coef[:, 0], axis=1), coef[:, 1:3] / scale


def pair_turn(source, truth_angles, pairs, period, jac=None):
    """(P,) angle (radians) between the true surface offset of each close pair (P, 2) and
    ours (mapped by the local linear map ``jac`` (N, 2, 2) of its first point for (u, v))."""
    i, j = pairs[:, 0], pairs[:, 1]
    t = _surface_offsets(truth_angles, i, j[:, None])[:, 0]
    if period is None:
        w = t + source[j] - source[i]
    else:
        w = source[j] - source[i]
        w = np.einsum("pa,pac->pc", w - period * np.round(w / period), jac[i])
    cos = np.sum(t * w, axis=1) / np.maximum(np.linalg.norm(t, axis=1) * np.linalg.norm(w, axis=1),
                                              1e-300)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def surface_error(denoised, angles):
    """(N, 2) error along the surface (surface lengths at the truth) of the closest-point
    angles of ``denoised`` (N, 3) against the true ``angles`` (N, 2)."""
    d = _angles(denoised) - angles
    d = d - 2 * np.pi * np.round(d / (2 * np.pi))
    return np.column_stack([(R_MAJOR + R_MINOR * np.cos(angles[:, 1])) * d[:, 0],
                            R_MINOR * d[:, 1]])


def measure(points, angles, spacing, uv=None, denoised=None, k=20):
    """Dict of (N,) tangential errors in spacings (module docstring)."""
    nb = cKDTree(points).query(points, k + 1)[1][:, 1:]
    # the close pairs in the true angles: the ones whose order a tangential error can swap
    surf = np.column_stack([R_MAJOR * angles[:, 0], R_MINOR * angles[:, 1]])
    pairs = cKDTree(surf).query_pairs(CLOSE_PAIR * spacing * R_MINOR / R_MINOR, output_type="ndarray")
    t = np.linalg.norm(_surface_offsets(angles, pairs[:, 0], pairs[:, 1][:, None])[:, 0], axis=1)
    pairs = pairs[t < CLOSE_PAIR * spacing]
    out, turns = {}, {}
    if denoised is not None:
        e = surface_error(denoised, angles)
        out["denoised"] = affine_residual(e, angles, nb, None)[0] / spacing
        turns["denoised"] = pair_turn(e, angles, pairs, None)
    if uv is not None:
        res, jac = affine_residual(uv, angles, nb, 1.0)
        out["uv"] = res / spacing
        turns["uv"] = pair_turn(uv, angles, pairs, 1.0, jac)
    return out, turns


def _parse_seeds(text):
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sigma", type=float, default=0.3)
    ap.add_argument("--seeds", default="0-5")
    ap.add_argument("--no-mesh", action="store_true", help="only the denoised positions")
    args = ap.parse_args(argv)

    import torus_core
    from torus_core import denoise
    from torus_core.datasets.robustness import make_cloud, robustness_grid
    from torus_core.errors import TorusMeshError
    from torus_core.validation import count_parameter_folds

    cell = next(c for c in robustness_grid("full")
                if c.family == "noise" and abs(c.p["sigma"] - args.sigma) < 1e-9)
    pooled = {}
    for seed in _parse_seeds(args.seeds):
        cloud = make_cloud(cell, seed)
        pts, ang = cloud.points, cloud.angles
        spacing = float(np.median(cKDTree(pts).query(pts, 2)[0][:, 1]))
        t0 = time.perf_counter()
        den = denoise.denoised_points(pts)
        t_den = time.perf_counter() - t0
        uv, folds, secs = None, "-", 0.0
        if not args.no_mesh:
            t0 = time.perf_counter()
            try:
                mesh = torus_core.mesh_torus(pts)
                uv = np.empty((len(pts), 2))
                uv[mesh.input_index] = mesh.uv
                folds = str(count_parameter_folds(mesh.faces, ang[mesh.input_index]))
                attempts = len(mesh.diagnostics["attempts"])
                folds += f" ({attempts} att.)"
            except TorusMeshError as e:
                folds = f"refused: {str(e)[:60]}"
            secs = time.perf_counter() - t0
        m, turns = measure(pts, ang, spacing, uv=uv, denoised=den)
        line = [f"seed {seed:2d}"]
        for key, v in m.items():
            pooled.setdefault(key, []).append(v)
            tu = np.degrees(turns[key])
            pooled.setdefault("turn " + key, []).append(tu)
            line.append(f"{key} med {np.median(v):.4f} p99.9 {np.quantile(v, 0.999):.4f} "
                        f"max {v.max():.4f} turn max {tu.max():.0f} sum {tu.sum() / 90:.2f}")
        line.append(f"denoise {t_den:.2f}s mesh {secs:.1f}s folds {folds}")
        print(" | ".join(line), flush=True)
    for key, vs in pooled.items():
        if key.startswith("turn"):
            # the expected folds are about the sum of turn / 90 degrees over the close pairs
            print(f"ALL {key} (degrees, {sum(map(len, vs))} close pairs): max "
                  f"{max(v.max() for v in vs):.1f}  sum/90 per seed "
                  f"{sum(v.sum() for v in vs) / 90 / len(vs):.3f}")
            continue
        v = np.concatenate(vs)
        print(f"ALL {key}: median {np.median(v):.4f}  p99 {np.quantile(v, 0.99):.4f}  "
              f"p99.9 {np.quantile(v, 0.999):.4f}  max {v.max():.4f}")


if __name__ == "__main__":
    main()
