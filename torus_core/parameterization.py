"""Stage 4: integrate the one-forms to a doubly periodic (u, v) parameterization.

Integrating along a spanning tree gives each point unwrapped values; modulo the period lattice
Z^2 they are coordinates on the flat torus R^2 / Z^2. The flat torus also gets a metric: the
2x2 form ``G`` for which ``|x_i - x_j|^2 ~ (omega_ij)^T G (omega_ij)`` over graph edges, so that
triangulating in the plane ``y = p A`` (``A A^T = G``) matches the point distances; a sheared or
stretched lattice would otherwise give slivers.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ._chunks import for_row_chunks
from ._tree import path_to_root_reduce
from .errors import ParameterizationFoldError
from .topology import mesh_edges

__all__ = ["wrap", "wrapped_differences", "integrate_one_forms", "METRIC_EDGES", "parameter_metric",
           "reduced_lattice", "lattice_frame", "relocate_folded", "AffineSmoothing",
           "affine_smoothing", "local_affine_smoothing"]


def wrap(d, period=1.0):
    """``d`` shifted by whole periods to the nearest representative in [-period/2, period/2]:
    the difference of two points on the circle R / (period Z), or, with the default period, of
    two (u, v) points on the flat torus R^2 / Z^2. Any float array; returns a new array."""
    if period == 1.0:  # the common case, without two passes over the array
        return d - np.round(d)
    return d - period * np.round(d / period)


def wrapped_differences(uv, edges):
    """(E, 2) edge differences ``uv[b] - uv[a]`` wrapped to the nearest lattice vector (each
    component in [-1/2, 1/2]): a closed one-form. ``uv`` (n, 2) float64, ``edges`` (E, 2) int."""
    return wrap(np.take(uv, edges[:, 1], axis=0) - np.take(uv, edges[:, 0], axis=0))


def integrate_one_forms(parent, tree_edge, edges, omega):
    """Integral of ``omega`` from the tree root to every vertex along the spanning tree.

    Parameters
    ----------
    parent, tree_edge : (n,) int64 from :func:`torus_core.one_forms.spanning_tree`
    edges : (E, 2) int64
    omega : (E, k) float64

    Returns (n, k) float64 unwrapped values (0 at the root).
    """
    n = len(parent)
    val = np.zeros((n, omega.shape[1]))
    nz = tree_edge >= 0
    t = tree_edge[nz]
    forward = edges[t, 0] == parent[nz]  # edge stored as (parent, child)
    val[nz] = np.take(omega, t, axis=0) * np.where(forward, 1.0, -1.0)[:, None]
    return path_to_root_reduce(parent, val, op="sum")


#: At most this many edges (every k-th) enter the metric fit.
METRIC_EDGES = 200_000


def parameter_metric(omega, lengths):
    """Least-squares 2x2 metric G with ``lengths_e^2 ~ omega_e^T G omega_e`` (relative errors).

    Robust to the few edges where a noisy map is locally folded (their relative residuals are
    orders of magnitude larger than the rest and would dominate a plain fit, at 10^6 points
    enough to make G nearly singular): a first fit on the edges of typical stretch (5% - 95%
    quantiles of ``|omega| / length``), then refits on the edges whose residual is within
    ``4 x`` the median absolute residual.

    Returns G (2, 2) float64, symmetric positive definite.
    """
    o = np.asarray(omega, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64)
    if len(o) > METRIC_EDGES:  # three numbers: an even spread of edges pins them down
        step = -(-len(o) // METRIC_EDGES)
        o, lengths = o[::step], lengths[::step]
    wt = 1.0 / np.maximum(lengths, 1e-300) ** 2
    a = np.empty((len(o), 3))
    a[:, 0], a[:, 1], a[:, 2] = o[:, 0] ** 2 * wt, 2 * o[:, 0] * o[:, 1] * wt, o[:, 1] ** 2 * wt
    target = lengths ** 2 * wt  # = 1
    # start from the edges of typical stretch |omega| / length (a wild edge would dominate even
    # the first fit), then keep the edges that fit within 4x the median residual
    ratio = np.sqrt(o[:, 0] ** 2 + o[:, 1] ** 2) / np.maximum(lengths, 1e-300)
    lo, hi = np.quantile(ratio, [0.05, 0.95])
    keep = (ratio >= lo) & (ratio <= hi)
    sol = np.zeros(3)
    for _ in range(3):
        ak = np.compress(keep, a, axis=0)  # 3 unknowns: the normal equations are fast
        normal = ak.T @ ak
        if not np.isfinite(normal).all() or np.linalg.cond(normal) > 1e12:
            sol = np.zeros(3)
            break
        sol = np.linalg.solve(normal, ak.T @ np.compress(keep, target))
        res = np.abs(a @ sol - target)
        keep = res <= 4 * np.median(res) + 1e-12
    g = np.array([[sol[0], sol[1]], [sol[1], sol[2]]])
    if np.linalg.eigvalsh(g).min() <= 0:
        raise ParameterizationFoldError(
            "the parameterization does not fit the point distances (no positive metric): the two "
            "one-forms are nearly parallel; the cloud may not be a torus or is too sparse")
    return g


def reduced_lattice(basis):
    """Lagrange-Gauss reduction of a 2D lattice basis (rows).

    Returns (reduced (2, 2), unimodular U (2, 2) int) with ``reduced = U @ basis``.
    """
    b = np.array(basis, dtype=np.float64)
    u = np.eye(2, dtype=np.int64)
    for _ in range(100):
        if b[0] @ b[0] > b[1] @ b[1]:
            b, u = b[::-1].copy(), u[::-1].copy()
        mu = int(np.round((b[0] @ b[1]) / (b[0] @ b[0])))
        if mu == 0:
            break
        b[1] -= mu * b[0]
        u[1] -= mu * u[0]
    return b, u


def lattice_frame(uv_unwrapped, metric):
    """Points in a reduced fundamental domain of the metric-corrected flat torus.

    Parameters
    ----------
    uv_unwrapped : (n, 2) float64 integrated values (period lattice Z^2)
    metric : (2, 2) SPD from :func:`parameter_metric`

    Returns
    -------
    q : (n, 2) float64 lattice coordinates in [0, 1)^2 w.r.t. the reduced basis
    basis : (2, 2) float64 reduced lattice vectors (rows) in the metric plane; points are
        ``q @ basis``
    transform : (2, 2) float64 with ``q = uv @ transform (mod 1)``
    """
    a = np.linalg.cholesky(metric)  # y = p @ a  <=>  |dy|^2 = dp^T G dp
    basis, u = reduced_lattice(a)
    uinv = np.linalg.inv(u.astype(np.float64))
    q = np.mod(uv_unwrapped @ uinv, 1.0)
    return q, basis, uinv



def relocate_folded(uv, points, faces, folded_pairs, face_pairs):
    """Re-place the vertices of folded triangles by the affine map of their surroundings.

    A fold survives harmonic smoothing and edge flips when two points much closer together than
    the point spacing are swapped in (u, v): their triangles are inverted and the cotangent
    weights (angles, which carry no orientation) cannot tell. Around each cluster of such
    vertices we fit one affine map from the tangent plane of the D-dimensional points to (u, v)
    on the surrounding vertices (two rings) and put the cluster's vertices where that map sends
    them. Points close together are moved by the same map, so their order in (u, v) becomes their
    order in the tangent plane, which is exact at that scale.

    Parameters
    ----------
    uv : (n, 2) float64 in [0, 1); points : (n, D) float64; faces : (F, 3) int64
    folded_pairs : (P,) bool from :func:`torus_core.topology.folded_edges`
    face_pairs : (f1, f2) the adjacent face pairs that ``folded_pairs`` refers to

    Returns (uv (n, 2) float64 in [0, 1), number of vertices moved).
    """
    f1, f2 = face_pairs
    bad_faces = np.unique(np.r_[f1[folded_pairs], f2[folded_pairs]])
    bad = np.zeros(len(uv), bool)
    bad[faces[bad_faces].reshape(-1)] = True
    if not bad.any():
        return uv, 0
    # the clusters and their two rings need only the faces within two rings of a bad vertex:
    # their edges hold every edge at the first ring (a large mesh's own edges took 1.7 s at
    # 10^6 points, for a few dozen moved vertices)
    near = bad.copy()
    for _ in range(2):
        touching = np.flatnonzero(near[faces].any(axis=1))
        near[faces[touching].reshape(-1)] = True
    edges = mesh_edges(faces[touching]).edges
    n = len(uv)
    adj = sp.csr_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]],
                                                   np.r_[edges[:, 1], edges[:, 0]])), shape=(n, n))
    inner = adj[bad][:, bad]
    _, label = connected_components(inner, directed=False)
    ids = np.flatnonzero(bad)
    out = uv.copy()
    moved = 0
    adj = adj.tocsr()
    order = np.argsort(label, kind="stable")
    bounds = np.searchsorted(label[order], np.arange(label.max() + 2))
    for c in range(label.max() + 1):
        cluster = ids[order[bounds[c]:bounds[c + 1]]]
        ring = cluster
        for _ in range(2):  # two rings around the cluster, touching only local rows
            ring = np.union1d(ring, adj[ring].indices)
        support = ring[~bad[ring]]
        if len(support) < 6:
            continue
        ref = uv[support[0]]
        d = wrap(uv[support] - ref)
        allpts = points[np.r_[support, cluster]]
        centre = allpts.mean(axis=0)
        _, _, vt = np.linalg.svd(allpts - centre, full_matrices=False)
        basis = vt[:2].T
        ts = np.c_[(points[support] - centre) @ basis, np.ones(len(support))]
        tc = np.c_[(points[cluster] - centre) @ basis, np.ones(len(cluster))]
        coef, *_ = np.linalg.lstsq(ts, d, rcond=None)
        out[cluster] = np.mod(ref + tc @ coef, 1.0)
        moved += len(cluster)
    return out, moved


@dataclass(frozen=True)
class AffineSmoothing:
    """The linear part of :func:`local_affine_smoothing`'s sweep on a neighbour table, which
    depends on the tangent-plane offsets only (not on (u, v)): build it once per graph with
    :func:`affine_smoothing` when (u, v) is smoothed more than once.

    weights : (n, n) CSR, P_ij of the neighbours j of each row i (row by row, neighbours in
    the table's order); values, col, row : (2E,) float64, int64, int64 each stored entry's
    value, column and row; keep : (n, 1) float64, ``1 - sum_j P_ij`` (0 up to rounding)
    """

    weights: sp.csr_matrix
    values: np.ndarray
    col: np.ndarray
    row: np.ndarray
    keep: np.ndarray


def affine_smoothing(nbr, offsets2d) -> AffineSmoothing:
    """:class:`AffineSmoothing` of the neighbour table ``nbr`` (n, m) int64 padded with -1 and
    its tangent-plane offsets ``offsets2d`` (n, m, 2) float64."""
    n = len(nbr)
    offset_row = np.empty(nbr.shape)
    for_row_chunks(lambda rows: offset_row.__setitem__(rows, _offset_rows(offsets2d[rows],
                                                                          nbr[rows] >= 0)), n)
    valid = nbr >= 0
    degree = valid.sum(axis=1)
    row = np.repeat(np.arange(n), degree)
    # row by row, neighbours in increasing order: CSR
    col, p = np.compress(valid.ravel(), nbr), np.compress(valid.ravel(), offset_row)
    weights = sp.csr_matrix((p, col, np.r_[0, np.cumsum(degree)]), shape=(n, n))
    keep = (1.0 - np.bincount(row, p, minlength=n))[:, None]  # 0 up to rounding
    return AffineSmoothing(weights=weights, values=p, col=col, row=row, keep=keep)


def local_affine_smoothing(uv, nbr, offsets2d, sweeps=3, operator=None):
    """Remove the point-spacing-scale noise of a graph harmonic map, keeping its periods.

    On a random kNN graph the harmonic map is right at large scales but noisy from edge to
    edge: relative to an edge's length the error does not shrink as the sampling gets denser
    (at 10^5 points it made the edge differences useless for fitting a metric). At every vertex
    we fit one affine map from the tangent-plane offsets of its graph neighbours (exact
    D-dimensional geometry) to their (u, v) offsets, ``du_ij ~ M_i t_ij + b_i``; ``b_i`` is how
    far the vertex sits from where its neighbours place it, and it moves by ``b_i``. Jacobi
    sweeps damp exactly the high-frequency noise; only vertex values move, so the
    parameterization stays doubly periodic with the same periods.

    Parameters
    ----------
    uv : (n, 2) float64 in [0, 1); nbr : (n, m) neighbour table padded with -1;
    offsets2d : (n, m, 2) float64 tangent-plane offsets (:func:`torus_core.graph.tangent_planes`)
    operator : optional :func:`affine_smoothing` of ``nbr`` and ``offsets2d`` (the same
        result; built here when omitted)

    Returns (uv (n, 2) in [0, 1), largest total displacement of a vertex).
    """
    n = len(uv)
    op = affine_smoothing(nbr, offsets2d) if operator is None else operator
    # a sweep is uv_i + sum_j P_ij wrap(uv_j - uv_i). Vertices move by far less than half a
    # period, so each edge's wrap is the same whole shift in every sweep: the sweep is linear,
    # one sparse product (n x n, no padding) plus a constant
    col, row, p = op.col, op.row, op.values
    const = np.zeros((n, 2))
    for c in range(2):
        # uv in [0, 1): an edge's whole shift -round(d) is -sign(d) where |d| > 1/2, else 0
        # (zero terms leave the row sums as they are)
        u = np.ascontiguousarray(uv[:, c])
        d = np.take(u, col) - np.take(u, row)
        wraps = np.flatnonzero(np.abs(d) > 0.5)
        const[:, c] = np.bincount(np.take(row, wraps), np.take(p, wraps) * -np.sign(
            np.take(d, wraps)), minlength=n)
    start = uv.copy()
    for _ in range(sweeps):
        uv = op.weights @ uv + op.keep * uv + const
    moved = wrap(uv - start)
    return np.mod(uv, 1.0), float(np.abs(moved).max())


def _offset_rows(offsets2d, valid):
    """Weights P (r, m) with b_i = sum_k P_ik du_ik, the intercept of the affine fit
    ``du_ik ~ M_i t_ik + b_i``: P_ik = 1/c_i - (t_ik - tbar_i)^T S_i^-1 tbar_i, with S_i the
    centred 2x2 scatter matrix of the tangent offsets.

    Computed on (2, m, r) copies (a neighbour slot, then the rows): every sum over a row's
    neighbours runs slot by slot along contiguous memory, the order the (r, m, 2) layout
    summed in, so the same bits about twice as fast."""
    t = np.ascontiguousarray(offsets2d.transpose(2, 1, 0))  # (2, m, r)
    vt = np.ascontiguousarray(valid.T)  # (m, r)
    cnt = np.maximum(vt.sum(axis=0), 1).astype(np.float64)
    tbar = t.sum(axis=1) / cnt  # (2, r)
    dt = np.where(vt, t - tbar[:, None, :], 0.0)
    sxx = np.einsum("kn,kn->n", dt[0], dt[0])
    sxy = np.einsum("kn,kn->n", dt[0], dt[1])
    syy = np.einsum("kn,kn->n", dt[1], dt[1])
    eps = 1e-12 * (sxx + syy) + 1e-300
    sxx, syy = sxx + eps, syy + eps
    det = sxx * syy - sxy ** 2
    g0 = (syy * tbar[0] - sxy * tbar[1]) / det  # S^-1 tbar, closed-form 2x2 inverse
    g1 = (sxx * tbar[1] - sxy * tbar[0]) / det
    return np.where(vt, 1.0 / cnt - dt[0] * g0 - dt[1] * g1, 0.0).T
