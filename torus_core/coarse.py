"""The fast path's cycle stage: the cohomology class from the exact method on a subsample.

The closedness equations of the paper say: the one-forms sum to zero around every
null-homologous cycle of the neighbour graph (the C - 2 short cycles of the minimum cycle basis
span exactly those). Any continuous map U of the cloud to the flat torus R^2 / Z^2 of degree
one gives such a form without computing a single cycle: its edge differences, each wrapped to
the nearest lattice vector, sum to an integer vector around any cycle, and to zero around every
cycle along which U does not jump by half a period, i.e. every short or contractible one, while
the sum around a non-trivial loop is its winding number. So

1. run the exact method (the minimum cycle basis's span, here from the graph's cells where
   :mod:`torus_core.cell_span` proves it equal; one-forms, harmonic map on the mesh) on a
   well-spaced subsample of ``SUBSAMPLE`` points;
2. extend its (u, v) to every point: nearest subsample point plus that point's local linear map
   (least-squares Jacobian from tangent-plane offsets to (u, v) over its mesh neighbours);
3. omega0 = wrapped differences of the extension on the full graph's edges
   (:func:`torus_core.parameterization.wrapped_differences`).

omega0 then satisfies the same closedness constraints as the exact path's forms and has the
periods of a lattice basis; the co-closed representative of its class (one Laplacian solve, the
same code as the exact path) is the exact path's harmonic pair up to a change of lattice basis
in GL(2, Z). Everything after that is shared. Cost: O(n log n) (a kd-tree query) plus the
subsample's exact run, independent of n.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .graph import neighbour_table, tangent_planes
from .parameterization import wrap
from .topology import mesh_edges

__all__ = ["SUBSAMPLE", "POOL_FACTOR", "subsample", "extend_parameterization", "loop_region", "graph_loop"]

#: Points in the subsample meshed by the exact method.
SUBSAMPLE = 1500


#: The well-spaced subsample is picked from a random pool of this many times its size.
POOL_FACTOR = 6


def subsample(n, size=SUBSAMPLE, seed=0, points=None):
    """Sorted subset (size,) int64 of range(n).

    Without ``points``: uniformly random. With ``points`` (n, D) float64: well spaced,
    farthest-point sampling from a random pool of ``POOL_FACTOR * size`` points. A random
    subsample leaves gaps several spacings wide (and thins a regular grid unevenly), so a thin
    loop that the full cloud resolves can vanish from it; farthest points cover the cloud with
    about the largest spacing the count allows (the cost is O(pool x size), not O(n)).
    """
    rng = np.random.default_rng(seed)
    size = min(size, n)
    if points is None or size == n:
        return np.sort(rng.choice(n, size=size, replace=False)).astype(np.int64)
    from .datasets.sampling import farthest_point_thinning

    pool = np.sort(rng.choice(n, size=min(n, POOL_FACTOR * size), replace=False))
    return np.sort(pool[farthest_point_thinning(points[pool], size)]).astype(np.int64)


def extend_parameterization(points, sub_index, sub_faces, sub_uv):
    """(u, v) for every point from a meshed subsample.

    Parameters
    ----------
    points : (n, D) float64 (all points, already scaled)
    sub_index : (s,) int64 rows of ``points`` in the subsample
    sub_faces : (F, 3) int64 the subsample's mesh (indices into the subsample)
    sub_uv : (s, 2) float64 its parameterization in [0, 1)

    Returns (uv (n, 2) float64 in [0, 1), nearest (n,) int64 index into the subsample of each
    point's nearest subsample point); subsample points keep their own (u, v).
    """
    sp_pts = points[sub_index]
    edges = mesh_edges(sub_faces).edges
    nbr, _, _ = neighbour_table(len(sub_index), edges)
    frames, _, t = tangent_planes(sp_pts, nbr)  # (s, D, 2), (s, m, 2)
    valid = nbr >= 0
    du = wrap(sub_uv[np.where(valid, nbr, 0)] - sub_uv[:, None, :])
    du[~valid] = 0.0
    # Jacobian J_s (2 x 2) with du ~ t @ J_s, least squares over the mesh neighbours
    jac = np.linalg.solve(np.einsum("ski,skj->sij", t, t) + 1e-15 * np.eye(2),
                          np.einsum("ski,skj->sij", t, du))
    _, near = cKDTree(sp_pts).query(points, k=1, workers=2)
    # np.take gathers whole rows 2-5x faster than fancy indexing (the same values)
    off = np.einsum("ni,nij->nj", points - np.take(sp_pts, near, axis=0),
                    np.take(frames, near, axis=0))
    uv = np.take(sub_uv, near, axis=0) + np.einsum("ni,nij->nj", off, np.take(jac, near, axis=0))
    uv[sub_index] = sub_uv
    near[sub_index] = np.arange(len(sub_index))
    return np.mod(uv, 1.0), near.astype(np.int64)


def loop_region(sub_faces, sub_loop, nearest, rings=2):
    """Points of the full cloud near a loop of the subsample's mesh.

    Parameters
    ----------
    sub_faces : (F, 3) int64 the subsample's mesh; sub_loop : (L,) int64 subsample vertices
    nearest : (n,) int64 nearest subsample point of every point (from
        :func:`extend_parameterization`)
    rings : how many rings of the subsample mesh around the loop to include

    Returns (r,) int64 sorted indices of the points whose nearest subsample point lies within
    ``rings`` rings of the loop.
    """
    edges = mesh_edges(sub_faces).edges
    s = int(max(sub_faces.max(), nearest.max())) + 1
    adj = sp.csr_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]],
                                                   np.r_[edges[:, 1], edges[:, 0]])), shape=(s, s))
    inside = np.zeros(s, bool)
    inside[sub_loop] = True
    for _ in range(rings):
        inside |= (adj @ inside.astype(np.float64)) > 0
    return np.flatnonzero(inside[nearest])


#: The loop search's first radius, in straight distances between waypoints (then 3).
QUICK_STRETCH = 1.6


def graph_loop(points, edges, lengths, waypoints, region=None, edge_id=None):
    """A closed walk in the graph through ``waypoints`` (consecutive ones joined by shortest
    paths), with back-and-forth detours removed so every vertex appears once.

    The search runs on the subgraph induced by ``region`` (e.g. :func:`loop_region`), so its
    cost does not grow with n when ``edge_id`` (n, m) int64, the graph's neighbour table of edge
    ids (:func:`torus_core.graph.neighbour_table`), says which edges touch the region; if the
    region does not connect the waypoints, the whole graph is searched.

    Returns (L,) int64 vertex indices.
    """
    n = len(points)
    w = np.asarray(waypoints, dtype=np.int64)
    hop = np.linalg.norm(points[w] - points[np.roll(w, -1)], axis=1).max()
    # a shortest path between neighbouring waypoints is short: cap the search radius. Paths
    # found within a radius are the exact shortest paths, so the smaller radius (a kNN graph's
    # paths are 1.05-1.2x the straight distance; 2/3 of the CPU time at 3x10^5 points) is
    # tried first, then the larger one, then the whole graph
    longest = 2 * float(lengths.max())
    keep = np.arange(n) if region is None else np.union1d(region, w)
    near = None if edge_id is None or region is None else np.unique(edge_id[keep])
    walk = None
    for limit in (QUICK_STRETCH * hop + longest, 3 * hop + longest):
        walk = _walk(n, edges, lengths, w, keep, limit, near)
        if walk is not None:
            break
    if walk is None:
        walk = _walk(n, edges, lengths, w, np.arange(n), np.inf)
    out, pos = [], {}
    for v in walk:  # cut out every sub-loop that returns to a vertex already on the walk
        if v in pos:
            for u in out[pos[v] + 1:]:
                pos.pop(u, None)
            del out[pos[v] + 1:]
        else:
            pos[v] = len(out)
            out.append(v)
    return np.array(out, dtype=np.int64)


def _walk(n, edges, lengths, w, keep, limit, near=None):
    """Concatenated shortest paths between consecutive waypoints within the vertex set
    ``keep`` (global indices), or None if some pair is not connected there. ``near``: ids of
    the edges touching ``keep`` (may hold -1 padding), else all edges are looked at."""
    local = np.full(n, -1, np.int64)
    local[keep] = np.arange(len(keep))
    cand = np.arange(len(edges)) if near is None else near[near >= 0]
    ce = local[edges[cand]]
    inside = (ce[:, 0] >= 0) & (ce[:, 1] >= 0)
    le = ce[inside]
    m = len(keep)
    g = sp.csr_matrix((lengths[cand[inside]], (le[:, 0], le[:, 1])), shape=(m, m))
    g = g + g.T
    lw = local[w]
    sources, row = np.unique(lw, return_inverse=True)
    _, pred = dijkstra(g, directed=False, indices=sources, return_predecessors=True, limit=limit)
    walk = []
    for i, (a, b) in enumerate(zip(lw, np.roll(lw, -1))):
        p = pred[row[i]]
        if p[b] < 0 and a != b:
            return None
        path = [int(b)]
        while path[-1] != a:
            path.append(int(p[path[-1]]))
        walk += path[::-1][:-1]  # a ... (without b)
    return keep[np.array(walk, dtype=np.int64)].tolist()
