"""The meshed torus as a continuous model: states at any (u, v) of R^2 / Z^2.

Two models of the embedding X: R^2 / Z^2 -> R^D fitted to the N input points (x_i, uv_i):

``linear``
    barycentric interpolation on the mesh triangle whose flat-torus image contains (u, v); exact
    at the vertices, second-order accurate between them.
``smooth``
    a doubly periodic Fourier series X(u, v) = sum c_jk e^{2 pi i (j u + k v)}, |j| <= Ku,
    |k| <= Kv (:func:`fit_fourier_surface`). The harmonic (u, v) of the mesh carry
    discretisation noise (~1e-3 turn), which a least-squares fit at fixed (u, v) only averages;
    so the fit minimises the distances of the points to the surface over the coefficients and
    every point's (u, v) (orthogonal distance regression by variable projection), climbing in
    degree from a low-degree fit so that the parameterisation stays smooth; the degrees are
    chosen by the distance of held-out points.

Fast paths: the Gram matrix from sums of Fourier modes over the points (:func:`fourier_gram`),
separable evaluation and adjoint (:func:`surface_values`, :func:`fourier_adjoint`).

The coefficient arrays are plain float64 arrays, so a model survives a write/read round trip
bit for bit (:func:`model_arrays`, :func:`model_from_arrays`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError

__all__ = ["FourierSurface", "GramFactor", "fit_fourier_surface", "fourier_design",
           "fourier_gram", "fourier_adjoint", "surface_values", "project_to_surface",
           "evaluate_linear", "locate_triangles", "model_arrays", "model_from_arrays",
           "least_squares_coefficients", "gram_factor", "solve_with_gram", "select_degrees",
           "check_uv", "parameter_gap_ratio", "gap_warning", "MODEL_ARRAY_PREFIX",
           "CHUNK_ROWS", "MAX_BASIS", "GAP_RATIO_WARNING"]

#: keys of a model in an NPZ file start with this (then the model's name and a field)
MODEL_ARRAY_PREFIX = "model__"
_TWO_PI = 2.0 * np.pi
CHUNK_ROWS = 8192  # rows of the design matrix built at a time (memory ~ rows * basis * 8 bytes)
MAX_BASIS = 2000  # largest number of Fourier functions per column a fit may use
_KEEP_DESIGN = 12_000_000  # design entries (~100 MB) kept between the products of one fit


# --------------------------------------------------------------------------- Fourier basis

def _modes(ku: int, kv: int) -> np.ndarray:
    """(P, 2) int64 frequency pairs (j, k) of one half-plane: j > 0, or j == 0 and k > 0."""
    j, k = np.meshgrid(np.arange(0, ku + 1), np.arange(-kv, kv + 1), indexing="ij")
    j, k = j.ravel(), k.ravel()
    keep = (j > 0) | ((j == 0) & (k > 0))
    return np.column_stack([j[keep], k[keep]]).astype(np.int64)


def fourier_design(uv, ku: int, kv: int, derivative: int | None = None) -> np.ndarray:
    """Real design matrix of the doubly periodic Fourier basis.

    uv : (M, 2) float64 in turns (any lift; the basis is 1-periodic in both).
    Returns (M, 1 + 2P) float64: the constant, then cos(2 pi (j u + k v)) and
    sin(2 pi (j u + k v)) for the P half-plane modes of :func:`_modes`. ``derivative`` 0 or 1
    gives d/du or d/dv of every column instead (per turn).
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    modes = _modes(ku, kv)
    # e^{2 pi i (j u + k v)} as a product of the 1D exponentials: M (Ku + 2 Kv + 2) complex
    # exponentials instead of M P sines and cosines
    eu, ev = _exponentials(uv, ku, kv)
    flat = modes[:, 0] * (2 * kv + 1) + (modes[:, 1] + kv)
    e = (eu[:, :, None] * ev[:, None, :]).reshape(len(uv), -1)[:, flat]
    out = np.empty((len(uv), 1 + 2 * len(modes)))
    p = len(modes)
    if derivative is None:
        out[:, 0] = 1.0
        out[:, 1:p + 1], out[:, p + 1:] = e.real, e.imag
    else:
        w = _TWO_PI * modes[:, derivative].astype(np.float64)
        out[:, 0] = 0.0
        out[:, 1:p + 1], out[:, p + 1:] = -w * e.imag, w * e.real
    return out


def _exponentials(uv, ku: int, kv: int):
    """e^{2 pi i j u} for j = 0..ku, (M, ku + 1), and e^{2 pi i k v} for k = -kv..kv,
    (M, 2 kv + 1), complex128."""
    # one complex exponential per entry (no powers by repeated products: complex products may
    # round differently from call to call, with or without fused multiply-adds, and model
    # evaluation must give the same bits every time)
    return (np.exp(2j * np.pi * uv[:, :1] * np.arange(ku + 1)),
            np.exp(2j * np.pi * uv[:, 1:] * np.arange(-kv, kv + 1)))


