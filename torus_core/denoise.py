"""Locally denoised positions for judging folds on noisy clouds.

The mesh's vertices are always the input points. On a noisy cloud, though, a point pushed off
the surface by a fraction of the spacing makes a spike, and the fold test (the dihedral side
test in R^D, :func:`torus_core.topology.fold_test`) flags the spike's edges although the
triangulation is right in the surface's own parameterization. Folds (and the ambient
Delaunay flips) are therefore judged on *denoised* positions: each point moved to its foot on
a least-squares quadric fitted to its neighbours (in their PCA frame). On a noisy cloud the
pipeline runs every step on those positions (graph, tangent planes, harmonic map, flips, fold
test: :func:`torus_core.pipeline.mesh_torus`); the mesh's vertices stay the input points.

Only a cloud that is measurably noisy is denoised (:func:`estimate_noise`): the residual of a
point off the quadric of its neighbours, relative to the spacing, is large, *and* it does
not grow with the neighbourhood. On a smooth but curved or thin surface the residual is the
quadric's cubic error, which grows like the neighbourhood's radius cubed (about 3x from 12 to
24 neighbours, measured on clean tori, CR3BP tori and standard-map tori); on noise it stays
flat or shrinks (0.8-1.0x). A clean cloud's fold points are its points, unchanged.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ._chunks import for_row_chunks

__all__ = ["NOISE_RESIDUAL", "NOISE_GROWTH", "FIT_NEIGHBOURS", "NoiseEstimate",
           "estimate_noise", "denoised_points", "fold_positions"]

#: A cloud is noisy when the median residual (per normal direction) of its points off the
#: quadric of their 12 nearest neighbours is above this fraction of the median
#: nearest-neighbour spacing (Gaussian noise of 0.05 spacing: 0.04, 0.1 spacing: 0.08; clean
#: clouds: 0.0005-0.33, the large values on thin or strand-sampled ones) ...
NOISE_RESIDUAL = 0.02
#: ... and the residual off the quadric of 24 neighbours is below this many times that of 12
#: (noise: 0.8-1.0; curvature and sampling, clean clouds of the robustness grid: 1.34-117).
NOISE_GROWTH = 1.15
#: Neighbours of the quadric fits (the small and large neighbourhood of the noise test; the
#: projection uses the large one, whose fit averages the noise out best).
FIT_NEIGHBOURS = (12, 24)
#: Rounds of fitting (see :func:`denoised_points`).
DENOISE_ROUNDS = 2
#: Gauss-Newton steps from a point to its foot on the quadric.
FOOT_STEPS = 2
#: The noise test looks at this many points at most (a random sample).
NOISE_SAMPLE = 500


@dataclass(frozen=True)
class NoiseEstimate:
    """What :func:`estimate_noise` measured.

    residual : median residual off the 12-neighbour quadric / median spacing
    growth : residual at 24 neighbours / residual at 12
    noisy : whether the cloud is taken to be noisy (then its folds are judged denoised)
    """

    residual: float
    growth: float
    noisy: bool

    def as_dict(self) -> dict:
        return {"residual_over_spacing": self.residual, "growth_12_to_24": self.growth,
                "denoised": self.noisy}


def _quadric_fit(points, own_points, nbr, foot=True):
    """Project ``own_points`` (r, D) onto the quadrics of ``points[nbr]`` ((r, k) neighbours).

    The neighbours' PCA frame (origin at their mean) splits R^D into a tangent plane (2
    largest eigenvectors) and a normal space; each normal coordinate is fitted as a quadratic
    in the two tangent coordinates (6 coefficients, least squares). Returns (projected (r, D),
    residual (r, D - 2): the point's normal coordinates minus the fit's); ``foot`` False:
    (None, residual)."""
    p = points[nbr]  # (r, k, D)
    mean = p.mean(axis=1)
    off = p - mean[:, None, :]
    _, vecs = np.linalg.eigh(np.matmul(off.transpose(0, 2, 1), off))
    tangent, normal = vecs[:, :, -1:-3:-1], vecs[:, :, :-2]  # (r, D, 2), (r, D, D - 2)

    def design(t):
        return np.concatenate([np.ones(t.shape[:-1] + (1,)), t, t[..., :1] ** 2,
                               t[..., :1] * t[..., 1:], t[..., 1:] ** 2], axis=-1)

    a = design(np.matmul(off, tangent))  # (r, k, 6)
    ata = np.matmul(a.transpose(0, 2, 1), a)
    ridge = 1e-12 * np.trace(ata, axis1=1, axis2=2)[:, None, None] * np.eye(6)
    coef = np.linalg.solve(ata + ridge, np.matmul(a.transpose(0, 2, 1), np.matmul(off, normal)))
    own = own_points - mean
    t_own = np.einsum("rd,rda->ra", own, tangent)
    h_own = np.einsum("rd,rda->ra", own, normal)
    residual = h_own - np.matmul(design(t_own)[:, None, :], coef)[:, 0]
    if not foot:
        return None, residual
    # the foot of the point on the quadric: Gauss-Newton on |(t, h(t)) - (t_own, h_own)|^2
    t = t_own
    for _ in range(FOOT_STEPS):
        h = np.matmul(design(t)[:, None, :], coef)[:, 0]  # (r, D - 2)
        # dh/dt: columns 1, 2 of the design and the derivatives of the quadratic terms
        jac = np.stack([coef[:, 1] + 2 * t[:, :1] * coef[:, 3] + t[:, 1:] * coef[:, 4],
                        coef[:, 2] + t[:, :1] * coef[:, 4] + 2 * t[:, 1:] * coef[:, 5]],
                       axis=-1)  # (r, D - 2, 2)
        rhs = (t_own - t) + np.einsum("rna,rn->ra", jac, h_own - h)
        lhs = np.eye(2) + np.einsum("rna,rnb->rab", jac, jac)
        t = t + np.linalg.solve(lhs, rhs[..., None])[..., 0]
    foot = mean + np.einsum("rda,ra->rd", tangent, t) + \
        np.einsum("rda,ra->rd", normal, np.matmul(design(t)[:, None, :], coef)[:, 0])
    return foot, residual


def estimate_noise(points, seed=0, tree=None) -> NoiseEstimate:
    """Is the cloud ``points`` (N, D) float64 (in the fold test's metric) measurably noisy?
    See the module docstring and :data:`NOISE_RESIDUAL`, :data:`NOISE_GROWTH`. ``tree``: an
    optional cKDTree of ``points``."""
    n, d = points.shape
    small, large = FIT_NEIGHBOURS
    if n <= large + 1 or d < 3:
        return NoiseEstimate(0.0, float("nan"), False)
    tree = cKDTree(points) if tree is None else tree
    rows = np.arange(n) if n <= NOISE_SAMPLE else \
        np.sort(np.random.default_rng(seed).choice(n, NOISE_SAMPLE, replace=False))
    dist, nb = tree.query(points[rows], large + 1)
    spacing = float(np.median(dist[:, 1]))
    if spacing <= 0:
        return NoiseEstimate(0.0, float("nan"), False)
    r = [float(np.median(np.linalg.norm(_quadric_fit(points, points[rows], nb[:, 1:k + 1],
                                                       foot=False)[1], axis=1)))
         / np.sqrt(d - 2) / spacing for k in (small, large)]
    growth = r[1] / r[0] if r[0] > 0 else float("inf")
    return NoiseEstimate(r[0], growth, bool(r[0] > NOISE_RESIDUAL and growth < NOISE_GROWTH))


def denoised_points(points, rounds=DENOISE_ROUNDS, k=None) -> np.ndarray:
    """(N, D) float64: every point of ``points`` (N, D) float64 moved to its foot on the
    quadric of its k (default ``FIT_NEIGHBOURS[1]``) nearest other points.

    From the second of ``rounds`` on, the quadrics are fitted to the neighbours' denoised
    positions of the round before (less noise, better normals), but it is always the input
    point that is projected: its foot approximates its closest point on the surface."""
    n = len(points)
    k = FIT_NEIGHBOURS[1] if k is None else k
    _, nb = cKDTree(points).query(points, k + 1, workers=min(2, os.cpu_count() or 1))
    nb = nb[:, 1:]
    fitted = points
    for _ in range(rounds):
        out = np.empty_like(points)

        def work(rows, fitted=fitted, out=out):
            out[rows] = _quadric_fit(fitted, points[rows], nb[rows])[0]

        for_row_chunks(work, n)
        fitted = out
    return fitted


def fold_positions(points, seed=0, tree=None):
    """The positions folds are judged on, and the noise verdict: ``points`` (N, D) float64
    (already in the fold test's metric) when the cloud is not measurably noisy, else their
    :func:`denoised_points`. The pipeline and :func:`torus_core.validation.validate` both use
    this, so that ``torus-mesh check`` judges a mesh as ``mesh`` did. ``tree``: an optional
    cKDTree of ``points`` (the pipeline shares one).

    Returns ((N, D) float64, NoiseEstimate)."""
    noise = estimate_noise(points, seed=seed, tree=tree)
    return (denoised_points(points) if noise.noisy else points), noise
