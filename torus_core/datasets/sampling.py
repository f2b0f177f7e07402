"""Helpers for turning dense samples into point clouds the neighbour graph reads as a surface:
near-uniform thinning in a chosen metric, and strand counts whose starting angles are evenly
spread (three-gap theorem)."""
from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["metric_weights", "farthest_point_thinning", "gap_ratio", "even_strand_count"]


def metric_weights(weights, dim) -> np.ndarray:
    """(D,) positive column weights (None -> ones). Distances are |w * (a - b)|."""
    if weights is None:
        return np.ones(dim)
    w = np.asarray(weights, dtype=np.float64).ravel()
    if w.shape != (dim,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise InputError(f"metric weights must be {dim} positive numbers, got {weights!r}")
    return w


def farthest_point_thinning(points, n_keep, weights=None, start=0) -> np.ndarray:
    """Indices of ``n_keep`` points chosen by farthest-point sampling in the weighted metric.

    Greedy: each new point is the one farthest from those already kept, so the kept set is
    near-uniform (every dropped point lies within the final covering radius of a kept one).

    points : (N, D) float; n_keep : int <= N; weights : (D,) or None; start : first index
    Returns (n_keep,) int64 indices in the order they were picked.
    """
    x = np.asarray(points, dtype=np.float64)
    n = len(x)
    if not 0 < n_keep <= n:
        raise InputError(f"cannot keep {n_keep} of {n} points")
    w = metric_weights(weights, x.shape[1])
    # one contiguous array per coordinate: the squared distance is summed column by column, in
    # the order np.sum(..., axis=1) adds them (same bits), without an (N, D) temporary per pick
    x = x * w
    cols = [np.ascontiguousarray(c) for c in x.T]

    def dist2(j):
        if len(cols) >= 8:  # np.sum adds 8 or more terms pairwise: keep its order
            return np.sum((x - x[j]) ** 2, axis=1)
        d = cols[0] - cols[0][j]
        d *= d
        for c in cols[1:]:
            t = c - c[j]
            t *= t
            d += t
        return d

    keep = np.empty(n_keep, dtype=np.int64)
    keep[0] = start
    d2 = dist2(start)
    for i in range(1, n_keep):
        j = int(np.argmax(d2))
        keep[i] = j
        np.minimum(d2, dist2(j), out=d2)
    return keep


def gap_ratio(rotation, m) -> float:
    """Largest / smallest gap between the angles {j * rotation mod 1}, j < m (rotation in turns)."""
    if m < 2:
        return np.inf
    a = np.sort(np.mod(np.arange(m) * rotation, 1.0))
    gaps = np.diff(np.r_[a, a[0] + 1.0])
    return float(gaps.max() / max(gaps.min(), 1e-300))


def even_strand_count(rotation, target, lo=0.5, hi=2.0) -> tuple[int, float]:
    """A strand count near ``target`` whose starting angles {j rho} are nearly evenly spaced.

    By the three-gap theorem the m points {j rho mod 1} split the circle into gaps of at most
    three lengths; for m a continued-fraction denominator of rho the gaps are nearly equal, for
    other m the smallest gap can be much shorter than the mean. Moving m away from ``target``
    changes the cross-strand / along-strand spacing ratio by (target / m)^2 (the total point
    count is kept), so m in [lo * target, hi * target] minimises
    2 |log(m / target)| + log(gap ratio): both kinds of unevenness counted alike.
    Returns (m, gap ratio).
    """
    target = max(2.0, float(target))
    cands = np.arange(max(2, int(np.floor(lo * target))), max(3, int(np.ceil(hi * target))) + 1)
    ratios = np.array([gap_ratio(rotation, m) for m in cands])
    cost = 2 * np.abs(np.log(cands / target)) + np.log(ratios)
    i = int(np.argmin(cost))
    return int(cands[i]), float(ratios[i])
