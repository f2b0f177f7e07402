"""Embedding-agnostic sidedness: consistent orientation propagated over triangle adjacency.

The paper's rule: give a seed triangle an arbitrary vertex order, then propagate so that any
two triangles sharing an edge traverse it in opposite directions. Only the face list is used,
never coordinates, so it works the same in any embedding dimension and for meshes made
elsewhere. Implemented without Python loops over faces: the face adjacency graph's BFS tree
(scipy) carries a parity "flip relative to parent", and the flip of every face is the XOR of
parities along its tree path, computed by pointer jumping.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

from ._tree import path_to_root_reduce
from .errors import InputError, NonManifoldError, NonOrientableError

__all__ = ["half_edge_pairs", "orient_faces"]


def _check_faces(faces) -> np.ndarray:
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"faces must be an (F, 3) array of vertex indices, got shape {f.shape}")
    if f.size and (not np.issubdtype(f.dtype, np.integer)):
        if not np.all(np.equal(np.mod(f, 1), 0)):
            raise InputError("faces must hold integer vertex indices")
    f = f.astype(np.int64)
    if f.size and f.min() < 0:
        raise InputError("faces hold a negative vertex index")
    return f


def _half_edges(f):
    """One stable sort of the half-edges by undirected edge.

    Returns (edges (E, 2), edge_of_halfedge (3F,), counts (E,), order (3F,) the sorting
    permutation, start (E,) position in ``order`` where each edge's half-edges begin)."""
    a = f.reshape(-1)
    b = np.roll(f, -1, axis=1).reshape(-1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    n = max(int(f.max()) + 1 if f.size else 0, 1)
    key = lo * n + hi
    order = np.argsort(key, kind="stable")
    sk = key[order]
    new = np.r_[True, sk[1:] != sk[:-1]] if len(sk) else np.zeros(0, bool)
    start = np.flatnonzero(new)
    uniq = sk[start]
    counts = np.diff(np.r_[start, len(sk)])
    e_of_h = np.empty(len(sk), np.int64)
    e_of_h[order] = np.cumsum(new) - 1
    edges = np.stack([uniq // n, uniq % n], axis=1)
    return edges, e_of_h, counts, order, start


def half_edge_pairs(faces):
    """Group the directed edges of a triangle list by undirected edge.

    Parameters
    ----------
    faces : (F, 3) int array

    Returns
    -------
    edges : (E, 2) int64, undirected edges with ``edges[:, 0] < edges[:, 1]``, sorted
    edge_of_halfedge : (3F,) int64, index into ``edges`` of half-edge ``3 f + c`` (edge from
        corner c to corner c+1 of face f)
    counts : (E,) int64, number of faces using each edge (2 everywhere on a closed manifold)
    """
    edges, e_of_h, counts, _, _ = _half_edges(_check_faces(faces))
    return edges, e_of_h, counts


def _face_pairs(faces):
    """Adjacent face pairs over edges with exactly two faces, and whether they agree.

    Returns (f1, f2, same_direction, counts) where same_direction[i] is True when the two faces
    traverse their shared edge in the same direction (i.e. they are inconsistently oriented).
    """
    f1, f2, same, counts, _, _, _ = _face_pairs_full(faces)
    return f1, f2, same, counts


def _face_pairs_full(faces):
    """:func:`_face_pairs` plus the two half-edge ids (3 f + corner) of each pair (h1 < h2) and
    the sorted undirected edge list of the mesh."""
    f = _check_faces(faces)
    edges, _, counts, order, start = _half_edges(f)
    first = start[counts == 2]
    h1, h2 = order[first], order[first + 1]
    src = f.reshape(-1)
    same = src[h1] == src[h2]
    return h1 // 3, h2 // 3, same, counts, h1, h2, edges


def orient_faces(faces):
    """Consistently orient a triangle mesh by propagation over face adjacency.

    The first face of each connected component keeps its vertex order; every other face is
    reversed where needed so that neighbours traverse each shared edge in opposite directions.

    Parameters
    ----------
    faces : (F, 3) int array

    Returns
    -------
    oriented : (F, 3) int64, the faces with some rows reversed
    flipped : (F,) bool, which rows were reversed
    component : (F,) int64, connected component label of each face (over shared edges)

    Raises
    ------
    NonManifoldError if an edge is shared by more than two faces.
    NonOrientableError if no consistent orientation exists (Moebius strip, Klein bottle, ...).
    """
    f = _check_faces(faces)
    nf = len(f)
    if nf == 0:
        return f.copy(), np.zeros(0, bool), np.zeros(0, np.int64)
    f1, f2, same, counts = _face_pairs(f)
    if np.any(counts > 2):
        raise NonManifoldError(
            f"{int(np.sum(counts > 2))} edge(s) are shared by more than two faces; "
            "orientation is only defined on edge-manifold meshes"
        )
    inner = sp.csr_matrix((np.ones(len(f1) * 2), (np.r_[f1, f2], np.r_[f2, f1])), shape=(nf, nf))
    _, comp = connected_components(inner, directed=False)
    # A virtual root node nf is linked to the lowest-index face of every component, so one BFS
    # covers all components and each component's seed face keeps its vertex order.
    first_face = np.full(comp.max() + 1, nf)
    np.minimum.at(first_face, comp, np.arange(nf))
    rows = np.r_[f1, f2, np.full(len(first_face), nf)]
    cols = np.r_[f2, f1, first_face]
    data = np.r_[same + 1, same + 1, np.ones(len(first_face))].astype(np.int8)
    adj = sp.csr_matrix((data, (rows, cols)), shape=(nf + 1, nf + 1))
    _, pred = breadth_first_order(adj, nf, directed=False, return_predecessors=True)
    parent = pred[:nf].astype(np.int64)
    parent[parent == nf] = np.arange(nf)[parent == nf]
    parent[parent < 0] = np.arange(nf)[parent < 0]
    rel = np.asarray(adj[np.arange(nf), parent]).reshape(-1) == 2  # same direction as parent
    rel[parent == np.arange(nf)] = False
    flip = path_to_root_reduce(parent, rel, op="xor")
    bad = same ^ flip[f1] ^ flip[f2]
    if np.any(bad):
        raise NonOrientableError(
            f"the mesh is not orientable: {int(bad.sum())} adjacent face pair(s) disagree "
            "whichever way faces are flipped (a Moebius strip or Klein bottle in the mesh)"
        )
    out = f.copy()
    out[flip] = out[flip][:, ::-1]
    return out, flip, comp.astype(np.int64)
