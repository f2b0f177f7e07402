"""Stage 1: the symmetric k-nearest-neighbour graph in the full D-dimensional space.

Also the input checks and per-coordinate scaling that come before any distance is taken: 6D
states mix positions and velocities whose units can differ by orders of magnitude, so distances
are taken after an optional rescaling (none, unit variance per column, or user weights).
"""
from __future__ import annotations

import os

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ._chunks import for_row_chunks
from .errors import DisconnectedGraphError, InputError

__all__ = ["MIN_POINTS", "MAX_COORDINATE", "check_points", "merge_duplicates", "scale_points", "knn_graph",
           "graph_components", "neighbour_table", "tangent_planes"]

#: Largest coordinate magnitude accepted (and 1 / it the smallest extent of the cloud).
MAX_COORDINATE = 1e150
#: Fewest points a cloud may have; below this a kNN graph cannot resolve a surface with two loops.
MIN_POINTS = 50


def check_points(points, columns=None) -> tuple[np.ndarray, list[str]]:
    """Validate an (N, D) cloud: numeric, 2D, D >= 3, finite, enough points.

    Returns (points as float64 C-contiguous, columns). Raises InputError naming the problem.
    """
    not_numeric = InputError("points must be a numeric (N, D) array")
    try:
        raw = np.asarray(points)
    except (TypeError, ValueError):  # e.g. rows of different lengths
        raise not_numeric from None
    if np.iscomplexobj(raw):
        raise InputError("points must be real numbers, not complex; store real and imaginary "
                         "parts as separate coordinates")
    try:
        p = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise not_numeric from None
    if p.ndim != 2:
        raise InputError(f"points must be a 2D array (N points x D coordinates), got shape {p.shape}")
    n, d = p.shape
    if d < 3:
        raise InputError(f"points have D = {d} coordinates; torus-mesh needs at least 3 "
                         "coordinates (D >= 3: a 2-torus cannot be sampled in fewer dimensions). "
                         "Did the file lose columns?")
    bad = ~np.isfinite(p)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        name = _column_name(columns, c)
        raise InputError(f"{int(bad.any(axis=1).sum())} point(s) have NaN or infinite values "
                         f"(first: row {r}, {name} = {p[r, c]}; rows count from 0); remove or fix "
                         "those rows")
    if n:
        # distances are compared squared: beyond 1e150 the squares overflow float64, below
        # 1e-150 they underflow to zero, and the mesh would fail for a misleading reason
        big = np.abs(p)
        r, c = np.unravel_index(np.argmax(big), big.shape)
        if big[r, c] > MAX_COORDINATE:
            raise InputError(f"coordinates as large as {p[r, c]:.3g} (row {r} counting from 0, "
                             f"{_column_name(columns, c)}): above {MAX_COORDINATE:.0e} squared "
                             "distances overflow float64; rescale the data (e.g. other units)")
        extent = float((p.max(axis=0) - p.min(axis=0)).max())
        if 0 < extent < 1 / MAX_COORDINATE:
            raise InputError(f"the cloud spans only {extent:.3g} in every coordinate: below "
                             f"{1 / MAX_COORDINATE:.0e} squared distances underflow to zero; "
                             "rescale the data (e.g. other units)")
    if n < MIN_POINTS:
        raise InputError(f"only {n} points; torus-mesh needs at least {MIN_POINTS} (a few hundred "
                         "or more for a good mesh)")
    cols = list(columns) if columns is not None else [f"dim_{i}" for i in range(d)]
    if len(cols) != d:
        raise InputError(f"{len(cols)} column names for {d} coordinates")
    return np.ascontiguousarray(p), [str(c) for c in cols]


def _column_name(columns, c) -> str:
    return str(columns[c]) if columns is not None and c < len(columns) else f"column {c}"


