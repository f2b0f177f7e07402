"""Conjugate gradients with a smoothed-aggregation multigrid preconditioner, for the large
symmetric positive definite Laplacian systems of :func:`torus_core.one_forms.solve_laplacian`.

A direct factorization of a graph Laplacian on a surface grows faster than its size: SuperLU
takes ~1.4 s at 10^5 unknowns and ~50 s at 10^6 (the mesh's cotangent Laplacian, 7 nonzeros a
row; the kNN graph's, 12 a row, is slower still). Conjugate gradients only need products with
the matrix; preconditioned by one multigrid V-cycle they converge in 15-30 iterations at any
size, so the cost grows linearly (measured: 10^5 unknowns ~1 s, 10^6 ~15-25 s on one loaded
core, against ~50 s and more for SuperLU). PARDISO (the optional ``fast`` extra) is faster
still and is used when installed.

The hierarchy is built from the matrix alone (no coordinates):

* aggregates: a maximal independent set of the matrix graph (Luby's rounds, random priorities
  from a fixed seed) and every other vertex joined to its most strongly connected neighbour in
  the set, ~5-7 vertices each;
* prolongation: the aggregates' indicator smoothed by one damped Jacobi step,
  ``P = (I - 2/3 D^-1 A) T``; the coarse matrix is ``P^T A P`` (still SPD);
* down to :data:`COARSE_SIZE` unknowns, solved by SuperLU.

The V-cycle uses damped Jacobi sweeps before and after the coarse correction (the same number
each way, so the preconditioner is symmetric, as CG needs).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

__all__ = ["COARSE_SIZE", "SMOOTHING", "MultigridPreconditioner", "CGResult",
           "conjugate_gradients", "multigrid_solve"]

#: The hierarchy stops coarsening below this many unknowns (a direct solve there).
COARSE_SIZE = 2000
#: Damping of the Jacobi smoother and of the prolongation smoothing (about 4 / (3 rho(D^-1 A))
#: with rho ~ 2 for Laplacians).
SMOOTHING = 2.0 / 3.0
#: Jacobi sweeps before and after each coarse correction.
SWEEPS = 2


def _neighbour_max(graph, value):
    """(n,) max of ``value`` over each row's neighbours in the CSR ``graph``, -inf when none."""
    out = np.full(graph.shape[0], -np.inf)
    has = np.diff(graph.indptr) > 0
    if has.any():
        out[has] = np.maximum.reduceat(value[graph.indices], graph.indptr[:-1][has])
    return out


def _aggregates(a, rng):
    """(n, c) CSR indicator of the aggregates of the SPD matrix ``a`` (module docstring)."""
    n = a.shape[0]
    g = a.tocsr(copy=True)
    g.setdiag(0)
    g.eliminate_zeros()
    prio = rng.random(n)
    state = np.zeros(n, np.int8)  # 0 undecided, 1 in the independent set, -1 next to it
    while (state == 0).any():
        open_ = state == 0
        new = open_ & (prio > _neighbour_max(g, np.where(open_, prio, -np.inf)))
        state[new] = 1
        covered = (g @ new.astype(np.float64)) != 0
        state[covered & (state == 0)] = -1
    root = np.flatnonzero(state == 1)
    rid = np.full(n, -1, np.int64)
    rid[root] = np.arange(len(root))
    agg = rid.copy()
    # every other vertex has a neighbour in the (maximal) set: join the strongest one
    rows = np.repeat(np.arange(n), np.diff(g.indptr))
    strength = np.where(state[g.indices] == 1, np.abs(g.data), -1.0)
    order = np.lexsort((strength, rows))
    last = order[np.r_[np.flatnonzero(np.diff(rows[order])), len(order) - 1]] if len(order) \
        else np.zeros(0, np.int64)
    r = rows[last]
    join = (strength[last] > 0) & (agg[r] < 0)
    agg[r[join]] = rid[g.indices[last[join]]]
    alone = agg < 0  # isolated vertices (no off-diagonal entry): an aggregate each
    agg[alone] = len(root) + np.arange(int(alone.sum()))
    return sp.csr_matrix((np.ones(n), (np.arange(n), agg)), shape=(n, int(agg.max()) + 1))


