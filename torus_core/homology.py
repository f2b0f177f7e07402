"""Which cycles of the minimum cycle basis are the two non-trivial loops, verified, not assumed.

The paper takes the two longest MCB cycles as the toroidal and poloidal loops and the other
C - 2 as boundaries of small patches. That holds when the local cycles (holes of the kNN graph,
a few edge lengths long) are clearly shorter than any loop around the torus. We check it: the
two longest cycles must stand out from the rest by a clear length gap, and the number of cycles
above the largest gap tells what else the cloud may be (0: sphere-like, 1: a closed curve or a
tube, 3 or more: higher genus). The local dimension of the cloud (PCA of each neighbourhood)
tells a curve or a volume from a surface. The final mesh is checked again by ``validate``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .errors import NotATorusError, UnderSampledError

__all__ = ["GAP_RATIO", "SPHERE_RATIO", "POINTS_AROUND_NEEDED", "POINTS_AROUND_SUGGESTED",
           "ThinLoop", "thin_loop_estimate",
           "under_sampled_error", "check_surface_dimension", "HOLE_LIKE", "LoopCandidates",
           "hole_likeness", "loop_candidates",
           "not_a_torus_after_tries"]

#: Points around the thinner loop that meshing needs (a kNN graph whose neighbourhoods reach
#: around the tube cannot tell the loop from a local hole).
POINTS_AROUND_NEEDED = 9
#: Neighbourhood sizes of the thin-loop estimate, smallest first: the first that reaches around
#: the tube and several rings along it (but not so far along that the tube's bend counts as
#: cross-section) decides.
TUBE_NEIGHBOURS = (60, 120, 240)

#: The second-longest basis cycle must be at least this many times longer than the third, and
#: that jump must be the largest between consecutive lengths among the longest cycles. Measured
#: on sparse clouds (300-400 points, k = 10): tori 1.49-1.5, spheres <= 1.11, a double torus has
#: its largest jump (1.78) before its four long loops instead.
GAP_RATIO = 1.3
#: Below this largest jump no cycle stands out at all (spheres measured: 1.07-1.11).
SPHERE_RATIO = 1.15


def check_surface_dimension(eigenvalues):
    """Refuse clouds that are locally 1- or 3-dimensional.

    eigenvalues : (n, >=2) descending eigenvalues of every point's neighbourhood covariance.
    """
    ev = np.maximum(np.asarray(eigenvalues, dtype=np.float64), 0)
    r21 = np.median(ev[:, 1] / np.maximum(ev[:, 0], 1e-300))
    if r21 < 0.02:
        raise NotATorusError(
            f"the cloud is locally one-dimensional (median neighbourhood aspect {r21:.3g}): it looks "
            "like a curve (e.g. a single trajectory), not a surface; sample more trajectories or "
            "phases so strands fill the torus")
    if ev.shape[1] >= 3:
        r32 = np.median(ev[:, 2] / np.maximum(ev[:, 1], 1e-300))
        if r32 > 0.6:
            raise NotATorusError(
                f"the cloud is locally three-dimensional (median neighbourhood aspect {r32:.2f}): "
                "it fills a volume or is very noisy, it is not a sampled surface")
    return float(r21)


@dataclass(frozen=True)
class ThinLoop:
    """Estimate of how well the thinner loop of a tube-like cloud is sampled.

    points_around : float, points around the thinner loop (circumference x sqrt(density));
    circumference : float, its length in the scaled coordinates; points_needed : int, cloud size
    that would give :data:`POINTS_AROUND_NEEDED` around it at this shape."""

    points_around: float
    circumference: float
    points_needed: int


def thin_loop_estimate(points, probes=400, seed=0) -> ThinLoop | None:
    """Points around the thinner loop, when the cloud is locally a thin tube; else None.

    At the scale of K = :data:`TUBE_NEIGHBOURS` neighbours a thin torus looks like a tube: one
    long direction (along the thick loop, variance ``l1`` of about L^2 / 12 for a length L) and
    a closed cross-section (the remaining variance ``r2 = l2 + ... + lD``: its mean squared
    radius, so the thin loop is about 2 pi sqrt(r2) long). A well-sampled torus instead looks
    like a curved disc there (``l3`` much smaller than ``l2``). The K neighbours fill an area
    of about C x sqrt(12 l1), so the density is K / that and the points around the loop are
    C x sqrt(density).

    points : (n, D) float64, scaled. Returns :class:`ThinLoop` or None (not tube-like).
    """
    x = np.asarray(points, dtype=np.float64)
    n, d = x.shape
    if d < 3:
        return None
    rng = np.random.default_rng(seed)
    probe = rng.choice(n, size=min(probes, n), replace=False)
    tree = cKDTree(x)
    for k in TUBE_NEIGHBOURS:
        if k > n // 4:
            break
        _, nb = tree.query(x[probe], k=k, workers=2)
        nbh = x[nb]
        nbh = nbh - nbh.mean(axis=1, keepdims=True)
        lam = np.linalg.eigvalsh(np.matmul(nbh.transpose(0, 2, 1), nbh) / k)[:, ::-1]
        lam = np.maximum(lam, 0)
        l1 = np.median(lam[:, 0])
        r2 = np.median(lam[:, 1:].sum(axis=1))
        # a tube: elongated, and the cross-section is two-dimensional (closed), not a strip
        if np.median(lam[:, 2] / np.maximum(lam[:, 1], 1e-300)) > 0.2 and r2 < 0.5 * l1:
            circumference = 2 * np.pi * np.sqrt(r2)
            density = k / (circumference * np.sqrt(12 * l1))
            around = circumference * np.sqrt(density)
            needed = int(np.ceil(n * (POINTS_AROUND_NEEDED / around) ** 2))
            return ThinLoop(float(around), float(circumference), needed)
    return None


#: Points around the thinner loop a denser sample should aim for, in the refusal of a cloud
#: at the limit (an estimate of about :data:`POINTS_AROUND_NEEDED` or more).
POINTS_AROUND_SUGGESTED = 12


def under_sampled_error(estimate: ThinLoop, n, detail=""):
    """The refusal of an under-sampled thin torus, in numbers."""
    around = estimate.points_around
    if around >= POINTS_AROUND_NEEDED - 0.5:
        # at the limit: "about 9 around, needs about 9" would read as a contradiction
        suggested = int(np.ceil(n * (POINTS_AROUND_SUGGESTED / around) ** 2))
        return UnderSampledError(
            f"the cloud is too sparse around its thinner loop: about {around:.1f} points around "
            f"it (an estimate, on strand-sampled clouds up to ~15 % high), at the limit of the "
            f"about {POINTS_AROUND_NEEDED} that meshing needs; sample the torus more densely: "
            f"about {_round_count(suggested)} points ({POINTS_AROUND_SUGGESTED} around) at this "
            f"shape (now {n}){detail}")
    return UnderSampledError(
        f"the cloud is too sparse around its thinner loop: about {estimate.points_around:.0f} "
        f"points around it; meshing needs about {POINTS_AROUND_NEEDED}: about "
        f"{_round_count(estimate.points_needed)} points at this shape (now {n}); sample the "
        f"torus more densely{detail}")


def _round_count(m):
    digits = max(len(str(int(m))) - 2, 0)
    return f"{int(round(m, -digits)):,}"


def _describe(long_loops):
    return {0: "no loop is clearly longer than the local cycles: the cloud looks like a sphere "
               "(genus 0) or is too sparsely sampled",
            1: "only one loop is clearly longer than the local cycles: the cloud looks like a "
               "closed curve or a tube, not a torus"}.get(
        long_loops, f"{long_loops} loops are clearly longer than the local cycles: the surface "
                    "looks like it has genus >= 2 (e.g. a double torus), not a torus")


#: A cycle whose radial offsets (from its centroid) lie this much in the surface's tangent
#: planes, on average, is a flat hole of the graph, not a loop around the torus (a loop's radial
#: offsets point along the surface normal: about 0; a hole's lie in the surface: about 1).
HOLE_LIKE = 0.6
#: In an ambiguous basis: how many of the longest cycles are candidates, and how many pairs tried.
AMBIGUOUS_TOP = 8
MAX_PAIRS = 4


@dataclass(frozen=True)
class LoopCandidates:
    """Pairs (i, j) of basis cycle indices to try as (toroidal, poloidal) loops, best first,
    and the gap ratio ``weights[-2] / weights[-3]``."""

    pairs: list
    gap: float


def hole_likeness(points, nbr, vertices) -> float:
    """How flat a cycle lies in the surface (about 1: a hole of the graph; about 0: a loop).

    points : (n, D) float64; nbr : (n, m) int64 neighbour table padded with -1;
    vertices : (L,) int64 the cycle. Median over the cycle's vertices of
    |P_i (x_i - c)| / |x_i - c|, c the cycle's centroid, P_i the projection onto the tangent
    plane at x_i (PCA of its graph neighbours). Invariant under rotations and scaling.
    """
    v = np.asarray(vertices, dtype=np.int64)
    t = nbr[v]
    valid = t >= 0
    off = points[np.where(valid, t, 0)] - points[v][:, None, :]
    off[~valid] = 0.0
    _, vecs = np.linalg.eigh(np.matmul(off.transpose(0, 2, 1), off))
    tangent = vecs[:, :, -2:]  # (L, D, 2) the two leading directions
    radial = points[v] - points[v].mean(axis=0)
    inplane = np.einsum("ld,ldk->lk", radial, tangent)
    norm = np.maximum(np.linalg.norm(radial, axis=1), 1e-300)
    return float(np.median(np.linalg.norm(inplane, axis=1) / norm))


def loop_candidates(weights, hole_score=None) -> LoopCandidates:
    """Pairs of basis cycles to try as the (toroidal, poloidal) loops, best first.

    Parameters
    ----------
    weights : (C,) float, cycle lengths in increasing order
    hole_score : optional callable(i) -> :func:`hole_likeness` of basis cycle i

    Returns :class:`LoopCandidates`. When the two longest cycles stand out
    (``weights[-2] / weights[-3] >= GAP_RATIO`` and that is the largest jump among the
    longest cycles) only the paper's pair ``(C-1, C-2)`` is tried. Otherwise (a sparse,
    strand-wise or thin cloud: holes of the graph, or several loops around a thin tube, are
    about as long as a true loop) the :data:`AMBIGUOUS_TOP` longest cycles are candidates:
    the ones that are not flat holes first (``hole_score``; a hole between trajectory strands
    can be longer than the thin loop), at most :data:`MAX_PAIRS` pairs.

    Raises NotATorusError when the lengths show a sphere (no long loop) or higher genus.
    """
    w = np.asarray(weights, dtype=np.float64)
    c = len(w)
    if c < 3:
        raise NotATorusError(f"the neighbour graph has only {c} independent cycle(s); a torus "
                             "needs two long loops plus local ones (too few points or too small k)")
    gap = float(w[-2] / w[-3])
    top = w[-min(c, 12):]
    ratios = top[1:] / top[:-1]
    i = int(np.argmax(ratios))
    long_loops = len(top) - 1 - i
    lengths = ", ".join(f"{x:.3g}" for x in w[-5:][::-1])
    if gap >= GAP_RATIO and i == len(ratios) - 2:
        return LoopCandidates([(c - 1, c - 2)], gap)
    if ratios[i] < SPHERE_RATIO or (ratios[i] >= GAP_RATIO and long_loops >= 3):
        raise NotATorusError(
            f"{_describe(0 if ratios[i] < SPHERE_RATIO else long_loops)} (longest cycle lengths "
            f"{lengths}; a torus has exactly two long ones). If it is a torus, sample it more "
            "densely or change k")
    top_idx = [c - 1 - j for j in range(min(AMBIGUOUS_TOP, c))]
    holes = {j: hole_score is not None and hole_score(j) >= HOLE_LIKE for j in top_idx}
    # the loops (not flat holes) first, longest first; pairs from the first four
    first = sorted(top_idx, key=lambda j: (holes[j], -w[j]))[:4]
    pairs = [(max(a, b), min(a, b)) for i, a in enumerate(first) for b in first[i + 1:]]
    pairs.sort(key=lambda p: (holes[p[0]] + holes[p[1]], -(w[p[0]] + w[p[1]])))
    pairs = pairs[:MAX_PAIRS]
    return LoopCandidates(pairs, gap)


def not_a_torus_after_tries(weights, reasons):
    """The error raised when no candidate pair of loops gave a valid torus."""
    w = np.asarray(weights, dtype=np.float64)
    lengths = ", ".join(f"{x:.3g}" for x in w[-5:][::-1])
    return NotATorusError(
        "no pair of long cycles gives a valid torus parameterization (longest cycle lengths "
        f"{lengths}; last problem: {reasons[-1]}). The cloud may not be a torus, or it is too "
        "sparsely or unevenly sampled for this k; try a denser sample or another k")
