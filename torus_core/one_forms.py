"""Stage 3: two harmonic one-forms on the neighbour graph (closedness + co-closedness).

A discrete one-form assigns a number to every directed edge, ``omega(i -> j) = -omega(j -> i)``;
``omega[e]`` is the value on edge ``e = (a, b)`` taken from a to b.

* Closedness (paper Eq. 11): the sum of omega around every null-homologous cycle of the minimum
  cycle basis is 0, so omega integrates to a function on any disk-like patch.
* Normalisation: omega has period 1 on one non-trivial cycle and 0 on the other (and vice versa
  for the second form), so integrating gives coordinates on the flat torus R^2 / Z^2.
* Co-closedness (paper Eq. 9): at every vertex i, ``sum_j w_ij omega(i -> j) = 0`` with positive
  convex weights ``w_ij`` (rows sum to 1).

Closedness and normalisation are imposed exactly: omega = omega0 + d f, where omega0 is one
closed form with the right periods (zero on the edges of a spanning tree, so it is found by one
sparse solve over the non-tree edges) and f is a vertex function. Co-closedness then is one
sparse symmetric positive semi-definite solve for f (a weighted graph Laplacian); the system is
consistent, so this is the least-squares solution with zero residual.

Weights: uniform weights place each point at the plain average of its neighbours, which
collapses close pairs onto one parameter location and bends the map where density varies
(measured on the Clifford torus: 3 to 5 times the distortion of the weights below). We start
from mean value coordinates (Floater 2003) in each vertex's tangent plane: neighbours are
projected onto the local PCA plane, sorted by angle, and ``w_ij ~ (tan(a_{j-1}/2) + tan(a_j/2))
/ r_j``; they are positive and reproduce linear functions, so they follow the local geometry
(angular gaps are capped just below pi so a vertex on the rim of its neighbourhood still gets
positive weights). They are symmetrised, ``s_ij = (w_ij + w_ji) / 2``, so co-closedness is
exactly solvable; at vertex i it holds with the convex weights ``s_ij / sum_j s_ij``.

The graph map is then only a first approximation: :func:`harmonic_on_mesh` recomputes the
harmonic map in the same cohomology class on the first triangle mesh with cotangent weights,
which removes the noise a random kNN graph leaves at the scale of the point spacing.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order
from scipy.sparse.linalg import splu

from ._chunks import for_row_chunks
from .errors import NotATorusError, TorusMeshError
from .multigrid import multigrid_solve
from .parameterization import wrapped_differences
from .topology import mesh_edges, sorted_distinct_edges

__all__ = ["mean_value_weights", "spanning_tree", "graph_laplacian", "PARDISO_MIN_UNKNOWNS",
           "MULTIGRID_MIN_UNKNOWNS", "LaplacianSolution", "solve_laplacian",
           "solve_graph_laplacian", "pinned_laplacian", "LaplacianAnalysis",
           "PreparedLaplacian", "prepare_graph_laplacian",
           "analyse_graph_laplacian",
           "EARLY_ANALYSIS_MIN_UNKNOWNS",
           "PARDISO_ORDERINGS", "MINIMUM_DEGREE_MAX_UNKNOWNS",
           "pardiso_ordering", "spd_lu", "pardiso_solver",
           "closed_form_with_periods", "symmetric_edge_weights", "coclosed_representative",
           "harmonic_one_forms", "cotangent_weights", "harmonic_on_mesh"]

_MAX_GAP = 0.95 * np.pi


def mean_value_weights(offsets2d, nbr):
    """Normalised mean value coordinates of every vertex w.r.t. its neighbours.

    Parameters
    ----------
    offsets2d : (n, m, 2) float64 neighbour offsets in the tangent planes
        (:func:`torus_core.graph.tangent_planes`)
    nbr : (n, m) int64 neighbour table padded with -1

    Returns (n, m) float64 weights aligned with ``nbr``, rows summing to 1, 0 at padding.
    """
    out = np.empty(nbr.shape)
    for_row_chunks(lambda rows: out.__setitem__(rows, _mvc_rows(offsets2d[rows], nbr[rows])),
                   len(nbr))
    return out


def _mvc_rows(offsets2d, nbr):
    valid = nbr >= 0
    n, m, _ = offsets2d.shape
    theta = np.arctan2(offsets2d[..., 1], offsets2d[..., 0])
    theta = np.where(valid, theta, np.inf)
    order = np.argsort(theta, axis=1)
    th = np.take_along_axis(theta, order, axis=1)
    r = np.sqrt(np.einsum("nkj,nkj->nk", offsets2d, offsets2d))
    r = np.take_along_axis(r, order, axis=1)
    deg = valid.sum(axis=1)
    j = np.arange(m)[None, :]
    nxt = np.where(j + 1 < deg[:, None], j + 1, 0)
    th_next = np.take_along_axis(th, nxt, axis=1)
    gap = np.where(j + 1 < deg[:, None], th_next - th, th_next + 2 * np.pi - th)  # after j
    sorted_valid = j < deg[:, None]
    gap = np.where(sorted_valid, np.clip(gap, 0.0, _MAX_GAP), 0.0)
    prv = np.where(j > 0, j - 1, deg[:, None] - 1)
    gap_before = np.take_along_axis(gap, prv, axis=1)
    t = np.tan(gap / 2) + np.tan(gap_before / 2)
    w_sorted = np.where(sorted_valid, t / np.maximum(r, 1e-300), 0.0)
    w = np.zeros_like(w_sorted)
    np.put_along_axis(w, order, w_sorted, axis=1)
    s = w.sum(axis=1, keepdims=True)
    return w / np.where(s > 0, s, 1.0)


def spanning_tree(n, edges, root=0, table=None):
    """BFS spanning tree. Returns (parent (n,) int64 with parent[root] == root, order (n,)
    int64 BFS order, tree_edge (n,) int64 edge id of x -> parent[x], -1 at the root).

    ``table``: the graph's (neighbours, edge ids), each (n, m) int64 padded with -1
    (:func:`torus_core.graph.neighbour_table`), when the caller has it: each vertex's tree
    edge is then read from its own row (a scan of the table, where a binary search of all
    edge keys missed the cache: 0.5 s at 10^6 points).
    """
    e = np.asarray(edges, dtype=np.int64)
    ordered = sorted_distinct_edges(n, e)
    if ordered:  # a kNN graph's edges: each in row a, in order, is the CSR itself
        indptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(e[:, 0], minlength=n), out=indptr[1:])
        g = sp.csr_matrix((np.ones(len(e), np.int8), e[:, 1], indptr), shape=(n, n))
    else:
        g = sp.csr_matrix((np.ones(len(e), np.int8), (e[:, 0], e[:, 1])), shape=(n, n))
    order, pred = breadth_first_order(g, root, directed=False, return_predecessors=True)
    parent = pred.astype(np.int64)
    parent[root] = root
    nz = np.arange(n) != root
    tree_edge = np.full(n, -1, np.int64)
    if table is not None:
        nbr, edge_id = table
        at = np.argmax(nbr == parent[:, None], axis=1)  # the parent's column in each row
        tree_edge[nz] = edge_id[np.arange(n), at][nz]
        return parent, order.astype(np.int64), tree_edge
    # edge id of (x, parent[x]) by binary search in the sorted undirected edge keys
    want = np.minimum(np.arange(n), parent) * n + np.maximum(np.arange(n), parent)
    if ordered:
        tree_edge[nz] = np.searchsorted(e[:, 0] * n + e[:, 1], want[nz])
    else:
        key = np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])
        by_key = np.argsort(key, kind="stable")
        tree_edge[nz] = by_key[np.searchsorted(key[by_key], want[nz])]
    return parent, order.astype(np.int64), tree_edge


def graph_laplacian(n, edges, weights):
    """Weighted graph Laplacian ``L = D - W`` (n x n CSR, symmetric positive semi-definite)."""
    e = np.asarray(edges, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    deg = np.bincount(e[:, 0], w, minlength=n) + np.bincount(e[:, 1], w, minlength=n)
    diag = np.arange(n)
    return sp.csr_matrix((np.r_[-w, -w, deg], (np.r_[e[:, 0], e[:, 1], diag],
                                               np.r_[e[:, 1], e[:, 0], diag])), shape=(n, n))


#: PARDISO is used (when installed) from this many unknowns on; below, SuperLU is as fast.
PARDISO_MIN_UNKNOWNS = 20000
#: Without PARDISO, multigrid-preconditioned conjugate gradients (:mod:`torus_core.multigrid`)
#: solve from this many unknowns on: SuperLU's fill grows faster than n (10^5: 1.4 s against
#: 1.0 s; 10^6: ~50 s against ~15-25 s, the mesh Laplacian).
MULTIGRID_MIN_UNKNOWNS = 100_000


@dataclass(frozen=True)
class LaplacianSolution:
    """Result of :func:`solve_laplacian`.

    values : (n, k) float64 solution with ``values[0] == 0``
    solver : "pardiso", "multigrid-cg" or "superlu" (or "superlu with a ridge ..." for a
        disconnected graph), the solver that produced ``values``
    pardiso_error : why PARDISO was tried and failed (then ``solver`` is "superlu"), else None
    """

    values: np.ndarray
    solver: str
    pardiso_error: str | None = None

    @property
    def description(self) -> str:
        """What the diagnostics record: the solver, and PARDISO's error after a fallback."""
        if self.pardiso_error is None:
            return self.solver
        return f"{self.solver} (PARDISO failed: {self.pardiso_error})"