class MultigridPreconditioner:
    """One smoothed-aggregation V-cycle as an approximate inverse of the SPD matrix ``a``.

    ``a`` : (n, n) sparse SPD (a graph Laplacian with one row and column removed);
    calling the instance on (n, k) float64 residuals returns (n, k) float64 corrections.
    """

    def __init__(self, a, seed=0):
        rng = np.random.default_rng(seed)
        self.levels = []  # (matrix, damped inverse diagonal (m, 1), prolongation)
        a = sp.csr_matrix(a)
        while a.shape[0] > COARSE_SIZE:
            dinv = 1.0 / a.diagonal()
            t = _aggregates(a, rng)
            if t.shape[1] > 0.8 * a.shape[0]:  # no longer coarsening: solve here
                break
            p = (t - sp.diags(SMOOTHING * dinv) @ (a @ t)).tocsr()
            self.levels.append((a, SMOOTHING * dinv[:, None], p, p.T.tocsr()))
            a = (p.T @ (a @ p)).tocsr()
        self.coarse = splu(sp.csc_matrix(a), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options={"SymmetricMode": True})

    def __call__(self, r):
        return self._cycle(0, r)

    def _cycle(self, level, b):
        if level == len(self.levels):
            return self.coarse.solve(b)
        a, w, p, pt = self.levels[level]
        x = w * b
        for _ in range(SWEEPS - 1):
            x += w * (b - a @ x)
        x += p @ self._cycle(level + 1, pt @ (b - a @ x))
        for _ in range(SWEEPS):
            x += w * (b - a @ x)
        return x


@dataclass(frozen=True)
class CGResult:
    """values (n, k) float64; iterations; converged: every column reached the tolerance."""

    values: np.ndarray
    iterations: int
    converged: bool


def conjugate_gradients(a, b, precondition, rtol=1e-10, maxiter=300) -> CGResult:
    """Preconditioned conjugate gradients on the k columns of ``b`` (n, k) at once (each
    column its own step lengths), from zero, until ``|r| <= rtol |b|`` in every column."""
    x = np.zeros_like(b)
    r = b.copy()
    target = rtol * np.linalg.norm(b, axis=0)
    z = precondition(r)
    p = z.copy()
    rz = np.einsum("ij,ij->j", r, z)
    for it in range(maxiter + 1):
        if np.all(np.linalg.norm(r, axis=0) <= target):
            return CGResult(x, it, True)
        if it == maxiter:
            break
        q = a @ p
        pq = np.einsum("ij,ij->j", p, q)
        alpha = np.divide(rz, pq, out=np.zeros_like(rz), where=pq > 0)
        x += alpha * p
        r -= alpha * q
        z = precondition(r)
        rz_new = np.einsum("ij,ij->j", r, z)
        p = z + np.divide(rz_new, rz, out=np.zeros_like(rz), where=rz > 0) * p
        rz = rz_new
    return CGResult(x, maxiter, False)


def multigrid_solve(a, b, rtol=1e-10, maxiter=300) -> CGResult:
    """Solve the SPD system ``a x = b`` ((n, n) sparse, (n, k) float64) by conjugate gradients
    preconditioned with :class:`MultigridPreconditioner`. ``converged`` False (e.g. a singular
    matrix of a disconnected graph) tells the caller to use a direct solver instead."""
    a = sp.csr_matrix(a)
    b = np.ascontiguousarray(b, dtype=np.float64)
    if not np.isfinite(b).all():
        return CGResult(np.full_like(b, np.nan), 0, False)
    return conjugate_gradients(a, b, MultigridPreconditioner(a), rtol, maxiter)
