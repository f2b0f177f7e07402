"""Stage 1: the symmetric k-nearest-neighbour graph in the full D-dimensional space.

Also the input checks and per-coordinate scaling that come before any distance is taken: 6D
states mix positions and velocities whose units can differ by orders of magnitude, so distances
are taken after an optional rescaling (none, unit variance per column, or user weights).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ._chunks import for_row_chunks
from .errors import DisconnectedGraphError, InputError
from .topology import sorted_distinct_edges

__all__ = ["MIN_POINTS", "MAX_COORDINATE", "DUPLICATE_TOLERANCE", "UNIT_GAP", "NUMERICAL_SPREAD",
           "check_points", "merge_duplicates", "merge_near_duplicates", "ScaleChoice", "auto_scale",
           "scale_points",
           "knn_graph", "graph_components", "neighbour_table", "neighbour_offsets", "tangent_planes",
           "nn_spacing"]

#: Largest coordinate magnitude accepted (and 1 / it the smallest extent of the cloud).
MAX_COORDINATE = 1e150
#: Fewest points a cloud may have; below this a kNN graph cannot resolve a surface with two loops.
MIN_POINTS = 50
#: Rows closer than this fraction of the median nearest-neighbour spacing (in the coordinates
#: distances are taken in) are one point sampled twice: they are merged. A mesh cannot separate
#: them (they would coincide in the parameter plane) and no sampling of a surface puts two
#: samples a million times closer than the rest.
DUPLICATE_TOLERANCE = 1e-6
#: ``scale="auto"``: column spreads that differ by more than this factor (after sorting) are taken
#: to be in different units (km and km/s, m and mm); within a group the units are shared.
UNIT_GAP = 100.0
#: ``scale="auto"``: a column is noise, not a coordinate of the surface, when adding it (at
#: unit spread) to the largest-unit group's columns makes the cloud locally three-dimensional:
#: median third / second neighbourhood eigenvalue above this (measured: noise 0.57-0.61, a
#: smooth coordinate 0.01-0.2, a thin tube's third coordinate up to 0.35).
NOISE_DIMENSION = 0.45
#: ``scale="auto"``: a column whose spread is below this fraction of the cloud's largest spread
#: is numerically constant (a conserved quantity such as a Jacobi constant, with integration
#: round-off in it): at double precision it carries no geometry, so it is never scaled up.
NUMERICAL_SPREAD = 1e-8


def _added_dimension(probe, ref, w, j, sd_j, k=12):
    """Median third / second eigenvalue of 12-neighbourhoods in the columns ``ref`` (weighted
    by ``w``) plus column j at unit spread."""
    cols = list(ref) + [j]
    q = probe[:, cols] * np.r_[w[ref], 1.0 / sd_j]
    _, nb = cKDTree(q).query(q, k=min(k + 1, len(q)))
    off = q[nb[:, 1:]] - q[:, None, :]
    lam = np.linalg.eigvalsh(np.matmul(off.transpose(0, 2, 1), off))[:, ::-1]
    return float(np.median(lam[:, 2] / np.maximum(lam[:, 1], 1e-300)))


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
    first, inverse = _duplicate_groups(np.asarray(points, dtype=np.float64))
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    kept = first[order]
    return points[kept], kept.astype(np.int64), rank[inverse.reshape(-1)].astype(np.int64)


def _duplicate_groups(points):
    """(first (M,) int64 first row of each group of equal rows, group (N,) int64 of every row).

    Equal rows have equal projections on any direction, so one sort of a random projection
    (0.1 s at 10^6 points; ``np.unique(axis=0)`` compares whole rows: 2.7 s) leaves only the
    rows sharing a projection with another to be compared exactly."""
    n, d = points.shape
    key = points @ np.random.default_rng(0).normal(size=d)
    order = np.argsort(key)
    ks = key[order]
    tie = np.r_[False, ks[1:] == ks[:-1]]
    shared = order[tie | np.r_[tie[1:], False]]  # rows whose projection another row shares
    group = np.arange(n, dtype=np.int64)
    if len(shared):
        _, local = np.unique(points[shared], axis=0, return_inverse=True)
        local = local.reshape(-1)
        lead = np.full(local.max() + 1, n, np.int64)
        np.minimum.at(lead, local, shared)
        group[shared] = lead[local]  # every row points to the first row equal to it
    first = np.flatnonzero(group == np.arange(n))
    rank = np.full(n, -1, np.int64)
    rank[first] = np.arange(len(first))
    return first, rank[group]


def nn_spacing(points, sample=20000, seed=0, tree=None) -> float:
    """Median distance to the nearest other point (over at most ``sample`` random points).
    ``tree``: a cKDTree of ``points`` when the caller has one."""
    return float(np.median(_nearest_distances(points, sample, seed, tree)))


def _nearest_distances(points, sample=20000, seed=0, tree=None):
    """Distances (s,) float64 from every point of ``points`` (n, D), or from ``sample``
    random ones when n is larger, to its nearest other point (:func:`nn_spacing`)."""
    n = len(points)
    probe = points if n <= sample else points[np.random.default_rng(seed).choice(n, sample, False)]
    tree = cKDTree(points) if tree is None else tree
    d, _ = tree.query(probe, k=2, workers=min(2, os.cpu_count() or 1))
    return d[:, 1]


def _pairs_within(tree, points, radius, nearest=None):
    """(P, 2) int64 pairs i < j of rows at most ``radius`` apart (cKDTree.query_pairs).

    query_pairs walks the whole tree (7 s at 10^6 points); a point of such a pair has its
    nearest other point within the radius, so one bounded nearest-neighbour query (both
    cores, pruned at the radius) finds the few candidates, and only they are searched.
    ``nearest``: (N,) float64 every row's distance to its nearest other row, when the caller
    has them (then no query is needed to find the candidates)."""
    if nearest is None:
        bound = np.nextafter(radius, np.inf)  # the query's bound is strict, the radius is not
        d, _ = tree.query(points, k=2, distance_upper_bound=bound,
                          workers=min(2, os.cpu_count() or 1))
        nearest = d[:, 1]
    close = np.flatnonzero(nearest <= radius)
    if not len(close):
        return np.zeros((0, 2), np.int64)
    found = tree.query_ball_point(points[close], radius)
    i = np.repeat(close, [len(f) for f in found])
    j = np.concatenate([np.asarray(f, np.int64) for f in found])
    keep = i < j
    return np.stack([i[keep], j[keep]], axis=1).astype(np.int64)


def merge_near_duplicates(points, tolerance=DUPLICATE_TOLERANCE,
                          tree=None) -> tuple[np.ndarray, np.ndarray, float]:
    """Merge rows closer than ``tolerance`` x the median nearest-neighbour spacing.

    Parameters
    ----------
    points : (N, D) float64, distinct rows, in the coordinates distances are taken in
    tree : optional cKDTree of ``points`` (built here when omitted)

    Returns (kept (M,) int64 sorted rows that stay, inverse (N,) int64 index into ``kept`` of
    every row, radius float: the absolute merge distance used). Each cluster of rows within the
    radius of each other (transitively) keeps its first row.
    """
    n = len(points)
    tree = cKDTree(points) if tree is None else tree
    nearest = _nearest_distances(points, tree=tree)
    radius = tolerance * float(np.median(nearest))  # nn_spacing
    # up to nn_spacing's sample size, its distances are every row's: the candidates of the
    # pair search without a second query
    pairs = _pairs_within(tree, points, radius, nearest if len(nearest) == n else None) \
        if radius > 0 else np.zeros((0, 2), np.int64)
    if not len(pairs):
        return np.arange(n, dtype=np.int64), np.arange(n, dtype=np.int64), float(radius)
    g = sp.csr_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    first = np.full(label.max() + 1, n, np.int64)
    np.minimum.at(first, label, np.arange(n))
    kept = np.sort(first)
    rank = np.empty(n, np.int64)
    rank[kept] = np.arange(len(kept))
    return kept, rank[first[label]], float(radius)


@dataclass(frozen=True)
class ScaleChoice:
    """What ``scale="auto"`` decided. ``factors`` (D,) float64 multiply the columns;
    ``groups`` lists the column indices sharing one unit (largest spread first); ``noise``
    the near-constant columns left unscaled because their values are noise."""

    factors: np.ndarray
    groups: list
    noise: list
    description: str


def auto_scale(points, columns=None, sample=3000, seed=0) -> ScaleChoice:
    """Decide per cloud whether the coordinates need scaling (mixed units).

    Column spreads (standard deviations) are sorted; a jump by more than :data:`UNIT_GAP`
    starts a new unit group. A column of another group than the largest is a coordinate of the
    surface when, added at unit spread to the largest group's columns, the cloud stays locally
    two-dimensional (:data:`NOISE_DIMENSION`), and its group is then scaled so its RMS spread
    matches the largest group's; otherwise it is noise on a near-constant column and keeps the
    largest group's units, where it is negligible. One group: no scaling. A column whose spread
    is below :data:`NUMERICAL_SPREAD` of the largest is numerically constant (round-off on a
    conserved quantity): it joins no group and is never scaled up.
    Invariant under a common change of units and under any change of units of one group (that
    keeps its spread above :data:`NUMERICAL_SPREAD` of the largest).

    points : (N, D) float64, distinct rows
    """
    n, d = points.shape
    names = list(columns) if columns is not None else [f"dim_{i}" for i in range(d)]
    sd = points.std(axis=0)
    floor = NUMERICAL_SPREAD * sd.max()
    order = [int(j) for j in np.argsort(-sd) if sd[j] > floor]
    constant = [int(j) for j in range(d) if sd[j] == 0]
    # numerically constant columns: left in the largest group's units, where they vanish
    tiny = [int(j) for j in range(d) if 0 < sd[j] <= floor]
    tiny_note = "" if not tiny else "; numerically constant column(s) " + ", ".join(
        f"{names[j]} (spread {sd[j]:.2g}, below {NUMERICAL_SPREAD:g} of the largest)"
        for j in tiny) + " left unscaled"
    groups = []
    for j in order:
        if groups and sd[groups[-1][-1]] <= UNIT_GAP * sd[j]:
            groups[-1].append(j)
        else:
            groups.append([j])
    factors = np.ones(d)
    noise = list(constant) + tiny
    if len(groups) <= 1:
        return ScaleChoice(factors, groups, noise,
                           "none (all columns in comparable units" + tiny_note + ")")
    base = groups[0]
    # neighbourhoods need two coordinates at least: lend the next groups' columns (standardized)
    ref = list(base)
    probe = points if n <= sample else points[np.random.default_rng(seed).choice(n, sample, False)]
    w = np.zeros(d)
    w[ref] = 1.0 / np.sqrt(np.mean(sd[ref] ** 2))
    gi = 1
    while len(ref) < 2 and gi < len(groups):
        ref += groups[gi]
        w[groups[gi]] = 1.0 / sd[groups[gi]]
        gi += 1
    added = {}
    for grp in groups[1:]:
        for j in grp:
            added[j] = _added_dimension(probe, ref, w, j, sd[j])
    base_rms = np.sqrt(np.mean(sd[base] ** 2))
    kept_groups, parts = [base], []
    for g in groups[1:]:
        smooth = [j for j in g if added[j] <= NOISE_DIMENSION]
        noise += [j for j in g if added[j] > NOISE_DIMENSION]
        if smooth:
            factors[smooth] = base_rms / np.sqrt(np.mean(sd[smooth] ** 2))
            kept_groups.append(smooth)
            parts.append(f"{','.join(names[j] for j in smooth)} x {factors[smooth[0]]:.3g}")
    factors /= base_rms  # the largest group to unit RMS spread, the others to match it
    if len(kept_groups) == 1:
        desc = "none (one unit group"
        factors = np.ones(d)
    else:
        desc = "per-unit-group scaling (" + "; ".join(parts) + " relative to " + \
            ",".join(names[j] for j in base)
    noisy = [j for j in noise if j not in constant and j not in tiny]
    if noisy:
        desc += "; noise column(s) " + ",".join(names[j] for j in noisy) + " left unscaled"
    return ScaleChoice(factors, kept_groups, noise, desc + tiny_note + ")")


def scale_points(points, scale="none") -> tuple[np.ndarray, np.ndarray]:
    """Rescale columns before distances are taken.

    Parameters
    ----------
    points : (N, D) float64
    scale : "none", "standardize" (divide each column by its standard deviation), "auto"
        (:func:`auto_scale`), or a sequence of D positive weights (multiplied in)

    Returns (scaled (N, D) float64, factors (D,) float64 with ``scaled = points * factors``).
    """
    d = points.shape[1]
    if isinstance(scale, str):
        if scale == "none":
            f = np.ones(d)
        elif scale == "auto":
            f = auto_scale(points).factors
        elif scale == "standardize":
            sd = points.std(axis=0)
            if np.any(sd == 0):
                j = int(np.flatnonzero(sd == 0)[0])
                raise InputError(f"coordinate {j} is constant, so it cannot be standardized; drop "
                                 "that column or use --scale none")
            f = 1.0 / sd
        else:
            raise InputError(f"scale must be 'auto', 'none', 'standardize' or {d} comma-separated weights, "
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
    if sorted_distinct_edges(n, e):
        return _sorted_neighbour_table(n, e)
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


def _sorted_neighbour_table(n, edges):
    """:func:`neighbour_table` of sorted, distinct edges a < b, without a sort: vertex i's
    neighbours below it are the a of its edges (a, i), increasing in edge order (a stable
    counting sort by b), those above it the b of its own edges (i, b), a contiguous run."""
    ne = len(edges)
    a, b = edges[:, 0], edges[:, 1]
    below = _below_lists(n, edges)
    n_below = np.diff(below.indptr)
    n_above = np.bincount(a, minlength=n)
    m = max(int((n_below + n_above).max()), 1)
    nbr = np.full((n, m), -1, np.int64)
    edge_id = np.full((n, m), -1, np.int64)
    sign = np.zeros((n, m), np.int8)
    flat_nbr, flat_id, flat_sign = nbr.reshape(-1), edge_id.reshape(-1), sign.reshape(-1)
    # below: row b, columns 0 .. n_below - 1
    row = np.repeat(np.arange(n, dtype=np.int64), n_below)
    at = row * m + (np.arange(ne) - below.indptr[row])
    flat_nbr[at] = below.indices
    flat_id[at] = below.data
    flat_sign[at] = -1
    # above: edge j is entry j - first[a] of row a's run, after a's n_below
    first = np.zeros(n + 1, np.int64)
    np.cumsum(n_above, out=first[1:])
    at = a * m + n_below[a] + (np.arange(ne) - first[a])
    flat_nbr[at] = b
    flat_id[at] = np.arange(ne)
    flat_sign[at] = 1
    return nbr, edge_id, sign


def _below_lists(n, edges):
    """CSR (n, n) of sorted, distinct edges a < b by their larger end: row b lists the a of
    its edges (a, b) in increasing order (coo -> csr is a stable counting sort, and the edges
    come sorted by a), data the edge ids."""
    ids = np.arange(len(edges), dtype=np.int64)
    return sp.csr_matrix((ids, (edges[:, 1], edges[:, 0])), shape=(n, n))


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
        np.matmul(x, basis[rows], out=off[rows])  # no (r, m, 2) temporary

    for_row_chunks(work, n)
    return basis, eig, off


def neighbour_offsets(points, nbr, rows=slice(None)):
    """(r, m, D) float64 offsets ``points[nbr[rows]] - points[rows]``, zero at padding.

    ``rows`` a slice. A padding entry gathers the row's own point, whose offset is an exact
    zero, so there is no masked write; and ``np.take`` gathers whole rows about 4x faster than
    fancy indexing (the offsets of 10^5 points in R^6, k = 10: 0.22 -> 0.07 s CPU).
    """
    t = nbr[rows]
    own = np.arange(*rows.indices(len(nbr)), dtype=t.dtype)[:, None]
    x = np.take(points, np.where(t >= 0, t, own), axis=0)
    x -= points[rows][:, None, :]
    return x


def graph_components(n, edges) -> tuple[int, np.ndarray]:
    g = sp.csr_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(g, directed=False)


def _knn_edges(tree, points, k, with_graph=False):
    """Sorted, distinct edges (E, 2) int64 a < b of the symmetric kNN graph; with
    ``with_graph`` also its CSR (n, n) (each edge once, in row a)."""
    _, idx = tree.query(points, k=k + 1, workers=min(2, os.cpu_count() or 1))
    n = len(points)
    # int32 as scipy stores the indices (no conversion copies of the 2 x nk entries)
    index = np.int32 if n < 2 ** 31 else np.int64
    rows = np.repeat(np.arange(n, dtype=index), k)
    cols = idx[:, 1:].astype(index).reshape(-1)
    # symmetrise and deduplicate through a CSR matrix (counting sort, linear in n)
    g = sp.csr_matrix((np.ones(len(rows), np.int8), (np.minimum(rows, cols),
                                                     np.maximum(rows, cols))), shape=(n, n))
    g.sum_duplicates()
    src = np.repeat(np.arange(n, dtype=np.int64), np.diff(g.indptr))
    edges = np.stack([src, g.indices.astype(np.int64)], axis=1)
    return (edges, g) if with_graph else edges


#: Sector graph: candidates per point (times k), and the angular sectors of the tangent plane.
SECTOR_CANDIDATES = 3
SECTORS = 8


def _sector_edges(tree, points, k):
    """Edges from every point to its k // 2 nearest neighbours and to the nearest candidate in
    each of :data:`SECTORS` angular sectors of its tangent plane (PCA of its
    ``SECTOR_CANDIDATES * k`` nearest neighbours)."""
    n = len(points)
    kc = min(SECTOR_CANDIDATES * k, n - 1)
    dist, idx = tree.query(points, k=kc + 1, workers=min(2, os.cpu_count() or 1))
    dist, idx = dist[:, 1:], idx[:, 1:]
    rows, cols = [np.repeat(np.arange(n), k // 2)], [idx[:, :k // 2].reshape(-1)]

    def work(r):
        off = points[idx[r]] - points[r][:, None, :]
        _, vecs = np.linalg.eigh(np.matmul(off.transpose(0, 2, 1), off))
        t = np.matmul(off, vecs[:, :, -2:])  # (r, kc, 2) offsets in the tangent plane
        sector = ((np.arctan2(t[..., 1], t[..., 0]) + np.pi) * (SECTORS / (2 * np.pi))).astype(
            np.int64) % SECTORS
        for s in range(SECTORS):
            d = np.where(sector == s, dist[r], np.inf)
            j = np.argmin(d, axis=1)
            ok = np.isfinite(d[np.arange(len(j)), j])
            rows.append(r[ok])
            cols.append(idx[r][np.arange(len(j)), j][ok])

    for start in range(0, n, 20000):
        work(np.arange(start, min(n, start + 20000)))
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    g = sp.csr_matrix((np.ones(len(rows), np.int8), (np.minimum(rows, cols),
                                                     np.maximum(rows, cols))), shape=(n, n))
    g.sum_duplicates()
    src = np.repeat(np.arange(n, dtype=np.int64), np.diff(g.indptr))
    return np.stack([src, g.indices.astype(np.int64)], axis=1)


def knn_graph(points, k, kind="knn", tree=None) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric k-nearest-neighbour graph (an edge where either point is among the other's k).

    Parameters
    ----------
    points : (N, D) float64, already scaled
    k : int, neighbours per point (not counting the point itself)
    kind : "knn" (the paper's graph) or "sectors" (k // 2 nearest plus the nearest in each of
        :data:`SECTORS` directions of the tangent plane: a cloud sampled along strands whose
        spacing across is several times the spacing along still gets edges across them)
    tree : optional cKDTree of ``points`` (built here when omitted; 1 s at 10^6 points in R^6)

    Returns
    -------
    edges : (E, 2) int64 with ``edges[:, 0] < edges[:, 1]``, sorted
    lengths : (E,) float64 Euclidean lengths in R^D

    Raises DisconnectedGraphError (with the smallest k that connects it, when one <= 4k exists,
    also as its attribute ``connecting_k``).
    """
    n = len(points)
    if not 3 <= k < n:
        raise InputError(f"k = {k} neighbours is not usable for {n} points; use 3 <= k < N "
                         "(typical: 8 to 14)")
    tree = cKDTree(points) if tree is None else tree
    if kind == "knn":
        edges, g = _knn_edges(tree, points, k, with_graph=True)
        ncomp, labels = connected_components(g, directed=False)
        del g
    else:
        edges = _sector_edges(tree, points, k)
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
            err = DisconnectedGraphError(f"{head}; k = {suggestion} connects it (--k {suggestion})")
            err.connecting_k = suggestion
            raise err
        raise DisconnectedGraphError(
            f"{head}, and stays apart up to k = {min(4 * k, n - 1)}: the cloud holds separate "
            "objects (e.g. two disjoint tori); mesh each one separately")
    d = np.take(points, edges[:, 0], axis=0)  # np.take: whole rows, 2-5x fancy indexing
    d -= np.take(points, edges[:, 1], axis=0)
    return edges, np.sqrt(np.einsum("ij,ij->i", d, d))