def solve_laplacian(lap, rhs) -> LaplacianSolution:
    """Solve ``L f = rhs`` on a connected graph with ``f[0] = 0`` (L is singular: constants).

    rhs : (n, k) float64 with columns summing to 0 (they do for divergences).
    Uses PARDISO (``pypardiso``, both cores) from :data:`PARDISO_MIN_UNKNOWNS` unknowns on when
    :func:`pardiso_solver` finds it; else, from :data:`MULTIGRID_MIN_UNKNOWNS` on, conjugate
    gradients with a multigrid preconditioner to a relative residual of 1e-10 (the solution
    agrees with a direct solve to ~1e-11); else SuperLU. When PARDISO reports an error (e.g. a
    tiny pivot) or returns non-finite values, or CG does not converge (a disconnected graph),
    the next solver runs instead and the result says why PARDISO failed.

    Returns :class:`LaplacianSolution` (``.values`` (n, k) float64).
    """
    n = lap.shape[0]
    solver = pardiso_solver() if n > PARDISO_MIN_UNKNOWNS else None
    error = None
    if solver is not None:
        upper = sp.triu(lap[1:, 1:], format="csr")
        upper.sort_indices()
        f, error = _pardiso_values(solver, upper, rhs)
        if f is not None:
            return LaplacianSolution(f, "pardiso")
    return _solve_without_pardiso(lap, rhs, error)