def _complex_coefficients(coef, ku: int, kv: int) -> np.ndarray:
    """(2 kv + 1, ku + 1, C) complex A with X(u, v) = Re sum_jk A[k, j] e^{2 pi i (j u + k v)}
    for real coefficients ``coef`` (1 + 2P, C) in the order of :func:`fourier_design`
    (c cos + s sin = Re[(c - i s) e^{i .}])."""
    modes = _modes(ku, kv)
    p = len(modes)
    a = np.zeros((2 * kv + 1, ku + 1, coef.shape[1]), dtype=np.complex128)
    a[kv, 0] = coef[0]
    a[modes[:, 1] + kv, modes[:, 0]] = coef[1:p + 1] - 1j * coef[p + 1:]
    return a


def surface_values(coef, degrees, uv, tangents: bool = False, reproducible: bool = False):
    """X(u, v) of the Fourier coefficients ``coef`` (1 + 2P, C) at ``uv`` (M, 2): (M, C) float64,
    with ``tangents`` also dX/du and dX/dv (per turn). Separable evaluation (two complex
    matrix products per chunk, no design matrix): the same numbers as
    ``fourier_design(uv, *degrees) @ coef`` up to rounding.

    ``reproducible`` (values only): the same bits on every call, whatever the BLAS threads (a
    threaded BLAS product may round differently from one call to the next): one fixed-order
    sum instead of a matrix product, ~2x slower. Model evaluation uses it, so states survive a
    write/read round trip bit for bit; fits do not need it."""
    ku, kv = int(degrees[0]), int(degrees[1])
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    a = _complex_coefficients(np.asarray(coef, dtype=np.float64), ku, kv)
    c = a.shape[2]
    flat = a.reshape(2 * kv + 1, (ku + 1) * c)
    out = [np.empty((len(uv), c)) for _ in range(3 if tangents else 1)]
    ju = _TWO_PI * 1j * np.arange(ku + 1)
    kvec = _TWO_PI * 1j * np.arange(-kv, kv + 1)
    for s in range(0, len(uv), CHUNK_ROWS):
        eu, ev = _exponentials(uv[s:s + CHUNK_ROWS], ku, kv)
        if reproducible and not tangents:
            out[0][s:s + CHUNK_ROWS] = np.einsum("mk,mj,kjc->mc", ev, eu, a).real
            continue
        b = (ev @ flat).reshape(len(eu), ku + 1, c)
        out[0][s:s + CHUNK_ROWS] = np.einsum("mj,mjc->mc", eu, b).real
        if tangents:
            out[1][s:s + CHUNK_ROWS] = np.einsum("mj,mjc->mc", eu * ju, b).real
            bv = ((ev * kvec) @ flat).reshape(len(eu), ku + 1, c)
            out[2][s:s + CHUNK_ROWS] = np.einsum("mj,mjc->mc", eu, bv).real
    return tuple(out) if tangents else out[0]


def fourier_adjoint(uv, degrees, values) -> np.ndarray:
    """``fourier_design(uv, *degrees).T @ values`` (1 + 2P, C) without the design matrix:
    the sums of ``values`` (M, C) times each basis function, separably."""
    ku, kv = int(degrees[0]), int(degrees[1])
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    z = np.asarray(values, dtype=np.float64).reshape(len(uv), -1)
    c = z.shape[1]
    f = np.zeros(((ku + 1) * c, 2 * kv + 1), dtype=np.complex128)
    for s in range(0, len(uv), CHUNK_ROWS):
        eu, ev = _exponentials(uv[s:s + CHUNK_ROWS], ku, kv)
        zz = z[s:s + CHUNK_ROWS]
        f += (eu[:, :, None] * zz[:, None, :]).reshape(len(eu), -1).T @ ev
    f = f.reshape(ku + 1, c, 2 * kv + 1)
    modes = _modes(ku, kv)
    g = f[modes[:, 0], :, modes[:, 1] + kv]  # (P, C)
    return np.vstack([f[0, :, kv].real[None, :], g.real, g.imag])


