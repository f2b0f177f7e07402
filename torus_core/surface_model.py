"""The meshed torus as a continuous model: states at any (u, v) of R^2 / Z^2.

Two models of the embedding X: R^2 / Z^2 -> R^D fitted to the N input points (x_i, uv_i):

``linear``
    barycentric interpolation on the mesh triangle whose flat-torus image contains (u, v); exact
    at the vertices, second-order accurate between them.
``smooth``
    a doubly periodic Fourier series X(u, v) = sum c_jk e^{2 pi i (j u + k v)}, |j| <= Ku,
    |k| <= Kv,
    fitted by least squares (:func:`fit_fourier_surface`). The degrees (Ku, Kv) are chosen by the
    error on held-out points. The harmonic (u, v) of the mesh carry discretisation noise (a few
    1e-3 of a turn), which a fit alone only averages; so each point's (u, v) is refined by a
    Gauss-Newton projection onto the fitted surface and the series refitted, a few rounds: the
    points then sit on a smooth map and the residual falls to the data's own accuracy when the
    torus is smooth enough for the degrees the point count supports.

The coefficient arrays are plain float64 arrays, so a model survives a write/read round trip
bit for bit (:func:`model_arrays`, :func:`model_from_arrays`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError

__all__ = ["FourierSurface", "fit_fourier_surface", "fourier_design", "project_to_surface",
           "evaluate_linear", "locate_triangles", "model_arrays", "model_from_arrays",
           "least_squares_coefficients", "gram_factor", "solve_with_gram", "select_degrees",
           "check_uv", "MODEL_ARRAY_PREFIX", "CHUNK_ROWS", "MAX_BASIS"]

#: keys of a model in an NPZ file start with this (then the model's name and a field)
MODEL_ARRAY_PREFIX = "model__"
_TWO_PI = 2.0 * np.pi
CHUNK_ROWS = 8192  # rows of the design matrix built at a time (memory ~ rows * basis * 8 bytes)
MAX_BASIS = 2000  # largest number of Fourier functions per column a fit may use
_KEEP_DESIGN = 12_000_000  # design entries (~100 MB) kept between the solves of one fit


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
    eu = np.exp(2j * np.pi * uv[:, :1] * np.arange(ku + 1))
    ev = np.exp(2j * np.pi * uv[:, 1:] * np.arange(-kv, kv + 1))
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
    diagnostics : dict: fit residuals (RMS and max, 2-norm in the original units), held-out
        error of the chosen degrees, degrees tried, refinement rounds, (u, v) shift per round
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
        """(M, D) float64 states at (M, 2) parameters ``uv`` (turns, any lift)."""
        uv = check_uv(uv)
        out = np.empty((len(uv), self.dimension))
        for a in range(0, len(uv), CHUNK_ROWS):
            rows = slice(a, a + CHUNK_ROWS)
            out[rows] = fourier_design(uv[rows], *self.degrees) @ self.coefficients
        return out

    def tangents(self, uv) -> tuple[np.ndarray, np.ndarray]:
        """dX/du and dX/dv, each (M, D) float64 (per turn)."""
        uv = check_uv(uv)
        return (fourier_design(uv, *self.degrees, derivative=0) @ self.coefficients,
                fourier_design(uv, *self.degrees, derivative=1) @ self.coefficients)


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


def gram_factor(uv, degrees, ridge):
    """Regularised Gram matrix of the Fourier design at ``uv`` (chunked: memory O(basis^2) at
    10^5 points): returns (Cholesky factor, regularisation diagonal)."""
    import scipy.linalg as sla

    ku, kv = degrees
    nb = 1 + 2 * len(_modes(ku, kv))
    gram = np.zeros((nb, nb))
    # small problems keep the design chunks for the solves that follow
    keep = [] if len(uv) * nb <= _KEEP_DESIGN else None
    for a in range(0, len(uv), CHUNK_ROWS):
        m = fourier_design(uv[a:a + CHUNK_ROWS], ku, kv)
        gram += m.T @ m
        if keep is not None:
            keep.append(m)
    reg = _ridge_diagonal(ku, kv, len(uv), ridge)
    gram[np.diag_indices(nb)] += reg
    try:
        return sla.cho_factor(gram, check_finite=False), reg, keep
    except np.linalg.LinAlgError:
        raise InputError(f"the Fourier fit of degrees ({ku}, {kv}) is singular: too few points "
                         "for that many coefficients") from None


def solve_with_gram(factor, uv, degrees, values):
    """Regularised least-squares coefficients (nb, C) of ``values`` (N, C) from the factored
    Gram matrix, with one step of iterative refinement (normal equations square the condition
    number; the refinement restores the accuracy of a QR solve for this well-conditioned
    basis)."""
    import scipy.linalg as sla

    chol, reg, kept = factor

    def design(i, a):
        return kept[i] if kept is not None else fourier_design(uv[a:a + CHUNK_ROWS], *degrees)

    starts = range(0, len(uv), CHUNK_ROWS)
    rhs = np.zeros((len(reg), values.shape[1]))
    for i, a in enumerate(starts):
        rhs += design(i, a).T @ values[a:a + CHUNK_ROWS]
    coef = sla.cho_solve(chol, rhs, check_finite=False)
    corr = -reg[:, None] * coef
    for i, a in enumerate(starts):
        m = design(i, a)
        corr += m.T @ (values[a:a + CHUNK_ROWS] - m @ coef)
    return coef + sla.cho_solve(chol, corr, check_finite=False)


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
            res = (fourier_design(uv[test], *deg) @ c - x[test]) * metric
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


def project_to_surface(surface: FourierSurface, points, uv, iterations: int = 4,
                       max_step: float = 0.02) -> np.ndarray:
    """Foot points on ``surface`` of ``points`` (M, D), by Gauss-Newton in (u, v) from ``uv``
    (M, 2), minimising |metric * (X(u, v) - x)|; steps are capped at ``max_step`` turns.
    Returns the (M, 2) refined parameters (same lift as ``uv``)."""
    uv = np.array(uv, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64)
    w = surface.metric
    for a in range(0, len(uv), CHUNK_ROWS):
        q, x = uv[a:a + CHUNK_ROWS], pts[a:a + CHUNK_ROWS]
        for _ in range(iterations):
            r = (surface.evaluate(q) - x) * w
            tu, tv = surface.tangents(q)
            tu, tv = tu * w, tv * w
            g11, g12, g22 = np.sum(tu * tu, 1), np.sum(tu * tv, 1), np.sum(tv * tv, 1)
            b1, b2 = -np.sum(tu * r, 1), -np.sum(tv * r, 1)
            det = g11 * g22 - g12 * g12
            ok = det > 1e-300
            det = np.where(ok, det, 1.0)
            step = np.column_stack([(g22 * b1 - g12 * b2) / det, (g11 * b2 - g12 * b1) / det])
            step[~ok] = 0.0
            size = np.max(np.abs(step), axis=1, keepdims=True)
            step *= np.minimum(1.0, max_step / np.maximum(size, 1e-300))
            q = q + step
        uv[a:a + CHUNK_ROWS] = q
    return uv


def fit_fourier_surface(points, uv, columns=None, *, degrees=None, refine: int = 4,
                        max_fraction: float = 0.25, ridge: float = 1e-14, seed: int = 0,
                        start_degrees=(4, 4)) -> tuple[FourierSurface, np.ndarray]:
    """Fit a doubly periodic Fourier surface to points with parameters, refining the parameters.

    Parameters
    ----------
    points : (N, D) float64, samples of the torus
    uv : (N, 2) float64 in turns (e.g. :attr:`TorusMesh.uv`)
    degrees : (Ku, Kv) to fix the degrees; default: chosen by held-out error, before and after
        the first refinement
    refine : rounds of "project every point onto the fit, refit" (0: plain least squares)
    max_fraction : largest basis size as a fraction of the (training) point count
    ridge : Tikhonov weight per point (relative; grows with |frequency|^2)

    Returns
    -------
    surface : FourierSurface (its diagnostics hold the residuals)
    uv_refined : (N, 2) float64 in [0, 1), the points' parameters on the fitted surface
    """
    x = np.asarray(points, dtype=np.float64)
    q = check_uv(uv)
    if x.ndim != 2 or len(x) != len(q):
        raise InputError(f"points {x.shape} and uv {q.shape} must have the same number of rows")
    if len(x) < 50:
        raise InputError(f"a surface model needs at least 50 points, got {len(x)}")
    cols = list(columns) if columns is not None else [f"dim_{i}" for i in range(x.shape[1])]
    spread = np.std(x, axis=0)
    metric = 1.0 / np.where(spread > 0, spread, 1.0)
    q = q.copy()
    diag = {"n_points": int(len(x)), "refinement_rounds": int(refine), "uv_shift_rms": []}
    if degrees is None:
        deg, held, tried = select_degrees(q, x, metric, start_degrees, max_fraction, ridge, seed)
        diag["degrees_tried_first"] = tried
    else:
        deg, held = (int(degrees[0]), int(degrees[1])), None
    coef = least_squares_coefficients(q, x, *deg, ridge)
    surface = FourierSurface(deg, coef, cols, metric)
    for rnd in range(int(refine)):
        new = project_to_surface(surface, x, q)
        diag["uv_shift_rms"].append(float(np.sqrt(np.mean(np.sum((new - q) ** 2, 1)))))
        q = new
        if rnd == 0 and degrees is None:
            # the refined parameters are much less noisy: higher degrees may now pay
            deg, held, tried = select_degrees(q, x, metric, deg, max_fraction, ridge, seed)
            diag["degrees_tried_refined"] = tried
        surface = FourierSurface(deg, least_squares_coefficients(q, x, *deg, ridge), cols, metric)
    if refine:
        q = project_to_surface(surface, x, q)  # residuals are then distances to the surface
    res = surface.evaluate(q) - x
    norms = np.linalg.norm(res, axis=1)
    diag.update({"degrees": list(deg), "n_coefficients": int(surface.coefficients.size),
                 "residual_rms": _rms(res), "residual_max": float(norms.max()),
                 "residual_rms_relative": _rms(res) / max(_rms(x - x.mean(0)), 1e-300),
                 "heldout_rms_scaled": held})
    surface.diagnostics = diag
    return surface, np.mod(q, 1.0)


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