def solve_graph_laplacian(n, edges, weights, rhs, ordering=None,
                          analysis=None) -> LaplacianSolution:
    """``solve_laplacian(graph_laplacian(n, edges, weights), rhs)``: edges (E, 2) int64,
    weights (E,) float64, rhs (n, k) float64; returns :class:`LaplacianSolution`.

    ``ordering``: PARDISO's fill-reducing ordering, a key of :data:`PARDISO_ORDERINGS`, or None
    for :func:`pardiso_ordering`'s choice by size. ``analysis``: the
    :func:`analyse_graph_laplacian` of these n and edges, started earlier (it is used up and
    closed here; ``ordering`` is then the analysis's).

    When PARDISO solves and the edges are sorted and distinct with a < b (a kNN graph's or a
    mesh's edge list), the upper triangle it factorizes is written straight from the edge list:
    row a of ``L`` above the diagonal holds the edges (a, b) in their order. That skips the full
    matrix, the slice that pins vertex 0 and the triangle extraction (three sparse passes over
    2E entries; the same arrays, so the same solve). The full matrix is built only if PARDISO
    fails and another solver runs.
    """
    e = np.asarray(edges, dtype=np.int64)
    if analysis is not None:
        f, error = analysis.solve(weights, rhs)
        if f is not None:
            return LaplacianSolution(f, "pardiso")
        return _solve_without_pardiso(graph_laplacian(n, e, weights), rhs, error)
    solver = pardiso_solver() if n > PARDISO_MIN_UNKNOWNS else None
    if solver is None and _superlu_from_edges(n, e):
        # SuperLU: its pinned matrix written straight from the edge list
        return _superlu_solution(pinned_laplacian(n, e, weights), rhs, None)
    if solver is None or not sorted_distinct_edges(n, e):
        return solve_laplacian(graph_laplacian(n, e, weights), rhs)
    f, error = _pardiso_values(solver, _upper_laplacian(n, e, weights), rhs, ordering)
    if f is not None:
        return LaplacianSolution(f, "pardiso")
    return _solve_without_pardiso(graph_laplacian(n, e, weights), rhs, error)


def _superlu_from_edges(n, edges):
    """Does :func:`solve_graph_laplacian` (without PARDISO) factorize SuperLU's pinned matrix
    written from these edges (E, 2) int64: a small graph with sorted, distinct edges."""
    return 1 < n < MULTIGRID_MIN_UNKNOWNS and sorted_distinct_edges(n, edges)


class PreparedLaplacian:
    """:func:`solve_graph_laplacian` of fixed n, edges and weights, factorized ahead of the
    right-hand side where SuperLU would solve (a worker thread can do it while the right-hand
    side is still being computed); other sizes and edge lists solve when asked. The same
    solution either way."""

    def __init__(self, n, edges, weights):
        self.n, self.edges, self.weights = n, np.asarray(edges, dtype=np.int64), weights
        self._lu = None
        pardiso = n > PARDISO_MIN_UNKNOWNS and pardiso_solver() is not None
        if not pardiso and _superlu_from_edges(n, self.edges):  # else solved when asked
            try:
                self._lu = spd_lu(pinned_laplacian(n, self.edges, weights))
            except RuntimeError:  # singular: the solve below adds the ridge
                self._lu = None

    def solve(self, rhs) -> LaplacianSolution:
        """``solve_graph_laplacian(n, edges, weights, rhs)``, rhs (n, k) float64."""
        if self._lu is None:
            return solve_graph_laplacian(self.n, self.edges, self.weights, rhs)
        f = np.zeros((self.n, rhs.shape[1]))
        f[1:] = self._lu.solve(rhs[1:])
        return LaplacianSolution(f, "superlu")


def prepare_graph_laplacian(n, edges, weights) -> PreparedLaplacian:
    """The :class:`PreparedLaplacian` of a graph: edges (E, 2) int64, weights (E,) float64."""
    return PreparedLaplacian(n, edges, weights)