def fourier_gram(uv, degrees) -> np.ndarray:
    """``D.T @ D`` for D = ``fourier_design(uv, *degrees)``, (1 + 2P, 1 + 2P) float64.

    Products of Fourier modes are Fourier modes (cos a cos b = (cos(a - b) + cos(a + b)) / 2,
    ...), so the Gram matrix only needs the sums S(m, n) = sum_i e^{2 pi i (m u_i + n v_i)} for
    |m| <= 2 Ku, |n| <= 2 Kv: O(M Ku Kv) work instead of O(M P^2)."""
    ku, kv = int(degrees[0]), int(degrees[1])
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    s = np.zeros((4 * ku + 1, 4 * kv + 1), dtype=np.complex128)
    for a in range(0, len(uv), CHUNK_ROWS):
        q = uv[a:a + CHUNK_ROWS]
        s += (np.exp(2j * np.pi * q[:, :1] * np.arange(-2 * ku, 2 * ku + 1)).T
              @ np.exp(2j * np.pi * q[:, 1:] * np.arange(-2 * kv, 2 * kv + 1)))
    modes = np.vstack([[0, 0], _modes(ku, kv)])  # the constant is the mode (0, 0)

    def sums(m):  # S at integer frequency pairs m (..., 2)
        return s[m[..., 0] + 2 * ku, m[..., 1] + 2 * kv]

    diff = sums(modes[:, None, :] - modes[None, :, :])
    plus = sums(modes[:, None, :] + modes[None, :, :])
    p = len(modes) - 1
    gram = np.empty((1 + 2 * p, 1 + 2 * p))
    cc = 0.5 * (diff.real + plus.real)
    ss = 0.5 * (diff.real - plus.real)
    cs = 0.5 * (plus.imag - diff.imag)  # sum cos(a) sin(b)
    gram[0, 0] = float(len(uv))
    gram[0, 1:p + 1] = gram[1:p + 1, 0] = plus.real[0, 1:]
    gram[0, p + 1:] = gram[p + 1:, 0] = plus.imag[0, 1:]
    gram[1:p + 1, 1:p + 1] = cc[1:, 1:]
    gram[p + 1:, p + 1:] = ss[1:, 1:]
    gram[1:p + 1, p + 1:] = cs[1:, 1:]
    gram[p + 1:, 1:p + 1] = cs[1:, 1:].T
    return gram


@dataclass
class FourierSurface:
    """A doubly periodic Fourier series X(u, v) in R^D.

    Attributes
    ----------
    degrees : (Ku, Kv), highest harmonics in u and in v
    coefficients : (1 + 2P, D) float64, in the column order of :func:`fourier_design`
    columns : list of D str
    metric : (D,) float64, per-column weights of the distance used by the projection
        (1 / spread of each column, so units do not matter)
    diagnostics : dict: fit residuals (RMS and max, 2-norm in the original units; relative to
        the cloud size), held-out distance of the chosen degrees, degrees tried and the path
        climbed
    """

    degrees: tuple
    coefficients: np.ndarray
    columns: list
    metric: np.ndarray
    diagnostics: dict = field(default_factory=dict)

    def __post_init__(self):
        self.degrees = (int(self.degrees[0]), int(self.degrees[1]))
        self.coefficients = np.asarray(self.coefficients, dtype=np.float64)
        self.metric = np.asarray(self.metric, dtype=np.float64)
        self.columns = [str(c) for c in self.columns]

    @property
    def dimension(self) -> int:
        return self.coefficients.shape[1]

    def evaluate(self, uv) -> np.ndarray:
        """(M, D) float64 states at (M, 2) parameters ``uv`` (turns, any lift); the same bits
        on every call (:func:`surface_values` ``reproducible``)."""
        return surface_values(self.coefficients, self.degrees, check_uv(uv), reproducible=True)

    def tangents(self, uv) -> tuple[np.ndarray, np.ndarray]:
        """dX/du and dX/dv, each (M, D) float64 (per turn)."""
        return surface_values(self.coefficients, self.degrees, check_uv(uv), tangents=True)[1:]


def check_uv(uv) -> np.ndarray:
    a = np.asarray(uv, dtype=np.float64)
    if a.ndim == 1 and a.size == 2:
        a = a.reshape(1, 2)
    if a.ndim != 2 or a.shape[1] != 2:
        raise InputError(f"(u, v) must be an (M, 2) array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError("(u, v) contains NaN or infinite values")
    return a


def _ridge_diagonal(ku, kv, n, ridge):
    # Tikhonov weight growing with frequency (a smoothness prior), tiny: it only decides
    # among coefficients the data leave undetermined
    f2 = np.sum(_modes(ku, kv) ** 2, 1).astype(np.float64)
    return ridge * n * (1.0 + np.concatenate([[0.0], f2, f2]))


@dataclass
class GramFactor:
    """Cholesky factor of the regularised Gram matrix of a Fourier design (:func:`gram_factor`).

    cholesky : scipy cho_factor result; regularisation : (1 + 2P,) float64 ridge diagonal;
    degrees : (Ku, Kv)
    """

    cholesky: tuple
    regularisation: np.ndarray
    degrees: tuple


def gram_factor(uv, degrees, ridge) -> GramFactor:
    """Factor the regularised Gram matrix of the Fourier design at ``uv`` (N, 2)
    (:func:`fourier_gram`: O(N Ku Kv) to build, memory O(basis^2))."""
    import scipy.linalg as sla

    ku, kv = int(degrees[0]), int(degrees[1])
    gram = fourier_gram(uv, (ku, kv))
    reg = _ridge_diagonal(ku, kv, len(uv), ridge)
    gram[np.diag_indices(len(reg))] += reg
    try:
        return GramFactor(sla.cho_factor(gram, check_finite=False), reg, (ku, kv))
    except np.linalg.LinAlgError:
        raise InputError(f"the Fourier fit of degrees ({ku}, {kv}) is singular: too few points "
                         "for that many coefficients") from None


def solve_with_gram(factor: GramFactor, uv, degrees, values):
    """Regularised least-squares coefficients (nb, C) of ``values`` (N, C) from the factored
    Gram matrix, with one step of iterative refinement (normal equations square the condition
    number; the refinement restores the accuracy of a QR solve for this well-conditioned
    basis)."""
    import scipy.linalg as sla

    values = np.asarray(values, dtype=np.float64)
    coef = sla.cho_solve(factor.cholesky, fourier_adjoint(uv, degrees, values),
                         check_finite=False)
    corr = (fourier_adjoint(uv, degrees, values - surface_values(coef, degrees, uv))
            - factor.regularisation[:, None] * coef)
    return coef + sla.cho_solve(factor.cholesky, corr, check_finite=False)


def least_squares_coefficients(uv, values, ku, kv, ridge):
    """Least-squares Fourier coefficients of ``values`` (N, C) at ``uv`` (N, 2)."""
    return solve_with_gram(gram_factor(uv, (ku, kv), ridge), uv, (ku, kv), values)


def _rms(e) -> float:
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) if len(e) else float("nan")


