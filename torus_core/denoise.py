"""Locally denoised positions for judging folds on noisy clouds.

The mesh's vertices are always the input points. On a noisy cloud, though, a point pushed off
the surface by a fraction of the spacing makes a spike, and the fold test (the dihedral side
test in R^D, :func:`torus_core.topology.fold_test`) flags the spike's edges although the
triangulation is right in the surface's own parameterization. Folds (and the ambient
Delaunay flips) are therefore judged on *denoised* positions: each point moved to its foot on
a least-squares quadric fitted to its neighbours (in their PCA frame), then, where the
surface allows, on a wide degree-4 fit whose normals are accurate enough to order points
that nearly coincide along the surface (:func:`denoised_points`). On a noisy cloud the
pipeline runs every step on those positions (graph, tangent planes, harmonic map, flips, fold
test: :func:`torus_core.pipeline.mesh_torus`); the mesh's vertices stay the input points.

Only a cloud that is measurably noisy is denoised (:func:`estimate_noise`): the residual of a
point off the quadric of its neighbours, relative to the spacing, is large, *and* it does
not grow with the neighbourhood. On a smooth but curved or thin surface the residual is the
quadric's cubic error, which grows like the neighbourhood's radius cubed (about 3x from 12 to
24 neighbours, measured on clean tori, CR3BP tori and standard-map tori); on noise it stays
flat or shrinks a little (0.8-1.0x; a residual that falls by half or more is a
neighbourhood too small to see the surface, not noise). A clean cloud's fold points are its points, unchanged.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ._blas import with_one_openblas_thread
from ._chunks import for_row_chunks

__all__ = ["NOISE_RESIDUAL", "NOISE_GROWTH", "NOISE_GROWTH_MIN", "FIT_NEIGHBOURS", "NoiseEstimate",
           "WIDE_NEIGHBOURS", "WIDE_DEGREE", "estimate_noise", "denoised_points", "unrolled_chart",
           "fold_positions"]

#: A cloud is noisy when the median residual (per normal direction) of its points off the
#: quadric of their 12 nearest neighbours is above this fraction of the median
#: nearest-neighbour spacing (Gaussian noise of 0.05 spacing: 0.04, 0.1 spacing: 0.08; clean
#: clouds: 0.0005-0.33, the large values on thin or strand-sampled ones) ...
NOISE_RESIDUAL = 0.02
#: ... and the residual off the quadric of 24 neighbours is below this many times that of 12
#: (noise: 0.8-1.0; curvature and sampling, clean clouds of the robustness grid: 1.34-117).
NOISE_GROWTH = 1.15
#: ... and above this many times (noise: the 12-point fit's prediction error makes the ratio
#: about sqrt((1 + 6/24) / (1 + 6/12)) = 0.91, measured 0.8-0.98; a residual that falls
#: 2-4x from 12 to 24 neighbours is a 12-point fit that cannot see the surface: a thin tube
#: with about 12 points around, CR3BP tori at 2 % amplitude and 10^4 points, measured
#: 0.23-0.55. Denoising such a cloud moved its points across the tube and lost the thin loop).
NOISE_GROWTH_MIN = 0.7
#: Neighbours of the quadric fits (the small and large neighbourhood of the noise test; the
#: projection uses the large one, whose fit averages the noise out best).
FIT_NEIGHBOURS = (12, 24)
#: Rounds of quadric fitting where the wide fit is not used (see :func:`denoised_points`;
#: the second fitted to the first's feet: normal error 0.030 -> 0.019 on the noise cells).
#: The wide fit's chart needs only the first (normal error 0.0130 after one, 0.0131 after two).
DENOISE_ROUNDS = 2
#: Gauss-Newton steps from a point to its foot on the quadric.
FOOT_STEPS = 2
#: The noise test looks at this many points at most (a random sample).
NOISE_SAMPLE = 500
#: Neighbours of the wide fit that places each point along the surface (step 2 of
#: :func:`denoised_points`; a cloud of at most this many points keeps the quadric feet).
#: Standard torus, 2,000 points, noise 0.3 x spacing, seeds 0-19: the error of the fitted
#: normal (tangential error of a foot / its offset from the surface), median 0.019 with the
#: quadrics alone, 0.013 with 200 neighbours at degree 4 around every 8th point (0.012
#: around every point; per-point fits of 120 neighbours 0.014, of 300 0.016: the chart
#: reaches too far around the tube; degree 2 on 60 neighbours 0.020; cubic graph fits of
#: 48-80 neighbours 0.016-0.021).
WIDE_NEIGHBOURS = 200
#: Degree of the wide fit's polynomials (15 coefficients per coordinate).
WIDE_DEGREE = 4
#: The wide fits are centred at every this-many-th point (each serves the points nearest it).
WIDE_STRIDE = 8
#: The wide fits are used only where 90 % of every centre's neighbours are less than this
#: far around their circle (radians, see :func:`unrolled_chart`). Noisy clouds, the 90th
#: percentile of a centre's turns, largest over the centres: standard torus (R = 2, r = 1,
#: 2,000 points, noise 0.1-0.3, 20 seeds) 1.45-1.63, a flat torus of aspect 0.5 1.41; flat
#: tori of aspect 0.1-0.2, CR3BP tori (2,000-3,000 points) and a 1,500-point 4D torus of
#: revolution 2.23-2.59 (the neighbourhood reaches around the tube; there the wide fit made
#: the pipeline refuse clouds that the quadrics' feet mesh). The largest turn is no measure:
#: one stray quadric foot makes it 2.7-3.0 on the standard torus.
WIDE_MAX_TURN = 1.9
#: Neighbours of the last, shared quadric step (on feet already smooth: fewer suffice).
SHARED_NEIGHBOURS = 24
#: A wide foot further than this many times (the point's distance to its quadric foot + the
#: median of those) from the quadric foot is a bad fit (noise cells: at most 2.1 times).
WIDE_STRAY = 3.0
#: Rows (centres) per chunk of the wide fits.
WIDE_CHUNK_ROWS = 512


@dataclass(frozen=True)
class NoiseEstimate:
    """What :func:`estimate_noise` measured.

    residual : median residual off the 12-neighbour quadric / median spacing
    growth : residual at 24 neighbours / residual at 12; None when not measured: the residual
        at 12 is at most :data:`NOISE_RESIDUAL` (such a cloud is clean whatever the growth,
        so the second fit is skipped), or the cloud is too small or has no spacing
    noisy : whether the cloud is taken to be noisy (then its folds are judged denoised)
    """

    residual: float
    growth: float | None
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
        return NoiseEstimate(0.0, None, False)
    tree = cKDTree(points) if tree is None else tree
    rows = np.arange(n) if n <= NOISE_SAMPLE else \
        np.sort(np.random.default_rng(seed).choice(n, NOISE_SAMPLE, replace=False))
    dist, nb = tree.query(points[rows], large + 1)
    spacing = float(np.median(dist[:, 1]))
    if spacing <= 0:
        return NoiseEstimate(0.0, None, False)

    def residual(k):
        fit = _quadric_fit(points, points[rows], nb[:, 1:k + 1], foot=False)[1]
        return float(np.median(np.linalg.norm(fit, axis=1))) / np.sqrt(d - 2) / spacing

    r_small = residual(small)
    if r_small <= NOISE_RESIDUAL:  # clean whatever the growth: the second fit is not needed
        return NoiseEstimate(r_small, None, False)
    r_large = residual(large)
    growth = r_large / r_small
    noisy = NOISE_GROWTH_MIN < growth < NOISE_GROWTH
    return NoiseEstimate(r_small, growth, bool(noisy))


def _monomials(degree):
    """Exponent pairs (a, b), a + b <= degree, of the 2D polynomial basis."""
    return [(a, d - a) for d in range(degree + 1) for a in range(d, -1, -1)]


def _powers(x, degree):
    """[x^0, x^1, ..., x^degree] by products (``**`` on float arrays is many times slower)."""
    out = [np.ones_like(x), x]
    for _ in range(degree - 1):
        out.append(out[-1] * x)
    return out


def _poly_design(w, degree):
    """(..., m) monomials of the 2D points ``w`` (..., 2), m = (degree + 1)(degree + 2) / 2."""
    p0, p1 = _powers(w[..., 0], degree), _powers(w[..., 1], degree)
    return np.stack([p0[a] * p1[b] for a, b in _monomials(degree)], axis=-1)


def _poly_gradient(w, degree):
    """(..., m, 2) derivatives of :func:`_poly_design` with respect to w[..., 0] and w[..., 1]."""
    p0, p1 = _powers(w[..., 0], degree), _powers(w[..., 1], degree)
    zero = np.zeros_like(w[..., 0])
    g = [np.stack([a * p0[a - 1] * p1[b] if a else zero,
                   b * p0[a] * p1[b - 1] if b else zero], -1) for a, b in _monomials(degree)]
    return np.stack(g, axis=-2)


def unrolled_chart(centres, tangents, points):
    """Chart coordinates (r, k, 2) float64 of ``points`` (r, k, D) around ``centres`` (r, D)
    with tangent planes ``tangents`` (r, D, 2) (orthonormal columns): each point's direction
    in the tangent plane and, as its distance, the arc length along the circle that touches
    the plane at the centre and passes through the point; and (r, k) float64 the angle of
    that arc (radians: how far around its circle the point is).

    The tangent-plane projection (a graph chart) compresses a curved surface (a tube of
    radius r is at sin(s / r) at arc length s) until it folds at a quarter turn; the arc
    length does not, so a polynomial in this chart fits neighbourhoods that reach around a
    good part of a thin tube. ``points`` should already be close to the surface (the
    quadrics' feet), so that the chart itself is not noisy."""
    off = points - centres[:, None, :]
    t = np.matmul(off, tangents)  # (r, k, 2) tangent-plane coordinates
    tl = np.sqrt(np.einsum("rka,rka->rk", t, t))
    h = np.sqrt(np.maximum(np.einsum("rkd,rkd->rk", off, off) - tl * tl, 0.0))  # normal part
    # the circle through the point, tangent to the plane at the centre: radius (t^2 + h^2) /
    # 2h, the point at the angle atan2(t, radius - h) around its centre
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = (tl * tl + h * h) / (2 * h)
        turn = np.where(h > 1e-9 * tl, np.arctan2(tl, radius - h), 0.0)
        arc = np.where(h > 1e-9 * tl, radius * turn, tl)
        stretch = np.where(tl > 0, arc / tl, 1.0)
    return t * stretch[..., None], turn


def _wide_charts(feet, centres, nbr):
    """The :func:`unrolled_chart` of ``feet[nbr]`` ((r, k) neighbours of the centres (r,)
    int64) around each centre, in the tangent plane of the neighbours (PCA). Returns
    (tangents (r, D, 2), chart (r, k, 2), turn (r, k))."""
    f = feet[nbr]  # (r, k, D)
    spread = f - f.mean(axis=1)[:, None, :]
    _, vecs = np.linalg.eigh(np.matmul(spread.transpose(0, 2, 1), spread))
    tangents = np.ascontiguousarray(vecs[:, :, -1:-3:-1])
    return (tangents,) + unrolled_chart(feet[centres], tangents, f)


def _wide_fit(points, chart, nbr, degree=WIDE_DEGREE):
    """The polynomials X(w) (degree ``degree``, every coordinate) fitted by least squares to
    ``points[nbr]`` ((r, k)) at their chart coordinates ``chart`` (r, k, 2). Returns
    (coefficients (r, m, D), chart scales (r,)): X(w) = design(w / scale) @ coefficients."""
    scale = np.maximum(np.sqrt(np.mean(np.einsum("rka,rka->rk", chart, chart), axis=1)), 1e-300)
    w = chart / scale[:, None, None]
    p0, p1 = _powers(w[..., 0], degree), _powers(w[..., 1], degree)
    terms = _monomials(degree)
    # the design transposed, (r, m, k), written term by term: no (r, k, m) stack to copy
    at = np.empty((len(w), len(terms), w.shape[1]))
    for i, (a, b) in enumerate(terms):
        np.multiply(p0[a], p1[b], out=at[:, i])
    ata = np.matmul(at, at.transpose(0, 2, 1))
    ridge = 1e-10 * np.trace(ata, axis1=1, axis2=2)[:, None, None] * np.eye(len(terms))
    return np.linalg.solve(ata + ridge, np.matmul(at, points[nbr])), scale


def _parametric_feet(targets, w, coef, degree=WIDE_DEGREE, steps=FOOT_STEPS + 1):
    """(r, D) float64 feet of ``targets`` (r, D) on the polynomials X(w) = design(w) @ coef
    (coef (r, m, D)): Gauss-Newton on |X(w) - target|^2 from ``w`` (r, 2)."""
    for _ in range(steps):
        x = np.matmul(_poly_design(w, degree)[:, None, :], coef)[:, 0]  # (r, D)
        jac = np.matmul(coef.transpose(0, 2, 1), _poly_gradient(w, degree))  # (r, D, 2)
        a = np.einsum("rd,rd->r", jac[..., 0], jac[..., 0])
        b = np.einsum("rd,rd->r", jac[..., 0], jac[..., 1])
        c = np.einsum("rd,rd->r", jac[..., 1], jac[..., 1])
        r0 = np.einsum("rd,rd->r", jac[..., 0], targets - x)
        r1 = np.einsum("rd,rd->r", jac[..., 1], targets - x)
        # the 2 x 2 normal equations in closed form (+ a relative ridge)
        a, c = a + 1e-12 * (a + c) + 1e-300, c + 1e-12 * (a + c) + 1e-300
        det = a * c - b * b
        w = w + np.column_stack([c * r0 - b * r1, a * r1 - b * r0]) / det[:, None]
    return np.matmul(_poly_design(w, degree)[:, None, :], coef)[:, 0]


def denoised_points(points, rounds=DENOISE_ROUNDS, k=None, wide=WIDE_NEIGHBOURS) -> np.ndarray:
    """(N, D) float64: every point of ``points`` (N, D) float64 moved to its foot on a
    smooth fit of its neighbourhood.

    1. Its foot on the quadric of its k (default ``FIT_NEIGHBOURS[1]``) nearest other
       points (:func:`_quadric_fit`).
    2. (``wide`` > k) around every :data:`WIDE_STRIDE`-th point (a centre), a
       degree-:data:`WIDE_DEGREE` polynomial X(w) fitted to its ``wide`` nearest input points
       in the :func:`unrolled_chart` of their step-1 feet; every point is moved to its foot
       on the polynomial of the centre nearest to its step-1 foot. The *tangential* error
       of a foot is the point's offset from the surface times the error of the fitted
       normal; a fold against the closest-point angles needs two points closer along the
       surface than that, so the normal is what must be accurate, and the wide, high-degree
       fit cuts its error by a third (:data:`WIDE_NEIGHBOURS`). A centre's fit serves the
       points around it as well as itself (they are a few spacings from it, the fit reaches
       about 15).
    3. (after step 2) every foot moved to its foot on the quadric of its own and its
       :data:`SHARED_NEIGHBOURS` nearest others' feet: two feet that almost coincide along
       the surface but sit on two polynomials then lie on one quadric (the polynomials'
       heights differ by a hair, and between points 0.002 spacings apart along the surface
       that hair made the dihedral fold test fire: a 10,000-point noise-0.3 torus was
       refused without this step). It moves the feet along the normal only.

    When any centre's neighbourhood is no disc (over 10 % of it beyond :data:`WIDE_MAX_TURN`:
    a thin tube, a CR3BP torus at this sampling) or any wide foot strays
    (:data:`WIDE_STRAY`), or ``wide`` <= k, or the cloud has at most ``wide`` points, steps
    2 and 3 give way to ``rounds`` - 1 more quadric rounds as before the wide fits, each
    fitted to the neighbours' feet of the round before (less noise, better normals) but
    always projecting the input point: its foot approximates its closest point on the
    surface. No mix: a wide foot among quadric feet sits a fraction of the noise off its
    neighbours.
    """
    n = len(points)
    k = FIT_NEIGHBOURS[1] if k is None else k
    wide = int(wide) if n > wide else 0
    workers = min(2, os.cpu_count() or 1)
    tree = cKDTree(points)
    _, nb = tree.query(points, k + 1, workers=workers)

    def quadric_round(fitted):
        out = np.empty_like(points)

        def work(rows):
            out[rows] = _quadric_fit(fitted, points[rows], nb[rows, 1:k + 1])[0]

        for_row_chunks(work, n)
        return out

    fitted = quadric_round(points)
    feet = _wide_feet(points, fitted, tree, wide, workers) if wide > k else None
    if feet is None:
        for _ in range(rounds - 1):
            fitted = quadric_round(fitted)
        return fitted
    out = np.empty_like(points)

    def shared_work(rows):
        out[rows] = _quadric_fit(feet, feet[rows], nb[rows, :SHARED_NEIGHBOURS + 1])[0]

    for_row_chunks(shared_work, n)
    return out


def _wide_feet(points, fitted, tree, wide, workers):
    """Step 2 of :func:`denoised_points`: (N, D) float64 feet of ``points`` on the wide fits
    in the chart of their quadric feet ``fitted`` (N, D); None where the surface does not
    allow them (a neighbourhood that is no disc, or a stray foot). ``tree``: a cKDTree of
    ``points``."""
    n = len(points)
    centres = np.arange(0, n, WIDE_STRIDE)
    _, wide_nb = tree.query(points[centres], wide + 1, workers=workers)
    tangents = np.empty((len(centres), points.shape[1], 2))
    reach = np.empty(len(centres))
    coef = np.empty((len(centres), len(_monomials(WIDE_DEGREE)), points.shape[1]))
    scale = np.empty(len(centres))

    def fit_work(rows):
        tangents[rows], chart, turn = _wide_charts(fitted, centres[rows], wide_nb[rows])
        reach[rows] = np.quantile(turn, 0.9, axis=1)  # not the max: one stray foot
        coef[rows], scale[rows] = _wide_fit(points, chart, wide_nb[rows])

    for_row_chunks(fit_work, len(centres), rows=WIDE_CHUNK_ROWS)
    if reach.max() > WIDE_MAX_TURN:
        # a neighbourhood that reaches far around the surface (a thin tube, a tightly curved
        # part) is no disc in the chart. All or nothing: a wide foot among quadric feet sits
        # a fraction of the noise off its neighbours (2 % of a noisy CR3BP cloud's points so
        # placed made it unmeshable)
        return None
    _, own = cKDTree(fitted[centres]).query(fitted, workers=workers)  # each point's centre
    feet = np.empty_like(points)

    def foot_work(rows):
        c = own[rows]
        w = unrolled_chart(fitted[centres[c]], tangents[c], fitted[rows][:, None, :])[0][:, 0]
        feet[rows] = _parametric_feet(points[rows], w / scale[c][:, None], coef[c])

    for_row_chunks(foot_work, n)
    # a wide foot further from the quadric's than the point itself is from the surface is a
    # bad fit (none on the noise cells); all or nothing again
    offset = np.linalg.norm(points - fitted, axis=1)
    stray = np.linalg.norm(feet - fitted, axis=1) > WIDE_STRAY * (offset + np.median(offset))
    if not np.all(np.isfinite(feet)) or stray.any():
        return None
    return feet


@with_one_openblas_thread  # batched 6 x 6 solves: see torus_core._blas
def fold_positions(points, seed=0, tree=None):
    """The positions folds are judged on, and the noise verdict: ``points`` (N, D) float64
    (already in the fold test's metric) when the cloud is not measurably noisy, else their
    :func:`denoised_points`. The pipeline and :func:`torus_core.validation.validate` both use
    this, so that ``torus-mesh check`` judges a mesh as ``mesh`` did. ``tree``: an optional
    cKDTree of ``points`` (the pipeline shares one).

    Returns ((N, D) float64, NoiseEstimate)."""
    noise = estimate_noise(points, seed=seed, tree=tree)
    return (denoised_points(points) if noise.noisy else points), noise