def pinned_laplacian(n, edges, weights):
    """``sp.csc_matrix(graph_laplacian(n, edges, weights)[1:, 1:])`` (the system with vertex 0
    pinned, as SuperLU factorizes it: sorted indices), written straight from the edges (E, 2)
    int64, sorted and distinct with a < b (:func:`torus_core.topology.sorted_distinct_edges`),
    and the weights (E,) float64: the same arrays without the full matrix, its slice and the
    conversion (three sparse passes).

    The Laplacian is symmetric, so column v holds row v: the edges (u, v) by u, the diagonal,
    then the edges (v, b) by b (the edge list's own order)."""
    w = np.asarray(weights, dtype=np.float64)
    a, b = edges[:, 0], edges[:, 1]
    m = len(edges)
    deg = np.bincount(a, w, minlength=n) + np.bincount(b, w, minlength=n)
    # the edges (u, v) of column v, by u: a stable sort by v (a radix sort on 16-bit keys)
    ending = np.argsort(b.astype(np.uint16) if n <= 1 << 16 else b, kind="stable")
    n_before = np.bincount(b, minlength=n)  # entries above the diagonal in column v
    n_after = np.bincount(a, minlength=n)
    start = np.zeros(n + 1, np.int64)
    np.cumsum(n_before + n_after + 1, out=start[1:])
    first_of = lambda counts: np.r_[0, np.cumsum(counts)[:-1]]  # noqa: E731
    at_before = start[b[ending]] + np.arange(m) - first_of(n_before)[b[ending]]
    diagonal = start[:-1] + n_before
    at_after = diagonal[a] + 1 + np.arange(m) - first_of(n_after)[a]
    index = np.int32 if start[-1] < np.iinfo(np.int32).max else np.int64  # scipy's own choice
    rows = np.empty(start[-1], index)
    data = np.empty(start[-1])
    rows[at_before], data[at_before] = a[ending], -w[ending]
    rows[diagonal], data[diagonal] = np.arange(n), deg
    rows[at_after], data[at_after] = b, -w
    # pin vertex 0: drop its column (the first) and its row (first in the columns it is in)
    keep = rows[start[1]:] != 0
    size = np.diff(start)[1:] - np.bincount(b[a == 0], minlength=n)[1:]
    indptr = np.zeros(n, index)
    np.cumsum(size, out=indptr[1:])
    return sp.csc_matrix((data[start[1]:][keep], rows[start[1]:][keep] - 1, indptr),
                         shape=(n - 1, n - 1))


def _upper_laplacian(n, edges, weights):
    """Upper triangle (CSR, sorted) of ``graph_laplacian(n, edges, weights)[1:, 1:]`` for sorted,
    distinct edges a < b: row a holds its diagonal, then -w of its edges (a, b) in order."""
    return _UpperPattern(n, edges).matrix(weights)


class _UpperPattern:
    """The sparsity pattern of :func:`_upper_laplacian` (it depends on the edges only), and
    where the diagonal and the edges' entries go in its data array."""

    def __init__(self, n, edges):
        self.n, self.edges = n, edges
        count = np.bincount(edges[:, 0], minlength=n)
        indptr = np.zeros(n + 1, np.int64)
        np.cumsum(count + 1, out=indptr[1:])
        self.diagonal_at = indptr[:-1]
        self.edge_at = np.arange(len(edges)) + edges[:, 0] + 1  # after row a's diagonal
        indices = np.empty(indptr[-1], np.int64)
        indices[self.diagonal_at] = np.arange(n)
        indices[self.edge_at] = edges[:, 1]
        # pin vertex 0: drop its row (its column appears in no other row of the upper triangle)
        self.start = int(indptr[1])
        self.indices = indices[self.start:] - 1
        self.indptr = indptr[1:] - self.start

    def matrix(self, weights):
        """The upper triangle (n - 1, n - 1) CSR with the edge weights (E,) float64."""
        n, edges = self.n, self.edges
        w = np.asarray(weights, dtype=np.float64)
        deg = np.bincount(edges[:, 0], w, minlength=n) + np.bincount(edges[:, 1], w, minlength=n)
        data = np.empty(len(self.indices) + self.start)
        data[self.diagonal_at] = deg
        data[self.edge_at] = -w
        return sp.csr_matrix((data[self.start:], self.indices, self.indptr),
                             shape=(n - 1, n - 1))


def analyse_graph_laplacian(n, edges, ordering=None):
    """Start PARDISO's analysis of the Laplacian of a graph on n vertices with edges (E, 2)
    int64 on a thread, or None when it would not pay (at most
    :data:`EARLY_ANALYSIS_MIN_UNKNOWNS` unknowns) or :func:`solve_graph_laplacian` would not
    use PARDISO on them (no PARDISO, edges not sorted and distinct with a < b). Returns a
    :class:`LaplacianAnalysis` to hand to :func:`solve_graph_laplacian` (or to
    :meth:`~LaplacianAnalysis.close` if it never solves)."""
    e = np.asarray(edges, dtype=np.int64)
    early = n > PARDISO_MIN_UNKNOWNS and n - 1 > EARLY_ANALYSIS_MIN_UNKNOWNS
    solver = pardiso_solver() if early else None
    if solver is None or not sorted_distinct_edges(n, e):
        return None
    from pypardiso.pardiso_wrapper import PyPardisoSolver

    if not isinstance(solver, PyPardisoSolver):  # the phases one by one need pypardiso's own
        return None
    # set_phase / _call_pardiso are pypardiso's (0.4.x) own, not its documented API: another
    # version without them takes the one-call path (same result, the ordering not ahead)
    if not all(callable(getattr(PyPardisoSolver, name, None))
               for name in ("set_phase", "set_iparm", "_call_pardiso", "free_memory")):
        return None
    return LaplacianAnalysis(n, e, ordering or pardiso_ordering(n - 1))