def _candidate_degrees(n_train: int, max_fraction: float):
    """Degree pairs (Ku, Kv) whose basis size stays below ``max_fraction`` of the points and
    below MAX_BASIS (Gram matrix and Cholesky cost grow as its square and cube)."""
    limit = min(max_fraction * n_train, MAX_BASIS)
    return lambda ku, kv: (2 * ku + 1) * (2 * kv + 1) <= limit


def select_degrees(uv, x, metric, start, max_fraction, ridge, seed):
    """Greedy search for (Ku, Kv) by held-out error (20 % of the points, fixed seed): from
    ``start``, move to the best of: raise Ku, raise Kv (by ~25 %), or trade one for the other
    at the size limit, while that lowers the held-out error by 2 % or more."""
    rng = np.random.default_rng(seed)
    hold = rng.random(len(uv)) < 0.2
    train, test = ~hold, hold
    fits = _candidate_degrees(int(train.sum()), max_fraction)
    tried = {}

    def err(deg):
        if deg not in tried:
            c = least_squares_coefficients(uv[train], x[train], *deg, ridge)
            res = (surface_values(c, deg, uv[test]) - x[test]) * metric
            tried[deg] = _rms(res)
        return tried[deg]

    best = tuple(int(d) for d in start)
    while not fits(*best) and max(best) > 1:
        best = (max(1, best[0] - 1), max(1, best[1] - 1))
    e_best = err(best)
    while True:
        du, dv = max(1, best[0] // 4), max(1, best[1] // 4)
        steps = [(best[0] + du, best[1]), (best[0], best[1] + dv),
                 (best[0] + du, best[1] - 1), (best[0] - 1, best[1] + dv)]
        options = [(err(d), d) for d in steps if min(d) >= 1 and fits(*d)]
        if not options:
            break
        e, d = min(options)
        if e > 0.98 * e_best:
            break
        best, e_best = d, e
    return best, e_best, {f"{k[0]}x{k[1]}": v for k, v in tried.items()}


def _foot_points(coef, degrees, x, uv, iterations: int = 4, max_step: float = 0.02):
    """Gauss-Newton foot points in (u, v) of ``x`` (M, D) on the surface ``coef`` (both in the
    same, scaled, units), from ``uv`` (M, 2); steps capped at ``max_step`` turns."""
    q = np.array(uv, dtype=np.float64)
    for _ in range(iterations):
        val, tu, tv = surface_values(coef, degrees, q, tangents=True)
        r = val - x
        g11, g12, g22 = np.sum(tu * tu, 1), np.sum(tu * tv, 1), np.sum(tv * tv, 1)
        b1, b2 = -np.sum(tu * r, 1), -np.sum(tv * r, 1)
        det = g11 * g22 - g12 * g12
        ok = det > 1e-300
        det = np.where(ok, det, 1.0)
        step = np.column_stack([(g22 * b1 - g12 * b2) / det, (g11 * b2 - g12 * b1) / det])
        step[~ok] = 0.0
        size = np.max(np.abs(step), axis=1, keepdims=True)
        q += step * np.minimum(1.0, max_step / np.maximum(size, 1e-300))
        if len(size) and float(size.max()) < 1e-13:  # converged to rounding: stop early
            break
    return q


def project_to_surface(surface: FourierSurface, points, uv, iterations: int = 4,
                       max_step: float = 0.02) -> np.ndarray:
    """Foot points on ``surface`` of ``points`` (M, D), by Gauss-Newton in (u, v) from ``uv``
    (M, 2), minimising |metric * (X(u, v) - x)|; steps are capped at ``max_step`` turns.
    Returns the (M, 2) refined parameters (same lift as ``uv``)."""
    w = surface.metric
    return _foot_points(surface.coefficients * w, surface.degrees,
                        np.asarray(points, dtype=np.float64) * w, check_uv(uv), iterations,
                        max_step)


def _orthogonal_step(coef, degrees, x, q, factor: GramFactor, cg_iterations: int):
    """One variable-projection (Gauss-Newton) step of the orthogonal-distance fit.

    With every point at its foot point q_i, the residual r_i = X(q_i) - x_i is normal to the
    surface, and eliminating the parameter corrections leaves a least-squares problem for the
    coefficient change dC alone in which each point only weighs the normal part of
    D_i dC (D_i: its design row): min sum_i |N_i (r_i + D_i dC)|^2 + ridge, N_i the projector on
    the normal space at q_i. Solved by conjugate gradients preconditioned with the plain Gram
    matrix; the tangential (reparameterisation) directions are singular in it, and the
    truncated iteration leaves them nearly alone: the parameterisation stays the smooth one
    the fit started from. Arrays in scaled units; returns the new coefficients."""
    import scipy.linalg as sla

    val, tu, tv = surface_values(coef, degrees, q, tangents=True)
    g11, g12, g22 = np.sum(tu * tu, 1), np.sum(tu * tv, 1), np.sum(tv * tv, 1)
    det = np.maximum(g11 * g22 - g12 * g12, 1e-300)

    def normal(y):  # (N, D) -> its part normal to the tangent plane at each point
        a, b = np.sum(tu * y, 1), np.sum(tv * y, 1)
        return (y - ((g22 * a - g12 * b) / det)[:, None] * tu
                - ((g11 * b - g12 * a) / det)[:, None] * tv)

    reg = factor.regularisation[:, None]
    if len(q) * len(reg) <= _KEEP_DESIGN:
        design = fourier_design(q, *degrees)
        forward, adjoint = (lambda c: design @ c), (lambda y: design.T @ y)
    else:
        forward = lambda c: surface_values(c, degrees, q)  # noqa: E731
        adjoint = lambda y: fourier_adjoint(q, degrees, y)  # noqa: E731
    rhs = -(adjoint(normal(val - x)) + reg * coef)
    d = np.zeros_like(coef)
    res = rhs
    z = sla.cho_solve(factor.cholesky, res, check_finite=False)
    p, rz = z, float(np.sum(res * z))
    rz0 = rz
    for _ in range(int(cg_iterations)):
        if rz <= 1e-24 * rz0 or rz <= 0.0:
            break
        ap = adjoint(normal(forward(p))) + reg * p
        alpha = rz / float(np.sum(p * ap))
        d = d + alpha * p
        res = res - alpha * ap
        z = sla.cho_solve(factor.cholesky, res, check_finite=False)
        rz, rz_old = float(np.sum(res * z)), rz
        p = z + (rz / rz_old) * p
    return coef + d


def _fit_at_degrees(x, q, degrees, rounds, ridge, cg_iterations, coef=None):
    """Coefficients at ``degrees`` and refined parameters (scaled units): least squares at the
    current parameters, then ``rounds`` of (foot points, orthogonal step), then foot points."""
    factor = gram_factor(q, degrees, ridge)
    if coef is None:
        coef = solve_with_gram(factor, q, degrees, x)
    for _ in range(int(rounds)):
        q = _foot_points(coef, degrees, x, q)
        coef = _orthogonal_step(coef, degrees, x, q, factor, cg_iterations)
    if rounds:
        q = _foot_points(coef, degrees, x, q)
    return coef, q


def _reseed_far_points(coef, degrees, x, q, factor: float = 10.0) -> int:
    """Restart misplaced parameters: a point whose distance from the surface at its foot point
    exceeds ``factor`` times the median (its harmonic (u, v) is in the wrong place: a fold or a
    bad vertex of the mesh) restarts from the nearest node of a fine grid on the surface, and
    keeps that foot point when it is four times closer. Modifies ``q`` (N, 2) in place; returns the number
    of points moved and the (K,) indices of the points still far."""
    from scipy.spatial import cKDTree

    foot = _foot_points(coef, degrees, x, q)
    dist = np.linalg.norm(surface_values(coef, degrees, foot) - x, axis=1)
    far = np.flatnonzero(dist > factor * np.median(dist))
    if not len(far):
        return 0, far
    nu, nv = (max(64, 8 * (int(k) + 1)) for k in degrees)
    g = np.column_stack([np.repeat(np.arange(nu) / nu, nv), np.tile(np.arange(nv) / nv, nu)])
    _, node = cKDTree(surface_values(coef, degrees, g)).query(x[far])
    start = _foot_points(coef, degrees, x[far], g[node], iterations=8)
    new = np.linalg.norm(surface_values(coef, degrees, start) - x[far], axis=1)
    better = new < 0.25 * dist[far]  # much closer: not just another spot of a rough fit
    q[far[better]] = start[better]
    return int(better.sum()), far[new > factor * np.median(dist)]


def _distance_rms(coef, degrees, x, q):
    """RMS distance (scaled units) of points ``x`` at foot points ``q`` from the surface."""
    return _rms(surface_values(coef, degrees, q) - x)


#: each step of the degree climb raises Ku or Kv by about 1 / _DEGREE_GROWTH (smaller steps keep
#: the parameterisation smoother, larger ones are faster; 3 measured as a good trade)
_DEGREE_GROWTH = 3


def _degree_steps(deg, fits):
    """The next candidate degrees after ``deg`` that ``fits`` the size limit."""
    ku, kv = deg
    steps = [(ku + max(1, ku // _DEGREE_GROWTH), kv), (ku, kv + max(1, kv // _DEGREE_GROWTH))]
    return [d for d in steps if fits(*d)]


def fit_fourier_surface(points, uv, columns=None, *, degrees=None, refine: int = 1,
                        max_fraction: float = 0.6, ridge: float = 1e-14, seed: int = 0,
                        start_degrees=(4, 3), cg_iterations: int = 15,
                        max_search_points: int = 5000,
                        max_fit_points: int = 20000) -> tuple[FourierSurface, np.ndarray]:
    """Fit a doubly periodic Fourier surface to points whose parameters are only approximate.

    The mesh's harmonic (u, v) carry discretisation noise (~1e-3 turn). The fit minimises the
    distance of the points to the surface over the coefficients and every point's (u, v)
    (orthogonal distance regression, :func:`_orthogonal_step`), and it climbs in degree from
    ``start_degrees``: a low-degree fit averages the noise away into a smooth
    parameterisation, and each higher degree starts from the previous one's foot points, so
    the parameterisation stays smooth and the series converges fast (starting at high degree,
    the noise would be frozen into the parameterisation at every frequency). Each step raises
    Ku or Kv by ~33 %, whichever lowers the distance of 20 % held-out points (projected onto the
    fit of the others) more, while that gains 5 % or more.

    Parameters
    ----------
    points : (N, D) float64, samples of the torus
    uv : (N, 2) float64 in turns (e.g. :attr:`TorusMesh.uv`)
    degrees : (Ku, Kv) to fix the final degrees (no held-out search; the climb is then a fixed
        schedule up to them)
    refine : orthogonal-distance rounds per degree (0: plain least squares at ``uv``)
    max_fraction : largest basis size as a fraction of the (training) point count
    ridge : Tikhonov weight per point (relative; grows with |frequency|^2)
    max_search_points, max_fit_points : above these counts the degree search, and the final
        fit, use a random subset (the other points are only projected onto the result)

    Returns
    -------
    surface : FourierSurface (its diagnostics hold the residuals)
    uv_refined : (N, 2) float64 in [0, 1), the points' parameters on the fitted surface
    """
    x = np.asarray(points, dtype=np.float64)
    q = check_uv(uv).copy()
    if x.ndim != 2 or len(x) != len(q):
        raise InputError(f"points {x.shape} and uv {q.shape} must have the same number of rows")
    if len(x) < 50:
        raise InputError(f"a surface model needs at least 50 points, got {len(x)}")
    cols = list(columns) if columns is not None else [f"dim_{i}" for i in range(x.shape[1])]
    spread = np.std(x, axis=0)
    metric = 1.0 / np.where(spread > 0, spread, 1.0)
    xs = x * metric
    n = len(x)
    rng = np.random.default_rng(seed)
    diag = {"n_points": int(n), "refinement_rounds": int(refine)}
    held = None
    if not refine:
        deg = tuple(int(d) for d in degrees) if degrees is not None else None
        if deg is None:
            deg, held, tried = select_degrees(q, x, metric, start_degrees, max_fraction, ridge,
                                              seed)
            diag["degrees_tried"] = tried
        coef = least_squares_coefficients(q, xs, *deg, ridge)
    else:
        search = (np.sort(rng.choice(n, max_search_points, replace=False))
                  if n > max_search_points else np.arange(n))
        hold = np.zeros(n, bool)
        if degrees is None:
            hold[search[rng.random(len(search)) < 0.2]] = True
        train = np.setdiff1d(search, np.flatnonzero(hold))
        fits = _candidate_degrees(len(train), max_fraction)
        deg = tuple(int(d) for d in start_degrees)
        if degrees is not None:
            deg = (min(deg[0], int(degrees[0])), min(deg[1], int(degrees[1])))
        while not fits(*deg) and max(deg) > 1:
            deg = (max(1, deg[0] - 1), max(1, deg[1] - 1))
        # misplaced parameters first, against plain least squares at the lowest degrees (an
        # orthogonal fit would bend the surface and its parameterisation towards them)
        moved, far = 0, np.zeros(0, np.int64)
        for _ in range(3):
            use = np.setdiff1d(train, far)
            coef = least_squares_coefficients(q[use], xs[use], *deg, ridge)
            m, far = _reseed_far_points(coef, deg, xs, q)
            moved += m
            if not m:
                break
        # points still far from the surface stay out of the fit (projected at the end)
        hold[far] = False
        train = np.setdiff1d(train, far)
        diag["parameters_reseeded"], diag["points_left_out"] = moved, int(len(far))
        coef, q[train] = _fit_at_degrees(xs[train], q[train], deg, refine, ridge,
                                         cg_iterations)
        path = [list(deg)]
        if degrees is None:
            q[hold] = _foot_points(coef, deg, xs[hold], q[hold])
            held = _distance_rms(coef, deg, xs[hold], q[hold])
            tried = {f"{deg[0]}x{deg[1]}": held}
            while True:
                options = []
                for d in _degree_steps(deg, fits):
                    c, qt = _fit_at_degrees(xs[train], q[train], d, refine, ridge,
                                            cg_iterations)
                    qh = _foot_points(c, d, xs[hold], q[hold])
                    e = _distance_rms(c, d, xs[hold], qh)
                    tried[f"{d[0]}x{d[1]}"] = e
                    options.append((e, d, c, qt, qh))
                if not options:
                    break
                e, d, c, qt, qh = min(options, key=lambda o: o[0])
                if not e < 0.95 * held:
                    break
                deg, held, coef, q[train], q[hold] = d, e, c, qt, qh
                path.append(list(deg))
            diag["degrees_tried"] = tried
        else:
            target = (int(degrees[0]), int(degrees[1]))
            while deg != target:
                deg = (min(target[0], deg[0] + max(1, deg[0] // _DEGREE_GROWTH)),
                       min(target[1], deg[1] + max(1, deg[1] // _DEGREE_GROWTH)))
                coef, q[train] = _fit_at_degrees(xs[train], q[train], deg, refine, ridge,
                                                 cg_iterations)
                path.append(list(deg))
        diag["degree_path"] = path
        # every point onto the last fit, then the final coefficients from (up to
        # max_fit_points of) all points but the misplaced ones
        rest = np.setdiff1d(np.arange(n), train)
        q[rest] = _foot_points(coef, deg, xs[rest], q[rest])
        final = np.setdiff1d(np.arange(n), far)
        if len(final) > max_fit_points:
            final = np.sort(rng.choice(final, max_fit_points, replace=False))
        coef, q[final] = _fit_at_degrees(xs[final], q[final], deg, refine, ridge,
                                         cg_iterations, coef=None)
        others = np.setdiff1d(np.arange(n), final)
        q[others] = _foot_points(coef, deg, xs[others], q[others])
    surface = FourierSurface(deg, coef / metric, cols, metric)
    res = surface.evaluate(q) - x
    norms = np.linalg.norm(res, axis=1)
    diag.update({"degrees": list(deg), "n_coefficients": int(surface.coefficients.size),
                 "residual_rms": _rms(res), "residual_max": float(norms.max()),
                 "residual_rms_relative": _rms(res) / max(_rms(x - x.mean(0)), 1e-300),
                 "heldout_rms_scaled": held})
    surface.diagnostics = diag
    return surface, np.mod(q, 1.0)


#: parameter_gap_ratio above which the smooth model is unreliable between the points (measured:
#: <= 1.15 on well-sampled CR3BP tori, where it is accurate to ~1e-10; >= 1.9 on clouds of few,
#: far-apart trajectory strands, where no model resolves the harmonics across them)
GAP_RATIO_WARNING = 1.5


def parameter_gap_ratio(uv, grid: int = 128) -> float:
    """How unevenly the points cover the parameter torus: the 99th percentile, over a
    ``grid`` x ``grid`` lattice of (u, v), of the distance to the nearest point's (u, v), divided
    by the mean spacing 1 / sqrt(N). ~1 for an even cover; large when the points leave gaps
    (e.g. trajectory strands far apart), where a smooth model can only extrapolate."""
    from scipy.spatial import cKDTree

    q = np.mod(check_uv(uv), 1.0)
    tree = cKDTree(np.minimum(q, np.nextafter(1.0, 0.0)), boxsize=1.0)
    g = (np.arange(grid) + 0.5) / grid
    lattice = np.column_stack([np.repeat(g, grid), np.tile(g, grid)])
    dist, _ = tree.query(lattice)
    return float(np.percentile(dist, 99) * np.sqrt(len(q)))


def gap_warning(ratio: float) -> str | None:
    """The message for a :func:`parameter_gap_ratio` above :data:`GAP_RATIO_WARNING`."""
    if ratio <= GAP_RATIO_WARNING:
        return None
    return (f"the points leave gaps in (u, v) ({ratio:.1f} times the mean spacing): between "
            "them the smooth model is unreliable (sample more points, or more and shorter "
            "trajectory arcs)")


# --------------------------------------------------------------------------- linear model

def _face_uv(faces, uv):
    """(F, 3, 2): each face's (u, v) unwrapped next to its first vertex (one flat-torus lift)."""
    fu = uv[faces]
    d = fu - fu[:, :1]
    return fu[:, :1] + (d - np.round(d))


def locate_triangles(faces, uv, query, k: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Mesh triangle containing each query parameter, and its barycentric coordinates.

    faces : (F, 3) int64; uv : (N, 2) vertex parameters in turns; query : (M, 2).
    Candidates are the k faces with the nearest centroids on the periodic unit square (4 k, then
    16 k for queries none of them contains: triangles can be long in (u, v)); the one with the
    largest smallest barycentric coordinate wins (>= 0 inside). Returns (M,) int64 faces and
    (M, 3) float64 weights.
    """
    from scipy.spatial import cKDTree

    q = np.mod(check_uv(query), 1.0)
    tri = _face_uv(np.asarray(faces, np.int64), np.asarray(uv, np.float64))
    cent = np.mod(tri.mean(1), 1.0)
    tree = cKDTree(np.minimum(cent, np.nextafter(1.0, 0.0)), boxsize=1.0)
    face = np.zeros(len(q), np.int64)
    lam = np.full((len(q), 3), -np.inf)
    todo = np.arange(len(q))
    for kk in (k, 4 * k, 16 * k):
        kk = min(kk, len(tri))
        f, l3 = _best_candidate(tri, tree, q[todo], kk)
        better = l3.min(1) > lam[todo].min(1)
        face[todo[better]], lam[todo[better]] = f[better], l3[better]
        todo = todo[lam[todo].min(1) < -1e-12]
        if not len(todo) or kk == len(tri):
            break
    return face, lam


def _best_candidate(tri, tree, q, k):
    """Among the k nearest-centroid faces of each query, the one containing it best."""
    _, cand = tree.query(q, k=k)
    cand = cand.reshape(len(q), k)
    a, b, c = tri[cand, 0], tri[cand, 1], tri[cand, 2]  # (M, k, 2)
    p = q[:, None, :]
    p = p - np.round(p - a)  # the image of the query next to the candidate's first vertex
    e1, e2, ep = b - a, c - a, p - a
    det = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    det = np.where(det == 0, 1e-300, det)
    l1 = (ep[..., 0] * e2[..., 1] - ep[..., 1] * e2[..., 0]) / det
    l2 = (e1[..., 0] * ep[..., 1] - e1[..., 1] * ep[..., 0]) / det
    lam = np.stack([1 - l1 - l2, l1, l2], axis=-1)
    best = np.argmax(lam.min(-1), axis=1)
    rows = np.arange(len(q))
    return cand[rows, best], lam[rows, best]


def evaluate_linear(vertices, faces, uv, query) -> np.ndarray:
    """(M, D) barycentric interpolation of ``vertices`` on the mesh at parameters ``query``."""
    f, lam = locate_triangles(faces, uv, query)
    v = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, np.int64)[f]]  # (M, 3, D)
    return np.einsum("mk,mkd->md", lam, v)


# --------------------------------------------------------------------------- storage

def model_arrays(name: str, surface: FourierSurface) -> dict:
    """Arrays that store ``surface`` in an NPZ file under ``model__NAME__*`` keys."""
    import json

    p = f"{MODEL_ARRAY_PREFIX}{name}__"
    return {p + "degrees": np.asarray(surface.degrees, dtype=np.int64),
            p + "coefficients": surface.coefficients, p + "metric": surface.metric,
            p + "columns": np.array(surface.columns, dtype=str),
            p + "diagnostics": np.array(json.dumps(
                surface.diagnostics, default=lambda o: getattr(o, "tolist", o.__str__)()))}


def model_from_arrays(arrays) -> dict:
    """Models stored by :func:`model_arrays`: {name: FourierSurface} from a mapping of arrays
    (an open NPZ file or a dict)."""
    import json

    out = {}
    for key in arrays:
        if key.startswith(MODEL_ARRAY_PREFIX) and key.endswith("__coefficients"):
            name = key[len(MODEL_ARRAY_PREFIX):-len("__coefficients")]
            p = f"{MODEL_ARRAY_PREFIX}{name}__"
            out[name] = FourierSurface(
                tuple(np.asarray(arrays[p + "degrees"]).tolist()), np.asarray(arrays[key]),
                [str(c) for c in arrays[p + "columns"]], np.asarray(arrays[p + "metric"]),
                json.loads(str(arrays[p + "diagnostics"])))
    return out