def merge_duplicates(points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge exactly repeated rows (the same state sampled twice).

    Returns (unique_points (M, D), kept (M,) int64 input row of each unique point, in input
    order, inverse (N,) int64 unique index of every input row).
    """
    _, first, inverse = np.unique(points, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    kept = first[order]
    return points[kept], kept.astype(np.int64), rank[inverse.reshape(-1)].astype(np.int64)


def scale_points(points, scale="none") -> tuple[np.ndarray, np.ndarray]:
    """Rescale columns before distances are taken.

    Parameters
    ----------
    points : (N, D) float64
    scale : "none", "standardize" (divide each column by its standard deviation), or a sequence
        of D positive weights (multiplied in)

    Returns (scaled (N, D) float64, factors (D,) float64 with ``scaled = points * factors``).
    """
    d = points.shape[1]
    if isinstance(scale, str):
        if scale == "none":
            f = np.ones(d)
        elif scale == "standardize":
            sd = points.std(axis=0)
            if np.any(sd == 0):
                j = int(np.flatnonzero(sd == 0)[0])
                raise InputError(f"coordinate {j} is constant, so it cannot be standardized; drop "
                                 "that column or use --scale none")
            f = 1.0 / sd
        else:
            raise InputError(f"scale must be 'none', 'standardize' or {d} comma-separated weights, "
                             f"not {scale!r}")
    else:
        f = np.asarray(scale, dtype=np.float64).reshape(-1)
        if f.shape != (d,):
            raise InputError(f"scale weights: {f.size} given for {d} coordinates")
        if not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise InputError("scale weights must be positive finite numbers")
    return points * f, f


def neighbour_table(n, edges):
    """Padded neighbour lists of an undirected graph, neighbours in increasing order.

    Returns (nbr (n, m) int64 padded with -1, edge_id (n, m) int64, sign (n, m) int8) where
    ``sign`` is +1 when the edge is stored as (i, nbr), -1 when as (nbr, i).
    """
    e = np.asarray(edges, dtype=np.int64)
    ne = len(e)
    # CSR conversion is a counting sort (linear), unlike a comparison sort of all half-edges
    ids = np.arange(1, ne + 1, dtype=np.int64)
    g = sp.csr_matrix((np.r_[ids, -ids], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                      shape=(n, n))
    g.sort_indices()
    deg = np.diff(g.indptr)
    m = max(int(deg.max()) if len(deg) else 0, 1)
    src = np.repeat(np.arange(n), deg)
    col = np.arange(len(src)) - g.indptr[src]
    nbr = np.full((n, m), -1, np.int64)
    edge_id = np.full((n, m), -1, np.int64)
    sign = np.zeros((n, m), np.int8)
    nbr[src, col] = g.indices
    edge_id[src, col] = np.abs(g.data) - 1
    sign[src, col] = np.sign(g.data)
    return nbr, edge_id, sign


def tangent_planes(points, nbr):
    """Local tangent planes from the neighbours of each point (PCA of neighbour offsets).

    Parameters
    ----------
    points : (n, D) float64
    nbr : (n, m) int64 neighbour table padded with -1

    Returns
    -------
    basis : (n, D, 2) float64, orthonormal tangent-plane basis at every point
    eigenvalues : (n, min(D, 3)) float64, descending eigenvalues of the local covariance
    offsets2d : (n, m, 2) float64, the neighbour offsets ``points[nbr] - points`` in the
        tangent plane (zero at padding)
    """
    n, m = nbr.shape
    d = points.shape[1]
    basis = np.empty((n, d, 2))
    eig = np.empty((n, min(d, 3)))
    off = np.empty((n, m, 2))

    def work(rows):
        x = neighbour_offsets(points, nbr, rows)
        cov = np.matmul(x.transpose(0, 2, 1), x)  # batched BLAS, much faster than einsum
        vals, vecs = np.linalg.eigh(cov)
        basis[rows] = vecs[:, :, ::-1][:, :, :2]
        eig[rows] = vals[:, ::-1][:, :eig.shape[1]]
        off[rows] = np.matmul(x, basis[rows])

    for_row_chunks(work, n)
    return basis, eig, off


def neighbour_offsets(points, nbr, rows=slice(None)):
    """(r, m, D) float64 offsets ``points[nbr[rows]] - points[rows]``, zero at padding."""
    t = nbr[rows]
    valid = t >= 0
    x = points[np.where(valid, t, 0)] - points[rows][:, None, :]
    x[~valid] = 0.0
    return x


def graph_components(n, edges) -> tuple[int, np.ndarray]:
    g = sp.csr_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(g, directed=False)


def _knn_edges(tree, points, k):
    _, idx = tree.query(points, k=k + 1, workers=min(2, os.cpu_count() or 1))
    n = len(points)
    rows = np.repeat(np.arange(n), k)
    cols = idx[:, 1:].reshape(-1)
    # symmetrise and deduplicate through a CSR matrix (counting sort, linear in n)
    g = sp.csr_matrix((np.ones(len(rows), np.int8), (np.minimum(rows, cols),
                                                     np.maximum(rows, cols))), shape=(n, n))
    g.sum_duplicates()
    src = np.repeat(np.arange(n, dtype=np.int64), np.diff(g.indptr))
    return np.stack([src, g.indices.astype(np.int64)], axis=1)


def knn_graph(points, k) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric k-nearest-neighbour graph (an edge where either point is among the other's k).

    Parameters
    ----------
    points : (N, D) float64, already scaled
    k : int, neighbours per point (not counting the point itself)

    Returns
    -------
    edges : (E, 2) int64 with ``edges[:, 0] < edges[:, 1]``, sorted
    lengths : (E,) float64 Euclidean lengths in R^D

    Raises DisconnectedGraphError (with the smallest k that connects it, when one <= 4k exists).
    """
    n = len(points)
    if not 3 <= k < n:
        raise InputError(f"k = {k} neighbours is not usable for {n} points; use 3 <= k < N "
                         "(typical: 8 to 14)")
    tree = cKDTree(points)
    edges = _knn_edges(tree, points, k)
    ncomp, labels = graph_components(n, edges)
    if ncomp > 1:
        sizes = np.sort(np.bincount(labels))[::-1]
        suggestion = None
        for kk in range(k + 2, min(4 * k, n - 1) + 1, 2):
            if graph_components(n, _knn_edges(tree, points, kk))[0] == 1:
                suggestion = kk
                break
        head = (f"the {k}-nearest-neighbour graph falls apart into {ncomp} pieces (sizes "
                f"{', '.join(map(str, sizes[:5]))}{', ...' if ncomp > 5 else ''})")
        if suggestion is not None:
            raise DisconnectedGraphError(f"{head}; k = {suggestion} connects it (--k {suggestion})")
        raise DisconnectedGraphError(
            f"{head}, and stays apart up to k = {min(4 * k, n - 1)}: the cloud holds separate "
            "objects (e.g. two disjoint tori); mesh each one separately")
    d = points[edges[:, 0]] - points[edges[:, 1]]
    return edges, np.sqrt(np.einsum("ij,ij->i", d, d))