class LaplacianAnalysis:
    """PARDISO's analysis phase (phase 11: the fill-reducing ordering and the symbolic
    factorization) of a graph Laplacian's pinned upper triangle, run on a thread of its own.

    The analysis reads the sparsity pattern only, which the edges fix before any weight is
    known; it is most of a solve (METIS's ordering of a kNN Laplacian: 3.3 s of 4.1 s at
    3x10^5 unknowns) and mostly serial, so started as soon as the edges exist it runs on the
    core the stages in between leave idle. :meth:`solve` then factorizes and solves
    (phase 23). Its own PARDISO instance (not the shared :func:`pardiso_solver`), with the
    settings of ``ordering`` (a key of :data:`PARDISO_ORDERINGS`) and MKL's default threads:
    the same ordering, so the same solution bits, as one call of :func:`solve_graph_laplacian`.
    """

    def __init__(self, n, edges, ordering):
        self.n = n
        self._pool = ThreadPoolExecutor(1)
        self._analysed = self._pool.submit(self._analyse, n, edges, ordering)
        self._pool.shutdown(wait=False)
        self._closed = False

    @staticmethod
    def _analyse(n, edges, ordering):
        from pypardiso.pardiso_wrapper import PyPardisoSolver

        pattern = _UpperPattern(n, edges)
        solver = PyPardisoSolver(mtype=2)
        for i, v in PARDISO_ORDERINGS[ordering].items():
            solver.set_iparm(i, v)
        solver.set_phase(11)
        # pypardiso's solve() always runs phases 13 / 33: the phases are called one by one.
        # Phase 11 reads the pattern only (no scaling or matching for an SPD matrix type).
        solver._call_pardiso(pattern.matrix(np.ones(len(edges))), np.zeros((n - 1, 1)))
        return pattern, solver

    def solve(self, weights, rhs):
        """(f (n, k) float64 with f[0] = 0, None) for the Laplacian with edge weights (E,)
        float64 and right-hand side rhs (n, k) float64, or (None, why PARDISO failed). Closes
        the analysis."""
        from pypardiso.pardiso_wrapper import PyPardisoError

        try:
            pattern, solver = self._analysed.result()
        except PyPardisoError as e:
            self._closed = True
            return None, _pardiso_message(e)
        f = np.zeros((self.n, rhs.shape[1]))
        solver.set_phase(23)
        try:
            f[1:] = solver._call_pardiso(pattern.matrix(weights),
                                         np.asfortranarray(rhs[1:])).reshape(self.n - 1, -1)
        except PyPardisoError as e:
            return None, _pardiso_message(e)
        finally:
            self.close()
        if np.isfinite(f).all():
            return f, None
        return None, "non-finite solution"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        """Release PARDISO's memory (after waiting for the analysis, if it still runs). Also
        what leaving a ``with`` block of the analysis does (on success or on an exception)."""
        if self._closed:
            return
        self._closed = True
        try:
            _, solver = self._analysed.result()
        except Exception:  # the analysis failed: nothing to release (solve() reports why)
            return
        solver.free_memory(everything=True)


def _pardiso_message(error):
    """One line for a PyPardisoError."""
    return str(error).splitlines()[0] if str(error) else type(error).__name__


def _pardiso_values(solver, upper, rhs, ordering=None):
    """(f (n, k) float64 with f[0] = 0, None) from PARDISO on the pinned system's upper
    triangle, or (None, why it failed)."""
    from pypardiso.pardiso_wrapper import PyPardisoError

    n = upper.shape[0] + 1
    f = np.zeros((n, rhs.shape[1]))
    try:
        f[1:] = _pardiso_solve(solver, upper, rhs[1:], ordering).reshape(n - 1, -1)
    except PyPardisoError as e:
        return None, _pardiso_message(e)
    if np.isfinite(f).all():
        return f, None
    return None, "non-finite solution"


def _solve_without_pardiso(lap, rhs, error):
    """Multigrid CG from :data:`MULTIGRID_MIN_UNKNOWNS` unknowns on, else (or when CG does not
    converge) SuperLU; ``error`` why PARDISO failed, if it ran."""
    n = lap.shape[0]
    a = lap[1:, 1:]
    if n >= MULTIGRID_MIN_UNKNOWNS:
        cg = multigrid_solve(a, rhs[1:])
        if cg.converged and np.isfinite(cg.values).all():
            f = np.zeros((n, rhs.shape[1]))
            f[1:] = cg.values
            return LaplacianSolution(f, "multigrid-cg", error)
    return _superlu_solution(a, rhs, error)


def _superlu_solution(a, rhs, error):
    """:class:`LaplacianSolution` of the pinned system ``a`` (n - 1, n - 1) (the Laplacian
    without vertex 0's row and column) by SuperLU, ``rhs`` (n, k) float64; ``error`` why
    PARDISO failed, if it ran."""
    n = a.shape[0] + 1
    f = np.zeros((n, rhs.shape[1]))
    name = "superlu"
    try:
        f[1:] = spd_lu(a).solve(rhs[1:])
    except RuntimeError:
        # "exactly singular": the graph is not connected (e.g. a triangulation that left a
        # vertex out). A tiny ridge pins every piece not holding vertex 0 to a constant; the
        # validation that follows refuses such a mesh with a message, instead of this error
        ridge = 1e-10 * max(float(np.abs(a.diagonal()).mean()), 1e-300)
        f[1:] = spd_lu(a + ridge * sp.identity(n - 1, format="csr")).solve(rhs[1:])
        name = "superlu with a ridge (singular: disconnected graph)"
    return LaplacianSolution(f, name, error)


def spd_lu(a):
    """SuperLU factorization of a symmetric positive definite matrix: a symmetric fill-reducing
    ordering (minimum degree on A + A^T) and diagonal pivots, which SPD matrices allow. For
    graph Laplacians this is 2x faster than the default (COLAMD with partial pivoting) at 2,000
    unknowns and 7x at 20,000 (benchmarks/bench_solvers.py)."""
    return splu(sp.csc_matrix(a), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                options={"SymmetricMode": True})


_PARDISO = []
#: MKL's defaults for symmetric positive definite systems (mtype 2: Cholesky on the upper
#: triangle, about 20% faster than pypardiso's default LU), with the OpenMP nested dissection
#: ordering (iparm 2 = 3) and two-level parallel factorization (iparm 24 = 1): another 20%.
_PARDISO_IPARM = {1: 1, 2: 3, 10: 8, 18: -1, 21: 1, 24: 1}
#: PARDISO's settings per fill-reducing ordering (iparm 2): nested dissection as above, or
#: minimum degree (iparm 2 = 0), which needs the one-level factorization (iparm 24 = 0).
PARDISO_ORDERINGS = {"nested dissection": _PARDISO_IPARM,
                     "minimum degree": {**_PARDISO_IPARM, 2: 0, 24: 0}}
#: Up to this many unknowns PARDISO orders by minimum degree: 2.5x faster to compute than
#: METIS's ordering, which is most of a solve at 10^5 unknowns, for 12% more fill. At 3x10^5
#: the two are even, at 10^6 the fill (+25%) and the one-level factorization make minimum
#: degree 1.5-1.8x slower than METIS (docs/speed.md).
MINIMUM_DEGREE_MAX_UNKNOWNS = 200_000

#: PARDISO's analysis runs ahead on a thread (:func:`analyse_graph_laplacian`) above this many
#: unknowns, where METIS orders (seconds: 3.3 s at 3x10^5). Below, the minimum-degree
#: analysis takes 0.3 s at 10^5 and running it beside the tangent planes measured slower on
#: a loaded machine (docs/speed.md).
EARLY_ANALYSIS_MIN_UNKNOWNS = MINIMUM_DEGREE_MAX_UNKNOWNS


def pardiso_ordering(n):
    """The key of :data:`PARDISO_ORDERINGS` used for a system of n unknowns."""
    return "minimum degree" if n <= MINIMUM_DEGREE_MAX_UNKNOWNS else "nested dissection"


def pardiso_solver():
    """pypardiso's own solver instance (its docs: one instance per process), or None when
    pypardiso or MKL cannot be loaded."""
    if not _PARDISO:
        import glob
        import os
        import sys
        # pypardiso finds MKL by a recursive search of the environment (0.3 s per solver);
        # the MKL wheel puts it in <prefix>/lib, so point it there first
        if "PYPARDISO_MKL_RT" not in os.environ:
            found = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")))
            if found:
                os.environ["PYPARDISO_MKL_RT"] = found[0]
        try:
            from pypardiso.scipy_aliases import pypardiso_solver
        except (ImportError, OSError):
            pypardiso_solver = None
        _PARDISO.append(pypardiso_solver)
    return _PARDISO[0]


def _pardiso_solve(solver, upper, rhs, ordering=None):
    """Solve with the shared solver set up for SPD systems, restoring its settings after;
    ``ordering`` None: :func:`pardiso_ordering`'s choice."""
    saved = solver.mtype, solver.iparm.copy()
    solver.set_matrix_type(2)
    for i, v in PARDISO_ORDERINGS[ordering or pardiso_ordering(upper.shape[0])].items():
        solver.set_iparm(i, v)
    try:
        return solver.solve(upper, np.asfortranarray(rhs))
    finally:
        solver.free_memory(everything=True)
        solver.mtype, solver.iparm[:] = saved[0], saved[1]


def closed_form_with_periods(n, edges, constraint_cycles, nontrivial_cycles, tree=None):
    """A one-form that vanishes on the constraint cycles and has unit periods on the two loops.

    omega0 is zero on the spanning-tree edges; its values on the E - n + 1 non-tree edges solve
    the square system "cycle sums = targets" (the cycles form a basis of the cycle space).

    Parameters
    ----------
    n : number of vertices; edges : (E, 2) int64 (a < b)
    constraint_cycles : (C0, E) sparse signed incidence of the null-homologous basis cycles
    nontrivial_cycles : (2, E) sparse signed incidence of the two non-trivial cycles
    tree : optional output of :func:`spanning_tree`

    Returns (E, 2) float64.
    """
    e = np.asarray(edges, dtype=np.int64)
    ne = len(e)
    _, _, tree_edge = spanning_tree(n, e) if tree is None else tree
    in_tree = np.zeros(ne, bool)
    in_tree[tree_edge[tree_edge >= 0]] = True
    nontree = np.flatnonzero(~in_tree)
    cyc = sp.vstack([sp.csr_matrix(constraint_cycles), sp.csr_matrix(nontrivial_cycles)]).tocsc()
    if cyc.shape[0] != len(nontree):
        raise TorusMeshError(f"internal: {cyc.shape[0]} cycles for a cycle space of dimension "
                             f"{len(nontree)}")
    rhs = np.zeros((cyc.shape[0], 2))
    c0 = cyc.shape[0] - 2
    rhs[c0, 0] = rhs[c0 + 1, 1] = 1.0
    try:
        x = splu(cyc[:, nontree].tocsc()).solve(rhs)
    except RuntimeError:
        raise NotATorusError("the cycle basis is degenerate (singular period system); the cloud "
                             "may not be a torus or is too sparsely sampled") from None
    omega0 = np.zeros((ne, 2))
    omega0[nontree] = x
    return omega0


def symmetric_edge_weights(edge_id, weights, n_edges):
    """Symmetrised co-closedness weights ``s_e = (w_ij + w_ji) / 2`` per edge (E,) float64.

    ``weights`` (n, m) and ``edge_id`` (n, m) are aligned with the neighbour table
    (:func:`torus_core.graph.neighbour_table`), where every edge appears once from each end;
    ``weights`` is 0 at padding (as :func:`mean_value_weights` returns them).
    """
    # padding (edge id -1, weight 0) goes to an extra bin, dropped: no masked copies, and the
    # valid entries are summed in the same order (the same bits)
    return 0.5 * np.bincount((edge_id + 1).reshape(-1), weights.reshape(-1),
                             minlength=n_edges + 1)[1:]


def _divergence(n, edges, edge_weights, omega):
    """(n, k) ``sum_j s_ij omega(i -> j)`` at every vertex i, for (E, k) forms ``omega``."""
    out = np.empty((n, omega.shape[1]))
    for c in range(omega.shape[1]):
        f = edge_weights * omega[:, c]
        out[:, c] = np.bincount(edges[:, 0], f, minlength=n) - np.bincount(edges[:, 1], f,
                                                                            minlength=n)
    return out


def coclosed_representative(n, edges, edge_weights, omega0, analysis=None, prepared=None):
    """The co-closed form ``omega0 + d f`` in the class of a closed form ``omega0``
    (``analysis``: an :func:`analyse_graph_laplacian` of n and edges started earlier;
    ``prepared``: their :func:`prepare_graph_laplacian` with these weights).

    At every vertex i, ``sum_j s_ij (f_j - f_i + omega0(i->j)) = 0``: ``L f = r0`` with the
    weighted graph Laplacian (symmetric positive semi-definite; consistent, so this is the
    least-squares solution with zero residual). Dividing row i by ``sum_j s_ij`` gives the
    convex weights of the co-closedness equations.

    Returns (omega (E, 2) float64, info): ``info["coclosedness_max_relative"]`` the largest
    co-closedness residual relative to the largest weighted flow through a vertex,
    ``info["linear_solver"]`` which solver ran (:attr:`LaplacianSolution.description`).
    """
    e = np.asarray(edges, dtype=np.int64)
    rhs = _divergence(n, e, edge_weights, omega0)
    solution = prepared.solve(rhs) if prepared is not None else \
        solve_graph_laplacian(n, e, edge_weights, rhs, analysis=analysis)
    f = solution.values
    omega = omega0 + (np.take(f, e[:, 1], axis=0) - np.take(f, e[:, 0], axis=0))
    div = _divergence(n, e, edge_weights, omega)
    flow = np.zeros_like(div)
    for c in range(omega.shape[1]):
        a = np.abs(edge_weights * omega[:, c])
        flow[:, c] = np.bincount(e[:, 0], a, minlength=n) + np.bincount(e[:, 1], a, minlength=n)
    return omega, {"coclosedness_max_relative": float(np.abs(div).max()
                                                      / max(np.abs(flow).max(), 1e-300)),
                   "linear_solver": solution.description}


def harmonic_one_forms(n, edges, edge_weights, constraint_cycles, nontrivial_cycles, tree=None):
    """Two harmonic one-forms with unit periods on the two non-trivial cycles.

    Parameters
    ----------
    n : number of vertices
    edges : (E, 2) int64 graph edges (a < b)
    edge_weights : (E,) float64 symmetric co-closedness weights (:func:`symmetric_edge_weights`)
    constraint_cycles : (C0, E) sparse signed cycle-edge incidence of the null-homologous cycles
    nontrivial_cycles : (2, E) sparse signed incidence of the two non-trivial cycles
    tree : optional output of :func:`spanning_tree`

    Returns
    -------
    omega : (E, 2) float64, the two one-forms
    residuals : dict with max |closedness|, max |period - target|, the largest co-closedness
        residual relative to the largest weighted flow through a vertex and the linear solver
        that ran (:func:`coclosed_representative`)
    """
    omega0 = closed_form_with_periods(n, edges, constraint_cycles, nontrivial_cycles, tree)
    omega, info = coclosed_representative(n, edges, edge_weights, omega0)
    c0 = constraint_cycles.shape[0]
    closed_res = np.abs(sp.csr_matrix(constraint_cycles) @ omega).max() if c0 else 0.0
    period_res = np.abs(sp.csr_matrix(nontrivial_cycles) @ omega - np.eye(2)).max()
    return omega, {"closedness_max_abs": float(closed_res), "period_max_abs": float(period_res),
                   **info}


def cotangent_weights(points, faces, mesh=None):
    """Cotangent weights ``(cot a + cot b) / 2`` of the edges of a closed triangle mesh in R^D
    (``mesh``: its :func:`torus_core.topology.mesh_edges`, when the caller has it).

    Returns (edges (E, 2) int64 with a < b, weights (E,) float64). Angles are measured on the
    D-dimensional triangles; weights are clipped at a small positive value (after the ambient
    Delaunay flips hardly any are negative).
    """
    f = np.asarray(faces, dtype=np.int64)
    mesh = mesh_edges(f) if mesh is None else mesh
    edges = mesh.edges
    e_of_h = mesh.edge_of_halfedge.reshape(-1, 3)
    half_cot = np.empty(f.shape)

    def rows(r):  # row chunks of faces: in cache, and on both cores
        for c in range(3):  # the angle at corner c is opposite the half-edge (c+1 -> c+2)
            o, a, b = f[r, c], f[r, (c + 1) % 3], f[r, (c + 2) % 3]
            po = np.take(points, o, axis=0)
            u = np.take(points, a, axis=0) - po
            v = np.take(points, b, axis=0) - po
            dot = np.einsum("ij,ij->i", u, v)
            cross = np.sqrt(np.maximum(np.einsum("ij,ij->i", u, u) * np.einsum("ij,ij->i", v, v)
                                       - dot ** 2, 1e-300))
            half_cot[r, c] = 0.5 * dot / cross

    for_row_chunks(rows, len(f), rows=1 << 16)
    # corner c's weight goes to half-edge c + 1 (an edge of a closed mesh sums two: exact in any
    # order)
    w = np.bincount(e_of_h[:, [1, 2, 0]].reshape(-1), half_cot.reshape(-1), minlength=len(edges))
    scale = np.median(np.abs(w))
    return edges, np.maximum(w, 1e-3 * scale)


def harmonic_on_mesh(points, faces, uv, edges=None):
    """Harmonic (u, v) on a torus mesh in the cohomology class of the given parameterization.

    The mesh's own one-form ``du`` (edge differences of ``uv``, wrapped to the nearest lattice
    vector) is closed on every triangle and has the periods of ``uv``; adding ``d g`` with
    ``L g = -div(du)`` (cotangent Laplacian ``L``, one symmetric positive semi-definite solve)
    makes it co-closed as well, i.e. the discrete harmonic representative of the same class.
    Cotangent weights reproduce linear functions on flat triangles, so the map is smooth where
    the kNN-graph map was noisy at the scale of the point spacing.

    Parameters
    ----------
    points : (n, D) float64; faces : (F, 3) int64 closed torus mesh; uv : (n, 2) in [0, 1)
    edges : optional :func:`torus_core.topology.mesh_edges` of ``faces``, when the caller has
        it (e.g. from the mesh's :class:`torus_core.topology.Adjacency`)

    Returns (uv_harmonic (n, 2) in [0, 1), correction g (n, 2), the linear solver that ran
    (:attr:`LaplacianSolution.description`)).
    """
    n = len(points)
    mesh = mesh_edges(np.asarray(faces, dtype=np.int64)) if edges is None else edges
    # PARDISO's ordering of the mesh Laplacian (most of its solve) needs the edges only: it
    # runs while the weights and the right-hand side are computed
    analysis = analyse_graph_laplacian(n, mesh.edges)
    with analysis or nullcontext():
        edges, w = cotangent_weights(points, faces, mesh)
        rhs = _divergence(n, edges, w, wrapped_differences(uv, edges))
        solution = solve_graph_laplacian(n, edges, w, rhs, analysis=analysis)
    g = solution.values
    return np.mod(uv + g, 1.0), g, solution.description
